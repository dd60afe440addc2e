//! `batch`'s summary of every recording and mode: `summary.csv` (one row
//! per recording and mode, read back by `--merge`) and `summary.html` (the
//! same as one self-contained table).

use super::OutputError;
use crate::error::{Error, Result};
use crate::files::atomic::write_atomic;
use crate::files::names::{REPORT_HTML, SUMMARY_CSV, SUMMARY_HTML};
use crate::report::table::esc;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How one recording of the batch ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Analysed in this run.
    Ok,
    /// Already complete and up to date; not redone.
    Skipped,
    /// Not analysed: the row's `reason` says why.
    Failed,
}

/// One row of `summary.csv`: a recording and one of its modes (or none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// The recording's label: its output sub-directory's name.
    pub label: String,
    /// The recording's path (a relative one joined to the manifest's
    /// directory).
    pub input: String,
    /// How its analysis ended.
    pub status: Status,
    /// Why it failed or was skipped; empty when analysed.
    pub reason: String,
    /// The mode, one-based in the report's order; `None` in a
    /// recording's single row without modes.
    pub mode: Option<usize>,
    /// Measured frequency (Hz); `None` where not finite or no mode.
    pub measured_hz: Option<f64>,
    /// Its std (Hz).
    pub measured_std_hz: Option<f64>,
    /// The model's frequency at the measured amplitude (Hz).
    pub predicted_hz: Option<f64>,
    /// (predicted - measured) / predicted x 100 %.
    pub error_percent: Option<f64>,
    /// Measured damping ratio.
    pub damping_ratio: Option<f64>,
    /// Its std.
    pub damping_ratio_std: Option<f64>,
    /// The model's damping ratio for the mode.
    pub predicted_damping_ratio: Option<f64>,
    /// Modal assurance criterion between the measured and the model's
    /// shape (0-1).
    pub mac: Option<f64>,
    /// How many warnings the recording's report holds (0 without one).
    pub warnings: usize,
}

/// Write `summary.csv` and `summary.html` into `dir` (atomically).
pub fn write_summary(dir: &Path, rows: &[SummaryRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| OutputError::Summary(e.to_string()))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| OutputError::Summary(e.to_string()))?;
    write_atomic(&dir.join(SUMMARY_CSV), &bytes)?;
    write_atomic(&dir.join(SUMMARY_HTML), summary_html(rows).as_bytes())
}

/// Read a `summary.csv`.
pub fn read_summary(path: &Path) -> Result<Vec<SummaryRow>> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| Error::input(path, e.to_string()))?;
    rdr.deserialize()
        .map(|r| r.map_err(|e| Error::input(path, format!("not a modecap summary: {e}"))))
        .collect()
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// One self-contained HTML table of every recording and mode.
pub(crate) fn summary_html(rows: &[SummaryRow]) -> String {
    let failed = rows.iter().filter(|r| r.status == Status::Failed).count();
    let mut s = String::from(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>modecap batch summary</title><style>\
body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 7px}\
th{background:#eee}.failed{background:#fdd}.skipped{color:#666}</style></head><body><h1>modecap batch summary</h1>",
    );
    s.push_str(&format!("<p>{} rows, {failed} failed</p><table><tr><th>label</th><th>status</th><th>mode</th><th>measured (Hz)</th><th>&sigma; (Hz)</th><th>predicted (Hz)</th><th>error (%)</th><th>damping</th><th>&sigma;</th><th>predicted damping</th><th>MAC</th><th>warnings</th><th>reason / input</th></tr>", rows.len()));
    for r in rows {
        let class = match r.status {
            Status::Failed => "failed",
            Status::Skipped => "skipped",
            Status::Ok => "",
        };
        s.push_str(&format!(
            "<tr class=\"{class}\"><td><a href=\"{l}/{REPORT_HTML}\">{l}</a></td><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            r.status,
            r.mode.map_or("-".into(), |m| m.to_string()),
            opt(r.measured_hz, 5),
            opt(r.measured_std_hz, 6),
            opt(r.predicted_hz, 5),
            opt(r.error_percent, 3),
            opt(r.damping_ratio, 5),
            opt(r.damping_ratio_std, 6),
            opt(r.predicted_damping_ratio, 5),
            opt(r.mac, 3),
            r.warnings,
            esc(if r.reason.is_empty() { &r.input } else { &r.reason }),
            l = esc(&r.label),
        ));
    }
    s.push_str("</table></body></html>\n");
    s
}

/// What `modecap batch --merge` prints: how many summaries (`summaries`)
/// went into `rows`, how many of them failed, and where the merged
/// `summary.csv` is (`summary_csv`). One line.
pub fn merged_text(summaries: usize, rows: &[SummaryRow], summary_csv: &Path) -> String {
    format!(
        "merged {summaries} summaries ({} rows, {} failed) into {}\n",
        rows.len(),
        failed_rows(rows),
        summary_csv.display()
    )
}

/// Rows of `rows` whose recording failed (one a recording: a failure has
/// no modes).
pub fn failed_rows(rows: &[SummaryRow]) -> usize {
    rows.iter().filter(|r| r.status == Status::Failed).count()
}

/// Recordings of `rows` that ended as `status` (a recording's rows, one a
/// mode, are adjacent and counted once).
pub fn recordings_with(rows: &[SummaryRow], status: Status) -> usize {
    let mut labels: Vec<&str> = rows
        .iter()
        .filter(|r| r.status == status)
        .map(|r| r.label.as_str())
        .collect();
    labels.dedup();
    labels.len()
}

/// What `modecap batch` prints when done: the manifest's `recordings`, how
/// many were analysed, up to date and failed (from `rows`), and where
/// `summary.html` is (`summary_html`). One line.
pub fn batch_text(recordings: usize, rows: &[SummaryRow], summary_html: &Path) -> String {
    format!(
        "{recordings} recordings: {} analysed, {} up to date, {} failed; summary: {}\n",
        recordings_with(rows, Status::Ok),
        recordings_with(rows, Status::Skipped),
        recordings_with(rows, Status::Failed),
        summary_html.display()
    )
}

/// What `modecap batch` says on standard error when the recording `label`
/// failed, and why (`reason`). One line.
pub fn failed_text(label: &str, reason: &str) -> String {
    format!("{label}: failed: {reason}\n")
}
