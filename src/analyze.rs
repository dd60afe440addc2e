//! `analyze`: one streaming pass from a recording to a report.
//!
//! decode -> detect -> track (streaming, bounded memory) -> joint angles ->
//! modal identification -> the model at the measured posture -> report.
//! The motion's centre is the constant term of the modal fit per joint (not
//! the plain mean of the record); the rest posture the vibration decays to,
//! where the model is linearised and its response simulated, is the centre
//! less the shift the velocity-squared terms give it at the measured
//! amplitudes ([`crate::model::equilibrium`]).

use crate::detect::Detector;
use crate::error::{Error, Result};
use crate::kinematics::angles::{
    angles_from_tracks, chain_px_from_tracks, link_length_check, write_angles_csv, JointAngles,
    PostureReport,
};
use crate::kinematics::calibration::{CameraModel, LensModel};
use crate::modal::records::{Channel, Record};
use crate::modal::spectrum::SpectrumAnalyzer;
use crate::modal::{identify, resample, ModalOptions, ModalResult};
use crate::model::equilibrium::{centre_offset_rad, decay_mean_square_factor, Oscillation};
use crate::model::inertia::joint_positions;
use crate::model::modes::modal_model;
use crate::model::simulate::{simulate, Simulation};
use crate::model::sweep::sweep;
use crate::pipeline::{run_detection, DebugFrames, FrameOutcome, PipelineOptions};
use crate::progress::Progress;
use crate::report::compare::{match_modes, MeasuredMode, PredictedMode};
use crate::report::{Channels, Figures, FrameStats, Report, SweepFigure};
use crate::rig::Rig;
use crate::source::{open, SourceOptions};
use crate::track::{write_tracks_csv, Tracker, TrackerConfig};
use std::path::{Path, PathBuf};

/// What to analyse and how.
#[derive(Debug, Clone, Default)]
pub struct AnalyzeOptions {
    pub input: PathBuf,
    pub rig: PathBuf,
    pub out_dir: PathBuf,
    /// Debug frames (every N-th) into this directory.
    pub debug_frames: Option<PathBuf>,
    pub debug_every: u64,
    /// Worker threads for decoding and detection (0: all cores).
    pub threads: usize,
    pub fps_override: Option<f64>,
    pub timestamps: Option<PathBuf>,
    /// Analysis window (default: the detected free decay to the end).
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
    /// Number of modes to identify (default: the arm's degrees of freedom).
    pub modes: Option<usize>,
    /// Predict at this posture instead of the measured one (degrees).
    pub posture_deg: Option<Vec<f64>>,
}

/// The outcome of one analysis: everything is already written to `out_dir`.
#[derive(Debug, Clone)]
pub struct AnalyzeOutcome {
    pub report: Report,
    pub report_html: PathBuf,
}

fn rate_of(times: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(1.0 / d[d.len() / 2])
}

/// Real shape from the modal stage's complex shape: the component along the
/// reference channel's phase, scaled to a largest magnitude of 1.
fn real_shape(shape: &[[f64; 2]]) -> Vec<f64> {
    let v: Vec<f64> = shape
        .iter()
        .map(|c| c[0].signum() * c[0].hypot(c[1]))
        .collect();
    normalise(v)
}

fn normalise(v: Vec<f64>) -> Vec<f64> {
    let big = v
        .iter()
        .copied()
        .fold(0.0_f64, |b, x| if x.abs() > b.abs() { x } else { b });
    if big == 0.0 || !big.is_finite() {
        return v;
    }
    v.into_iter().map(|x| x / big).collect()
}

/// Position and velocity at `t0` from a local quadratic least-squares fit of
/// the finite samples within `half_window_s`.
fn local_state(time_s: &[f64], y: &[f64], t0: f64, half_window_s: f64) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = time_s
        .iter()
        .zip(y)
        .filter(|(t, v)| (**t - t0).abs() <= half_window_s && v.is_finite())
        .map(|(t, v)| (t - t0, *v))
        .collect();
    if pts.len() < 4 {
        return None;
    }
    let x = nalgebra::DMatrix::from_fn(pts.len(), 3, |i, j| pts[i].0.powi(j as i32));
    let b = nalgebra::DVector::from_iterator(pts.len(), pts.iter().map(|p| p.1));
    let c = (x.transpose() * &x).lu().solve(&(x.transpose() * b))?;
    Some((c[0], c[1]))
}

struct Measured {
    angles: JointAngles,
    modal: ModalResult,
    /// Equilibrium posture (rad).
    posture_rad: Vec<f64>,
}

fn identify_angles(
    angles: &JointAngles,
    opts: &AnalyzeOptions,
    n_modes: usize,
    source: &Path,
    warnings: &mut Vec<String>,
) -> Result<Measured> {
    // samples whose time does not move forward cannot be placed in time:
    // leave them out of the fit and say which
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
        warnings.push(format!(
            "{} frame(s) whose time goes backwards or repeats were left out of the modal fit: frames {:?}",
            backwards.len(),
            &backwards[..backwards.len().min(20)]
        ));
    }
    let pick = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(x, _)| *x)
            .collect()
    };
    let interpolated: Vec<bool> = angles
        .interpolated
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(x, _)| *x)
        .collect();
    let record = Record {
        source: source.to_path_buf(),
        time_s: pick(&angles.times_s),
        channels: angles
            .q_rad
            .iter()
            .enumerate()
            .map(|(j, q)| Channel {
                name: format!("q{}_rad", j + 1),
                // bridged (interpolated) points are a guess, not a
                // measurement: the fit runs on the measured samples only
                values: pick(q)
                    .into_iter()
                    .enumerate()
                    .map(|(k, v)| {
                        if interpolated.get(k).copied().unwrap_or(false) {
                            f64::NAN
                        } else {
                            v
                        }
                    })
                    .collect(),
            })
            .collect(),
    };
    let modal = identify(
        &record,
        &ModalOptions {
            modes: Some(opts.modes.unwrap_or(n_modes)),
            from_s: opts.from_s,
            to_s: opts.to_s,
            ..ModalOptions::default()
        },
    )?;
    let posture_rad = angles
        .posture_deg
        .iter()
        .zip(&modal.offsets)
        .map(|(q, o)| q.to_radians() + if o.value.is_finite() { o.value } else { 0.0 })
        .collect();
    Ok(Measured {
        angles: angles.clone(),
        modal,
        posture_rad,
    })
}

/// Run the whole chain on one recording and write every output into
/// `opts.out_dir` (atomically; `report.json` last, so its presence means the
/// analysis is complete).
pub fn analyze(opts: &AnalyzeOptions, progress: &dyn Progress) -> Result<AnalyzeOutcome> {
    let rig = Rig::load(&opts.rig)?;
    let arm = rig.arm()?.clone();
    let n = arm.dof();
    let camera_section = rig.camera()?.clone();
    std::fs::create_dir_all(&opts.out_dir).map_err(|e| Error::io(&opts.out_dir, e))?;
    let mut warnings: Vec<String> = Vec::new();

    // ---- stream: decode -> detect -> track --------------------------------
    let mut source = open(
        &opts.input,
        &SourceOptions::for_rig(&rig, opts.fps_override, opts.timestamps.clone()),
    )?;
    let detector = Detector::from_rig(&rig)?;
    let mut tracker = Tracker::new(TrackerConfig::from_rig(&rig));
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    };
    let pipeline = PipelineOptions {
        threads,
        debug: opts.debug_frames.as_ref().map(|d| DebugFrames {
            dir: d.clone(),
            every: opts.debug_every.max(1),
        }),
    };
    let mut track_error: Option<Error> = None;
    let stats = run_detection(source.as_mut(), &detector, &pipeline, progress, &mut |o| {
        match o {
            FrameOutcome::Detected(d) => {
                if track_error.is_none() {
                    if let Err(e) = tracker.push(&d) {
                        track_error = Some(e);
                    }
                }
            }
            FrameOutcome::Skipped(s) => warnings.push(format!(
                "skipped {}{}: {}",
                s.frame.map_or("a frame".into(), |f| format!("frame {f}")),
                s.file
                    .as_ref()
                    .map_or(String::new(), |p| format!(" ({})", p.display())),
                s.reason
            )),
        }
        Ok(())
    })?;
    progress.finish();
    if let Some(e) = track_error {
        return Err(e);
    }
    warnings.extend(stats.notes.iter().cloned());
    let tracks = tracker.finish()?;
    if tracks.frame_count() < 8 {
        return Err(Error::input(
            &opts.input,
            format!(
                "only {} frames could be tracked: too short to analyse",
                tracks.frame_count()
            ),
        ));
    }
    let [measured_pts, bridged_pts, missing_pts] = tracks.flag_counts();
    if bridged_pts + missing_pts > 0 {
        warnings.push(format!(
            "{bridged_pts} target positions were bridged (interpolated or predicted) and {missing_pts} are missing, of {}",
            measured_pts + bridged_pts + missing_pts
        ));
    }

    // ---- kinematics ---------------------------------------------------------
    let lens = match &camera_section.distortion_file {
        Some(p) => Some(LensModel::load(rig.resolve(p))?),
        None => None,
    };
    let chain_px = chain_px_from_tracks(&tracks, lens.as_ref());
    let base_px = {
        let (mut sx, mut sy, mut c) = (0.0, 0.0, 0.0);
        for pts in &chain_px {
            if let Some(p) = pts.first().filter(|p| p[0].is_finite() && p[1].is_finite()) {
                sx += p[0];
                sy += p[1];
                c += 1.0;
            }
        }
        if c == 0.0 {
            return Err(Error::input(
                &opts.input,
                "the base pivot target was never found",
            ));
        }
        [sx / c, sy / c]
    };
    let camera = CameraModel::from_rig(&camera_section, base_px).ok_or_else(|| Error::Rig {
        path: rig.path.clone(),
        key: "camera.pixels_per_meter".into(),
        message: "analyze needs the image scale (pixels_per_meter, or scale_points_px + scale_distance_m)".into(),
    })?;
    write_tracks_csv(
        &opts.out_dir.join("tracks.csv"),
        &tracks,
        Some(&camera),
        lens.as_ref(),
    )?;
    let angles = angles_from_tracks(&tracks, &camera, lens.as_ref())?;
    if angles.q_rad.len() != n {
        return Err(Error::input(
            &opts.input,
            format!(
                "tracked {} joint angles, the rig's arm has {n} joints",
                angles.q_rad.len()
            ),
        ));
    }
    write_angles_csv(&opts.out_dir.join("angles.csv"), &angles)?;
    let lengths = link_length_check(&tracks.frames, &chain_px, 1.0);
    if !lengths.jump_frames.is_empty() {
        warnings.push(format!(
            "a link length jumps in {} frame(s) (first: frame {}): a bad centroid or a swap",
            lengths.jump_frames.len(),
            lengths.jump_frames[0]
        ));
    }

    // ---- modal identification ------------------------------------------------
    let timing = &stats.timing;
    if timing.dropped_frames > 0 {
        warnings.push(format!(
            "{} dropped frame(s) (gaps in the frame numbers); the fit uses the real sample times",
            timing.dropped_frames
        ));
    }
    if timing.duplicates > 0 || timing.non_monotonic > 0 {
        warnings.push(format!(
            "timestamps: {} repeated and {} going backwards",
            timing.duplicates, timing.non_monotonic
        ));
    }
    let measured = identify_angles(&angles, opts, n, &opts.input, &mut warnings)?;
    let modal_json = serde_json::to_string_pretty(&measured.modal)
        .map_err(|e| Error::invalid(format!("modes.json: {e}")))?;
    crate::io::write_atomic(
        &opts.out_dir.join("modes.json"),
        format!("{modal_json}\n").as_bytes(),
    )?;
    warnings.extend(measured.modal.warnings.iter().map(|w| w.to_string()));
    let mut posture_report = PostureReport::new(&angles, &lengths);
    posture_report.posture_deg = measured
        .posture_rad
        .iter()
        .map(|v| v.to_degrees())
        .collect();
    posture_report.write_json(&opts.out_dir.join("posture.json"))?;

    // ---- the rest posture ---------------------------------------------------------
    // the motion's centre is pushed off the rest posture by the velocity-
    // squared terms (model::equilibrium); the model is linearised at rest
    let seg = measured.modal.segment_s;
    let oscillations: Vec<Oscillation> = measured
        .modal
        .modes
        .iter()
        .map(|m| Oscillation {
            omega_rad_s: 2.0 * std::f64::consts::PI * m.frequency_hz,
            amplitude_rad: m.shape_complex().iter().map(|z| z * m.amplitude).collect(),
            mean_square_factor: decay_mean_square_factor(m.decay_per_s, seg[1] - seg[0]),
        })
        .collect();
    let centre_shift_rad: Vec<f64> = if measured.modal.channels.len() == n {
        centre_offset_rad(&arm, &measured.posture_rad, &oscillations)
            .into_iter()
            .map(|v| if v.is_finite() { v } else { 0.0 })
            .collect()
    } else {
        vec![0.0; n]
    };
    let rest_rad: Vec<f64> = measured
        .posture_rad
        .iter()
        .zip(&centre_shift_rad)
        .map(|(c, d)| c - d)
        .collect();
    let biggest_shift = centre_shift_rad.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if biggest_shift > 1e-3 {
        warnings.push(format!(
            "large motion: its centre lies {:.3} deg from the rest posture (corrected); at such amplitudes the frequencies themselves depend on the amplitude, which the linear model does not",
            biggest_shift.to_degrees()
        ));
    }

    // ---- the model at the measured posture -----------------------------------
    let predict_rad: Vec<f64> = match &opts.posture_deg {
        Some(p) if p.len() == n => {
            warnings.push(format!(
                "predicted at the given posture ({}) deg, not the measured one",
                p.iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            p.iter().map(|v| v.to_radians()).collect()
        }
        Some(p) => {
            return Err(Error::invalid(format!(
                "posture_deg has {} angles, the arm has {n} joints",
                p.len()
            )))
        }
        None => rest_rad.clone(),
    };
    let model = modal_model(&arm, &predict_rad)?;
    let predicted: Vec<PredictedMode> = model
        .modes
        .iter()
        .map(|m| PredictedMode {
            frequency_hz: m.natural_frequency_hz,
            damping_ratio: m.damping_ratio,
            shape: normalise(m.shape.clone()),
        })
        .collect();
    let measured_modes: Vec<MeasuredMode> = measured
        .modal
        .modes
        .iter()
        .map(|m| MeasuredMode {
            frequency_hz: m.frequency_hz,
            frequency_std_hz: m.frequency_std_hz,
            damping_ratio: m.damping_ratio,
            damping_ratio_std: m.damping_ratio_std,
            shape: real_shape(&m.shape),
        })
        .collect();
    let rows = match_modes(&measured_modes, &predicted);

    // ---- figures --------------------------------------------------------------
    let t = &angles.times_s;
    let eq: Vec<f64> = measured.modal.offsets.iter().map(|o| o.value).collect();
    let q_about_eq: Vec<Vec<f64>> = angles
        .q_rad
        .iter()
        .zip(&eq)
        .map(|(q, e)| q.iter().map(|v| v - e).collect())
        .collect();
    let rate = rate_of(t).unwrap_or(30.0);
    let mut fig = Figures {
        angles: Some(Channels {
            time_s: t.clone(),
            names: (1..=n).map(|j| format!("q{j}")).collect(),
            values: q_about_eq.clone(),
        }),
        ..Figures::default()
    };
    // the model's response from the measured state at the segment start
    let init: Option<Vec<(f64, f64)>> = q_about_eq
        .iter()
        .map(|q| local_state(t, q, seg[0], 5.5 / rate))
        .collect();
    match init {
        Some(init) => {
            // the springs rest at the rest posture; the state is measured
            // about the motion's centre, which lies centre_shift from it
            let mut sim = Simulation::free(
                rest_rad.clone(),
                init.iter()
                    .zip(&centre_shift_rad)
                    .map(|(s, d)| s.0 + d)
                    .collect(),
                (seg[1] - seg[0]).max(1.0 / rate),
                rate,
            );
            sim.initial_rad_s = init.iter().map(|s| s.1).collect();
            sim.rtol = 1e-9;
            sim.atol = 1e-12;
            match simulate(&arm, &sim) {
                Ok(r) => {
                    fig.tip_simulated_m = r.tip_m(&arm, &rest_rad).into_iter().collect();
                    // plotted about the motion's centre, like the measurement
                    fig.simulated = Some(Channels {
                        time_s: r.time_s.iter().map(|x| x + seg[0]).collect(),
                        names: (1..=n).map(|j| format!("q{j}")).collect(),
                        values: (0..n)
                            .map(|j| r.q_rad.iter().map(|q| q[j] - centre_shift_rad[j]).collect())
                            .collect(),
                    });
                }
                Err(e) => {
                    warnings.push(format!("the model's response could not be simulated: {e}"))
                }
            }
        }
        None => warnings
            .push("too few samples at the segment start to simulate the model's response".into()),
    }
    // measured tip trace: forward kinematics of the measured angles (world m)
    fig.tip_measured_m = (0..t.len())
        .filter(|&k| t[k] >= seg[0] && t[k] <= seg[1])
        .filter_map(|k| {
            let p: Vec<f64> = (0..n).map(|j| measured.angles.angle_rad[j][k]).collect();
            p.iter()
                .all(|v| v.is_finite())
                .then(|| *joint_positions(&arm, &p).last().unwrap_or(&[0.0, 0.0]))
        })
        .collect();
    // spectra of the segment, resampled to a uniform grid
    let grid: Vec<f64> = {
        let k0 = (seg[0] * rate).ceil() as i64;
        let k1 = (seg[1] * rate).floor() as i64;
        (k0..=k1).map(|k| k as f64 / rate).collect()
    };
    if grid.len() > 16 {
        let mut an = SpectrumAnalyzer::new(grid.len(), 8);
        for (j, q) in q_about_eq.iter().enumerate() {
            let y = resample(t, q, &grid);
            let s = an.amplitude(&y, rate, true);
            let fmax =
                (predicted.last().map_or(rate / 2.0, |p| p.frequency_hz) * 3.0).min(rate / 2.0);
            fig.spectra.push((
                format!("q{}", j + 1),
                s.freq_hz
                    .iter()
                    .zip(&s.amplitude)
                    .filter(|(f, _)| **f <= fmax)
                    .map(|(f, a)| (*f, *a))
                    .collect(),
            ));
        }
    }
    // frequencies against the last joint's angle, measured posture marked
    if n >= 2 {
        let posture_deg: Vec<f64> = measured
            .posture_rad
            .iter()
            .map(|v| v.to_degrees())
            .collect();
        if let Ok(rows) = sweep(&arm, &posture_deg, n - 1, 0.0, 180.0, 1.0) {
            fig.sweep = Some(SweepFigure {
                joint: n,
                rows: rows
                    .into_iter()
                    .map(|r| (r.angle_deg, r.frequencies_hz))
                    .collect(),
                measured_deg: posture_deg[n - 1],
            });
        }
    }
    if let Some(d) = &opts.debug_frames {
        let mut pngs: Vec<PathBuf> = std::fs::read_dir(d)
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "png"))
                    .collect()
            })
            .unwrap_or_default();
        pngs.sort();
        if let Some(p) = pngs.get(pngs.len() / 2) {
            if let Ok(img) = image::open(p) {
                let thumb = img.thumbnail(480, 480);
                let mut bytes = Vec::new();
                if thumb
                    .write_to(
                        &mut std::io::Cursor::new(&mut bytes),
                        image::ImageFormat::Png,
                    )
                    .is_ok()
                {
                    fig.thumbnail_png = Some(bytes);
                }
            }
        }
    }

    // ---- the report ---------------------------------------------------------------
    let report = Report {
        input: opts.input.display().to_string(),
        rig: opts.rig.display().to_string(),
        frames: FrameStats {
            read: stats.frames_read,
            skipped: stats.frames_skipped,
            dropped: timing.dropped_frames,
            fps_nominal: timing.nominal_fps,
            fps_measured: timing.measured_fps,
        },
        posture_deg: rest_rad.iter().map(|v| v.to_degrees()).collect(),
        motion_centre_deg: measured
            .posture_rad
            .iter()
            .map(|v| v.to_degrees())
            .collect(),
        modes: rows,
        warnings,
        link_length_spread_px: lengths.spread_px.clone(),
        thesis_fft_peak_hz: measured
            .modal
            .modes
            .iter()
            .map(|m| m.thesis_fft_peak_hz.unwrap_or(f64::NAN))
            .collect(),
        thesis_log_decrement_damping: measured
            .modal
            .modes
            .iter()
            .map(|m| m.thesis_damping_ratio.unwrap_or(f64::NAN))
            .collect(),
        method: measured.modal.method.clone(),
        segment_s: seg,
    };
    let md = crate::report::markdown::render(&report);
    crate::io::write_atomic(&opts.out_dir.join("report.md"), md.as_bytes())?;
    let html = crate::report::html::render(&report, &fig);
    let report_html = opts.out_dir.join("report.html");
    crate::io::write_atomic(&report_html, html.as_bytes())?;
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| Error::invalid(format!("report.json: {e}")))?;
    crate::io::write_atomic(
        &opts.out_dir.join(crate::batch::COMPLETE_MARKER),
        format!("{json}\n").as_bytes(),
    )?;
    Ok(AnalyzeOutcome {
        report,
        report_html,
    })
}
