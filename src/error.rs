//! The library's one error type. Every variant carries the context a user
//! needs to act on it: the file, the key or the frame, and what is wrong.

use std::path::PathBuf;

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in modecap's library code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A rig file is malformed or holds an impossible value.
    #[error("{}: `{key}`: {message}", path.display())]
    Rig {
        path: PathBuf,
        key: String,
        message: String,
    },
    /// An input (video, image sequence, CSV record) is unusable as a whole.
    #[error("{}: {message}", path.display())]
    Input { path: PathBuf, message: String },
    /// One frame of an input is unusable (the run may go on without it).
    #[error("{}: frame {frame}: {problem}", path.display())]
    Frame {
        path: PathBuf,
        frame: u64,
        problem: crate::source::FrameProblem,
    },
    /// A request that does not make sense (bad argument, wrong dimensions).
    #[error("{0}")]
    Invalid(String),
    /// A record could not be read or identified (the modal layer), with
    /// the record's path.
    #[error("{}: {source}", path.display())]
    Modal {
        path: PathBuf,
        #[source]
        source: crate::modal::ModalError,
    },
    /// A numerical method failed (integrator, eigen-solver, fit).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// Tracking failed (frame order, a non-finite detection, `[targets]
    /// order`); the message names the frame where there is one.
    #[error(transparent)]
    Track(#[from] crate::track::TrackError),
}

impl Error {
    /// Build an [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Build an [`Error::Input`] for `path`.
    pub fn input(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Input {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Build an [`Error::Invalid`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(message.into())
    }
}
