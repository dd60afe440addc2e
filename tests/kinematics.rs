//! Joint angles (issue 5): the law of cosines, angles from tracks of the
//! model's forward kinematics, the link-length check, angles.csv and
//! posture.json, and the digital twin end to end (render, detect, track,
//! angles).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::read_truth_angles;
use common::tracking::{assert_no_swap, det, detect_and_track, Scenario};
use modecap::camera::CameraModel;
use modecap::detect::FrameDetections;
use modecap::kinematics::angles::{
    angles_from_tracks, chain_angles_rad, interior_angle_rad, link_length_check, relative_angle_rad,
};
use modecap::model::inertia::joint_positions;
use modecap::track::{FlagCounts, PointFlag};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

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

#[test]
fn angles_csv_and_posture_json_have_the_documented_columns() {
    use modecap::output::angles::{write_angles as write_angles_csv, write_posture, PostureReport};
    let sc = Scenario::new();
    let frames = sc.frames_tip_hidden_at_start();
    // frame 0 has only 3 of the 4 targets: the tracker waits for frame 1
    let tracks = modecap::track::track_all(sc.config(), &frames).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let ja = angles_from_tracks(&tracks, &sc.cam, None).unwrap();
    let pa = dir.path().join("angles.csv");
    write_angles_csv(&pa, &ja).unwrap();
    let text = std::fs::read_to_string(&pa).unwrap();
    assert!(text
        .starts_with("frame,time_s,q1_rad,q2_rad,q3_rad,flag\n0,0.000000,,,,missing\n1,0.034483,"));
    let chain = modecap::kinematics::angles::chain_px_from_tracks(&tracks, None);
    let lengths = link_length_check(&tracks.frames, &chain, 1.0);
    let pj = dir.path().join("posture.json");
    write_posture(&pj, &PostureReport::new(&ja, &lengths)).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&pj).unwrap()).unwrap();
    assert_eq!(v["posture_deg"].as_array().unwrap().len(), 3);
    assert_eq!(v["link_length_spread_px"].as_array().unwrap().len(), 3);
    assert!((v["posture_deg"][1].as_f64().unwrap() - ja.posture_deg[1]).abs() < 1e-9);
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
    let truth_px = common::read_truth_px(&dir.path().join("truth.csv"));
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
