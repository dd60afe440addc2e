//! The report's tables, built once from the [`Report`] as plain-text cells
//! and rendered for each output: Markdown (`report.md`), HTML
//! (`report.html`) and aligned text (the terminal). What a column holds and
//! how many digits it shows is decided here only.

use super::Report;

/// A table of plain-text cells (not escaped; each renderer escapes).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Table {
    /// The column titles.
    pub(crate) header: Vec<&'static str>,
    /// The rows, one cell per column (`-` for a value not known).
    pub(crate) rows: Vec<Vec<String>>,
}

fn opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "-".into(),
    }
}

/// The terminal's summary of a report (`modecap analyze`, `modecap
/// demo`): the posture and the frame counts, the estimator and why, the
/// modes' table and, where the model was updated, its table. The warnings
/// are not in it: the command line writes them to standard error.
pub fn summary_text(r: &Report) -> String {
    let mut s = format!(
        "posture Q = ({}) deg; {} frames read, {} skipped, {} dropped\n",
        r.posture_deg
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect::<Vec<_>>()
            .join(", "),
        r.frames.read,
        r.frames.skipped,
        r.frames.dropped
    );
    s.push_str(&format!(
        "estimator: {} ({})\n",
        r.estimator, r.estimator_reason
    ));
    s.push_str(&modes(r).text());
    s.push('\n');
    if let Some(t) = updated(r) {
        s.push_str("model updated to the measured modes:\n");
        s.push_str(&t.text());
        s.push('\n');
    }
    s
}

/// Measured vs predicted modes (thesis A3.4's error convention).
pub(crate) fn modes(r: &Report) -> Table {
    Table {
        header: vec![
            "mode",
            "measured (Hz)",
            "σ (Hz)",
            "predicted at amplitude (Hz)",
            "σ (Hz)",
            "predicted linear (Hz)",
            "error (%)",
            "error (σ)",
            "damping ratio",
            "σ",
            "predicted damping",
            "MAC",
        ],
        rows: r
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| {
                vec![
                    (i + 1).to_string(),
                    format!("{:.5}", m.measured_hz),
                    format!("{:.2e}", m.measured_std_hz),
                    format!("{:.5}", m.predicted_hz),
                    if m.predicted_std_hz.is_finite() {
                        format!("{:.1e}", m.predicted_std_hz)
                    } else {
                        "-".into()
                    },
                    opt(Some(m.predicted_linear_hz), 5),
                    format!("{:+.3}", m.error_percent),
                    format!("{:+.2}", m.error_sigma),
                    format!("{:.5}", m.damping_ratio),
                    format!("{:.1e}", m.damping_ratio_std),
                    format!("{:.5}", m.predicted_damping_ratio),
                    opt(Some(m.mac), 3),
                ]
            })
            .collect(),
    }
}

/// The rig's joint parameters beside the ones fitted to the measured
/// modes; a parameter the modes do not determine says so.
pub(crate) fn updated(r: &Report) -> Option<Table> {
    let u = r.updated_model.as_ref()?;
    let cell = |determined: bool, v: f64, sd: f64, digits: usize| {
        if !determined {
            return ("not determined".to_string(), "-".to_string());
        }
        (opt(Some(v), digits), format!("{sd:.1e}"))
    };
    Some(Table {
        header: vec![
            "joint",
            "stiffness, rig (N m/rad)",
            "updated",
            "σ",
            "damping ratio, rig",
            "updated",
            "σ",
        ],
        rows: u
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| {
                let (k, ks) = cell(
                    j.stiffness_determined,
                    j.stiffness_nm_per_rad,
                    j.stiffness_std_nm_per_rad,
                    5,
                );
                let (z, zs) = cell(
                    j.damping_determined,
                    j.damping_ratio,
                    j.damping_ratio_std,
                    5,
                );
                vec![
                    (i + 1).to_string(),
                    opt(Some(j.nominal_stiffness_nm_per_rad), 5),
                    k,
                    ks,
                    opt(Some(j.nominal_damping_ratio), 5),
                    z,
                    zs,
                ]
            })
            .collect(),
    })
}

/// The measured modes against the rig's model and the updated one (both at
/// the measured amplitude).
pub(crate) fn updated_modes(r: &Report) -> Option<Table> {
    let u = r.updated_model.as_ref()?;
    Some(Table {
        header: vec![
            "measured (Hz)",
            "rig model (Hz)",
            "updated model (Hz)",
            "updated damping",
        ],
        rows: u
            .modes
            .iter()
            .map(|m| {
                let f = m.measured_frequency_hz;
                let rig = r
                    .modes
                    .iter()
                    .find(|c| c.measured_hz == f)
                    .map(|c| c.predicted_hz);
                vec![
                    opt(Some(f), 5),
                    opt(rig, 5),
                    opt(Some(m.frequency_hz), 5),
                    opt(Some(m.damping_ratio), 5),
                ]
            })
            .collect(),
    })
}

/// Model modes the recording cannot show directly (above its Nyquist
/// frequency): the rate they need, where they alias to, and, where a line
/// stands at the alias, the mode it maps back to.
pub(crate) fn unobservable(r: &Report) -> Option<Table> {
    (!r.unobservable_modes.is_empty()).then(|| Table {
        header: vec![
            "model mode",
            "predicted (Hz)",
            "recorded at (frames/s)",
            "needs more than (frames/s)",
            "alias (Hz)",
            "measured at alias (Hz)",
            "implied (Hz)",
            "σ (Hz)",
            "error (σ)",
            "damping ratio",
            "σ",
            "predicted damping",
        ],
        rows: r
            .unobservable_modes
            .iter()
            .map(|u| {
                let mut row = vec![
                    u.mode.to_string(),
                    format!("{:.3}", u.predicted_hz),
                    format!("{:.3}", u.rate_hz),
                    format!("{:.1}", u.rate_needed_hz),
                    format!("{:.3}", u.predicted_alias_hz),
                ];
                match &u.alias {
                    Some(a) => row.extend([
                        format!("{:.5}", a.alias_hz),
                        format!("{:.5}", a.implied_hz),
                        format!("{:.1e}", a.implied_std_hz),
                        format!("{:+.2}", a.error_sigma),
                        format!("{:.5}", a.damping_ratio),
                        format!("{:.1e}", a.damping_ratio_std),
                        format!("{:.5}", u.predicted_damping_ratio),
                    ]),
                    None => {
                        row.push(match &u.alias_masked_by {
                            Some(by) => format!("on {by}: cannot be told apart"),
                            None => "no line at the alias: not observable".into(),
                        });
                        row.extend((0..5).map(|_| "-".to_string()));
                        row.push(format!("{:.5}", u.predicted_damping_ratio));
                    }
                }
                row
            })
            .collect(),
    })
}

/// The fit's residual over the noise, per angle channel.
pub(crate) fn residual_line(r: &Report) -> Option<String> {
    (!r.residual_to_noise.is_empty()).then(|| {
        format!(
            "residual std / noise std per channel: {}",
            r.residual_to_noise
                .iter()
                .enumerate()
                .map(|(i, v)| format!("q{} {}", i + 1, opt(Some(*v), 2)))
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

/// The thesis's own estimates of each measured mode (plain FFT peak,
/// logarithmic decrement), if any were made.
pub(crate) fn thesis(r: &Report) -> Option<Table> {
    (!r.thesis.is_empty()).then(|| Table {
        header: vec![
            "measured (Hz)",
            "plain FFT peak (Hz)",
            "log-decrement damping",
        ],
        rows: r
            .thesis
            .iter()
            .map(|t| {
                vec![
                    opt(Some(t.measured_hz), 4),
                    opt(Some(t.fft_peak_hz), 4),
                    opt(Some(t.log_decrement_damping), 5),
                ]
            })
            .collect(),
    })
}

/// Frame accounting and timing of the recording.
pub(crate) fn recording(r: &Report) -> Table {
    let f = &r.frames;
    Table {
        header: vec![
            "frames read",
            "skipped",
            "dropped",
            "nominal fps",
            "measured fps",
        ],
        rows: vec![vec![
            f.read.to_string(),
            f.skipped.to_string(),
            f.dropped.to_string(),
            opt(f.fps_nominal, 3),
            opt(f.fps_measured, 3),
        ]],
    }
}

/// Escape text for HTML.
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Table {
    /// A Markdown table (`|` in cells escaped).
    pub(crate) fn markdown(&self) -> String {
        let cell = |c: &str| c.replace('|', "\\|");
        let mut s = format!(
            "| {} |\n|{}|\n",
            self.header
                .iter()
                .map(|h| cell(h))
                .collect::<Vec<_>>()
                .join(" | "),
            vec!["---"; self.header.len()].join("|")
        );
        for row in &self.rows {
            s.push_str(&format!(
                "| {} |\n",
                row.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
            ));
        }
        s
    }

    /// An HTML `<table>` (cells escaped).
    pub(crate) fn html(&self) -> String {
        let mut s = String::from("<table><tr>");
        for h in &self.header {
            s.push_str(&format!("<th>{}</th>", esc(h)));
        }
        s.push_str("</tr>");
        for row in &self.rows {
            s.push_str("<tr>");
            for c in row {
                s.push_str(&format!("<td>{}</td>", esc(c)));
            }
            s.push_str("</tr>");
        }
        s.push_str("</table>");
        s
    }

    /// Right-aligned columns for a terminal, one line per row.
    pub(crate) fn text(&self) -> String {
        let width = |i: usize| {
            self.rows
                .iter()
                .filter_map(|r| r.get(i))
                .map(|c| c.chars().count())
                .chain(std::iter::once(self.header[i].chars().count()))
                .max()
                .unwrap_or(0)
        };
        let widths: Vec<usize> = (0..self.header.len()).map(width).collect();
        let line = |cells: Vec<&str>| {
            cells
                .iter()
                .zip(&widths)
                .map(|(c, &w)| format!("{c:>w$}"))
                .collect::<Vec<_>>()
                .join("  ")
        };
        let mut s = line(self.header.clone());
        for row in &self.rows {
            s.push('\n');
            s.push_str(&line(row.iter().map(String::as_str).collect()));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_text_is_the_posture_the_estimator_and_the_modes_table() {
        let r = Report {
            posture_deg: vec![0.0, 131.3786],
            estimator: crate::modal::Estimator::FreeDecay,
            estimator_reason: "asked for".into(),
            ..Default::default()
        };
        let s = summary_text(&r);
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(
            lines[0],
            "posture Q = (0.000, 131.379) deg; 0 frames read, 0 skipped, 0 dropped"
        );
        assert_eq!(lines[1], "estimator: free-decay (asked for)");
        assert_eq!(lines[2..].join("\n"), modes(&r).text().trim_end());
        assert!(!s.contains("model updated"), "{s}");
    }

    fn table() -> Table {
        Table {
            header: vec!["a", "b<c"],
            rows: vec![
                vec!["1".into(), "x|y".into()],
                vec!["22".into(), "-".into()],
            ],
        }
    }

    #[test]
    fn the_three_renderings_hold_the_same_cells() {
        let t = table();
        assert_eq!(
            t.markdown(),
            "| a | b<c |\n|---|---|\n| 1 | x\\|y |\n| 22 | - |\n"
        );
        assert_eq!(
            t.html(),
            "<table><tr><th>a</th><th>b&lt;c</th></tr><tr><td>1</td><td>x|y</td></tr><tr><td>22</td><td>-</td></tr></table>"
        );
        assert_eq!(t.text(), " a  b<c\n 1  x|y\n22    -");
    }

    #[test]
    fn thesis_table_has_a_row_per_measured_mode_and_none_without_estimates() {
        let mut r = Report::default();
        assert!(thesis(&r).is_none());
        let row = |measured_hz, fft_peak_hz, log_decrement_damping| crate::report::ThesisEstimate {
            measured_hz,
            fft_peak_hz,
            log_decrement_damping,
        };
        r.thesis = vec![row(0.9124, 0.9, 0.002), row(1.5861, f64::NAN, 0.003)];
        let t = thesis(&r).expect("a table");
        assert_eq!(t.rows.len(), 2);
        // each row names its mode by modecap's frequency, not a channel
        assert_eq!(t.rows[0], vec!["0.9124", "0.9000", "0.00200"]);
        assert_eq!(t.rows[1], vec!["1.5861", "-", "0.00300"]);
    }
}
