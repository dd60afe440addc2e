//! `modecap detect INPUT --rig FILE --out DIR`: targets per frame.
//!
//! Writes `DIR/detections.csv` (one row per accepted target per frame),
//! `DIR/frames.csv` (one row per frame read: detected or skipped, with the
//! counts) and `DIR/detect.json` (source, timing report, skipped frames and
//! why, how far the targets are from the expected size and shape). All three
//! are written atomically; none holds the thread count or wall time, so the
//! output is the same with any `--threads`.

use anyhow::Context;
use clap::Args;
use modecap::detect::Detector;
use modecap::output::detections::{
    detect_text, write_detect_json, write_detections, TargetSummary,
};
use modecap::pipeline::{run_detection, DebugFrames, PipelineOptions};
use modecap::rig::Rig;
use modecap::source;

#[derive(Debug, Args)]
pub struct DetectArgs {
    #[command(flatten)]
    pub rec: super::common::RecordingArgs,
}

pub fn run(a: DetectArgs) -> anyhow::Result<i32> {
    let rig = Rig::load(&a.rec.rig)?;
    a.rec.validate()?;
    let detector = Detector::from_rig(&rig)?;
    let opts = a.rec.source_options(&rig);
    let mut src = source::open(&a.rec.input, &opts)?;
    let threads = a.rec.threads();
    let popts = PipelineOptions {
        threads,
        debug: a.rec.debug_frames.as_ref().map(|d| DebugFrames {
            dir: d.clone(),
            every: a.rec.debug_every,
        }),
    };
    if let Some(d) = &a.rec.debug_frames {
        std::fs::create_dir_all(d).with_context(|| format!("{}", d.display()))?;
    }
    std::fs::create_dir_all(&a.rec.out).with_context(|| format!("{}", a.rec.out.display()))?;
    let bar = super::progress::TermProgress::new("detect", a.rec.quiet);
    let started = std::time::Instant::now();
    let mut summary = TargetSummary::new(
        detector.config.filter.count,
        detector.config.filter.expected_diameter_px,
    );
    let stats = write_detections(&a.rec.out, &mut summary, |sink| {
        run_detection(src.as_mut(), &detector, &popts, &bar, sink)
    })?;
    write_detect_json(
        &a.rec.out,
        &a.rec.input,
        &a.rec.rig,
        &detector.config,
        &stats,
        &summary,
    )?;
    if !a.rec.quiet {
        eprint!(
            "{}",
            detect_text(
                &stats,
                &summary,
                started.elapsed().as_secs_f64(),
                threads,
                &a.rec.out
            )
        );
    }
    Ok(if stats.frames_detected == 0 { 1 } else { 0 })
}
