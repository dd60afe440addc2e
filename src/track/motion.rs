//! Motion prediction, in image pixels and frame numbers (a dropped frame is
//! a step of 2).
//!
//! - [`ConstantVelocity`]: one alpha-beta filter per target. The position
//!   follows the measurement (alpha = 1: the tracker reports what was
//!   measured, never a smoothed value); the velocity is corrected by `beta`
//!   times the prediction residual. While a target is missing, the velocity
//!   is extrapolated for at most [`MAX_EXTRAPOLATED_FRAMES`] frames (or
//!   [`TrackerConfig::max_extrapolated_frames`]) and then the prediction
//!   holds still: a vibrating target does not keep going in a straight line.
//! - [`consensus_predictions`]: the tracker's predictions, chosen among
//!   the filters' and the displacements the detections suggest by how well
//!   each brings a target's whole neighbourhood onto detections (targets on
//!   one structure move together).
//!
//! ```
//! use modecap::track::motion::ConstantVelocity;
//! let mut f = ConstantVelocity::new([10.0, 20.0], 0, 1.0);
//! f.update([12.0, 21.0], 1);
//! assert_eq!(f.predict(2), [14.0, 22.0]);
//! ```

use super::TrackerConfig;
use crate::detect::Detection;

/// How many frames a missing target's velocity is extrapolated (the default
/// of [`TrackerConfig::max_extrapolated_frames`]).
pub(crate) const MAX_EXTRAPOLATED_FRAMES: u64 = 3;

/// Two consensus costs (px^2) closer than this are a tie, broken by the
/// smaller change from the target's own constant-velocity step.
const COST_TIE_PX2: f64 = 1e-9;

/// A constant-velocity alpha-beta filter (alpha = 1).
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantVelocity {
    /// Last measured position, px.
    pub(crate) position_px: [f64; 2],
    /// Velocity estimate, px per frame.
    pub(crate) velocity_px_per_frame: [f64; 2],
    /// Frame of the last measurement.
    pub(crate) last_frame: u64,
    beta: f64,
    updates: u64,
    max_extrapolated_frames: u64,
}

impl ConstantVelocity {
    /// Start at rest at a first measurement; `beta` in (0, 1] is the
    /// velocity gain (1 = the last step is the velocity).
    pub fn new(position_px: [f64; 2], frame: u64, beta: f64) -> Self {
        ConstantVelocity {
            position_px,
            velocity_px_per_frame: [0.0, 0.0],
            last_frame: frame,
            beta: beta.clamp(1e-6, 1.0),
            updates: 0,
            max_extrapolated_frames: MAX_EXTRAPOLATED_FRAMES,
        }
    }

    /// Extrapolate a missing target's velocity for at most `frames` frames
    /// (default [`MAX_EXTRAPOLATED_FRAMES`]).
    pub(crate) fn with_max_extrapolated_frames(mut self, frames: u64) -> Self {
        self.max_extrapolated_frames = frames;
        self
    }

    /// Frames since the last measurement, as seen from `frame`.
    pub(crate) fn frames_since(&self, frame: u64) -> u64 {
        frame.saturating_sub(self.last_frame)
    }

    /// Predicted position at `frame`.
    pub fn predict(&self, frame: u64) -> [f64; 2] {
        let dt = self.frames_since(frame).min(self.max_extrapolated_frames) as f64;
        [
            self.position_px[0] + self.velocity_px_per_frame[0] * dt,
            self.position_px[1] + self.velocity_px_per_frame[1] * dt,
        ]
    }

    /// Take a measurement at `frame` (after the last one).
    pub fn update(&mut self, z_px: [f64; 2], frame: u64) {
        let gap = self.frames_since(frame);
        if gap == 0 {
            self.position_px = z_px;
            return;
        }
        let pred = self.predict(frame);
        // The first velocity comes straight from the first step; after that
        // the residual corrects it. Long gaps say little about the velocity.
        let gain = if self.updates == 0 { 1.0 } else { self.beta };
        let dt = gap as f64;
        for k in 0..2 {
            if gap > self.max_extrapolated_frames {
                self.velocity_px_per_frame[k] = 0.0;
            } else {
                self.velocity_px_per_frame[k] += gain * (z_px[k] - pred[k]) / dt;
            }
        }
        self.position_px = z_px;
        self.last_frame = frame;
        self.updates += 1;
    }
}

/// Predictions by neighbourhood consensus, one per target.
///
/// `last_px` are the targets' last measured positions, `cv_px` their
/// constant-velocity predictions for this frame, `spacing_px` the median
/// distance from a target to its nearest neighbour (first frame).
///
/// Targets on one structure move together: a building frame shaken by hand
/// moves its top storey by 80 % of the dot spacing between two frames, in
/// any direction, so that no per-target gate can separate a target from its
/// neighbour. Each target's displacement is chosen among hypotheses (its
/// constant-velocity step, and the offsets to the detections within
/// `consensus_reach_spacings` of it or of its prediction, gathered from
/// itself and its nearest neighbours: `consensus_hypothesis_sources` in all)
/// as the translation that brings its neighbourhood (the targets within
/// `consensus_neighbourhood_spacings`) closest to detections, each term
/// clipped at `consensus_clip_spacings`. A shift by one spacing (the alias of
/// a regular row of dots) leaves the end of the row without a detection, so
/// it loses to the true displacement. With fewer than two targets, no
/// detection or no usable spacing: the constant-velocity predictions.
pub(crate) fn consensus_predictions(
    last_px: &[[f64; 2]],
    cv_px: &[[f64; 2]],
    spacing_px: f64,
    detections: &[Detection],
    cfg: &TrackerConfig,
) -> Vec<[f64; 2]> {
    let (last, cv) = (last_px, cv_px);
    let n = last.len();
    let s = spacing_px;
    if !(s.is_finite() && s > 0.0) || n < 2 || detections.is_empty() {
        return cv.to_vec();
    }
    let d: Vec<[f64; 2]> = detections.iter().map(|t| [t.x_px, t.y_px]).collect();
    let reach2 = (cfg.consensus_reach_spacings * s).powi(2);
    // each slot's own hypotheses: displacement vectors
    let own: Vec<Vec<[f64; 2]>> = (0..n)
        .map(|i| {
            let mut h = vec![[cv[i][0] - last[i][0], cv[i][1] - last[i][1]]];
            for p in &d {
                if dist2(*p, last[i]) <= reach2 || dist2(*p, cv[i]) <= reach2 {
                    h.push([p[0] - last[i][0], p[1] - last[i][1]]);
                }
            }
            h
        })
        .collect();
    let clip2 = (cfg.consensus_clip_spacings * s).powi(2);
    let hood2 = (cfg.consensus_neighbourhood_spacings * s).powi(2);
    (0..n)
        .map(|i| {
            let mut by_dist: Vec<(f64, usize)> =
                (0..n).map(|j| (dist2(last[i], last[j]), j)).collect();
            by_dist.sort_by(|a, b| a.0.total_cmp(&b.0));
            let hood: Vec<usize> = by_dist
                .iter()
                .filter(|(d2, _)| *d2 <= hood2)
                .map(|(_, j)| *j)
                .collect();
            let v0 = own[i][0];
            let mut best = (f64::INFINITY, f64::INFINITY, v0);
            for &(_, k) in by_dist.iter().take(cfg.consensus_hypothesis_sources) {
                for v in &own[k] {
                    let cost: f64 = hood
                        .iter()
                        .map(|&j| {
                            let q = [last[j][0] + v[0], last[j][1] + v[1]];
                            d.iter().map(|p| dist2(*p, q)).fold(clip2, f64::min)
                        })
                        .sum();
                    let tie = dist2(*v, v0);
                    if cost < best.0 - COST_TIE_PX2
                        || (cost <= best.0 + COST_TIE_PX2 && tie < best.1)
                    {
                        best = (cost, tie, *v);
                    }
                }
            }
            [last[i][0] + best.2[0], last[i][1] + best.2[1]]
        })
        .collect()
}

/// Squared distance, px^2.
fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn follows_uniform_motion_exactly_and_bridges_a_dropped_frame() {
        let mut f = ConstantVelocity::new([0.0, 0.0], 0, 0.5);
        for k in 1..10u64 {
            let z = [2.0 * k as f64, -(k as f64)];
            let p = f.predict(k);
            if k > 1 {
                assert!((p[0] - z[0]).abs() < 1e-12 && (p[1] - z[1]).abs() < 1e-12);
            }
            f.update(z, k);
        }
        // frame 10 dropped: the prediction for 11 is two steps ahead
        assert_eq!(f.predict(11), [22.0, -11.0]);
        // a long gap holds still after MAX_EXTRAPOLATED_FRAMES
        assert_eq!(f.predict(100), [18.0 + 6.0, -9.0 - 3.0]);
        // a shorter extrapolation holds still sooner
        let f = f.with_max_extrapolated_frames(1);
        assert_eq!(f.predict(100), [18.0 + 2.0, -9.0 - 1.0]);
    }
}
