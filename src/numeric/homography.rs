//! The plane homography: the projective map between a plane (metres) and
//! an image (pixels), fitted from four or more point pairs by the
//! normalised direct linear transform (Hartley's DLT: both point sets moved
//! to their centroid and scaled to a mean distance of sqrt 2, the 2n x 9
//! system solved by SVD): exact for four points, least squares in the
//! algebraic error for more, with the reprojection residual in pixels
//! reported. Point sets that do not fix a homography are refused: fewer
//! than four points, repeated points, three of four (or all) on one line,
//! points on both sides of the camera's horizon, and plane coordinates that
//! mirror the image (y down as seen from the camera).
//!
//! Pure geometry, used by the rig's validation and by the camera stage
//! ([`crate::camera::homography`] adds the camera's uses: a square camera's
//! similarity, the centre of a disk's image).

use super::svd;
use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::Serialize;

thread_local! {
    static FITS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// How many times this thread has called [`Homography::fit`]: a run reads
/// its rig and sets up its stages on one thread, so a test can count that
/// the plane calibration is fitted once a run.
pub fn fits_on_this_thread() -> usize {
    FITS.with(|c| c.get())
}

/// Why a point set does not give a homography.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomographyError {
    /// Fewer than four point pairs.
    #[error("{got} points: at least 4 are needed")]
    TooFewPoints {
        /// Pairs given.
        got: usize,
    },
    /// Not as many plane points as image points.
    #[error("{px} image points but {m} plane points: give one plane point per image point")]
    CountMismatch {
        /// Image points given.
        px: usize,
        /// Plane points given.
        m: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("point {index} is not finite")]
    NonFinite {
        /// The pair, one-based.
        index: usize,
    },
    /// Two image points, or two plane points, are the same.
    #[error("points {a} and {b} coincide")]
    Repeated {
        /// The first of the two, one-based.
        a: usize,
        /// The second, one-based.
        b: usize,
    },
    /// The points do not fix a homography (collinear, or too nearly so:
    /// [`MIN_CONDITION`]).
    #[error("the points are degenerate (three of four, or all, on one line): they do not fix a homography")]
    Degenerate,
    /// The fit puts some plane points behind the camera and some in front.
    #[error("the points lie on both sides of the camera's horizon: they cannot be one plane seen by one camera")]
    BehindCamera,
    /// The plane's axes map to the image with a reflection (a y-down grid).
    #[error("the plane coordinates are mirrored: give them with x right and y up as seen from the camera (a y-down grid would turn every angle the wrong way)")]
    Mirrored,
}

/// A plane-to-image homography and its inverse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Homography {
    /// World (m, homogeneous) -> image (px, homogeneous), scaled so that
    /// its Frobenius norm is 1 and points in front of the camera have a
    /// positive homogeneous weight.
    pub(crate) world_to_image: [[f64; 3]; 3],
    /// Its inverse, image -> world.
    pub(crate) image_to_world: [[f64; 3]; 3],
}

/// A fitted homography and how well it fits its points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HomographyFit {
    /// The fitted plane (m) -> image (px) map.
    pub homography: Homography,
    /// Number of point pairs.
    pub points: usize,
    /// RMS and largest distance between the given image points and the
    /// plane points mapped through the fit, px (0 for exactly four points).
    pub rms_px: f64,
    /// The largest of those distances, px.
    pub(crate) max_px: f64,
}

/// Smallest ratio of the DLT system's second-smallest to largest singular
/// value (normalised coordinates) for a point set to fix a homography.
pub(crate) const MIN_CONDITION: f64 = 1e-6;

pub(crate) fn to_m3(a: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[i][j])
}

fn from_m3(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    let mut a = [[0.0; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    a
}

fn apply(h: &[[f64; 3]; 3], p: [f64; 2]) -> [f64; 2] {
    let w = h[2][0] * p[0] + h[2][1] * p[1] + h[2][2];
    [
        (h[0][0] * p[0] + h[0][1] * p[1] + h[0][2]) / w,
        (h[1][0] * p[0] + h[1][1] * p[1] + h[1][2]) / w,
    ]
}

/// Hartley normalisation: the similarity taking the points to centroid 0
/// and mean distance sqrt 2 (None if they all coincide).
fn normaliser(p: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = p.len() as f64;
    let c = [
        p.iter().map(|q| q[0]).sum::<f64>() / n,
        p.iter().map(|q| q[1]).sum::<f64>() / n,
    ];
    let d = p
        .iter()
        .map(|q| (q[0] - c[0]).hypot(q[1] - c[1]))
        .sum::<f64>()
        / n;
    if !(d.is_finite() && d > 0.0) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / d;
    Some(Matrix3::new(
        s,
        0.0,
        -s * c[0],
        0.0,
        s,
        -s * c[1],
        0.0,
        0.0,
        1.0,
    ))
}

impl Homography {
    /// A homography from its world -> image matrix (None if singular or
    /// not finite). The matrix's sign is kept: points in front of the
    /// camera have a positive [`Homography::depth`].
    pub(crate) fn new(world_to_image: [[f64; 3]; 3]) -> Option<Homography> {
        let mut m = to_m3(&world_to_image);
        let norm = m.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        m /= norm;
        let inv = m.try_inverse()?;
        if !inv.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(Homography {
            world_to_image: from_m3(&m),
            image_to_world: from_m3(&inv),
        })
    }

    /// World (m) to image (px).
    pub(crate) fn world_to_image(&self, w: [f64; 2]) -> [f64; 2] {
        apply(&self.world_to_image, w)
    }

    /// Image (px) to world (m).
    pub fn image_to_world(&self, p: [f64; 2]) -> [f64; 2] {
        apply(&self.image_to_world, p)
    }

    /// The homogeneous weight of a world point (its depth, up to a common
    /// positive factor): positive in front of the camera.
    pub(crate) fn depth(&self, w: [f64; 2]) -> f64 {
        let h = &self.world_to_image;
        h[2][0] * w[0] + h[2][1] * w[1] + h[2][2]
    }

    /// The derivative of the image point with respect to the world point at
    /// `w`: `j[i][k] = d image_i / d world_k`, px per m.
    pub(crate) fn jacobian(&self, w: [f64; 2]) -> [[f64; 2]; 2] {
        let h = &self.world_to_image;
        let d = self.depth(w);
        let p = self.world_to_image(w);
        let mut j = [[0.0; 2]; 2];
        for (i, row) in j.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = (h[i][k] - p[i] * h[2][k]) / d;
            }
        }
        j
    }

    /// The local image scale at world point `w`: the square root of the
    /// area ratio (px per m).
    pub(crate) fn scale_px_per_m(&self, w: [f64; 2]) -> f64 {
        let j = self.jacobian(w);
        (j[0][0] * j[1][1] - j[0][1] * j[1][0]).abs().sqrt()
    }

    /// The image of the plane's line at infinity (the horizon),
    /// homogeneous `[a, b, c]` with `a x + b y + c = 0`, scaled so that
    /// `a^2 + b^2 = 1` and `a x + b y + c` is positive on the side the
    /// plane is seen on. `[0, 0, 1]` for a square camera (no horizon).
    pub(crate) fn vanishing_line_px(&self) -> [f64; 3] {
        // l = H^-T (0, 0, 1): the third row of H^-1
        let g = &self.image_to_world;
        let l = [g[2][0], g[2][1], g[2][2]];
        let n = l[0].hypot(l[1]);
        // the sign: positive at the image of the world origin
        let o = self.world_to_image([0.0, 0.0]);
        let s = if l[0] * o[0] + l[1] * o[1] + l[2] >= 0.0 {
            1.0
        } else {
            -1.0
        };
        if n > 1e-15 * l[2].abs() {
            [s * l[0] / n, s * l[1] / n, s * l[2] / n]
        } else {
            [0.0, 0.0, 1.0]
        }
    }

    /// Fit the homography that maps `points_m` (plane, m) onto `points_px`
    /// (image, undistorted px): normalised DLT, see the module
    /// documentation. The residual is measured in the image.
    pub fn fit(
        points_px: &[[f64; 2]],
        points_m: &[[f64; 2]],
    ) -> Result<HomographyFit, HomographyError> {
        FITS.with(|c| c.set(c.get() + 1));
        let n = points_px.len();
        if n != points_m.len() {
            return Err(HomographyError::CountMismatch {
                px: n,
                m: points_m.len(),
            });
        }
        if n < 4 {
            return Err(HomographyError::TooFewPoints { got: n });
        }
        for (i, (a, b)) in points_px.iter().zip(points_m).enumerate() {
            if !a.iter().chain(b).all(|v| v.is_finite()) {
                return Err(HomographyError::NonFinite { index: i + 1 });
            }
        }
        for set in [points_px, points_m] {
            for i in 0..n {
                for j in i + 1..n {
                    if set[i] == set[j] {
                        return Err(HomographyError::Repeated { a: i + 1, b: j + 1 });
                    }
                }
            }
        }
        let tw = normaliser(points_m).ok_or(HomographyError::Degenerate)?;
        let ti = normaliser(points_px).ok_or(HomographyError::Degenerate)?;
        let norm = |t: &Matrix3<f64>, p: [f64; 2]| {
            let v = t * Vector3::new(p[0], p[1], 1.0);
            [v[0] / v[2], v[1] / v[2]]
        };
        // A h = 0, padded with zero rows to at least 9 so that the SVD
        // gives the whole right null space
        let rows = (2 * n).max(9);
        let mut a = DMatrix::<f64>::zeros(rows, 9);
        for (i, (pi, pw)) in points_px.iter().zip(points_m).enumerate() {
            let [x, y] = norm(&tw, *pw);
            let [u, v] = norm(&ti, *pi);
            let r = 2 * i;
            let row1 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
            let row2 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
            for k in 0..9 {
                a[(r, k)] = row1[k];
                a[(r + 1, k)] = row2[k];
            }
        }
        let svd = svd::svd(&a).map_err(|_| HomographyError::Degenerate)?;
        let v_t = svd.v_t.ok_or(HomographyError::Degenerate)?;
        let sv = &svd.singular_values;
        let mut idx: Vec<usize> = (0..sv.len()).collect();
        idx.sort_by(|&p, &q| sv[p].total_cmp(&sv[q]));
        let (smallest, second, largest) = (idx[0], idx[1], idx[idx.len() - 1]);
        if sv[second].is_nan() || sv[second] <= MIN_CONDITION * sv[largest] {
            return Err(HomographyError::Degenerate);
        }
        let hn = Matrix3::from_fn(|i, j| v_t[(smallest, 3 * i + j)]);
        let ti_inv = ti.try_inverse().ok_or(HomographyError::Degenerate)?;
        let mut h = ti_inv * hn * tw;
        // every point in front of the camera (one side of the horizon),
        // and the sign of H chosen so that their depths are positive
        let depth =
            |h: &Matrix3<f64>, w: &[f64; 2]| h[(2, 0)] * w[0] + h[(2, 1)] * w[1] + h[(2, 2)];
        let positive = points_m.iter().filter(|w| depth(&h, w) > 0.0).count();
        if positive == 0 {
            h = -h;
        } else if positive < n {
            return Err(HomographyError::BehindCamera);
        }
        let homography = Homography::new(from_m3(&h)).ok_or(HomographyError::Degenerate)?;
        // image y down, world y up: the map must reverse orientation
        let c = [
            points_m.iter().map(|q| q[0]).sum::<f64>() / n as f64,
            points_m.iter().map(|q| q[1]).sum::<f64>() / n as f64,
        ];
        let j = homography.jacobian(c);
        if j[0][0] * j[1][1] - j[0][1] * j[1][0] > 0.0 {
            return Err(HomographyError::Mirrored);
        }
        let errs: Vec<f64> = points_px
            .iter()
            .zip(points_m)
            .map(|(p, w)| {
                let q = homography.world_to_image(*w);
                (q[0] - p[0]).hypot(q[1] - p[1])
            })
            .collect();
        let rms_px = (errs.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        let max_px = errs.iter().cloned().fold(0.0, f64::max);
        Ok(HomographyFit {
            homography,
            points: n,
            rms_px,
            max_px,
        })
    }
}
