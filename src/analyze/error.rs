//! The analysis's own error: what it refuses in its options before or
//! after the stages it composes ran (their errors keep their own types).
//! It converts into the crate's [`crate::Error`] as [`crate::Error::Stage`]
//! (no file: the message names what it concerns), and
//! [`crate::Error::stage_error`] gives it back typed.

use std::path::PathBuf;

/// What the analysis refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalyzeError {
    /// `posture_deg` with another number of angles than the arm's joints.
    #[error("posture_deg has {given} angles, the arm has {joints} joints")]
    PostureLength {
        /// Angles given.
        given: usize,
        /// The arm's joints.
        joints: usize,
    },
    /// `--write-rig` asked for, but no measured mode matched the model's.
    #[error("--write-rig {}: no measured mode could be compared with the model, nothing to update", path.display())]
    NothingToUpdate {
        /// The rig file that was to be written.
        path: PathBuf,
    },
}

impl From<AnalyzeError> for crate::Error {
    fn from(e: AnalyzeError) -> Self {
        crate::Error::stage(None, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_analyze_error_keeps_its_text_and_comes_back_typed() {
        let e: crate::Error = AnalyzeError::PostureLength {
            given: 3,
            joints: 2,
        }
        .into();
        assert_eq!(
            e.to_string(),
            "posture_deg has 3 angles, the arm has 2 joints"
        );
        assert_eq!(
            e.stage_error::<AnalyzeError>(),
            Some(&AnalyzeError::PostureLength {
                given: 3,
                joints: 2
            })
        );
        let e: crate::Error = AnalyzeError::NothingToUpdate {
            path: "out/rig.toml".into(),
        }
        .into();
        assert_eq!(
            e.to_string(),
            "--write-rig out/rig.toml: no measured mode could be compared with the model, nothing to update"
        );
        assert!(e.path().is_none());
    }
}
