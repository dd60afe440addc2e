//! `analyze`: one recording to a report.
//!
//! [`measure`] (decode -> detect -> track -> camera -> joint angles) ->
//! [`identify`] (the modal fit of the angles) -> [`rest_posture`] ->
//! [`predict`] (the model at that posture) -> figures (`report::figures`)
//! -> write ([`crate::output`]).
//!
//! The motion's centre is the constant term of the modal fit per joint (not
//! the plain mean of the record); the rest posture the vibration decays to,
//! where the model is linearised and its response simulated, is the centre
//! less the shift the velocity-squared terms give it at the measured
//! amplitudes ([`crate::model::equilibrium`]).

pub mod error;
pub(crate) mod model_update;
pub mod posture;
pub mod predict;

use crate::camera::PlaneMap;
use crate::error::{Error, Result};
use crate::files::names::{ANGLES_CSV, POSTURE_JSON, TRACKS_CSV};
use crate::kinematics::angles::{JointAngles, LinkLengthCheck};
use crate::measure::{measure, MeasureOptions, Measurement};
use crate::modal::records::{Channel, Record};
use crate::modal::{Estimator, ModalOptions, ModalResult};
use crate::model::arm::Arm;
use crate::model::equilibrium::{centre_offset_rad, decay_mean_square_factor, Oscillation};
use crate::output::{angles, report as report_files, tracks};
use crate::pipeline::DebugFrames;
use crate::progress::Progress;
use crate::report::compare::rows_with_predicted_std;
use crate::report::figures::{figures, FigureInputs};
use crate::report::{FrameStats, Report};
use crate::rig::Rig;
use crate::warning::Warning;
pub use error::AnalyzeError;
use predict::{
    measured_modes, observable_count, predict_at_amplitude, predicted_std_hz, prediction_warnings,
    sample_rate_hz, unobservable, unobservable_aliases,
};
use std::path::{Path, PathBuf};

/// What to analyse and how.
#[derive(Debug, Clone, Default)]
pub struct AnalyzeOptions {
    /// The recording: a video file, an image directory or a glob.
    pub input: PathBuf,
    /// The rig file (TOML).
    pub rig: PathBuf,
    /// Where every output file is written (created if needed).
    pub out_dir: PathBuf,
    /// Debug frames (every N-th) into this directory.
    pub debug_frames: Option<PathBuf>,
    /// With `debug_frames`: write every N-th frame read (0 or 1: all).
    pub debug_every: u64,
    /// Worker threads for decoding and detection (0: all cores).
    pub threads: usize,
    /// Frame rate override (`--fps`): time = frame / fps.
    pub fps_override: Option<f64>,
    /// A `frame,time_s` CSV sidecar whose times win over the source's.
    pub timestamps: Option<PathBuf>,
    /// Analysis window (default: the detected free decay to the end).
    pub from_s: Option<f64>,
    /// End of the analysis window (s); default: the record's end.
    pub to_s: Option<f64>,
    /// Number of modes to identify (default: the model's modes below the
    /// Nyquist frequency at the measured posture; a mode above it cannot
    /// show in the record).
    pub modes: Option<usize>,
    /// Predict at this posture instead of the measured one (degrees).
    pub posture_deg: Option<Vec<f64>>,
    /// Write the rig with the updated joint parameters here (TOML).
    pub write_rig: Option<PathBuf>,
    /// How the modes are estimated (default: chosen from the record; the
    /// report's `estimator` and `estimator_reason` say which and why).
    pub estimator: Estimator,
}

/// The outcome of one analysis: everything is already written to `out_dir`.
#[derive(Debug, Clone)]
pub struct AnalyzeOutcome {
    /// The report, as written to `report.json`.
    pub report: Report,
    /// The path of the HTML report written.
    pub report_html: PathBuf,
}

/// The parts of a [`Measurement`] an analysis needs: an arm's chain seen
/// through a calibrated camera.
struct ArmMotion<'a> {
    camera: &'a PlaneMap,
    angles: &'a JointAngles,
    lengths: &'a LinkLengthCheck,
}

/// Check that the measurement can be analysed against an arm of `n` joints.
fn arm_motion<'a>(m: &'a Measurement, rig: &Rig, input: &Path, n: usize) -> Result<ArmMotion<'a>> {
    if m.tracks.frame_count() < 8 {
        return Err(Error::input(
            input,
            format!(
                "only {} frames could be tracked: too short to analyse",
                m.tracks.frame_count()
            ),
        ));
    }
    if m.arm.as_ref().is_some_and(|arm| arm.base_px.is_none()) {
        return Err(Error::input(input, "the base pivot target was never found"));
    }
    let camera = m.camera.as_ref().ok_or_else(|| Error::Rig {
        path: rig.path.clone(),
        key: "camera.pixels_per_meter".into(),
        message: "analyze needs the image scale (pixels_per_meter, or scale_points_px + scale_distance_m)".into(),
    })?;
    match &m.arm {
        Some(arm) if arm.angles.q_rad.len() == n => Ok(ArmMotion {
            camera,
            angles: &arm.angles,
            lengths: &arm.lengths,
        }),
        _ => Err(Error::input(
            input,
            format!(
                "tracked {} joint angles, the rig's arm has {n} joints",
                m.tracks.target_count().saturating_sub(1)
            ),
        )),
    }
}

/// The modal identification of the measured joint angles.
pub struct Identified {
    /// The modal fit of the angles.
    pub modal: ModalResult,
    /// The aliases handed to the modal stage as expected lines: (zero-based
    /// model mode above the Nyquist frequency, its alias in Hz).
    pub aliases: Vec<(usize, f64)>,
    /// The motion's centre (rad): the measured posture plus the fit's
    /// constant term per joint.
    pub centre_rad: Vec<f64>,
}

/// Identify the modes of the joint angles (all joints jointly), with the
/// aliases of the model's modes above the Nyquist frequency (`aliases`:
/// (zero-based model mode, alias in Hz)) as expected lines
/// ([`ModalOptions::expected_hz`]). Samples whose time does not move
/// forward cannot be placed in time and are left out (with a warning);
/// bridged (interpolated) points are a guess, not a measurement, and are
/// left out of the fit.
pub fn identify(
    angles: &JointAngles,
    opts: &AnalyzeOptions,
    n_modes: usize,
    aliases: &[(usize, f64)],
    warnings: &mut Vec<Warning>,
) -> Result<Identified> {
    let mut keep = vec![true; angles.times_s.len()];
    let mut last = f64::NEG_INFINITY;
    let mut backwards = Vec::new();
    for (k, &t) in angles.times_s.iter().enumerate() {
        if t.is_finite() && t > last {
            last = t;
        } else {
            keep[k] = false;
            backwards.push(angles.frames.get(k).copied().unwrap_or(k as u64));
        }
    }
    if !backwards.is_empty() {
        warnings.push(Warning::SamplesLeftOut {
            count: backwards.len(),
            frames: backwards,
        });
    }
    let kept = |k: &usize| keep[*k];
    let idx: Vec<usize> = (0..angles.times_s.len()).filter(kept).collect();
    let record = Record {
        source: opts.input.clone(),
        time_s: idx.iter().map(|&k| angles.times_s[k]).collect(),
        channels: angles
            .q_rad
            .iter()
            .enumerate()
            .map(|(j, q)| Channel {
                name: format!("q{}_rad", j + 1),
                values: idx
                    .iter()
                    .map(|&k| {
                        if angles.interpolated.get(k).copied().unwrap_or(false) {
                            f64::NAN
                        } else {
                            q[k]
                        }
                    })
                    .collect(),
            })
            .collect(),
    };
    let modal = crate::modal::identify(
        &record,
        &ModalOptions {
            modes: Some(opts.modes.unwrap_or(n_modes)),
            from_s: opts.from_s,
            to_s: opts.to_s,
            estimator: opts.estimator,
            expected_hz: aliases.iter().map(|a| a.1).collect(),
            ..ModalOptions::default()
        },
    )?;
    let centre_rad = angles
        .posture_deg
        .iter()
        .zip(&modal.offsets)
        .map(|(q, o)| q.to_radians() + if o.value.is_finite() { o.value } else { 0.0 })
        .collect();
    Ok(Identified {
        modal,
        aliases: aliases.to_vec(),
        centre_rad,
    })
}

/// The rest posture and the centre's shift from it.
pub struct RestPosture {
    /// Q0 (rad): where the springs rest and the model is linearised.
    pub rest_rad: Vec<f64>,
    /// Motion centre - rest posture (rad), per joint.
    pub centre_shift_rad: Vec<f64>,
}

/// The rest posture: the motion's centre less the shift the
/// velocity-squared terms give it at the measured modal amplitudes.
pub fn rest_posture(arm: &Arm, id: &Identified, warnings: &mut Vec<Warning>) -> RestPosture {
    let n = arm.dof();
    let seg = id.modal.segment_s;
    let oscillations: Vec<Oscillation> = id
        .modal
        .modes
        .iter()
        .map(|m| Oscillation {
            omega_rad_s: 2.0 * std::f64::consts::PI * m.frequency_hz,
            amplitude_rad: m.shape_complex().iter().map(|z| z * m.amplitude).collect(),
            mean_square_factor: decay_mean_square_factor(m.decay_per_s, seg[1] - seg[0]),
        })
        .collect();
    let centre_shift_rad: Vec<f64> = if id.modal.channels.len() == n {
        centre_offset_rad(arm, &id.centre_rad, &oscillations)
            .into_iter()
            .map(|v| if v.is_finite() { v } else { 0.0 })
            .collect()
    } else {
        vec![0.0; n]
    };
    let rest_rad: Vec<f64> = id
        .centre_rad
        .iter()
        .zip(&centre_shift_rad)
        .map(|(c, d)| c - d)
        .collect();
    let biggest_shift = centre_shift_rad.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if biggest_shift > 1e-3 {
        warnings.push(Warning::LargeMotion {
            centre_shift_deg: biggest_shift.to_degrees(),
        });
    }
    RestPosture {
        rest_rad,
        centre_shift_rad,
    }
}

/// The posture to predict at: the one given (`--posture-deg`, with a
/// warning), else the rest posture.
fn prediction_posture(
    opts: &AnalyzeOptions,
    rest: &RestPosture,
    n: usize,
    warnings: &mut Vec<Warning>,
) -> Result<Vec<f64>> {
    match &opts.posture_deg {
        Some(p) if p.len() == n => {
            warnings.push(Warning::PostureGiven {
                posture_deg: p.clone(),
            });
            Ok(p.iter().map(|v| v.to_radians()).collect())
        }
        Some(p) => Err(AnalyzeError::PostureLength {
            given: p.len(),
            joints: n,
        }
        .into()),
        None => Ok(rest.rest_rad.clone()),
    }
}

/// `--write-rig`: the rig with the joint parameters fitted to the measured
/// modes (those the modes do not determine keep the rig's values).
fn write_updated_rig(
    path: &Path,
    opts: &AnalyzeOptions,
    arm: &Arm,
    updated: Option<&crate::model::update::UpdatedModel>,
) -> Result<()> {
    let u = updated.ok_or_else(|| AnalyzeError::NothingToUpdate {
        path: path.to_path_buf(),
    })?;
    let held: Vec<String> = (0..arm.dof())
        .flat_map(|i| {
            let k = (!u.stiffness_determined.get(i).copied().unwrap_or(false))
                .then(|| format!("joint {} stiffness", i + 1));
            let z = (!u.damping_determined.get(i).copied().unwrap_or(false))
                .then(|| format!("joint {} damping ratio", i + 1));
            [k, z].into_iter().flatten()
        })
        .collect();
    let note = format!(
        "joint stiffnesses and damping ratios updated by modecap analyze to the modes measured in {}\nfrom the rig {}{}",
        opts.input.display(),
        opts.rig.display(),
        if held.is_empty() {
            String::new()
        } else {
            format!(
                "\nnot determined by the measured modes, kept at the rig's values: {}",
                held.join(", ")
            )
        }
    );
    crate::output::rig::write_rig(path, &opts.rig, &u.apply(arm), &note)
}

/// Measure the recording (`opts`' input, threads, timing and debug frames).
fn measure_recording(
    opts: &AnalyzeOptions,
    rig: &Rig,
    progress: &dyn Progress,
) -> Result<Measurement> {
    measure(
        rig,
        &MeasureOptions {
            input: opts.input.clone(),
            threads: opts.threads,
            fps_override: opts.fps_override,
            timestamps: opts.timestamps.clone(),
            debug_frames: opts.debug_frames.as_ref().map(|d| DebugFrames {
                dir: d.clone(),
                every: opts.debug_every.max(1),
            }),
            ..MeasureOptions::default()
        },
        progress,
    )
}

/// How many modes to identify in the angles (those the model says the
/// frame rate can see, at least one) and the model's modes above the
/// Nyquist frequency, to be looked for at their aliases.
fn modes_to_look_for(arm: &Arm, angles: &JointAngles) -> (usize, Vec<(usize, f64)>) {
    let measured_rad: Vec<f64> = angles.posture_deg.iter().map(|v| v.to_radians()).collect();
    let rate_hz = sample_rate_hz(&angles.times_s);
    let n_modes = rate_hz
        .and_then(|rate_hz| observable_count(arm, &measured_rad, rate_hz).ok())
        .map_or(arm.dof(), |k| k.max(1));
    let aliases = rate_hz
        .and_then(|rate_hz| unobservable_aliases(arm, &measured_rad, rate_hz).ok())
        .unwrap_or_default();
    (n_modes, aliases)
}

/// The measured posture's covariance (rad^2) from the modal offsets' std
/// and the targets' mean positions; none where `--posture-deg` gave the
/// posture (taken as exact).
fn posture_uncertainty(
    opts: &AnalyzeOptions,
    id: &Identified,
    m: &Measurement,
    camera: &PlaneMap,
) -> Option<nalgebra::DMatrix<f64>> {
    if opts.posture_deg.is_some() {
        return None;
    }
    let std: Vec<f64> = id.modal.offsets.iter().map(|o| o.std).collect();
    let points = posture::mean_positions_px(&m.tracks, m.lens.as_ref());
    posture::posture_covariance(&std, &points, camera, posture::CENTROID_BIAS_PX)
}

/// What the report is assembled from, besides the options.
struct ReportParts<'a> {
    stats: &'a crate::pipeline::RunStats,
    lengths: &'a LinkLengthCheck,
    rest: &'a RestPosture,
    id: &'a Identified,
    rows: Vec<crate::report::compare::ModeComparison>,
    unobservable_modes: Vec<crate::report::UnobservableMode>,
    updated_model: Option<crate::model::update::UpdatedModel>,
    warnings: Vec<Warning>,
}

/// The report, assembled in one place from its parts.
fn assemble_report(opts: &AnalyzeOptions, p: ReportParts<'_>) -> Report {
    let modal = &p.id.modal;
    let deg = |v: &[f64]| v.iter().map(|v| v.to_degrees()).collect();
    Report {
        input: opts.input.display().to_string(),
        rig: opts.rig.display().to_string(),
        frames: FrameStats {
            read: p.stats.frames_read,
            skipped: p.stats.frames_skipped,
            dropped: p.stats.timing.dropped_frames,
            fps_nominal: p.stats.timing.nominal_fps,
            fps_measured: p.stats.timing.measured_fps,
        },
        posture_deg: deg(&p.rest.rest_rad),
        motion_centre_deg: deg(&p.id.centre_rad),
        modes: p.rows,
        unobservable_modes: p.unobservable_modes,
        residual_to_noise: modal.residual_to_noise.clone(),
        updated_model: p.updated_model,
        warnings: p.warnings,
        link_length_spread_px: p.lengths.spread_px.clone(),
        thesis_fft_peak_hz: modal
            .modes
            .iter()
            .map(|m| m.thesis_fft_peak_hz.unwrap_or(f64::NAN))
            .collect(),
        thesis_log_decrement_damping: modal
            .modes
            .iter()
            .map(|m| m.thesis_damping_ratio.unwrap_or(f64::NAN))
            .collect(),
        method: modal.method.clone(),
        estimator: modal.estimator,
        estimator_reason: modal.estimator_reason.clone(),
        segment_s: modal.segment_s,
    }
}

/// The measurement's files in `out`: `tracks.csv` (with the targets' world
/// positions through the camera and the lens) and `angles.csv`.
fn write_measurement(out: &Path, m: &Measurement, motion: &ArmMotion) -> Result<()> {
    tracks::write_tracks(
        &out.join(TRACKS_CSV),
        &m.tracks,
        Some(motion.camera),
        m.lens.as_ref(),
    )?;
    angles::write_angles(&out.join(ANGLES_CSV), motion.angles)
}

/// `posture.json` in `out`: the posture measured, the motion's centre
/// `centre_rad` (the modal fit's constant terms), in degrees.
fn write_centre_posture(out: &Path, motion: &ArmMotion, centre_rad: &[f64]) -> Result<()> {
    let mut posture = angles::PostureReport::new(motion.angles, motion.lengths);
    posture.posture_deg = centre_rad.iter().map(|v| v.to_degrees()).collect();
    angles::write_posture(&out.join(POSTURE_JSON), &posture)
}

/// Run the whole chain on one recording and write every output into
/// `opts.out_dir` (atomically; `report.json` last, so its presence means the
/// analysis is complete).
pub fn analyze(opts: &AnalyzeOptions, progress: &dyn Progress) -> Result<AnalyzeOutcome> {
    let rig = Rig::load(&opts.rig)?;
    let arm = rig.arm()?.clone();
    let n = arm.dof();
    rig.camera()?;
    std::fs::create_dir_all(&opts.out_dir).map_err(|e| Error::io(&opts.out_dir, e))?;
    let m = measure_recording(opts, &rig, progress)?;
    let motion = arm_motion(&m, &rig, &opts.input, n)?;
    let out = &opts.out_dir;
    write_measurement(out, &m, &motion)?;

    let mut warnings = m.warnings.clone();
    let (n_modes, aliases) = modes_to_look_for(&arm, motion.angles);
    let id = identify(motion.angles, opts, n_modes, &aliases, &mut warnings)?;
    report_files::write_modes(out, &id.modal)?;
    warnings.extend(id.modal.warnings.iter().cloned());
    write_centre_posture(out, &motion, &id.centre_rad)?;

    let rest = rest_posture(&arm, &id, &mut warnings);
    let posture_rad = prediction_posture(opts, &rest, n, &mut warnings)?;
    let rate_hz = id.modal.rate_hz;
    let prediction = predict_at_amplitude(&arm, &posture_rad, &id.modal, rate_hz)?;
    let unobservable_modes = unobservable(&prediction, rate_hz, Some((&id.aliases, &id.modal)));
    warnings.extend(prediction_warnings(&prediction, &unobservable_modes));
    let predicted = &prediction.modes;
    let posture_cov = posture_uncertainty(opts, &id, &m, motion.camera);
    // the prediction's spread from the measured posture's error
    let predicted_std = posture_cov
        .as_ref()
        .and_then(|c| predicted_std_hz(&arm, &posture_rad, &id.modal, rate_hz, c).ok());
    let rows = rows_with_predicted_std(
        &measured_modes(&id.modal),
        predicted,
        &prediction.pairs,
        predicted_std.as_deref(),
    );
    let updated_model = model_update::updated_model(
        &arm,
        &posture_rad,
        posture_cov.as_ref(),
        &id.modal,
        &prediction,
        &unobservable_modes,
        &mut warnings,
    );
    let fig = figures(
        &FigureInputs {
            arm: &arm,
            angles: motion.angles,
            modal: &id.modal,
            centre_rad: &id.centre_rad,
            rest_rad: &rest.rest_rad,
            centre_shift_rad: &rest.centre_shift_rad,
            predicted,
            debug_frames: opts.debug_frames.as_deref(),
        },
        &mut warnings,
    );
    let report = assemble_report(
        opts,
        ReportParts {
            stats: &m.stats,
            lengths: motion.lengths,
            rest: &rest,
            id: &id,
            rows,
            unobservable_modes,
            updated_model,
            warnings,
        },
    );
    let report_html = report_files::write_report(out, &report, &fig)?;
    if let Some(path) = &opts.write_rig {
        write_updated_rig(path, opts, &arm, report.updated_model.as_ref())?;
    }
    Ok(AnalyzeOutcome {
        report,
        report_html,
    })
}
