//! The report's rows for the model's modes that a recording cannot show
//! (above its Nyquist frequency), and the alias line through which one may
//! still be seen. Built by `analyze`'s prediction, rendered by the report.

/// A model mode the recording cannot show.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UnobservableMode {
    /// One-based model mode.
    pub mode: usize,
    /// Its small-amplitude natural frequency.
    pub(crate) predicted_hz: f64,
    /// The model's damping ratio of the mode.
    #[serde(default)]
    pub predicted_damping_ratio: f64,
    /// The recording's sample rate.
    pub rate_hz: f64,
    /// The sample rate it needs (twice its frequency; more in practice).
    pub rate_needed_hz: f64,
    /// Where the model's mode lands in the record's spectrum: |f - k fs|
    /// folded into [0, fs / 2] (`predicted_hz` at `rate_hz`).
    #[serde(default)]
    pub predicted_alias_hz: f64,
    /// The line measured at the alias, when one stands there (None: no
    /// line at the alias, the mode is not seen at all).
    #[serde(default)]
    pub alias: Option<MeasuredAlias>,
    /// Where no alias line was kept because the alias falls on a measured
    /// mode or a low-order product of the modes, what it falls on ("mode
    /// 2", "the product f1 + f2"): the record cannot tell the two apart,
    /// and that mode's or product's measurement may hold part of the
    /// alias.
    #[serde(default)]
    pub alias_masked_by: Option<String>,
}

/// A mode above the Nyquist frequency seen through its alias: the line
/// measured at the alias and the mode it maps back to.
///
/// The alias line's fitted pole is lambda_a = -sigma + i omega_a (omega_a
/// its damped frequency); sampled at fs, the mode's true pole has the same
/// decay rate sigma and damped frequency k fs + s f_a (s = +-1, f_a =
/// omega_a / 2 pi), the branch (k, s) nearest the model's damped frequency.
/// So the implied natural frequency is |lambda| / 2 pi = sqrt(f_d^2 +
/// (sigma / 2 pi)^2) and the damping ratio sigma / |lambda|. Their std: the
/// alias's frequency std (f_d moves one for one with f_a) and sigma's std
/// (from the alias's damping-ratio std, 2 pi f_a x std(xi_a)) over |lambda|.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeasuredAlias {
    /// The alias line's natural frequency as fitted and its std (Hz).
    pub alias_hz: f64,
    /// Std of `alias_hz` (Hz).
    pub alias_std_hz: f64,
    /// Its damped frequency (Hz).
    pub(crate) alias_damped_hz: f64,
    /// Its decay rate sigma (1/s), the mode's own.
    pub(crate) decay_per_s: f64,
    /// The natural frequency the alias maps back to and its std (Hz).
    pub implied_hz: f64,
    /// Std of `implied_hz` (Hz).
    pub implied_std_hz: f64,
    /// k and s of the branch k fs + s f_a taken.
    pub alias_order: i64,
    /// s: +1 or -1.
    pub alias_sign: i32,
    /// The damping ratio at the implied frequency and its std.
    pub damping_ratio: f64,
    /// Std of `damping_ratio`.
    pub damping_ratio_std: f64,
    /// (implied - model) / implied std.
    pub(crate) error_sigma: f64,
    /// The line's largest channel amplitude at the segment start, on
    /// `reference_channel` (rad for joint angles).
    pub amplitude: f64,
    /// The channel `amplitude` is measured on (its name, e.g. `q2_rad`).
    pub reference_channel: String,
    /// The spectral peak over the local floor where it was found.
    pub peak_to_floor: f64,
    /// The chi-square of the line's amplitudes over all channels and the
    /// bar it passed ([`crate::modal::ExpectedLine`]).
    pub chi2: f64,
    /// The bar `chi2` had to pass.
    pub chi2_bar: f64,
}
