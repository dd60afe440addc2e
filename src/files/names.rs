//! The name of every file modecap writes, in one place. A leaf module:
//! any stage may use it (the pipeline names its debug frames with it),
//! and it uses nothing.

use std::path::{Path, PathBuf};

// ---- track / analyze ------------------------------------------------------
/// Named trajectories, one row per frame and target.
pub const TRACKS_CSV: &str = "tracks.csv";
/// Joint angles q(t), one row per frame.
pub const ANGLES_CSV: &str = "angles.csv";
/// The posture and the link-length check.
pub const POSTURE_JSON: &str = "posture.json";
/// The modal identification (`analyze`).
pub(crate) const MODES_JSON: &str = "modes.json";
/// The report: Markdown, one self-contained HTML page, and JSON.
pub(crate) const REPORT_MD: &str = "report.md";
pub(crate) const REPORT_HTML: &str = "report.html";
pub(crate) const REPORT_JSON: &str = "report.json";
/// The file whose presence marks a finished analysis: written last.
pub const COMPLETE_MARKER: &str = REPORT_JSON;

// ---- detect -------------------------------------------------------------------
/// One row per accepted target per frame.
pub(crate) const DETECTIONS_CSV: &str = "detections.csv";
/// One row per frame read (detected or skipped).
pub(crate) const FRAMES_CSV: &str = "frames.csv";
/// Source, timing, skipped frames, target statistics.
pub(crate) const DETECT_JSON: &str = "detect.json";

// ---- inspect ------------------------------------------------------------------
/// `inspect`'s annotated frame: what it found and why other blobs were rejected.
pub(crate) const INSPECT_PNG: &str = "inspect.png";

// ---- batch ------------------------------------------------------------------------
/// `batch`'s summary: one row per recording and mode (read back by `--merge`).
pub const SUMMARY_CSV: &str = "summary.csv";
/// The same summary as one self-contained HTML table.
pub const SUMMARY_HTML: &str = "summary.html";

// ---- synth (the digital twin) -------------------------------------------------
/// The directory of the twin's frames.
pub(crate) const FRAMES_DIR: &str = "frames";
/// True target positions of every recorded frame.
pub(crate) const TRUTH_CSV: &str = "truth.csv";
/// True joint angles of every simulated frame.
pub(crate) const TRUTH_ANGLES_CSV: &str = "truth_angles.csv";
/// Posture, model, camera and the spec of the twin.
pub const TRUTH_JSON: &str = "truth.json";
/// `frame,time_s` of every recorded frame (a timing sidecar).
pub(crate) const TIMESTAMPS_CSV: &str = "timestamps.csv";

/// Frame `frame` of a twin under `out_dir`: `frames/frame_000042.png`.
pub(crate) fn twin_frame_path(out_dir: &Path, frame: u64, extension: &str) -> PathBuf {
    out_dir
        .join(FRAMES_DIR)
        .join(format!("frame_{frame:06}.{extension}"))
}

/// The twin's frame-file pattern as `truth.json` records it.
pub(crate) fn twin_frames_pattern(extension: &str) -> String {
    format!("{FRAMES_DIR}/frame_{{frame:06}}.{extension}")
}

/// A detector debug frame (threshold, blobs, fits) in `dir`.
pub(crate) fn detect_debug_frame(dir: &Path, frame: u64) -> PathBuf {
    dir.join(format!("frame_{frame:06}.png"))
}

/// A tracking debug frame (identities drawn) in `dir`.
pub fn track_debug_frame(dir: &Path, frame: u64) -> PathBuf {
    dir.join(format!("track_{frame:06}.png"))
}
