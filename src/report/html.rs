//! `report.html`: one self-contained page (inline SVG, no network).

use super::plots::{LinePlot, Marker, Series};
use super::table::{self, esc};
use super::{Figures, Report};
use crate::error::Result;
use base64::Engine;
use std::fmt::Write;

fn section(out: &mut String, title: &str, svg: Result<String>) {
    let _ = writeln!(out, "<h2>{}</h2>", esc(title));
    match svg {
        Ok(svg) => {
            let _ = writeln!(out, "<div class=\"plot\">{svg}</div>");
        }
        Err(e) => {
            let _ = writeln!(
                out,
                "<p class=\"warn\">plot unavailable: {}</p>",
                esc(&e.to_string())
            );
        }
    }
}

/// The joint angles, measured and (when simulated) the model's (thesis
/// Figs. 4.4, 5.6-5.7).
fn angles_section(s: &mut String, fig: &Figures) {
    if fig.angles.is_empty() {
        return;
    }
    let named = |v: &[Series], what: &'static str| {
        v.iter()
            .map(move |c| Series {
                name: format!("{} {what}", c.name),
                points: c.points.clone(),
            })
            .collect::<Vec<_>>()
    };
    let mut series = named(&fig.angles, "measured");
    series.extend(named(&fig.simulated, "model"));
    let title = if !fig.simulated.is_empty() {
        "Joint angles: measured and simulated from the measured initial conditions"
    } else {
        "Joint angles"
    };
    section(
        s,
        title,
        LinePlot {
            title: String::new(),
            x_label: "time (s)".into(),
            y_label: "q (rad)".into(),
            series,
            ..Default::default()
        }
        .to_svg(),
    );
}

/// The tip traces, measured and modelled (thesis Fig. 4.6).
fn tip_section(s: &mut String, fig: &Figures) {
    if fig.tip_measured_m.is_empty() {
        return;
    }
    let mut series = vec![Series {
        name: "tip measured".into(),
        points: fig.tip_measured_m.iter().map(|p| (p[0], p[1])).collect(),
    }];
    if !fig.tip_simulated_m.is_empty() {
        series.push(Series {
            name: "tip model".into(),
            points: fig.tip_simulated_m.iter().map(|p| (p[0], p[1])).collect(),
        });
    }
    section(
        s,
        "Tip trace",
        LinePlot {
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            series,
            width_px: 480,
            height_px: 480,
            ..Default::default()
        }
        .to_svg(),
    );
}

/// The spectra with the predicted frequencies marked (thesis Figs. 5.8-5.11).
fn spectra_section(s: &mut String, r: &Report, fig: &Figures) {
    if fig.spectra.is_empty() {
        return;
    }
    let markers = r
        .modes
        .iter()
        .enumerate()
        .map(|(i, m)| Marker {
            x: m.predicted_hz,
            label: format!("model f{}", i + 1),
        })
        .collect();
    section(
        s,
        "Spectra (predicted frequencies marked)",
        LinePlot {
            x_label: "frequency (Hz)".into(),
            y_label: "amplitude".into(),
            series: fig
                .spectra
                .iter()
                .map(|(n, pts)| Series {
                    name: n.clone(),
                    points: pts.clone(),
                })
                .collect(),
            markers,
            log_y: true,
            ..Default::default()
        }
        .to_svg(),
    );
}

/// The natural frequencies against one joint angle (thesis Fig. 2.5).
fn sweep_section(s: &mut String, fig: &Figures) {
    let Some(sw) = &fig.sweep else { return };
    let (joint, rows, measured) = (sw.joint, &sw.rows, &sw.measured_deg);
    let nf = rows.first().map_or(0, |r| r.1.len());
    section(
        s,
        &format!("Natural frequencies against Q{joint} (measured posture marked)"),
        LinePlot {
            x_label: format!("Q{joint} (deg)"),
            y_label: "natural frequency (Hz)".into(),
            series: (0..nf.min(2))
                .map(|i| Series {
                    name: format!("f{}", i + 1),
                    points: rows.iter().map(|r| (r.0, r.1[i])).collect(),
                })
                .collect(),
            markers: vec![Marker {
                x: *measured,
                label: "measured".into(),
            }],
            ..Default::default()
        }
        .to_svg(),
    );
}

/// The modal fit's stabilization diagram.
fn stabilization_section(s: &mut String, fig: &Figures) {
    let Some(plot) = &fig.stabilization else {
        return;
    };
    section(
        s,
        "Stabilization diagram (poles over model orders; stable: frequency within 1 %, damping within 5 %, MAC >= 0.98 from the order below)",
        plot.to_svg(),
    );
}

/// Render the page.
pub(crate) fn render(r: &Report, fig: &Figures) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>modecap report: {}</title>\n<style>\
body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}\
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:4px 8px;text-align:right}}\
th{{background:#f0f0f0}}td:first-child,th:first-child{{text-align:left}}.warn{{color:#a40}}\
.plot svg{{max-width:100%;height:auto}}code{{background:#f4f4f4}}</style></head><body>\n",
        esc(&r.input)
    );
    let _ = writeln!(s, "<h1>modecap report</h1>");
    let _ = writeln!(
        s,
        "<p>input <code>{}</code><br>rig <code>{}</code><br>posture Q = ({}) deg, the rest posture the vibration decays to (the model is evaluated there)<br>the motion's centre: ({}) deg (shifted from Q by the amplitude-squared terms)<br>estimator: {} ({})<br>method: {}, segment {:.3} to {:.3} s</p>",
        esc(&r.input),
        esc(&r.rig),
        r.posture_deg.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(", "),
        r.motion_centre_deg.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(", "),
        esc(r.estimator.name()),
        esc(&r.estimator_reason),
        esc(&r.method),
        r.segment_s[0],
        r.segment_s[1]
    );
    let _ = writeln!(
        s,
        "<h2>Measured vs predicted</h2>{}<p>error = (predicted at amplitude &minus; measured) / predicted &times; 100 % (thesis A3.4); predicted at amplitude: the model's frequency at the measured amplitudes as a fit over the segment sees it (the backbone); linear: at vanishing amplitude</p>",
        table::modes(r).html()
    );
    if let Some(line) = table::residual_line(r) {
        let _ = writeln!(s, "<p>{}</p>", esc(&line));
    }
    if let (Some(t), Some(m)) = (table::updated(r), table::updated_modes(r)) {
        let _ = writeln!(
            s,
            "<h3>The model updated to the measured modes</h3>{}{}",
            t.html(),
            m.html()
        );
    }
    if let Some(t) = table::unobservable(r) {
        let _ = writeln!(
            s,
            "<h3>Modes above the Nyquist frequency (seen through their aliases, if at all)</h3>{}",
            t.html()
        );
    }
    if let Some(t) = table::thesis(r) {
        let _ = writeln!(s, "<h3>Thesis-style estimates</h3>{}", t.html());
    }
    angles_section(&mut s, fig);
    tip_section(&mut s, fig);
    spectra_section(&mut s, r, fig);
    stabilization_section(&mut s, fig);
    sweep_section(&mut s, fig);
    let _ = writeln!(s, "<h2>Recording</h2>{}", table::recording(r).html());
    if !r.link_length_spread_px.is_empty() {
        let _ = writeln!(
            s,
            "<p>link-length spread (standard deviation, px): {}</p>",
            r.link_length_spread_px
                .iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some(png) = &fig.thumbnail_png {
        let b64 = base64::engine::general_purpose::STANDARD.encode(png);
        let _ = writeln!(s, "<h2>Debug frame</h2><img alt=\"debug frame\" style=\"max-width:480px\" src=\"data:image/png;base64,{b64}\">");
    }
    if !r.warnings.is_empty() {
        let _ = writeln!(s, "<h2>Warnings</h2><ul>");
        for w in &r.warnings {
            let _ = writeln!(s, "<li class=\"warn\">{}</li>", esc(&w.to_string()));
        }
        let _ = writeln!(s, "</ul>");
    }
    let _ = writeln!(
        s,
        "<p><small>modecap {}</small></p></body></html>",
        env!("CARGO_PKG_VERSION")
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::compare::{match_modes, MeasuredMode, PredictedMode};
    use crate::report::FrameStats;

    #[test]
    fn page_is_self_contained_and_has_the_table() {
        let rows = match_modes(
            &[MeasuredMode {
                frequency_hz: 0.906,
                frequency_std_hz: 1e-4,
                damping_ratio: 0.00175,
                damping_ratio_std: 3e-5,
                shape: vec![1.0, 0.0],
            }],
            &[PredictedMode {
                frequency_hz: 0.911,
                linear_frequency_hz: 0.912,
                damping_ratio: 0.00175,
                shape: vec![1.0, 0.01],
            }],
        );
        let r = Report {
            input: "a<b>.avi".into(),
            rig: "thesis".into(),
            frames: FrameStats {
                read: 10,
                ..Default::default()
            },
            posture_deg: vec![0.0, 131.38],
            modes: rows,
            warnings: vec![crate::warning::Warning::Recorded("frame 3 skipped".into())],
            ..Default::default()
        };
        let fig = Figures {
            angles: vec![Series {
                name: "q1".into(),
                points: vec![(0.0, 0.0), (0.1, 0.01), (0.2, 0.0)],
            }],
            ..Default::default()
        };
        let html = render(&r, &fig);
        assert!(html.contains("a&lt;b&gt;.avi") && !html.contains("a<b>"));
        assert!(html.contains("0.90600") && html.contains("0.91100") && html.contains("+0.549"));
        assert!(html.contains("<svg") && html.contains("frame 3 skipped"));
        // nothing fetched from the network
        assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
        assert!(!html.contains("<script src") && !html.contains("<link"));
    }
}
