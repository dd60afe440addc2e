//! `modecap model ...` as a user runs it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::run_modecap;

fn json(args: &[&str]) -> serde_json::Value {
    let out = run_modecap(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn modes_json_has_the_documented_shape() {
    let v = json(&[
        "model",
        "modes",
        "--rig",
        "calibration/thesis-2link.toml",
        "--posture-deg",
        "0,131.38",
        "--json",
    ]);
    assert_eq!(v["posture_deg"].as_array().unwrap().len(), 2);
    assert_eq!(v["mass_matrix"].as_array().unwrap().len(), 2);
    assert!(v["stiffness_matrix"].is_array() && v["damping_matrix"].is_array());
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    let f1 = modes[0]["natural_frequency_hz"].as_f64().unwrap();
    let f2 = modes[1]["natural_frequency_hz"].as_f64().unwrap();
    assert!(f1 < f2 && (f1 - 0.912).abs() < 1e-3);
    for key in [
        "natural_frequency_rad_s",
        "damped_frequency_hz",
        "pole_natural_frequency_hz",
        "damping_ratio",
        "shape",
    ] {
        assert!(!modes[0][key].is_null(), "{key}");
    }
    // the pole's |s| / 2 pi, its damped frequency and damping ratio belong
    // to one eigenvalue: f_d = |s| / 2 pi sqrt(1 - zeta^2)
    for m in modes {
        let pole = m["pole_natural_frequency_hz"].as_f64().unwrap();
        let zeta = m["damping_ratio"].as_f64().unwrap();
        let fd = m["damped_frequency_hz"].as_f64().unwrap();
        assert!(
            ((pole * (1.0 - zeta * zeta).sqrt() - fd) / fd).abs() < 1e-12,
            "{m}"
        );
    }
}

#[test]
fn negative_lists_work_with_and_without_equals() {
    let a = json(&[
        "model",
        "modes",
        "--rig",
        "calibration/thesis-2link.toml",
        "--posture-deg=-30,131.38",
        "--json",
    ]);
    let b = json(&[
        "model",
        "modes",
        "--rig",
        "calibration/thesis-2link.toml",
        "--posture-deg",
        "-30,131.38",
        "--json",
    ]);
    assert_eq!(a, b);
    assert_eq!(a["posture_deg"][0].as_f64().unwrap(), -30.0);
}

#[test]
fn sweep_writes_csv_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("sweep.csv");
    let out = run_modecap(&[
        "model",
        "sweep",
        "--rig",
        "calibration/thesis-2link.toml",
        "--joint",
        "2",
        "--from-deg",
        "0",
        "--to-deg",
        "180",
        "--step-deg",
        "1",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "angle_deg,f1_hz,f2_hz,coupling");
    assert_eq!(lines.count(), 181);
    let svg = std::fs::read_to_string(dir.path().join("sweep.svg")).unwrap();
    assert!(svg.starts_with("<svg"));
}

#[test]
fn decouple_json_settles_appendix_v() {
    let v = json(&[
        "model",
        "decouple",
        "--rig",
        "calibration/thesis-3link-flexible.toml",
        "--solve-length",
        "1",
        "--json",
    ]);
    let a1 = v["length_m"].as_f64().unwrap();
    assert!((a1 - 0.2461).abs() < 1e-3, "{a1}");
    assert!(v["max_offdiagonal"].as_f64().unwrap() < 1e-12);
    let v = json(&[
        "model",
        "decouple",
        "--rig",
        "calibration/thesis-2link.toml",
        "--json",
    ]);
    assert!(v["length_m"].is_null());
    let p = v["postures_deg"].as_array().unwrap();
    assert!(p
        .iter()
        .any(|q| (q[1].as_f64().unwrap() - 131.384).abs() < 1e-3));
}

/// `modecap model simulate` of the thesis 2-link arm at Q = (0, 131.38)
/// deg, 30 samples/s, written to `csv`; `motion` gives the initial angles,
/// the excitation and the duration.
fn simulate_thesis_arm(csv: &std::path::Path, motion: &[&str]) -> std::process::Output {
    let mut args = vec![
        "model",
        "simulate",
        "--rig",
        "calibration/thesis-2link.toml",
        "--posture-deg",
        "0,131.38",
        "--rate-hz",
        "30",
        "--out",
        csv.to_str().unwrap(),
    ];
    args.extend_from_slice(motion);
    run_modecap(&args)
}

#[test]
fn simulate_writes_the_documented_columns() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("sim.csv");
    let out = simulate_thesis_arm(
        &csv,
        &[
            "--initial-rad",
            "0.05,-0.02",
            "--torque",
            "1,0.001,0.9,1.5",
            "--duration-s",
            "3",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert_eq!(
        header,
        "time_s,q1_rad,q2_rad,q1_rad_s,q2_rad_s,tip_x_m,tip_y_m"
    );
    assert_eq!(text.lines().count(), 1 + 91);
    let row: Vec<f64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(row[0], 0.0);
    assert!((row[1] - 0.05).abs() < 1e-15 && (row[2] + 0.02).abs() < 1e-15);
}

#[test]
fn bad_rig_values_exit_nonzero_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calibration/thesis-2link.toml"
    ))
    .unwrap()
    .replacen("mass_kg = 0.129399", "mass_kg = -0.1", 1);
    std::fs::write(&rig, text).unwrap();
    let out = run_modecap(&[
        "model",
        "modes",
        "--rig",
        rig.to_str().unwrap(),
        "--posture-deg",
        "0,1",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("arm.link[1].mass_kg"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let out = run_modecap(&[
        "model",
        "modes",
        "--rig",
        "calibration/thesis-2link.toml",
        "--posture-deg",
        "0",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("posture-deg"));
    let out = run_modecap(&[
        "model",
        "modes",
        "--rig",
        "nowhere.toml",
        "--posture-deg",
        "0,1",
    ]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("nowhere.toml"));
}

/// `--random-torque` (simulate and synth share it): a random joint torque
/// keeps the arm moving from rest for the whole record, the seed picks
/// the torque, and bad values are refused with what is wrong.
#[test]
fn random_torque_drives_the_arm_from_rest_and_bad_values_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sim = |name: &str, torque: &str| {
        let csv = dir.path().join(name);
        let out = simulate_thesis_arm(
            &csv,
            &[
                "--initial-rad",
                "0,0",
                "--random-torque",
                torque,
                "--duration-s",
                "20",
            ],
        );
        (out, csv)
    };
    let (out, a) = sim("a.csv", "1,0.0005,20,3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let q1: Vec<f64> = common::csv_rows(&a).iter().map(|r| r[1]).collect();
    assert_eq!(q1.len(), 601);
    assert_eq!(q1[0], 0.0);
    // still moving in the last quarter: not a free decay
    let last = &q1[450..];
    let mean = last.iter().sum::<f64>() / last.len() as f64;
    let rms = (last.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / last.len() as f64).sqrt();
    assert!(rms > 1e-4, "q1 RMS over the last 5 s: {rms:e} rad");
    let (_, b) = sim("b.csv", "1,0.0005,20,3");
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let (_, c) = sim("c.csv", "1,0.0005,20,4");
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
    for (bad, says) in [
        ("3,0.0005,20", "joint 3"),
        ("1,0.0005", "3 or 4 values"),
        ("1,0.0005,0", "KNOT_RATE_HZ"),
        ("1,-1,20", "RMS_NM"),
        ("1,0.0005,20,1.5", "SEED"),
    ] {
        let (out, _) = sim("bad.csv", bad);
        assert!(!out.status.success(), "{bad} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{bad}: {err}");
    }
    assert!(!dir.path().join("bad.csv").exists());
}
