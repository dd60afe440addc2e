//! Decimation of a long free-decay segment to the band of its lines before
//! the fit, as SSI and EMA users low-pass and resample a record before an
//! identification (`scipy.signal.decimate`, MATLAB's `decimate`).
//!
//! The anti-alias filter is a Butterworth low-pass of order [`ORDER`]
//! (second-order sections by the bilinear transform) run **backwards** in
//! time, from the segment's end with zero state, then every D-th sample is
//! kept from the segment's first sample on. Why backwards: any linear
//! time-invariant filter maps a damped sinusoid e^{s t} to G(s) e^{s t},
//! the same pole with a complex gain that the fit's per-channel
//! coefficients absorb (the same for every channel, so shapes stay); what
//! it must not do is mix in samples from outside the segment. A filter run
//! forwards (or a zero-phase FIR) needs samples before the start, where a
//! free decay carries most of its information (the first 10 ms of the
//! benchmark's 12.5 Hz mode hold 1.6 % of it): run backwards, each output
//! depends only on the samples at and after it, and the start-up transient
//! sits at the segment's end, where the decay has died out; the last
//! [`Decimator::settle_samples`] are dropped.
//!
//! The band kept ([`band_hz`]): 0 to [`BAND_MARGIN`] times the highest line
//! the segment's spectrum shows (modes, their harmonics and combinations,
//! mode-sized and expected lines), so no line the fit is started on, and no
//! product the spectrum shows, is filtered. The cutoff is
//! [`CUTOFF_OVER_BAND`] times the band's top (the kept band's droop under
//! 1e-3 in amplitude), and the decimated rate puts the first frequency
//! that folds onto the kept band [`ALIAS_ATTENUATION_DB`] down.
//!
//! Only segments of [`MIN_SAMPLES`] samples per channel or more, without
//! missing samples, are decimated: the decimation is there for the cost of
//! long records, and shorter ones (every twin record) are fitted as they
//! are. The fit's poles come from the decimated segment; the coefficients,
//! residuals, weights and white covariance are then recomputed on the
//! whole-rate samples ([`super::fit::at_full_rate`]), so everything after
//! (diagnostics, sandwich sigma, noise floor, CRLB) sees the record as it
//! is.

use super::error::ModalError;
use super::estimator::{Estimate, Estimator};
use super::fit::{self, Obs};
use super::lines::{LineTargets, Lines};
use super::records::{Channel, Record};
use super::segment::Segment;
use std::f64::consts::PI;

/// The Butterworth filter's order (even: second-order sections only).
pub(crate) const ORDER: usize = 10;
/// The kept band's top over the highest line.
pub(crate) const BAND_MARGIN: f64 = 1.25;
/// The filter's cutoff (-3 dB) over the kept band's top.
pub(crate) const CUTOFF_OVER_BAND: f64 = 1.5;
/// Attenuation (dB) of whatever folds onto the kept band.
pub(crate) const ALIAS_ATTENUATION_DB: f64 = 80.0;
/// Segments with fewer samples per channel are not decimated.
pub(crate) const MIN_SAMPLES: usize = 20_000;

/// One second-order section, b0 + b1 z^-1 + b2 z^-2 over 1 + a1 z^-1 + a2 z^-2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

/// A Butterworth filter of even order `order` with cutoff (-3 dB) `cutoff`
/// cycles per sample (clamped below 0.499), low-pass or (`high_pass`)
/// high-pass, as second-order sections by the bilinear transform.
pub fn butterworth(order: usize, cutoff: f64, high_pass: bool) -> Vec<Biquad> {
    let k = (PI * cutoff.clamp(1e-9, 0.499)).tan();
    (0..order / 2)
        .map(|i| {
            // the analog prototype's pole pair at angle (2 i + 1) pi / (2 n)
            let q = 1.0 / (2.0 * ((2 * i + 1) as f64 * PI / (2 * order) as f64).sin());
            let norm = 1.0 / (1.0 + k / q + k * k);
            let a = [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm];
            if high_pass {
                Biquad {
                    b: [norm, -2.0 * norm, norm],
                    a,
                }
            } else {
                let b0 = k * k * norm;
                Biquad {
                    b: [b0, 2.0 * b0, b0],
                    a,
                }
            }
        })
        .collect()
}

/// `y` filtered in place by `sections`, run backwards in time (from its
/// last sample, zero state): each output depends only on the samples at
/// and after it.
pub fn filter_backwards(sections: &[Biquad], y: &mut [f64]) {
    for s in sections {
        // transposed direct form II, run from the end
        let (mut z1, mut z2) = (0.0, 0.0);
        for v in y.iter_mut().rev() {
            let out = s.b[0] * *v + z1;
            z1 = s.b[1] * *v - s.a[0] * out + z2;
            z2 = s.b[2] * *v - s.a[1] * out;
            *v = out;
        }
    }
}

/// The transfer function H(z) = prod (b0 + b1 z^-1 + b2 z^-2) / (1 + a1
/// z^-1 + a2 z^-2) of `sections`.
#[cfg(test)]
pub(crate) fn sections_transfer(
    sections: &[Biquad],
    z: nalgebra::Complex<f64>,
) -> nalgebra::Complex<f64> {
    let z1 = z.inv();
    let z2 = z1 * z1;
    sections
        .iter()
        .map(|s| (z1 * s.b[1] + z2 * s.b[2] + s.b[0]) / (z1 * s.a[0] + z2 * s.a[1] + 1.0))
        .product()
}

/// |H(f)| of `sections` at `f` cycles per sample.
#[cfg(test)]
pub(crate) fn sections_response(sections: &[Biquad], f: f64) -> f64 {
    sections_transfer(sections, nalgebra::Complex::from_polar(1.0, 2.0 * PI * f)).norm()
}

/// Samples for the start-up transient of a Butterworth of order `order`
/// at `cutoff` cycles per sample (low- or high-pass alike) to die down by
/// 1e-9: its slowest analog pole has |Re s| = 2 pi fc sin(pi / (2 n)).
pub fn settle_samples(order: usize, cutoff: f64) -> usize {
    let slowest = 2.0 * PI * cutoff * (PI / (2 * order) as f64).sin();
    (9.0 * 10f64.ln() / slowest).ceil() as usize
}

/// A Butterworth low-pass and a decimation factor.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Decimator {
    /// Every `factor`-th filtered sample is kept.
    pub(crate) factor: usize,
    /// Cutoff (-3 dB), cycles per input sample.
    pub(crate) cutoff: f64,
    sections: Vec<Biquad>,
}

impl Decimator {
    /// Decimation by `factor` (>= 1) with a Butterworth low-pass of order
    /// [`ORDER`] and cutoff `cutoff` cycles per input sample (< 0.5).
    pub(crate) fn new(factor: usize, cutoff: f64) -> Self {
        let sections = butterworth(ORDER, cutoff, false);
        Decimator {
            factor: factor.max(1),
            cutoff,
            sections,
        }
    }

    /// The decimator for a segment at `rate_hz` whose band of interest is
    /// 0 ..= `band_hz`: cutoff [`CUTOFF_OVER_BAND`] x the band, and the
    /// largest factor that keeps what folds onto the band
    /// [`ALIAS_ATTENUATION_DB`] down. None where that factor is 1.
    pub(crate) fn for_band(rate_hz: f64, band_hz: f64) -> Option<Self> {
        let fc = CUTOFF_OVER_BAND * band_hz;
        if !(fc > 0.0 && fc < 0.4 * rate_hz) {
            return None;
        }
        // |H(f)| = 1 / sqrt(1 + (f / fc)^(2 n)) (nearly, below the bilinear
        // transform's warping): down by A dB at f = fc 10^(A / (20 n))
        let f_stop = fc * 10f64.powf(ALIAS_ATTENUATION_DB / (20.0 * ORDER as f64));
        // the first frequency folding onto the band is rate / D - band
        let factor = (rate_hz / (f_stop + band_hz)).floor() as usize;
        (factor >= 2).then(|| Decimator::new(factor, fc / rate_hz))
    }

    /// |H(f)|, `f` in cycles per input sample.
    #[cfg(test)]
    pub(crate) fn response(&self, f: f64) -> f64 {
        self.transfer(nalgebra::Complex::from_polar(1.0, 2.0 * PI * f))
            .norm()
    }

    /// The transfer function H(z) = prod (b0 + b1 z^-1 + b2 z^-2) / (1 +
    /// a1 z^-1 + a2 z^-2).
    #[cfg(test)]
    pub(crate) fn transfer(&self, z: nalgebra::Complex<f64>) -> nalgebra::Complex<f64> {
        sections_transfer(&self.sections, z)
    }

    /// Samples at the end dropped for the start-up transient: the slowest
    /// pole's envelope down by 1e-9 (the poles of the analog prototype at
    /// |Re s| = 2 pi fc sin(pi / (2 n)) at the least).
    pub(crate) fn settle_samples(&self) -> usize {
        settle_samples(ORDER, self.cutoff)
    }

    /// `x` filtered backwards (from its last sample, zero state) and every
    /// `factor`-th sample from the first kept, the last
    /// [`Decimator::settle_samples`] not: output m is input sample m D.
    pub(crate) fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut y = x.to_vec();
        filter_backwards(&self.sections, &mut y);
        let keep = x.len().saturating_sub(self.settle_samples());
        y[..keep].iter().step_by(self.factor).copied().collect()
    }
}

/// The band of interest of a segment whose spectrum shows lines at
/// `lines_hz`: 0 to [`BAND_MARGIN`] times the highest.
pub(crate) fn band_hz(lines_hz: &[f64]) -> f64 {
    BAND_MARGIN * lines_hz.iter().copied().fold(0.0, f64::max)
}

/// `seg` decimated to 0 ..= `band_hz` (see the module documentation), or
/// None where it is not decimated (too short, missing samples, or no
/// factor of 2 or more).
pub(crate) fn segment(seg: &Segment, band_hz: f64) -> Option<(Segment, Decimator)> {
    let n = seg.grid_s.len();
    // uniform and complete: one sample per grid point (the grid may end a
    // sample short of the record where its span rounds down)
    if n < MIN_SAMPLES || seg.missing_samples() > 0 || seg.record.time_s.len().abs_diff(n) > 1 {
        return None;
    }
    let dec = Decimator::for_band(seg.rate_hz(), band_hz)?;
    let channels: Vec<Vec<f64>> = seg.grid_channels.iter().map(|c| dec.apply(c)).collect();
    let m = channels.first().map_or(0, Vec::len);
    if m < MIN_SAMPLES / 4 {
        return None;
    }
    let grid: Vec<f64> = seg
        .grid_s
        .iter()
        .step_by(dec.factor)
        .take(m)
        .copied()
        .collect();
    let dt = seg.dt_s * dec.factor as f64;
    Some((uniform_segment(seg, grid, channels, dt), dec))
}

/// A segment of `seg`'s channels (names, source, start reason) on the
/// uniform grid `grid` (interval `dt_s`, not empty) with the values
/// `channels`, complete: the record is the grid itself.
pub fn uniform_segment(
    seg: &Segment,
    grid: Vec<f64>,
    channels: Vec<Vec<f64>>,
    dt_s: f64,
) -> Segment {
    let record = Record::new(
        seg.record.source.clone(),
        grid.clone(),
        seg.record
            .channels
            .iter()
            .zip(&channels)
            .map(|(c, v)| Channel {
                name: c.name.clone(),
                values: v.clone(),
            })
            .collect(),
    );
    let (from, to) = (grid[0], grid[grid.len() - 1]);
    Segment {
        record,
        from_s: from,
        to_s: to,
        dt_s,
        duration_s: to - from + dt_s,
        grid_s: grid,
        grid_channels: channels,
        start_reason: seg.start_reason.clone(),
    }
}

/// Every line of `l`: the modes, their harmonics and combinations, the
/// mode-sized and the expected lines (Hz).
fn lines_hz(l: &Lines) -> Vec<f64> {
    l.fundamentals
        .iter()
        .chain(&l.ambiguous)
        .map(|p| p.freq_hz)
        .chain(l.harmonics.iter().map(|h| h.freq_hz))
        .chain(l.expected.iter().map(|e| e.peak.freq_hz))
        .collect()
}

/// `estimator`'s estimate of `seg` (lines `l`, targets `targets`), made on
/// the decimated segment where [`segment`] makes one and moved back onto
/// every sample ([`fit::at_full_rate`]), else on `seg`; and the words the
/// result's method gets for it (empty when not decimated).
pub(crate) fn estimate(
    seg: &Segment,
    l: &Lines,
    targets: &LineTargets,
    estimator: Estimator,
) -> Result<(Estimate, String), ModalError> {
    let band = band_hz(&lines_hz(l));
    let Some((low, dec)) = segment(seg, band) else {
        return Ok((estimator.estimate(seg, targets)?, String::new()));
    };
    let mut est = estimator.estimate(&low, targets)?;
    drop(low);
    let chans = seg.channels();
    let obs = Obs::new(&seg.record.time_s, &chans, seg.from_s);
    est.fit = fit::at_full_rate(&est.fit, &obs, seg.from_s).map_err(|source| ModalError::Fit {
        from_s: seg.from_s,
        to_s: seg.to_s,
        source,
    })?;
    let rate = seg.rate_hz();
    let note = format!(
        "; the poles fitted on the segment decimated {}x to {:.4} samples/s (the band 0-{:.4} Hz kept, {BAND_MARGIN} x the spectrum's highest line; a Butterworth low-pass of order {ORDER} at {:.4} Hz run backwards), the coefficients, residuals and sigma on every sample",
        dec.factor,
        rate / dec.factor as f64,
        band,
        dec.cutoff * rate
    );
    Ok((est, note))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_filter_is_a_butterworth_with_the_band_kept_and_the_aliases_gone() {
        for (rate, band) in [
            (1000.0, 40.0),
            (7314.3, 95.0),
            (256.0, 10.0),
            (1000.0, 60.0),
        ] {
            let d = Decimator::for_band(rate, band).unwrap();
            let fc = d.cutoff;
            // the bilinear Butterworth: |H|^2 = 1 / (1 + (tan(pi f) / tan(pi fc))^(2 n))
            for i in 0..=200 {
                let f = 0.5 * i as f64 / 200.0 * 0.999;
                let x = (PI * f).tan() / (PI * fc).tan();
                let want = 1.0 / (1.0 + x.powi(2 * ORDER as i32)).sqrt();
                assert!((d.response(f) - want).abs() < 1e-9, "{rate} {band} f {f}");
            }
            // passband: the kept band within 1e-3 (a droop, no ripple)
            let top = band / rate;
            for i in 0..=100 {
                let h = d.response(top * i as f64 / 100.0);
                assert!(h <= 1.0 + 1e-12 && h > 1.0 - 1e-3, "{rate} {band}: {h}");
            }
            // stopband: everything that folds onto the kept band, from
            // rate / D - band to the input's Nyquist, 80 dB down
            let stop = 1.0 / d.factor as f64 - top;
            let limit = 10f64.powf(-ALIAS_ATTENUATION_DB / 20.0);
            for i in 0..=400 {
                let f = stop + (0.5 - stop) * i as f64 / 400.0;
                assert!(
                    d.response(f) <= limit,
                    "{rate} {band} f {f}: {}",
                    d.response(f)
                );
            }
        }
        assert!(Decimator::for_band(1000.0, 300.0).is_none());
    }

    #[test]
    fn a_damped_line_keeps_its_pole_and_an_aliasing_line_is_gone() {
        // 1 kHz; a 12.5 Hz mode decaying 0.8 / s from the first sample, and
        // a steady line at rate / D - 20 Hz that would fold onto 20 Hz
        let rate = 1000.0;
        let d = Decimator::for_band(rate, 40.0).unwrap();
        let n = 40_000;
        let (a, w) = (0.8, 2.0 * PI * 12.5);
        let f_alias = rate / d.factor as f64 - 20.0;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / rate;
                (-a * t).exp() * (w * t + 0.3).cos() + 0.5 * (2.0 * PI * f_alias * t).sin()
            })
            .collect();
        let y = d.apply(&x);
        assert_eq!(y.len(), (n - d.settle_samples()).div_ceil(d.factor));
        // the output is G e^{s t} at the kept samples' own times, from the
        // very first: fit the complex gain G by least squares and check the
        // residual
        let t: Vec<f64> = (0..y.len()).map(|m| (m * d.factor) as f64 / rate).collect();
        let basis: Vec<(f64, f64)> = t
            .iter()
            .map(|&t| {
                let e = (-a * t).exp();
                (e * (w * t + 0.3).cos(), e * (w * t + 0.3).sin())
            })
            .collect();
        let (mut scc, mut scs, mut sss, mut syc, mut sys) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (&(c, s), &v) in basis.iter().zip(&y) {
            scc += c * c;
            scs += c * s;
            sss += s * s;
            syc += v * c;
            sys += v * s;
        }
        let det = scc * sss - scs * scs;
        let (gc, gs) = ((syc * sss - sys * scs) / det, (sys * scc - syc * scs) / det);
        // the gain is the filter's transfer function at z = e^{-s dt} (run
        // backwards, each output looks ahead by the group delay, where the
        // decay is lower: |G| = 0.987 here, not |H(f)|)
        let g = d.transfer(nalgebra::Complex::new(a / rate, -w / rate).exp());
        assert!(
            (gc - g.re).abs() < 1e-6 && (gs + g.im).abs() < 1e-6,
            "{gc} {gs} vs {g}"
        );
        let worst = basis
            .iter()
            .zip(&y)
            .map(|(&(c, s), &v)| (v - gc * c - gs * s).abs())
            .fold(0.0, f64::max);
        // the aliasing line (0.5 before) is 80 dB down, the line exact
        assert!(worst < 0.5 * 1e-4 + 1e-9, "worst {worst:e}");
    }

    #[test]
    fn a_long_decay_fitted_decimated_gives_the_whole_rate_modes_within_their_sigma() {
        // the cost benchmark's record, shorter: two modes (12.5 Hz xi 0.01,
        // 31.7 Hz xi 0.006) at 1 kHz on three channels, white noise 1e-3
        use crate::modal::{lines, spectrum::FftPlans, uncertainty};
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (n, rate) = (30_000, 1000.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 1e-3).unwrap();
        let t: Vec<f64> = (0..n).map(|i| i as f64 / rate).collect();
        let channels: Vec<Channel> = (0..3)
            .map(|c| Channel {
                name: format!("a{c}"),
                values: t
                    .iter()
                    .map(|&t| {
                        [(12.5, 0.01), (31.7, 0.006)]
                            .iter()
                            .enumerate()
                            .map(|(k, &(f, xi)): (usize, &(f64, f64))| {
                                let w = 2.0 * PI * f;
                                let a = (1.0 + 0.3 * c as f64) / (1.0 + k as f64);
                                a * (-xi * w * t).exp() * (w * t + 0.4 * c as f64).cos()
                            })
                            .sum::<f64>()
                            + noise.sample(&mut rng)
                    })
                    .collect(),
            })
            .collect();
        let rec = Record::new("free.csv", t, channels);
        let mut plans = FftPlans::new();
        let seg = crate::modal::segment::choose(&rec, Some(0.0), None, None, &mut plans).unwrap();
        let sp = lines::spectra(&seg.grid_channels, seg.rate_hz(), &mut plans);
        let l = lines::pick(sp, &seg.names(), seg.duration_s, None, 8, &[]);
        let targets = lines::targets(&l);
        let whole = Estimator::FreeDecay.estimate(&seg, &targets).unwrap().fit;
        let (est, note) = estimate(&seg, &l, &targets, Estimator::FreeDecay).unwrap();
        println!(
            "lines {:?}, grid {} record {} missing {}: {note}",
            lines_hz(&l),
            seg.grid_s.len(),
            seg.record.time_s.len(),
            seg.missing_samples()
        );
        assert!(note.contains("decimated"), "{note}");
        let low = est.fit;
        assert_eq!(low.modes(), 2);
        assert_eq!(whole.modes(), 2);
        assert_eq!(low.samples, whole.samples);
        let lay = &whole.layout;
        for k in 0..2 {
            let (p, q) = (whole.poles[k], low.poles[k]);
            let cov = &whole.covariance;
            let (ia, iw) = (lay.decay(k), lay.omega(k));
            let (sf, sx) = uncertainty::modal_std(&p, cov[(ia, ia)], cov[(ia, iw)], cov[(iw, iw)]);
            let df = (q.natural_frequency_hz() - p.natural_frequency_hz()).abs() / sf;
            let dx = (q.damping_ratio() - p.damping_ratio()).abs() / sx;
            println!("mode {k}: |df| / sigma {df:.3}, |dxi| / sigma {dx:.3}");
            assert!(df < 1.0 && dx < 1.0, "mode {k}: {df} {dx}");
            // the white sigma on every sample: the same within 2 %
            let cl = &low.covariance;
            let (sf2, sx2) = uncertainty::modal_std(&q, cl[(ia, ia)], cl[(ia, iw)], cl[(iw, iw)]);
            assert!((sf2 / sf - 1.0).abs() < 0.02 && (sx2 / sx - 1.0).abs() < 0.02);
            // the shape: each channel's complex amplitude over channel 0's
            for c in 1..3 {
                let z = |f: &fit::Fit, c: usize| {
                    let (a, b) = f.coeffs[c][k];
                    nalgebra::Complex::new(a, -b)
                };
                let (rw, rl) = (z(&whole, c) / z(&whole, 0), z(&low, c) / z(&low, 0));
                assert!(
                    (rw - rl).norm() < 1e-2 * rw.norm(),
                    "mode {k} ch {c}: {rw} vs {rl}"
                );
            }
        }
        // the residual on every sample: the noise
        for r in &low.residual_std {
            assert!((r / 1e-3 - 1.0).abs() < 0.05, "{r}");
        }
    }
}
