//! The backbone (issue 13 point 2) against the nonlinear simulation: on
//! random 2- and 3-link arms at random postures, a free decay from a random
//! mixture of every mode (largest joint amplitude up to 0.05 rad) is
//! simulated, noise-free, and identified by the modal stage `analyze` uses
//! (`modal::identify_channels`); each measured frequency is compared with
//! the model's frequency at the measured amplitudes
//! (`analyze::predict::predict_at_amplitude`, the code `analyze` runs) and
//! with the linear model's.
//!
//! cargo run --release --example backbone_accuracy [-- ARMS [SEED]]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::analyze::predict::predict_at_amplitude;
use modecap::modal::{identify_channels, ModalOptions};
use modecap::model::modes::modal_model;
use modecap::model::simulate::{simulate, Simulation};
use modecap::model::{Arm, Link};
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

struct Case {
    arm: Arm,
    posture_rad: Vec<f64>,
    initial_rad: Vec<f64>,
    initial_rad_s: Vec<f64>,
    amplitude_rad: f64,
}

fn random_case(rng: &mut impl Rng, n: usize) -> Case {
    let links: Vec<Link> = (0..n)
        .map(|_| {
            let len = rng.gen_range(0.15..0.4);
            let m = rng.gen_range(0.05..0.3);
            Link {
                length_m: len,
                centroid_m: len * rng.gen_range(0.3..0.7),
                mass_kg: m,
                inertia_kg_m2: m * len * len / 12.0 * rng.gen_range(0.5..1.5),
                stiffness_nm_per_rad: rng.gen_range(0.2..1.0),
                damping_ratio: rng.gen_range(0.001..0.003),
            }
        })
        .collect();
    let arm = Arm {
        links,
        payload_mass_kg: 0.0,
        payload_inertia_kg_m2: 0.0,
    };
    let mut posture_rad = vec![rng.gen_range(-PI..PI)];
    for _ in 1..n {
        let a: f64 = rng.gen_range(20.0f64..160.0).to_radians();
        posture_rad.push(if rng.gen_bool(0.5) { a } else { -a });
    }
    let mm = modal_model(&arm, &posture_rad).unwrap();
    // every mode at a random weight and phase
    let mut q0 = vec![0.0; n];
    let mut v0 = vec![0.0; n];
    let mut peak = vec![0.0; n];
    for m in &mm.modes {
        let w: f64 = rng.gen_range(0.3..1.0);
        let ph: f64 = rng.gen_range(0.0..2.0 * PI);
        let big = m.shape.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for j in 0..n {
            let s = w * m.shape[j] / big;
            q0[j] += s * ph.cos();
            v0[j] -= s * ph.sin() * m.natural_frequency_rad_s;
            peak[j] += s.abs();
        }
    }
    let amplitude_rad = rng.gen_range(0.01..0.05);
    let scale = amplitude_rad / peak.iter().fold(0.0f64, |a, v| a.max(*v));
    Case {
        arm,
        posture_rad,
        initial_rad: q0.iter().map(|v| v * scale).collect(),
        initial_rad_s: v0.iter().map(|v| v * scale).collect(),
        amplitude_rad,
    }
}

struct Outcome {
    /// per measured mode: (relative error vs backbone, vs linear, relative shift)
    rows: Vec<(f64, f64, f64)>,
    /// per model mode: the ideal fit (every mode, and every second-order
    /// line tied to its parents) against the backbone
    ideal: Vec<f64>,
    /// the same with every second-order line a free damped sinusoid, and
    /// the largest relative move of a free line from its combination
    free: (Vec<f64>, f64),
    margin: f64,
    resonance: String,
    /// an internal resonance close enough to invalidate the expansion
    flagged: bool,
}

fn run(c: &Case) -> Option<Outcome> {
    let mm = modal_model(&c.arm, &c.posture_rad).ok()?;
    let f1 = mm.modes[0].natural_frequency_hz;
    let fmax = mm.modes.last()?.natural_frequency_hz;
    let duration_s = 25.0 / f1;
    let rate_hz = (12.0 * fmax).max(29.0);
    let mut sim = Simulation::free(
        c.posture_rad.clone(),
        c.initial_rad.clone(),
        duration_s,
        rate_hz,
    );
    sim.initial_rad_s = c.initial_rad_s.clone();
    let r = simulate(&c.arm, &sim).ok()?;
    let n = c.arm.dof();
    let chans: Vec<Vec<f64>> = (0..n)
        .map(|j| r.q_rad.iter().map(|q| q[j]).collect())
        .collect();
    let names: Vec<String> = (1..=n).map(|j| format!("q{j}_rad")).collect();
    let named: Vec<(&str, &[f64])> = names
        .iter()
        .zip(&chans)
        .map(|(a, b)| (a.as_str(), b.as_slice()))
        .collect();
    let modal = identify_channels(
        "simulated",
        &r.time_s,
        &named,
        &ModalOptions {
            modes: Some(n),
            from_s: Some(0.0),
            ..ModalOptions::default()
        },
    )
    .ok()?;
    let p = predict_at_amplitude(&c.arm, &c.posture_rad, &modal, rate_hz).ok()?;
    let rows = p
        .pairs
        .iter()
        .map(|&(m, j)| {
            let f = modal.modes[m].frequency_hz;
            let pm = &p.modes[j];
            (
                (f - pm.frequency_hz) / pm.frequency_hz,
                (f - pm.linear_frequency_hz) / pm.linear_frequency_hz,
                (pm.frequency_hz - pm.linear_frequency_hz) / pm.linear_frequency_hz,
            )
        })
        .collect();
    let (margin, resonance) = p
        .backbone
        .nearest_resonance
        .as_ref()
        .map_or((f64::INFINITY, String::new()), |r| (r.margin, r.describe()));
    let (ideal, _) = ideal_fit(c, &r.time_s, &chans, &p.backbone, duration_s, Lines::Tied);
    let free = ideal_fit(c, &r.time_s, &chans, &p.backbone, duration_s, Lines::Free);
    Some(Outcome {
        rows,
        ideal,
        free,
        margin,
        resonance,
        flagged: !p.backbone.near_resonances.is_empty(),
    })
}

/// How the second-order lines are fitted beside the modes.
#[derive(Clone, Copy)]
enum Lines {
    /// Tied to their parents (frequency sum n_i w_i, decay sum |n_i| a_i),
    /// as issue 13 point 1 fits them; the centre's decaying shift (f_i -
    /// f_i) included.
    Tied,
    /// Each with a free pole of its own, started at its combination.
    Free,
}

/// Fit every mode and every second-order line (2 f_i, f_i + f_j,
/// |f_i - f_j|) from the model's own start values; predict each mode's
/// fitted frequency from the fitted amplitudes and decays. Returns per mode
/// the relative error against the backbone, and for [`Lines::Free`] the
/// largest relative move of a line's frequency from its combination.
fn ideal_fit(
    c: &Case,
    time_s: &[f64],
    chans: &[Vec<f64>],
    bb: &modecap::model::backbone::Backbone,
    duration_s: f64,
    lines: Lines,
) -> (Vec<f64>, f64) {
    use modecap::modal::fit::{fit_model, Layout, Obs, Start};
    use modecap::modal::pencil::Pole;
    use modecap::modal::products::of_order;
    use modecap::model::backbone::DecayingAmplitude;
    let n = c.arm.dof();
    let mm = modal_model(&c.arm, &c.posture_rad).unwrap();
    let modes: Vec<Pole> = mm
        .modes
        .iter()
        .zip(&bb.omega_rad_s)
        .map(|(m, &w)| Pole {
            decay_per_s: m.damping_ratio * m.natural_frequency_rad_s,
            omega_rad_s: w,
        })
        .collect();
    let products: Vec<_> = of_order(2, &modes);
    let refs: Vec<&[f64]> = chans.iter().map(|c| c.as_slice()).collect();
    let (layout, start) = match lines {
        Lines::Tied => (
            Layout::new(n, n).with_products(products.clone()),
            modes.clone(),
        ),
        Lines::Free => {
            let free: Vec<Pole> = products
                .iter()
                .filter(|p| !p.is_dc())
                .map(|p| p.pole(&modes))
                .collect();
            let start: Vec<Pole> = modes.iter().copied().chain(free).collect();
            (Layout::new(start.len(), n), start)
        }
    };
    let obs = Obs::new(time_s, &refs, 0.0);
    let st = Start {
        poles: start.clone(),
        drift_rad_s: Vec::new(),
    };
    let Ok(fit) = fit_model(&obs, &layout, &st, 0.0) else {
        return (vec![f64::NAN; n], f64::NAN);
    };
    let moved = fit.poles[n..]
        .iter()
        .zip(&start[n..])
        .map(|(p, s)| ((p.omega_rad_s - s.omega_rad_s) / s.omega_rad_s).abs())
        .fold(0.0f64, f64::max);
    let amps: Vec<DecayingAmplitude> = (0..n)
        .map(|i| {
            let z: Vec<rustfft::num_complex::Complex64> = (0..n)
                .map(|ch| {
                    rustfft::num_complex::Complex64::new(fit.coeffs[ch][i].0, -fit.coeffs[ch][i].1)
                })
                .collect();
            DecayingAmplitude {
                modal_amplitude: bb.modal_amplitude(i, &z),
                decay_per_s: fit.poles[i].decay_per_s,
            }
        })
        .collect();
    let errs = (0..n)
        .map(|i| {
            let pred = bb.fitted_omega_rad_s(i, &amps, fit.poles[i].decay_per_s, duration_s);
            let got = fit.poles[i].decay_per_s.hypot(fit.poles[i].omega_rad_s);
            (got - pred) / pred
        })
        .collect();
    (errs, moved)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arms: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    println!("arm | links | amp rad | resonance margin (nearest)      | modal stage, per mode: err vs backbone, err vs linear, backbone shift | ideal fit (lines tied): err vs backbone per mode | lines free: err per mode, largest line move");
    // [links - 2][flagged]: worst (modal stage vs backbone, vs linear, ideal
    // vs backbone, free lines vs backbone), count
    let mut worst = [[[0.0f64; 4]; 2]; 2];
    let mut counted = [[0usize; 2]; 2];
    let mut failed = 0;
    for k in 0..arms {
        let n = 2 + k % 2;
        let c = random_case(&mut rng, n);
        let Some(o) = run(&c) else {
            failed += 1;
            println!("{k:3} | {n} | fit or simulation failed");
            continue;
        };
        let cells: Vec<String> = o
            .rows
            .iter()
            .enumerate()
            .map(|(i, r)| format!("f{}: {:+.2e} {:+.2e} {:+.2e}", i + 1, r.0, r.1, r.2))
            .collect();
        println!(
            "{k:3} | {n} | {:.3} | {:8.3} {:22}{} | {} | {} | {} {:.1e}",
            c.amplitude_rad,
            o.margin,
            o.resonance,
            if o.flagged { " *" } else { "  " },
            cells.join("  "),
            cells_of(&o.ideal),
            cells_of(&o.free.0),
            o.free.1
        );
        let (g, fl) = (n - 2, usize::from(o.flagged));
        counted[g][fl] += 1;
        let w = &mut worst[g][fl];
        for r in &o.rows {
            w[0] = w[0].max(r.0.abs());
            w[1] = w[1].max(r.1.abs());
        }
        for (slot, errs) in [(2, &o.ideal), (3, &o.free.0)] {
            for v in errs {
                w[slot] = w[slot].max(if v.is_finite() {
                    v.abs()
                } else {
                    f64::INFINITY
                });
            }
        }
    }
    println!("(* = an internal resonance within the backbone's margins: the expansion is not valid there, and analyze warns)");
    for (g, name) in ["2-link", "3-link"].iter().enumerate() {
        for (fl, what) in ["no internal resonance", "near an internal resonance (*)"]
            .iter()
            .enumerate()
        {
            let w = worst[g][fl];
            println!(
                "{name}, {what}: {} arms; worst |f - backbone| / backbone: ideal fit {:.2e} (target 2e-5), lines free {:.2e}, modal stage {:.2e}; worst |f - linear| / linear (modal stage) {:.2e}",
                counted[g][fl], w[2], w[3], w[0], w[1]
            );
        }
    }
    println!("failed: {failed}");
}

fn cells_of(errs: &[f64]) -> String {
    errs.iter()
        .map(|v| format!("{v:+.2e}"))
        .collect::<Vec<_>>()
        .join(" ")
}
