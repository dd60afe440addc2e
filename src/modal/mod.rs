//! Modal identification from measured time records: natural frequencies,
//! damping ratios, mode shapes and per-channel equilibrium offsets, each
//! with a standard deviation and the Cramer-Rao bound beside it.
//!
//! The steps, one file each:
//! - [`records`]: read CSV/TSV (modecap, long-format tracks, Tracker);
//! - [`spectrum`]: Hann, zero-padded FFT, interpolated peaks, harmonic
//!   labels, Welch, Lomb-Scargle;
//! - [`segment`]: where the free decay starts;
//! - [`pencil`]: matrix pencil for starting poles;
//! - [`fit`]: joint nonlinear least squares of damped sinusoids with
//!   shared poles and per-channel amplitudes, phases and offsets;
//! - [`uncertainty`]: sigma from the covariance, CRLB from the noise;
//! - [`shapes`]: complex mode shapes and MAC;
//! - [`logdec`]: the thesis' logarithmic decrement (corrected), for comparison;
//! - [`planner`]: record length for a target accuracy.
//!
//! # What the numbers mean
//!
//! - `frequency_hz` is the undamped natural frequency |lambda| / 2 pi of
//!   the fitted pole lambda = -xi w_n + i w_n sqrt(1 - xi^2);
//!   `damped_frequency_hz` is Im(lambda) / 2 pi.
//! - `*_std` come from the fit's covariance s^2 (J^T W J)^-1 with s^2 the
//!   weighted residual variance (delta method to f_n and xi). `crlb_*` is
//!   the inverse Fisher matrix of the same model with the noise estimated
//!   *without* the model (high-order differences). With white noise and a
//!   right model the two agree (sigma / CRLB = 1.00-1.02 over the issue's
//!   grid, 2.5-sigma coverage 98.5 %); when the residual exceeds the noise
//!   (drifting frequency, nonlinear damping) sigma grows beyond the CRLB and
//!   `warnings` says that the white-residual sigma understates the error.
//! - `offsets` are the per-channel constants the decay settles to: for
//!   joint-angle channels, the measured posture.
//! - `shape` is each channel's complex amplitude divided by the reference
//!   channel's (the one with the best amplitude-to-noise ratio).
//!
//! ```no_run
//! use modecap::modal::{identify, records::{read_record, ReadOptions}, ModalOptions};
//! let rec = read_record("q.csv".as_ref(), &ReadOptions::default())?;
//! let res = identify(&rec, &ModalOptions::default())?;
//! for m in &res.modes {
//!     println!("{} Hz +- {}, xi {}", m.frequency_hz, m.frequency_std_hz, m.damping_ratio);
//! }
//! let posture: Vec<f64> = res.offsets.iter().map(|o| o.value).collect();
//! # Ok::<(), modecap::Error>(())
//! ```

pub mod fit;
pub mod logdec;
pub mod pencil;
pub mod planner;
pub mod records;
pub mod segment;
pub mod shapes;
pub mod spectrum;
pub mod uncertainty;

use crate::error::{Error, Result};
use pencil::Pole;
use records::Record;
use rustfft::num_complex::Complex64;
use serde::Serialize;
use spectrum::{Harmonic, SpectrumAnalyzer};

/// What to identify.
#[derive(Debug, Clone)]
pub struct ModalOptions {
    /// Number of modes; None: every significant spectral line that is not
    /// a harmonic or combination of stronger ones (up to `max_modes`).
    pub modes: Option<usize>,
    /// Analyse from this time (s); None: the detected free-decay start.
    pub from_s: Option<f64>,
    /// Analyse up to this time (s); None: the end of the record.
    pub to_s: Option<f64>,
    pub max_modes: usize,
    /// Also fit strong harmonic lines (e.g. 2 f1) as extra damped
    /// sinusoids, so they do not end up in the residual.
    pub fit_harmonics: bool,
}

impl Default for ModalOptions {
    fn default() -> Self {
        ModalOptions {
            modes: None,
            from_s: None,
            to_s: None,
            max_modes: 4,
            fit_harmonics: true,
        }
    }
}

/// One identified mode.
#[derive(Debug, Clone, Serialize)]
pub struct ModeEstimate {
    /// Undamped natural frequency |lambda| / 2 pi.
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    pub damping_ratio: f64,
    pub damping_ratio_std: f64,
    /// Cramer-Rao bound (std) of the natural frequency.
    pub crlb_frequency_hz: f64,
    pub crlb_damping_ratio: f64,
    /// Largest channel amplitude of the mode at the segment start
    /// (units of that channel, `reference_channel`).
    pub amplitude: f64,
    /// Complex amplitude of every channel, divided by the reference
    /// channel's: [re, im] per channel, in channel order.
    pub shape: Vec<[f64; 2]>,
    pub reference_channel: String,
    /// Imaginary part of the pole / 2 pi.
    pub damped_frequency_hz: f64,
    pub decay_per_s: f64,
    /// 1 / frequency_hz and its std.
    pub period_s: f64,
    pub period_std_s: f64,
    /// Q = 1 / (2 xi).
    pub quality_factor: f64,
    /// Interpolated peak of the Hann-windowed, zero-padded spectrum.
    pub spectrum_peak_hz: f64,
    /// The thesis' estimates on the same segment and channel: largest bin
    /// of the plain FFT, and the log decrement of sampled peaks
    /// (averaged over 25, 35, 50 cycles, corrected formula).
    pub thesis_fft_peak_hz: Option<f64>,
    pub thesis_damping_ratio: Option<f64>,
    /// The log decrement from parabola-interpolated peaks.
    pub logdec_interpolated_damping_ratio: Option<f64>,
    /// Residual power near this mode's frequency (Welch PSD of the
    /// reference channel's residual within +-2 main lobes) over the
    /// residual's mean power: about 1 when the residual is white, as the
    /// std values assume; well above 1 when the model misses something at
    /// this frequency (a drifting frequency), and then the std values are
    /// too small by about its square root.
    pub residual_power_ratio: f64,
}

/// A channel's equilibrium (the constant the decay settles to).
#[derive(Debug, Clone, Serialize)]
pub struct Offset {
    pub channel: String,
    pub value: f64,
    pub std: f64,
}

/// The identification of one record.
#[derive(Debug, Clone, Serialize)]
pub struct ModalResult {
    /// Sorted by frequency.
    pub modes: Vec<ModeEstimate>,
    pub method: String,
    pub segment_s: [f64; 2],
    /// Spectral lines explained as harmonics or combinations of the modes.
    pub harmonics: Vec<Harmonic>,
    pub channels: Vec<String>,
    /// Per channel, in channel order.
    pub offsets: Vec<Offset>,
    /// Residual std of the fit, per channel.
    pub residual_std: Vec<f64>,
    /// Noise std estimated without the model (differences), per channel.
    pub noise_std: Vec<f64>,
    /// Finite samples used (all channels).
    pub samples: usize,
    /// 1 / median sample interval.
    pub rate_hz: f64,
    /// Samples missing from the uniform grid in the segment (dropped
    /// frames, empty cells), all channels.
    pub missing_samples: usize,
    pub iterations: usize,
    /// What the analyst should know (model inadequacy, weak modes).
    pub warnings: Vec<String>,
}

impl ModeEstimate {
    /// The shape as complex numbers, in channel order (for [`shapes::mac`]).
    pub fn shape_complex(&self) -> Vec<Complex64> {
        self.shape
            .iter()
            .map(|z| Complex64::new(z[0], z[1]))
            .collect()
    }
}

impl ModalResult {
    /// Natural frequencies (Hz), ascending.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.frequency_hz).collect()
    }
    /// Damping ratios, in mode order.
    pub fn damping_ratios(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.damping_ratio).collect()
    }
    /// The equilibrium of every channel, in channel order (for joint-angle
    /// channels: the measured posture, rad).
    pub fn offset_values(&self) -> Vec<f64> {
        self.offsets.iter().map(|o| o.value).collect()
    }
    /// The equilibrium of the channel named `name`.
    pub fn offset(&self, name: &str) -> Option<&Offset> {
        self.offsets.iter().find(|o| o.channel == name)
    }
    /// MAC of every identified mode against every one of `reference` (e.g.
    /// the model's real mode shapes restricted to the measured channels):
    /// rows = identified modes, columns = reference shapes.
    pub fn mac_against(&self, reference: &[Vec<f64>]) -> Vec<Vec<f64>> {
        self.modes
            .iter()
            .map(|m| {
                let u = m.shape_complex();
                reference
                    .iter()
                    .map(|r| {
                        let v: Vec<Complex64> = r.iter().map(|&x| Complex64::new(x, 0.0)).collect();
                        shapes::mac(&u, &v)
                    })
                    .collect()
            })
            .collect()
    }
}

/// Identify from in-memory channels sampled at `time_s` (e.g. joint angles
/// q1, q2 from the kinematics stage); `source` names them in errors.
pub fn identify_channels(
    source: &str,
    time_s: &[f64],
    channels: &[(&str, &[f64])],
    opts: &ModalOptions,
) -> Result<ModalResult> {
    let rec = Record::new(
        source,
        time_s.to_vec(),
        channels
            .iter()
            .map(|(name, v)| records::Channel {
                name: name.to_string(),
                values: v.to_vec(),
            })
            .collect(),
    );
    identify(&rec, opts)
}

/// Linear interpolation of (t, y) (NaN skipped) onto `grid`.
pub fn resample(time_s: &[f64], y: &[f64], grid: &[f64]) -> Vec<f64> {
    let pts = spectrum::finite_points(time_s, y);
    if pts.is_empty() {
        return vec![0.0; grid.len()];
    }
    let mut j = 0;
    grid.iter()
        .map(|&g| {
            while j + 1 < pts.len() && pts[j + 1].0 < g {
                j += 1;
            }
            if g <= pts[0].0 {
                return pts[0].1;
            }
            if j + 1 >= pts.len() {
                return pts[pts.len() - 1].1;
            }
            let (a, b) = (pts[j], pts[j + 1]);
            a.1 + (b.1 - a.1) * (g - a.0) / (b.0 - a.0)
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

struct Lines {
    fundamentals: Vec<spectrum::Peak>,
    harmonics: Vec<Harmonic>,
    spectra: Vec<spectrum::Spectrum>,
}

/// Amplitude spectra of the channels: Hann-windowed, zero-padded (8x)
/// FFT of the record linearly resampled onto its median-interval grid.
/// (With random dropped frames this beats a Lomb-Scargle spectrum of the
/// raw samples, whose leakage floor from the random sampling is ~5 % of a
/// line at 30 % missing; [`spectrum::lomb_scargle`] stays available.)
fn spectra(grid_ch: &[Vec<f64>], rate_hz: f64) -> Vec<spectrum::Spectrum> {
    let n = grid_ch.first().map(|c| c.len()).unwrap_or(0);
    let mut an = SpectrumAnalyzer::new(n, 8);
    grid_ch
        .iter()
        .map(|c| an.amplitude(c, rate_hz, true))
        .collect()
}

/// Spectral lines: per-channel spectra normalised to their largest line
/// and combined by maximum.
fn lines(
    spectra: Vec<spectrum::Spectrum>,
    names: &[String],
    duration_s: f64,
    want: Option<usize>,
    max_modes: usize,
) -> Lines {
    let len = spectra.first().map(|s| s.amplitude.len()).unwrap_or(0);
    let lo_bin = 3usize.min(len); // skip DC leakage
    let mut comb = spectrum::Spectrum {
        freq_hz: spectra
            .first()
            .map(|s| s.freq_hz.clone())
            .unwrap_or_default(),
        amplitude: vec![0.0; len],
    };
    let mut owner = vec![0usize; len];
    for (c, s) in spectra.iter().enumerate() {
        let top = s.amplitude[lo_bin.min(len)..]
            .iter()
            .cloned()
            .fold(0.0, f64::max)
            .max(1e-300);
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
    let lobe_hz = 2.0 / duration_s.max(1e-9);
    // significance: well above the median level of the channel the line
    // comes from (each normalised to its largest line). The median of the
    // combined spectrum would not do: with many channels, the maximum over
    // their noise raises it, and a line that stands 30x above every
    // channel's own noise but below each one's strongest line is lost
    // (the 28-channel building-frame record's 0.30 Hz sway).
    let floors: Vec<f64> = spectra
        .iter()
        .map(|s| {
            let top = s.amplitude[lo_bin.min(len)..]
                .iter()
                .cloned()
                .fold(0.0, f64::max)
                .max(1e-300);
            median(
                s.amplitude[lo_bin.min(len)..]
                    .iter()
                    .map(|a| a / top)
                    .collect(),
            )
        })
        .collect();
    let bin_hz = comb.freq_hz.get(1).copied().unwrap_or(1.0).max(1e-300);
    let floor_at = |f: f64| {
        let k = ((f / bin_hz).round() as usize).min(len.saturating_sub(1));
        floors.get(owner[k]).copied().unwrap_or(0.0)
    };
    let significant =
        |p: &spectrum::Peak, floor: f64| p.amplitude > 20.0 * floor && p.freq_hz > 1.5 * lobe_hz;
    let mut peaks: Vec<spectrum::Peak> = spectrum::find_peaks(&comb, 0.01, 1.5 * lobe_hz, 16)
        .into_iter()
        .filter(|p| significant(p, floor_at(p.freq_hz)))
        .collect();
    // Plus each channel's own strong lines (at least 0.2 of its largest): two
    // modes that dominate different channels stay apart even when their lobes
    // merge in the combined spectrum of a short record (thesis arm, 4 s:
    // 0.91 and 1.59 Hz are 1.35 lobes apart).
    for (s, &floor) in spectra.iter().zip(&floors) {
        let top = s.amplitude[lo_bin.min(len)..]
            .iter()
            .cloned()
            .fold(0.0, f64::max)
            .max(1e-300);
        let norm = spectrum::Spectrum {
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
    let limit = want.unwrap_or(max_modes);
    // Interpolated peaks are good to a small fraction of a bin, so a line is
    // a harmonic only if it falls within 0.2 of a lobe (0.4 / T) of one: a
    // looser test takes the thesis arm's f2 = 1.586 Hz for 2 f1 = 1.824 Hz
    // in a 4 s record.
    let tol = 0.2 * lobe_hz;
    let mut fundamentals: Vec<spectrum::Peak> = Vec::new();
    let mut accepted: Vec<spectrum::Peak> = Vec::new();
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
        if spectrum::harmonic_label(p.freq_hz, &f, tol).is_some() {
            continue;
        }
        // a stronger line already taken may be this one's super-harmonic
        // (a channel that only shows 2 f1): demote it
        fundamentals.retain(|q| !(2..=4).any(|k| (q.freq_hz - k as f64 * p.freq_hz).abs() <= tol));
        if fundamentals.len() < limit {
            fundamentals.push(p);
        }
    }
    fundamentals.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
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
    Lines {
        fundamentals,
        harmonics,
        spectra,
    }
}

/// Starting poles: the matrix pencil on a decimated uniform grid, each
/// spectral line matched to the nearest pencil pole; a line without a
/// match starts at its interpolated frequency with xi = 0.005.
fn start_poles(grid_ch: &[Vec<f64>], dt_s: f64, targets_hz: &[f64], lobe_hz: f64) -> Vec<Pole> {
    let f_max = targets_hz.iter().cloned().fold(0.0, f64::max);
    let n = grid_ch.first().map(|c| c.len()).unwrap_or(0);
    let rate = 1.0 / dt_s;
    let by_alias = ((rate / (6.0 * f_max.max(1e-9))).floor() as usize).max(1);
    let by_size = n.div_ceil(450).max(1);
    // decimate (starting values only, aliasing of noise is harmless) but
    // keep >= 6 samples per period of the fastest line; truncate the rest
    let d = by_alias.min(by_size);
    let dec: Vec<Vec<f64>> = grid_ch
        .iter()
        .map(|c| c.iter().step_by(d).take(450).copied().collect())
        .collect();
    let order = 2 * targets_hz.len() + 1 + 6;
    let found = pencil::matrix_pencil(&dec, dt_s * d as f64, order).unwrap_or_default();
    targets_hz
        .iter()
        .map(|&f| {
            found
                .iter()
                .filter(|p| {
                    let xi = p.damping_ratio();
                    (p.natural_frequency_hz() - f).abs() < lobe_hz.max(0.02 * f)
                        && xi > -0.01
                        && xi < 0.2
                })
                .min_by(|a, b| {
                    (a.natural_frequency_hz() - f)
                        .abs()
                        .total_cmp(&(b.natural_frequency_hz() - f).abs())
                })
                .copied()
                .map(|p| Pole {
                    decay_per_s: p.decay_per_s.max(0.0),
                    ..p
                })
                .unwrap_or_else(|| Pole::from_modal(f, 0.005))
        })
        .collect()
}

/// A numerical failure, with the file and segment it happened on.
fn in_file(src: &std::path::Path, a: f64, b: f64, e: Error) -> Error {
    Error::input(src, format!("segment {a:.3} .. {b:.3} s: {e}"))
}

fn nearest(peaks: &[spectrum::Peak], f: f64) -> f64 {
    peaks
        .iter()
        .map(|p| p.freq_hz)
        .min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs()))
        .unwrap_or(f64::NAN)
}

/// If two fitted components sit within `min_sep_hz` of each other, the
/// indices of the components to keep (the stronger of each close pair).
fn merged(f: &fit::Fit, n_modes: usize, n_harm: usize, min_sep_hz: f64) -> Option<Vec<usize>> {
    let n = n_modes + n_harm;
    let energy = |k: usize| -> f64 {
        f.coeffs
            .iter()
            .zip(&f.residual_std)
            .map(|(c, s)| (c[k].0.powi(2) + c[k].1.powi(2)) / s.max(1e-300).powi(2))
            .sum()
    };
    let hz: Vec<f64> = f.poles.iter().map(|p| p.natural_frequency_hz()).collect();
    let mut drop = vec![false; n];
    for i in 0..n {
        for j in i + 1..n {
            if !drop[i] && !drop[j] && (hz[i] - hz[j]).abs() < min_sep_hz {
                if energy(i) >= energy(j) {
                    drop[j] = true;
                } else {
                    drop[i] = true;
                }
            }
        }
    }
    if drop.iter().any(|&d| d) && drop[..n_modes].iter().any(|&d| !d) {
        Some((0..n).filter(|&k| !drop[k]).collect())
    } else {
        None
    }
}

/// Identify the modes of `record` (all its channels jointly).
pub fn identify(record: &Record, opts: &ModalOptions) -> Result<ModalResult> {
    record.validate()?;
    let src = &record.source;
    let t = &record.time_s;
    if t.len() < 16 {
        return Err(Error::input(
            src,
            format!(
                "{} samples: too short to analyse (need at least 16)",
                t.len()
            ),
        ));
    }
    let dt = median(t.windows(2).map(|w| w[1] - w[0]).collect());
    let rate_hz = 1.0 / dt;
    let names: Vec<String> = record.channels.iter().map(|c| c.name.clone()).collect();
    // the median-interval grid; a record mostly made of gaps (a stray time
    // far from the rest) would ask for an absurd grid: refuse it instead
    let max_grid = 8 * t.len() + 1024;
    let uniform = |a: f64, b: f64| -> Result<Vec<f64>> {
        let span = ((b - a) / dt).floor();
        if !(span.is_finite() && span >= 0.0 && (span as usize) < max_grid) {
            return Err(Error::input(
                src,
                format!(
                    "{} samples spread over {:.6e} s with a median interval of {dt:.3e} s: \
                     the record is mostly gaps (a stray time value?)",
                    t.len(),
                    b - a
                ),
            ));
        }
        let m = span as usize + 1;
        Ok((0..m).map(|i| a + i as f64 * dt).collect())
    };
    let to_grid = |rec: &Record, grid: &[f64]| -> Vec<Vec<f64>> {
        rec.channels
            .iter()
            .map(|c| resample(&rec.time_s, &c.values, grid))
            .collect()
    };

    // segment
    let t_end = opts.to_s.unwrap_or(t[t.len() - 1]).min(t[t.len() - 1]);
    let window_ok = opts.from_s.is_none_or(|f| f < t_end) && t_end > t[0];
    if !window_ok {
        return Err(Error::input(
            src,
            format!(
                "the analysis window {} .. {} s does not overlap the record {:.3} .. {:.3} s",
                opts.from_s.map_or("start".to_string(), |v| format!("{v}")),
                opts.to_s.map_or("end".to_string(), |v| format!("{v}")),
                t[0],
                t[t.len() - 1]
            ),
        ));
    }
    let t_begin = match opts.from_s {
        Some(a) => a.max(t[0]),
        None => {
            let whole = record.slice(t[0], t_end);
            let w0 = whole.time_s.first().copied().unwrap_or(t[0]);
            let g = uniform(w0, *whole.time_s.last().unwrap_or(&t_end))?;
            let gc = to_grid(&whole, &g);
            let sp = spectra(&gc, rate_hz);
            let l = lines(sp, &names, g.len() as f64 * dt, Some(1), 1);
            match l.fundamentals.first() {
                Some(p) => {
                    let chans: Vec<&[f64]> = gc.iter().map(|c| c.as_slice()).collect();
                    let start = segment::free_decay_start(&g, &chans, p.freq_hz);
                    // a "free decay" of fewer than ten periods of the dominant
                    // line is no decay to analyse (hand excitation that never
                    // stops, a record that ends at its loudest): use it all
                    if t_end - start < 10.0 / p.freq_hz {
                        w0
                    } else {
                        start
                    }
                }
                None => t[0],
            }
        }
    };
    let seg = record.slice(t_begin, t_end);
    if seg.time_s.len() < 16 {
        return Err(Error::input(
            src,
            format!(
                "segment {t_begin:.3} .. {t_end:.3} s holds {} samples: too short to analyse",
                seg.time_s.len()
            ),
        ));
    }
    let a = seg.time_s[0];
    let b = seg.time_s[seg.time_s.len() - 1];
    let duration = b - a + dt;
    let grid = uniform(a, b)?;
    let grid_ch = to_grid(&seg, &grid);
    for c in &seg.channels {
        let k = c.values.iter().filter(|v| v.is_finite()).count();
        if k < 16 {
            return Err(Error::input(
                src,
                format!(
                    "channel `{}` has {k} values in {a:.3} .. {b:.3} s: too short to analyse",
                    c.name
                ),
            ));
        }
    }
    let sp = spectra(&grid_ch, rate_hz);
    let l = lines(sp, &names, duration, opts.modes, opts.max_modes);
    if l.fundamentals.is_empty() {
        return Err(Error::input(
            src,
            format!("no spectral line above the noise in {a:.3} .. {b:.3} s"),
        ));
    }
    let n_modes = l.fundamentals.len();
    let mut targets0: Vec<f64> = l.fundamentals.iter().map(|p| p.freq_hz).collect();
    let lobe_hz = 2.0 / duration;
    let mut n_harm = 0;
    if opts.fit_harmonics {
        for h in l.harmonics.iter().filter(|h| {
            // strong enough to matter in the residual
            let c = names.iter().position(|n| n == &h.channel).unwrap_or(0);
            let top = l.spectra[c]
                .amplitude
                .iter()
                .skip(3)
                .cloned()
                .fold(0.0, f64::max);
            h.amplitude > 0.02 * top
        }) {
            if n_harm < 4
                && targets0
                    .iter()
                    .all(|f| (f - h.freq_hz).abs() > 1.5 * lobe_hz)
            {
                targets0.push(h.freq_hz);
                n_harm += 1;
            }
        }
    }
    let start = start_poles(&grid_ch, dt, &targets0, lobe_hz);

    let chans: Vec<&[f64]> = seg.channels.iter().map(|c| c.values.as_slice()).collect();
    let np = fit::n_params(start.len(), chans.len());
    let finite: usize = chans
        .iter()
        .map(|c| c.iter().filter(|v| v.is_finite()).count())
        .sum();
    if finite < np + 10 {
        return Err(Error::input(
            src,
            format!("{finite} samples for {np} parameters: too short to analyse"),
        ));
    }
    let (fitted, n_fit_harm) = match fit::fit_damped_sinusoids(&seg.time_s, &chans, &start, a) {
        Ok(f) => (f, n_harm),
        Err(_) if n_harm > 0 => (
            fit::fit_damped_sinusoids(&seg.time_s, &chans, &start[..n_modes], a)
                .map_err(|e| in_file(src, a, b, e))?,
            0,
        ),
        Err(e) => return Err(in_file(src, a, b, e)),
    };
    // two components on one line (a drifting frequency): keep the stronger
    let (fitted, n_modes, n_fit_harm) = match merged(&fitted, n_modes, n_fit_harm, 1.0 / duration) {
        Some(keep) => {
            let st: Vec<Pole> = keep.iter().map(|&k| fitted.poles[k]).collect();
            let nm = keep.iter().filter(|&&k| k < n_modes).count();
            let f2 = fit::fit_damped_sinusoids(&seg.time_s, &chans, &st, a)
                .map_err(|e| in_file(src, a, b, e))?;
            (f2, nm, st.len() - nm)
        }
        None => (fitted, n_modes, n_fit_harm),
    };
    let targets: Vec<f64> = fitted
        .poles
        .iter()
        .map(|p| p.natural_frequency_hz())
        .collect();
    let n_comp = n_modes + n_fit_harm;
    let np = fit::n_params(n_comp, chans.len());
    let noise: Vec<f64> = seg
        .channels
        .iter()
        .enumerate()
        .map(|(c, ch)| {
            uncertainty::channel_noise_std(&seg.time_s, &ch.values, dt)
                .unwrap_or(fitted.residual_std[c])
        })
        .collect();
    // a noise-free channel (a constant): floor its noise so the Fisher
    // matrix stays finite
    let top = noise.iter().cloned().fold(0.0, f64::max);
    let noise: Vec<f64> = noise
        .iter()
        .map(|v| v.max(1e-6 * top).max(1e-300))
        .collect();
    let obs = fit::Obs::new(&seg.time_s, &chans, a);
    let mut params = Vec::with_capacity(np);
    for p in &fitted.poles {
        params.push(p.decay_per_s);
        params.push(p.omega_rad_s);
    }
    for c in 0..chans.len() {
        params.push(fitted.offsets[c]);
        for k in 0..n_comp {
            params.push(fitted.coeffs[c][k].0);
            params.push(fitted.coeffs[c][k].1);
        }
    }
    let crlb = uncertainty::crlb_covariance(&obs, &params, n_comp, &noise)
        .map_err(|e| in_file(src, a, b, e))?;
    // residuals on the uniform grid, per channel (for the colour check)
    let (model_vals, _) = fit::model_and_jacobian(&obs, &params, n_comp, chans.len(), false);
    let resid_grid: Vec<Vec<f64>> = (0..chans.len())
        .map(|c| {
            let (tt, rr): (Vec<f64>, Vec<f64>) = (0..obs.len())
                .filter(|&i| obs.chan[i] == c)
                .map(|i| (obs.tau[i] + a, obs.y[i] - model_vals[i]))
                .unzip();
            resample(&tt, &rr, &grid)
        })
        .collect();
    let cov = &fitted.covariance;

    let mut modes = Vec::new();
    for k in 0..n_modes {
        let pole = fitted.poles[k];
        let (sf, sx) = uncertainty::modal_std(
            &pole,
            cov[(2 * k, 2 * k)],
            cov[(2 * k, 2 * k + 1)],
            cov[(2 * k + 1, 2 * k + 1)],
        );
        let (cf, cx) = uncertainty::modal_std(
            &pole,
            crlb[(2 * k, 2 * k)],
            crlb[(2 * k, 2 * k + 1)],
            crlb[(2 * k + 1, 2 * k + 1)],
        );
        let amps: Vec<Complex64> = (0..chans.len())
            .map(|c| shapes::complex_amplitude(fitted.coeffs[c][k].0, fitted.coeffs[c][k].1))
            .collect();
        // reference: the channel where the mode is largest relative to noise
        let rc = (0..chans.len())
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
        // thesis-style estimates on the reference channel
        let fft_peak =
            spectrum::plain_fft_peak(&grid_ch[rc], rate_hz, 0.7 * f, 1.3 * f).map(|p| p.freq_hz);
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
        let (sig, edge_s) = if n_comp == 1 {
            (grid_ch[rc].clone(), 0.0)
        } else {
            (
                spectrum::bandpass(&grid_ch[rc], rate_hz, f - half_band, f + half_band),
                1.5 / f,
            )
        };
        let pk = |interp: bool| {
            let p: Vec<(f64, f64)> = logdec::peaks(&grid, &sig, f, interp)
                .into_iter()
                .filter(|p| p.0 >= a + edge_s && p.0 <= b - edge_s)
                .collect();
            logdec::thesis_damping(&p)
        };
        let (thesis_xi, interp_xi) = (pk(false), pk(true));
        let power_ratio = {
            // segments of a quarter of the record: 7 averages, lobes 4x wider
            let seg_len = (grid.len() / 4).max(16);
            let psd = spectrum::welch_psd(&resid_grid[rc], rate_hz, seg_len);
            let df = psd.freq_hz.get(1).copied().unwrap_or(1.0);
            let half = 2.0 * 2.0 * rate_hz / seg_len as f64;
            let near: Vec<f64> = psd
                .freq_hz
                .iter()
                .zip(&psd.amplitude)
                .filter(|(g, _)| (**g - f).abs() <= half.max(df))
                .map(|(_, p)| *p)
                .collect();
            let mean = psd.amplitude.iter().skip(1).sum::<f64>()
                / (psd.amplitude.len().saturating_sub(1)).max(1) as f64;
            if near.is_empty() || mean <= 0.0 {
                f64::NAN
            } else {
                near.iter().sum::<f64>() / near.len() as f64 / mean
            }
        };
        modes.push(ModeEstimate {
            frequency_hz: f,
            frequency_std_hz: sf,
            damping_ratio: xi,
            damping_ratio_std: sx,
            crlb_frequency_hz: cf,
            crlb_damping_ratio: cx,
            amplitude: amps[rc].norm(),
            shape,
            reference_channel: names[rc].clone(),
            damped_frequency_hz: pole.omega_rad_s / (2.0 * std::f64::consts::PI),
            decay_per_s: pole.decay_per_s,
            period_s: 1.0 / f,
            period_std_s: sf / (f * f),
            quality_factor: if xi > 0.0 { 0.5 / xi } else { f64::INFINITY },
            spectrum_peak_hz: nearest(&l.fundamentals, f),
            thesis_fft_peak_hz: fft_peak,
            thesis_damping_ratio: thesis_xi,
            logdec_interpolated_damping_ratio: interp_xi,
            residual_power_ratio: power_ratio,
        });
    }
    modes.sort_by(|x, y| x.frequency_hz.total_cmp(&y.frequency_hz));
    let mut harmonics = l.harmonics.clone();
    for pole in &fitted.poles[n_modes..] {
        // refine the fitted harmonic lines' frequencies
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
    let offsets = (0..chans.len())
        .map(|c| {
            let i = fit::n_params(n_comp, c);
            Offset {
                channel: names[c].clone(),
                value: fitted.offsets[c],
                std: cov[(i, i)].max(0.0).sqrt(),
            }
        })
        .collect();
    let mut warnings = Vec::new();
    // A line strong enough to be picked (>= 1 % of the strongest in the
    // spectrum of the resampled grid) whose fitted amplitude on the real
    // samples is a hundred times below the strongest mode was an artifact of
    // the resampling (a gap filled across): not a mode.
    if opts.modes.is_none() && modes.len() > 1 {
        let strongest = modes.iter().map(|m| m.amplitude.abs()).fold(0.0, f64::max);
        let before = modes.len();
        let (kept, dropped): (Vec<ModeEstimate>, Vec<ModeEstimate>) = modes
            .into_iter()
            .partition(|m| m.amplitude.abs() >= 0.01 * strongest);
        modes = kept;
        for m in &dropped {
            warnings.push(format!(
                "a spectral line at {:.4} Hz has a fitted amplitude of {:.2e}, under 1 % of the strongest mode's: an artifact of gaps in the record, not a mode",
                m.frequency_hz, m.amplitude
            ));
        }
        debug_assert!(modes.len() + dropped.len() == before);
    }
    for (c, name) in names.iter().enumerate() {
        let ratio = fitted.residual_std[c] / noise[c];
        if ratio > 2.0 {
            warnings.push(format!(
                "{name}: residual std {:.2e} is {ratio:.1} x the noise std {:.2e}: the sum of damped sinusoids does not explain the record (drifting frequency, nonlinear damping, unmodelled lines); the std values assume white residuals and understate the uncertainty",
                fitted.residual_std[c], noise[c]
            ));
        }
    }
    if let Some(want) = opts.modes {
        if modes.len() < want {
            warnings.push(format!(
                "{want} modes asked for, {} spectral line(s) above the noise that are not harmonics",
                modes.len()
            ));
        }
    }
    for (i, m) in modes.iter().enumerate() {
        if m.residual_power_ratio > 3.0 {
            warnings.push(format!(
                "mode {}: the residual near {:.4} Hz is {:.0} x its mean power (not white): its std values are too small by roughly {:.0}x",
                i + 1,
                m.frequency_hz,
                m.residual_power_ratio,
                m.residual_power_ratio.sqrt()
            ));
        }
        if m.damping_ratio <= 0.0 {
            warnings.push(format!(
                "mode {}: damping ratio {:.2e} <= 0 (growing or undamped over the segment)",
                i + 1,
                m.damping_ratio
            ));
        }
    }
    let missing = grid.len() * chans.len() - finite.min(grid.len() * chans.len());
    Ok(ModalResult {
        modes,
        method: format!(
            "matrix pencil start + joint nonlinear least squares ({} damped sinusoids{}, shared poles, per-channel amplitude/phase/offset, {} channels)",
            n_comp,
            if n_fit_harm > 0 {
                format!(" incl. {n_fit_harm} harmonic line(s)")
            } else {
                String::new()
            },
            chans.len()
        ),
        segment_s: [a, b],
        harmonics,
        channels: names,
        offsets,
        residual_std: fitted.residual_std.clone(),
        noise_std: noise,
        samples: finite,
        rate_hz,
        missing_samples: missing,
        iterations: fitted.iterations,
        warnings,
    })
}
