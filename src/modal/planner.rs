//! How long a record must be: the Cramer-Rao bound of a single damped
//! sinusoid A e^{-a t} cos(w t + phi) + offset in white noise (Yao & Pandit
//! 1995), computed from its Fisher matrix on the actual uniform grid, and
//! the fewest cycles that reach a target relative accuracy.

use super::fit::{Layout, Obs};
use super::pencil::Pole;
use super::uncertainty::{crlb_covariance, modal_std};
use crate::error::{Error, Result};

/// What the planner refuses (it plans a record, it reads none: no
/// [`super::ModalError`], which names a record). It converts into the
/// crate's [`crate::Error`] as [`crate::Error::Stage`] (no file), and
/// [`crate::Error::stage_error`] gives it back typed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// A frequency, rate, amplitude or noise that is not positive.
    #[error("planner: frequency, rate, amplitude and noise must be > 0")]
    NotPositive,
    /// A duration of fewer than 8 samples at the rate.
    #[error("planner: {duration_s} s is under 8 samples")]
    TooShort {
        /// The duration asked for, s.
        duration_s: f64,
    },
}

impl From<PlannerError> for Error {
    fn from(e: PlannerError) -> Self {
        Error::stage(None, e)
    }
}

/// Conditions of a record.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Conditions {
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub rate_hz: f64,
    /// Initial amplitude, signal units.
    pub amplitude: f64,
    /// White-noise standard deviation, signal units.
    pub noise_std: f64,
}

/// CRLB standard deviations for a record of `duration_s`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Bound {
    pub duration_s: f64,
    pub cycles: f64,
    pub frequency_std_hz: f64,
    pub damping_ratio_std: f64,
}

/// The CRLB of natural frequency and damping ratio at `c` over `duration_s`.
pub fn crlb(c: &Conditions, duration_s: f64) -> Result<Bound> {
    if !(c.frequency_hz > 0.0 && c.rate_hz > 0.0 && c.noise_std > 0.0 && c.amplitude > 0.0) {
        return Err(PlannerError::NotPositive.into());
    }
    let n = (duration_s * c.rate_hz).floor() as usize + 1;
    if n < 8 {
        return Err(PlannerError::TooShort { duration_s }.into());
    }
    let pole = Pole::from_modal(c.frequency_hz, c.damping_ratio);
    let t: Vec<f64> = (0..n).map(|i| i as f64 / c.rate_hz).collect();
    let zeros = vec![0.0; n];
    let obs = Obs::new(&t, &[&zeros], 0.0);
    // phase 0: A cos; the bound on (a, w) barely depends on the phase over many cycles
    let layout = Layout::new(1, 1);
    let params = layout.pack(&[pole], &[], &[0.0], &[vec![(c.amplitude, 0.0)]]);
    let cov = crlb_covariance(&obs, &params, &layout, &[c.noise_std])?;
    let (aa, aw, ww) = layout.pole_covariance(&cov, 0);
    let (sf, sx) = modal_std(&pole, aa, aw, ww);
    Ok(Bound {
        duration_s,
        cycles: duration_s * c.frequency_hz,
        frequency_std_hz: sf,
        damping_ratio_std: sx,
    })
}

/// The fewest whole cycles for which the CRLB reaches both relative targets
/// (std / value), searched up to `max_cycles`; None if out of reach (a
/// decay rings down before the information is there).
pub fn cycles_needed(
    c: &Conditions,
    target_rel_frequency: f64,
    target_rel_damping: f64,
    max_cycles: usize,
) -> Result<Option<Bound>> {
    let ok = |b: &Bound| {
        b.frequency_std_hz <= target_rel_frequency * c.frequency_hz
            && b.damping_ratio_std <= target_rel_damping * c.damping_ratio
    };
    let period = 1.0 / c.frequency_hz;
    let mut lo = 1usize;
    let hi = max_cycles.max(2);
    let top = crlb(c, hi as f64 * period)?;
    if !ok(&top) {
        return Ok(None);
    }
    // the bound falls monotonically with duration: bisect
    let mut hi = hi;
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if ok(&crlb(c, mid as f64 * period)?) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Some(crlb(c, hi as f64 * period)?))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn a_planner_error_keeps_its_text_and_comes_back_typed() {
        let c = Conditions {
            frequency_hz: 1.0,
            damping_ratio: 0.01,
            rate_hz: 30.0,
            amplitude: 0.05,
            noise_std: 1e-4,
        };
        let e = crlb(&c, 0.1).unwrap_err();
        assert_eq!(e.to_string(), "planner: 0.1 s is under 8 samples");
        assert_eq!(
            e.stage_error::<PlannerError>(),
            Some(&PlannerError::TooShort { duration_s: 0.1 })
        );
        let e = crlb(&Conditions { rate_hz: 0.0, ..c }, 10.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "planner: frequency, rate, amplitude and noise must be > 0"
        );
        assert!(e.path().is_none());
    }

    #[test]
    fn thesis_conditions_bound_matches_the_issue() {
        // issue 6: 0.05 rad, 1.5e-4 rad noise, 30 frames/s, 40 s:
        // about 2e-6 relative in frequency and 0.1 % in damping ratio
        let c = Conditions {
            frequency_hz: 0.906,
            damping_ratio: 0.00175,
            rate_hz: 30.0,
            amplitude: 0.05,
            noise_std: 1.5e-4,
        };
        let b = crlb(&c, 40.0).unwrap();
        let rf = b.frequency_std_hz / c.frequency_hz;
        let rx = b.damping_ratio_std / c.damping_ratio;
        assert!(rf > 0.5e-6 && rf < 4e-6, "{rf}");
        assert!(rx > 0.0003 && rx < 0.003, "{rx}");
        let plan = cycles_needed(&c, 1e-5, 0.01, 200).unwrap().unwrap();
        let b1 = crlb(&c, (plan.cycles - 1.0) / c.frequency_hz).unwrap();
        assert!(plan.damping_ratio_std <= 0.01 * c.damping_ratio);
        assert!(
            b1.damping_ratio_std > 0.01 * c.damping_ratio
                || b1.frequency_std_hz > 1e-5 * c.frequency_hz
        );
    }
}
