//! `report.md`: the report's tables as text.

use super::Report;
use std::fmt::Write;

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) => format!("{x:.digits$}"),
        None => "-".into(),
    }
}

/// Render the Markdown report.
pub fn render(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# modecap report\n");
    let _ = writeln!(s, "- input: `{}`", r.input);
    let _ = writeln!(s, "- rig: `{}`", r.rig);
    let _ = writeln!(
        s,
        "- posture Q (deg): {}",
        r.posture_deg
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- method: {}, segment {:.3} to {:.3} s\n",
        r.method, r.segment_s[0], r.segment_s[1]
    );
    let _ = writeln!(s, "## Measured vs predicted modes\n");
    let _ = writeln!(
        s,
        "| mode | measured (Hz) | sigma (Hz) | predicted (Hz) | error (%) | damping ratio | sigma | predicted damping | MAC |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (i, m) in r.modes.iter().enumerate() {
        let _ = writeln!(
            s,
            "| {} | {:.5} | {:.2e} | {:.5} | {:+.3} | {:.5} | {:.1e} | {:.5} | {} |",
            i + 1,
            m.measured_hz,
            m.measured_std_hz,
            m.predicted_hz,
            m.error_percent,
            m.damping_ratio,
            m.damping_ratio_std,
            m.predicted_damping_ratio,
            if m.mac.is_finite() {
                format!("{:.3}", m.mac)
            } else {
                "-".into()
            }
        );
    }
    let _ = writeln!(
        s,
        "\nerror = (predicted - measured) / predicted x 100 % (thesis A3.4)\n"
    );
    if !r.thesis_fft_peak_hz.is_empty() || !r.thesis_log_decrement_damping.is_empty() {
        let _ = writeln!(
            s,
            "## Thesis-style estimates (plain FFT peak, log decrement)\n"
        );
        let _ = writeln!(s, "| channel | FFT peak (Hz) | log-decrement damping |");
        let _ = writeln!(s, "|---|---|---|");
        let n = r
            .thesis_fft_peak_hz
            .len()
            .max(r.thesis_log_decrement_damping.len());
        for i in 0..n {
            let _ = writeln!(
                s,
                "| q{} | {} | {} |",
                i + 1,
                fmt_opt(r.thesis_fft_peak_hz.get(i).copied(), 4),
                fmt_opt(r.thesis_log_decrement_damping.get(i).copied(), 5)
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## Recording\n");
    let f = &r.frames;
    let _ = writeln!(
        s,
        "| frames read | skipped | dropped | nominal fps | measured fps |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    let _ = writeln!(
        s,
        "| {} | {} | {} | {} | {} |\n",
        f.read,
        f.skipped,
        f.dropped,
        fmt_opt(f.fps_nominal, 3),
        fmt_opt(f.fps_measured, 3)
    );
    if !r.link_length_spread_px.is_empty() {
        let _ = writeln!(
            s,
            "link-length spread (px, standard deviation): {}\n",
            r.link_length_spread_px
                .iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if !r.warnings.is_empty() {
        let _ = writeln!(s, "## Warnings\n");
        for w in &r.warnings {
            let _ = writeln!(s, "- {w}");
        }
    }
    s
}
