//! Reports: measured vs predicted modes as JSON, Markdown and one
//! self-contained HTML page with inline SVG plots.

pub(crate) mod compare;
pub(crate) mod decimate;
pub(crate) mod figures;
pub(crate) mod html;
pub(crate) mod markdown;
pub(crate) mod plots;
pub mod table;
pub(crate) mod unobservable;

use compare::ModeComparison;
use serde::{Deserialize, Serialize};
pub(crate) use unobservable::{MeasuredAlias, UnobservableMode};

/// Frame accounting and timing of the recording.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStats {
    /// Frames the source handed out (decoded or not).
    pub(crate) read: u64,
    /// Frames not used (unreadable, wrong size, cut off).
    pub skipped: u64,
    /// Frames missing from the recording (gaps in the frame numbers or
    /// times).
    pub(crate) dropped: u64,
    /// The source's nominal rate (frames/s), when known.
    pub(crate) fps_nominal: Option<f64>,
    /// The rate the frames' own times give (frames/s).
    pub(crate) fps_measured: Option<f64>,
}

/// The report's machine-readable part (`report.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Report {
    /// The recording's path, as given.
    pub(crate) input: String,
    /// The rig file's path, as given.
    pub rig: String,
    /// Frame accounting and timing of the recording.
    pub frames: FrameStats,
    /// The rest posture Q0 (deg) the vibration decays to, where the model is
    /// evaluated: the motion's centre less its amplitude-squared shift.
    pub posture_deg: Vec<f64>,
    /// The centre the recorded motion oscillates about (deg).
    pub motion_centre_deg: Vec<f64>,
    /// Each measured mode beside the model mode it is matched to.
    pub modes: Vec<ModeComparison>,
    /// Model modes above the recording's Nyquist frequency.
    pub unobservable_modes: Vec<UnobservableMode>,
    /// Per angle channel: the modal fit's residual std over the noise std
    /// (1 when the fit explains the record to its noise).
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_vec_if_null")]
    pub residual_to_noise: Vec<f64>,
    /// The rig's joint stiffnesses and damping ratios fitted to the
    /// measured modes (None where no mode was compared).
    pub updated_model: Option<crate::model::update::UpdatedModel>,
    /// What the run found that the user should know (each serialises as
    /// its text).
    pub warnings: Vec<crate::warning::Warning>,
    /// Spread (standard deviation) of each link's measured length, pixels.
    pub link_length_spread_px: Vec<f64>,
    /// The thesis's own estimates beside modecap's, one row per measured
    /// mode, in the modal fit's order (by frequency).
    pub thesis: Vec<ThesisEstimate>,
    /// Modal identification method and analysed segment.
    pub method: String,
    /// The estimator used (free decay or output-only, never auto); it
    /// serialises as its `--method` name.
    pub(crate) estimator: crate::modal::Estimator,
    /// Why: "asked for" (`analyze --method`), or what the automatic choice
    /// saw in the record.
    pub(crate) estimator_reason: String,
    /// The analysed segment: its first and last time (s).
    pub segment_s: [f64; 2],
}

/// The thesis's own estimates of one measured mode (A3.6), made on the
/// mode's reference channel: the plain FFT peak and the logarithmic
/// decrement, beside modecap's fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThesisEstimate {
    /// modecap's natural frequency of the mode (Hz): which mode the row is.
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub measured_hz: f64,
    /// The plain FFT peak nearest the mode (Hz); NaN (null in JSON) where
    /// none was made.
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub fft_peak_hz: f64,
    /// The log-decrement damping ratio (thesis 4.4, its formula corrected);
    /// NaN (null in JSON) where none was made.
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub log_decrement_damping: f64,
}

/// Natural frequencies against one joint angle, with the measured angle.
#[derive(Debug, Clone, Default)]
pub(crate) struct SweepFigure {
    /// Joint number, from 1.
    pub(crate) joint: usize,
    /// (angle_deg, frequencies_hz)
    pub(crate) rows: Vec<(f64, Vec<f64>)>,
    /// The joint's measured angle (deg), marked on the sweep.
    pub(crate) measured_deg: f64,
}

/// Everything the HTML page draws besides the report itself. The series
/// are already made light for plotting (`decimate`): at most a few
/// thousand points each, whatever the record's length.
#[derive(Debug, Clone, Default)]
pub(crate) struct Figures {
    /// Measured joint angles q(t) about the motion's centre, one series a
    /// joint named q1, q2, ... (thesis Fig. 4.4).
    pub(crate) angles: Vec<plots::Series>,
    /// The model's response from the measured initial conditions, named
    /// like `angles` (Figs. 5.6-5.7); empty when not simulated.
    pub(crate) simulated: Vec<plots::Series>,
    /// Tip traces, measured and simulated, metres (Fig. 4.6).
    pub(crate) tip_measured_m: Vec<[f64; 2]>,
    /// The simulated tip trace (m, plane coordinates); empty when not
    /// simulated.
    pub(crate) tip_simulated_m: Vec<[f64; 2]>,
    /// Amplitude spectra per channel: (name, [(freq_hz, amplitude)]) (Figs. 5.8-5.11).
    pub(crate) spectra: Vec<(String, Vec<(f64, f64)>)>,
    /// Natural frequencies against one joint angle with the measured point (Fig. 2.5).
    pub(crate) sweep: Option<SweepFigure>,
    /// The modal fit's stabilization diagram ([`plots::stabilization_plot`]).
    pub(crate) stabilization: Option<plots::ScatterPlot>,
    /// A debug frame as PNG bytes.
    pub(crate) thumbnail_png: Option<Vec<u8>>,
}
