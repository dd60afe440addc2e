//! Monte Carlo of the model update (issue 13 point 6): digital twins of the
//! thesis 2-link arm whose true joints are off the rig's, each rendered to
//! frames (`synth::generate`) and analysed with the rig
//! (`analyze::analyze`, the code `modecap analyze` runs), its
//! `updated_model` against the twin's truth.
//!
//! Each seed draws: both stiffnesses off the rig's by a factor uniform in
//! [0.9, 1.1]; both damping ratios uniform in [0.0012, 0.0025] (the rig's
//! 0.00175 in the middle); a coupled posture Q2 uniform in 88-100 deg
//! (both modes move both joints; f2 / f1 = 2.4-2.7 at the rig's joints,
//! clear of the decoupling posture, 131.4 deg, and, with the joints 10 %
//! off, of the 2:1 and 3:1 internal resonances, 115 and 78 deg); a release
//! from a random mixture of the two joints, largest angle 0.02-0.04 rad.
//! 12 s at 29 frames/s, 640x480, noise 2 grey levels, blur 0.8 px (the
//! one-seed test's recording, `tests/analyze.rs`).
//!
//! Prints one line per seed and the fractions: stiffness within 0.5 %,
//! within 3 sigma, damping ratio within 10 % and within 10 % or named
//! poorly determined by the report (`DampingPoorlyDetermined`), per joint
//! and all joints, with the rms of error / sigma (1 for an honest sigma).
//! The sigma carries the measured posture's error
//! (`analyze::posture`: the offsets' std and the centroids' systematic
//! error).
//!
//! With `--true-posture` the model is evaluated at the twin's true rest
//! posture instead of the measured one (`analyze --posture-deg`, taken as
//! exact: no posture term in the sigma): the share of the error that the
//! measured posture brings.
//!
//! cargo run --release --example update_montecarlo [-- SEEDS [FIRST] [--true-posture]]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::analyze::{analyze, AnalyzeOptions};
use modecap::progress::Silent;
use modecap::rig::Rig;
use modecap::synth::{generate, SynthSpec};
use modecap::warning::Warning;
use rand::{Rng, SeedableRng};
use std::path::Path;

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-2link.toml");

/// Per joint of one twin: stiffness relative error, its error / sigma,
/// damping ratio relative error, and whether the report warned that the
/// damping ratio is poorly determined (`DampingPoorlyDetermined`).
type Joint = (f64, f64, f64, bool);
type Errors = Vec<Joint>;

fn one(seed: u64, dir: &Path, true_posture: bool) -> Result<(String, Errors), String> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let text = std::fs::read_to_string(RIG).unwrap();
    let nominal = Rig::load(RIG).unwrap();
    let mut truth = nominal.arm().unwrap().clone();
    for l in &mut truth.links {
        l.stiffness_nm_per_rad *= rng.gen_range(0.9..1.1);
        l.damping_ratio = rng.gen_range(0.0012..0.0025);
    }
    let q2: f64 = rng.gen_range(88.0f64..100.0).to_radians();
    let amp = rng.gen_range(0.02..0.04);
    let mix: f64 = rng.gen_range(-1.0..1.0);
    let q0 = if rng.gen_bool(0.5) {
        vec![amp, amp * mix]
    } else {
        vec![amp * mix, amp]
    };
    let true_rig = dir.join("true.toml");
    let body = modecap::rig_write::rig_with_joints(&text, Path::new(RIG), &truth, "twin truth")
        .map_err(|e| e.to_string())?;
    std::fs::write(&true_rig, body).unwrap();
    let rig = Rig::load(&true_rig).map_err(|e| e.to_string())?;
    let mut spec = SynthSpec::new(vec![0.0, q2], q0.clone(), 12.0, 29.0);
    spec.noise_grey = 2.0;
    spec.blur_px = 0.8;
    spec.seed = seed;
    let rec = dir.join("rec");
    generate(&rig, &spec, &rec, &|_, _| {}).map_err(|e| e.to_string())?;
    let out = analyze(
        &AnalyzeOptions {
            input: rec.join("frames"),
            rig: RIG.into(),
            out_dir: dir.join("out"),
            posture_deg: true_posture.then(|| vec![0.0, q2.to_degrees()]),
            ..AnalyzeOptions::default()
        },
        &Silent,
    )
    .map_err(|e| e.to_string())?;
    let u = out
        .report
        .updated_model
        .as_ref()
        .ok_or("no updated model")?;
    let mut errs = Vec::new();
    let poor: Vec<usize> = out
        .report
        .warnings
        .iter()
        .flat_map(|w| match w {
            Warning::DampingPoorlyDetermined { joints, .. } => joints.clone(),
            _ => Vec::new(),
        })
        .collect();
    let rest = &out.report.posture_deg;
    let mut line = format!(
        "Q2 {:6.2} deg  q0 ({:+.4}, {:+.4}) rad  rest posture error ({:+.4}, {:+.4}) deg |",
        q2.to_degrees(),
        q0[0],
        q0[1],
        rest[0],
        rest[1] - q2.to_degrees()
    );
    for (i, t) in truth.links.iter().enumerate() {
        let k = u.joints[i].stiffness_nm_per_rad;
        let sd = u.joints[i].stiffness_std_nm_per_rad;
        let z = u.joints[i].damping_ratio;
        let zsd = u.joints[i].damping_ratio_std;
        let ek = (k - t.stiffness_nm_per_rad) / t.stiffness_nm_per_rad;
        let zk = (k - t.stiffness_nm_per_rad) / sd;
        let ez = (z - t.damping_ratio) / t.damping_ratio;
        line += &format!(
            " k{}: {:+5.1} % off rig, err {:+.4} % ({:+5.2} sigma), xi {:.5} err {:+5.1} % ({:+5.2} sigma){} |",
            i + 1,
            (t.stiffness_nm_per_rad / nominal.arm().unwrap().links[i].stiffness_nm_per_rad - 1.0)
                * 100.0,
            ek * 100.0,
            zk,
            t.damping_ratio,
            ez * 100.0,
            (z - t.damping_ratio) / zsd,
            if poor.contains(&(i + 1)) {
                " poorly determined"
            } else {
                ""
            }
        );
        errs.push((ek, zk, ez, poor.contains(&(i + 1))));
    }
    Ok((line, errs))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let first: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let true_posture = args.iter().any(|a| a == "--true-posture");
    let mut all: Vec<Errors> = Vec::new();
    let mut failed = 0;
    for seed in first..first + seeds {
        let dir = tempfile::tempdir().unwrap();
        match one(seed, dir.path(), true_posture) {
            Ok((line, e)) => {
                println!("seed {seed:4} | {line}");
                all.push(e);
            }
            Err(e) => {
                failed += 1;
                println!("seed {seed:4} | failed: {e}");
            }
        }
    }
    let frac = |f: &dyn Fn(&Joint) -> bool, joint: Option<usize>| -> f64 {
        let v: Vec<bool> = all
            .iter()
            .flat_map(|e| e.iter().enumerate())
            .filter(|(i, _)| joint.is_none_or(|j| j == *i))
            .map(|(_, x)| f(x))
            .collect();
        100.0 * v.iter().filter(|b| **b).count() as f64 / v.len().max(1) as f64
    };
    println!(
        "{} twins ({} failed), seeds {first}..{}",
        all.len(),
        failed,
        first + seeds - 1
    );
    for (name, joint) in [("joint 1", Some(0)), ("joint 2", Some(1)), ("all", None)] {
        let rms_z = {
            let v: Vec<f64> = all
                .iter()
                .flat_map(|e| e.iter().enumerate())
                .filter(|(i, _)| joint.is_none_or(|j| j == *i))
                .map(|(_, x)| x.1 * x.1)
                .collect();
            (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
        };
        let worst_k = all
            .iter()
            .flat_map(|e| e.iter().enumerate())
            .filter(|(i, _)| joint.is_none_or(|j| j == *i))
            .fold(0.0f64, |a, (_, x)| a.max(x.0.abs()));
        println!(
            "{name}: stiffness within 0.5 %: {:.1} % (worst {:.3} %), within 3 sigma: {:.1} % (rms error/sigma {:.2}), damping within 10 %: {:.1} %, within 10 % or warned poorly determined: {:.1} % (warned: {:.1} %)",
            frac(&|x| x.0.abs() < 5e-3, joint),
            worst_k * 100.0,
            frac(&|x| x.1.abs() < 3.0, joint),
            rms_z,
            frac(&|x| x.2.abs() < 0.1, joint),
            frac(&|x| x.2.abs() < 0.1 || x.3, joint),
            frac(&|x| x.3, joint),
        );
    }
}
