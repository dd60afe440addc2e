//! NumPy arrays (`.npy`, read with the `npyz` crate): a 1-D array is one
//! channel, a 2-D array is samples x channels (rows are samples, as
//! `numpy.savetxt` and the Python modal tools keep them; an array with
//! fewer rows than columns is read as channels x samples, and the timing
//! note says so). Channels are named by their column index, `0`, `1`, ..
//! (so `--columns 0,2`). Floats and integers of any size and byte order;
//! C or Fortran order.
//!
//! An array holds no sample times: they come from `--rate-hz` (k /
//! rate_hz), or from a column named with `--time-column` (its index).

use super::{select_columns, uniform_times, ReadOptions, Record};
use crate::modal::error::ModalError;
use npyz::{NpyFile, Order, TypeChar};

const FORMAT: &str = "NumPy .npy";

fn err(at: &str, what: impl Into<String>) -> ModalError {
    ModalError::Format {
        format: FORMAT,
        at: at.into(),
        what: what.into(),
    }
}

/// Every element as f64, in the file's order.
fn elements(npy: NpyFile<&[u8]>) -> Result<Vec<f64>, ModalError> {
    let dtype = npy.dtype();
    let npyz::DType::Plain(ts) = &dtype else {
        return Err(err(
            "dtype",
            format!("`{}`: a structured array, not numbers", dtype.descr()),
        ));
    };
    let io = |e: std::io::Error| err("data", e.to_string());
    macro_rules! read {
        ($t:ty) => {
            npy.into_vec::<$t>()
                .map_err(io)?
                .into_iter()
                .map(|v| v as f64)
                .collect()
        };
    }
    Ok(match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 8) => npy.into_vec::<f64>().map_err(io)?,
        (TypeChar::Float, 4) => read!(f32),
        (TypeChar::Int, 1) => read!(i8),
        (TypeChar::Int, 2) => read!(i16),
        (TypeChar::Int, 4) => read!(i32),
        (TypeChar::Int, 8) => read!(i64),
        (TypeChar::Uint, 1) => read!(u8),
        (TypeChar::Uint, 2) => read!(u16),
        (TypeChar::Uint, 4) => read!(u32),
        (TypeChar::Uint, 8) => read!(u64),
        _ => {
            return Err(err(
                "dtype",
                format!("`{ts}` is not a real float or integer type"),
            ))
        }
    })
}

/// The array's columns (channels) and whether it was transposed.
fn columns(bytes: &[u8]) -> Result<(Vec<Vec<f64>>, bool), ModalError> {
    let npy = NpyFile::new(bytes).map_err(|e| err("header", e.to_string()))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let order = npy.order();
    let (rows, cols) = match shape[..] {
        [n] => (n, 1),
        [r, c] => (r, c),
        _ => {
            return Err(err(
                "shape",
                format!("{shape:?}: one or two dimensions (samples x channels) are read"),
            ))
        }
    };
    let flat = elements(npy)?;
    let at = |r: usize, c: usize| match order {
        Order::C => flat[r * cols + c],
        Order::Fortran => flat[c * rows + r],
    };
    let transposed = rows < cols;
    let out = if transposed {
        (0..rows)
            .map(|r| (0..cols).map(|c| at(r, c)).collect())
            .collect()
    } else {
        (0..cols)
            .map(|c| (0..rows).map(|r| at(r, c)).collect())
            .collect()
    };
    Ok((out, transposed))
}

/// Parse the bytes of a `.npy` file: the record and how its times were
/// taken.
pub(crate) fn parse(
    bytes: &[u8],
    opts: &ReadOptions,
    rate_hz: Option<f64>,
) -> Result<(Record, String), ModalError> {
    let (mut cols, transposed) = columns(bytes)?;
    let orient = if transposed {
        "rows read as channels (fewer rows than columns)"
    } else {
        "rows are samples"
    };
    let names: Vec<String> = (0..cols.len()).map(|k| k.to_string()).collect();
    let n = cols.first().map_or(0, Vec::len);
    let (time_s, timing, time_col) = match (rate_hz, &opts.time_column) {
        (Some(r), _) => (
            (0..n).map(|k| k as f64 / r).collect(),
            format!("{r} Hz from --rate-hz (sample k at k / rate; {orient})"),
            None,
        ),
        (None, Some(t)) => {
            let j = names
                .iter()
                .position(|c| c == t)
                .ok_or_else(|| ModalError::NoTimeColumn {
                    name: t.clone(),
                    available: names.join(", "),
                })?;
            let raw = std::mem::take(&mut cols[j]);
            let (t, how) = match uniform_times(&raw) {
                Some(u) => (u, "uniform within its rounding"),
                None => (raw, "as written"),
            };
            let note = format!("time column {j} ({how}; {orient})");
            (t, note, Some(j))
        }
        (None, None) => {
            return Err(ModalError::NeedsRate {
                what: "a NumPy array".into(),
                hint: " (or name its time column's index with --time-column)".into(),
            })
        }
    };
    let (names, cols): (Vec<String>, Vec<Vec<f64>>) = names
        .into_iter()
        .zip(cols)
        .enumerate()
        .filter(|(j, _)| Some(*j) != time_col)
        .map(|(_, p)| p)
        .unzip();
    let cols: Vec<Vec<f64>> = cols
        .into_iter()
        .map(|c| {
            c.into_iter()
                .map(|v| if v.is_finite() { v } else { f64::NAN })
                .collect()
        })
        .collect();
    let channels = select_columns(&names, &cols, opts)?;
    Ok((Record::new("", time_s, channels), timing))
}
