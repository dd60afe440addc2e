//! `measure`: a recording in, the arm's measured motion out.
//!
//! source -> detect -> track (streaming, bounded memory) -> base pivot ->
//! camera (px -> m) -> joint angles. One function, [`measure`], shared by
//! `modecap track` and `modecap analyze`; it writes nothing (the
//! [`crate::output`] writers do) and returns a [`Measurement`]: the
//! trajectories, the camera that maps them, the joint angles when the rig
//! has an arm whose chain the targets make, the run's statistics and the
//! warnings so far.

use crate::camera::{plane_calibration, CameraModel, HomographyFit, LensModel, PlaneMap};
use crate::detect::label::Rect;
use crate::detect::Detector;
use crate::error::Result;
use crate::kinematics::angles::{
    angles_from_tracks, chain_px_from_tracks, link_length_check, JointAngles, LinkLengthCheck,
};
use crate::pipeline::{
    run_detection, run_windowed, DebugFrames, FrameOutcome, PipelineOptions, RunStats,
    WindowedConsumer,
};
use crate::progress::Progress;
use crate::rig::Rig;
use crate::source::{open, SourceOptions};
use crate::track::{Tracker, TrackerConfig, Tracks};
use crate::warning::Warning;
use std::path::PathBuf;

/// A plane calibration whose points are off its homography by more than
/// this (px) is reported ([`Warning::PlaneCalibrationResidual`]): a point
/// mistyped, or not on the plane.
pub(crate) const PLANE_RESIDUAL_WARNING_PX: f64 = 2.0;

/// What to measure and how.
#[derive(Debug, Clone, Default)]
pub struct MeasureOptions {
    /// The recording: a video file, an image directory or a glob.
    pub input: PathBuf,
    /// Worker threads for decoding and detection (0: all cores).
    pub threads: usize,
    /// Frame rate override (`--fps`): time = frame / fps.
    pub fps_override: Option<f64>,
    /// A `frame,time_s` CSV sidecar whose times win over the source's.
    pub timestamps: Option<PathBuf>,
    /// Detector debug frames (every N-th frame read) into a directory.
    pub debug_frames: Option<DebugFrames>,
    /// Detect only in windows around the tracker's predictions once the
    /// targets are locked (sequential; the full frame whenever a target is
    /// lost). Debug frames are not written in this mode.
    pub windows: bool,
    /// Tracker overrides (None: [`TrackerConfig::from_rig`]'s).
    pub gate_px: Option<f64>,
    /// Gaps of up to this many frames between two measurements are
    /// interpolated (None: the tracker's default, 60).
    pub memory_frames: Option<u64>,
}

/// The measured motion of one recording.
#[derive(Debug, Clone)]
pub struct Measurement {
    /// The targets' trajectories (image pixels, as recorded).
    pub tracks: Tracks,
    /// Frames read, detected and skipped; timing; the source's notes.
    pub stats: RunStats,
    /// `[camera] distortion_file`, loaded.
    pub lens: Option<LensModel>,
    /// Undistorted pixels to metres, when the rig gives a scale or a plane
    /// calibration. With a scale the origin is `[camera] origin_px`, else
    /// the base pivot (with an arm), else pixel (0, 0); with a plane
    /// calibration the world is the plane coordinates of its points.
    pub camera: Option<PlaneMap>,
    /// The arm's chain, when the rig has an arm and the targets make its
    /// chain (links + 1 targets); `None` for any other set of targets.
    pub arm: Option<ArmMeasurement>,
    /// In the order found: skipped frames, the source's notes, bridged
    /// points, link-length jumps, dropped frames, irregular timestamps.
    pub warnings: Vec<Warning>,
}

/// What the targets say about the rig's arm, when they make its chain.
#[derive(Debug, Clone)]
pub struct ArmMeasurement {
    /// The mean position of the base pivot target (undistorted px), when
    /// it was ever found.
    pub(crate) base_px: Option<[f64; 2]>,
    /// Joint angles (without a scale, pixels serve as world units: angles
    /// need none).
    pub angles: JointAngles,
    /// Each link's length over the frames.
    pub lengths: LinkLengthCheck,
}

/// The tracker, fed by the pipeline and asked where to look next.
struct Feed<'a> {
    tracker: &'a mut Tracker,
    /// Added to a window's gate radius, px.
    margin_px: f64,
    /// The first tracker error (later frames are not tracked).
    error: Option<crate::Error>,
    skipped: Vec<Warning>,
}

impl Feed<'_> {
    fn take(&mut self, o: FrameOutcome) {
        match o {
            FrameOutcome::Detected(d) => {
                if self.error.is_none() {
                    if let Err(e) = self.tracker.push(&d) {
                        self.error = Some(e);
                    }
                }
            }
            FrameOutcome::Skipped(s) => self.skipped.push(Warning::FrameSkipped {
                frame: s.frame,
                file: s.file,
                reason: s.reason,
            }),
        }
    }
}

impl WindowedConsumer for Feed<'_> {
    fn windows(&self, frame: u64) -> Option<Vec<Rect>> {
        let w = self.tracker.search_windows(frame)?;
        Some(
            w.iter()
                .map(|s| {
                    let r = s.radius_px + self.margin_px;
                    Rect {
                        x0: (s.x_px - r).max(0.0) as u32,
                        y0: (s.y_px - r).max(0.0) as u32,
                        x1: (s.x_px + r + 1.0).max(0.0) as u32,
                        y1: (s.y_px + r + 1.0).max(0.0) as u32,
                    }
                })
                .collect(),
        )
    }

    fn consume(&mut self, o: FrameOutcome) -> Result<()> {
        self.take(o);
        // a tracker error stops the windowed run at once (its windows
        // would come from a tracker that no longer follows)
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// The mean of the finite points.
fn mean_point(it: impl Iterator<Item = [f64; 2]>) -> Option<[f64; 2]> {
    let (mut s, mut n) = ([0.0, 0.0], 0.0);
    for p in it.filter(|p| p[0].is_finite() && p[1].is_finite()) {
        s[0] += p[0];
        s[1] += p[1];
        n += 1.0;
    }
    (n > 0.0).then(|| [s[0] / n, s[1] / n])
}

/// Hand the heap's free pages back to the system once the decoder is gone.
/// glibc keeps what the decoder's and the workers' threads freed in their
/// own arenas, where the analysis on the calling thread cannot reuse it:
/// measured on a 10-minute 1080p recording, the modal fit's 23 MB then
/// came on top of 37 MB held free, and the analysis, not the streaming,
/// set the peak (BENCHMARKS.md, issue 15). Elsewhere a no-op.
fn return_freed_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim takes no pointer; it only walks the allocator's
    // own free lists (thread-safe)
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Decode, detect and track every frame of `opts.input`.
fn detect_and_track(
    rig: &Rig,
    opts: &MeasureOptions,
    lens: Option<&LensModel>,
    plane: Option<&HomographyFit>,
    progress: &dyn Progress,
) -> Result<(Tracks, RunStats, Vec<Warning>)> {
    let detector = Detector::from_rig(rig)?;
    let mut cfg = TrackerConfig::from_rig(rig);
    if let Some(l) = lens {
        // the chain checks on the plane: through the lens, then the
        // calibration fitted on undistorted points
        cfg.lens = Some(l.clone());
        if let Some(f) = plane {
            cfg.plane = Some(f.homography);
        }
    }
    if opts.gate_px.is_some() {
        cfg.gate_px = opts.gate_px;
    }
    if let Some(m) = opts.memory_frames {
        cfg.memory_frames = m;
    }
    let mut tracker = Tracker::new(cfg);
    let mut source = open(
        &opts.input,
        &SourceOptions::for_rig(rig, opts.fps_override, opts.timestamps.clone()),
    )?;
    if let Some(n) = source.info().frames_hint {
        tracker.reserve_frames(n);
    }
    let mut feed = Feed {
        tracker: &mut tracker,
        margin_px: detector.config.filter.expected_diameter_px.unwrap_or(20.0),
        error: None,
        skipped: Vec::new(),
    };
    let stats = if opts.windows {
        run_windowed(source.as_mut(), &detector, progress, &mut feed)?
    } else {
        let threads = if opts.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            opts.threads
        };
        let pipeline = PipelineOptions {
            threads,
            debug: opts.debug_frames.clone(),
        };
        run_detection(source.as_mut(), &detector, &pipeline, progress, &mut |o| {
            feed.take(o);
            Ok(())
        })?
    };
    progress.finish();
    // the decoder's buffers go before the record is assembled
    drop(source);
    return_freed_heap();
    if let Some(e) = feed.error {
        return Err(e);
    }
    let mut warnings = feed.skipped;
    warnings.extend(stats.notes.iter().cloned());
    let (tracks, identity) = tracker.finish_with_report()?;
    warnings.extend(identity.warnings());
    Ok((tracks, stats, warnings))
}

/// Measure one recording: see the module documentation.
pub fn measure(rig: &Rig, opts: &MeasureOptions, progress: &dyn Progress) -> Result<Measurement> {
    let lens = match rig.camera.as_ref().and_then(|c| c.distortion_file.as_ref()) {
        Some(p) => Some(LensModel::load(rig.resolve(p))?),
        None => None,
    };
    // the plane calibration of the run: the rig's own fit, or the one fit
    // through the lens
    let plane = plane_calibration(rig, lens.as_ref())?;
    let (tracks, stats, mut warnings) =
        detect_and_track(rig, opts, lens.as_ref(), plane.as_ref(), progress)?;
    let counts = tracks.flag_counts();
    if counts.bridged + counts.missing > 0 {
        warnings.push(Warning::PointsBridged {
            bridged: counts.bridged,
            missing: counts.missing,
            total: counts.total(),
        });
    }
    let with_arm = rig
        .arm
        .as_ref()
        .is_some_and(|arm| arm.links.len() + 1 == tracks.target_count());
    let base_px = if with_arm {
        base_pivot_px(&tracks, lens.as_ref())
    } else {
        None
    };
    let origin_px = base_px.unwrap_or([0.0, 0.0]);
    let camera = PlaneMap::from_rig(rig, plane, origin_px);
    if let Some(f) = camera.as_ref().and_then(|c| c.plane_fit()) {
        if f.max_px > PLANE_RESIDUAL_WARNING_PX {
            warnings.push(Warning::PlaneCalibrationResidual {
                points: f.points,
                rms_px: f.rms_px,
                max_px: f.max_px,
            });
        }
    }
    let arm = if with_arm {
        let arm = arm_chain(rig, &tracks, lens.as_ref(), camera.as_ref(), base_px)?;
        if let Some(&first_frame) = arm.lengths.jump_frames.first() {
            warnings.push(Warning::LinkLengthJumps {
                frames: arm.lengths.jump_frames.len(),
                first_frame,
            });
        }
        Some(arm)
    } else {
        None
    };
    let timing = &stats.timing;
    if timing.dropped_frames > 0 {
        warnings.push(Warning::DroppedFrames {
            count: timing.dropped_frames,
        });
    }
    if timing.duplicates > 0 || timing.non_monotonic > 0 {
        warnings.push(Warning::IrregularTimestamps {
            repeated: timing.duplicates,
            backwards: timing.non_monotonic,
        });
    }
    Ok(Measurement {
        tracks,
        stats,
        lens,
        camera,
        arm,
        warnings,
    })
}

/// The mean position of the base pivot target (identity 0, undistorted:
/// `chain_px_from_tracks`' first point), when it was ever found.
fn base_pivot_px(tracks: &Tracks, lens: Option<&LensModel>) -> Option<[f64; 2]> {
    let base = tracks.points.first().into_iter().flatten();
    mean_point(base.map(|p| match lens {
        Some(l) if p.x_px.is_finite() && p.y_px.is_finite() => l.undistort_px([p.x_px, p.y_px]),
        _ => [p.x_px, p.y_px],
    }))
}

/// The arm's joint angles and link lengths from targets that make its
/// chain, through the run's camera (or, without a scale, an unscaled one
/// about the base pivot).
fn arm_chain(
    rig: &Rig,
    tracks: &Tracks,
    lens: Option<&LensModel>,
    camera: Option<&PlaneMap>,
    base_px: Option<[f64; 2]>,
) -> Result<ArmMeasurement> {
    let rotation = rig
        .camera
        .as_ref()
        .map_or(0.0, |c| c.rotation_deg.to_radians());
    let origin_px = base_px.unwrap_or([0.0, 0.0]);
    let cam = camera
        .cloned()
        .unwrap_or_else(|| CameraModel::unscaled(rotation, origin_px).into());
    // link lengths on the plane: with a plane calibration the image
    // lengths change with the links' direction, so they are measured in
    // plane metres and given in pixels at the calibration's nominal scale
    let chain_px = chain_px_from_tracks(tracks, lens);
    let lengths = match (cam.plane_fit(), rig.camera.as_ref()) {
        (Some(_), Some(_)) => {
            let s = rig.nominal_scale_px_per_m().unwrap_or(1.0);
            let plane: Vec<Vec<[f64; 2]>> = chain_px
                .iter()
                .map(|f| {
                    f.iter()
                        .map(|p| {
                            let w = cam.image_to_world(*p);
                            [s * w[0], s * w[1]]
                        })
                        .collect()
                })
                .collect();
            link_length_check(&tracks.frames, &plane, 1.0)
        }
        _ => link_length_check(&tracks.frames, &chain_px, 1.0),
    };
    drop(chain_px);
    let angles = angles_from_tracks(tracks, &cam, lens)?;
    Ok(ArmMeasurement {
        base_px,
        angles,
        lengths,
    })
}
