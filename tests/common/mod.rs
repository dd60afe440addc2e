//! Helpers shared by the integration tests: the built binary, the real
//! recordings, and a skip that shows.
#![allow(dead_code)]

pub mod frames;
pub mod noise;
pub mod random_twin;
pub mod render;
pub mod tracking;

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output};

/// The built `modecap` binary (the one `cargo test` built for this run), run
/// from the package root, as a command to add arguments to.
pub fn modecap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_modecap"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `modecap ARGS...` run to completion (panics only if it cannot start).
pub fn run_modecap(args: &[&str]) -> Output {
    modecap()
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", env!("CARGO_BIN_EXE_modecap")))
}

/// Where the third-party recordings live (beside the checkout, never in the
/// repository): the one place the tests name it.
pub const REAL_DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/real");

/// The third-party recordings, if present; if not, says so with a visible
/// [`skip`] line naming the calling test, and returns `None`.
pub fn real_data() -> Option<PathBuf> {
    let p = PathBuf::from(REAL_DATA);
    if p.is_dir() {
        Some(p)
    } else {
        skip(&format!("{} is absent", p.display()));
        None
    }
}

/// The test running on this thread (libtest names each test's thread after
/// the test's path, e.g. `video::h264_mkv_and_mov_through_ffmpeg`).
pub fn current_test() -> String {
    std::thread::current()
        .name()
        .unwrap_or("<unnamed test>")
        .to_owned()
}

/// Print `SKIPPED <test>: <why>` so that it shows in `cargo test`'s output
/// even though the test passes. libtest captures only what the
/// `print!`/`eprint!` family writes (for passing tests it is thrown away);
/// a write straight to the process's stderr handle bypasses that capture.
pub fn skip(why: &str) {
    // a test must not fail because stderr is closed: ignore the write's result
    let _ = writeln!(std::io::stderr(), "SKIPPED {}: {why}", current_test());
}

/// The rows of a CSV file with a header, every field parsed as a number
/// (a field that is not one, such as a flag, is NaN).
pub fn csv_rows(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// A twin's `truth.csv` (frame, time_s, target, x_px, y_px):
/// (frame, target) -> the target's true centre (px).
pub fn read_truth_px(path: &std::path::Path) -> std::collections::HashMap<(u64, usize), [f64; 2]> {
    csv_rows(path)
        .iter()
        .map(|v| ((v[0] as u64, v[2] as usize), [v[3], v[4]]))
        .collect()
}

/// A twin's `truth_angles.csv` (frame, time_s, q1_rad, ..): frame -> q (rad).
pub fn read_truth_angles(path: &std::path::Path) -> std::collections::HashMap<u64, Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (
                v[0].parse().unwrap(),
                v[2..].iter().map(|x| x.parse().unwrap()).collect(),
            )
        })
        .collect()
}
