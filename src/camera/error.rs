//! The camera stage's own error: what it refuses in a scale or a
//! checkerboard calibration and what it cannot write. It converts into the
//! crate's [`crate::Error`] as [`crate::Error::Stage`] (no file), and
//! [`crate::Error::stage_error`] gives it back typed.

/// What the camera stage refuses or fails at.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// A scale asked for over a distance that is not positive.
    #[error("scale: the distance must be positive, got {distance_m} m")]
    ScaleDistance {
        /// The distance given, m.
        distance_m: f64,
    },
    /// A scale asked for between two image points that coincide.
    #[error("scale: the two points coincide")]
    ScalePointsCoincide,
    /// A checkerboard of fewer than 2 x 2 inner corners.
    #[error("calibrate: the board needs at least 2 x 2 inner corners")]
    BoardTooSmall,
    /// A checkerboard square size that is not positive.
    #[error("calibrate: the square size must be positive")]
    SquareSize,
    /// A calibration without images.
    #[error("calibrate: no images")]
    NoImages,
    /// Calibration images of different sizes.
    #[error("calibrate: images differ in size ({width_px}x{height_px} and {other_width_px}x{other_height_px})")]
    ImageSizes {
        /// The first image's width, px.
        width_px: u32,
        /// The first image's height, px.
        height_px: u32,
        /// The other image's width, px.
        other_width_px: u32,
        /// The other image's height, px.
        other_height_px: u32,
    },
    /// The board was found in fewer than 3 images.
    #[error("calibrate: the {cols}x{rows} board was found in {used} of {images} images; at least 3 are needed")]
    TooFewBoards {
        /// The board's inner corners across.
        cols: u32,
        /// The board's inner corners down.
        rows: u32,
        /// Images the board was found in.
        used: usize,
        /// Images given.
        images: usize,
    },
    /// The lens model could not be written as TOML.
    #[error("lens: {0}")]
    LensToml(String),
}

impl From<CameraError> for crate::Error {
    fn from(e: CameraError) -> Self {
        crate::Error::stage(None, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_error_keeps_its_text_and_comes_back_typed() {
        let e: crate::Error = CameraError::ScaleDistance { distance_m: -1.0 }.into();
        assert_eq!(
            e.to_string(),
            "scale: the distance must be positive, got -1 m"
        );
        assert_eq!(
            e.stage_error::<CameraError>(),
            Some(&CameraError::ScaleDistance { distance_m: -1.0 })
        );
        assert!(e.path().is_none());
    }
}
