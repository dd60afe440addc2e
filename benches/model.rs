//! Model speed targets (issue 2): modes of a 2-link posture < 10 us; a
//! 181-point sweep < 5 ms; 40 s of simulated free decay < 50 ms.

use criterion::{criterion_group, criterion_main, Criterion};
use modecap::model::modes::modal_model;
use modecap::model::simulate::{simulate, Simulation};
use modecap::model::sweep::sweep;
use modecap::model::Arm;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let arm = Arm::uniform(2, Arm::thesis_link());
    let q = [0.0, 131.38f64.to_radians()];
    c.bench_function("modes_2link", |b| {
        b.iter(|| modal_model(black_box(&arm), black_box(&q)))
    });
    c.bench_function("sweep_181", |b| {
        b.iter(|| sweep(black_box(&arm), &[0.0, 0.0], 1, 0.0, 180.0, 1.0))
    });
    let sim = Simulation::free(q.to_vec(), vec![0.05, 0.03], 40.0, 30.0);
    c.bench_function("simulate_40s_free_decay", |b| {
        b.iter(|| simulate(black_box(&arm), black_box(&sim)))
    });
    let arm3 = Arm::uniform(3, Arm::thesis_link());
    c.bench_function("modes_3link", |b| {
        b.iter(|| modal_model(black_box(&arm3), black_box(&[0.0, 0.0, 2.293])))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
