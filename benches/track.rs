//! Tracking throughput: the gated assignment for 28 targets and a full
//! Tracker step (prediction + assignment + bookkeeping) for 28 dots with
//! 8 clutter blobs. `cargo bench --bench track`.

use criterion::{criterion_group, criterion_main, Criterion};
use modecap::detect::{Detection, FrameDetections};
use modecap::track::assign::gated_assignment;
use modecap::track::{Tracker, TrackerConfig};
use std::hint::black_box;

fn grid(f: u64) -> Vec<Detection> {
    let mut v = Vec::new();
    for r in 0..7 {
        for c in 0..4 {
            let sway = (7 - r) as f64 * 2.0 * (f as f64 * 0.4).sin();
            v.push(Detection {
                x_px: 200.0 + 90.0 * c as f64 + sway,
                y_px: 100.0 + 90.0 * r as f64,
                area_px: 300.0,
                diameter_px: 20.0,
                circularity: 0.95,
                contrast: 100.0,
                color: None,
            });
        }
    }
    for k in 0..8 {
        v.push(Detection {
            x_px: 800.0 + 13.0 * k as f64,
            y_px: 40.0,
            area_px: 100.0,
            diameter_px: 10.0,
            circularity: 0.5,
            contrast: 50.0,
            color: None,
        });
    }
    v.reverse();
    v
}

fn bench(c: &mut Criterion) {
    let (n, m) = (28usize, 36usize);
    let cost: Vec<f64> = (0..n * m)
        .map(|k| ((k * 7919) % 1000) as f64 / 10.0)
        .collect();
    let gate = vec![50.0; n];
    c.bench_function("gated_assignment 28x36", |b| {
        b.iter(|| gated_assignment(black_box(&cost), n, m, &gate))
    });
    let frames: Vec<FrameDetections> = (0..1000u64)
        .map(|f| FrameDetections {
            frame: f,
            time_s: f as f64 / 22.67,
            targets: grid(f),
            rejected: Vec::new(),
            summary: Default::default(),
        })
        .collect();
    c.bench_function("tracker 1000 frames x 28 dots + 8 clutter", |b| {
        b.iter(|| {
            let mut t = Tracker::new(TrackerConfig {
                count: Some(28),
                ..TrackerConfig::default()
            });
            for f in &frames {
                t.push(black_box(f)).ok();
            }
            t.finish()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
