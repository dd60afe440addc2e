//! Stage 5, diagnostics: what the estimate means and how far to trust it.
//! Per mode: sigma from the sandwich covariance with the residual's own
//! spectrum ([`super::sandwich`]; never below the white-residual sigma of
//! the fit's covariance, which is also reported), the Cramer-Rao bound
//! from the noise estimated without the model ([`super::uncertainty`]),
//! the complex shape against the reference channel, the frequency drift
//! when fitted, the thesis-style estimates (plain FFT peak, log decrement)
//! and the residual's colour near the mode; per product: its amplitude per
//! channel; per channel: offsets and noise; and the [`Warning`]s (gap
//! artifacts, a residual above the noise, fewer modes than asked for, a
//! damping ratio <= 0).

use super::error::ModalError;
use super::estimator::Estimate;
use super::fit::{self, Obs};
use super::lines::Lines;
use super::logdec;
use super::pencil::Pole;
use super::products::Combination;
use super::sandwich;
use super::segment::Segment;
use super::shapes;
use super::spectrum::{FftPlans, Peak};
use super::uncertainty;
use super::{resample, ExpectedLine, FrequencyDrift, ModeEstimate, Offset, ProductLine};
use crate::warning::Warning;
use nalgebra::DMatrix;
use rustfft::num_complex::Complex64;

/// The diagnosed result of an estimate.
#[derive(Debug, Clone)]
pub struct Diagnostics {
    /// Sorted by frequency; lines that were gap artifacts dropped.
    pub modes: Vec<ModeEstimate>,
    /// The fitted products, their combinations in the order of `modes`.
    pub products: Vec<ProductLine>,
    /// The expected lines fitted, in the order asked for.
    pub expected_lines: Vec<ExpectedLine>,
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
    /// The sandwich covariance of [`sandwich::reported`] (None: too short).
    honest: Option<DMatrix<f64>>,
    /// Position of each parameter in `honest` (None: not reported).
    honest_index: Vec<Option<usize>>,
    noise: Vec<f64>,
    /// The fit's residual per channel, on the segment's uniform grid.
    resid_grid: Vec<Vec<f64>>,
    /// Natural frequencies of every fitted component.
    fitted_hz: Vec<f64>,
}

/// Stage 5: the modes, products, offsets and warnings of `est` on `seg`;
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
    let mut honest_index = vec![None; est.fit.layout.len()];
    for (r, &p) in sandwich::reported(&est.fit).iter().enumerate() {
        honest_index[p] = Some(r);
    }
    let cx = Context {
        seg,
        est,
        fundamentals: &lines.fundamentals,
        crlb,
        honest: sandwich::covariance(seg, &obs, &est.fit, plans),
        honest_index,
        resid_grid: residual_grid(seg, &obs, &params, est),
        noise,
        fitted_hz: est
            .fit
            .component_poles()
            .iter()
            .map(|p| p.natural_frequency_hz())
            .collect(),
    };
    let mut modes: Vec<(usize, ModeEstimate)> = (0..est.modes())
        .filter(|&k| !est.is_expected(k))
        .map(|k| (k, mode_estimate(&cx, k, plans)))
        .collect();
    let expected_lines = expected_lines(&cx, lines, plans);
    modes.sort_by(|x, y| x.1.frequency_hz.total_cmp(&y.1.frequency_hz));
    let mut warnings = Vec::new();
    if asked.is_none() && seg.missing_samples() > 0 {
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
    let order: Vec<usize> = modes.iter().map(|m| m.0).collect();
    let modes: Vec<ModeEstimate> = modes.into_iter().map(|m| m.1).collect();
    warnings.extend(mode_warnings(&modes));
    Ok(Diagnostics {
        products: product_lines(&cx, &order),
        expected_lines,
        offsets: offsets(&names, &cx),
        noise_std: cx.noise,
        modes,
        warnings,
    })
}

/// The fitted expected lines, diagnosed like modes, each with the spectral
/// peak it was found at (the one nearest its fitted frequency), in the
/// order asked for.
fn expected_lines(cx: &Context, lines: &Lines, plans: &mut FftPlans) -> Vec<ExpectedLine> {
    let mut out: Vec<ExpectedLine> = (0..cx.est.modes())
        .filter(|&k| cx.est.is_expected(k))
        .filter_map(|k| {
            let mut line = mode_estimate(cx, k, plans);
            let f = line.damped_frequency_hz;
            let e = lines.expected.iter().min_by(|a, b| {
                (a.peak.freq_hz - f)
                    .abs()
                    .total_cmp(&(b.peak.freq_hz - f).abs())
            })?;
            line.spectrum_peak_hz = e.peak.freq_hz;
            Some(ExpectedLine {
                expected_hz: e.expected_hz,
                spectrum_peak_hz: e.peak.freq_hz,
                peak_to_floor: e.peak_to_floor,
                chi2: super::select::component_chi2(&cx.est.fit, k),
                chi2_bar: super::select::chi2_quantile(
                    cx.est.fit.layout.coeff_indices(k).len(),
                    super::estimator::EXPECTED_FALSE_ALARM,
                ),
                line,
            })
        })
        .collect();
    let rank = |hz: f64| {
        lines
            .expected
            .iter()
            .position(|e| e.expected_hz == hz)
            .unwrap_or(usize::MAX)
    };
    out.sort_by_key(|e| rank(e.expected_hz));
    out
}

/// The covariance of parameters `i`, `j`: the sandwich where both are
/// reported, else the fit's (white residuals).
fn honest_cov(cx: &Context, i: usize, j: usize) -> f64 {
    match (&cx.honest, cx.honest_index[i], cx.honest_index[j]) {
        (Some(h), Some(a), Some(b)) => h[(a, b)],
        _ => cx.est.fit.covariance[(i, j)],
    }
}

/// The fit's products as result lines, their combinations renumbered to
/// the result's modes (`order[r]`: the fit's index of result mode r); a
/// product of a mode that was dropped is left out.
fn product_lines(cx: &Context, order: &[usize]) -> Vec<ProductLine> {
    let fit = &cx.est.fit;
    let l = &fit.layout;
    let poles = &fit.poles;
    let mut out = Vec::new();
    for (p, comb) in l.products.iter().enumerate() {
        let k = l.modes + p;
        if (0..l.modes).any(|i| comb.decay_weight(i) != 0.0 && !order.contains(&i)) {
            continue;
        }
        let renumbered = Combination {
            n: order.iter().map(|&i| comb.n[i]).collect(),
            pairs: order.iter().map(|&i| comb.pairs[i]).collect(),
        };
        let pole = comb.pole(poles);
        let (mut amp, mut sd, mut ph) = (Vec::new(), Vec::new(), Vec::new());
        for c in 0..l.channels {
            let (a, b) = fit.coeffs[c][k];
            let ia = l.cos_coeff(c, k);
            let cv = &fit.covariance;
            let r = a.hypot(b);
            let v = match l.sin_coeff(c, k) {
                Some(ib) if r > 0.0 => {
                    let (ga, gb) = (a / r, b / r);
                    ga * ga * cv[(ia, ia)] + 2.0 * ga * gb * cv[(ia, ib)] + gb * gb * cv[(ib, ib)]
                }
                Some(_) => 0.0,
                None => cv[(ia, ia)],
            };
            amp.push(r);
            sd.push(v.max(0.0).sqrt());
            ph.push(shapes::complex_amplitude(a, b).arg().to_degrees());
        }
        out.push(ProductLine {
            label: renumbered.label(),
            combination: renumbered.n,
            conjugate_pairs: renumbered.pairs,
            frequency_hz: pole.omega_rad_s / std::f64::consts::TAU,
            decay_per_s: pole.decay_per_s,
            amplitude: amp,
            amplitude_std: sd,
            phase_deg: ph,
            chi2: super::select::component_chi2(fit, k),
        });
    }
    out.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    out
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
    uncertainty::floor_noise(noise)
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

/// Mode `k`'s (f_n, xi) std from the (a, w) block of a covariance given
/// as a function of two parameter indices.
fn pole_std(cx: &Context, k: usize, cov: impl Fn(usize, usize) -> f64) -> (f64, f64) {
    let l = &cx.est.fit.layout;
    let (a, w) = (l.decay(k), l.omega(k));
    uncertainty::modal_std(&cx.est.fit.poles[k], cov(a, a), cov(a, w), cov(w, w))
}

/// Mode `k`'s drift, if fitted: the zero-amplitude frequency (the pole
/// with w - g) and the shift, their std by the delta method on (a, w, g).
fn drift_of(cx: &Context, k: usize, amplitude_ref: f64) -> Option<FrequencyDrift> {
    let fit = &cx.est.fit;
    let l = &fit.layout;
    let gi = l.drift_index(k)?;
    let pole = fit.poles[k];
    let g = fit.drift_rad_s[k];
    let zero = Pole {
        omega_rad_s: pole.omega_rad_s - g,
        ..pole
    };
    let (f, f0) = (pole.natural_frequency_hz(), zero.natural_frequency_hz());
    let idx = [l.decay(k), l.omega(k), gi];
    let tau = std::f64::consts::TAU;
    let wn0 = zero.decay_per_s.hypot(zero.omega_rad_s);
    // gradients of f0 and of f - f0 with respect to (a, w, g)
    let wn = pole.decay_per_s.hypot(pole.omega_rad_s);
    let g0 = [
        zero.decay_per_s / (tau * wn0),
        zero.omega_rad_s / (tau * wn0),
        -zero.omega_rad_s / (tau * wn0),
    ];
    let gf = [
        pole.decay_per_s / (tau * wn),
        pole.omega_rad_s / (tau * wn),
        0.0,
    ];
    let gs: Vec<f64> = (0..3).map(|i| gf[i] - g0[i]).collect();
    let var = |grad: &[f64]| {
        let quad = |cov: &dyn Fn(usize, usize) -> f64| {
            let mut v = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    v += grad[i] * grad[j] * cov(idx[i], idx[j]);
                }
            }
            v.max(0.0).sqrt()
        };
        quad(&|i, j| honest_cov(cx, i, j)).max(quad(&|i, j| fit.covariance[(i, j)]))
    };
    Some(FrequencyDrift {
        zero_amplitude_frequency_hz: f0,
        zero_amplitude_frequency_std_hz: var(&g0),
        shift_hz: f - f0,
        shift_std_hz: var(&gs),
        hz_per_amplitude_squared: (f - f0) / amplitude_ref.powi(2).max(1e-300),
    })
}

/// Mode `k` of the estimate, diagnosed.
fn mode_estimate(cx: &Context, k: usize, plans: &mut FftPlans) -> ModeEstimate {
    let (seg, fit) = (cx.seg, &cx.est.fit);
    let pole = fit.poles[k];
    let (wf, wx) = pole_std(cx, k, |i, j| fit.covariance[(i, j)]);
    let (hf, hx) = pole_std(cx, k, |i, j| honest_cov(cx, i, j));
    let (crlb_f, crlb_xi) = pole_std(cx, k, |i, j| cx.crlb[(i, j)]);
    // never below the white-residual sigma (see the module documentation)
    let (sf, sx) = (wf.max(hf), wx.max(hx));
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
    // where the frequency holds: a drifting mode's pole is its frequency
    // at the fit's drift reference (the segment's middle, or a band's,
    // [`super::bands`]); a constant one's is labelled at the middle
    let tau_m = if fit.layout.drift.get(k).copied().unwrap_or(false) {
        fit.t_ref_s + fit.layout.drift_ref_s - seg.from_s
    } else {
        0.5 * (seg.to_s - seg.from_s)
    };
    let amplitude_ref = amps[rc].norm() * (-pole.decay_per_s * tau_m).exp();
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
        reference_time_s: seg.from_s + tau_m,
        amplitude_at_reference: amplitude_ref,
        drift: drift_of(cx, k, amplitude_ref),
        white_frequency_std_hz: wf,
        white_damping_ratio_std: wx,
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
    let (sig, edge_s) = if cx.est.modes() - cx.est.expected_count() == 1 {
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

/// Every channel's fitted offset and its std (the sandwich's, never below
/// the white-residual one).
fn offsets(names: &[String], cx: &Context) -> Vec<Offset> {
    let fit = &cx.est.fit;
    names
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let i = fit.layout.offset(c);
            Offset {
                channel: name.clone(),
                value: fit.offsets[c],
                std: honest_cov(cx, i, i)
                    .max(fit.covariance[(i, i)])
                    .max(0.0)
                    .sqrt(),
            }
        })
        .collect()
}

/// A line strong enough to be picked (>= 1 % of the strongest in the
/// spectrum of the resampled grid) whose fitted amplitude on the real
/// samples is a hundred times below the strongest mode was an artifact of
/// the resampling (a gap filled across): not a mode. Only a record with
/// gaps has such lines: in one without, a weak line is a weak mode (the
/// lines are judged against their local floor, [`super::lines::pick`]).
fn drop_gap_artifacts(
    modes: Vec<(usize, ModeEstimate)>,
    warnings: &mut Vec<Warning>,
) -> Vec<(usize, ModeEstimate)> {
    if modes.len() <= 1 {
        return modes;
    }
    let strongest = modes
        .iter()
        .map(|m| m.1.amplitude.abs())
        .fold(0.0, f64::max);
    let (kept, dropped): (Vec<_>, Vec<_>) = modes
        .into_iter()
        .partition(|m| m.1.amplitude.abs() >= 0.01 * strongest);
    warnings.extend(dropped.iter().map(|(_, m)| Warning::GapArtifact {
        freq_hz: m.frequency_hz,
        amplitude: m.amplitude,
    }));
    kept
}

/// A channel whose residual std is over twice its noise std: the model does
/// not explain it.
pub(crate) fn residual_warnings(
    names: &[String],
    residual_std: &[f64],
    noise: &[f64],
) -> Vec<Warning> {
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

/// Per mode (numbered from 1 in frequency order): a damping ratio <= 0.
/// (A residual that is not white near a mode is no warning: the mode's
/// sigma comes from the residual's spectrum there, see [`sandwich`].)
fn mode_warnings(modes: &[ModeEstimate]) -> Vec<Warning> {
    modes
        .iter()
        .enumerate()
        .filter(|(_, m)| m.damping_ratio <= 0.0)
        .map(|(i, m)| Warning::NonPositiveDamping {
            mode: i + 1,
            damping_ratio: m.damping_ratio,
        })
        .collect()
}
