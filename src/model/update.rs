//! Model updating: the joint stiffnesses and joint damping ratios (masses
//! and lengths kept) that make the model's modes match the measured ones.
//!
//! The unknowns are x = (ln k_1 .. ln k_n, ln xi_1 .. ln xi_n) (positive by
//! construction, steps relative). Each measured mode gives up to two
//! residuals, (f_model - f_measured) / sigma_f and (zeta_model -
//! zeta_measured) / sigma_zeta, where the model's values come from a
//! caller's predictor (in `analyze`: the frequency at the measured amplitude
//! and posture, [`crate::analyze::predict`]). The weighted least-squares
//! problem is solved by Levenberg-Marquardt ([`crate::numeric::lm`]) with a
//! central-difference Jacobian; the covariance of x is (J^T J)^-1 at the
//! solution with J weighted by the measurement's sigma (not rescaled by the
//! residual: with as many modes as unknowns the residual is zero), and
//! std k = k std(ln k) (first order).
//!
//! **The posture's error is in the sigma.** The model is evaluated at a
//! measured posture P whose error (covariance Σ_P, rad², given by the
//! caller: in `analyze`, the modal fit's offset std and the detection's
//! systematic centroid error, [`crate::analyze::posture`]) moves every
//! prediction: with G = d(weighted residual)/dP at the solution, the
//! residuals' covariance is I + G Σ_P G^T instead of I, and the covariance
//! of x the sandwich A^-1 J^T (I + G Σ_P G^T) J A^-1, A = J^T J. At the
//! coupled postures of the thesis arm f1 and f2 move by +-0.6 % per degree
//! of Q2 in opposite directions: a posture error of 1e-3 deg moves k1 and
//! k2 by about one sigma of a well-measured mode, so leaving it out makes
//! the sigma too small (issue 13 point 6).
//!
//! **What the modes do not determine is not invented.** Before fitting, the
//! weighted Jacobian at the rig's values is decomposed: a direction of x
//! along which a change of the parameter by a factor e moves every
//! prediction by less than one sigma (eigenvalue of J^T J below 1), or any
//! direction beyond the number of residuals, is not determined by the
//! measurement. A parameter with more than [`UNDETERMINED_SHARE`] of its
//! unit vector in those directions is held at the rig's value and said so
//! (`determined = false`, std NaN): one mode seen on a coupled arm
//! determines neither stiffness alone (only a combination), however weak
//! the coupling (a stiffness fitted with the other held would carry the
//! other's error with it); one mode at a decoupled posture determines its
//! own joint's stiffness and nothing of the other's.

use super::arm::Arm;
use super::error::ModelError;
use crate::error::Result;
use crate::numeric::lm::{solve, LeastSquares, NormalEquations, Schedule, Step};
use nalgebra::{DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};

/// A parameter with more than this share of its unit vector in the
/// undetermined directions is held at the rig's value. A parameter kept
/// with share s moves by at most sqrt(s / (1 - s)) (here 1e-3) of a held
/// parameter's error (both in ln): 1e-4 for a held stiffness 10 % off,
/// under the measurement's sigma of a well-measured mode.
pub(crate) const UNDETERMINED_SHARE: f64 = 1e-6;

/// A determined damping ratio whose std exceeds this share of its value is
/// said to be poorly determined (`Warning::DampingPoorlyDetermined`): the
/// 2-sigma interval then reaches past 10 % of the value, the accuracy a lab
/// quotes a damping ratio to.
pub(crate) const DAMPING_RELATIVE_STD_LIMIT: f64 = 0.05;

/// Relative step of the central-difference Jacobian (in ln of a parameter).
const STEP: f64 = 1e-6;

/// A measured mode the model is updated to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ModeTarget {
    pub(crate) frequency_hz: f64,
    pub(crate) frequency_std_hz: f64,
    pub(crate) damping_ratio: f64,
    pub(crate) damping_ratio_std: f64,
}

/// The model's value for one [`ModeTarget`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ModePrediction {
    pub(crate) frequency_hz: f64,
    pub(crate) damping_ratio: f64,
}

/// The model's modes for a candidate arm at a posture (rad), one per
/// target, in target order.
pub(crate) type Predictor<'a> = &'a dyn Fn(&Arm, &[f64]) -> Result<Vec<ModePrediction>>;

/// The posture the model is evaluated at and the covariance of its error.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Posture<'a> {
    /// Joint angles (rad), base first.
    pub(crate) rad: &'a [f64],
    /// rad², n x n; None: the posture is taken as exact.
    pub(crate) covariance_rad2: Option<&'a DMatrix<f64>>,
}

/// Posture step of the central-difference posture Jacobian (rad).
pub(crate) const POSTURE_STEP_RAD: f64 = 1e-5;

/// The updated joint parameters (`report.json`'s `updated_model`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct UpdatedModel {
    /// Per joint, base first: the rig's parameters and the updated ones.
    pub joints: Vec<JointUpdate>,
    /// The measured modes used and the updated model's (at the measured
    /// amplitude), one per measured mode.
    pub modes: Vec<ModeUpdate>,
    /// Sum of squared weighted residuals at the solution.
    pub chi_square: f64,
    /// Residuals less the parameters fitted (the determined ones).
    pub degrees_of_freedom: i64,
}

/// One joint's parameters, before and after the update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointUpdate {
    /// Updated where determined, else the rig's.
    pub stiffness_nm_per_rad: f64,
    /// NaN (null in JSON) where not determined.
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub stiffness_std_nm_per_rad: f64,
    /// The stiffness std without the posture's error (the measured modes'
    /// sigma alone), for comparison.
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub stiffness_std_modes_only_nm_per_rad: f64,
    /// Whether the measured modes determine the joint's stiffness.
    pub stiffness_determined: bool,
    /// Updated where determined, else the rig's.
    pub damping_ratio: f64,
    /// NaN (null in JSON) where not determined.
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub damping_ratio_std: f64,
    /// Whether the measured modes determine the joint's damping ratio.
    pub damping_determined: bool,
    /// The rig's stiffness, for the side-by-side table.
    pub nominal_stiffness_nm_per_rad: f64,
    /// The rig's damping ratio.
    pub nominal_damping_ratio: f64,
    /// The std of the joint's angle in the posture the model was evaluated
    /// at (deg), carried into the stds above (NaN, null in JSON, where none
    /// was given).
    #[serde(deserialize_with = "crate::numeric::json_nan::nan_if_null")]
    pub posture_std_deg: f64,
}

/// One measured mode beside the updated model's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeUpdate {
    /// The measured natural frequency (Hz).
    pub measured_frequency_hz: f64,
    /// The updated model's frequency (Hz) at the measured amplitude.
    pub frequency_hz: f64,
    /// The updated model's damping ratio.
    pub damping_ratio: f64,
}

impl UpdatedModel {
    /// The one-based joints whose damping ratio is fitted but with a
    /// relative std over [`DAMPING_RELATIVE_STD_LIMIT`], and those stds.
    pub(crate) fn poorly_determined_damping(&self) -> (Vec<usize>, Vec<f64>) {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.damping_determined)
            .map(|(i, j)| (i + 1, j.damping_ratio_std / j.damping_ratio.abs()))
            .filter(|(_, rel)| rel.is_nan() || *rel > DAMPING_RELATIVE_STD_LIMIT)
            .unzip()
    }

    /// The rig's arm with the updated joint parameters.
    pub(crate) fn apply(&self, arm: &Arm) -> Arm {
        let mut a = arm.clone();
        for (l, j) in a.links.iter_mut().zip(&self.joints) {
            l.stiffness_nm_per_rad = j.stiffness_nm_per_rad;
            l.damping_ratio = j.damping_ratio;
        }
        a
    }
}

/// The weighted problem over the determined parameters `free` (indices
/// into the full x of 2n entries; the others held at `x0`).
struct Problem<'a> {
    arm: &'a Arm,
    targets: &'a [ModeTarget],
    predict: Predictor<'a>,
    posture_rad: &'a [f64],
    x0: DVector<f64>,
    free: Vec<usize>,
}

fn usable(v: f64, sd: f64) -> bool {
    v.is_finite() && sd.is_finite() && sd > 0.0
}

impl Problem<'_> {
    fn arm_at(&self, x: &DVector<f64>) -> Arm {
        let n = self.arm.dof();
        let mut full = self.x0.clone();
        for (c, &i) in self.free.iter().enumerate() {
            full[i] = x[c];
        }
        let mut a = self.arm.clone();
        for (i, l) in a.links.iter_mut().enumerate() {
            l.stiffness_nm_per_rad = full[i].exp();
            l.damping_ratio = full[n + i].exp();
        }
        a
    }

    /// Weighted residuals (model - measured) / sigma.
    fn residuals(&self, x: &DVector<f64>) -> Result<DVector<f64>> {
        self.residuals_at(x, self.posture_rad)
    }

    /// Weighted residuals with the model evaluated at `posture_rad`.
    fn residuals_at(&self, x: &DVector<f64>, posture_rad: &[f64]) -> Result<DVector<f64>> {
        let p = (self.predict)(&self.arm_at(x), posture_rad)?;
        if p.len() != self.targets.len() {
            return Err(ModelError::UpdateCount {
                predictions: p.len(),
                measured: self.targets.len(),
            }
            .into());
        }
        let mut r = Vec::new();
        for (t, m) in self.targets.iter().zip(&p) {
            if usable(t.frequency_hz, t.frequency_std_hz) {
                r.push((m.frequency_hz - t.frequency_hz) / t.frequency_std_hz);
            }
            if usable(t.damping_ratio, t.damping_ratio_std) {
                r.push((m.damping_ratio - t.damping_ratio) / t.damping_ratio_std);
            }
        }
        Ok(DVector::from_vec(r))
    }

    fn jacobian(&self, x: &DVector<f64>, rows: usize) -> Result<DMatrix<f64>> {
        let mut j = DMatrix::zeros(rows, x.len());
        for c in 0..x.len() {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[c] += STEP;
            xm[c] -= STEP;
            let d = (self.residuals(&xp)? - self.residuals(&xm)?) / (2.0 * STEP);
            j.set_column(c, &d);
        }
        Ok(j)
    }

    /// d(weighted residuals)/d(posture) at `x` (rows x n).
    fn posture_jacobian(&self, x: &DVector<f64>, rows: usize) -> Result<DMatrix<f64>> {
        let n = self.posture_rad.len();
        let mut g = DMatrix::zeros(rows, n);
        for c in 0..n {
            let (mut pp, mut pm) = (self.posture_rad.to_vec(), self.posture_rad.to_vec());
            pp[c] += POSTURE_STEP_RAD;
            pm[c] -= POSTURE_STEP_RAD;
            let d = (self.residuals_at(x, &pp)? - self.residuals_at(x, &pm)?)
                / (2.0 * POSTURE_STEP_RAD);
            g.set_column(c, &d);
        }
        Ok(g)
    }
}

/// The covariance of the free parameters: (J^T J)^-1 from the modes'
/// sigma alone, and the sandwich with the posture's covariance `sp`
/// carried through `g` (module docs). NaN where J^T J is singular.
fn covariances(
    j: &DMatrix<f64>,
    g: Option<&DMatrix<f64>>,
    sp: Option<&DMatrix<f64>>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let k = j.ncols();
    let Some(a_inv) = (j.transpose() * j).try_inverse() else {
        let nan = DMatrix::from_element(k, k, f64::NAN);
        return (nan.clone(), nan);
    };
    let with_posture = match (g, sp) {
        (Some(g), Some(sp)) => {
            let c = DMatrix::identity(j.nrows(), j.nrows()) + g * sp * g.transpose();
            &a_inv * j.transpose() * c * j * &a_inv
        }
        _ => a_inv.clone(),
    };
    (a_inv, with_posture)
}

impl LeastSquares<Dyn> for Problem<'_> {
    type Eval = Option<DVector<f64>>;

    fn evaluate(&self, x: &DVector<f64>) -> (f64, Self::Eval) {
        match self.residuals(x) {
            Ok(r) if r.iter().all(|v| v.is_finite()) => (r.norm_squared(), Some(r)),
            _ => (f64::INFINITY, None),
        }
    }

    fn normal_equations(&self, x: &DVector<f64>, r: Self::Eval) -> NormalEquations<Dyn> {
        let k = x.len();
        let fallback = NormalEquations {
            jtj: DMatrix::identity(k, k),
            rhs: DVector::zeros(k),
        };
        let Some(r) = r else { return fallback };
        match self.jacobian(x, r.len()) {
            Ok(j) if j.iter().all(|v| v.is_finite()) => NormalEquations {
                jtj: j.transpose() * &j,
                rhs: -(j.transpose() * r),
            },
            _ => fallback,
        }
    }

    fn converged(&self, step: &Step<'_, Dyn>) -> bool {
        step.delta.amax() < 1e-10 || step.cost_before - step.cost_after < 1e-12
    }
}

/// Which of the 2n parameters the weighted Jacobian `j` determines.
pub(crate) fn determined(j: &DMatrix<f64>) -> Vec<bool> {
    let p = j.ncols();
    let eig = (j.transpose() * j).symmetric_eigen();
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    // directions beyond the number of residuals, and weak ones, are null
    let null: Vec<usize> = order
        .iter()
        .enumerate()
        .filter(|&(rank, &k)| rank >= j.nrows() || eig.eigenvalues[k] < 1.0)
        .map(|(_, &k)| k)
        .collect();
    (0..p)
        .map(|i| {
            let share: f64 = null.iter().map(|&k| eig.eigenvectors[(i, k)].powi(2)).sum();
            share <= UNDETERMINED_SHARE
        })
        .collect()
}

/// Update the joint stiffnesses and damping ratios of `arm` to the measured
/// modes `targets`, the model's modes given by `predict`.
pub(crate) fn update_model(
    arm: &Arm,
    targets: &[ModeTarget],
    predict: Predictor<'_>,
    posture: Posture<'_>,
) -> Result<UpdatedModel> {
    let n = arm.dof();
    let x0 = DVector::from_iterator(
        2 * n,
        arm.links
            .iter()
            .map(|l| l.stiffness_nm_per_rad.ln())
            .chain(arm.links.iter().map(|l| l.damping_ratio.max(1e-6).ln())),
    );
    let mut problem = Problem {
        arm,
        targets,
        predict,
        posture_rad: posture.rad,
        x0: x0.clone(),
        free: (0..2 * n).collect(),
    };
    let r0 = problem.residuals(&x0)?;
    let j0 = problem.jacobian(&x0, r0.len())?;
    let det = determined(&j0);
    problem.free = (0..2 * n).filter(|&i| det[i]).collect();
    let start = DVector::from_iterator(problem.free.len(), problem.free.iter().map(|&i| x0[i]));
    let (x, cov_modes, cov) = if problem.free.is_empty() {
        (start, DMatrix::zeros(0, 0), DMatrix::zeros(0, 0))
    } else {
        let schedule = Schedule {
            max_iterations: 40,
            ..Schedule::default()
        };
        let out = solve(&problem, start, &schedule);
        let r = problem.residuals(&out.x)?;
        let j = problem.jacobian(&out.x, r.len())?;
        let g = match posture.covariance_rad2 {
            Some(_) => Some(problem.posture_jacobian(&out.x, r.len())?),
            None => None,
        };
        let (cm, c) = covariances(&j, g.as_ref(), posture.covariance_rad2);
        (out.x, cm, c)
    };
    let mut sd = vec![f64::NAN; 2 * n];
    let mut sd_modes = vec![f64::NAN; 2 * n];
    for (c, &i) in problem.free.iter().enumerate() {
        sd[i] = cov[(c, c)].max(0.0).sqrt();
        sd_modes[i] = cov_modes[(c, c)].max(0.0).sqrt();
    }
    let updated = problem.arm_at(&x);
    let r = problem.residuals(&x)?;
    let pred = predict(&updated, posture.rad)?;
    let joints = joint_rows(arm, &updated, &det, &sd, &sd_modes, &posture);
    let modes = targets
        .iter()
        .zip(&pred)
        .map(|(t, p)| ModeUpdate {
            measured_frequency_hz: t.frequency_hz,
            frequency_hz: p.frequency_hz,
            damping_ratio: p.damping_ratio,
        })
        .collect();
    Ok(UpdatedModel {
        joints,
        modes,
        chi_square: r.norm_squared(),
        degrees_of_freedom: r.len() as i64 - problem.free.len() as i64,
    })
}

/// The joints' rows of an update: `updated`'s stiffnesses and (where
/// determined, `det[n + i]`) damping ratios, their stds from the relative
/// stds `sd` (of ln k then ln xi) and `sd_modes` (the modes' sigma alone),
/// beside the rig's `arm`, with the posture's std per joint.
fn joint_rows(
    arm: &Arm,
    updated: &Arm,
    det: &[bool],
    sd: &[f64],
    sd_modes: &[f64],
    posture: &Posture<'_>,
) -> Vec<JointUpdate> {
    let n = arm.dof();
    let k: Vec<f64> = updated
        .links
        .iter()
        .map(|l| l.stiffness_nm_per_rad)
        .collect();
    // a damping parameter held keeps the rig's value exactly (even 0)
    let z: Vec<f64> = (0..n)
        .map(|i| {
            if det[n + i] {
                updated.links[i].damping_ratio
            } else {
                arm.links[i].damping_ratio
            }
        })
        .collect();
    (0..n)
        .map(|i| JointUpdate {
            stiffness_nm_per_rad: k[i],
            stiffness_std_nm_per_rad: k[i] * sd[i],
            stiffness_std_modes_only_nm_per_rad: k[i] * sd_modes[i],
            stiffness_determined: det[i],
            damping_ratio: z[i],
            damping_ratio_std: z[i] * sd[n + i],
            damping_determined: det[n + i],
            nominal_stiffness_nm_per_rad: arm.links[i].stiffness_nm_per_rad,
            nominal_damping_ratio: arm.links[i].damping_ratio,
            posture_std_deg: match posture.covariance_rad2 {
                Some(c) if i < posture.rad.len() => c[(i, i)].max(0.0).sqrt().to_degrees(),
                _ => f64::NAN,
            },
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model::modes::modal_model;

    fn linear(arm: &Arm, q: &[f64], modes: &[usize]) -> Result<Vec<ModePrediction>> {
        let m = modal_model(arm, q)?;
        Ok(modes
            .iter()
            .map(|&j| ModePrediction {
                frequency_hz: m.modes[j].natural_frequency_hz,
                damping_ratio: m.modes[j].damping_ratio,
            })
            .collect())
    }

    fn exact(q: &[f64]) -> Posture<'_> {
        Posture {
            rad: q,
            covariance_rad2: None,
        }
    }

    fn targets(truth: &Arm, q: &[f64], modes: &[usize]) -> Vec<ModeTarget> {
        linear(truth, q, modes)
            .unwrap()
            .into_iter()
            .map(|p| ModeTarget {
                frequency_hz: p.frequency_hz,
                frequency_std_hz: 1e-4 * p.frequency_hz,
                damping_ratio: p.damping_ratio,
                damping_ratio_std: 0.03 * p.damping_ratio,
            })
            .collect()
    }

    fn arms() -> (Arm, Arm) {
        let nominal = Arm::uniform(2, Arm::thesis_link());
        let mut truth = nominal.clone();
        truth.links[0].stiffness_nm_per_rad *= 1.1;
        truth.links[1].stiffness_nm_per_rad *= 0.92;
        truth.links[0].damping_ratio = 0.0025;
        truth.links[1].damping_ratio = 0.0013;
        (nominal, truth)
    }

    /// Both modes of a coupled posture determine all four parameters.
    #[test]
    fn two_modes_recover_the_true_joints() {
        let (nominal, truth) = arms();
        let q = [0.0, 1.7];
        let t = targets(&truth, &q, &[0, 1]);
        let u = update_model(&nominal, &t, &|a, q| linear(a, q, &[0, 1]), exact(&q)).unwrap();
        assert!(u.joints.iter().all(|j| j.stiffness_determined), "{u:?}");
        assert!(u.joints.iter().all(|j| j.damping_determined), "{u:?}");
        for i in 0..2 {
            let (k, kt) = (
                u.joints[i].stiffness_nm_per_rad,
                truth.links[i].stiffness_nm_per_rad,
            );
            assert!(((k - kt) / kt).abs() < 1e-6, "k{i}: {k} vs {kt}");
            let (z, zt) = (u.joints[i].damping_ratio, truth.links[i].damping_ratio);
            assert!(((z - zt) / zt).abs() < 1e-4, "xi{i}: {z} vs {zt}");
            assert!(u.joints[i].stiffness_std_nm_per_rad > 0.0);
        }
        assert!(u.chi_square < 1e-6, "{}", u.chi_square);
    }

    /// One mode on a coupled arm determines neither stiffness alone: both
    /// held at the rig's values, not invented.
    #[test]
    fn one_mode_of_a_coupled_arm_determines_no_single_stiffness() {
        let (nominal, truth) = arms();
        let q = [0.0, 1.7];
        let t = targets(&truth, &q, &[0]);
        let u = update_model(&nominal, &t, &|a, q| linear(a, q, &[0]), exact(&q)).unwrap();
        assert_eq!(u.joints.len(), 2, "{u:?}");
        for j in &u.joints {
            assert!(!j.stiffness_determined, "{u:?}");
            assert_eq!(j.stiffness_nm_per_rad, j.nominal_stiffness_nm_per_rad);
            assert!(j.stiffness_std_nm_per_rad.is_nan());
        }
    }

    /// The posture's share of the stiffness std is the stiffness's
    /// first-order response to a posture error: a fit at a posture off by
    /// d from the one the modes were measured at moves ln k by as much as
    /// the covariance built from Σ_P = d d^T says.
    #[test]
    fn a_posture_error_moves_the_stiffness_as_its_covariance_says() {
        let (nominal, truth) = arms();
        let q = [0.0, 1.7];
        let d = [3e-5, -5e-5];
        let measured_at = [q[0] + d[0], q[1] + d[1]];
        let t = targets(&truth, &measured_at, &[0, 1]);
        let predict = |a: &Arm, q: &[f64]| linear(a, q, &[0, 1]);
        let off = update_model(&nominal, &t, &predict, exact(&q)).unwrap();
        let cov = DMatrix::from_fn(2, 2, |i, j| d[i] * d[j]);
        let with = Posture {
            rad: &q,
            covariance_rad2: Some(&cov),
        };
        let v = update_model(&nominal, &t, &predict, with).unwrap();
        for i in 0..2 {
            let moved =
                (off.joints[i].stiffness_nm_per_rad / truth.links[i].stiffness_nm_per_rad).ln();
            let k = v.joints[i].stiffness_nm_per_rad;
            let sd = v.joints[i].stiffness_std_nm_per_rad / k;
            let sd_modes = v.joints[i].stiffness_std_modes_only_nm_per_rad / k;
            let posture_part = (sd * sd - sd_modes * sd_modes).sqrt();
            assert!(
                moved.abs() > 1e-6,
                "joint {i}: the posture error moved k by {moved}"
            );
            assert!(
                (posture_part - moved.abs()).abs() < 0.02 * moved.abs(),
                "joint {i}: moved {moved}, covariance says {posture_part}"
            );
        }
        assert!((v.joints[1].posture_std_deg - 5e-5f64.to_degrees()).abs() < 1e-12);
    }

    /// A damping ratio the modes pin only loosely is fitted but named: with
    /// mode 1's damping measured to 3 % both joints' are within the limit;
    /// measured to 20 %, the joint it shows in is poorly determined.
    #[test]
    fn a_loosely_measured_damping_is_named() {
        let (nominal, truth) = arms();
        let q = [0.0, 1.7];
        let predict = |a: &Arm, q: &[f64]| linear(a, q, &[0, 1]);
        let mut t = targets(&truth, &q, &[0, 1]);
        let u = update_model(&nominal, &t, &predict, exact(&q)).unwrap();
        assert_eq!(
            u.poorly_determined_damping().0,
            Vec::<usize>::new(),
            "{u:?}"
        );
        t[0].damping_ratio_std *= 20.0 / 3.0;
        let u = update_model(&nominal, &t, &predict, exact(&q)).unwrap();
        let (joints, rel) = u.poorly_determined_damping();
        assert!(!joints.is_empty(), "{u:?}");
        for (j, r) in joints.iter().zip(&rel) {
            let i = j - 1;
            assert!(*r > DAMPING_RELATIVE_STD_LIMIT);
            let want = u.joints[i].damping_ratio_std / u.joints[i].damping_ratio;
            assert!((r - want).abs() < 1e-12);
        }
        assert!(u.joints.iter().all(|j| j.damping_determined), "{u:?}");
    }

    /// At the decoupling posture one mode is one joint: its stiffness is
    /// determined, the other joint's is not.
    #[test]
    fn one_mode_at_the_decoupled_posture_determines_its_own_joint() {
        let (nominal, truth) = arms();
        let q2 = crate::model::decouple::two_link_decoupling_q2(&nominal).unwrap();
        let q = [0.0, q2];
        let t = targets(&truth, &q, &[0]);
        let u = update_model(&nominal, &t, &|a, q| linear(a, q, &[0]), exact(&q)).unwrap();
        let determined: Vec<bool> = u.joints.iter().map(|j| j.stiffness_determined).collect();
        assert_eq!(determined, vec![true, false], "{u:?}");
        let k = u.joints[0].stiffness_nm_per_rad;
        let kt = truth.links[0].stiffness_nm_per_rad;
        assert!(((k - kt) / kt).abs() < 1e-5, "{k} vs {kt}");
        assert_eq!(
            u.joints[1].stiffness_nm_per_rad,
            nominal.links[1].stiffness_nm_per_rad
        );
    }
}
