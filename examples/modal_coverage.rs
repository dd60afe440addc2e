//! Coverage of the modal sigma (issue 13, point 3): how often the true
//! value lies within 2 sigma, on records whose residual is not white.
//!
//! 1. Coloured residuals: linear two-mode free decays (0.911 / 1.59 Hz,
//!    two channels, 30 s at 25 frames/s) with AR(1) noise, truth exact.
//! 2. Nonlinear twins: the thesis arm simulated nonlinearly at random
//!    postures (q2 in 0.6-1.9 rad and 2.2-2.8 rad, away from the 2:1
//!    internal resonance near 2.0 rad) released from 0.05 rad, 20 s at
//!    29 frames/s, white or AR(1) noise. The reference value is the
//!    identification of the same simulated record without noise (what
//!    the estimator measures at that amplitude: the frequency at the
//!    reference amplitude, not the linear model's); its distance to the
//!    linear model is printed beside.
//!
//! Each case prints the coverage of the reported sigma (sandwich) and of
//! the white-residual sigma for frequency and damping ratio, and
//! residual_to_noise.
//!
//! cargo run --release --example modal_coverage [-- SEEDS [--misses]]
//!
//! `--misses` runs only the nonlinear twins and lists every estimate outside
//! 2 sigma: seed, posture, mode, z, residual_to_noise and the products of
//! the noisy and the noise-free fits.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::modal::pencil::Pole;
use modecap::modal::records::{Channel, Record};
use modecap::modal::{identify, ModalOptions, ModalResult};
use modecap::model::modes::modal_model;
use modecap::model::simulate::{simulate, Simulation};
use modecap::model::Arm;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

/// The noise (shared with tests/modal.rs).
#[path = "../tests/common/noise.rs"]
mod noise;
use noise::ar1_noise as ar1;

/// z values (error / sigma) of frequency and damping, sandwich and white.
#[derive(Default)]
struct Tally {
    zf: Vec<f64>,
    zx: Vec<f64>,
    wf: Vec<f64>,
    wx: Vec<f64>,
    rn: Vec<f64>,
    failures: usize,
    records: usize,
    shift: Vec<f64>,
}

impl Tally {
    fn add(&mut self, r: &ModalResult, truth: &[(f64, f64)]) {
        self.records += 1;
        if r.modes.len() != truth.len() {
            self.failures += 1;
            return;
        }
        for (m, &(f, xi)) in r.modes.iter().zip(truth) {
            self.zf.push((m.frequency_hz - f) / m.frequency_std_hz);
            self.zx.push((m.damping_ratio - xi) / m.damping_ratio_std);
            self.wf
                .push((m.frequency_hz - f) / m.white_frequency_std_hz);
            self.wx
                .push((m.damping_ratio - xi) / m.white_damping_ratio_std);
        }
        self.rn.extend(r.residual_to_noise.iter().copied());
    }
    fn print(&self, name: &str) {
        let cover = |z: &[f64]| {
            100.0 * z.iter().filter(|v| v.abs() <= 2.0).count() as f64 / z.len().max(1) as f64
        };
        let sd = |z: &[f64]| {
            let n = z.len().max(2) as f64;
            let m = z.iter().sum::<f64>() / n;
            (z.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        };
        let mut rn = self.rn.clone();
        rn.sort_by(|a, b| a.total_cmp(b));
        let max_rn = rn.last().copied().unwrap_or(f64::NAN);
        let med_rn = rn.get(rn.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "| {name} | {} | {} | {:.1} % / {:.1} % | {:.2} / {:.2} | {:.1} % / {:.1} % | {:.2} / {:.2} | {med_rn:.2} / {max_rn:.2} |",
            self.records,
            self.failures,
            cover(&self.zf),
            cover(&self.zx),
            sd(&self.zf),
            sd(&self.zx),
            cover(&self.wf),
            cover(&self.wx),
            sd(&self.wf),
            sd(&self.wx),
        );
        if !self.shift.is_empty() {
            let mut s: Vec<f64> = self.shift.iter().map(|v| v.abs()).collect();
            s.sort_by(|a, b| a.total_cmp(b));
            println!(
                "|   (noise-free estimate vs the linear model: |relative| median {:.1e}, max {:.1e}) | | | | | | | |",
                s[s.len() / 2],
                s[s.len() - 1]
            );
        }
    }
}

fn linear_record(phi: f64, seed: u64) -> Record {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let modes = [(0.911, 0.00175), (1.59, 0.003)];
    let amp = [[0.05, 0.02], [-0.012, 0.04]];
    let ph: [f64; 2] = [rng.gen_range(0.0..2.0 * PI), rng.gen_range(0.0..2.0 * PI)];
    let (rate, n) = (25.0, 750);
    let t: Vec<f64> = (0..n).map(|i| i as f64 / rate).collect();
    let channels = (0..2)
        .map(|c| {
            let e = ar1(n, phi, 2e-4, &mut rng);
            Channel {
                name: format!("q{}_rad", c + 1),
                values: t
                    .iter()
                    .zip(e)
                    .map(|(&ti, e)| {
                        e + (0..2)
                            .map(|k| {
                                let p = Pole::from_modal(modes[k].0, modes[k].1);
                                amp[k][c]
                                    * (-p.decay_per_s * ti).exp()
                                    * (p.omega_rad_s * ti + ph[k]).cos()
                            })
                            .sum::<f64>()
                    })
                    .collect(),
            }
        })
        .collect();
    Record::new("coloured.csv", t, channels)
}

fn twin_records(phi: f64, seed: u64) -> Option<(Record, Record, Vec<f64>)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let arm = Arm::uniform(2, Arm::thesis_link());
    let q2 = if rng.gen::<f64>() < 0.75 {
        rng.gen_range(0.6..1.9)
    } else {
        rng.gen_range(2.2..2.8)
    };
    let split = rng.gen_range(0.2..0.8f64);
    let a = 0.05;
    let init = vec![a * split.sqrt(), a * (1.0 - split).sqrt()];
    let mm = modal_model(&arm, &[0.0, q2]).ok()?;
    let resp = simulate(&arm, &Simulation::free(vec![0.0, q2], init, 20.0, 29.0)).ok()?;
    let n = resp.time_s.len();
    let clean: Vec<Channel> = (0..2)
        .map(|j| Channel {
            name: format!("q{}_rad", j + 1),
            values: resp.q_rad.iter().map(|q| q[j]).collect(),
        })
        .collect();
    let noisy: Vec<Channel> = clean
        .iter()
        .map(|c| {
            let e = ar1(n, phi, 1.5e-4, &mut rng);
            Channel {
                name: c.name.clone(),
                values: c.values.iter().zip(e).map(|(v, e)| v + e).collect(),
            }
        })
        .collect();
    Some((
        Record::new("twin-clean.csv", resp.time_s.clone(), clean),
        Record::new("twin.csv", resp.time_s.clone(), noisy),
        mm.modes.iter().map(|m| m.natural_frequency_hz).collect(),
    ))
}

/// The estimates of `noisy` more than 2 sigma from the noise-free fit `clean`.
fn print_misses(seed: u64, noisy: &ModalResult, clean: &ModalResult) {
    let labels = |r: &ModalResult| {
        r.products
            .iter()
            .map(|p| p.label.clone())
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (k, (m, c)) in noisy.modes.iter().zip(&clean.modes).enumerate() {
        let z = (m.frequency_hz - c.frequency_hz) / m.frequency_std_hz;
        if z.abs() > 2.0 {
            println!(
                "miss: seed {seed} mode {} z {z:+.2} ({:.6} vs {:.6} Hz, xi {:.5}) residual_to_noise {:?}\n      noisy products [{}] drift {:?}\n      clean products [{}] drift {:?}",
                k + 1,
                m.frequency_hz,
                c.frequency_hz,
                c.damping_ratio,
                noisy.residual_to_noise,
                labels(noisy),
                m.drift.as_ref().map(|d| d.shift_hz),
                labels(clean),
                c.drift.as_ref().map(|d| d.shift_hz)
            );
        }
    }
}

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .map_or(100, |s| s.parse().expect("SEEDS"));
    let misses = std::env::args().any(|a| a == "--misses");
    let opts = ModalOptions::default();
    println!("| case | records | failures | 2-sigma coverage f / xi | sd(z) f / xi | white sigma: coverage f / xi | white sd(z) f / xi | residual_to_noise median / max |");
    println!("|---|---|---|---|---|---|---|---|");
    for phi in [0.0, 0.5, 0.8].into_iter().filter(|_| !misses) {
        let mut t = Tally::default();
        for s in 0..seeds {
            let r = identify(&linear_record(phi, 1000 + s), &opts).unwrap();
            t.add(&r, &[(0.911, 0.00175), (1.59, 0.003)]);
        }
        t.print(&format!("linear, AR(1) phi = {phi}"));
    }
    for phi in [0.0, 0.8] {
        let mut t = Tally::default();
        for s in 0..seeds {
            let Some((clean, noisy, lin)) = twin_records(phi, 5000 + s) else {
                t.records += 1;
                t.failures += 1;
                continue;
            };
            let Ok(rc) = identify(&clean, &opts) else {
                t.records += 1;
                t.failures += 1;
                continue;
            };
            let truth: Vec<(f64, f64)> = rc
                .modes
                .iter()
                .map(|m| (m.frequency_hz, m.damping_ratio))
                .collect();
            if truth.len() == lin.len() {
                t.shift
                    .extend(truth.iter().zip(&lin).map(|(m, f)| m.0 / f - 1.0));
            }
            match identify(&noisy, &opts) {
                Ok(r) => {
                    if misses {
                        print_misses(5000 + s, &r, &rc);
                    }
                    t.add(&r, &truth)
                }
                Err(_) => {
                    t.records += 1;
                    t.failures += 1;
                }
            }
        }
        t.print(&format!("nonlinear twin, 0.05 rad, AR(1) phi = {phi}"));
    }
}
