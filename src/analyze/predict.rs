//! The model's side of the comparison: which of its modes the recording
//! can show (those below the Nyquist frequency of the frame rate), the
//! modes at the rest posture, and their frequencies at the measured
//! amplitudes ([`crate::model::backbone`]), as the fit over the analysed
//! segment sees them.

use crate::error::Result;
use crate::modal::estimator::expected_line_masker;
use crate::modal::pencil::Pole;
use crate::modal::ModalResult;
use crate::model::arm::Arm;
use crate::model::backbone::{backbone, Backbone, DecayingAmplitude};
use crate::model::modes::modal_model;
use crate::report::compare::{pair_modes, MeasuredMode, PredictedMode};
use crate::report::{MeasuredAlias, UnobservableMode};
use crate::warning::Warning;
use rustfft::num_complex::Complex64;
use std::f64::consts::TAU;

/// Scale `v` to a largest magnitude of 1 (the sign of the largest kept).
pub(crate) fn normalise(v: Vec<f64>) -> Vec<f64> {
    let big = v
        .iter()
        .copied()
        .fold(0.0_f64, |b, x| if x.abs() > b.abs() { x } else { b });
    if big == 0.0 || !big.is_finite() {
        return v;
    }
    v.into_iter().map(|x| x / big).collect()
}

/// Real shape from the modal stage's complex shape: the component along the
/// reference channel's phase, scaled to a largest magnitude of 1.
fn real_shape(shape: &[[f64; 2]]) -> Vec<f64> {
    let v: Vec<f64> = shape
        .iter()
        .map(|c| c[0].signum() * c[0].hypot(c[1]))
        .collect();
    normalise(v)
}

/// The measured modes as the comparison takes them.
pub(crate) fn measured_modes(modal: &ModalResult) -> Vec<MeasuredMode> {
    modal
        .modes
        .iter()
        .map(|m| MeasuredMode {
            frequency_hz: m.frequency_hz,
            frequency_std_hz: m.frequency_std_hz,
            damping_ratio: m.damping_ratio,
            damping_ratio_std: m.damping_ratio_std,
            shape: real_shape(&m.shape),
        })
        .collect()
}

/// The model's small-amplitude modes at `posture_rad`, shapes scaled like
/// the measured ones. The frequency is the damped arm's natural frequency
/// |lambda| / 2 pi ([`crate::model::modes::Mode::pole_natural_frequency_hz`]),
/// which a fit of the free decay measures; the undamped one differs from it
/// at second order in the (non-proportional) joint damping.
pub(crate) fn predict(arm: &Arm, posture_rad: &[f64]) -> Result<Vec<PredictedMode>> {
    let model = modal_model(arm, posture_rad)?;
    Ok(model
        .modes
        .iter()
        .map(|m| PredictedMode {
            frequency_hz: m.pole_natural_frequency_hz,
            linear_frequency_hz: m.pole_natural_frequency_hz,
            damping_ratio: m.damping_ratio,
            shape: normalise(m.shape.clone()),
        })
        .collect())
}

/// 1 / the median positive sample interval.
pub(crate) fn sample_rate_hz(times_s: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = times_s
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0 && d.is_finite())
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(1.0 / d[d.len() / 2])
}

/// Which of the model's modes (in frequency order) lie below the Nyquist
/// frequency of `rate_hz`.
pub(crate) fn observable(modes: &[PredictedMode], rate_hz: f64) -> Vec<bool> {
    modes
        .iter()
        .map(|m| m.linear_frequency_hz < 0.5 * rate_hz)
        .collect()
}

/// How many of the model's modes at `posture_rad` lie below the Nyquist
/// frequency of `rate_hz`: the modes a record at that rate can show, and so
/// the number `analyze` identifies.
pub(crate) fn observable_count(arm: &Arm, posture_rad: &[f64], rate_hz: f64) -> Result<usize> {
    let modes = predict(arm, posture_rad)?;
    Ok(observable(&modes, rate_hz).iter().filter(|o| **o).count())
}

/// The model's modes against the measured ones.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// Every model mode, in frequency order; `frequency_hz` at the measured
    /// amplitude where the mode was measured (else at its own small
    /// amplitude).
    pub modes: Vec<PredictedMode>,
    /// Which of `modes` the frame rate can show.
    pub(crate) observable: Vec<bool>,
    /// (measured mode, model mode) pairs, observable model modes only.
    pub pairs: Vec<(usize, usize)>,
    /// Every model mode's amplitude history over the segment (zero for
    /// modes not measured).
    pub amplitudes: Vec<DecayingAmplitude>,
    /// The model's amplitude dependence at the posture (each mode's
    /// frequency shift, the internal resonances near it).
    pub backbone: Backbone,
}

impl Prediction {}

/// The joint-space complex amplitude (rad) of measured mode `m` at the
/// segment start.
pub(crate) fn joint_amplitude(modal: &ModalResult, m: usize) -> Vec<Complex64> {
    let me = &modal.modes[m];
    me.shape_complex()
        .into_iter()
        .map(|z| z * me.amplitude)
        .collect()
}

/// The model at `posture_rad` (the rest posture) against the modal fit:
/// pair the measured modes with the observable model modes (below the
/// Nyquist frequency of `rate_hz`), take each measured mode's modal
/// amplitude and decay, and predict every frequency at those amplitudes as
/// a damped-sinusoid fit over the segment sees it (a mode fitted with a
/// frequency drift: at its reference time).
pub fn predict_at_amplitude(
    arm: &Arm,
    posture_rad: &[f64],
    modal: &ModalResult,
    rate_hz: f64,
) -> Result<Prediction> {
    let n = arm.dof();
    let mut modes = predict(arm, posture_rad)?;
    let bb = backbone(arm, posture_rad)?;
    let obs = observable(&modes, rate_hz);
    let index: Vec<usize> = (0..n).filter(|&j| obs[j]).collect();
    let seen: Vec<PredictedMode> = index.iter().map(|&j| modes[j].clone()).collect();
    let pairs: Vec<(usize, usize)> = pair_modes(&measured_modes(modal), &seen)
        .into_iter()
        .map(|(m, p)| (m, index[p]))
        .collect();
    let joints = modal.channels.len() == n;
    let mut amplitudes = vec![
        DecayingAmplitude {
            modal_amplitude: 0.0,
            decay_per_s: 0.0,
        };
        n
    ];
    let mut fit_decay: Vec<f64> = modes
        .iter()
        .map(|m| m.damping_ratio * TAU * m.linear_frequency_hz)
        .collect();
    for &(m, j) in &pairs {
        let decay = modal.modes[m].decay_per_s;
        fit_decay[j] = decay;
        if joints {
            amplitudes[j] = DecayingAmplitude {
                modal_amplitude: bb.modal_amplitude(j, &joint_amplitude(modal, m)),
                decay_per_s: decay,
            };
        }
    }
    let duration_s = modal.segment_s[1] - modal.segment_s[0];
    // a mode whose drift was fitted reports its frequency at its reference
    // time (the segment's middle): its own shift there, the other modes'
    // as the drift model's regression sees them (not the share of the
    // shift a constant-frequency fit sees)
    let mut drift_at_s: Vec<Option<f64>> = vec![None; n];
    for &(m, j) in &pairs {
        let me = &modal.modes[m];
        if me.drift.is_some() {
            drift_at_s[j] = Some(me.reference_time_s - modal.segment_s[0]);
        }
    }
    for (j, m) in modes.iter_mut().enumerate() {
        let shift = match drift_at_s[j] {
            Some(at_s) => {
                bb.drift_fitted_omega_rad_s(j, &amplitudes, fit_decay[j], duration_s, at_s)
            }
            None => bb.fitted_omega_rad_s(j, &amplitudes, fit_decay[j], duration_s),
        } - bb.pole_omega_rad_s[j];
        if shift.is_finite() {
            m.frequency_hz = m.linear_frequency_hz + shift / TAU;
        }
    }
    Ok(Prediction {
        modes,
        observable: obs,
        pairs,
        amplitudes,
        backbone: bb,
    })
}

/// The std (Hz) of every model mode's predicted frequency
/// ([`predict_at_amplitude`]) from the error of the posture it is made at,
/// covariance `posture_cov_rad2` (rad², [`super::posture`]): J Σ Jᵀ, J the
/// central-difference derivative over the posture.
pub(crate) fn predicted_std_hz(
    arm: &Arm,
    posture_rad: &[f64],
    modal: &ModalResult,
    rate_hz: f64,
    posture_cov_rad2: &nalgebra::DMatrix<f64>,
) -> Result<Vec<f64>> {
    let n = posture_rad.len();
    let h = crate::model::update::POSTURE_STEP_RAD;
    let mut jac: Vec<Vec<f64>> = Vec::with_capacity(n);
    for i in 0..n {
        let at = |s: f64| -> Result<Vec<f64>> {
            let mut q = posture_rad.to_vec();
            q[i] += s;
            Ok(predict_at_amplitude(arm, &q, modal, rate_hz)?
                .modes
                .iter()
                .map(|m| m.frequency_hz)
                .collect())
        };
        let (up, down) = (at(h)?, at(-h)?);
        jac.push(
            up.iter()
                .zip(&down)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect(),
        );
    }
    let modes = jac.first().map_or(0, |c| c.len());
    Ok((0..modes)
        .map(|j| {
            let mut v = 0.0;
            for a in 0..n {
                for b in 0..n {
                    v += jac[a][j] * posture_cov_rad2[(a, b)] * jac[b][j];
                }
            }
            v.max(0.0).sqrt()
        })
        .collect())
}

/// Where a frequency `freq_hz` lands when sampled at `rate_hz`: |f - k fs|
/// folded into [0, fs / 2].
pub(crate) fn alias_hz(freq_hz: f64, rate_hz: f64) -> f64 {
    let r = freq_hz.rem_euclid(rate_hz);
    r.min(rate_hz - r)
}

/// The model's modes at `posture_rad` above the Nyquist frequency of
/// `rate_hz`: (zero-based mode, its alias in Hz), in frequency order.
/// `analyze` hands the aliases to the modal stage as expected lines.
pub(crate) fn unobservable_aliases(
    arm: &Arm,
    posture_rad: &[f64],
    rate_hz: f64,
) -> Result<Vec<(usize, f64)>> {
    let modes = predict(arm, posture_rad)?;
    let obs = observable(&modes, rate_hz);
    Ok(modes
        .iter()
        .zip(obs)
        .enumerate()
        .filter(|(_, (_, o))| !o)
        .map(|(j, (m, _))| (j, alias_hz(m.linear_frequency_hz, rate_hz)))
        .collect())
}

/// The mode (model natural frequency `model_hz`, damping ratio
/// `model_damping`) that the fitted alias line `line` implies at `rate_hz`
/// (see [`MeasuredAlias`]).
pub(crate) fn implied_by_alias(
    line: &crate::modal::ExpectedLine,
    model_hz: f64,
    model_damping: f64,
    rate_hz: f64,
) -> MeasuredAlias {
    let m = &line.line;
    let fa = m.damped_frequency_hz;
    let sigma = m.decay_per_s;
    let model_damped_hz = model_hz * (1.0 - model_damping.clamp(0.0, 1.0).powi(2)).sqrt();
    let k0 = (model_damped_hz / rate_hz).round() as i64;
    let (k, sign, fd) = (k0 - 1..=k0 + 1)
        .flat_map(|k| {
            [
                (k, 1, k as f64 * rate_hz + fa),
                (k, -1, k as f64 * rate_hz - fa),
            ]
        })
        .filter(|b| b.2 > 0.0)
        .min_by(|a, b| {
            (a.2 - model_damped_hz)
                .abs()
                .total_cmp(&(b.2 - model_damped_hz).abs())
        })
        .unwrap_or((0, 1, fa));
    let sigma_hz = sigma / TAU;
    let implied_hz = fd.hypot(sigma_hz);
    let sigma_std = TAU * m.frequency_hz * m.damping_ratio_std;
    let implied_std_hz = m.frequency_std_hz;
    MeasuredAlias {
        alias_hz: m.frequency_hz,
        alias_std_hz: m.frequency_std_hz,
        alias_damped_hz: fa,
        decay_per_s: sigma,
        implied_hz,
        implied_std_hz,
        alias_order: k,
        alias_sign: sign,
        damping_ratio: sigma_hz / implied_hz,
        damping_ratio_std: sigma_std / (TAU * implied_hz),
        error_sigma: (implied_hz - model_hz) / implied_std_hz,
        amplitude: m.amplitude,
        reference_channel: m.reference_channel.clone(),
        peak_to_floor: line.peak_to_floor,
        chi2: line.chi2,
        chi2_bar: line.chi2_bar,
    }
}

/// The model modes above the Nyquist frequency; with `seen`, the lines the
/// modal stage found at their aliases ((zero-based model mode, the expected
/// frequency handed to it) and the modal result), each mode's alias
/// measured where one was found.
pub(crate) fn unobservable(
    p: &Prediction,
    rate_hz: f64,
    seen: Option<(&[(usize, f64)], &ModalResult)>,
) -> Vec<UnobservableMode> {
    p.modes
        .iter()
        .zip(&p.observable)
        .enumerate()
        .filter(|(_, (_, &o))| !o)
        .map(|(j, (m, _))| {
            let alias = seen.and_then(|(asked, modal)| {
                let hz = asked.iter().find(|a| a.0 == j)?.1;
                let line = modal.expected_lines.iter().find(|e| e.expected_hz == hz)?;
                Some(implied_by_alias(
                    line,
                    m.linear_frequency_hz,
                    m.damping_ratio,
                    rate_hz,
                ))
            });
            let predicted_alias_hz = alias_hz(m.linear_frequency_hz, rate_hz);
            let alias_masked_by = match (&alias, seen) {
                (None, Some((_, modal))) => alias_masker(modal, predicted_alias_hz),
                _ => None,
            };
            UnobservableMode {
                mode: j + 1,
                predicted_hz: m.linear_frequency_hz,
                predicted_damping_ratio: m.damping_ratio,
                rate_hz,
                rate_needed_hz: 2.0 * m.linear_frequency_hz,
                predicted_alias_hz,
                alias,
                alias_masked_by,
            }
        })
        .collect()
}

/// What the modal stage's modes put at `hz` that a line there cannot be
/// told apart from ([`crate::modal::estimator::expected_line_masker`], the
/// rule that keeps an expected line out of the fit).
fn alias_masker(modal: &ModalResult, hz: f64) -> Option<String> {
    let poles: Vec<Pole> = modal
        .modes
        .iter()
        .map(|m| Pole {
            decay_per_s: m.decay_per_s,
            omega_rad_s: TAU * m.damped_frequency_hz,
        })
        .collect();
    let duration_s = modal.segment_s[1] - modal.segment_s[0];
    if poles.is_empty() || duration_s.is_nan() || duration_s <= 0.0 {
        return None;
    }
    expected_line_masker(hz, &poles, &poles, duration_s).map(|m| m.describe())
}

/// The warnings of a prediction: model modes the frame rate cannot show
/// (`unobservable`, from [`unobservable`]: those seen through their alias
/// say so), and internal resonances on a measured mode (where the
/// backbone is not to be trusted).
pub(crate) fn prediction_warnings(
    p: &Prediction,
    unobservable: &[UnobservableMode],
) -> Vec<Warning> {
    let mut out: Vec<Warning> = unobservable
        .iter()
        .map(|u| match &u.alias {
            Some(a) => Warning::ModeSeenThroughAlias {
                mode: u.mode,
                freq_hz: u.predicted_hz,
                rate_hz: u.rate_hz,
                alias_hz: a.alias_hz,
                implied_hz: a.implied_hz,
                implied_std_hz: a.implied_std_hz,
            },
            None => Warning::ModeNotObservable {
                mode: u.mode,
                freq_hz: u.predicted_hz,
                rate_hz: u.rate_hz,
                alias_masked: u
                    .alias_masked_by
                    .as_ref()
                    .map(|by| (u.predicted_alias_hz, by.clone())),
            },
        })
        .collect();
    let measured: Vec<usize> = p.pairs.iter().map(|&(_, j)| j).collect();
    for r in &p.backbone.near_resonances {
        if measured.contains(&r.mode) {
            out.push(Warning::InternalResonance {
                combination: r.describe(),
                margin: r.margin,
            });
        }
    }
    out
}
