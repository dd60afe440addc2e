//! Nonlinear response about a posture:
//! M(Q+q) q'' + c(Q+q, q') + C q' + K q = tau(t),
//! with C = diag(2 xi_i sqrt(M_ii(Q) k_i)) held at the posture, integrated by
//! the adaptive 8th-order Dormand-Prince method of `ode_solvers` with dense
//! output at exactly k / rate.

use super::arm::Arm;
use super::coriolis::christoffel_from_derivatives;
use super::error::ModelError;
use super::inertia::{joint_positions, kinetic_energy, mass_matrix, mass_matrix_derivatives};
use super::modes::{damping_matrix, stiffness_matrix};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use ode_solvers::dop_shared::SolverResult;
use ode_solvers::{Dop853, OutputType, System};

/// A sinusoidal joint torque tau_j = A sin(2 pi f t) for 0 <= t < duration,
/// then zero (free decay), as the yoke excitation of thesis 5.2.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Torque {
    /// Zero-based joint index.
    pub joint: usize,
    /// A, N m.
    pub amplitude_nm: f64,
    /// f, Hz.
    pub frequency_hz: f64,
    /// How long the torque acts (s) from t = 0.
    pub duration_s: f64,
}

/// A random joint torque for the whole simulation (an arm driven by its
/// motors or shaken by hand, for output-only identification): Gaussian
/// white control points `1 / knot_rate_hz` apart joined by a uniform cubic
/// B-spline, so the torque is twice continuously differentiable (the
/// integrator steps through it at its usual accuracy) and band-limited: its
/// spectrum is flat to about 0.2 `knot_rate_hz` and falls as sinc^8 above.
/// `rms_nm` is its RMS over time; the same `seed` gives the same torque.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RandomTorque {
    /// Zero-based joint index.
    pub joint: usize,
    /// RMS over time, N m.
    pub rms_nm: f64,
    /// Control points per second; the spectrum is flat to about 0.2 of it.
    pub knot_rate_hz: f64,
    /// Seed of the control points' generator.
    pub seed: u64,
}

/// Mean over a knot interval of the squared cubic B-spline weights
/// (the integral of B3^2): the control points' variance per unit torque
/// variance.
const BSPLINE_MEAN_SQUARE: f64 = 151.0 / 315.0;

impl RandomTorque {
    /// Control points for `0 <= t <= duration_s` (and the spline's support
    /// past both ends).
    fn knots(&self, duration_s: f64) -> Vec<f64> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        let scale = self.rms_nm / BSPLINE_MEAN_SQUARE.sqrt();
        let n = (duration_s * self.knot_rate_hz).ceil() as usize + 4;
        (0..n)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut rng);
                scale * z
            })
            .collect()
    }

    /// The torque at `t` from the control points `knots`.
    fn at(&self, knots: &[f64], t: f64) -> f64 {
        let u = (t * self.knot_rate_hz).max(0.0);
        let i = (u.floor() as usize).min(knots.len().saturating_sub(4));
        let s = (u - i as f64).clamp(0.0, 1.0);
        let c = |k: usize| knots.get(i + k).copied().unwrap_or(0.0);
        let s2 = s * s;
        let s3 = s2 * s;
        ((1.0 - s).powi(3) * c(0)
            + (3.0 * s3 - 6.0 * s2 + 4.0) * c(1)
            + (-3.0 * s3 + 3.0 * s2 + 3.0 * s + 1.0) * c(2)
            + s3 * c(3))
            / 6.0
    }

    /// The torque sampled at `time_s` (for tests and plots).
    #[cfg(test)]
    pub(crate) fn sample(&self, duration_s: f64, time_s: &[f64]) -> Vec<f64> {
        let k = self.knots(duration_s);
        time_s.iter().map(|&t| self.at(&k, t)).collect()
    }
}

/// What to simulate.
///
/// It serialises as the motion it describes (the twin's `truth.json`):
/// posture, initial state, torques (`random_torque` only when there is
/// one) and duration; the output rate and the tolerances are how it is
/// computed, not what, and are left out.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Simulation {
    /// Posture Q (rad), the springs' rest configuration.
    pub posture_rad: Vec<f64>,
    /// q(0) (rad).
    pub initial_rad: Vec<f64>,
    /// q'(0) (rad/s).
    pub initial_rad_s: Vec<f64>,
    /// A sinusoidal torque at the start; `None`: none.
    pub torque: Option<Torque>,
    /// A random torque over the whole simulation (added to `torque`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_torque: Option<RandomTorque>,
    /// Simulated time (s) from t = 0.
    pub duration_s: f64,
    /// Output samples at t = k / rate_hz, k = 0 .. floor(duration * rate).
    #[serde(skip)]
    pub(crate) rate_hz: f64,
    /// Integrator tolerances (relative, absolute).
    #[serde(skip)]
    pub rtol: f64,
    /// Absolute tolerance (rad, rad/s).
    #[serde(skip)]
    pub atol: f64,
}

impl Simulation {
    /// Free decay from initial angles, with tolerances for 1e-8 rad accuracy.
    pub fn free(
        posture_rad: Vec<f64>,
        initial_rad: Vec<f64>,
        duration_s: f64,
        rate_hz: f64,
    ) -> Self {
        let n = posture_rad.len();
        Simulation {
            posture_rad,
            initial_rad,
            initial_rad_s: vec![0.0; n],
            torque: None,
            random_torque: None,
            duration_s,
            rate_hz,
            rtol: 1e-11,
            atol: 1e-13,
        }
    }

    /// The number of output samples: k = 0 .. floor(duration * rate).
    pub(crate) fn sample_count(&self) -> usize {
        ((self.duration_s * self.rate_hz + 1e-9).floor() as usize).saturating_add(1)
    }
}

/// The tip position (m) at angles `q` about `posture_rad`, in the world
/// frame with the base pivot at the origin.
pub(crate) fn tip_at(arm: &Arm, posture_rad: &[f64], q: &[f64]) -> [f64; 2] {
    let p: Vec<f64> = posture_rad.iter().zip(q).map(|(a, b)| a + b).collect();
    *joint_positions(arm, &p).last().unwrap_or(&[0.0, 0.0])
}

/// Sampled response.
#[derive(Debug, Clone)]
pub struct Response {
    /// Sample times (s): k / rate_hz.
    pub time_s: Vec<f64>,
    /// q(t), one row per sample.
    pub q_rad: Vec<Vec<f64>>,
    /// q'(t), one row per sample.
    pub qd_rad_s: Vec<Vec<f64>>,
}

impl Response {
    /// Tip position (m) of every sample, in the world frame with the base pivot at the origin.
    pub fn tip_m(&self, arm: &Arm, posture_rad: &[f64]) -> Vec<[f64; 2]> {
        self.q_rad
            .iter()
            .map(|q| tip_at(arm, posture_rad, q))
            .collect()
    }
}

struct Dynamics<'a> {
    arm: &'a Arm,
    posture: &'a [f64],
    k: DMatrix<f64>,
    c: DMatrix<f64>,
    torque: Option<Torque>,
    /// The random torque and its control points.
    random: Option<(RandomTorque, &'a [f64])>,
}

impl Dynamics<'_> {
    fn accel(&self, t: f64, q: &[f64], qd: &[f64]) -> Option<DVector<f64>> {
        let n = q.len();
        let p: Vec<f64> = self.posture.iter().zip(q).map(|(a, b)| a + b).collect();
        let m = mass_matrix(self.arm, &p);
        let g = christoffel_from_derivatives(&mass_matrix_derivatives(self.arm, &p));
        let v = DVector::from_column_slice(qd);
        let qv = DVector::from_column_slice(q);
        let mut rhs = -(&self.k * &qv) - (&self.c * &v);
        for (kk, gk) in g.iter().enumerate() {
            rhs[kk] -= (v.transpose() * gk * &v)[(0, 0)];
        }
        if let Some(tq) = self.torque {
            // whether the excitation is on is decided per integration segment
            // (never by comparing t with the switch time inside a step)
            if tq.joint < n {
                rhs[tq.joint] +=
                    tq.amplitude_nm * (std::f64::consts::TAU * tq.frequency_hz * t).sin();
            }
        }
        if let Some((rt, knots)) = self.random {
            if rt.joint < n {
                rhs[rt.joint] += rt.at(knots, t);
            }
        }
        m.cholesky().map(|ch| ch.solve(&rhs))
    }
}

/// The state is (q, q', t): time rides along as a state variable, so the
/// system is autonomous. ode_solvers 0.6.2's DOP853 tableau has c12 = 0
/// instead of 1, which evaluates the twelfth stage of a time-dependent
/// system at the wrong time (its error estimate then never settles and the
/// step size collapses); carrying t in the state sidesteps that.
impl System<f64, DVector<f64>> for Dynamics<'_> {
    fn system(&self, _t: f64, y: &DVector<f64>, dy: &mut DVector<f64>) {
        let n = (y.len() - 1) / 2;
        let s = y.as_slice();
        let (q, qd, t) = (&s[..n], &s[n..2 * n], s[2 * n]);
        match self.accel(t, q, qd) {
            Some(a) => {
                for i in 0..n {
                    dy[i] = qd[i];
                    dy[n + i] = a[i];
                }
                dy[2 * n] = 1.0;
            }
            None => dy.fill(f64::NAN),
        }
    }

    /// Stop the integration (after this step) once the call is cancelled.
    fn solout(&mut self, _t: f64, _y: &DVector<f64>, _dy: &DVector<f64>) -> bool {
        crate::progress::cancel_requested()
    }
}

/// Integrate from `t0` to `t1`; with `dense`, return the samples at
/// t0, t0 + dt, ... <= t1 (t0 must be a sample time); otherwise only the end state.
#[allow(clippy::too_many_arguments)]
fn integrate(
    dynamics: &Dynamics,
    forced: bool,
    t0: f64,
    t1: f64,
    y0: DVector<f64>,
    dt: Option<f64>,
    rtol: f64,
    atol: f64,
) -> Result<Run> {
    if t1 <= t0 {
        return Ok(Run::new(vec![t0], vec![y0]));
    }
    let out = if dt.is_some() {
        OutputType::Dense
    } else {
        OutputType::Sparse
    };
    let mut stepper = Dop853::from_param(
        Dynamics {
            arm: dynamics.arm,
            posture: dynamics.posture,
            k: dynamics.k.clone(),
            c: dynamics.c.clone(),
            torque: if forced { dynamics.torque } else { None },
            random: dynamics.random,
        },
        t0,
        t1,
        dt.unwrap_or(t1 - t0),
        y0,
        rtol,
        atol,
        0.9,
        0.0,
        0.333,
        6.0,
        t1 - t0,
        0.0,
        50_000_000,
        // the arm is not stiff; DOP853's stiffness test gives false alarms
        // while the state grows from rest under a torque
        u32::MAX,
        out,
    );
    stepper
        .integrate()
        .map_err(|e| ModelError::Integrator(format!("{e:?}")))?;
    if crate::progress::cancel_requested() {
        return Err(Error::Cancelled);
    }
    // the stepper's own result vectors, moved out (not copied)
    let run = Run::from(stepper);
    if run.get().1.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
        return Err(ModelError::Diverged.into());
    }
    Ok(run)
}

/// Refuse a simulation that cannot run: lengths, finiteness, rates, torque.
fn validate(arm: &Arm, sim: &Simulation) -> Result<()> {
    let n = arm.dof();
    for (name, v) in [
        ("posture", &sim.posture_rad),
        ("initial angles", &sim.initial_rad),
        ("initial velocities", &sim.initial_rad_s),
    ] {
        if v.len() != n {
            return Err(ModelError::JointValues {
                what: name,
                given: v.len(),
                joints: n,
            }
            .into());
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(ModelError::NotFinite { what: name }.into());
        }
    }
    if !(sim.duration_s.is_finite() && sim.duration_s > 0.0) {
        return Err(ModelError::Duration {
            duration_s: sim.duration_s,
        }
        .into());
    }
    if !(sim.rate_hz.is_finite() && sim.rate_hz > 0.0) {
        return Err(ModelError::Rate {
            rate_hz: sim.rate_hz,
        }
        .into());
    }
    if let Some(t) = sim.torque {
        if t.joint >= n {
            return Err(ModelError::NoSuchJoint {
                what: "torque joint",
                joint: t.joint + 1,
                joints: n,
            }
            .into());
        }
        if !(t.amplitude_nm.is_finite() && t.frequency_hz.is_finite() && t.duration_s.is_finite())
            || t.duration_s < 0.0
        {
            return Err(ModelError::Torque.into());
        }
    }
    if let Some(t) = sim.random_torque {
        if t.joint >= n {
            return Err(ModelError::NoSuchJoint {
                what: "random torque joint",
                joint: t.joint + 1,
                joints: n,
            }
            .into());
        }
        if !(t.rms_nm.is_finite()
            && t.rms_nm >= 0.0
            && t.knot_rate_hz.is_finite()
            && t.knot_rate_hz > 0.0)
        {
            return Err(ModelError::RandomTorque.into());
        }
    }
    Ok(())
}

/// One integrator run: its output times and states.
type Run = SolverResult<f64, DVector<f64>>;

/// Integrate from `y0` and hand the states at every sample time (and a few
/// past the end) with their times to `emit`, in time order, one run at a
/// time (a run's states are not copied). ode_solvers' dense output is
/// accurate inside a step but not at the final point of a run (it
/// re-interpolates x_end), so every dense run goes half a sample past its
/// last sample, and states handed from one segment to the next come from
/// sparse runs that end exactly there.
fn integrate_samples(
    dynamics: &Dynamics,
    sim: &Simulation,
    y0: DVector<f64>,
    dt: f64,
    t_end: f64,
    emit: &mut dyn FnMut(f64, &DVector<f64>),
) -> Result<()> {
    let last_state = |r: Run| {
        r.get()
            .1
            .last()
            .cloned()
            .ok_or_else(|| Error::from(ModelError::IntegratorNoOutput))
    };
    let mut emit_run = |r: &Run, before: f64| {
        let (t, y) = r.get();
        for (ti, yi) in t.iter().zip(y).filter(|(ti, _)| **ti < before) {
            emit(*ti, yi);
        }
    };
    // Split at the end of the excitation (a discontinuity in tau), so that no
    // step straddles it; dense output restarts on the sample grid.
    let switch = sim
        .torque
        .map(|t| t.duration_s)
        .filter(|&d| d > 0.0 && d < t_end);
    match switch {
        None => {
            let forced = sim.torque.is_some_and(|t| t.duration_s >= t_end);
            let r = integrate(
                dynamics,
                forced,
                0.0,
                t_end + 0.5 * dt,
                y0,
                Some(dt),
                sim.rtol,
                sim.atol,
            )?;
            emit_run(&r, f64::INFINITY);
        }
        Some(ts) => {
            let k_last = (ts / dt).floor() as usize; // last sample at or before ts
            let t_a = k_last as f64 * dt;
            // samples before t_a from a dense run; the state at t_a itself, at
            // the switch and at the next sample from sparse runs that end
            // exactly there
            let r = integrate(
                dynamics,
                true,
                0.0,
                ts,
                y0.clone(),
                Some(dt),
                sim.rtol,
                sim.atol,
            )?;
            emit_run(&r, t_a - 0.25 * dt);
            drop(r);
            let y_a = last_state(integrate(
                dynamics, true, 0.0, t_a, y0, None, sim.rtol, sim.atol,
            )?)?;
            emit_run(&Run::new(vec![t_a], vec![y_a.clone()]), f64::INFINITY);
            let y_s = last_state(integrate(
                dynamics, true, t_a, ts, y_a, None, sim.rtol, sim.atol,
            )?)?;
            let t_b = (k_last + 1) as f64 * dt;
            let y_b = last_state(integrate(
                dynamics, false, ts, t_b, y_s, None, sim.rtol, sim.atol,
            )?)?;
            let r = integrate(
                dynamics,
                false,
                t_b,
                t_end + 0.5 * dt,
                y_b,
                Some(dt),
                sim.rtol,
                sim.atol,
            )?;
            emit_run(&r, f64::INFINITY);
        }
    }
    Ok(())
}

/// Picks the samples at exactly k / rate, k = 0, 1, ..., out of the
/// integrator's output (dense output times are accumulated sums of dt:
/// they are snapped to k / rate).
struct SampleGrid {
    rate_hz: f64,
    n_samples: usize,
    taken: usize,
}

impl SampleGrid {
    /// The sample time of output time `t`, if `t` is the next sample.
    fn take(&mut self, t: f64) -> Option<f64> {
        let k = (t * self.rate_hz).round();
        if (t * self.rate_hz - k).abs() > 1e-6 || k as usize >= self.n_samples {
            return None;
        }
        if self.taken != k as usize {
            return None;
        }
        self.taken += 1;
        Some(k / self.rate_hz)
    }

    fn finish(&self) -> Result<()> {
        if self.taken != self.n_samples {
            return Err(ModelError::IntegratorShort {
                taken: self.taken,
                samples: self.n_samples,
            }
            .into());
        }
        Ok(())
    }
}

/// Where [`simulate_each`] hands its samples: time (s), q, q'.
pub(crate) type SampleSink<'a> = dyn FnMut(f64, &[f64], &[f64]) + 'a;

/// Run a simulation and hand each sample, in time order, to `sample`:
/// its time (k / rate), q and q'. Nothing of the response is kept (a
/// long response is not held twice); [`simulate`] collects it.
///
/// Cancellable: under a cancelled [`crate::progress::Cancel`] token
/// (current on the calling thread) the integrator stops after its step and
/// this returns [`Error::Cancelled`].
pub(crate) fn simulate_each(arm: &Arm, sim: &Simulation, sample: &mut SampleSink) -> Result<()> {
    let n = arm.dof();
    validate(arm, sim)?;
    let m0 = mass_matrix(arm, &sim.posture_rad);
    let knots = sim
        .random_torque
        .map(|r| r.knots(sim.duration_s))
        .unwrap_or_default();
    let dynamics = Dynamics {
        arm,
        posture: &sim.posture_rad,
        k: stiffness_matrix(arm),
        c: damping_matrix(arm, &m0),
        torque: sim.torque,
        random: sim.random_torque.map(|r| (r, knots.as_slice())),
    };
    let dt = 1.0 / sim.rate_hz;
    let n_samples = sim.sample_count();
    let t_end = (n_samples - 1) as f64 * dt;
    let mut y0 = DVector::zeros(2 * n + 1);
    for i in 0..n {
        y0[i] = sim.initial_rad[i];
        y0[n + i] = sim.initial_rad_s[i];
    }
    let mut grid = SampleGrid {
        rate_hz: sim.rate_hz,
        n_samples,
        taken: 0,
    };
    integrate_samples(&dynamics, sim, y0, dt, t_end, &mut |t, y| {
        if let Some(time_s) = grid.take(t) {
            let s = y.as_slice();
            sample(time_s, &s[..n], &s[n..2 * n]);
        }
    })?;
    grid.finish()
}

/// Run a simulation.
pub fn simulate(arm: &Arm, sim: &Simulation) -> Result<Response> {
    validate(arm, sim)?;
    let n_samples = sim.sample_count();
    let mut resp = Response {
        time_s: Vec::with_capacity(n_samples),
        q_rad: Vec::with_capacity(n_samples),
        qd_rad_s: Vec::with_capacity(n_samples),
    };
    simulate_each(arm, sim, &mut |t, q, qd| {
        resp.time_s.push(t);
        resp.q_rad.push(q.to_vec());
        resp.qd_rad_s.push(qd.to_vec());
    })?;
    Ok(resp)
}

/// Total mechanical energy T + U of a state (local coordinates about `posture`).
pub fn energy(arm: &Arm, posture_rad: &[f64], q: &[f64], qd: &[f64]) -> f64 {
    let p: Vec<f64> = posture_rad.iter().zip(q).map(|(a, b)| a + b).collect();
    let u: f64 = arm
        .links
        .iter()
        .zip(q)
        .map(|(l, v)| 0.5 * l.stiffness_nm_per_rad * v * v)
        .sum();
    kinetic_energy(arm, &p, qd) + u
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn random_torque_is_deterministic_smooth_and_has_its_rms() {
        let rt = RandomTorque {
            joint: 0,
            rms_nm: 0.3,
            knot_rate_hz: 10.0,
            seed: 7,
        };
        let t: Vec<f64> = (0..200_000).map(|k| k as f64 * 0.005).collect();
        let a = rt.sample(1000.0, &t);
        assert_eq!(a, rt.sample(1000.0, &t), "same seed, same torque");
        let other = RandomTorque { seed: 8, ..rt }.sample(1000.0, &t);
        assert_ne!(a, other);
        let rms = (a.iter().map(|x| x * x).sum::<f64>() / a.len() as f64).sqrt();
        // 10000 knots: the RMS within a few % of the asked one
        assert!((rms / 0.3 - 1.0).abs() < 0.03, "rms {rms}");
        // continuous across knots: over 5 ms (1/20 of a knot interval) the
        // largest change is a slope's, far below the jumps (up to ~2.4 N m
        // over 10000 white knots) a piecewise-constant torque would make
        let max_step = a
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        assert!(max_step < 0.15, "largest step {max_step}");
    }
}
