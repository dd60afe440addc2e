//! Issue 4, "Frames in, targets out": sub-pixel accuracy, distractors,
//! every decoder path, bad frames, timing, the pipeline and the CLI.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::render::{render, Bar, Disk, Scene};
use image::GrayImage;
use modecap::detect::{Detector, Reason};
use modecap::pipeline::{run_detection, FrameOutcome, PipelineOptions};
use modecap::progress::Silent;
use modecap::rig::Rig;
use modecap::source::{self, SourceOptions};
use rand::{Rng, SeedableRng};
use std::path::Path;

fn detector(diameter_px: f64, count: Option<usize>) -> Detector {
    let mut t = format!("[targets]\ndiameter_px = {diameter_px}\n");
    if let Some(c) = count {
        t.push_str(&format!("count = {c}\n"));
    }
    Detector::from_rig(&Rig::from_toml_str(&t, "test.toml").unwrap()).unwrap()
}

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

/// The issue's accuracy case: noise 3, blur 1, 20 % illumination gradient,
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
    let frame = source::Frame {
        frame: 3,
        time_s: 0.1,
        image: img,
    };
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

// ----- sources ---------------------------------------------------------------

fn moving_disk(i: u32, w: u32, h: u32) -> (GrayImage, f64, f64) {
    let x = 40.0 + 2.37 * i as f64;
    let y = 36.0 + 0.61 * i as f64;
    let mut sc = Scene::new(w, h);
    sc.noise_sigma = 1.0;
    sc.seed = i as u64;
    sc.disks.push(Disk {
        x,
        y,
        r: 10.0,
        reflectance: 0.1,
    });
    (render(&sc), x, y)
}

fn run_all(
    input: &Path,
    opts: &SourceOptions,
    threads: usize,
) -> (Vec<FrameOutcome>, modecap::pipeline::RunStats) {
    let det = detector(20.0, None);
    let mut src = source::open(input, opts).unwrap();
    let mut out = Vec::new();
    let stats = run_detection(
        src.as_mut(),
        &det,
        &PipelineOptions {
            threads,
            debug: None,
        },
        &Silent,
        &mut |o| {
            out.push(o);
            Ok(())
        },
    )
    .unwrap();
    (out, stats)
}

fn check_positions(out: &[FrameOutcome], tol: f64, frames: &[u32]) {
    let got: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            FrameOutcome::Detected(d) => Some(d),
            _ => None,
        })
        .collect();
    assert_eq!(got.len(), frames.len());
    for (d, &i) in got.iter().zip(frames) {
        let (_, x, y) = moving_disk(i, 8, 8);
        assert_eq!(d.targets.len(), 1, "frame {}", d.frame);
        let t = &d.targets[0];
        assert!(
            (t.x_px - x).abs() < tol && (t.y_px - y).abs() < tol,
            "frame {}: ({}, {}) vs ({x}, {y})",
            d.frame,
            t.x_px,
            t.y_px
        );
    }
}

#[test]
fn image_sequences_png_bmp_dib_tiff_jpeg() {
    // 0.02 px for the lossless formats (noise 1 grey level), 0.1 px for JPEG
    for (ext, tol) in [
        ("png", 0.02),
        ("bmp", 0.02),
        ("dib", 0.02),
        ("tif", 0.02),
        ("jpg", 0.1),
    ] {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..4u32 {
            let (img, _, _) = moving_disk(i, 120, 90);
            let p = dir.path().join(format!("cam_{i:03}.{ext}"));
            if ext == "dib" {
                // a DIB file is a BMP under another name (the thesis's frames)
                let mut bytes = Vec::new();
                img.write_to(
                    &mut std::io::Cursor::new(&mut bytes),
                    image::ImageFormat::Bmp,
                )
                .unwrap();
                std::fs::write(&p, bytes).unwrap();
            } else {
                img.save(&p).unwrap();
            }
        }
        let opts = SourceOptions {
            fps_default: Some(25.0),
            ..SourceOptions::default()
        };
        let (out, stats) = run_all(dir.path(), &opts, 2);
        assert_eq!(stats.frames_detected, 4, "{ext}");
        check_positions(&out, tol, &[0, 1, 2, 3]);
        if let FrameOutcome::Detected(d) = &out[2] {
            assert_eq!(d.frame, 2);
            assert!((d.time_s - 2.0 / 25.0).abs() < 1e-12);
        }
    }
}

#[test]
fn glob_colour_channels_and_natural_order() {
    // a blue disk on a beige background: dark in red, hardly visible in blue
    let dir = tempfile::tempdir().unwrap();
    for i in [1u32, 2, 10] {
        let (g, _, _) = moving_disk(i, 120, 90);
        let rgb = image::RgbImage::from_fn(120, 90, |x, y| {
            let v = g.get_pixel(x, y)[0] as f64 / 200.0; // 1 background, 0.1 disk
            let (r, gg, b) = (220.0 * v, 200.0 * (0.4 + 0.6 * v), 200.0);
            image::Rgb([r as u8, gg as u8, b as u8])
        });
        rgb.save(dir.path().join(format!("shot{i}.png"))).unwrap();
    }
    std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
    let pattern = dir.path().join("shot*.png");
    let red = SourceOptions {
        channel: modecap::rig::Channel::Red,
        fps_default: Some(10.0),
        ..SourceOptions::default()
    };
    let (out, _) = run_all(&pattern, &red, 1);
    check_positions(&out, 0.03, &[1, 2, 10]);
    let blue = SourceOptions {
        channel: modecap::rig::Channel::Blue,
        ..red.clone()
    };
    let (out, _) = run_all(&pattern, &blue, 1);
    assert!(out
        .iter()
        .all(|o| matches!(o, FrameOutcome::Detected(d) if d.targets.is_empty())));
}

#[test]
fn corrupt_and_wrong_size_frames_are_reported_and_skipped() {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..6u32 {
        let (img, _, _) = moving_disk(i, 120, 90);
        img.save(dir.path().join(format!("f{i}.png"))).unwrap();
    }
    // frame 2: truncated file; frame 4: another size
    let p2 = dir.path().join("f2.png");
    let bytes = std::fs::read(&p2).unwrap();
    std::fs::write(&p2, &bytes[..bytes.len() / 3]).unwrap();
    let (small, _, _) = moving_disk(4, 100, 90);
    small.save(dir.path().join("f4.png")).unwrap();
    let opts = SourceOptions {
        fps_default: Some(30.0),
        ..SourceOptions::default()
    };
    let (out, stats) = run_all(dir.path(), &opts, 3);
    assert_eq!(stats.frames_read, 6);
    assert_eq!(stats.frames_skipped, 2);
    let s: Vec<_> = stats
        .skipped
        .iter()
        .map(|s| (s.frame, s.file.clone().unwrap(), s.reason.clone()))
        .collect();
    assert_eq!(s[0].0, Some(2));
    assert!(
        s[0].1.ends_with("f2.png") && s[0].2.contains("decode"),
        "{s:?}"
    );
    assert_eq!(s[1].0, Some(4));
    assert!(
        s[1].2.contains("100x90") && s[1].2.contains("120x90"),
        "{s:?}"
    );
    check_positions(&out, 0.03, &[0, 1, 3, 5]);
}

#[test]
fn dropped_frames_from_missing_numbers_and_fps_override() {
    let dir = tempfile::tempdir().unwrap();
    for i in [0u32, 1, 2, 3, 5, 6, 9] {
        let (img, _, _) = moving_disk(i, 100, 80);
        img.save(dir.path().join(format!("IMG{:05}.png", i + 1)))
            .unwrap();
    }
    let opts = SourceOptions {
        fps_default: Some(20.0),
        fps_override: Some(22.67),
        ..SourceOptions::default()
    };
    let (out, stats) = run_all(dir.path(), &opts, 2);
    assert_eq!(stats.timing.dropped_frames, 3);
    assert_eq!(stats.timing.gaps.len(), 2);
    assert_eq!(
        (
            stats.timing.gaps[0].after_frame,
            stats.timing.gaps[0].before_frame,
            stats.timing.gaps[0].missing
        ),
        (4, 6, 1)
    );
    assert_eq!(stats.timing.gaps[1].missing, 2);
    assert!((stats.timing.measured_fps.unwrap() - 22.67).abs() < 1e-9);
    match &out[4] {
        FrameOutcome::Detected(d) => {
            assert_eq!(d.frame, 6);
            assert!((d.time_s - 6.0 / 22.67).abs() < 1e-12);
        }
        o => panic!("{o:?}"),
    }
    // a sidecar wins
    let sc = dir.path().join("times.csv");
    std::fs::write(
        &sc,
        "frame,time_s\n1,0\n2,0.05\n3,0.1\n4,0.15\n6,0.26\n7,0.3\n10,0.45\n",
    )
    .unwrap();
    let opts = SourceOptions {
        timestamps: Some(sc),
        ..opts
    };
    let (out, _) = run_all(dir.path(), &opts, 1);
    match &out[4] {
        FrameOutcome::Detected(d) => assert_eq!(d.time_s, 0.26),
        o => panic!("{o:?}"),
    }
}

#[test]
fn empty_or_missing_input_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("readme.txt"), "x").unwrap();
    let e = source::open(dir.path(), &SourceOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains(&dir.path().display().to_string()) && e.contains("no images"),
        "{e}"
    );
    let missing = dir.path().join("nope.avi");
    let e = source::open(&missing, &SourceOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nope.avi"), "{e}");
    let e = source::open(&dir.path().join("*.png"), &SourceOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("no images"), "{e}");
}

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

#[test]
fn absurd_dimensions_are_refused_before_decoding() {
    // a PNG whose header claims 200000 x 200000 pixels (40 GB as grey)
    let mut png = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&200_000u32.to_be_bytes());
    ihdr.extend_from_slice(&200_000u32.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    png.extend_from_slice(&13u32.to_be_bytes());
    png.extend_from_slice(&ihdr);
    png.extend_from_slice(&crc32(&ihdr).to_be_bytes());
    for chunk in [b"IDAT".as_slice(), b"IEND".as_slice()] {
        png.extend_from_slice(&0u32.to_be_bytes());
        png.extend_from_slice(chunk);
        png.extend_from_slice(&crc32(chunk).to_be_bytes());
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge_0001.png");
    std::fs::write(&p, &png).unwrap();
    let e = source::open(&p, &SourceOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("200000x200000") && e.contains("refusing"), "{e}");
}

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

// ----- video -------------------------------------------------------------------

#[cfg(feature = "opencv")]
mod video {
    use super::*;
    use opencv::core::{Mat, Size, CV_8UC3};
    use opencv::prelude::*;
    use opencv::videoio::{VideoWriter, VideoWriterTrait};

    fn to_mat(img: &GrayImage) -> Mat {
        let (w, h) = img.dimensions();
        let mut m = Mat::new_rows_cols_with_default(
            h as i32,
            w as i32,
            CV_8UC3,
            opencv::core::Scalar::all(0.0),
        )
        .unwrap();
        for y in 0..h {
            for x in 0..w {
                let v = img.get_pixel(x, y)[0];
                *m.at_2d_mut::<opencv::core::Vec3b>(y as i32, x as i32)
                    .unwrap() = opencv::core::Vec3b::from([v, v, v]);
            }
        }
        m
    }

    #[test]
    fn mjpg_avi_and_mp4v_through_opencv() {
        for (cc, name, tol) in [
            (['M', 'J', 'P', 'G'], "clip.avi", 0.1),
            (['m', 'p', '4', 'v'], "clip.mp4", 0.15),
        ] {
            let dir = tempfile::tempdir().unwrap();
            let p = dir.path().join(name);
            let fourcc = VideoWriter::fourcc(cc[0], cc[1], cc[2], cc[3]).unwrap();
            let mut wr =
                VideoWriter::new(p.to_str().unwrap(), fourcc, 25.0, Size::new(120, 90), true)
                    .unwrap();
            assert!(wr.is_opened().unwrap(), "{name}");
            for i in 0..6u32 {
                let (img, _, _) = moving_disk(i, 120, 90);
                wr.write(&to_mat(&img)).unwrap();
            }
            wr.release().unwrap();
            let (out, stats) = run_all(&p, &SourceOptions::default(), 2);
            assert_eq!(stats.frames_detected, 6, "{name}");
            assert_eq!(stats.source.kind, modecap::source::SourceKind::Video);
            check_positions(&out, tol, &[0, 1, 2, 3, 4, 5]);
            assert!(
                (stats.timing.measured_fps.unwrap() - 25.0).abs() < 1e-6,
                "{name}: {:?}",
                stats.timing
            );
            assert_eq!(stats.timing.dropped_frames, 0);
        }
    }

    /// Run `ffmpeg -loglevel error -y ARGS...` and insist that it worked.
    macro_rules! ffmpeg {
        ($($a:expr),* $(,)?) => {{
            let st = std::process::Command::new("ffmpeg")
                .args(["-loglevel", "error", "-y"])
                $(.arg($a))*
                .status()
                .unwrap();
            assert!(st.success());
        }};
    }

    /// A scratch directory if ffmpeg is on PATH (else the test skips, saying so).
    fn ffmpeg_and_a_dir() -> Option<tempfile::TempDir> {
        if !ffmpeg_available() {
            eprintln!("skipping: ffmpeg not on PATH");
            return None;
        }
        Some(tempfile::tempdir().unwrap())
    }

    fn ffmpeg_available() -> bool {
        std::process::Command::new("ffmpeg")
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    }

    #[test]
    fn h264_mp4_with_b_frames_has_container_times_to_the_last_frame() {
        let Some(dir) = ffmpeg_and_a_dir() else {
            return;
        };
        let n = 20u32;
        for i in 0..n {
            let (img, _, _) = moving_disk(i, 128, 96);
            img.save(dir.path().join(format!("f{i:03}.png"))).unwrap();
        }
        let mp4 = dir.path().join("clip.mp4");
        ffmpeg!(
            "-framerate",
            "30",
            "-i",
            dir.path().join("f%03d.png"),
            "-c:v",
            "libx264",
            "-bf",
            "2",
            "-crf",
            "12",
            "-pix_fmt",
            "yuv420p",
            &mp4
        );
        let (out, stats) = run_all(&mp4, &SourceOptions::default(), 2);
        assert_eq!(stats.frames_detected, n as u64);
        let frames: Vec<u32> = (0..n).collect();
        check_positions(&out, 0.1, &frames);
        // times: i / 30 for every frame, including the last ones
        for (i, o) in out.iter().enumerate() {
            if let FrameOutcome::Detected(d) = o {
                assert!(
                    (d.time_s - i as f64 / 30.0).abs() < 1e-3,
                    "frame {i}: {}",
                    d.time_s
                );
            }
        }
        assert_eq!(stats.timing.non_monotonic, 0);
        assert_eq!(stats.timing.duplicates, 0);
        assert_eq!(stats.timing.dropped_frames, 0);
        // opencv reported 0 for the last frames' times: repaired, and said
        assert!(
            stats
                .notes
                .iter()
                .any(|n| matches!(n, modecap::warning::Warning::TimestampsRepaired { .. })),
            "{:?}",
            stats.notes
        );
        // --fps override replaces the container times
        let opts = SourceOptions {
            fps_override: Some(10.0),
            ..SourceOptions::default()
        };
        let (out, _) = run_all(&mp4, &opts, 1);
        if let FrameOutcome::Detected(d) = &out[5] {
            assert!((d.time_s - 0.5).abs() < 1e-12);
        }
    }

    /// An MJPG AVI whose fourth packet is a JPEG of another size (streams
    /// joined with `-c copy`) and whose last packet is cut off. OpenCV's own
    /// decoder returns the odd frame cropped to the stream's size and
    /// conceals the cut one (measured: a centre 0.8 px off, no word); read
    /// as packets, both are reported and skipped, by frame number, and the
    /// others are measured.
    #[test]
    fn mjpg_avi_frame_of_another_size_and_a_cut_frame_are_skipped() {
        let Some(dir) = ffmpeg_and_a_dir() else {
            return;
        };
        let mut list = String::new();
        for i in 0..6u32 {
            let w = if i == 3 { 160 } else { 128 };
            let (img, _, _) = moving_disk(i, w, 96);
            let png = dir.path().join(format!("f{i}.png"));
            img.save(&png).unwrap();
            let avi = dir.path().join(format!("p{i}.avi"));
            ffmpeg!("-r", "25", "-i", &png, "-c:v", "mjpeg", "-q:v", "2", &avi);
            list.push_str(&format!("file '{}'\n", avi.display()));
        }
        std::fs::write(dir.path().join("list.txt"), list).unwrap();
        let joined = dir.path().join("joined.avi");
        ffmpeg!(
            "-f",
            "concat",
            "-safe",
            "0",
            "-i",
            dir.path().join("list.txt"),
            "-c",
            "copy",
            &joined
        );
        // cut the file inside the last packet (past the index at the end)
        let bytes = std::fs::read(&joined).unwrap();
        let cut = dir.path().join("cut.avi");
        std::fs::write(&cut, &bytes[..bytes.len() - 150]).unwrap();

        let (out, stats) = run_all(&cut, &SourceOptions::default(), 2);
        assert!(
            stats.source.decoder.contains("image-rs"),
            "{}",
            stats.source.decoder
        );
        let skipped: Vec<(u64, String)> = out
            .iter()
            .filter_map(|o| match o {
                FrameOutcome::Skipped(s) => Some((s.frame.unwrap(), s.reason.clone())),
                _ => None,
            })
            .collect();
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert_eq!(skipped[0].0, 3);
        assert!(
            skipped[0].1.contains("160x96") && skipped[0].1.contains("128x96"),
            "{skipped:?}"
        );
        assert_eq!(skipped[1].0, 5);
        assert!(
            skipped[1].1.contains("cut off") || skipped[1].1.contains("cannot read"),
            "{skipped:?}"
        );
        check_positions(&out, 0.1, &[0, 1, 2, 4]);
        // times stay those of the packets' places: frame 4 at 4 / 25 s
        for o in &out {
            if let FrameOutcome::Detected(d) = o {
                assert!((d.time_s - d.frame as f64 / 25.0).abs() < 1e-9);
            }
        }
    }

    /// Three H.264 streams with B-frames (and three mp4v ones), the middle
    /// one 160 px wide instead of 128, joined with `-c copy` into MKV and
    /// MP4 (AVI). OpenCV returns the wide frames cropped to 128 px without
    /// a word; modecap reads the streams' parameter headers and skips
    /// exactly those frames, naming them.
    #[test]
    fn frames_of_another_size_are_skipped_in_h264_and_mp4v() {
        let Some(dir) = ffmpeg_and_a_dir() else {
            return;
        };
        for i in 0..24u32 {
            let w = if (8..16).contains(&i) { 160 } else { 128 };
            let (img, _, _) = moving_disk(i, w, 96);
            img.save(dir.path().join(format!("s{}_{:02}.png", i / 8, i % 8)))
                .unwrap();
        }
        let h264 = [
            "-c:v", "libx264", "-bf", "2", "-crf", "12", "-pix_fmt", "yuv420p",
        ];
        let mp4v = [
            "-c:v", "mpeg4", "-q:v", "2", "-bf", "0", "-pix_fmt", "yuv420p",
        ];
        for (codec, seg_ext, joined) in [
            (&h264, "ts", &["joined.mkv", "joined.mp4"][..]),
            (&mp4v, "avi", &["joined_mp4v.avi"][..]),
        ] {
            let mut list = String::new();
            for seg in 0..3 {
                let part = dir.path().join(format!("s{seg}.{seg_ext}"));
                let mut cmd = std::process::Command::new("ffmpeg");
                cmd.args(["-loglevel", "error", "-y", "-framerate", "25", "-i"])
                    .arg(dir.path().join(format!("s{seg}_%02d.png")))
                    .args(codec.iter())
                    .arg(&part);
                assert!(cmd.status().unwrap().success());
                list.push_str(&format!("file '{}'\n", part.display()));
            }
            std::fs::write(dir.path().join("list.txt"), list).unwrap();
            check_joined(dir.path(), joined);
        }
    }

    fn check_joined(dir: &Path, names: &[&str]) {
        for name in names {
            let p = dir.join(name);
            ffmpeg!(
                "-f",
                "concat",
                "-safe",
                "0",
                "-i",
                dir.join("list.txt"),
                "-c",
                "copy",
                &p
            );
            let (out, _) = run_all(&p, &SourceOptions::default(), 2);
            let skipped: Vec<u64> = out
                .iter()
                .filter_map(|o| match o {
                    FrameOutcome::Skipped(s) => {
                        assert!(
                            s.reason.contains("160x96") && s.reason.contains("128x96"),
                            "{name}: {}",
                            s.reason
                        );
                        s.frame
                    }
                    _ => None,
                })
                .collect();
            assert_eq!(skipped, (8..16).collect::<Vec<u64>>(), "{name}");
            let kept: Vec<u32> = (0..8).chain(16..24).collect();
            check_positions(&out, 0.1, &kept);
        }
    }

    #[test]
    fn h264_mkv_and_mov_through_ffmpeg() {
        let Some(dir) = ffmpeg_and_a_dir() else {
            return;
        };
        for i in 0..8u32 {
            let (img, _, _) = moving_disk(i, 128, 96);
            img.save(dir.path().join(format!("f{i:03}.png"))).unwrap();
        }
        for (name, tol_fps) in [
            // Matroska stores times in milliseconds: over 7 steps (0.29 s)
            // the mean rate can be off by 1 ms / 0.29 s = 0.35 %, i.e. 0.08
            // frames/s
            ("clip.mkv", 0.085),
            // QuickTime keeps the stream's own time base: exact
            ("clip.mov", 1e-6),
        ] {
            let p = dir.path().join(name);
            ffmpeg!(
                "-framerate",
                "24",
                "-i",
                dir.path().join("f%03d.png"),
                "-c:v",
                "libx264",
                "-crf",
                "12",
                "-pix_fmt",
                "yuv420p",
                &p
            );
            let (out, stats) = run_all(&p, &SourceOptions::default(), 1);
            assert_eq!(stats.frames_detected, 8, "{name}");
            check_positions(&out, 0.1, &(0..8).collect::<Vec<_>>());
            assert!(
                (stats.timing.measured_fps.unwrap() - 24.0).abs() < tol_fps,
                "{name}: {:?}",
                stats.timing
            );
            assert_eq!(stats.timing.dropped_frames, 0, "{name}");
        }
    }

    #[test]
    fn corrupt_video_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("broken.mp4");
        std::fs::write(&p, b"this is not a video").unwrap();
        let e = source::open(&p, &SourceOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("broken.mp4"), "{e}");
    }
}

// ----- real recordings (skipped when ../shared/real is absent) ------------------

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

fn modecap() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_modecap"))
}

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

#[cfg(feature = "opencv")]
#[test]
fn real_pendulum_video_container_times_and_the_ball_in_red() {
    let Some(real) = common::real_data() else {
        return;
    };
    let p = real.join("pendulum-video/film1_vga.mp4");
    let rig = Rig::from_toml_str(
        "[targets]\ncount = 1\nchannel = \"red\"\ndiameter_px = 57.0\n",
        "p.toml",
    )
    .unwrap();
    let det = Detector::from_rig(&rig).unwrap();
    let opts = SourceOptions {
        channel: modecap::rig::Channel::Red,
        ..SourceOptions::default()
    };
    let mut src = source::open(&p, &opts).unwrap();
    let fps = src.info().nominal_fps.unwrap();
    assert_eq!(src.info().frames_hint, Some(1535));
    let mut times = Vec::new();
    // the first 300 frames (the whole clip takes too long in a debug build;
    // its end-of-stream timestamp repair is pinned by the H.264 fixture test
    // and was seen on this file with the CLI: "2 container timestamps read as 0")
    while let Some(pending) = src.next_pending() {
        let f = pending.resolve().unwrap();
        if f.frame % 50 == 0 {
            let d = det.detect_frame(&f);
            assert_eq!(d.targets.len(), 1, "frame {}", f.frame);
        }
        times.push((f.frame, f.time_s));
        if times.len() == 300 {
            break;
        }
    }
    assert!(times.windows(2).all(|w| w[1].1 > w[0].1));
    let r = modecap::source::timing::TimingReport::from_times(times, Some(fps));
    assert_eq!(r.dropped_frames, 0);
    assert!((r.measured_fps.unwrap() - fps).abs() < 0.01, "{r:?}");
}
