//! Monte Carlo of the expected-line keep rule (issue 13 point 7,
//! `modal::estimator::EXPECTED_FALSE_ALARM`): how often a line is kept at
//! an expected frequency where none stands (false alarm), and how often a
//! weak line that does stand there is found (power).
//!
//! Each trial: a two-channel free decay of two modes (f1 in 0.8-1.5 Hz, f2
//! in 2-3.5 Hz, damping 0.002-0.005, amplitudes 0.01-0.03 rad), 20 s at 30
//! samples/s, with white noise (sd 1e-4 rad) or coloured noise (AR(1),
//! coefficient 0.9, the same sd); an expected frequency drawn in 4-13 Hz,
//! clear of the modes and their products (`expected_line_masker`). The
//! record goes through `modal::identify_channels` with that expected
//! frequency: a false alarm is an expected line kept. The power trials add
//! a line at the expected frequency + 0.03 Hz (decay 0.05 1/s, amplitude
//! `POWER_SNR` x the noise sd).
//!
//! cargo run --release --example expected_line_false_alarm [-- TRIALS [SEED]]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::modal::estimator::{expected_line_masker, Estimator, EXPECTED_FALSE_ALARM};
use modecap::modal::pencil::Pole;
use modecap::modal::{identify_channels, ModalOptions};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::f64::consts::TAU;

const RATE_HZ: f64 = 30.0;
const DURATION_S: f64 = 20.0;
const NOISE_SD: f64 = 1e-4;
/// The power trials' line amplitude over the noise sd.
const POWER_SNR: f64 = 3.0;

struct Trial {
    time_s: Vec<f64>,
    channels: [Vec<f64>; 2],
    expected_hz: f64,
}

fn trial(rng: &mut impl Rng, coloured: bool, line: bool) -> Trial {
    let n = (RATE_HZ * DURATION_S) as usize;
    let time_s: Vec<f64> = (0..n).map(|k| k as f64 / RATE_HZ).collect();
    let f = [rng.gen_range(0.8..1.5), rng.gen_range(2.0..3.5)];
    let xi = [rng.gen_range(0.002..0.005), rng.gen_range(0.002..0.005)];
    let poles: Vec<Pole> = (0..2).map(|i| Pole::from_modal(f[i], xi[i])).collect();
    let expected_hz = loop {
        let e = rng.gen_range(4.0..13.0);
        if expected_line_masker(e, &poles, &poles, DURATION_S).is_none() {
            break e;
        }
    };
    let normal = Normal::new(0.0, 1.0).unwrap();
    let mut channels = [vec![0.0; n], vec![0.0; n]];
    for ch in channels.iter_mut() {
        let amp = [rng.gen_range(0.01..0.03), rng.gen_range(0.01..0.03)];
        let phase = [rng.gen_range(0.0..TAU), rng.gen_range(0.0..TAU)];
        let line_phase = rng.gen_range(0.0..TAU);
        // AR(1) with unit stationary variance
        let (phi, mut ar) = (0.9f64, 0.0f64);
        for (k, &t) in time_s.iter().enumerate() {
            let mut v = 0.0;
            for i in 0..2 {
                v += amp[i]
                    * (-poles[i].decay_per_s * t).exp()
                    * (poles[i].omega_rad_s * t + phase[i]).cos();
            }
            let z: f64 = normal.sample(rng);
            let e = if coloured {
                ar = phi * ar + (1.0 - phi * phi).sqrt() * z;
                ar
            } else {
                z
            };
            v += NOISE_SD * e;
            if line {
                v += POWER_SNR
                    * NOISE_SD
                    * (-0.05 * t).exp()
                    * (TAU * (expected_hz + 0.03) * t + line_phase).cos();
            }
            ch[k] = v;
        }
    }
    Trial {
        time_s,
        channels,
        expected_hz,
    }
}

/// Whether the modal stage keeps an expected line in the trial; None where
/// the identification fails or is not a free decay (the output-only
/// estimator takes no expected lines).
fn kept(t: &Trial) -> Option<bool> {
    let chans = [
        ("a", t.channels[0].as_slice()),
        ("b", t.channels[1].as_slice()),
    ];
    let r = identify_channels(
        "trial",
        &t.time_s,
        &chans,
        &ModalOptions {
            expected_hz: vec![t.expected_hz],
            from_s: Some(0.0),
            ..ModalOptions::default()
        },
    )
    .ok()?;
    (r.estimator == Estimator::FreeDecay).then_some(!r.expected_lines.is_empty())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trials: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    println!(
        "{trials} trials per case, seed {seed}; the keep rule's chi-square bar: the 1 - {EXPECTED_FALSE_ALARM:e} quantile"
    );
    for (name, coloured, line) in [
        ("white noise, no line (false alarm)", false, false),
        ("AR(1) 0.9 noise, no line (false alarm)", true, false),
        (
            "white noise, a line at 3 x the noise sd (power)",
            false,
            true,
        ),
        (
            "AR(1) 0.9 noise, a line at 3 x the noise sd (power)",
            true,
            true,
        ),
    ] {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed + 1000 * u64::from(coloured));
        let (mut yes, mut failed) = (0usize, 0usize);
        for _ in 0..trials {
            match kept(&trial(&mut rng, coloured, line)) {
                Some(true) => yes += 1,
                Some(false) => {}
                None => failed += 1,
            }
        }
        let done = trials - failed;
        let rate = yes as f64 / done.max(1) as f64;
        // one-sided 95 % upper bound (exact for 0 events: 3 / n; else the
        // normal approximation)
        let upper = if yes == 0 {
            3.0 / done.max(1) as f64
        } else {
            rate + 1.645 * (rate * (1.0 - rate) / done as f64).sqrt()
        };
        println!(
            "{name}: kept {yes} of {done} ({rate:.4}, 95 % upper bound {upper:.4}); {failed} not identified as a free decay"
        );
    }
}
