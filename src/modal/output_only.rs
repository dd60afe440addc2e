//! The output-only path of [`super::identify`]: the segment (the whole
//! window: no free-decay start is looked for), its spectral lines (for the
//! band the estimator decimates to), then [`ssi`] and the result in the
//! same [`ModalResult`] as the free-decay path.
//!
//! What differs from the free-decay result, field by field:
//! - `*_std`: the delete-one-block jackknife of [`ssi::jackknife`] (the
//!   record's own variability between time blocks); `white_*_std`,
//!   `crlb_*` and `residual_power_ratio` have no output-only counterpart
//!   and are NaN (null in JSON); the thesis estimates are None;
//! - `amplitude`: sqrt(2) x the mode's RMS on the reference channel (the
//!   sinusoid of the same variance), from its share of the channel's
//!   variance; `shape` from C psi, against the reference channel (the
//!   largest share over the noise);
//! - `residual_std`: the part of each channel's variance the modes do not
//!   explain, sqrt(var - sum of the modes' shares): about the noise std
//!   when the modes explain the record (`residual_to_noise` about 1);
//! - `offsets`: the channels' means, std by the jackknife of block means;
//! - `products`: none; `iterations`: 0.

use super::drift::{self, Drift};
use super::error::ModalError;
use super::lines;
use super::pencil::Pole;
use super::records::Record;
use super::segment::{self, Segment};
use super::spectrum::FftPlans;
use super::ssi::{self, Column, Covariances, Prepared, Subspace};
use super::tones;
use super::uncertainty;
use super::{ModalOptions, ModalResult, ModeEstimate, Offset};
use crate::warning::Warning;
use rustfft::num_complex::Complex64;

/// Identify `record` with the output-only estimator.
pub(crate) fn identify(
    record: &Record,
    opts: &ModalOptions,
    plans: &mut FftPlans,
) -> Result<ModalResult, ModalError> {
    let from = opts.from_s.or(record.time_s.first().copied());
    let raw = segment::choose(record, from, opts.to_s, None, plans)?;
    let offsets = offsets(&raw, &raw.names());
    let drift = drift::find(&raw.grid_channels, raw.rate_hz(), plans);
    let seg = match drift {
        Some(d) => Segment {
            grid_channels: drift::remove(&raw.grid_channels, raw.rate_hz(), d.corner_hz),
            ..raw
        },
        None => raw,
    };
    let names = seg.names();
    let sp = lines::spectra(&seg.grid_channels, seg.rate_hz(), plans);
    let l = lines::pick(sp, &names, seg.duration_s, None, opts.max_modes.max(4), &[]);
    let no_line = ModalError::NoLine {
        from_s: seg.from_s,
        to_s: seg.to_s,
    };
    let f_low = l
        .fundamentals
        .iter()
        .map(|p| p.freq_hz)
        .fold(f64::INFINITY, f64::min);
    let f_top = l.fundamentals.iter().map(|p| p.freq_hz).fold(0.0, f64::max);
    if l.fundamentals.is_empty() {
        return Err(no_line);
    }
    let f_band = (1.5 * f_top).min(0.5 * seg.rate_hz());
    let scale = channel_scales(&seg.grid_channels);
    let prep = ssi::prepare(&seg.grid_channels, &scale, seg.dt_s, f_low, f_band).map_err(
        |(samples, needed)| ModalError::TooShortForOutputOnly {
            from_s: seg.from_s,
            to_s: seg.to_s,
            samples,
            needed,
        },
    )?;
    let cov = Covariances::new(&prep.y, 2 * prep.block_rows, ssi::BLOCKS);
    let no_mode = ModalError::NoStableMode {
        from_s: seg.from_s,
        to_s: seg.to_s,
    };
    let sub = Subspace::new(&cov.lags(None), prep.block_rows, prep.dt_s).ok_or(no_mode.clone())?;
    let (diagram, all) = ssi::diagram(&sub);
    let found: Vec<Column> = ssi::columns(&diagram, &all, usize::MAX)
        .into_iter()
        .map(|c| unscaled(c, &scale))
        .collect();
    let noise = noise_std(&seg);
    let cap = opts.modes.unwrap_or(opts.max_modes);
    let (cols, tone_cols) = split_tones(found, &prep, &seg, &noise, cap, plans);
    if cols.is_empty() {
        return Err(no_mode);
    }
    let estimates = |cols: &[Column]| -> (Vec<ModeEstimate>, Vec<Vec<f64>>) {
        let sig = ssi::jackknife(&cov, &prep, cols);
        let shares = variance_shares(cols, &prep, seg.dt_s);
        let est = cols
            .iter()
            .zip(&sig)
            .zip(&shares)
            .map(|((c, s), v)| mode_estimate(c, (s.0, s.1), v, &noise, &seg))
            .collect();
        (est, shares)
    };
    let (modes, mut shares) = estimates(&cols);
    let (steady_lines, tone_shares) = estimates(&tone_cols);
    shares.extend(tone_shares);
    let residual_std = residual_std(&seg, &shares);
    let mut warnings = super::diagnostics::residual_warnings(&names, &residual_std, &noise);
    if let Some(want) = opts.modes {
        if modes.len() < want {
            warnings.push(Warning::FewerModes {
                asked: want,
                found: modes.len(),
            });
        }
    }
    Ok(ModalResult {
        method: describe(&prep, names.len(), &cols) + &drift_note(drift),
        estimator: super::Estimator::OutputOnly,
        estimator_reason: String::new(),
        modes,
        segment_s: [seg.from_s, seg.to_s],
        segment_reason: match opts.from_s {
            Some(a) => format!("asked for (from {a} s)"),
            None => "the whole record (output-only: no free-decay start is looked for)".into(),
        },
        products: Vec::new(),
        expected_lines: Vec::new(),
        steady_lines,
        offsets,
        residual_to_noise: residual_std
            .iter()
            .zip(&noise)
            .map(|(r, n)| r / n)
            .collect(),
        residual_std,
        noise_std: noise,
        channels: names,
        samples: seg.finite_samples(),
        rate_hz: seg.rate_hz(),
        missing_samples: seg.missing_samples(),
        iterations: 0,
        stabilization: diagram,
        warnings,
    })
}

/// Each channel's scale: its standard deviation on the grid (floored at
/// 1e-300 so it divides). The estimator fits the channels divided by it,
/// so that channels of different units and sizes (1e-4 beside 1e-2) weigh
/// alike; shapes and variance shares are scaled back ([`unscaled`]).
fn channel_scales(grid_channels: &[Vec<f64>]) -> Vec<f64> {
    grid_channels
        .iter()
        .map(|c| {
            let n = c.len().max(1) as f64;
            let m = c.iter().sum::<f64>() / n;
            (c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n)
                .sqrt()
                .max(1e-300)
        })
        .collect()
}

/// A column found on the scaled channels, its shape and variance shares
/// back in each channel's own units.
fn unscaled(mut c: Column, scale: &[f64]) -> Column {
    for (z, s) in c.pole.shape.iter_mut().zip(scale) {
        *z *= *s;
    }
    for (v, s) in c.pole.variance.iter_mut().zip(scale) {
        *v *= s * s;
    }
    c
}

/// The result's `method` line.
fn describe(prep: &Prepared, channels: usize, cols: &[Column]) -> String {
    let orders: Vec<String> = cols.iter().map(|c| c.order.to_string()).collect();
    format!(
        "output-only: covariance-driven stochastic subspace identification (block Toeplitz of the output covariances at lags 1 .. {}, {} channels, {}x block-averaged to {:.2} samples/s); modes from the stable columns of the stabilization diagram (orders 2 .. {}; taken at order {}); std by the delete-one-block jackknife over {} time blocks",
        2 * prep.block_rows - 1,
        channels,
        prep.decimation,
        1.0 / prep.dt_s,
        2 * ssi::MAX_PAIRS,
        orders.join(", "),
        ssi::BLOCKS
    )
}

/// `found` split into modes (the `cap` with the most stable orders, by
/// frequency) and steady tones ([`tones::test`] on the channel where the
/// column stands highest over the noise, the drift-free grid).
fn split_tones(
    found: Vec<Column>,
    prep: &Prepared,
    seg: &Segment,
    noise: &[f64],
    cap: usize,
    plans: &mut FftPlans,
) -> (Vec<Column>, Vec<Column>) {
    let (mut modes, mut steady): (Vec<Column>, Vec<Column>) = found.into_iter().partition(|c| {
        let share = &variance_shares(std::slice::from_ref(c), prep, seg.dt_s)[0];
        let r = (0..share.len())
            .max_by(|&a, &b| {
                (share[a] / noise[a].powi(2)).total_cmp(&(share[b] / noise[b].powi(2)))
            })
            .unwrap_or(0);
        let p = c.pole.pole;
        !tones::test(
            &seg.grid_channels[r],
            seg.rate_hz(),
            p.natural_frequency_hz(),
            p.damping_ratio(),
            plans,
        )
        .is_some_and(|t| t.tone)
    });
    for v in [&mut modes, &mut steady] {
        v.sort_by_key(|c| std::cmp::Reverse(c.stable_orders));
        v.truncate(cap);
        v.sort_by(|a, b| a.pole.pole.omega_rad_s.total_cmp(&b.pole.pole.omega_rad_s));
    }
    (modes, steady)
}

/// The method's words for the drift removed before the fit, if any.
fn drift_note(drift: Option<Drift>) -> String {
    let Some(d) = drift else {
        return String::new();
    };
    format!(
        "; first the record's drift removed (its third-octave power density at the lowest frequencies {:.3e} x the floor it falls to at {:.4} Hz, its power below that {:.3e} x the power above): each channel less its line, then a Butterworth high-pass of order {} at {:.4} Hz",
        d.wall_ratio,
        d.corner_hz,
        d.power_ratio,
        drift::ORDER,
        d.corner_hz
    )
}

/// Per channel noise std from differences (floored as the free-decay
/// path's: 1e-6 of the largest).
fn noise_std(seg: &Segment) -> Vec<f64> {
    let noise: Vec<f64> = seg
        .record
        .channels
        .iter()
        .zip(&seg.grid_channels)
        .map(|(ch, g)| {
            uncertainty::channel_noise_std(&seg.record.time_s, &ch.values, seg.dt_s)
                .or_else(|| uncertainty::noise_std_from_differences(g))
                .unwrap_or(0.0)
        })
        .collect();
    uncertainty::floor_noise(noise)
}

/// Each mode's share of each channel's variance on the segment's own
/// grid: the decimated record's share divided by the block average's
/// power gain at the mode's frequency.
fn variance_shares(cols: &[Column], prep: &Prepared, dt_s: f64) -> Vec<Vec<f64>> {
    let d = prep.decimation as f64;
    cols.iter()
        .map(|c| {
            let x = std::f64::consts::PI * c.pole.pole.natural_frequency_hz() * dt_s;
            let gain = if prep.decimation > 1 {
                ((d * x).sin() / (d * x.sin())).powi(2)
            } else {
                1.0
            };
            c.pole
                .variance
                .iter()
                .map(|v| v.max(0.0) / gain.max(1e-12))
                .collect()
        })
        .collect()
}

/// sqrt(var - the modes' shares) per channel (detrended grid).
fn residual_std(seg: &Segment, shares: &[Vec<f64>]) -> Vec<f64> {
    seg.grid_channels
        .iter()
        .enumerate()
        .map(|(j, g)| {
            let n = g.len().max(1) as f64;
            let m = g.iter().sum::<f64>() / n;
            let var = g.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
            let modal: f64 = shares.iter().map(|s| s[j]).sum();
            (var - modal).max(0.0).sqrt()
        })
        .collect()
}

/// One mode of the result.
fn mode_estimate(
    c: &Column,
    (f_std, xi_std): (f64, f64),
    share: &[f64],
    noise: &[f64],
    seg: &Segment,
) -> ModeEstimate {
    let p: Pole = c.pole.pole;
    let f = p.natural_frequency_hz();
    let xi = p.damping_ratio();
    let r = (0..share.len())
        .max_by(|&a, &b| (share[a] / noise[a].powi(2)).total_cmp(&(share[b] / noise[b].powi(2))))
        .unwrap_or(0);
    let zr = c.pole.shape[r];
    let shape: Vec<[f64; 2]> = c
        .pole
        .shape
        .iter()
        .map(|z| {
            let q: Complex64 = if zr.norm() > 0.0 { z / zr } else { *z };
            [q.re, q.im]
        })
        .collect();
    let amplitude = (2.0 * share[r]).sqrt();
    ModeEstimate {
        frequency_hz: f,
        frequency_std_hz: f_std,
        damping_ratio: xi,
        damping_ratio_std: xi_std,
        crlb_frequency_hz: f64::NAN,
        crlb_damping_ratio: f64::NAN,
        amplitude,
        shape,
        reference_channel: seg.names()[r].clone(),
        damped_frequency_hz: p.omega_rad_s / std::f64::consts::TAU,
        decay_per_s: p.decay_per_s,
        period_s: 1.0 / f,
        period_std_s: f_std / (f * f),
        quality_factor: 1.0 / (2.0 * xi),
        reference_time_s: 0.5 * (seg.from_s + seg.to_s),
        amplitude_at_reference: amplitude,
        drift: None,
        white_frequency_std_hz: f64::NAN,
        white_damping_ratio_std: f64::NAN,
        spectrum_peak_hz: f,
        thesis_fft_peak_hz: None,
        thesis_damping_ratio: None,
        logdec_interpolated_damping_ratio: None,
        residual_power_ratio: f64::NAN,
    }
}

/// Each channel's mean over the grid, std by the jackknife of the
/// [`ssi::BLOCKS`] block means.
fn offsets(seg: &Segment, names: &[String]) -> Vec<Offset> {
    seg.grid_channels
        .iter()
        .zip(names)
        .map(|(g, name)| {
            let n = g.len();
            let b = ssi::BLOCKS;
            let total: f64 = g.iter().sum();
            let mean = total / n.max(1) as f64;
            let reps: Vec<f64> = (0..b)
                .map(|k| {
                    let (a, e) = (k * n / b, (k + 1) * n / b);
                    let part: f64 = g[a..e].iter().sum();
                    (total - part) / (n - (e - a)).max(1) as f64
                })
                .collect();
            let rm = reps.iter().sum::<f64>() / b as f64;
            let var =
                reps.iter().map(|v| (v - rm).powi(2)).sum::<f64>() * (b as f64 - 1.0) / b as f64;
            Offset {
                channel: name.clone(),
                value: mean,
                std: var.sqrt(),
            }
        })
        .collect()
}
