//! Where a vibrating arm's motion is centred, against its rest posture.
//!
//! A joint-angle record oscillates about a centre Q̄ that is not the rest
//! posture Q0 (the posture the springs hold with the arm still, where the
//! model must be linearised): the velocity-squared terms of the equations of
//! motion push it aside by an amount proportional to the amplitude squared.
//! Averaging M(q) q'' + c(q, q') + D q' + K (q - Q0) = 0 over a period of
//! q = Q̄ + Re(Z e^{i w t}), to second order in Z: the damping and the
//! linear terms average to zero, and with c_i = Σ Γ_ijk q'_j q'_k and
//! Γ_ijk = (∂_k M_ij + ∂_j M_ik - ∂_i M_jk) / 2,
//!
//! ```text
//! <(∂_l M_im) x_l x''_m> + <Γ_ijk x'_j x'_k> = -(w²/4) Re(Z^H (∂_i M) Z),
//! so  K (Q̄ - Q0) = (w² / 4) Re(Z^H (∂M/∂q_i) Z)   (summed over modes),
//! ```
//!
//! modes of different frequencies contributing independently. For the
//! thesis's two links at the decoupling posture, mode 1 alone (Z = (A, 0)),
//! this is the centrifugal bend of joint 2, Q̄2 - Q0,2 = -h sin(q2) A² w1² /
//! (2 k2). A decaying mode contributes its mean square amplitude over the
//! record (`mean_square_factor`). The test checks the formula against the
//! nonlinear simulation.

use super::arm::Arm;
use super::inertia::mass_matrix_derivatives;
use rustfft::num_complex::Complex64;

/// One oscillating mode: angular frequency and the complex amplitude of
/// every joint (rad) at some time, with the factor that turns |Z|² there
/// into the mean over the record.
#[derive(Debug, Clone)]
pub(crate) struct Oscillation {
    /// The mode's angular frequency w (rad/s).
    pub(crate) omega_rad_s: f64,
    /// Z: each joint's complex amplitude (rad), q = Q̄ + Re(Z e^{i w t}).
    pub(crate) amplitude_rad: Vec<Complex64>,
    /// The mean of |Z(t)|² over the record divided by |Z|² here (1 for a
    /// steady oscillation; see `decay_mean_square_factor`).
    pub(crate) mean_square_factor: f64,
}

/// Mean of e^{-2 a t} over [0, T] (1 for no decay).
pub(crate) fn decay_mean_square_factor(decay_per_s: f64, duration_s: f64) -> f64 {
    let x = 2.0 * decay_per_s.max(0.0) * duration_s.max(0.0);
    if x < 1e-9 {
        1.0
    } else {
        (1.0 - (-x).exp()) / x
    }
}

/// Q̄ - Q0 (rad, per joint): how far the oscillations move the centre of
/// the motion from the rest posture, evaluated at posture `q_rad` (Q̄ or
/// Q0: they differ at second order, the result at fourth).
pub(crate) fn centre_offset_rad(arm: &Arm, q_rad: &[f64], modes: &[Oscillation]) -> Vec<f64> {
    let n = arm.dof();
    let dm = mass_matrix_derivatives(arm, q_rad);
    let mut force = vec![0.0; n];
    for m in modes {
        if m.amplitude_rad.len() != n {
            continue;
        }
        let z = &m.amplitude_rad;
        let w2 = m.omega_rad_s * m.omega_rad_s;
        for (i, f) in force.iter_mut().enumerate() {
            let mut quad = 0.0;
            for j in 0..n {
                for k in 0..n {
                    quad += dm[i][(j, k)] * (z[j].conj() * z[k]).re;
                }
            }
            *f += 0.25 * w2 * m.mean_square_factor * quad;
        }
    }
    arm.links
        .iter()
        .zip(force)
        .map(|(l, f)| f / l.stiffness_nm_per_rad)
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model::modes::modal_model;
    use crate::model::simulate::{simulate, Simulation};

    /// Release the undamped arm in one mode's shape and average the
    /// nonlinear simulation over 40 periods: the centre must move from the
    /// rest posture as the formula says (measured: within 0.15 %, 0.04 %
    /// and 2 % for the three cases; the rest is fourth order and the share
    /// of the other mode a nonlinear release excites).
    #[test]
    fn centre_offset_matches_the_nonlinear_simulation() {
        let mut arm = Arm::uniform(2, Arm::thesis_link());
        for l in &mut arm.links {
            l.damping_ratio = 0.0;
        }
        for (q0_deg, mode, amp) in [
            ([0.0, 131.38], 0usize, 0.05),
            ([0.0, 110.0], 0, 0.05),
            ([20.0, 150.0], 1, 0.04),
        ] {
            let q0: Vec<f64> = q0_deg.iter().map(|d: &f64| d.to_radians()).collect();
            let model = modal_model(&arm, &q0).unwrap();
            let m = &model.modes[mode];
            let big = m.shape.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let x0: Vec<f64> = m.shape.iter().map(|v| amp * v / big).collect();
            let w = 2.0 * std::f64::consts::PI * m.natural_frequency_hz;
            let periods = 40.0;
            let t_end = periods / m.natural_frequency_hz;
            let rate = 400.0 * m.natural_frequency_hz;
            let sim = Simulation::free(q0.clone(), x0.clone(), t_end, rate);
            let r = simulate(&arm, &sim).unwrap();
            // mean over whole periods (the last sample is t_end itself)
            let k = r.time_s.len() - 1;
            let mean: Vec<f64> = (0..2)
                .map(|j| r.q_rad[..k].iter().map(|q| q[j]).sum::<f64>() / k as f64)
                .collect();
            let want = centre_offset_rad(
                &arm,
                &q0,
                &[Oscillation {
                    omega_rad_s: w,
                    amplitude_rad: x0.iter().map(|&v| Complex64::new(v, 0.0)).collect(),
                    mean_square_factor: 1.0,
                }],
            );
            println!(
                "Q0 {q0_deg:?} mode {}: simulated {mean:?}, formula {want:?}",
                mode + 1
            );
            let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            // the base angle is cyclic in the kinetic energy: no mean force
            // on it, so no shift (the simulated mean differs by the end
            // mismatch of the base's momentum over a window that is not a
            // whole number of periods of everything, Δp1 / (k1 T))
            assert_eq!(want[0], 0.0);
            assert!(mean[0].abs() < 0.1 * scale, "Q0 {q0_deg:?}: {mean:?}");
            assert!(
                (mean[1] - want[1]).abs() < 0.03 * scale,
                "Q0 {q0_deg:?} mode {}: simulated centre shift {:.4e}, formula {:.4e}",
                mode + 1,
                mean[1],
                want[1]
            );
            assert!(want.iter().any(|v| v.abs() > 1e-5), "{want:?}");
        }
    }

    #[test]
    fn decay_factor_limits() {
        assert_eq!(decay_mean_square_factor(0.0, 10.0), 1.0);
        let f = decay_mean_square_factor(0.1, 10.0);
        assert!((f - (1.0 - (-2.0f64).exp()) / 2.0).abs() < 1e-15);
    }
}
