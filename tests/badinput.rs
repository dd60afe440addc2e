//! Robustness (issue 8): bad input never panics, never yields a silent wrong
//! number, never loses a result. Each case builds its own input from the
//! bundled fixture and checks the exit status, the message and what was written.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::run_modecap;
use modecap::warning::Warning;
use std::path::{Path, PathBuf};
use std::process::Output;

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-2link.toml");
const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/twin-2link-decoupled/frames"
);

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A copy of the fixture's first `n` frames.
fn copy_frames(dst: &Path, n: usize) -> Vec<PathBuf> {
    std::fs::create_dir_all(dst).unwrap();
    let mut src: Vec<PathBuf> = std::fs::read_dir(FIXTURE)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    src.sort();
    src.into_iter()
        .take(n)
        .map(|p| {
            let d = dst.join(p.file_name().unwrap());
            std::fs::copy(&p, &d).unwrap();
            d
        })
        .collect()
}

fn analyze(input: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "analyze",
        input.to_str().unwrap(),
        "--rig",
        RIG,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    run_modecap(&args)
}

/// An 8 s twin of the thesis arm at Q2 = 131.38 deg, 29 frames/s, noise 2.
fn twin_spec(initial_rad: [f64; 2]) -> modecap::synth::SynthSpec {
    let mut spec = modecap::synth::SynthSpec::new(
        vec![0.0, 131.38f64.to_radians()],
        initial_rad.to_vec(),
        8.0,
        29.0,
    );
    spec.noise_grey = 2.0;
    spec
}

/// `analyze` in process (the library call the binary makes), for the typed
/// warnings of its report.
fn analyze_typed(
    input: &Path,
    rig: &Path,
    out: &Path,
    timestamps: Option<&Path>,
) -> modecap::Result<modecap::analyze::AnalyzeOutcome> {
    let opts = modecap::analyze::AnalyzeOptions {
        input: input.to_path_buf(),
        rig: rig.to_path_buf(),
        out_dir: out.to_path_buf(),
        timestamps: timestamps.map(Path::to_path_buf),
        ..Default::default()
    };
    modecap::analyze::analyze(&opts, &modecap::progress::Silent)
}

#[cfg(all(feature = "opencv", feature = "ffmpeg"))]
fn report(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

/// Every point `analyze` flagged as measured lies within `tol_px` of its own
/// target's truth (no identity swap); returns how many were checked.
fn measured_points_on_truth(rec: &Path, out: &Path, tol_px: f64) -> usize {
    let truth = std::fs::read_to_string(rec.join("truth.csv")).unwrap();
    let mut t = std::collections::HashMap::new();
    for l in truth.lines().skip(1) {
        let v: Vec<&str> = l.split(',').collect();
        t.insert(
            (v[0].to_string(), v[2].to_string()),
            (v[3].parse::<f64>().unwrap(), v[4].parse::<f64>().unwrap()),
        );
    }
    let tracks = std::fs::read_to_string(out.join("tracks.csv")).unwrap();
    let mut checked = 0;
    for l in tracks.lines().skip(1) {
        let v: Vec<&str> = l.split(',').collect();
        if v.last() != Some(&"measured") {
            continue;
        }
        let (x, y): (f64, f64) = (v[3].parse().unwrap(), v[4].parse().unwrap());
        let (tx, ty) = t[&(v[0].to_string(), v[2].to_string())];
        assert!(
            (x - tx).hypot(y - ty) < tol_px,
            "frame {} target {}",
            v[0],
            v[2]
        );
        checked += 1;
    }
    checked
}

#[test]
fn missing_and_empty_inputs_are_fatal_and_named() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let missing = tmp.path().join("no-such-recording");
    let o = analyze(&missing, &out, &[]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("no-such-recording"), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(!out.join("report.json").exists());
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = analyze(&empty, &out, &[]);
    assert!(
        !o.status.success() && stderr(&o).contains("empty"),
        "{}",
        stderr(&o)
    );
    assert!(!out.join("report.json").exists());
}

#[test]
fn unreadable_or_impossible_rigs_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("f");
    copy_frames(&frames, 30);
    let text = std::fs::read_to_string(RIG).unwrap();
    for (from, to, key) in [
        (
            "pixels_per_meter = 1000.0",
            "pixels_per_meter = -3.0",
            "camera.pixels_per_meter",
        ),
        (
            "joint_stiffness_nm_per_rad = 0.326",
            "joint_stiffness_nm_per_rad = nan",
            "arm.link[1].joint_stiffness_nm_per_rad",
        ),
        (
            "diameter_m = 0.0254",
            "diameter_m = 0.0254\ncolour = \"red\"",
            "colour",
        ),
    ] {
        let rig = tmp.path().join("rig.toml");
        std::fs::write(&rig, text.replacen(from, to, 1)).unwrap();
        let out = tmp.path().join("out");
        let o = run_modecap(&[
            "analyze",
            frames.to_str().unwrap(),
            "--rig",
            rig.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        let e = stderr(&o);
        assert!(e.contains("rig.toml") && e.contains(key), "{key}: {e}");
        assert!(!out.join("report.json").exists());
    }
}

#[test]
fn a_record_too_short_to_analyse_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("f");
    copy_frames(&frames, 5);
    let out = tmp.path().join("out");
    let o = analyze(&frames, &out, &[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("too short") || stderr(&o).contains("frames"),
        "{}",
        stderr(&o)
    );
    assert!(!out.join("report.json").exists());
}

#[test]
fn corrupt_and_wrong_size_frames_are_skipped_named_and_survived() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("f");
    let files = copy_frames(&frames, 120);
    // truncate one JPEG to a third, replace another by a smaller image
    let bytes = std::fs::read(&files[40]).unwrap();
    std::fs::write(&files[40], &bytes[..bytes.len() / 3]).unwrap();
    image::GrayImage::new(320, 240).save(&files[70]).unwrap();
    let out = tmp.path().join("out");
    let r = analyze_typed(&frames, RIG.as_ref(), &out, None)
        .unwrap()
        .report;
    assert_eq!(r.frames.skipped, 2);
    let skipped: Vec<&Path> = r
        .warnings
        .iter()
        .filter_map(|w| match w {
            Warning::FrameSkipped { file: Some(f), .. } => Some(f.as_path()),
            _ => None,
        })
        .collect();
    let name40 = files[40]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let name70 = files[70]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let named = |n: &str| skipped.iter().any(|f| f.ends_with(n));
    assert!(named(&name40) && named(&name70), "{:?}", r.warnings);
    assert!(r.modes.len() == 2);
}

#[test]
fn timestamps_going_backwards_are_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = tmp.path().join("f");
    copy_frames(&frames, 120);
    let mut ts = String::from("frame,time_s\n");
    for k in 0..120 {
        let t = if k == 60 {
            59.0 / 29.0 - 0.01
        } else {
            k as f64 / 29.0
        };
        ts.push_str(&format!("{k},{t}\n"));
    }
    let sidecar = tmp.path().join("ts.csv");
    std::fs::write(&sidecar, ts).unwrap();
    let out = tmp.path().join("out");
    // either analysed with a warning naming the frame, or refused naming it: never silent
    match analyze_typed(&frames, RIG.as_ref(), &out, Some(&sidecar)) {
        Ok(o) => {
            let w = &o.report.warnings;
            assert!(
                w.iter().any(
                    |w| matches!(w, Warning::SamplesLeftOut { frames, .. } if frames.contains(&60))
                ),
                "{w:?}"
            );
            assert!(
                w.iter()
                    .any(|w| matches!(w, Warning::IrregularTimestamps { backwards: 1, .. })),
                "{w:?}"
            );
        }
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains("60") && e.contains("ts.csv"), "{e}");
        }
    }
}

#[cfg(all(feature = "opencv", feature = "ffmpeg"))]
#[test]
fn a_video_cut_in_half_is_analysed_as_far_as_it_decodes() {
    use modecap::rig::Rig;
    use modecap::synth::generate;
    let tmp = tempfile::tempdir().unwrap();
    let rig = Rig::load(RIG).unwrap();
    let mut spec = twin_spec([0.02, 0.015]);
    let avi = tmp.path().join("rec.avi");
    spec.video = Some(avi.clone());
    generate(&rig, &spec, &tmp.path().join("rec"), &|_, _| {}).unwrap();
    let bytes = std::fs::read(&avi).unwrap();
    let cut = tmp.path().join("cut.avi");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = tmp.path().join("out");
    let o = analyze(&cut, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    let read = r["frames"]["read"].as_u64().unwrap();
    assert!(read > 60 && read < 200, "read {read} of 233");
    assert_eq!(r["modes"].as_array().unwrap().len(), 2);
}

#[test]
fn hidden_targets_are_bridged_and_identities_stay_right() {
    use modecap::rig::Rig;
    use modecap::synth::generate;
    let tmp = tempfile::tempdir().unwrap();
    let rig = Rig::load(RIG).unwrap();
    let mut spec = twin_spec([0.02, 0.015]);
    spec.occlusions = 3;
    spec.distractors = 3;
    spec.seed = 11;
    let rec = tmp.path().join("rec");
    generate(&rig, &spec, &rec, &|_, _| {}).unwrap();
    let out = tmp.path().join("out");
    let w = analyze_typed(&rec.join("frames"), RIG.as_ref(), &out, None)
        .unwrap()
        .report
        .warnings;
    assert!(
        w.iter()
            .any(|w| matches!(w, Warning::PointsBridged { bridged, .. } if *bridged > 0)),
        "{w:?}"
    );
    // every measured point lies on its own truth (no identity swap)
    let checked = measured_points_on_truth(&rec, &out, 1.0);
    assert!(checked > 600);
}

#[test]
fn a_target_leaving_the_frame_is_bridged_or_reported_never_swapped() {
    use modecap::rig::Rig;
    use modecap::synth::generate;
    let tmp = tempfile::tempdir().unwrap();
    // the tip sits 208 px above the base pivot: with the pivot at y = 212 px
    // the tip disk crosses the top edge of the frame as the arm swings
    let text = std::fs::read_to_string(RIG).unwrap().replacen(
        "pixels_per_meter = 1000.0",
        "pixels_per_meter = 1000.0\norigin_px = [200.0, 212.0]",
        1,
    );
    let rig_path = tmp.path().join("edge.toml");
    std::fs::write(&rig_path, text).unwrap();
    let rig = Rig::load(&rig_path).unwrap();
    let spec = twin_spec([-0.08, 0.0]);
    let rec = tmp.path().join("rec");
    let summary = generate(&rig, &spec, &rec, &|_, _| {}).unwrap();
    assert!(
        summary.targets_outside_frame > 0,
        "the tip never left the frame"
    );
    let out = tmp.path().join("out");
    match analyze_typed(&rec.join("frames"), &rig_path, &out, None) {
        Ok(o) => {
            // never silent: the cut-off disk is bridged or missing, or its
            // biased centre shows as a jumping link length
            let w = &o.report.warnings;
            assert!(
                w.iter().any(|w| matches!(
                    w,
                    Warning::PointsBridged { .. } | Warning::LinkLengthJumps { .. }
                )),
                "{w:?}"
            );
        }
        Err(e) => {
            // refusing is acceptable only with a message that says why
            let e = e.to_string();
            assert!(e.contains("frame") || e.contains("target"), "{e}");
            assert!(!out.join("report.json").exists());
        }
    }
    // wherever the tip was measured, it is the whole tip disk, on its truth
    if out.join("tracks.csv").is_file() {
        measured_points_on_truth(&rec, &out, 1.0);
    }
}

#[test]
fn a_stray_time_value_in_a_record_is_refused_not_allocated() {
    // found by fuzzing (scripts/fuzz, csv_record): one time of 3.4e12 s among
    // samples 1/29 s apart asked for a 1e14-point grid
    let tmp = tempfile::tempdir().unwrap();
    let mut text = String::from("frame,time_s,q1_rad,q2_rad\n");
    for k in 0..40 {
        let t = if k == 20 { 3.448e12 } else { k as f64 / 29.0 };
        text.push_str(&format!(
            "{k},{t},{},{}\n",
            0.05 * (k as f64 * 0.2).cos(),
            0.03 * (k as f64 * 0.35).cos()
        ));
    }
    let p = tmp.path().join("stray.csv");
    std::fs::write(&p, text).unwrap();
    let o = run_modecap(&["modal", p.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("stray.csv") && e.trim().lines().count() == 1,
        "{e}"
    );
}
