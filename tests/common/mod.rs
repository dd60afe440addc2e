//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod render;
pub mod tracking;

use std::path::PathBuf;

/// The third-party recordings (never in the repository), if present.
pub fn real_data() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/real"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}
