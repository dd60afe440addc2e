//! Modal identification with the defaults (issue 25): synthetic twins of
//! the situations other labs' records bring (a weak line beside strong
//! ones, channels in different units and sizes, a hit with its pulse in
//! the record, a linear record with a mode at a combination frequency, an
//! ambient record), and the real records of `../shared/real` when present.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use modecap::modal::pencil::Pole;
use modecap::modal::records::{Channel, Record};
use modecap::modal::{identify, Estimator, ModalOptions, ModalResult};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// One channel of damped sinusoids `modes` = (f_hz, xi, amplitude, phase)
/// from `t0_s` on (zero before), sampled at `rate_hz` over `duration_s`,
/// with white noise `noise`.
fn decay(
    modes: &[(f64, f64, f64, f64)],
    t0_s: f64,
    rate_hz: f64,
    duration_s: f64,
    noise: f64,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let nd = Normal::new(0.0, noise).unwrap();
    let n = (duration_s * rate_hz).round() as usize;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / rate_hz).collect();
    let y = t
        .iter()
        .map(|&t| {
            let s: f64 = modes
                .iter()
                .map(|&(f, xi, a, ph)| {
                    if t < t0_s {
                        return 0.0;
                    }
                    let p = Pole::from_modal(f, xi);
                    let tau = t - t0_s;
                    a * (-p.decay_per_s * tau).exp() * (p.omega_rad_s * tau + ph).cos()
                })
                .sum();
            s + nd.sample(&mut rng)
        })
        .collect();
    (t, y)
}

fn record(t: Vec<f64>, channels: Vec<(&str, Vec<f64>)>) -> Record {
    Record::new(
        "twin.csv",
        t,
        channels
            .into_iter()
            .map(|(name, values)| Channel {
                name: name.into(),
                values,
            })
            .collect(),
    )
}

/// Every (f, xi) of `truth` found once within `rel_f` (relative) and
/// damping within `rel_xi` (relative), and no other mode.
/// The analysed segment starts in [from_s, to_s) and the report says why
/// with `reason`.
fn assert_segment_starts(r: &ModalResult, reason: &str, from_s: f64, to_s: f64) {
    assert!(r.segment_reason.contains(reason), "{}", r.segment_reason);
    assert!(
        r.segment_s[0] >= from_s && r.segment_s[0] < to_s,
        "{:?}",
        r.segment_s
    );
}

fn assert_modes(r: &ModalResult, truth: &[(f64, f64)], rel_f: f64, rel_xi: f64) {
    let found: Vec<(f64, f64)> = r
        .modes
        .iter()
        .map(|m| (m.frequency_hz, m.damping_ratio))
        .collect();
    assert_eq!(
        r.modes.len(),
        truth.len(),
        "found {found:?}, truth {truth:?}"
    );
    for (&(f, xi), m) in truth.iter().zip(&r.modes) {
        assert!(
            (m.frequency_hz / f - 1.0).abs() < rel_f,
            "{f} Hz: found {found:?}"
        );
        assert!(
            (m.damping_ratio / xi - 1.0).abs() < rel_xi,
            "{f} Hz, xi {xi}: found {found:?}"
        );
    }
}

#[test]
fn a_linear_record_with_its_own_decay_line_at_a_combination_is_three_modes() {
    // f3 = 83.0 Hz = f1 + f2 within 0.01 Hz (a lobe is 0.5 Hz), but its
    // decay (xi 0.001: 0.52 /s) is not the combination's (1.26 + 1.90 /s)
    let truth = [
        (20.0, 0.01, 1.0, 0.2),
        (63.01, 0.0048, 0.8, 0.9),
        (83.0, 0.001, 0.5, 1.7),
    ];
    let (t, y1) = decay(&truth, 0.0, 500.0, 4.0, 1e-3, 2);
    let mix = [
        (20.0, 0.01, -0.5, 0.2),
        (63.01, 0.0048, 0.9, 0.9),
        (83.0, 0.001, 0.7, 1.7),
    ];
    let (_, y2) = decay(&mix, 0.0, 500.0, 4.0, 1e-3, 3);
    let r = identify(
        &record(t, vec![("a", y1), ("b", y2)]),
        &ModalOptions::default(),
    )
    .unwrap();
    let want: Vec<(f64, f64)> = truth.iter().map(|m| (m.0, m.1)).collect();
    assert_modes(&r, &want, 1e-4, 0.1);
    // a linear record: no product the score test does not demand
    assert!(r.products.is_empty(), "{:?}", r.products);
}

#[test]
fn a_hit_at_the_start_is_skipped_by_the_envelope_or_the_force_pulse() {
    // 0.2 s quiet, a 3 ms half-sine hammer pulse, then the decay
    let rate = 2000.0;
    let modes = [(35.0, 0.006, 1.0, 0.0), (180.0, 0.004, 0.5, 0.5)];
    let (t, mut y) = decay(&modes, 0.2, rate, 3.0, 1e-3, 4);
    let pulse = |t: f64| {
        if (0.2..0.203).contains(&t) {
            (std::f64::consts::PI * (t - 0.2) / 0.003).sin()
        } else {
            0.0
        }
    };
    for (v, &ti) in y.iter_mut().zip(&t) {
        *v += 20.0 * pulse(ti);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let nf = Normal::new(0.0, 0.2).unwrap();
    let force: Vec<f64> = t
        .iter()
        .map(|&ti| 200.0 * pulse(ti) + nf.sample(&mut rng))
        .collect();
    let rec = record(t, vec![("acc", y), ("hammer", force)]);
    let want: Vec<(f64, f64)> = modes.iter().map(|m| (m.0, m.1)).collect();
    // without the force channel: found from the record itself
    let only_acc = Record {
        channels: rec.channels[..1].to_vec(),
        ..rec.clone()
    };
    let r = identify(&only_acc, &ModalOptions::default()).unwrap();
    assert_segment_starts(&r, "after the hit", 0.2, 0.21);
    assert_modes(&r, &want, 1e-4, 0.1);
    assert_eq!(r.estimator, Estimator::FreeDecay, "{}", r.estimator_reason);
    // with it: from the end of its pulse; it is not analysed
    let opts = ModalOptions {
        input_channel: Some("hammer".into()),
        ..ModalOptions::default()
    };
    let r = identify(&rec, &opts).unwrap();
    assert_segment_starts(&r, "force pulse", 0.2025, 0.2045);
    assert_eq!(r.channels, ["acc"]);
    assert_modes(&r, &want, 1e-4, 0.1);
    // an input channel that is not there names the channels that are
    let bad = ModalOptions {
        input_channel: Some("force".into()),
        ..ModalOptions::default()
    };
    let e = identify(&rec, &bad).unwrap_err().to_string();
    assert!(e.contains("force") && e.contains("hammer"), "{e}");
}

/// A LabVIEW measurement text file (`.lvm` or `.txt`, tab or comma
/// separated, one time column then channels), read here so that the test
/// needs no reader of the library: its data rows after the second
/// `***End_of_Header***` and the column-name line.
fn read_lvm(path: &std::path::Path, names: &[&str]) -> Record {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let mut ends = 0;
    for l in lines.by_ref() {
        if l.starts_with("***End_of_Header***") {
            ends += 1;
            if ends == 2 {
                break;
            }
        }
    }
    lines.next(); // the column names
    let mut t = Vec::new();
    let mut ch = vec![Vec::new(); names.len()];
    for l in lines {
        let v: Vec<f64> = l
            .split(['\t', ','])
            .filter(|s| !s.trim().is_empty())
            .filter_map(|s| s.trim().parse().ok())
            .collect();
        if v.len() > names.len() {
            t.push(v[0]);
            for (c, x) in ch.iter_mut().zip(&v[1..]) {
                c.push(*x);
            }
        }
    }
    record(t, names.iter().copied().zip(ch).collect())
}

/// The lines of the cantilever record after the hit, each checked
/// independently of modecap (BENCHMARKS.md, issue 25: an FFT peak of the
/// first 2 s over 1500 x the median of its +-30 Hz band, and a band-limited
/// envelope that decays, 0.25 to 2.8 /s): the published 6.62 and 41.4 Hz,
/// the third bending mode at the record's own 116.9 Hz, and lines at
/// 229.8, 380.5, 568.6, 578.0 and 796.4 Hz (the 4th to 7th bending modes
/// by the Euler-Bernoulli ratios from 6.62 Hz: 227.7, 376.4, 562.2, 785 Hz;
/// 578.0 Hz is a decaying line without such a counterpart, perhaps
/// torsion). Unpublished lines, but real ones: a mode there is no mode
/// that is not in the record. 192.2 Hz (session 16) stands below the
/// 1500 x test (1108 x its +-30 Hz floor in a DFT of the first 2 s) but
/// decays 130 x in those 2 s (xi 0.0020): a line of the structure, three
/// times it near 578.0 Hz (perhaps the first torsion mode and its third).
const CANTILEVER_LINES_HZ: [f64; 9] = [
    6.625, 41.38, 116.9, 192.2, 229.8, 380.5, 568.6, 578.0, 796.4,
];

/// The published modes of the impact record found by the defaults. Minutes
/// even in release (the record: 81920 samples, eight decaying lines up to
/// 800 Hz at 1651.6 Hz, so no decimation): run by `scripts/modal-real`.
#[test]
#[ignore = "real record, minutes in release: scripts/modal-real"]
fn real_cantilever_impact_defaults_find_the_published_modes() {
    let Some(real) = common::real_data() else {
        return;
    };
    let path = real.join("cantilever-impact/timeseries_data.lvm");
    if !path.is_file() {
        common::skip(&format!("{} is absent", path.display()));
        return;
    }
    let rec = read_lvm(&path, &["acc"]);
    let r = identify(&rec, &ModalOptions::default()).unwrap();
    // what was found, for BENCHMARKS.md (scripts/modal-real shows it)
    eprintln!(
        "{:?} ({}); segment {:?} ({})",
        r.estimator, r.estimator_reason, r.segment_s, r.segment_reason
    );
    let list = |ms: &[modecap::modal::ModeEstimate]| -> Vec<String> {
        ms.iter()
            .map(|m| format!("{:.4} Hz xi {:.5}", m.frequency_hz, m.damping_ratio))
            .collect()
    };
    eprintln!("modes {:?}", list(&r.modes));
    eprintln!("steady lines {:?}", list(&r.steady_lines));
    let products: Vec<&str> = r.products.iter().map(|p| p.label.as_str()).collect();
    eprintln!(
        "products {products:?}; residual_to_noise {:?}",
        r.residual_to_noise
    );
    // the rate from the time column, not the header's rounded Delta_X
    assert!((r.rate_hz / 1651.6 - 1.0).abs() < 1e-4, "{}", r.rate_hz);
    // a hit: free decay, and the report says why
    assert_eq!(r.estimator, Estimator::FreeDecay, "{}", r.estimator_reason);
    assert!(
        r.estimator_reason.contains("free decay"),
        "{}",
        r.estimator_reason
    );
    // the hit at 1.105 s is skipped, and the report says so
    assert!(
        r.segment_s[0] > 1.105 && r.segment_s[0] < 1.2,
        "{:?}",
        r.segment_s
    );
    assert!(r.segment_reason.contains("hit"), "{}", r.segment_reason);
    let f = r.frequencies_hz();
    // the published 6.62 and 41.4 Hz within 0.1 %; the third mode at the
    // record's own line, 116.9 Hz: the published 117.5 Hz is not the
    // reference, because the shared README's check of the first seconds
    // after the hit puts the line at 116.9 Hz (the source's README itself
    // said 116.8 Hz at commit 28530af and 120 Hz at the data's commit)
    for reference in [6.62, 41.4, 116.9] {
        assert!(
            f.iter().any(|g| (g / reference - 1.0).abs() < 1e-3),
            "{reference} Hz: {f:?}"
        );
    }
    // the mains' 120 Hz (steady in the quiet tail) is a steady line, no mode
    let steady: Vec<f64> = r.steady_lines.iter().map(|m| m.frequency_hz).collect();
    assert!(
        steady.iter().any(|g| (g / 120.0 - 1.0).abs() < 1e-3),
        "steady {steady:?}, modes {f:?}"
    );
    assert!(f.iter().all(|g| (g - 120.0).abs() > 0.5), "{f:?}");
    // every mode is a decaying line of the record, with a damping ratio a
    // structure's mode can have
    for g in &f {
        assert!(
            CANTILEVER_LINES_HZ
                .iter()
                .any(|l| (g / l - 1.0).abs() < 2e-3),
            "{g} Hz is no line of the record: {f:?}"
        );
    }
    assert!(
        r.modes
            .iter()
            .all(|m| m.damping_ratio > 0.0 && m.damping_ratio < 0.2),
        "{:?}",
        r.damping_ratios()
    );
}
