//! The kinematics stage's own error: chain points it cannot turn into
//! joint angles. It converts into the crate's [`crate::Error`] as
//! [`crate::Error::Stage`] (no file), and [`crate::Error::stage_error`]
//! gives it back typed.

/// What the kinematics stage refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// The frames, their times and their chain points are not as many.
    #[error("joint angles: frames, times and points differ in length")]
    LengthMismatch {
        /// Frame numbers given.
        frames: usize,
        /// Times given.
        times: usize,
        /// Frames of chain points given.
        points: usize,
    },
    /// A chain of fewer than 2 targets (no link).
    #[error("joint angles: a chain needs at least 2 targets (base pivot and tip)")]
    TooFewTargets {
        /// The targets of the first frame's chain.
        targets: usize,
    },
    /// Frames whose chains have different numbers of targets.
    #[error("joint angles: every frame needs the same number of targets")]
    UnevenTargets,
}

impl From<KinematicsError> for crate::Error {
    fn from(e: KinematicsError) -> Self {
        crate::Error::stage(None, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kinematics_error_keeps_its_text_and_comes_back_typed() {
        let e: crate::Error = KinematicsError::TooFewTargets { targets: 1 }.into();
        assert_eq!(
            e.to_string(),
            "joint angles: a chain needs at least 2 targets (base pivot and tip)"
        );
        assert_eq!(
            e.stage_error::<KinematicsError>(),
            Some(&KinematicsError::TooFewTargets { targets: 1 })
        );
        assert!(e.path().is_none());
    }
}
