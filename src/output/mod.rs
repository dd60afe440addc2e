//! Every file modecap writes: its name and its one writer.
//!
//! | file | written by | writer |
//! |---|---|---|
//! | `tracks.csv` | `track`, `analyze` | [`tracks::write_tracks`] |
//! | `angles.csv`, `posture.json` | `track`, `analyze` | [`angles::write_angles`], [`angles::write_posture`] |
//! | `modes.json` | `analyze` | [`report::write_modes`] |
//! | `report.md`, `report.html`, `report.json` (last: the completion marker) | `analyze` | [`report::write_report`] |
//! | `detections.csv`, `frames.csv`, `detect.json` | `detect` | [`detections::write_detections`], [`detections::write_detect_json`] |
//! | `summary.csv`, `summary.html` | `batch` | [`summary::write_summary`] |
//! | the updated rig (`analyze --write-rig F.toml`, the user's name) | `analyze` | [`rig::write_rig`] |
//! | `frame_NNNNNN.png`, `track_NNNNNN.png` (debug frames) | the pipeline, `track` | [`crate::files::png::write_png`] |
//! | the sweep's CSV and its `.svg`, the simulated response's CSV (`model sweep --out F`, `model simulate --out F`: the user's names) | `model` (the CLI) | [`model::write_sweep`], [`model::write_response`] |
//! | the spectrum's and the stabilization diagram's `.svg` (`modal --plot F`, `modal --stabilization F`: the user's names) | `modal` (the CLI) | [`modal::write_spectrum`], [`modal::write_stabilization`] |
//! | the lens file (`calibrate --out F.toml`: the user's name) | `calibrate` (the CLI) | [`lens::write_lens`] |
//! | `frames/`, `truth.csv`, `truth_angles.csv`, `timestamps.csv`, `truth.json` | `synth` | `truth` |
//!
//! Every name is spelled once, in [`crate::files::names`]. Every write is atomic
//! ([`crate::files::atomic`]: a temporary name, fsync, rename), so a crash never leaves a
//! half-written file under its final name.
//!
//! Layering: this layer sits above the stages whose results it writes and
//! below `analyze`, `synth` and `batch`, which call it; the names, the
//! atomic write and the PNG encoder that the lower stages need (the
//! pipeline's debug frames) are the leaf [`crate::files`].

pub mod angles;
pub mod debug;
pub mod demo;
pub mod detections;
pub mod error;
pub mod inspect;
pub(crate) mod json;
pub mod lens;
pub mod modal;
pub mod model;
pub mod report;
pub mod rig;
pub mod summary;
pub mod tracks;

pub use error::OutputError;
pub(crate) mod truth;

/// Warnings as the terminal shows them, one `warning: ...` line each.
pub fn warnings_text(warnings: &[crate::warning::Warning]) -> String {
    warnings.iter().map(|w| format!("warning: {w}\n")).collect()
}
