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
pub(crate) struct Diagnostics {
    /// Sorted by frequency; lines that were gap artifacts dropped.
    pub(crate) modes: Vec<ModeEstimate>,
    /// The fitted products, their combinations in the order of `modes`.
    pub(crate) products: Vec<ProductLine>,
    /// The expected lines fitted, in the order asked for.
    pub(crate) expected_lines: Vec<ExpectedLine>,
    /// Per channel.
    pub(crate) offsets: Vec<Offset>,
    /// Per channel, floored (see [`noise_std`]).
    pub(crate) noise_std: Vec<f64>,
    pub(crate) warnings: Vec<Warning>,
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
pub(crate) fn diagnose(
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
    // the parents' poles as reported (a drifting one's at its reference
    // time, [`at_reference`])
    let poles: Vec<Pole> = (0..l.modes).map(|i| at_reference(cx, i).pole).collect();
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
        let pole = comb.pole(&poles);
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
pub(crate) fn noise_std(seg: &Segment, fit: &fit::Fit) -> Vec<f64> {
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

/// Where a drifting mode's frequency is reported (s after the start of a
/// segment of `duration_s` over which the mode decays at `decay_per_s`):
/// the time tau* at which its instantaneous frequency equals what the
/// segment's spectrum measures.
///
/// The drift model's instantaneous frequency is linear in the squared
/// envelope, w(t) = w0 + c e^{-2 a t} ([`super::fit`]). The spectrum's
/// centroid (its power-weighted mean frequency) is, for any signal, the
/// instantaneous frequency weighted by the signal's power |x(t)|^2 =
/// A^2 e^{-2 a t}; so it is w0 + c <e^{-2 a t}>, the mean taken with the
/// weights e^{-2 a t} over [0, T]: (1 - e^{-4 a T}) / (1 - e^{-2 a T}) / 2
/// = (1 + e^{-2 a T}) / 2. That is w(tau*) where e^{-2 a tau*} = (1 +
/// e^{-2 a T}) / 2: tau* = -ln((1 + e^{-2 a T}) / 2) / (2 a), ln 2 / (2 a)
/// for a segment the mode dies out in (where its squared envelope has
/// halved), T / 2 where it does not decay.
pub fn spectral_reference_s(decay_per_s: f64, duration_s: f64) -> f64 {
    let x = 2.0 * decay_per_s * duration_s;
    let tau = -(0.5 * (-x).exp_m1()).ln_1p() / (2.0 * decay_per_s);
    if x.abs() < 1e-9 || !tau.is_finite() {
        0.5 * duration_s
    } else {
        tau
    }
}

/// Mode `k`'s pole where its frequency is reported, and how it follows
/// from the fitted parameters.
struct AtReference {
    /// The pole there: a drifting mode's instantaneous frequency at
    /// [`spectral_reference_s`] (the fit's (a, w, g) moved there,
    /// [`super::bands::drift_at`]); a constant one's fitted pole.
    pole: Pole,
    /// s after the segment's start: tau* for a drifting mode, the
    /// segment's middle (a label) for a constant one.
    tau_s: f64,
    /// d w' / d a and d w' / d g of the reported damped frequency w' = w -
    /// g + g e^{2 a (tau_m - tau*)} (tau* held: the frequency at the
    /// reported time); 0 for a constant mode.
    dw_da: f64,
    dw_dg: f64,
}

fn at_reference(cx: &Context, k: usize) -> AtReference {
    let (seg, fit) = (cx.seg, &cx.est.fit);
    let pole = fit.poles[k];
    let duration = seg.to_s - seg.from_s;
    let g = fit.drift_rad_s.get(k).copied().unwrap_or(0.0);
    if !fit.layout.drift.get(k).copied().unwrap_or(false) || g == 0.0 {
        return AtReference {
            pole,
            tau_s: 0.5 * duration,
            dw_da: 0.0,
            dw_dg: 0.0,
        };
    }
    let tau = spectral_reference_s(pole.decay_per_s, duration);
    let tau_m = fit.t_ref_s + fit.layout.drift_ref_s - seg.from_s;
    let (moved, _) = super::bands::drift_at(fit, k, seg.from_s + tau - fit.t_ref_s);
    let e = (2.0 * pole.decay_per_s * (tau_m - tau)).exp();
    AtReference {
        pole: moved,
        tau_s: tau,
        dw_da: 2.0 * (tau_m - tau) * g * e,
        dw_dg: e - 1.0,
    }
}

/// The std of a function of the fit's parameters whose gradient is
/// `grad` ((parameter index, derivative) pairs), under the covariance
/// `cov` given as a function of two parameter indices.
fn linear_std(grad: &[(usize, f64)], cov: &dyn Fn(usize, usize) -> f64) -> f64 {
    let mut v = 0.0;
    for &(i, gi) in grad {
        for &(j, gj) in grad {
            v += gi * gj * cov(i, j);
        }
    }
    v.max(0.0).sqrt()
}

/// Mode `k`'s reported (f_n, xi) std ([`AtReference`]) under a covariance
/// given as a function of two parameter indices: from the (a, w) block,
/// and for a drifting mode the drift's too.
fn pole_std(
    cx: &Context,
    k: usize,
    at: &AtReference,
    cov: impl Fn(usize, usize) -> f64,
) -> (f64, f64) {
    let l = &cx.est.fit.layout;
    let (a, w) = (at.pole.decay_per_s, at.pole.omega_rad_s);
    let wn = a.hypot(w);
    let wn3 = wn * wn * wn;
    let tau = std::f64::consts::TAU;
    // f = wn / 2 pi and xi = a / wn of (a, w'), w' = w + dw_da da + dw_dg dg
    let (df_da, df_dw) = (a / (tau * wn), w / (tau * wn));
    let (dx_da, dx_dw) = (w * w / wn3, -a * w / wn3);
    let grad = |d_da: f64, d_dw: f64| -> Vec<(usize, f64)> {
        let mut g = vec![(l.decay(k), d_da + d_dw * at.dw_da), (l.omega(k), d_dw)];
        if let Some(gi) = l
            .drift_index(k)
            .filter(|_| at.dw_dg != 0.0 || at.dw_da != 0.0)
        {
            g.push((gi, d_dw * at.dw_dg));
        }
        g
    };
    (
        linear_std(&grad(df_da, df_dw), &cov),
        linear_std(&grad(dx_da, dx_dw), &cov),
    )
}

/// Mode `k`'s drift, if fitted: the zero-amplitude frequency (the pole
/// with w - g, the same at any reference) and the shift at the reported
/// time ([`AtReference`]), their std by the delta method on (a, w, g).
fn drift_of(
    cx: &Context,
    k: usize,
    at: &AtReference,
    amplitude_ref: f64,
) -> Option<FrequencyDrift> {
    let fit = &cx.est.fit;
    let l = &fit.layout;
    let gi = l.drift_index(k)?;
    let g = fit.drift_rad_s[k];
    let zero = Pole {
        omega_rad_s: fit.poles[k].omega_rad_s - g,
        ..fit.poles[k]
    };
    let pole = at.pole;
    let (f, f0) = (pole.natural_frequency_hz(), zero.natural_frequency_hz());
    let tau = std::f64::consts::TAU;
    let wn0 = zero.decay_per_s.hypot(zero.omega_rad_s);
    let wn = pole.decay_per_s.hypot(pole.omega_rad_s);
    // gradients of f0 and of f with respect to (a, w, g); f's w' = w +
    // dw_da da + dw_dg dg
    let g0 = [
        zero.decay_per_s / (tau * wn0),
        zero.omega_rad_s / (tau * wn0),
        -zero.omega_rad_s / (tau * wn0),
    ];
    let df_dw = pole.omega_rad_s / (tau * wn);
    let gf = [
        pole.decay_per_s / (tau * wn) + df_dw * at.dw_da,
        df_dw,
        df_dw * at.dw_dg,
    ];
    let gs: Vec<f64> = (0..3).map(|i| gf[i] - g0[i]).collect();
    let idx = [l.decay(k), l.omega(k), gi];
    let var = |grad: &[f64]| {
        let pairs: Vec<(usize, f64)> = idx.iter().copied().zip(grad.iter().copied()).collect();
        linear_std(&pairs, &|i, j| honest_cov(cx, i, j))
            .max(linear_std(&pairs, &|i, j| fit.covariance[(i, j)]))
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
    let at = at_reference(cx, k);
    let pole = at.pole;
    let (wf, wx) = pole_std(cx, k, &at, |i, j| fit.covariance[(i, j)]);
    let (hf, hx) = pole_std(cx, k, &at, |i, j| honest_cov(cx, i, j));
    let (crlb_f, crlb_xi) = pole_std(cx, k, &at, |i, j| cx.crlb[(i, j)]);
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
    // where the frequency holds: a drifting mode's is its instantaneous
    // frequency where the segment's spectrum measures it
    // ([`spectral_reference_s`]); a constant one's is labelled at the middle
    let tau_m = at.tau_s;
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
        drift: drift_of(cx, k, &at, amplitude_ref),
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::modal::records::{Channel, Record};
    use crate::modal::{identify, ModalOptions};
    use std::f64::consts::TAU;

    /// Simpson's rule on 20000 intervals.
    fn simpson(f: &dyn Fn(f64) -> f64, t_end: f64) -> f64 {
        let n = 20_000;
        let h = t_end / n as f64;
        let mut s = f(0.0) + f(t_end);
        for k in 1..n {
            s += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    #[test]
    fn the_spectral_reference_is_where_the_power_weighted_squared_envelope_is() {
        // <e^{-2 a t}> with the weights e^{-2 a t} over [0, T], by
        // quadrature, against e^{-2 a tau*}
        for (a, t_end) in [(0.145, 40.0), (0.145, 3.0), (0.0349, 81.7), (2.0, 0.1)] {
            let w = |t: f64| (-2.0 * a * t).exp();
            let mean = simpson(&|t| w(t) * w(t), t_end) / simpson(&w, t_end);
            let tau = spectral_reference_s(a, t_end);
            assert!(
                ((-2.0 * a * tau).exp() / mean - 1.0).abs() < 1e-9,
                "{a} {t_end}: {tau}"
            );
        }
        // a segment the mode dies out in: where the squared envelope has
        // halved; one it does not decay over: the middle
        let a = 0.145;
        assert!((spectral_reference_s(a, 400.0) - 2f64.ln() / (2.0 * a)).abs() < 1e-12);
        assert_eq!(spectral_reference_s(0.0, 10.0), 5.0);
        assert!((spectral_reference_s(1e-7, 10.0) - 5.0).abs() < 1e-5);
    }

    /// A drifting free decay like the cantilever's first mode: 6.63 Hz at
    /// zero amplitude, decaying at 0.145 /s over 40 s (100 samples/s, noise
    /// 1e-4 on an amplitude of 1), its damped frequency lower by 0.03 Hz
    /// at the start, the shift falling as the squared envelope: w(t) = w0 +
    /// c e^{-2 a t}.
    #[test]
    fn a_drifting_mode_is_reported_where_its_spectrum_measures_it() {
        let (f0, a, c_hz, rate, t_end) = (6.63, 0.145, -0.03, 100.0, 40.0);
        let (w0, c) = (TAU * f0, TAU * c_hz);
        let omega = |t: f64| w0 + c * (-2.0 * a * t).exp();
        let phase = |t: f64| w0 * t + c * (-(-2.0 * a * t).exp_m1()) / (2.0 * a);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7);
        let noise = rand_distr::Normal::new(0.0, 1e-4).unwrap();
        let time_s: Vec<f64> = (0..(t_end * rate) as usize)
            .map(|k| k as f64 / rate)
            .collect();
        let values: Vec<f64> = time_s
            .iter()
            .map(|&t| {
                (-a * t).exp() * (phase(t) + 0.3).cos()
                    + rand_distr::Distribution::sample(&noise, &mut rng)
            })
            .collect();
        let rec = Record::new(
            "drift.csv",
            time_s.clone(),
            vec![Channel {
                name: "acc".into(),
                values: values.clone(),
            }],
        );
        let r = identify(&rec, &ModalOptions::default()).unwrap();
        assert_eq!(r.modes.len(), 1, "{:?}", r.modes);
        let m = &r.modes[0];
        assert!(m.drift.is_some(), "{m:?}");
        let (from, to) = (r.segment_s[0], r.segment_s[1]);
        let tau = m.reference_time_s - from;
        assert!(
            (tau - spectral_reference_s(m.decay_per_s, to - from)).abs() < 1e-9,
            "{tau}"
        );
        // the exact instantaneous (natural) frequency at the reported time
        let exact = |t: f64| omega(t).hypot(a) / TAU;
        let at_ref = exact(m.reference_time_s);
        assert!(
            (m.frequency_hz - at_ref).abs() < 3.0 * m.frequency_std_hz.max(1e-5),
            "{} vs {at_ref} ({})",
            m.frequency_hz,
            m.frequency_std_hz
        );
        // the peak of the segment's spectrum (no window: the decay is its
        // own; the DFT on a 1e-5 Hz grid around the line) is not the
        // centroid: X = 1 / s - i c / (s (s + 2 a)), s = a + i (w - w(inf)),
        // peaks at w(inf) + c / 9 to first order in c / (3 a) (here 0.43),
        // where the squared envelope is 1 / 9 of the start's
        let seg: Vec<(f64, f64)> = time_s
            .iter()
            .zip(&values)
            .filter(|(t, _)| **t >= from && **t <= to)
            .map(|(t, v)| (*t, *v))
            .collect();
        let power = |f: f64| {
            let (re, im) = seg.iter().fold((0.0, 0.0), |(re, im), &(t, v)| {
                let p = TAU * f * t;
                (re + v * p.cos(), im - v * p.sin())
            });
            re * re + im * im
        };
        let peak = (0..4000)
            .map(|i| f0 - 0.03 + i as f64 * 1e-5)
            .max_by(|x, y| power(*x).total_cmp(&power(*y)))
            .unwrap();
        let span = exact(to) - exact(from);
        let middle = exact(0.5 * (from + to));
        println!(
            "reported {:.5} Hz at {tau:.3} s, exact there {at_ref:.5}, spectrum peak {peak:.5} (first order {:.5}), middle {middle:.5}, drift over the segment {span:.5}",
            m.frequency_hz,
            exact(f64::INFINITY) + c_hz / 9.0
        );
        assert!(
            (peak - (exact(f64::INFINITY) + c_hz / 9.0)).abs() < 0.15 * (c_hz / 9.0).abs(),
            "{peak}"
        );
        // the shift at the reported amplitude, and its coefficient (the same
        // at any reference)
        let d = m.drift.as_ref().unwrap();
        let amp = (-a * m.reference_time_s).exp();
        assert!(
            (m.amplitude_at_reference / amp - 1.0).abs() < 0.02,
            "{} vs {amp}",
            m.amplitude_at_reference
        );
        let want = exact(m.reference_time_s) - w0.hypot(a) / TAU;
        assert!(
            (d.shift_hz - want).abs() < 3.0 * d.shift_std_hz.max(1e-5),
            "{d:?} vs {want}"
        );
    }
}
