//! Reading time records: CSV or TSV with a header, as written by modecap
//! (`time_s,q1_rad,q2_rad`), by modecap's long-format `tracks.csv` (a
//! `target` column: one channel per target and selected column), or by
//! Tracker (Open Source Physics): a track-name line before the header, tab
//! separators, columns named `x` or `x_{1}`, empty cells for missing points.
//!
//! A missing or unparsable cell becomes NaN: the fit skips it, so a
//! channel with a gap keeps its other samples.
//!
//! [`load_record`] reads the records labs keep, by extension (and, for a
//! `.txt`, by its first line): CSV/TSV as above (plain columns at
//! `--rate-hz`), LabVIEW measurement text ([`lvm`]), NumPy arrays
//! ([`npy`]) and Universal File Format type-58 time records ([`uff`]); it
//! says how the sample times were taken ([`Loaded::timing`]).
//!
//! ```
//! use modecap::modal::records::{parse_record, ReadOptions};
//! let text = "mass_A\nt\tx_{1}\ty\n0.0\t1.0\t2\n0.1\t1.5\t2\n";
//! let opts = ReadOptions { columns: Some(vec!["x".into()]), time_column: None };
//! let r = parse_record(text, "a.txt".as_ref(), &opts).unwrap();
//! assert_eq!(r.channels[0].name, "x_{1}");
//! assert_eq!(r.time_s, vec![0.0, 0.1]);
//! ```

pub(crate) mod lvm;
pub(crate) mod npy;
pub(crate) mod uff;

use super::error::ModalError;
use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One measured signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Column name (long format: `target:column`).
    pub name: String,
    /// One value per entry of [`Record::time_s`]; NaN where missing.
    pub values: Vec<f64>,
}

/// Channels sampled at shared times (not necessarily uniform).
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Where the record came from (for error messages).
    pub source: PathBuf,
    /// Strictly increasing sample times.
    pub time_s: Vec<f64>,
    pub channels: Vec<Channel>,
}

/// Which columns to read.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Column names; `x` also matches Tracker's `x_{1}`. Default: every
    /// `q*_rad` column.
    pub columns: Option<Vec<String>>,
    /// Time column; default `time_s`, else `t` (or `t_{1}`).
    pub time_column: Option<String>,
}

impl Record {
    /// A record from in-memory data (tests, synthetic signals).
    pub fn new(source: impl Into<PathBuf>, time_s: Vec<f64>, channels: Vec<Channel>) -> Self {
        Record {
            source: source.into(),
            time_s,
            channels,
        }
    }

    /// Check times are finite and strictly increasing and every channel has
    /// one value per time (the error is on [`Record::source`]).
    pub(crate) fn validate(&self) -> Result<(), ModalError> {
        if self.channels.is_empty() {
            return Err(ModalError::NoChannels);
        }
        for c in &self.channels {
            if c.values.len() != self.time_s.len() {
                return Err(ModalError::ChannelLength {
                    channel: c.name.clone(),
                    values: c.values.len(),
                    times: self.time_s.len(),
                });
            }
        }
        for (i, w) in self.time_s.windows(2).enumerate() {
            if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
                return Err(ModalError::TimeNotIncreasing {
                    sample: i + 1,
                    before: w[0],
                    after: w[1],
                });
            }
        }
        Ok(())
    }

    /// The sub-record with `from_s <= t <= to_s`.
    pub(crate) fn slice(&self, from_s: f64, to_s: f64) -> Record {
        let idx: Vec<usize> = (0..self.time_s.len())
            .filter(|&i| self.time_s[i] >= from_s && self.time_s[i] <= to_s)
            .collect();
        Record {
            source: self.source.clone(),
            time_s: idx.iter().map(|&i| self.time_s[i]).collect(),
            channels: self
                .channels
                .iter()
                .map(|c| Channel {
                    name: c.name.clone(),
                    values: idx.iter().map(|&i| c.values[i]).collect(),
                })
                .collect(),
        }
    }
}

/// Read a record from a file of any format [`load_record`] reads (CSV or
/// TSV with a time column, LabVIEW, NumPy with a time column, UFF).
pub fn read_record(path: &Path, opts: &ReadOptions) -> Result<Record> {
    load_record(path, opts, None).map(|l| l.record)
}

/// The file formats [`load_record`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// CSV or TSV with a header (modecap, long-format tracks, Tracker), or
    /// plain numeric columns.
    Csv,
    /// LabVIEW measurement text (`.lvm`).
    Lvm,
    /// NumPy array (`.npy`).
    Npy,
    /// Universal File Format, type-58 function records (`.uff`, `.unv`).
    Uff,
}

impl Format {
    /// The format's name in messages.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Format::Csv => "CSV/TSV",
            Format::Lvm => "LabVIEW measurement (.lvm)",
            Format::Npy => "NumPy array (.npy)",
            Format::Uff => "Universal File Format type 58",
        }
    }

    /// The format of `path`: by extension (`.lvm`, `.npy`, `.uff`/`.unv`/
    /// `.uf`), else by the first bytes (`LabVIEW Measurement`, the NumPy
    /// magic, a UFF `-1` delimiter line), else CSV.
    pub(crate) fn of(path: &Path, head: &[u8]) -> Format {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            // LabVIEW can write a `.lvm` without its header: plain columns
            Some("lvm") if head.starts_with(b"LabVIEW Measurement") => return Format::Lvm,
            Some("npy") => return Format::Npy,
            Some("uff" | "unv" | "uf") => return Format::Uff,
            _ => {}
        }
        if head.starts_with(b"\x93NUMPY") {
            Format::Npy
        } else if head.starts_with(b"LabVIEW Measurement") {
            Format::Lvm
        } else if uff::looks_like_uff(head) {
            Format::Uff
        } else {
            Format::Csv
        }
    }
}

/// A record as read, with how its sample times were taken.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub record: Record,
    pub format: Format,
    /// How the sample times (the rate) were taken, in words: from the time
    /// column, from a header, from `--rate-hz`.
    pub timing: String,
}

/// `modecap modal --json`'s document: the result, then how its record
/// was read (the CLI and the Python binding print this one shape).
#[derive(Debug, serde::Serialize)]
pub struct ModalJson<'a> {
    #[serde(flatten)]
    pub(crate) result: &'a super::ModalResult,
    pub(crate) record_format: &'a str,
    pub(crate) record_timing: &'a str,
}

impl<'a> ModalJson<'a> {
    /// The document of `result`, identified on the record `loaded`.
    pub fn new(result: &'a super::ModalResult, loaded: &'a Loaded) -> Self {
        ModalJson {
            result,
            record_format: loaded.format.name(),
            record_timing: &loaded.timing,
        }
    }
}

/// Read a record of any format ([`Format::of`]). `rate_hz` (`--rate-hz`)
/// gives plain columns and NumPy arrays their sample times k / rate_hz and
/// overrides whatever times the file holds. Errors name the file (and the
/// line, key or dataset).
pub fn load_record(path: &Path, opts: &ReadOptions, rate_hz: Option<f64>) -> Result<Loaded> {
    if let Some(r) = rate_hz {
        if !(r.is_finite() && r > 0.0) {
            return Err(ModalError::BadRate { rate_hz: r }.at(path));
        }
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let format = Format::of(path, &bytes[..bytes.len().min(256)]);
    let text = || {
        std::str::from_utf8(&bytes).map_err(|e| {
            ModalError::Format {
                format: format.name(),
                at: format!("byte {}", e.valid_up_to()),
                what: "not UTF-8 text".into(),
            }
            .at(path)
        })
    };
    let (record, timing) = match format {
        Format::Csv => csv_at_rate(text()?, path, opts, rate_hz)?,
        Format::Lvm => lvm::parse(text()?, opts).map_err(|e| e.at(path))?,
        Format::Npy => npy::parse(&bytes, opts, rate_hz).map_err(|e| e.at(path))?,
        Format::Uff => uff::parse(&bytes, opts).map_err(|e| e.at(path))?,
    };
    let (record, timing) = match (format, rate_hz) {
        (Format::Csv | Format::Npy, _) | (_, None) => (record, timing),
        (_, Some(r)) => (
            at_rate(record, r),
            format!("{r} Hz from --rate-hz (the file's own times ignored: {timing})"),
        ),
    };
    let record = Record {
        source: path.to_path_buf(),
        ..record
    };
    record.validate().map_err(|e| e.at(path))?;
    Ok(Loaded {
        record,
        format,
        timing,
    })
}

/// `rec` with sample times k / rate_hz from its first time.
fn at_rate(rec: Record, rate_hz: f64) -> Record {
    let t0 = rec.time_s.first().copied().unwrap_or(0.0);
    let n = rec.time_s.len();
    Record {
        time_s: (0..n).map(|k| t0 + k as f64 / rate_hz).collect(),
        ..rec
    }
}

/// Sample times written with few digits (LabVIEW's six decimals, a UFF
/// field): when every interval lies within half an interval of the mean
/// interval (t_last - t_first) / (n - 1) and no time strays further than a
/// quarter interval from the uniform grid, the uniform grid t_first + k dt
/// (rounding otherwise jitters every interval and biases a median
/// interval); else None (gaps, a varying rate: the times as written).
pub(crate) fn uniform_times(time_s: &[f64]) -> Option<Vec<f64>> {
    let n = time_s.len();
    if n < 3 {
        return None;
    }
    let t0 = time_s[0];
    let dt = (time_s[n - 1] - t0) / (n - 1) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return None;
    }
    let steady = time_s
        .windows(2)
        .all(|w| (w[1] - w[0] - dt).abs() < 0.5 * dt);
    let on_grid = time_s
        .iter()
        .enumerate()
        .all(|(k, t)| (t - t0 - k as f64 * dt).abs() <= 0.25 * dt);
    (steady && on_grid).then(|| (0..n).map(|k| t0 + k as f64 * dt).collect())
}

/// A CSV/TSV record: with `rate_hz`, plain columns (with or without a
/// header) at sample times k / rate_hz; else [`parse_record`].
fn csv_at_rate(
    text: &str,
    path: &Path,
    opts: &ReadOptions,
    rate_hz: Option<f64>,
) -> Result<(Record, String)> {
    let Some(rate) = rate_hz else {
        let rec = parse_record(text, path, opts)?;
        let timing = format!("the time column ({} samples)", rec.time_s.len());
        return Ok((rec, timing));
    };
    let rec = plain_columns(text, opts, rate).map_err(|e| e.at(path))?;
    Ok((
        rec,
        format!("{rate} Hz from --rate-hz (sample k at k / rate)"),
    ))
}

/// Plain numeric columns at `rate_hz`: a header line names them (else
/// they are `1`, `2`, ..); with no `--columns`, every column (a time
/// column, if the header names one, is skipped).
fn plain_columns(text: &str, opts: &ReadOptions, rate_hz: f64) -> Result<Record, ModalError> {
    let lines: Vec<&str> = text
        .lines()
        .map(|l| l.trim_end_matches('\r'))
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .collect();
    let first = lines.first().ok_or(ModalError::NoDataRows)?;
    let sep = [Sep::Comma, Sep::Tab, Sep::Space]
        .into_iter()
        .find(|&s| split_fields(first, s).len() >= 2)
        .unwrap_or(Sep::Space);
    let head = split_fields(first, sep);
    let has_header = !head.iter().all(|f| numeric(f));
    let header: Vec<String> = if has_header {
        head
    } else {
        (1..=head.len()).map(|k| k.to_string()).collect()
    };
    let time_names = ["time_s", "t", "X_Value"];
    let cols: Vec<usize> = match &opts.columns {
        Some(want) => asked_columns(&header, want)?,
        None => (0..header.len())
            .filter(|&j| !time_names.contains(&header[j].as_str()))
            .collect(),
    };
    let rows = &lines[usize::from(has_header)..];
    if rows.is_empty() {
        return Err(ModalError::NoDataRows);
    }
    let cell = |f: Option<&String>| -> f64 {
        f.and_then(|s| s.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .unwrap_or(f64::NAN)
    };
    let fields: Vec<Vec<String>> = rows.iter().map(|l| split_fields(l, sep)).collect();
    let channels = cols
        .iter()
        .map(|&j| Channel {
            name: header[j].clone(),
            values: fields.iter().map(|f| cell(f.get(j))).collect(),
        })
        .collect();
    let time_s = (0..rows.len()).map(|k| k as f64 / rate_hz).collect();
    Ok(Record::new("", time_s, channels))
}

/// The indices of the columns `want` names, in the order asked (a name may
/// match several columns); an error names the first that matches none and
/// lists the available names.
fn asked_columns(names: &[String], want: &[String]) -> Result<Vec<usize>, ModalError> {
    let mut v = Vec::new();
    for w in want {
        let m: Vec<usize> = (0..names.len())
            .filter(|&j| name_matches(&names[j], w))
            .collect();
        if m.is_empty() {
            return Err(ModalError::NoColumn {
                name: w.clone(),
                available: names.join(", "),
            });
        }
        v.extend(m);
    }
    Ok(v)
}

/// The channels of `names` (one `values` column each) that `opts.columns`
/// asks for (every one when None), in the order asked; errors list the
/// available names.
pub(crate) fn select_columns(
    names: &[String],
    values: &[Vec<f64>],
    opts: &ReadOptions,
) -> Result<Vec<Channel>, ModalError> {
    let picked: Vec<usize> = match &opts.columns {
        None => (0..names.len()).collect(),
        Some(want) => asked_columns(names, want)?,
    };
    if picked.is_empty() {
        return Err(ModalError::NoSignalColumns {
            available: names.join(", "),
        });
    }
    Ok(picked
        .into_iter()
        .map(|j| Channel {
            name: names[j].clone(),
            values: values[j].clone(),
        })
        .collect())
}

fn split_fields(line: &str, sep: Sep) -> Vec<String> {
    match sep {
        Sep::Comma => line.split(',').map(|f| clean(f).to_string()).collect(),
        Sep::Tab => line.split('\t').map(|f| clean(f).to_string()).collect(),
        Sep::Space => line
            .split_whitespace()
            .map(|f| clean(f).to_string())
            .collect(),
    }
}

fn clean(f: &str) -> &str {
    f.trim().trim_matches('"').trim()
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Sep {
    Comma,
    Tab,
    Space,
}

fn numeric(f: &str) -> bool {
    f.parse::<f64>().is_ok()
}

/// Does header name `name` match the requested `want` (`x` matches `x_{1}`)?
fn name_matches(name: &str, want: &str) -> bool {
    if name == want {
        return true;
    }
    match name.strip_prefix(want) {
        Some(rest) => {
            rest.len() >= 4
                && rest.starts_with("_{")
                && rest.ends_with('}')
                && rest[2..rest.len() - 1].chars().all(|c| c.is_ascii_digit())
        }
        None => false,
    }
}

/// Parse the text of a record; `path` is only used in messages.
pub fn parse_record(text: &str, path: &Path, opts: &ReadOptions) -> Result<Record> {
    parse(text, path, opts).map_err(|e| e.at(path))
}

fn parse(text: &str, path: &Path, opts: &ReadOptions) -> Result<Record, ModalError> {
    let lines: Vec<&str> = text
        .lines()
        .map(|l| l.trim_end_matches('\r'))
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .collect();
    let (hline, sep, header) = find_header(&lines)?;
    let (time_col, value_cols) = text_columns(&header, opts)?;
    let target_col = header.iter().position(|h| h == "target");
    let rows = text_rows(&lines[hline + 1..], sep, time_col, target_col, &value_cols);
    if rows.is_empty() {
        return Err(ModalError::NoDataRows);
    }
    if target_col.is_none() {
        Ok(wide_record(path, rows, &header, &value_cols))
    } else {
        Ok(long_record(path, &rows, &header, &value_cols))
    }
}

/// The header: the first line with a non-numeric field followed by a line
/// whose fields are (mostly) numeric, with the same field count; its index,
/// separator and names.
fn find_header(lines: &[&str]) -> Result<(usize, Sep, Vec<String>), ModalError> {
    for i in 0..lines.len().saturating_sub(1) {
        for sep in [Sep::Comma, Sep::Tab, Sep::Space] {
            let h = split_fields(lines[i], sep);
            if h.len() < 2 || h.iter().all(|f| numeric(f)) {
                continue;
            }
            let d = split_fields(lines[i + 1], sep);
            if d.len() == h.len() && d.iter().filter(|f| numeric(f)).count() * 2 > d.len() {
                return Ok((i, sep, h));
            }
        }
    }
    Err(ModalError::NoHeader)
}

/// The time column (`--time-column`, else `time_s` or `t`) and the signal
/// columns (`--columns`, else every `q*_rad`) of a text record's header.
fn text_columns(header: &[String], opts: &ReadOptions) -> Result<(usize, Vec<usize>), ModalError> {
    let available = header.join(", ");
    let find = |want: &str| -> Vec<usize> {
        (0..header.len())
            .filter(|&j| name_matches(&header[j], want))
            .collect()
    };
    let time_col = match &opts.time_column {
        Some(t) => find(t)
            .first()
            .copied()
            .ok_or_else(|| ModalError::NoTimeColumn {
                name: t.clone(),
                available: available.clone(),
            })?,
        None => ["time_s", "t"]
            .iter()
            .find_map(|t| find(t).first().copied())
            .ok_or_else(|| ModalError::NoDefaultTimeColumn {
                available: available.clone(),
            })?,
    };
    let value_cols: Vec<usize> = match &opts.columns {
        Some(cols) => asked_columns(header, cols)?
            .into_iter()
            .filter(|j| *j != time_col)
            .collect(),
        None => (0..header.len())
            .filter(|&j| {
                let h = &header[j];
                j != time_col && h.starts_with('q') && h.ends_with("_rad")
            })
            .collect(),
    };
    if value_cols.is_empty() {
        return Err(ModalError::NoSignalColumns { available });
    }
    Ok((time_col, value_cols))
}

/// One row of a text record: its time, its target (empty without a
/// `target` column) and its signal values (NaN where a field is not a
/// finite number).
type TextRow = (f64, String, Vec<f64>);

/// The data rows after the header; rows whose time is not a number are
/// left out.
fn text_rows(
    lines: &[&str],
    sep: Sep,
    time_col: usize,
    target_col: Option<usize>,
    value_cols: &[usize],
) -> Vec<TextRow> {
    let parse = |f: Option<&String>| -> f64 {
        f.and_then(|s| s.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .unwrap_or(f64::NAN)
    };
    let mut rows = Vec::new();
    for line in lines {
        let f = split_fields(line, sep);
        let t = parse(f.get(time_col));
        if !t.is_finite() {
            continue;
        }
        let target = target_col
            .and_then(|j| f.get(j).cloned())
            .unwrap_or_default();
        rows.push((
            t,
            target,
            value_cols.iter().map(|&j| parse(f.get(j))).collect(),
        ));
    }
    rows
}

/// One channel per signal column, on the rows' times sorted (a repeated
/// time keeps its first row).
fn wide_record(
    path: &Path,
    mut rows: Vec<TextRow>,
    header: &[String],
    value_cols: &[usize],
) -> Record {
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    rows.dedup_by(|b, a| b.0 == a.0);
    let time_s = rows.iter().map(|r| r.0).collect();
    let channels = value_cols
        .iter()
        .enumerate()
        .map(|(k, &j)| Channel {
            name: header[j].clone(),
            values: rows.iter().map(|r| r.2[k]).collect(),
        })
        .collect();
    Record::new(path, time_s, channels)
}

/// Long format (a `target` column): one channel per (target, column), on
/// the union of the targets' times, NaN where a target has no row.
fn long_record(path: &Path, rows: &[TextRow], header: &[String], value_cols: &[usize]) -> Record {
    let mut targets: Vec<String> = Vec::new();
    for r in rows {
        if !targets.contains(&r.1) {
            targets.push(r.1.clone());
        }
    }
    let mut times: Vec<f64> = rows.iter().map(|r| r.0).collect();
    times.sort_by(|a, b| a.total_cmp(b));
    times.dedup();
    let index: BTreeMap<u64, usize> = times
        .iter()
        .enumerate()
        .map(|(i, t)| (t.to_bits(), i))
        .collect();
    let mut channels = Vec::new();
    for tg in &targets {
        for (k, &j) in value_cols.iter().enumerate() {
            let mut values = vec![f64::NAN; times.len()];
            for r in rows.iter().filter(|r| &r.1 == tg) {
                if let Some(&i) = index.get(&r.0.to_bits()) {
                    values[i] = r.2[k];
                }
            }
            channels.push(Channel {
                name: format!("{tg}:{}", header[j]),
                values,
            });
        }
    }
    Record::new(path, times, channels)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn opts(cols: &[&str]) -> ReadOptions {
        ReadOptions {
            columns: Some(cols.iter().map(|s| s.to_string()).collect()),
            time_column: None,
        }
    }

    #[test]
    fn default_columns_are_q_rad() {
        let t = "time_s,q1_rad,q2_rad,tip_x_m\n0,1,2,3\n0.5,4,5,6\n";
        let r = parse_record(t, "a.csv".as_ref(), &ReadOptions::default()).unwrap();
        assert_eq!(r.channels.len(), 2);
        assert_eq!(r.channels[1].name, "q2_rad");
        assert_eq!(r.channels[1].values, vec![2.0, 5.0]);
    }

    #[test]
    fn tracker_export_with_name_line_tabs_subscripts_and_gaps() {
        let t = "mass_B\r\nt_{1}\tx_{1}\ty_{1}\tamp\r\n0.0\t0.1\t-1\t3\r\n0.0333\t\t-1\t3\r\n0.0667\t0.3\t-1\t3\r\n";
        let r = parse_record(t, "b.txt".as_ref(), &opts(&["x"])).unwrap();
        assert_eq!(r.time_s, vec![0.0, 0.0333, 0.0667]);
        assert_eq!(r.channels.len(), 1);
        assert!(r.channels[0].values[1].is_nan());
        assert_eq!(r.channels[0].values[2], 0.3);
    }

    #[test]
    fn long_format_gives_one_channel_per_target() {
        let t = "frame,time_s,target,x_px,y_px\n0,0.0,a,1,2\n0,0.0,b,3,4\n0,0.0,c,5,6\n1,0.1,a,1.5,2\n1,0.1,c,5.5,6\n";
        let r = parse_record(t, "tracks.csv".as_ref(), &opts(&["x_px"])).unwrap();
        let names: Vec<_> = r.channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["a:x_px", "b:x_px", "c:x_px"]);
        assert_eq!(r.time_s, vec![0.0, 0.1]);
        assert!(r.channels[1].values[1].is_nan());
        assert_eq!(r.channels[2].values[1], 5.5);
    }

    #[test]
    fn missing_column_is_an_error_naming_file_and_columns() {
        let t = "t,x\n0,1\n1,2\n";
        let e = parse_record(t, "c.csv".as_ref(), &opts(&["q1_rad"])).unwrap_err();
        assert!(
            matches!((e.path(), e.stage_error::<ModalError>()), (Some(path), Some(ModalError::NoColumn { name, available }))
                if path == Path::new("c.csv") && name == "q1_rad" && available == "t, x"),
            "{e}"
        );
        let e = parse_record(t, "c.csv".as_ref(), &ReadOptions::default()).unwrap_err();
        assert!(
            matches!(
                e.stage_error::<ModalError>(),
                Some(ModalError::NoSignalColumns { .. })
            ),
            "{e}"
        );
        let e = parse_record("hello\n", "d.csv".as_ref(), &ReadOptions::default()).unwrap_err();
        assert!(
            matches!((e.path(), e.stage_error::<ModalError>()), (Some(path), Some(ModalError::NoHeader)) if path == Path::new("d.csv")),
            "{e}"
        );
    }

    #[test]
    fn subscript_matching_is_strict() {
        assert!(name_matches("x_{1}", "x"));
        assert!(name_matches("x", "x"));
        assert!(!name_matches("xy", "x"));
        assert!(!name_matches("x_px", "x"));
        assert!(!name_matches("x_{a}", "x"));
    }
}
