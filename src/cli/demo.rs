//! `modecap demo [--out DIR]`: make a digital-twin recording of the thesis
//! arm and analyse it, for people trying the tool.

use super::progress::TermProgress;
use clap::Args;
use modecap::analyze::{analyze, AnalyzeOptions};
use modecap::output::demo as demo_text;
use modecap::rig::Rig;
use modecap::synth::{generate, SynthSpec};
use std::path::PathBuf;

const THESIS_RIG: &str = include_str!("../../calibration/thesis-2link.toml");

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Where to put the recording and the analysis.
    #[arg(long, default_value = "modecap-demo")]
    pub out: PathBuf,
    /// Seconds to record.
    #[arg(long, default_value_t = 20.0)]
    pub duration_s: f64,
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: DemoArgs) -> anyhow::Result<i32> {
    std::fs::create_dir_all(&a.out)?;
    let rig_path = a.out.join("thesis-2link.toml");
    modecap::files::atomic::write_atomic(&rig_path, THESIS_RIG.as_bytes())?;
    let rig = Rig::load(&rig_path)?;
    let q2 = modecap::model::decouple::two_link_decoupling_q2(rig.arm()?)
        .ok_or_else(|| anyhow::anyhow!("the thesis arm has no decoupling posture"))?;
    let mut spec = SynthSpec::new(vec![0.0, q2], vec![0.05, 0.03], a.duration_s, 29.0);
    spec.noise_grey = 2.0;
    spec.blur_px = 0.8;
    spec.gradient = 0.2;
    spec.distractors = 3;
    spec.drop_fraction = 0.01;
    spec.seed = 7;
    let rec = a.out.join("recording");
    eprint!("{}", demo_text::recording_text(a.duration_s, q2, &rec));
    generate(&rig, &spec, &rec, &|_, _| {})?;
    let opts = AnalyzeOptions {
        input: rec.join("frames"),
        rig: rig_path,
        out_dir: a.out.join("analysis"),
        debug_frames: Some(a.out.join("analysis").join("debug")),
        debug_every: 50,
        ..AnalyzeOptions::default()
    };
    let out = analyze(&opts, &TermProgress::new("analyze", a.quiet))?;
    super::analyze::print_summary(&out.report);
    let truth = rec.join(modecap::files::names::TRUTH_JSON);
    print!("{}", demo_text::demo_paths_text(&truth, &out.report_html));
    Ok(0)
}
