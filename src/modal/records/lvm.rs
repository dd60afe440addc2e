//! LabVIEW measurement text (`.lvm`, written by NI's "Write To Measurement
//! File"): a file header (`LabVIEW Measurement`, `Separator` Tab or Comma,
//! `Decimal_Separator` `.` or `,`, `X_Columns` No, One or Multi) up to
//! `***End_of_Header***`; then one or more segments, each with its own
//! header (`Channels`, `Samples`, `Y_Unit_Label`, `X0`, `Delta_X`, ..), a
//! line of column names (`X_Value` for a time column, the channel names,
//! `Comment`) and the data rows.
//!
//! The sample times: LabVIEW writes `Delta_X` and the time column with six
//! decimals, so `Delta_X 0.000605` stands for 1/1651.6 s (0.08 % off). With
//! a time column the rate is taken from it: (t_last - t_first) / (n - 1),
//! and the times are the uniform grid when the column is uniform within its
//! rounding ([`super::uniform_times`]), else the times as written. Without
//! one it is 1 / `Delta_X` as written (say `--rate-hz` for the exact rate).
//! Segments with the same columns are joined into one record.

use super::{select_columns, uniform_times, ReadOptions, Record};
use crate::modal::error::ModalError;

const FORMAT: &str = "LabVIEW .lvm";
const END: &str = "***End_of_Header***";

fn err(line: usize, what: impl Into<String>) -> ModalError {
    ModalError::Format {
        format: FORMAT,
        at: format!("line {line}"),
        what: what.into(),
    }
}

/// The file header's choices.
struct Layout {
    sep: char,
    decimal: char,
}

/// A header line's fields: tab-separated where it has a tab, else commas.
fn header_fields(line: &str) -> Vec<&str> {
    let sep = if line.contains('\t') { '\t' } else { ',' };
    line.split(sep).map(str::trim).collect()
}

/// The file header (line 1 up to `***End_of_Header***`): its layout and the
/// index of the line after it.
fn file_header(lines: &[&str]) -> Result<(Layout, usize), ModalError> {
    let mut sep = None;
    let mut decimal = '.';
    for (i, line) in lines.iter().enumerate().skip(1) {
        let f = header_fields(line);
        match (f[0], f.get(1).copied().unwrap_or("")) {
            (END, _) => {
                let sep = sep.ok_or_else(|| err(i + 1, "the file header has no `Separator`"))?;
                if sep == ',' && decimal == ',' {
                    return Err(err(i + 1, "comma separator with decimal commas"));
                }
                return Ok((Layout { sep, decimal }, i + 1));
            }
            ("Separator", v) => {
                sep = Some(match v {
                    "Tab" => '\t',
                    "Comma" => ',',
                    "Semicolon" => ';',
                    "Space" => ' ',
                    other => {
                        return Err(err(i + 1, format!("unknown `Separator` `{other}`")));
                    }
                })
            }
            ("Decimal_Separator", v) => {
                decimal = match v {
                    "." => '.',
                    "," | "" if line.contains('\t') => ',',
                    other => {
                        return Err(err(i + 1, format!("unknown `Decimal_Separator` `{other}`")))
                    }
                }
            }
            _ => {}
        }
    }
    Err(err(
        lines.len(),
        format!("no `{END}` closes the file header"),
    ))
}

/// What the segments hold, joined.
#[derive(Default)]
struct Data {
    names: Option<Vec<String>>,
    rows: Vec<Vec<f64>>,
    delta_x: Option<f64>,
    x0: Option<f64>,
    segments: usize,
}

impl Layout {
    fn fields<'a>(&self, line: &'a str) -> Vec<&'a str> {
        if self.sep == ' ' {
            line.split_whitespace().collect()
        } else {
            line.split(self.sep).map(str::trim).collect()
        }
    }

    /// A cell: empty is NaN; `NaN`/`Inf` are NaN.
    fn number(&self, cell: &str) -> Option<f64> {
        if cell.is_empty() {
            return Some(f64::NAN);
        }
        let v = if self.decimal == ',' {
            cell.replace(',', ".").parse::<f64>()
        } else {
            cell.parse::<f64>()
        };
        v.ok().map(|v| if v.is_finite() { v } else { f64::NAN })
    }
}

/// The first numeric value of a segment-header line (`Delta_X`, `X0`).
fn first_value(lay: &Layout, f: &[&str]) -> Option<f64> {
    f.iter()
        .skip(1)
        .find(|c| !c.is_empty())
        .and_then(|c| lay.number(c))
        .filter(|v| v.is_finite())
}

/// Read the segments from line index `start`.
fn segments(lines: &[&str], start: usize, lay: &Layout) -> Result<Data, ModalError> {
    let mut d = Data::default();
    let mut in_header = false;
    let mut want_names = false;
    for (i, line) in lines.iter().enumerate().skip(start) {
        let f = lay.fields(line);
        if f.iter().all(|c| c.is_empty()) {
            continue;
        }
        let numeric = lay.number(f[0]).is_some_and(|v| !v.is_nan());
        if f[0] == END {
            in_header = false;
            want_names = true;
            d.segments += 1;
            continue;
        }
        if !numeric && !want_names {
            // a segment header's key line (the header of a further segment
            // starts the same way)
            in_header = true;
            match f[0] {
                "Delta_X" if d.delta_x.is_none() => d.delta_x = first_value(lay, &f),
                "X0" if d.x0.is_none() => d.x0 = first_value(lay, &f),
                _ => {}
            }
            continue;
        }
        if in_header {
            return Err(err(i + 1, format!("data before `{END}`")));
        }
        if want_names && !numeric {
            want_names = false;
            let names: Vec<String> = f.iter().map(|s| s.to_string()).collect();
            match &d.names {
                Some(first) if *first != names => {
                    return Err(err(
                        i + 1,
                        format!(
                        "segment {} has columns [{}], the first segment [{}]: one record per file",
                        d.segments,
                        names.join(", "),
                        first.join(", ")
                    ),
                    ))
                }
                Some(_) => {}
                None => d.names = Some(names),
            }
            continue;
        }
        want_names = false;
        let width = d.names.as_ref().map_or(f.len(), Vec::len);
        let mut row = Vec::with_capacity(width);
        for (k, cell) in f.iter().take(width).enumerate() {
            row.push(lay.number(cell).ok_or_else(|| {
                let col = d.names.as_ref().and_then(|n| n.get(k)).cloned();
                err(
                    i + 1,
                    format!(
                        "`{cell}` in column {} is not a number",
                        col.unwrap_or_else(|| (k + 1).to_string())
                    ),
                )
            })?);
        }
        row.resize(width, f64::NAN);
        d.rows.push(row);
    }
    Ok(d)
}

/// Parse the text of a `.lvm` file: the record and how its times were
/// taken.
pub(crate) fn parse(text: &str, opts: &ReadOptions) -> Result<(Record, String), ModalError> {
    let lines: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
    if !lines
        .first()
        .is_some_and(|l| l.starts_with("LabVIEW Measurement"))
    {
        return Err(err(1, "the first line is not `LabVIEW Measurement`"));
    }
    let (lay, start) = file_header(&lines)?;
    let d = segments(&lines, start, &lay)?;
    if d.rows.is_empty() {
        return Err(ModalError::NoDataRows);
    }
    let width = d.rows[0].len();
    let names: Vec<String> = d
        .names
        .clone()
        .unwrap_or_else(|| (1..=width).map(|k| format!("Untitled {k}")).collect());
    let time_name = opts.time_column.as_deref().unwrap_or("X_Value");
    let time_col = names.iter().position(|n| n == time_name);
    if time_col.is_none() && opts.time_column.is_some() {
        return Err(ModalError::NoTimeColumn {
            name: time_name.into(),
            available: names.join(", "),
        });
    }
    let keep: Vec<usize> = (0..names.len())
        .filter(|&j| names[j] != "X_Value" && Some(j) != time_col)
        .filter(|&j| !(j + 1 == names.len() && names[j] == "Comment"))
        .collect();
    let kept: Vec<String> = unique(keep.iter().map(|&j| names[j].clone()).collect());
    let values: Vec<Vec<f64>> = keep
        .iter()
        .map(|&j| d.rows.iter().map(|r| r[j]).collect())
        .collect();
    let channels = select_columns(&kept, &values, opts)?;
    let (time_s, timing) = times(&d, time_col)?;
    let timing = if d.segments > 1 {
        format!("{timing}; {} segments joined", d.segments)
    } else {
        timing
    };
    Ok((Record::new("", time_s, channels), timing))
}

/// Names made unique by a ` (2)`, ` (3)` .. suffix.
pub(super) fn unique(names: Vec<String>) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(names.len());
    for n in names {
        let mut name = n.clone();
        let mut k = 2;
        while out.contains(&name) {
            name = format!("{n} ({k})");
            k += 1;
        }
        out.push(name);
    }
    out
}

/// The sample times and how they were taken.
fn times(d: &Data, time_col: Option<usize>) -> Result<(Vec<f64>, String), ModalError> {
    let n = d.rows.len();
    let header = d.delta_x.map_or(String::new(), |dx| {
        format!("; the header's Delta_X {dx} would give {:.4} Hz", 1.0 / dx)
    });
    let Some(j) = time_col else {
        let dx = d.delta_x.ok_or_else(|| ModalError::NeedsRate {
            what: "this .lvm file (no X_Value column, no Delta_X)".into(),
            hint: String::new(),
        })?;
        let x0 = d.x0.unwrap_or(0.0);
        return Ok((
            (0..n).map(|k| x0 + k as f64 * dx).collect(),
            format!(
                "no time column: {:.4} Hz = 1 / Delta_X {dx} as the header writes it \
                 (rounded to its digits; --rate-hz gives the exact rate)",
                1.0 / dx
            ),
        ));
    };
    let raw: Vec<f64> = d.rows.iter().map(|r| r[j]).collect();
    if let Some(t) = uniform_times(&raw) {
        let rate = (n - 1) as f64 / (t[n - 1] - t[0]);
        return Ok((
            t,
            format!(
                "{rate:.4} Hz from the time column ({n} samples over {:.6} s, uniform within its rounding){header}",
                raw[n - 1] - raw[0]
            ),
        ));
    }
    Ok((
        raw,
        format!("the time column as written (not uniform: gaps or a varying rate){header}"),
    ))
}
