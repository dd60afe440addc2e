//! Matrix pencil (Hua & Sarkar 1990), multichannel: the Hankel matrices of
//! all channels are stacked so the poles are shared; the signal subspace
//! comes from the eigenvectors of the Gram matrix Y^T Y (its right singular
//! vectors), the poles from the eigenvalues of pinv(V1) V2. Used for the
//! starting values of the least-squares fit, so a few 1e-4 accuracy is
//! plenty; the fit does the rest.

use super::error::NumericalFailure;
use crate::numeric::svd;
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// A continuous-time pole s = -decay + i omega of a damped sinusoid
/// e^{-decay t} cos(omega t + phi).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pole {
    /// Decay rate, 1/s (= xi omega_n).
    pub decay_per_s: f64,
    /// Damped angular frequency, rad/s.
    pub omega_rad_s: f64,
}

impl Pole {
    /// Undamped natural frequency |s| / 2 pi.
    pub(crate) fn natural_frequency_hz(&self) -> f64 {
        self.decay_per_s.hypot(self.omega_rad_s) / (2.0 * PI)
    }
    /// Damping ratio decay / |s|.
    pub(crate) fn damping_ratio(&self) -> f64 {
        let w = self.decay_per_s.hypot(self.omega_rad_s);
        if w > 0.0 {
            self.decay_per_s / w
        } else {
            0.0
        }
    }
    /// The pole of natural frequency `f_hz` and damping ratio `xi`.
    pub fn from_modal(f_hz: f64, xi: f64) -> Pole {
        let wn = 2.0 * PI * f_hz;
        Pole {
            decay_per_s: xi * wn,
            omega_rad_s: wn * (1.0 - xi * xi).max(0.0).sqrt(),
        }
    }
}

/// Poles of uniformly sampled channels (`dt_s` apart, equal lengths, no
/// NaN), with model order `order` (2 per oscillating mode, 1 per offset);
/// returns the oscillating poles (omega > 0) found.
pub(crate) fn matrix_pencil(
    channels: &[Vec<f64>],
    dt_s: f64,
    order: usize,
) -> Result<Vec<Pole>, NumericalFailure> {
    PencilBasis::new(channels, dt_s, order)?.poles(order)
}

/// The signal subspace of the stacked Hankel matrices, computed once, from
/// which the poles of every model order up to the one it was made for
/// follow (for the stabilization diagram, [`super::stabilization`]).
pub(crate) struct PencilBasis {
    /// Eigenvectors of the Gram matrix, strongest first (columns).
    vectors: DMatrix<f64>,
    /// Pencil length L (the basis has L + 1 rows).
    l: usize,
    dt_s: f64,
}

impl PencilBasis {
    /// The basis for orders up to `max_order`.
    pub(crate) fn new(
        channels: &[Vec<f64>],
        dt_s: f64,
        max_order: usize,
    ) -> Result<Self, NumericalFailure> {
        let n = channels.iter().map(|c| c.len()).min().unwrap_or(0);
        if channels.is_empty() || n < 3 * max_order.max(1) + 3 {
            return Err(NumericalFailure(format!(
                "matrix pencil: {n} samples are too few for order {max_order}"
            )));
        }
        if channels.iter().any(|c| c.iter().any(|v| !v.is_finite())) {
            return Err(NumericalFailure("matrix pencil: non-finite samples".into()));
        }
        let l = (n / 3).max(max_order + 1);
        let rows = n - l;
        let mut y = DMatrix::<f64>::zeros(rows * channels.len(), l + 1);
        for (c, ch) in channels.iter().enumerate() {
            for i in 0..rows {
                for j in 0..=l {
                    y[(c * rows + i, j)] = ch[i + j];
                }
            }
        }
        let gram = y.transpose() * &y;
        if gram.iter().any(|v| !v.is_finite()) {
            return Err(NumericalFailure("matrix pencil: overflow".into()));
        }
        let eig = gram.symmetric_eigen();
        let mut idx: Vec<usize> = (0..eig.eigenvalues.len()).collect();
        idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let m = max_order.min(l);
        let mut vectors = DMatrix::<f64>::zeros(l + 1, m);
        for (k, &i) in idx.iter().take(m).enumerate() {
            vectors.set_column(k, &eig.eigenvectors.column(i));
        }
        Ok(PencilBasis { vectors, l, dt_s })
    }

    /// The oscillating poles (omega > 0) of model order `order` (at most
    /// the basis' order), sorted by frequency.
    pub(crate) fn poles(&self, order: usize) -> Result<Vec<Pole>, NumericalFailure> {
        let (l, m) = (self.l, order.min(self.vectors.ncols()));
        let v = self.vectors.columns(0, m);
        let v1 = v.rows(0, l).into_owned();
        let v2 = v.rows(1, l).into_owned();
        let p = svd::pseudo_inverse(&v1, 1e-12)
            .map_err(|e| NumericalFailure(format!("matrix pencil: {e}")))?;
        let a = p * v2;
        if a.iter().any(|v| !v.is_finite()) {
            return Err(NumericalFailure("matrix pencil: singular subspace".into()));
        }
        let z = a.complex_eigenvalues();
        let mut poles = Vec::new();
        for zk in z.iter() {
            if zk.im <= 0.0 || zk.norm() <= 0.0 {
                continue;
            }
            let s = zk.ln() / self.dt_s;
            poles.push(Pole {
                decay_per_s: -s.re,
                omega_rad_s: s.im,
            });
        }
        poles.sort_by(|a, b| a.omega_rad_s.total_cmp(&b.omega_rad_s));
        Ok(poles)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn two_shared_poles_from_two_channels() {
        let dt = 1.0 / 30.0;
        let p1 = Pole::from_modal(0.9, 0.002);
        let p2 = Pole::from_modal(1.6, 0.004);
        let ch = |a1: f64, a2: f64, off: f64| -> Vec<f64> {
            (0..400)
                .map(|i| {
                    let t = i as f64 * dt;
                    off + a1 * (-p1.decay_per_s * t).exp() * (p1.omega_rad_s * t).cos()
                        + a2 * (-p2.decay_per_s * t).exp() * (p2.omega_rad_s * t + 1.0).cos()
                })
                .collect()
        };
        let poles = matrix_pencil(&[ch(0.05, 0.01, 0.3), ch(-0.02, 0.03, -1.0)], dt, 5).unwrap();
        assert_eq!(poles.len(), 2, "{poles:?}");
        // noise-free: exact to rounding
        assert!((poles[0].natural_frequency_hz() - 0.9).abs() < 1e-8);
        assert!((poles[1].damping_ratio() - 0.004).abs() < 1e-7);
        assert!((Pole::from_modal(1.3, 0.01).damping_ratio() - 0.01).abs() < 1e-15);
    }
}
