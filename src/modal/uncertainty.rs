//! Standard deviations of natural frequency and damping ratio, by the delta
//! method from the fit's (a, w) covariance, and the Cramer-Rao lower bound
//! of the same quantities: the inverse Fisher matrix J^T J / sigma^2 of the
//! same model, with sigma^2 the noise variance estimated without the model
//! (from high-order differences of the samples). When the model explains the
//! data, the fit's sigma matches the CRLB; when it does not (drift, a
//! nonlinearity, an unmodelled harmonic), sigma exceeds it and says so.

use super::error::NumericalFailure;
use super::fit::{information, invert_spd, Layout, Obs};
use super::pencil::Pole;
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// Standard deviations (f_n in Hz, xi) from the 2x2 covariance of (a, w).
pub(crate) fn modal_std(pole: &Pole, cov_aa: f64, cov_aw: f64, cov_ww: f64) -> (f64, f64) {
    let (a, w) = (pole.decay_per_s, pole.omega_rad_s);
    let wn = a.hypot(w);
    // f = wn / 2 pi; xi = a / wn
    let (df_da, df_dw) = (a / (2.0 * PI * wn), w / (2.0 * PI * wn));
    let wn3 = wn * wn * wn;
    let (dx_da, dx_dw) = (w * w / wn3, -a * w / wn3);
    let q = |ga: f64, gw: f64| {
        (ga * ga * cov_aa + 2.0 * ga * gw * cov_aw + gw * gw * cov_ww)
            .max(0.0)
            .sqrt()
    };
    (q(df_da, df_dw), q(dx_da, dx_dw))
}

/// Noise standard deviation of a uniformly sampled signal (no NaN) from
/// its k-th differences, k = 2..=6: var(diff_k) = C(2k, k) sigma^2 for white
/// noise, while a smooth signal's share falls as (w dt)^{2k}. The smallest
/// estimate is the least contaminated.
pub(crate) fn noise_std_from_differences(y: &[f64]) -> Option<f64> {
    let mut best: Option<f64> = None;
    let mut d: Vec<f64> = y.to_vec();
    let mut binom = 1.0; // C(2k, k)
    for k in 1..=6usize {
        d = d.windows(2).map(|w| w[1] - w[0]).collect();
        binom = binom * (2 * k * (2 * k - 1)) as f64 / (k * k) as f64;
        if k < 2 || d.len() < 20 {
            continue;
        }
        let v = d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64 / binom;
        let s = v.sqrt();
        if best.is_none_or(|b| s < b) {
            best = Some(s);
        }
    }
    best
}

/// Noise std of a channel with gaps: differences are taken only over runs
/// of consecutive finite samples on the nominal grid `dt_s`.
pub(crate) fn channel_noise_std(time_s: &[f64], y: &[f64], dt_s: f64) -> Option<f64> {
    let mut runs: Vec<Vec<f64>> = vec![Vec::new()];
    for i in 0..y.len() {
        let contiguous = i > 0
            && y[i - 1].is_finite()
            && ((time_s[i] - time_s[i - 1]) - dt_s).abs() < 0.25 * dt_s;
        if !y[i].is_finite() {
            continue;
        }
        if !contiguous {
            runs.push(Vec::new());
        }
        if let Some(r) = runs.last_mut() {
            r.push(y[i]);
        }
    }
    // pool the longest runs' estimates, weighted by length
    let (mut acc, mut n) = (0.0, 0.0);
    for r in runs.iter().filter(|r| r.len() >= 40) {
        if let Some(s) = noise_std_from_differences(r) {
            acc += s * s * r.len() as f64;
            n += r.len() as f64;
        }
    }
    if n > 0.0 {
        Some((acc / n).sqrt())
    } else {
        None
    }
}

/// Inverse Fisher matrix of the damped-sinusoid model at `params` (in
/// `layout`) with per-channel white noise `noise_std`.
pub(crate) fn crlb_covariance(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    noise_std: &[f64],
) -> Result<DMatrix<f64>, NumericalFailure> {
    let w: Vec<f64> = noise_std.iter().map(|s| 1.0 / s.max(1e-300)).collect();
    invert_spd(&information(obs, params, layout, &w))
}

/// Per-channel noise stds floored at 1e-6 of the largest (a noise-free
/// channel, a constant, keeps the Fisher matrix finite).
pub(crate) fn floor_noise(noise: Vec<f64>) -> Vec<f64> {
    let top = noise.iter().cloned().fold(0.0, f64::max);
    noise
        .into_iter()
        .map(|v| v.max(1e-6 * top).max(1e-300))
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn difference_noise_estimate_ignores_an_oversampled_signal() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let nd = Normal::new(0.0, 1e-4).unwrap();
        let y: Vec<f64> = (0..2000)
            .map(|i| 0.05 * (2.0 * PI * 1.6 * i as f64 / 25.0).cos() + nd.sample(&mut rng))
            .collect();
        let s = noise_std_from_differences(&y).unwrap();
        // 2000 samples: the variance estimate is good to a few percent
        assert!((s / 1e-4 - 1.0).abs() < 0.06, "{s}");
    }

    #[test]
    fn delta_method_matches_finite_differences() {
        let p = Pole::from_modal(1.2, 0.01);
        let (sf, sx) = modal_std(&p, 1e-6, 0.0, 0.0);
        let h = 1e-7;
        let q = Pole {
            decay_per_s: p.decay_per_s + h,
            ..p
        };
        let df = (q.natural_frequency_hz() - p.natural_frequency_hz()) / h * 1e-3;
        let dx = (q.damping_ratio() - p.damping_ratio()) / h * 1e-3;
        assert!((sf - df.abs()).abs() < 1e-3 * sf.max(1e-12));
        assert!((sx - dx.abs()).abs() < 1e-3 * sx);
    }
}
