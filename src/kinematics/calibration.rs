//! Image <-> world mapping of the plane of motion.
//!
//! Image: pixel centres at integer coordinates, x right, y down.
//! World: metres, x right, y up as seen from the camera, so that angles are
//! counter-clockwise positive as seen from the camera. The world x axis is
//! rotated by `rotation_rad` (counter-clockwise, as seen from the camera)
//! from the image x axis, and the world origin sits at `origin_px`.
//!
//! ```
//! use modecap::kinematics::calibration::CameraModel;
//! let cam = CameraModel { scale_px_per_m: 1000.0, rotation_rad: 0.0, origin_px: [320.0, 240.0] };
//! let p = cam.world_to_image([0.1, 0.05]);
//! assert_eq!(p, [420.0, 190.0]); // y up in the world is y down in the image
//! let w = cam.image_to_world(p);
//! assert!((w[0] - 0.1).abs() < 1e-12 && (w[1] - 0.05).abs() < 1e-12);
//! ```

use crate::error::{Error, Result};
use crate::rig::Camera;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A similarity transform between world metres and image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraModel {
    pub scale_px_per_m: f64,
    pub rotation_rad: f64,
    pub origin_px: [f64; 2],
}

impl CameraModel {
    /// World (m) to image (px).
    pub fn world_to_image(&self, w: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.rotation_rad.sin_cos();
        let xr = c * w[0] - s * w[1];
        let yr = s * w[0] + c * w[1];
        [
            self.origin_px[0] + self.scale_px_per_m * xr,
            self.origin_px[1] - self.scale_px_per_m * yr,
        ]
    }

    /// Image (px) to world (m).
    pub fn image_to_world(&self, p: [f64; 2]) -> [f64; 2] {
        let xr = (p[0] - self.origin_px[0]) / self.scale_px_per_m;
        let yr = -(p[1] - self.origin_px[1]) / self.scale_px_per_m;
        let (s, c) = self.rotation_rad.sin_cos();
        [c * xr + s * yr, -s * xr + c * yr]
    }

    /// The camera model of a rig's `[camera]`: scale from `pixels_per_meter`
    /// or two points and their distance, rotation from `rotation_deg`, origin
    /// from `origin_px` or else `default_origin_px` (usually the base pivot).
    /// None when the rig gives no scale.
    pub fn from_rig(camera: &Camera, default_origin_px: [f64; 2]) -> Option<CameraModel> {
        camera.scale_px_per_m().map(|s| CameraModel {
            scale_px_per_m: s,
            rotation_rad: camera.rotation_deg.to_radians(),
            origin_px: camera.origin_px.unwrap_or(default_origin_px),
        })
    }

    /// Pixels as "world" units (scale 1), for angles without a calibration:
    /// angles do not depend on the scale, only on the rotation.
    pub fn unscaled(rotation_rad: f64, origin_px: [f64; 2]) -> CameraModel {
        CameraModel {
            scale_px_per_m: 1.0,
            rotation_rad,
            origin_px,
        }
    }
}

/// Image scale from two image points and the true distance between them.
///
/// ```
/// let s = modecap::kinematics::calibration::scale_from_points_px_per_m([0.0, 0.0], [300.0, 400.0], 0.5).unwrap();
/// assert!((s - 1000.0).abs() < 1e-12);
/// ```
pub fn scale_from_points_px_per_m(a_px: [f64; 2], b_px: [f64; 2], distance_m: f64) -> Result<f64> {
    let d = (a_px[0] - b_px[0]).hypot(a_px[1] - b_px[1]);
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(Error::invalid(format!(
            "scale: the distance must be positive, got {distance_m} m"
        )));
    }
    if !(d.is_finite() && d > 0.0) {
        return Err(Error::invalid("scale: the two points coincide"));
    }
    Ok(d / distance_m)
}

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
    /// Focal lengths, pixels.
    pub fx_px: f64,
    pub fy_px: f64,
    /// Principal point, pixels (pixel centres at integers).
    pub cx_px: f64,
    pub cy_px: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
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
            .map_err(|e| Error::invalid(format!("lens: {e}")))?;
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

    #[test]
    fn camera_from_rig() {
        let cam = Camera {
            scale_points_px: Some([[0.0, 0.0], [0.0, 500.0]]),
            scale_distance_m: Some(0.25),
            rotation_deg: 90.0,
            ..Camera::default()
        };
        let m = CameraModel::from_rig(&cam, [10.0, 20.0]).unwrap();
        assert!((m.scale_px_per_m - 2000.0).abs() < 1e-12);
        assert_eq!(m.origin_px, [10.0, 20.0]);
        assert!((m.rotation_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!(CameraModel::from_rig(&Camera::default(), [0.0, 0.0]).is_none());
        assert!(scale_from_points_px_per_m([1.0, 1.0], [1.0, 1.0], 1.0).is_err());
        assert!(scale_from_points_px_per_m([1.0, 1.0], [2.0, 1.0], 0.0).is_err());
    }

    #[test]
    fn round_trip_with_rotation() {
        let cam = CameraModel {
            scale_px_per_m: 812.5,
            rotation_rad: 0.7,
            origin_px: [100.25, -3.5],
        };
        for w in [[0.0, 0.0], [0.3, -0.1], [-0.25, 0.4]] {
            let b = cam.image_to_world(cam.world_to_image(w));
            assert!((b[0] - w[0]).abs() < 1e-12 && (b[1] - w[1]).abs() < 1e-12);
        }
        // a counter-clockwise world rotation of +x by 90 deg points up in the image
        let cam = CameraModel {
            scale_px_per_m: 1.0,
            rotation_rad: std::f64::consts::FRAC_PI_2,
            origin_px: [0.0, 0.0],
        };
        let p = cam.world_to_image([1.0, 0.0]);
        assert!(p[0].abs() < 1e-12 && (p[1] + 1.0).abs() < 1e-12);
    }
}
