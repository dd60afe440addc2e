//! Kinematics: target positions to joint angles (posture Q and vibration
//! q(t)). Pixels become metres through [`crate::camera`], which sits below
//! both this module and tracking.

pub mod angles;
pub mod error;

pub use error::KinematicsError;
