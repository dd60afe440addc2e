//! Detection (issue 4, "Frames in, targets out"): sub-pixel accuracy, pixel
//! locking, distractors, counts and windows, the pipeline's thread
//! independence, the real building frame and the `detect` CLI. The frame
//! sources and videos are in tests/source.rs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use modecap::kinematics::angles::chain_angles_rad;

use common::frames::{detector, moving_disk, run_all};
use common::modecap;
use common::render::{render, Bar, Disk, Scene};
use modecap::detect::{Detector, Reason};
use modecap::pipeline::FrameOutcome;
use modecap::rig::Rig;
use modecap::source::{self, SourceOptions};
use rand::{Rng, SeedableRng};

/// Match each true disk to the nearest detection; returns the errors (dx, dy).
fn match_errors(disks: &[Disk], found: &[modecap::detect::Detection]) -> Vec<(f64, f64)> {
    disks
        .iter()
        .map(|d| {
            let t = found
                .iter()
                .min_by(|a, b| {
                    let da = (a.x_px - d.x).hypot(a.y_px - d.y);
                    let db = (b.x_px - d.x).hypot(b.y_px - d.y);
                    da.total_cmp(&db)
                })
                .unwrap_or_else(|| panic!("no detection for disk at ({}, {})", d.x, d.y));
            (t.x_px - d.x, t.y_px - d.y)
        })
        .collect()
}

fn rms(e: &[(f64, f64)]) -> f64 {
    // per-axis RMS (the figure the thesis quotes)
    (e.iter().map(|(x, y)| x * x + y * y).sum::<f64>() / (2 * e.len()) as f64).sqrt()
}

/// A grid of disks at given fractional offsets, optional bars touching them.
fn grid_scene(
    seed: u64,
    n: usize,
    noise: f64,
    gradient: f64,
    bars: bool,
    offsets: &mut dyn FnMut(usize) -> (f64, f64, f64),
) -> Scene {
    let cols = 6;
    let pitch = 64.0;
    let rows = n.div_ceil(cols);
    let mut sc = Scene::new((cols as f64 * pitch) as u32, (rows as f64 * pitch) as u32);
    sc.noise_sigma = noise;
    sc.gradient = gradient;
    sc.seed = seed;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
    for i in 0..n {
        let (fx, fy, r) = offsets(i);
        let cx = (i % cols) as f64 * pitch + pitch / 2.0 + fx;
        let cy = (i / cols) as f64 * pitch + pitch / 2.0 + fy;
        sc.disks.push(Disk {
            x: cx,
            y: cy,
            r,
            reflectance: 0.1,
        });
        if bars {
            // one or two grey link bars from the disk centre outwards
            let k = 1 + (i % 2);
            let a0: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            for j in 0..k {
                sc.bars.push(Bar {
                    x: cx,
                    y: cy,
                    angle: a0 + j as f64 * 2.4,
                    length: r + 14.0,
                    half_width: 0.3 * r,
                    reflectance: 0.6,
                });
            }
        }
    }
    sc
}

#[test]
fn subpixel_noise_free_at_fractional_positions_in_both_directions() {
    // offsets -0.375 .. 0.375 in x and y, both signs, radius 11, blur 1
    let offs = [-0.375, -0.25, -0.125, 0.0, 0.125, 0.25, 0.375];
    let pairs: Vec<(f64, f64)> = offs
        .iter()
        .flat_map(|&x| offs.iter().map(move |&y| (x, y)))
        .collect();
    let mut f = |i: usize| (pairs[i].0, pairs[i].1, 11.0);
    let sc = grid_scene(1, pairs.len(), 0.0, 0.0, false, &mut f);
    let img = render(&sc);
    let det = detector(22.0, None);
    let found = det.detect(&img).targets;
    assert_eq!(found.len(), sc.disks.len());
    let e = match_errors(&sc.disks, &found);
    let worst = e
        .iter()
        .map(|(x, y)| x.abs().max(y.abs()))
        .fold(0.0, f64::max);
    // 8-bit quantisation of a noise-free render is the only error source:
    // it is far below the 0.015 px target
    assert!(worst < 0.005, "worst error {worst:.4} px");
    // the error does not follow the offset's sign (no pull to pixel centres)
    for ((dx, dy), (fx, fy)) in e.iter().zip(&pairs) {
        assert!(
            dx.abs() < 0.005 && dy.abs() < 0.005,
            "offset ({fx}, {fy}): error ({dx:.4}, {dy:.4})"
        );
    }
}

/// `n` random (dx, dy, radius): offsets in [-0.5, 0.5) px, radii 9-14 px.
fn fractional_offsets_and_radii(seed: u64, n: usize) -> Vec<(f64, f64, f64)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-0.5..0.5),
                rng.gen_range(9.0..14.0),
            )
        })
        .collect()
}

/// The accuracy case: noise 3, blur 1, 20 % illumination gradient,
/// radii 9-14 px, grey link bars touching the disks. Target 0.015 px RMS
/// (CRLB about 0.0075 px).
#[test]
fn subpixel_rms_with_bars_noise_blur_and_gradient() {
    let params = fractional_offsets_and_radii(42, 60);
    let mut f = |i: usize| params[i];
    let sc = grid_scene(7, params.len(), 3.0, 0.2, true, &mut f);
    let img = render(&sc);
    let det = detector(23.0, None);
    let a = det.detect(&img);
    assert_eq!(
        a.targets.len(),
        sc.disks.len(),
        "rejected: {:?}",
        a.rejected
    );
    let e = match_errors(&sc.disks, &a.targets);
    let r = rms(&e);
    eprintln!("sub-pixel RMS with bars, noise 3, blur 1, gradient 20 %: {r:.4} px");
    assert!(r < 0.015, "RMS {r:.4} px");

    // the thesis's binary "centre of black density" on the same frame is far worse
    let lv = &a.levels;
    let blob_centres: Vec<modecap::detect::Detection> = {
        let mask = lv.mask(&img);
        sc.disks
            .iter()
            .map(|d| {
                let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
                for y in (d.y - d.r - 16.0) as u32..(d.y + d.r + 16.0) as u32 {
                    for x in (d.x - d.r - 16.0) as u32..(d.x + d.r + 16.0) as u32 {
                        if (x as f64 - d.x).hypot(y as f64 - d.y) < d.r + 15.0
                            && mask[(y * img.width() + x) as usize]
                        {
                            n += 1.0;
                            sx += x as f64;
                            sy += y as f64;
                        }
                    }
                }
                modecap::detect::Detection {
                    x_px: sx / n,
                    y_px: sy / n,
                    area_px: n,
                    diameter_px: 0.0,
                    circularity: 0.0,
                    contrast: 0.0,
                    color: None,
                }
            })
            .collect()
    };
    let rb = rms(&match_errors(&sc.disks, &blob_centres));
    eprintln!("binary-mask centroid on the same frame: {rb:.4} px");
    assert!(
        rb > 2.0 * r,
        "the binary centroid ({rb:.4}) should be much worse than the fit ({r:.4})"
    );
    // and so is the background-subtracted grey-weighted centroid (fit = false)
    let weighted = Detector::new(modecap::detect::DetectorConfig {
        fit: false,
        ..det.config.clone()
    })
    .detect(&img);
    assert_eq!(weighted.targets.len(), sc.disks.len());
    let rw = rms(&match_errors(&sc.disks, &weighted.targets));
    eprintln!("grey-weighted centroid on the same frame: {rw:.4} px");
    assert!(rw > 2.0 * r, "weighted {rw:.4} vs fit {r:.4}");
}

/// Pixel locking: for uniformly random true positions the estimates'
/// fractional parts are uniform, and the error does not depend on where in
/// the pixel the centre lies.
#[test]
fn no_pixel_locking() {
    let params = fractional_offsets_and_radii(9, 120);
    let mut f = |i: usize| params[i];
    let sc = grid_scene(11, params.len(), 3.0, 0.2, false, &mut f);
    let img = render(&sc);
    let found = detector(23.0, None).detect(&img).targets;
    let e = match_errors(&sc.disks, &found);
    let mut hist = [0usize; 5];
    let mut bias = [(0.0f64, 0usize); 5];
    for (d, (ex, ey)) in sc.disks.iter().zip(&e) {
        for (truth, err) in [(d.x, ex), (d.y, ey)] {
            let est = truth + err;
            let frac = est - est.round() + 0.5; // 0..1, 0.5 = pixel centre
            hist[((frac * 5.0) as usize).min(4)] += 1;
            let tf = truth - truth.round() + 0.5;
            let b = &mut bias[((tf * 5.0) as usize).min(4)];
            b.0 += err;
            b.1 += 1;
        }
    }
    let n = 2 * sc.disks.len();
    for (k, &c) in hist.iter().enumerate() {
        // 48 expected per bin, Poisson sigma ~7: locking would pile values up
        // near the centre bin and empty the edge bins
        assert!(
            (25..=75).contains(&c),
            "fractional-part histogram {hist:?} (bin {k}, n {n})"
        );
    }
    for (k, &(s, c)) in bias.iter().enumerate() {
        let m = s / c.max(1) as f64;
        // mean error per fifth of a pixel: noise alone gives ~0.01/sqrt(48)
        assert!(m.abs() < 0.004, "bias {m:.4} px in bin {k}: {bias:?}");
    }
}

#[test]
fn distractors_are_not_targets_and_no_target_is_missed() {
    let mut sc = Scene::new(400, 300);
    sc.noise_sigma = 3.0;
    sc.gradient = 0.2;
    let targets = [
        (60.3, 70.6, 11.0),
        (200.8, 80.2, 11.0),
        (320.4, 200.7, 11.0),
        (120.1, 220.4, 11.0),
    ];
    for &(x, y, r) in &targets {
        sc.disks.push(Disk {
            x,
            y,
            r,
            reflectance: 0.1,
        });
    }
    // links between the targets (grey, touching both ends)
    for w in targets.windows(2) {
        let (a, b) = (w[0], w[1]);
        sc.bars.push(Bar {
            x: a.0,
            y: a.1,
            angle: (b.1 - a.1).atan2(b.0 - a.0),
            length: (b.0 - a.0).hypot(b.1 - a.1),
            half_width: 3.5,
            reflectance: 0.6,
        });
    }
    // a large dark blob, a faint smudge, a small speck
    sc.disks.push(Disk {
        x: 330.0,
        y: 60.0,
        r: 35.0,
        reflectance: 0.1,
    });
    sc.disks.push(Disk {
        x: 250.0,
        y: 250.0,
        r: 12.0,
        reflectance: 0.85,
    });
    sc.disks.push(Disk {
        x: 40.0,
        y: 250.0,
        r: 2.5,
        reflectance: 0.1,
    });
    let img = render(&sc);
    let a = detector(22.0, None).detect(&img);
    assert_eq!(
        a.targets.len(),
        4,
        "targets {:?}\nrejected {:?}",
        a.targets,
        a.rejected
    );
    let truth: Vec<Disk> = targets
        .iter()
        .map(|&(x, y, r)| Disk {
            x,
            y,
            r,
            reflectance: 0.1,
        })
        .collect();
    for (ex, ey) in match_errors(&truth, &a.targets) {
        assert!(
            ex.abs() < 0.05 && ey.abs() < 0.05,
            "error ({ex:.3}, {ey:.3})"
        );
    }
    let reasons: Vec<Reason> = a.rejected.iter().map(|r| r.reason).collect();
    assert!(reasons.contains(&Reason::TooLarge), "{reasons:?}");
    assert!(reasons.contains(&Reason::TooSmall), "{reasons:?}");
    // the smudge is not even thresholded (15 % darker than the background)
    assert!(a
        .rejected
        .iter()
        .all(|r| (r.x_px - 250.0).hypot(r.y_px - 250.0) > 15.0));

    // with a count, the same frame gives the same four
    let a2 = detector(22.0, Some(4)).detect(&img);
    assert_eq!(a2.targets.len(), 4);
    for (t, u) in a.targets.iter().zip(&a2.targets) {
        assert_eq!((t.x_px, t.y_px), (u.x_px, u.y_px));
    }
}

#[test]
fn with_a_count_imperfect_targets_are_kept_and_reported() {
    // one good disk, one mostly in shadow (below its upper third it is light grey):
    // without a count the shadowed one fails; with count = 2 both are kept
    let mut sc = Scene::new(200, 100);
    sc.noise_sigma = 2.0;
    sc.disks.push(Disk {
        x: 50.2,
        y: 50.4,
        r: 11.0,
        reflectance: 0.1,
    });
    sc.disks.push(Disk {
        x: 150.6,
        y: 50.3,
        r: 11.0,
        reflectance: 0.1,
    });
    let mut img = render(&sc);
    for y in 47..70 {
        for x in 130..171 {
            let p = img.get_pixel_mut(x, y);
            if p[0] < 100 {
                p[0] = 160;
            }
        }
    }
    let strict = detector(22.0, None).detect(&img);
    assert_eq!(strict.targets.len(), 1, "{:?}", strict.targets);
    let counted = detector(22.0, Some(2)).detect(&img);
    assert_eq!(counted.targets.len(), 2, "{:?}", counted.rejected);
    let err = counted.summary.max_size_error.unwrap();
    assert!(
        err > 0.1,
        "the summary says how far from the expected size: {err}"
    );
}

#[test]
fn light_targets_and_windows() {
    // light disks on a dark background, polarity = light
    let mut sc = Scene::new(160, 120);
    sc.background = 40.0;
    sc.disks.push(Disk {
        x: 50.3,
        y: 60.7,
        r: 10.0,
        reflectance: 5.0,
    });
    let img = render(&sc);
    let rig = Rig::from_toml_str(
        "[targets]\ndiameter_px = 20.0\npolarity = \"light\"\n",
        "t.toml",
    )
    .unwrap();
    let det = Detector::from_rig(&rig).unwrap();
    let a = det.detect(&img);
    assert_eq!(a.targets.len(), 1);
    assert!(
        (a.targets[0].x_px - 50.3).abs() < 0.01 && (a.targets[0].y_px - 60.7).abs() < 0.01,
        "{:?}",
        a.targets
    );
    // the tracker fast path: only inside a window
    let frame = source::Frame::from_image(3, 0.1, img);
    let w = modecap::detect::label::Rect {
        x0: 20,
        y0: 30,
        x1: 85,
        y1: 95,
    };
    let d = det.detect_in_windows(&frame, &[w, w]);
    assert_eq!(d.targets.len(), 1);
    assert!((d.targets[0].x_px - a.targets[0].x_px).abs() < 0.01);
    let none = det.detect_in_windows(
        &frame,
        &[modecap::detect::label::Rect {
            x0: 100,
            y0: 0,
            x1: 160,
            y1: 60,
        }],
    );
    assert!(none.targets.is_empty());
}

// ----- the pipeline ------------------------------------------------------------

#[test]
fn threads_do_not_change_the_results() {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..12u32 {
        let (img, _, _) = moving_disk(i, 140, 100);
        img.save(dir.path().join(format!("f{i:02}.png"))).unwrap();
    }
    let opts = SourceOptions {
        fps_default: Some(30.0),
        ..SourceOptions::default()
    };
    let show = |o: &[FrameOutcome]| format!("{o:?}");
    let (a, _) = run_all(dir.path(), &opts, 1);
    let (b, _) = run_all(dir.path(), &opts, 4);
    assert_eq!(show(&a), show(&b));
}

// ----- real recordings (skipped, saying so, when ../shared/real is absent) -----

/// Detection in one frame of `building-frame` (by file name) with its rig,
/// if the real recordings are present.
fn building_frame() -> Option<impl Fn(&str) -> modecap::detect::FrameDetections> {
    let dir = common::real_data()?.join("building-frame");
    let rig = Rig::from_toml_str(
        "[camera]\nfps = 22.67\n[targets]\ncount = 28\ndiameter_px = 20.0\n",
        "bf.toml",
    )
    .unwrap();
    let det = Detector::from_rig(&rig).unwrap();
    Some(move |name: &str| {
        let mut src = source::open(&dir.join(name), &SourceOptions::default()).unwrap();
        let f = src.next_pending().unwrap().resolve().unwrap();
        det.detect_frame(&f)
    })
}

#[test]
fn real_building_frame_finds_the_28_dots() {
    let Some(detect) = building_frame() else {
        return;
    };
    for name in ["IMG00001.jpg", "IMG00300.jpg"] {
        let d = detect(name);
        assert_eq!(d.targets.len(), 28, "{name}");
        // the dots are round and about the expected size
        assert!(
            d.summary.min_circularity.unwrap() > 0.8,
            "{name}: {:?}",
            d.summary
        );
        assert!(
            d.summary.max_size_error.unwrap() < 0.5,
            "{name}: {:?}",
            d.summary
        );
    }
}

/// During the hand passage of `building-frame` (frames 440-530) the dots
/// sit on small white patches with dark, smeared surroundings. A fit
/// stretched into them reported diameters up to 27.5 px (1.3x the median)
/// with centres off by 3.5 px, which made the tracker drop the points; a
/// stretched fit must be refused (moment fallback) instead.
#[test]
fn real_building_frame_fits_keep_the_dot_size() {
    let Some(detect) = building_frame() else {
        return;
    };
    let mut diameters = Vec::new();
    for i in (440..=530).step_by(3) {
        let name = format!("IMG{i:05}.jpg");
        let d = detect(&name);
        assert_eq!(d.targets.len(), 28, "{name}");
        diameters.extend(d.targets.iter().map(|t| (i, t.diameter_px)));
    }
    let mut ds: Vec<f64> = diameters.iter().map(|d| d.1).collect();
    ds.sort_by(f64::total_cmp);
    let median = ds[ds.len() / 2];
    let worst = diameters
        .iter()
        .max_by(|a, b| {
            (a.1 / median - 1.0)
                .abs()
                .total_cmp(&(b.1 / median - 1.0).abs())
        })
        .unwrap();
    assert!(
        (worst.1 / median - 1.0).abs() < 0.15,
        "frame {}: diameter {:.2} px vs median {median:.2}",
        worst.0,
        worst.1
    );
}

// ----- the CLI -------------------------------------------------------------------

#[test]
fn cli_detect_writes_csv_json_and_debug_frames_identically_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    for i in [0u32, 1, 2, 4, 5, 6, 7] {
        let (img, _, _) = moving_disk(i, 120, 90);
        img.save(frames.join(format!("img_{i:04}.png"))).unwrap();
    }
    std::fs::write(frames.join("img_0003.png"), b"garbage").unwrap();
    let rig = dir.path().join("rig.toml");
    std::fs::write(
        &rig,
        "[camera]\nfps = 25.0\n[targets]\ncount = 1\ndiameter_px = 20.0\n",
    )
    .unwrap();
    // both runs write debug frames (the JSON counts them)
    let run = |threads: &str, out: &str, debug: bool| {
        let mut c = modecap();
        c.arg("detect")
            .arg(&frames)
            .arg("--rig")
            .arg(&rig)
            .arg("--out")
            .arg(dir.path().join(out))
            .args(["--threads", threads]);
        if debug {
            c.arg("--debug-frames")
                .arg(dir.path().join("dbg"))
                .args(["--debug-every", "2"]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = run("1", "one", true);
    assert!(
        err.contains("8 frames read") && err.contains("1 skipped"),
        "{err}"
    );
    run("3", "three", true);
    for f in ["detections.csv", "frames.csv", "detect.json"] {
        let a = std::fs::read(dir.path().join("one").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("three").join(f)).unwrap();
        assert!(a == b, "{f} differs between --threads 1 and 3");
    }
    let csv = std::fs::read_to_string(dir.path().join("one/detections.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("frame,time_s,target,x_px,y_px,area_px"));
    assert_eq!(lines.count(), 7);
    let frames_csv = std::fs::read_to_string(dir.path().join("one/frames.csv")).unwrap();
    assert!(
        frames_csv.lines().any(|l| l.starts_with("3,,skipped")),
        "{frames_csv}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("one/detect.json")).unwrap())
            .unwrap();
    assert_eq!(json["frames_read"], 8);
    assert_eq!(json["frames_skipped"], 1);
    assert_eq!(json["timing"]["dropped_frames"], 1); // frame 3 is missing from the detected ones
    assert!(json["skipped"][0]["file"]
        .as_str()
        .unwrap()
        .ends_with("img_0003.png"));
    // debug frames: every 2nd frame read (read indices 0, 2, 4, 6 are frames
    // 0, 2, 4, 6; frame 3, read index 3, is the corrupt one)
    let dbg: Vec<_> = std::fs::read_dir(dir.path().join("dbg"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(dbg.len(), 4, "{dbg:?}");
    for f in [0, 2, 4, 6] {
        assert!(dir.path().join(format!("dbg/frame_{f:06}.png")).exists());
    }
}

#[test]
fn cli_detect_names_a_missing_input() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, "[targets]\ndiameter_px = 20.0\n").unwrap();
    let o = modecap()
        .arg("detect")
        .arg(dir.path().join("missing.mp4"))
        .arg("--rig")
        .arg(&rig)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("missing.mp4"), "{err}");
    assert!(!dir.path().join("out/detections.csv").exists());
}

/// What detection found on a twin recording, against its exact truth.
#[derive(Debug, Default)]
struct TwinScore {
    frames: usize,
    /// True targets with no detection within 2 px.
    missed: usize,
    /// Detections within 2 px of no true target.
    false_targets: usize,
    /// Per-axis RMS of the matched centres, px.
    rms_px: f64,
    /// Largest joint-angle error (relative angles from the centres), rad.
    max_angle_err_rad: f64,
    /// Largest distance of a matched centre from its truth, px.
    max_centre_err_px: f64,
}

/// The twin scene of issue 12's grey conditions: the thesis 2-link arm
/// (three targets) vibrating at 131 deg, 1000 px/m (links 277 px, disks
/// 25.4 px), 640 x 480 px, noise 3, blur 1, six frames; `scene` changes the spec, `light`
/// asks for light targets. Detects every frame with the rig's three keys
/// (`counted`: the count the arm implies, else none) and scores it
/// against the truth.
fn twin_score_with(
    scene: &dyn Fn(&mut modecap::synth::SynthSpec),
    light: bool,
    counted: bool,
) -> TwinScore {
    use modecap::synth::{render_frame, renderer_for, scenario, SynthSpec};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-2link.toml");
    let mut text = std::fs::read_to_string(path).unwrap();
    if light {
        text = text.replace("polarity = \"dark\"", "polarity = \"light\"");
    }
    let rig = Rig::from_toml_str(&text, path).unwrap();
    let mut spec = SynthSpec::new(
        vec![0.4, 131.38f64.to_radians()],
        vec![0.05, 0.03],
        5.0 / 29.0,
        29.0,
    );
    spec.noise_grey = 3.0;
    spec.blur_px = 1.0;
    scene(&mut spec);
    let sc = scenario::build(&rig, &spec).unwrap();
    let renderer = renderer_for(&spec, &sc);
    let mut det = Detector::from_rig(&rig).unwrap();
    if !counted {
        det.config.filter.count = None;
    }
    let mut s = TwinScore::default();
    let (mut ss, mut n) = (0.0, 0usize);
    for k in 0..sc.targets_px.len() {
        // what the frame shows: the mean of the centres over the exposure
        // (the centres at the frame time without motion blur)
        let poses = sc.exposure_poses(k);
        let truth: Vec<[f64; 2]> = (0..poses[0].len())
            .map(|j| {
                let n = poses.len() as f64;
                let x = poses.iter().map(|p| p[j][0]).sum::<f64>() / n;
                let y = poses.iter().map(|p| p[j][1]).sum::<f64>() / n;
                [x, y]
            })
            .collect();
        let truth = &truth;
        let img = render_frame(&renderer, &sc, k, spec.seed);
        let found = det.detect(&img).targets;
        s.frames += 1;
        let mut matched = Vec::new();
        for t in truth {
            match found
                .iter()
                .find(|d| (d.x_px - t[0]).hypot(d.y_px - t[1]) < 2.0)
            {
                Some(d) => {
                    ss += (d.x_px - t[0]).powi(2) + (d.y_px - t[1]).powi(2);
                    n += 2;
                    matched.push([d.x_px, d.y_px]);
                }
                None => s.missed += 1,
            }
        }
        s.false_targets += found
            .iter()
            .filter(|d| {
                truth
                    .iter()
                    .all(|t| (d.x_px - t[0]).hypot(d.y_px - t[1]) >= 2.0)
            })
            .count();
        if matched.len() == truth.len() {
            for (a, b) in chain_angles_rad(&matched)
                .iter()
                .zip(chain_angles_rad(truth))
            {
                s.max_angle_err_rad = s.max_angle_err_rad.max((a - b).abs());
            }
        }
    }
    s.rms_px = (ss / n.max(1) as f64).sqrt();
    s
}

fn twin_score(scene: &dyn Fn(&mut modecap::synth::SynthSpec), light: bool) -> TwinScore {
    twin_score_with(scene, light, true)
}

/// Issue 12 point 7's bar for every grey condition.
fn assert_twin_exact(name: &str, s: &TwinScore) {
    eprintln!("{name}: {s:?}");
    assert_eq!(s.missed, 0, "{name}: {s:?}");
    assert_eq!(s.false_targets, 0, "{name}: {s:?}");
    assert!(s.rms_px <= 0.03, "{name}: {s:?}");
    assert!(s.max_angle_err_rad <= 2e-4, "{name}: {s:?}");
}

#[test]
fn twin_default_scene_is_exact() {
    assert_twin_exact("default", &twin_score(&|_| {}, false));
}

/// Dark disks set in light links (a rim of 3 px) over a near-black table.
#[test]
fn twin_dark_disks_in_light_links_over_a_dark_table() {
    let s = twin_score(
        &|s| {
            s.palette.background_grey = 15.0;
            s.palette.link_grey = 210.0;
            s.palette.disk_grey = 80.0;
            s.palette.link_width_frac = 1.5;
        },
        false,
    );
    assert_twin_exact("dark disks in light links, dark table", &s);
}

/// Light disks set in dark links (a rim of 6 px) over a light table: the
/// tiles' levels come from the table, the disks differ from the link
/// around them (src/detect/ring.rs).
#[test]
fn twin_light_disks_in_dark_links_over_a_light_table() {
    let s = twin_score(
        &|s| {
            s.palette.background_grey = 220.0;
            s.palette.link_grey = 40.0;
            s.palette.disk_grey = 200.0;
            s.palette.link_width_frac = 1.5;
        },
        true,
    );
    assert_twin_exact("light disks in dark links, light table", &s);
}

#[test]
fn twin_light_disks_on_a_dark_table() {
    let s = twin_score(&light_disks_on_a_dark_table, true);
    assert_twin_exact("light disks, dark table", &s);
}

/// Vignetting (half the light lost in the corners) and a 20 % gradient.
#[test]
fn twin_vignetting() {
    let s = twin_score(
        &|s| {
            s.vignetting = 0.5;
            s.gradient = 0.2;
        },
        false,
    );
    assert_twin_exact("vignetting 0.5, gradient 0.2", &s);
}

/// Light disks on darker, narrow links over a dark table.
fn light_disks_on_a_dark_table(s: &mut modecap::synth::SynthSpec) {
    s.palette.background_grey = 30.0;
    s.palette.link_grey = 90.0;
    s.palette.disk_grey = 220.0;
}

/// A burned-in date, time, frame counter and logo (white strokes, black
/// outline), with no mask, for dark and light targets, with the count the
/// arm implies and without any count.
#[test]
fn twin_text_overlay_is_never_a_target() {
    for counted in [true, false] {
        let s = twin_score_with(&|s| s.overlay = true, false, counted);
        assert_twin_exact(&format!("text overlay, counted {counted}"), &s);
        let s = twin_score_with(
            &|s| {
                light_disks_on_a_dark_table(s);
                s.overlay = true;
            },
            true,
            counted,
        );
        assert_twin_exact(&format!("text overlay, light disks, counted {counted}"), &s);
    }
}

/// Cables and a stopwatch on the table.
#[test]
fn twin_clutter_is_never_a_target() {
    let s = twin_score(&|s| s.clutter = 3, false);
    assert_twin_exact("clutter", &s);
    let s = twin_score_with(&|s| s.clutter = 3, false, false);
    assert_twin_exact("clutter, no count", &s);
}

/// Motion blur (half the frame interval) in the default scene and in the
/// dark-table one. The truth is the mean of the centres over the exposure
/// (tests/synth.rs `motion_blur_is_centred_on_the_frame_time`): the arm's
/// curved, accelerating path puts it up to a few hundredths of a pixel
/// from the centre at the frame time.
#[test]
fn twin_motion_blur_in_light_links_over_a_dark_table() {
    let s = twin_score(&|s| s.motion_blur = 0.5, false);
    assert_twin_exact("motion blur", &s);
    let s = twin_score(
        &|s| {
            s.palette.background_grey = 15.0;
            s.palette.link_grey = 210.0;
            s.palette.disk_grey = 80.0;
            s.palette.link_width_frac = 1.5;
            s.motion_blur = 0.5;
        },
        false,
    );
    assert_twin_exact("motion blur, light links, dark table", &s);
}

/// Issue 24's scene class (src/synth/lab.rs) detected with the three keys
/// a user writes after one look (count, dark, diameter) and scored against
/// the exact truth: `frames` random poses.
fn lab_score(scene: &modecap::synth::lab::LabScene, frames: usize) -> TwinScore {
    let rig = Rig::from_toml_str(
        &format!(
            "[targets]\ncount = 3\npolarity = \"dark\"\ndiameter_px = {:.0}\n",
            scene.diameter_px
        ),
        "lab.toml",
    )
    .unwrap();
    let det = Detector::from_rig(&rig).unwrap();
    let renderer = scene.renderer();
    let mut s = TwinScore::default();
    let (mut ss, mut n) = (0.0, 0usize);
    for k in 0..frames {
        let (img, truth) = scene.frame(&renderer, k);
        let found = det.detect(&img).targets;
        s.frames += 1;
        let mut matched = Vec::new();
        for t in &truth {
            match found
                .iter()
                .find(|d| (d.x_px - t[0]).hypot(d.y_px - t[1]) < 2.0)
            {
                Some(d) => {
                    ss += (d.x_px - t[0]).powi(2) + (d.y_px - t[1]).powi(2);
                    n += 2;
                    matched.push([d.x_px, d.y_px]);
                }
                None => s.missed += 1,
            }
        }
        s.false_targets += found
            .iter()
            .filter(|d| {
                truth
                    .iter()
                    .all(|t| (d.x_px - t[0]).hypot(d.y_px - t[1]) >= 2.0)
            })
            .count();
        if matched.len() == truth.len() {
            for (a, b) in chain_angles_rad(&matched)
                .iter()
                .zip(chain_angles_rad(&truth))
            {
                s.max_angle_err_rad = s.max_angle_err_rad.max((a - b).abs());
            }
        }
    }
    s.rms_px = (ss / n.max(1) as f64).sqrt();
    s
}

/// Issue 24 point 4: grey disks inside light capsule links (1.6
/// diameters wide) over a near-black table, vignetting, a glyph block,
/// links of 250 px (the thesis arm's scale: disks 26 px); disks of 80 in
/// the darkest and the lightest links of the ranges.
#[test]
fn lab_grey_disks_in_light_links_are_exact() {
    use modecap::synth::lab::LabScene;
    for (disk, link, seed) in [(80.0, 190.0, 1), (80.0, 225.0, 2)] {
        let mut scene = LabScene::new(800, 700, 26.0, seed);
        scene.link_px = 250.0;
        scene.disk_grey = disk;
        scene.link_grey = link;
        assert_twin_exact(
            &format!("lab disks {disk} in links {link}"),
            &lab_score(&scene, 6),
        );
    }
}

/// Issue 24 point 4: disks of 95 (half the span of a link of 190: the
/// strict level cuts it at the noise), 100 and 120, the light end of the
/// issue's range, in links of 190 and 225, at the issue's own scale (1280 x 720,
/// `diameter_px = 46`, links of 259 px), plain and with the elbow's seam.
/// Lighter than half their link's grey in some or all of these (120 in
/// 190: 0.37 of the span), they are found at the faint level by their
/// shape (src/detect/faint.rs). At the thesis scale above (disks 26 px,
/// links 250) their centres are noise-limited near the angle bar (the
/// disk fit's Cramer-Rao bound for a contrast of 70-90 at noise 2.5 is
/// 0.008-0.011 px per axis, 0.8-1.1e-4 rad per angle, so the largest of
/// twelve angles is about 2e-4): disks of 100 in 190 measured there
/// 0.0128 px RMS and 2.02e-4 rad.
#[test]
fn lab_faint_grey_disks_in_light_links_are_exact() {
    use modecap::synth::lab::LabScene;
    for (disk, link, seam, seed) in [
        (95.0, 190.0, 0.0, 15),
        (100.0, 190.0, 0.0, 5),
        (100.0, 225.0, 0.0, 6),
        (120.0, 190.0, 0.0, 7),
        (120.0, 225.0, 0.0, 8),
        (120.0, 190.0, 1.5, 9),
        (120.0, 225.0, 1.5, 10),
    ] {
        let mut scene = LabScene::new(1280, 720, 46.0, seed);
        scene.disk_grey = disk;
        scene.link_grey = link;
        scene.seam_px = seam;
        assert_twin_exact(
            &format!("lab disks {disk} in links {link}, seam {seam} px"),
            &lab_score(&scene, 6),
        );
    }
}

/// Issue 24 points 2 and 4: the links overlapping at the elbow with a
/// dark seam (1.5 px, the table's grey) from the elbow's disk to the
/// table.
#[test]
fn lab_seam_at_the_elbow_does_not_pull_the_centre() {
    use modecap::synth::lab::LabScene;
    for (disk, link, seed) in [(80.0, 190.0, 3), (80.0, 225.0, 4)] {
        let mut scene = LabScene::new(800, 700, 26.0, seed);
        scene.link_px = 250.0;
        scene.disk_grey = disk;
        scene.link_grey = link;
        scene.seam_px = 1.5;
        assert_twin_exact(
            &format!("lab seam, disks {disk} in links {link}"),
            &lab_score(&scene, 6),
        );
    }
}

/// Issue 24 point 4, the colour variant: the lab scene as RGB frames, the
/// base's disk neutral grey (no target: `order` names two colours), the
/// elbow's red-orange and the tip's a dark, half-saturated green, the rig
/// saying only `order = ["red", "green"]` and the diameter. Each frame's
/// detections must be the elbow tagged 0 and the tip tagged 1 (a
/// detection of a colour away from its own disk is a false target, and
/// its disk missed); the angles are the chain's from the known base.
fn lab_colour_score(scene: &modecap::synth::lab::LabScene, frames: usize) -> TwinScore {
    use modecap::source::planes::{frame_images, Plane, Planes};
    let rig = Rig::from_toml_str(
        &format!(
            "[targets]\norder = [\"red\", \"green\"]\ndiameter_px = {:.0}\n",
            scene.diameter_px
        ),
        "lab-colour.toml",
    )
    .unwrap();
    let det = Detector::from_rig(&rig).unwrap();
    let colors = rig.targets.as_ref().and_then(|t| t.colors.clone());
    let renderers = scene.rgb_renderers();
    let mut s = TwinScore::default();
    let (mut ss, mut n) = (0.0, 0usize);
    for k in 0..frames {
        let (rgb, truth) = scene.rgb_frame(&renderers, k);
        let (w, h) = rgb.dimensions();
        let planes = Planes::Packed {
            plane: Plane {
                data: rgb.as_raw(),
                stride: 3 * w as usize,
                width: w,
                height: h,
            },
            bytes_per_pixel: 3,
            rgb: [0, 1, 2],
        };
        let images = frame_images(&planes, modecap::rig::ImageChannel::Gray, colors.as_ref());
        let frame = modecap::source::Frame::from_images(k as u64, 0.0, images);
        let found = det.analyse_frame(&frame).targets;
        s.frames += 1;
        let mut matched = vec![truth[0]];
        for (id, t) in truth[1..].iter().enumerate() {
            match found
                .iter()
                .find(|d| d.color == Some(id) && (d.x_px - t[0]).hypot(d.y_px - t[1]) < 2.0)
            {
                Some(d) => {
                    s.max_centre_err_px = s
                        .max_centre_err_px
                        .max((d.x_px - t[0]).hypot(d.y_px - t[1]));
                    ss += (d.x_px - t[0]).powi(2) + (d.y_px - t[1]).powi(2);
                    n += 2;
                    matched.push([d.x_px, d.y_px]);
                }
                None => s.missed += 1,
            }
        }
        s.false_targets += found
            .iter()
            .filter(|d| match d.color {
                Some(id) if id < 2 => {
                    let t = truth[id + 1];
                    (d.x_px - t[0]).hypot(d.y_px - t[1]) >= 2.0
                }
                _ => true,
            })
            .count();
        if matched.len() == truth.len() {
            for (a, b) in chain_angles_rad(&matched)
                .iter()
                .zip(chain_angles_rad(&truth))
            {
                s.max_angle_err_rad = s.max_angle_err_rad.max((a - b).abs());
            }
        }
    }
    s.rms_px = (ss / n.max(1) as f64).sqrt();
    s
}

/// The colour variant's scenes: the corners of the ranges
/// (red-orange: hue 15-19 deg, saturation 0.6-0.8, value 0.5; green: hue
/// 120 deg, saturation 0.4-0.5, value 0.25-0.3) in links of 190 and 225,
/// at the scale (1280 x 720, disks 46 px).
fn lab_colour_scenes() -> Vec<(String, modecap::synth::lab::LabScene)> {
    use modecap::synth::lab::{hsv_rgb, LabScene};
    [
        ((15.0, 0.6), (0.4, 0.25), 190.0, 11),
        ((19.0, 0.8), (0.5, 0.3), 225.0, 12),
        ((19.0, 0.6), (0.4, 0.25), 225.0, 13),
        ((15.0, 0.8), (0.5, 0.3), 190.0, 14),
    ]
    .into_iter()
    .map(|(red, green, link, seed)| {
        let mut scene = LabScene::new(1280, 720, 46.0, seed);
        scene.link_grey = link;
        scene.disk_rgb = Some([
            [scene.disk_grey; 3],
            hsv_rgb(red.0, red.1, 0.5),
            hsv_rgb(120.0, green.0, green.1),
        ]);
        (
            format!("lab colour disks {red:?} and {green:?} in links {link}"),
            scene,
        )
    })
    .collect()
}

/// Issue 24 point 4, third bullet: both colour disks found in every
/// frame, each with its identity, no false target, every centre within
/// 0.1 px of its truth. (The dark green disk's chroma, 25-38 grey levels
/// in its colour image at a noise of 3.1 there, is below the fixed level
/// the colour images had, chroma 40: `modecap::detect::hue_level`.)
#[test]
fn lab_colour_disks_are_found_with_their_identities() {
    for (name, scene) in lab_colour_scenes() {
        let s = lab_colour_score(&scene, 6);
        eprintln!("{name}: {s:?}");
        assert_eq!(s.missed, 0, "{name}: {s:?}");
        assert_eq!(s.false_targets, 0, "{name}: {s:?}");
        assert!(s.max_centre_err_px < 0.1, "{name}: {s:?}");
    }
}

/// The same scenes against the grey disks' bar (<= 0.03 px RMS, angles
/// within 2e-4 rad). The disks are named by their colours and measured in
/// the grey image (`modecap::detect::in_grey`), where they stand 130-170
/// grey levels from their link, not in their colour images, where the
/// green disk's contrast is its chroma (25-38 levels against a noise of
/// about 3): measured 0.003-0.004 px RMS and 2.5e-5 to 4.0e-5 rad (in the
/// colour images it was 0.024-0.028 px and up to 4.6e-4 rad).
#[test]
fn lab_colour_disks_are_exact() {
    for (name, scene) in lab_colour_scenes() {
        assert_twin_exact(&name, &lab_colour_score(&scene, 6));
    }
}
