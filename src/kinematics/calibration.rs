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

use serde::Serialize;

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
}

#[cfg(test)]
mod tests {
    use super::*;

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
