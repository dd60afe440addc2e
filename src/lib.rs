//! modecap: measure how a flexible planar manipulator vibrates from video,
//! and hold the measurement against its dynamic model.
//!
//! The pipeline, one module per stage, data flowing one way:
//!
//! ```text
//! source (frames + real timestamps)
//!   -> detect      threshold -> label -> filter -> sub-pixel centroid   (per frame)
//!   -> track       warm-up -> predict -> assign -> identity -> gaps     (frame order)
//!   -> kinematics  law of cosines -> Q, q(t)
//!   -> modal       spectrum, decay segment, pencil + least squares, sigma, shapes
//!   -> report      measured vs predicted (JSON, HTML, Markdown, plots)
//! model (M, C, K, modes, sweep, decouple, simulate) is used by report and synth
//! numeric (the one Levenberg-Marquardt solver) is used by detect, modal and model
//! synth (simulate + render = the digital twin) -> frames + exact truth for tests
//! camera (px <-> m, lens, checkerboard calibration) is used by track,
//! kinematics and synth, and uses none of them
//! ```
//!
//! # Conventions (used everywhere)
//!
//! - **Image**: pixel centres are at integer coordinates; pixel (0, 0) covers
//!   [-0.5, 0.5) x [-0.5, 0.5); x points right, y points **down**.
//! - **World**: metres in the plane of motion, x right, y **up** (as seen from
//!   the camera above the arm), so angles are counter-clockwise positive as
//!   seen from the camera.
//! - **Joint angles**: relative. q1 is the absolute angle of link 1 about the
//!   base pivot, q_i (i > 1) the angle of link i from link i-1. Posture Q plus
//!   small motion q.
//! - **Units** are in names: `x_px`, `length_m`, `freq_hz`, `stiffness_nm_per_rad`.

#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used))]

pub mod analyze;
pub mod batch;
pub mod camera;
pub mod detect;
pub mod error;
pub mod kinematics;
pub mod measure;
pub mod modal;
pub mod model;
pub mod numeric;
pub mod output;
pub mod pipeline;
pub mod progress;
pub mod report;
pub mod rig;
pub mod source;
pub mod synth;
pub mod track;
pub mod warning;

pub use error::{Error, Result};
