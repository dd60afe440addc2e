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
//! The parameter layout ([`Layout`]): [a_1, w_1, .., a_n, w_n, then per
//! channel c: o_c, A_c1, B_c1, .., A_cn, B_cn]. The solver is the crate's
//! one Levenberg-Marquardt ([`crate::numeric::lm`]) on its default schedule.

use super::error::NumericalFailure;
use super::pencil::Pole;
use crate::numeric::lm;
use nalgebra::{DMatrix, DVector, Dyn};

/// The fitted model and its statistics.
#[derive(Debug, Clone)]
pub struct Fit {
    /// Where each parameter sits in [`Fit::params`] and [`Fit::covariance`].
    pub layout: Layout,
    pub poles: Vec<Pole>,
    /// Per channel.
    pub offsets: Vec<f64>,
    /// Per channel, per mode: (A, B).
    pub coeffs: Vec<Vec<(f64, f64)>>,
    /// Reference time of the coefficients (tau = 0).
    pub t_ref_s: f64,
    /// Covariance of all parameters (in [`Fit::layout`]), scaled by the
    /// weighted residual variance.
    pub covariance: DMatrix<f64>,
    /// Residual standard deviation per channel (channel units).
    pub residual_std: Vec<f64>,
    /// Finite samples per channel.
    pub samples: Vec<usize>,
    pub iterations: usize,
}

impl Fit {
    /// The fitted parameter vector (in [`Fit::layout`]).
    pub fn params(&self) -> Vec<f64> {
        self.layout.pack(&self.poles, &self.offsets, &self.coeffs)
    }
}

/// Where each parameter of the fit sits in the parameter vector, the one
/// place that knows the packing: `[a_1, w_1, .., a_n, w_n]` (the shared
/// poles: decay and damped angular frequency), then per channel c:
/// `[o_c, A_c1, B_c1, .., A_cn, B_cn]` (offset, cosine and sine coefficient
/// of every component).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Damped sinusoids (modes and fitted harmonic lines).
    pub components: usize,
    pub channels: usize,
}

impl Layout {
    pub fn new(components: usize, channels: usize) -> Self {
        Layout {
            components,
            channels,
        }
    }
    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.offset(self.channels)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Number of pole parameters (they lead the vector).
    pub fn pole_params(&self) -> usize {
        2 * self.components
    }
    /// Index of the decay a_k of component k.
    pub fn decay(&self, k: usize) -> usize {
        2 * k
    }
    /// Index of the damped angular frequency w_k of component k.
    pub fn omega(&self, k: usize) -> usize {
        2 * k + 1
    }
    /// Parameters of one channel: its offset and two coefficients per component.
    pub fn channel_block(&self) -> usize {
        1 + 2 * self.components
    }
    /// Index of the offset o_c of channel c (the start of its block).
    pub fn offset(&self, c: usize) -> usize {
        self.pole_params() + c * self.channel_block()
    }
    /// Index of the cosine coefficient A_ck.
    pub fn cos_coeff(&self, c: usize, k: usize) -> usize {
        self.offset(c) + 1 + 2 * k
    }
    /// Index of the sine coefficient B_ck.
    pub fn sin_coeff(&self, c: usize, k: usize) -> usize {
        self.offset(c) + 2 + 2 * k
    }
    /// The vector of `poles`, per-channel `offsets` and `coeffs` (per
    /// channel, per component: (A, B)).
    pub fn pack(&self, poles: &[Pole], offsets: &[f64], coeffs: &[Vec<(f64, f64)>]) -> Vec<f64> {
        let mut p = vec![0.0; self.len()];
        for (k, pole) in poles.iter().enumerate().take(self.components) {
            p[self.decay(k)] = pole.decay_per_s;
            p[self.omega(k)] = pole.omega_rad_s;
        }
        for c in 0..self.channels {
            p[self.offset(c)] = offsets.get(c).copied().unwrap_or(0.0);
            for k in 0..self.components {
                let (a, b) = coeffs
                    .get(c)
                    .and_then(|v| v.get(k))
                    .copied()
                    .unwrap_or((0.0, 0.0));
                p[self.cos_coeff(c, k)] = a;
                p[self.sin_coeff(c, k)] = b;
            }
        }
        p
    }
    /// The poles in `params`.
    pub fn poles(&self, params: &[f64]) -> Vec<Pole> {
        (0..self.components)
            .map(|k| Pole {
                decay_per_s: params[self.decay(k)],
                omega_rad_s: params[self.omega(k)],
            })
            .collect()
    }
    /// The per-channel offsets in `params`.
    pub fn offsets(&self, params: &[f64]) -> Vec<f64> {
        (0..self.channels).map(|c| params[self.offset(c)]).collect()
    }
    /// The (A, B) coefficients in `params`, per channel, per component.
    pub fn coeffs(&self, params: &[f64]) -> Vec<Vec<(f64, f64)>> {
        (0..self.channels)
            .map(|c| {
                (0..self.components)
                    .map(|k| (params[self.cos_coeff(c, k)], params[self.sin_coeff(c, k)]))
                    .collect()
            })
            .collect()
    }
    /// The 2x2 block (cov_aa, cov_aw, cov_ww) of component k's pole in a
    /// covariance matrix of this layout.
    pub fn pole_covariance(&self, cov: &DMatrix<f64>, k: usize) -> (f64, f64, f64) {
        let (a, w) = (self.decay(k), self.omega(k));
        (cov[(a, a)], cov[(a, w)], cov[(w, w)])
    }
    /// The variance of channel c's offset in a covariance matrix of this layout.
    pub fn offset_variance(&self, cov: &DMatrix<f64>, c: usize) -> f64 {
        let i = self.offset(c);
        cov[(i, i)]
    }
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

/// Model values and, if `jac` is given, the Jacobian d model / d params
/// written into it.
fn model_into(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    mut jac: Option<&mut DMatrix<f64>>,
) -> Vec<f64> {
    let n = layout.components;
    let mut m = vec![0.0; obs.len()];
    for i in 0..obs.len() {
        let c = obs.chan[i];
        let tau = obs.tau[i];
        let base = layout.offset(c);
        let mut v = params[base];
        if let Some(j) = jac.as_mut() {
            j[(i, base)] = 1.0;
        }
        for k in 0..n {
            let (a, w) = (params[layout.decay(k)], params[layout.omega(k)]);
            let (ia, ib) = (layout.cos_coeff(c, k), layout.sin_coeff(c, k));
            let (ca, cb) = (params[ia], params[ib]);
            let e = (-a * tau).exp();
            let (s, co) = (w * tau).sin_cos();
            let term = e * (ca * co + cb * s);
            v += term;
            if let Some(j) = jac.as_mut() {
                j[(i, layout.decay(k))] = -tau * term;
                j[(i, layout.omega(k))] = e * tau * (-ca * s + cb * co);
                j[(i, ia)] = e * co;
                j[(i, ib)] = e * s;
            }
        }
        m[i] = v;
    }
    m
}

/// Model values at every observation.
pub fn model(obs: &Obs, params: &[f64], layout: &Layout) -> Vec<f64> {
    model_into(obs, params, layout, None)
}

/// Model values and the Jacobian d model / d params.
pub fn model_and_jacobian(obs: &Obs, params: &[f64], layout: &Layout) -> (Vec<f64>, DMatrix<f64>) {
    let mut jac = DMatrix::<f64>::zeros(obs.len(), layout.len());
    let m = model_into(obs, params, layout, Some(&mut jac));
    (m, jac)
}

/// Offsets and coefficients by linear least squares for fixed poles.
pub fn linear_coefficients(
    obs: &Obs,
    poles: &[Pole],
    n_chan: usize,
) -> Result<Vec<f64>, NumericalFailure> {
    let layout = Layout::new(poles.len(), n_chan);
    let mut params = layout.pack(poles, &[], &[]);
    // one linear problem per channel, its unknowns the channel's block of
    // the layout: column j is parameter offset(c) + j
    let q = layout.channel_block();
    for c in 0..n_chan {
        let base = layout.offset(c);
        let idx: Vec<usize> = (0..obs.len()).filter(|&i| obs.chan[i] == c).collect();
        if idx.len() < q {
            return Err(NumericalFailure(format!(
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
                a[(r, layout.cos_coeff(c, k) - base)] = e * co;
                a[(r, layout.sin_coeff(c, k) - base)] = e * s;
            }
            b[r] = obs.y[i];
        }
        if !(a.iter().all(|v| v.is_finite()) && b.iter().all(|v| v.is_finite())) {
            return Err(NumericalFailure(
                "linear coefficients: non-finite basis (a pole out of range)".into(),
            ));
        }
        let x = a
            .svd(true, true)
            .solve(&b, 1e-12)
            .map_err(|e| NumericalFailure(format!("linear coefficients: {e}")))?;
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

/// The Jacobian with every row scaled by its channel's weight.
fn weighted_jacobian(obs: &Obs, params: &[f64], layout: &Layout, w: &[f64]) -> DMatrix<f64> {
    let (_, mut j) = model_and_jacobian(obs, params, layout);
    for i in 0..obs.len() {
        let wc = w[obs.chan[i]];
        for c in 0..layout.len() {
            j[(i, c)] *= wc;
        }
    }
    j
}

/// The weighted least-squares problem of one pass, for [`lm::solve`].
struct WeightedFit<'a> {
    obs: &'a Obs,
    layout: Layout,
    /// Per-channel weights 1 / sigma_c.
    w: &'a [f64],
}

impl lm::LeastSquares<Dyn> for WeightedFit<'_> {
    type Eval = ();

    fn evaluate(&self, x: &DVector<f64>) -> (f64, ()) {
        let m = model(self.obs, x.as_slice(), &self.layout);
        (weighted_cost(self.obs, &m, self.w), ())
    }

    fn normal_equations(&self, x: &DVector<f64>, _: ()) -> lm::NormalEquations<Dyn> {
        let (obs, w) = (self.obs, self.w);
        let (m, mut j) = model_and_jacobian(obs, x.as_slice(), &self.layout);
        let mut r = DVector::<f64>::zeros(obs.len());
        for i in 0..obs.len() {
            let wc = w[obs.chan[i]];
            r[i] = (obs.y[i] - m[i]) * wc;
            for c in 0..self.layout.len() {
                j[(i, c)] *= wc;
            }
        }
        lm::NormalEquations {
            jtj: j.transpose() * &j,
            rhs: j.transpose() * &r,
        }
    }

    /// Every parameter finite, and omega positive (the decay may go
    /// slightly negative in noise).
    fn admissible(&self, trial: &DVector<f64>) -> bool {
        !trial.iter().any(|v| !v.is_finite())
            && !(0..self.layout.components).any(|k| trial[self.layout.omega(k)] <= 0.0)
    }

    /// The cost no longer falls (relative 1e-14) or the poles no longer
    /// move (relative 1e-11).
    fn converged(&self, s: &lm::Step<'_, Dyn>) -> bool {
        let rel = (s.cost_before - s.cost_after) / s.cost_before.max(1e-300);
        let step_rel = (0..self.layout.pole_params())
            .map(|k| (s.delta[k] / s.from[k].abs().max(1e-12)).abs())
            .fold(0.0, f64::max);
        rel < 1e-14 || step_rel < 1e-11
    }
}

/// Levenberg-Marquardt from `params`, channel weights `w`, on the default
/// schedule ([`lm::Schedule::default`] is this fit's). Returns the
/// parameters, the weighted Jacobian at the solution and the iterations.
fn levenberg_marquardt(
    obs: &Obs,
    params: Vec<f64>,
    layout: Layout,
    w: &[f64],
) -> (Vec<f64>, DMatrix<f64>, usize) {
    let problem = WeightedFit { obs, layout, w };
    let out = lm::solve(
        &problem,
        DVector::from_vec(params),
        &lm::Schedule::default(),
    );
    let params = out.x.as_slice().to_vec();
    let j = weighted_jacobian(obs, &params, &layout, w);
    (params, j, out.iterations)
}

fn residual_std(obs: &Obs, params: &[f64], layout: &Layout) -> (Vec<f64>, Vec<usize>) {
    let (n, n_chan) = (layout.components, layout.channels);
    let m = model(obs, params, layout);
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
) -> Result<Fit, NumericalFailure> {
    let layout = Layout::new(start.len(), channels.len());
    let obs = Obs::new(time_s, channels, t_ref_s);
    let np = layout.len();
    if obs.len() < np + 2 {
        return Err(NumericalFailure(format!(
            "{} samples for {np} parameters",
            obs.len()
        )));
    }
    let p0 = linear_coefficients(&obs, start, layout.channels)?;
    // pass 1: equal weights scaled by the first residual level
    let (sd0, _) = residual_std(&obs, &p0, &layout);
    let w0 = weights(&sd0);
    let (p1, _, it1) = levenberg_marquardt(&obs, p0, layout, &w0);
    // pass 2: weights from the converged residuals
    let (sd1, _) = residual_std(&obs, &p1, &layout);
    let w1 = weights(&sd1);
    let (p, j, it2) = levenberg_marquardt(&obs, p1, layout, &w1);
    let (sd, samples) = residual_std(&obs, &p, &layout);
    // covariance: s^2 (J_w^T J_w)^-1 with s^2 the weighted residual variance
    let m = model(&obs, &p, &layout);
    let wrss = weighted_cost(&obs, &m, &w1);
    let s2 = wrss / (obs.len() as f64 - np as f64).max(1.0);
    let jtj = j.transpose() * &j;
    let inv = invert_spd(&jtj)?;
    let covariance = inv * s2;
    Ok(Fit {
        poles: layout.poles(&p),
        offsets: layout.offsets(&p),
        coeffs: layout.coeffs(&p),
        layout,
        t_ref_s,
        covariance,
        residual_std: sd,
        samples,
        iterations: it1 + it2,
    })
}

/// Inverse of a symmetric positive (semi)definite matrix, by Cholesky with
/// Jacobi scaling (the columns differ by orders of magnitude).
pub fn invert_spd(a: &DMatrix<f64>) -> Result<DMatrix<f64>, NumericalFailure> {
    if a.iter().any(|v| !v.is_finite()) {
        return Err(NumericalFailure(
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
            .map_err(|e| NumericalFailure(format!("covariance: {e}")))?,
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
    fn layout_packs_every_parameter_once_and_unpacks_it() {
        let l = Layout::new(2, 3);
        assert_eq!(l.len(), 4 + 3 * 5);
        let mut seen = vec![false; l.len()];
        for k in 0..2 {
            for i in [l.decay(k), l.omega(k)] {
                assert!(!seen[i]);
                seen[i] = true;
            }
        }
        for c in 0..3 {
            assert!(!seen[l.offset(c)]);
            seen[l.offset(c)] = true;
            for k in 0..2 {
                for i in [l.cos_coeff(c, k), l.sin_coeff(c, k)] {
                    assert!(!seen[i]);
                    seen[i] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        let poles = vec![Pole::from_modal(0.9, 0.01), Pole::from_modal(1.6, 0.02)];
        let offsets = vec![0.1, -0.2, 0.3];
        let coeffs: Vec<Vec<(f64, f64)>> = (0..3)
            .map(|c| (0..2).map(|k| (c as f64 + 0.5, k as f64 - 0.25)).collect())
            .collect();
        let p = l.pack(&poles, &offsets, &coeffs);
        assert_eq!(l.poles(&p), poles);
        assert_eq!(l.offsets(&p), offsets);
        assert_eq!(l.coeffs(&p), coeffs);
        // the documented order: poles first, then each channel's block
        assert_eq!(p[0], poles[0].decay_per_s);
        assert_eq!(p[4], offsets[0]);
        assert_eq!(p[4 + 5], offsets[1]);
    }

    #[test]
    fn spd_inverse_of_badly_scaled_matrix() {
        let a = DMatrix::from_row_slice(2, 2, &[1e12, 1e3, 1e3, 1e-2]);
        let i = invert_spd(&a).unwrap();
        let e = &a * &i - DMatrix::<f64>::identity(2, 2);
        assert!(e.abs().max() < 1e-9, "{e}");
    }
}
