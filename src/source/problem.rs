//! Why one frame of a recording cannot be used. The run goes on without
//! it: the pipeline reports it as a skipped frame
//! ([`crate::pipeline::SkippedFrame`]) and the report's warnings name it.

use serde::{Serialize, Serializer};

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
        got: (u32, u32),
        expected: (u32, u32),
        whose: &'static str,
    },
    /// The stream's frames come out of the decoder at another picture size
    /// from `from_frame` on (a stream joined from others).
    #[error("size {}x{} (the stream's frames from frame {from_frame} on) differs from the video's {}x{}", got.0, got.1, expected.0, expected.1)]
    StreamSizeChange {
        got: (u32, u32),
        from_frame: u64,
        expected: (u32, u32),
    },
    /// Absurd dimensions, refused before anything is allocated.
    #[error("refusing a {}x{} image (limits: {max_side_px} px a side, {max_pixels} px in all)", size.0, size.1)]
    TooLarge {
        size: (u32, u32),
        max_side_px: u32,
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
