//! Motion prediction: a constant-velocity alpha-beta filter per target, in
//! image pixels and frame numbers (a dropped frame is a step of 2).
//!
//! The position follows the measurement (alpha = 1: the tracker reports what
//! was measured, never a smoothed value); the velocity is corrected by
//! `beta` times the prediction residual. While a target is missing, the
//! velocity is extrapolated for at most [`MAX_EXTRAPOLATED_FRAMES`] frames
//! and then the prediction holds still: a vibrating target does not keep
//! going in a straight line.
//!
//! ```
//! use modecap::track::predict::ConstantVelocity;
//! let mut f = ConstantVelocity::new([10.0, 20.0], 0, 1.0);
//! f.update([12.0, 21.0], 1);
//! assert_eq!(f.predict(2), [14.0, 22.0]);
//! ```

/// How many frames a missing target's velocity is extrapolated.
pub const MAX_EXTRAPOLATED_FRAMES: u64 = 3;

/// A constant-velocity alpha-beta filter (alpha = 1).
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantVelocity {
    /// Last measured position, px.
    pub position_px: [f64; 2],
    /// Velocity estimate, px per frame.
    pub velocity_px_per_frame: [f64; 2],
    /// Frame of the last measurement.
    pub last_frame: u64,
    beta: f64,
    updates: u64,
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
        }
    }

    /// Frames since the last measurement, as seen from `frame`.
    pub fn frames_since(&self, frame: u64) -> u64 {
        frame.saturating_sub(self.last_frame)
    }

    /// Predicted position at `frame`.
    pub fn predict(&self, frame: u64) -> [f64; 2] {
        let dt = self.frames_since(frame).min(MAX_EXTRAPOLATED_FRAMES) as f64;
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
            if gap > MAX_EXTRAPOLATED_FRAMES {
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
    }
}
