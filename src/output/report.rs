//! `analyze`'s result files: `modes.json` (the modal identification),
//! then `report.md`, `report.html` and `report.json`, written in that
//! order so that `report.json` (the completion marker) appears last.

use super::json::write_json;
use crate::error::{Error, Result};
use crate::files::atomic::write_atomic;
use crate::files::names::{COMPLETE_MARKER, MODES_JSON, REPORT_HTML, REPORT_MD};
use crate::modal::ModalResult;
use crate::report::{Figures, Report};
use std::path::{Path, PathBuf};

/// Write `out_dir/modes.json` atomically.
pub(crate) fn write_modes(out_dir: &Path, modal: &ModalResult) -> Result<()> {
    write_json(&out_dir.join(MODES_JSON), modal, true)
}

/// Write the report as Markdown, HTML (with `figures`) and JSON into
/// `out_dir`, each atomically, JSON last. Returns the HTML page's path.
pub(crate) fn write_report(out_dir: &Path, report: &Report, figures: &Figures) -> Result<PathBuf> {
    let md = crate::report::markdown::render(report);
    write_atomic(&out_dir.join(REPORT_MD), md.as_bytes())?;
    let html = crate::report::html::render(report, figures);
    let page = out_dir.join(REPORT_HTML);
    write_atomic(&page, html.as_bytes())?;
    write_json(&out_dir.join(COMPLETE_MARKER), report, true)?;
    Ok(page)
}

/// Read a finished analysis's `report.json` back (batch re-runs, merges).
pub fn read_report(out_dir: &Path) -> Result<Report> {
    let p = out_dir.join(COMPLETE_MARKER);
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    serde_json::from_str(&text).map_err(|e| Error::input(&p, format!("not a modecap report: {e}")))
}

/// Whether `out_dir` holds a finished analysis, and when it finished.
pub(crate) fn completed_at(out_dir: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(out_dir.join(COMPLETE_MARKER))
        .and_then(|m| m.modified())
        .ok()
}

/// Remove the completion marker of `out_dir` (before a re-run, so that a
/// stale one cannot survive a failure).
pub fn clear_completion(out_dir: &Path) {
    let _ = std::fs::remove_file(out_dir.join(COMPLETE_MARKER));
}

/// What `modecap analyze` prints after the report's summary: where the
/// HTML report is and, with `--write-rig`, where the updated rig is
/// (`updated_rig`). One line each.
pub fn written_text(report_html: &Path, updated_rig: Option<&Path>) -> String {
    let mut s = format!("report: {}\n", report_html.display());
    if let Some(p) = updated_rig {
        s.push_str(&format!("updated rig: {}\n", p.display()));
    }
    s
}
