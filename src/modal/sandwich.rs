//! Sigma that holds when the residual is not white: the sandwich
//! covariance of the fit with the residual's own spectrum as the meat.
//!
//! The least-squares estimate moves with the data as
//! theta - theta_0 = (J^T J)^-1 J^T e (J the weighted Jacobian, e the
//! weighted errors), so its covariance is
//!
//! Cov = (J^T J)^-1 J^T Sigma J (J^T J)^-1,
//!
//! which is the fit's white-residual covariance only when Sigma is
//! s^2 I. Here Sigma is the residual's covariance as found: stationary per
//! channel pair, estimated in the frequency domain. The residual (weighted,
//! on the segment's uniform grid, zero where a sample is missing) gives
//! cross-periodograms at the Fourier frequencies j / T; the bins within
//! [`EXCLUDE_LOBES`] / T of a fitted line (and of DC) are left out, because
//! the fit removed the noise's component along its own columns there (a
//! residual is always too quiet exactly where the model sits); the rest
//! are averaged over +-[`HALF_WIDTH_BINS`] bins (a Daniell window: about
//! 30 degrees of freedom). The meat J^T Sigma J is then the sum over
//! frequency of the Jacobian's spectrum weighted by that spectral matrix
//! (zero-padded to 2 N, so no lag wraps around). With several channels the
//! cross-spectra are kept (angles derived from the same tracked points
//! share their noise) up to [`MAX_CROSS_CHANNELS`] channels; beyond, each
//! channel's own spectrum only.
//!
//! A line that the model misses (a drift, an unfitted product) shows up as
//! residual power near the mode and widens that mode's sigma, which is
//! what it should do: such a residual moves the estimate as noise there
//! would. What it cannot see is an error the residual does not carry (a
//! model that fits the record well but means something else).
//!
//! Only the rows of the nonlinear parameters and the offsets are computed
//! ([`reported`]); the coefficients keep the white covariance.

use super::fit::{self, Fit, Obs};
use super::segment::Segment;
use super::spectrum::FftPlans;
use nalgebra::DMatrix;
use rustfft::num_complex::Complex64;

/// Bins within this many 1 / T of a fitted line or of DC are left out of
/// the residual's spectrum (the fit removed the noise there).
pub(crate) const EXCLUDE_LOBES: f64 = 1.0;
/// Half-width of the Daniell window over the residual's periodogram.
pub(crate) const HALF_WIDTH_BINS: usize = 8;
/// With more channels than this, cross-spectra are left out.
pub(crate) const MAX_CROSS_CHANNELS: usize = 8;

/// The parameters whose sandwich covariance is computed: the modes' poles
/// and drifts, and the offsets.
pub(crate) fn reported(fit: &Fit) -> Vec<usize> {
    let l = &fit.layout;
    (0..l.pole_params())
        .chain((0..l.channels).map(|c| l.offset(c)))
        .collect()
}

/// The sandwich covariance of [`reported`] (in that order), or None when
/// the record is too short for a spectrum (under 32 grid points).
pub(crate) fn covariance(
    seg: &Segment,
    obs: &Obs,
    fit: &Fit,
    plans: &mut FftPlans,
) -> Option<DMatrix<f64>> {
    let n = seg.grid_s.len();
    if n < 32 {
        return None;
    }
    let l = &fit.layout;
    let params = fit.params();
    let info = fit::information(obs, &params, l, &fit.weights);
    let inv = fit::invert_spd(&info).ok()?;
    let rows = reported(fit);
    // influence of every observation on the reported parameters, J_w G^T,
    // block by block (the Jacobian is never whole)
    // (each block of one channel, with the columns its rows touch)
    let mut z = DMatrix::<f64>::zeros(obs.len(), rows.len());
    fit::for_each_channel_block(obs, &params, l, &fit.weights, |b| {
        let n = b.jacobian.nrows();
        let gt = DMatrix::from_fn(b.columns.len(), rows.len(), |a, r| {
            inv[(rows[r], b.columns[a])]
        });
        z.rows_mut(b.first, n).gemm(1.0, b.jacobian, &gt, 0.0);
    });
    if crate::progress::cancel_requested() {
        return None; // identify() returns Error::Cancelled
    }
    let grid_k = grid_indices(seg, obs);
    let spec = {
        let m = fit::model(obs, &params, l);
        residual_spectrum(seg, obs, fit, &m, &grid_k, plans)
    };
    if crate::progress::cancel_requested() {
        return None;
    }
    Some(meat(&spec, &z, obs, &grid_k, n, l.channels, plans))
}

/// Grid index of every observation of `obs` on `seg`'s uniform grid.
fn grid_indices(seg: &Segment, obs: &Obs) -> Vec<usize> {
    let n = seg.grid_s.len();
    obs.tau
        .iter()
        .map(|t| ((t / seg.dt_s).round().max(0.0) as usize).min(n - 1))
        .collect()
}

/// The weighted residual's power at each of `freqs_hz` (smoothed, summed
/// over channels, the fitted lines' own bins left out as in
/// [`covariance`]) over its mean power: 1 everywhere for a white residual;
/// where it is above 1 a white-residual test there is too eager. 1 for
/// records too short for a spectrum.
pub(crate) fn power_ratio(
    seg: &Segment,
    obs: &Obs,
    fit: &Fit,
    freqs_hz: &[f64],
    plans: &mut FftPlans,
) -> Vec<f64> {
    let n = seg.grid_s.len();
    if n < 32 {
        return vec![1.0; freqs_hz.len()];
    }
    let m = fit::model(obs, &fit.params(), &fit.layout);
    let grid_k = grid_indices(seg, obs);
    let spec = residual_spectrum(seg, obs, fit, &m, &grid_k, plans);
    let tr: Vec<f64> = spec
        .s
        .iter()
        .map(|s| s.diagonal().iter().map(|v| v.re).sum())
        .collect();
    let kept: Vec<f64> = (0..tr.len())
        .filter(|&j| spec.keep[j])
        .map(|j| tr[j])
        .collect();
    let mean = kept.iter().sum::<f64>() / kept.len().max(1) as f64;
    let t = n as f64 * seg.dt_s;
    freqs_hz
        .iter()
        .map(|&f| {
            let x = (f * t).clamp(0.0, (tr.len() - 1) as f64);
            let k = x.floor() as usize;
            let k1 = (k + 1).min(tr.len() - 1);
            let v = tr[k] + (tr[k1] - tr[k]) * (x - k as f64);
            if mean > 0.0 {
                v / mean
            } else {
                1.0
            }
        })
        .collect()
}

/// The residual's smoothed cross-spectral matrix on the Fourier grid of
/// length n: `s[j]` (C x C, per-sample variance units), for j = 0 ..= n / 2.
struct ResidualSpectrum {
    n: usize,
    s: Vec<DMatrix<Complex64>>,
    cross: bool,
    /// Per bin: whether it is away from the fitted lines (and DC).
    keep: Vec<bool>,
}

fn residual_spectrum(
    seg: &Segment,
    obs: &Obs,
    fit: &Fit,
    model: &[f64],
    grid_k: &[usize],
    plans: &mut FftPlans,
) -> ResidualSpectrum {
    let (n, nc) = (seg.grid_s.len(), fit.layout.channels);
    let mut e = vec![vec![Complex64::new(0.0, 0.0); n]; nc];
    let mut present = vec![vec![false; n]; nc];
    for i in 0..obs.len() {
        let c = obs.chan[i];
        e[c][grid_k[i]] += (obs.y[i] - model[i]) * fit.weights[c];
        present[c][grid_k[i]] = true;
    }
    let fft = plans.forward(n);
    for ec in e.iter_mut() {
        fft.process(ec);
    }
    let cross = nc <= MAX_CROSS_CHANNELS;
    let joint = |c: usize, d: usize| {
        (0..n)
            .filter(|&k| present[c][k] && present[d][k])
            .count()
            .max(1) as f64
    };
    let half = n / 2;
    let t = n as f64 * seg.dt_s;
    let lines_hz: Vec<f64> = fit
        .component_poles()
        .iter()
        .map(|p| p.omega_rad_s / std::f64::consts::TAU)
        .chain(std::iter::once(0.0))
        .collect();
    let keep: Vec<bool> = (0..=half)
        .map(|j| {
            let f = j as f64 / t;
            lines_hz.iter().all(|g| (f - g).abs() * t >= EXCLUDE_LOBES)
        })
        .collect();
    let mut norm = DMatrix::<f64>::zeros(nc, nc);
    for c in 0..nc {
        for d in 0..nc {
            if c == d || cross {
                norm[(c, d)] = joint(c, d);
            }
        }
    }
    let raw = |j: usize| {
        DMatrix::from_fn(nc, nc, |c, d| {
            if c == d || cross {
                e[c][j] * e[d][j].conj() / norm[(c, d)]
            } else {
                Complex64::new(0.0, 0.0)
            }
        })
    };
    // each bin's raw matrix is made where a window needs it (not kept for
    // every bin: 2 MB at 10 minutes)
    let kept_raw = |j: usize| keep[j].then(|| raw(j));
    let s = (0..=half)
        .map(|j| smoothed(&kept_raw, half + 1, j, HALF_WIDTH_BINS, nc))
        .collect();
    ResidualSpectrum { n, s, cross, keep }
}

/// The mean of the kept raw matrices (`raws(k)`, None where a bin is left
/// out; bins 0 .. len) within +-`b` bins of `j` (the window shifted inside
/// the band at its ends, widened until it holds 2 b + 1).
fn smoothed(
    raws: &dyn Fn(usize) -> Option<DMatrix<Complex64>>,
    len: usize,
    j: usize,
    b: usize,
    nc: usize,
) -> DMatrix<Complex64> {
    let want = (2 * b + 1).min(len);
    let mut acc = DMatrix::<Complex64>::zeros(nc, nc);
    let mut count = 0usize;
    let (mut lo, mut hi) = (j as isize, j as isize);
    let add = |k: isize, acc: &mut DMatrix<Complex64>, count: &mut usize| {
        if k >= 0 && (k as usize) < len {
            if let Some(m) = raws(k as usize) {
                *acc += m;
                *count += 1;
            }
        }
    };
    add(j as isize, &mut acc, &mut count);
    while count < want && (lo > 0 || (hi as usize) + 1 < len) {
        lo -= 1;
        hi += 1;
        add(lo, &mut acc, &mut count);
        if count < want {
            add(hi, &mut acc, &mut count);
        }
    }
    if count > 0 {
        acc / Complex64::new(count as f64, 0.0)
    } else {
        acc
    }
}

/// sum over frequency of Z(f)^H S(f) Z(f): the sandwich covariance of the
/// reported parameters, Z the influence of each observation (rows: the
/// observations, columns: the reported parameters), zero-padded to 2 n.
///
/// Computed column by column with Parseval's theorem: for reported
/// parameter q, each channel's influence column is transformed once, the
/// spectral matrix applied bin by bin (Y_c = sum_d S_cd Z_dq, S at the
/// negative frequencies the conjugate of S at the positive ones), Y_c
/// transformed back, and the time-domain products with every influence
/// column of channel c summed. So each column is transformed once forward
/// and once back (2 C R transforms of length 2 n in all), and the memory is
/// C + 1 padded buffers (one with the cross-spectra left out), whatever the
/// record's length. The naive sum over every bin is the test's reference
/// (`meat_over_every_bin`).
fn meat(
    spec: &ResidualSpectrum,
    z: &DMatrix<f64>,
    obs: &Obs,
    grid_k: &[usize],
    n: usize,
    nc: usize,
    plans: &mut FftPlans,
) -> DMatrix<f64> {
    let nr = z.ncols();
    let np = 2 * n;
    let fwd = plans.forward(np);
    let inv = plans.inverse(np);
    let zero = Complex64::new(0.0, 0.0);
    let mut by_chan: Vec<Vec<usize>> = vec![Vec::new(); nc];
    for (i, &c) in obs.chan.iter().enumerate() {
        by_chan[c].push(i);
    }
    let held = if spec.cross { nc } else { 1 };
    let mut zhat = vec![vec![zero; np]; held];
    let mut y = vec![zero; np];
    let mut acc = DMatrix::<f64>::zeros(nr, nr);
    for q in 0..nr {
        for c in 0..nc {
            if crate::progress::cancel_requested() {
                return acc; // identify() returns Error::Cancelled
            }
            if spec.cross && c == 0 {
                for (d, buf) in zhat.iter_mut().enumerate() {
                    scatter(buf, z, q, &by_chan[d], grid_k);
                    plans.run(&fwd, buf);
                }
            } else if !spec.cross {
                scatter(&mut zhat[0], z, q, &by_chan[c], grid_k);
                plans.run(&fwd, &mut zhat[0]);
            }
            let ds: Vec<(usize, &[Complex64])> = if spec.cross {
                zhat.iter()
                    .enumerate()
                    .map(|(d, b)| (d, b.as_slice()))
                    .collect()
            } else {
                vec![(c, zhat[0].as_slice())]
            };
            applied(spec, c, &ds, &mut y);
            plans.run(&inv, &mut y);
            for &i in &by_chan[c] {
                let v = y[grid_k[i]].re;
                for r in 0..nr {
                    acc[(r, q)] += z[(i, r)] * v;
                }
            }
        }
    }
    acc / np as f64
}

/// Column `q` of `z` over the observations `rows` scattered onto the
/// zero-padded grid `buf`.
fn scatter(buf: &mut [Complex64], z: &DMatrix<f64>, q: usize, rows: &[usize], grid_k: &[usize]) {
    buf.fill(Complex64::new(0.0, 0.0));
    for &i in rows {
        buf[grid_k[i]] += z[(i, q)];
    }
}

/// y(j) = sum over (d, zd) of S_cd(j) zd(j) on the padded grid of length
/// 2 n: bin j <= n is bin j / 2 of the spectrum's (interpolated), bin
/// j > n the conjugate of bin 2 n - j's spectral matrix.
fn applied(spec: &ResidualSpectrum, c: usize, ds: &[(usize, &[Complex64])], y: &mut [Complex64]) {
    let np = y.len();
    let n = np / 2;
    let half = spec.n / 2;
    for (j, yj) in y.iter_mut().enumerate() {
        let (jj, conj) = if j <= n { (j, false) } else { (np - j, true) };
        let x = (jj as f64 / 2.0).min(half as f64);
        let k = (x.floor() as usize).min(half);
        let k1 = (k + 1).min(half);
        let t = x - k as f64;
        let mut sum = Complex64::new(0.0, 0.0);
        for &(d, zd) in ds {
            let s = spec.s[k][(c, d)] * (1.0 - t) + spec.s[k1][(c, d)] * t;
            let s = if conj { s.conj() } else { s };
            sum += s * zd[j];
        }
        *yj = sum;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The spectral matrix at fractional bin `x` (0 ..= n / 2) of the
    /// length-n grid, by linear interpolation.
    fn spectrum_at(spec: &ResidualSpectrum, x: f64) -> DMatrix<Complex64> {
        let half = spec.n / 2;
        let x = x.min(half as f64);
        let k = (x.floor() as usize).min(half);
        let k1 = (k + 1).min(half);
        let t = x - k as f64;
        &spec.s[k] * Complex64::new(1.0 - t, 0.0) + &spec.s[k1] * Complex64::new(t, 0.0)
    }

    /// The meat over every bin of the padded grid, the negative
    /// frequencies' spectral matrices conjugated: the definition that
    /// [`meat`] folds in half.
    #[allow(clippy::needless_range_loop)]
    fn meat_over_every_bin(
        spec: &ResidualSpectrum,
        z: &DMatrix<f64>,
        obs: &Obs,
        grid_k: &[usize],
        nc: usize,
    ) -> DMatrix<f64> {
        let (n, nr) = (spec.n, z.ncols());
        let np = 2 * n;
        let mut plans = FftPlans::new();
        let fft = plans.forward(np);
        let mut zhat = vec![vec![vec![Complex64::new(0.0, 0.0); np]; nr]; nc];
        for i in 0..obs.len() {
            for r in 0..nr {
                zhat[obs.chan[i]][r][grid_k[i]] += z[(i, r)];
            }
        }
        for zc in zhat.iter_mut() {
            for col in zc.iter_mut() {
                fft.process(col);
            }
        }
        let mut acc = DMatrix::<Complex64>::zeros(nr, nr);
        for j in 0..np {
            let jj = if j <= n { j } else { np - j };
            let mut s = spectrum_at(spec, jj as f64 / 2.0);
            if j > n {
                s = s.map(|v| v.conj());
            }
            for c in 0..nc {
                for d in 0..nc {
                    for r in 0..nr {
                        for q in 0..nr {
                            acc[(r, q)] += zhat[c][r][j].conj() * s[(c, d)] * zhat[d][q][j];
                        }
                    }
                }
            }
        }
        DMatrix::from_fn(nr, nr, |r, q| acc[(r, q)].re / np as f64)
    }

    /// Two channels with a gap, `nr` reported parameters, a Hermitian
    /// spectral matrix that varies with frequency (its cross-spectra
    /// zero, and `cross` false, when `cross` is false).
    fn case(n: usize, nr: usize, cross: bool) -> (ResidualSpectrum, DMatrix<f64>, Obs, Vec<usize>) {
        let nc = 2;
        let mut obs = Obs {
            chan: Vec::new(),
            tau: Vec::new(),
            y: Vec::new(),
        };
        let mut grid_k = Vec::new();
        for c in 0..nc {
            for k in (0..n).filter(|k| c == 0 || k % 7 != 3) {
                obs.chan.push(c);
                obs.tau.push(k as f64 * 0.04);
                obs.y.push(0.0);
                grid_k.push(k);
            }
        }
        let z = DMatrix::from_fn(obs.len(), nr, |i, r| {
            ((i * (r + 2)) as f64 * 0.13).sin() + 0.1 * r as f64
        });
        let s = (0..=n / 2)
            .map(|j| {
                let f = j as f64 / n as f64;
                let off = if cross {
                    Complex64::new(0.2 * (3.0 * f).cos(), 0.3 * (5.0 * f).sin())
                } else {
                    Complex64::new(0.0, 0.0)
                };
                DMatrix::from_row_slice(
                    2,
                    2,
                    &[
                        Complex64::new(1.0 + f, 0.0),
                        off,
                        off.conj(),
                        Complex64::new(2.0 - f, 0.0),
                    ],
                )
            })
            .collect();
        let spec = ResidualSpectrum {
            n,
            s,
            cross,
            keep: vec![true; n / 2 + 1],
        };
        (spec, z, obs, grid_k)
    }

    #[test]
    fn meat_by_parseval_is_the_sum_over_every_bin() {
        // odd and even lengths, with and without the cross-spectra
        for (n, nr, cross) in [
            (101, 3, true),
            (64, 2, true),
            (101, 3, false),
            (257, 4, false),
        ] {
            let (spec, z, obs, grid_k) = case(n, nr, cross);
            let mut plans = FftPlans::new();
            let fast = meat(&spec, &z, &obs, &grid_k, n, 2, &mut plans);
            let whole = meat_over_every_bin(&spec, &z, &obs, &grid_k, 2);
            let scale = whole.amax();
            assert!(scale > 0.0);
            assert!(
                (&fast - &whole).amax() <= 1e-12 * scale,
                "n {n} cross {cross}: {fast} vs {whole}"
            );
        }
    }

    /// The sandwich covariance as first written: the whole weighted
    /// Jacobian, G = the reported rows of (J^T J)^-1, Z = J G^T, and the
    /// meat summed over every bin of the padded grid.
    fn covariance_naive(seg: &Segment, obs: &Obs, fit: &Fit) -> DMatrix<f64> {
        let l = &fit.layout;
        let params = fit.params();
        let (_, mut j) = fit::model_and_jacobian(obs, &params, l);
        for i in 0..obs.len() {
            let w = fit.weights[obs.chan[i]];
            for c in 0..l.len() {
                j[(i, c)] *= w;
            }
        }
        let inv = fit::invert_spd(&(j.transpose() * &j)).unwrap();
        let rows = reported(fit);
        let g = DMatrix::from_fn(rows.len(), l.len(), |r, p| inv[(rows[r], p)]);
        let z = &j * g.transpose();
        let grid_k = grid_indices(seg, obs);
        let mut plans = FftPlans::new();
        let m = fit::model(obs, &params, l);
        let spec = residual_spectrum(seg, obs, fit, &m, &grid_k, &mut plans);
        meat_over_every_bin(&spec, &z, obs, &grid_k, l.channels)
    }

    #[test]
    fn covariance_is_the_naive_sandwich() {
        // three channels (the cross-spectra kept), two decaying modes,
        // coloured noise, a few samples missing, longer than two blocks
        use crate::modal::records::{Channel, Record};
        let n = 2 * fit::BLOCK_ROWS + 300;
        let dt = 0.01;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let mut state = 0.0f64;
        let channels: Vec<Channel> = (0..3)
            .map(|c| Channel {
                name: format!("c{c}"),
                values: t
                    .iter()
                    .enumerate()
                    .map(|(i, &t)| {
                        if c == 1 && i % 97 == 5 {
                            return f64::NAN;
                        }
                        // a deterministic coloured "noise"
                        let u = ((i * 7919 + c * 104_729) % 1000) as f64 / 1000.0 - 0.5;
                        state = 0.7 * state + 0.01 * u;
                        (1.0 + c as f64) * (-0.05 * t).exp() * (6.0 * t + c as f64).cos()
                            + 0.3 * (-0.08 * t).exp() * (17.0 * t).sin()
                            + state
                    })
                    .collect(),
            })
            .collect();
        let rec = Record::new("c.csv", t, channels);
        let mut plans = FftPlans::new();
        let seg = crate::modal::segment::choose(&rec, Some(0.0), None, None, &mut plans).unwrap();
        let chans = seg.channels();
        let obs = Obs::new(&seg.record.time_s, &chans, seg.from_s);
        let start = fit::Start {
            poles: vec![
                crate::modal::pencil::Pole {
                    decay_per_s: 0.05,
                    omega_rad_s: 6.0,
                },
                crate::modal::pencil::Pole {
                    decay_per_s: 0.08,
                    omega_rad_s: 17.0,
                },
            ],
            drift_rad_s: Vec::new(),
        };
        let f = fit::fit_model(&obs, &fit::Layout::new(2, 3), &start, seg.from_s).unwrap();
        let fast = covariance(&seg, &obs, &f, &mut plans).unwrap();
        let naive = covariance_naive(&seg, &obs, &f);
        for r in 0..fast.nrows() {
            for q in 0..fast.ncols() {
                let scale = (naive[(r, r)] * naive[(q, q)]).sqrt();
                assert!(
                    (fast[(r, q)] - naive[(r, q)]).abs() <= 1e-9 * scale,
                    "({r}, {q}): {} vs {}",
                    fast[(r, q)],
                    naive[(r, q)]
                );
            }
        }
    }
}
