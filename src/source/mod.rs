//! Frame sources: image sequences and video files, streaming, with real
//! frame timing.
//!
//! (Stub: the types the rest of the pipeline agrees on. Implementation lands
//! with the "Frames in, targets out" issue.)

/// One decoded frame as a single 8-bit channel (grey or the chosen colour channel).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Frame number: from the file name (image sequences) or the position in
    /// the container (videos). Gaps mean dropped frames.
    pub frame: u64,
    /// Presentation time in seconds.
    pub time_s: f64,
    pub image: image::GrayImage,
}
