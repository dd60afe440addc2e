//! Accuracy and sigma coverage of the output-only estimator (issue 13,
//! point 5) on twins driven by random joint torque, several seeds.
//!
//! The twin: the thesis arm stiffened 25x (modes near 4.5 and 8 Hz) with
//! joint damping ratios 0.006 at posture (0, 1.2 rad), driven at joint 1 by
//! a random torque (cubic B-spline of white knots at 50 Hz, RMS 0.01 N m,
//! flat past both modes), simulated nonlinearly at 30 frames/s, white
//! angle noise 1e-4 rad; truth: the linear model's modes (the response is
//! about 1e-3 rad RMS, where the amplitude dependence is below 1e-6).
//! The estimator is asked for (`Estimator::OutputOnly`); the automatic
//! choice is tested in tests/modal.rs.
//!
//! Prints per seed the relative errors and z = error / sigma, then per
//! mode the worst and 95th-percentile errors, the fraction within the
//! targets (frequency 1e-3 relative, damping 15 %) and the 2-sigma
//! coverage.
//!
//! cargo run --release --example output_only_accuracy [-- SEEDS [DURATION_S]]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::modal::{identify, Estimator, ModalOptions};

/// The twin and its noise (shared with tests/modal.rs).
#[path = "../tests/common/noise.rs"]
mod noise;
#[path = "../tests/common/random_twin.rs"]
mod random_twin;
use random_twin::random_twin;

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).map_or(20, |s| s.parse().unwrap());
    let duration: f64 = args.get(2).map_or(1800.0, |s| s.parse().unwrap());
    println!("# output-only (SSI-cov) on random-torque twins: {seeds} seeds, {duration} s at 30 frames/s");
    println!("# seed mode   f_true_hz   f_err_rel   z_f   xi_true   xi_err_rel   z_xi  estimator");
    let mut errs: Vec<Vec<(f64, f64, f64, f64)>> = vec![Vec::new(); 2];
    let mut missed = 0;
    for seed in 1..=seeds {
        let (rec, truth) = random_twin(duration, seed);
        let r = identify(
            &rec,
            &ModalOptions {
                estimator: Estimator::OutputOnly,
                ..ModalOptions::default()
            },
        )
        .unwrap();
        if std::env::var_os("MODECAP_SHOW_METHOD").is_some() {
            println!("# seed {seed}: {}", r.method);
        }
        for (k, (f, xi)) in truth.iter().enumerate() {
            let Some(m) = r
                .modes
                .iter()
                .find(|m| (m.frequency_hz / f - 1.0).abs() < 0.02)
            else {
                missed += 1;
                println!("{seed:>6} {:>4}  not found", k + 1);
                continue;
            };
            let ef = m.frequency_hz / f - 1.0;
            let ex = m.damping_ratio / xi - 1.0;
            let zf = (m.frequency_hz - f) / m.frequency_std_hz;
            let zx = (m.damping_ratio - xi) / m.damping_ratio_std;
            println!(
                "{seed:>6} {:>4} {f:>11.6} {ef:>+11.2e} {zf:>+5.2} {xi:>9.6} {ex:>+11.2e} {zx:>+6.2}  {}",
                k + 1,
                r.estimator.name()
            );
            errs[k].push((ef, zf, ex, zx));
        }
    }
    println!("# mode  n  |f_err|max  |f_err|95  within1e-3  cov2s_f  |xi_err|max  |xi_err|95  within15%  cov2s_xi");
    for (k, e) in errs.iter().enumerate() {
        if e.is_empty() {
            continue;
        }
        let n = e.len() as f64;
        let af: Vec<f64> = e.iter().map(|v| v.0.abs()).collect();
        let ax: Vec<f64> = e.iter().map(|v| v.2.abs()).collect();
        println!(
            "# {:>4} {:>2}  {:>9.2e}  {:>9.2e}  {:>9.1}%  {:>6.1}%  {:>10.1}%  {:>9.1}%  {:>8.1}%  {:>7.1}%",
            k + 1,
            e.len(),
            af.iter().cloned().fold(0.0, f64::max),
            percentile(af.clone(), 0.95),
            100.0 * af.iter().filter(|v| **v <= 1e-3).count() as f64 / n,
            100.0 * e.iter().filter(|v| v.1.abs() <= 2.0).count() as f64 / n,
            100.0 * ax.iter().cloned().fold(0.0, f64::max),
            100.0 * percentile(ax.clone(), 0.95),
            100.0 * ax.iter().filter(|v| **v <= 0.15).count() as f64 / n,
            100.0 * e.iter().filter(|v| v.3.abs() <= 2.0).count() as f64 / n,
        );
    }
    println!("# modes not found: {missed}");
}
