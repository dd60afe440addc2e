//! Frames of one moving disk, and the detection pipeline run over a whole
//! source: shared by the source and detection tests.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::render::{render, Disk, Scene};
use image::GrayImage;
use modecap::detect::Detector;
use modecap::pipeline::{run_detection, FrameOutcome, PipelineOptions, RunStats};
use modecap::progress::Silent;
use modecap::rig::Rig;
use modecap::source::{self, SourceOptions};
use std::path::Path;

/// A detector for disks of `diameter_px`, optionally expecting `count` of them.
pub fn detector(diameter_px: f64, count: Option<usize>) -> Detector {
    let mut t = format!("[targets]\ndiameter_px = {diameter_px}\n");
    if let Some(c) = count {
        t.push_str(&format!("count = {c}\n"));
    }
    Detector::from_rig(&Rig::from_toml_str(&t, "test.toml").unwrap()).unwrap()
}

/// Frame `i` of a disk of radius 10 px moving 2.37 px right and 0.61 px
/// down per frame on a `w` x `h` frame (noise 1 grey level); returns the
/// image and the disk's true centre.
pub fn moving_disk(i: u32, w: u32, h: u32) -> (GrayImage, f64, f64) {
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

/// Every frame of `input` through the detection pipeline (a 20 px detector,
/// `threads` workers): the outcomes in frame order and the run's statistics.
pub fn run_all(
    input: &Path,
    opts: &SourceOptions,
    threads: usize,
) -> (Vec<FrameOutcome>, RunStats) {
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

/// The detected frames are exactly `frames` (in order), each with the one
/// [`moving_disk`] within `tol` px of its true centre.
pub fn check_positions(out: &[FrameOutcome], tol: f64, frames: &[u32]) {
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
