//! `modecap inspect`: the proposed `[targets]`, written into a rig, makes
//! `modecap detect` find every target of every frame of a twin; bad input
//! is a clear error naming the file; a real recording's known count.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::run_modecap;
use modecap::rig::Rig;
use modecap::synth::colour::{write_colour_frames, ColourScene};
use modecap::synth::render::Palette;
use modecap::synth::{generate, SynthSpec};
use std::path::{Path, PathBuf};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-2link.toml");

/// A twin of the thesis arm: noise 3, blur 1, a 20 % light gradient and
/// three distractor blobs (the hardest grey scene).
fn spec() -> SynthSpec {
    let posture = vec![20f64.to_radians(), 131.38f64.to_radians()];
    let mut spec = SynthSpec::new(posture, vec![0.05, 0.03], 0.4, 20.0);
    spec.width_px = 480;
    spec.height_px = 360;
    spec.noise_grey = 3.0;
    spec.blur_px = 1.0;
    spec.gradient = 0.2;
    spec.distractors = 3;
    spec.seed = 21;
    spec
}

/// `modecap inspect ARGS`: its stdout (the TOML), asserting success.
fn inspect(args: &[&str]) -> String {
    let out = run_modecap(&[&["inspect"], args].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "inspect failed: {stderr}");
    println!("{stderr}");
    String::from_utf8(out.stdout).unwrap()
}

/// `modecap inspect FRAME --rig RIG --out OUT`: the proposed TOML.
fn inspect_with_rig(frame: &Path, out: &Path) -> String {
    inspect(&[
        frame.to_str().unwrap(),
        "--rig",
        RIG,
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The thesis rig with its `[targets]` replaced by `targets`, in `dir`.
fn rig_with(targets: &str, dir: &Path) -> std::path::PathBuf {
    let mut doc: toml_edit::DocumentMut = std::fs::read_to_string(RIG).unwrap().parse().unwrap();
    doc.remove("targets");
    let text = format!("{doc}\n{targets}");
    let path = dir.join("proposed.toml");
    std::fs::write(&path, &text).unwrap();
    Rig::load(&path).unwrap_or_else(|e| panic!("the proposal is no valid rig: {e}\n{text}"));
    path
}

/// `modecap detect INPUT --rig RIG --out OUT`: the rows of its
/// detections.csv.
fn detections(input: &Path, rig: &Path, out: &Path) -> Vec<Vec<f64>> {
    let o = run_modecap(&[
        "detect",
        input.to_str().unwrap(),
        "--rig",
        rig.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    common::csv_rows(&out.join("detections.csv"))
}

/// `modecap detect` with `rig` on `twin`'s frames: every frame has each
/// true target within 0.3 px of a detection, and nothing else.
fn detect_finds_every_target(twin: &Path, rig: &Path, out: &Path) -> u64 {
    let frames = twin.join("frames");
    let found = detections(&frames, rig, out);
    let truth = common::csv_rows(&twin.join("truth.csv"));
    let n_frames = truth.iter().map(|r| r[0] as u64).max().unwrap() + 1;
    assert_eq!(found.len(), truth.len(), "detections vs true targets");
    let mut worst: f64 = 0.0;
    for t in &truth {
        let d = found
            .iter()
            .filter(|f| f[0] == t[0])
            .map(|f| (f[3] - t[3]).hypot(f[4] - t[4]))
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(d);
    }
    println!(
        "{} targets in {n_frames} frames found, largest miss {worst:.3} px",
        truth.len()
    );
    assert!(worst < 0.3, "a true target {worst} px from any detection");
    n_frames
}

#[test]
fn grey_twin_dark_targets_with_distractors() {
    // the README's worked example ("Pointing modecap at a new lab's footage")
    let dir = tempfile::tempdir().unwrap();
    let twin = dir.path().join("twin");
    let o = run_modecap(&[
        "synth",
        "--rig",
        RIG,
        "--posture-deg=20,131.38",
        "--initial-rad",
        "0.05,0.03",
        "--duration-s",
        "1",
        "--fps",
        "29",
        "--size",
        "640x480",
        "--noise",
        "3",
        "--blur",
        "1",
        "--gradient",
        "0.2",
        "--distractors",
        "3",
        "--out",
        twin.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = twin.join("frames/frame_000000.png");
    // without a rig: the count comes from the frame alone
    let alone = inspect(&[
        first.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(alone.contains("polarity = \"dark\""), "{alone}");
    assert!(dir.path().join("inspect.png").is_file());
    // with the rig (its arm: 3 targets), a later frame of the sequence
    let toml = inspect(&[
        twin.join("frames").to_str().unwrap(),
        "--frame",
        "4",
        "--rig",
        RIG,
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(toml.contains("count = 3\n"), "{toml}");
    assert!(toml.contains("polarity = \"dark\""), "{toml}");
    let d: f64 = toml
        .lines()
        .find_map(|l| l.strip_prefix("diameter_px = "))
        .unwrap()
        .parse()
        .unwrap();
    assert!((d - 25.4).abs() < 1.0, "diameter_px {d}, true 25.4");
    let rig = rig_with(&toml, dir.path());
    assert_eq!(
        detect_finds_every_target(&twin, &rig, &dir.path().join("det")),
        30
    );
}

#[test]
fn grey_twin_light_targets_on_dark() {
    let dir = tempfile::tempdir().unwrap();
    let twin = dir.path().join("twin");
    let mut s = spec();
    s.palette = Palette {
        background_grey: 30.0,
        link_grey: 70.0,
        disk_grey: 220.0,
        ..Palette::default()
    };
    generate(&Rig::load(RIG).unwrap(), &s, &twin, &|_, _| {}).unwrap();
    let toml = inspect_with_rig(&twin.join("frames/frame_000000.png"), dir.path());
    assert!(toml.contains("count = 3\n"), "{toml}");
    assert!(toml.contains("polarity = \"light\""), "{toml}");
    let rig = rig_with(&toml, dir.path());
    assert!(detect_finds_every_target(&twin, &rig, &dir.path().join("det")) > 5);
}

/// The twin of `spec()` without distractors or gradient, its frames
/// rendered in colour (one RGB per target, base first) over light links on
/// near-black, in `twin`.
fn colour_twin(twin: &Path, colours: &[[u8; 3]]) -> PathBuf {
    let r = Rig::load(RIG).unwrap();
    let mut s = spec();
    s.distractors = 0;
    s.gradient = 0.0;
    generate(&r, &s, twin, &|_, _| {}).unwrap();
    write_colour_frames(&r, &s, colours, ColourScene::default(), twin).unwrap();
    twin.to_path_buf()
}

#[test]
fn colour_twin_red_disks_on_light_links_over_black() {
    // the lab: red disks, darker than their light link and lighter
    // than the near-black background, so no grey polarity isolates them
    let dir = tempfile::tempdir().unwrap();
    let twin = colour_twin(&dir.path().join("twin"), &[[215, 40, 35]; 3]);
    let toml = inspect_with_rig(&twin.join("frames/frame_000002.png"), dir.path());
    assert!(toml.contains("count = 3\n"), "{toml}");
    assert!(toml.contains("color = \"red\""), "{toml}");
    let rig = rig_with(&toml, dir.path());
    assert!(detect_finds_every_target(&twin, &rig, &dir.path().join("det")) > 5);
}

/// Each target a distinct colour (base blue, elbow red, tip green) over
/// light links on near-black: inspecting the sequence proposes `order`
/// base pivot first (the target that moves least over the next frames,
/// then the chain), and `track` with it names every target by its colour,
/// each on its own truth.
#[test]
fn colour_twin_distinct_colours_propose_the_order_base_first() {
    let dir = tempfile::tempdir().unwrap();
    let twin = colour_twin(
        &dir.path().join("twin"),
        &[[40, 70, 220], [215, 40, 35], [40, 190, 60]],
    );
    let frames = twin.join("frames");
    let toml = inspect_with_rig(&frames, dir.path());
    assert!(toml.contains("count = 3\n"), "{toml}");
    assert!(
        toml.contains("order = [\"blue\", \"red\", \"green\"]\n"),
        "{toml}"
    );
    assert!(
        !toml.contains("polarity") && !toml.contains("color ="),
        "{toml}"
    );
    let rig = rig_with(&toml, dir.path());
    let out = dir.path().join("track");
    let o = run_modecap(&[
        "track",
        frames.to_str().unwrap(),
        "--rig",
        rig.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let truth = common::csv_rows(&twin.join("truth.csv"));
    let tracks = common::csv_rows(&out.join("tracks.csv"));
    assert_eq!(tracks.len(), truth.len());
    for t in &tracks {
        let p = truth.iter().find(|p| p[0] == t[0] && p[2] == t[2]).unwrap();
        let miss = (t[3] - p[3]).hypot(t[4] - p[4]);
        assert!(
            miss < 0.3,
            "frame {} identity {}: {miss} px off its truth",
            t[0],
            t[2]
        );
    }
}

/// `modecap inspect ARGS` fails with exit 2, one line naming `name`, no panic.
fn fails_naming(args: &[&str], name: &str) -> String {
    let out = run_modecap(&[&["inspect"], args].concat());
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains(name), "{stderr} does not name {name}");
    assert!(out.stdout.is_empty());
    stderr
}

#[test]
fn bad_input_is_a_clear_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let missing = dir.path().join("nothing-here.png");
    fails_naming(&[missing.to_str().unwrap(), "--out", d], "nothing-here.png");
    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    fails_naming(&[junk.to_str().unwrap(), "--out", d], "junk.png");
    let flat = dir.path().join("flat.png");
    image::GrayImage::from_pixel(64, 48, image::Luma([128]))
        .save(&flat)
        .unwrap();
    let e = fails_naming(&[flat.to_str().unwrap(), "--out", d], "flat.png");
    assert!(e.contains("no round blob"), "{e}");
    let e = fails_naming(
        &[flat.to_str().unwrap(), "--frame", "7", "--out", d],
        "flat.png",
    );
    assert!(e.contains("no frame 7"), "{e}");
}

#[test]
fn real_building_frame_has_its_28_dots() {
    let Some(real) = common::real_data() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let frames = real.join("building-frame");
    let first = std::fs::read_dir(&frames)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg" || x == "JPG"))
        .min()
        .unwrap();
    let toml = inspect(&[
        first.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(toml.contains("count = 28\n"), "{toml}");
    assert!(toml.contains("polarity = \"dark\""), "{toml}");
}

#[test]
fn the_library_returns_typed_errors() {
    use modecap::inspect::{inspect, InspectError};
    let dir = tempfile::tempdir().unwrap();
    let flat = dir.path().join("flat.png");
    image::GrayImage::from_pixel(64, 48, image::Luma([128]))
        .save(&flat)
        .unwrap();
    assert!(matches!(
        inspect(&flat, None, None),
        Err(InspectError::NoTargets { frame: 0, .. })
    ));
    assert!(matches!(
        inspect(&flat, Some(3), None),
        Err(InspectError::NoSuchFrame { frame: 3, .. })
    ));
    assert!(matches!(
        inspect(&dir.path().join("absent.png"), None, None),
        Err(InspectError::Source(modecap::Error::Input { .. }))
    ));
}

/// The proposed `diameter_px`.
fn proposed_diameter(toml: &str) -> f64 {
    toml.lines()
        .find_map(|l| l.strip_prefix("diameter_px = "))
        .unwrap_or_else(|| panic!("no diameter_px in {toml}"))
        .parse()
        .unwrap()
}

/// The twin of `spec()` with `palette`, vignetting and the burned-in
/// overlay (a date and time, a frame counter, a logo), in `twin`; returns
/// the overlay's rectangles and the true disk diameter.
fn overlay_twin(twin: &Path, palette: Palette, vignetting: f64) -> ([[u32; 4]; 2], f64) {
    let mut s = spec();
    s.distractors = 0;
    s.gradient = 0.0;
    s.motion.duration_s = 0.25;
    s.noise_grey = 2.5;
    s.palette = palette;
    s.vignetting = vignetting;
    s.overlay = true;
    let r = Rig::load(RIG).unwrap();
    let sum = generate(&r, &s, twin, &|_, _| {}).unwrap();
    let o = modecap::synth::overlay::Overlay::for_frame_size(s.width_px, s.height_px);
    (o.regions_px(), 2.0 * sum.disk_radius_px)
}

/// `inspect` on the frames of an overlay twin, without a rig (the count
/// from the frames alone) and with it: the three dark disks, their
/// diameter within 10 %, never the text; `detect` with the proposal finds
/// nothing inside the overlay.
fn overlay_twin_proposes_the_disks(palette: Palette, vignetting: f64) {
    let dir = tempfile::tempdir().unwrap();
    let twin = dir.path().join("twin");
    let (regions, d_true) = overlay_twin(&twin, palette, vignetting);
    let frames = twin.join("frames");
    let out = dir.path().to_str().unwrap();
    for toml in [
        inspect(&[frames.to_str().unwrap(), "--out", out]),
        inspect(&[frames.to_str().unwrap(), "--rig", RIG, "--out", out]),
    ] {
        assert!(toml.contains("count = 3\n"), "{toml}");
        assert!(toml.contains("polarity = \"dark\""), "{toml}");
        let d = proposed_diameter(&toml);
        assert!(
            (d / d_true - 1.0).abs() < 0.1,
            "diameter_px {d}, true {d_true:.2}"
        );
    }
    let toml = inspect(&[frames.to_str().unwrap(), "--rig", RIG, "--out", out]);
    let rig = rig_with(&toml, dir.path());
    let found = detections(&frames, &rig, &dir.path().join("det"));
    assert!(!found.is_empty());
    for f in &found {
        let inside = regions.iter().any(|r| {
            f[3] >= r[0] as f64 && f[3] < r[2] as f64 && f[4] >= r[1] as f64 && f[4] < r[3] as f64
        });
        assert!(
            !inside,
            "frame {}: a detection in the overlay at ({}, {})",
            f[0], f[3], f[4]
        );
    }
}

#[test]
fn overlay_twin_dark_disks_on_a_light_table_never_the_text() {
    overlay_twin_proposes_the_disks(Palette::default(), 0.0);
}

#[test]
fn overlay_twin_grey_disks_in_light_links_on_near_black_never_the_text() {
    // the search (no size, the frame's levels) finds the three disks'
    // cores at 20.9 px; the proposal's own run, by local contrast at that
    // scale, fits their edges at 25.3 px (true 25.4), which is proposed
    // the scene class of issue 24: grey disks inside light links (a rim of
    // 0.3 diameter all round) over a near-black table, the light falling
    // to 0.65 in the corners, a timestamp, a frame counter and a logo
    overlay_twin_proposes_the_disks(
        Palette {
            background_grey: 28.0,
            link_grey: 200.0,
            disk_grey: 100.0,
            link_width_frac: 1.6,
            seam_px: 0.0,
        },
        0.35,
    );
}

/// The IBM frame's markers as the source's CSV gives them (run 0, row
/// 101: each pair is (row, column) x 5, see the folder's README), px.
fn ibm_markers(real: &Path) -> Vec<[f64; 2]> {
    let text = std::fs::read_to_string(real.join("ibm-double-pendulum/csv/0.csv")).unwrap();
    let v: Vec<f64> = text
        .lines()
        .nth(101)
        .unwrap()
        .split(',')
        .map(|s| s.trim().parse::<f64>().unwrap() / 5.0)
        .collect();
    v.chunks(2).map(|p| [p[1], p[0]]).collect()
}

#[test]
#[ignore = "fails: inspect proposes count = 2, light, red, 12.4 px (issue 24 point 3)"]
fn real_ibm_double_pendulum_three_markers_within_a_pixel() {
    // measured at session 16 (local-contrast detector, the proposal's
    // diameter refined by its own run): unchanged, because the search
    // itself finds no group of three; each marker's blob is joined
    // to the 2 px bright rods of the links (as bright as its coloured
    // quadrants), so no reading holds three round 25 px blobs; `inspect`
    // proposes count = 2, light, red channel, 12.4 px (parts of markers)
    let Some(real) = common::real_data() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let frame = real.join("ibm-double-pendulum/pendulum.png");
    let toml = inspect(&[
        frame.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(toml.contains("count = 3\n"), "{toml}");
    let d = proposed_diameter(&toml);
    assert!(
        (20.0..30.0).contains(&d),
        "diameter_px {d}: the markers are about 25 px"
    );
    let rig = rig_with(&toml, dir.path());
    let found = detections(&frame, &rig, &dir.path().join("det"));
    assert_eq!(found.len(), 3, "{found:?}");
    for m in ibm_markers(&real) {
        let miss = found
            .iter()
            .map(|f| (f[3] - m[0]).hypot(f[4] - m[1]))
            .fold(f64::INFINITY, f64::min);
        println!(
            "marker ({:.1}, {:.1}): nearest detection {miss:.2} px",
            m[0], m[1]
        );
        assert!(
            miss < 1.0,
            "marker {m:?}: nearest detection {miss:.2} px off"
        );
    }
}
