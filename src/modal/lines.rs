//! Stage 2, spectral lines: the amplitude spectra of the resampled
//! channels, the lines that stand above each channel's noise, which of them
//! are modes (fundamentals) and which are harmonics or combinations of
//! stronger ones, and the lines the estimator fits ([`Targets`]).

use super::median;
use super::spectrum::{self, FftPlans, Harmonic, Peak, Spectrum, SpectrumAnalyzer};

/// Bins below this are DC leakage (the detrended record's residual
/// offset and slope): never a line.
pub const DC_BINS: usize = 3;

/// The spectral lines of a segment.
#[derive(Debug, Clone)]
pub struct Lines {
    /// Lines that are modes, ascending in frequency.
    pub fundamentals: Vec<Peak>,
    /// Lines explained as harmonics or combinations of the fundamentals.
    pub harmonics: Vec<Harmonic>,
}

/// The lines to fit: the fundamentals (modes).
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// Interpolated spectral frequencies of the modes.
    pub freq_hz: Vec<f64>,
    /// How many modes (`freq_hz.len()`).
    pub modes: usize,
}

/// Amplitude spectra of the channels: Hann-windowed, zero-padded (8x)
/// FFT of the record linearly resampled onto its median-interval grid.
/// (With random dropped frames this beats a Lomb-Scargle spectrum of the
/// raw samples, whose leakage floor from the random sampling is ~5 % of a
/// line at 30 % missing; [`spectrum::lomb_scargle`] stays available.)
pub fn spectra(grid_ch: &[Vec<f64>], rate_hz: f64, plans: &mut FftPlans) -> Vec<Spectrum> {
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
/// peaks well above the floor of the channel they come from, plus each
/// channel's own strong lines (at least 0.2 of its largest), so two modes
/// that dominate different channels stay apart even when their lobes merge
/// in the combined spectrum of a short record (thesis arm, 4 s: 0.91 and
/// 1.59 Hz are 1.35 lobes apart).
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
    let floor_at = |f: f64| {
        let k = ((f / bin_hz).round() as usize).min(len.saturating_sub(1));
        floors.get(owner[k]).copied().unwrap_or(0.0)
    };
    let significant =
        |p: &Peak, floor: f64| p.amplitude > 20.0 * floor && p.freq_hz > 1.5 * lobe_hz;
    let mut peaks: Vec<Peak> = spectrum::find_peaks(comb, 0.01, 1.5 * lobe_hz, 16)
        .into_iter()
        .filter(|p| significant(p, floor_at(p.freq_hz)))
        .collect();
    for (s, &floor) in spectra.iter().zip(&floors) {
        let top = top(s, lo_bin);
        let norm = Spectrum {
            freq_hz: s.freq_hz.clone(),
            amplitude: s.amplitude.iter().map(|a| a / top).collect(),
        };
        for p in spectrum::find_peaks(&norm, 0.2, 1.5 * lobe_hz, 8) {
            if significant(&p, floor)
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
        if spectrum::harmonic_label(p.freq_hz, &f, tol_hz).is_some() {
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
/// and combined by maximum; `want` modes (default: up to `max_modes`).
pub fn pick(
    spectra: Vec<Spectrum>,
    names: &[String],
    duration_s: f64,
    want: Option<usize>,
    max_modes: usize,
) -> Lines {
    let len = spectra.first().map(|s| s.amplitude.len()).unwrap_or(0);
    let lo_bin = DC_BINS.min(len);
    let (comb, owner) = combine(&spectra, lo_bin);
    let lobe_hz = 2.0 / duration_s.max(1e-9);
    let peaks = candidates(&spectra, &comb, &owner, lo_bin, lobe_hz);
    let tol = 0.2 * lobe_hz;
    let (fundamentals, accepted) = classify(peaks, lobe_hz, tol, want.unwrap_or(max_modes));
    let f: Vec<f64> = fundamentals.iter().map(|q| q.freq_hz).collect();
    let mut harmonics = Vec::new();
    for p in &accepted {
        if f.iter().any(|&g| (g - p.freq_hz).abs() < 1e-12) {
            continue;
        }
        if let Some(label) = spectrum::harmonic_label(p.freq_hz, &f, tol) {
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
    // the spectra (8x zero-padded: 8 MB for two channels of a 10-minute
    // record) go here; nothing after the lines needs them
    Lines {
        fundamentals,
        harmonics,
    }
}

/// The lines to fit: every fundamental (the modes). Harmonic and
/// combination lines are not targets: the estimator ties them to the
/// modes ([`super::products`]).
pub fn targets(lines: &Lines) -> Targets {
    let freq_hz: Vec<f64> = lines.fundamentals.iter().map(|p| p.freq_hz).collect();
    Targets {
        modes: freq_hz.len(),
        freq_hz,
    }
}
