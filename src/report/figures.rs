//! The report's figures, computed from the measurement, its modal fit and
//! the model: the joint angles about the motion's centre, the model's
//! response from the measured state (simulated), the tip traces, the
//! spectra of the analysed segment, the frequency sweep through the
//! measured posture, and a debug-frame thumbnail.

use super::compare::PredictedMode;
use super::decimate::{
    min_max_columns, thin, thin_step, ColumnDecimator, PATH_POINTS, PLOT_COLUMNS,
};
use super::plots::Series;
use super::{Figures, SweepFigure};
use crate::kinematics::angles::JointAngles;
use crate::modal::spectrum::SpectrumAnalyzer;
use crate::modal::{resample, ModalResult};
use crate::model::arm::Arm;
use crate::model::inertia::joint_positions;
use crate::model::simulate::{simulate_each, tip_at, Simulation};
use crate::model::sweep::sweep;
use crate::warning::Warning;
use std::path::{Path, PathBuf};

/// Everything the figures are drawn from.
pub(crate) struct FigureInputs<'a> {
    pub(crate) arm: &'a Arm,
    pub(crate) angles: &'a JointAngles,
    pub(crate) modal: &'a ModalResult,
    /// The motion's centre (rad).
    pub(crate) centre_rad: &'a [f64],
    /// The rest posture (rad) and the centre's shift from it.
    pub(crate) rest_rad: &'a [f64],
    pub(crate) centre_shift_rad: &'a [f64],
    pub(crate) predicted: &'a [PredictedMode],
    /// Where the debug frames went (the thumbnail is the middle one).
    pub(crate) debug_frames: Option<&'a Path>,
}

/// 1 / the median positive sample interval.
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

fn joint_names(n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("q{j}")).collect()
}

/// The model's response from the measured state at the segment start,
/// about the motion's centre like the measurement (thesis Figs. 5.6-5.7),
/// and its tip trace.
fn simulated(
    inp: &FigureInputs,
    q_about_centre: &[Vec<f64>],
    rate: f64,
    fig: &mut Figures,
    warnings: &mut Vec<Warning>,
) {
    let n = inp.arm.dof();
    let t = &inp.angles.times_s;
    let seg = inp.modal.segment_s;
    let init: Option<Vec<(f64, f64)>> = q_about_centre
        .iter()
        .map(|q| local_state(t, q, seg[0], 5.5 / rate))
        .collect();
    let Some(init) = init else {
        warnings.push(Warning::TooFewSamplesToSimulate);
        return;
    };
    // the springs rest at the rest posture; the state is measured about
    // the motion's centre, which lies centre_shift from it
    let mut sim = Simulation::free(
        inp.rest_rad.to_vec(),
        init.iter()
            .zip(inp.centre_shift_rad)
            .map(|(s, d)| s.0 + d)
            .collect(),
        (seg[1] - seg[0]).max(1.0 / rate),
        rate,
    );
    sim.initial_rad_s = init.iter().map(|s| s.1).collect();
    sim.rtol = 1e-9;
    sim.atol = 1e-12;
    // each sample goes straight into its plot's decimation: the response
    // of a long record is never held whole
    let count = sim.sample_count();
    let (t0, t1) = (seg[0], (count - 1) as f64 / rate + seg[0]);
    let mut channels: Vec<ColumnDecimator> = (0..n)
        .map(|_| ColumnDecimator::new(count, t0, t1, PLOT_COLUMNS))
        .collect();
    let step = thin_step(count, PATH_POINTS);
    let mut tips = Vec::with_capacity(count.min(PATH_POINTS));
    let mut k = 0usize;
    let run = simulate_each(inp.arm, &sim, &mut |t, q, _| {
        for (j, c) in channels.iter_mut().enumerate() {
            c.push(t + seg[0], q[j] - inp.centre_shift_rad[j]);
        }
        if k % step == 0 {
            tips.push(tip_at(inp.arm, inp.rest_rad, q));
        }
        k += 1;
    });
    match run {
        Ok(()) => {
            fig.tip_simulated_m = tips;
            fig.simulated = joint_names(n)
                .into_iter()
                .zip(channels)
                .map(|(name, c)| Series {
                    name,
                    points: c.finish(),
                })
                .collect();
        }
        Err(e) => warnings.push(Warning::SimulationFailed {
            message: e.to_string(),
        }),
    }
}

/// Amplitude spectra of the segment, resampled to a uniform grid, up to 3x
/// the highest predicted frequency (thesis Figs. 5.8-5.11).
fn spectra(
    inp: &FigureInputs,
    q_about_centre: &[Vec<f64>],
    rate: f64,
) -> Vec<(String, Vec<(f64, f64)>)> {
    let t = &inp.angles.times_s;
    let seg = inp.modal.segment_s;
    let grid: Vec<f64> = {
        let k0 = (seg[0] * rate).ceil() as i64;
        let k1 = (seg[1] * rate).floor() as i64;
        (k0..=k1).map(|k| k as f64 / rate).collect()
    };
    if grid.len() <= 16 {
        return Vec::new();
    }
    let mut an = SpectrumAnalyzer::new(grid.len(), 8);
    let fmax = (inp.predicted.last().map_or(rate / 2.0, |p| p.frequency_hz) * 3.0).min(rate / 2.0);
    q_about_centre
        .iter()
        .enumerate()
        .map(|(j, q)| {
            let y = resample(t, q, &grid);
            let s = an.amplitude(&y, rate, true);
            let shown = s
                .freq_hz
                .iter()
                .zip(&s.amplitude)
                .filter(|(f, _)| **f <= fmax)
                .map(|(f, a)| (*f, *a));
            (format!("q{}", j + 1), min_max_columns(shown, PLOT_COLUMNS))
        })
        .collect()
}

/// Natural frequencies against the last joint's angle, the measured
/// posture marked (thesis Fig. 2.5).
fn sweep_figure(inp: &FigureInputs) -> Option<SweepFigure> {
    let n = inp.arm.dof();
    if n < 2 {
        return None;
    }
    let posture_deg: Vec<f64> = inp.centre_rad.iter().map(|v| v.to_degrees()).collect();
    let rows = sweep(inp.arm, &posture_deg, n - 1, 0.0, 180.0, 1.0).ok()?;
    Some(SweepFigure {
        joint: n,
        rows: rows
            .into_iter()
            .map(|r| (r.angle_deg, r.frequencies_hz))
            .collect(),
        measured_deg: posture_deg[n - 1],
    })
}

/// The middle debug frame of `dir`, as a PNG thumbnail.
fn thumbnail(dir: &Path) -> Option<Vec<u8>> {
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "png"))
                .collect()
        })
        .unwrap_or_default();
    pngs.sort();
    let img = image::open(pngs.get(pngs.len() / 2)?).ok()?;
    let thumb = img.thumbnail(480, 480);
    let mut bytes = Vec::new();
    thumb
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .ok()?;
    Some(bytes)
}

/// Every figure of the report. What cannot be drawn is left out, with a
/// warning where the reader should know (the model's response).
pub(crate) fn figures(inp: &FigureInputs, warnings: &mut Vec<Warning>) -> Figures {
    let n = inp.arm.dof();
    let t = &inp.angles.times_s;
    let seg = inp.modal.segment_s;
    let eq: Vec<f64> = inp.modal.offsets.iter().map(|o| o.value).collect();
    let q_about_centre: Vec<Vec<f64>> = inp
        .angles
        .q_rad
        .iter()
        .zip(&eq)
        .map(|(q, e)| q.iter().map(|v| v - e).collect())
        .collect();
    let rate = rate_of(t).unwrap_or(30.0);
    let mut fig = Figures {
        angles: joint_names(n)
            .into_iter()
            .zip(&q_about_centre)
            .map(|(name, q)| Series {
                name,
                points: min_max_columns(t.iter().copied().zip(q.iter().copied()), PLOT_COLUMNS),
            })
            .collect(),
        stabilization: Some(super::plots::stabilization_plot(inp.modal)),
        ..Figures::default()
    };
    simulated(inp, &q_about_centre, rate, &mut fig, warnings);
    // measured tip trace: forward kinematics of the measured angles (world
    // m), walked twice (its length, then every k-th point)
    let tip_measured = || {
        (0..t.len())
            .filter(|&k| t[k] >= seg[0] && t[k] <= seg[1])
            .filter_map(|k| {
                let p: Vec<f64> = (0..n).map(|j| inp.angles.angle_rad[j][k]).collect();
                p.iter()
                    .all(|v| v.is_finite())
                    .then(|| *joint_positions(inp.arm, &p).last().unwrap_or(&[0.0, 0.0]))
            })
    };
    fig.tip_measured_m = thin(tip_measured(), tip_measured().count(), PATH_POINTS);
    fig.spectra = spectra(inp, &q_about_centre, rate);
    fig.sweep = sweep_figure(inp);
    fig.thumbnail_png = inp.debug_frames.and_then(thumbnail);
    fig
}
