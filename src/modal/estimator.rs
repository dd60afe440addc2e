//! Stages 3 and 4 behind one switch: the estimator turns the segment and
//! its target lines into an [`Estimate`]. The stages before (segment,
//! lines) and after (diagnostics) do not depend on how the estimate was
//! made.
//!
//! The free-decay estimator builds its model in steps, each kept only
//! where the record demands it: the modes (matrix-pencil start poles
//! refined by the joint fit), then their products and their frequency
//! drifts ([`super::select`]).

use super::error::ModalError;
use super::fit::{self, Fit, Layout, Obs, Start};
use super::lines::LineTargets;
use super::pencil::Pole;
use super::poles;
use super::products::Combination;
use super::sandwich;
use super::segment::Segment;
use super::select;

/// How the modes are estimated from the segment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Estimator {
    /// Free decay unless the record says otherwise ([`super::identify`]:
    /// the free-decay fit first; output-only when it fails, a mode does not
    /// decay, or its residual stands above the noise while the motion does
    /// not die out). A result never holds `Auto`.
    #[default]
    Auto,
    /// Free decay: matrix-pencil start poles ([`poles::start_poles`])
    /// refined by joint nonlinear least squares of the modes and their
    /// products on the real sample times ([`fit::fit_model`]).
    FreeDecay,
    /// Output-only: covariance-driven stochastic subspace identification
    /// ([`super::ssi`], [`super::output_only`]), for records that are not
    /// free decays (random or hand excitation).
    OutputOnly,
}

/// The estimator's `--method` name ([`Estimator::name`]).
impl std::fmt::Display for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What an estimator found on a segment.
#[derive(Debug, Clone)]
pub(crate) struct Estimate {
    /// The model: the modes' poles (and drifts), the products, offsets,
    /// amplitudes, covariance, residual std per channel.
    pub(crate) fit: Fit,
    /// Per fitted mode (the fit's own poles, `fit.layout.modes` of them):
    /// whether it is an expected line ([`LineTargets::expected_hz`]) rather
    /// than a mode. Expected lines have free poles like modes, but form no
    /// products and no drift.
    pub(crate) expected: Vec<bool>,
    /// Per fitted mode: whether it is a steady line ([`steady_lines`]: no
    /// decay in a record that decays, such as mains hum), fitted so that
    /// the residual is explained but no mode of the structure; it forms no
    /// products and no drift.
    pub(crate) steady: Vec<bool>,
}

impl Estimate {
    /// Damped sinusoids with free poles in the model (the leading
    /// components): the modes and the expected lines.
    pub(crate) fn modes(&self) -> usize {
        self.fit.layout.modes
    }
    /// Whether fitted mode `k` is an expected line.
    pub(crate) fn is_expected(&self, k: usize) -> bool {
        self.expected.get(k).copied().unwrap_or(false)
    }
    /// Expected lines in the model.
    pub(crate) fn expected_count(&self) -> usize {
        self.expected.iter().filter(|e| **e).count()
    }
    /// Products in the model (the trailing components).
    pub(crate) fn products(&self) -> &[Combination] {
        &self.fit.layout.products
    }
}

impl Estimator {
    /// The free-decay estimate of the modes of `seg` at the lines `targets`.
    pub(crate) fn estimate(
        &self,
        seg: &Segment,
        targets: &LineTargets,
    ) -> Result<Estimate, ModalError> {
        free_decay(seg, targets)
    }

    /// The name used by `--method` and in the JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Estimator::Auto => "auto",
            Estimator::FreeDecay => "free-decay",
            Estimator::OutputOnly => "output-only",
        }
    }

    /// One line for the free-decay result's `method`.
    pub(crate) fn describe(&self, est: &Estimate, channels: usize) -> String {
        let drifting = est.fit.layout.drift_count();
        let expected = est.expected_count();
        format!(
            "free decay: matrix pencil start + joint nonlinear least squares ({} damped sinusoids{}{}{}, shared poles, per-channel amplitude/phase/offset, {} channels)",
            est.modes() - expected,
            if expected == 0 {
                String::new()
            } else {
                format!(" + {expected} expected line(s) with free poles")
            },
            if est.products().is_empty() {
                String::new()
            } else {
                format!(
                    " + {} product line(s) with poles tied to the modes'",
                    est.products().len()
                )
            },
            if drifting > 0 {
                format!(", frequency drift with amplitude fitted for {drifting} mode(s)")
            } else {
                String::new()
            },
            channels
        )
    }
}

/// The free-decay estimator: start poles, the modes' joint fit and its
/// products and drifts ([`modes_then_products`]); then, where a mode of
/// that full model is a product of the others ([`product_mode`]: the
/// modes-only fit, without the products and drifts a nonlinear record
/// holds, misplaces a product line's pole too far for the test there),
/// the same again without it, up to [`MAX_PRODUCT_REBUILDS`] times, so
/// that its line enters as a product, its pole tied to its parents'.
fn free_decay(seg: &Segment, targets: &LineTargets) -> Result<Estimate, ModalError> {
    let lines_hz: Vec<f64> = targets
        .freq_hz
        .iter()
        .chain(&targets.ambiguous_hz)
        .copied()
        .collect();
    let mut start = poles::start_poles(&seg.grid_channels, seg.dt_s, &lines_hz, seg.lobe_hz());
    let chans = seg.channels();
    let np = Layout::new(start.len(), chans.len()).len();
    let finite = seg.finite_samples();
    if finite < np + 10 {
        return Err(ModalError::TooFewSamplesForParameters {
            samples: finite,
            params: np,
        });
    }
    let obs = Obs::new(&seg.record.time_s, &chans, seg.from_s);
    let fit_poles = |poles: &[Pole]| {
        fit::fit_model(
            &obs,
            &Layout::new(poles.len(), chans.len()),
            &Start {
                poles: poles.to_vec(),
                drift_rad_s: Vec::new(),
            },
            seg.from_s,
        )
    };
    let mut rebuilds = 0;
    loop {
        let est = modes_then_products(&obs, &start, &lines_hz, targets, seg, &fit_poles)?;
        let Some(k) = product_mode(&est).filter(|_| rebuilds < MAX_PRODUCT_REBUILDS) else {
            return Ok(est);
        };
        rebuilds += 1;
        start = (0..est.modes())
            .filter(|&i| i != k && !est.is_expected(i))
            .map(|i| est.fit.poles[i])
            .collect();
    }
}

/// At most this many times the free-decay model is rebuilt without a mode
/// that its full model shows to be a product (the free-decay estimator).
pub(crate) const MAX_PRODUCT_REBUILDS: usize = 2;

/// The weakest mode of `est` (neither an expected nor a steady line) that
/// is a product of the other such modes ([`product_of_others`], on the
/// full model's poles and covariance), if one is.
fn product_mode(est: &Estimate) -> Option<usize> {
    let f = &est.fit;
    let tied: Vec<bool> = (0..est.modes())
        .map(|k| !est.is_expected(k) && !est.steady.get(k).copied().unwrap_or(false))
        .collect();
    if tied.iter().filter(|&&t| t).count() < 2 {
        return None;
    }
    let energy = |k: usize| mode_energy(f, k);
    let mut by_energy: Vec<usize> = (0..est.modes()).filter(|&k| tied[k]).collect();
    by_energy.sort_by(|&a, &b| energy(a).total_cmp(&energy(b)));
    by_energy
        .into_iter()
        .find(|&k| product_of_others(f, k, &tied).is_some())
}

/// The modes' fit from `start` (a refit when two components landed on
/// one line: a drifting frequency, the stronger is kept), its physical
/// modes ([`physical_modes`]), the expected lines fitted after the modes
/// ([`with_expected`]), each with a free pole, the steady lines marked
/// ([`steady_lines`]), then the products and the drifts the record
/// demands of the other modes ([`select`]), each step kept only where the
/// modes stay on their lines ([`kept_in_place`]).
fn modes_then_products(
    obs: &Obs,
    start: &[Pole],
    lines_hz: &[f64],
    targets: &LineTargets,
    seg: &Segment,
    fit_poles: &dyn Fn(&[Pole]) -> Result<Fit, super::NumericalFailure>,
) -> Result<Estimate, ModalError> {
    let in_segment = |source| ModalError::Fit {
        from_s: seg.from_s,
        to_s: seg.to_s,
        source,
    };
    let fitted = fit_poles(start).map_err(in_segment)?;
    let modes_fit = match merged(&fitted, 1.0 / seg.duration_s) {
        Some(keep) => {
            let st: Vec<Pole> = keep.iter().map(|&k| fitted.poles[k]).collect();
            fit_poles(&st).map_err(in_segment)?
        }
        None => fitted,
    };
    let modes_fit = physical_modes(modes_fit, lines_hz, seg, fit_poles).map_err(in_segment)?;
    let (modes_fit, expected) = with_expected(obs, modes_fit, &targets.expected_hz, seg, fit_poles);
    let steady = steady_lines(&modes_fit, &expected, seg);
    let tied: Vec<bool> = expected
        .iter()
        .zip(&steady)
        .map(|(e, s)| !e && !s)
        .collect();
    let with_products = kept_in_place(
        select::add_products(obs, modes_fit.clone(), seg, &tied),
        modes_fit,
        seg,
    );
    let with_drift = kept_in_place(
        select::add_drift(obs, with_products.clone(), seg, &tied),
        with_products,
        seg,
    );
    Ok(Estimate {
        fit: with_drift,
        expected,
        steady,
    })
}

/// `grown` (a model with products or drifts added to `base`) where every
/// mode stayed on its line: its natural frequency within one lobe (1 / T)
/// of `base`'s and its damping ratio at most [`MAX_DAMPING`]; else `base`.
/// Products explain lines beside the modes; a step that moves a mode off
/// its line (the cantilever's 117 Hz mode to 92 Hz with damping 0.53 once
/// 16 products were in) trades the mode for them, and is not taken.
fn kept_in_place(grown: Fit, base: Fit, seg: &Segment) -> Fit {
    let lobe_hz = 1.0 / seg.duration_s;
    let in_place = grown.modes() == base.modes()
        && grown.poles.iter().zip(&base.poles).all(|(g, b)| {
            (g.natural_frequency_hz() - b.natural_frequency_hz()).abs() <= lobe_hz
                && g.damping_ratio() <= MAX_DAMPING
        });
    if in_place {
        grown
    } else {
        base
    }
}

/// An expected line is kept in the model when the chi-square of its
/// coefficients over all channels (white residuals,
/// [`select::component_chi2`]), divided by the residual's power near it
/// over its mean ([`sandwich::power_ratio`], floored at
/// [`select::MIN_COLOUR`], as a product's score is), exceeds the
/// 1 - `EXPECTED_FALSE_ALARM` quantile of its degrees of freedom: the
/// spectrum only located it ([`super::lines::pick`]), the fit
/// decides. Smaller than [`select::PRODUCT_FALSE_ALARM`] because the line's
/// pole is free over its search window (some 8 independent bins).
pub const EXPECTED_FALSE_ALARM: f64 = 1e-4;

/// An expected line within [`select::MIN_SEPARATION_LOBES`] / T of a
/// combination of the modes up to this order (2 f1, f1 + f2, 3 f1, 2 f2 -
/// f1, ..) is not kept: the line is taken for that product (the products
/// step fits it, its pole tied to the modes'). Higher orders are left out:
/// they are weak, and their many lines would bar a good part of the band.
pub(crate) const EXPECTED_PRODUCT_ORDER: u32 = 3;

/// What an expected line at `hz` cannot be told apart from.
#[derive(Debug, Clone, PartialEq)]
pub enum Masker {
    /// The zero-based mode within 1 / T of it.
    Mode(usize),
    /// The combination of the modes (order 2 to [`EXPECTED_PRODUCT_ORDER`])
    /// within [`select::MIN_SEPARATION_LOBES`] / T of it.
    Product(super::products::Combination),
}

impl Masker {
    /// "mode 2" or "the product f1 + f2" (one-based).
    pub(crate) fn describe(&self) -> String {
        match self {
            Masker::Mode(i) => format!("mode {}", i + 1),
            Masker::Product(c) => format!("the product {}", c.label()),
        }
    }
}

/// Whether a line at `hz` (Hz) would sit on a mode (within 1 / T of one
/// of `mode_poles`' damped frequencies) or on a low-order product of
/// `product_poles` (within [`select::MIN_SEPARATION_LOBES`] / T), over a
/// segment of `duration_s`: there the fit cannot tell it apart, and an
/// expected line is not kept ([`EXPECTED_PRODUCT_ORDER`]). The first found,
/// modes before products.
pub fn expected_line_masker(
    hz: f64,
    mode_poles: &[Pole],
    product_poles: &[Pole],
    duration_s: f64,
) -> Option<Masker> {
    if let Some(i) = mode_poles
        .iter()
        .position(|p| (p.omega_rad_s / std::f64::consts::TAU - hz).abs() < 1.0 / duration_s)
    {
        return Some(Masker::Mode(i));
    }
    let sep_hz = select::MIN_SEPARATION_LOBES / duration_s;
    (2..=EXPECTED_PRODUCT_ORDER)
        .flat_map(|o| super::products::of_order(o, product_poles))
        .filter(|c| !c.is_dc())
        .find(|c| (c.omega_rad_s(product_poles).abs() / std::f64::consts::TAU - hz).abs() < sep_hz)
        .map(Masker::Product)
}

/// The modes' fit `modes` with the expected lines (started at the spectral
/// peaks `peaks_hz`, [`poles::start_poles`]) fitted jointly with them,
/// those the record does not demand ([`EXPECTED_FALSE_ALARM`]), whose pole
/// left its search window, sits within 1 / T of a mode or near a product
/// of them ([`EXPECTED_PRODUCT_ORDER`]), or does not decay taken out and the rest refitted by `fit_poles`; and per fitted mode
/// whether it is an expected line. Where none is kept (or a fit fails),
/// `modes` itself is returned: the result is then the blind one.
fn with_expected(
    obs: &Obs,
    modes: Fit,
    peaks_hz: &[f64],
    seg: &Segment,
    fit_poles: &dyn Fn(&[Pole]) -> Result<Fit, super::NumericalFailure>,
) -> (Fit, Vec<bool>) {
    let n = modes.modes();
    if peaks_hz.is_empty() {
        return (modes, vec![false; n]);
    }
    let extra = poles::start_poles(&seg.grid_channels, seg.dt_s, peaks_hz, seg.lobe_hz());
    let all: Vec<Pole> = modes.poles.iter().copied().chain(extra).collect();
    let Ok(joint) = fit_poles(&all) else {
        return (modes, vec![false; n]);
    };
    let mut plans = super::spectrum::FftPlans::new();
    let window_hz = super::lines::EXPECTED_WINDOW_LOBES * seg.lobe_hz();
    let hz: Vec<f64> = joint
        .poles
        .iter()
        .map(|p| p.omega_rad_s / std::f64::consts::TAU)
        .collect();
    let keep: Vec<bool> = (0..joint.modes())
        .map(|k| {
            if k < n {
                return true;
            }
            let colour = sandwich::power_ratio(seg, obs, &joint, &[hz[k]], &mut plans)
                .first()
                .copied()
                .unwrap_or(1.0)
                .max(select::MIN_COLOUR);
            let stat = select::component_chi2(&joint, k) / colour;
            let dof = joint.layout.coeff_indices(k).len();
            // a line on a mode, or at a low-order combination of the modes
            // (theirs: the products step fits it with its pole tied to
            // theirs), is not an expected line
            stat > select::chi2_quantile(dof, EXPECTED_FALSE_ALARM)
                && joint.poles[k].decay_per_s > 0.0
                && peaks_hz.iter().any(|p| (p - hz[k]).abs() <= window_hz)
                && expected_line_masker(hz[k], &joint.poles[..n], &modes.poles, seg.duration_s)
                    .is_none()
        })
        .collect();
    let kept = keep[n..].iter().filter(|&&k| k).count();
    let flags = |count: usize| -> Vec<bool> { (0..n + count).map(|k| k >= n).collect() };
    if kept == 0 {
        return (modes, vec![false; n]);
    }
    if keep.iter().all(|&k| k) {
        return (joint, flags(kept));
    }
    let poles: Vec<Pole> = (0..joint.modes())
        .filter(|&k| keep[k])
        .map(|k| joint.poles[k])
        .collect();
    match fit_poles(&poles) {
        Ok(refit) => (refit, flags(kept)),
        Err(_) => (modes, vec![false; n]),
    }
}

/// A line whose decay rate is within this many sigma of zero (or below
/// zero) does not decay ([`steady_lines`]).
pub(crate) const STEADY_Z: f64 = 3.0;

/// Per mode of `f` (`expected` marks the expected lines, never steady):
/// whether it is a steady line: its decay within [`STEADY_Z`] sigma of
/// zero, or below, and its amplitude (over the residual, all channels)
/// below the strongest decaying mode's, while the segment as a whole decays
/// ([`super::decay_nepers`] at least [`super::NO_DECAY_NEPERS`]) and some
/// mode does decay. In a free decay such a line is driven, not free: the
/// 120 Hz of the mains (twice 60 Hz) in an accelerometer's record, a
/// machine's rotation. In a record that does not decay every line is
/// steady, and nothing is marked (the record is no free decay,
/// [`super::identify`]).
fn steady_lines(f: &Fit, expected: &[bool], seg: &Segment) -> Vec<bool> {
    let l = &f.layout;
    let flags: Vec<bool> = (0..f.modes())
        .map(|k| {
            let sd = f.covariance[(l.decay(k), l.decay(k))].max(0.0).sqrt();
            !expected.get(k).copied().unwrap_or(false) && f.poles[k].decay_per_s <= STEADY_Z * sd
        })
        .collect();
    let energy = |k: usize| mode_energy(f, k);
    let strongest_decaying = (0..f.modes())
        .filter(|&k| !flags[k] && !expected.get(k).copied().unwrap_or(false))
        .map(energy)
        .fold(0.0, f64::max);
    // a line that does not decay and carries more than the strongest
    // decaying mode is the record's main motion, not hum beside a decay
    let beside = (0..f.modes())
        .filter(|&k| flags[k])
        .all(|k| energy(k) < strongest_decaying);
    if !beside || super::decay_nepers(&seg.grid_channels) < super::NO_DECAY_NEPERS {
        return vec![false; f.modes()];
    }
    flags
}

/// A fitted pole with a damping ratio above this is no mode (a noise pole,
/// a transient, the fit's wide pole over a missed part of the record).
pub(crate) const MAX_DAMPING: f64 = 0.2;

/// A mode's pole and a combination of the other modes' agree when both
/// their damped frequencies and their decays are within this many sigma
/// (the fit's white covariance, the parents' combined as independent)
/// plus the model error [`PRODUCT_MODEL_ERROR`]: then the line is a
/// product of theirs, not a mode.
pub(crate) const PRODUCT_Z: f64 = 5.0;

/// The model error of a product's pole, as a fraction of the
/// combination's decay rate (sum_i (|n_i| + 2 pairs_i) a_i, 1/s), allowed
/// on top of [`PRODUCT_Z`] sigma in both its damped frequency (rad/s)
/// and its decay. A product line of a structure whose damping and
/// frequency depend on the amplitude does not ring at exactly the
/// combination of its parents' fitted poles: each fitted pole is an
/// average over a decay along which the pole moves, and the product
/// (its envelope a power of its parents') weighs the early,
/// large-amplitude part more than they do. The statistical sigma holds no
/// such error, and on a noise-free record it is near zero. Measured on
/// the noise-free nonlinear twins of `examples/modal_coverage.rs` (seeds
/// 5023 and 5047, where 2 f1 was a mode): in the full model (products and
/// drifts fitted) the 2 f1 line is off 2 f1 by 3.6 % of the
/// combination's decay in decay and about 3 % in frequency, and this
/// allowance is several times that; in the modes-only fit, where the
/// products and drifts are not yet there, product lines' poles are off by
/// up to 30 % (f2 - f1) and more (2 f1: 87 %), so that first check may
/// miss one, and the full model's (`product_mode`) then finds it. A
/// linear structure's own-decay line at a combination frequency is far
/// beyond it (`tests/modal_real.rs`' twin: its decay 84 % off the
/// combination's).
pub(crate) const PRODUCT_MODEL_ERROR: f64 = 0.25;

/// The modes of `f` that are physical, refitted by `fit_poles` when any
/// is dropped: not one whose damping ratio exceeds [`MAX_DAMPING`], whose
/// pole left every spectral line of `lines_hz` (by more than a main lobe or
/// 2 % of its frequency: no line under it), or whose pole is a product of
/// the others ([`product_of_others`]: its line then enters as a product
/// in the products step, its pole tied to theirs). The weakest such mode
/// goes first, and the rest are judged again without it. Where every mode
/// would go, `f` stands.
fn physical_modes(
    f: Fit,
    lines_hz: &[f64],
    seg: &Segment,
    fit_poles: &dyn Fn(&[Pole]) -> Result<Fit, super::NumericalFailure>,
) -> Result<Fit, super::NumericalFailure> {
    let n = f.modes();
    let energy = |k: usize| mode_energy(&f, k);
    let on_a_line = |p: &Pole| {
        let hz = p.natural_frequency_hz();
        lines_hz
            .iter()
            .any(|g| (g - hz).abs() <= seg.lobe_hz().max(0.02 * g))
    };
    let mut keep: Vec<bool> = f
        .poles
        .iter()
        .map(|p| p.damping_ratio() <= MAX_DAMPING && on_a_line(p))
        .collect();
    let mut by_energy: Vec<usize> = (0..n).collect();
    by_energy.sort_by(|&a, &b| energy(a).total_cmp(&energy(b)));
    for &k in &by_energy {
        if keep[k] && product_of_others(&f, k, &keep).is_some() {
            keep[k] = false;
        }
    }
    if keep.iter().all(|&k| k) || !keep.iter().any(|&k| k) {
        return Ok(f);
    }
    let poles: Vec<Pole> = (0..n).filter(|&k| keep[k]).map(|k| f.poles[k]).collect();
    fit_poles(&poles)
}

/// Mode `k`'s squared amplitude at the segment start over the residual
/// variance, summed over the channels of `f`.
fn mode_energy(f: &Fit, k: usize) -> f64 {
    f.coeffs
        .iter()
        .zip(&f.residual_std)
        .map(|(c, s)| (c[k].0.powi(2) + c[k].1.powi(2)) / s.max(1e-300).powi(2))
        .sum()
}

/// The combination (order 2 or 3) of the modes `among` marks, other than
/// `k`, whose damped frequency and decay both agree with mode `k`'s
/// within [`PRODUCT_Z`] sigma plus [`PRODUCT_MODEL_ERROR`], and each of
/// whose parents is stronger than mode `k` ([`mode_energy`]), if one
/// does. A product line's amplitude is its parents' amplitudes
/// multiplied by the structure's nonlinear coefficient (c A_i A_j for
/// order 2), and the expansion that the products stand for holds only
/// where that coefficient times an amplitude is small (c A_i << 1), so a
/// product is weaker than each of its parents. A line stronger than one
/// of them is a mode whatever its pole: in a linear record three modes
/// with f3 = f1 + f2 also have f2 = f3 - f1, and f2's decay may sit near
/// that combination's (`tests/modal_real.rs`, 1.90 /s against 1.78 /s,
/// within [`PRODUCT_MODEL_ERROR`]) while f2 is stronger than f3.
pub(crate) fn product_of_others(f: &Fit, k: usize, among: &[bool]) -> Option<Combination> {
    let others: Vec<usize> = (0..f.modes()).filter(|&i| i != k && among[i]).collect();
    if others.is_empty() {
        return None;
    }
    let poles: Vec<Pole> = others.iter().map(|&i| f.poles[i]).collect();
    let var = |i: usize| f.covariance[(i, i)].max(0.0);
    let l = &f.layout;
    let p = f.poles[k];
    let order = if others.len() <= 4 { 3 } else { 2 };
    (2..=order)
        .flat_map(|o| super::products::of_order(o, &poles))
        .filter(|c| !c.is_dc())
        .filter(|c| {
            others
                .iter()
                .enumerate()
                .all(|(j, &i)| c.decay_weight(j) == 0.0 || mode_energy(f, i) > mode_energy(f, k))
        })
        .find(|c| {
            let (mut vw, mut va) = (var(l.omega(k)), var(l.decay(k)));
            for (j, &i) in others.iter().enumerate() {
                let w = c.decay_weight(j).powi(2);
                vw += w * var(l.omega(i));
                va += w * var(l.decay(i));
            }
            let cp = c.pole(&poles);
            let model_error = PRODUCT_MODEL_ERROR * cp.decay_per_s.abs();
            (cp.omega_rad_s - p.omega_rad_s).abs() <= PRODUCT_Z * vw.sqrt() + model_error
                && (cp.decay_per_s - p.decay_per_s).abs() <= PRODUCT_Z * va.sqrt() + model_error
        })
}

/// If two fitted modes sit within `min_sep_hz` of each other, the indices
/// of the modes to keep (the stronger of each close pair).
fn merged(f: &Fit, min_sep_hz: f64) -> Option<Vec<usize>> {
    let n = f.modes();
    let energy = |k: usize| mode_energy(f, k);
    let hz: Vec<f64> = f.poles.iter().map(|p| p.natural_frequency_hz()).collect();
    let mut drop = vec![false; n];
    for i in 0..n {
        for j in i + 1..n {
            if !drop[i] && !drop[j] && (hz[i] - hz[j]).abs() < min_sep_hz {
                if energy(i) >= energy(j) {
                    drop[j] = true;
                } else {
                    drop[i] = true;
                }
            }
        }
    }
    if drop.iter().any(|&d| d) && drop.iter().any(|&d| !d) {
        Some((0..n).filter(|&k| !drop[k]).collect())
    } else {
        None
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn an_expected_line_on_a_mode_or_a_low_order_product_is_masked() {
        let p = [Pole::from_modal(0.6, 0.004), Pole::from_modal(2.26, 0.003)];
        let t = 8.0;
        // within 1 / T of mode 2's damped frequency
        let f2 = p[1].omega_rad_s / std::f64::consts::TAU;
        assert_eq!(
            expected_line_masker(f2 - 0.1, &p, &p, t),
            Some(Masker::Mode(1))
        );
        assert_eq!(expected_line_masker(f2 - 0.13, &p, &p, t), None);
        // f1 + f2 (order 2) and 2 f2 - f1 (order 3), within 0.7 / T
        let f1 = p[0].omega_rad_s / std::f64::consts::TAU;
        let m = expected_line_masker(f1 + f2 + 0.08, &p, &p, t).unwrap();
        assert_eq!(m, Masker::Product(Combination::new(vec![1, 1])));
        assert_eq!(m.describe(), "the product f1 + f2");
        let m = expected_line_masker(2.0 * f2 - f1 - 0.05, &p, &p, t).unwrap();
        assert_eq!(m, Masker::Product(Combination::new(vec![-1, 2])));
        // order 4 (4 f1 = 2.4 Hz, clear of mode 2 by more than 1 / T) is not a masker
        assert_eq!(expected_line_masker(4.0 * f1, &p, &p, t), None);
        assert_eq!(Masker::Mode(1).describe(), "mode 2");
    }
}
