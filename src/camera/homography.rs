//! Plane calibration: the homography between the plane of motion (world
//! metres, x right and y up as seen from the camera) and the image
//! (undistorted pixels, x right, y down), for a camera that is not square to
//! the plane.
//!
//! A homography maps lines to lines: a pinhole camera sees a plane through
//! one, `x ~ H X` in homogeneous coordinates, whatever its tilt. It is
//! fitted from four or more image points with known plane coordinates by
//! the normalised direct linear transform (Hartley's DLT: both point sets
//! moved to their centroid and scaled to a mean distance of sqrt 2, the
//! 2n x 9 system solved by SVD): exact for four points, least squares in
//! the algebraic error for more, with the reprojection residual in pixels
//! reported. Point sets that do not fix a homography are refused: fewer
//! than four points, repeated points, three of four (or all) on one line,
//! points on both sides of the camera's horizon, and plane coordinates that
//! mirror the image (y down as seen from the camera).
//!
//! A square camera's similarity ([`super::CameraModel`]) is the special case
//! `H = [[s c, s s', ox], [-s s', -s c, oy], [0, 0, 1]]` (s' = sin, c = cos of the
//! rotation), see [`Homography::from_similarity`].
//!
//! The ellipse a disk becomes under perspective is not centred on the image
//! of the disk's centre; [`projected_centre`] moves a fitted ellipse's
//! centre there, given the image of the plane's line at infinity
//! ([`Homography::vanishing_line_px`]).
//!
//! ```
//! use modecap::camera::homography::Homography;
//! // a square seen obliquely: four corners are enough
//! let m = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.4], [0.0, 0.4]];
//! let px = [[100.0, 400.0], [540.0, 410.0], [480.0, 90.0], [150.0, 80.0]];
//! let fit = Homography::fit(&px, &m).unwrap();
//! assert!(fit.rms_px < 1e-9);
//! let w = fit.homography.image_to_world([540.0, 410.0]);
//! assert!((w[0] - 0.5).abs() < 1e-9 && w[1].abs() < 1e-9);
//! ```

use super::CameraModel;
use crate::numeric::homography::to_m3;
#[cfg(test)]
pub(crate) use crate::numeric::homography::HomographyError;
pub use crate::numeric::homography::{Homography, HomographyFit};
use nalgebra::Matrix3;

impl Homography {
    /// The homography of a square camera's similarity.
    pub(crate) fn from_similarity(c: &CameraModel) -> Homography {
        let (s, co) = c.rotation_rad.sin_cos();
        let k = c.scale_px_per_m;
        let h = [
            [k * co, -k * s, c.origin_px[0]],
            [-k * s, -k * co, c.origin_px[1]],
            [0.0, 0.0, 1.0],
        ];
        // a similarity with a positive scale is never singular
        Homography::new(h).unwrap_or(Homography {
            world_to_image: h,
            image_to_world: h,
        })
    }
}

/// The image of a disk's centre from the ellipse the disk is seen as.
///
/// `centre_px` is the fitted ellipse's centre and `shape_px` its
/// semi-axis matrix A (symmetric positive definite: the ellipse is
/// `centre + A u` for unit vectors u); `vanishing_line_px` the image of the
/// plane's line at infinity ([`Homography::vanishing_line_px`]). Under
/// perspective the image of the centre is the pole of the vanishing line
/// with respect to the ellipse (pole and polar are projective invariants,
/// and in the plane the centre is the pole of the line at infinity):
///
/// ```text
/// p = e - A^2 n / (n . e + c),    l = (n, c)
/// ```
///
/// The shift is of order r^2 / (distance to the horizon): 0.07 px for a
/// 12.7 px radius 2 200 px from it (a 25 deg tilt at f = 1000 px).
///
/// ```
/// use modecap::camera::homography::projected_centre;
/// // no horizon (a square camera): the ellipse centre itself
/// let a = [[12.0, 0.0], [0.0, 10.0]];
/// assert_eq!(projected_centre([5.0, 7.0], a, [0.0, 0.0, 1.0]), [5.0, 7.0]);
/// ```
pub fn projected_centre(
    centre_px: [f64; 2],
    shape_px: [[f64; 2]; 2],
    vanishing_line_px: [f64; 3],
) -> [f64; 2] {
    let [l1, l2, l3] = vanishing_line_px;
    let den = l1 * centre_px[0] + l2 * centre_px[1] + l3;
    if !(den.is_finite() && den.abs() > 1e-12) || (l1 == 0.0 && l2 == 0.0) {
        return centre_px;
    }
    let a = shape_px;
    // A^2 (A symmetric)
    let a2 = [
        [
            a[0][0] * a[0][0] + a[0][1] * a[1][0],
            a[0][0] * a[0][1] + a[0][1] * a[1][1],
        ],
        [
            a[1][0] * a[0][0] + a[1][1] * a[1][0],
            a[1][0] * a[0][1] + a[1][1] * a[1][1],
        ],
    ];
    [
        centre_px[0] - (a2[0][0] * l1 + a2[0][1] * l2) / den,
        centre_px[1] - (a2[1][0] * l1 + a2[1][1] * l2) / den,
    ]
}

/// The image ellipse of a world circle (centre `c_m`, radius `r_m`) seen
/// through `h`: its centre and semi-axis matrix A (see [`projected_centre`]).
/// None if the circle does not image as an ellipse (it reaches the horizon).
pub fn circle_image(h: &Homography, c_m: [f64; 2], r_m: f64) -> Option<([f64; 2], [[f64; 2]; 2])> {
    // the circle's conic in the world, then C_img = H^-T C H^-1
    let cw = Matrix3::new(
        1.0,
        0.0,
        -c_m[0],
        0.0,
        1.0,
        -c_m[1],
        -c_m[0],
        -c_m[1],
        c_m[0] * c_m[0] + c_m[1] * c_m[1] - r_m * r_m,
    );
    let g = to_m3(&h.image_to_world);
    let ci = g.transpose() * cw * g;
    let m = nalgebra::Matrix2::new(ci[(0, 0)], ci[(0, 1)], ci[(1, 0)], ci[(1, 1)]);
    let gv = nalgebra::Vector2::new(ci[(0, 2)], ci[(1, 2)]);
    let minv = m.try_inverse()?;
    let e = -(minv * gv);
    let k = (e.transpose() * m * e)[(0, 0)] - ci[(2, 2)];
    let q = m / k;
    let eig = q.symmetric_eigen();
    if !(eig.eigenvalues.iter().all(|v| v.is_finite() && *v > 0.0)) {
        return None;
    }
    // A = Q^(-1/2)
    let v = eig.eigenvectors;
    let d = nalgebra::Matrix2::new(
        1.0 / eig.eigenvalues[0].sqrt(),
        0.0,
        0.0,
        1.0 / eig.eigenvalues[1].sqrt(),
    );
    let a = v * d * v.transpose();
    let sym = 0.5 * (a[(0, 1)] + a[(1, 0)]);
    Some(([e[0], e[1]], [[a[(0, 0)], sym], [sym, a[(1, 1)]]]))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// A pinhole camera 1 m from the plane, tilted 25 deg, f = 1000 px.
    fn tilted() -> Homography {
        let t = 25f64.to_radians();
        let (s, c) = t.sin_cos();
        // camera axes in the world (x right, y down in the image, z ahead):
        // the square camera's (1,0,0), (0,-1,0), (0,0,-1) turned by t about x
        let xc = [1.0, 0.0, 0.0];
        let yc = [0.0, -c, -s];
        let zc = [0.0, s, -c];
        // 1 m back along the optical axis from the aim point (0.1, 0.05)
        let centre = [0.1, 0.05 - s, c];
        let r = [xc, yc, zc];
        let t3: Vec<f64> = r
            .iter()
            .map(|row| -(row[0] * centre[0] + row[1] * centre[1] + row[2] * centre[2]))
            .collect();
        let (f, cx, cy) = (1000.0, 320.0, 240.0);
        let mut h = [[0.0; 3]; 3];
        for j in 0..2 {
            h[0][j] = f * r[0][j] + cx * r[2][j];
            h[1][j] = f * r[1][j] + cy * r[2][j];
            h[2][j] = r[2][j];
        }
        h[0][2] = f * t3[0] + cx * t3[2];
        h[1][2] = f * t3[1] + cy * t3[2];
        h[2][2] = t3[2];
        Homography::new(h).unwrap()
    }

    #[test]
    fn the_tilted_test_camera_looks_at_its_aim_point() {
        let h = tilted();
        let p = h.world_to_image([0.1, 0.05]);
        assert!(
            (p[0] - 320.0).abs() < 1e-9 && (p[1] - 240.0).abs() < 1e-9,
            "{p:?}"
        );
        // foreshortened along y: the scale there is f cos(t) / 1 m
        let j = h.jacobian([0.1, 0.05]);
        assert!((j[0][0] - 1000.0).abs() < 1e-6, "{j:?}");
        assert!(
            (j[1][1] + 1000.0 * 25f64.to_radians().cos()).abs() < 1e-6,
            "{j:?}"
        );
    }

    #[test]
    fn dlt_recovers_a_tilted_homography_and_reports_the_residual() {
        let h = tilted();
        let m: Vec<[f64; 2]> = (0..3)
            .flat_map(|i| (0..3).map(move |j| [-0.1 + 0.1 * i as f64, -0.05 + 0.08 * j as f64]))
            .collect();
        let px: Vec<[f64; 2]> = m.iter().map(|w| h.world_to_image(*w)).collect();
        let fit = Homography::fit(&px, &m).unwrap();
        assert_eq!(fit.points, 9);
        assert!(fit.rms_px < 1e-9, "{}", fit.rms_px);
        for w in [[0.0, 0.0], [0.2, 0.1], [-0.05, 0.13]] {
            let a = h.world_to_image(w);
            let b = fit.homography.world_to_image(w);
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 1e-8);
            let back = fit.homography.image_to_world(a);
            assert!((back[0] - w[0]).hypot(back[1] - w[1]) < 1e-11);
        }
        // 0.1 px of noise on the image points shows up in the residual
        let noisy: Vec<[f64; 2]> = px
            .iter()
            .enumerate()
            .map(|(i, p)| [p[0] + 0.1 * (i as f64).sin(), p[1] - 0.1 * (i as f64).cos()])
            .collect();
        let fit = Homography::fit(&noisy, &m).unwrap();
        assert!(fit.rms_px > 0.01 && fit.rms_px < 0.15, "{}", fit.rms_px);
        assert!(fit.max_px >= fit.rms_px);
    }

    #[test]
    fn degenerate_sets_are_refused() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let px = [[0.0, 100.0], [100.0, 100.0], [100.0, 0.0], [0.0, 0.0]];
        assert!(Homography::fit(&px, &sq).is_ok());
        assert_eq!(
            Homography::fit(&px[..3], &sq[..3]),
            Err(HomographyError::TooFewPoints { got: 3 })
        );
        assert_eq!(
            Homography::fit(&px, &sq[..3]),
            Err(HomographyError::CountMismatch { px: 4, m: 3 })
        );
        // three of four on one line
        let line = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]];
        let line_px = [[0.0, 100.0], [100.0, 100.0], [200.0, 100.0], [0.0, 0.0]];
        assert_eq!(
            Homography::fit(&line_px, &line),
            Err(HomographyError::Degenerate)
        );
        // all on one line, any number
        let all: Vec<[f64; 2]> = (0..6).map(|i| [i as f64, 2.0 * i as f64]).collect();
        let all_px: Vec<[f64; 2]> = all.iter().map(|p| [p[0] * 10.0, -p[1] * 10.0]).collect();
        assert_eq!(
            Homography::fit(&all_px, &all),
            Err(HomographyError::Degenerate)
        );
        let rep = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert_eq!(
            Homography::fit(&px, &rep),
            Err(HomographyError::Repeated { a: 2, b: 3 })
        );
        let mut nan = px;
        nan[2][1] = f64::NAN;
        assert_eq!(
            Homography::fit(&nan, &sq),
            Err(HomographyError::NonFinite { index: 3 })
        );
        // y down in the plane coordinates: mirrored
        let down = [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]];
        assert_eq!(Homography::fit(&px, &down), Err(HomographyError::Mirrored));
    }

    #[test]
    fn a_similarity_is_a_homography() {
        let c = CameraModel {
            scale_px_per_m: 812.5,
            rotation_rad: 0.7,
            origin_px: [100.25, -3.5],
        };
        let h = Homography::from_similarity(&c);
        for w in [[0.0, 0.0], [0.3, -0.1], [-0.25, 0.4]] {
            let a = c.world_to_image(w);
            let b = h.world_to_image(w);
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9);
        }
        assert_eq!(h.vanishing_line_px(), [0.0, 0.0, 1.0]);
        assert!((h.scale_px_per_m([0.1, 0.2]) - 812.5).abs() < 1e-9);
    }

    #[test]
    fn the_pole_of_the_horizon_is_the_image_of_the_centre() {
        let h = tilted();
        for c in [[0.1, 0.05], [-0.1, 0.2], [0.25, -0.08]] {
            let (e, a) = circle_image(&h, c, 0.0127).unwrap();
            let truth = h.world_to_image(c);
            let p = projected_centre(e, a, h.vanishing_line_px());
            let bias = (e[0] - truth[0]).hypot(e[1] - truth[1]);
            // the ellipse centre is off by a visible fraction of a pixel ...
            assert!(bias > 0.03, "bias {bias}");
            // ... and the pole is the true image of the centre
            assert!(
                (p[0] - truth[0]).hypot(p[1] - truth[1]) < 1e-9,
                "{p:?} vs {truth:?}"
            );
            // the ellipse is the circle's image: its boundary maps onto it
            for k in 0..8 {
                let t = k as f64 * std::f64::consts::PI / 4.0;
                let q = [
                    e[0] + a[0][0] * t.cos() + a[0][1] * t.sin(),
                    e[1] + a[1][0] * t.cos() + a[1][1] * t.sin(),
                ];
                let w = h.image_to_world(q);
                let r = (w[0] - c[0]).hypot(w[1] - c[1]);
                assert!((r - 0.0127).abs() < 1e-10, "{r}");
            }
        }
    }
}
