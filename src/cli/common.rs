//! Arguments shared by the commands that read a recording (detect, track,
//! analyze).

use clap::Args;
use std::path::PathBuf;

/// A recording, its rig, where to write, and how to read it.
#[derive(Debug, Args)]
pub struct RecordingArgs {
    /// Video file, directory of images, or a quoted glob ("frames/*.png").
    pub input: PathBuf,
    /// Rig file ([arm], [camera], [targets]; each command uses what it needs).
    #[arg(long)]
    pub rig: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Write annotated debug frames (PNG) into this directory.
    #[arg(long)]
    pub debug_frames: Option<PathBuf>,
    /// Write a debug frame for every N-th frame.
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
    /// No progress bar or summary on stderr.
    #[arg(long)]
    pub quiet: bool,
}

impl RecordingArgs {
    /// `--threads`, or every core.
    pub fn threads(&self) -> usize {
        self.threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    }

    /// How to read the recording with this rig.
    pub fn source_options(&self, rig: &modecap::rig::Rig) -> modecap::source::SourceOptions {
        modecap::source::SourceOptions::for_rig(rig, self.fps, self.timestamps.clone())
    }

    /// Reject values clap cannot: a non-positive rate, a zero debug stride.
    pub fn validate(&self) -> anyhow::Result<()> {
        if let Some(f) = self.fps {
            if !(f.is_finite() && f > 0.0) {
                anyhow::bail!("--fps: must be a positive number, got {f}");
            }
        }
        if self.debug_every == 0 {
            anyhow::bail!("--debug-every: must be at least 1");
        }
        Ok(())
    }
}
