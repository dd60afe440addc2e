//! Modal identification from measured time records: natural frequencies,
//! damping ratios, mode shapes and per-channel equilibrium offsets, each
//! with a standard deviation and the Cramer-Rao bound beside it.
//!
//! [`identify`] runs five stages, each a function with typed input and
//! output in its own file:
//!
//! 1. [`segment::choose`] -> [`segment::Segment`]: the analysed window (the
//!    given one, or the detected free-decay start to the end) and the
//!    record resampled on the uniform grid of its median interval;
//! 2. [`lines::pick`] -> [`lines::Lines`]: spectral lines, split into
//!    fundamentals (modes) and harmonics or combination tones;
//!    [`lines::targets`] -> [`lines::LineTargets`]: the lines to fit;
//! 3. start poles ([`poles::start_poles`], the matrix pencil) and
//! 4. the fit ([`fit::fit_damped_sinusoids`], joint nonlinear least
//!    squares; its parameter packing is [`fit::Layout`]), together the
//!    [`Estimator`] -> [`estimator::Estimate`]: swappable, so that an
//!    output-only estimator can sit beside the free-decay one;
//! 5. [`diagnostics::diagnose`] -> [`diagnostics::Diagnostics`]: sigma and
//!    CRLB, shapes, the thesis-style estimates, the residual's colour, and
//!    the [`Warning`]s.
//!
//! One [`spectrum::FftPlans`] is made per identification and passed
//! through the stages, so every FFT length is planned once. Failures are
//! [`ModalError`]s, returned as [`crate::Error::Stage`] with the record's
//! path.
//!
//! The other files:
//! - [`records`]: read CSV/TSV (modecap, long-format tracks, Tracker);
//! - [`spectrum`]: Hann, zero-padded FFT, interpolated peaks, harmonic
//!   labels, Welch, band-pass, Lomb-Scargle;
//! - [`pencil`]: the matrix pencil;
//! - [`stabilization`]: the pencil's poles over model orders (the
//!   stabilization diagram, `ModalResult::stabilization`);
//! - [`uncertainty`]: sigma from the covariance, CRLB from the noise;
//! - [`shapes`]: complex mode shapes and MAC;
//! - [`logdec`]: the thesis' logarithmic decrement (corrected), for comparison;
//! - [`planner`]: record length for a target accuracy;
//! - [`error`]: the typed failures.
//!
//! # What the numbers mean
//!
//! - `frequency_hz` is the undamped natural frequency |lambda| / 2 pi of
//!   the fitted pole lambda = -xi w_n + i w_n sqrt(1 - xi^2);
//!   `damped_frequency_hz` is Im(lambda) / 2 pi.
//! - `*_std` hold for the residual actually found: the sandwich covariance
//!   (J^T W J)^-1 J^T W Sigma W J (J^T W J)^-1 with Sigma from the
//!   residual's own smoothed spectrum away from the fitted lines
//!   ([`sandwich`]), never below the white-residual s^2 (J^T W J)^-1, which
//!   is reported beside as `white_*_std` (delta method to f_n and xi).
//!   `crlb_*` is the inverse Fisher matrix of the same model with the noise
//!   estimated *without* the model (high-order differences). With white
//!   noise and a right model the three agree; a coloured residual (tracking
//!   noise correlated in time, a missed line) widens the sandwich sigma
//!   where it has power, near the mode, as it widens the error.
//! - `products` are lines at integer combinations of the modes (2 f1,
//!   f2 - f1, ..: a nonlinear structure's products), each fitted with its
//!   pole tied to the modes' ([`products`], chosen by [`select`]); a mode's
//!   frequency drift with amplitude is fitted where the record demands it
//!   (`drift`). `residual_to_noise` says how far the whole model explains
//!   each channel (1: down to its noise).
//! - `offsets` are the per-channel constants the decay settles to: for
//!   joint-angle channels, the measured posture.
//! - `shape` is each channel's complex amplitude divided by the reference
//!   channel's (the one with the best amplitude-to-noise ratio).
//!
//! ```no_run
//! use modecap::modal::{identify, records::{read_record, ReadOptions}, ModalOptions};
//! let rec = read_record("q.csv".as_ref(), &ReadOptions::default())?;
//! let res = identify(&rec, &ModalOptions::default())?;
//! for m in &res.modes {
//!     println!("{} Hz +- {}, xi {}", m.frequency_hz, m.frequency_std_hz, m.damping_ratio);
//! }
//! let posture: Vec<f64> = res.offsets.iter().map(|o| o.value).collect();
//! # Ok::<(), modecap::Error>(())
//! ```

pub(crate) mod bands;
pub(crate) mod decimate;
pub(crate) mod diagnostics;
pub(crate) mod drift;
pub(crate) mod error;
pub mod estimator;
pub mod fit;
pub(crate) mod lines;
pub(crate) mod logdec;
pub(crate) mod output_only;
pub mod pencil;
pub mod planner;
pub(crate) mod poles;
pub mod products;
pub mod records;
pub(crate) mod sandwich;
pub(crate) mod segment;
pub(crate) mod select;
pub mod shapes;
pub(crate) mod spectrum;
pub(crate) mod ssi;
pub mod stabilization;
pub(crate) mod tones;
pub(crate) mod uncertainty;

pub use error::{ModalError, NumericalFailure};
pub use estimator::Estimator;

use crate::error::Result;
use crate::warning::Warning;
use records::Record;
use rustfft::num_complex::Complex64;
use serde::Serialize;
use spectrum::FftPlans;

/// What to identify.
#[derive(Debug, Clone)]
pub struct ModalOptions {
    /// Number of modes; None: every significant spectral line that is not
    /// a harmonic or combination of stronger ones (up to `max_modes`).
    pub modes: Option<usize>,
    /// Analyse from this time (s); None: the detected free-decay start.
    pub from_s: Option<f64>,
    /// Analyse up to this time (s); None: the end of the record.
    pub to_s: Option<f64>,
    pub max_modes: usize,
    /// How the modes are estimated: free decay (stages 3 and 4), output-only
    /// ([`output_only`]), or chosen from the record ([`Estimator::Auto`]).
    pub estimator: Estimator,
    /// Lines the caller expects from prior knowledge (Hz), e.g. a model's
    /// alias of a mode above the Nyquist frequency. Each is located in the
    /// spectrum with a far lower bar than a blind line (a local maximum
    /// within [`lines::EXPECTED_WINDOW_LOBES`] lobes, above
    /// [`lines::EXPECTED_FLOOR_FACTOR`] x the local floor, no 1 % floor),
    /// fitted as one more damped sinusoid with its own free pole, jointly
    /// with the modes, and kept where the fit demands it (the chi-square
    /// test of [`estimator::EXPECTED_FALSE_ALARM`]); it is reported in
    /// [`ModalResult::expected_lines`], not among `modes`, and forms no
    /// products. Where no line stands, nothing is added. Free-decay
    /// estimator only (the output-only one ignores it). Default: none.
    pub expected_hz: Vec<f64>,
    /// A channel of the record that measured the excitation (an impact
    /// hammer's force): not analysed; with no `from_s` the free decay
    /// starts at the end of its pulse ([`segment::choose`]). Default: none.
    pub input_channel: Option<String>,
}

/// Default cap on the number of modes when none is asked for: every
/// physical mode in the band up to this many.
pub(crate) const MAX_MODES: usize = 12;

impl Default for ModalOptions {
    fn default() -> Self {
        ModalOptions {
            modes: None,
            from_s: None,
            to_s: None,
            max_modes: MAX_MODES,
            estimator: Estimator::default(),
            expected_hz: Vec::new(),
            input_channel: None,
        }
    }
}

/// One identified mode.
#[derive(Debug, Clone, Serialize)]
pub struct ModeEstimate {
    /// Undamped natural frequency |lambda| / 2 pi.
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    pub damping_ratio: f64,
    pub damping_ratio_std: f64,
    /// Cramer-Rao bound (std) of the natural frequency.
    pub crlb_frequency_hz: f64,
    pub crlb_damping_ratio: f64,
    /// Largest channel amplitude of the mode at the segment start
    /// (units of that channel, `reference_channel`).
    pub amplitude: f64,
    /// Complex amplitude of every channel, divided by the reference
    /// channel's: [re, im] per channel, in channel order.
    pub shape: Vec<[f64; 2]>,
    pub reference_channel: String,
    /// Imaginary part of the pole / 2 pi.
    pub damped_frequency_hz: f64,
    pub decay_per_s: f64,
    /// 1 / frequency_hz and its std.
    pub period_s: f64,
    pub(crate) period_std_s: f64,
    /// Q = 1 / (2 xi).
    pub quality_factor: f64,
    /// Where `frequency_hz` holds: the segment's middle (s). A drifting
    /// mode's frequency is its value there, as far as the drift model
    /// (a shift proportional to the mode's own squared envelope) explains
    /// the record: a shift from another, slower mode is seen where the
    /// mode is seen (`model::backbone::drift_fit_share`). A
    /// constant-frequency fit's is a mean over the segment weighted by the
    /// mode's energy (for a mode that decays much over the segment, not its
    /// value at the middle: `model::backbone::chirp_fit_factor`).
    pub(crate) reference_time_s: f64,
    /// The mode's amplitude on the reference channel at `reference_time_s`
    /// (the amplitude at which `frequency_hz` holds).
    pub amplitude_at_reference: f64,
    /// The frequency's dependence on amplitude, when the record demands it
    /// (the fit's drift term; see [`fit`]); None: constant frequency.
    pub drift: Option<FrequencyDrift>,
    /// The std values if the residual were white (the fit's covariance);
    /// `frequency_std_hz` and `damping_ratio_std` hold for the residual
    /// actually found ([`sandwich`]).
    pub white_frequency_std_hz: f64,
    pub white_damping_ratio_std: f64,
    /// Interpolated peak of the Hann-windowed, zero-padded spectrum.
    pub(crate) spectrum_peak_hz: f64,
    /// The thesis' estimates on the same segment and channel: largest bin
    /// of the plain FFT, and the log decrement of sampled peaks
    /// (averaged over 25, 35, 50 cycles, corrected formula).
    pub thesis_fft_peak_hz: Option<f64>,
    pub thesis_damping_ratio: Option<f64>,
    /// The log decrement from parabola-interpolated peaks.
    pub logdec_interpolated_damping_ratio: Option<f64>,
    /// Residual power near this mode's frequency (Welch PSD of the
    /// reference channel's residual within +-2 main lobes) over the
    /// residual's mean power: about 1 when the residual is white; well
    /// above 1 when the model misses something at this frequency, and then
    /// `white_*_std` are too small by about its square root, which the
    /// reported `*_std` (from the residual's spectrum) take into account.
    pub residual_power_ratio: f64,
}

/// How a mode's frequency depends on its amplitude within the record: the
/// instantaneous frequency is linear in the squared envelope, and
/// extrapolates to `zero_amplitude_frequency_hz` as the motion dies out.
#[derive(Debug, Clone, Serialize)]
pub struct FrequencyDrift {
    /// Natural frequency extrapolated to zero amplitude.
    pub(crate) zero_amplitude_frequency_hz: f64,
    pub(crate) zero_amplitude_frequency_std_hz: f64,
    /// `frequency_hz` - `zero_amplitude_frequency_hz`: the shift at the
    /// reference amplitude.
    pub shift_hz: f64,
    pub shift_std_hz: f64,
    /// shift / amplitude_at_reference^2 (Hz per unit^2 of the reference
    /// channel).
    pub(crate) hz_per_amplitude_squared: f64,
}

/// A line at an integer combination of the modes (a nonlinear product),
/// fitted with its pole tied to the modes': frequency sum n_i f_i (damped
/// frequencies), decay sum |n_i| a_i.
#[derive(Debug, Clone, Serialize)]
pub struct ProductLine {
    /// e.g. "2 f1", "f1 + f2", "f2 - f1" (mode numbers as in `modes`).
    pub label: String,
    /// The integer coefficient of each mode, in the order of `modes`.
    pub combination: Vec<i32>,
    /// Further pairs lambda_i conj(lambda_i) per mode (f1 - f1: [1, 0] with
    /// `combination` [0, 0], the zero-frequency product: the motion's
    /// centre moving with mode 1's squared envelope).
    pub(crate) conjugate_pairs: Vec<u32>,
    /// Damped frequency of the tied pole / 2 pi (at `reference_time_s` of
    /// drifting parents).
    pub frequency_hz: f64,
    pub decay_per_s: f64,
    /// Per channel (channel order): amplitude at the segment start, its
    /// std, and its phase (deg). For a zero-frequency product the channel's
    /// centre is offset + A (e^{-d (t - reference_time_s)} - 1): amplitude
    /// |A|, phase 0 or 180 deg by the sign of A.
    pub amplitude: Vec<f64>,
    pub amplitude_std: Vec<f64>,
    pub(crate) phase_deg: Vec<f64>,
    /// Chi-square of its coefficients over all channels (white residuals):
    /// how far it stands above the noise.
    pub chi2: f64,
}

/// A line found where the caller expected one
/// ([`ModalOptions::expected_hz`]), fitted as a damped sinusoid of its own.
#[derive(Debug, Clone, Serialize)]
pub struct ExpectedLine {
    /// The frequency the caller expected (Hz), as given.
    pub(crate) expected_hz: f64,
    /// The interpolated spectral peak found near it (Hz).
    pub(crate) spectrum_peak_hz: f64,
    /// The peak's amplitude over its channel's local spectral floor
    /// ([`lines::EXPECTED_FLOOR_FACTOR`] is the bar to locate it).
    pub(crate) peak_to_floor: f64,
    /// Chi-square of its coefficients over all channels (white residuals)
    /// and the bar it had to pass (the 1 - [`estimator::EXPECTED_FALSE_ALARM`]
    /// quantile of its degrees of freedom; the statistic tested is first
    /// divided by the residual's colour near the line, floored at 0.25).
    pub(crate) chi2: f64,
    pub(crate) chi2_bar: f64,
    /// The fitted line, diagnosed like a mode (frequency, damping, their
    /// std, shape, amplitude).
    pub(crate) line: ModeEstimate,
}

/// A channel's equilibrium (the constant the decay settles to).
#[derive(Debug, Clone, Serialize)]
pub struct Offset {
    pub(crate) channel: String,
    pub value: f64,
    pub std: f64,
}

/// The identification of one record.
#[derive(Debug, Clone, Serialize)]
pub struct ModalResult {
    /// Sorted by frequency.
    pub modes: Vec<ModeEstimate>,
    /// The estimator used, in words.
    pub method: String,
    /// The estimator used: "free-decay" or "output-only" (never "auto").
    pub estimator: Estimator,
    /// Why: "asked for", or what the automatic choice saw in the record.
    pub estimator_reason: String,
    pub segment_s: [f64; 2],
    /// Why the segment starts where it does: asked for, a release from
    /// rest, after a hit (its largest sample), at the end of a force
    /// pulse (`input_channel`), one window after the envelope's peak, or
    /// the whole window (output-only).
    pub segment_reason: String,
    /// Lines at combinations of the modes, fitted with poles tied to theirs.
    pub products: Vec<ProductLine>,
    /// The expected lines found ([`ModalOptions::expected_hz`]), in the
    /// order asked for; those not seen are absent.
    pub expected_lines: Vec<ExpectedLine>,
    /// Lines that do not decay in a record that does (free-decay
    /// estimator, [`estimator::STEADY_Z`]): mains hum (120 Hz in an
    /// accelerometer's record), a machine's rotation. Fitted with the modes
    /// (so the residual is explained), diagnosed like them, but not modes of
    /// the structure and not among `modes`; they form no products.
    pub steady_lines: Vec<ModeEstimate>,
    pub channels: Vec<String>,
    /// Per channel, in channel order.
    pub offsets: Vec<Offset>,
    /// Residual std of the fit, per channel.
    pub residual_std: Vec<f64>,
    /// Noise std estimated without the model (differences), per channel.
    pub noise_std: Vec<f64>,
    /// `residual_std / noise_std` per channel: about 1 when the modes and
    /// their products explain the record down to its noise.
    pub residual_to_noise: Vec<f64>,
    /// Finite samples used (all channels).
    pub(crate) samples: usize,
    /// 1 / median sample interval.
    pub rate_hz: f64,
    /// Samples missing from the uniform grid in the segment (dropped
    /// frames, empty cells), all channels.
    pub missing_samples: usize,
    pub iterations: usize,
    /// The matrix pencil's poles over model orders 3 ..= 31, marked stable
    /// by frequency, damping and shape ([`stabilization`]).
    pub stabilization: stabilization::Stabilization,
    /// What the analyst should know (model inadequacy, weak modes).
    pub warnings: Vec<Warning>,
}

impl ModeEstimate {
    /// The shape as complex numbers, in channel order (for [`shapes::mac`]).
    pub(crate) fn shape_complex(&self) -> Vec<Complex64> {
        self.shape
            .iter()
            .map(|z| Complex64::new(z[0], z[1]))
            .collect()
    }
}

impl ModalResult {
    /// Natural frequencies (Hz), ascending.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.frequency_hz).collect()
    }
    /// Damping ratios, in mode order.
    pub fn damping_ratios(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.damping_ratio).collect()
    }
    /// The equilibrium of every channel, in channel order (for joint-angle
    /// channels: the measured posture, rad).
    pub fn offset_values(&self) -> Vec<f64> {
        self.offsets.iter().map(|o| o.value).collect()
    }
    /// The equilibrium of the channel named `name`.
    pub fn offset(&self, name: &str) -> Option<&Offset> {
        self.offsets.iter().find(|o| o.channel == name)
    }
    /// MAC of every identified mode against every one of `reference` (e.g.
    /// the model's real mode shapes restricted to the measured channels):
    /// rows = identified modes, columns = reference shapes.
    pub fn mac_against(&self, reference: &[Vec<f64>]) -> Vec<Vec<f64>> {
        self.modes
            .iter()
            .map(|m| {
                let u = m.shape_complex();
                reference
                    .iter()
                    .map(|r| {
                        let v: Vec<Complex64> = r.iter().map(|&x| Complex64::new(x, 0.0)).collect();
                        shapes::mac(&u, &v)
                    })
                    .collect()
            })
            .collect()
    }
}

/// Identify from in-memory channels sampled at `time_s` (e.g. joint angles
/// q1, q2 from the kinematics stage); `source` names them in errors.
pub fn identify_channels(
    source: &str,
    time_s: &[f64],
    channels: &[(&str, &[f64])],
    opts: &ModalOptions,
) -> Result<ModalResult> {
    let rec = Record::new(
        source,
        time_s.to_vec(),
        channels
            .iter()
            .map(|(name, v)| records::Channel {
                name: name.to_string(),
                values: v.to_vec(),
            })
            .collect(),
    );
    identify(&rec, opts)
}

/// Linear interpolation of (t, y) (NaN skipped) onto `grid`.
pub(crate) fn resample(time_s: &[f64], y: &[f64], grid: &[f64]) -> Vec<f64> {
    let pts = spectrum::finite_points(time_s, y);
    if pts.is_empty() {
        return vec![0.0; grid.len()];
    }
    let mut j = 0;
    grid.iter()
        .map(|&g| {
            while j + 1 < pts.len() && pts[j + 1].0 < g {
                j += 1;
            }
            if g <= pts[0].0 {
                return pts[0].1;
            }
            if j + 1 >= pts.len() {
                return pts[pts.len() - 1].1;
            }
            let (a, b) = (pts[j], pts[j + 1]);
            a.1 + (b.1 - a.1) * (g - a.0) / (b.0 - a.0)
        })
        .collect()
}

/// The median of `v` (the upper one of an even count); NaN if empty.
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Identify the modes of `record` (all its channels jointly), with the
/// estimator `opts.estimator` says; [`Estimator::Auto`] takes the free-decay
/// result unless it fails or has a mode that does not decay (damping ratio
/// <= 0): the sign of a forced or randomly excited record (a stationary
/// response has no decaying envelope), which then goes to the output-only
/// estimator (if that fails too, the free-decay result stands, saying so);
/// or when its residual stands above the noise on a channel (std > 2 x the
/// noise's, the `ResidualAboveNoise` criterion) while the motion does not
/// die out (RMS of the segment's last quarter >= 0.8 x its first's), or
/// while the detected free-decay start leaves out more than three quarters
/// of a record that moved before it (RMS before the start >= 0.2 x the
/// segment's first quarter's): a random response has envelope peaks
/// anywhere, and the start detection takes a late one for a release. A
/// residual above the noise alone is no such sign: free decays with
/// amplitude-dependent damping (the pendulum exports) show it too.
/// `estimator` and `estimator_reason` say which was used and why.
///
/// Cancellable: under a cancelled [`crate::progress::Cancel`] token
/// (current on the calling thread) the fits stop at their next iteration
/// or model order and this returns [`crate::Error::Cancelled`].
pub fn identify(record: &Record, opts: &ModalOptions) -> Result<ModalResult> {
    let cancelled = crate::progress::cancel_requested;
    if cancelled() {
        return Err(crate::Error::Cancelled);
    }
    let r = choose_estimator(record, opts).map_err(|e| e.at(&record.source));
    // an inner loop that stopped early left a number that is not a result
    if cancelled() {
        return Err(crate::Error::Cancelled);
    }
    r
}

/// `record` without the channel `name` (the excitation's), and that
/// channel's values; `record` itself when `name` is None.
fn split_input(
    record: &Record,
    name: Option<&str>,
) -> Result<(Record, Option<Vec<f64>>), ModalError> {
    let Some(name) = name else {
        return Ok((record.clone(), None));
    };
    let Some(k) = record.channels.iter().position(|c| c.name == name) else {
        return Err(ModalError::NoColumn {
            name: name.to_string(),
            available: record
                .channels
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        });
    };
    let mut rest = record.clone();
    let force = rest.channels.remove(k).values;
    if rest.channels.is_empty() {
        return Err(ModalError::NoChannels);
    }
    Ok((rest, Some(force)))
}

/// A record whose envelope falls by less than this (nepers: the median
/// log-RMS of the segment's first half of [`DECAY_BLOCKS`] blocks minus
/// its second half's) does not decay over its length: ambient or shaken,
/// not a free decay; [`Estimator::Auto`] takes it to the output-only
/// estimator without a free-decay fit. (A free decay loses far more: the
/// pendulum exports, Q up to 360 over 140 s, about 0.25 and more; a hit on
/// a beam, several.)
pub(crate) const NO_DECAY_NEPERS: f64 = 0.1;

/// Time blocks of the decay test ([`NO_DECAY_NEPERS`]).
pub(crate) const DECAY_BLOCKS: usize = 16;

/// How much the segment's envelope falls ([`NO_DECAY_NEPERS`]): each
/// channel scaled by its RMS, the block RMS pooled over channels.
pub(crate) fn decay_nepers(grid_channels: &[Vec<f64>]) -> f64 {
    let n = grid_channels.iter().map(|c| c.len()).min().unwrap_or(0);
    if n < 2 * DECAY_BLOCKS {
        return f64::INFINITY;
    }
    let scaled: Vec<Vec<f64>> = grid_channels
        .iter()
        .map(|c| {
            let m = c[..n].iter().sum::<f64>() / n as f64;
            let rms = (c[..n].iter().map(|v| (v - m).powi(2)).sum::<f64>() / n as f64).sqrt();
            c[..n].iter().map(|v| (v - m) / rms.max(1e-300)).collect()
        })
        .collect();
    let log_rms: Vec<f64> = (0..DECAY_BLOCKS)
        .map(|b| {
            let (lo, hi) = (b * n / DECAY_BLOCKS, (b + 1) * n / DECAY_BLOCKS);
            let ms: f64 = scaled
                .iter()
                .map(|c| {
                    let m = c[lo..hi].iter().sum::<f64>() / (hi - lo) as f64;
                    c[lo..hi].iter().map(|v| (v - m).powi(2)).sum::<f64>() / (hi - lo) as f64
                })
                .sum();
            0.5 * ms.max(1e-300).ln()
        })
        .collect();
    let half = DECAY_BLOCKS / 2;
    median(log_rms[..half].to_vec()) - median(log_rms[half..].to_vec())
}

/// [`identify`]'s choice of estimator.
fn choose_estimator(record: &Record, opts: &ModalOptions) -> Result<ModalResult, ModalError> {
    record.validate()?;
    let (rec, force) = split_input(record, opts.input_channel.as_deref())?;
    let record = &rec;
    let asked = |mut r: ModalResult| {
        r.estimator_reason = "asked for".into();
        r
    };
    let mut plans = FftPlans::new();
    let output_only = || output_only::identify(record, opts, &mut FftPlans::new());
    let free_segment = |plans: &mut FftPlans| {
        segment::choose(record, opts.from_s, opts.to_s, force.as_deref(), plans)
    };
    match opts.estimator {
        Estimator::FreeDecay => {
            let seg = free_segment(&mut plans)?;
            identify_stages(&seg, opts, &mut plans).map(asked)
        }
        Estimator::OutputOnly => output_only().map(asked),
        Estimator::Auto => {
            let seg = free_segment(&mut plans)?;
            // a drift (a trend slower than the modes) is no envelope
            let drop = match drift::find(&seg.grid_channels, seg.rate_hz(), &mut plans) {
                Some(d) => decay_nepers(&drift::remove(
                    &seg.grid_channels,
                    seg.rate_hz(),
                    d.corner_hz,
                )),
                None => decay_nepers(&seg.grid_channels),
            };
            let steady = drop < NO_DECAY_NEPERS;
            let mut oo_failed = None;
            if steady {
                match output_only() {
                    Ok(mut r) => {
                        r.estimator_reason = format!(
                            "auto: not a free decay: the record does not decay over its length (its envelope falls {drop:.3} nepers from the first half of {:.1}-{:.1} s to the second, below {NO_DECAY_NEPERS}): ambient or shaken, output-only",
                            seg.from_s, seg.to_s
                        );
                        return Ok(r);
                    }
                    Err(e) => oo_failed = Some(e),
                }
            }
            let fd = identify_stages(&seg, opts, &mut plans);
            let why = match &fd {
                Ok(r) => not_a_free_decay(record, r),
                Err(e) => Some(format!("the free-decay fit failed ({e})")),
            };
            let Some(why) = why else {
                return fd.map(|mut r| {
                    r.estimator_reason = format!(
                        "auto: a free decay (its envelope falls {drop:.2} nepers over the segment; every mode of the free-decay fit decays{})",
                        steady_note(&r)
                    );
                    r
                });
            };
            let oo = match oo_failed {
                Some(e) => Err(e),
                None => output_only(),
            };
            match (oo, fd) {
                (Ok(mut r), _) => {
                    r.estimator_reason = format!("auto: not a free decay: {why}");
                    Ok(r)
                }
                (Err(e), Ok(mut r)) => {
                    r.estimator_reason = format!(
                        "auto: {why}, but the output-only estimator failed too ({e}): the free-decay result"
                    );
                    Ok(r)
                }
                (Err(_), Err(e)) => Err(e),
            }
        }
    }
}

/// "; the steady line(s) at 120.00 Hz do not decay: driven, not modes,
/// reported apart", or nothing when `r` has none.
fn steady_note(r: &ModalResult) -> String {
    if r.steady_lines.is_empty() {
        return String::new();
    }
    let hz: Vec<String> = r
        .steady_lines
        .iter()
        .map(|m| format!("{:.2}", m.frequency_hz))
        .collect();
    format!(
        "; the steady line(s) at {} Hz do not decay: driven, not modes, reported apart",
        hz.join(", ")
    )
}

/// Why a free-decay result says the record is no free decay, if it does.
/// Its steady lines ([`ModalResult::steady_lines`]) are not asked to
/// decay: they are flagged only in a segment that decays, each weaker
/// than its strongest decaying mode (the mains hum beside a hit), and
/// their damping ratio is zero within its sigma by definition. But they
/// are hum beside a decay only where the motion beside them dies out
/// ([`STEADY_HELD_MAX`]); where it does not, lines that do not decay are
/// the record's own motion, driven (a random or shaken record whose
/// envelope happens to fall over the segment), and the record is no free
/// decay.
fn not_a_free_decay(record: &Record, r: &ModalResult) -> Option<String> {
    if !r.steady_lines.is_empty() {
        let held = envelope_held(record, r.segment_s);
        if held >= STEADY_HELD_MAX {
            return Some(format!(
                "{} line(s) of the free-decay fit do not decay and the motion does not die out (RMS of the segment's last quarter {held:.2} x its first's, {STEADY_HELD_MAX} or more)",
                r.steady_lines.len()
            ));
        }
    }
    if let Some((k, m)) = r
        .modes
        .iter()
        .enumerate()
        .find(|(_, m)| m.damping_ratio <= 0.0)
    {
        return Some(format!(
            "mode {} grows (free-decay damping ratio {:.4})",
            k + 1,
            m.damping_ratio
        ));
    }
    let (c, worst) = r
        .residual_to_noise
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if *worst <= 2.0 {
        return None;
    }
    let held = envelope_held(record, r.segment_s);
    if held >= 0.8 {
        return Some(format!(
            "the free-decay fit's residual is {worst:.1} x the noise on {} and the motion does not die out (RMS of the last quarter {held:.2} x the first's)",
            r.channels[c]
        ));
    }
    let (t0, t1) = match (record.time_s.first(), record.time_s.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => return None,
    };
    let seg = r.segment_s;
    let q = 0.25 * (seg[1] - seg[0]);
    let late = seg[1] - seg[0] < 0.25 * (t1 - t0);
    let first = pooled_variance(record, seg[0], seg[0] + q);
    let before = if first > 0.0 {
        (pooled_variance(record, t0, seg[0]) / first).sqrt()
    } else {
        0.0
    };
    (late && before >= 0.2).then(|| {
        format!(
            "the free-decay fit's residual is {worst:.1} x the noise on {} and its segment ({:.1}-{:.1} s) is a short, late part of a record that moves before it (RMS before {before:.2} x the segment's first quarter's)",
            r.channels[c], seg[0], seg[1]
        )
    })
}

/// The free-decay fit's steady lines are taken for hum beside a decay
/// ([`not_a_free_decay`]) only where the segment's RMS (all channels
/// pooled, [`envelope_held`]) falls from its first quarter to its last
/// below this fraction: where the modes die out and what is left is the
/// hum. After the cantilever's hit (`../shared/real/cantilever-impact`,
/// 1.1-49.6 s) the ratio is 0.0085; on the random-torque twin of
/// `tests/modal.rs` (a record with no free decay, whose free-decay fit
/// holds nine lines that do not decay beside its two modes) 0.64. A hit
/// whose modes decay by less than half over the segment and that holds a
/// steady line goes to output-only, as every hit with hum did before the
/// steady lines were exempt.
pub(crate) const STEADY_HELD_MAX: f64 = 0.5;

/// The variance about the mean of each channel over `a..b`, summed.
fn pooled_variance(record: &Record, a: f64, b: f64) -> f64 {
    let part = record.slice(a, b);
    part.channels
        .iter()
        .map(|c| {
            let v: Vec<f64> = c.values.iter().copied().filter(|x| x.is_finite()).collect();
            let n = v.len().max(1) as f64;
            let m = v.iter().sum::<f64>() / n;
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n
        })
        .sum()
}

/// RMS about the mean of the last quarter of `seg_s` over the first's
/// (all channels pooled): well below 1 in a free decay, about 1 in a
/// stationary (forced or random) response.
fn envelope_held(record: &Record, seg_s: [f64; 2]) -> f64 {
    let q = 0.25 * (seg_s[1] - seg_s[0]);
    let (first, last) = (
        pooled_variance(record, seg_s[0], seg_s[0] + q),
        pooled_variance(record, seg_s[1] - q, seg_s[1]),
    );
    if first > 0.0 {
        (last / first).sqrt()
    } else {
        0.0
    }
}

/// The segment's first quarter and sixteenth, where the window holds
/// them, are searched for lines too ([`early_lines`]).
pub(crate) const EARLY_FRACTIONS: [usize; 2] = [4, 16];

/// Add to `l` the modes that only the start of the segment shows: the
/// Hann window of the whole segment weighs its middle, where a fast
/// decaying mode (the third bending mode after a hit, gone in a few
/// seconds of a 48 s record) has died out, while a steady line or a slow
/// mode stays. Each early window's lines ([`lines::pick`] on its own
/// spectra, the same bars) that are no fundamental, harmonic or ambiguous
/// line of `l` within one of the early window's lobes are added as
/// fundamentals (up to `max_modes` in all).
fn early_lines(
    l: &mut lines::Lines,
    seg: &segment::Segment,
    max_modes: usize,
    plans: &mut FftPlans,
) {
    let n = seg.grid_s.len();
    for frac in EARLY_FRACTIONS {
        let m = n / frac;
        if m < 256 {
            break;
        }
        let part: Vec<Vec<f64>> = seg.grid_channels.iter().map(|c| c[..m].to_vec()).collect();
        let sp = lines::spectra(&part, seg.rate_hz(), plans);
        let dur = m as f64 * seg.dt_s;
        let lp = lines::pick(sp, &seg.names(), dur, None, max_modes, &[]);
        let lobe = 2.0 / dur;
        for p in lp.fundamentals {
            let known = l
                .fundamentals
                .iter()
                .chain(&l.ambiguous)
                .map(|q| q.freq_hz)
                .chain(l.harmonics.iter().map(|h| h.freq_hz))
                .any(|f| (f - p.freq_hz).abs() < lobe);
            if !known && l.fundamentals.len() < max_modes {
                l.fundamentals.push(p);
            }
        }
        l.fundamentals
            .sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    }
}

/// The steady lines of `est` ([`estimator::Estimate::steady`]) taken out
/// of `d.modes` (matched by frequency), the products' combinations
/// renumbered without them (they form none), their damping warnings
/// dropped.
fn split_steady(d: &mut diagnostics::Diagnostics, est: &estimator::Estimate) -> Vec<ModeEstimate> {
    let steady_hz: Vec<f64> = (0..est.modes())
        .filter(|&k| est.steady.get(k).copied().unwrap_or(false))
        .map(|k| est.fit.poles[k].natural_frequency_hz())
        .collect();
    if steady_hz.is_empty() {
        return Vec::new();
    }
    let is_steady = |m: &ModeEstimate| {
        steady_hz
            .iter()
            .any(|f| (m.frequency_hz - f).abs() <= 1e-9 * f.abs().max(1e-300))
    };
    let gone: Vec<usize> = (0..d.modes.len())
        .filter(|&r| is_steady(&d.modes[r]))
        .collect();
    for p in &mut d.products {
        let keep = |v: &[i32]| -> Vec<i32> {
            v.iter()
                .enumerate()
                .filter(|(r, _)| !gone.contains(r))
                .map(|(_, &x)| x)
                .collect()
        };
        let pairs: Vec<u32> = p
            .conjugate_pairs
            .iter()
            .enumerate()
            .filter(|(r, _)| !gone.contains(r))
            .map(|(_, &x)| x)
            .collect();
        let c = products::Combination {
            n: keep(&p.combination),
            pairs,
        };
        p.label = c.label();
        p.combination = c.n;
        p.conjugate_pairs = c.pairs;
    }
    let (steady, modes): (Vec<_>, Vec<_>) = std::mem::take(&mut d.modes)
        .into_iter()
        .partition(|m| is_steady(m));
    d.modes = modes;
    d.warnings.retain(|w| {
        !matches!(w, Warning::NonPositiveDamping { damping_ratio, .. }
            if steady.iter().any(|m| m.damping_ratio == *damping_ratio))
    });
    steady
}

/// The free-decay path's stages 2 to 5 on the segment `seg` (see the
/// module documentation).
fn identify_stages(
    seg: &segment::Segment,
    opts: &ModalOptions,
    plans: &mut FftPlans,
) -> Result<ModalResult, ModalError> {
    let names = seg.names();
    let sp = lines::spectra(&seg.grid_channels, seg.rate_hz(), plans);
    let mut l = lines::pick(
        sp,
        &names,
        seg.duration_s,
        opts.modes,
        opts.max_modes,
        &opts.expected_hz,
    );
    if opts.modes.is_none() {
        early_lines(&mut l, seg, opts.max_modes, plans);
    }
    if l.fundamentals.is_empty() {
        return Err(ModalError::NoLine {
            from_s: seg.from_s,
            to_s: seg.to_s,
        });
    }
    let targets = lines::targets(&l);
    // a long segment whose bands die out at very different times is fitted
    // band by band; else a long segment is fitted decimated to the band of
    // its lines
    let band_lines: Vec<f64> = targets
        .freq_hz
        .iter()
        .chain(&targets.ambiguous_hz)
        .chain(&targets.expected_hz)
        .copied()
        .collect();
    let (est, decimated) = match bands::estimate(seg, &band_lines, opts, plans)? {
        Some(banded) => banded,
        None => decimate::estimate(seg, &l, &targets, opts.estimator)?,
    };
    let mut d = diagnostics::diagnose(seg, &l, &est, opts.modes, plans)?;
    let steady_lines = split_steady(&mut d, &est);
    Ok(ModalResult {
        modes: d.modes,
        method: opts.estimator.describe(&est, names.len()) + &decimated,
        estimator: Estimator::FreeDecay,
        estimator_reason: String::new(),
        segment_s: [seg.from_s, seg.to_s],
        segment_reason: seg.start_reason.clone(),
        products: d.products,
        expected_lines: d.expected_lines,
        steady_lines,
        channels: names,
        offsets: d.offsets,
        residual_to_noise: est
            .fit
            .residual_std
            .iter()
            .zip(&d.noise_std)
            .map(|(r, n)| r / n)
            .collect(),
        residual_std: est.fit.residual_std.clone(),
        noise_std: d.noise_std,
        samples: seg.finite_samples(),
        rate_hz: seg.rate_hz(),
        missing_samples: seg.missing_samples(),
        iterations: est.fit.iterations,
        stabilization: stabilization::diagram(
            &seg.grid_channels,
            seg.dt_s,
            1.5 * est
                .fit
                .component_poles()
                .iter()
                .map(|p| p.natural_frequency_hz())
                .fold(0.0, f64::max),
        ),
        warnings: d.warnings,
    })
}
