//! What `modecap modal` writes and prints: the result as a table or as one
//! JSON document on standard output, the segment's spectrum and the
//! stabilization diagram as SVG. The command line only parses its
//! arguments, loads the record, calls the identification and hands the
//! result here.

use crate::error::Result;
use crate::files::atomic::write_atomic;
use crate::modal::records::{Loaded, ModalJson, Record};
use crate::modal::spectrum::SpectrumAnalyzer;
use crate::modal::{resample, Estimator, ModalResult, ModeEstimate};
use crate::report::plots::{stabilization_plot, LinePlot, Marker, Series};
use std::fmt::Write as _;
use std::path::Path;

/// `modal --json`: the result and how its record was read
/// ([`ModalJson`]), pretty-printed, with a final newline.
pub fn modal_json_text(r: &ModalResult, loaded: &Loaded) -> Result<String> {
    let mut s = super::json::json_text(&ModalJson::new(r, loaded), "modal --json")?;
    s.push('\n');
    Ok(s)
}

/// `modal`'s table: the record `file` and how it was read, the segment and
/// the estimator, one row a mode, the shapes, the channels' offsets and
/// noise, the steady, product and expected lines (`expected_hz`: the lines
/// asked for with `--expected-hz`), then the warnings.
pub fn modal_text(
    r: &ModalResult,
    loaded: &Loaded,
    file: &Path,
    expected_hz: Option<&[f64]>,
) -> String {
    let mut s = header_text(r, loaded, file);
    s.push_str(&modes_table(r));
    s.push_str(&shapes_text(r));
    s.push_str(&offsets_text(r));
    s.push_str(&steady_lines_text(r));
    s.push_str(&products_text(r));
    if let Some(asked) = expected_hz {
        s.push_str(&expected_lines_text(r, asked));
    }
    for w in &r.warnings {
        let _ = writeln!(s, "\nwarning: {w}");
    }
    s
}

/// The record, how it was read, the segment, why it starts there, the
/// estimator and the method, then a blank line.
fn header_text(r: &ModalResult, loaded: &Loaded, file: &Path) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}", file.display());
    let _ = writeln!(
        s,
        "read as {}: times from {}",
        loaded.format.name(),
        loaded.timing
    );
    let _ = writeln!(
        s,
        "segment {:.3} .. {:.3} s, {:.2} samples/s, {} samples ({} missing), {} channel(s)",
        r.segment_s[0],
        r.segment_s[1],
        r.rate_hz,
        r.samples,
        r.missing_samples,
        r.channels.len()
    );
    let _ = writeln!(s, "segment start: {}", r.segment_reason);
    let _ = writeln!(
        s,
        "estimator: {} ({})",
        r.estimator.name(),
        r.estimator_reason
    );
    let _ = writeln!(s, "method: {}\n", r.method);
    s
}

/// One row a mode: frequency, damping ratio, their standard deviations and
/// Cramer-Rao bounds, Q, the thesis' FFT peak and log decrement, the period.
fn modes_table(r: &ModalResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>4} {:>12} {:>10} {:>10} {:>11} {:>10} {:>10} {:>8} {:>10} {:>10} {:>10}",
        "mode",
        "freq_hz",
        "std_hz",
        "crlb_hz",
        "damping",
        "std",
        "crlb",
        "Q",
        "fft_hz",
        "logdec",
        "period_s"
    );
    let opt = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    for (i, m) in r.modes.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>4} {:>12.6} {:>10.2e} {:>10.2e} {:>11.6} {:>10.2e} {:>10.2e} {:>8.1} {:>10} {:>10} {:>10.5}",
            i + 1,
            m.frequency_hz,
            m.frequency_std_hz,
            m.crlb_frequency_hz,
            m.damping_ratio,
            m.damping_ratio_std,
            m.crlb_damping_ratio,
            m.quality_factor,
            opt(m.thesis_fft_peak_hz, 4),
            opt(m.thesis_damping_ratio, 6),
            m.period_s
        );
    }
    s.push_str(
        "(fft_hz, logdec: the thesis' plain FFT peak and log decrement of sampled peaks)\n\n",
    );
    s
}

/// Each mode's shape: its amplitude and reference channel, then magnitude
/// and phase (deg) per channel.
fn shapes_text(r: &ModalResult) -> String {
    let mut s =
        String::from("shapes (complex amplitude / reference channel: magnitude, phase deg)\n");
    for (i, m) in r.modes.iter().enumerate() {
        let cells: Vec<String> = m
            .shape
            .iter()
            .zip(&r.channels)
            .map(|(z, c)| {
                format!(
                    "{c} {:.3} {:+.1}",
                    z[0].hypot(z[1]),
                    z[1].atan2(z[0]).to_degrees()
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "  mode {}: amplitude {:.4e} ({}): {}",
            i + 1,
            m.amplitude,
            m.reference_channel,
            cells.join(", ")
        );
    }
    s
}

/// Each channel's offset (the equilibrium) with its standard deviation, the
/// residual's and the noise's standard deviations.
fn offsets_text(r: &ModalResult) -> String {
    let mut s = String::from("\nchannel offsets (equilibrium), residual std, noise std:\n");
    for ((o, rs), ns) in r.offsets.iter().zip(&r.residual_std).zip(&r.noise_std) {
        let _ = writeln!(
            s,
            "  {:<16} {:>14.6e} +- {:.1e}   residual {:.2e}   noise {:.2e}",
            o.channel, o.value, o.std, rs, ns
        );
    }
    s
}

/// The steady lines (driven, not modes: a line that does not decay in a
/// record that decays, or a steady tone in an ambient record), when there
/// are any.
fn steady_lines_text(r: &ModalResult) -> String {
    let mut s = String::new();
    if r.steady_lines.is_empty() {
        return s;
    }
    s.push_str(match r.estimator {
        Estimator::OutputOnly => "\nsteady lines (tones: the record band-passed around each is a sinusoid, not a randomly excited mode; driven, e.g. a machine; fitted, not modes):\n",
        _ => "\nsteady lines (no decay in a record that decays: driven, e.g. mains hum; fitted, not modes):\n",
    });
    for m in &r.steady_lines {
        let _ = writeln!(
            s,
            "  {:>12.6} Hz +- {:.2e}  damping {:.2e} +- {:.1e}  amplitude {:.3e} ({})",
            m.frequency_hz,
            m.frequency_std_hz,
            m.damping_ratio,
            m.damping_ratio_std,
            m.amplitude,
            m.reference_channel
        );
    }
    s
}

/// The product lines (combinations of the modes) with their amplitude per
/// channel, when there are any.
fn products_text(r: &ModalResult) -> String {
    let mut s = String::new();
    if r.products.is_empty() {
        return s;
    }
    s.push_str("\nproducts (lines at combinations of the modes, poles tied to theirs): amplitude per channel\n");
    for h in &r.products {
        let cells: Vec<String> = h
            .amplitude
            .iter()
            .zip(&h.amplitude_std)
            .zip(&r.channels)
            .map(|((a, sd), c)| format!("{c} {a:.2e} +- {sd:.1e}"))
            .collect();
        let _ = writeln!(
            s,
            "  {:>10.5} Hz  {:<12} {}",
            h.frequency_hz,
            h.label,
            cells.join(", ")
        );
    }
    s
}

/// What became of each line asked for (`asked`, Hz): where it was found,
/// or that none was kept.
fn expected_lines_text(r: &ModalResult, asked: &[f64]) -> String {
    let mut s = String::from("\nexpected lines (fitted with free poles, not modes):\n");
    for &f in asked {
        match r.expected_lines.iter().find(|e| e.expected_hz == f) {
            Some(e) => {
                let l: &ModeEstimate = &e.line;
                let _ = writeln!(
                    s,
                    "  {f} Hz: found at {:.6} +- {:.2e} Hz, damping {:.6} +- {:.2e}, amplitude {:.3e} ({}), peak {:.1} x the local floor",
                    l.frequency_hz,
                    l.frequency_std_hz,
                    l.damping_ratio,
                    l.damping_ratio_std,
                    l.amplitude,
                    l.reference_channel,
                    e.peak_to_floor
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "  {f} Hz: no line kept (none stands there, the fit does not demand it, or it is a mode's or a product's)"
                );
            }
        }
    }
    s
}

/// Write the stabilization diagram of `r` (`modal --stabilization F.svg`)
/// to `path`, atomically.
pub fn write_stabilization(r: &ModalResult, path: &Path) -> Result<()> {
    write_atomic(path, stabilization_plot(r).to_svg()?.as_bytes())
}

/// Write the spectrum of `rec`'s analysed segment (`modal --plot F.svg`:
/// Hann, zero-padded, per channel, log scale) with `r`'s modes and their
/// products marked, to `path`, atomically.
pub fn write_spectrum(rec: &Record, r: &ModalResult, path: &Path) -> Result<()> {
    let plot = LinePlot {
        title: format!(
            "{}: spectrum {:.2} .. {:.2} s",
            rec.source.display(),
            r.segment_s[0],
            r.segment_s[1]
        ),
        x_label: "frequency (Hz)".into(),
        y_label: "amplitude".into(),
        series: spectrum_series(rec, r),
        markers: spectrum_markers(r),
        log_y: true,
        ..LinePlot::default()
    };
    write_atomic(path, plot.to_svg()?.as_bytes())
}

/// The amplitude spectrum of each channel of `rec` over `r`'s segment
/// (resampled to its rate), up to 1.5 x the highest mode or product line.
fn spectrum_series(rec: &Record, r: &ModalResult) -> Vec<Series> {
    let seg = rec.slice(r.segment_s[0], r.segment_s[1]);
    let dt = 1.0 / r.rate_hz;
    let n = ((r.segment_s[1] - r.segment_s[0]) / dt).floor() as usize + 1;
    let grid: Vec<f64> = (0..n).map(|i| r.segment_s[0] + i as f64 * dt).collect();
    let mut an = SpectrumAnalyzer::new(n, 8);
    let f_top = r
        .modes
        .iter()
        .map(|m| m.frequency_hz)
        .chain(r.products.iter().map(|h| h.frequency_hz))
        .fold(0.0f64, f64::max);
    let f_max = (1.5 * f_top).clamp(0.0, 0.5 * r.rate_hz).max(1e-3);
    seg.channels
        .iter()
        .map(|c| {
            let y = resample(&seg.time_s, &c.values, &grid);
            let s = an.amplitude(&y, r.rate_hz, true);
            Series {
                name: c.name.clone(),
                points: s
                    .freq_hz
                    .iter()
                    .zip(&s.amplitude)
                    .filter(|(f, _)| **f > 0.0 && **f <= f_max)
                    .map(|(f, a)| (*f, *a))
                    .collect(),
            }
        })
        .collect()
}

/// A marker at each mode (`f1 1.2345 Hz`) and at each product line.
fn spectrum_markers(r: &ModalResult) -> Vec<Marker> {
    let mut markers: Vec<Marker> = r
        .modes
        .iter()
        .enumerate()
        .map(|(i, m)| Marker {
            x: m.frequency_hz,
            label: format!("f{} {:.4} Hz", i + 1, m.frequency_hz),
        })
        .collect();
    markers.extend(r.products.iter().map(|h| Marker {
        x: h.frequency_hz,
        label: h.label.clone(),
    }));
    markers
}
