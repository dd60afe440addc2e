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
use modecap::detect::{Detector, Reason};
use modecap::pipeline::{run_detection, DebugFrames, FrameOutcome, PipelineOptions};
use modecap::rig::Rig;
use modecap::source;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct DetectArgs {
    #[command(flatten)]
    pub rec: super::common::RecordingArgs,
}

#[derive(Serialize, Default)]
struct TargetSummary {
    expected_per_frame: Option<usize>,
    expected_diameter_px: Option<f64>,
    detections: u64,
    frames_with_expected_count: u64,
    frames_with_fewer: u64,
    frames_with_more: u64,
    /// Largest |diameter / expected - 1| over all accepted targets.
    max_size_error: Option<f64>,
    min_circularity: Option<f64>,
    moment_fallbacks: u64,
    rejected_by_reason: BTreeMap<String, u64>,
}

#[derive(Serialize)]
struct Report<'a> {
    input: &'a PathBuf,
    rig: &'a PathBuf,
    detector: &'a modecap::detect::DetectorConfig,
    #[serde(flatten)]
    stats: &'a modecap::pipeline::RunStats,
    targets: TargetSummary,
}

fn io_err(e: modecap::Error) -> std::io::Error {
    std::io::Error::other(e)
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
    let mut summary = TargetSummary {
        expected_per_frame: detector.config.filter.count,
        expected_diameter_px: detector.config.filter.expected_diameter_px,
        ..TargetSummary::default()
    };
    let mut stats = None;
    let det_path = a.rec.out.join("detections.csv");
    let frames_path = a.rec.out.join("frames.csv");
    modecap::io::write_atomic_with(&det_path, |dw| {
        modecap::io::write_atomic_with(&frames_path, |fw| {
            writeln!(
                dw,
                "frame,time_s,target,x_px,y_px,area_px,diameter_px,circularity,contrast"
            )?;
            writeln!(
                fw,
                "frame,time_s,status,targets,rejected,max_size_error,reason"
            )?;
            let mut io_error: Option<std::io::Error> = None;
            let mut sink = |o: FrameOutcome| -> modecap::Result<()> {
                let r = (|| -> std::io::Result<()> {
                    match o {
                        FrameOutcome::Detected(d) => {
                            for (k, t) in d.targets.iter().enumerate() {
                                writeln!(
                                    dw,
                                    "{},{:.6},{k},{:.4},{:.4},{},{:.3},{:.4},{:.1}",
                                    d.frame,
                                    d.time_s,
                                    t.x_px,
                                    t.y_px,
                                    t.area_px,
                                    t.diameter_px,
                                    t.circularity,
                                    t.contrast
                                )?;
                            }
                            writeln!(
                                fw,
                                "{},{:.6},ok,{},{},{},",
                                d.frame,
                                d.time_s,
                                d.targets.len(),
                                d.rejected.len(),
                                d.summary
                                    .max_size_error
                                    .map(|e| format!("{e:.4}"))
                                    .unwrap_or_default()
                            )?;
                            summary.detections += d.targets.len() as u64;
                            if let Some(n) = summary.expected_per_frame {
                                match d.targets.len().cmp(&n) {
                                    std::cmp::Ordering::Equal => {
                                        summary.frames_with_expected_count += 1
                                    }
                                    std::cmp::Ordering::Less => summary.frames_with_fewer += 1,
                                    std::cmp::Ordering::Greater => summary.frames_with_more += 1,
                                }
                            }
                            if let Some(e) = d.summary.max_size_error {
                                summary.max_size_error =
                                    Some(summary.max_size_error.map_or(e, |m: f64| m.max(e)));
                            }
                            if let Some(c) = d.summary.min_circularity {
                                summary.min_circularity =
                                    Some(summary.min_circularity.map_or(c, |m: f64| m.min(c)));
                            }
                            summary.moment_fallbacks += d.summary.moment_fallbacks as u64;
                            for j in &d.rejected {
                                *summary
                                    .rejected_by_reason
                                    .entry(j.reason.as_str().to_string())
                                    .or_default() += 1;
                            }
                        }
                        FrameOutcome::Skipped(s) => {
                            let reason = s.reason.replace([',', '\n', '"'], " ");
                            writeln!(
                                fw,
                                "{},,skipped,,,,{}",
                                s.frame.map(|f| f.to_string()).unwrap_or_default(),
                                reason
                            )?;
                        }
                    }
                    Ok(())
                })();
                if let Err(e) = r {
                    let msg = e.to_string();
                    io_error = Some(e);
                    return Err(modecap::Error::invalid(format!(
                        "writing the output: {msg}"
                    )));
                }
                Ok(())
            };
            let r = run_detection(src.as_mut(), &detector, &popts, &bar, &mut sink);
            if let Some(e) = io_error {
                return Err(e);
            }
            stats = Some(r.map_err(io_err)?);
            Ok(())
        })
        .map_err(io_err)
    })?;
    let stats = stats.context("the run produced no statistics")?;
    let _ = Reason::Surplus;
    let report = Report {
        input: &a.rec.input,
        rig: &a.rec.rig,
        detector: &detector.config,
        stats: &stats,
        targets: summary,
    };
    let json = serde_json::to_string_pretty(&report)?;
    modecap::io::write_atomic(&a.rec.out.join("detect.json"), json.as_bytes())?;
    let el = started.elapsed().as_secs_f64();
    if !a.rec.quiet {
        eprintln!(
            "detect: {} frames read, {} detected, {} skipped, {} targets in {:.1} s ({:.1} frames/s, {threads} threads) -> {}",
            stats.frames_read,
            stats.frames_detected,
            stats.frames_skipped,
            report.targets.detections,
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
