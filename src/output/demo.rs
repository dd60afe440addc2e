//! What `modecap demo` prints around the twin and the analysis: what it
//! records and where, then where the truth and the report are. The
//! summary of the report itself is [`crate::report::table::summary_text`].

use std::path::Path;

/// Standard error before the twin records: `duration_s` of the thesis arm
/// at the decoupling posture `q2_rad` into `recording`.
pub fn recording_text(duration_s: f64, q2_rad: f64, recording: &Path) -> String {
    format!(
        "recording {} s of the thesis arm at Q2 = {:.2} deg into {}\n",
        duration_s,
        q2_rad.to_degrees(),
        recording.display()
    )
}

/// Standard output after the summary: the twin's truth file and the report.
pub fn demo_paths_text(truth_json: &Path, report_html: &Path) -> String {
    format!(
        "truth: {}\nreport: {}\n",
        truth_json.display(),
        report_html.display()
    )
}
