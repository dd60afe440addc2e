//! `angles.csv` (joint angles q(t)) and `posture.json` (the posture and the
//! link-length check).

use super::json::write_json;
use crate::error::Result;
use crate::files::atomic::write_atomic_with;
use crate::kinematics::angles::{JointAngles, LinkLengthCheck};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// Write `angles.csv` atomically: `frame,time_s,q1_rad,...,qn_rad,flag` (q =
/// angle - Q; empty where unknown; flag `measured`, or `interpolated` when a
/// target of the frame was interpolated across a gap, or `missing`).
pub fn write_angles(path: &Path, angles: &JointAngles) -> Result<()> {
    write_atomic_with(path, |w| {
        write!(w, "frame,time_s")?;
        for j in 0..angles.q_rad.len() {
            write!(w, ",q{}_rad", j + 1)?;
        }
        writeln!(w, ",flag")?;
        for (k, (f, t)) in angles.frames.iter().zip(&angles.times_s).enumerate() {
            write!(w, "{f},{t:.6}")?;
            for q in &angles.q_rad {
                let v = q[k];
                if v.is_finite() {
                    write!(w, ",{v:.9}")?;
                } else {
                    write!(w, ",")?;
                }
            }
            let flag = if angles.q_rad.iter().any(|q| !q[k].is_finite()) {
                "missing"
            } else if angles.interpolated.get(k).copied().unwrap_or(false) {
                "interpolated"
            } else {
                "measured"
            };
            writeln!(w, ",{flag}")?;
        }
        Ok(())
    })
}

/// The content of `posture.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PostureReport {
    /// Q, degrees, base first.
    pub(crate) posture_deg: Vec<f64>,
    /// Standard deviation of each link's length, px (base link first).
    pub(crate) link_length_spread_px: Vec<f64>,
    /// Mean of each link's length, px (base link first).
    pub(crate) link_length_mean_px: Vec<f64>,
    /// Frames where a link length jumps (a bad centroid or a swap).
    pub(crate) link_length_jump_frames: Vec<u64>,
    /// Frames with every joint angle known / all frames.
    pub(crate) frames_with_angles: usize,
    /// All frames (of the angles).
    pub(crate) frames: usize,
}

impl PostureReport {
    /// The report of these angles and this link-length check.
    pub fn new(angles: &JointAngles, lengths: &LinkLengthCheck) -> Self {
        let known = (0..angles.frames.len())
            .filter(|&k| angles.q_rad.iter().all(|q| q[k].is_finite()))
            .count();
        PostureReport {
            posture_deg: angles.posture_deg.clone(),
            link_length_spread_px: lengths.spread_px.clone(),
            link_length_mean_px: lengths.mean_px.clone(),
            link_length_jump_frames: lengths.jump_frames.clone(),
            frames_with_angles: known,
            frames: angles.frames.len(),
        }
    }
}

/// Write `posture.json` atomically to `path` (pretty JSON; NaN becomes null).
pub fn write_posture(path: &Path, report: &PostureReport) -> Result<()> {
    write_json(path, report, true)
}
