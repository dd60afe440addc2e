//! The lens model: OpenCV's pinhole + Brown-Conrady distortion, as written
//! by `modecap calibrate` ([`super::checkerboard`]) and read through
//! `[camera] distortion_file`. Centroids are undistorted point by point;
//! images never are.

use super::CameraError;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A lens model (OpenCV's pinhole + Brown-Conrady distortion: k1, k2, k3
/// radial, p1, p2 tangential), as written by `modecap calibrate` and read
/// through `[camera] distortion_file`. It maps observed (distorted) pixels
/// to the pixels an ideal pinhole camera with the same intrinsics would
/// see, point by point: centroids are undistorted, images never are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensModel {
    /// Size of the calibration images, pixels.
    pub image_size_px: [u32; 2],
    /// Focal length in x, pixels.
    pub fx_px: f64,
    /// Focal length in y, pixels.
    pub fy_px: f64,
    /// Principal point's column, pixels (pixel centres at integers).
    pub cx_px: f64,
    /// Principal point's row, pixels.
    pub cy_px: f64,
    /// First radial distortion coefficient (r² term).
    pub k1: f64,
    /// Second radial coefficient (r⁴ term).
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Third radial coefficient (r⁶ term).
    pub k3: f64,
    /// RMS reprojection error of the calibration, pixels.
    #[serde(default)]
    pub rms_reprojection_px: Option<f64>,
    /// How many images the calibration used.
    #[serde(default)]
    pub images: Option<usize>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LensFile {
    lens: LensModel,
}

impl LensModel {
    /// No distortion (useful in tests).
    pub fn ideal(image_size_px: [u32; 2], f_px: f64) -> LensModel {
        LensModel {
            image_size_px,
            fx_px: f_px,
            fy_px: f_px,
            cx_px: (image_size_px[0] as f64 - 1.0) / 2.0,
            cy_px: (image_size_px[1] as f64 - 1.0) / 2.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            k3: 0.0,
            rms_reprojection_px: None,
            images: None,
        }
    }

    /// Read a lens file (`[lens]` table).
    pub fn load(path: impl AsRef<Path>) -> Result<LensModel> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let f: LensFile = toml::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a lens file: {}", e.message())))?;
        let l = f.lens;
        let vals = [
            l.fx_px, l.fy_px, l.cx_px, l.cy_px, l.k1, l.k2, l.p1, l.p2, l.k3,
        ];
        if vals.iter().any(|v| !v.is_finite()) || l.fx_px <= 0.0 || l.fy_px <= 0.0 {
            return Err(Error::input(
                path,
                "lens: focal lengths must be positive and all values finite",
            ));
        }
        Ok(l)
    }

    /// The lens file's text.
    pub fn to_toml_string(&self) -> Result<String> {
        let body = toml::to_string(&LensFile { lens: self.clone() })
            .map_err(|e| CameraError::LensToml(e.to_string()))?;
        Ok(format!(
            "# Lens model written by `modecap calibrate` (OpenCV pinhole + k1 k2 p1 p2 k3).\n\
             # Use it with `[camera] distortion_file`.\n{body}"
        ))
    }

    fn distort_normalised(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Ideal (undistorted) pixel -> observed pixel.
    pub fn distort_px(&self, p: [f64; 2]) -> [f64; 2] {
        let x = (p[0] - self.cx_px) / self.fx_px;
        let y = (p[1] - self.cy_px) / self.fy_px;
        let (xd, yd) = self.distort_normalised(x, y);
        [self.cx_px + self.fx_px * xd, self.cy_px + self.fy_px * yd]
    }

    /// Observed pixel -> ideal (undistorted) pixel: Newton's method on the
    /// distortion map (converges to 1e-12 normalised units for any lens that
    /// `modecap calibrate` can fit).
    pub fn undistort_px(&self, p: [f64; 2]) -> [f64; 2] {
        let xd = (p[0] - self.cx_px) / self.fx_px;
        let yd = (p[1] - self.cy_px) / self.fy_px;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.distort_normalised(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
                break;
            }
            // numerical Jacobian (the map is smooth; h well above rounding)
            let h = 1e-7;
            let (ax, ay) = self.distort_normalised(x + h, y);
            let (bx, by) = self.distort_normalised(x, y + h);
            let (j11, j21) = ((ax - fx) / h, (ay - fy) / h);
            let (j12, j22) = ((bx - fx) / h, (by - fy) / h);
            let det = j11 * j22 - j12 * j21;
            if !det.is_finite() || det.abs() < 1e-12 {
                break;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        [self.cx_px + self.fx_px * x, self.cy_px + self.fy_px * y]
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn lens() -> LensModel {
        LensModel {
            k1: -0.28,
            k2: 0.09,
            p1: 0.001,
            p2: -0.0015,
            k3: -0.01,
            ..LensModel::ideal([1280, 960], 1100.0)
        }
    }

    #[test]
    fn undistort_inverts_distort_over_the_image() {
        let l = lens();
        let mut worst: f64 = 0.0;
        for i in 0..=16 {
            for j in 0..=12 {
                let p = [i as f64 * 80.0, j as f64 * 80.0];
                let q = l.undistort_px(l.distort_px(p));
                worst = worst.max((q[0] - p[0]).hypot(q[1] - p[1]));
            }
        }
        // Newton to 1e-14 normalised units = 1e-11 px; allow rounding
        assert!(worst < 1e-8, "worst round trip {worst} px");
        // and the distortion is not trivial: the corner moves by pixels
        let c = l.distort_px([0.0, 0.0]);
        assert!(c[0].hypot(c[1]) > 20.0);
    }

    #[test]
    fn lens_file_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("lens.toml");
        let l = lens();
        std::fs::write(&p, l.to_toml_string().unwrap()).unwrap();
        assert_eq!(LensModel::load(&p).unwrap(), l);
        std::fs::write(&p, "[lens]\nfx_px = 1.0\n").unwrap();
        assert!(LensModel::load(&p).is_err());
    }
}
