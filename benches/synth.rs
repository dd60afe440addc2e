//! Rendering speed of the digital twin (issue 3 target: >= 300 frames/s of
//! 640x480 on 2 cores). Run: `cargo bench --bench synth`.
//!
//! - `render_1thread`: one realistic frame (links, 3 distractors, gradient,
//!   blur 0.8 px, noise 2 grey levels, 8-bit) on the calling thread;
//! - `render_64_parallel`: 64 consecutive frames over the rayon pool (the
//!   way `generate` renders), reported as frames/s;
//! - `render_png_64_parallel`: the same plus PNG encoding in memory (no disk).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use modecap::rig::Rig;
use modecap::synth::{render_frame, renderer_for, scenario, SynthSpec};
use rayon::prelude::*;
use std::hint::black_box;

fn spec() -> SynthSpec {
    let mut s = SynthSpec::new(
        vec![0.0, 131.38f64.to_radians()],
        vec![0.05, 0.03],
        4.0,
        29.0,
    );
    s.noise_grey = 2.0;
    s.blur_px = 0.8;
    s.gradient = 0.2;
    s.distractors = 3;
    s.seed = 1;
    s
}

fn bench(c: &mut Criterion) {
    let rig = Rig::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calibration/thesis-2link.toml"
    ))
    .unwrap();
    let spec = spec();
    let sc = scenario::build(&rig, &spec).unwrap();
    let renderer = renderer_for(&spec, &sc);
    let n = sc.targets_px.len();

    let mut g = c.benchmark_group("synth_640x480");
    g.sample_size(10);
    g.warm_up_time(std::time::Duration::from_secs(1));
    g.measurement_time(std::time::Duration::from_secs(4));
    g.throughput(Throughput::Elements(1));
    let mut k = 0usize;
    g.bench_function("render_1thread", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            black_box(render_frame(&renderer, &sc, k, spec.seed))
        })
    });
    g.throughput(Throughput::Elements(64));
    g.bench_function("render_64_parallel", |b| {
        b.iter(|| {
            let v: Vec<_> = (0..64)
                .into_par_iter()
                .map(|k| render_frame(&renderer, &sc, k, spec.seed))
                .collect();
            black_box(v)
        })
    });
    g.bench_function("render_png_64_parallel", |b| {
        b.iter(|| {
            let v: Vec<usize> = (0..64)
                .into_par_iter()
                .map(|k| {
                    let img = render_frame(&renderer, &sc, k, spec.seed);
                    let mut bytes = Vec::new();
                    img.write_with_encoder(image::codecs::png::PngEncoder::new(&mut bytes))
                        .unwrap();
                    bytes.len()
                })
                .collect();
            black_box(v)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
