//! Nonlinear least squares (Levenberg-Marquardt) of a sum of damped
//! sinusoids jointly over all channels, on the actual sample times:
//!
//! y_c(t) = o_c + sum_k e^{-a_k tau} (A_ck cos(w_k tau) + B_ck sin(w_k tau)),
//! tau = t - t_ref,
//!
//! with shared poles (a_k, w_k), per-channel coefficients (A, B) and a
//! per-channel constant offset o_c (the equilibrium the decay settles to).
//! Channels are weighted by 1 / sigma_c, sigma_c re-estimated from the
//! residuals of a first unweighted pass, so a noisy channel does not swamp
//! a clean one. NaN samples are skipped.
//!
//! Parameter layout: [a_1, w_1, .., a_n, w_n, then per channel c:
//! o_c, A_c1, B_c1, .., A_cn, B_cn].

use super::pencil::Pole;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// The fitted model and its statistics.
#[derive(Debug, Clone)]
pub struct Fit {
    pub poles: Vec<Pole>,
    /// Per channel.
    pub offsets: Vec<f64>,
    /// Per channel, per mode: (A, B).
    pub coeffs: Vec<Vec<(f64, f64)>>,
    /// Reference time of the coefficients (tau = 0).
    pub t_ref_s: f64,
    /// Covariance of all parameters (layout above), scaled by the weighted
    /// residual variance.
    pub covariance: DMatrix<f64>,
    /// Residual standard deviation per channel (channel units).
    pub residual_std: Vec<f64>,
    /// Finite samples per channel.
    pub samples: Vec<usize>,
    pub iterations: usize,
}

/// Number of parameters for `n` modes and `c` channels.
pub fn n_params(n: usize, c: usize) -> usize {
    2 * n + c * (1 + 2 * n)
}

fn chan_base(n: usize, c: usize) -> usize {
    2 * n + c * (1 + 2 * n)
}

/// Observations: (channel, tau, value) for every finite sample.
pub struct Obs {
    pub chan: Vec<usize>,
    pub tau: Vec<f64>,
    pub y: Vec<f64>,
}

impl Obs {
    pub fn new(time_s: &[f64], channels: &[&[f64]], t_ref_s: f64) -> Obs {
        let mut o = Obs {
            chan: Vec::new(),
            tau: Vec::new(),
            y: Vec::new(),
        };
        for (c, ch) in channels.iter().enumerate() {
            for (&t, &v) in time_s.iter().zip(ch.iter()) {
                if v.is_finite() && t.is_finite() {
                    o.chan.push(c);
                    o.tau.push(t - t_ref_s);
                    o.y.push(v);
                }
            }
        }
        o
    }
    pub fn len(&self) -> usize {
        self.y.len()
    }
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
}

/// Model values and (optionally) the Jacobian d model / d params.
pub fn model_and_jacobian(
    obs: &Obs,
    params: &[f64],
    n: usize,
    n_chan: usize,
    want_jac: bool,
) -> (Vec<f64>, Option<DMatrix<f64>>) {
    let np = n_params(n, n_chan);
    let mut m = vec![0.0; obs.len()];
    let mut jac = if want_jac {
        Some(DMatrix::<f64>::zeros(obs.len(), np))
    } else {
        None
    };
    for i in 0..obs.len() {
        let c = obs.chan[i];
        let tau = obs.tau[i];
        let base = chan_base(n, c);
        let mut v = params[base];
        if let Some(j) = jac.as_mut() {
            j[(i, base)] = 1.0;
        }
        for k in 0..n {
            let (a, w) = (params[2 * k], params[2 * k + 1]);
            let (ca, cb) = (params[base + 1 + 2 * k], params[base + 2 + 2 * k]);
            let e = (-a * tau).exp();
            let (s, co) = (w * tau).sin_cos();
            let term = e * (ca * co + cb * s);
            v += term;
            if let Some(j) = jac.as_mut() {
                j[(i, 2 * k)] = -tau * term;
                j[(i, 2 * k + 1)] = e * tau * (-ca * s + cb * co);
                j[(i, base + 1 + 2 * k)] = e * co;
                j[(i, base + 2 + 2 * k)] = e * s;
            }
        }
        m[i] = v;
    }
    (m, jac)
}

/// Offsets and coefficients by linear least squares for fixed poles.
pub fn linear_coefficients(obs: &Obs, poles: &[Pole], n_chan: usize) -> Result<Vec<f64>> {
    let n = poles.len();
    let mut params = vec![0.0; n_params(n, n_chan)];
    for (k, p) in poles.iter().enumerate() {
        params[2 * k] = p.decay_per_s;
        params[2 * k + 1] = p.omega_rad_s;
    }
    let q = 1 + 2 * n;
    for c in 0..n_chan {
        let idx: Vec<usize> = (0..obs.len()).filter(|&i| obs.chan[i] == c).collect();
        if idx.len() < q {
            return Err(Error::Numerical(format!(
                "channel {c}: {} samples for {q} coefficients",
                idx.len()
            )));
        }
        let mut a = DMatrix::<f64>::zeros(idx.len(), q);
        let mut b = DVector::<f64>::zeros(idx.len());
        for (r, &i) in idx.iter().enumerate() {
            let tau = obs.tau[i];
            a[(r, 0)] = 1.0;
            for (k, p) in poles.iter().enumerate() {
                let e = (-p.decay_per_s * tau).exp();
                let (s, co) = (p.omega_rad_s * tau).sin_cos();
                a[(r, 1 + 2 * k)] = e * co;
                a[(r, 2 + 2 * k)] = e * s;
            }
            b[r] = obs.y[i];
        }
        if !(a.iter().all(|v| v.is_finite()) && b.iter().all(|v| v.is_finite())) {
            return Err(Error::Numerical(
                "linear coefficients: non-finite basis (a pole out of range)".into(),
            ));
        }
        let x = a
            .svd(true, true)
            .solve(&b, 1e-12)
            .map_err(|e| Error::Numerical(format!("linear coefficients: {e}")))?;
        let base = chan_base(n, c);
        for j in 0..q {
            params[base + j] = x[j];
        }
    }
    Ok(params)
}

fn weighted_cost(obs: &Obs, m: &[f64], w: &[f64]) -> f64 {
    (0..obs.len())
        .map(|i| {
            let r = (obs.y[i] - m[i]) * w[obs.chan[i]];
            r * r
        })
        .sum()
}

/// Levenberg-Marquardt from `params`, channel weights `w`. Returns the
/// parameters, the weighted Jacobian at the solution and the iterations.
fn levenberg_marquardt(
    obs: &Obs,
    mut params: Vec<f64>,
    n: usize,
    n_chan: usize,
    w: &[f64],
) -> Result<(Vec<f64>, DMatrix<f64>, usize)> {
    let np = params.len();
    let mut lambda = 1e-3;
    let (m0, _) = model_and_jacobian(obs, &params, n, n_chan, false);
    let mut cost = weighted_cost(obs, &m0, w);
    let mut iterations = 0;
    for it in 0..200 {
        iterations = it + 1;
        let (m, jac) = model_and_jacobian(obs, &params, n, n_chan, true);
        let Some(mut j) = jac else {
            return Err(Error::Numerical("no Jacobian".into()));
        };
        let mut r = DVector::<f64>::zeros(obs.len());
        for i in 0..obs.len() {
            let wc = w[obs.chan[i]];
            r[i] = (obs.y[i] - m[i]) * wc;
            for c in 0..np {
                j[(i, c)] *= wc;
            }
        }
        let jtj = j.transpose() * &j;
        let jtr = j.transpose() * &r;
        let mut improved = false;
        let mut small_step = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for d in 0..np {
                a[(d, d)] += lambda * jtj[(d, d)].max(1e-300);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = ch.solve(&jtr);
            let trial: Vec<f64> = params
                .iter()
                .zip(delta.iter())
                .map(|(p, d)| p + d)
                .collect();
            if trial.iter().any(|v| !v.is_finite()) {
                lambda *= 10.0;
                continue;
            }
            // decay may go slightly negative in noise; omega must stay positive
            if (0..n).any(|k| trial[2 * k + 1] <= 0.0) {
                lambda *= 10.0;
                continue;
            }
            let (mt, _) = model_and_jacobian(obs, &trial, n, n_chan, false);
            let ct = weighted_cost(obs, &mt, w);
            if ct.is_finite() && ct <= cost {
                let rel = (cost - ct) / cost.max(1e-300);
                let step_rel = (0..2 * n)
                    .map(|k| (delta[k] / params[k].abs().max(1e-12)).abs())
                    .fold(0.0, f64::max);
                params = trial;
                cost = ct;
                lambda = (lambda / 10.0).max(1e-12);
                improved = true;
                small_step = rel < 1e-14 || step_rel < 1e-11;
                break;
            }
            lambda *= 10.0;
        }
        if !improved || small_step {
            break;
        }
    }
    let (_, jac) = model_and_jacobian(obs, &params, n, n_chan, true);
    let Some(mut j) = jac else {
        return Err(Error::Numerical("no Jacobian".into()));
    };
    for i in 0..obs.len() {
        let wc = w[obs.chan[i]];
        for c in 0..np {
            j[(i, c)] *= wc;
        }
    }
    Ok((params, j, iterations))
}

fn residual_std(obs: &Obs, params: &[f64], n: usize, n_chan: usize) -> (Vec<f64>, Vec<usize>) {
    let (m, _) = model_and_jacobian(obs, params, n, n_chan, false);
    let mut ss = vec![0.0; n_chan];
    let mut cnt = vec![0usize; n_chan];
    for i in 0..obs.len() {
        let r = obs.y[i] - m[i];
        ss[obs.chan[i]] += r * r;
        cnt[obs.chan[i]] += 1;
    }
    // each channel carries its own 1 + 2n coefficients and a share of the 2n poles
    let per = 1.0 + 2.0 * n as f64 + 2.0 * n as f64 / n_chan as f64;
    let sd = (0..n_chan)
        .map(|c| (ss[c] / (cnt[c] as f64 - per).max(1.0)).sqrt())
        .collect();
    (sd, cnt)
}

/// Channel weights 1 / sigma_c; a channel fitted exactly (a constant, a
/// noise-free signal) gets its sigma floored at 1e-6 of the largest, so a
/// weight stays finite.
fn weights(sd: &[f64]) -> Vec<f64> {
    let top = sd
        .iter()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let floor = (1e-6 * top).max(1e-300);
    sd.iter()
        .map(|s| {
            if s.is_finite() {
                1.0 / s.max(floor)
            } else {
                0.0
            }
        })
        .collect()
}

/// Fit `start` poles (and everything linear) to the channels.
pub fn fit_damped_sinusoids(
    time_s: &[f64],
    channels: &[&[f64]],
    start: &[Pole],
    t_ref_s: f64,
) -> Result<Fit> {
    let n = start.len();
    let n_chan = channels.len();
    let obs = Obs::new(time_s, channels, t_ref_s);
    let np = n_params(n, n_chan);
    if obs.len() < np + 2 {
        return Err(Error::Numerical(format!(
            "{} samples for {np} parameters",
            obs.len()
        )));
    }
    let p0 = linear_coefficients(&obs, start, n_chan)?;
    // pass 1: equal weights scaled by the first residual level
    let (sd0, _) = residual_std(&obs, &p0, n, n_chan);
    let w0 = weights(&sd0);
    let (p1, _, it1) = levenberg_marquardt(&obs, p0, n, n_chan, &w0)?;
    // pass 2: weights from the converged residuals
    let (sd1, _) = residual_std(&obs, &p1, n, n_chan);
    let w1 = weights(&sd1);
    let (p, j, it2) = levenberg_marquardt(&obs, p1, n, n_chan, &w1)?;
    let (sd, samples) = residual_std(&obs, &p, n, n_chan);
    // covariance: s^2 (J_w^T J_w)^-1 with s^2 the weighted residual variance
    let (m, _) = model_and_jacobian(&obs, &p, n, n_chan, false);
    let wrss = weighted_cost(&obs, &m, &w1);
    let s2 = wrss / (obs.len() as f64 - np as f64).max(1.0);
    let jtj = j.transpose() * &j;
    let inv = invert_spd(&jtj)?;
    let covariance = inv * s2;
    let poles = (0..n)
        .map(|k| Pole {
            decay_per_s: p[2 * k],
            omega_rad_s: p[2 * k + 1],
        })
        .collect();
    let offsets = (0..n_chan).map(|c| p[chan_base(n, c)]).collect();
    let coeffs = (0..n_chan)
        .map(|c| {
            let b = chan_base(n, c);
            (0..n)
                .map(|k| (p[b + 1 + 2 * k], p[b + 2 + 2 * k]))
                .collect()
        })
        .collect();
    Ok(Fit {
        poles,
        offsets,
        coeffs,
        t_ref_s,
        covariance,
        residual_std: sd,
        samples,
        iterations: it1 + it2,
    })
}

/// Inverse of a symmetric positive (semi)definite matrix, by Cholesky with
/// Jacobi scaling (the columns differ by orders of magnitude).
pub fn invert_spd(a: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    if a.iter().any(|v| !v.is_finite()) {
        return Err(Error::Numerical(
            "covariance: non-finite information matrix".into(),
        ));
    }
    let n = a.nrows();
    let d: Vec<f64> = (0..n).map(|i| a[(i, i)].max(1e-300).sqrt()).collect();
    let mut s = a.clone();
    for i in 0..n {
        for j in 0..n {
            s[(i, j)] /= d[i] * d[j];
        }
    }
    let inv = match s.clone().cholesky() {
        Some(c) => c.inverse(),
        None => s
            .pseudo_inverse(1e-14)
            .map_err(|e| Error::Numerical(format!("covariance: {e}")))?,
    };
    let mut out = inv;
    for i in 0..n {
        for j in 0..n {
            out[(i, j)] /= d[i] * d[j];
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn recovers_poles_offsets_and_coefficients_from_a_rough_start() {
        let p = [Pole::from_modal(0.9, 0.002), Pole::from_modal(1.6, 0.005)];
        let t: Vec<f64> = (0..600).map(|i| i as f64 / 30.0).collect();
        let ch = |o: f64, a: [f64; 4]| -> Vec<f64> {
            t.iter()
                .map(|&t| {
                    o + (0..2)
                        .map(|k| {
                            (-p[k].decay_per_s * t).exp()
                                * (a[2 * k] * (p[k].omega_rad_s * t).cos()
                                    + a[2 * k + 1] * (p[k].omega_rad_s * t).sin())
                        })
                        .sum::<f64>()
                        // deterministic small "noise"
                        + 1e-5 * ((t * 1234.567).sin())
                })
                .collect()
        };
        let c1 = ch(0.5, [0.04, 0.01, -0.01, 0.005]);
        let c2 = ch(-1.2, [-0.02, 0.0, 0.03, 0.01]);
        let start = [
            Pole::from_modal(0.901, 0.003),
            Pole::from_modal(1.598, 0.004),
        ];
        let f = fit_damped_sinusoids(&t, &[&c1, &c2], &start, 0.0).unwrap();
        assert!((f.poles[0].natural_frequency_hz() - 0.9).abs() < 1e-6);
        assert!((f.poles[1].damping_ratio() - 0.005).abs() < 5e-5);
        assert!((f.offsets[0] - 0.5).abs() < 1e-5 && (f.offsets[1] + 1.2).abs() < 1e-5);
        assert!((f.coeffs[1][1].0 - 0.03).abs() < 1e-4);
        assert!(f.residual_std[0] < 2e-5);
    }

    #[test]
    fn spd_inverse_of_badly_scaled_matrix() {
        let a = DMatrix::from_row_slice(2, 2, &[1e12, 1e3, 1e3, 1e-2]);
        let i = invert_spd(&a).unwrap();
        let e = &a * &i - DMatrix::<f64>::identity(2, 2);
        assert!(e.abs().max() < 1e-9, "{e}");
    }
}
