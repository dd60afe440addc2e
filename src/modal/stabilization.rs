//! Stabilization diagram: the matrix pencil's poles over a range of model
//! orders, each marked by whether it persists from the order below.
//!
//! Orders 2 k + 1 (k pole pairs and the offset) for k = 1 ..= [`MAX_PAIRS`],
//! all from one signal subspace ([`PencilBasis`]) of the segment's uniform
//! grid, decimated as for the start poles (at least 6 samples per period of
//! the highest line shown, at most [`MAX_SAMPLES`] samples). A pole at
//! order n is compared with the nearest pole (in frequency) at the order
//! below: its frequency within [`FREQ_TOL`] (relative), its damping ratio
//! within [`DAMPING_TOL`] (relative), its shape (complex amplitude per
//! channel, least squares on the same grid) with MAC >= [`MAC_MIN`] against
//! that pole's. The usual criteria (1 %, 5 %, 0.98); a physical mode stands
//! as a column of stable poles, a noise pole wanders.

use super::pencil::{PencilBasis, Pole};
use super::poles::scaled_by_rms;
use super::shapes;
use crate::numeric::svd;
use nalgebra::{DMatrix, DVector};
use rustfft::num_complex::Complex64;
use serde::Serialize;

/// Relative frequency change allowed between consecutive orders.
pub(crate) const FREQ_TOL: f64 = 0.01;
/// Relative damping-ratio change allowed between consecutive orders.
pub(crate) const DAMPING_TOL: f64 = 0.05;
/// Least MAC of the shapes between consecutive orders.
pub(crate) const MAC_MIN: f64 = 0.98;
/// Highest number of pole pairs (model order 2 MAX_PAIRS + 1).
pub(crate) const MAX_PAIRS: usize = 15;
/// At most this many samples of the decimated grid.
pub(crate) const MAX_SAMPLES: usize = 450;

/// How a pole relates to the order below.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stability {
    /// No pole at the order below within the frequency tolerance.
    New,
    /// Frequency stable only.
    Frequency,
    /// Frequency and damping stable.
    FrequencyDamping,
    /// Frequency and shape stable.
    FrequencyShape,
    /// Frequency, damping and shape stable.
    Stable,
}

/// One pole of the diagram.
#[derive(Debug, Clone, Serialize)]
pub struct StabilizationPole {
    /// Model order (2 per pole pair, 1 for the offset).
    pub(crate) order: usize,
    pub frequency_hz: f64,
    pub(crate) damping_ratio: f64,
    pub stability: Stability,
}

/// The poles of every order, and the criteria they were marked by.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Stabilization {
    pub orders: Vec<usize>,
    pub poles: Vec<StabilizationPole>,
    /// The frequency range shown (Hz): up to the decimated grid's Nyquist
    /// frequency.
    pub(crate) max_frequency_hz: f64,
    pub(crate) frequency_tolerance: f64,
    pub(crate) damping_tolerance: f64,
    pub(crate) mac_min: f64,
}

/// Complex amplitude of every pole on every channel (least squares with an
/// offset), per pole: the shape over the channels.
fn shapes_of(ch: &[Vec<f64>], dt_s: f64, poles: &[Pole]) -> Vec<Vec<Complex64>> {
    let n = ch.first().map_or(0, |c| c.len());
    let k = poles.len();
    let basis = DMatrix::from_fn(n, 1 + 2 * k, |i, j| {
        if j == 0 {
            return 1.0;
        }
        let p = &poles[(j - 1) / 2];
        let t = i as f64 * dt_s;
        let e = (-p.decay_per_s * t).exp();
        if (j - 1) % 2 == 0 {
            e * (p.omega_rad_s * t).cos()
        } else {
            e * (p.omega_rad_s * t).sin()
        }
    });
    let svd = svd::svd(&basis).ok();
    let coeffs: Vec<Option<DVector<f64>>> = ch
        .iter()
        .map(|c| {
            svd.as_ref()?
                .solve(&DVector::from_column_slice(c), 1e-10)
                .ok()
        })
        .collect();
    (0..k)
        .map(|q| {
            coeffs
                .iter()
                .map(|x| match x {
                    Some(x) => shapes::complex_amplitude(x[1 + 2 * q], x[2 + 2 * q]),
                    None => Complex64::new(0.0, 0.0),
                })
                .collect()
        })
        .collect()
}

/// The stabilization diagram of `grid_channels` (uniform, `dt_s` apart,
/// NaN-free) for lines up to about `f_top_hz`.
pub(crate) fn diagram(grid_channels: &[Vec<f64>], dt_s: f64, f_top_hz: f64) -> Stabilization {
    let n = grid_channels.first().map_or(0, |c| c.len());
    let rate = 1.0 / dt_s;
    let by_alias = ((rate / (6.0 * f_top_hz.max(1e-9))).floor() as usize).max(1);
    let d = by_alias.min(n.div_ceil(MAX_SAMPLES).max(1));
    let dec: Vec<Vec<f64>> = grid_channels
        .iter()
        .map(|c| c.iter().step_by(d).take(MAX_SAMPLES).copied().collect())
        .map(scaled_by_rms)
        .collect();
    let ddt = dt_s * d as f64;
    let mut out = Stabilization {
        max_frequency_hz: 0.5 / ddt,
        frequency_tolerance: FREQ_TOL,
        damping_tolerance: DAMPING_TOL,
        mac_min: MAC_MIN,
        ..Default::default()
    };
    let max_order = 2 * MAX_PAIRS + 1;
    let Ok(basis) = PencilBasis::new(&dec, ddt, max_order) else {
        return out;
    };
    let mut prev: Vec<(Pole, Vec<Complex64>)> = Vec::new();
    for pairs in 1..=MAX_PAIRS {
        if crate::progress::cancel_requested() {
            break; // identify() returns Error::Cancelled
        }
        let order = 2 * pairs + 1;
        let Ok(poles) = basis.poles(order) else {
            continue;
        };
        let sh = shapes_of(&dec, ddt, &poles);
        out.orders.push(order);
        for (p, s) in poles.iter().zip(&sh) {
            out.poles.push(StabilizationPole {
                order,
                frequency_hz: p.natural_frequency_hz(),
                damping_ratio: p.damping_ratio(),
                stability: stability(p, s, &prev),
            });
        }
        prev = poles.into_iter().zip(sh).collect();
    }
    out
}

/// `p` (shape `s`) against the nearest pole of the order below.
pub(crate) fn stability(p: &Pole, s: &[Complex64], prev: &[(Pole, Vec<Complex64>)]) -> Stability {
    let f = p.natural_frequency_hz();
    let Some((q, qs)) = prev.iter().min_by(|a, b| {
        (a.0.natural_frequency_hz() - f)
            .abs()
            .total_cmp(&(b.0.natural_frequency_hz() - f).abs())
    }) else {
        return Stability::New;
    };
    if (q.natural_frequency_hz() - f).abs() > FREQ_TOL * f {
        return Stability::New;
    }
    let (xi, xq) = (p.damping_ratio(), q.damping_ratio());
    let damping = xi > 0.0 && (xi - xq).abs() <= DAMPING_TOL * xi;
    let shape = shapes::mac(s, qs) >= MAC_MIN;
    match (damping, shape) {
        (true, true) => Stability::Stable,
        (true, false) => Stability::FrequencyDamping,
        (false, true) => Stability::FrequencyShape,
        (false, false) => Stability::Frequency,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn two_modes_stand_as_stable_columns_and_noise_poles_do_not() {
        let dt = 1.0 / 25.0;
        let p = [Pole::from_modal(0.9, 0.002), Pole::from_modal(1.6, 0.004)];
        // deterministic pseudo-noise (an LCG), 1 % of the amplitude
        let mut state = 12345u64;
        let mut noise = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1e-3
        };
        let ch: Vec<Vec<f64>> = [(0.05, 0.01), (-0.02, 0.03)]
            .iter()
            .map(|&(a1, a2)| {
                (0..750)
                    .map(|i| {
                        let t = i as f64 * dt;
                        a1 * (-p[0].decay_per_s * t).exp() * (p[0].omega_rad_s * t).cos()
                            + a2 * (-p[1].decay_per_s * t).exp()
                                * (p[1].omega_rad_s * t + 1.0).cos()
                            + noise()
                    })
                    .collect()
            })
            .collect();
        let d = diagram(&ch, dt, 2.0);
        assert_eq!(d.orders.len(), MAX_PAIRS);
        for f in [0.9, 1.6] {
            let stable = d
                .poles
                .iter()
                .filter(|q| (q.frequency_hz - f).abs() < 0.005 && q.stability == Stability::Stable)
                .count();
            // stable over at least two thirds of the orders
            assert!(stable >= 2 * MAX_PAIRS / 3, "{f} Hz: {stable} stable poles");
        }
        // away from the modes, (almost) nothing is stable in all three
        let spurious = d
            .poles
            .iter()
            .filter(|q| {
                q.stability == Stability::Stable
                    && (q.frequency_hz - 0.9).abs() > 0.02
                    && (q.frequency_hz - 1.6).abs() > 0.02
            })
            .count();
        let total = d.poles.len();
        assert!(spurious * 10 < total, "{spurious} of {total}");
    }
}
