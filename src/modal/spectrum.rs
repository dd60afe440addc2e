//! Spectra: linear detrend, Hann window, zero-padded FFT, log-parabolic
//! (Gaussian) peak interpolation, labelling of harmonics, super-harmonics
//! and combination tones, Welch PSD, band-pass, and the Lomb-Scargle
//! periodogram for non-uniform sample times.
//!
//! FFTs are planned once and reused: [`FftPlans`] holds one planner (RustFFT
//! caches a plan per length) and one scratch buffer for a whole
//! identification; the free functions ([`plain_fft_peak`], [`welch_psd`],
//! [`bandpass`]) make a planner of their own for a one-off call.

use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use serde::Serialize;
use std::f64::consts::PI;
use std::sync::Arc;

/// Remove the least-squares line through (t, y); NaNs are ignored (and kept).
pub(crate) fn detrend(time_s: &[f64], y: &[f64]) -> Vec<f64> {
    let (mut n, mut st, mut sy) = (0.0, 0.0, 0.0);
    for (&t, &v) in time_s.iter().zip(y) {
        if v.is_finite() {
            n += 1.0;
            st += t;
            sy += v;
        }
    }
    if n < 2.0 {
        return y.to_vec();
    }
    let (mt, my) = (st / n, sy / n);
    let (mut stt, mut sty) = (0.0, 0.0);
    for (&t, &v) in time_s.iter().zip(y) {
        if v.is_finite() {
            stt += (t - mt) * (t - mt);
            sty += (t - mt) * (v - my);
        }
    }
    let slope = if stt > 0.0 { sty / stt } else { 0.0 };
    time_s
        .iter()
        .zip(y)
        .map(|(&t, &v)| v - my - slope * (t - mt))
        .collect()
}

/// The Hann window of length n (periodic = false: symmetric).
pub(crate) fn hann(n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![1.0; n];
    }
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos())
        .collect()
}

/// One-sided amplitude spectrum on a uniform frequency grid.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Spectrum {
    pub(crate) freq_hz: Vec<f64>,
    /// Amplitude of a sinusoid at that frequency (window gain corrected).
    pub(crate) amplitude: Vec<f64>,
}

impl Spectrum {
    /// The largest amplitude from bin `lo_bin` on (0 if there is none): the
    /// spectrum's strongest line above the DC leakage of the first bins.
    pub(crate) fn largest_above(&self, lo_bin: usize) -> f64 {
        self.amplitude
            .get(lo_bin..)
            .unwrap_or(&[])
            .iter()
            .cloned()
            .fold(0.0, f64::max)
    }
}

/// A spectral peak.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub(crate) struct Peak {
    pub(crate) freq_hz: f64,
    pub(crate) amplitude: f64,
}

/// A zero-padded FFT of a fixed length, planned once; reuse it for
/// every channel.
///
/// The padded transform of length N is never formed: a signal of n
/// samples padded to N = P M (M the power of two at or above n) has its
/// bins P q + r equal to the length-M transform of the signal modulated by
/// exp(-2 pi i r t / N), so P transforms of length M give all N bins while
/// the memory stays at M points (a 10-minute record padded 8x: 2^16 points
/// at a time instead of 2^19, 3 MB instead of 25 MB for the buffer, its
/// scratch and its plan). The amplitudes are those of the whole padded
/// transform to rounding (unit test `blocks_of_bins_are_the_padded_transform`).
pub(crate) struct SpectrumAnalyzer {
    n_fft: usize,
    /// M: the sub-transform length, a power of two dividing `n_fft`
    m: usize,
    fft: Arc<dyn Fft<f64>>,
    buf: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

/// The padded transform is at most this long where the record itself is
/// shorter (the padding of a long record is capped: 2^20 bins hold every
/// record up to 131 072 samples padded 8x, and a longer record's lines are
/// many bins wide already). Each spectrum holds N / 2 + 1 frequencies and
/// amplitudes: an hour at 256 Hz padded 8x would be 67 MB per channel.
pub(crate) const MAX_PADDED_BINS: usize = 1 << 20;

impl SpectrumAnalyzer {
    /// An analyser for signals of up to `n_samples`, zero-padded by at least
    /// `pad` (up to [`MAX_PADDED_BINS`] bins, never below the record's own
    /// power of two).
    pub(crate) fn new(n_samples: usize, pad: usize) -> Self {
        Self::with_plans(&mut FftPlans::new(), n_samples, pad)
    }

    /// As [`SpectrumAnalyzer::new`], planned by `plans`.
    pub(crate) fn with_plans(plans: &mut FftPlans, n_samples: usize, pad: usize) -> Self {
        let m = n_samples.max(2).next_power_of_two();
        let n_fft = (n_samples.max(2) * pad.max(1))
            .next_power_of_two()
            .min(MAX_PADDED_BINS.max(m));
        let fft = plans.forward(m);
        let scratch = vec![Complex64::new(0.0, 0.0); fft.get_inplace_scratch_len()];
        SpectrumAnalyzer {
            n_fft,
            m,
            fft,
            buf: vec![Complex64::new(0.0, 0.0); m],
            scratch,
        }
    }

    #[cfg(test)]
    pub(crate) fn n_fft(&self) -> usize {
        self.n_fft
    }

    /// Amplitude spectrum of uniformly sampled `y` (NaNs count as zero) at
    /// `rate_hz`, after removing a line, with a Hann window if `window`.
    pub(crate) fn amplitude(&mut self, y: &[f64], rate_hz: f64, window: bool) -> Spectrum {
        let n = y.len().min(self.n_fft);
        if n > self.m {
            // longer than planned for: a sub-transform that holds it
            self.m = n.next_power_of_two().min(self.n_fft);
            self.fft = FftPlanner::new().plan_fft_forward(self.m);
            self.buf = vec![Complex64::new(0.0, 0.0); self.m];
            self.scratch = vec![Complex64::new(0.0, 0.0); self.fft.get_inplace_scratch_len()];
        }
        let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let d = detrend(&t, &y[..n]);
        let w = if window { hann(n) } else { vec![1.0; n] };
        let gain: f64 = w.iter().sum::<f64>().max(1e-300);
        let x: Vec<f64> = (0..n)
            .map(|i| if d[i].is_finite() { d[i] * w[i] } else { 0.0 })
            .collect();
        let (big, m) = (self.n_fft, self.m);
        let p = big / m;
        let half = big / 2 + 1;
        let mut amplitude = vec![0.0; half];
        for r in 0..p {
            for (i, b) in self.buf.iter_mut().enumerate() {
                *b = match x.get(i) {
                    // exp(-2 pi i r t / N), the phase reduced mod N exactly
                    Some(&v) if r > 0 => {
                        let turn = ((r * i) % big) as f64 / big as f64;
                        Complex64::from_polar(v, -2.0 * PI * turn)
                    }
                    Some(&v) => Complex64::new(v, 0.0),
                    None => Complex64::new(0.0, 0.0),
                };
            }
            self.fft
                .process_with_scratch(&mut self.buf, &mut self.scratch);
            for (q, b) in self.buf.iter().enumerate() {
                if let Some(a) = amplitude.get_mut(p * q + r) {
                    *a = 2.0 * b.norm() / gain;
                }
            }
        }
        let df = rate_hz / big as f64;
        Spectrum {
            freq_hz: (0..half).map(|k| k as f64 * df).collect(),
            amplitude,
        }
    }
}

/// Local maxima of `s` above `min_fraction` of the largest, at least
/// `min_sep_hz` apart (the stronger kept), each refined by a parabola
/// through the log amplitudes of the three bins (exact for a Gaussian
/// main lobe, a few 1e-4 bins for a Hann lobe zero-padded 4x or more).
/// Sorted by amplitude, largest first.
pub(crate) fn find_peaks(
    s: &Spectrum,
    min_fraction: f64,
    min_sep_hz: f64,
    max_peaks: usize,
) -> Vec<Peak> {
    let a = &s.amplitude;
    if a.len() < 3 {
        return Vec::new();
    }
    let top = s.largest_above(1);
    let mut cand: Vec<Peak> = Vec::new();
    for k in 1..a.len() - 1 {
        if a[k] > a[k - 1] && a[k] >= a[k + 1] && a[k] >= min_fraction * top && a[k] > 0.0 {
            cand.push(interpolate(s, k));
        }
    }
    cand.sort_by(|x, y| y.amplitude.total_cmp(&x.amplitude));
    let mut out: Vec<Peak> = Vec::new();
    for p in cand {
        if out
            .iter()
            .all(|q| (q.freq_hz - p.freq_hz).abs() >= min_sep_hz)
        {
            out.push(p);
            if out.len() >= max_peaks {
                break;
            }
        }
    }
    out
}

/// Log-parabolic interpolation of bin `k`.
pub(crate) fn interpolate(s: &Spectrum, k: usize) -> Peak {
    let a = &s.amplitude;
    if k == 0 || k + 1 >= a.len() || a[k - 1] <= 0.0 || a[k + 1] <= 0.0 {
        return Peak {
            freq_hz: s.freq_hz[k],
            amplitude: a[k],
        };
    }
    let (l, c, r) = (a[k - 1].ln(), a[k].ln(), a[k + 1].ln());
    let den = l - 2.0 * c + r;
    let p = if den < 0.0 { 0.5 * (l - r) / den } else { 0.0 };
    let p = p.clamp(-0.5, 0.5);
    Peak {
        freq_hz: s.freq_hz[k] + p * 0.5 * (s.freq_hz[k + 1] - s.freq_hz[k - 1]),
        amplitude: (c - 0.25 * (l - r) * p).exp(),
    }
}

/// The plain FFT peak the thesis read: largest bin of the un-windowed,
/// un-padded FFT, no interpolation, within `[lo_hz, hi_hz]`.
#[cfg(test)]
pub(crate) fn plain_fft_peak(y: &[f64], rate_hz: f64, lo_hz: f64, hi_hz: f64) -> Option<Peak> {
    FftPlans::new().plain_fft_peak(y, rate_hz, lo_hz, hi_hz)
}

/// A spectral line explained by others: `k x f_i`, `f_i + f_j` or `f_i - f_j`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub(crate) struct Harmonic {
    pub(crate) freq_hz: f64,
    pub(crate) amplitude: f64,
    /// e.g. "2 x f1" (super-harmonic of mode 1), "f1 + f2".
    pub(crate) label: String,
    /// Channel where the line is strongest.
    pub(crate) channel: String,
}

/// Label `p` against the fundamentals `f` (Hz, in mode order): returns the
/// label if `p` lies within `tol_hz` of a multiple (2..=4) or a sum or
/// difference of two of them.
pub(crate) fn harmonic_label(p_hz: f64, f: &[f64], tol_hz: f64) -> Option<String> {
    let mut best: Option<(f64, String)> = None;
    let mut consider = |v: f64, label: String| {
        let e = (p_hz - v).abs();
        if e <= tol_hz && best.as_ref().is_none_or(|b| e < b.0) {
            best = Some((e, label));
        }
    };
    for (i, &fi) in f.iter().enumerate() {
        for k in 2..=4 {
            consider(k as f64 * fi, format!("{k} x f{}", i + 1));
        }
        for (j, &fj) in f.iter().enumerate().skip(i + 1) {
            consider(fi + fj, format!("f{} + f{}", i + 1, j + 1));
            consider(
                (fi - fj).abs(),
                format!("f{} - f{}", j.max(i) + 1, i.min(j) + 1),
            );
        }
    }
    best.map(|b| b.1)
}

/// Welch PSD (units^2 / Hz): Hann segments of `seg_len` samples, 50 %
/// overlap, averaged periodograms, one-sided.
#[cfg(test)]
pub(crate) fn welch_psd(y: &[f64], rate_hz: f64, seg_len: usize) -> Spectrum {
    FftPlans::new().welch_psd(y, rate_hz, seg_len)
}

/// The (t, y) pairs whose y is finite (gaps are NaN in a record).
pub(crate) fn finite_points(time_s: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    time_s
        .iter()
        .zip(y)
        .filter(|(_, v)| v.is_finite())
        .map(|(&t, &v)| (t, v))
        .collect()
}

/// Lomb-Scargle periodogram of (t, y) (NaNs skipped) on `freq_hz`, returned
/// as the amplitude of the best-fitting sinusoid at each frequency (the
/// least-squares spectrum), so peaks compare with [`SpectrumAnalyzer`].
#[cfg(test)]
pub(crate) fn lomb_scargle(time_s: &[f64], y: &[f64], freq_hz: &[f64]) -> Spectrum {
    let pts = finite_points(time_s, y);
    let n = pts.len().max(1) as f64;
    let mean = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let amplitude = freq_hz
        .iter()
        .map(|&f| {
            let w = 2.0 * PI * f;
            if w <= 0.0 {
                return 0.0;
            }
            let (s2, c2) = pts.iter().fold((0.0, 0.0), |(s, c), p| {
                (s + (2.0 * w * p.0).sin(), c + (2.0 * w * p.0).cos())
            });
            let tau = s2.atan2(c2) / (2.0 * w);
            let (mut yc, mut ys, mut cc, mut ss) = (0.0, 0.0, 0.0, 0.0);
            for p in &pts {
                let arg = w * (p.0 - tau);
                let (s, c) = arg.sin_cos();
                let v = p.1 - mean;
                yc += v * c;
                ys += v * s;
                cc += c * c;
                ss += s * s;
            }
            // a quadrature that the samples cannot see (e.g. sin at the
            // Nyquist frequency of a uniform grid) carries no amplitude
            let eps = 1e-6 * pts.len() as f64;
            let a = if cc > eps { yc / cc } else { 0.0 };
            let b = if ss > eps { ys / ss } else { 0.0 };
            (a * a + b * b).sqrt()
        })
        .collect();
    Spectrum {
        freq_hz: freq_hz.to_vec(),
        amplitude,
    }
}

/// Keep only the band `[lo_hz, hi_hz]` of uniformly sampled `y` (mean
/// removed, NaN as zero): FFT, zero the other bins, inverse FFT.
#[cfg(test)]
pub(crate) fn bandpass(y: &[f64], rate_hz: f64, lo_hz: f64, hi_hz: f64) -> Vec<f64> {
    FftPlans::new().bandpass(y, rate_hz, lo_hz, hi_hz)
}

/// One FFT planner and scratch buffer for many transforms: each length is
/// planned once (the planner caches its plans) and the scratch is reused,
/// so an identification plans its spectra, its thesis-style peaks, its
/// band-passes and its Welch PSDs once (RustFFT style: plan once, reuse).
pub(crate) struct FftPlans {
    planner: FftPlanner<f64>,
    scratch: Vec<Complex64>,
}

impl Default for FftPlans {
    fn default() -> Self {
        Self::new()
    }
}

impl FftPlans {
    pub(crate) fn new() -> Self {
        FftPlans {
            planner: FftPlanner::new(),
            scratch: Vec::new(),
        }
    }

    /// The forward FFT of length `n` (planned on first use).
    pub(crate) fn forward(&mut self, n: usize) -> Arc<dyn Fft<f64>> {
        self.planner.plan_fft_forward(n)
    }

    /// The inverse (unnormalised) FFT of length `n` (planned on first use).
    pub(crate) fn inverse(&mut self, n: usize) -> Arc<dyn Fft<f64>> {
        self.planner.plan_fft_inverse(n)
    }

    /// Run `fft` in place on `buf` with the shared scratch.
    pub(crate) fn run(&mut self, fft: &Arc<dyn Fft<f64>>, buf: &mut [Complex64]) {
        let need = fft.get_inplace_scratch_len();
        if self.scratch.len() < need {
            self.scratch.resize(need, Complex64::new(0.0, 0.0));
        }
        fft.process_with_scratch(buf, &mut self.scratch[..need]);
    }

    /// See [`plain_fft_peak`].
    pub(crate) fn plain_fft_peak(
        &mut self,
        y: &[f64],
        rate_hz: f64,
        lo_hz: f64,
        hi_hz: f64,
    ) -> Option<Peak> {
        let n = y.len();
        let fft = self.forward(n.max(2));
        let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let d = detrend(&t, y);
        let mut buf: Vec<Complex64> = d
            .iter()
            .map(|&v| Complex64::new(if v.is_finite() { v } else { 0.0 }, 0.0))
            .collect();
        buf.resize(n.max(2), Complex64::new(0.0, 0.0));
        self.run(&fft, &mut buf);
        let df = rate_hz / n as f64;
        (1..n / 2)
            .filter(|&k| {
                let f = k as f64 * df;
                f >= lo_hz && f <= hi_hz
            })
            .map(|k| Peak {
                freq_hz: k as f64 * df,
                amplitude: 2.0 * buf[k].norm() / n as f64,
            })
            .max_by(|a, b| a.amplitude.total_cmp(&b.amplitude))
    }

    /// See [`welch_psd`].
    pub(crate) fn welch_psd(&mut self, y: &[f64], rate_hz: f64, seg_len: usize) -> Spectrum {
        let seg = seg_len.clamp(2, y.len().max(2));
        let step = (seg / 2).max(1);
        let fft = self.forward(seg);
        let w = hann(seg);
        let u: f64 = w.iter().map(|v| v * v).sum();
        let half = seg / 2 + 1;
        let mut acc = vec![0.0; half];
        let mut count = 0usize;
        let mut start = 0;
        let mut buf = vec![Complex64::new(0.0, 0.0); seg];
        while start + seg <= y.len() {
            let t: Vec<f64> = (0..seg).map(|i| i as f64).collect();
            let d = detrend(&t, &y[start..start + seg]);
            for i in 0..seg {
                let v = if d[i].is_finite() { d[i] } else { 0.0 };
                buf[i] = Complex64::new(v * w[i], 0.0);
            }
            self.run(&fft, &mut buf);
            for k in 0..half {
                let s = if k == 0 || (seg % 2 == 0 && k == seg / 2) {
                    1.0
                } else {
                    2.0
                };
                acc[k] += s * buf[k].norm_sqr() / (rate_hz * u);
            }
            count += 1;
            start += step;
        }
        let c = count.max(1) as f64;
        Spectrum {
            freq_hz: (0..half).map(|k| k as f64 * rate_hz / seg as f64).collect(),
            amplitude: acc.into_iter().map(|v| v / c).collect(),
        }
    }

    /// See [`bandpass`].
    pub(crate) fn bandpass(&mut self, y: &[f64], rate_hz: f64, lo_hz: f64, hi_hz: f64) -> Vec<f64> {
        let n = y.len();
        if n < 4 {
            return y.to_vec();
        }
        let finite: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
        let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
        let fwd = self.forward(n);
        let inv = self.inverse(n);
        let mut buf: Vec<Complex64> = y
            .iter()
            .map(|&v| Complex64::new(if v.is_finite() { v - mean } else { 0.0 }, 0.0))
            .collect();
        self.run(&fwd, &mut buf);
        let df = rate_hz / n as f64;
        for (k, b) in buf.iter_mut().enumerate() {
            let f = (if k <= n / 2 { k } else { n - k }) as f64 * df;
            if f < lo_hz || f > hi_hz {
                *b = Complex64::new(0.0, 0.0);
            }
        }
        self.run(&inv, &mut buf);
        buf.iter().map(|c| c.re / n as f64).collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn sine(n: usize, rate: f64, f: f64, a: f64) -> Vec<f64> {
        (0..n)
            .map(|i| a * (2.0 * PI * f * i as f64 / rate + 0.3).cos() + 0.01 * i as f64 / n as f64)
            .collect()
    }

    #[test]
    fn interpolated_peak_is_far_finer_than_a_bin() {
        let (n, rate, f) = (1200, 30.0, 0.9123);
        let mut an = SpectrumAnalyzer::new(n, 8);
        let s = an.amplitude(&sine(n, rate, f, 0.05), rate, true);
        let p = find_peaks(&s, 0.1, 0.1, 3);
        assert_eq!(p.len(), 1);
        let bin = rate / n as f64;
        // Gaussian interpolation of a Hann lobe zero-padded 8x: < 1e-3 bin
        assert!((p[0].freq_hz - f).abs() < 1e-3 * bin, "{:?}", p[0]);
        assert!((p[0].amplitude - 0.05).abs() < 0.05 * 0.005, "{:?}", p[0]);
        let plain = plain_fft_peak(&sine(n, rate, f, 0.05), rate, 0.1, 5.0).unwrap();
        assert!((plain.freq_hz - f).abs() <= 0.5 * bin + 1e-12);
    }

    #[test]
    fn shared_plans_give_the_one_off_results_bit_for_bit() {
        let (n, rate) = (900, 30.0);
        let y = sine(n, rate, 1.3, 0.2);
        let mut plans = FftPlans::new();
        for _ in 0..2 {
            assert_eq!(
                plans.plain_fft_peak(&y, rate, 0.5, 3.0),
                plain_fft_peak(&y, rate, 0.5, 3.0)
            );
            let (a, b) = (plans.welch_psd(&y, rate, 225), welch_psd(&y, rate, 225));
            assert_eq!(a.amplitude, b.amplitude);
            assert_eq!(
                plans.bandpass(&y, rate, 1.0, 1.6),
                bandpass(&y, rate, 1.0, 1.6)
            );
            let mut shared = SpectrumAnalyzer::with_plans(&mut plans, n, 8);
            let mut own = SpectrumAnalyzer::new(n, 8);
            assert_eq!(
                shared.amplitude(&y, rate, true).amplitude,
                own.amplitude(&y, rate, true).amplitude
            );
        }
        let s = SpectrumAnalyzer::new(n, 8).amplitude(&y, rate, true);
        assert_eq!(
            s.largest_above(3),
            s.amplitude[3..].iter().cloned().fold(0.0, f64::max)
        );
        assert_eq!(s.largest_above(s.amplitude.len() + 1), 0.0);
    }

    /// The padded transform in one piece: the definition that
    /// [`SpectrumAnalyzer::amplitude`] computes in blocks of bins.
    fn padded_whole(y: &[f64], n_fft: usize) -> Vec<f64> {
        let n = y.len();
        let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let d = detrend(&t, y);
        let w = hann(n);
        let gain: f64 = w.iter().sum();
        let mut buf = vec![Complex64::new(0.0, 0.0); n_fft];
        for ((b, &v), &wi) in buf.iter_mut().zip(&d).zip(&w) {
            *b = Complex64::new(if v.is_finite() { v * wi } else { 0.0 }, 0.0);
        }
        FftPlanner::new().plan_fft_forward(n_fft).process(&mut buf);
        (0..=n_fft / 2)
            .map(|k| 2.0 * buf[k].norm() / gain)
            .collect()
    }

    #[test]
    fn blocks_of_bins_are_the_padded_transform() {
        let rate = 30.0;
        // sub-transforms of 2048 (8 of them), 1024 (8), the whole (1), and
        // a signal longer than planned for; a gap of NaNs
        for (n, pad, planned) in [
            (1200, 8, 1200),
            (1024, 8, 1024),
            (1200, 1, 1200),
            (900, 8, 300),
        ] {
            let mut y = sine(n, rate, 1.3, 0.2);
            for v in &mut y[100..110] {
                *v = f64::NAN;
            }
            let mut an = SpectrumAnalyzer::new(planned, pad);
            let s = an.amplitude(&y, rate, true);
            let whole = padded_whole(&y, an.n_fft());
            assert_eq!(s.amplitude.len(), whole.len());
            let top = whole.iter().cloned().fold(0.0, f64::max);
            let worst = s
                .amplitude
                .iter()
                .zip(&whole)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                worst <= 1e-12 * top,
                "n {n} pad {pad}: {worst:e} of {top:e}"
            );
            assert_eq!(s.freq_hz[1], rate / an.n_fft() as f64);
        }
    }

    #[test]
    fn harmonics_are_labelled() {
        let f = [0.91, 1.58];
        assert_eq!(harmonic_label(1.821, &f, 0.01).as_deref(), Some("2 x f1"));
        assert_eq!(harmonic_label(2.49, &f, 0.01).as_deref(), Some("f1 + f2"));
        assert_eq!(harmonic_label(0.67, &f, 0.01).as_deref(), Some("f2 - f1"));
        assert_eq!(harmonic_label(1.2, &f, 0.01), None);
    }

    #[test]
    fn welch_integrates_to_the_variance() {
        let (n, rate) = (4096, 50.0);
        let y = sine(n, rate, 3.0, 1.0);
        let p = welch_psd(&y, rate, 512);
        let df = p.freq_hz[1];
        let total: f64 = p.amplitude.iter().sum::<f64>() * df;
        // a unit sinusoid has variance 0.5; Hann leakage is inside the sum
        assert!((total - 0.5).abs() < 0.02, "{total}");
    }

    #[test]
    fn lomb_scargle_finds_a_line_in_dropped_samples() {
        let rate = 30.0;
        let t: Vec<f64> = (0..900)
            .filter(|i| i % 7 != 3)
            .map(|i| i as f64 / rate)
            .collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| 0.2 * (2.0 * PI * 1.3 * t).sin())
            .collect();
        let grid: Vec<f64> = (1..400).map(|k| k as f64 * 0.01).collect();
        let s = lomb_scargle(&t, &y, &grid);
        let p = find_peaks(&s, 0.2, 0.1, 1);
        assert!((p[0].freq_hz - 1.3).abs() < 0.002, "{:?}", p);
        assert!((p[0].amplitude - 0.2).abs() < 0.01, "{:?}", p);
    }
}
