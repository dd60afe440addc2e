//! The library's one error type, a leaf that names no stage. Every variant
//! carries the context a user needs to act on it: the file, the key or the
//! frame, and what is wrong.
//!
//! A stage's own error type (the modal layer's `ModalError`, tracking's
//! `TrackError`) is owned by the stage and wrapped here as
//! [`Error::Stage`], as `std::io::Error` wraps a custom error: the stage
//! converts into [`Error`], never the other way, and
//! [`Error::stage_error`] gives the typed error back for a caller to match.
//! [`FrameProblem`], what is wrong with one frame, lives here because both
//! this error and the warnings name it.

use serde::{Serialize, Serializer};
use std::path::{Path, PathBuf};

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in modecap's library code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file (or directory) concerned.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A rig file is malformed or holds an impossible value.
    #[error("{}: `{key}`: {message}", path.display())]
    Rig {
        /// The rig file.
        path: PathBuf,
        /// The offending key, dotted with its table (`camera.fps`).
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// An input (video, image sequence, CSV record) is unusable as a whole.
    #[error("{}: {message}", path.display())]
    Input {
        /// The input's path.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// One frame of an input is unusable (the run may go on without it).
    #[error("{}: frame {frame}: {problem}", path.display())]
    Frame {
        /// The frame's file (image sequences) or the video.
        path: PathBuf,
        /// The frame's number.
        frame: u64,
        /// What is wrong with it.
        problem: FrameProblem,
    },
    /// A request that does not make sense (bad argument, wrong dimensions).
    #[error("{0}")]
    Invalid(String),
    /// A numerical method failed (integrator, eigen-solver, fit).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The call was stopped on request ([`crate::progress::Cancel`]) before
    /// it finished; it has no result.
    #[error("stopped on request before the end")]
    Cancelled,
    /// A stage's own error (the modal layer's `ModalError` with the
    /// record's path, tracking's `TrackError`): rendered as `"{path}: {error}"`,
    /// or the error alone where there is no path; [`Error::stage_error`]
    /// gives it back typed.
    #[error("{}", stage_message(path.as_deref(), source.as_ref()))]
    Stage {
        /// The file the error concerns, where there is one.
        path: Option<PathBuf>,
        /// The stage's error (get it back typed with [`Error::stage_error`]).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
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
    pub(crate) fn input(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Input {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Wrap a stage's own error, with the file it concerns where there is
    /// one (see [`Error::Stage`]).
    pub(crate) fn stage(
        path: Option<PathBuf>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Error::Stage {
            path,
            source: Box::new(source),
        }
    }

    /// The stage error of type `E` inside this error, if it is one.
    pub fn stage_error<E: std::error::Error + 'static>(&self) -> Option<&E> {
        match self {
            Error::Stage { source, .. } => source.downcast_ref::<E>(),
            _ => None,
        }
    }

    /// The file an error names, where it names one.
    pub fn path(&self) -> Option<&std::path::Path> {
        match self {
            Error::Io { path, .. }
            | Error::Rig { path, .. }
            | Error::Input { path, .. }
            | Error::Frame { path, .. } => Some(path),
            Error::Stage { path, .. } => path.as_deref(),
            Error::Invalid(_) | Error::Numerical(_) | Error::Cancelled => None,
        }
    }

    /// Build an [`Error::Invalid`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(message.into())
    }
}

/// A stage error's text, after its file where it has one.
fn stage_message(path: Option<&Path>, source: &(dyn std::error::Error + Send + Sync)) -> String {
    match path {
        Some(p) => format!("{}: {source}", p.display()),
        None => source.to_string(),
    }
}

/// One frame's problem (inside [`crate::Error::Frame`], which adds the file
/// and the frame number).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameProblem {
    /// The file cannot be read, or its header cannot be parsed.
    #[error("cannot read: {0}")]
    Unreadable(String),
    /// A video packet cannot be read.
    #[error("cannot read the packet: {0}")]
    UnreadablePacket(String),
    /// The bytes are no image format modecap reads.
    #[error("{0}")]
    UnknownFormat(String),
    /// The image decoder refused the data.
    #[error("cannot decode: {0}")]
    Undecodable(String),
    /// A JPEG without its end-of-image marker (the decoder would fill the
    /// missing part with grey and say nothing).
    #[error("truncated JPEG (no end-of-image marker): the frame was cut off")]
    TruncatedJpeg,
    /// A frame of another size than the recording's (`whose`: "video's",
    /// "sequence's", "source's").
    #[error("size {}x{} differs from the {whose} {}x{}", got.0, got.1, expected.0, expected.1)]
    WrongSize {
        /// The frame's width and height (px).
        got: (u32, u32),
        /// The recording's width and height (px).
        expected: (u32, u32),
        /// Whose size `expected` is, as the message names it.
        whose: &'static str,
    },
    /// The stream's frames come out of the decoder at another picture size
    /// from `from_frame` on (a stream joined from others).
    #[error("size {}x{} (the stream's frames from frame {from_frame} on) differs from the video's {}x{}", got.0, got.1, expected.0, expected.1)]
    StreamSizeChange {
        /// The decoded frames' width and height (px).
        got: (u32, u32),
        /// The first frame at that size.
        from_frame: u64,
        /// The video's width and height (px), from its header.
        expected: (u32, u32),
    },
    /// Absurd dimensions, refused before anything is allocated.
    #[error("refusing a {}x{} image (limits: {max_side_px} px a side, {max_pixels} px in all)", size.0, size.1)]
    TooLarge {
        /// The image's width and height (px), from its header.
        size: (u32, u32),
        /// The largest width or height accepted
        /// ([`crate::source::SourceOptions::max_side_px`]).
        max_side_px: u32,
        /// The largest pixel count accepted
        /// ([`crate::source::SourceOptions::max_pixels`]).
        max_pixels: u64,
    },
    /// The timestamps sidecar has no row for this frame.
    #[error("no time for this frame in the timestamps file")]
    NoTimestamp,
    /// The video decoder failed; nothing after this frame is read.
    #[error("decoder error, reading stopped: {0}")]
    DecoderStopped(String),
    /// A decoded frame that is not 8 bits per sample.
    #[error("not an 8-bit frame")]
    NotEightBit,
    /// A decoded frame with a channel count modecap does not read.
    #[error("{0}-channel frames are not supported")]
    Channels(usize),
    /// The decoder's frame buffer could not be read.
    #[error("{0}")]
    Buffer(String),
}

impl Serialize for FrameProblem {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}
