//! The Universal File Format's type-58 function records (`.uff`, `.unv`):
//! the exchange format of experimental modal analysis. Each dataset between
//! `    -1` delimiters; every type-58 dataset whose function type (record 6)
//! is 1, a time response, becomes a channel named by its response node and
//! direction (`3+Z`); other datasets (geometry, FRFs, units) are skipped and
//! the timing note counts them. ASCII (`58`) and binary (`58b`, either byte
//! order) data, single or double precision, even or uneven abscissa. No
//! Rust crate reads UFF; the layout follows the format's description of
//! dataset 58 (records 1-12), as `pyuff` writes and reads it.
//!
//! Sample times: even spacing gives abscissa_min + k abscissa_inc, the
//! increment as record 7 writes it (E13.5: six significant digits, so the
//! rate holds to about 1e-5); uneven, the written abscissas (uniform within
//! their rounding: [`super::uniform_times`]).

use super::{select_columns, uniform_times, ReadOptions, Record};
use crate::modal::error::ModalError;

const FORMAT: &str = "UFF";

fn err(at: impl Into<String>, what: impl Into<String>) -> ModalError {
    ModalError::Format {
        format: FORMAT,
        at: at.into(),
        what: what.into(),
    }
}

/// Does the file start like a UFF file (a `-1` line, then a dataset number)?
pub(crate) fn looks_like_uff(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head);
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    lines.next().is_some_and(|l| l.trim() == "-1")
        && lines.next().is_some_and(|l| {
            l.split_whitespace()
                .next()
                .is_some_and(|t| t.trim_end_matches('b').parse::<u32>().is_ok())
        })
}

/// A cursor over the file's lines (binary blocks read by byte count).
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    fn next_line(&mut self) -> Option<&'a str> {
        if self.pos >= self.bytes.len() {
            return None;
        }
        let rest = &self.bytes[self.pos..];
        let end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        self.pos += (end + 1).min(rest.len());
        self.line += 1;
        let l = &rest[..end];
        let l = l.strip_suffix(b"\r").unwrap_or(l);
        Some(std::str::from_utf8(l).unwrap_or(""))
    }

    fn take_bytes(&mut self, n: usize) -> Option<&'a [u8]> {
        let b = self.bytes.get(self.pos..self.pos + n)?;
        self.pos += n;
        self.line += b.iter().filter(|&&c| c == b'\n').count();
        Some(b)
    }
}

/// One time-response dataset.
struct TimeRecord {
    name: String,
    line: usize,
    even: Option<(f64, f64)>,
    x: Vec<f64>,
    y: Vec<f64>,
}

/// Field `k` (1-based) of a fixed-width line with these widths.
fn fixed<'a>(line: &'a str, widths: &[usize], k: usize) -> &'a str {
    let start: usize = widths[..k - 1].iter().sum();
    let end = (start + widths[k - 1]).min(line.len());
    line.get(start.min(end)..end).unwrap_or("").trim()
}

fn direction(d: i64) -> String {
    let axis = ["", "X", "Y", "Z", "RX", "RY", "RZ"];
    match axis.get(d.unsigned_abs() as usize) {
        Some(a) if d != 0 => format!("{}{a}", if d < 0 { '-' } else { '+' }),
        _ => String::new(),
    }
}

/// Numbers of ASCII data lines: whitespace-separated, else in the fixed
/// widths of the format (fields that touch).
fn ascii_values(text: &[&str], widths: &[usize], line0: usize) -> Result<Vec<f64>, ModalError> {
    let mut out = Vec::new();
    for (i, l) in text.iter().enumerate() {
        let free: Result<Vec<f64>, _> = l.split_whitespace().map(str::parse::<f64>).collect();
        if let Ok(v) = free {
            out.extend(v);
            continue;
        }
        let mut start = 0;
        for w in widths.iter().cycle() {
            if start >= l.len() {
                break;
            }
            let cell = l.get(start..(start + w).min(l.len())).unwrap_or("").trim();
            if !cell.is_empty() {
                out.push(cell.parse::<f64>().map_err(|_| {
                    err(
                        format!("line {}", line0 + i),
                        format!("`{cell}` is not a number"),
                    )
                })?);
            }
            start += w;
        }
    }
    Ok(out)
}

/// The binary block as numbers.
fn binary_values(b: &[u8], little: bool, double: bool) -> Vec<f64> {
    if double {
        b.chunks_exact(8)
            .map(|c| {
                let a: [u8; 8] = c.try_into().unwrap_or([0; 8]);
                if little {
                    f64::from_le_bytes(a)
                } else {
                    f64::from_be_bytes(a)
                }
            })
            .collect()
    } else {
        b.chunks_exact(4)
            .map(|c| {
                let a: [u8; 4] = c.try_into().unwrap_or([0; 4]);
                f64::from(if little {
                    f32::from_le_bytes(a)
                } else {
                    f32::from_be_bytes(a)
                })
            })
            .collect()
    }
}

/// Record 7's numbers: data type, points, spacing, min, increment.
fn record7(l: &str, at: &str) -> Result<(i64, usize, bool, f64, f64), ModalError> {
    let f: Vec<f64> = l
        .split_whitespace()
        .map(|t| t.parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| err(at, format!("record 7 `{}` is not numbers", l.trim())))?;
    if f.len() < 5 {
        return Err(err(at, "record 7 has fewer than 5 fields"));
    }
    let n = f[1];
    if !(n >= 1.0 && n.fract() == 0.0) {
        return Err(err(at, format!("record 7: {n} data values")));
    }
    Ok((f[0] as i64, n as usize, f[2] == 1.0, f[3], f[4]))
}

/// A type-58 dataset after its type line (`58` or `58b ...`): Some when it
/// is a time response.
fn dataset58(cur: &mut Lines, typeline: &str, at: &str) -> Result<Option<TimeRecord>, ModalError> {
    let start_line = cur.line;
    let binary = typeline.split_whitespace().next() == Some("58b");
    let bf: Vec<i64> = typeline
        .split_whitespace()
        .skip(1)
        .filter_map(|t| t.parse().ok())
        .collect();
    let n_ascii = if binary {
        bf.get(2).copied().unwrap_or(11)
    } else {
        11
    };
    let mut head = Vec::new();
    for _ in 0..n_ascii.max(11) {
        head.push(
            cur.next_line()
                .ok_or_else(|| err(at, "ends inside its header"))?,
        );
    }
    let w6 = [5, 10, 5, 10, 11, 10, 4, 11, 10, 4];
    let func_type: i64 = fixed(head[5], &w6, 1).parse().unwrap_or(-1);
    let node = fixed(head[5], &w6, 6).to_string();
    let dir: i64 = fixed(head[5], &w6, 7).parse().unwrap_or(0);
    let (ord, n, even, x_min, dx) = record7(head[6], at)?;
    if !matches!(ord, 2 | 4 | 5 | 6) {
        return Err(err(at, format!("record 7: ordinate data type {ord}")));
    }
    let double = ord == 4 || ord == 6;
    let per_point = if even { 1 } else { 2 };
    let values = if binary {
        let little = bf.first().copied().unwrap_or(1) == 1;
        let nbytes = bf.get(3).copied().unwrap_or(0).max(0) as usize;
        let block = cur
            .take_bytes(nbytes)
            .ok_or_else(|| err(at, format!("binary block of {nbytes} bytes cut short")))?;
        let v = binary_values(block, little, double);
        skip_to_delimiter(cur);
        v
    } else {
        let mut text = Vec::new();
        let first = cur.line + 1;
        while let Some(l) = cur.next_line() {
            if l.trim() == "-1" {
                break;
            }
            text.push(l);
        }
        let widths: &[usize] = match (double, even) {
            (false, true) => &[13],
            (true, true) => &[20],
            (false, false) => &[13, 13],
            (true, false) => &[13, 20],
        };
        ascii_values(&text, widths, first)?
    };
    if func_type != 1 {
        return Ok(None);
    }
    if ord >= 5 {
        return Err(err(at, "a time response with complex values"));
    }
    if values.len() < n * per_point {
        return Err(err(
            at,
            format!(
                "{} values for the {n} points of record 7",
                values.len() / per_point
            ),
        ));
    }
    let (x, y) = if even {
        (Vec::new(), values[..n].to_vec())
    } else {
        (
            values.iter().step_by(2).take(n).copied().collect(),
            values.iter().skip(1).step_by(2).take(n).copied().collect(),
        )
    };
    Ok(Some(TimeRecord {
        name: format!("{node}{}", direction(dir)),
        line: start_line,
        even: even.then_some((x_min, dx)),
        x,
        y,
    }))
}

/// Past the `-1` that closes a dataset.
fn skip_to_delimiter(cur: &mut Lines) {
    while let Some(l) = cur.next_line() {
        if l.trim() == "-1" {
            break;
        }
    }
}

/// Every time-response dataset of the file, and how many others it holds.
fn datasets(bytes: &[u8]) -> Result<(Vec<TimeRecord>, usize), ModalError> {
    let mut cur = Lines {
        bytes,
        pos: 0,
        line: 0,
    };
    let mut out = Vec::new();
    let mut others = 0;
    while let Some(l) = cur.next_line() {
        if l.trim() != "-1" {
            continue;
        }
        let Some(typeline) = cur.next_line() else {
            break;
        };
        let at = format!("dataset at line {}", cur.line);
        match typeline.split_whitespace().next() {
            Some("58" | "58b") => match dataset58(&mut cur, typeline, &at)? {
                Some(r) => out.push(r),
                None => others += 1,
            },
            Some(t) if t.parse::<u32>().is_ok() => {
                others += 1;
                while let Some(l) = cur.next_line() {
                    if l.trim() == "-1" {
                        break;
                    }
                }
            }
            _ => {
                return Err(err(
                    format!("line {}", cur.line),
                    format!("`{}` is not a dataset number", typeline.trim()),
                ))
            }
        }
    }
    Ok((out, others))
}

/// Parse the bytes of a UFF file: the record and how its times were taken.
pub(crate) fn parse(bytes: &[u8], opts: &ReadOptions) -> Result<(Record, String), ModalError> {
    let (recs, others) = datasets(bytes)?;
    let Some(first) = recs.first() else {
        return Err(err(
            "file",
            format!("no type-58 time response (function type 1) among its {others} datasets"),
        ));
    };
    for r in &recs[1..] {
        let same = r.y.len() == first.y.len()
            && match (r.even, first.even) {
                (Some(a), Some(b)) => a == b,
                (None, None) => r.x == first.x,
                _ => false,
            };
        if !same {
            return Err(err(
                format!("dataset at line {}", r.line),
                format!(
                    "`{}` is not sampled as `{}` (dataset at line {}): one record holds channels on shared times",
                    r.name, first.name, first.line
                ),
            ));
        }
    }
    let n = first.y.len();
    let (time_s, how) = match first.even {
        Some((x0, dx)) if dx > 0.0 => (
            (0..n).map(|k| x0 + k as f64 * dx).collect(),
            format!(
                "{:.6} Hz = 1 / the abscissa increment {dx:e} s of record 7 (six digits)",
                1.0 / dx
            ),
        ),
        Some((_, dx)) => return Err(err("record 7", format!("abscissa increment {dx}"))),
        None => match uniform_times(&first.x) {
            Some(t) => (
                t,
                "the written abscissas (uniform within their rounding)".into(),
            ),
            None => (first.x.clone(), "the written abscissas".into()),
        },
    };
    let names = super::lvm::unique(recs.iter().map(|r| r.name.clone()).collect());
    let values: Vec<Vec<f64>> = recs
        .iter()
        .map(|r| {
            r.y.iter()
                .map(|&v| if v.is_finite() { v } else { f64::NAN })
                .collect()
        })
        .collect();
    let channels = select_columns(&names, &values, opts)?;
    let timing = format!(
        "{how}; {} time-response dataset(s), {others} other dataset(s) skipped",
        recs.len()
    );
    Ok((Record::new("", time_s, channels), timing))
}
