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
use modecap::output::detections::{write_detect_json, write_detections, TargetSummary};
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
    let el = started.elapsed().as_secs_f64();
    if !a.rec.quiet {
        eprintln!(
            "detect: {} frames read, {} detected, {} skipped, {} targets in {:.1} s ({:.1} frames/s, {threads} threads) -> {}",
            stats.frames_read,
            stats.frames_detected,
            stats.frames_skipped,
            summary.detections,
            el,
            stats.frames_read as f64 / el.max(1e-9),
            a.rec.out.display()
        );
        if let Some(m) = stats.timing.measured_fps {
            eprintln!(
                "detect: timing: nominal {} frames/s, measured {m:.3} frames/s, {} dropped, {} duplicated, {} non-monotonic",
                stats.timing.nominal_fps.map(|f| format!("{f:.3}")).unwrap_or("?".into()),
                stats.timing.dropped_frames,
                stats.timing.duplicates,
                stats.timing.non_monotonic
            );
        }
        for n in &stats.notes {
            eprintln!("detect: note: {n}");
        }
    }
    Ok(if stats.frames_detected == 0 { 1 } else { 0 })
}
