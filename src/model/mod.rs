//! The dynamic model of the arm: n rigid links, flexible joints, planar.
//!
//! - [`arm`]: parameters; [`inertia`]: kinematics, Jacobians, M(q), dM/dq;
//! - [`coriolis`]: Christoffel symbols; [`modes`]: K v = w^2 M v and damped poles;
//! - [`sweep`]: frequencies against posture; [`decouple`]: diagonal-M postures;
//! - [`simulate`]: the nonlinear response; [`equilibrium`]: the motion's centre
//!   against the rest posture; [`backbone`]: the frequencies at finite amplitude;
//! - [`update`]: joint stiffness and damping fitted to measured modes;
//! - [`error`]: what the stage refuses or fails at ([`ModelError`]).

pub mod arm;
pub mod backbone;
pub mod coriolis;
pub mod decouple;
pub(crate) mod equilibrium;
pub(crate) mod error;
pub mod inertia;
pub mod modes;
pub mod simulate;
pub mod sweep;
pub(crate) mod update;

pub use arm::{Arm, Link};
pub use error::ModelError;
