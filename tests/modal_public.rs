//! Public real records with published modal results (issue 25's
//! acceptance), read where `scripts/fetch-public-records` puts them:
//! `$MODECAP_PUBLIC_REAL`, default `../public-real` beside the checkout
//! (`fixtures/public/README.md` says what each record is). Each test skips
//! with a message when its record is absent.
//!
//! The published modes with the defaults: 540000 x 6 samples, 15 s in
//! release and about a minute in the test profile, in the default run.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use modecap::modal::records::{load_record, ReadOptions};
use std::path::PathBuf;

/// The folder of the public records: `$MODECAP_PUBLIC_REAL`, else
/// `../public-real` beside the package root.
fn public_real() -> PathBuf {
    std::env::var_os("MODECAP_PUBLIC_REAL")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../public-real")))
}

/// `rel` inside the public records' folder, if present; if not, a visible
/// skip line naming the calling test and how to fetch it.
fn public_record(rel: &str) -> Option<PathBuf> {
    let p = public_real().join(rel);
    if p.is_file() {
        Some(p)
    } else {
        common::skip(&format!(
            "{} is absent (scripts/fetch-public-records brings it)",
            p.display()
        ));
        None
    }
}

const PALISADEN: &str = "palisaden/Palisaden_dataset.npy";

/// pyOMA2's Example 2 (`Examples/Example2.ipynb` at 933cf5f, SSI-cov):
/// the building's three modes, Hz. No damping ratio is published.
const PALISADEN_PUBLISHED_HZ: [f64; 3] = [1.88202, 2.42170, 2.68704];

/// The Palisaden array is read as its authors describe it: 540000 samples
/// of 6 channels (named by column index), at the stated 100 Hz from
/// `--rate-hz` (the file holds no times), and its values are the file's.
#[test]
fn public_palisaden_npy_reads_as_6_channels_of_5400_s_at_100_hz() {
    let Some(path) = public_record(PALISADEN) else {
        return;
    };
    let loaded = load_record(&path, &ReadOptions::default(), Some(100.0)).unwrap();
    let rec = &loaded.record;
    assert_eq!(rec.channels.len(), 6);
    let names: Vec<&str> = rec.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["0", "1", "2", "3", "4", "5"]);
    assert_eq!(rec.time_s.len(), 540_000);
    assert!(rec.channels.iter().all(|c| c.values.len() == 540_000));
    assert_eq!(rec.time_s[0], 0.0);
    assert!((rec.time_s[539_999] - 5399.99).abs() < 1e-9);
    assert!(loaded.timing.contains("--rate-hz"), "{}", loaded.timing);
    // the first row as numpy prints it (np.load(...)[0])
    let first: Vec<f64> = rec.channels.iter().map(|c| c.values[0]).collect();
    let expected = [
        2.01460437e-03,
        -2.43097643e-03,
        -1.38257118e-04,
        -5.07468559e-03,
        -2.13598208e-03,
        9.03200438e-04,
    ];
    for (a, b) in first.iter().zip(expected) {
        assert!((a / b - 1.0).abs() < 1e-8, "{first:?}");
    }
    // every value finite (no NaN from a misread dtype or order)
    assert!(rec
        .channels
        .iter()
        .all(|c| c.values.iter().all(|v| v.is_finite())));
}

/// `modecap modal Palisaden_dataset.npy --rate-hz 100 --json`, the
/// defaults otherwise, as (frequency Hz, damping ratio) of every mode and
/// the estimator it chose.
fn palisaden_defaults(path: &std::path::Path) -> (Vec<(f64, f64)>, Vec<f64>, String) {
    let o = common::modecap()
        .arg("modal")
        .arg(path)
        .args(["--rate-hz", "100", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let modes = v["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["frequency_hz"].as_f64().unwrap(),
                m["damping_ratio"].as_f64().unwrap(),
            )
        })
        .collect();
    let steady = v["steady_lines"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["frequency_hz"].as_f64().unwrap())
        .collect();
    (modes, steady, v["estimator"].to_string())
}

/// Issue 25's acceptance on the ambient record: with the defaults (only
/// the stated rate), each published mode within 0.1 % in frequency, and no
/// mode with a damping ratio a building's mode cannot have. (No damping is
/// published, so the factor-2 damping bound has nothing to hold to.)
///
/// What it takes: the record's drift below 1 Hz (14 x the power above it,
/// 2e5 x the density) high-passed off before the band is chosen
/// (`modal::drift`), so auto sees a record that does not decay and the
/// output-only estimator's channels are scaled by their vibration, not
/// their drift; and block rows covering two periods of the lowest line.
/// The line at 19.54 Hz, whose band-passed kurtosis is 2.1-2.3 on every
/// channel (a sinusoid's is 1.5, a randomly excited mode's 3; measured
/// with scipy beside this test), is a steady tone (`modal::tones`), not a
/// mode. 15 s in release, about a minute in the test profile.
#[test]
fn public_palisaden_defaults_find_the_three_published_modes() {
    let Some(path) = public_record(PALISADEN) else {
        return;
    };
    let (modes, steady, estimator) = palisaden_defaults(&path);
    assert!(estimator.contains("output"), "{estimator}");
    for published in PALISADEN_PUBLISHED_HZ {
        assert!(
            modes
                .iter()
                .any(|(f, _)| (f / published - 1.0).abs() < 1e-3),
            "{published} Hz within 0.1 %: {modes:?}"
        );
    }
    assert!(
        modes.iter().all(|&(_, xi)| xi > 0.0 && xi < 0.2),
        "{modes:?}"
    );
    assert!(
        steady.iter().any(|f| (f - 19.545).abs() < 0.01),
        "the 19.54 Hz tone: {steady:?}"
    );
    assert!(
        modes.iter().all(|(f, _)| (f - 19.545).abs() > 0.01),
        "{modes:?}"
    );
}
