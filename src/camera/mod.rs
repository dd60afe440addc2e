//! The camera: how image pixels map to the world, below tracking and
//! kinematics (both use it; it uses neither).
//!
//! - [`CameraModel`] (here): the image <-> world similarity of the plane of
//!   motion seen by a square camera, from a rig's `[camera]` scale.
//! - [`homography`]: the plane calibration of a camera that is not square
//!   to the plane (`[camera] plane_points_px` + `plane_points_m`), and the
//!   image of a disk's centre from the ellipse it is seen as.
//! - [`PlaneMap`] (here): either of the two, what the stages after
//!   tracking map undistorted pixels to the world with.
//! - `lens`: the [`LensModel`] (pinhole + Brown-Conrady distortion) that
//!   undistorts centroids, read through `[camera] distortion_file`.
//! - [`checkerboard`] (`opencv` feature): lens calibration from checkerboard
//!   views, what `modecap calibrate` runs.
//!
//! Image: pixel centres at integer coordinates, x right, y down.
//! World: metres, x right, y up as seen from the camera, so that angles are
//! counter-clockwise positive as seen from the camera. The world x axis is
//! rotated by `rotation_rad` (counter-clockwise, as seen from the camera)
//! from the image x axis, and the world origin sits at `origin_px`.
//!
//! ```
//! use modecap::camera::CameraModel;
//! let cam = CameraModel { scale_px_per_m: 1000.0, rotation_rad: 0.0, origin_px: [320.0, 240.0] };
//! let p = cam.world_to_image([0.1, 0.05]);
//! assert_eq!(p, [420.0, 190.0]); // y up in the world is y down in the image
//! let w = cam.image_to_world(p);
//! assert!((w[0] - 0.1).abs() < 1e-12 && (w[1] - 0.05).abs() < 1e-12);
//! ```

#[cfg(feature = "opencv")]
pub mod checkerboard;
pub(crate) mod error;
pub mod homography;
pub(crate) mod lens;

pub use error::CameraError;
pub(crate) use homography::{Homography, HomographyFit};
pub use lens::LensModel;

use crate::error::{Error, Result};
use crate::rig::{Camera, Rig};
use serde::Serialize;

/// How undistorted image pixels map to the plane of motion: a square
/// camera's similarity (`pixels_per_meter` or two points, `rotation_deg`,
/// `origin_px`), or the homography of a plane calibration
/// (`plane_points_px` + `plane_points_m`; the world is then the plane
/// coordinates of those points).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PlaneMap {
    /// A camera square to the plane: scale, rotation and origin.
    Similarity(CameraModel),
    /// A plane calibration's homography, with its fit to the points.
    Homography(HomographyFit),
}

/// Anything that maps undistorted image pixels to the world (metres).
pub trait ImageToWorld {
    /// The world point (m, x right, y up) seen at undistorted pixel `p`.
    fn image_to_world(&self, p: [f64; 2]) -> [f64; 2];
}

impl ImageToWorld for CameraModel {
    fn image_to_world(&self, p: [f64; 2]) -> [f64; 2] {
        CameraModel::image_to_world(self, p)
    }
}

impl ImageToWorld for Homography {
    fn image_to_world(&self, p: [f64; 2]) -> [f64; 2] {
        Homography::image_to_world(self, p)
    }
}

impl ImageToWorld for PlaneMap {
    fn image_to_world(&self, p: [f64; 2]) -> [f64; 2] {
        PlaneMap::image_to_world(self, p)
    }
}

impl From<CameraModel> for PlaneMap {
    fn from(c: CameraModel) -> Self {
        PlaneMap::Similarity(c)
    }
}

impl PlaneMap {
    /// Image (undistorted px) to world (m).
    pub fn image_to_world(&self, p: [f64; 2]) -> [f64; 2] {
        match self {
            PlaneMap::Similarity(c) => c.image_to_world(p),
            PlaneMap::Homography(h) => h.homography.image_to_world(p),
        }
    }

    /// The plane calibration's fit, for a camera that is not square.
    pub fn plane_fit(&self) -> Option<&HomographyFit> {
        match self {
            PlaneMap::Similarity(_) => None,
            PlaneMap::Homography(h) => Some(h),
        }
    }

    /// The mapping as a homography (a similarity is one).
    pub fn homography(&self) -> Homography {
        match self {
            PlaneMap::Similarity(c) => Homography::from_similarity(c),
            PlaneMap::Homography(h) => h.homography,
        }
    }

    /// The mapping of a rig's `[camera]`: its plane calibration `plane`
    /// (from [`plane_calibration`], fitted once a run), else the similarity
    /// of [`CameraModel::from_rig`]. None when the rig gives neither a scale
    /// nor a plane calibration.
    pub(crate) fn from_rig(
        rig: &Rig,
        plane: Option<HomographyFit>,
        default_origin_px: [f64; 2],
    ) -> Option<PlaneMap> {
        let camera = rig.camera.as_ref()?;
        match plane {
            Some(fit) => Some(PlaneMap::Homography(fit)),
            None => CameraModel::from_rig(camera, default_origin_px).map(PlaneMap::Similarity),
        }
    }
}

/// A rig's plane calibration for a run: the fit made when the rig was read
/// ([`Rig::plane_fit`]), or, through a lens model, the fit on the image
/// points undistorted through it (the one fit a run makes). None without a
/// plane calibration.
pub(crate) fn plane_calibration(
    rig: &Rig,
    lens: Option<&LensModel>,
) -> Result<Option<HomographyFit>> {
    let (Some(fit), Some(camera)) = (rig.plane_fit(), rig.camera.as_ref()) else {
        return Ok(None);
    };
    let (Some(lens), Some(px), Some(m)) = (
        lens,
        camera.plane_points_px.as_ref(),
        camera.plane_points_m.as_ref(),
    ) else {
        return Ok(Some(*fit));
    };
    let undistorted: Vec<[f64; 2]> = px.iter().map(|p| lens.undistort_px(*p)).collect();
    Homography::fit(&undistorted, m)
        .map(Some)
        .map_err(|e| Error::Rig {
            path: rig.path.clone(),
            key: "camera.plane_points_px".into(),
            message: e.to_string(),
        })
}

/// A similarity transform between world metres and image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraModel {
    /// Image pixels per world metre.
    pub scale_px_per_m: f64,
    /// Angle of the world's x axis from the image's, counter-clockwise as
    /// seen on screen (rad).
    pub rotation_rad: f64,
    /// The image point (px) of the world's origin.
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
    pub(crate) fn unscaled(rotation_rad: f64, origin_px: [f64; 2]) -> CameraModel {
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
/// let s = modecap::camera::scale_from_points_px_per_m([0.0, 0.0], [300.0, 400.0], 0.5).unwrap();
/// assert!((s - 1000.0).abs() < 1e-12);
/// ```
pub fn scale_from_points_px_per_m(a_px: [f64; 2], b_px: [f64; 2], distance_m: f64) -> Result<f64> {
    let d = (a_px[0] - b_px[0]).hypot(a_px[1] - b_px[1]);
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(CameraError::ScaleDistance { distance_m }.into());
    }
    if !(d.is_finite() && d > 0.0) {
        return Err(CameraError::ScalePointsCoincide.into());
    }
    Ok(d / distance_m)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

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
