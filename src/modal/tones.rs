//! Steady tones in an output-only record: a line driven at a fixed
//! frequency (a machine, a fan, the mains), which the output-only
//! estimator finds as a lightly damped pole like any mode's. Told apart by
//! its statistics (Brincker, Andersen & Moller 2000, "An indicator for
//! separation of structural and harmonic modes in output-only modal
//! testing", IMAC XVIII): the record band-passed around the pole is a
//! sinusoid for a tone, whose kurtosis is 1.5, and a narrow-band Gaussian
//! process for a mode excited by broadband loads, whose kurtosis is 3.
//!
//! A mode's kurtosis is only known to within its estimate's scatter: the
//! band-passed mode is R cos(phi) with R^2 exponential, and the estimate
//! 1.5 mean(R^4) / mean(R^2)^2 has std 3 / sqrt(N) over N independent
//! envelopes, N = T xi omega (the record's length over the mode's
//! correlation time 1 / (xi omega)). A pole is a tone when the kurtosis is
//! at most [`TONE_KURTOSIS`] and stands [`SIGMAS`] such std below 3; a
//! lightly damped mode in a record of few correlation times (the sinusoid
//! it resembles there) is never called a tone: the record cannot tell.

use super::spectrum::FftPlans;

/// A band-passed pole with a kurtosis above this is no tone (halfway from
/// a sinusoid's 1.5 to a Gaussian's 3: a sinusoid holding 71 % of its
/// band's power, the rest Gaussian, has kurtosis 3 - 1.5 x 0.71^2 = 2.25).
pub(crate) const TONE_KURTOSIS: f64 = 2.25;
/// A tone's kurtosis stands this many of a mode's std below 3.
pub(crate) const SIGMAS: f64 = 4.0;
/// The band around a pole: this many times its half-power half-width
/// (xi f) each side, and at least this many bins of the record.
pub(crate) const BAND_WIDTHS: f64 = 3.0;
/// The ends of the band-passed record left out of the kurtosis (a share
/// each side: the FFT band-pass wraps around).
pub(crate) const EDGE: f64 = 0.05;

/// What the kurtosis test says of one pole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ToneTest {
    /// The kurtosis of the record band-passed around the pole.
    pub(crate) kurtosis: f64,
    /// Independent envelopes in the record (T xi omega).
    pub(crate) envelopes: f64,
    /// True: a steady tone, not a mode.
    pub(crate) tone: bool,
}

/// The kurtosis test of the pole at `freq_hz`, damping ratio
/// `damping_ratio`, on `y` (uniform at `rate_hz`, NaN-free). None when the
/// pole's band holds no sample of the spectrum (outside 0 .. rate / 2).
pub(crate) fn test(
    y: &[f64],
    rate_hz: f64,
    freq_hz: f64,
    damping_ratio: f64,
    plans: &mut FftPlans,
) -> Option<ToneTest> {
    let n = y.len();
    let duration_s = n as f64 / rate_hz;
    if n < 16 || !(freq_hz > 0.0 && freq_hz < 0.5 * rate_hz) {
        return None;
    }
    let half_width_hz =
        (BAND_WIDTHS * damping_ratio.max(0.0) * freq_hz).max(BAND_WIDTHS / duration_s);
    let band = plans.bandpass(y, rate_hz, freq_hz - half_width_hz, freq_hz + half_width_hz);
    let skip = (EDGE * n as f64) as usize;
    let k = kurtosis(&band[skip..n - skip])?;
    let envelopes = duration_s * damping_ratio.max(0.0) * std::f64::consts::TAU * freq_hz;
    let std_mode = 3.0 / envelopes.max(1e-12).sqrt();
    Some(ToneTest {
        kurtosis: k,
        envelopes,
        tone: k <= TONE_KURTOSIS && 3.0 - k >= SIGMAS * std_mode,
    })
}

/// m4 / m2^2 of `y` about its mean; None for fewer than 2 samples or no
/// spread.
pub(crate) fn kurtosis(y: &[f64]) -> Option<f64> {
    let n = y.len() as f64;
    if y.len() < 2 {
        return None;
    }
    let m = y.iter().sum::<f64>() / n;
    let (m2, m4) = y.iter().fold((0.0, 0.0), |(a, b), v| {
        let d2 = (v - m) * (v - m);
        (a + d2, b + d2 * d2)
    });
    let (m2, m4) = (m2 / n, m4 / n);
    (m2 > 0.0).then(|| m4 / (m2 * m2))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use std::f64::consts::{PI, TAU};

    /// A mode at `f_hz`, damping `xi`, driven by white noise (exactly
    /// discretised AR(2)), plus white noise of std `noise`.
    fn mode(n: usize, rate: f64, f_hz: f64, xi: f64, noise: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let dt = 1.0 / rate;
        let w = TAU * f_hz;
        let r = (-xi * w * dt).exp();
        let wd = w * (1.0 - xi * xi).sqrt();
        let (a1, a2) = (2.0 * r * (wd * dt).cos(), -r * r);
        let (mut x1, mut x2) = (0.0, 0.0);
        (0..n)
            .map(|_| {
                let e: f64 = StandardNormal.sample(&mut rng);
                let x = a1 * x1 + a2 * x2 + e;
                (x2, x1) = (x1, x);
                let v: f64 = StandardNormal.sample(&mut rng);
                x + noise * v
            })
            .collect()
    }

    #[test]
    fn kurtosis_of_a_sinusoid_and_of_gaussian_noise() {
        let s: Vec<f64> = (0..100_000)
            .map(|k| (2.0 * PI * 0.01234 * k as f64).sin())
            .collect();
        assert!((kurtosis(&s).unwrap() - 1.5).abs() < 0.01);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let g: Vec<f64> = (0..200_000)
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        assert!((kurtosis(&g).unwrap() - 3.0).abs() < 0.05);
        assert_eq!(kurtosis(&[1.0, 1.0, 1.0]), None);
    }

    #[test]
    fn a_tone_beside_a_mode_is_a_tone_and_the_mode_is_not() {
        let (n, rate) = (200_000, 100.0);
        let m = mode(n, rate, 2.0, 0.015, 0.2, 3);
        let std_m = (m.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        let y: Vec<f64> = m
            .iter()
            .enumerate()
            .map(|(k, v)| v + 0.5 * std_m * (TAU * 13.25 * k as f64 / rate).sin())
            .collect();
        let mut plans = FftPlans::new();
        // the estimator's damping for a tone: small, not zero
        let t = test(&y, rate, 13.25, 0.001, &mut plans).unwrap();
        assert!(t.tone && t.kurtosis < 1.7, "{t:?}");
        let q = test(&y, rate, 2.0, 0.015, &mut plans).unwrap();
        assert!(!q.tone && (q.kurtosis - 3.0).abs() < 0.3, "{q:?}");
    }

    #[test]
    fn modes_over_seeds_are_never_tones() {
        // 40 modes, 2000 s at 0.5-2 % damping: tens to hundreds of
        // correlation times each
        let mut plans = FftPlans::new();
        for seed in 0..40u64 {
            let xi = 0.005 + 0.015 * (seed % 4) as f64 / 3.0;
            let y = mode(100_000, 50.0, 3.0, xi, 0.1, seed);
            let t = test(&y, 50.0, 3.0, xi, &mut plans).unwrap();
            assert!(!t.tone, "seed {seed}: {t:?}");
        }
    }

    #[test]
    fn a_lightly_damped_mode_in_a_short_record_cannot_be_a_tone() {
        // 240 s at 0.1 % damping, 3 Hz: 4.5 correlation times
        let mut plans = FftPlans::new();
        let y = mode(240 * 256, 256.0, 3.0, 0.001, 0.05, 9);
        let t = test(&y, 256.0, 3.0, 0.001, &mut plans).unwrap();
        assert!(!t.tone && t.envelopes < 5.0, "{t:?}");
        // outside the spectrum: no test
        assert_eq!(test(&y, 256.0, 200.0, 0.01, &mut plans), None);
    }
}
