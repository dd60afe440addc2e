//! Kinematics: pixels to metres (calibration) and target positions to joint
//! angles (posture Q and vibration q(t)).

pub mod angles;
pub mod calibration;
#[cfg(feature = "opencv")]
pub mod checkerboard;
