//! Measurement noise on simulated joint angles, shared by tests/modal.rs,
//! tests/common/random_twin.rs and examples/modal_coverage.rs (which
//! includes this file by path).

#![allow(clippy::unwrap_used, dead_code)]

use modecap::modal::records::{Channel, Record};
use modecap::model::simulate::Response;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

/// AR(1) noise e_t = phi e_{t-1} + w_t with stationary std `sd`.
pub fn ar1_noise(n: usize, phi: f64, sd: f64, rng: &mut StdRng) -> Vec<f64> {
    let nd = Normal::new(0.0, sd * (1.0 - phi * phi).sqrt()).unwrap();
    let mut e = Normal::new(0.0, sd).unwrap().sample(rng);
    (0..n)
        .map(|_| {
            e = phi * e + nd.sample(rng);
            e
        })
        .collect()
}

/// The simulated joint angles as a record `name` (channels q1_rad, q2_rad,
/// ..), each plus white noise of std `sd_rad`, drawn channel by channel.
pub fn noisy_angles(name: &str, resp: &Response, sd_rad: f64, rng: &mut StdRng) -> Record {
    let nd = Normal::new(0.0, sd_rad).unwrap();
    let joints = resp.q_rad.first().map_or(0, |q| q.len());
    let channels = (0..joints)
        .map(|j| Channel {
            name: format!("q{}_rad", j + 1),
            values: resp.q_rad.iter().map(|q| q[j] + nd.sample(rng)).collect(),
        })
        .collect();
    Record::new(name, resp.time_s.clone(), channels)
}
