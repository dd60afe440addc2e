//! `detect`'s outputs: `detections.csv` (one row per accepted target per
//! frame), `frames.csv` (one row per frame read: detected or skipped, with
//! the counts) and `detect.json` (source, timing, skipped frames and why,
//! how far the targets are from the expected size and shape). None holds
//! the thread count or wall time, so they are the same with any `--threads`.

use super::json::write_json;
use super::OutputError;
use crate::detect::{DetectorConfig, FrameDetections};
use crate::error::{Error, Result};
use crate::files::atomic::write_atomic_with;
use crate::files::names::{DETECTIONS_CSV, DETECT_JSON, FRAMES_CSV};
use crate::pipeline::{FrameOutcome, RunStats, SkippedFrame};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

/// The target statistics of `detect.json`, accumulated frame by frame.
#[derive(Debug, Clone, Serialize, Default)]
pub struct TargetSummary {
    /// Targets expected per frame (`[targets] count`), if given.
    pub expected_per_frame: Option<usize>,
    /// The expected diameter (px), if known.
    pub expected_diameter_px: Option<f64>,
    /// Targets accepted, over all frames.
    pub detections: u64,
    /// Frames with exactly the expected count (0 without one).
    pub frames_with_expected_count: u64,
    /// Frames with fewer targets than expected.
    pub frames_with_fewer: u64,
    /// Frames with more targets than expected.
    pub frames_with_more: u64,
    /// Largest |diameter / expected - 1| over all accepted targets.
    pub max_size_error: Option<f64>,
    /// Smallest circularity over all accepted targets.
    pub min_circularity: Option<f64>,
    /// Accepted targets whose centre comes from the blob moments (the
    /// disk fit failed).
    pub moment_fallbacks: u64,
    /// Blobs rejected, counted by reason (`too_small`, `not_round`, ...).
    pub rejected_by_reason: BTreeMap<String, u64>,
}

impl TargetSummary {
    /// An empty summary for a detector expecting `count` targets of
    /// `diameter_px`.
    pub fn new(count: Option<usize>, diameter_px: Option<f64>) -> Self {
        TargetSummary {
            expected_per_frame: count,
            expected_diameter_px: diameter_px,
            ..TargetSummary::default()
        }
    }

    /// Add one frame's detections (the sink of [`write_detections`] does;
    /// so can a caller that keeps the detections in memory).
    pub fn add(&mut self, d: &FrameDetections) {
        self.detections += d.targets.len() as u64;
        if let Some(n) = self.expected_per_frame {
            match d.targets.len().cmp(&n) {
                std::cmp::Ordering::Equal => self.frames_with_expected_count += 1,
                std::cmp::Ordering::Less => self.frames_with_fewer += 1,
                std::cmp::Ordering::Greater => self.frames_with_more += 1,
            }
        }
        if let Some(e) = d.summary.max_size_error {
            self.max_size_error = Some(self.max_size_error.map_or(e, |m: f64| m.max(e)));
        }
        if let Some(c) = d.summary.min_circularity {
            self.min_circularity = Some(self.min_circularity.map_or(c, |m: f64| m.min(c)));
        }
        self.moment_fallbacks += d.summary.moment_fallbacks as u64;
        for j in &d.rejected {
            *self
                .rejected_by_reason
                .entry(j.reason.as_str().to_string())
                .or_default() += 1;
        }
    }
}

fn write_detected(
    dw: &mut impl Write,
    fw: &mut impl Write,
    d: &FrameDetections,
) -> std::io::Result<()> {
    for (k, t) in d.targets.iter().enumerate() {
        writeln!(
            dw,
            "{},{:.6},{k},{:.4},{:.4},{},{:.3},{:.4},{:.1}",
            d.frame, d.time_s, t.x_px, t.y_px, t.area_px, t.diameter_px, t.circularity, t.contrast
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
    )
}

fn write_skipped(fw: &mut impl Write, s: &SkippedFrame) -> std::io::Result<()> {
    let reason = s.reason.to_string().replace([',', '\n', '"'], " ");
    writeln!(
        fw,
        "{},,skipped,,,,{}",
        s.frame.map(|f| f.to_string()).unwrap_or_default(),
        reason
    )
}

/// Stream the outcomes of a detection run into `out_dir/detections.csv`
/// and `out_dir/frames.csv` (both atomic: neither appears unless the run
/// finishes) and add them up in `summary`. `run` is handed the sink that
/// writes each outcome and returns the run's statistics.
pub fn write_detections<F>(out_dir: &Path, summary: &mut TargetSummary, run: F) -> Result<RunStats>
where
    F: FnOnce(&mut dyn FnMut(FrameOutcome) -> Result<()>) -> Result<RunStats>,
{
    let io_err = |e: Error| std::io::Error::other(e);
    let mut stats = None;
    write_atomic_with(&out_dir.join(DETECTIONS_CSV), |dw| {
        write_atomic_with(&out_dir.join(FRAMES_CSV), |fw| {
            writeln!(
                dw,
                "frame,time_s,target,x_px,y_px,area_px,diameter_px,circularity,contrast"
            )?;
            writeln!(
                fw,
                "frame,time_s,status,targets,rejected,max_size_error,reason"
            )?;
            let mut io_error: Option<std::io::Error> = None;
            let mut sink = |o: FrameOutcome| -> Result<()> {
                let r = match &o {
                    FrameOutcome::Detected(d) => {
                        summary.add(d);
                        write_detected(dw, fw, d)
                    }
                    FrameOutcome::Skipped(s) => write_skipped(fw, s),
                };
                if let Err(e) = r {
                    let msg = e.to_string();
                    io_error = Some(e);
                    return Err(OutputError::Write(msg).into());
                }
                Ok(())
            };
            let r = run(&mut sink);
            if let Some(e) = io_error {
                return Err(e);
            }
            stats = Some(r.map_err(io_err)?);
            Ok(())
        })
        .map_err(io_err)
    })?;
    stats.ok_or_else(|| OutputError::NoStatistics.into())
}

#[derive(Serialize)]
struct DetectJson<'a> {
    input: &'a Path,
    rig: &'a Path,
    detector: &'a DetectorConfig,
    #[serde(flatten)]
    stats: &'a RunStats,
    targets: &'a TargetSummary,
}

/// Write `out_dir/detect.json` atomically.
pub fn write_detect_json(
    out_dir: &Path,
    input: &Path,
    rig: &Path,
    detector: &DetectorConfig,
    stats: &RunStats,
    targets: &TargetSummary,
) -> Result<()> {
    let doc = DetectJson {
        input,
        rig,
        detector,
        stats,
        targets,
    };
    write_json(&out_dir.join(DETECT_JSON), &doc, false)
}

/// What `modecap detect` says on standard error when done: the frames read,
/// detected and skipped, the targets, the rate over `elapsed_s` with
/// `threads`, the output directory `out`; the timing when it was measured;
/// the source's notes. One line each.
pub fn detect_text(
    stats: &RunStats,
    summary: &TargetSummary,
    elapsed_s: f64,
    threads: usize,
    out: &Path,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "detect: {} frames read, {} detected, {} skipped, {} targets in {:.1} s ({:.1} frames/s, {threads} threads) -> {}",
        stats.frames_read,
        stats.frames_detected,
        stats.frames_skipped,
        summary.detections,
        elapsed_s,
        stats.frames_read as f64 / elapsed_s.max(1e-9),
        out.display()
    );
    if let Some(m) = stats.timing.measured_fps {
        let _ = writeln!(
            s,
            "detect: timing: nominal {} frames/s, measured {m:.3} frames/s, {} dropped, {} duplicated, {} non-monotonic",
            stats.timing.nominal_fps.map(|f| format!("{f:.3}")).unwrap_or("?".into()),
            stats.timing.dropped_frames,
            stats.timing.duplicates,
            stats.timing.non_monotonic
        );
    }
    for n in &stats.notes {
        let _ = writeln!(s, "detect: note: {n}");
    }
    s
}
