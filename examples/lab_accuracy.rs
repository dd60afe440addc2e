//! Issue 24's scene class (src/synth/lab.rs) at full size: detection with
//! the three keys a user writes (count, dark, diameter) against the exact
//! truth, over many random poses, for the grey ends of the ranges
//! with and without the elbow's seam. Optionally writes one debug frame
//! (a small frame of the class, 640 x 400, disks 30 px, seam at the elbow).
//!
//!     cargo run --release --example lab_accuracy -- [FRAMES] [DIAMETER_PX] [DEBUG.png]
//!
//! Prints per variant: frames, missed targets, false targets, RMS centre
//! error per axis (px), largest joint-angle error (rad).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use modecap::detect::Detector;
use modecap::kinematics::angles::chain_angles_rad;
use modecap::rig::Rig;
use modecap::synth::lab::LabScene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).map_or(100, |s| s.parse().unwrap());
    let diameter: f64 = args.get(2).map_or(46.0, |s| s.parse().unwrap());
    let debug = args.get(3);
    let rig = Rig::from_toml_str(
        &format!("[targets]\ncount = 3\npolarity = \"dark\"\ndiameter_px = {diameter:.0}\n"),
        "lab.toml",
    )
    .unwrap();
    let det = Detector::from_rig(&rig).unwrap();
    if let Some(path) = debug {
        // the README's picture: a small frame of the class, seam at the elbow
        let mut scene = LabScene::new(640, 400, 30.0, 3);
        scene.link_px = 130.0;
        scene.disk_grey = 80.0;
        scene.link_grey = 200.0;
        scene.seam_px = 1.5;
        let (img, _) = scene.frame(&scene.renderer(), 0);
        let rig = Rig::from_toml_str(
            "[targets]\ncount = 3\npolarity = \"dark\"\ndiameter_px = 30\n",
            "lab.toml",
        )
        .unwrap();
        let a = Detector::from_rig(&rig).unwrap().detect(&img);
        // the best compression and adaptive filters: the frame's noise
        // makes the default encoding twice the size (~400 kB)
        let rgb = modecap::detect::debug_frame::render(&img, &a);
        let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let png = PngEncoder::new_with_quality(file, CompressionType::Best, FilterType::Adaptive);
        rgb.write_with_encoder(png).unwrap();
    }
    for (disk, link, seam) in [
        (80.0, 190.0, 0.0),
        (80.0, 225.0, 0.0),
        (95.0, 190.0, 0.0),
        (100.0, 190.0, 0.0),
        (100.0, 225.0, 0.0),
        (120.0, 190.0, 0.0),
        (120.0, 225.0, 0.0),
        (80.0, 190.0, 1.5),
        (80.0, 225.0, 1.5),
        (120.0, 190.0, 1.5),
        (120.0, 225.0, 1.5),
    ] {
        let mut scene = LabScene::new(1280, 720, diameter, 7);
        scene.disk_grey = disk;
        scene.link_grey = link;
        scene.seam_px = seam;
        let r = scene.renderer();
        let (mut missed, mut false_t, mut ss, mut n, mut worst) = (0, 0, 0.0, 0, 0.0f64);
        for k in 0..frames {
            let (img, truth) = scene.frame(&r, k);
            let a = det.detect(&img);
            let mut matched = Vec::new();
            for t in &truth {
                match a
                    .targets
                    .iter()
                    .find(|d| (d.x_px - t[0]).hypot(d.y_px - t[1]) < 2.0)
                {
                    Some(d) => {
                        ss += (d.x_px - t[0]).powi(2) + (d.y_px - t[1]).powi(2);
                        n += 2;
                        matched.push([d.x_px, d.y_px]);
                    }
                    None => missed += 1,
                }
            }
            false_t += a.targets.len() - matched.len();
            if matched.len() == truth.len() {
                for (p, q) in chain_angles_rad(&matched)
                    .iter()
                    .zip(chain_angles_rad(&truth))
                {
                    worst = worst.max((p - q).abs());
                }
            }
        }
        println!(
            "disks {disk} links {link} seam {seam} px: {frames} frames, missed {missed}, false {false_t}, rms {:.4} px, max angle error {:.2e} rad",
            (ss / n.max(1) as f64).sqrt(),
            worst
        );
    }
}
