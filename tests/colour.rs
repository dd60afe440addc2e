//! Colour targets on the digital twin (issue 12 point 2): each disk in its
//! own colour over light links on a near-black background, noise 3, blur
//! 1, found in every frame by its colour, identities fixed by the colours
//! (also at 2 frames/s, where motion prediction cannot follow), angles
//! against the truth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use modecap::detect::Detection;
use modecap::kinematics::angles::angles_from_tracks;
use modecap::pipeline::FrameOutcome;
use modecap::rig::Rig;
use modecap::synth::colour::{write_colour_frames, ColourScene};
use modecap::synth::{generate, SynthSpec, SynthSummary};
use modecap::track::{PointFlag, Tracks};
use std::collections::HashMap;
use std::path::Path;

/// Base blue, elbow red, tip green.
const COLOURS: [[u8; 3]; 3] = [[40, 70, 220], [215, 40, 35], [40, 190, 60]];

fn rig(targets: &str) -> Rig {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calibration/thesis-2link.toml"
    ))
    .unwrap()
    .replace("pixels_per_meter = 1000.0", "pixels_per_meter = 900.0")
    .replace("polarity = \"dark\"\nchannel = \"gray\"\n", targets);
    Rig::from_toml_str(&text, "thesis-2link-colour.toml").unwrap()
}

/// The twin (grey frames, truth) with its frames replaced by the colour
/// rendering of the same scenario.
fn colour_twin(r: &Rig, spec: &SynthSpec, dir: &Path) -> SynthSummary {
    let summary = generate(r, spec, dir, &|_, _| {}).unwrap();
    let n = write_colour_frames(r, spec, &COLOURS, ColourScene::default(), dir).unwrap();
    assert_eq!(n, summary.frames_written);
    summary
}

fn truth_px(dir: &Path) -> HashMap<(u64, usize), [f64; 2]> {
    common::read_truth_px(&dir.join("truth.csv"))
}

/// Detect every frame (the rig's source options: its colours) and track.
fn detect_and_track(dir: &Path, r: &Rig) -> (Vec<(u64, Vec<Detection>)>, Tracks) {
    detect_and_track_input(&dir.join("frames"), r)
}

/// [`detect_and_track`] on any input (a sequence, a video).
fn detect_and_track_input(input: &Path, r: &Rig) -> (Vec<(u64, Vec<Detection>)>, Tracks) {
    let opts = modecap::source::SourceOptions::for_rig(r, None, None);
    let mut seen = Vec::new();
    let tracks = common::tracking::detect_and_track_with(input, &opts, r, &mut |o| {
        if let FrameOutcome::Detected(d) = o {
            seen.push((d.frame, d.targets.clone()));
        }
    });
    (seen, tracks)
}

/// Every target in every frame, each tagged with its own colour and on its
/// own truth; returns the centroid RMS (px).
fn check_detections(
    seen: &[(u64, Vec<Detection>)],
    truth: &HashMap<(u64, usize), [f64; 2]>,
) -> f64 {
    let mut se = 0.0;
    let mut n = 0;
    for (f, targets) in seen {
        assert_eq!(targets.len(), 3, "frame {f}: {targets:?}");
        for t in targets {
            let k = t.color.expect("a colour target carries its colour");
            let p = truth[&(*f, k)];
            let e2 = (t.x_px - p[0]).powi(2) + (t.y_px - p[1]).powi(2);
            assert!(e2 < 0.25, "frame {f} colour {k}: {t:?} vs truth {p:?}");
            se += e2;
            n += 1;
        }
    }
    (se / n as f64).sqrt()
}

/// Identities from the tracks: every point measured and on its own truth;
/// returns the joint-angle RMS per joint (rad).
fn check_tracks(tracks: &Tracks, summary: &SynthSummary, dir: &Path, posture: &[f64]) -> Vec<f64> {
    let truth = truth_px(dir);
    assert_eq!(tracks.frame_count(), summary.frames_written);
    for (k, track) in tracks.points.iter().enumerate() {
        for (i, p) in track.iter().enumerate() {
            let f = tracks.frames[i];
            let t = truth[&(f, k)];
            assert_eq!(p.flag, PointFlag::Measured, "frame {f} target {k}");
            assert!(
                (p.x_px - t[0]).hypot(p.y_px - t[1]) < 0.5,
                "frame {f}: identity {k} at {p:?}, its truth {t:?}"
            );
        }
    }
    let ja = angles_from_tracks(tracks, &summary.camera, None).unwrap();
    let q_true = common::read_truth_angles(&dir.join("truth_angles.csv"));
    (0..2)
        .map(|j| {
            let q_m = ja.posture_deg[j].to_radians();
            let se: f64 = tracks
                .frames
                .iter()
                .enumerate()
                .map(|(k, f)| (q_m + ja.q_rad[j][k] - posture[j] - q_true[f][j]).powi(2))
                .sum();
            (se / tracks.frame_count() as f64).sqrt()
        })
        .collect()
}

/// The colour twin's recording at `posture` with joint motion `motion_rad`,
/// `duration_s` at `rate_hz`: 480x360, noise 3, blur 1.
fn colour_spec(
    posture: &[f64],
    motion_rad: [f64; 2],
    duration_s: f64,
    rate_hz: f64,
    seed: u64,
) -> SynthSpec {
    let mut spec = SynthSpec::new(posture.to_vec(), motion_rad.to_vec(), duration_s, rate_hz);
    spec.width_px = 480;
    spec.height_px = 360;
    spec.noise_grey = 3.0;
    spec.blur_px = 1.0;
    spec.seed = seed;
    spec
}

#[test]
fn colour_targets_found_by_colour_with_identities_and_angles_from_the_twin() {
    let r = rig("order = [\"blue\", \"red\", \"green\"]\n");
    let dir = tempfile::tempdir().unwrap();
    let posture = vec![20f64.to_radians(), 131.38f64.to_radians()];
    let spec = colour_spec(&posture, [0.05, 0.03], 1.2, 29.0, 12);
    let summary = colour_twin(&r, &spec, dir.path());
    let (seen, tracks) = detect_and_track(dir.path(), &r);
    assert_eq!(seen.len(), summary.frames_written);
    let rms = check_detections(&seen, &truth_px(dir.path()));
    let angles = check_tracks(&tracks, &summary, dir.path(), &posture);
    println!(
        "colour twin, noise 3, blur 1: centroid RMS {rms:.4} px over {} frames, angle RMS {angles:?} rad",
        seen.len()
    );
    assert!(rms <= 0.03, "centroid RMS {rms} px");
    assert!(angles.iter().all(|e| *e < 2e-4), "{angles:?}");
}

#[test]
fn colours_keep_identities_at_two_frames_per_second() {
    // snapshots half a second apart of a large swing: the tip moves tens
    // of px between frames, in no predictable direction
    let r = rig("order = [\"blue\", \"red\", \"green\"]\n");
    let dir = tempfile::tempdir().unwrap();
    let posture = vec![20f64.to_radians(), 131.38f64.to_radians()];
    let spec = colour_spec(&posture, [0.2, -0.25], 8.0, 2.0, 13);
    let summary = colour_twin(&r, &spec, dir.path());
    let truth = truth_px(dir.path());
    let step: f64 = (1..summary.frame_count as u64)
        .map(|f| {
            let (a, b) = (truth[&(f - 1, 2)], truth[&(f, 2)]);
            (a[0] - b[0]).hypot(a[1] - b[1])
        })
        .fold(0.0, f64::max);
    assert!(
        step > 40.0,
        "the tip moves at most {step} px between frames"
    );
    let (seen, tracks) = detect_and_track(dir.path(), &r);
    let rms = check_detections(&seen, &truth);
    let angles = check_tracks(&tracks, &summary, dir.path(), &posture);
    println!(
        "colour twin at 2 frames/s (tip steps up to {step:.0} px): centroid RMS {rms:.4} px, angle RMS {angles:?} rad"
    );
    assert!(rms <= 0.03, "centroid RMS {rms} px");
    assert!(angles.iter().all(|e| *e < 2e-4), "{angles:?}");
}

#[test]
fn one_colour_for_every_target_is_found_by_it() {
    // `color`: all three disks red, identities from the chain as in grey
    let r = rig("color = \"red\"\n");
    let dir = tempfile::tempdir().unwrap();
    let posture = vec![20f64.to_radians(), 131.38f64.to_radians()];
    let spec = colour_spec(&posture, [0.05, 0.03], 0.5, 29.0, 14);
    generate(&r, &spec, dir.path(), &|_, _| {}).unwrap();
    write_colour_frames(
        &r,
        &spec,
        &[COLOURS[1]; 3],
        ColourScene::default(),
        dir.path(),
    )
    .unwrap();
    let (seen, _) = detect_and_track(dir.path(), &r);
    let truth = truth_px(dir.path());
    for (f, targets) in &seen {
        assert_eq!(targets.len(), 3, "frame {f}");
        for t in targets {
            assert_eq!(t.color, None);
            let d = (0..3)
                .map(|k| (t.x_px - truth[&(*f, k)][0]).hypot(t.y_px - truth[&(*f, k)][1]))
                .fold(f64::INFINITY, f64::min);
            assert!(d < 0.1, "frame {f}: {t:?} is {d} px from every target");
        }
    }
}

/// The mean error (x, y) and the per-axis RMS of the detections against
/// the truth, each detection matched by its colour.
fn bias_and_rms(
    seen: &[(u64, Vec<Detection>)],
    truth: &HashMap<(u64, usize), [f64; 2]>,
) -> ([f64; 2], f64) {
    let (mut sx, mut sy, mut ss, mut n) = (0.0, 0.0, 0.0, 0.0);
    for (f, targets) in seen {
        for t in targets {
            let p = truth[&(*f, t.color.unwrap())];
            let (dx, dy) = (t.x_px - p[0], t.y_px - p[1]);
            sx += dx;
            sy += dy;
            ss += dx * dx + dy * dy;
            n += 1.0;
        }
    }
    ([sx / n, sy / n], (ss / (2.0 * n)).sqrt())
}

/// A 4:2:0 colour video: the colour twin's frames encoded by ffmpeg to
/// H.264 (libx264, yuv420p: chroma at half resolution in x and y, which
/// is all the colour image reads), decoded and detected by the colours of
/// an `order`: every target in every frame within 0.5 px, identities by
/// colour. Lossless (CRF 0) isolates the subsampling: 0.018 px per axis,
/// angles 1.3e-4 rad; CRF 18 (a good camera's quality) adds the codec's
/// chroma quantisation: 0.076 px, 8.1e-4 rad (measured; BENCHMARKS.md).
#[test]
fn colour_video_h264_yuv420p() {
    let ffmpeg_ok = std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ffmpeg_ok || !cfg!(feature = "ffmpeg") {
        common::skip("ffmpeg is not on PATH, or modecap was built without video");
        return;
    }
    let r = rig("order = [\"blue\", \"red\", \"green\"]\n");
    let dir = tempfile::tempdir().unwrap();
    let posture = vec![20f64.to_radians(), 131.38f64.to_radians()];
    let spec = colour_spec(&posture, [0.05, 0.03], 0.6, 29.0, 15);
    let summary = colour_twin(&r, &spec, dir.path());
    let truth = truth_px(dir.path());
    // CRF, largest per-axis RMS (px), largest joint-angle RMS (rad)
    for (crf, max_rms_px, max_angle_rad) in [("0", 0.025, 2e-4), ("18", 0.1, 1.2e-3)] {
        let video = dir.path().join(format!("colour-crf{crf}.mp4"));
        let st = std::process::Command::new("ffmpeg")
            .args(["-loglevel", "error", "-y", "-framerate", "29", "-i"])
            .arg(dir.path().join("frames/frame_%06d.png"))
            .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", crf])
            .arg(&video)
            .status()
            .unwrap();
        assert!(st.success());
        let (seen, tracks) = detect_and_track_input(&video, &r);
        assert_eq!(seen.len(), summary.frames_written);
        check_detections(&seen, &truth);
        let (bias, rms) = bias_and_rms(&seen, &truth);
        let angles = check_tracks(&tracks, &summary, dir.path(), &posture);
        println!(
            "colour twin as H.264 yuv420p CRF {crf}: {rms:.4} px RMS per axis, mean error x {:.4} y {:.4} px over {} frames, angle RMS {angles:?} rad",
            bias[0],
            bias[1],
            seen.len()
        );
        assert!(rms <= max_rms_px, "CRF {crf}: {rms} px");
        assert!(
            angles.iter().all(|e| *e <= max_angle_rad),
            "CRF {crf}: {angles:?}"
        );
    }
}
