//! Detection: threshold -> label -> filter -> sub-pixel centroid, per frame.
//!
//! (Stub: the types the rest of the pipeline agrees on. Implementation lands
//! with the "Frames in, targets out" issue.)

use serde::Serialize;

/// One accepted target in one frame, in image coordinates (pixel centres at
/// integers, y down).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// Sub-pixel centre.
    pub x_px: f64,
    pub y_px: f64,
    /// Area of the thresholded blob.
    pub area_px: f64,
    /// Equivalent (or fitted) diameter.
    pub diameter_px: f64,
    /// 4 pi area / perimeter^2, or a moment-based equivalent: 1 for a disk.
    pub circularity: f64,
    /// Mean grey-level difference between background and target (>= 0).
    pub contrast: f64,
}

/// Everything detected in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameDetections {
    /// Frame number (from the file name or the container), not the read index.
    pub frame: u64,
    pub time_s: f64,
    pub targets: Vec<Detection>,
}
