//! Subcommands, one file each. Each returns the process exit code.

mod analyze;
mod batch;
#[cfg(feature = "opencv")]
mod calibrate;
mod common;
mod demo;
mod detect;
mod inspect;
mod modal;
mod model;
mod progress;
mod synth;
mod track;

use clap::{Parser, Subcommand};

/// Measure how a flexible planar manipulator vibrates from video, and compare
/// with its dynamic model.
#[derive(Debug, Parser)]
#[command(name = "modecap", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

// the parsed command line is made once per run and moved, never stored in
// bulk: the size of its largest variant (synth's options) costs nothing
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The arm's dynamic model: modes, posture sweeps, decoupling, simulation.
    #[command(subcommand)]
    Model(model::ModelCommand),
    /// A recording to a report: detect, track, joint angles, modes, model comparison.
    Analyze(analyze::AnalyzeArgs),
    /// Analyse every recording of a manifest (or merge batch summaries).
    Batch(batch::BatchArgs),
    /// Record a digital twin of the thesis arm and analyse it.
    Demo(demo::DemoArgs),
    /// Find the targets in every frame of a video or image sequence.
    Detect(detect::DetectArgs),
    /// Look at one frame and propose the rig's [targets] section.
    Inspect(inspect::InspectArgs),
    /// Lens distortion from checkerboard images (writes a lens file for
    /// `[camera] distortion_file`).
    #[cfg(feature = "opencv")]
    Calibrate(calibrate::CalibrateArgs),
    /// A synthetic lab recording of the arm (frames + exact truth): the digital twin.
    Synth(synth::SynthArgs),
    /// Modal identification of a record: frequencies, damping, shapes, offsets.
    Modal(modal::ModalArgs),
    /// Named trajectories of the targets and, with an [arm], joint angles.
    Track(track::TrackArgs),
}

/// Run a parsed command line; Ok(exit code).
pub fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Model(m) => model::run(m),
        Command::Analyze(a) => analyze::run(a),
        Command::Batch(a) => batch::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Detect(a) => detect::run(a),
        Command::Inspect(a) => inspect::run(a),
        #[cfg(feature = "opencv")]
        Command::Calibrate(a) => calibrate::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Modal(a) => modal::run(a),
        Command::Track(a) => track::run(a),
    }
}

/// Parse a comma-separated list given to a `Vec<f64>` option as one value.
pub fn check_len(name: &str, v: &[f64], n: usize) -> anyhow::Result<()> {
    if v.len() != n {
        anyhow::bail!("--{name}: {} values given, the arm has {n} joints", v.len());
    }
    Ok(())
}
