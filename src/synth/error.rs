//! The twin's own error: what it refuses in a [`super::SynthSpec`] or a
//! request and what it cannot place or render. It converts into the
//! crate's [`crate::Error`] as [`crate::Error::Stage`] (no file), and
//! [`crate::Error::stage_error`] gives it back typed.

use super::render::DistractorKind;

/// What the twin refuses or fails at.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    /// A value of the spec out of range, named by its command-line option
    /// (`fps`, `blur`, `disk-grey`, ...).
    #[error("{option}: {message}")]
    Spec {
        /// The option, as `modecap synth` spells it.
        option: String,
        /// What is wrong with its value.
        message: String,
    },
    /// No image scale fits the arm's motion in the frame.
    #[error("cannot choose an image scale (got {scale_px_per_m} px/m)")]
    ImageScale {
        /// The scale found, px/m (not finite or not positive).
        scale_px_per_m: f64,
    },
    /// The tilted camera does not see the plane at all.
    #[error("tilt: the camera does not see the plane")]
    TiltUnseen,
    /// The tilted camera would see a target on or beyond its horizon.
    #[error(
        "tilt: at {tilt_deg} deg from {distance_m} m the camera sees a target at ({x_m:.3}, {y_m:.3}) m on or beyond its horizon; use a smaller tilt or a larger distance"
    )]
    TiltHorizon {
        /// The tilt asked for, deg.
        tilt_deg: f64,
        /// The camera's distance, m.
        distance_m: f64,
        /// The target's position on the plane, m.
        x_m: f64,
        /// The target's position on the plane, m.
        y_m: f64,
    },
    /// No place away from the arm for a distractor (numbered from 1).
    #[error(
        "no room for distractor {index} ({kind:?}) away from the arm in a {width_px}x{height_px} frame; ask for fewer distractors or a larger frame"
    )]
    NoRoomForDistractor {
        /// The distractor, from 1.
        index: usize,
        /// Its kind.
        kind: DistractorKind,
        /// The frame's width, px.
        width_px: u32,
        /// The frame's height, px.
        height_px: u32,
    },
    /// No place away from the arm for a clutter object (numbered from 1).
    #[error(
        "no room for clutter object {index} away from the arm in a {width_px}x{height_px} frame; ask for less clutter or a larger frame"
    )]
    NoRoomForClutter {
        /// The object, from 1.
        index: usize,
        /// The frame's width, px.
        width_px: u32,
        /// The frame's height, px.
        height_px: u32,
    },
    /// Occlusions asked of a recording too short to hide a target in.
    #[error("occlusions: the recording is too short ({frames} frames) to hide a target")]
    OcclusionsTooShort {
        /// The recording's frames.
        frames: usize,
    },
    /// No time free for an occlusion event (numbered from 1).
    #[error("occlusions: no room in time for event {index} in {frames} frames; ask for fewer")]
    NoRoomForOcclusion {
        /// The event, from 1.
        index: usize,
        /// The recording's frames.
        frames: usize,
    },
    /// A per-joint input (`what`: "posture", "initial angles", "initial
    /// velocities") with another number of values than the arm has joints.
    #[error("{what}: {given} values given, the arm has {joints} joints")]
    JointValues {
        /// The input.
        what: &'static str,
        /// Values given.
        given: usize,
        /// The arm's joints.
        joints: usize,
    },
    /// A colour that is neither a known name nor `#rrggbb`.
    #[error(
        "colour {text:?}: use a name ({}) or #rrggbb",
        super::colour::colour_names()
    )]
    UnknownColour {
        /// The colour as given.
        text: String,
    },
    /// Colour frames asked for with a tilted camera.
    #[error("colour frames are rendered for a square camera only")]
    ColourNeedsSquareCamera,
    /// Another number of colours than targets.
    #[error("{colours} colours for {targets} targets")]
    ColourCount {
        /// Colours given.
        colours: usize,
        /// Targets in the frame.
        targets: usize,
    },
    /// A colour frame could not be encoded as PNG.
    #[error("PNG encoding: {0}")]
    PngEncoding(String),
}

impl From<SynthError> for crate::Error {
    fn from(e: SynthError) -> Self {
        crate::Error::stage(None, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_synth_error_keeps_its_text_and_comes_back_typed() {
        let e: crate::Error = SynthError::ColourCount {
            colours: 2,
            targets: 3,
        }
        .into();
        assert_eq!(e.to_string(), "2 colours for 3 targets");
        assert_eq!(
            e.stage_error::<SynthError>(),
            Some(&SynthError::ColourCount {
                colours: 2,
                targets: 3
            })
        );
        assert!(e.path().is_none());
    }
}
