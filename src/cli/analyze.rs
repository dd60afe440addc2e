//! `modecap analyze INPUT --rig FILE --out DIR`: a recording to a report.

use super::modal::Method;
use super::progress::TermProgress;
use clap::Args;
use modecap::analyze::{analyze, AnalyzeOptions};
use modecap::report::Report;

#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    #[command(flatten)]
    pub rec: super::common::RecordingArgs,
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
    /// Write the rig with its joint stiffnesses and damping ratios updated
    /// to the measured modes to this TOML file.
    #[arg(long, value_name = "F.toml")]
    pub write_rig: Option<std::path::PathBuf>,
    /// How the modes are estimated: `free-decay`, `output-only` (a motion
    /// driven by hand or by motors, a random excitation) or `auto` (free
    /// decay unless its fit says the record is not one), as `modal
    /// --method`. The choice and its reason are printed and in
    /// `report.json` (`estimator`, `estimator_reason`).
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
}

impl AnalyzeArgs {
    pub fn options(&self) -> anyhow::Result<AnalyzeOptions> {
        self.rec.validate()?;
        if let (Some(a), Some(b)) = (self.from_s, self.to_s) {
            if b <= a {
                anyhow::bail!("--to-s ({b}) must be after --from-s ({a})");
            }
        }
        Ok(AnalyzeOptions {
            input: self.rec.input.clone(),
            rig: self.rec.rig.clone(),
            out_dir: self.rec.out.clone(),
            debug_frames: self.rec.debug_frames.clone(),
            debug_every: self.rec.debug_every,
            threads: self.rec.threads.unwrap_or(0),
            fps_override: self.rec.fps,
            timestamps: self.rec.timestamps.clone(),
            from_s: self.from_s,
            to_s: self.to_s,
            modes: self.modes,
            posture_deg: self.posture_deg.clone(),
            write_rig: self.write_rig.clone(),
            estimator: self.method.into(),
        })
    }
}

/// A short human summary of a report on standard output
/// ([`modecap::report::table::summary_text`]), its warnings on standard
/// error.
pub fn print_summary(r: &Report) {
    print!("{}", modecap::report::table::summary_text(r));
    eprint!("{}", modecap::output::warnings_text(&r.warnings));
}

pub fn run(a: AnalyzeArgs) -> anyhow::Result<i32> {
    let opts = a.options()?;
    let progress = TermProgress::new("analyze", a.rec.quiet);
    let out = analyze(&opts, &progress)?;
    print_summary(&out.report);
    print!(
        "{}",
        modecap::output::report::written_text(&out.report_html, opts.write_rig.as_deref())
    );
    Ok(0)
}
