//! `report.md`: the report's tables as text.

use super::{table, Report};
use std::fmt::Write;

/// Render the Markdown report.
pub(crate) fn render(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# modecap report\n");
    let _ = writeln!(s, "- input: `{}`", r.input);
    let _ = writeln!(s, "- rig: `{}`", r.rig);
    let _ = writeln!(
        s,
        "- posture Q (deg), the rest posture the model is evaluated at: {}",
        r.posture_deg
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- the motion's centre (deg), shifted from Q by the amplitude-squared terms: {}",
        r.motion_centre_deg
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- estimator: {} ({})\n- method: {}, segment {:.3} to {:.3} s\n",
        r.estimator, r.estimator_reason, r.method, r.segment_s[0], r.segment_s[1]
    );
    let _ = writeln!(s, "## Measured vs predicted modes\n");
    let _ = writeln!(s, "{}", table::modes(r).markdown());
    let _ = writeln!(
        s,
        "error = (predicted at amplitude - measured) / predicted x 100 % (thesis A3.4); predicted at amplitude: the model's frequency at the measured amplitudes, as a fit over the segment sees it (the backbone); linear: at vanishing amplitude\n"
    );
    if let Some(line) = table::residual_line(r) {
        let _ = writeln!(s, "{line}\n");
    }
    if let (Some(t), Some(m)) = (table::updated(r), table::updated_modes(r)) {
        let _ = writeln!(s, "## The model updated to the measured modes\n");
        let _ = writeln!(s, "{}", t.markdown());
        let _ = writeln!(s, "{}", m.markdown());
    }
    if let Some(t) = table::unobservable(r) {
        let _ = writeln!(
            s,
            "## Modes above the Nyquist frequency (seen through their aliases, if at all)\n"
        );
        let _ = writeln!(s, "{}", t.markdown());
    }
    if let Some(t) = table::thesis(r) {
        let _ = writeln!(
            s,
            "## Thesis-style estimates (plain FFT peak, log decrement)\n"
        );
        let _ = writeln!(s, "{}", t.markdown());
    }
    let _ = writeln!(s, "## Recording\n");
    let _ = writeln!(s, "{}", table::recording(r).markdown());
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
