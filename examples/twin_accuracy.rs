//! Accuracy of the whole chain on digital-twin recordings (issue 7 targets).
//! Run with `scripts/twin-accuracy` (release build). Prints one line per case
//! and the worst figure against each target.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a measurement script: failing loudly is right

use modecap::analyze::{analyze, AnalyzeOptions};
use modecap::modal::records::{read_record, ReadOptions};
use modecap::modal::{identify, ModalOptions};
use modecap::model::modes::modal_model;
use modecap::progress::Silent;
use modecap::rig::Rig;
use modecap::synth::{generate, SynthSpec};
use std::collections::HashMap;
use std::path::Path;

fn read_csv(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(p).expect("csv");
    let h = r
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    let rows = r
        .records()
        .map(|x| x.expect("row").iter().map(String::from).collect())
        .collect();
    (h, rows)
}

fn col(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|x| x == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// (rms px, identity errors, points compared)
fn track_errors(tracks: &Path, truth: &Path) -> (f64, usize, usize) {
    let (th, tr) = read_csv(truth);
    let mut truth_pts: HashMap<(u64, usize), (f64, f64)> = HashMap::new();
    for r in &tr {
        truth_pts.insert(
            (
                r[col(&th, "frame")].parse().unwrap(),
                r[col(&th, "target")].parse().unwrap(),
            ),
            (
                r[col(&th, "x_px")].parse().unwrap(),
                r[col(&th, "y_px")].parse().unwrap(),
            ),
        );
    }
    let (mh, mr) = read_csv(tracks);
    let (mut ss, mut n, mut swaps) = (0.0, 0usize, 0usize);
    for r in &mr {
        if r[col(&mh, "flag")] != "measured" {
            continue;
        }
        let key = (
            r[col(&mh, "frame")].parse().unwrap(),
            r[col(&mh, "target")].parse().unwrap(),
        );
        let (x, y): (f64, f64) = (
            r[col(&mh, "x_px")].parse().unwrap(),
            r[col(&mh, "y_px")].parse().unwrap(),
        );
        if let Some((tx, ty)) = truth_pts.get(&key) {
            let d2 = (x - tx).powi(2) + (y - ty).powi(2);
            if d2 > 25.0 {
                swaps += 1;
            } else {
                ss += d2;
                n += 1;
            }
        }
    }
    ((ss / n.max(1) as f64).sqrt(), swaps, n)
}

/// RMS of (measured q - mean) - (true q - mean) per joint, on common frames.
fn angle_rms(angles: &Path, truth: &Path) -> f64 {
    let (ah, ar) = read_csv(angles);
    let (th, tr) = read_csv(truth);
    let tmap: HashMap<u64, &Vec<String>> = tr
        .iter()
        .map(|r| (r[col(&th, "frame")].parse().unwrap(), r))
        .collect();
    let n = ah.iter().filter(|c| c.starts_with('q')).count();
    let mut worst: f64 = 0.0;
    for j in 1..=n {
        let name = format!("q{j}_rad");
        let (ca, ct) = (col(&ah, &name), col(&th, &name));
        let pairs: Vec<(f64, f64)> = ar
            .iter()
            .filter_map(|r| {
                let f: u64 = r[col(&ah, "frame")].parse().ok()?;
                let m: f64 = r[ca].parse().ok()?;
                let t: f64 = tmap.get(&f)?[ct].parse().ok()?;
                Some((m, t))
            })
            .collect();
        let mm = pairs.iter().map(|p| p.0).sum::<f64>() / pairs.len() as f64;
        let mt = pairs.iter().map(|p| p.1).sum::<f64>() / pairs.len() as f64;
        let rms = (pairs
            .iter()
            .map(|p| ((p.0 - mm) - (p.1 - mt)).powi(2))
            .sum::<f64>()
            / pairs.len() as f64)
            .sqrt();
        worst = worst.max(rms);
    }
    worst
}

fn main() {
    let rig_path = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/thesis-2link.toml");
    let rig = Rig::load(rig_path).expect("rig");
    let arm = rig.arm().expect("arm").clone();
    let q2 = modecap::model::decouple::two_link_decoupling_q2(&arm).expect("q2");
    let tmp = tempfile::tempdir().expect("tmp");
    // (label, posture Q2 offset deg, q0, seed, drop fraction)
    let cases = [
        ("decoupled", 0.0, [0.015, 0.01], 1u64, 0.0),
        ("decoupled+drops", 0.0, [0.01, 0.015], 2, 0.02),
        ("coupled Q2=110", -21.38, [0.012, 0.012], 3, 0.01),
        ("coupled Q2=150", 18.62, [0.01, 0.012], 4, 0.0),
    ];
    println!("case                 | track rms px | swaps | angle rms rad | f vs ideal (rel) | damping err | pred vs true-posture | avi vs png");
    let mut worst = [0.0f64; 6];
    let mut swaps_total = 0;
    for (label, dq, q0, seed, drop) in cases {
        let posture = vec![0.0, q2 + f64::to_radians(dq)];
        let mut spec = SynthSpec::new(posture.clone(), q0.to_vec(), 20.0, 29.0);
        spec.noise_grey = 3.0;
        spec.blur_px = 1.0;
        spec.gradient = 0.2;
        spec.distractors = 3;
        spec.drop_fraction = drop;
        spec.seed = seed;
        let dir = tmp.path().join(format!("case{seed}"));
        #[cfg(feature = "opencv")]
        {
            spec.video = Some(dir.join("rec.avi"));
        }
        generate(&rig, &spec, &dir, &|_, _| {}).expect("synth");
        let out = dir.join("out");
        let opts = AnalyzeOptions {
            input: dir.join("frames"),
            rig: rig_path.into(),
            out_dir: out.clone(),
            timestamps: Some(dir.join("timestamps.csv")),
            ..AnalyzeOptions::default()
        };
        let a = analyze(&opts, &Silent).expect("analyze");
        let (trms, swaps, _) = track_errors(&out.join("tracks.csv"), &dir.join("truth.csv"));
        swaps_total += swaps;
        let arms = angle_rms(&out.join("angles.csv"), &dir.join("truth_angles.csv"));
        // the ideal estimator: the same identification on the true angles, same segment
        let truth_rec =
            read_record(&dir.join("truth_angles.csv"), &ReadOptions::default()).expect("truth");
        let ideal = identify(
            &truth_rec,
            &ModalOptions {
                modes: Some(2),
                from_s: Some(a.report.segment_s[0]),
                to_s: Some(a.report.segment_s[1]),
                ..ModalOptions::default()
            },
        )
        .expect("ideal");
        let truth_model = modal_model(&arm, &posture).expect("model");
        let mut f_err: f64 = 0.0;
        let mut z_err: f64 = 0.0;
        let mut p_err: f64 = 0.0;
        for m in &a.report.modes {
            let fi = ideal
                .modes
                .iter()
                .map(|x| x.frequency_hz)
                .min_by(|x, y| {
                    (x - m.measured_hz)
                        .abs()
                        .total_cmp(&(y - m.measured_hz).abs())
                })
                .unwrap_or(f64::NAN);
            f_err = f_err.max(((m.measured_hz - fi) / fi).abs());
            let tm = truth_model
                .modes
                .iter()
                .min_by(|x, y| {
                    (x.natural_frequency_hz - m.predicted_linear_hz)
                        .abs()
                        .total_cmp(&(y.natural_frequency_hz - m.predicted_linear_hz).abs())
                })
                .expect("mode");
            z_err = z_err.max(((m.damping_ratio - tm.damping_ratio) / tm.damping_ratio).abs());
            // like with like: the linear model at the measured posture
            // against the linear model at the true one (predicted_hz adds
            // the backbone's amplitude shift, up to 7e-5 here)
            p_err = p_err.max(
                ((m.predicted_linear_hz - tm.natural_frequency_hz) / tm.natural_frequency_hz).abs(),
            );
        }
        #[cfg_attr(not(all(feature = "opencv", feature = "ffmpeg")), allow(unused_mut))]
        let mut avi_err = f64::NAN;
        #[cfg(all(feature = "opencv", feature = "ffmpeg"))]
        {
            let mut o2 = opts.clone();
            o2.input = dir.join("rec.avi");
            o2.out_dir = dir.join("out-avi");
            o2.timestamps = None;
            if let Ok(b) = analyze(&o2, &Silent) {
                avi_err = 0.0;
                for (x, y) in a.report.modes.iter().zip(&b.report.modes) {
                    avi_err = avi_err.max(((x.measured_hz - y.measured_hz) / x.measured_hz).abs());
                }
            }
        }
        println!(
            "{label:20} | {trms:12.4} | {swaps:5} | {arms:13.2e} | {f_err:16.2e} | {:10.1}% | {p_err:20.2e} | {avi_err:10.2e}",
            z_err * 100.0
        );
        for (w, v) in worst
            .iter_mut()
            .zip([trms, arms, f_err, z_err, p_err, avi_err])
        {
            if v.is_finite() {
                *w = w.max(v);
            }
        }
    }
    println!("\nworst: track rms {:.4} px (target 0.03), identity errors {swaps_total} (target 0), angle rms {:.2e} rad (target 2e-4),", worst[0], worst[1]);
    println!(
        "       f vs ideal {:.2e} (target 2e-4), damping {:.1} % (target 6 %), predicted {:.2e} (target 1e-4), avi vs png {:.2e} (target 5e-4)",
        worst[2],
        worst[3] * 100.0,
        worst[4],
        worst[5]
    );
}
