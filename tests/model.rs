//! The arm model against the thesis table (REFERENCE.md) and against
//! invariants computed independently of the model's own formulas.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use modecap::model::coriolis::{coriolis_force, coriolis_matrix};
use modecap::model::decouple::{decouple, two_link_decoupling_q2};
use modecap::model::inertia::{joint_positions, mass_matrix, mass_matrix_derivatives};
use modecap::model::modes::modal_model;
use modecap::model::simulate::{energy, simulate, Simulation, Torque};
use modecap::model::sweep::sweep;
use modecap::model::{Arm, Link};
use modecap::rig::Rig;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn rig(name: &str) -> Arm {
    let path = format!("{}/calibration/{name}", env!("CARGO_MANIFEST_DIR"));
    Rig::load(&path).unwrap().arm().unwrap().clone()
}

/// Relative agreement to the number of digits the thesis prints.
fn close(actual: f64, printed: f64, rel: f64) -> bool {
    ((actual - printed) / printed).abs() <= rel
}

const Q2_DEC_DEG: f64 = 131.38;

// ---- the thesis table -------------------------------------------------------

#[test]
fn thesis_two_link_decoupling_posture_closed_form() {
    let arm = rig("thesis-2link.toml");
    let l2 = &arm.links[1];
    let a1 = arm.links[0].length_m;
    // A3.7 with erratum 5 corrected: m2 l2^2, not m2^2 l2^2
    let q2 = (-(l2.inertia_kg_m2 + l2.mass_kg * l2.centroid_m.powi(2))
        / (l2.mass_kg * a1 * l2.centroid_m))
        .acos();
    let solver = two_link_decoupling_q2(&arm).unwrap();
    assert!((solver - q2).abs() < 1e-12);
    // printed to two decimals
    assert!(
        (q2.to_degrees() - Q2_DEC_DEG).abs() < 0.005,
        "{}",
        q2.to_degrees()
    );
}

#[test]
fn thesis_two_link_mass_matrix_and_frequencies() {
    let arm = rig("thesis-2link.toml");
    let mm = modal_model(&arm, &[0.0, Q2_DEC_DEG.to_radians()]).unwrap();
    let m = &mm.mass_matrix;
    assert!(close(m[0][0], 0.00993, 5e-4), "M11 = {}", m[0][0]);
    assert!(close(m[1][1], 0.00328, 1e-3), "M22 = {}", m[1][1]);
    // M12 vanishes at the decoupling posture, up to the rounding of the
    // printed 131.38 deg: |dM12/dQ2| = h = 3.725e-3 kg m^2/rad times 0.005 deg
    assert!(
        m[0][1].abs() < 3.725e-3 * 0.005f64.to_radians(),
        "M12 = {}",
        m[0][1]
    );
    let w: Vec<f64> = mm.modes.iter().map(|m| m.natural_frequency_rad_s).collect();
    assert!(close(w[0], 5.73, 1e-3), "w1 = {}", w[0]);
    assert!(close(w[1], 9.97, 1e-3), "w2 = {}", w[1]);
    let f: Vec<f64> = mm.modes.iter().map(|m| m.natural_frequency_hz).collect();
    // the thesis prints 0.911 Hz and 1.59 Hz (three figures, truncated)
    assert!(
        close(f[0], 0.911, 1.5e-3) && close(f[1], 1.59, 3e-3),
        "{f:?}"
    );
    // decoupled shapes: mode 1 moves joint 1 only, mode 2 joint 2 only
    assert!(mm.modes[0].shape[1].abs() < 1e-3 * mm.modes[0].shape[0].abs());
    assert!(mm.modes[1].shape[0].abs() < 1e-3 * mm.modes[1].shape[1].abs());
    // the thesis's measured frequencies and its error figures (A3.4)
    let err1: f64 = (5.73 - 5.70) / 5.73 * 100.0;
    let err2: f64 = (9.97 - 9.95) / 9.97 * 100.0;
    assert!((err1 - 0.52).abs() < 0.005 && (err2 - 0.20).abs() < 0.005);
}

#[test]
fn thesis_coriolis_coefficient_is_3_725e_3() {
    // erratum 1: h = m2 a1 l2 sin Q2, printed ten times too small in 2.34
    let arm = rig("thesis-2link.toml");
    let q = [0.0, Q2_DEC_DEG.to_radians()];
    let c = coriolis_force(&arm, &q, &[1.0, 0.0]);
    assert!(close(c[1], 3.725e-3, 2e-4), "h = {}", c[1]);
    // erratum 2: +h q1'^2 in the second equation, -2h q1'q2' - h q2'^2 in the first
    let c = coriolis_force(&arm, &q, &[0.0, 1.0]);
    assert!(close(-c[0], 3.725e-3, 2e-4));
}

#[test]
fn thesis_three_link_mass_matrix_and_third_frequency() {
    let arm = rig("thesis-3link.toml");
    let mm = modal_model(&arm, &[0.0, 0.0, Q2_DEC_DEG.to_radians()]).unwrap();
    let m = &mm.mass_matrix;
    assert!(close(m[0][0], 0.0563, 1e-3), "M11 = {}", m[0][0]);
    assert!(close(m[0][1], 0.0215, 2e-3), "M12 = {}", m[0][1]);
    assert!(close(m[0][2], -0.00328, 1e-3), "M13 = {}", m[0][2]);
    assert!(close(mm.modes[2].natural_frequency_rad_s, 212.0, 2.5e-3));
}

#[test]
fn appendix_v_three_link_decoupling_needs_a_shorter_first_link() {
    // erratum 7: a1 = 277 mm does not decouple the 3-link arm
    let arm = rig("thesis-3link-flexible.toml");
    let d = decouple(&arm, 0.0, None).unwrap();
    assert!(!d.decoupled && d.coupling_index > 0.05, "{d:?}");
    let claimed = mass_matrix(
        &arm,
        &[0.0, (-138.35f64).to_radians(), 228.65f64.to_radians()],
    );
    let ci = modecap::model::inertia::coupling_index(&claimed);
    assert!(ci > 0.1, "the thesis's posture leaves coupling {ci}");
    let d = decouple(&arm, 0.0, Some(0)).unwrap();
    assert!(d.decoupled);
    let a1 = d.length_m.unwrap();
    assert!((a1 - 0.2461).abs() < 1e-3, "a1 = {a1}");
    // and the solution really is diagonal
    let mut solved = arm.clone();
    solved.links[0].length_m = a1;
    for p in &d.postures_deg {
        let q: Vec<f64> = p.iter().map(|v| v.to_radians()).collect();
        let m = mass_matrix(&solved, &q);
        assert!(modecap::model::inertia::coupling_index(&m) < 1e-8);
    }
}

#[test]
fn two_link_solver_agrees_with_the_closed_form() {
    let arm = rig("thesis-2link.toml");
    let d = decouple(&arm, 0.0, None).unwrap();
    let q2 = two_link_decoupling_q2(&arm).unwrap().to_degrees();
    assert_eq!(d.postures_deg.len(), 2);
    for p in &d.postures_deg {
        assert!((p[1].abs() - q2).abs() < 1e-6, "{p:?} vs {q2}");
    }
}

#[test]
fn second_frequency_is_smallest_at_the_decoupling_posture() {
    // thesis 5.4 / Fig. 2.5, on a 0.01 deg sweep around the closed form
    let arm = rig("thesis-2link.toml");
    let q2 = two_link_decoupling_q2(&arm).unwrap().to_degrees();
    let rows = sweep(&arm, &[0.0, 0.0], 1, q2 - 2.0, q2 + 2.0, 0.01).unwrap();
    let best = rows
        .iter()
        .min_by(|a, b| a.frequencies_hz[1].total_cmp(&b.frequencies_hz[1]))
        .unwrap();
    assert!(
        (best.angle_deg - q2).abs() <= 0.011,
        "{} vs {q2}",
        best.angle_deg
    );
    // and coupling vanishes there
    let at = rows
        .iter()
        .min_by(|a, b| a.coupling.total_cmp(&b.coupling))
        .unwrap();
    assert!((at.angle_deg - q2).abs() <= 0.011 && at.coupling < 2e-4);
}

#[test]
fn sweep_covers_the_range_with_one_row_per_step() {
    let arm = rig("thesis-2link.toml");
    let rows = sweep(&arm, &[0.0, 0.0], 1, 0.0, 180.0, 1.0).unwrap();
    assert_eq!(rows.len(), 181);
    assert_eq!(rows[180].angle_deg, 180.0);
    assert!(sweep(&arm, &[0.0, 0.0], 2, 0.0, 180.0, 1.0).is_err());
}

// ---- simulation ---------------------------------------------------------------

#[test]
fn super_harmonic_at_twice_w1_with_the_predicted_amplitude() {
    // At the decoupling posture with only mode 1 excited, joint 2 obeys
    // M22 q2'' + k2 q2 = -h q1'^2 + O(q^3), so with q1 = A cos(w1 t) it responds
    // at 2 w1 with amplitude h A^2 w1^2 / (2 |k2 - 4 w1^2 M22|).
    let mut arm = rig("thesis-2link.toml");
    for l in &mut arm.links {
        l.damping_ratio = 0.0;
    }
    let q2 = two_link_decoupling_q2(&arm).unwrap();
    let mm = modal_model(&arm, &[0.0, q2]).unwrap();
    let (w1, w2) = (
        mm.modes[0].natural_frequency_rad_s,
        mm.modes[1].natural_frequency_rad_s,
    );
    let a = 0.02;
    let sim = Simulation::free(vec![0.0, q2], vec![a, 0.0], 30.0, 50.0);
    let r = simulate(&arm, &sim).unwrap();
    let l2 = &arm.links[1];
    let h = l2.mass_kg * arm.links[0].length_m * l2.centroid_m * q2.sin();
    let m22 = mm.mass_matrix[1][1];
    let k2 = l2.stiffness_nm_per_rad;
    let predicted = h * a * a * w1 * w1 / (2.0 * (k2 - 4.0 * w1 * w1 * m22).abs());
    // least squares of q2 on [1, cos 2w1 t, sin 2w1 t, cos w2 t, sin w2 t]
    let n = r.time_s.len();
    let basis = |t: f64| {
        [
            1.0,
            (2.0 * w1 * t).cos(),
            (2.0 * w1 * t).sin(),
            (w2 * t).cos(),
            (w2 * t).sin(),
        ]
    };
    let x = DMatrix::from_fn(n, 5, |i, j| basis(r.time_s[i])[j]);
    let y = DVector::from_iterator(n, r.q_rad.iter().map(|q| q[1]));
    let coef = (x.transpose() * &x)
        .lu()
        .solve(&(x.transpose() * y))
        .unwrap();
    let measured = coef[1].hypot(coef[2]);
    assert!(
        ((measured - predicted) / predicted).abs() < 0.05,
        "2w1 amplitude {measured:.4e} vs predicted {predicted:.4e}"
    );
    // the static offset -h A^2 w1^2 / (2 k2) is there too
    let offset = -h * a * a * w1 * w1 / (2.0 * k2);
    assert!(
        ((coef[0] - offset) / offset).abs() < 0.05,
        "{} vs {offset}",
        coef[0]
    );
}

#[test]
fn simulation_matches_the_linear_solution_for_tiny_motion() {
    // 1e-6 rad: nonlinear terms are ~1e-12, below the 1e-9 check
    let arm = rig("thesis-2link.toml");
    let q2 = two_link_decoupling_q2(&arm).unwrap();
    let mm = modal_model(&arm, &[0.0, q2]).unwrap();
    let amp = 1e-6;
    let sim = Simulation::free(vec![0.0, q2], vec![amp, 0.0], 20.0, 30.0);
    let r = simulate(&arm, &sim).unwrap();
    let z = mm.modes[0].damping_ratio;
    let wn = mm.modes[0].natural_frequency_rad_s;
    let wd = wn * (1.0 - z * z).sqrt();
    for (t, q) in r.time_s.iter().zip(&r.q_rad) {
        let exact = amp * (-z * wn * t).exp() * ((wd * t).cos() + z * wn / wd * (wd * t).sin());
        assert!(
            (q[0] - exact).abs() < 1e-9 * amp / 1e-6 * 1e-3 + 2e-12,
            "t={t}"
        );
    }
}

#[test]
fn samples_are_exactly_k_over_rate_and_torque_drives_the_joint() {
    let arm = rig("thesis-2link.toml");
    let mut sim = Simulation::free(vec![0.0, 2.29], vec![0.0, 0.0], 10.0, 29.0);
    sim.torque = Some(Torque {
        joint: 0,
        amplitude_nm: 0.002,
        frequency_hz: 0.911,
        duration_s: 4.3,
    });
    let r = simulate(&arm, &sim).unwrap();
    assert_eq!(r.time_s.len(), 291);
    for (k, t) in r.time_s.iter().enumerate() {
        assert_eq!(*t, k as f64 / 29.0);
    }
    let peak = r.q_rad.iter().map(|q| q[0].abs()).fold(0.0, f64::max);
    assert!(peak > 1e-3, "peak {peak}");
}

#[test]
fn integration_is_accurate_to_1e_8_rad_over_100_periods() {
    // the default tolerances against a run 100x tighter
    let arm = rig("thesis-2link.toml");
    let q2 = two_link_decoupling_q2(&arm).unwrap();
    let f1 = modal_model(&arm, &[0.0, q2]).unwrap().modes[0].natural_frequency_hz;
    let duration = 100.0 / f1;
    let sim = Simulation::free(vec![0.0, q2], vec![0.05, 0.03], duration, 30.0);
    let r = simulate(&arm, &sim).unwrap();
    let mut tight = sim.clone();
    tight.rtol = 1e-13;
    tight.atol = 1e-15;
    let t = simulate(&arm, &tight).unwrap();
    let worst = r
        .q_rad
        .iter()
        .zip(&t.q_rad)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-8, "worst deviation {worst:.3e} rad");
}

#[test]
fn excitation_switch_on_and_off_the_sample_grid_agree() {
    // the end of the torque splits the integration; a switch exactly on a
    // sample and one a hair later must give the same samples
    let arm = rig("thesis-2link.toml");
    let run = |ts: f64| {
        let mut sim = Simulation::free(vec![0.0, 2.29], vec![0.0, 0.0], 8.0, 25.0);
        sim.torque = Some(Torque {
            joint: 1,
            amplitude_nm: 0.003,
            frequency_hz: 1.586,
            duration_s: ts,
        });
        simulate(&arm, &sim).unwrap()
    };
    let (a, b) = (run(4.0), run(4.0 + 1e-9));
    let worst = a
        .q_rad
        .iter()
        .zip(&b.q_rad)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "{worst:e}");
    let peak = a.q_rad.iter().map(|q| q[1].abs()).fold(0.0, f64::max);
    assert!(peak > 1e-3);
}

// ---- invariants on random arms ---------------------------------------------------

fn arb_link() -> impl Strategy<Value = Link> {
    (
        0.05f64..0.6,
        0.0f64..1.0,
        0.01f64..1.0,
        1e-5f64..0.01,
        0.05f64..5.0,
    )
        .prop_map(|(len, frac, m, i, k)| Link {
            length_m: len,
            centroid_m: len * frac,
            mass_kg: m,
            inertia_kg_m2: i,
            stiffness_nm_per_rad: k,
            damping_ratio: 0.0,
        })
}

fn arb_arm() -> impl Strategy<Value = Arm> {
    (
        prop::collection::vec(arb_link(), 1..5),
        0.0f64..0.2,
        0.0f64..0.001,
    )
        .prop_map(|(links, pm, pi)| Arm {
            links,
            payload_mass_kg: pm,
            payload_inertia_kg_m2: pi,
        })
}

/// Kinetic energy from finite differences of the forward kinematics of every
/// mass point: independent of the Jacobians.
fn kinetic_energy_fd(arm: &Arm, p: &[f64], v: &[f64]) -> f64 {
    let h = 1e-6;
    let pos = |s: f64| -> (Vec<[f64; 2]>, Vec<f64>) {
        let q: Vec<f64> = p.iter().zip(v).map(|(a, b)| a + s * b).collect();
        let joints = joint_positions(arm, &q);
        let mut phi = 0.0;
        let mut cents = Vec::new();
        let mut angles = Vec::new();
        for (i, l) in arm.links.iter().enumerate() {
            phi += q[i];
            cents.push([
                joints[i][0] + l.centroid_m * phi.cos(),
                joints[i][1] + l.centroid_m * phi.sin(),
            ]);
            angles.push(phi);
        }
        cents.push(*joints.last().unwrap());
        (cents, angles)
    };
    let (cp, ap) = pos(h);
    let (cm, am) = pos(-h);
    let mut t = 0.0;
    let n = arm.dof();
    for i in 0..n {
        let vx = (cp[i][0] - cm[i][0]) / (2.0 * h);
        let vy = (cp[i][1] - cm[i][1]) / (2.0 * h);
        let w = (ap[i] - am[i]) / (2.0 * h);
        let inertia = arm.links[i].inertia_kg_m2
            + if i + 1 == n {
                arm.payload_inertia_kg_m2
            } else {
                0.0
            };
        t += 0.5 * arm.links[i].mass_kg * (vx * vx + vy * vy) + 0.5 * inertia * w * w;
    }
    let vx = (cp[n][0] - cm[n][0]) / (2.0 * h);
    let vy = (cp[n][1] - cm[n][1]) / (2.0 * h);
    t + 0.5 * arm.payload_mass_kg * (vx * vx + vy * vy)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(arm in arb_arm(), seed in prop::collection::vec(-3.2f64..3.2, 4)) {
        let p = &seed[..arm.dof()];
        let m = mass_matrix(&arm, p);
        prop_assert!((&m - m.transpose()).abs().max() <= 1e-15 * m.abs().max());
        prop_assert!(m.clone().cholesky().is_some());
        let ev = m.symmetric_eigen().eigenvalues;
        prop_assert!(ev.iter().all(|&e| e > 0.0));
    }

    #[test]
    fn mass_matrix_is_the_hessian_of_kinetic_energy(arm in arb_arm(), seed in prop::collection::vec(-3.2f64..3.2, 4)) {
        // T is quadratic in v: M_ab = T(e_a + e_b) - T(e_a) - T(e_b), and M_aa = 2 T(e_a)
        let n = arm.dof();
        let p = &seed[..n];
        let m = mass_matrix(&arm, p);
        let e = |a: usize| { let mut v = vec![0.0; n]; v[a] = 1.0; v };
        for a in 0..n {
            let taa = kinetic_energy_fd(&arm, p, &e(a));
            prop_assert!((2.0 * taa - m[(a, a)]).abs() <= 1e-7 * m.abs().max(), "M{a}{a}");
            for b in (a + 1)..n {
                let mut v = e(a);
                v[b] = 1.0;
                let mab = kinetic_energy_fd(&arm, p, &v) - taa - kinetic_energy_fd(&arm, p, &e(b));
                prop_assert!((mab - m[(a, b)]).abs() <= 1e-7 * m.abs().max(), "M{a}{b}");
            }
        }
    }

    #[test]
    fn mdot_minus_two_c_is_skew_symmetric(arm in arb_arm(), seed in prop::collection::vec(-3.2f64..3.2, 8)) {
        let n = arm.dof();
        let (p, v) = (&seed[..n], &seed[4..4 + n]);
        let dm = mass_matrix_derivatives(&arm, p);
        let mut mdot = DMatrix::zeros(n, n);
        for (k, d) in dm.iter().enumerate() {
            mdot += d * v[k];
        }
        let s = mdot - 2.0 * coriolis_matrix(&arm, p, v);
        let scale = dm.iter().map(|d| d.abs().max()).fold(1e-300, f64::max);
        prop_assert!((&s + s.transpose()).abs().max() <= 1e-12 * scale);
        // and C v is the Christoffel force
        let c = coriolis_matrix(&arm, p, v) * DVector::from_column_slice(v);
        let f = coriolis_force(&arm, p, v);
        prop_assert!((c - f).abs().max() <= 1e-12 * scale);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6))]

    #[test]
    fn undamped_free_response_conserves_energy(arm in arb_arm(), seed in prop::collection::vec(-3.0f64..3.0, 4), amp in prop::collection::vec(0.01f64..0.2, 4), signs in prop::collection::vec(any::<bool>(), 4)) {
        let n = arm.dof();
        let posture = seed[..n].to_vec();
        let mm = modal_model(&arm, &posture).unwrap();
        let fmax = mm.modes.last().unwrap().natural_frequency_hz;
        // ten periods of the slowest mode, capped so fast arms stay cheap
        let f0 = mm.modes[0].natural_frequency_hz;
        let duration = (10.0 / f0).min(400.0 / fmax).max(1.0 / f0);
        let q0: Vec<f64> = amp[..n].iter().zip(&signs).map(|(a, s)| if *s { *a } else { -*a }).collect();
        let mut sim = Simulation::free(posture.clone(), q0, duration, 4.0 * fmax);
        sim.rtol = 1e-12;
        sim.atol = 1e-15;
        let r = simulate(&arm, &sim).unwrap();
        let e0 = energy(&arm, &posture, &r.q_rad[0], &r.qd_rad_s[0]);
        for (q, qd) in r.q_rad.iter().zip(&r.qd_rad_s) {
            let e = energy(&arm, &posture, q, qd);
            prop_assert!(((e - e0) / e0).abs() < 1e-9, "drift {}", (e - e0) / e0);
        }
    }

    /// The natural frequency a fit of a free decay measures, |lambda| of
    /// the damped pole, against second-order perturbation theory of the
    /// damped eigenproblem in mass-normalised modal coordinates
    /// (lambda^2 + lambda C' + W^2 = 0, C' = Phi^T C Phi):
    /// |lambda_i| / w_i - 1 = 1/2 sum_{j != i} C'_ij^2 / (w_j^2 - w_i^2) + O(C'^3).
    /// Joint damping is not proportional, so the off-diagonal C'_ij move it.
    #[test]
    fn pole_natural_frequency_is_the_damped_poles_modulus(arm in arb_arm(), zeta in prop::collection::vec(0.001f64..0.02, 4), seed in prop::collection::vec(-3.0f64..3.0, 4)) {
        let mut arm = arm;
        for (l, z) in arm.links.iter_mut().zip(&zeta) {
            l.damping_ratio = *z;
        }
        let n = arm.dof();
        let mm = modal_model(&arm, &seed[..n]).unwrap();
        let phi = DMatrix::from_fn(n, n, |r, c| mm.modes[c].shape[r]);
        let c = DMatrix::from_fn(n, n, |r, k| mm.damping_matrix[r][k]);
        let cm = phi.transpose() * c * &phi;
        let w: Vec<f64> = mm.modes.iter().map(|m| m.natural_frequency_rad_s).collect();
        // the expansion needs the modes apart compared with their coupling
        for i in 0..n {
            for j in 0..n {
                if i != j {
                    prop_assume!((w[j] * w[j] - w[i] * w[i]).abs() > 20.0 * cm[(i, j)].abs() * w[i].max(w[j]));
                }
            }
        }
        // the exact damped poles, independently: the eigenvalues of the
        // modal-coordinate companion matrix [[0, I], [-W^2, -C']]
        let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
        for r in 0..n {
            a[(r, n + r)] = 1.0;
            a[(n + r, r)] = -w[r] * w[r];
            for k in 0..n {
                a[(n + r, n + k)] = -cm[(r, k)];
            }
        }
        let moduli: Vec<f64> = a.complex_eigenvalues().iter().map(|z| z.norm()).collect();
        for i in 0..n {
            let terms: Vec<f64> = (0..n)
                .filter(|&j| j != i)
                .map(|j| 0.5 * cm[(i, j)].powi(2) / (w[j] * w[j] - w[i] * w[i]))
                .collect();
            let want: f64 = terms.iter().sum();
            let got = mm.modes[i].pole_natural_frequency_hz / mm.modes[i].natural_frequency_hz - 1.0;
            let exact = moduli
                .iter()
                .map(|m| m / w[i] - 1.0)
                .min_by(|x, y| x.abs().total_cmp(&y.abs()))
                .unwrap();
            prop_assert!((got - exact).abs() <= 1e-11, "mode {}: {got:e} vs the companion's {exact:e}", i + 1);
            // the second order is the leading term only where its terms do
            // not cancel: the O(C'^3) remainder scales with each term (times
            // C'/w), not with their sum (a failing case: terms -1.50662e-5
            // and +1.50706e-5, sum 4.3e-9, exact 1.16e-9)
            let size: f64 = terms.iter().map(|t| t.abs()).sum();
            if want.abs() >= 0.5 * size {
                prop_assert!((got - want).abs() <= 0.1 * want.abs() + 1e-11, "mode {}: {got:e} vs {want:e}", i + 1);
            }
        }
    }

    #[test]
    fn two_link_second_frequency_minimum_is_the_decoupling_posture(l1 in arb_link(), l2 in arb_link()) {
        let arm = Arm { links: vec![l1, l2], payload_mass_kg: 0.0, payload_inertia_kg_m2: 0.0 };
        if let Some(q2) = two_link_decoupling_q2(&arm) {
            // the slope of w2^2 vanishes at the decoupling posture when mode 2 is
            // the joint-2 mode there; find the minimum by golden section
            let m = mass_matrix(&arm, &[0.0, q2]);
            let (k1, k2) = (arm.links[0].stiffness_nm_per_rad, arm.links[1].stiffness_nm_per_rad);
            prop_assume!(k2 / m[(1, 1)] > 1.5 * k1 / m[(0, 0)]);
            let f2 = |x: f64| modecap::model::modes::natural_frequencies_hz(&arm, &[0.0, x]).unwrap()[1];
            let (mut a, mut b) = (q2 - 0.3, (q2 + 0.3).min(std::f64::consts::PI));
            let g = (5f64.sqrt() - 1.0) / 2.0;
            for _ in 0..80 {
                let c = b - g * (b - a);
                let d = a + g * (b - a);
                if f2(c) < f2(d) { b = d } else { a = c }
            }
            let qmin = 0.5 * (a + b);
            prop_assert!((qmin - q2).abs() < 1e-5, "min at {} vs {}", qmin.to_degrees(), q2.to_degrees());
        }
    }
}

// ---- the backbone: frequencies at finite amplitude ----------------------------

/// Simulate a free decay from every mode at once (largest joint amplitude
/// `amp_rad`), fit every mode with every second-order combination line tied
/// to its parents, and return per mode: (fitted natural frequency, backbone
/// prediction from the fitted amplitudes and decays, the linear model's
/// (damped) natural frequency), rad/s.
fn backbone_against_simulation(
    arm: &Arm,
    q0: &[f64],
    weights: &[f64],
    amp_rad: f64,
) -> Vec<(f64, f64, f64)> {
    use modecap::modal::fit::{fit_model, Layout, Obs, Start};
    use modecap::modal::pencil::Pole;
    use modecap::modal::products::of_order;
    use modecap::model::backbone::{backbone, DecayingAmplitude};
    use rustfft::num_complex::Complex64;
    let n = arm.dof();
    let bb = backbone(arm, q0).unwrap();
    assert!(
        bb.near_resonances.is_empty(),
        "test arm near an internal resonance: {:?}",
        bb.near_resonances
    );
    let mm = modal_model(arm, q0).unwrap();
    let mut x0 = vec![0.0; n];
    for (m, w) in mm.modes.iter().zip(weights) {
        for (x, v) in x0.iter_mut().zip(&m.shape) {
            *x += w * v;
        }
    }
    let big = x0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let x0: Vec<f64> = x0.iter().map(|v| v * amp_rad / big).collect();
    let w = &bb.omega_rad_s;
    let duration_s = 25.0 * std::f64::consts::TAU / w[0];
    let rate_hz = 12.0 * w[n - 1] / std::f64::consts::TAU;
    let r = simulate(arm, &Simulation::free(q0.to_vec(), x0, duration_s, rate_hz)).unwrap();
    let chans: Vec<Vec<f64>> = (0..n)
        .map(|j| r.q_rad.iter().map(|q| q[j]).collect())
        .collect();
    let dec: Vec<f64> = mm
        .modes
        .iter()
        .map(|m| m.damping_ratio * m.natural_frequency_rad_s)
        .collect();
    let start: Vec<Pole> = (0..n)
        .map(|i| Pole {
            decay_per_s: dec[i],
            omega_rad_s: w[i],
        })
        .collect();
    // every second-order line tied to its parents, as the modal stage fits
    // its products (a free pole of its own can wander onto a mode and take
    // part of its chirp)
    let layout = Layout::new(n, n).with_products(of_order(2, &start));
    let refs: Vec<&[f64]> = chans.iter().map(|c| c.as_slice()).collect();
    let obs = Obs::new(&r.time_s, &refs, 0.0);
    let st = Start {
        poles: start,
        drift_rad_s: Vec::new(),
    };
    let fit = fit_model(&obs, &layout, &st, 0.0).unwrap();
    let amps: Vec<DecayingAmplitude> = (0..n)
        .map(|i| {
            let z: Vec<Complex64> = (0..n)
                .map(|ch| Complex64::new(fit.coeffs[ch][i].0, -fit.coeffs[ch][i].1))
                .collect();
            DecayingAmplitude {
                modal_amplitude: bb.modal_amplitude(i, &z),
                decay_per_s: fit.poles[i].decay_per_s,
            }
        })
        .collect();
    (0..n)
        .map(|i| {
            let p = &fit.poles[i];
            (
                p.decay_per_s.hypot(p.omega_rad_s),
                bb.fitted_omega_rad_s(i, &amps, p.decay_per_s, duration_s),
                bb.pole_omega_rad_s[i],
            )
        })
        .collect()
}

/// The frequency at amplitude (model::backbone, from d2M/dq2) against a fit
/// of the nonlinear simulation: within 2e-5 on a coupled 2-link and a
/// 3-link arm, while the linear model misses by several times that.
#[test]
fn backbone_matches_the_nonlinear_simulation() {
    let thesis = rig("thesis-2link.toml");
    let mut three = Arm::uniform(3, Arm::thesis_link());
    three.links[0].stiffness_nm_per_rad = 2.0;
    three.links[2].mass_kg = 0.08;
    three.links[2].length_m = 0.2;
    three.links[2].centroid_m = 0.1;
    let cases: [(&Arm, Vec<f64>, Vec<f64>, f64); 2] = [
        (&thesis, vec![0.0, 1.9], vec![1.0, 0.6], 0.05),
        (&three, vec![0.0, 2.2, 1.0], vec![1.0, 0.7, 0.5], 0.04),
    ];
    for (arm, q0, weights, amp) in &cases {
        let rows = backbone_against_simulation(arm, q0, weights, *amp);
        let mut linear_miss: f64 = 0.0;
        for (i, (fit, pred, lin)) in rows.iter().enumerate() {
            let err = (fit - pred) / pred;
            println!(
                "{} links, mode {}: fit {fit:.7} backbone {pred:.7} linear {lin:.7} rad/s: {err:+.2e} vs backbone, {:+.2e} vs linear",
                arm.dof(),
                i + 1,
                (fit - lin) / lin
            );
            assert!(err.abs() < 2e-5, "mode {}: {err:e}", i + 1);
            linear_miss = linear_miss.max(((fit - lin) / lin).abs());
        }
        assert!(
            linear_miss > 1e-4,
            "{linear_miss:e}: the case does not test the shift"
        );
    }
}
