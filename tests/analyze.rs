//! `analyze` and `batch` end to end on digital-twin recordings made here.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::run_modecap;
use modecap::rig::Rig;
use modecap::synth::{generate, SynthSpec};
use std::path::{Path, PathBuf};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-2link.toml");

fn twin(dir: &Path, seed: u64, drop: f64) -> (PathBuf, serde_json::Value) {
    let rig = Rig::load(RIG).unwrap();
    let q2 = modecap::model::decouple::two_link_decoupling_q2(rig.arm().unwrap()).unwrap();
    // at the rig's nominal 29 frames/s: an image sequence carries no timing of its own
    let mut spec = SynthSpec::new(vec![0.0, q2], vec![0.02, 0.015], 10.0, 29.0);
    spec.noise_grey = 2.0;
    spec.blur_px = 0.8;
    spec.gradient = 0.2;
    spec.distractors = 2;
    spec.drop_fraction = drop;
    spec.seed = seed;
    generate(&rig, &spec, dir, &|_, _| {}).unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    (dir.join("frames"), truth)
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A JSON array of numbers.
fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn analyze_a_twin_recording_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let (frames, truth) = twin(&tmp.path().join("rec"), 3, 0.02);
    let out = tmp.path().join("out");
    let debug = tmp.path().join("debug");
    let o = run_modecap(&[
        "analyze",
        frames.to_str().unwrap(),
        "--rig",
        RIG,
        "--out",
        out.to_str().unwrap(),
        "--debug-frames",
        debug.to_str().unwrap(),
        "--debug-every",
        "100",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("report.html"), "{stdout}");
    for f in [
        "tracks.csv",
        "angles.csv",
        "posture.json",
        "modes.json",
        "report.json",
        "report.html",
        "report.md",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // nothing half-written left behind
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains(".tmp-")));
    let r = read_json(&out.join("report.json"));
    let modes = r["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    let tmodes = truth["model"]["modes"].as_array().unwrap();
    for (m, t) in modes.iter().zip(tmodes) {
        let f_true = t["natural_frequency_hz"].as_f64().unwrap();
        let f = m["measured_hz"].as_f64().unwrap();
        let p = m["predicted_hz"].as_f64().unwrap();
        // 10 s at 30 frames/s with 0.02 rad motion: well inside 1e-3
        assert!(
            ((f - f_true) / f_true).abs() < 1e-3,
            "measured {f} vs truth {f_true}"
        );
        assert!(
            ((p - f_true) / f_true).abs() < 1e-3,
            "predicted {p} vs truth {f_true}"
        );
        assert!(m["mac"].as_f64().unwrap() > 0.99);
        let z = m["damping_ratio"].as_f64().unwrap();
        assert!(z > 0.0 && z < 0.01, "{z}");
    }
    let q = r["posture_deg"].as_array().unwrap();
    let q_true = truth["posture_deg"].as_array().unwrap();
    for (a, b) in q.iter().zip(q_true) {
        assert!(
            (a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 0.05,
            "{a} vs {b}"
        );
    }
    let frames = &r["frames"];
    let dropped = truth["dropped_frames"].as_array().unwrap().len() as u64;
    assert_eq!(frames["dropped"].as_u64().unwrap(), dropped);
    assert_eq!(frames["read"].as_u64().unwrap(), 291 - dropped);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains("data:image/png;base64,"));
    // the model's response from the measured initial conditions is overlaid
    assert!(
        html.contains("q1 model") && html.contains("tip model"),
        "no simulated overlay"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| mode | measured (Hz)"));
    // angles.csv has a row per frame read
    let angles = std::fs::read_to_string(out.join("angles.csv")).unwrap();
    assert_eq!(
        angles.lines().next().unwrap(),
        "frame,time_s,q1_rad,q2_rad,flag"
    );
    assert_eq!(angles.lines().count() as u64, 1 + 291 - dropped);
    assert!(debug.read_dir().unwrap().count() >= 2);
}

#[test]
fn batch_goes_on_past_a_bad_recording_and_skips_finished_work() {
    let tmp = tempfile::tempdir().unwrap();
    let (frames, _) = twin(&tmp.path().join("rec"), 5, 0.0);
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let manifest = tmp.path().join("m.csv");
    std::fs::write(
        &manifest,
        format!(
            "input,rig,label\n{},{RIG},good\n{},{RIG},bad\n",
            frames.display(),
            empty.display()
        ),
    )
    .unwrap();
    let out = tmp.path().join("batch");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "batch",
            manifest.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run_modecap(&args)
    };
    let o = run(&[]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        summary.contains("good,") && summary.contains(",ok,"),
        "{summary}"
    );
    let bad: Vec<&str> = summary.lines().filter(|l| l.starts_with("bad,")).collect();
    assert_eq!(bad.len(), 1);
    assert!(
        bad[0].contains("failed") && bad[0].contains("empty"),
        "{}",
        bad[0]
    );
    assert!(out.join("good/report.json").is_file() && !out.join("bad/report.json").exists());
    let stamp = std::fs::metadata(out.join("good/report.json"))
        .unwrap()
        .modified()
        .unwrap();
    // a re-run does not redo the finished recording
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(1));
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        summary
            .lines()
            .any(|l| l.starts_with("good,") && l.contains(",skipped,")),
        "{summary}"
    );
    assert_eq!(
        std::fs::metadata(out.join("good/report.json"))
            .unwrap()
            .modified()
            .unwrap(),
        stamp
    );
    // shards split the manifest, and their summaries merge
    let s1 = tmp.path().join("s1");
    let s2 = tmp.path().join("s2");
    for (k, d) in [("1/2", &s1), ("2/2", &s2)] {
        run_modecap(&[
            "batch",
            manifest.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
            "--shard",
            k,
        ]);
    }
    assert!(s1.join("good").is_dir() && !s1.join("bad").exists());
    assert!(s2.join("bad").is_dir() && !s2.join("good").exists());
    let merged = tmp.path().join("merged");
    let o = run_modecap(&[
        "batch",
        "--merge",
        s1.to_str().unwrap(),
        s2.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let m = std::fs::read_to_string(merged.join("summary.csv")).unwrap();
    assert!(m.contains("good,") && m.contains("bad,"));
}

#[test]
fn demo_records_a_twin_and_reports_on_it() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = run_modecap(&[
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--duration-s",
        "8",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("report:") && stdout.contains("truth:"),
        "{stdout}"
    );
    let r = read_json(&out.join("analysis/report.json"));
    let truth = read_json(&out.join("recording/truth.json"));
    let modes = r["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    for (m, t) in modes
        .iter()
        .zip(truth["model"]["modes"].as_array().unwrap())
    {
        let (f, ft) = (
            m["measured_hz"].as_f64().unwrap(),
            t["natural_frequency_hz"].as_f64().unwrap(),
        );
        assert!(((f - ft) / ft).abs() < 2e-3, "{f} vs {ft}");
    }
}

/// `modecap demo` as a new user first runs it (its default 20 s record):
/// its own fit explains the record to the noise on both channels, and the
/// one warning is the dropped frames the recording has. (It printed a
/// residual 4.5 x the noise while nalgebra's SVD solved the fit's linear
/// system wrongly: src/numeric/svd.rs.)
#[test]
fn the_default_demo_fits_its_record_to_the_noise_and_warns_of_nothing_else() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = run_modecap(&["demo", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("analysis/report.json"));
    let ratios = f64s(&r["residual_to_noise"]);
    println!("demo residual_to_noise {ratios:?}");
    assert_eq!(ratios.len(), 2);
    assert!(ratios.iter().all(|&x| x <= 1.5), "{ratios:?}");
    let warnings = r["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].as_str().unwrap().contains("dropped frame"),
        "{warnings:?}"
    );
}

/// The bundled fixture moves 0.05 rad: its motion is centred 0.025 deg off
/// the rest posture in q2 (the centrifugal bend of joint 2). The report's
/// posture must be the rest posture, within 0.006 deg of the truth, and the
/// centre must be reported beside it; the model is evaluated at rest.
#[test]
fn the_rest_posture_is_the_centre_less_its_amplitude_shift() {
    let tmp = tempfile::tempdir().unwrap();
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/twin-2link-decoupled");
    let out = tmp.path().join("out");
    let o = run_modecap(&[
        "analyze",
        &format!("{fixture}/frames"),
        "--rig",
        RIG,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("report.json"));
    let truth = read_json(Path::new(&format!("{fixture}/truth.json")));
    let q2_true = truth["posture_deg"][1].as_f64().unwrap();
    let rest = r["posture_deg"][1].as_f64().unwrap();
    let centre = r["motion_centre_deg"][1].as_f64().unwrap();
    assert!((rest - q2_true).abs() < 0.006, "rest {rest} vs {q2_true}");
    assert!(centre - q2_true < -0.015, "centre {centre} vs {q2_true}");
    // the model at the rest posture: f1 within 3e-5 of the model at the truth
    let rig = Rig::load(RIG).unwrap();
    let f_true = modecap::model::modes::natural_frequencies_hz(
        rig.arm().unwrap(),
        &[0.0, q2_true.to_radians()],
    )
    .unwrap();
    let f_pred = r["modes"][0]["predicted_linear_hz"].as_f64().unwrap();
    assert!(
        ((f_pred - f_true[0]) / f_true[0]).abs() < 3e-5,
        "{f_pred} vs {}",
        f_true[0]
    );
    // both predictions are reported; the error column is against the one at
    // the measured amplitude (at this decoupled posture the backbone moves
    // f1 by ~1e-5 and f2 by ~-1e-4 relative: model::backbone's tests check
    // the values against the nonlinear simulation)
    for m in r["modes"].as_array().unwrap() {
        let get = |k: &str| m[k].as_f64().unwrap();
        let (f, at, lin) = (
            get("measured_hz"),
            get("predicted_hz"),
            get("predicted_linear_hz"),
        );
        assert!(at != lin && ((at - lin) / lin).abs() < 1e-3, "{m}");
        assert!(
            ((at - f) / at * 100.0 - get("error_percent")).abs() < 1e-9,
            "{m}"
        );
    }
}

/// A twin whose true joints are off the rig's (stiffness +8 % and -9 %,
/// damping 0.0022 and 0.0013 against the rig's 0.00175), recorded at a
/// coupled posture (Q2 = 100 deg: both modes move both joints) and analysed
/// with the rig: the updated model recovers the stiffnesses within 0.5 %
/// and 3 sigma and the damping ratios within 10 %, and `--write-rig` writes
/// a rig that loads with them.
#[test]
fn the_model_is_updated_to_a_twin_whose_joints_are_off() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(RIG).unwrap();
    let nominal = Rig::load(RIG).unwrap();
    let mut truth = nominal.arm().unwrap().clone();
    truth.links[0].stiffness_nm_per_rad *= 1.08;
    truth.links[1].stiffness_nm_per_rad *= 0.91;
    truth.links[0].damping_ratio = 0.0022;
    truth.links[1].damping_ratio = 0.0013;
    let true_rig = tmp.path().join("true.toml");
    let body =
        modecap::rig_write::rig_with_joints(&text, Path::new(RIG), &truth, "twin truth").unwrap();
    std::fs::write(&true_rig, body).unwrap();
    let rig = Rig::load(&true_rig).unwrap();
    let mut spec = SynthSpec::new(
        vec![0.0, 100f64.to_radians()],
        vec![0.03, -0.02],
        12.0,
        29.0,
    );
    spec.noise_grey = 2.0;
    spec.blur_px = 0.8;
    spec.seed = 11;
    let rec = tmp.path().join("rec");
    generate(&rig, &spec, &rec, &|_, _| {}).unwrap();
    let out = tmp.path().join("out");
    let updated_rig = tmp.path().join("updated.toml");
    let o = run_modecap(&[
        "analyze",
        rec.join("frames").to_str().unwrap(),
        "--rig",
        RIG,
        "--out",
        out.to_str().unwrap(),
        "--write-rig",
        updated_rig.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = read_json(&out.join("report.json"));
    let u = &r["updated_model"];
    println!("{u:#}");
    let back = Rig::load(&updated_rig).unwrap();
    // the measured posture's error is in the sigma: its std is reported and
    // widens the stiffness std beyond the modes' alone
    for i in 0..2 {
        let p = u["joints"][i]["posture_std_deg"].as_f64().unwrap();
        assert!(p > 1e-4 && p < 0.01, "posture std {p} deg");
        let (sd, sd_modes) = (
            u["joints"][i]["stiffness_std_nm_per_rad"].as_f64().unwrap(),
            u["joints"][i]["stiffness_std_modes_only_nm_per_rad"]
                .as_f64()
                .unwrap(),
        );
        assert!(sd > 1.05 * sd_modes, "joint {}: {sd} vs {sd_modes}", i + 1);
    }
    for i in 0..2 {
        let t = &truth.links[i];
        let k = u["joints"][i]["stiffness_nm_per_rad"].as_f64().unwrap();
        let sd = u["joints"][i]["stiffness_std_nm_per_rad"].as_f64().unwrap();
        let z = u["joints"][i]["damping_ratio"].as_f64().unwrap();
        let err = (k - t.stiffness_nm_per_rad) / t.stiffness_nm_per_rad;
        assert!(
            err.abs() < 5e-3,
            "joint {}: stiffness {k} vs {}",
            i + 1,
            t.stiffness_nm_per_rad
        );
        assert!(
            (k - t.stiffness_nm_per_rad).abs() < 3.0 * sd,
            "joint {}: stiffness {k} +- {sd} vs {}",
            i + 1,
            t.stiffness_nm_per_rad
        );
        assert!(
            ((z - t.damping_ratio) / t.damping_ratio).abs() < 0.1,
            "joint {}: damping {z} vs {}",
            i + 1,
            t.damping_ratio
        );
        let l = &back.arm().unwrap().links[i];
        // the JSON and the TOML each print the shortest round-tripping
        // decimal of their own parse: equal to the last bits
        assert!((l.stiffness_nm_per_rad - k).abs() < 1e-12 * k);
        assert!((l.damping_ratio - z).abs() < 1e-12 * z);
    }
    // the prediction's std from the measured posture's error: a 2-link
    // arm's frequencies depend on Q2 alone (the base angle turns the whole
    // arm), so it is |df/dQ2| x std(Q2), df/dQ2 here from the linear
    // model's frequencies on either side of the posture
    let q_deg = f64s(&r["posture_deg"]);
    let nominal_arm = nominal.arm().unwrap();
    let at = |dq2: f64| {
        modecap::model::modes::natural_frequencies_hz(
            nominal_arm,
            &[q_deg[0].to_radians(), q_deg[1].to_radians() + dq2],
        )
        .unwrap()
    };
    let (up, down) = (at(1e-5), at(-1e-5));
    let sd_q2_rad = u["joints"][1]["posture_std_deg"]
        .as_f64()
        .unwrap()
        .to_radians();
    for (i, m) in r["modes"].as_array().unwrap().iter().enumerate() {
        let sp = m["predicted_std_hz"].as_f64().unwrap();
        let want = ((up[i] - down[i]) / 2e-5).abs() * sd_q2_rad;
        println!(
            "mode {}: predicted std {sp:e} Hz, |df/dQ2| std(Q2) {want:e} Hz",
            i + 1
        );
        assert!(
            ((sp - want) / want).abs() < 0.05,
            "mode {}: {sp} vs {want}",
            i + 1
        );
        let (f, sf, pf) = (
            m["measured_hz"].as_f64().unwrap(),
            m["measured_std_hz"].as_f64().unwrap(),
            m["predicted_hz"].as_f64().unwrap(),
        );
        let z = m["error_sigma"].as_f64().unwrap();
        assert!((z - (f - pf) / sf.hypot(sp)).abs() < 1e-9, "{m}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## The model updated to the measured modes"),
        "{md}"
    );
}

const RIG_3LINK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-3link.toml");

/// The 3-link twin's two observable modes, both measured (no "fewer
/// modes" warning), each within 1e-3 of the model's `f_true`, within 4 of
/// the estimator's sigma of the prediction at amplitude (the prediction's
/// own spread, from the measured posture's ~0.002 deg error, is a fraction
/// of it; 4 sigma fails a correct fit with odds ~1e-4), MAC > 0.99.
fn assert_two_observable_modes_match(r: &modecap::report::Report, f_true: &[f64]) {
    use modecap::warning::Warning;
    assert!(
        !r.warnings
            .iter()
            .any(|w| matches!(w, Warning::FewerModes { .. })),
        "{:?}",
        r.warnings
    );
    assert_eq!(r.modes.len(), 2, "{:?}", r.modes);
    for (j, m) in r.modes.iter().enumerate() {
        let tol = 4.0 * m.measured_std_hz;
        println!(
            "mode {}: measured {} +- {} Hz, predicted {} (linear {}), {:.2} sigma, MAC {:.4}",
            j + 1,
            m.measured_hz,
            m.measured_std_hz,
            m.predicted_hz,
            m.predicted_linear_hz,
            (m.measured_hz - m.predicted_hz) / m.measured_std_hz,
            m.mac
        );
        assert!(
            ((m.measured_hz - f_true[j]) / f_true[j]).abs() < 1e-3,
            "mode {}: {} vs {}",
            j + 1,
            m.measured_hz,
            f_true[j]
        );
        assert!(
            (m.measured_hz - m.predicted_hz).abs() < tol,
            "mode {}: measured {} vs predicted {} (tolerance {tol})",
            j + 1,
            m.measured_hz,
            m.predicted_hz
        );
        assert!(m.mac > 0.99, "{m:?}");
    }
}

/// The 3-link twin at posture `q` released from `q0` (8 s at the thesis's
/// 29 frames/s, noise 2, blur 0.8, seed 13), rendered into `dir` and
/// analysed with the rig.
fn analyze_3link_twin(
    dir: &Path,
    rig: &Rig,
    q: &[f64],
    q0: Vec<f64>,
    rate_hz: f64,
) -> modecap::analyze::AnalyzeOutcome {
    let mut spec = SynthSpec::new(q.to_vec(), q0, 8.0, rate_hz);
    spec.noise_grey = 2.0;
    spec.blur_px = 0.8;
    spec.seed = 13;
    let rec = dir.join("rec");
    generate(rig, &spec, &rec, &|_, _| {}).unwrap();
    modecap::analyze::analyze(
        &modecap::analyze::AnalyzeOptions {
            input: rec.join("frames"),
            rig: RIG_3LINK.into(),
            out_dir: dir.join("out"),
            // the twin's own frame times (the rig says 29 frames/s)
            timestamps: Some(rec.join("timestamps.csv")),
            ..Default::default()
        },
        &modecap::progress::Silent,
    )
    .unwrap()
}

/// The 3-link rig's twin at Q = (0, 60, 60) deg released from q = (0,
/// 0.03, -0.03) rad (no static bend: the base mode rings at a few 1e-5
/// rad), recorded at `rate_hz` and analysed: the rig's arm, its model
/// frequencies at Q (Hz) and the outcome.
fn released_3link_twin(
    dir: &Path,
    rate_hz: f64,
) -> (
    modecap::model::arm::Arm,
    Vec<f64>,
    modecap::analyze::AnalyzeOutcome,
) {
    let rig = Rig::load(RIG_3LINK).unwrap();
    let arm = rig.arm().unwrap().clone();
    let q = vec![0.0, 60f64.to_radians(), 60f64.to_radians()];
    let out = analyze_3link_twin(dir, &rig, &q, vec![0.0, 0.03, -0.03], rate_hz);
    let f_true = modecap::model::modes::natural_frequencies_hz(&arm, &q).unwrap();
    (arm, f_true, out)
}

/// The joint angles (rad) a static tip force `force_n` (world x, y) bends
/// the arm to at `posture_rad`: q = K^-1 J_tip^T F. Released from there,
/// the arm rings as a lab's arm does when let go.
fn static_release(
    arm: &modecap::model::arm::Arm,
    posture_rad: &[f64],
    force_n: [f64; 2],
) -> Vec<f64> {
    let p = modecap::model::inertia::joint_positions(arm, posture_rad);
    let tip = p[arm.dof()];
    arm.links
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let r = [tip[0] - p[i][0], tip[1] - p[i][1]];
            (r[0] * force_n[1] - r[1] * force_n[0]) / l.stiffness_nm_per_rad
        })
        .collect()
}

/// Issue 13 point 7: the thesis's 3-link arm (a stiff clamped base, two
/// flexible joints) recorded at its nominal 29 frames/s. Its third mode
/// (~23 Hz, the base) lies above the 14.5 Hz Nyquist frequency: it is
/// reported as not observable, with the rate it needs, and only the two
/// modes below it are identified (no "fewer modes than asked" warning).
/// Those two are measured and compared with the model at the measured
/// amplitude within 4 of the estimator's sigma (the prediction's own
/// spread, from the measured posture's ~0.002 deg error, is a fraction of
/// it; 4 sigma fails a correct fit with odds ~1e-4); the updated model says
/// which joint parameters two modes do not determine (the stiff base's,
/// which moves f1 and f2 by < 1e-3 of its own change, and with it one
/// flexible joint: three stiffnesses, two frequencies) instead of fitting
/// them.
#[test]
fn a_3_link_twin_shows_its_observable_modes_and_names_the_rest() {
    use modecap::warning::Warning;
    let tmp = tempfile::tempdir().unwrap();
    let rig = Rig::load(RIG_3LINK).unwrap();
    let arm = rig.arm().unwrap().clone();
    let q = vec![0.0, 60f64.to_radians(), 60f64.to_radians()];
    // pressed down at the tip: both flexible modes ring at similar strength
    let mut q0 = static_release(&arm, &q, [0.0, -1.0]);
    let big = q0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    q0.iter_mut().for_each(|v| *v *= 0.03 / big);
    let out = analyze_3link_twin(tmp.path(), &rig, &q, q0, 29.0);
    let r = &out.report;
    println!("posture {:?} deg", r.posture_deg);
    let f_true = modecap::model::modes::natural_frequencies_hz(&arm, &q).unwrap();
    assert!(f_true[2] > 14.5 && f_true[1] < 14.5, "{f_true:?}");
    // mode 3 not observable, with the rate it needs
    assert_eq!(r.unobservable_modes.len(), 1, "{:?}", r.unobservable_modes);
    let u = &r.unobservable_modes[0];
    println!("mode 3: {u:?}; residual_to_noise {:?}", r.residual_to_noise);
    assert_eq!(u.mode, 3);
    assert!((u.rate_hz - 29.0).abs() < 1e-6, "{u:?}");
    assert!(
        ((u.rate_needed_hz - 2.0 * f_true[2]) / f_true[2]).abs() < 1e-3,
        "{u:?} vs {}",
        2.0 * f_true[2]
    );
    assert!(
        r.warnings.iter().any(|w| matches!(
            w,
            Warning::ModeNotObservable { mode: 3, freq_hz, rate_hz, alias_masked: None }
                if (freq_hz - f_true[2]).abs() < 1e-3 * f_true[2] && (rate_hz - 29.0).abs() < 1e-6
        )),
        "{:?}",
        r.warnings
    );
    // the two observable modes measured and compared at amplitude
    assert_two_observable_modes_match(r, &f_true);
    // the update names what two modes do not determine
    let w = r
        .warnings
        .iter()
        .find_map(|w| match w {
            Warning::ParametersNotDetermined {
                modes,
                stiffness,
                damping,
            } => Some((*modes, stiffness.clone(), damping.clone())),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{:?}", r.warnings));
    println!("not determined: {w:?}");
    let um = r.updated_model.as_ref().unwrap();
    println!("{um:?}");
    assert_eq!(w.0, 2);
    assert!(w.1.contains(&1) && w.2.contains(&1), "{w:?}");
    for i in 0..3 {
        let held = !um.joints[i].stiffness_determined;
        assert_eq!(held, w.1.contains(&(i + 1)));
        if held {
            assert_eq!(
                um.joints[i].stiffness_nm_per_rad,
                arm.links[i].stiffness_nm_per_rad
            );
            assert!(um.joints[i].stiffness_std_nm_per_rad.is_nan());
        }
    }
    // three stiffnesses, two frequencies: at least one held
    assert!(!w.1.is_empty());
}

/// The aliased mode where it cannot be seen: the same 3-link twin recorded
/// at 25.2 frames/s, where the base mode's alias (25.2 - 22.97 = 2.23 Hz)
/// falls within 1 / T of mode 2 (2.26 Hz, T = 8 s). No expected line can
/// be told apart there: the mode is reported as not observable, and the
/// report says that its alias falls on mode 2 (whose measurement may hold
/// part of it) instead of saying nothing.
#[test]
fn a_3_link_twin_whose_alias_falls_on_a_mode_says_so() {
    use modecap::warning::Warning;
    let tmp = tempfile::tempdir().unwrap();
    let (_, f_true, out) = released_3link_twin(tmp.path(), 25.2);
    let r = &out.report;
    assert_eq!(r.unobservable_modes.len(), 1, "{:?}", r.unobservable_modes);
    let u = &r.unobservable_modes[0];
    println!("{u:?}");
    assert_eq!(u.mode, 3);
    assert!(
        (u.predicted_alias_hz - (25.2 - f_true[2])).abs() < 1e-2,
        "{u:?}"
    );
    assert!(
        (u.predicted_alias_hz - f_true[1]).abs() < 1.0 / 8.0,
        "{u:?}"
    );
    assert!(u.alias.is_none(), "{u:?}");
    assert_eq!(u.alias_masked_by.as_deref(), Some("mode 2"), "{u:?}");
    let w = r
        .warnings
        .iter()
        .find(|w| matches!(w, Warning::ModeNotObservable { mode: 3, .. }))
        .unwrap_or_else(|| panic!("{:?}", r.warnings));
    let text = w.to_string();
    println!("{text}");
    assert!(text.contains("falls on mode 2"), "{text}");
    // the two observable modes are still measured and compared
    assert_eq!(r.modes.len(), 2, "{:?}", r.modes);
}

/// Issue 13 point 7, the aliased mode: the 3-link twin released from
/// q = (0, 0.03, -0.03) rad (no static bend) rings its ~23 Hz base mode at
/// a few 1e-5 rad; at 29 frames/s that aliases to 29 - 22.97 = 6.03 Hz,
/// 5-7 x the spectrum's floor but ~1e-3 of its strongest line: below a
/// blind line's bar. `analyze` hands the model's alias to the modal stage
/// as an expected line; the line found there is fitted as one more damped
/// sinusoid, reported on `unobservable_modes[]` (not among the measured
/// modes) with the frequency it maps back to, and the residual falls to
/// the noise.
#[test]
fn a_3_link_twin_sees_its_aliased_mode_and_explains_the_record() {
    use modecap::warning::Warning;
    let tmp = tempfile::tempdir().unwrap();
    let (arm, f_true, out) = released_3link_twin(tmp.path(), 29.0);
    let r = &out.report;
    println!(
        "model {f_true:?} Hz; residual_to_noise {:?}",
        r.residual_to_noise
    );
    println!("method: {}", r.method);
    // mode 3: above the Nyquist frequency, seen through its alias
    assert_eq!(r.unobservable_modes.len(), 1, "{:?}", r.unobservable_modes);
    let u = &r.unobservable_modes[0];
    assert_eq!(u.mode, 3);
    assert!(
        (u.predicted_alias_hz - (29.0 - f_true[2])).abs() < 1e-2,
        "{u:?}"
    );
    let a = u
        .alias
        .as_ref()
        .unwrap_or_else(|| panic!("no alias measured: {u:?}"));
    println!(
        "mode 3: alias {:.5} +- {:.1e} Hz (model alias {:.5}), implied {:.5} +- {:.1e} Hz vs model {:.5} ({:+.2} sigma, {:+.2e} relative), branch {} x fs {:+} f_a; damping {:.5} +- {:.1e} (model {:.5}); amplitude {:.2e} rad on {}; peak {:.1} x floor; chi-square {:.0} (bar {:.1})",
        a.alias_hz,
        a.alias_std_hz,
        u.predicted_alias_hz,
        a.implied_hz,
        a.implied_std_hz,
        f_true[2],
        (a.implied_hz - f_true[2]) / a.implied_std_hz,
        (a.implied_hz - f_true[2]) / f_true[2],
        a.alias_order,
        a.alias_sign,
        a.damping_ratio,
        a.damping_ratio_std,
        u.predicted_damping_ratio,
        a.amplitude,
        a.reference_channel,
        a.peak_to_floor,
        a.chi2,
        a.chi2_bar
    );
    assert_eq!((a.alias_order, a.alias_sign), (1, -1), "{a:?}");
    assert!(
        (a.implied_hz - f_true[2]).abs() < 3.0 * a.implied_std_hz,
        "{a:?} vs {}",
        f_true[2]
    );
    assert!(
        ((a.implied_hz - f_true[2]) / f_true[2]).abs() < 1e-3,
        "{a:?}"
    );
    assert!(a.damping_ratio > 0.0, "{a:?}");
    assert!(a.chi2 > a.chi2_bar, "{a:?}");
    assert!(
        r.warnings.iter().any(|w| matches!(
            w,
            Warning::ModeSeenThroughAlias { mode: 3, implied_hz, .. } if *implied_hz == a.implied_hz
        )) && !r
            .warnings
            .iter()
            .any(|w| matches!(w, Warning::ModeNotObservable { .. })),
        "{:?}",
        r.warnings
    );
    // the record explained down to its noise
    assert_eq!(r.residual_to_noise.len(), 3);
    for (c, v) in r.residual_to_noise.iter().enumerate() {
        assert!(*v <= 1.5, "q{}: residual / noise {v}", c + 1);
    }
    // the same angles through the modal stage blind (as `analyze` fitted
    // them before it looked for the alias) and with the alias expected
    let angles = modecap::modal::records::read_record(
        &tmp.path().join("out").join("angles.csv"),
        &Default::default(),
    )
    .unwrap();
    let fit = |expected_hz: Vec<f64>| {
        modecap::modal::identify(
            &angles,
            &modecap::modal::ModalOptions {
                modes: Some(2),
                expected_hz,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let (blind, seen) = (fit(Vec::new()), fit(vec![u.predicted_alias_hz]));
    println!(
        "modal stage on angles.csv: residual_to_noise blind {:?}, alias expected {:?}",
        blind.residual_to_noise, seen.residual_to_noise
    );
    for (name, f) in [("blind", &blind), ("alias expected", &seen)] {
        for (j, m) in f.modes.iter().enumerate() {
            println!(
                "  {name}: mode {} {} +- {} Hz",
                j + 1,
                m.frequency_hz,
                m.frequency_std_hz
            );
        }
    }
    // an expected frequency whose window holds the product 2 f2 (4.51 Hz)
    // does not take it for an alias
    let decoy = fit(vec![4.1]);
    assert!(
        decoy.expected_lines.is_empty(),
        "{:?}",
        decoy.expected_lines
    );
    let worst = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    assert!(blind.expected_lines.is_empty());
    assert_eq!(seen.expected_lines.len(), 1);
    assert!(
        worst(&seen.residual_to_noise) < worst(&blind.residual_to_noise),
        "{:?} vs {:?}",
        seen.residual_to_noise,
        blind.residual_to_noise
    );
    // modes 1 and 2 measured and matched to the model as without the alias
    assert_two_observable_modes_match(r, &f_true);
    // the report says so
    let md = std::fs::read_to_string(tmp.path().join("out").join("report.md")).unwrap();
    assert!(md.contains("implied (Hz)"), "{md}");
    let json = read_json(&tmp.path().join("out").join("report.json"));
    let ja = &json["unobservable_modes"][0]["alias"];
    assert!(
        (ja["implied_hz"].as_f64().unwrap() - a.implied_hz).abs() < 1e-9,
        "{ja}"
    );
    // the implied mode 3 is one more target of the model update: with three
    // frequencies the three stiffnesses are determined (the static-release
    // test's two modes leave some held), the stiff base's among them,
    // within 3 sigma of the twin's (the rig's own)
    let um = r.updated_model.as_ref().unwrap();
    println!(
        "updated: {:?} (rig {:?}), targets {:?}",
        um.joints,
        arm.links
            .iter()
            .map(|l| l.stiffness_nm_per_rad)
            .collect::<Vec<_>>(),
        um.modes
    );
    assert_eq!(um.modes.len(), 3, "{um:?}");
    assert_eq!(um.modes[2].measured_frequency_hz, a.implied_hz);
    assert!(um.joints.iter().all(|j| j.stiffness_determined), "{um:?}");
    for (i, l) in arm.links.iter().enumerate() {
        let (k, sd) = (
            um.joints[i].stiffness_nm_per_rad,
            um.joints[i].stiffness_std_nm_per_rad,
        );
        assert!(
            (k - l.stiffness_nm_per_rad).abs() < 3.0 * sd && sd < 1e-2 * k,
            "joint {}: {k} +- {sd} vs {}",
            i + 1,
            l.stiffness_nm_per_rad
        );
    }
    assert!(
        !r.warnings
            .iter()
            .any(|w| matches!(w, Warning::ParametersNotDetermined { stiffness, .. } if !stiffness.is_empty())),
        "{:?}",
        r.warnings
    );
}

/// `analyze --method` picks the modal estimator as `modal --method` does,
/// and the report says which and why: the automatic choice sees a free
/// decay; `free-decay` is taken as asked; `output-only` is tried and, on a
/// free decay too short for its covariances, fails naming the estimator
/// and the segment (nothing is reported as measured).
#[test]
fn the_method_flag_chooses_the_estimator_and_the_report_says_which() {
    let tmp = tempfile::tempdir().unwrap();
    let (frames, _) = twin(&tmp.path().join("rec"), 5, 0.0);
    let run = |method: Option<&str>, out: &Path| {
        let mut args = vec![
            "analyze",
            frames.to_str().unwrap(),
            "--rig",
            RIG,
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ];
        if let Some(m) = method {
            args.extend(["--method", m]);
        }
        run_modecap(&args)
    };
    let auto = tmp.path().join("auto");
    let o = run(None, &auto);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("estimator: free-decay (auto: "), "{stdout}");
    let r = read_json(&auto.join("report.json"));
    assert_eq!(r["estimator"], "free-decay");
    assert!(
        r["estimator_reason"]
            .as_str()
            .unwrap()
            .starts_with("auto: "),
        "{r:#}"
    );
    let fd = tmp.path().join("free-decay");
    let o = run(Some("free-decay"), &fd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r2 = read_json(&fd.join("report.json"));
    assert_eq!(r2["estimator"], "free-decay");
    assert_eq!(r2["estimator_reason"], "asked for");
    assert_eq!(r2["modes"], r["modes"]);
    let md = std::fs::read_to_string(fd.join("report.md")).unwrap();
    assert!(md.contains("- estimator: free-decay (asked for)"), "{md}");
    let oo = tmp.path().join("output-only");
    let o = run(Some("output-only"), &oo);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("the output-only estimator needs") && stderr.contains("frames"),
        "{stderr}"
    );
    assert!(!oo.join("report.json").exists());
    let o = run(Some("modal-fit"), &oo);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("free-decay"));
}

/// Issue 13 point 5 end to end: a twin shaken by a random torque on its
/// first joint (`synth --random-torque`, 120 s at 30 frames/s, 320x240,
/// the thesis arm with 25x stiffer joints and damping 0.006, so both modes
/// lie below the Nyquist frequency) through `analyze`. Its free-decay fit
/// takes an envelope peak at 111 s for a release and leaves a residual
/// above the noise, so `auto` sends the record to output-only, and says
/// why. Both modes are measured and within 3 sigma of the model (120 s
/// gives sigma ~2e-3 relative on mode 1; the 1e-3 target holds for 1800 s,
/// tests/modal.rs).
#[test]
fn a_randomly_shaken_twin_goes_to_output_only_and_matches_the_model() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(RIG).unwrap();
    let rig_text = text
        .replace(
            "joint_stiffness_nm_per_rad = 0.326",
            "joint_stiffness_nm_per_rad = 8.15",
        )
        .replace(
            "joint_damping_ratio = 0.00175",
            "joint_damping_ratio = 0.006",
        )
        .replace("pixels_per_meter = 1000.0", "pixels_per_meter = 500.0")
        .replace("fps = 29.0", "fps = 30.0");
    assert_eq!(rig_text.matches("8.15").count(), 2);
    assert!(rig_text.contains("pixels_per_meter = 500.0") && rig_text.contains("fps = 30.0"));
    let rig = tmp.path().join("stiff.toml");
    std::fs::write(&rig, rig_text).unwrap();
    let twin = tmp.path().join("twin");
    let o = run_modecap(&[
        "synth",
        "--rig",
        rig.to_str().unwrap(),
        "--posture-deg",
        "0,68.75",
        "--initial-rad",
        "0,0",
        "--random-torque",
        "1,0.01,50,3",
        "--duration-s",
        "120",
        "--fps",
        "30",
        "--size",
        "320x240",
        "--noise",
        "2",
        "--blur",
        "0.8",
        "--seed",
        "3",
        "--out",
        twin.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp.path().join("out");
    let o = run_modecap(&[
        "analyze",
        twin.join("frames").to_str().unwrap(),
        "--rig",
        rig.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("estimator: output-only (auto: not a free decay"),
        "{stdout}"
    );
    let r = read_json(&out.join("report.json"));
    assert_eq!(r["estimator"], "output-only", "{r:#}");
    let modes = r["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2, "{r:#}");
    for m in modes {
        let (f, sd, p) = (
            m["measured_hz"].as_f64().unwrap(),
            m["measured_std_hz"].as_f64().unwrap(),
            m["predicted_hz"].as_f64().unwrap(),
        );
        assert!(
            (f - p).abs() <= 3.0 * sd,
            "{f} +- {sd} Hz vs the model's {p}"
        );
        assert!((f / p - 1.0).abs() < 5e-3, "{f} vs {p}");
        assert!(m["mac"].as_f64().unwrap() > 0.95, "{m:#}");
    }
}
