//! Drift in an output-only record: a trend slower than the structure's
//! modes (temperature, a sensor's bias, a building's slow lean) that holds
//! most of the record's power. An ambient record of a building (the
//! Palisaden record: 100 Hz, 90 minutes) carries below 0.2 Hz 20-500 x the
//! power of its modes at 1.9-2.7 Hz; left in, it is the channels' standard
//! deviation (their scale for the estimator), the strongest "lines" of the
//! spectrum (the output-only band is then chosen for them) and most of the
//! covariances. A person doing operational modal analysis high-passes it
//! off before the fit (pyOMA2's authors: Butterworth at 0.2 Hz); this does
//! the same from the record, with a corner found in the record.
//!
//! How a drift is told from the structure ([`find`]): the channels' Welch
//! PSDs (each scaled by its variance, pooled) averaged in third-octave
//! bands from the second bin up. A drift is a wall: from the lowest band
//! the density falls; the wall ends at the lowest band density before the
//! first band that rises [`RISE`] x above it (the first mode's flank).
//! The record drifts where the lowest band stands [`WALL`] x above that
//! minimum and the bands below it hold at least [`POWER_SHARE`] of the
//! power above it; the corner is the minimum band's lower edge. A record without
//! a drift has no such wall: a displacement record is flat below its first
//! mode, an acceleration record rises towards it, a free decay's lines
//! stand above a floor that does not climb towards zero frequency.
//!
//! How it is removed ([`remove`]): each channel less its least-squares
//! line, then a Butterworth high-pass of order [`ORDER`] at the corner, run
//! forwards from the steady state of its first sample (a high-pass passes
//! no constant, so nothing rings at the start). Order 4: its poles have
//! damping ratios sin(pi / 8) = 0.38 and sin(3 pi / 8) = 0.92, above any
//! mode's ([`super::estimator::MAX_DAMPING`] 0.2), so the stabilization
//! diagram never takes the filter for a mode; an output's power spectrum
//! is |H|^2 times the input's whatever H's phase, so a causal filter
//! changes the covariances exactly as a zero-phase one of the same |H|
//! would.

use super::spectrum::FftPlans;
use std::f64::consts::PI;

/// The high-pass's order (even: second-order sections only).
pub(crate) const ORDER: usize = 4;
/// A drift's wall: the lowest band's density over the wall's minimum.
pub(crate) const WALL: f64 = 100.0;
/// The wall ends before the first band this many times above its minimum.
pub(crate) const RISE: f64 = 3.0;
/// A drift holds at least this share of the power above its corner: a
/// steep spectrum's leakage into the lowest bins (an acceleration record,
/// falling as f^4 towards zero frequency) is a wall of density but holds
/// no power, and a drift that small does not hurt.
pub(crate) const POWER_SHARE: f64 = 0.1;
/// Welch segments: the largest power of two that leaves this many
/// (non-overlapping) segments in the record, so each band's density is an
/// average of many periodograms.
pub(crate) const SEGMENTS: usize = 16;
/// Records shorter than this (samples per channel) are not looked at.
pub(crate) const MIN_SAMPLES: usize = 4096;

/// A drift found in a record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Drift {
    /// The high-pass's corner (-3 dB), Hz: the lower edge of the wall's
    /// minimum band.
    pub(crate) corner_hz: f64,
    /// The pooled density of the lowest band over the wall's minimum.
    pub(crate) wall_ratio: f64,
    /// The pooled power below the corner over the power above it.
    pub(crate) power_ratio: f64,
}

/// The drift of `grid_channels` (uniform at `rate_hz`, NaN-free), if it
/// has one (see the module documentation).
pub(crate) fn find(
    grid_channels: &[Vec<f64>],
    rate_hz: f64,
    plans: &mut FftPlans,
) -> Option<Drift> {
    let n = grid_channels.iter().map(Vec::len).min().unwrap_or(0);
    if n < MIN_SAMPLES
        || grid_channels
            .iter()
            .any(|c| c[..n].iter().any(|v| !v.is_finite()))
    {
        return None;
    }
    let seg = 1usize << (n / SEGMENTS).max(2).ilog2();
    let mut pooled: Vec<f64> = Vec::new();
    let mut freq_hz: Vec<f64> = Vec::new();
    for c in grid_channels {
        let p = plans.welch_psd(&c[..n], rate_hz, seg);
        let df = p.freq_hz.get(1).copied().unwrap_or(0.0);
        let var: f64 = p.amplitude.iter().sum::<f64>() * df;
        if var.is_nan() || var <= 0.0 {
            continue;
        }
        if pooled.is_empty() {
            pooled = vec![0.0; p.amplitude.len()];
            freq_hz = p.freq_hz.clone();
        }
        for (a, v) in pooled.iter_mut().zip(&p.amplitude) {
            *a += v / var;
        }
    }
    let df = freq_hz.get(1).copied().unwrap_or(0.0);
    let total = pooled.iter().sum::<f64>() * df;
    let bands = third_octaves(&freq_hz, &pooled, rate_hz);
    wall(&bands, total)
}

/// (lower edge Hz, mean density, width Hz) of the third-octave bands from
/// the second bin up to `rate_hz` / 2, empty bands left out.
fn third_octaves(freq_hz: &[f64], density: &[f64], rate_hz: f64) -> Vec<(f64, f64, f64)> {
    let Some(&df) = freq_hz.get(1) else {
        return Vec::new();
    };
    let step = 2f64.powf(1.0 / 3.0);
    let mut out = Vec::new();
    let mut lo = 2.0 * df;
    while lo < 0.5 * rate_hz {
        let hi = lo * step;
        let (sum, count) = freq_hz
            .iter()
            .zip(density)
            .filter(|(f, _)| **f >= lo && **f < hi)
            .fold((0.0, 0usize), |(s, k), (_, d)| (s + d, k + 1));
        if count > 0 {
            out.push((lo, sum / count as f64, hi.min(0.5 * rate_hz) - lo));
        }
        lo = hi;
    }
    out
}

/// The drift of third-octave `bands` of a spectrum whose power in all is
/// `total` (see the module documentation; what lies below the corner is
/// the total less the bands above it: a random walk's power sits mostly in
/// the lowest two bins, which no band holds).
fn wall(bands: &[(f64, f64, f64)], total: f64) -> Option<Drift> {
    let first = bands.first()?.1;
    let mut min = 0;
    for (k, b) in bands.iter().enumerate().skip(1) {
        if b.1 < bands[min].1 {
            min = k;
        } else if b.1 > RISE * bands[min].1 {
            break;
        }
    }
    let ratio = first / bands[min].1;
    let power = |b: &[(f64, f64, f64)]| b.iter().map(|(_, d, w)| d * w).sum::<f64>();
    let above = power(&bands[min..]);
    let share = (total - above).max(0.0) / above.max(1e-300);
    (min > 0 && ratio >= WALL && share >= POWER_SHARE).then(|| Drift {
        corner_hz: bands[min].0,
        wall_ratio: ratio,
        power_ratio: share,
    })
}

/// One second-order section, b0 + b1 z^-1 + b2 z^-2 over 1 + a1 z^-1 + a2 z^-2.
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

/// The Butterworth high-pass of order [`ORDER`], corner `corner` cycles
/// per sample, by the bilinear transform (prewarped).
fn sections(corner: f64) -> Vec<Biquad> {
    let k = (PI * corner.clamp(1e-9, 0.499)).tan();
    (0..ORDER / 2)
        .map(|i| {
            let q = 1.0 / (2.0 * ((2 * i + 1) as f64 * PI / (2 * ORDER) as f64).sin());
            let norm = 1.0 / (1.0 + k / q + k * k);
            Biquad {
                b: [norm, -2.0 * norm, norm],
                a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
            }
        })
        .collect()
}

/// |H(f)| of the high-pass at `corner_hz` for a record at `rate_hz`.
#[cfg(test)]
pub(crate) fn response(corner_hz: f64, rate_hz: f64, f_hz: f64) -> f64 {
    let z1 = nalgebra::Complex::from_polar(1.0, -2.0 * PI * f_hz / rate_hz);
    let z2 = z1 * z1;
    sections(corner_hz / rate_hz)
        .iter()
        .map(|s| (z1 * s.b[1] + z2 * s.b[2] + s.b[0]) / (z1 * s.a[0] + z2 * s.a[1] + 1.0))
        .product::<nalgebra::Complex<f64>>()
        .norm()
}

/// `grid_channels` (uniform at `rate_hz`) with the drift below
/// `corner_hz` removed (see the module documentation).
pub(crate) fn remove(grid_channels: &[Vec<f64>], rate_hz: f64, corner_hz: f64) -> Vec<Vec<f64>> {
    let secs = sections(corner_hz / rate_hz);
    grid_channels
        .iter()
        .map(|c| {
            let mut y = super::ssi::detrended(c);
            let mut first = y.first().copied().unwrap_or(0.0);
            for s in &secs {
                // transposed direct form II, in the steady state of a
                // constant input `first` (output 0: b sums to 0)
                let (mut z1, mut z2) = ((s.b[1] + s.b[2]) * first, s.b[2] * first);
                for v in y.iter_mut() {
                    let out = s.b[0] * *v + z1;
                    z1 = s.b[1] * *v - s.a[0] * out + z2;
                    z2 = s.b[2] * *v - s.a[1] * out;
                    *v = out;
                }
                first = 0.0;
            }
            y
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lightly damped mode driven by white noise (deterministic
    /// generator), at `f_hz`, damping 0.02, sampled at `rate_hz`.
    fn ambient_mode(n: usize, rate_hz: f64, f_hz: f64, seed: u64) -> Vec<f64> {
        let mut s = seed;
        let mut white = || {
            // xorshift, then a sum of 4 uniforms: near-Gaussian, mean 0
            let mut acc = 0.0;
            for _ in 0..4 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                acc += (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            }
            acc
        };
        let (w, xi, dt) = (2.0 * PI * f_hz, 0.02, 1.0 / rate_hz);
        let (mut x, mut v) = (0.0, 0.0);
        (0..n)
            .map(|_| {
                // semi-implicit Euler with a white force
                v += dt * (-2.0 * xi * w * v - w * w * x) + white() * dt.sqrt();
                x += dt * v;
                x
            })
            .collect()
    }

    /// A random walk (integrated white noise), scaled to `size`.
    fn walk(n: usize, size: f64, seed: u64) -> Vec<f64> {
        let mut s = seed;
        let mut acc = 0.0;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                acc += (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                size * acc
            })
            .collect()
    }

    fn rms(y: &[f64]) -> f64 {
        (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt()
    }

    #[test]
    fn a_drift_below_the_mode_is_found_and_its_corner_is_below_the_mode() {
        let (n, rate) = (200_000, 100.0);
        let mode = ambient_mode(n, rate, 2.0, 7);
        let drift = walk(n, 50.0 * rms(&mode) / (n as f64).sqrt(), 11);
        let y: Vec<f64> = mode.iter().zip(&drift).map(|(a, b)| a + b).collect();
        assert!(rms(&drift) > 3.0 * rms(&mode), "the test's drift dominates");
        let d = find(std::slice::from_ref(&y), rate, &mut FftPlans::new()).expect("a drift");
        assert!(
            d.corner_hz > 0.2 && d.corner_hz < 2.0 / 1.2,
            "corner {} Hz",
            d.corner_hz
        );
        assert!(d.wall_ratio >= WALL, "{}", d.wall_ratio);
        assert!(d.power_ratio >= POWER_SHARE, "{}", d.power_ratio);
        // removed: what is left is the mode through the same filter (its
        // phase shifts the mode), not the drift
        let hp = remove(&[y], rate, d.corner_hz);
        let mode_hp = remove(std::slice::from_ref(&mode), rate, d.corner_hz);
        let left: Vec<f64> = hp[0].iter().zip(&mode_hp[0]).map(|(a, b)| a - b).collect();
        let settle = n / 20;
        assert!(
            rms(&left[settle..]) < 0.1 * rms(&mode),
            "left {} of the mode's {}",
            rms(&left[settle..]),
            rms(&mode)
        );
    }

    #[test]
    fn a_record_without_drift_has_none() {
        let (n, rate) = (200_000, 100.0);
        let mode = ambient_mode(n, rate, 2.0, 3);
        assert_eq!(
            find(std::slice::from_ref(&mode), rate, &mut FftPlans::new()),
            None
        );
        // its acceleration (rising towards the mode) neither
        let acc: Vec<f64> = mode.windows(3).map(|w| w[0] - 2.0 * w[1] + w[2]).collect();
        assert_eq!(find(&[acc], rate, &mut FftPlans::new()), None);
        // nor a free decay
        let decay: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                (-0.05 * t).exp() * (2.0 * PI * 2.0 * t).cos()
            })
            .collect();
        assert_eq!(find(&[decay], rate, &mut FftPlans::new()), None);
        // and a short record is not looked at
        assert_eq!(
            find(&[walk(1000, 1.0, 5)], rate, &mut FftPlans::new()),
            None
        );
    }

    #[test]
    fn the_high_pass_is_a_butterworth_of_its_order() {
        let (rate, fc) = (100.0, 1.0);
        // -3 dB at the corner, a pass band near 1, 24 dB per octave below
        assert!((response(fc, rate, fc) - 0.5f64.sqrt()).abs() < 1e-3);
        assert!((response(fc, rate, 8.0 * fc) - 1.0).abs() < 1e-3);
        let octave = response(fc, rate, fc / 8.0) / response(fc, rate, fc / 16.0);
        assert!((octave.log2() - ORDER as f64).abs() < 0.05, "{octave}");
        // a constant and a line pass as nothing
        let y = vec![(0..5000)
            .map(|k| 3.0 + 0.01 * k as f64)
            .collect::<Vec<f64>>()];
        assert!(rms(&remove(&y, rate, fc)[0]) < 1e-9);
    }

    #[test]
    fn a_sinusoid_well_above_the_corner_passes_unchanged() {
        let (rate, fc, f) = (100.0, 0.5, 5.0);
        let y: Vec<f64> = (0..20_000)
            .map(|k| (2.0 * PI * f * k as f64 / rate).sin())
            .collect();
        let hp = remove(std::slice::from_ref(&y), rate, fc);
        let gain = rms(&hp[0][5000..]) / rms(&y[5000..]);
        assert!((gain - response(fc, rate, f)).abs() < 1e-3, "{gain}");
        assert!((gain - 1.0).abs() < 1e-3, "{gain}");
    }
}
