//! What `modecap calibrate` writes and prints: the lens file (the user's
//! name, for `[camera] distortion_file`), the images whose board was not
//! found, and the fitted model in one line. The command line only parses
//! its arguments, reads the images, calls the calibration and hands the
//! result here.

use crate::camera::LensModel;
use crate::error::Result;
use crate::files::atomic::write_atomic;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Write `lens` as its TOML file to `out`, atomically.
pub fn write_lens(out: &Path, lens: &LensModel) -> Result<()> {
    let text = lens.to_toml_string()?;
    write_atomic(out, text.as_bytes())
}

/// One `warning:` line for each of `images` whose board was not found
/// (`board_found`, in the same order).
pub fn skipped_text(images: &[PathBuf], board_found: &[bool]) -> String {
    let mut s = String::new();
    for (p, found) in images.iter().zip(board_found) {
        if !found {
            let _ = writeln!(
                s,
                "warning: {}: board not found, image skipped",
                p.display()
            );
        }
    }
    s
}

/// The lens file `out` and what was fitted: the images used of the
/// `images_given`, the RMS reprojection error, the intrinsics and the
/// distortion coefficients; one line.
pub fn calibration_text(out: &Path, lens: &LensModel, images_given: usize) -> String {
    let l = lens;
    format!(
        "{}: {} of {} images, RMS reprojection {:.4} px; fx {:.2} fy {:.2} cx {:.2} cy {:.2}; k1 {:.5} k2 {:.5} p1 {:.6} p2 {:.6} k3 {:.5}\n",
        out.display(),
        l.images.unwrap_or(0),
        images_given,
        l.rms_reprojection_px.unwrap_or(f64::NAN),
        l.fx_px,
        l.fy_px,
        l.cx_px,
        l.cy_px,
        l.k1,
        l.k2,
        l.p1,
        l.p2,
        l.k3
    )
}
