//! Batch processing of many recordings: a manifest, deterministic shards
//! for array jobs, skipping work that is already complete, a summary of
//! every recording and mode, and merging the summaries of several shards.
//!
//! The manifest is CSV with a header: `input,rig` plus optional `label`,
//! `posture_deg` (e.g. `"0,131.38"` quoted, or `0;131.38`), `from_s`, `to_s`.
//! Relative paths are relative to the manifest's directory.

use crate::error::{Error, Result};
use crate::output::summary::{Status, SummaryRow};
use crate::report::Report;
use std::path::{Path, PathBuf};

/// The batch's own error: an argument it refuses (a bad manifest is
/// [`crate::Error::Input`], with its path). It converts into the crate's
/// [`crate::Error`] as [`crate::Error::Stage`] (no file), and
/// [`crate::Error::stage_error`] gives it back typed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BatchError {
    /// A `--shard` that is not `K/N` with 1 <= K <= N.
    #[error("--shard {given:?}: expected K/N with 1 <= K <= N, e.g. 2/8")]
    Shard {
        /// The text given.
        given: String,
    },
}

impl From<BatchError> for Error {
    fn from(e: BatchError) -> Self {
        Error::stage(None, e)
    }
}

/// One recording to analyse.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestEntry {
    /// 1-based line in the manifest (the header is line 1).
    pub line: usize,
    /// The recording (`input` column; relative to the manifest's directory).
    pub input: PathBuf,
    /// The rig file (`rig` column; relative to the manifest's directory).
    pub rig: PathBuf,
    /// Output sub-directory name: the label, or the input's file stem.
    pub label: String,
    /// Predict at this posture instead of the measured one.
    pub posture_deg: Option<Vec<f64>>,
    /// Start of the analysis window (s), `from_s` column.
    pub from_s: Option<f64>,
    /// End of the analysis window (s), `to_s` column.
    pub to_s: Option<f64>,
}

fn parse_list(s: &str) -> Option<Vec<f64>> {
    let v: std::result::Result<Vec<f64>, _> = s
        .split([',', ';', ' '])
        .filter(|t| !t.trim().is_empty())
        .map(|t| t.trim().parse::<f64>())
        .collect();
    v.ok()
        .filter(|v| !v.is_empty() && v.iter().all(|x| x.is_finite()))
}

/// Read and validate a manifest. Errors name the file, the line and the column.
pub fn read_manifest(path: &Path) -> Result<Vec<ManifestEntry>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .flexible(false)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| Error::input(path, format!("cannot read the header: {e}")))?
        .clone();
    let cols = ManifestColumns::from_header(&headers, path)?;
    let mut out: Vec<ManifestEntry> = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(i + 2, |p| p.line() as usize);
            Error::input(path, format!("line {line}: {e}"))
        })?;
        let line = rec.position().map_or(i + 2, |p| p.line() as usize);
        let entry = cols.entry(&rec, line, &base, path)?;
        if let Some(prev) = out.iter().find(|e| e.label == entry.label) {
            return Err(Error::input(
                path,
                format!(
                    "line {line}: label {:?} is also used on line {}; give each recording its own `label`",
                    entry.label, prev.line
                ),
            ));
        }
        out.push(entry);
    }
    if out.is_empty() {
        return Err(Error::input(path, "the manifest lists no recordings"));
    }
    Ok(out)
}

/// Where a manifest's columns are: `input` and `rig` always, the others
/// when the header names them.
struct ManifestColumns {
    input: usize,
    rig: usize,
    label: Option<usize>,
    posture_deg: Option<usize>,
    from_s: Option<usize>,
    to_s: Option<usize>,
}

impl ManifestColumns {
    /// The columns of `headers`; an unknown column, or no `input` or `rig`,
    /// is an error naming the manifest.
    fn from_header(headers: &csv::StringRecord, path: &Path) -> Result<Self> {
        let col = |name: &str| headers.iter().position(|h| h == name);
        let (Some(input), Some(rig)) = (col("input"), col("rig")) else {
            return Err(Error::input(
                path,
                format!(
                    "the header must name columns `input` and `rig`, got {:?}",
                    headers.iter().collect::<Vec<_>>()
                ),
            ));
        };
        for h in headers.iter() {
            if !["input", "rig", "label", "posture_deg", "from_s", "to_s"].contains(&h) {
                return Err(Error::input(path, format!("unknown column `{h}`")));
            }
        }
        Ok(Self {
            input,
            rig,
            label: col("label"),
            posture_deg: col("posture_deg"),
            from_s: col("from_s"),
            to_s: col("to_s"),
        })
    }

    /// One row (file line `line`) as an entry, its paths relative to the
    /// manifest's folder `base`.
    fn entry(
        &self,
        rec: &csv::StringRecord,
        line: usize,
        base: &Path,
        path: &Path,
    ) -> Result<ManifestEntry> {
        let resolve = |p: &str| {
            let p = PathBuf::from(p);
            if p.is_absolute() {
                p
            } else {
                base.join(p)
            }
        };
        let get = |c: Option<usize>| c.and_then(|c| rec.get(c)).filter(|s| !s.is_empty());
        let err = |m: String| Error::input(path, format!("line {line}: {m}"));
        let input = get(Some(self.input)).ok_or_else(|| err("`input` is empty".into()))?;
        let rig = get(Some(self.rig)).ok_or_else(|| err("`rig` is empty".into()))?;
        let num = |c: Option<usize>, name: &str| -> Result<Option<f64>> {
            match get(c) {
                None => Ok(None),
                Some(s) => s
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v >= 0.0)
                    .map(Some)
                    .ok_or_else(|| err(format!("`{name}` must be a time in seconds, got {s:?}"))),
            }
        };
        let posture_deg = match get(self.posture_deg) {
            None => None,
            Some(s) => Some(parse_list(s).ok_or_else(|| {
                err(format!("`posture_deg` must be a list of angles, got {s:?}"))
            })?),
        };
        let (from_s, to_s) = (num(self.from_s, "from_s")?, num(self.to_s, "to_s")?);
        if let (Some(a), Some(b)) = (from_s, to_s) {
            if b <= a {
                return Err(err(format!("`to_s` ({b}) must be after `from_s` ({a})")));
            }
        }
        let input = resolve(input);
        let label = match get(self.label) {
            Some(l) => l.to_string(),
            None => input
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("line{line}")),
        };
        if label.contains(['/', '\\']) || label == "." || label == ".." {
            return Err(err(format!("`label` {label:?} cannot be a directory name")));
        }
        Ok(ManifestEntry {
            line,
            input,
            rig: resolve(rig),
            label,
            posture_deg,
            from_s,
            to_s,
        })
    }
}

/// Parse `K/N` (1 <= K <= N).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || -> Error { BatchError::Shard { given: s.into() }.into() };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Every N-th entry starting at the K-th (1-based): a deterministic split.
pub fn shard(entries: &[ManifestEntry], k: usize, n: usize) -> Vec<ManifestEntry> {
    entries
        .iter()
        .enumerate()
        .filter(|(i, _)| i % n == k - 1)
        .map(|(_, e)| e.clone())
        .collect()
}

fn mtime(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// Whether `dir` holds a finished analysis newer than the input and the rig.
pub fn is_complete(dir: &Path, entry: &ManifestEntry) -> bool {
    let Some(done) = crate::output::report::completed_at(dir) else {
        return false;
    };
    let newest_input = if entry.input.is_dir() {
        std::fs::read_dir(&entry.input)
            .ok()
            .and_then(|rd| {
                rd.filter_map(|e| e.ok())
                    .filter_map(|e| mtime(&e.path()))
                    .max()
            })
            .or_else(|| mtime(&entry.input))
    } else {
        mtime(&entry.input)
    };
    match (newest_input, mtime(&entry.rig)) {
        (Some(i), Some(r)) => done >= i && done >= r,
        _ => false,
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Rows for one recording: one per mode, or a single row without a mode.
pub fn rows_for(
    entry: &ManifestEntry,
    status: Status,
    reason: &str,
    report: Option<&Report>,
) -> Vec<SummaryRow> {
    let base = SummaryRow {
        label: entry.label.clone(),
        input: entry.input.display().to_string(),
        status,
        reason: reason.to_string(),
        mode: None,
        measured_hz: None,
        measured_std_hz: None,
        predicted_hz: None,
        error_percent: None,
        damping_ratio: None,
        damping_ratio_std: None,
        predicted_damping_ratio: None,
        mac: None,
        warnings: report.map_or(0, |r| r.warnings.len()),
    };
    match report {
        Some(r) if !r.modes.is_empty() => r
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| SummaryRow {
                mode: Some(i + 1),
                measured_hz: finite(m.measured_hz),
                measured_std_hz: finite(m.measured_std_hz),
                predicted_hz: finite(m.predicted_hz),
                error_percent: finite(m.error_percent),
                damping_ratio: finite(m.damping_ratio),
                damping_ratio_std: finite(m.damping_ratio_std),
                predicted_damping_ratio: finite(m.predicted_damping_ratio),
                mac: finite(m.mac),
                ..base.clone()
            })
            .collect(),
        _ => vec![base],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::names::{SUMMARY_CSV, SUMMARY_HTML};
    use crate::output::summary::{read_summary, write_summary};

    #[test]
    fn a_batch_error_keeps_its_text_and_comes_back_typed() {
        let e = parse_shard("3/2").unwrap_err();
        assert_eq!(
            e.to_string(),
            r#"--shard "3/2": expected K/N with 1 <= K <= N, e.g. 2/8"#
        );
        assert_eq!(
            e.stage_error::<BatchError>(),
            Some(&BatchError::Shard {
                given: "3/2".into()
            })
        );
        assert!(e.path().is_none());
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn manifest_with_optional_columns() {
        let d = tempfile::tempdir().unwrap();
        let m = write(
            d.path(),
            "m.csv",
            "input,rig,label,posture_deg,from_s,to_s\nrun1.avi,rig.toml,,\"0,131.38\",1.5,\n/abs/run2,/r.toml,second,0;90,,20\n",
        );
        let e = read_manifest(&m).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].label, "run1");
        assert_eq!(e[0].input, d.path().join("run1.avi"));
        assert_eq!(e[0].posture_deg, Some(vec![0.0, 131.38]));
        assert_eq!((e[0].from_s, e[0].to_s), (Some(1.5), None));
        assert_eq!(e[1].label, "second");
        assert_eq!(e[1].input, PathBuf::from("/abs/run2"));
        assert_eq!(e[1].posture_deg, Some(vec![0.0, 90.0]));
        assert_eq!(e[1].line, 3);
    }

    #[test]
    fn manifest_errors_name_the_line() {
        let d = tempfile::tempdir().unwrap();
        for (text, needle) in [
            ("input,rig\n", "no recordings"),
            ("input\nx\n", "`rig`"),
            ("input,rig,colour\nx,y,z\n", "unknown column `colour`"),
            ("input,rig,from_s\nx,y,abc\n", "line 2"),
            (
                "input,rig\nx,y\nx,z\n",
                "label \"x\" is also used on line 2",
            ),
            ("input,rig,from_s,to_s\nx,y,5,2\n", "must be after"),
        ] {
            let m = write(d.path(), "m.csv", text);
            let e = read_manifest(&m).unwrap_err().to_string();
            assert!(e.contains("m.csv") && e.contains(needle), "{text:?}: {e}");
        }
    }

    #[test]
    fn shards_partition_the_manifest() {
        let entries: Vec<ManifestEntry> = (0..10)
            .map(|i| ManifestEntry {
                line: i + 2,
                input: format!("r{i}").into(),
                rig: "rig".into(),
                label: format!("r{i}"),
                posture_deg: None,
                from_s: None,
                to_s: None,
            })
            .collect();
        let mut seen = Vec::new();
        for k in 1..=3 {
            seen.extend(shard(&entries, k, 3).into_iter().map(|e| e.line));
        }
        seen.sort();
        assert_eq!(seen, (2..12).collect::<Vec<_>>());
        assert_eq!(shard(&entries, 2, 3)[0].label, "r1");
        assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
        for bad in ["0/3", "4/3", "x", "1/0"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn summary_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let e = ManifestEntry {
            line: 2,
            input: "a.avi".into(),
            rig: "r.toml".into(),
            label: "a".into(),
            posture_deg: None,
            from_s: None,
            to_s: None,
        };
        let mut rows = rows_for(&e, Status::Failed, "frame 3: truncated", None);
        let report = Report {
            modes: vec![crate::report::compare::ModeComparison {
                measured_hz: 0.9,
                measured_std_hz: 1e-4,
                predicted_hz: 0.91,
                predicted_linear_hz: 0.909,
                predicted_std_hz: f64::NAN,
                error_percent: 1.1,
                error_sigma: -100.0,
                damping_ratio: 0.002,
                damping_ratio_std: 1e-5,
                predicted_damping_ratio: 0.00175,
                mac: f64::NAN,
                shape_measured: vec![],
                shape_predicted: vec![],
            }],
            ..Default::default()
        };
        rows.extend(rows_for(&e, Status::Ok, "", Some(&report)));
        write_summary(d.path(), &rows).unwrap();
        let back = read_summary(&d.path().join(SUMMARY_CSV)).unwrap();
        assert_eq!(back, rows);
        assert!(std::fs::read_to_string(d.path().join(SUMMARY_HTML))
            .unwrap()
            .contains("frame 3: truncated"));
        // a report with NaN survives JSON (null) and reads back as NaN
        let json = serde_json::to_string(&report).unwrap();
        let r: Report = serde_json::from_str(&json).unwrap();
        assert!(r.modes[0].mac.is_nan() && r.modes[0].measured_hz == 0.9);
    }
}
