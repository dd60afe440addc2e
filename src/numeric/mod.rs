//! Numerical building blocks shared by the stages.
//!
//! - [`lm`]: the one Levenberg-Marquardt solver (the modal fit, the
//!   decoupling postures and the sub-pixel disk fit use it).

pub mod lm;
