//! Linear modes about a posture: K v = w^2 M v (generalized symmetric
//! eigenproblem via Cholesky, not eig(inv(M) K)), and damped modal
//! frequencies and damping ratios from the first-order state matrix.

use super::arm::Arm;
use super::error::ModelError;
use super::inertia::mass_matrix;
use crate::error::Result;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// One mode of the linearised arm.
#[derive(Debug, Clone, Serialize)]
pub struct Mode {
    /// Undamped natural frequency (Hz): sqrt of the eigenvalue of
    /// K v = w^2 M v over 2 pi.
    pub natural_frequency_hz: f64,
    /// The same, rad/s.
    pub natural_frequency_rad_s: f64,
    /// Imaginary part of the state-matrix eigenvalue / 2 pi.
    pub(crate) damped_frequency_hz: f64,
    /// |lambda| / 2 pi of the state-matrix eigenvalue: the natural
    /// frequency a damped-sinusoid fit of a free decay measures
    /// (hypot(decay, damped angular frequency)). It equals
    /// `natural_frequency_hz` when the damping is proportional; the arm's
    /// joint damping is not, and the two differ at second order in the
    /// damping, |lambda_i| / w_i - 1 ~ 1/2 sum_j c_ij^2 / (w_j^2 - w_i^2)
    /// (c: the damping matrix in mass-normalised modal coordinates), up to
    /// ~2e-5 on lab-like arms.
    pub pole_natural_frequency_hz: f64,
    /// -Re(lambda) / |lambda| of the state-matrix eigenvalue.
    pub damping_ratio: f64,
    /// Undamped shape, mass-normalised (v^T M v = 1), largest entry positive.
    pub shape: Vec<f64>,
}

/// M, K, C at a posture and the modes sorted by frequency.
#[derive(Debug, Clone, Serialize)]
pub struct ModalModel {
    /// The posture (deg), base joint first.
    pub posture_deg: Vec<f64>,
    /// M (kg m²), row by row.
    pub mass_matrix: Vec<Vec<f64>>,
    /// K (N m/rad), row by row: diag(k_i).
    pub stiffness_matrix: Vec<Vec<f64>>,
    /// C (N m s/rad), row by row: diag(2 xi_i sqrt(M_ii k_i)).
    pub damping_matrix: Vec<Vec<f64>>,
    /// The modes, lowest natural frequency first.
    pub modes: Vec<Mode>,
}

/// K = diag(k_i).
pub(crate) fn stiffness_matrix(arm: &Arm) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_iterator(
        arm.dof(),
        arm.links.iter().map(|l| l.stiffness_nm_per_rad),
    ))
}

/// C = diag(2 xi_i sqrt(M_ii(Q) K_ii)), evaluated at the posture and held
/// constant (thesis 2.17).
pub(crate) fn damping_matrix(arm: &Arm, m: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_iterator(
        arm.dof(),
        arm.links
            .iter()
            .enumerate()
            .map(|(i, l)| 2.0 * l.damping_ratio * (m[(i, i)] * l.stiffness_nm_per_rad).sqrt()),
    ))
}

fn to_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Undamped natural frequencies (rad/s, ascending) and mass-normalised shapes
/// (columns) of K v = w^2 M v.
pub(crate) fn undamped_modes(
    m: &DMatrix<f64>,
    k: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>)> {
    let n = m.nrows();
    let chol = m
        .clone()
        .cholesky()
        .ok_or(ModelError::InertiaNotPositiveDefinite)?;
    let l = chol.l();
    let linv = l
        .clone()
        .try_inverse()
        .ok_or(ModelError::SingularCholesky)?;
    let a = &linv * k * linv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    let eig = a.symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let mut freqs = Vec::with_capacity(n);
    let mut shapes = DMatrix::zeros(n, n);
    let linv_t = linv.transpose();
    for (col, &i) in order.iter().enumerate() {
        let w2 = eig.eigenvalues[i];
        if w2 <= 0.0 {
            return Err(ModelError::NonPositiveEigenvalue { w2 }.into());
        }
        freqs.push(w2.sqrt());
        let mut v = &linv_t * eig.eigenvectors.column(i);
        // mass-normalise (v^T M v = 1 holds already up to rounding) and fix the sign
        let norm = (v.transpose() * m * &v)[(0, 0)].sqrt();
        v /= norm;
        let big = v
            .iter()
            .copied()
            .fold(0.0_f64, |b, x| if x.abs() > b.abs() { x } else { b });
        if big < 0.0 {
            v = -v;
        }
        shapes.set_column(col, &v);
    }
    Ok((freqs, shapes))
}

/// Eigenvalues of the state matrix [[0, I], [-M^-1 K, -M^-1 C]] with positive
/// imaginary part, ascending in |lambda|.
pub(crate) fn damped_poles(
    m: &DMatrix<f64>,
    k: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<Vec<nalgebra::Complex<f64>>> {
    let n = m.nrows();
    let lu = m.clone().lu();
    let mk = lu.solve(k).ok_or(ModelError::SingularInertia)?;
    let mc = lu.solve(c).ok_or(ModelError::SingularInertia)?;
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    for i in 0..n {
        a[(i, n + i)] = 1.0;
        for j in 0..n {
            a[(n + i, j)] = -mk[(i, j)];
            a[(n + i, n + j)] = -mc[(i, j)];
        }
    }
    let ev = a.complex_eigenvalues();
    let mut poles: Vec<_> = ev.iter().copied().filter(|z| z.im > 0.0).collect();
    poles.sort_by(|x, y| x.norm().total_cmp(&y.norm()));
    Ok(poles)
}

/// Modes of the arm linearised about `posture_rad`.
pub fn modal_model(arm: &Arm, posture_rad: &[f64]) -> Result<ModalModel> {
    if posture_rad.len() != arm.dof() {
        return Err(ModelError::PostureLength {
            given: posture_rad.len(),
            joints: arm.dof(),
        }
        .into());
    }
    if posture_rad.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::PostureNotFinite.into());
    }
    let m = mass_matrix(arm, posture_rad);
    let k = stiffness_matrix(arm);
    let c = damping_matrix(arm, &m);
    let (freqs, shapes) = undamped_modes(&m, &k)?;
    let poles = damped_poles(&m, &k, &c)?;
    let mut modes = Vec::with_capacity(freqs.len());
    for (i, w) in freqs.iter().enumerate() {
        // pair each undamped mode with the pole nearest in |lambda|
        let pole = poles
            .iter()
            .min_by(|a, b| (a.norm() - w).abs().total_cmp(&(b.norm() - w).abs()));
        let (damped_hz, pole_hz, zeta) = match pole {
            Some(p) => (
                p.im / std::f64::consts::TAU,
                p.norm() / std::f64::consts::TAU,
                -p.re / p.norm(),
            ),
            None => (f64::NAN, f64::NAN, f64::NAN),
        };
        modes.push(Mode {
            natural_frequency_hz: w / std::f64::consts::TAU,
            natural_frequency_rad_s: *w,
            damped_frequency_hz: damped_hz,
            pole_natural_frequency_hz: pole_hz,
            damping_ratio: zeta,
            shape: shapes.column(i).iter().copied().collect(),
        });
    }
    Ok(ModalModel {
        posture_deg: posture_rad.iter().map(|v| v.to_degrees()).collect(),
        mass_matrix: to_rows(&m),
        stiffness_matrix: to_rows(&k),
        damping_matrix: to_rows(&c),
        modes,
    })
}

/// Natural frequencies only (Hz, ascending): the fast path for sweeps.
pub fn natural_frequencies_hz(arm: &Arm, posture_rad: &[f64]) -> Result<Vec<f64>> {
    let m = mass_matrix(arm, posture_rad);
    let k = stiffness_matrix(arm);
    let (f, _) = undamped_modes(&m, &k)?;
    Ok(f.into_iter().map(|w| w / std::f64::consts::TAU).collect())
}
