//! The figures the README and BENCHMARKS.md state about the real
//! recordings, each asserted to the digits it is quoted with, by running the
//! commands they name as a user would (the binary `cargo test` built).
//! BENCHMARKS.md is the figures' source; the README quotes it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::modecap;

/// README, "Real recordings": `modecap track ../shared/real/building-frame
/// --rig calibration/building-frame.toml --out out/bf` follows all 28 dots
/// through every frame at 22.67 frames/s; then `modecap modal
/// out/bf/tracks.csv --columns x_px --modes 3 --method free-decay` fits the
/// 28 channels jointly as a free decay (auto sends it to output-only):
/// the frame sways at 0.303 Hz with a damping ratio of -0.009
/// (BENCHMARKS.md: 0.30309 Hz, -0.0091). Since session 16 the fit's
/// drifting sway is reported at its power-weighted time (0.30199 Hz,
/// -0.0092 at the segment's middle before): a detrended spectrum of the
/// channels peaks at 0.30294 Hz (BENCHMARKS.md). Each figure is asserted to half a
/// unit of its last quoted digit: the measured value rounds to the quoted one.
/// The pin was 0.30195 Hz before the local-contrast detector (issue 24),
/// whose centres moved by 0.19 px on average. They are the better ones
/// (BENCHMARKS.md, session 12): each dot's x relative to its floor's mean,
/// second-difference noise, median 0.0756 px against 0.0832 (y 0.1431
/// against 0.1540), quieter on 18 of the 28 dots; the frequency's Cramer-Rao
/// bound 3.88e-5 Hz against 4.00e-5. The shift, 3.7e-5 Hz, is 0.19 of the
/// frequency's standard deviation (1.95e-4 Hz).
#[test]
fn real_building_frame_sways_at_0_303_hz_with_damping_ratio_minus_0_009() {
    let Some(real) = common::real_data() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bf");
    let o = modecap()
        .arg("track")
        .arg(real.join("building-frame"))
        .args(["--rig", "calibration/building-frame.toml", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // all 28 dots measured in all 582 frames, at frame / 22.67 s
    let tracks = std::fs::read_to_string(out.join("tracks.csv")).unwrap();
    let mut lines = tracks.lines();
    assert_eq!(
        lines.next(),
        Some("frame,time_s,target,x_px,y_px,flag"),
        "tracks.csv header"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 582 * 28);
    assert!(
        rows.iter().all(|r| r[5] == "measured"),
        "every point measured (none interpolated or missing)"
    );
    for r in &rows {
        let frame: f64 = r[0].parse().unwrap();
        let time_s: f64 = r[1].parse().unwrap();
        // tracks.csv prints times to the microsecond
        assert!(
            (time_s - frame / 22.67).abs() <= 1e-6,
            "frame {frame} at {time_s} s"
        );
    }

    let o = modecap()
        .arg("modal")
        .arg(out.join("tracks.csv"))
        .args([
            "--columns",
            "x_px",
            "--modes",
            "3",
            "--method",
            "free-decay",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let channels = v["channels"].as_array().unwrap();
    assert_eq!(channels.len(), 28, "the 28 x_px channels fitted jointly");
    // one line above the noise: the sway (3 modes were asked for)
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 1, "{modes:?}");
    let f_hz = modes[0]["frequency_hz"].as_f64().unwrap();
    let xi = modes[0]["damping_ratio"].as_f64().unwrap();
    // README 0.303 Hz (+-0.0005), BENCHMARKS.md 0.30309 Hz (+-0.000005)
    assert!((f_hz - 0.303).abs() <= 0.0005, "{f_hz} Hz");
    assert!((f_hz - 0.30309).abs() <= 0.000005, "{f_hz} Hz");
    // README -0.009 (+-0.0005), BENCHMARKS.md -0.0091 (+-0.00005): negative,
    // the motion grows (forced by the hand), no free decay
    assert!((xi - -0.009).abs() <= 0.0005, "damping ratio {xi}");
    assert!((xi - -0.0091).abs() <= 0.00005, "damping ratio {xi}");
}
