//! Stage 2, spectral lines: the amplitude spectra of the resampled
//! channels, the lines that stand above each channel's noise, which of them
//! are modes (fundamentals) and which are harmonics or combinations of
//! stronger ones, and the lines the estimator fits ([`LineTargets`]).

use super::median;
use super::pencil::Pole;
use super::spectrum::{self, FftPlans, Harmonic, Peak, Spectrum, SpectrumAnalyzer};

/// Bins below this are DC leakage (the detrended record's residual
/// offset and slope): never a line.
pub(crate) const DC_BINS: usize = 3;

/// An expected line ([`super::ModalOptions::expected_hz`]) is searched for
/// within this many main lobes (2 / T each, T the segment's length) of the
/// frequency given: a model's alias is good to its frequency's error, about
/// a lobe in the records `analyze` sees.
pub(crate) const EXPECTED_WINDOW_LOBES: f64 = 2.0;

/// An expected line is located in the spectrum where its peak stands this
/// many times above the local floor of its channel
/// ([`EXPECTED_FLOOR_LOBES`]); the fit then decides whether the record
/// demands it (a chi-square test of its coefficients,
/// [`super::estimator::EXPECTED_FALSE_ALARM`]). The Hann-windowed spectrum
/// alone is a poor judge of a fast-decaying line (the window weights the
/// middle of the record, where such a line has mostly died out): the
/// 3-link twin's aliased base mode stands only 3.6-5 x its local floor
/// while the damped sinusoid fitted to it takes the residual from 1.4-1.6
/// to 0.93 x the noise. Noise alone passes 2 x the median (the Hann
/// amplitude of noise is Rayleigh distributed, its median 1.18 sigma) with
/// probability exp(-(2 x 1.18)^2 / 2) = 0.06 per bin, so most windows of
/// noise hold such a peak: the bar only keeps the fit from chasing lines
/// below the floor. (A blind line needs 20 x the median and 1 % of the
/// strongest line, `candidates`.)
pub(crate) const EXPECTED_FLOOR_FACTOR: f64 = 2.0;

/// The local floor of an expected line: the median of its channel's
/// spectrum within this many main lobes of the frequency given.
pub(crate) const EXPECTED_FLOOR_LOBES: f64 = 25.0;

/// The spectral lines of a segment.
#[derive(Debug, Clone)]
pub(crate) struct Lines {
    /// Lines that are modes, ascending in frequency.
    pub(crate) fundamentals: Vec<Peak>,
    /// Lines explained as harmonics or combinations of the fundamentals.
    pub(crate) harmonics: Vec<Harmonic>,
    /// Expected lines found (`find_expected`), in the order asked for.
    pub(crate) expected: Vec<ExpectedPeak>,
    /// Lines at a combination of the fundamentals that are mode-sized
    /// ([`AMBIGUOUS_FRACTION`]): a product or a mode, for the fit to say.
    pub(crate) ambiguous: Vec<Peak>,
}

/// A line found where the caller expected one.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ExpectedPeak {
    /// The frequency the caller expected (Hz).
    pub(crate) expected_hz: f64,
    /// The interpolated peak found near it (amplitude normalised to its
    /// channel's largest line).
    pub(crate) peak: Peak,
    /// Its amplitude over its channel's local floor.
    pub(crate) peak_to_floor: f64,
    /// The channel it stands highest in (index).
    pub(crate) channel: usize,
}

/// The lines to fit: the fundamentals (modes), then the expected lines.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LineTargets {
    /// Interpolated spectral frequencies of the modes.
    pub(crate) freq_hz: Vec<f64>,
    /// How many modes (`freq_hz.len()`).
    pub(crate) modes: usize,
    /// Interpolated spectral frequencies of the expected lines found
    /// (fitted as further damped sinusoids after the modes, each with its
    /// own free pole).
    pub(crate) expected_hz: Vec<f64>,
    /// Interpolated spectral frequencies of the mode-sized lines at a
    /// combination of the modes ([`Lines::ambiguous`]): fitted with free
    /// poles after the modes, kept as modes unless their frequency and
    /// decay are the combination's.
    pub(crate) ambiguous_hz: Vec<f64>,
}

/// Amplitude spectra of the channels: Hann-windowed, zero-padded (8x)
/// FFT of the record linearly resampled onto its median-interval grid.
/// (With random dropped frames this beats a Lomb-Scargle spectrum of the
/// raw samples, whose leakage floor from the random sampling is ~5 % of a
/// line at 30 % missing; [`spectrum::lomb_scargle`] stays available.)
pub(crate) fn spectra(grid_ch: &[Vec<f64>], rate_hz: f64, plans: &mut FftPlans) -> Vec<Spectrum> {
    let n = grid_ch.first().map(|c| c.len()).unwrap_or(0);
    let mut an = SpectrumAnalyzer::with_plans(plans, n, 8);
    grid_ch
        .iter()
        .map(|c| an.amplitude(c, rate_hz, true))
        .collect()
}

/// A channel's strongest line above the DC bins, floored so it divides.
fn top(s: &Spectrum, lo_bin: usize) -> f64 {
    s.largest_above(lo_bin).max(1e-300)
}

/// The channels' spectra each normalised to its largest line and combined
/// by maximum; per bin, the channel that holds the maximum.
fn combine(spectra: &[Spectrum], lo_bin: usize) -> (Spectrum, Vec<usize>) {
    let len = spectra.first().map(|s| s.amplitude.len()).unwrap_or(0);
    let mut comb = Spectrum {
        freq_hz: spectra
            .first()
            .map(|s| s.freq_hz.clone())
            .unwrap_or_default(),
        amplitude: vec![0.0; len],
    };
    let mut owner = vec![0usize; len];
    for (c, s) in spectra.iter().enumerate() {
        let top = top(s, lo_bin);
        for ((cv, ow), &sv) in comb.amplitude[lo_bin..]
            .iter_mut()
            .zip(owner[lo_bin..].iter_mut())
            .zip(&s.amplitude[lo_bin..])
        {
            if sv / top > *cv {
                *cv = sv / top;
                *ow = c;
            }
        }
    }
    (comb, owner)
}

/// A blind line must stand this many times above its local floor
/// ([`local_floor`]).
pub(crate) const LINE_FLOOR_FACTOR: f64 = 20.0;

/// The local floor of a blind line: the median of its channel's
/// normalised spectrum within this many main lobes of it (and no lower
/// than the median over the whole band / [`FLOOR_SPAN`]: a stretch of
/// spectrum emptied by a filter is no floor).
pub(crate) const LINE_FLOOR_LOBES: f64 = 25.0;

/// See [`LINE_FLOOR_LOBES`].
pub(crate) const FLOOR_SPAN: f64 = 1e3;

/// The median of `s`'s amplitude (normalised by `top`) within
/// [`LINE_FLOOR_LOBES`] lobes of `f_hz`, above the DC bins.
fn local_floor(s: &Spectrum, lo_bin: usize, lobe_hz: f64, f_hz: f64, top: f64) -> f64 {
    let a = &s.amplitude;
    let bin_hz = s.freq_hz.get(1).copied().unwrap_or(1.0).max(1e-300);
    let bin = |g: f64| ((g / bin_hz).round().max(0.0) as usize).min(a.len().saturating_sub(1));
    let lo = bin(f_hz - LINE_FLOOR_LOBES * lobe_hz).max(lo_bin);
    let hi = bin(f_hz + LINE_FLOOR_LOBES * lobe_hz);
    if hi <= lo {
        return 0.0;
    }
    median(a[lo..=hi].iter().map(|v| v / top).collect())
}

/// Each channel's noise floor: the median of its spectrum normalised to its
/// largest line.
///
/// The median of the combined spectrum would not do: with many channels,
/// the maximum over their noise raises it, and a line that stands 30x above
/// every channel's own noise but below each one's strongest line is lost
/// (the 28-channel building-frame record's 0.30 Hz sway).
fn floors(spectra: &[Spectrum], lo_bin: usize) -> Vec<f64> {
    spectra
        .iter()
        .map(|s| {
            let top = top(s, lo_bin);
            median(s.amplitude[lo_bin..].iter().map(|a| a / top).collect())
        })
        .collect()
}

/// Candidate lines, strongest first (at most 16): the combined spectrum's
/// peaks (down to 1e-4 of the strongest, the 4096 strongest: a long record's
/// strong lines bring many sidelobes and noise peaks) that stand [`LINE_FLOOR_FACTOR`]
/// x above the local floor of the channel they come from, or above its
/// median over the band while at least 1 % of the strongest line ([`local_floor`]:
/// a weak mode beside strong ones, or high in a sloping accelerometer
/// spectrum, is judged against the noise around it, not against the
/// strongest line), plus each channel's own strong lines (at least 0.2 of
/// its largest), so two modes that dominate different channels stay apart
/// even when their lobes merge in the combined spectrum of a short record
/// (thesis arm, 4 s: 0.91 and 1.59 Hz are 1.35 lobes apart).
fn candidates(
    spectra: &[Spectrum],
    comb: &Spectrum,
    owner: &[usize],
    lo_bin: usize,
    lobe_hz: f64,
) -> Vec<Peak> {
    let len = comb.amplitude.len();
    let floors = floors(spectra, lo_bin);
    let bin_hz = comb.freq_hz.get(1).copied().unwrap_or(1.0).max(1e-300);
    // each channel's strongest line once (not per peak: up to 4096 peaks
    // over a long record's spectrum)
    let tops: Vec<f64> = spectra.iter().map(|s| top(s, lo_bin)).collect();
    let floor_at = |f: f64, c: usize| {
        local_floor(&spectra[c], lo_bin, lobe_hz, f, tops[c]).max(floors[c] / FLOOR_SPAN)
    };
    let owner_at = |f: f64| owner[((f / bin_hz).round() as usize).min(len.saturating_sub(1))];
    // the local bar, or the whole band's: 20 x the channel's median and at
    // least 1 % of the strongest line (a random response's lightly damped
    // mode is wider than the local window, which then holds no floor)
    let significant = |p: &Peak, c: usize| {
        p.freq_hz > 1.5 * lobe_hz
            && (p.amplitude > LINE_FLOOR_FACTOR * floor_at(p.freq_hz, c)
                || (p.amplitude > LINE_FLOOR_FACTOR * floors[c] && p.amplitude >= 0.01))
    };
    let mut peaks: Vec<Peak> = spectrum::find_peaks(comb, 1e-4, 1.5 * lobe_hz, 4096)
        .into_iter()
        .filter(|p| significant(p, owner_at(p.freq_hz)))
        .collect();
    for (c, s) in spectra.iter().enumerate() {
        let top = tops[c];
        let norm = Spectrum {
            freq_hz: s.freq_hz.clone(),
            amplitude: s.amplitude.iter().map(|a| a / top).collect(),
        };
        for p in spectrum::find_peaks(&norm, 0.2, 1.5 * lobe_hz, 8) {
            if significant(&p, c)
                && !peaks
                    .iter()
                    .any(|q| (q.freq_hz - p.freq_hz).abs() < 0.5 * lobe_hz)
            {
                peaks.push(p);
            }
        }
    }
    peaks.sort_by(|a, b| b.amplitude.total_cmp(&a.amplitude));
    peaks.truncate(16);
    peaks
}

/// The label of a line at `p_hz` that sits within `tol_hz` of a
/// combination of the fundamentals `f` (Hz): a multiple (2..=4), a sum or
/// difference of two ([`spectrum::harmonic_label`]), or, with up to four
/// fundamentals, any combination of order 3 (2 f1 - f2, f1 + f2 + f3, ..).
pub(crate) fn combination_label(p_hz: f64, f: &[f64], tol_hz: f64) -> Option<String> {
    if let Some(l) = spectrum::harmonic_label(p_hz, f, tol_hz) {
        return Some(l);
    }
    if f.is_empty() || f.len() > 4 {
        return None;
    }
    let poles: Vec<Pole> = f.iter().map(|&g| Pole::from_modal(g, 0.0)).collect();
    super::products::of_order(3, &poles)
        .into_iter()
        .map(|c| {
            let hz = c.omega_rad_s(&poles) / std::f64::consts::TAU;
            ((hz - p_hz).abs(), c)
        })
        .filter(|(e, _)| *e <= tol_hz)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c.label())
}

/// A line at a combination of the modes that stands at least this
/// fraction of the weakest mode's line (normalised spectra) is mode-sized:
/// it is fitted with a free pole beside the modes, and the fit decides
/// whether it is a product (its frequency and decay those of the
/// combination, [`super::estimator`]) or a mode of its own.
pub(crate) const AMBIGUOUS_FRACTION: f64 = 0.1;

/// Split the candidates (strongest first) into fundamentals (at most
/// `limit`, ascending) and the accepted lines that are not (sidelobes of a
/// much stronger line dropped).
///
/// Interpolated peaks are good to a small fraction of a bin, so a line is
/// a harmonic only if it falls within `tol_hz` = 0.2 of a lobe (0.4 / T) of
/// one: a looser test takes the thesis arm's f2 = 1.586 Hz for 2 f1 =
/// 1.824 Hz in a 4 s record.
fn classify(peaks: Vec<Peak>, lobe_hz: f64, tol_hz: f64, limit: usize) -> (Vec<Peak>, Vec<Peak>) {
    let mut fundamentals: Vec<Peak> = Vec::new();
    let mut accepted: Vec<Peak> = Vec::new();
    for p in peaks {
        // near a much stronger line: its sidelobe, or the spread of a line
        // whose frequency drifts with amplitude; not a mode
        if accepted.iter().any(|q| {
            (q.freq_hz - p.freq_hz).abs() < 5.0 * lobe_hz && p.amplitude < 0.1 * q.amplitude
        }) {
            continue;
        }
        accepted.push(p.clone());
        let f: Vec<f64> = fundamentals.iter().map(|q| q.freq_hz).collect();
        if combination_label(p.freq_hz, &f, tol_hz).is_some() {
            continue;
        }
        // a stronger line already taken may be this one's super-harmonic
        // (a channel that only shows 2 f1): demote it
        fundamentals
            .retain(|q| !(2..=4).any(|k| (q.freq_hz - k as f64 * p.freq_hz).abs() <= tol_hz));
        if fundamentals.len() < limit {
            fundamentals.push(p);
        }
    }
    fundamentals.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    (fundamentals, accepted)
}

/// Spectral lines: per-channel spectra normalised to their largest line
/// and combined by maximum; `want` modes (default: up to `max_modes`); and
/// the lines found near the frequencies `expected_hz` (`find_expected`).
pub(crate) fn pick(
    spectra: Vec<Spectrum>,
    names: &[String],
    duration_s: f64,
    want: Option<usize>,
    max_modes: usize,
    expected_hz: &[f64],
) -> Lines {
    let len = spectra.first().map(|s| s.amplitude.len()).unwrap_or(0);
    let lo_bin = DC_BINS.min(len);
    let (comb, owner) = combine(&spectra, lo_bin);
    let lobe_hz = 2.0 / duration_s.max(1e-9);
    let peaks = candidates(&spectra, &comb, &owner, lo_bin, lobe_hz);
    let blind = peaks.clone();
    let tol = 0.2 * lobe_hz;
    let (fundamentals, accepted) = classify(peaks, lobe_hz, tol, want.unwrap_or(max_modes));
    let f: Vec<f64> = fundamentals.iter().map(|q| q.freq_hz).collect();
    let mut harmonics = Vec::new();
    for p in &accepted {
        if f.iter().any(|&g| (g - p.freq_hz).abs() < 1e-12) {
            continue;
        }
        if let Some(label) = combination_label(p.freq_hz, &f, tol) {
            let k = ((p.freq_hz / comb.freq_hz.get(1).copied().unwrap_or(1.0)).round() as usize)
                .min(len.saturating_sub(1));
            harmonics.push(Harmonic {
                freq_hz: p.freq_hz,
                amplitude: spectra[owner[k]].amplitude[k],
                label,
                channel: names.get(owner[k]).cloned().unwrap_or_default(),
            });
        }
    }
    let expected = find_expected(
        &spectra,
        lo_bin,
        lobe_hz,
        expected_hz,
        &blind,
        &fundamentals,
        &harmonics,
    );
    // the spectra (8x zero-padded: 8 MB for two channels of a 10-minute
    // record) go here; nothing after the lines needs them
    let weakest = fundamentals
        .iter()
        .map(|q| q.amplitude)
        .fold(f64::INFINITY, f64::min);
    let ambiguous = if want.is_some() {
        Vec::new()
    } else {
        accepted
            .iter()
            .filter(|p| {
                harmonics
                    .iter()
                    .any(|h| (h.freq_hz - p.freq_hz).abs() < 1e-12)
            })
            .filter(|p| p.amplitude >= AMBIGUOUS_FRACTION * weakest)
            .take(max_modes.saturating_sub(fundamentals.len()))
            .cloned()
            .collect()
    };
    Lines {
        fundamentals,
        harmonics,
        expected,
        ambiguous,
    }
}

/// The expected lines that stand in the spectra: for each frequency of
/// `expected_hz`, the strongest local maximum of each channel's normalised
/// spectrum within [`EXPECTED_WINDOW_LOBES`] main lobes of it, taken from
/// the channel where it stands highest over that channel's local floor
/// (the median within [`EXPECTED_FLOOR_LOBES`] lobes), and taken when it
/// stands more than [`EXPECTED_FLOOR_FACTOR`] x that floor (the estimator
/// then keeps it only where the fit demands it). Where no peak stands
/// there, nothing is returned. Not taken
/// either: a peak within a lobe of a fundamental or a harmonic line (that
/// line is already explained), one within 5 lobes of a blind candidate
/// 10 x stronger (its sidelobe, as [`classify`] judges), one below 1.5 lobes
/// (DC leakage), and a second expected frequency landing on a peak already
/// taken.
fn find_expected(
    spectra: &[Spectrum],
    lo_bin: usize,
    lobe_hz: f64,
    expected_hz: &[f64],
    blind: &[Peak],
    fundamentals: &[Peak],
    harmonics: &[Harmonic],
) -> Vec<ExpectedPeak> {
    let mut out: Vec<ExpectedPeak> = Vec::new();
    for &f in expected_hz.iter().filter(|f| f.is_finite()) {
        let best = spectra
            .iter()
            .enumerate()
            .filter_map(|(c, s)| expected_in(s, lo_bin, lobe_hz, f).map(|(p, r)| (c, p, r)))
            .max_by(|a, b| a.2.total_cmp(&b.2));
        let Some((channel, peak, peak_to_floor)) = best else {
            continue;
        };
        let near = |g: f64, lobes: f64| (g - peak.freq_hz).abs() < lobes * lobe_hz;
        let explained = fundamentals.iter().any(|q| near(q.freq_hz, 1.0))
            || harmonics.iter().any(|h| near(h.freq_hz, 1.0))
            || out.iter().any(|e| near(e.peak.freq_hz, 1.0));
        let sidelobe = blind
            .iter()
            .any(|q| near(q.freq_hz, 5.0) && peak.amplitude < 0.1 * q.amplitude);
        if peak_to_floor > EXPECTED_FLOOR_FACTOR
            && peak.freq_hz > 1.5 * lobe_hz
            && !explained
            && !sidelobe
        {
            out.push(ExpectedPeak {
                expected_hz: f,
                peak,
                peak_to_floor,
                channel,
            });
        }
    }
    out
}

/// Channel spectrum `s`'s strongest local maximum within
/// [`EXPECTED_WINDOW_LOBES`] of `f_hz` (normalised to its largest line),
/// and its ratio to the local floor.
fn expected_in(s: &Spectrum, lo_bin: usize, lobe_hz: f64, f_hz: f64) -> Option<(Peak, f64)> {
    let a = &s.amplitude;
    let bin_hz = s.freq_hz.get(1).copied().filter(|b| *b > 0.0)?;
    if a.len() < 3 {
        return None;
    }
    let bin = |g: f64| ((g / bin_hz).round().max(0.0) as usize).min(a.len() - 1);
    let lo = bin(f_hz - EXPECTED_WINDOW_LOBES * lobe_hz)
        .max(lo_bin)
        .max(1);
    let hi = bin(f_hz + EXPECTED_WINDOW_LOBES * lobe_hz).min(a.len() - 2);
    let k = (lo..=hi)
        .filter(|&k| a[k] > a[k - 1] && a[k] >= a[k + 1] && a[k] > 0.0)
        .max_by(|&i, &j| a[i].total_cmp(&a[j]))?;
    let (flo, fhi) = (
        bin(f_hz - EXPECTED_FLOOR_LOBES * lobe_hz).max(lo_bin),
        bin(f_hz + EXPECTED_FLOOR_LOBES * lobe_hz),
    );
    let floor = median(a.get(flo..=fhi)?.to_vec());
    let top = top(s, lo_bin);
    let mut p = spectrum::interpolate(s, k);
    let ratio = p.amplitude / floor.max(1e-300);
    p.amplitude /= top;
    Some((p, ratio))
}

/// The lines to fit: every fundamental (the modes), and the expected lines
/// found. Harmonic and combination lines are not targets: the estimator
/// ties them to the modes ([`super::products`]).
pub(crate) fn targets(lines: &Lines) -> LineTargets {
    let freq_hz: Vec<f64> = lines.fundamentals.iter().map(|p| p.freq_hz).collect();
    LineTargets {
        modes: freq_hz.len(),
        freq_hz,
        expected_hz: lines.expected.iter().map(|e| e.peak.freq_hz).collect(),
        ambiguous_hz: lines.ambiguous.iter().map(|p| p.freq_hz).collect(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::super::{identify_channels, ModalOptions};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Two channels, 20 s at 30 samples/s: a mode at 1.1 Hz and a weak
    /// line at 6.3 Hz whose spectral peak is ~0.5 % of the mode's but ~20 x
    /// its local floor (a mode the defaults find; not with one mode asked).
    fn record() -> (Vec<f64>, Vec<Vec<f64>>) {
        let (rate, n) = (30.0, 600);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 5e-5).unwrap();
        let t: Vec<f64> = (0..n).map(|k| k as f64 / rate).collect();
        let line = |t: f64, f: f64, xi: f64, a: f64, ph: f64| {
            let w = std::f64::consts::TAU * f;
            a * (-xi * w * t).exp() * (w * (1.0 - xi * xi).sqrt() * t + ph).cos()
        };
        let ch: Vec<Vec<f64>> = [(0.05, 2e-4, 0.3), (0.03, -1.5e-4, 1.1)]
            .iter()
            .map(|&(a1, a2, ph)| {
                t.iter()
                    .map(|&t| {
                        line(t, 1.1, 0.01, a1, ph)
                            + line(t, 6.3, 0.001, a2, 0.7)
                            + noise.sample(&mut rng)
                    })
                    .collect()
            })
            .collect();
        (t, ch)
    }

    #[test]
    fn an_expected_weak_line_is_fitted_when_expected_and_not_otherwise() {
        let (t, ch) = record();
        let chans = [("a", ch[0].as_slice()), ("b", ch[1].as_slice())];
        let run = |expected_hz: Vec<f64>, modes: Option<usize>| {
            identify_channels(
                "weak-line",
                &t,
                &chans,
                &ModalOptions {
                    expected_hz,
                    modes,
                    ..ModalOptions::default()
                },
            )
            .unwrap()
        };
        // the defaults take the weak line (20 x its local floor) for the
        // mode it is, with its own decay
        let all = run(Vec::new(), None);
        assert_eq!(all.modes.len(), 2, "{:?}", all.frequencies_hz());
        assert!(
            (all.modes[1].frequency_hz - 6.3).abs() < 1e-3,
            "{:?}",
            all.frequencies_hz()
        );
        assert!(
            all.residual_to_noise.iter().all(|&r| r < 1.2),
            "{:?}",
            all.residual_to_noise
        );
        // one mode asked for: the weak line left in the residual
        let blind = run(Vec::new(), Some(1));
        assert_eq!(blind.modes.len(), 1, "{:?}", blind.frequencies_hz());
        assert!((blind.modes[0].frequency_hz - 1.1).abs() < 1e-3);
        assert!(blind.expected_lines.is_empty());
        assert!(
            blind
                .products
                .iter()
                .all(|p| (p.frequency_hz - 6.3).abs() > 0.1),
            "{:?}",
            blind.products
        );
        assert!(
            blind.residual_to_noise.iter().any(|&r| r > 1.5),
            "{:?}",
            blind.residual_to_noise
        );
        // expected 0.05 Hz off (under a lobe of the 20 s record): found and
        // fitted with its own pole, not as a mode
        let seen = run(vec![6.25], Some(1));
        assert_eq!(seen.modes.len(), 1, "{:?}", seen.frequencies_hz());
        assert_eq!(seen.expected_lines.len(), 1, "{:?}", seen.expected_lines);
        let e = &seen.expected_lines[0];
        assert_eq!(e.expected_hz, 6.25);
        assert!(e.peak_to_floor > super::EXPECTED_FLOOR_FACTOR, "{e:?}");
        let l = &e.line;
        assert!(
            (l.frequency_hz - 6.3).abs() < 4.0 * l.frequency_std_hz && l.frequency_std_hz < 1e-3,
            "{l:?}"
        );
        assert!(
            (l.damping_ratio - 0.001).abs() < 4.0 * l.damping_ratio_std,
            "{l:?}"
        );
        assert!(seen.method.contains("1 expected line"), "{}", seen.method);
        assert!(
            seen.residual_to_noise.iter().all(|&r| r < 1.2),
            "{:?}",
            seen.residual_to_noise
        );
        assert!((seen.modes[0].frequency_hz - 1.1).abs() < 4.0 * seen.modes[0].frequency_std_hz);
        // where no line stands, nothing is invented
        let none = run(vec![4.7], Some(1));
        assert!(none.expected_lines.is_empty(), "{:?}", none.expected_lines);
        assert_eq!(none.modes.len(), 1);
        assert!(!none.method.contains("expected"), "{}", none.method);
        // (a noise peak there may be located and fitted, but it is dropped
        // and the modes' own fit kept: the blind result to the bit)
        assert_eq!(none.frequencies_hz(), blind.frequencies_hz());
        assert_eq!(none.residual_to_noise, blind.residual_to_noise);
        assert_eq!(none.residual_to_noise.len(), 2);
    }
}
