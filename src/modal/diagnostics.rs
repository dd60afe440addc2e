//! Stage 5, diagnostics: what the estimate means and how far to trust it.
//! Per mode: sigma from the fit's covariance and the Cramer-Rao bound from
//! the noise estimated without the model ([`super::uncertainty`]), the
//! complex shape against the reference channel, the thesis-style estimates
//! (plain FFT peak, log decrement) and the residual's colour near the mode;
//! per channel: offsets and noise; and the [`Warning`]s (gap artifacts, a
//! residual above the noise, fewer modes than asked for, a residual that is
//! not white, a damping ratio <= 0).

use super::error::ModalError;
use super::estimator::Estimate;
use super::fit::{self, Obs};
use super::lines::Lines;
use super::logdec;
use super::segment::Segment;
use super::shapes;
use super::spectrum::{FftPlans, Harmonic, Peak};
use super::uncertainty;
use super::{resample, ModeEstimate, Offset};
use crate::warning::Warning;
use nalgebra::DMatrix;
use rustfft::num_complex::Complex64;

/// The diagnosed result of an estimate.
#[derive(Debug, Clone)]
pub struct Diagnostics {
    /// Sorted by frequency; lines that were gap artifacts dropped.
    pub modes: Vec<ModeEstimate>,
    /// The spectral harmonics, fitted ones at their fitted frequency.
    pub harmonics: Vec<Harmonic>,
    /// Per channel.
    pub offsets: Vec<Offset>,
    /// Per channel, floored (see [`noise_std`]).
    pub noise_std: Vec<f64>,
    pub warnings: Vec<Warning>,
}

/// What every mode's diagnosis reads.
struct Context<'a> {
    seg: &'a Segment,
    est: &'a Estimate,
    fundamentals: &'a [Peak],
    /// Inverse Fisher matrix of the model at the estimate.
    crlb: DMatrix<f64>,
    noise: Vec<f64>,
    /// The fit's residual per channel, on the segment's uniform grid.
    resid_grid: Vec<Vec<f64>>,
    /// Natural frequencies of every fitted component.
    fitted_hz: Vec<f64>,
}

/// Stage 5: the modes, harmonics, offsets and warnings of `est` on `seg`;
/// `asked` is the number of modes asked for, if any.
pub fn diagnose(
    seg: &Segment,
    lines: &Lines,
    est: &Estimate,
    asked: Option<usize>,
    plans: &mut FftPlans,
) -> Result<Diagnostics, ModalError> {
    let noise = noise_std(seg, &est.fit);
    let obs = Obs::new(&seg.record.time_s, &seg.channels(), seg.from_s);
    let params = est.fit.params();
    let crlb =
        uncertainty::crlb_covariance(&obs, &params, &est.fit.layout, &noise).map_err(|source| {
            ModalError::Fit {
                from_s: seg.from_s,
                to_s: seg.to_s,
                source,
            }
        })?;
    let cx = Context {
        seg,
        est,
        fundamentals: &lines.fundamentals,
        crlb,
        resid_grid: residual_grid(seg, &obs, &params, est),
        noise,
        fitted_hz: est
            .fit
            .poles
            .iter()
            .map(|p| p.natural_frequency_hz())
            .collect(),
    };
    let mut modes: Vec<ModeEstimate> = (0..est.modes)
        .map(|k| mode_estimate(&cx, k, plans))
        .collect();
    modes.sort_by(|x, y| x.frequency_hz.total_cmp(&y.frequency_hz));
    let mut warnings = Vec::new();
    if asked.is_none() {
        modes = drop_gap_artifacts(modes, &mut warnings);
    }
    let names = seg.names();
    warnings.extend(residual_warnings(&names, &est.fit.residual_std, &cx.noise));
    if let Some(want) = asked {
        if modes.len() < want {
            warnings.push(Warning::FewerModes {
                asked: want,
                found: modes.len(),
            });
        }
    }
    warnings.extend(mode_warnings(&modes));
    Ok(Diagnostics {
        harmonics: refine_harmonics(&lines.harmonics, est, seg.lobe_hz()),
        offsets: offsets(&names, &est.fit),
        noise_std: cx.noise,
        modes,
        warnings,
    })
}

/// Per-channel noise std from differences ([`uncertainty::channel_noise_std`],
/// the fit's residual std where a channel has no long run); a noise-free
/// channel (a constant) is floored at 1e-6 of the largest, so the Fisher
/// matrix stays finite.
pub fn noise_std(seg: &Segment, fit: &fit::Fit) -> Vec<f64> {
    let noise: Vec<f64> = seg
        .record
        .channels
        .iter()
        .enumerate()
        .map(|(c, ch)| {
            uncertainty::channel_noise_std(&seg.record.time_s, &ch.values, seg.dt_s)
                .unwrap_or(fit.residual_std[c])
        })
        .collect();
    let top = noise.iter().cloned().fold(0.0, f64::max);
    noise
        .iter()
        .map(|v| v.max(1e-6 * top).max(1e-300))
        .collect()
}

/// The fit's residual per channel, interpolated onto the uniform grid (for
/// the colour check).
fn residual_grid(seg: &Segment, obs: &Obs, params: &[f64], est: &Estimate) -> Vec<Vec<f64>> {
    let model_vals = fit::model(obs, params, &est.fit.layout);
    (0..seg.record.channels.len())
        .map(|c| {
            let (tt, rr): (Vec<f64>, Vec<f64>) = (0..obs.len())
                .filter(|&i| obs.chan[i] == c)
                .map(|i| (obs.tau[i] + seg.from_s, obs.y[i] - model_vals[i]))
                .unzip();
            resample(&tt, &rr, &seg.grid_s)
        })
        .collect()
}

/// Mode `k` of the estimate, diagnosed.
fn mode_estimate(cx: &Context, k: usize, plans: &mut FftPlans) -> ModeEstimate {
    let (seg, fit) = (cx.seg, &cx.est.fit);
    let pole = fit.poles[k];
    let (aa, aw, ww) = fit.layout.pole_covariance(&fit.covariance, k);
    let (sf, sx) = uncertainty::modal_std(&pole, aa, aw, ww);
    let (aa, aw, ww) = fit.layout.pole_covariance(&cx.crlb, k);
    let (crlb_f, crlb_xi) = uncertainty::modal_std(&pole, aa, aw, ww);
    let n_chan = seg.record.channels.len();
    let amps: Vec<Complex64> = (0..n_chan)
        .map(|c| shapes::complex_amplitude(fit.coeffs[c][k].0, fit.coeffs[c][k].1))
        .collect();
    // reference: the channel where the mode is largest relative to noise
    let noise = &cx.noise;
    let rc = (0..n_chan)
        .max_by(|&i, &j| (amps[i].norm() / noise[i]).total_cmp(&(amps[j].norm() / noise[j])))
        .unwrap_or(0);
    let shape: Vec<[f64; 2]> = if amps[rc].norm() > 0.0 {
        amps.iter()
            .map(|z| z / amps[rc])
            .map(|z| [z.re, z.im])
            .collect()
    } else {
        amps.iter().map(|_| [0.0, 0.0]).collect()
    };
    let f = pole.natural_frequency_hz();
    let xi = pole.damping_ratio();
    let thesis = thesis_estimates(cx, k, rc, f, plans);
    let power_ratio = residual_power_ratio(&cx.resid_grid[rc], seg, f, plans);
    ModeEstimate {
        frequency_hz: f,
        frequency_std_hz: sf,
        damping_ratio: xi,
        damping_ratio_std: sx,
        crlb_frequency_hz: crlb_f,
        crlb_damping_ratio: crlb_xi,
        amplitude: amps[rc].norm(),
        shape,
        reference_channel: seg.record.channels[rc].name.clone(),
        damped_frequency_hz: pole.omega_rad_s / (2.0 * std::f64::consts::PI),
        decay_per_s: pole.decay_per_s,
        period_s: 1.0 / f,
        period_std_s: sf / (f * f),
        quality_factor: if xi > 0.0 { 0.5 / xi } else { f64::INFINITY },
        spectrum_peak_hz: nearest(cx.fundamentals, f),
        thesis_fft_peak_hz: thesis.fft_peak_hz,
        thesis_damping_ratio: thesis.damping_ratio,
        logdec_interpolated_damping_ratio: thesis.interpolated_damping_ratio,
        residual_power_ratio: power_ratio,
    }
}

/// The thesis' estimates of one mode on its reference channel.
struct Thesis {
    fft_peak_hz: Option<f64>,
    damping_ratio: Option<f64>,
    interpolated_damping_ratio: Option<f64>,
}

/// The thesis-style estimates of mode `k` (natural frequency `f`) on
/// channel `rc`: the plain FFT peak within 30 %, and the log decrement of
/// sampled and of interpolated peaks.
fn thesis_estimates(cx: &Context, k: usize, rc: usize, f: f64, plans: &mut FftPlans) -> Thesis {
    let seg = cx.seg;
    let (rate_hz, lobe_hz) = (seg.rate_hz(), seg.lobe_hz());
    let y = &seg.grid_channels[rc];
    let fft_peak = plans
        .plain_fft_peak(y, rate_hz, 0.7 * f, 1.3 * f)
        .map(|p| p.freq_hz);
    let targets = &cx.fitted_hz;
    let others: Vec<f64> = targets
        .iter()
        .copied()
        .filter(|g| (g - targets[k]).abs() > 1e-12)
        .collect();
    let half_band = others
        .iter()
        .map(|g| 0.5 * (g - f).abs())
        .fold(0.3 * f, f64::min)
        .max(lobe_hz);
    // one line: the raw signal, as the thesis did; several: isolate this
    // one by a band-pass and drop the filter's edge transients
    let (sig, edge_s) = if cx.est.components() == 1 {
        (y.clone(), 0.0)
    } else {
        (
            plans.bandpass(y, rate_hz, f - half_band, f + half_band),
            1.5 / f,
        )
    };
    let (a, b) = (seg.from_s, seg.to_s);
    let pk = |interp: bool| {
        let p: Vec<(f64, f64)> = logdec::peaks(&seg.grid_s, &sig, f, interp)
            .into_iter()
            .filter(|p| p.0 >= a + edge_s && p.0 <= b - edge_s)
            .collect();
        logdec::thesis_damping(&p)
    };
    Thesis {
        fft_peak_hz: fft_peak,
        damping_ratio: pk(false),
        interpolated_damping_ratio: pk(true),
    }
}

/// Residual power near `f_hz` over its mean power (see
/// [`ModeEstimate::residual_power_ratio`]): Welch segments of a quarter of
/// the record (7 averages, lobes 4x wider), within +-2 main lobes.
fn residual_power_ratio(resid: &[f64], seg: &Segment, f_hz: f64, plans: &mut FftPlans) -> f64 {
    let rate_hz = seg.rate_hz();
    let seg_len = (seg.grid_s.len() / 4).max(16);
    let psd = plans.welch_psd(resid, rate_hz, seg_len);
    let df = psd.freq_hz.get(1).copied().unwrap_or(1.0);
    let half = 2.0 * 2.0 * rate_hz / seg_len as f64;
    let near: Vec<f64> = psd
        .freq_hz
        .iter()
        .zip(&psd.amplitude)
        .filter(|(g, _)| (**g - f_hz).abs() <= half.max(df))
        .map(|(_, p)| *p)
        .collect();
    let mean = psd.amplitude.iter().skip(1).sum::<f64>()
        / (psd.amplitude.len().saturating_sub(1)).max(1) as f64;
    if near.is_empty() || mean <= 0.0 {
        f64::NAN
    } else {
        near.iter().sum::<f64>() / near.len() as f64 / mean
    }
}

/// The interpolated spectral peak nearest `f`.
fn nearest(peaks: &[Peak], f: f64) -> f64 {
    peaks
        .iter()
        .map(|p| p.freq_hz)
        .min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs()))
        .unwrap_or(f64::NAN)
}

/// The spectral harmonics, each fitted harmonic line's frequency put on the
/// nearest one within a lobe; sorted by frequency.
fn refine_harmonics(spectral: &[Harmonic], est: &Estimate, lobe_hz: f64) -> Vec<Harmonic> {
    let mut harmonics = spectral.to_vec();
    for pole in &est.fit.poles[est.modes..] {
        let fh = pole.omega_rad_s / (2.0 * std::f64::consts::PI);
        if let Some(hh) = harmonics
            .iter_mut()
            .min_by(|x, y| (x.freq_hz - fh).abs().total_cmp(&(y.freq_hz - fh).abs()))
        {
            if (hh.freq_hz - fh).abs() < lobe_hz {
                hh.freq_hz = fh;
            }
        }
    }
    harmonics.sort_by(|x, y| x.freq_hz.total_cmp(&y.freq_hz));
    harmonics
}

/// Every channel's fitted offset and its std.
fn offsets(names: &[String], fit: &fit::Fit) -> Vec<Offset> {
    names
        .iter()
        .enumerate()
        .map(|(c, name)| Offset {
            channel: name.clone(),
            value: fit.offsets[c],
            std: fit
                .layout
                .offset_variance(&fit.covariance, c)
                .max(0.0)
                .sqrt(),
        })
        .collect()
}

/// A line strong enough to be picked (>= 1 % of the strongest in the
/// spectrum of the resampled grid) whose fitted amplitude on the real
/// samples is a hundred times below the strongest mode was an artifact of
/// the resampling (a gap filled across): not a mode.
fn drop_gap_artifacts(modes: Vec<ModeEstimate>, warnings: &mut Vec<Warning>) -> Vec<ModeEstimate> {
    if modes.len() <= 1 {
        return modes;
    }
    let strongest = modes.iter().map(|m| m.amplitude.abs()).fold(0.0, f64::max);
    let (kept, dropped): (Vec<ModeEstimate>, Vec<ModeEstimate>) = modes
        .into_iter()
        .partition(|m| m.amplitude.abs() >= 0.01 * strongest);
    warnings.extend(dropped.iter().map(|m| Warning::GapArtifact {
        freq_hz: m.frequency_hz,
        amplitude: m.amplitude,
    }));
    kept
}

/// A channel whose residual std is over twice its noise std: the model does
/// not explain it.
fn residual_warnings(names: &[String], residual_std: &[f64], noise: &[f64]) -> Vec<Warning> {
    names
        .iter()
        .enumerate()
        .filter(|&(c, _)| residual_std[c] / noise[c] > 2.0)
        .map(|(c, name)| Warning::ResidualAboveNoise {
            channel: name.clone(),
            residual_std: residual_std[c],
            noise_std: noise[c],
        })
        .collect()
}

/// Per mode (numbered from 1 in frequency order): a residual that is not
/// white near it (power ratio over 3), a damping ratio <= 0.
fn mode_warnings(modes: &[ModeEstimate]) -> Vec<Warning> {
    let mut warnings = Vec::new();
    for (i, m) in modes.iter().enumerate() {
        if m.residual_power_ratio > 3.0 {
            warnings.push(Warning::ResidualNotWhite {
                mode: i + 1,
                freq_hz: m.frequency_hz,
                power_ratio: m.residual_power_ratio,
            });
        }
        if m.damping_ratio <= 0.0 {
            warnings.push(Warning::NonPositiveDamping {
                mode: i + 1,
                damping_ratio: m.damping_ratio,
            });
        }
    }
    warnings
}
