//! Accuracy of `modecap::modal::identify` (issue 6), printed as tables:
//! synthetic two-mode free decays over the grid (noise, duration,
//! rate, damping, with and without 3 % dropped samples), then the real
//! Tracker pendulum exports against their authors' periods and Q. The
//! thesis-style estimates (plain FFT peak, log decrement of sampled peaks)
//! are printed beside.
//!
//! cargo run --release --example modal_accuracy [-- SEEDS [REAL_DIR]]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::modal::records::{read_record, Channel, ReadOptions, Record};
use modecap::modal::{identify, ModalOptions};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

const F_HZ: [f64; 2] = [0.911, 1.59];
// mode shapes (rad) on (q1, q2), roughly the thesis' 2-link modes
const SHAPE: [[f64; 2]; 2] = [[0.05, 0.02], [-0.012, 0.04]];
const OFFSET: [f64; 2] = [0.01, 2.293];

struct Case {
    noise: f64,
    duration_s: f64,
    rate_hz: f64,
    xi: f64,
    drop: f64,
}

fn synth(c: &Case, seed: u64) -> (Record, [f64; 2]) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let nd = Normal::new(0.0, c.noise).unwrap();
    let xis = [c.xi, 0.8 * c.xi];
    let ph: [f64; 2] = [rng.gen_range(0.0..2.0 * PI), rng.gen_range(0.0..2.0 * PI)];
    let n = (c.duration_s * c.rate_hz).round() as usize;
    let mut t = Vec::new();
    let mut q = [Vec::new(), Vec::new()];
    for i in 0..n {
        let ti = i as f64 / c.rate_hz;
        if c.drop > 0.0 && rng.gen::<f64>() < c.drop {
            continue;
        }
        t.push(ti);
        for (j, qj) in q.iter_mut().enumerate() {
            let mut v = OFFSET[j];
            for k in 0..2 {
                let wn = 2.0 * PI * F_HZ[k];
                let wd = wn * (1.0 - xis[k] * xis[k]).sqrt();
                v += SHAPE[k][j] * (-xis[k] * wn * ti).exp() * (wd * ti + ph[k]).cos();
            }
            qj.push(v + nd.sample(&mut rng));
        }
    }
    let [q1, q2] = q;
    let rec = Record::new(
        "synthetic.csv",
        t,
        vec![
            Channel {
                name: "q1_rad".into(),
                values: q1,
            },
            Channel {
                name: "q2_rad".into(),
                values: q2,
            },
        ],
    );
    (rec, xis)
}

#[derive(Default)]
struct Acc {
    n: usize,
    fail: usize,
    f_err: Vec<f64>,
    x_err: Vec<f64>,
    f_z: Vec<f64>,
    x_z: Vec<f64>,
    f_crlb_ratio: Vec<f64>,
    x_crlb_ratio: Vec<f64>,
    thesis_f_err: Vec<f64>,
    thesis_x_err: Vec<f64>,
    interp_x_err: Vec<f64>,
    power_ratio: Vec<f64>,
}

fn pct(v: &[f64], p: f64) -> f64 {
    let mut s: Vec<f64> = v
        .iter()
        .map(|x| x.abs())
        .filter(|x| x.is_finite())
        .collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(|a, b| a.total_cmp(b));
    s[((s.len() - 1) as f64 * p).round() as usize]
}

fn std(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn cover(z: &[f64]) -> f64 {
    z.iter().filter(|z| z.abs() <= 2.5).count() as f64 / z.len() as f64
}

fn run_case(c: &Case, seeds: u64, acc: &mut Acc, base_seed: u64) {
    for s in 0..seeds {
        let (rec, xis) = synth(c, base_seed * 1000 + s);
        acc.n += 1;
        let r = match identify(&rec, &ModalOptions::default()) {
            Ok(r) if r.modes.len() == 2 => r,
            _ => {
                acc.fail += 1;
                continue;
            }
        };
        for (k, m) in r.modes.iter().enumerate() {
            let ef = m.frequency_hz - F_HZ[k];
            let ex = m.damping_ratio - xis[k];
            acc.f_err.push(ef / F_HZ[k]);
            acc.x_err.push(ex / xis[k]);
            acc.f_z.push(ef / m.frequency_std_hz);
            acc.x_z.push(ex / m.damping_ratio_std);
            acc.f_crlb_ratio
                .push(m.frequency_std_hz / m.crlb_frequency_hz);
            acc.x_crlb_ratio
                .push(m.damping_ratio_std / m.crlb_damping_ratio);
            acc.power_ratio.push(m.residual_power_ratio);
            if let Some(f) = m.thesis_fft_peak_hz {
                acc.thesis_f_err.push((f - F_HZ[k]) / F_HZ[k]);
            }
            if let Some(x) = m.thesis_damping_ratio {
                acc.thesis_x_err.push((x - xis[k]) / xis[k]);
            }
            if let Some(x) = m.logdec_interpolated_damping_ratio {
                acc.interp_x_err.push((x - xis[k]) / xis[k]);
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let real_dir = args.get(2).cloned().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../shared/real/pendulum-tracks"
        )
        .to_string()
    });

    println!("# Synthetic two-mode free decays (f = 0.911, 1.59 Hz; xi2 = 0.8 xi1; 2 channels)");
    println!("# {seeds} seeds per grid point; errors relative; z = error / sigma");
    println!();
    println!(
        "{:>7} {:>4} {:>4} {:>7} {:>5} | {:>9} {:>9} {:>7} | {:>7} {:>7} {:>6} | {:>6} {:>6} | {:>6} {:>6} | {:>9} {:>7} {:>7}",
        "noise", "T_s", "fps", "xi", "drop", "f_err95", "f_errmax", "x_err95", "x_errmx", "cov2.5", "sd(z)", "sf/crlb", "sx/crlb", "fail", "n",
        "fft_err95", "ld_err95", "ldi_e95"
    );
    let mut all = Acc::default();
    let mut all_drop = [Acc::default(), Acc::default()];
    let mut idx = 0;
    for &noise in &[1e-4, 3e-4] {
        for &duration_s in &[20.0, 45.0] {
            for &rate_hz in &[25.0, 60.0] {
                for &xi in &[0.0015, 0.006] {
                    for &drop in &[0.0, 0.03] {
                        idx += 1;
                        let c = Case {
                            noise,
                            duration_s,
                            rate_hz,
                            xi,
                            drop,
                        };
                        let mut a = Acc::default();
                        run_case(&c, seeds, &mut a, idx);
                        let z: Vec<f64> = a.f_z.iter().chain(&a.x_z).copied().collect();
                        println!(
                            "{:>7.0e} {:>4} {:>4} {:>7.4} {:>5.2} | {:>9.2e} {:>9.2e} {:>6.2}% | {:>6.2}% {:>7.3} {:>6.2} | {:>6.2} {:>6.2} | {:>6} {:>6} | {:>9.2e} {:>6.1}% {:>6.1}%",
                            noise,
                            duration_s,
                            rate_hz,
                            xi,
                            drop,
                            pct(&a.f_err, 0.95),
                            pct(&a.f_err, 1.0),
                            100.0 * pct(&a.x_err, 0.95),
                            100.0 * pct(&a.x_err, 1.0),
                            cover(&z),
                            std(&z),
                            pct(&a.f_crlb_ratio, 0.5),
                            pct(&a.x_crlb_ratio, 0.5),
                            a.fail,
                            a.n,
                            pct(&a.thesis_f_err, 0.95),
                            100.0 * pct(&a.thesis_x_err, 0.95),
                            100.0 * pct(&a.interp_x_err, 0.95),
                        );
                        let d = usize::from(drop > 0.0);
                        for (dst, src) in [(&mut all, &a), (&mut all_drop[d], &a)] {
                            dst.n += src.n;
                            dst.fail += src.fail;
                            dst.f_err.extend(&src.f_err);
                            dst.x_err.extend(&src.x_err);
                            dst.f_z.extend(&src.f_z);
                            dst.x_z.extend(&src.x_z);
                            dst.f_crlb_ratio.extend(&src.f_crlb_ratio);
                            dst.x_crlb_ratio.extend(&src.x_crlb_ratio);
                            dst.thesis_f_err.extend(&src.thesis_f_err);
                            dst.thesis_x_err.extend(&src.thesis_x_err);
                            dst.interp_x_err.extend(&src.interp_x_err);
                            dst.power_ratio.extend(&src.power_ratio);
                        }
                    }
                }
            }
        }
    }
    println!();
    for (name, a) in [
        ("all", &all),
        ("no drops", &all_drop[0]),
        ("3 % dropped", &all_drop[1]),
    ] {
        let within = |v: &[f64], lim: f64| {
            v.iter().filter(|x| x.abs() <= lim).count() as f64 / v.len() as f64
        };
        println!(
            "{name:>12}: {} records, {} failed; frequency error max {:.2e} (target 1e-4; within: {:.1}%); \
damping error 95th pct {:.2}%, max {:.2}% (target 3%; within: {:.1}%); \
2.5-sigma coverage frequency {:.1}%, damping {:.1}% (target >= 85%, Gaussian 98.8%); \
sd(z) frequency {:.2}, damping {:.2} (honest: 1); median sigma/CRLB {:.2}, {:.2}",
            a.n,
            a.fail,
            pct(&a.f_err, 1.0),
            100.0 * within(&a.f_err, 1e-4),
            100.0 * pct(&a.x_err, 0.95),
            100.0 * pct(&a.x_err, 1.0),
            100.0 * within(&a.x_err, 0.03),
            100.0 * cover(&a.f_z),
            100.0 * cover(&a.x_z),
            std(&a.f_z),
            std(&a.x_z),
            pct(&a.f_crlb_ratio, 0.5),
            pct(&a.x_crlb_ratio, 0.5),
        );
        println!(
            "{:>12}  residual power ratio at the modes (white = 1): median {:.2}, 95th pct {:.2}, max {:.2}",
            "",
            pct(&a.power_ratio, 0.5),
            pct(&a.power_ratio, 0.95),
            pct(&a.power_ratio, 1.0),
        );
        println!(
            "{:>12}  thesis-style: plain FFT peak frequency error 95th pct {:.2e}, max {:.2e}; \
log decrement (sampled peaks) damping error 95th pct {:.1}%, (interpolated peaks) {:.1}%",
            "",
            pct(&a.thesis_f_err, 0.95),
            pct(&a.thesis_f_err, 1.0),
            100.0 * pct(&a.thesis_x_err, 0.95),
            100.0 * pct(&a.interp_x_err, 0.95),
        );
    }

    println!();
    println!(
        "# Thesis conditions, one mode excited at a time as in the thesis (no band-pass needed):"
    );
    println!(
        "# 0.05 rad, noise 1.5e-4 rad, 30 frames/s, 40 s; {} seeds per mode",
        5 * seeds
    );
    for (k, &(f, xi)) in [(0.906f64, 0.00175f64), (1.58, 0.00175)].iter().enumerate() {
        let (mut ef, mut ex, mut zf, mut zx, mut tf, mut tx, mut ix, mut crf, mut crx) = (
            vec![],
            vec![],
            vec![],
            vec![],
            vec![],
            vec![],
            vec![],
            vec![],
            vec![],
        );
        for s in 0..5 * seeds {
            let mut rng = rand::rngs::StdRng::seed_from_u64(90_000 + 1000 * k as u64 + s);
            let nd = Normal::new(0.0, 1.5e-4).unwrap();
            let ph = rng.gen_range(0.0..2.0 * PI);
            let wn = 2.0 * PI * f;
            let wd = wn * (1.0 - xi * xi).sqrt();
            let t: Vec<f64> = (0..1200).map(|i| i as f64 / 30.0).collect();
            let y: Vec<f64> = t
                .iter()
                .map(|&t| 0.05 * (-xi * wn * t).exp() * (wd * t + ph).cos() + nd.sample(&mut rng))
                .collect();
            let rec = Record::new(
                "thesis.csv",
                t,
                vec![Channel {
                    name: "q_rad".into(),
                    values: y,
                }],
            );
            let r = identify(
                &rec,
                &ModalOptions {
                    modes: Some(1),
                    ..ModalOptions::default()
                },
            )
            .unwrap();
            let m = &r.modes[0];
            ef.push((m.frequency_hz - f) / f);
            ex.push((m.damping_ratio - xi) / xi);
            zf.push((m.frequency_hz - f) / m.frequency_std_hz);
            zx.push((m.damping_ratio - xi) / m.damping_ratio_std);
            crf.push(m.crlb_frequency_hz / f);
            crx.push(m.crlb_damping_ratio / xi);
            if let Some(v) = m.thesis_fft_peak_hz {
                tf.push((v - f) / f);
            }
            if let Some(v) = m.thesis_damping_ratio {
                tx.push((v - xi) / xi);
            }
            if let Some(v) = m.logdec_interpolated_damping_ratio {
                ix.push((v - xi) / xi);
            }
        }
        println!(
            "  mode {} ({f} Hz): ours: frequency error rms {:.2e} (CRLB {:.2e}), damping error rms {:.2}% (CRLB {:.2}%), coverage {:.0}%/{:.0}% | thesis: FFT peak error rms {:.2e}, log decrement (sampled peaks) rms {:.1}%, (interpolated peaks) rms {:.1}%",
            k + 1,
            rms(&ef),
            pct(&crf, 0.5),
            100.0 * rms(&ex),
            100.0 * pct(&crx, 0.5),
            100.0 * cover(&zf),
            100.0 * cover(&zx),
            rms(&tf),
            100.0 * rms(&tx),
            100.0 * rms(&ix),
        );
    }

    println!();
    println!("# Real Tracker exports ({real_dir}), column x, default options");
    let files = [
        ("8047", 2.421, 211.5),
        ("8048", 2.284, 209.1),
        ("8049", 2.148, 244.2),
        ("8050", 2.018, 230.4),
        ("8051", 1.898, 283.0),
        ("8053", 1.747, 291.3),
        ("8054", 1.587, 358.3),
        ("8055", 1.431, 360.0),
    ];
    if !std::path::Path::new(&real_dir).is_dir() {
        println!("(absent: skipped)");
        return;
    }
    println!(
        "{:>5} {:>15} | {:>9} {:>9} {:>7} | {:>7} {:>7} {:>7} | {:>9} {:>7} | {:>8} {:>7} | {:>5} {:>9} {:>9}",
        "file", "segment_s", "T_authors", "T_ours", "err", "Q_auth", "Q_ours", "err", "T_fft", "err", "Q_logdec", "err", "modes", "resid/noise", "psd_ratio"
    );
    for (f, t_auth, q_auth) in files {
        let p = format!("{real_dir}/{f}.txt");
        let rec = read_record(
            p.as_ref(),
            &ReadOptions {
                columns: Some(vec!["x".into()]),
                time_column: None,
            },
        );
        let r = rec.and_then(|rec| identify(&rec, &ModalOptions::default()));
        match r {
            Ok(r) => {
                let m = r
                    .modes
                    .iter()
                    .max_by(|a, b| a.amplitude.total_cmp(&b.amplitude))
                    .unwrap();
                let t_fft = m.thesis_fft_peak_hz.map_or(f64::NAN, |f| 1.0 / f);
                let q_ld = m.thesis_damping_ratio.map_or(f64::NAN, |x| 0.5 / x);
                println!(
                    "{:>5} {:>7.2}..{:>6.2} | {:>9.3} {:>9.4} {:>6.2}% | {:>7.1} {:>7.1} {:>6.1}% | {:>9.4} {:>6.2}% | {:>8.1} {:>6.1}% | {:>5} {:>9.1} {:>9.1}",
                    f,
                    r.segment_s[0],
                    r.segment_s[1],
                    t_auth,
                    m.period_s,
                    100.0 * (m.period_s / t_auth - 1.0),
                    q_auth,
                    m.quality_factor,
                    100.0 * (m.quality_factor / q_auth - 1.0),
                    t_fft,
                    100.0 * (t_fft / t_auth - 1.0),
                    q_ld,
                    100.0 * (q_ld / q_auth - 1.0),
                    r.modes.len(),
                    r.residual_std[0] / r.noise_std[0],
                    m.residual_power_ratio,
                );
            }
            Err(e) => println!("{f}: error: {e}"),
        }
    }
}
