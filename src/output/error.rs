//! The output layer's own error: what it fails at while rendering a file
//! (a failed write itself is [`crate::Error::Io`], with its path). It
//! converts into the crate's [`crate::Error`] as [`crate::Error::Stage`]
//! (no file), and [`crate::Error::stage_error`] gives it back typed.

/// What the output layer fails at.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OutputError {
    /// A detection's row could not be written; the detection run is
    /// stopped (the write's own error is what the run returns).
    #[error("writing the output: {0}")]
    Write(String),
    /// The detection run returned without its statistics.
    #[error("the detection run produced no statistics")]
    NoStatistics,
    /// A row of `summary.csv` could not be serialized.
    #[error("cannot write the summary: {0}")]
    Summary(String),
    /// A value could not be serialized as JSON (`what`: the file or the
    /// command).
    #[error("{what}: {message}")]
    Json {
        /// The file or the command the JSON is for.
        what: String,
        /// What the serializer said.
        message: String,
    },
}

impl From<OutputError> for crate::Error {
    fn from(e: OutputError) -> Self {
        crate::Error::stage(None, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_error_keeps_its_text_and_comes_back_typed() {
        let e: crate::Error = OutputError::Summary("bad row".into()).into();
        assert_eq!(e.to_string(), "cannot write the summary: bad row");
        assert_eq!(
            e.stage_error::<OutputError>(),
            Some(&OutputError::Summary("bad row".into()))
        );
        let e: crate::Error = OutputError::Json {
            what: "modal --json".into(),
            message: "key must be a string".into(),
        }
        .into();
        assert_eq!(e.to_string(), "modal --json: key must be a string");
        assert!(e.path().is_none());
    }
}
