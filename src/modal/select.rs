//! Which products and drifts the record demands (the free-decay
//! estimator's steps 2 and 3, [`super::estimator`]).
//!
//! Products ([`super::products`]): the candidates are the combinations of
//! order 2 up to 5 (one or two modes; 3 for three or four modes, 2 beyond)
//! of the modes (2 f1, f1 + f2, f2 - f1, f1 - f1, 3 f1, ..), below 0.45 of
//! the sampling rate and at least [`MIN_SEPARATION_LOBES`] / T from DC and
//! from every line in the model. Each is tested against the current model
//! by a score (Lagrange-multiplier) test: the chi-square of the residual's
//! projection on the candidate's columns (all channels; the columns
//! projected off the model's own), beyond the 1 - [`PRODUCT_FALSE_ALARM`]
//! quantile of its degrees of freedom, the statistic first divided by the
//! residual's power near the candidate's frequency over its mean (so that
//! a coloured residual is not taken for products, [`MIN_COLOUR`]). Each
//! round adds the significant
//! candidates strongest first, skipping any within 2 / T of one added in
//! the same round (two nearly collinear lines would share one line's
//! evidence; the next round, against the refitted model, decides the
//! second), and refits everything jointly with the products' poles tied to
//! the modes'. Rounds go on until no candidate is significant.
//!
//! Drifts: every mode's frequency linear in its squared envelope
//! ([`super::fit`]), kept where the drift stands [`DRIFT_Z`] sigma from
//! zero.

use super::fit::{self, Fit, Layout, Obs, Start};
use super::products::{self, Combination};
use super::sandwich;
use super::segment::Segment;
use super::spectrum::FftPlans;
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// A candidate product enters when its score statistic exceeds this tail
/// probability's quantile (white residuals): a few percent of pure-noise
/// records gain one spurious product over the 30 candidates of two modes.
pub(crate) const PRODUCT_FALSE_ALARM: f64 = 1e-3;

/// Products closer than this many 1 / T to another line (or to DC) are
/// not tried: the two would be nearly collinear over the segment.
pub(crate) const MIN_SEPARATION_LOBES: f64 = 0.7;

/// A drift is kept when it stands this many sigma from zero.
pub(crate) const DRIFT_Z: f64 = 4.0;

/// The score statistic is divided by the residual's power at the
/// candidate's frequency over its mean ([`sandwich::power_ratio`]: a
/// coloured residual, loud at low frequency, would otherwise pass for
/// products there), that ratio floored at this.
pub(crate) const MIN_COLOUR: f64 = 0.25;

/// At most this many products in a model.
pub(crate) const MAX_PRODUCTS: usize = 16;

/// At most this many rounds of product selection.
const MAX_ROUNDS: usize = 8;

/// Chi-square of component `k`'s 2 C coefficients against their covariance.
pub(crate) fn component_chi2(f: &Fit, k: usize) -> f64 {
    let idx = f.layout.coeff_indices(k);
    let n = idx.len();
    let cov = nalgebra::DMatrix::from_fn(n, n, |i, j| f.covariance[(idx[i], idx[j])]);
    let p = f.params();
    let b = nalgebra::DVector::from_fn(n, |i, _| p[idx[i]]);
    match fit::invert_spd(&cov) {
        Ok(inv) => (b.transpose() * inv * &b)[(0, 0)],
        Err(_) => 0.0,
    }
}

/// The upper `p` quantile of the chi-square distribution with `dof`
/// degrees of freedom.
pub(crate) fn chi2_quantile(dof: usize, p: f64) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    match ChiSquared::new(dof.max(1) as f64) {
        Ok(d) => d.inverse_cdf(1.0 - p.clamp(1e-300, 1.0)),
        Err(_) => f64::INFINITY,
    }
}

/// The highest order of product tried with `modes` modes.
fn max_order(modes: usize) -> u32 {
    match modes {
        1 | 2 => 5,
        3 | 4 => 3,
        _ => 2,
    }
}

/// Line frequencies (Hz) of every component of `f`.
fn present_hz(f: &Fit) -> Vec<f64> {
    f.component_poles()
        .iter()
        .map(|p| p.omega_rad_s / std::f64::consts::TAU)
        .collect()
}

/// The candidates that may enter `cur`: not in it yet, of the modes
/// `tied` marks only (an expected line forms no products), zero-frequency
/// products, or lines below 0.45 of the rate and at least
/// [`MIN_SEPARATION_LOBES`] / T from DC and from every line of `cur`.
fn candidates(cur: &Fit, seg: &Segment, tied: &[bool]) -> Vec<Combination> {
    let sep = MIN_SEPARATION_LOBES / seg.duration_s;
    let nyq = 0.45 * seg.rate_hz();
    let present = present_hz(cur);
    let tied_modes = (0..cur.modes())
        .filter(|&i| tied.get(i).copied().unwrap_or(true))
        .count();
    (2..=max_order(tied_modes))
        .flat_map(|o| products::of_order(o, &cur.poles))
        .filter(|c| !cur.layout.products.contains(c))
        .filter(|c| {
            (0..c.n.len())
                .all(|i| tied.get(i).copied().unwrap_or(true) || (c.n[i] == 0 && c.pairs[i] == 0))
        })
        .filter(|c| {
            let f = c.omega_rad_s(&cur.poles) / std::f64::consts::TAU;
            c.is_dc() || (f > sep && f < nyq && present.iter().all(|g| (g - f).abs() >= sep))
        })
        .collect()
}

/// Score statistics of `cands` against the fitted model `cur`: for each,
/// u^T A^-1 u / s^2 with u the weighted residual's projection on the
/// candidate's columns and A their Gram matrix, both with the model's own
/// columns projected out; and its degrees of freedom.
fn score_tests(
    obs: &Obs,
    cur: &Fit,
    cands: &[Combination],
    seg: &Segment,
    plans: &mut FftPlans,
) -> Vec<(f64, usize)> {
    let freqs: Vec<f64> = cands
        .iter()
        .map(|c| c.omega_rad_s(&cur.poles) / std::f64::consts::TAU)
        .collect();
    let colour = sandwich::power_ratio(seg, obs, cur, &freqs, plans);
    let params = cur.params();
    let l = &cur.layout;
    let (info, jtr) = fit::normal_equations(obs, &params, l, &cur.weights);
    let Ok(ginv) = fit::invert_spd(&info) else {
        return cands.iter().map(|_| (0.0, 1)).collect();
    };
    let mut sums: Vec<CandidateSums> = cands
        .iter()
        .map(|c| CandidateSums::new(cur, c, l.len()))
        .collect();
    // one pass over the observations, block by block: the model's weighted
    // Jacobian and residual, and each candidate's weighted columns there
    let mut rss = 0.0;
    for rows in fit::blocks(obs.len()) {
        let (r, jw) = fit::weighted_block(obs, &params, l, &cur.weights, rows.clone());
        rss += r.norm_squared();
        for s in &mut sums {
            s.add(obs, cur, rows.clone(), &r, &jw);
        }
    }
    let dof_total = (obs.len() as f64 - l.len() as f64).max(1.0);
    let s2 = rss / dof_total;
    sums.iter()
        .enumerate()
        .map(|(i, s)| {
            let a = &s.xtx - s.jtx.transpose() * &ginv * &s.jtx;
            let u = &s.xtr - s.jtx.transpose() * &ginv * &jtr;
            let stat = match fit::invert_spd(&a) {
                Ok(ai) => (u.transpose() * ai * &u)[(0, 0)] / s2.max(1e-300),
                Err(_) => 0.0,
            };
            (stat / colour[i].max(MIN_COLOUR), s.xtx.ncols())
        })
        .collect()
}

/// What the score test of one candidate needs from the weighted columns X
/// it would add to the model (its coefficients in every channel, at the
/// model's poles), summed block by block: J_w^T X, X^T X, X^T r_w.
struct CandidateSums {
    layout: Layout,
    params: Vec<f64>,
    /// X's columns in `layout`.
    cols: Vec<usize>,
    jtx: DMatrix<f64>,
    xtx: DMatrix<f64>,
    xtr: DVector<f64>,
}

impl CandidateSums {
    fn new(cur: &Fit, c: &Combination, model_params: usize) -> Self {
        let mut products = cur.layout.products.clone();
        products.push(c.clone());
        let layout = Layout::new(cur.modes(), cur.layout.channels)
            .with_products(products)
            .with_drift(cur.layout.drift.clone(), cur.layout.drift_ref_s);
        let params = layout.pack(&cur.poles, &cur.drift_rad_s, &cur.offsets, &cur.coeffs);
        let cols = layout.coeff_indices(layout.component_count() - 1);
        let k = cols.len();
        CandidateSums {
            layout,
            params,
            cols,
            jtx: DMatrix::zeros(model_params, k),
            xtx: DMatrix::zeros(k, k),
            xtr: DVector::zeros(k),
        }
    }

    /// Add the observations `rows` (the model's weighted residual `r` and
    /// Jacobian `jw` there).
    fn add(
        &mut self,
        obs: &Obs,
        cur: &Fit,
        rows: Range<usize>,
        r: &DVector<f64>,
        jw: &DMatrix<f64>,
    ) {
        let (_, jx) = fit::weighted_block(obs, &self.params, &self.layout, &cur.weights, rows);
        let x = DMatrix::from_fn(jx.nrows(), self.cols.len(), |i, j| jx[(i, self.cols[j])]);
        self.jtx.gemm_tr(1.0, jw, &x, 1.0);
        self.xtx.gemm_tr(1.0, &x, &x, 1.0);
        self.xtr.gemv_tr(1.0, &x, r, 1.0);
    }
}

/// Step 2 of the free-decay model: the products the record demands (see
/// the module documentation), of the modes `tied` marks (all when it is
/// shorter than the modes).
pub(crate) fn add_products(obs: &Obs, fit: Fit, seg: &Segment, tied: &[bool]) -> Fit {
    if fit.modes() == 0 {
        return fit;
    }
    let mut cur = fit;
    let mut plans = FftPlans::new();
    for _ in 0..MAX_ROUNDS {
        let room = MAX_PRODUCTS.saturating_sub(cur.layout.products.len());
        if room == 0 || crate::progress::cancel_requested() {
            break;
        }
        let cands = candidates(&cur, seg, tied);
        let stats = score_tests(obs, &cur, &cands, seg, &mut plans);
        let mut order: Vec<usize> = (0..cands.len())
            .filter(|&i| stats[i].0 > chi2_quantile(stats[i].1, PRODUCT_FALSE_ALARM))
            .collect();
        order.sort_by(|&i, &j| {
            let q = |k: usize| stats[k].0 / chi2_quantile(stats[k].1, PRODUCT_FALSE_ALARM);
            q(j).total_cmp(&q(i))
        });
        let near = 2.0 / seg.duration_s;
        let mut picked: Vec<Combination> = Vec::new();
        for i in order {
            let f = cands[i].omega_rad_s(&cur.poles);
            let clash = picked.iter().any(|p| {
                (p.is_dc() && cands[i].is_dc())
                    || (p.omega_rad_s(&cur.poles) - f).abs() / std::f64::consts::TAU < near
            });
            if !clash && picked.len() < room {
                picked.push(cands[i].clone());
            }
        }
        if picked.is_empty() {
            break;
        }
        let products: Vec<Combination> =
            cur.layout.products.iter().cloned().chain(picked).collect();
        match refit(obs, &cur, products, &cur.layout.drift, seg) {
            Ok(f) => cur = f,
            Err(_) => break,
        }
    }
    cur
}

/// `from`'s modes (poles and drifts) refitted with `products` and the
/// drift flags `drift`.
fn refit(
    obs: &Obs,
    from: &Fit,
    products: Vec<Combination>,
    drift: &[bool],
    seg: &Segment,
) -> Result<Fit, super::NumericalFailure> {
    let layout = Layout::new(from.modes(), from.layout.channels)
        .with_products(products)
        .with_drift(drift.to_vec(), 0.5 * (seg.to_s - seg.from_s));
    fit::fit_model(
        obs,
        &layout,
        &Start {
            poles: from.poles.clone(),
            drift_rad_s: from.drift_rad_s.clone(),
        },
        seg.from_s,
    )
}

/// Step 3 of the free-decay model: the drifts the record demands, tried
/// for the modes `tied` marks (all when it is shorter than the modes).
pub(crate) fn add_drift(obs: &Obs, fit: Fit, seg: &Segment, tied: &[bool]) -> Fit {
    let m = fit.modes();
    if m == 0 {
        return fit;
    }
    let tried: Vec<bool> = (0..m)
        .map(|k| tied.get(k).copied().unwrap_or(true))
        .collect();
    if !tried.iter().any(|&t| t) {
        return fit;
    }
    let products = fit.layout.products.clone();
    let Ok(trial) = refit(obs, &fit, products.clone(), &tried, seg) else {
        return fit;
    };
    let keep: Vec<bool> = (0..m)
        .map(|k| {
            if !tried[k] {
                return false;
            }
            let i = trial.layout.drift_index(k).unwrap_or(0);
            let sd = trial.covariance[(i, i)].max(0.0).sqrt();
            sd > 0.0 && (trial.drift_rad_s[k] / sd).abs() > DRIFT_Z
        })
        .collect();
    if keep == tried {
        return trial;
    }
    if !keep.iter().any(|&k| k) {
        return fit;
    }
    refit(obs, &trial, products, &keep, seg).unwrap_or(fit)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn chi_square_quantiles() {
        // tables: chi2(4) upper 1e-3 = 18.467, chi2(60) upper 1e-3 = 99.607,
        // chi2(2) upper 0.05 = 5.991
        assert!((chi2_quantile(4, 1e-3) / 18.467 - 1.0).abs() < 1e-4);
        assert!((chi2_quantile(60, 1e-3) / 99.607 - 1.0).abs() < 1e-4);
        assert!((chi2_quantile(2, 0.05) - 5.991).abs() < 1e-3);
    }
}
