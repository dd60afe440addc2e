//! The tracking and kinematics tests' shared fixtures: a 3-link thesis arm
//! filmed by a known camera ([`Scenario`]), detections made from it, the
//! no-identity-swap check and detect-then-track on an image directory.
#![allow(dead_code)]

use modecap::camera::CameraModel;
use modecap::detect::{Detection, FrameDetections};
use modecap::model::inertia::joint_positions;
use modecap::model::Arm;
use modecap::track::{PointFlag, Tracker, TrackerConfig, Tracks};
use std::f64::consts::PI;

/// Detect in every frame of an image directory (2 threads) and track with
/// the rig's settings; `also` sees each outcome first.
pub fn detect_and_track(
    frames: &std::path::Path,
    rig: &modecap::rig::Rig,
    fps: f64,
    also: &mut dyn FnMut(&modecap::pipeline::FrameOutcome),
) -> Tracks {
    let opts = modecap::source::SourceOptions {
        fps_default: Some(fps),
        ..Default::default()
    };
    detect_and_track_with(frames, &opts, rig, also)
}

/// [`detect_and_track`] on any input (a sequence, a video) opened with
/// `opts`.
pub fn detect_and_track_with(
    input: &std::path::Path,
    opts: &modecap::source::SourceOptions,
    rig: &modecap::rig::Rig,
    also: &mut dyn FnMut(&modecap::pipeline::FrameOutcome),
) -> Tracks {
    use modecap::pipeline::{run_detection, FrameOutcome, PipelineOptions};
    let detector = modecap::detect::Detector::from_rig(rig).unwrap();
    let mut src = modecap::source::open(input, opts).unwrap();
    let mut tracker = Tracker::new(TrackerConfig::from_rig(rig));
    run_detection(
        src.as_mut(),
        &detector,
        &PipelineOptions {
            threads: 2,
            debug: None,
        },
        &modecap::progress::Silent,
        &mut |o| {
            also(&o);
            match o {
                FrameOutcome::Detected(d) => tracker.push(&d).map(|_| ()),
                FrameOutcome::Skipped(_) => Ok(()),
            }
        },
    )
    .unwrap();
    tracker.finish().unwrap()
}

pub fn det(p: [f64; 2]) -> Detection {
    Detection {
        x_px: p[0],
        y_px: p[1],
        area_px: 450.0,
        diameter_px: 24.0,
        circularity: 0.98,
        contrast: 120.0,
        color: None,
    }
}

/// A 3-link thesis arm vibrating about a posture, filmed at 900 px/m
/// (links 249 px), the camera turned by 0.3 rad.
pub struct Scenario {
    pub arm: Arm,
    pub cam: CameraModel,
    pub posture_rad: [f64; 3],
    pub fps: f64,
}

impl Scenario {
    pub fn new() -> Self {
        Scenario {
            arm: Arm::uniform(3, Arm::thesis_link()),
            cam: CameraModel {
                scale_px_per_m: 900.0,
                rotation_rad: 0.3,
                origin_px: [400.0, 700.0],
            },
            posture_rad: [50f64.to_radians(), -70f64.to_radians(), 100f64.to_radians()],
            fps: 29.0,
        }
    }

    /// Joint angles at frame f: posture + a few degrees of two modes.
    pub fn angles(&self, f: u64) -> [f64; 3] {
        let t = f as f64 / self.fps;
        let w1 = 2.0 * PI * 0.91;
        let w2 = 2.0 * PI * 1.59;
        let a = 4f64.to_radians();
        [
            self.posture_rad[0] + a * (w1 * t).sin(),
            self.posture_rad[1] + a * (w2 * t).cos() - 0.5 * a * (w1 * t).sin(),
            self.posture_rad[2] + 0.7 * a * (w2 * t + 0.3).sin(),
        ]
    }

    /// True image points (px) at frame f, base first.
    pub fn image_points(&self, f: u64) -> Vec<[f64; 2]> {
        joint_positions(&self.arm, &self.angles(f))
            .into_iter()
            .map(|w| self.cam.world_to_image(w))
            .collect()
    }

    pub fn config(&self) -> TrackerConfig {
        TrackerConfig {
            count: Some(4),
            link_lengths_m: Some(self.arm.links.iter().map(|l| l.length_m).collect()),
            scale_px_per_m: Some(self.cam.scale_px_per_m),
            ..TrackerConfig::default()
        }
    }

    /// 30 frames of exact detections in which the tip is not seen in frame
    /// 0 (its first point is missing).
    pub fn frames_tip_hidden_at_start(&self) -> Vec<FrameDetections> {
        (0..30u64)
            .map(|f| FrameDetections {
                frame: f,
                time_s: f as f64 / self.fps,
                // the tip is never seen in frame 0: its first point is missing
                targets: self
                    .image_points(f)
                    .into_iter()
                    .enumerate()
                    .filter(|(i, _)| !(f == 0 && *i == 3))
                    .map(|(_, p)| det(p))
                    .collect(),
                rejected: Vec::new(),
                summary: Default::default(),
            })
            .collect()
    }
}

/// Every measured point of every track is the truth of its own target
/// (within `tol_px`): no identity swap, no spurious pickup.
pub fn assert_no_swap(tracks: &Tracks, truth: impl Fn(u64) -> Vec<[f64; 2]>, tol_px: f64) {
    for (k, &f) in tracks.frames.iter().enumerate() {
        let t = truth(f);
        for (id, tr) in tracks.points.iter().enumerate() {
            let p = tr[k];
            if p.flag == PointFlag::Measured {
                let e = (p.x_px - t[id][0]).hypot(p.y_px - t[id][1]);
                assert!(
                    e < tol_px,
                    "frame {f}: target {id} is {e} px from its truth"
                );
            }
        }
    }
}
