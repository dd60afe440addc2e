//! Stages 3 and 4 behind one switch: the estimator turns the segment and
//! its target lines into an [`Estimate`], a sum of damped sinusoids with
//! shared poles and per-channel offsets and amplitudes, with the
//! covariance of its parameters. The stages before (segment, lines) and
//! after (diagnostics) do not depend on how the estimate was made, so an
//! output-only estimator (SSI-cov) can sit beside the free-decay one as
//! another [`Estimator`] variant.

use super::error::ModalError;
use super::fit::{self, Fit, Layout};
use super::lines::Targets;
use super::pencil::Pole;
use super::poles;
use super::segment::Segment;

/// How the modes are estimated from the segment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Estimator {
    /// Free decay: matrix-pencil start poles ([`poles::start_poles`])
    /// refined by joint nonlinear least squares of damped sinusoids on the
    /// real sample times ([`fit::fit_damped_sinusoids`]).
    #[default]
    FreeDecay,
}

/// What an estimator found on a segment.
#[derive(Debug, Clone)]
pub struct Estimate {
    /// The model: poles (the modes first, then the harmonic lines), offsets,
    /// amplitudes, covariance, residual std per channel.
    pub fit: Fit,
    /// How many of `fit.poles` are modes (the leading ones).
    pub modes: usize,
    /// How many are harmonic lines (the trailing ones).
    pub harmonics: usize,
}

impl Estimate {
    /// Damped sinusoids in the model (modes and harmonic lines).
    pub fn components(&self) -> usize {
        self.modes + self.harmonics
    }
}

impl Estimator {
    /// Estimate the modes of `seg` at the lines `targets`.
    pub fn estimate(&self, seg: &Segment, targets: &Targets) -> Result<Estimate, ModalError> {
        match self {
            Estimator::FreeDecay => free_decay(seg, targets),
        }
    }

    /// One line for the result's `method`.
    pub fn describe(&self, est: &Estimate, channels: usize) -> String {
        match self {
            Estimator::FreeDecay => format!(
                "matrix pencil start + joint nonlinear least squares ({} damped sinusoids{}, shared poles, per-channel amplitude/phase/offset, {} channels)",
                est.components(),
                if est.harmonics > 0 {
                    format!(" incl. {} harmonic line(s)", est.harmonics)
                } else {
                    String::new()
                },
                channels
            ),
        }
    }
}

/// The free-decay estimator: start poles, the joint fit (without the
/// harmonic lines if it fails with them), and a refit when two components
/// landed on one line (a drifting frequency: the stronger is kept).
fn free_decay(seg: &Segment, targets: &Targets) -> Result<Estimate, ModalError> {
    let start = poles::start_poles(
        &seg.grid_channels,
        seg.dt_s,
        &targets.freq_hz,
        seg.lobe_hz(),
    );
    let chans = seg.channels();
    let np = Layout::new(start.len(), chans.len()).len();
    let finite = seg.finite_samples();
    if finite < np + 10 {
        return Err(ModalError::TooFewSamplesForParameters {
            samples: finite,
            params: np,
        });
    }
    let in_segment = |source| ModalError::Fit {
        from_s: seg.from_s,
        to_s: seg.to_s,
        source,
    };
    let fit =
        |poles: &[Pole]| fit::fit_damped_sinusoids(&seg.record.time_s, &chans, poles, seg.from_s);
    let n_modes = targets.modes;
    let (fitted, n_harm) = match fit(&start) {
        Ok(f) => (f, targets.harmonics),
        Err(_) if targets.harmonics > 0 => (fit(&start[..n_modes]).map_err(in_segment)?, 0),
        Err(e) => return Err(in_segment(e)),
    };
    Ok(
        match merged(&fitted, n_modes, n_harm, 1.0 / seg.duration_s) {
            Some(keep) => {
                let st: Vec<Pole> = keep.iter().map(|&k| fitted.poles[k]).collect();
                let modes = keep.iter().filter(|&&k| k < n_modes).count();
                Estimate {
                    fit: fit(&st).map_err(in_segment)?,
                    modes,
                    harmonics: st.len() - modes,
                }
            }
            None => Estimate {
                fit: fitted,
                modes: n_modes,
                harmonics: n_harm,
            },
        },
    )
}

/// If two fitted components sit within `min_sep_hz` of each other, the
/// indices of the components to keep (the stronger of each close pair).
fn merged(f: &Fit, n_modes: usize, n_harm: usize, min_sep_hz: f64) -> Option<Vec<usize>> {
    let n = n_modes + n_harm;
    let energy = |k: usize| -> f64 {
        f.coeffs
            .iter()
            .zip(&f.residual_std)
            .map(|(c, s)| (c[k].0.powi(2) + c[k].1.powi(2)) / s.max(1e-300).powi(2))
            .sum()
    };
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
    if drop.iter().any(|&d| d) && drop[..n_modes].iter().any(|&d| !d) {
        Some((0..n).filter(|&k| !drop[k]).collect())
    } else {
        None
    }
}
