//! `modecap modal FILE.csv ...`: frequencies, damping ratios, shapes.

use clap::{Args, ValueEnum};
use modecap::modal::records::{load_record, Loaded, ReadOptions};
use modecap::modal::{identify, Estimator, ModalOptions};
use modecap::output::modal;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ModalArgs {
    /// The record: CSV or TSV with a header (modecap, tracks.csv, Tracker
    /// export) or plain columns (with --rate-hz), LabVIEW measurement text
    /// (.lvm), a NumPy array (.npy: rows are samples, columns named 0, 1,
    /// ..; with --rate-hz) or Universal File Format type-58 time records
    /// (.uff, .unv; ASCII or binary). How the sample times were taken is
    /// printed (`record_timing` in the JSON).
    pub file: PathBuf,
    /// Signal columns, comma-separated (default: every q*_rad column);
    /// `x` also matches Tracker's `x_{1}`.
    #[arg(long, value_delimiter = ',')]
    pub columns: Option<Vec<String>>,
    /// Time column (default: time_s, else t; X_Value in a .lvm file; a
    /// column index in a .npy file).
    #[arg(long)]
    pub time_column: Option<String>,
    /// Sampling rate, Hz: sample k is at k / rate (plain columns, a NumPy
    /// array); overrides the times a file holds.
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Number of modes (default: every significant non-harmonic line).
    #[arg(long)]
    pub modes: Option<usize>,
    /// Analyse from this time, s (default: the detected free-decay start).
    #[arg(long, allow_hyphen_values = true)]
    pub from_s: Option<f64>,
    /// Analyse up to this time, s (default: the end).
    #[arg(long, allow_hyphen_values = true)]
    pub to_s: Option<f64>,
    /// How the modes are estimated: `free-decay` (damped sinusoids fitted
    /// from the detected free-decay start), `output-only` (covariance-driven
    /// stochastic subspace identification of the whole window: a motion
    /// driven by hand or by motors, a random excitation), or `auto` (free
    /// decay unless its fit says the record is not one). The choice and its
    /// reason are printed (`estimator`, `estimator_reason` in the JSON).
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the segment's spectrum (Hann, zero-padded, per channel, log
    /// scale) with the modes and their products marked, as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the stabilization diagram (the matrix pencil's poles over
    /// model orders, marked stable by frequency, damping and shape) as SVG.
    #[arg(long)]
    pub stabilization: Option<PathBuf>,
    /// Lines expected from prior knowledge, Hz, comma-separated (e.g. a
    /// model's alias of a mode above the Nyquist frequency, which `analyze`
    /// passes itself): each is looked for within two lobes of its frequency
    /// with a far lower bar than a blind line (a peak above 2 x the local
    /// spectral floor), fitted as one more damped sinusoid and kept where
    /// the fit demands it (chi-square of its amplitudes, false alarm 1e-4),
    /// reported apart from the modes. Free-decay only.
    #[arg(long, value_delimiter = ',')]
    pub expected_hz: Option<Vec<f64>>,
    /// A column that measured the excitation (an impact hammer's force):
    /// not analysed; the free decay starts at the end of its pulse (its
    /// last sample more than 2 % of the peak, or 5 x its noise, from its
    /// rest value), unless --from-s is given.
    #[arg(long)]
    pub input_column: Option<String>,
}

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    Auto,
    FreeDecay,
    OutputOnly,
}

impl From<Method> for Estimator {
    fn from(m: Method) -> Self {
        match m {
            Method::Auto => Estimator::Auto,
            Method::FreeDecay => Estimator::FreeDecay,
            Method::OutputOnly => Estimator::OutputOnly,
        }
    }
}

pub fn run(a: ModalArgs) -> anyhow::Result<i32> {
    validate(&a)?;
    let (loaded, input_channel) = load(&a)?;
    let r = identify(&loaded.record, &options(&a, input_channel))?;
    if let Some(p) = &a.plot {
        modal::write_spectrum(&loaded.record, &r, p)?;
    }
    if let Some(p) = &a.stabilization {
        modal::write_stabilization(&r, p)?;
    }
    if a.json {
        print!("{}", modal::modal_json_text(&r, &loaded)?);
    } else {
        print!(
            "{}",
            modal::modal_text(&r, &loaded, &a.file, a.expected_hz.as_deref())
        );
    }
    Ok(0)
}

/// The arguments that clap cannot check alone: the window's order, the
/// number of modes.
fn validate(a: &ModalArgs) -> anyhow::Result<()> {
    if let (Some(f), Some(t)) = (a.from_s, a.to_s) {
        if t <= f {
            anyhow::bail!("--to-s {t} must be after --from-s {f}");
        }
    }
    if a.modes == Some(0) {
        anyhow::bail!("--modes must be at least 1");
    }
    Ok(())
}

/// The record with its signal columns and, with `--input-column`, the
/// excitation's column appended (read apart when `--columns` left it out);
/// the excitation channel's name as loaded.
fn load(a: &ModalArgs) -> anyhow::Result<(Loaded, Option<String>)> {
    let mut loaded = load_record(
        &a.file,
        &ReadOptions {
            columns: a.columns.clone(),
            time_column: a.time_column.clone(),
        },
        a.rate_hz,
    )?;
    let mut input_channel = a.input_column.clone();
    if let Some(name) = &a.input_column {
        if !loaded.record.channels.iter().any(|c| &c.name == name) {
            let input = load_record(
                &a.file,
                &ReadOptions {
                    columns: Some(vec![name.clone()]),
                    time_column: a.time_column.clone(),
                },
                a.rate_hz,
            )?;
            input_channel = input.record.channels.first().map(|c| c.name.clone());
            loaded.record.channels.extend(input.record.channels);
        }
    }
    Ok((loaded, input_channel))
}

/// The identification's options from the arguments.
fn options(a: &ModalArgs, input_channel: Option<String>) -> ModalOptions {
    ModalOptions {
        modes: a.modes,
        from_s: a.from_s,
        to_s: a.to_s,
        estimator: a.method.into(),
        expected_hz: a.expected_hz.clone().unwrap_or_default(),
        input_channel,
        ..ModalOptions::default()
    }
}
