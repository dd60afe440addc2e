//! The uncertainty of the measured posture, for the model update.
//!
//! The model is evaluated at the rest posture measured from the record
//! ([`super::rest_posture`]: the motion's centre less its amplitude shift).
//! At a coupled posture the modes move fast with it (the thesis arm's f1
//! and f2 by +-0.6 % per degree of Q2), so its error belongs in the updated
//! model's sigma ([`crate::model::update`]). Two parts, independent:
//!
//! - **statistical**: the modal fit's offset std per joint (the centre's
//!   sigma from the record's own noise, the sandwich's);
//! - **systematic**: the detected centroids' bias. A centroid's error has a
//!   part that does not average out over the record: it depends on where
//!   the target sits against the pixel grid and on what surrounds it (the
//!   link running into the disk), both fixed by the posture; for the base
//!   pivot, which does not move, the whole pixel-phase error stays. On the
//!   twins it is [`CENTROID_BIAS_PX`] per coordinate (BENCHMARKS.md, issue
//!   13 point 6: measured, not assumed). It is carried through the angles'
//!   geometry: each joint angle's derivative with respect to every target's
//!   image coordinates at the mean positions (the law of cosines on the
//!   mapped points, [`crate::kinematics::angles::chain_angles_rad`]), so
//!   Σ_sys = b² Σ_targets,axes g gᵀ, which correlates the joints (a base
//!   pivot error turns Q1 and Q2 in opposite directions).

use crate::camera::{ImageToWorld, LensModel};
use crate::kinematics::angles::chain_angles_rad;
use crate::track::Tracks;
use nalgebra::DMatrix;

/// The systematic error of a detected centroid, px per image coordinate
/// (1 sigma), measured on the digital twins of the update's Monte Carlo
/// (thesis 2-link arm at Q2 88-100 deg, 640x480, disks ~25 px across,
/// noise 2 grey levels, blur 0.8 px; BENCHMARKS.md, issue 13 point 6): the
/// mean of detected - true position over a 12 s record, per target and
/// coordinate, has an rms of 0.0016 px at the base pivot, 0.0020 px at the
/// joint (largest 0.0039 px; pulled towards the links that run into the
/// disk) and 0.0006 px at the tip over 13 twins; the rest postures of 60
/// twins are off by rms 0.00054 deg (Q1) and 0.00099 deg (Q2), which this
/// model explains with 0.0018 and 0.0028 px. The larger, rounded up. A
/// lab's real disks (print, lighting) may carry more: a lower bound there.
pub(crate) const CENTROID_BIAS_PX: f64 = 0.003;

/// Each target's mean image position over the tracked frames
/// (undistorted), NaN where a target was never found.
pub(crate) fn mean_positions_px(tracks: &Tracks, lens: Option<&LensModel>) -> Vec<[f64; 2]> {
    let n = tracks.target_count();
    let mut sum = vec![[0.0f64; 2]; n];
    let mut count = vec![0usize; n];
    for k in 0..tracks.frame_count() {
        for (t, p) in tracks.positions_px(k).into_iter().enumerate().take(n) {
            if p[0].is_finite() && p[1].is_finite() {
                let p = lens.map_or(p, |l| l.undistort_px(p));
                sum[t][0] += p[0];
                sum[t][1] += p[1];
                count[t] += 1;
            }
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(s, &c)| {
            if c == 0 {
                [f64::NAN; 2]
            } else {
                [s[0] / c as f64, s[1] / c as f64]
            }
        })
        .collect()
}

/// d(joint angles)/d(image coordinates) at the points `points_px` (base
/// first): joints x 2 (targets), column 2 t + a for target t's axis a.
pub(crate) fn angle_jacobian(points_px: &[[f64; 2]], camera: &dyn ImageToWorld) -> DMatrix<f64> {
    let angles = |p: &[[f64; 2]]| {
        let w: Vec<[f64; 2]> = p.iter().map(|q| camera.image_to_world(*q)).collect();
        chain_angles_rad(&w)
    };
    let joints = points_px.len().saturating_sub(1);
    // half a pixel: the angles are smooth on that scale (a link is
    // hundreds of px), and a near-straight joint's law of cosines stays
    // well conditioned
    let h = 0.5;
    let mut j = DMatrix::zeros(joints, 2 * points_px.len());
    for t in 0..points_px.len() {
        for a in 0..2 {
            let (mut pp, mut pm) = (points_px.to_vec(), points_px.to_vec());
            pp[t][a] += h;
            pm[t][a] -= h;
            let (up, down) = (angles(&pp), angles(&pm));
            for i in 0..joints {
                // a relative angle near +-pi could wrap between the two sides
                let d = (up[i] - down[i] + std::f64::consts::PI)
                    .rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                j[(i, 2 * t + a)] = d / (2.0 * h);
            }
        }
    }
    j
}

/// The posture's covariance (rad², joints x joints): the offsets' std on
/// the diagonal plus the centroid bias `bias_px` carried through the
/// angles at `points_px`. None where a std or a point is not finite.
pub(crate) fn posture_covariance(
    offset_std_rad: &[f64],
    points_px: &[[f64; 2]],
    camera: &dyn ImageToWorld,
    bias_px: f64,
) -> Option<DMatrix<f64>> {
    let n = offset_std_rad.len();
    if points_px.len() != n + 1
        || offset_std_rad.iter().any(|s| !s.is_finite())
        || points_px.iter().flatten().any(|v| !v.is_finite())
    {
        return None;
    }
    let g = angle_jacobian(points_px, camera);
    let sys = &g * g.transpose() * (bias_px * bias_px);
    let stat = DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            offset_std_rad[i].powi(2)
        } else {
            0.0
        }
    });
    let c = stat + sys;
    c.iter().all(|v| v.is_finite()).then_some(c)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;

    /// The Jacobian of a 2-link chain bent 90 deg (link 1 along +x, link 2
    /// up, 100 px each; 1000 px/m, image y down): each target moved across
    /// a link turns it by 1/100 rad per px, along a link by nothing.
    #[test]
    fn jacobian_of_a_bent_chain_and_the_covariance_it_gives() {
        let cam = CameraModel {
            scale_px_per_m: 1000.0,
            rotation_rad: 0.0,
            origin_px: [0.0, 0.0],
        };
        let p = [[100.0, 200.0], [200.0, 200.0], [200.0, 100.0]];
        let j = angle_jacobian(&p, &cam);
        // columns: base x, base y, joint x, joint y, tip x, tip y
        let want = [
            [0.0, 0.01, 0.0, -0.01, 0.0, 0.0],
            [0.0, -0.01, 0.01, 0.01, -0.01, 0.0],
        ];
        for (i, row) in want.iter().enumerate() {
            for (c, w) in row.iter().enumerate() {
                assert!((j[(i, c)] - w).abs() < 1e-6, "({i}, {c}): {j}");
            }
        }
        let c = posture_covariance(&[1e-5, 2e-5], &p, &cam, 0.1).unwrap();
        let b2 = 0.01;
        assert!((c[(0, 0)] / (1e-10 + b2 * 2e-4) - 1.0).abs() < 1e-3, "{c}");
        assert!((c[(1, 1)] / (4e-10 + b2 * 4e-4) - 1.0).abs() < 1e-3, "{c}");
        // the base and the joint turn Q1 and Q2 against each other
        assert!((c[(0, 1)] / (-b2 * 2e-4) - 1.0).abs() < 1e-3, "{c}");
        assert!(posture_covariance(&[1e-5, f64::NAN], &p, &cam, 0.1).is_none());
    }
}
