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
use modecap::camera::{CameraModel, LensModel};
use modecap::detect::label::Rect;
use modecap::detect::Detector;
use modecap::kinematics::angles::{
    angles_from_tracks, chain_px_from_tracks, link_length_check, write_angles_csv, PostureReport,
};
use modecap::pipeline::{run_detection, FrameOutcome, PipelineOptions};
use modecap::progress::Silent;
use modecap::rig::Rig;
use modecap::source::{self, SourceOptions};
use modecap::track::{debug::draw_tracks, write_tracks_csv, Tracker, TrackerConfig, Tracks};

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
    if let Some(s) = a.max_step_px {
        if !(s.is_finite() && s > 0.0) {
            anyhow::bail!("--max-step-px: must be a positive number, got {s}");
        }
    }
    let lens = match rig.camera.as_ref().and_then(|c| c.distortion_file.as_ref()) {
        Some(p) => Some(LensModel::load(rig.resolve(p))?),
        None => None,
    };
    let detector = Detector::from_rig(&rig)?;
    let opts = a.rec.source_options(&rig);
    let mut cfg = TrackerConfig::from_rig(&rig);
    cfg.gate_px = a.max_step_px;
    cfg.memory_frames = a.memory_frames;
    let mut tracker = Tracker::new(cfg);
    let started = std::time::Instant::now();
    let mut src = source::open(&a.rec.input, &opts)?;
    let mut skipped = 0u64;
    if a.windows {
        let radius = detector.config.filter.expected_diameter_px.unwrap_or(20.0);
        while let Some(p) = src.next_pending() {
            let frame = match p.resolve() {
                Ok(f) => f,
                Err(modecap::Error::Frame { .. }) => {
                    skipped += 1;
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let det = match tracker.search_windows(frame.frame) {
                Some(w) => {
                    let rects: Vec<Rect> = w
                        .iter()
                        .map(|s| {
                            let r = s.radius_px + radius;
                            Rect {
                                x0: (s.x_px - r).max(0.0) as u32,
                                y0: (s.y_px - r).max(0.0) as u32,
                                x1: (s.x_px + r + 1.0).max(0.0) as u32,
                                y1: (s.y_px + r + 1.0).max(0.0) as u32,
                            }
                        })
                        .collect();
                    detector.detect_in_windows(&frame, &rects)
                }
                None => detector.detect_frame(&frame),
            };
            tracker.push(&det)?;
        }
    } else {
        let threads = a.rec.threads();
        let popts = PipelineOptions {
            threads,
            debug: None,
        };
        let mut sink = |o: FrameOutcome| -> modecap::Result<()> {
            match o {
                FrameOutcome::Detected(d) => tracker.push(&d).map(|_| ()),
                FrameOutcome::Skipped(_) => {
                    skipped += 1;
                    Ok(())
                }
            }
        };
        run_detection(src.as_mut(), &detector, &popts, &Silent, &mut sink)?;
    }
    let tracks = tracker.finish()?;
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

    // calibration: origin = [camera] origin_px, else the base pivot (arm)
    let chain_px = chain_px_from_tracks(&tracks, lens.as_ref());
    let with_arm = rig
        .arm
        .as_ref()
        .is_some_and(|arm| arm.links.len() + 1 == tracks.target_count());
    let base_px = if with_arm {
        mean_point(chain_px.iter().map(|c| c[0]))
    } else {
        [0.0, 0.0]
    };
    let camera = rig
        .camera
        .as_ref()
        .and_then(|c| CameraModel::from_rig(c, base_px));
    write_tracks_csv(
        &a.rec.out.join("tracks.csv"),
        &tracks,
        camera.as_ref(),
        lens.as_ref(),
    )?;
    let mut summary = format!(
        "track: {} frames ({} skipped), {} targets; points measured {}, interpolated {}, missing {}",
        tracks.frame_count(),
        skipped,
        tracks.target_count(),
        tracks.flag_counts().measured,
        tracks.flag_counts().bridged,
        tracks.flag_counts().missing
    );
    if with_arm {
        // angles need no scale: without one, pixels serve as world units
        let rotation = rig
            .camera
            .as_ref()
            .map_or(0.0, |c| c.rotation_deg.to_radians());
        let cam = camera.unwrap_or_else(|| CameraModel::unscaled(rotation, base_px));
        let angles = angles_from_tracks(&tracks, &cam, lens.as_ref())?;
        let lengths = link_length_check(&tracks.frames, &chain_px, 1.0);
        write_angles_csv(&a.rec.out.join("angles.csv"), &angles)?;
        let report = PostureReport::new(&angles, &lengths);
        report.write_json(&a.rec.out.join("posture.json"))?;
        summary.push_str(&format!(
            "; posture {:?} deg; link length spread {:?} px; {} frames with a link-length jump",
            report
                .posture_deg
                .iter()
                .map(|q| (q * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>(),
            report
                .link_length_spread_px
                .iter()
                .map(|s| (s * 10000.0).round() / 10000.0)
                .collect::<Vec<_>>(),
            report.link_length_jump_frames.len()
        ));
    }
    if let Some(dir) = &a.rec.debug_frames {
        let n = write_debug_frames(&a, &opts, &tracks, dir, with_arm, &detector)?;
        summary.push_str(&format!("; {n} debug frames"));
    }
    if !a.rec.quiet {
        eprintln!(
            "{summary} ({:.1} s) -> {}",
            started.elapsed().as_secs_f64(),
            a.rec.out.display()
        );
    }
    Ok(0)
}

fn mean_point(it: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    let (mut s, mut n) = ([0.0, 0.0], 0.0);
    for p in it.filter(|p| p[0].is_finite() && p[1].is_finite()) {
        s[0] += p[0];
        s[1] += p[1];
        n += 1.0;
    }
    if n > 0.0 {
        [s[0] / n, s[1] / n]
    } else {
        [0.0, 0.0]
    }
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
        let path = dir.join(format!("track_{:06}.png", frame.frame));
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .with_context(|| format!("{}: cannot encode", path.display()))?;
        modecap::io::write_atomic(&path, &bytes)?;
        written += 1;
    }
    Ok(written)
}
