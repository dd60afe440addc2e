//! `modecap analyze INPUT --rig FILE --out DIR`: a recording to a report.

use super::progress::TermProgress;
use clap::Args;
use modecap::analyze::{analyze, AnalyzeOptions};
use modecap::report::Report;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// Video file, directory of images, or a quoted glob ("frames/*.png").
    pub input: PathBuf,
    /// Rig file with [arm], [camera] (scale) and optionally [targets].
    #[arg(long)]
    pub rig: PathBuf,
    /// Output directory (tracks.csv, angles.csv, posture.json, modes.json,
    /// report.json, report.html, report.md).
    #[arg(long)]
    pub out: PathBuf,
    /// Write annotated debug frames (PNG) into this directory.
    #[arg(long)]
    pub debug_frames: Option<PathBuf>,
    /// Write a debug frame for every N-th frame read.
    #[arg(long, default_value_t = 1)]
    pub debug_every: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Frame rate override: time = frame / fps, whatever the source says.
    #[arg(long)]
    pub fps: Option<f64>,
    /// `frame,time_s` CSV with the true frame times.
    #[arg(long)]
    pub timestamps: Option<PathBuf>,
    /// Analyse from this time (default: where the free decay starts).
    #[arg(long)]
    pub from_s: Option<f64>,
    /// Analyse up to this time (default: the end).
    #[arg(long)]
    pub to_s: Option<f64>,
    /// Number of modes to identify (default: the arm's joints).
    #[arg(long)]
    pub modes: Option<usize>,
    /// Predict at this posture (deg) instead of the measured one.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub posture_deg: Option<Vec<f64>>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl AnalyzeArgs {
    pub fn options(&self) -> anyhow::Result<AnalyzeOptions> {
        if let Some(f) = self.fps {
            if !(f.is_finite() && f > 0.0) {
                anyhow::bail!("--fps: must be a positive number, got {f}");
            }
        }
        if self.debug_every == 0 {
            anyhow::bail!("--debug-every: must be at least 1");
        }
        if let (Some(a), Some(b)) = (self.from_s, self.to_s) {
            if b <= a {
                anyhow::bail!("--to-s ({b}) must be after --from-s ({a})");
            }
        }
        Ok(AnalyzeOptions {
            input: self.input.clone(),
            rig: self.rig.clone(),
            out_dir: self.out.clone(),
            debug_frames: self.debug_frames.clone(),
            debug_every: self.debug_every,
            threads: self.threads.unwrap_or(0),
            fps_override: self.fps,
            timestamps: self.timestamps.clone(),
            from_s: self.from_s,
            to_s: self.to_s,
            modes: self.modes,
            posture_deg: self.posture_deg.clone(),
        })
    }
}

/// A short human summary of a report.
pub fn print_summary(r: &Report) {
    println!(
        "posture Q = ({}) deg; {} frames read, {} skipped, {} dropped",
        r.posture_deg
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect::<Vec<_>>()
            .join(", "),
        r.frames.read,
        r.frames.skipped,
        r.frames.dropped
    );
    println!(
        "{:>4} {:>12} {:>10} {:>12} {:>9} {:>10} {:>10} {:>6}",
        "mode", "measured Hz", "sigma Hz", "predicted Hz", "error %", "damping", "predicted", "MAC"
    );
    for (i, m) in r.modes.iter().enumerate() {
        println!(
            "{:>4} {:>12.5} {:>10.1e} {:>12.5} {:>+9.3} {:>10.5} {:>10.5} {:>6}",
            i + 1,
            m.measured_hz,
            m.measured_std_hz,
            m.predicted_hz,
            m.error_percent,
            m.damping_ratio,
            m.predicted_damping_ratio,
            if m.mac.is_finite() {
                format!("{:.3}", m.mac)
            } else {
                "-".into()
            }
        );
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
}

pub fn run(a: AnalyzeArgs) -> anyhow::Result<i32> {
    let opts = a.options()?;
    let progress = TermProgress::new("analyze", a.quiet);
    let out = analyze(&opts, &progress)?;
    print_summary(&out.report);
    println!("report: {}", out.report_html.display());
    Ok(0)
}
