//! Tracking, calibration and joint angles (issue 5), on synthetic detections
//! made from the model's forward kinematics, and on the real 28-dot
//! building-frame sequence when `../shared/real/` is present.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::camera::{CameraModel, LensModel};
use modecap::detect::{Detection, FrameDetections};
use modecap::kinematics::angles::{
    angles_from_tracks, chain_angles_rad, interior_angle_rad, link_length_check, relative_angle_rad,
};
use modecap::model::inertia::joint_positions;
use modecap::model::Arm;
use modecap::track::{FlagCounts, PointFlag, Tracker, TrackerConfig, Tracks};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::collections::HashSet;
use std::f64::consts::PI;

/// Detect in every frame of an image directory (2 threads) and track with
/// the rig's settings; `also` sees each outcome first.
fn detect_and_track(
    frames: &std::path::Path,
    rig: &modecap::rig::Rig,
    fps: f64,
    also: &mut dyn FnMut(&modecap::pipeline::FrameOutcome),
) -> Tracks {
    use modecap::pipeline::{run_detection, FrameOutcome, PipelineOptions};
    let detector = modecap::detect::Detector::from_rig(rig).unwrap();
    let mut src = modecap::source::open(
        frames,
        &modecap::source::SourceOptions {
            fps_default: Some(fps),
            ..Default::default()
        },
    )
    .unwrap();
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

fn det(p: [f64; 2]) -> Detection {
    Detection {
        x_px: p[0],
        y_px: p[1],
        area_px: 450.0,
        diameter_px: 24.0,
        circularity: 0.98,
        contrast: 120.0,
    }
}

/// A 3-link thesis arm vibrating about a posture, filmed at 900 px/m
/// (links 249 px), the camera turned by 0.3 rad.
struct Scenario {
    arm: Arm,
    cam: CameraModel,
    posture_rad: [f64; 3],
    fps: f64,
}

impl Scenario {
    fn new() -> Self {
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
    fn angles(&self, f: u64) -> [f64; 3] {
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
    fn image_points(&self, f: u64) -> Vec<[f64; 2]> {
        joint_positions(&self.arm, &self.angles(f))
            .into_iter()
            .map(|w| self.cam.world_to_image(w))
            .collect()
    }

    fn config(&self) -> TrackerConfig {
        TrackerConfig {
            count: Some(4),
            link_lengths_m: Some(self.arm.links.iter().map(|l| l.length_m).collect()),
            scale_px_per_m: Some(self.cam.scale_px_per_m),
            ..TrackerConfig::default()
        }
    }
}

/// Every measured point of every track is the truth of its own target
/// (within `tol_px`): no identity swap, no spurious pickup.
fn assert_no_swap(tracks: &Tracks, truth: impl Fn(u64) -> Vec<[f64; 2]>, tol_px: f64) {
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

#[test]
fn identities_hold_through_occlusions_dropped_frames_lost_targets_and_clutter() {
    let sc = Scenario::new();
    let mut rng = StdRng::seed_from_u64(5);
    let noise = Normal::new(0.0, 0.03).unwrap();
    let dropped: HashSet<u64> = [40, 41, 97, 150, 151, 152].into_iter().collect();
    let mut tracker = Tracker::new(sc.config());
    let mut fed = 0;
    for f in 0..300u64 {
        if dropped.contains(&f) {
            continue; // never delivered: the frame number jumps
        }
        let truth = sc.image_points(f);
        let mut targets: Vec<Detection> = truth
            .iter()
            .enumerate()
            .filter(|(i, _)| {
                // the tip hidden for 12 frames, joint 2 briefly lost twice
                !((*i == 3 && (60..72).contains(&f)) || (*i == 2 && (f == 120 || f == 200)))
            })
            .map(|(_, p)| det([p[0] + noise.sample(&mut rng), p[1] + noise.sample(&mut rng)]))
            .collect();
        // clutter: a still, perfectly round blob in a corner (rounder than
        // the targets: only the chain's link lengths tell it apart) and
        // random blobs out of reach
        targets.push(Detection {
            circularity: 1.0,
            ..det([1200.0, 60.0])
        });
        for _ in 0..rng.gen_range(0..3) {
            targets.push(Detection {
                circularity: 0.6,
                ..det([rng.gen_range(1000.0..1280.0), rng.gen_range(600.0..960.0)])
            });
        }
        // frame 230 is corrupt: nothing detected
        if f == 230 {
            targets.clear();
        }
        targets.shuffle(&mut rng);
        let row = tracker
            .push(&FrameDetections {
                frame: f,
                time_s: f as f64 / sc.fps,
                targets,
                rejected: Vec::new(),
                summary: Default::default(),
            })
            .unwrap();
        // clutter in frame 0: the targets are chosen after 10 frames
        assert_eq!(row.len(), if f < 9 { 0 } else { 4 });
        if f == 65 {
            assert_eq!(row[3].flag, PointFlag::Predicted);
        }
        fed += 1;
    }
    let tracks = tracker.finish().unwrap();
    assert_eq!(tracks.frame_count(), fed);
    assert_eq!(tracks.target_count(), 4);
    // chain order: identity 0 is the (still) base pivot, then joints, tip
    assert_no_swap(&tracks, |f| sc.image_points(f), 0.2);
    // the gaps are bridged by interpolation, nothing is left missing
    let FlagCounts {
        measured,
        bridged: interpolated,
        missing,
    } = tracks.flag_counts();
    assert_eq!(missing, 0);
    assert_eq!(interpolated, 12 + 2 + 4);
    assert_eq!(measured, 4 * fed - interpolated);
    // the hidden tip is interpolated linearly between frames 59 and 72 (the
    // tip really moves 36 px off that line meanwhile: 0.4 s of a 1.6 Hz mode)
    let k65 = tracks.frames.iter().position(|&f| f == 65).unwrap();
    let p = tracks.points[3][k65];
    assert_eq!(p.flag, PointFlag::Interpolated);
    let (a, b) = (sc.image_points(59)[3], sc.image_points(72)[3]);
    let t = 6.0 / 13.0;
    let lin = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
    assert!((p.x_px - lin[0]).hypot(p.y_px - lin[1]) < 0.2);
}

#[test]
fn order_override_and_reading_order_without_an_arm() {
    let sc = Scenario::new();
    // first frame, by hand: the tip at y = 221, joints 1 and 2 at y = 470 and
    // 465 (one row: within a target diameter, 24 px, so left to right), the
    // base at y = 700
    let first = sc.image_points(0);
    assert!((first[1][1] - first[2][1]).abs() < 24.0 && first[1][0] < first[2][0]);
    let reading = [3, 1, 2, 0];
    let frames: Vec<FrameDetections> = (0..60u64)
        .map(|f| {
            let mut targets: Vec<Detection> = sc.image_points(f).into_iter().map(det).collect();
            targets.reverse();
            FrameDetections {
                frame: f,
                time_s: f as f64 / sc.fps,
                targets,
                rejected: Vec::new(),
                summary: Default::default(),
            }
        })
        .collect();
    // no arm: identities in first-frame reading order
    let cfg = TrackerConfig {
        count: Some(4),
        ..TrackerConfig::default()
    };
    let tracks = modecap::track::track_all(cfg, &frames).unwrap();
    assert_no_swap(
        &tracks,
        |f| {
            let p = sc.image_points(f);
            reading.iter().map(|&i| p[i]).collect()
        },
        1e-9,
    );
    // an explicit order: identity i = reading-order target order[i]
    let order = vec![2, 0, 3, 1];
    let cfg = TrackerConfig {
        count: Some(4),
        order: Some(order.clone()),
        ..sc.config()
    };
    let tracks = modecap::track::track_all(cfg, &frames).unwrap();
    assert_no_swap(
        &tracks,
        |f| {
            let p = sc.image_points(f);
            order.iter().map(|&k| p[reading[k]]).collect()
        },
        1e-9,
    );
}

#[test]
fn a_grid_of_28_dots_survives_a_passing_hand_and_a_stopwatch() {
    // 4 x 7 dots 90 px apart, swaying together (a building frame), storeys
    // moving more; a "hand" hides a moving block of dots for 30 frames
    let pos = |f: u64| -> Vec<[f64; 2]> {
        let t = f as f64 / 22.67;
        let mut v = Vec::new();
        for r in 0..7 {
            for c in 0..4 {
                let sway = (7 - r) as f64 * 2.5 * (2.0 * PI * 1.7 * t).sin();
                v.push([
                    200.0 + 90.0 * c as f64 + sway,
                    100.0 + 90.0 * r as f64 + 0.2 * sway,
                ]);
            }
        }
        v
    };
    let mut rng = StdRng::seed_from_u64(28);
    let noise = Normal::new(0.0, 0.1).unwrap();
    let mut tracker = Tracker::new(TrackerConfig {
        count: Some(28),
        ..TrackerConfig::default()
    });
    for f in 0..200u64 {
        let hand = |p: &[f64; 2]| {
            (100..130).contains(&f) && p[1] > 300.0 + 4.0 * (f - 100) as f64 && p[0] < 400.0
        };
        let mut targets: Vec<Detection> = pos(f)
            .iter()
            .filter(|p| !hand(p))
            .map(|p| det([p[0] + noise.sample(&mut rng), p[1] + noise.sample(&mut rng)]))
            .collect();
        // a stopwatch: less round blobs, present from the first frame
        for d in 0..4 {
            targets.push(Detection {
                circularity: 0.4,
                ..det([700.0 + 15.0 * d as f64, 50.0])
            });
        }
        targets.shuffle(&mut rng);
        tracker
            .push(&FrameDetections {
                frame: f + 1,
                time_s: f as f64 / 22.67,
                targets,
                rejected: Vec::new(),
                summary: Default::default(),
            })
            .unwrap();
    }
    let tracks = tracker.finish().unwrap();
    assert_eq!(tracks.target_count(), 28);
    assert_no_swap(&tracks, |f| pos(f - 1), 1.0);
    assert!(tracks.flag_counts().bridged > 50, "the hand hid some dots");
}

#[test]
fn law_of_cosines_sign_in_all_four_quadrants() {
    // link 1 from (-1, 0) to the joint at (0, 0) points along +x; link 2
    // turned by each angle below: quadrants I, II, III, IV
    for deg in [30.0, 120.0, -150.0, -60.0, 179.0, -179.0, 1e-3] {
        let a = f64::to_radians(deg);
        let next = [2.0 * a.cos(), 2.0 * a.sin()];
        let got = relative_angle_rad([-1.0, 0.0], [0.0, 0.0], next);
        assert!(
            (got - a).abs() < 1e-9,
            "{deg} deg: got {}",
            got.to_degrees()
        );
        // the unsigned interior angle is the supplement
        let interior = interior_angle_rad([-1.0, 0.0], [0.0, 0.0], next);
        assert!((interior - (PI - a.abs())).abs() < 1e-9);
    }
    // hand-made triangles, one per quadrant of the second link's direction,
    // first link not along an axis
    let cases = [
        ([0.0f64, 0.0f64], [3.0f64, 4.0f64], [3.0f64, 9.0f64]), // +x+y then +y: turns left
        ([0.0, 0.0], [3.0, 4.0], [8.0, 4.0]),                   // then +x: turns right
        ([0.0, 0.0], [-3.0, 4.0], [-3.0, -1.0]),                // then -y: turns left
        ([0.0, 0.0], [-3.0, -4.0], [-8.0, -4.0]),               // then -x: turns right
    ];
    let want_sign = [1.0, -1.0, 1.0, -1.0];
    for ((p, j, n), s) in cases.into_iter().zip(want_sign) {
        let got = relative_angle_rad(p, j, n);
        let u = [j[0] - p[0], j[1] - p[1]];
        let v = [n[0] - j[0], n[1] - j[1]];
        let atan2 = (u[0] * v[1] - u[1] * v[0]).atan2(u[0] * v[0] + u[1] * v[1]);
        assert!(
            (got - atan2).abs() < 1e-12 && got.signum() == s,
            "{p:?} {j:?} {n:?}: {got}"
        );
    }
    // random triangles against atan2
    let mut rng = StdRng::seed_from_u64(4);
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        let mut pt =
            || -> [f64; 2] { [rng.gen_range(-500.0..500.0), rng.gen_range(-500.0..500.0)] };
        let (p, j, n) = (pt(), pt(), pt());
        let u = [j[0] - p[0], j[1] - p[1]];
        let v = [n[0] - j[0], n[1] - j[1]];
        let atan2 = (u[0] * v[1] - u[1] * v[0]).atan2(u[0] * v[0] + u[1] * v[1]);
        let d = (relative_angle_rad(p, j, n) - atan2).abs();
        worst = worst.max(d.min(2.0 * PI - d));
    }
    // acos loses precision near 0 and pi: sqrt(eps) ~ 1.5e-8 at worst
    assert!(worst < 1e-7, "worst disagreement with atan2 {worst} rad");
}

#[test]
fn calibration_round_trip_with_two_point_scale_and_lens() {
    let camera = modecap::rig::Camera {
        scale_points_px: Some([[100.0, 100.0], [100.0 + 480.0, 100.0 + 360.0]]),
        scale_distance_m: Some(0.6),
        rotation_deg: -12.0,
        ..Default::default()
    };
    let cam = CameraModel::from_rig(&camera, [640.0, 480.0]).unwrap();
    assert!((cam.scale_px_per_m - 1000.0).abs() < 1e-12);
    let lens = LensModel {
        k1: -0.2,
        k2: 0.05,
        p1: 0.0008,
        p2: -0.0004,
        ..LensModel::ideal([1280, 960], 1000.0)
    };
    for w in [[0.0, 0.0], [0.3, 0.2], [-0.5, 0.4], [0.6, -0.45]] {
        let observed = lens.distort_px(cam.world_to_image(w));
        let back = cam.image_to_world(lens.undistort_px(observed));
        assert!(
            (back[0] - w[0]).abs() < 1e-10 && (back[1] - w[1]).abs() < 1e-10,
            "{w:?} -> {back:?}"
        );
    }
}

fn angle_rms_errors(sc: &Scenario, noise_px: f64, seed: u64) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let n = Normal::new(0.0, noise_px.max(1e-300)).unwrap();
    let frames: Vec<FrameDetections> = (0..290u64)
        .map(|f| FrameDetections {
            frame: f,
            time_s: f as f64 / sc.fps,
            targets: sc
                .image_points(f)
                .into_iter()
                .map(|p| {
                    if noise_px > 0.0 {
                        det([p[0] + n.sample(&mut rng), p[1] + n.sample(&mut rng)])
                    } else {
                        det(p)
                    }
                })
                .collect(),
            rejected: Vec::new(),
            summary: Default::default(),
        })
        .collect();
    let tracks = modecap::track::track_all(sc.config(), &frames).unwrap();
    let base = tracks.points[0][0];
    let cam = CameraModel {
        origin_px: [base.x_px, base.y_px],
        ..sc.cam
    };
    let ja = angles_from_tracks(&tracks, &cam, None).unwrap();
    // Q + q(t) must be the true angles; Q the mean of the truth
    (0..3)
        .map(|j| {
            let truth: Vec<f64> = tracks.frames.iter().map(|&f| sc.angles(f)[j]).collect();
            let mean = truth.iter().sum::<f64>() / truth.len() as f64;
            assert!((ja.posture_deg[j] - mean.to_degrees()).abs() < 1e-3 + 50.0 * noise_px);
            let se: f64 = ja.q_rad[j]
                .iter()
                .zip(&truth)
                .map(|(q, t)| (q + ja.posture_deg[j].to_radians() - t).powi(2))
                .sum();
            (se / truth.len() as f64).sqrt()
        })
        .collect()
}

#[test]
fn joint_angles_are_exact_on_exact_data_and_within_budget_with_noise() {
    let sc = Scenario::new();
    let exact = angle_rms_errors(&sc, 0.0, 1);
    for (j, e) in exact.iter().enumerate() {
        // only rounding and acos conditioning: far below anything measurable
        assert!(*e < 1e-10, "joint {}: RMS {e} rad on exact data", j + 1);
    }
    // 0.01 px centroid noise on 249 px links: about sqrt(2..6) x 0.01 / 249
    let noisy = angle_rms_errors(&sc, 0.01, 2);
    println!("joint-angle RMS error with 0.01 px centroid noise: {noisy:?} rad");
    for (j, e) in noisy.iter().enumerate() {
        assert!(*e < 2e-4 && *e > 1e-5, "joint {}: RMS {e} rad", j + 1);
    }
    // the chain angles of the true points agree with the model's angles
    let p = joint_positions(&sc.arm, &sc.angles(7));
    let a = chain_angles_rad(&p);
    for (x, y) in a.iter().zip(sc.angles(7)) {
        assert!((x - y).abs() < 1e-12);
    }
}

#[test]
fn link_length_spread_is_small_and_a_bad_centroid_is_flagged() {
    let sc = Scenario::new();
    let frames: Vec<u64> = (0..100).collect();
    let mut chain: Vec<Vec<[f64; 2]>> = frames.iter().map(|&f| sc.image_points(f)).collect();
    chain[42][2][0] += 4.0; // joint 2 mislocated by 4 px in frame 42
    let c = link_length_check(&frames, &chain, 1.0);
    assert_eq!(c.jump_frames, vec![42]);
    for (m, s) in c.mean_px.iter().zip(&c.spread_px) {
        assert!((m - 249.3).abs() < 0.1, "{m}");
        assert!(*s < 0.5, "{s}");
    }
}

/// Render views of a 10 x 7 checkerboard (9 x 6 inner corners, 25 mm
/// squares) through a pinhole camera with a known lens distortion, 3 x 3
/// supersampled.
#[cfg(feature = "opencv")]
fn render_checkerboards(lens: &LensModel) -> Vec<image::GrayImage> {
    let [w, h] = lens.image_size_px;
    let s = 0.025;
    // the ideal ray of every subsample of the observed (distorted) image
    let sub = [-1.0 / 3.0, 0.0, 1.0 / 3.0];
    let mut rays = Vec::with_capacity((w * h * 9) as usize);
    for v in 0..h {
        for u in 0..w {
            for dy in sub {
                for dx in sub {
                    let p = lens.undistort_px([u as f64 + dx, v as f64 + dy]);
                    rays.push([
                        (p[0] - lens.cx_px) / lens.fx_px,
                        (p[1] - lens.cy_px) / lens.fy_px,
                    ]);
                }
            }
        }
    }
    let views: [(f64, f64, f64, f64, f64); 10] = [
        (0.0, 0.0, 0.0, 0.0, 0.45),
        (25.0, 0.0, 0.10, 0.06, 0.45),
        (-25.0, 0.0, -0.10, -0.06, 0.45),
        (0.0, 25.0, -0.10, 0.07, 0.45),
        (0.0, -25.0, 0.10, -0.07, 0.45),
        (20.0, 20.0, 0.12, -0.07, 0.5),
        (-20.0, 15.0, -0.12, 0.07, 0.5),
        (15.0, -20.0, -0.11, -0.08, 0.5),
        (-15.0, -15.0, 0.11, 0.08, 0.5),
        (10.0, -5.0, 0.0, 0.0, 0.35),
    ];
    let centre = [4.0 * s, 2.5 * s];
    views
        .iter()
        .map(|&(rx, ry, cx, cy, cz)| {
            let (sa, ca) = rx.to_radians().sin_cos();
            let (sb, cb) = ry.to_radians().sin_cos();
            // R = Ry * Rx
            let r = [
                [cb, sb * sa, sb * ca],
                [0.0, ca, -sa],
                [-sb, cb * sa, cb * ca],
            ];
            let t = [
                cx - (r[0][0] * centre[0] + r[0][1] * centre[1]),
                cy - (r[1][0] * centre[0] + r[1][1] * centre[1]),
                cz - (r[2][0] * centre[0] + r[2][1] * centre[1]),
            ];
            // H = [r1 r2 t] maps the board plane to rays; invert it
            let m = [
                [r[0][0], r[0][1], t[0]],
                [r[1][0], r[1][1], t[1]],
                [r[2][0], r[2][1], t[2]],
            ];
            let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
            let inv = [
                [
                    (m[1][1] * m[2][2] - m[1][2] * m[2][1]) / det,
                    (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det,
                    (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det,
                ],
                [
                    (m[1][2] * m[2][0] - m[1][0] * m[2][2]) / det,
                    (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det,
                    (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det,
                ],
                [
                    (m[1][0] * m[2][1] - m[1][1] * m[2][0]) / det,
                    (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det,
                    (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det,
                ],
            ];
            let mut img = image::GrayImage::new(w, h);
            for (i, px) in img.pixels_mut().enumerate() {
                let mut acc: f64 = 0.0;
                for ray in &rays[9 * i..9 * i + 9] {
                    let q = [ray[0], ray[1], 1.0];
                    let bw = inv[2][0] * q[0] + inv[2][1] * q[1] + inv[2][2];
                    let bx = (inv[0][0] * q[0] + inv[0][1] * q[1] + inv[0][2]) / bw;
                    let by = (inv[1][0] * q[0] + inv[1][1] * q[1] + inv[1][2]) / bw;
                    let (i, j) = ((bx / s).floor(), (by / s).floor());
                    acc += if (-1.0..9.0).contains(&i) && (-1.0..6.0).contains(&j) {
                        if (i + j) as i64 % 2 == 0 {
                            30.0
                        } else {
                            225.0
                        }
                    } else if (-2.0..10.0).contains(&i) && (-2.0..7.0).contains(&j) {
                        225.0
                    } else {
                        150.0
                    };
                }
                px.0[0] = (acc / 9.0).round() as u8;
            }
            img
        })
        .collect()
}

#[cfg(feature = "opencv")]
#[test]
fn calibrate_recovers_a_known_lens_distortion_from_rendered_checkerboards() {
    let truth = LensModel {
        k1: -0.22,
        k2: 0.06,
        p1: 0.0005,
        p2: -0.0008,
        ..LensModel::ideal([480, 360], 420.0)
    };
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for (i, img) in render_checkerboards(&truth).iter().enumerate() {
        let p = dir.path().join(format!("board{i:02}.png"));
        img.save(&p).unwrap();
        paths.push(p);
    }
    // what `modecap calibrate IMAGES... --board 9x6 --square-mm 25 --out F`
    // does (the binary is not run here: the build directory is shared by
    // several worktrees, so target/debug/modecap may be another branch's)
    let images: Vec<image::GrayImage> = paths
        .iter()
        .map(|p| image::open(p).unwrap().to_luma8())
        .collect();
    let cal = modecap::camera::checkerboard::calibrate(&images, 9, 6, 0.025, false).unwrap();
    let out = dir.path().join("calibration").join("lens.toml");
    modecap::io::write_atomic(&out, cal.lens.to_toml_string().unwrap().as_bytes()).unwrap();
    let got = LensModel::load(&out).unwrap();
    assert_eq!(got, cal.lens);
    assert_eq!(got.images, Some(10), "the board is found in every view");
    // what the undistortion is for: centroids mapped to the ideal camera.
    // Compare the true and fitted undistortion over the image (corners included)
    // (the views cover the image but its outer 5 %)

    let mut pairs = Vec::new();
    for i in 0..=8 {
        for j in 0..=6 {
            let p = [24.0 + i as f64 * 431.0 / 8.0, 18.0 + j as f64 * 323.0 / 6.0];
            let a = truth.undistort_px(p);
            let b = got.undistort_px(p);
            pairs.push((a, b));
        }
    }
    // The ideal image is defined up to the fitted intrinsics, and a shift of
    // the principal point trades against the tangential terms and the board
    // poses (without tangential distortion cx comes out within 0.1 px). What
    // matters downstream is the shape: world coordinates are a similarity of
    // the undistorted pixels. So fit the similarity and take the worst residual.
    let worst = similarity_residual_px(&pairs);
    let raw: Vec<([f64; 2], [f64; 2])> = pairs
        .iter()
        .map(|(a, _)| (*a, truth.distort_px(*a)))
        .collect();
    let uncorrected = similarity_residual_px(&raw);
    println!("fitted {got:?}; worst undistortion error after a similarity {worst:.4} px (uncorrected {uncorrected:.2} px)");
    // measured: RMS 0.119 px, worst 0.44 px, uncorrected 13 px; the corner
    // finder on 3 x 3 supersampled 8-bit renderings limits the accuracy
    assert!(got.rms_reprojection_px.unwrap() < 0.15);
    assert!(uncorrected > 5.0);
    assert!(
        (got.fx_px / truth.fx_px - 1.0).abs() < 0.01,
        "fx {}",
        got.fx_px
    );
    assert!((got.k1 - truth.k1).abs() < 0.02, "k1 {}", got.k1);
    assert!(worst < 0.6, "worst {worst} px");
}

/// Worst residual (px) of the least-squares similarity a = z b + c (complex).
#[cfg(feature = "opencv")]
fn similarity_residual_px(pairs: &[([f64; 2], [f64; 2])]) -> f64 {
    let n = pairs.len() as f64;
    let (ma, mb) = pairs.iter().fold(([0.0; 2], [0.0; 2]), |(ma, mb), (a, b)| {
        (
            [ma[0] + a[0] / n, ma[1] + a[1] / n],
            [mb[0] + b[0] / n, mb[1] + b[1] / n],
        )
    });
    let (mut num_re, mut num_im, mut den) = (0.0, 0.0, 0.0);
    for (a, b) in pairs {
        let (ax, ay, bx, by) = (a[0] - ma[0], a[1] - ma[1], b[0] - mb[0], b[1] - mb[1]);
        num_re += ax * bx + ay * by;
        num_im += ay * bx - ax * by;
        den += bx * bx + by * by;
    }
    let (zr, zi) = (num_re / den, num_im / den);
    pairs
        .iter()
        .map(|(a, b)| {
            let (bx, by) = (b[0] - mb[0], b[1] - mb[1]);
            let fit = [ma[0] + zr * bx - zi * by, ma[1] + zi * bx + zr * by];
            (fit[0] - a[0]).hypot(fit[1] - a[1])
        })
        .fold(0.0, f64::max)
}

#[test]
fn output_files_have_the_documented_columns() {
    use modecap::kinematics::angles::{write_angles_csv, PostureReport};
    let sc = Scenario::new();
    let frames: Vec<FrameDetections> = (0..30u64)
        .map(|f| FrameDetections {
            frame: f,
            time_s: f as f64 / sc.fps,
            // the tip is never seen in frame 0: its first point is missing
            targets: sc
                .image_points(f)
                .into_iter()
                .enumerate()
                .filter(|(i, _)| !(f == 0 && *i == 3))
                .map(|(_, p)| det(p))
                .collect(),
            rejected: Vec::new(),
            summary: Default::default(),
        })
        .collect();
    // frame 0 has only 3 of the 4 targets: the tracker waits for frame 1
    let tracks = modecap::track::track_all(sc.config(), &frames).unwrap();
    assert_eq!(tracks.frames.len(), 30);
    assert!(tracks
        .points
        .iter()
        .all(|t| t[0].flag == PointFlag::Missing));
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tracks.csv");
    modecap::track::write_tracks_csv(&p, &tracks, Some(&sc.cam), None).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("frame,time_s,target,x_px,y_px,x_m,y_m,flag")
    );
    assert_eq!(lines.next(), Some("0,0.000000,0,,,,,missing"));
    let row: Vec<&str> = lines.nth(6).unwrap().split(',').collect(); // frame 1, target 3
    assert_eq!(row[0], "1");
    assert_eq!(row[2], "3");
    assert_eq!(row[7], "measured");
    let w = joint_positions(&sc.arm, &sc.angles(1))[3];
    assert!((row[5].parse::<f64>().unwrap() - w[0]).abs() < 1e-8);
    assert!((row[6].parse::<f64>().unwrap() - w[1]).abs() < 1e-8);
    assert_eq!(text.lines().count(), 1 + 30 * 4);

    let ja = angles_from_tracks(&tracks, &sc.cam, None).unwrap();
    let pa = dir.path().join("angles.csv");
    write_angles_csv(&pa, &ja).unwrap();
    let text = std::fs::read_to_string(&pa).unwrap();
    assert!(text
        .starts_with("frame,time_s,q1_rad,q2_rad,q3_rad,flag\n0,0.000000,,,,missing\n1,0.034483,"));
    let chain = modecap::kinematics::angles::chain_px_from_tracks(&tracks, None);
    let lengths = link_length_check(&tracks.frames, &chain, 1.0);
    let pj = dir.path().join("posture.json");
    PostureReport::new(&ja, &lengths).write_json(&pj).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&pj).unwrap()).unwrap();
    assert_eq!(v["posture_deg"].as_array().unwrap().len(), 3);
    assert_eq!(v["link_length_spread_px"].as_array().unwrap().len(), 3);
    assert!((v["posture_deg"][1].as_f64().unwrap() - ja.posture_deg[1]).abs() < 1e-9);
}

/// Read `truth_angles.csv`: frame -> q (rad).
fn read_truth_angles(path: &std::path::Path) -> std::collections::HashMap<u64, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (
                v[0].parse().unwrap(),
                v[2..].iter().map(|x| x.parse().unwrap()).collect(),
            )
        })
        .collect()
}

#[test]
fn digital_twin_joint_angles_within_2e_4_rad_through_drops_distractors_and_a_hand() {
    use modecap::synth::{generate, SynthSpec};
    // the thesis 2-link arm at 900 px/m: links of 249 px
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calibration/thesis-2link.toml"
    ))
    .unwrap()
    .replace("pixels_per_meter = 1000.0", "pixels_per_meter = 900.0");
    let rig = modecap::rig::Rig::from_toml_str(&text, "thesis-2link-900.toml").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let posture = vec![20f64.to_radians(), 131.38f64.to_radians()];
    let mut spec = SynthSpec::new(posture.clone(), vec![0.05, 0.03], 1.2, 29.0);
    spec.width_px = 480;
    spec.height_px = 360;
    spec.noise_grey = 2.0;
    spec.blur_px = 0.7;
    spec.drop_fraction = 0.1;
    spec.distractors = 3;
    spec.occlusions = 2;
    spec.seed = 11;
    let summary = generate(&rig, &spec, dir.path(), &|_, _| {}).unwrap();
    assert!(!summary.dropped_frames.is_empty());
    let tracks = detect_and_track(&dir.path().join("frames"), &rig, 29.0, &mut |_| {});
    assert_eq!(tracks.frame_count(), summary.frames_written);
    let ja = angles_from_tracks(&tracks, &summary.camera, None).unwrap();
    let truth = read_truth_angles(&dir.path().join("truth_angles.csv"));
    // no identity swap: every measured point sits on its own target's truth
    let truth_px: std::collections::HashMap<(u64, usize), [f64; 2]> =
        std::fs::read_to_string(dir.path().join("truth.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let v: Vec<&str> = l.split(',').collect();
                (
                    (v[0].parse().unwrap(), v[2].parse().unwrap()),
                    [v[3].parse().unwrap(), v[4].parse().unwrap()],
                )
            })
            .collect();
    assert_no_swap(
        &tracks,
        |f| (0..3).map(|t| truth_px[&(f, t)]).collect(),
        0.5,
    );
    // the hand hid targets: those frames are interpolated, not measured
    let FlagCounts {
        bridged: interpolated,
        missing,
        ..
    } = tracks.flag_counts();
    assert!(
        interpolated >= 4 && missing == 0,
        "{:?}",
        tracks.flag_counts()
    );
    // angle error over the frames where all three targets were measured
    let all_measured: Vec<usize> = (0..tracks.frame_count())
        .filter(|&k| {
            tracks
                .points
                .iter()
                .all(|t| t[k].flag == PointFlag::Measured)
        })
        .collect();
    let mut rms = Vec::new();
    for j in 0..2 {
        let q_m = ja.posture_deg[j].to_radians();
        let se: f64 = all_measured
            .iter()
            .map(|&k| {
                let f = tracks.frames[k];
                (q_m + ja.q_rad[j][k] - posture[j] - truth[&f][j]).powi(2)
            })
            .sum();
        rms.push((se / all_measured.len() as f64).sqrt());
    }
    println!(
        "digital twin joint-angle RMS error: {rms:?} rad over {} frames ({interpolated} points interpolated)",
        all_measured.len()
    );
    // the target
    assert!(rms.iter().all(|e| *e < 2e-4), "{rms:?}");
}

/// The real 28-dot building-frame sequence (582 JPEGs of 1300 x 2046): a
/// hand shakes the frame so hard that the top storey moves up to 119 px
/// between frames, 80 % of the 149 px dot spacing. Every track must be
/// measured in every frame and never jump to a neighbour. The reference:
/// the storeys never overlap and the dots of a storey keep their left-right
/// order, so sorting each frame's detections into 4 rows of 7 (top to
/// bottom, left to right) names them independently of any tracking.
///
/// Runs in release builds only (`cargo test --release --test track real`):
/// unoptimised detection of 1.5 G pixels takes about 15 minutes.
#[test]
fn real_building_frame_28_tracks_hold_through_all_582_frames() {
    use modecap::pipeline::FrameOutcome;
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/real"))
        .join("building-frame");
    if !dir.is_dir() {
        println!("skipped: {} is not present", dir.display());
        return;
    }
    let rig = modecap::rig::Rig::from_toml_str(
        "[camera]\nfps = 22.67\n[targets]\ncount = 28\ndiameter_px = 20.0\n",
        "building-frame.toml",
    )
    .unwrap();
    let mut reference: Vec<Vec<[f64; 2]>> = Vec::new();
    let tracks = detect_and_track(&dir, &rig, 22.67, &mut |o| match o {
        FrameOutcome::Detected(d) => {
            let mut p: Vec<[f64; 2]> = d.targets.iter().map(|t| [t.x_px, t.y_px]).collect();
            p.sort_by(|a, b| a[1].total_cmp(&b[1]));
            for row in p.chunks_mut(7) {
                row.sort_by(|a, b| a[0].total_cmp(&b[0]));
            }
            reference.push(p);
        }
        FrameOutcome::Skipped(s) => panic!("skipped {s:?}"),
    });
    assert_eq!(tracks.frame_count(), 582);
    assert_eq!(tracks.target_count(), 28);
    assert_eq!(
        tracks.flag_counts(),
        FlagCounts {
            measured: 582 * 28,
            bridged: 0,
            missing: 0
        },
        "every dot measured in every frame"
    );
    let mut max_step: f64 = 0.0;
    for (k, want) in reference.iter().enumerate() {
        assert_eq!(want.len(), 28, "frame index {k}");
        let p = tracks.positions_px(k);
        for (id, (a, b)) in p.iter().zip(want).enumerate() {
            assert!(
                (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9,
                "frame {}: track {id} jumped",
                tracks.frames[k]
            );
        }
        if k > 0 {
            let q = tracks.positions_px(k - 1);
            for (a, b) in p.iter().zip(&q) {
                max_step = max_step.max((a[0] - b[0]).hypot(a[1] - b[1]));
            }
        }
    }
    println!("building frame: 28 tracks x 582 frames, largest step {max_step:.1} px");
    assert!(max_step > 100.0, "the sequence is as violent as described");
}
