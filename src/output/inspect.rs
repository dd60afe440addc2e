//! What `modecap inspect` says about a look at a recording (written to
//! standard error beside the proposal's TOML on standard output): the
//! readings tried, the rig's expected count, what the proposal finds, the
//! colour order and the changes to the rig's `[targets]`.

use crate::inspect::{BaseBy, Inspection, Reading};
use crate::rig::Polarity;
use std::fmt::Write as _;
use std::path::Path;

/// The report of `ins`, one line each, the annotated frame at `png`; with
/// `rig_path` (the rig the look started from) the changes to its
/// `[targets]`, or that it needs none.
pub fn inspect_text(ins: &Inspection, png: &Path, rig_path: Option<&Path>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "inspect: {} frame {} ({} frame(s) looked at): readings tried (round blobs, of them set aside as text or a pattern, best size group: its diameter, quality, frames that agree):",
        ins.path.display(),
        ins.frame,
        ins.frames_seen
    );
    for c in &ins.candidates {
        let _ = writeln!(
            s,
            "  {:>7} {:<5} {:>4} round, {:>3} crowded, group of {:>3} at {:.1} px, contrast x circularity {:.0}, in {} of {} frames",
            c.reading.name(),
            match (c.reading, c.polarity) {
                (Reading::Color(_), _) => "",
                (_, Polarity::Dark) => "dark",
                (_, Polarity::Light) => "light",
            },
            c.round_blobs,
            c.crowded,
            c.group,
            c.diameter_px,
            c.quality,
            c.consistent_frames,
            c.frames
        );
    }
    if let Some(e) = ins.expected_count {
        let _ = writeln!(s, "inspect: the rig's [arm] expects {e} targets");
    }
    let p = &ins.proposal;
    let _ = writeln!(
        s,
        "inspect: with the proposal this frame has {} of {} targets ({} blobs rejected, reasons drawn) -> {}",
        ins.analysis.targets.len(),
        p.count,
        ins.analysis.rejected.len(),
        png.display()
    );
    if (p.diameter_px / ins.search_diameter_px).ln().abs() > 1e-9 {
        let _ = writeln!(
            s,
            "inspect: fitted at their own scale the targets measure {:.1} px (the search's levels gave {:.1} px)",
            p.diameter_px, ins.search_diameter_px
        );
    }
    if let Some(o) = &p.order {
        let how = match o.base {
            BaseBy::Motion { frames } => {
                format!("chain order, the base pivot the target that moves least over {frames} frames")
            }
            BaseBy::OneFrame => "chain order from one frame: the base pivot is a guess (check it, or inspect the sequence or video to tell it by motion)".into(),
            BaseBy::ReadingOrder => "reading order (no [arm] of as many targets: put the base pivot first)".into(),
        };
        let _ = writeln!(
            s,
            "inspect: each target is a distinct colour: order = [{}] in {how}",
            o.names.join(", ")
        );
    }
    if let Some(r) = rig_path {
        if ins.changes.is_empty() {
            let _ = writeln!(s, "inspect: {} [targets] needs no change", r.display());
        }
        for c in &ins.changes {
            let _ = writeln!(
                s,
                "inspect: {} [targets] {}: {} -> {}",
                r.display(),
                c.key,
                c.from,
                c.to
            );
        }
    }
    s
}
