//! Covariance-driven stochastic subspace identification (SSI-cov; Peeters
//! & De Roeck 1999), the output-only estimator: for records that are not
//! free decays (a structure shaken by hand, an arm driven by its motors),
//! where the excitation is unknown but broadband.
//!
//! Why SSI-cov rather than NExT-ERA: both realise a state-space model from
//! the output covariances R_k = E[y_{t+k} y_t^T]; SSI-cov does it from one
//! SVD of the block Toeplitz matrix of R_1 .. R_{2i-1}, from which the poles
//! of every model order follow by truncation, which is what the
//! stabilization diagram needs, and it uses every channel as a reference
//! without picking one.
//!
//! The steps:
//! 1. [`prepare`]: the uniform grid's channels, block-averaged down to about
//!    [`SAMPLES_PER_PERIOD`] samples per period of the highest line (a
//!    boxcar is a FIR filter: it adds zeros, no poles, and it turns white
//!    noise into noise correlated over less than one decimated lag, which
//!    R_1 .. do not see), linearly detrended;
//! 2. [`Covariances`]: the lagged products summed per time block
//!    ([`BLOCKS`] blocks; the sums over all blocks are the full record's);
//! 3. [`Subspace`]: T = U S V^T of the block Toeplitz matrix; for order n,
//!    the observability matrix O = U_n S_n^1/2, A = pinv(O_up) O_down,
//!    C = O's first block row, G = the last block column of S_n^1/2 V_n^T;
//!    the eigenvalues mu of A give the poles ln(mu) / dt, the mode shapes
//!    are C psi, and each mode's share of every channel's variance is
//!    2 Re(phi_j gamma_j / mu) (gamma: the left eigenvector's projection of
//!    G), from R_k = C A^{k-1} G extrapolated to lag 0;
//! 4. modes: columns of stable poles over orders 2 .. 2 [`MAX_PAIRS`]
//!    ([`super::stabilization`]'s criteria), each taken at the median order
//!    of its column;
//! 5. sigma: the delete-one-block jackknife over the [`BLOCKS`] time blocks
//!    (each replicate's covariances from the other blocks' sums, its pole
//!    at the same order nearest the full record's):
//!    var = (B - 1) / B sum (theta_b - mean)^2. It holds for whatever the
//!    record holds (coloured noise, non-white excitation, a slight
//!    nonstationarity) as long as the blocks are longer than the modes'
//!    correlation time 1 / (xi omega): the output-only counterpart of the
//!    free-decay path's sandwich sigma, which takes the residual's spectrum
//!    as it is found ([`super::sandwich`]).

use super::pencil::Pole;
use super::stabilization::{self, Stability, Stabilization, StabilizationPole};
use crate::numeric::svd;
use nalgebra::{Complex, DMatrix, DVector};

/// Decimate to about this many samples per period of the highest line.
pub(crate) const SAMPLES_PER_PERIOD: f64 = 10.0;
/// Time blocks of the jackknife.
pub(crate) const BLOCKS: usize = 12;
/// Highest number of pole pairs (model order 2 MAX_PAIRS).
pub(crate) const MAX_PAIRS: usize = stabilization::MAX_PAIRS;
/// A mode is a column with stable poles at no fewer than this many orders.
pub(crate) const MIN_STABLE: usize = 5;
/// At most this many rows of the block Toeplitz matrix.
pub(crate) const MAX_ROWS: usize = 640;

type C64 = Complex<f64>;

/// The channels as the estimator uses them.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// Block-averaged, detrended channels.
    pub(crate) y: Vec<Vec<f64>>,
    /// Their sample interval (s).
    pub(crate) dt_s: f64,
    /// Samples averaged into one.
    pub(crate) decimation: usize,
    /// Block rows i of the Toeplitz matrix (lags 1 .. 2 i - 1).
    pub(crate) block_rows: usize,
}

/// Step 1 for `grid_channels` (uniform, `dt_s`, NaN-free), each divided
/// by its `scale` (as it is averaged: no scaled copy of the record is
/// made), lines between `f_low_hz` and `f_top_hz`. Err((samples,
/// needed)): too few samples after decimation (4 [`BLOCKS`] block rows at
/// least).
pub(crate) fn prepare(
    grid_channels: &[Vec<f64>],
    scale: &[f64],
    dt_s: f64,
    f_low_hz: f64,
    f_top_hz: f64,
) -> Result<Prepared, (usize, usize)> {
    let n = grid_channels.iter().map(|c| c.len()).min().unwrap_or(0);
    let l = grid_channels.len();
    let d = ((1.0 / dt_s / (SAMPLES_PER_PERIOD * f_top_hz.max(1e-9))).floor() as usize).max(1);
    let m = n / d;
    let y: Vec<Vec<f64>> = grid_channels
        .iter()
        .zip(scale)
        .map(|(c, s)| {
            let avg: Vec<f64> = (0..m)
                .map(|k| c[k * d..(k + 1) * d].iter().map(|v| v / s).sum::<f64>() / d as f64)
                .collect();
            detrended(&avg)
        })
        .collect();
    let ddt = dt_s * d as f64;
    let by_order = (2 * MAX_PAIRS).div_ceil(l) + 1;
    let by_period = (2.0 / (f_low_hz.max(1e-9) * ddt)).ceil() as usize;
    let i = by_order.max(by_period).min((MAX_ROWS / l).max(by_order));
    if m < 4 * BLOCKS * i.max(1) || l == 0 {
        return Err((m, 4 * BLOCKS * i.max(1)));
    }
    Ok(Prepared {
        y,
        dt_s: ddt,
        decimation: d,
        block_rows: i,
    })
}

/// `y` minus its least-squares line (also the drift's first step,
/// [`super::drift::remove`]).
pub(crate) fn detrended(y: &[f64]) -> Vec<f64> {
    let n = y.len() as f64;
    let tm = (n - 1.0) / 2.0;
    let ym = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (k, v) in y.iter().enumerate() {
        let t = k as f64 - tm;
        sxy += t * (v - ym);
        sxx += t * t;
    }
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    y.iter()
        .enumerate()
        .map(|(k, v)| v - ym - b * (k as f64 - tm))
        .collect()
}

/// Lagged products y_{t+k} y_t^T summed over t in each time block.
#[derive(Debug, Clone)]
pub(crate) struct Covariances {
    l: usize,
    max_lag: usize,
    /// [block][lag][a * l + c]
    sums: Vec<Vec<Vec<f64>>>,
    /// [block][lag]: the number of products.
    counts: Vec<Vec<f64>>,
}

impl Covariances {
    /// Sums for lags 0 ..= `max_lag` over `blocks` equal time blocks.
    pub(crate) fn new(y: &[Vec<f64>], max_lag: usize, blocks: usize) -> Self {
        let l = y.len();
        let n = y.iter().map(|c| c.len()).min().unwrap_or(0);
        let mut sums = vec![vec![vec![0.0; l * l]; max_lag + 1]; blocks];
        let mut counts = vec![vec![0.0; max_lag + 1]; blocks];
        for b in 0..blocks {
            let (t0, t1) = (b * n / blocks, (b + 1) * n / blocks);
            for (k, (s, cnt)) in sums[b].iter_mut().zip(counts[b].iter_mut()).enumerate() {
                let t_end = t1.min(n.saturating_sub(k));
                if t_end <= t0 {
                    continue;
                }
                *cnt = (t_end - t0) as f64;
                for a in 0..l {
                    let ya = &y[a][t0 + k..t_end + k];
                    for c in 0..l {
                        let yc = &y[c][t0..t_end];
                        s[a * l + c] += ya.iter().zip(yc).map(|(p, q)| p * q).sum::<f64>();
                    }
                }
            }
        }
        Covariances {
            l,
            max_lag,
            sums,
            counts,
        }
    }

    /// R_0 .. R_max_lag from every block but `skip`.
    pub(crate) fn lags(&self, skip: Option<usize>) -> Vec<DMatrix<f64>> {
        let l = self.l;
        (0..=self.max_lag)
            .map(|k| {
                let mut s = vec![0.0; l * l];
                let mut cnt = 0.0;
                for (b, (bs, bc)) in self.sums.iter().zip(&self.counts).enumerate() {
                    if Some(b) == skip {
                        continue;
                    }
                    for (x, v) in s.iter_mut().zip(&bs[k]) {
                        *x += v;
                    }
                    cnt += bc[k];
                }
                DMatrix::from_row_slice(l, l, &s) / cnt.max(1.0)
            })
            .collect()
    }

    /// Time blocks.
    pub(crate) fn blocks(&self) -> usize {
        self.sums.len()
    }
}

/// One pole of an order, with its shape and variance shares.
#[derive(Debug, Clone)]
pub(crate) struct SsiPole {
    pub(crate) pole: Pole,
    /// C psi: the complex shape over the channels.
    pub(crate) shape: Vec<C64>,
    /// The mode's (pole pair's) share of each channel's variance.
    pub(crate) variance: Vec<f64>,
}

/// The SVD of the block Toeplitz matrix, from which every order follows.
pub(crate) struct Subspace {
    u: DMatrix<f64>,
    s: DVector<f64>,
    v_t: DMatrix<f64>,
    l: usize,
    i: usize,
    dt_s: f64,
}

impl Subspace {
    /// From R_0 .. R_{2i-1} (`lags`), `i` block rows.
    pub(crate) fn new(lags: &[DMatrix<f64>], i: usize, dt_s: f64) -> Option<Self> {
        let l = lags.first()?.nrows();
        if lags.len() < 2 * i || i < 2 {
            return None;
        }
        let t = DMatrix::from_fn(l * i, l * i, |r, c| {
            let (a, b) = (r / l, c / l);
            lags[i + a - b][(r % l, c % l)]
        });
        let svd = svd::svd(&t).ok()?;
        let (u, v_t) = (svd.u?, svd.v_t?);
        // the singular values come sorted, largest first (numeric::svd)
        Some(Subspace {
            u,
            s: svd.singular_values,
            v_t,
            l,
            i,
            dt_s,
        })
    }

    /// Highest order the Toeplitz matrix supports.
    pub(crate) fn max_order(&self) -> usize {
        (self.l * (self.i - 1)).min(2 * MAX_PAIRS)
    }

    /// The oscillating poles (0 < omega < pi / dt) of order `n`.
    pub(crate) fn poles(&self, n: usize) -> Vec<SsiPole> {
        let (l, i) = (self.l, self.i);
        if n == 0 || n > self.max_order() {
            return Vec::new();
        }
        let sq: Vec<f64> = self.s.iter().take(n).map(|v| v.max(0.0).sqrt()).collect();
        let o = DMatrix::from_fn(l * i, n, |r, c| self.u[(r, c)] * sq[c]);
        let g = DMatrix::from_fn(n, l, |r, c| sq[r] * self.v_t[(r, (i - 1) * l + c)]);
        let o_up = o.rows(0, (i - 1) * l).into_owned();
        let o_down = o.rows(l, (i - 1) * l).into_owned();
        let Ok(a) = svd::solve(&o_up, &o_down, 1e-12) else {
            return Vec::new();
        };
        let cm = o.rows(0, l).into_owned();
        let ac = a.map(|x| C64::new(x, 0.0));
        let at = ac.transpose();
        let (cc, gc) = (cm.map(|x| C64::new(x, 0.0)), g.map(|x| C64::new(x, 0.0)));
        let mut out = Vec::new();
        for mu in a.complex_eigenvalues().iter() {
            if mu.im <= 1e-12 || mu.norm() <= 0.0 {
                continue;
            }
            let lam = mu.ln() / self.dt_s;
            let psi = null_vector(&ac, *mu);
            let w = null_vector(&at, mu.conj());
            let phi = &cc * &psi;
            let denom = w.adjoint() * &psi;
            let gamma = (w.adjoint() * &gc) / denom[(0, 0)];
            let variance = (0..l)
                .map(|j| 2.0 * (phi[j] * gamma[(0, j)] / mu).re)
                .collect();
            out.push(SsiPole {
                pole: Pole {
                    decay_per_s: -lam.re,
                    omega_rad_s: lam.im,
                },
                shape: phi.iter().copied().collect(),
                variance,
            });
        }
        out.sort_by(|p, q| p.pole.omega_rad_s.total_cmp(&q.pole.omega_rad_s));
        out
    }
}

/// The unit vector v minimising |(m - mu I) v|.
fn null_vector(m: &DMatrix<C64>, mu: C64) -> DVector<C64> {
    let n = m.nrows();
    let shifted = m - DMatrix::<C64>::identity(n, n) * mu;
    let Ok(svd) = svd::svd(&shifted) else {
        return DVector::from_element(n, C64::new(0.0, 0.0));
    };
    let k = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(k, _)| k);
    match svd.v_t {
        Some(vt) => vt.row(k).adjoint(),
        None => DVector::from_element(n, C64::new(0.0, 0.0)),
    }
}

/// Poles of every order 2, 4, .. of `sub`, marked by
/// [`stabilization::stability`].
pub(crate) fn diagram(sub: &Subspace) -> (Stabilization, Vec<(usize, Vec<SsiPole>)>) {
    let mut out = Stabilization {
        max_frequency_hz: 0.5 / sub.dt_s,
        frequency_tolerance: stabilization::FREQ_TOL,
        damping_tolerance: stabilization::DAMPING_TOL,
        mac_min: stabilization::MAC_MIN,
        ..Default::default()
    };
    let mut all = Vec::new();
    let mut prev: Vec<(Pole, Vec<C64>)> = Vec::new();
    for order in (2..=sub.max_order()).step_by(2) {
        if crate::progress::cancel_requested() {
            break; // identify() returns Error::Cancelled
        }
        let poles = sub.poles(order);
        out.orders.push(order);
        for p in &poles {
            out.poles.push(StabilizationPole {
                order,
                frequency_hz: p.pole.natural_frequency_hz(),
                damping_ratio: p.pole.damping_ratio(),
                stability: stabilization::stability(&p.pole, &p.shape, &prev),
            });
        }
        prev = poles.iter().map(|p| (p.pole, p.shape.clone())).collect();
        all.push((order, poles));
    }
    (out, all)
}

/// A mode chosen from the diagram: its pole at the median order of its
/// column of stable poles.
#[derive(Debug, Clone)]
pub(crate) struct Column {
    pub(crate) order: usize,
    pub(crate) pole: SsiPole,
    /// Orders at which the column is stable.
    pub(crate) stable_orders: usize,
}

/// Step 4: columns of stable poles (consecutive in frequency within
/// [`stabilization::FREQ_TOL`]), with at least [`MIN_STABLE`] of them and
/// a damping ratio above 0 and no more than [`super::estimator::MAX_DAMPING`]
/// (a wider pole is noise or a filter's, never a mode), whose share of the
/// (scaled) channels' variance, summed, is positive; the `max_modes`
/// longest, by frequency.
pub(crate) fn columns(
    d: &Stabilization,
    all: &[(usize, Vec<SsiPole>)],
    max_modes: usize,
) -> Vec<Column> {
    let mut stable: Vec<&StabilizationPole> = d
        .poles
        .iter()
        .filter(|p| {
            p.stability == Stability::Stable
                && p.damping_ratio > 0.0
                && p.damping_ratio <= super::estimator::MAX_DAMPING
        })
        .collect();
    stable.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    let mut groups: Vec<Vec<&StabilizationPole>> = Vec::new();
    for p in stable {
        match groups.last_mut() {
            Some(g)
                if g.last().is_some_and(|q| {
                    p.frequency_hz - q.frequency_hz <= stabilization::FREQ_TOL * p.frequency_hz
                }) =>
            {
                g.push(p)
            }
            _ => groups.push(vec![p]),
        }
    }
    let mut cols: Vec<Column> = groups
        .into_iter()
        .filter_map(|mut g| {
            g.sort_by_key(|p| p.order);
            g.dedup_by_key(|p| p.order);
            if g.len() < MIN_STABLE {
                return None;
            }
            let mid = g[g.len() / 2];
            let (_, poles) = all.iter().find(|(o, _)| *o == mid.order)?;
            let pole = nearest(poles, mid.frequency_hz, stabilization::FREQ_TOL)?;
            // a mode of a stationary response adds to the variance; a
            // column whose share of it is negative is a model-order
            // artefact (noise fitted at high orders), not a mode
            if pole.variance.iter().sum::<f64>() <= 0.0 {
                return None;
            }
            Some(Column {
                order: mid.order,
                pole: pole.clone(),
                stable_orders: g.len(),
            })
        })
        .collect();
    cols.sort_by_key(|c| std::cmp::Reverse(c.stable_orders));
    cols.truncate(max_modes);
    cols.sort_by(|a, b| a.pole.pole.omega_rad_s.total_cmp(&b.pole.pole.omega_rad_s));
    cols
}

/// The pole of `poles` nearest `f_hz` in natural frequency, within `tol`
/// (relative).
pub(crate) fn nearest(poles: &[SsiPole], f_hz: f64, tol: f64) -> Option<&SsiPole> {
    poles
        .iter()
        .min_by(|a, b| {
            (a.pole.natural_frequency_hz() - f_hz)
                .abs()
                .total_cmp(&(b.pole.natural_frequency_hz() - f_hz).abs())
        })
        .filter(|p| (p.pole.natural_frequency_hz() - f_hz).abs() <= tol * f_hz)
}

/// The delete-one-block jackknife std of (natural frequency, damping
/// ratio) for each of `cols`, from `cov`'s blocks; NaN where fewer than
/// three replicates found the mode. Also the number of replicates that
/// found each.
pub(crate) fn jackknife(
    cov: &Covariances,
    prep: &Prepared,
    cols: &[Column],
) -> Vec<(f64, f64, usize)> {
    let b = cov.blocks();
    let mut reps: Vec<Vec<(f64, f64)>> = vec![Vec::new(); cols.len()];
    for skip in 0..b {
        let Some(sub) = Subspace::new(&cov.lags(Some(skip)), prep.block_rows, prep.dt_s) else {
            continue;
        };
        for (c, r) in cols.iter().zip(reps.iter_mut()) {
            let f = c.pole.pole.natural_frequency_hz();
            if let Some(p) = nearest(&sub.poles(c.order), f, 5.0 * stabilization::FREQ_TOL) {
                r.push((p.pole.natural_frequency_hz(), p.pole.damping_ratio()));
            }
        }
    }
    reps.iter()
        .map(|r| {
            let k = r.len();
            if k < 3 {
                return (f64::NAN, f64::NAN, k);
            }
            let kf = k as f64;
            let (mf, mx) = (
                r.iter().map(|v| v.0).sum::<f64>() / kf,
                r.iter().map(|v| v.1).sum::<f64>() / kf,
            );
            let vf = r.iter().map(|v| (v.0 - mf).powi(2)).sum::<f64>() * (kf - 1.0) / kf;
            let vx = r.iter().map(|v| (v.1 - mx).powi(2)).sum::<f64>() * (kf - 1.0) / kf;
            (vf.sqrt(), vx.sqrt(), k)
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// Two modes driven by white noise, exactly discretised (each mode an
    /// AR(2) with poles e^{s dt}), seen on two channels with white noise.
    fn record(n: usize, dt: f64, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let modes = [Pole::from_modal(0.9, 0.02), Pole::from_modal(1.6, 0.03)];
        let shapes = [[1.0, 0.6], [-0.4, 1.0]];
        let mut ch = vec![vec![0.0; n]; 2];
        for (p, s) in modes.iter().zip(&shapes) {
            let r = (-p.decay_per_s * dt).exp();
            let (a1, a2) = (2.0 * r * (p.omega_rad_s * dt).cos(), -r * r);
            let (mut x1, mut x2) = (0.0, 0.0);
            for k in 0..n {
                let e: f64 = StandardNormal.sample(&mut rng);
                let x = a1 * x1 + a2 * x2 + e;
                x2 = x1;
                x1 = x;
                for (c, sj) in ch.iter_mut().zip(s) {
                    c[k] += sj * x;
                }
            }
        }
        for c in ch.iter_mut() {
            for v in c.iter_mut() {
                let e: f64 = StandardNormal.sample(&mut rng);
                *v += 0.5 * e;
            }
        }
        ch
    }

    #[test]
    fn two_noise_driven_modes_are_found_with_their_damping_and_an_honest_sigma() {
        let dt = 1.0 / 25.0;
        let ch = record(60_000, dt, 11);
        let prep = prepare(&ch, &vec![1.0; ch.len()], dt, 0.9, 1.6).unwrap();
        let cov = Covariances::new(&prep.y, 2 * prep.block_rows, BLOCKS);
        let sub = Subspace::new(&cov.lags(None), prep.block_rows, prep.dt_s).unwrap();
        let (d, all) = diagram(&sub);
        let cols = columns(&d, &all, 4);
        assert_eq!(cols.len(), 2, "{cols:?}");
        let sig = jackknife(&cov, &prep, &cols);
        for ((c, (f, xi)), (sf, sx, k)) in cols.iter().zip([(0.9, 0.02), (1.6, 0.03)]).zip(sig) {
            let (fe, xe) = (
                c.pole.pole.natural_frequency_hz(),
                c.pole.pole.damping_ratio(),
            );
            assert_eq!(k, BLOCKS);
            // 2400 s, 2160 cycles of the first mode: within 3 sigma, and
            // sigma in its expected range (sqrt(xi / (pi f T)) relative)
            assert!((fe - f).abs() < 3.0 * sf, "{fe} vs {f} +- {sf}");
            assert!((xe - xi).abs() < 3.0 * sx, "{xe} vs {xi} +- {sx}");
            let expect = (xi / (std::f64::consts::PI * f * 2400.0)).sqrt() * f;
            assert!(sf > 0.3 * expect && sf < 3.0 * expect, "{sf} vs {expect}");
            // shapes: channel ratios as generated
            let ratio = (c.pole.shape[1] / c.pole.shape[0]).re;
            let want = if f < 1.0 { 0.6 } else { -2.5 };
            assert!((ratio - want).abs() < 0.05 * want.abs(), "{ratio}");
        }
    }
}
