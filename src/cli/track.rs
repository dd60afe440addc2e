//! `modecap track INPUT --rig FILE --out DIR [--debug-frames DIR]`: named
//! trajectories and, with an `[arm]`, joint angles.
//!
//! Detection runs on the streaming pipeline (full frames, in parallel, in
//! frame order) and feeds the [`Tracker`]; `--windows` instead detects only
//! in windows around the tracker's predictions once the targets are locked
//! (sequential; the full frame whenever a target is lost).
//!
//! Writes, atomically: `DIR/tracks.csv` (`frame,time_s,target,x_px,y_px`
//! [`,x_m,y_m` when the rig gives a scale]`,flag`), and with an `[arm]`
//! `DIR/angles.csv` (`frame,time_s,q1_rad,...,flag`) and `DIR/posture.json`
//! (`posture_deg`, `link_length_spread_px`, ...). World coordinates and
//! angles use the undistorted centroids when `[camera] distortion_file` is
//! given; the world origin is `[camera] origin_px`, else the base pivot
//! (with an arm) or pixel (0, 0).

use anyhow::Context;
use clap::Args;
use modecap::detect::Detector;
use modecap::files::names::{track_debug_frame, ANGLES_CSV, POSTURE_JSON, TRACKS_CSV};
use modecap::files::png::write_png;
use modecap::measure::{measure, MeasureOptions};
use modecap::output::angles::{write_angles, write_posture, PostureReport};
use modecap::output::tracks::{track_text, write_tracks};
use modecap::output::warnings_text;
use modecap::progress::Silent;
use modecap::rig::Rig;
use modecap::source::{self, SourceOptions};
use modecap::track::{identity_frame::draw_tracks, Tracks};

#[derive(Debug, Args)]
pub struct TrackArgs {
    #[command(flatten)]
    pub rec: super::common::RecordingArgs,
    /// Detect only around the predictions once the targets are locked.
    #[arg(long)]
    pub windows: bool,
    /// Largest step of a target between frames, px (default: 0.45 x the
    /// smallest distance between two targets in the first frame).
    #[arg(long)]
    pub max_step_px: Option<f64>,
    /// Frames a target may be missing and still be interpolated.
    #[arg(long, default_value_t = 60)]
    pub memory_frames: u64,
}

pub fn run(a: TrackArgs) -> anyhow::Result<i32> {
    let rig = Rig::load(&a.rec.rig)?;
    a.rec.validate()?;
    let opts = measure_options(&a)?;
    let started = std::time::Instant::now();
    let m = measure(&rig, &opts, &Silent)?;
    let tracks = &m.tracks;
    if tracks.target_count() == 0 {
        anyhow::bail!(
            "{}: no frame had the {} targets expected; check [targets] and the detector with `modecap detect`",
            a.rec.input.display(),
            rig.expected_target_count()
                .map(|n| n.to_string())
                .unwrap_or_else(|| "(any)".into())
        );
    }
    std::fs::create_dir_all(&a.rec.out).with_context(|| format!("{}", a.rec.out.display()))?;
    write_tracks(
        &a.rec.out.join(TRACKS_CSV),
        tracks,
        m.camera.as_ref(),
        m.lens.as_ref(),
    )?;
    let posture = match &m.arm {
        Some(arm) => {
            write_angles(&a.rec.out.join(ANGLES_CSV), &arm.angles)?;
            let report = PostureReport::new(&arm.angles, &arm.lengths);
            write_posture(&a.rec.out.join(POSTURE_JSON), &report)?;
            Some(report)
        }
        None => None,
    };
    let debug_frames = match &a.rec.debug_frames {
        Some(dir) => {
            let detector = Detector::from_rig(&rig)?;
            let opts = a.rec.source_options(&rig);
            Some(write_debug_frames(
                &a,
                &opts,
                tracks,
                dir,
                m.arm.is_some(),
                &detector,
            )?)
        }
        None => None,
    };
    if !a.rec.quiet {
        eprint!(
            "{}",
            track_text(
                tracks,
                m.stats.frames_skipped,
                posture.as_ref(),
                debug_frames,
                m.camera.as_ref().and_then(|c| c.plane_fit()),
                started.elapsed().as_secs_f64(),
                &a.rec.out
            )
        );
    }
    eprint!("{}", warnings_text(&m.warnings));
    Ok(0)
}

/// The measurement's options from the arguments (`--max-step-px` checked).
fn measure_options(a: &TrackArgs) -> anyhow::Result<MeasureOptions> {
    if let Some(s) = a.max_step_px {
        if !(s.is_finite() && s > 0.0) {
            anyhow::bail!("--max-step-px: must be a positive number, got {s}");
        }
    }
    Ok(MeasureOptions {
        input: a.rec.input.clone(),
        threads: a.rec.threads(),
        fps_override: a.rec.fps,
        timestamps: a.rec.timestamps.clone(),
        debug_frames: None,
        windows: a.windows,
        gate_px: a.max_step_px,
        memory_frames: Some(a.memory_frames),
    })
}

/// Read the input again and draw the final identities on every N-th frame.
fn write_debug_frames(
    a: &TrackArgs,
    opts: &SourceOptions,
    tracks: &Tracks,
    dir: &std::path::Path,
    chain: bool,
    detector: &Detector,
) -> anyhow::Result<u64> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let index: std::collections::HashMap<u64, usize> = tracks
        .frames
        .iter()
        .enumerate()
        .map(|(k, f)| (*f, k))
        .collect();
    let radius = detector
        .config
        .filter
        .expected_diameter_px
        .map_or(10.0, |d| d / 2.0 + 3.0);
    let mut src = source::open(&a.rec.input, opts)?;
    let mut written = 0u64;
    let mut seen = 0u64;
    while let Some(p) = src.next_pending() {
        let Ok(frame) = p.resolve() else { continue };
        let Some(&k) = index.get(&frame.frame) else {
            continue;
        };
        seen += 1;
        if (seen - 1) % a.rec.debug_every != 0 {
            continue;
        }
        let points: Vec<_> = tracks.points.iter().map(|t| t[k]).collect();
        let img = draw_tracks(&frame.image, &points, radius, chain);
        write_png(&track_debug_frame(dir, frame.frame), &img)?;
        written += 1;
    }
    Ok(written)
}
