//! The output-only twin, shared by tests/modal.rs and
//! examples/output_only_accuracy.rs (which includes this file and
//! noise.rs by path).

#![allow(clippy::unwrap_used)]

use super::noise::noisy_angles;
use modecap::modal::records::Record;
use modecap::model::modes::modal_model;
use modecap::model::simulate::{simulate, RandomTorque, Simulation};
use modecap::model::Arm;
use rand::SeedableRng;

/// The thesis arm stiffened 25x (modes near 4.5 and 8 Hz) with joint
/// damping ratios 0.006 at posture (0, 1.2 rad), driven at joint 1 by a
/// random torque (B-spline of white knots at 50 Hz, flat past both modes)
/// for `duration_s` at 30 frames/s, nonlinearly simulated, with white
/// angle noise 1e-4 rad; and the linear model's (frequency, damping ratio)
/// of each mode.
pub fn random_twin(duration_s: f64, seed: u64) -> (Record, Vec<(f64, f64)>) {
    let mut link = Arm::thesis_link();
    link.stiffness_nm_per_rad *= 25.0;
    link.damping_ratio = 0.006;
    let arm = Arm::uniform(2, link);
    let posture = vec![0.0, 1.2];
    let mut sim = Simulation::free(posture.clone(), vec![0.0, 0.0], duration_s, 30.0);
    sim.random_torque = Some(RandomTorque {
        joint: 0,
        rms_nm: 0.01,
        knot_rate_hz: 50.0,
        seed,
    });
    sim.rtol = 1e-8;
    sim.atol = 1e-11;
    let resp = simulate(&arm, &sim).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
    let truth = modal_model(&arm, &posture)
        .unwrap()
        .modes
        .iter()
        .map(|m| (m.natural_frequency_hz, m.damping_ratio))
        .collect();
    (noisy_angles("random.csv", &resp, 1e-4, &mut rng), truth)
}
