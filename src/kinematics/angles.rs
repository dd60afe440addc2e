//! Joint angles from target positions: the posture Q and the vibration q(t).
//!
//! The chain's targets are P0 (base pivot), P1 ... Pn-1 (joints), Pn (tip),
//! in world coordinates (x right, y up, counter-clockwise positive as seen
//! from the camera; see [`crate::camera`]). In the model's convention
//! (`model::inertia`):
//!
//! - angle 1 is the absolute angle of link 1 (P0 -> P1) from the world x
//!   axis, `atan2`;
//! - angle i > 1 is the relative angle of link i from link i-1. Its size
//!   comes from the law of cosines on the triangle P(i-2) P(i-1) P(i) (the
//!   thesis's A3.5, correctly: the interior angle at the joint is
//!   `acos((a^2 + b^2 - c^2) / 2ab)` and the joint angle is pi minus it);
//!   the law of cosines is unsigned, so the sign is that of the cross
//!   product of the two link vectors (REFERENCE.md, erratum 4).
//!
//! Each angle's series is unwrapped across +-180 deg; the posture Q is its
//! mean (degrees, shifted by whole turns into (-180, 180]) and
//! q(t) = angle(t) - Q (radians).
//!
//! ```
//! use modecap::kinematics::angles::chain_angles_rad;
//! // link 1 along +x, link 2 turned 90 deg counter-clockwise
//! let a = chain_angles_rad(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]);
//! assert!((a[0] - 0.0).abs() < 1e-12);
//! assert!((a[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
//! ```

use super::KinematicsError;
use crate::camera::{ImageToWorld, LensModel};
use crate::error::Result;
use crate::track::Tracks;
use serde::Serialize;
use std::f64::consts::PI;

/// Unsigned interior angle at `vertex` of the triangle (a, vertex, c), by
/// the law of cosines, in [0, pi]. NaN for a degenerate side.
pub fn interior_angle_rad(a: [f64; 2], vertex: [f64; 2], c: [f64; 2]) -> f64 {
    let sq = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
    let (aa, bb, cc) = (sq(a, vertex), sq(vertex, c), sq(a, c));
    let den = 2.0 * (aa * bb).sqrt();
    if den.is_nan() || den <= 0.0 {
        return f64::NAN;
    }
    ((aa + bb - cc) / den).clamp(-1.0, 1.0).acos()
}

/// Signed relative angle of link (joint -> next) from link (prev -> joint),
/// counter-clockwise positive (world, y up), in [-pi, pi].
pub fn relative_angle_rad(prev: [f64; 2], joint: [f64; 2], next: [f64; 2]) -> f64 {
    let u = [joint[0] - prev[0], joint[1] - prev[1]];
    let v = [next[0] - joint[0], next[1] - joint[1]];
    let cross = u[0] * v[1] - u[1] * v[0];
    let size = PI - interior_angle_rad(prev, joint, next);
    if cross < 0.0 {
        -size
    } else {
        size
    }
}

/// Absolute angle of the vector from `from` to `to`, counter-clockwise from
/// the world x axis, in (-pi, pi].
pub fn absolute_angle_rad(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[1] - from[1]).atan2(to[0] - from[0])
}

/// The n joint angles of a chain of n + 1 world points (base first):
/// absolute angle of link 1, then relative angles. NaN where a point is.
pub fn chain_angles_rad(points: &[[f64; 2]]) -> Vec<f64> {
    let n = points.len().saturating_sub(1);
    (0..n)
        .map(|i| {
            if i == 0 {
                absolute_angle_rad(points[0], points[1])
            } else {
                relative_angle_rad(points[i - 1], points[i], points[i + 1])
            }
        })
        .collect()
}

/// Unwrap a series of angles in place across +-pi (NaN entries are skipped
/// and do not break the unwrapping).
pub fn unwrap_rad(v: &mut [f64]) {
    let mut prev: Option<f64> = None;
    let mut offset = 0.0;
    for x in v.iter_mut() {
        if !x.is_finite() {
            continue;
        }
        let raw = *x;
        if let Some(p) = prev {
            let mut y = raw + offset;
            while y - p > PI {
                y -= 2.0 * PI;
                offset -= 2.0 * PI;
            }
            while y - p < -PI {
                y += 2.0 * PI;
                offset += 2.0 * PI;
            }
            *x = y;
        }
        prev = Some(*x);
    }
}

/// Joint angles of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointAngles {
    /// Frame number of each sample.
    pub frames: Vec<u64>,
    /// Its time (s).
    pub times_s: Vec<f64>,
    /// `angle_rad[joint][k]`: the unwrapped angle (NaN where unknown).
    pub angle_rad: Vec<Vec<f64>>,
    /// Q: the mean of each joint's angle, degrees, in (-180, 180] (over the
    /// measured frames when some are interpolated).
    pub posture_deg: Vec<f64>,
    /// `q_rad[joint][k]` = angle - Q.
    pub q_rad: Vec<Vec<f64>>,
    /// Frames whose angles use an interpolated point (set by
    /// [`angles_from_tracks`]; all false from [`joint_angles`]).
    pub interpolated: Vec<bool>,
}

/// Joint angles from chain points per frame (`chain_m[k]` = the n + 1 world
/// points of frame k, base first; NaN for unknown points).
pub fn joint_angles(
    frames: &[u64],
    times_s: &[f64],
    chain_m: &[Vec<[f64; 2]>],
) -> Result<JointAngles> {
    if frames.len() != chain_m.len() || times_s.len() != chain_m.len() {
        return Err(KinematicsError::LengthMismatch {
            frames: frames.len(),
            times: times_s.len(),
            points: chain_m.len(),
        }
        .into());
    }
    let npts = chain_m.first().map_or(0, |c| c.len());
    if npts < 2 {
        return Err(KinematicsError::TooFewTargets { targets: npts }.into());
    }
    if chain_m.iter().any(|c| c.len() != npts) {
        return Err(KinematicsError::UnevenTargets.into());
    }
    let nj = npts - 1;
    let mut angle_rad = vec![vec![f64::NAN; chain_m.len()]; nj];
    for (k, c) in chain_m.iter().enumerate() {
        for (j, a) in chain_angles_rad(c).into_iter().enumerate() {
            angle_rad[j][k] = a;
        }
    }
    let mut posture_deg = Vec::with_capacity(nj);
    let mut q_rad = Vec::with_capacity(nj);
    for series in angle_rad.iter_mut() {
        unwrap_rad(series);
        let valid: Vec<f64> = series.iter().copied().filter(|x| x.is_finite()).collect();
        if valid.is_empty() {
            posture_deg.push(f64::NAN);
            q_rad.push(vec![f64::NAN; series.len()]);
            continue;
        }
        let mut mean = valid.iter().sum::<f64>() / valid.len() as f64;
        // whole turns out, so that Q lies in (-180, 180]
        let turns = ((mean - PI) / (2.0 * PI)).ceil();
        if turns != 0.0 {
            let shift = turns * 2.0 * PI;
            mean -= shift;
            series.iter_mut().for_each(|x| *x -= shift);
        }
        posture_deg.push(mean.to_degrees());
        q_rad.push(series.iter().map(|x| x - mean).collect());
    }
    Ok(JointAngles {
        frames: frames.to_vec(),
        times_s: times_s.to_vec(),
        angle_rad,
        posture_deg,
        q_rad,
        interpolated: vec![false; frames.len()],
    })
}

/// The link-length check: the distance between adjacent targets (px) should
/// stay constant (the links are far stiffer than the joints).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkLengthCheck {
    /// Per link: mean length, px.
    pub mean_px: Vec<f64>,
    /// Per link: standard deviation of the length, px (the quality figure).
    pub spread_px: Vec<f64>,
    /// Frame numbers where some link length jumps: it is further from the
    /// link's median than max(6 robust sigma, `min_jump_px`).
    pub jump_frames: Vec<u64>,
}

/// Check the link lengths of chain points in pixels (`chain_px[k]`, NaN for
/// unknown points).
pub fn link_length_check(
    frames: &[u64],
    chain_px: &[Vec<[f64; 2]>],
    min_jump_px: f64,
) -> LinkLengthCheck {
    let nl = chain_px.first().map_or(0, |c| c.len().saturating_sub(1));
    let mut mean_px = Vec::with_capacity(nl);
    let mut spread_px = Vec::with_capacity(nl);
    let mut jump = vec![false; chain_px.len()];
    for l in 0..nl {
        let len: Vec<f64> = chain_px
            .iter()
            .map(|c| match (c.get(l), c.get(l + 1)) {
                (Some(a), Some(b)) => (a[0] - b[0]).hypot(a[1] - b[1]),
                _ => f64::NAN,
            })
            .collect();
        let mut valid: Vec<f64> = len.iter().copied().filter(|x| x.is_finite()).collect();
        if valid.is_empty() {
            mean_px.push(f64::NAN);
            spread_px.push(f64::NAN);
            continue;
        }
        let n = valid.len() as f64;
        let mean = valid.iter().sum::<f64>() / n;
        let var = valid.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        mean_px.push(mean);
        spread_px.push(var.sqrt());
        valid.sort_by(f64::total_cmp);
        let median = valid[valid.len() / 2];
        let mut dev: Vec<f64> = valid.iter().map(|x| (x - median).abs()).collect();
        dev.sort_by(f64::total_cmp);
        let robust_sigma = 1.4826 * dev[dev.len() / 2];
        let limit = (6.0 * robust_sigma).max(min_jump_px);
        for (k, x) in len.iter().enumerate() {
            if x.is_finite() && (x - median).abs() > limit {
                jump[k] = true;
            }
        }
    }
    LinkLengthCheck {
        mean_px,
        spread_px,
        jump_frames: frames
            .iter()
            .zip(&jump)
            .filter(|(_, j)| **j)
            .map(|(f, _)| *f)
            .collect(),
    }
}

/// Image points of every frame, undistorted through `lens` when given
/// (`[k][target]`, NaN for missing points).
pub fn chain_px_from_tracks(tracks: &Tracks, lens: Option<&LensModel>) -> Vec<Vec<[f64; 2]>> {
    (0..tracks.frame_count())
        .map(|k| {
            tracks
                .positions_px(k)
                .into_iter()
                .map(|p| match lens {
                    Some(l) if p[0].is_finite() && p[1].is_finite() => l.undistort_px(p),
                    _ => p,
                })
                .collect()
        })
        .collect()
}

/// Joint angles straight from tracks in chain order (identity 0 = base pivot):
/// undistort, map to the world (a square camera's similarity or a plane
/// calibration's homography: the law of cosines works on plane metres),
/// then [`joint_angles`].
pub fn angles_from_tracks(
    tracks: &Tracks,
    camera: &dyn ImageToWorld,
    lens: Option<&LensModel>,
) -> Result<JointAngles> {
    let chain_m: Vec<Vec<[f64; 2]>> = chain_px_from_tracks(tracks, lens)
        .into_iter()
        .map(|c| c.into_iter().map(|p| camera.image_to_world(p)).collect())
        .collect();
    let mut ja = joint_angles(&tracks.frames, &tracks.times_s, &chain_m)?;
    for (k, f) in ja.interpolated.iter_mut().enumerate() {
        *f = tracks.points.iter().any(|t| {
            t.get(k)
                .is_some_and(|p| p.flag == crate::track::PointFlag::Interpolated)
        });
    }
    Ok(ja)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn unwrap_crosses_pi_both_ways() {
        let mut v = vec![3.0, 3.1, -3.1, f64::NAN, -3.0, 3.1, 2.9];
        unwrap_rad(&mut v);
        let two_pi = 2.0 * PI;
        let want = [3.0, 3.1, two_pi - 3.1, f64::NAN, two_pi - 3.0, 3.1, 2.9];
        for (a, b) in v.iter().zip(want) {
            assert!((a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn posture_is_shifted_into_the_half_open_turn() {
        // a joint sitting at 179 deg +- 2 deg, crossing +-180 all the time
        let n = 100;
        let chain: Vec<Vec<[f64; 2]>> = (0..n)
            .map(|k| {
                let a = (179.0 + 2.0 * (k as f64 * 0.3).sin()).to_radians();
                vec![[0.0, 0.0], [a.cos(), a.sin()]]
            })
            .collect();
        let frames: Vec<u64> = (0..n as u64).collect();
        let times: Vec<f64> = frames.iter().map(|&f| f as f64).collect();
        let j = joint_angles(&frames, &times, &chain).unwrap();
        let mean_deg = (0..n)
            .map(|k| 179.0 + 2.0 * (k as f64 * 0.3).sin())
            .sum::<f64>()
            / n as f64;
        assert!(
            (j.posture_deg[0] - mean_deg).abs() < 1e-9,
            "{:?}",
            j.posture_deg
        );
        for (k, q) in j.q_rad[0].iter().enumerate() {
            let want = (179.0 + 2.0 * (k as f64 * 0.3).sin() - mean_deg).to_radians();
            assert!((q - want).abs() < 1e-12, "frame {k}: {q} vs {want}");
        }
    }

    #[test]
    fn link_length_jumps_are_flagged() {
        let frames: Vec<u64> = (0..50).collect();
        let chain: Vec<Vec<[f64; 2]>> = frames
            .iter()
            .map(|&f| {
                let extra = if f == 17 {
                    3.0
                } else {
                    0.01 * (f as f64).sin()
                };
                vec![[0.0, 0.0], [250.0 + extra, 0.0]]
            })
            .collect();
        let c = link_length_check(&frames, &chain, 1.0);
        assert_eq!(c.jump_frames, vec![17]);
        assert!((c.mean_px[0] - 250.06).abs() < 0.01);
        assert!(c.spread_px[0] > 0.3 && c.spread_px[0] < 0.5);
    }
}
