//! The model's side of the comparison: which of its modes the recording
//! can show (those below the Nyquist frequency of the frame rate), the
//! modes at the rest posture, and their frequencies at the measured
//! amplitudes ([`crate::model::backbone`]), as the fit over the analysed
//! segment sees them.

use crate::error::Result;
use crate::modal::ModalResult;
use crate::model::arm::Arm;
use crate::model::backbone::{backbone, Backbone, DecayingAmplitude};
use crate::model::modes::modal_model;
use crate::report::compare::{pair_modes, MeasuredMode, PredictedMode};
use crate::warning::Warning;
use rustfft::num_complex::Complex64;
use std::f64::consts::TAU;

/// Scale `v` to a largest magnitude of 1 (the sign of the largest kept).
pub fn normalise(v: Vec<f64>) -> Vec<f64> {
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
pub fn measured_modes(modal: &ModalResult) -> Vec<MeasuredMode> {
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
/// the measured ones.
pub fn predict(arm: &Arm, posture_rad: &[f64]) -> Result<Vec<PredictedMode>> {
    let model = modal_model(arm, posture_rad)?;
    Ok(model
        .modes
        .iter()
        .map(|m| PredictedMode {
            frequency_hz: m.natural_frequency_hz,
            linear_frequency_hz: m.natural_frequency_hz,
            damping_ratio: m.damping_ratio,
            shape: normalise(m.shape.clone()),
        })
        .collect())
}

/// 1 / the median positive sample interval.
pub fn sample_rate_hz(times_s: &[f64]) -> Option<f64> {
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
pub fn observable(modes: &[PredictedMode], rate_hz: f64) -> Vec<bool> {
    modes
        .iter()
        .map(|m| m.linear_frequency_hz < 0.5 * rate_hz)
        .collect()
}

/// How many of the model's modes at `posture_rad` lie below the Nyquist
/// frequency of `rate_hz`: the modes a record at that rate can show, and so
/// the number `analyze` identifies.
pub fn observable_count(arm: &Arm, posture_rad: &[f64], rate_hz: f64) -> Result<usize> {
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
    pub observable: Vec<bool>,
    /// (measured mode, model mode) pairs, observable model modes only.
    pub pairs: Vec<(usize, usize)>,
    /// Every model mode's amplitude history over the segment (zero for
    /// modes not measured).
    pub amplitudes: Vec<DecayingAmplitude>,
    pub backbone: Backbone,
}

impl Prediction {
    /// The largest |f(a) - f(0)| / f(0) of the measured modes.
    pub fn largest_relative_shift(&self) -> f64 {
        self.pairs
            .iter()
            .map(|&(_, j)| {
                let m = &self.modes[j];
                ((m.frequency_hz - m.linear_frequency_hz) / m.linear_frequency_hz).abs()
            })
            .fold(0.0, f64::max)
    }

    /// The largest joint amplitude (rad) of any measured mode at the
    /// segment start.
    pub fn largest_joint_amplitude_rad(&self) -> f64 {
        self.amplitudes
            .iter()
            .enumerate()
            .flat_map(|(j, a)| self.backbone.joint_amplitude_rad(j, a.modal_amplitude))
            .fold(0.0, |m: f64, v| m.max(v.abs()))
    }
}

/// The joint-space complex amplitude (rad) of measured mode `m` at the
/// segment start.
pub fn joint_amplitude(modal: &ModalResult, m: usize) -> Vec<Complex64> {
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
/// a damped-sinusoid fit over the segment sees it.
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
    for (j, m) in modes.iter_mut().enumerate() {
        let shift =
            bb.fitted_omega_rad_s(j, &amplitudes, fit_decay[j], duration_s) - bb.omega_rad_s[j];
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

/// A model mode the recording cannot show.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UnobservableMode {
    /// One-based model mode.
    pub mode: usize,
    /// Its small-amplitude natural frequency.
    pub predicted_hz: f64,
    /// The recording's sample rate.
    pub rate_hz: f64,
    /// The sample rate it needs (twice its frequency; more in practice).
    pub rate_needed_hz: f64,
}

/// The model modes above the Nyquist frequency.
pub fn unobservable(p: &Prediction, rate_hz: f64) -> Vec<UnobservableMode> {
    p.modes
        .iter()
        .zip(&p.observable)
        .enumerate()
        .filter(|(_, (_, &o))| !o)
        .map(|(j, (m, _))| UnobservableMode {
            mode: j + 1,
            predicted_hz: m.linear_frequency_hz,
            rate_hz,
            rate_needed_hz: 2.0 * m.linear_frequency_hz,
        })
        .collect()
}

/// The warnings of a prediction: model modes the frame rate cannot show,
/// and internal resonances on a measured mode (where the backbone is not
/// to be trusted).
pub fn prediction_warnings(p: &Prediction, rate_hz: f64) -> Vec<Warning> {
    let mut out: Vec<Warning> = unobservable(p, rate_hz)
        .into_iter()
        .map(|u| Warning::ModeNotObservable {
            mode: u.mode,
            freq_hz: u.predicted_hz,
            rate_hz,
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
