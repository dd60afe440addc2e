//! Typed warnings: what a run found that the user should know, without
//! stopping it. Every stage pushes [`Warning`] variants; this file is the
//! one place that turns them into text (`Display`), and the text is what
//! the JSON outputs carry (a warning serialises as its message), so tests
//! match variants and users read sentences.
//!
//! ```
//! use modecap::warning::Warning;
//! let w = Warning::DroppedFrames { count: 2 };
//! assert!(matches!(w, Warning::DroppedFrames { count: 2 }));
//! assert_eq!(w.to_string(), "2 dropped frame(s) (gaps in the frame numbers); the fit uses the real sample times");
//! ```

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::PathBuf;

/// One warning of a run, by stage.
#[derive(Debug, Clone, PartialEq)]
pub enum Warning {
    // ---- source -------------------------------------------------------------
    /// Two files of an image sequence carry the same frame number.
    DuplicateFrameNumber {
        /// The file left out (the one before it in natural sort order,
        /// which carries the same number, is kept).
        file: PathBuf,
        /// The frame number both file names carry.
        frame: u64,
    },
    /// Some file names carry no number: frames numbered in sorted order.
    UnnumberedFiles,
    /// No frame rate known: time is the frame number.
    NoFrameRate,
    /// Container timestamps read as 0 at the end of an H.264 stream were
    /// replaced by the previous time + 1/fps.
    TimestampsRepaired {
        /// How many timestamps were replaced.
        count: u64,
    },
    /// A frame was not used (decode error, wrong size, cut off).
    FrameSkipped {
        /// The frame's number, when known.
        frame: Option<u64>,
        /// The file it came from (the image, or the video), when known.
        file: Option<PathBuf>,
        /// Why it was not used.
        reason: crate::error::FrameProblem,
    },
    /// Gaps in the frame numbers.
    DroppedFrames {
        /// Frames missing: from gaps in the frame numbers, or in the time
        /// step.
        count: u64,
    },
    /// Timestamps that repeat or go backwards.
    IrregularTimestamps {
        /// Frames whose time equals the previous frame's.
        repeated: u64,
        /// Frames whose time is before the previous frame's.
        backwards: u64,
    },
    /// Samples whose time does not move forward, left out of the modal fit.
    SamplesLeftOut {
        /// How many samples were left out.
        count: usize,
        /// Their frame numbers, all of them (the text lists the first 20).
        frames: Vec<u64>,
    },

    // ---- track / kinematics ------------------------------------------------
    /// Target positions bridged (interpolated or predicted) or missing.
    PointsBridged {
        /// Positions filled in by interpolation or prediction.
        bridged: usize,
        /// Positions left missing (NaN).
        missing: usize,
        /// All positions: frames x targets.
        total: usize,
    },
    /// A link length jumps between frames (a bad centroid or a swap).
    LinkLengthJumps {
        /// How many frames show a jump.
        frames: usize,
        /// The frame number of the first of them.
        first_frame: u64,
    },
    /// Frames too far apart (or an arm too fast) for motion prediction:
    /// their identities came from the chain (the fixed base pivot, the
    /// link lengths, the chain order).
    UnpredictableMotion {
        /// How many frames.
        frames: usize,
        /// The frame number of the first of them.
        first_frame: u64,
        /// The largest prediction miss, in first-frame target spacings.
        max_miss_spacings: f64,
    },
    /// Frames where the arm's pose fits more than one chain order and the
    /// motion was too large to tell them apart: those targets were left
    /// unidentified (missing), not guessed.
    AmbiguousIdentities {
        /// How many frames.
        count: usize,
        /// The first of them (at most [`Warning::MAX_LISTED_FRAMES`]).
        frames: Vec<u64>,
    },
    /// The plane calibration's points lie off its homography.
    PlaneCalibrationResidual {
        /// The calibration's point pairs.
        points: usize,
        /// RMS distance (px) of the points from the homography's images.
        rms_px: f64,
        /// The largest of those distances (px).
        max_px: f64,
    },

    // ---- modal identification ----------------------------------------------
    /// A line picked on the resampled grid that the real samples do not
    /// carry (a gap filled across): not a mode.
    GapArtifact {
        /// The line's frequency (Hz).
        freq_hz: f64,
        /// Its fitted amplitude, in the channels' unit (under 1 % of the
        /// strongest mode's): the line was dropped.
        amplitude: f64,
    },
    /// The fit's residual is well above the noise on a channel.
    ResidualAboveNoise {
        /// The channel's name (e.g. `q1_rad`).
        channel: String,
        /// Std of the fit's residual, in the channel's unit.
        residual_std: f64,
        /// The channel's noise std, in the same unit (the warning is raised
        /// above twice it).
        noise_std: f64,
    },
    /// Fewer modes found than asked for.
    FewerModes {
        /// Modes asked for.
        asked: usize,
        /// Spectral lines found above the noise that are not harmonics.
        found: usize,
    },
    /// A mode that grows or does not decay over the segment.
    NonPositiveDamping {
        /// One-based mode, in frequency order.
        mode: usize,
        /// Its fitted damping ratio (<= 0).
        damping_ratio: f64,
    },

    // ---- model comparison --------------------------------------------------
    /// The motion's centre lies far from the rest posture (corrected).
    LargeMotion {
        /// Distance (deg) of the motion's centre from the rest posture.
        centre_shift_deg: f64,
    },
    /// The model was evaluated at a posture given by the user.
    PostureGiven {
        /// The posture used, one joint angle per joint (deg).
        posture_deg: Vec<f64>,
    },
    /// The model's response could not be simulated.
    SimulationFailed {
        /// The simulation's error, as text.
        message: String,
    },
    /// Too few samples at the segment start to simulate the model.
    TooFewSamplesToSimulate,
    /// A combination of the modes' frequencies falls near a measured
    /// mode's: the backbone (the frequency at the measured amplitude) is
    /// not to be trusted for that mode.
    InternalResonance {
        /// e.g. "f1 + f2 ≈ f3".
        combination: String,
        /// |f_mode² - (k·f)²| / f_mode².
        margin: f64,
    },
    /// The measured modes do not determine some joint parameters: they were
    /// kept at the rig's values in the updated model.
    ParametersNotDetermined {
        /// How many measured modes the update used.
        modes: usize,
        /// One-based joints whose stiffness was kept.
        stiffness: Vec<usize>,
        /// One-based joints whose damping ratio was kept.
        damping: Vec<usize>,
    },
    /// The measured modes determine some joints' damping ratios only
    /// loosely: their relative std exceeds
    /// [`crate::model::update::DAMPING_RELATIVE_STD_LIMIT`], so the fitted
    /// value may be off by more than 10 % (typically a release that hardly
    /// excites a mode the joint's damping shows in).
    DampingPoorlyDetermined {
        /// One-based joints.
        joints: Vec<usize>,
        /// Their damping ratios' std over the value, one per joint.
        relative_std: Vec<f64>,
    },
    /// The model could not be updated to the measured modes.
    UpdateFailed {
        /// The update's error, as text.
        message: String,
    },
    /// A model mode above the Nyquist frequency of the recording: it cannot
    /// be measured from it.
    ModeNotObservable {
        /// One-based model mode.
        mode: usize,
        /// The model mode's predicted frequency (Hz).
        freq_hz: f64,
        /// The recording's frame rate (frames/s).
        rate_hz: f64,
        /// Its alias (Hz) and what it falls on ("mode 2", "the product
        /// f1 + f2"), where that keeps it from being seen.
        alias_masked: Option<(f64, String)>,
    },
    /// A model mode above the Nyquist frequency of the recording, seen only
    /// through its alias: the line at the alias and the frequency it maps
    /// back to (`analyze`'s `unobservable_modes[].alias`).
    ModeSeenThroughAlias {
        /// One-based model mode.
        mode: usize,
        /// The model mode's predicted frequency (Hz).
        freq_hz: f64,
        /// The recording's frame rate (frames/s).
        rate_hz: f64,
        /// The measured line at the alias (Hz).
        alias_hz: f64,
        /// The frequency above Nyquist that line maps back to (Hz).
        implied_hz: f64,
        /// Std of `implied_hz` (Hz).
        implied_std_hz: f64,
    },

    /// A warning read back from a written report (its text only).
    Recorded(String),
}

impl Warning {
    /// Frame lists in warnings name at most this many frames.
    pub(crate) const MAX_LISTED_FRAMES: usize = 20;
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Warning::*;
        // every variant is named here (the compiler checks that none is
        // left out); the text of each is in the function of its stage
        match self {
            DuplicateFrameNumber { .. }
            | UnnumberedFiles
            | NoFrameRate
            | TimestampsRepaired { .. }
            | FrameSkipped { .. }
            | DroppedFrames { .. }
            | IrregularTimestamps { .. } => self.fmt_source(f),
            SamplesLeftOut { .. }
            | PointsBridged { .. }
            | LinkLengthJumps { .. }
            | UnpredictableMotion { .. }
            | AmbiguousIdentities { .. }
            | PlaneCalibrationResidual { .. } => self.fmt_tracking(f),
            GapArtifact { .. }
            | ResidualAboveNoise { .. }
            | FewerModes { .. }
            | NonPositiveDamping { .. } => self.fmt_modal(f),
            LargeMotion { .. }
            | PostureGiven { .. }
            | SimulationFailed { .. }
            | TooFewSamplesToSimulate
            | InternalResonance { .. }
            | ParametersNotDetermined { .. }
            | DampingPoorlyDetermined { .. }
            | UpdateFailed { .. } => self.fmt_model(f),
            ModeNotObservable { .. } | ModeSeenThroughAlias { .. } => self.fmt_observability(f),
            Recorded(text) => f.write_str(text),
        }
    }
}

impl Warning {
    /// The text of the source warnings (frames, their numbers and times).
    fn fmt_source(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Warning::*;
        match self {
            DuplicateFrameNumber { file, frame } => write!(
                f,
                "{}: frame number {frame} already used by another file; skipped",
                file.display()
            ),
            UnnumberedFiles => f.write_str(
                "some file names carry no number: frames are numbered in sorted order from 0",
            ),
            NoFrameRate => f.write_str(
                "no frame rate known (give --fps or [camera] fps): time_s is the frame number",
            ),
            TimestampsRepaired { count } => write!(
                f,
                "{count} container timestamps read as 0 (decoder flush at the end of an H.264 stream) were replaced by the previous time + 1/fps"
            ),
            FrameSkipped {
                frame,
                file,
                reason,
            } => write!(
                f,
                "skipped {}{}: {reason}",
                frame.map_or("a frame".into(), |k| format!("frame {k}")),
                file.as_ref()
                    .map_or(String::new(), |p| format!(" ({})", p.display())),
            ),
            DroppedFrames { count } => write!(
                f,
                "{count} dropped frame(s) (gaps in the frame numbers); the fit uses the real sample times"
            ),
            IrregularTimestamps {
                repeated,
                backwards,
            } => write!(
                f,
                "timestamps: {repeated} repeated and {backwards} going backwards"
            ),
            _ => unreachable_text(self, f),
        }
    }

    /// The text of the detection, tracking and calibration warnings.
    fn fmt_tracking(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Warning::*;
        match self {
            SamplesLeftOut { count, frames } => write!(
                f,
                "{count} frame(s) whose time goes backwards or repeats were left out of the modal fit: frames {:?}",
                &frames[..frames.len().min(20)]
            ),
            PointsBridged {
                bridged,
                missing,
                total,
            } => write!(
                f,
                "{bridged} target positions were bridged (interpolated or predicted) and {missing} are missing, of {total}"
            ),
            LinkLengthJumps {
                frames,
                first_frame,
            } => write!(
                f,
                "a link length jumps in {frames} frame(s) (first: frame {first_frame}): a bad centroid or a swap"
            ),
            UnpredictableMotion {
                frames,
                first_frame,
                max_miss_spacings,
            } => write!(
                f,
                "in {frames} frame(s) (first: frame {first_frame}) the targets moved too far from their predicted positions (up to {max_miss_spacings:.2} target spacings) for motion prediction: frames far apart or an arm too fast; their identities come from the chain (fixed base pivot, link lengths, chain order), and gaps next to them are not interpolated"
            ),
            AmbiguousIdentities { count, frames } => write!(
                f,
                "{count} frame(s) where the arm's pose fits more than one chain order and the motion between frames is too large to tell them apart (equal links at a joint angle near +-120 deg, or a target that could be another): the targets that could be either are left unidentified (missing), not guessed; frames {}{}",
                frames
                    .iter()
                    .map(|f| f.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                if *count > frames.len() { ", ..." } else { "" }
            ),
            PlaneCalibrationResidual {
                points,
                rms_px,
                max_px,
            } => write!(
                f,
                "[camera] plane calibration: its {points} points are off the fitted homography by up to {max_px:.2} px ({rms_px:.2} px RMS): a point mistyped, measured badly or not on the plane of motion"
            ),
            _ => unreachable_text(self, f),
        }
    }

    /// The text of the modal identification warnings.
    fn fmt_modal(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Warning::*;
        match self {
            GapArtifact { freq_hz, amplitude } => write!(
                f,
                "a spectral line at {freq_hz:.4} Hz has a fitted amplitude of {amplitude:.2e}, under 1 % of the strongest mode's: an artifact of gaps in the record, not a mode"
            ),
            ResidualAboveNoise {
                channel,
                residual_std,
                noise_std,
            } => write!(
                f,
                "{channel}: residual std {residual_std:.2e} is {:.1} x the noise std {noise_std:.2e}: the modes and their products do not explain the record (nonlinear damping, a forced or non-stationary motion, unmodelled lines); the std values take the residual's spectrum near each mode into account",
                residual_std / noise_std
            ),
            FewerModes { asked, found } => write!(
                f,
                "{asked} modes asked for, {found} spectral line(s) above the noise that are not harmonics"
            ),
            NonPositiveDamping {
                mode,
                damping_ratio,
            } => write!(
                f,
                "mode {mode}: damping ratio {damping_ratio:.2e} <= 0 (growing or undamped over the segment)"
            ),
            _ => unreachable_text(self, f),
        }
    }

    /// The text of the model, simulation and update warnings.
    fn fmt_model(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Warning::*;
        match self {
            LargeMotion { centre_shift_deg } => write!(
                f,
                "large motion: its centre lies {centre_shift_deg:.3} deg from the rest posture (corrected); the model's frequencies are predicted at the measured amplitude (predicted_hz; the linear ones are predicted_linear_hz)"
            ),
            PostureGiven { posture_deg } => write!(
                f,
                "predicted at the given posture ({}) deg, not the measured one",
                posture_deg
                    .iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            SimulationFailed { message } => {
                write!(f, "the model's response could not be simulated: {message}")
            }
            TooFewSamplesToSimulate => {
                f.write_str("too few samples at the segment start to simulate the model's response")
            }
            InternalResonance {
                combination,
                margin,
            } => write!(
                f,
                "internal resonance {combination} (margin {margin:.3}): the amplitude correction of that mode's predicted frequency is not to be trusted"
            ),
            ParametersNotDetermined {
                modes,
                stiffness,
                damping,
            } => write!(
                f,
                "the {modes} measured mode(s) do not determine {}: kept at the rig's values in the updated model (not fitted)",
                not_determined(stiffness, damping)
            ),
            DampingPoorlyDetermined {
                joints,
                relative_std,
            } => write!(
                f,
                "the measured modes determine the damping ratio of {} only to {} (1 sigma): not to 10 %; a longer record or a release exciting every mode pins it",
                joints
                    .iter()
                    .map(|j| format!("joint {j}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                relative_std
                    .iter()
                    .map(|v| format!("+-{:.1} %", 100.0 * v))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            UpdateFailed { message } => {
                write!(f, "the model could not be updated to the measured modes: {message}")
            }
            _ => unreachable_text(self, f),
        }
    }

    /// The text of the warnings on modes above the Nyquist frequency.
    fn fmt_observability(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Warning::*;
        match self {
            ModeNotObservable {
                mode,
                freq_hz,
                rate_hz,
                alias_masked,
            } => {
                write!(
                    f,
                    "model mode {mode} ({freq_hz:.3} Hz) lies above the Nyquist frequency of the recording ({:.3} Hz at {rate_hz:.3} frames/s): not observable; it needs more than {:.1} frames/s",
                    0.5 * rate_hz,
                    2.0 * freq_hz
                )?;
                match alias_masked {
                    Some((alias_hz, by)) => write!(
                        f,
                        "; its alias at {alias_hz:.3} Hz falls on {by}, which the record cannot tell apart from it (that measurement may hold part of the alias)"
                    ),
                    None => Ok(()),
                }
            }
            ModeSeenThroughAlias {
                mode,
                freq_hz,
                rate_hz,
                alias_hz,
                implied_hz,
                implied_std_hz,
            } => write!(
                f,
                "model mode {mode} ({freq_hz:.3} Hz) lies above the Nyquist frequency of the recording ({:.3} Hz at {rate_hz:.3} frames/s): seen only through its alias at {alias_hz:.4} Hz, which implies {implied_hz:.4} +- {implied_std_hz:.4} Hz; measuring it directly needs more than {:.1} frames/s",
                0.5 * rate_hz,
                2.0 * freq_hz
            ),
            _ => unreachable_text(self, f),
        }
    }
}

/// A variant routed to the wrong stage's text (a bug in
/// [`Warning`]'s `Display`, caught by the test that renders every variant):
/// its debug form rather than nothing.
fn unreachable_text(w: &Warning, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    write!(f, "{w:?}")
}

/// "the stiffness of joint(s) 1, 2 or the damping ratio of joint(s) 2".
fn not_determined(stiffness: &[usize], damping: &[usize]) -> String {
    let list = |v: &[usize]| {
        v.iter()
            .map(|j| j.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut parts = Vec::new();
    if !stiffness.is_empty() {
        parts.push(format!("the stiffness of joint(s) {}", list(stiffness)));
    }
    if !damping.is_empty() {
        parts.push(format!("the damping ratio of joint(s) {}", list(damping)));
    }
    parts.join(" or ")
}

impl Serialize for Warning {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Warning {
    /// A warning read back from JSON keeps its text ([`Warning::Recorded`]).
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d).map(Warning::Recorded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_as_its_message_and_reads_back_as_recorded_text() {
        let w = Warning::FewerModes { asked: 3, found: 2 };
        let json = serde_json::to_string(&w).unwrap();
        assert_eq!(
            json,
            "\"3 modes asked for, 2 spectral line(s) above the noise that are not harmonics\""
        );
        let back: Warning = serde_json::from_str(&json).unwrap();
        assert_eq!(back, Warning::Recorded(w.to_string()));
    }

    #[test]
    fn long_frame_lists_are_cut_at_twenty() {
        let w = Warning::SamplesLeftOut {
            count: 30,
            frames: (0..30).collect(),
        };
        let s = w.to_string();
        assert!(s.starts_with("30 frame(s)") && s.contains("19]") && !s.contains("20]"));
    }

    /// Every variant (one of each) has its own text, not the debug form the
    /// stage functions fall back to: a variant routed to the wrong stage in
    /// `Display` fails here.
    #[test]
    fn every_variant_has_its_text() {
        use crate::error::FrameProblem;
        let all = vec![
            Warning::DuplicateFrameNumber {
                file: "a.png".into(),
                frame: 1,
            },
            Warning::UnnumberedFiles,
            Warning::NoFrameRate,
            Warning::TimestampsRepaired { count: 1 },
            Warning::FrameSkipped {
                frame: Some(1),
                file: None,
                reason: FrameProblem::Unreadable("x".into()),
            },
            Warning::DroppedFrames { count: 1 },
            Warning::IrregularTimestamps {
                repeated: 1,
                backwards: 0,
            },
            Warning::SamplesLeftOut {
                count: 1,
                frames: vec![1],
            },
            Warning::PointsBridged {
                bridged: 1,
                missing: 0,
                total: 2,
            },
            Warning::LinkLengthJumps {
                frames: 1,
                first_frame: 1,
            },
            Warning::UnpredictableMotion {
                frames: 1,
                first_frame: 1,
                max_miss_spacings: 1.0,
            },
            Warning::AmbiguousIdentities {
                count: 1,
                frames: vec![1],
            },
            Warning::PlaneCalibrationResidual {
                points: 4,
                rms_px: 1.0,
                max_px: 2.0,
            },
            Warning::GapArtifact {
                freq_hz: 1.0,
                amplitude: 0.1,
            },
            Warning::ResidualAboveNoise {
                channel: "q1".into(),
                residual_std: 2.0,
                noise_std: 1.0,
            },
            Warning::FewerModes { asked: 2, found: 1 },
            Warning::NonPositiveDamping {
                mode: 1,
                damping_ratio: -0.1,
            },
            Warning::LargeMotion {
                centre_shift_deg: 0.1,
            },
            Warning::PostureGiven {
                posture_deg: vec![1.0],
            },
            Warning::SimulationFailed {
                message: "x".into(),
            },
            Warning::TooFewSamplesToSimulate,
            Warning::InternalResonance {
                combination: "2 f1".into(),
                margin: 0.01,
            },
            Warning::ParametersNotDetermined {
                modes: 1,
                stiffness: vec![1],
                damping: vec![],
            },
            Warning::DampingPoorlyDetermined {
                joints: vec![1],
                relative_std: vec![0.08],
            },
            Warning::UpdateFailed {
                message: "x".into(),
            },
            Warning::ModeNotObservable {
                mode: 3,
                freq_hz: 40.0,
                rate_hz: 30.0,
                alias_masked: None,
            },
            Warning::ModeNotObservable {
                mode: 3,
                freq_hz: 40.0,
                rate_hz: 30.0,
                alias_masked: Some((10.0, "mode 2".into())),
            },
            Warning::ModeSeenThroughAlias {
                mode: 3,
                freq_hz: 23.0,
                rate_hz: 29.0,
                alias_hz: 6.0,
                implied_hz: 23.0,
                implied_std_hz: 0.01,
            },
            Warning::Recorded("x".into()),
        ];
        for w in &all {
            let text = w.to_string();
            assert!(
                !text.is_empty() && text != format!("{w:?}"),
                "{w:?}: {text}"
            );
        }
    }
}
