//! Decoupling postures: where the inertia matrix is diagonal (thesis 2.3,
//! A3.7, Appendix V). Closed form for two links; a multi-start
//! Levenberg-Marquardt solver for any n, optionally freeing one link length.

use super::arm::Arm;
use super::error::ModelError;
use super::inertia::{coupling_index, mass_matrix};
use crate::error::Result;
use crate::numeric::lm;
use nalgebra::{DMatrix, DVector, Dyn};
use serde::Serialize;

/// Residual normalised off-diagonal terms below this count as "diagonal".
pub(crate) const DIAGONAL_TOLERANCE: f64 = 1e-9;

/// What the decoupling solver found.
#[derive(Debug, Clone, Serialize)]
pub struct Decoupling {
    /// Every distinct decoupling posture found (degrees, wrapped to (-180, 180]);
    /// when none decouples, the single best posture.
    pub postures_deg: Vec<Vec<f64>>,
    /// Largest |M_ij| (kg m^2, i != j) over the reported postures.
    pub(crate) max_offdiagonal: f64,
    /// Largest |M_ij| / sqrt(M_ii M_jj) over the reported postures.
    pub coupling_index: f64,
    /// The solved link length when a length was freed.
    pub length_m: Option<f64>,
    /// Whether the reported postures make M diagonal (to DIAGONAL_TOLERANCE).
    pub decoupled: bool,
    /// One sentence for people.
    pub(crate) message: String,
}

/// The closed form for two links: M12 = M22 + B cos Q2 = 0, so
/// Q2 = acos(-M22 / B) with B = a1 (m2 l2 + m_payload a2). For the thesis arm
/// this is acos(-(I2 + m2 l2^2) / (m2 a1 l2)) = 131.38 deg (A3.7, with the
/// misprinted m2^2 corrected). Returns the solution in (0, pi), or None.
pub fn two_link_decoupling_q2(arm: &Arm) -> Option<f64> {
    if arm.dof() != 2 {
        return None;
    }
    let m90 = mass_matrix(arm, &[0.0, std::f64::consts::FRAC_PI_2]);
    let m0 = mass_matrix(arm, &[0.0, 0.0]);
    let m22 = m90[(1, 1)];
    let b = m0[(0, 1)] - m90[(0, 1)];
    let c = -m22 / b;
    if c.abs() <= 1.0 {
        Some(c.acos())
    } else {
        None
    }
}

fn wrap_deg(v: f64) -> f64 {
    let mut w = v % 360.0;
    if w <= -180.0 {
        w += 360.0;
    }
    if w > 180.0 {
        w -= 360.0;
    }
    w
}

struct Problem<'a> {
    arm: &'a Arm,
    q1: f64,
    /// zero-based link whose length is free
    free_link: Option<usize>,
}

impl Problem<'_> {
    fn unknowns(&self) -> usize {
        self.arm.dof() - 1 + usize::from(self.free_link.is_some())
    }

    /// x = [Q2..Qn (rad), s] with the free length a = a0 10^tanh(s): the
    /// search stays within a factor of ten of the rig's length (a longer or
    /// shorter link is not the same arm, and an unbounded length lets the
    /// normalised off-diagonal terms vanish at infinity).
    fn arm_at(&self, x: &[f64]) -> (Arm, Vec<f64>) {
        let mut arm = self.arm.clone();
        if let Some(l) = self.free_link {
            arm.links[l].length_m *= 10f64.powf(x[self.arm.dof() - 1].tanh());
            // keep the centroid on the link
            arm.links[l].centroid_m = arm.links[l].centroid_m.min(arm.links[l].length_m);
        }
        let mut p = vec![self.q1];
        p.extend_from_slice(&x[..self.arm.dof() - 1]);
        (arm, p)
    }

    fn residuals(&self, x: &[f64]) -> Vec<f64> {
        let (arm, p) = self.arm_at(x);
        let m = mass_matrix(&arm, &p);
        let n = m.nrows();
        let mut r = Vec::with_capacity(n * (n - 1) / 2);
        for i in 0..n {
            for j in (i + 1)..n {
                r.push(m[(i, j)] / (m[(i, i)] * m[(j, j)]).sqrt());
            }
        }
        r
    }
}

fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum()
}

/// The decoupling solver's damping schedule: `lambda (1 + jtj_dd)` from
/// 1e-3, x10 up and x0.3 down to 1e-12, LU, 200 iterations of up to 20
/// trials, a trial accepted when its cost is lower, done at a cost of 1e-30.
const SCHEDULE: lm::Schedule = lm::Schedule {
    initial_lambda: 1e-3,
    raise: 10.0,
    relax: lm::Relax::MultiplyBy(0.3),
    min_lambda: 1e-12,
    max_iterations: 200,
    max_trials: 20,
    damping: lm::Damping::OnePlusDiagonal,
    factorization: lm::Factorization::Lu,
    acceptance: lm::Acceptance::Lower,
    cost_target: Some(1e-30),
};

impl lm::LeastSquares<Dyn> for Problem<'_> {
    /// The residuals at the point (the gradient needs them).
    type Eval = Vec<f64>;

    fn evaluate(&self, x: &DVector<f64>) -> (f64, Vec<f64>) {
        let r = self.residuals(x.as_slice());
        (norm2(&r), r)
    }

    /// A central-difference Jacobian; rhs = -J^T r.
    fn normal_equations(&self, x: &DVector<f64>, r: Vec<f64>) -> lm::NormalEquations<Dyn> {
        let nx = x.len();
        let nr = r.len();
        let mut jac = DMatrix::zeros(nr, nx);
        for k in 0..nx {
            let h = 1e-7;
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[k] += h;
            xm[k] -= h;
            let (rp, rm) = (self.residuals(xp.as_slice()), self.residuals(xm.as_slice()));
            for i in 0..nr {
                jac[(i, k)] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let rv = DVector::from_column_slice(&r);
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * rv;
        lm::NormalEquations { jtj, rhs: -g }
    }

    fn converged(&self, s: &lm::Step<'_, Dyn>) -> bool {
        s.delta.norm() < 1e-14
    }
}

/// Levenberg-Marquardt from `x`: the unknowns and the cost where it stopped.
fn levenberg_marquardt(pb: &Problem, x: Vec<f64>) -> (Vec<f64>, f64) {
    let out = lm::solve(pb, DVector::from_vec(x), &SCHEDULE);
    (out.x.as_slice().to_vec(), out.cost)
}

/// The solver's deterministic starts for `angles` joint angles (`nx`
/// unknowns): a grid for few angles, a low-discrepancy set otherwise; with
/// a free length, each start at three length parameters.
fn starts(angles: usize, nx: usize, with_length: bool) -> Vec<Vec<f64>> {
    let per_axis: usize = match angles {
        1 => 24,
        2 => 12,
        _ => 0,
    };
    let mut starts: Vec<Vec<f64>> = Vec::new();
    if per_axis > 0 {
        let total = per_axis.pow(angles as u32);
        for idx in 0..total {
            let mut x = Vec::with_capacity(nx);
            let mut rem = idx;
            for _ in 0..angles {
                let k = rem % per_axis;
                rem /= per_axis;
                x.push(
                    -std::f64::consts::PI
                        + (k as f64 + 0.5) * std::f64::consts::TAU / per_axis as f64,
                );
            }
            starts.push(x);
        }
    } else {
        // Halton sequence in `angles` dimensions
        let primes = [2u32, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
        for i in 1..=400u32 {
            let x = (0..angles)
                .map(|d| {
                    let b = primes[d % primes.len()];
                    let (mut f, mut r, mut k) = (1.0, 0.0, i);
                    while k > 0 {
                        f /= b as f64;
                        r += f * (k % b) as f64;
                        k /= b;
                    }
                    -std::f64::consts::PI + r * std::f64::consts::TAU
                })
                .collect();
            starts.push(x);
        }
    }
    if with_length {
        let mut with_len = Vec::new();
        for s in &starts {
            for ls in [-0.5, 0.0, 0.5] {
                let mut x = s.clone();
                x.push(ls);
                with_len.push(x);
            }
        }
        starts = with_len;
    }
    starts
}

/// Find the postures (and optionally the length of link `solve_length`,
/// zero-based) that make M diagonal. `q1_rad` is the base angle to report
/// (M does not depend on it).
pub fn decouple(arm: &Arm, q1_rad: f64, solve_length: Option<usize>) -> Result<Decoupling> {
    let n = arm.dof();
    if let Some(l) = solve_length {
        if l >= n {
            return Err(ModelError::NoSuchLink {
                link: l + 1,
                links: n,
            }
            .into());
        }
    }
    if n == 1 {
        return Ok(Decoupling {
            postures_deg: vec![vec![q1_rad.to_degrees()]],
            max_offdiagonal: 0.0,
            coupling_index: 0.0,
            length_m: solve_length.map(|l| arm.links[l].length_m),
            decoupled: true,
            message: "a single joint is always decoupled".into(),
        });
    }
    let pb = Problem {
        arm,
        q1: q1_rad,
        free_link: solve_length,
    };
    let (found, best) = search(&pb, n - 1, solve_length.is_some());
    if !found.is_empty() {
        let (postures, abs, idx, lengths) = summarise(&pb, &found, solve_length);
        let length = lengths.first().copied();
        let message = match length {
            Some(l) => {
                let spread = lengths.iter().fold(0.0_f64, |s, v| s.max((v - l).abs()));
                let mut m = format!(
                    "M is diagonal at {} posture(s) with link {} {l:.6} m long",
                    postures.len(),
                    solve_length.map_or(0, |v| v + 1)
                );
                if spread > 1e-9 {
                    m.push_str(&format!(" (the postures need lengths {lengths:?})"));
                }
                m
            }
            None => format!("M is diagonal at {} posture(s)", postures.len()),
        };
        return Ok(Decoupling {
            postures_deg: postures,
            max_offdiagonal: abs,
            coupling_index: idx,
            length_m: length,
            decoupled: true,
            message,
        });
    }
    let x = best.ok_or(ModelError::DecouplingNoStart)?;
    let (postures, abs, idx, lengths) = summarise(&pb, &[x], solve_length);
    Ok(Decoupling {
        postures_deg: postures,
        max_offdiagonal: abs,
        coupling_index: idx,
        length_m: lengths.first().copied(),
        decoupled: false,
        message: format!(
            "no posture makes M diagonal: the best leaves a coupling index of {idx:.4} \
             (largest |M_ij| = {abs:.3e} kg m^2)"
        ),
    })
}

/// Solve from every start: the distinct solutions that make M diagonal
/// (sorted by their wrapped angles) and the lowest-cost end point.
fn search(pb: &Problem, angles: usize, with_length: bool) -> (Vec<Vec<f64>>, Option<Vec<f64>>) {
    let starts = starts(angles, pb.unknowns(), with_length);
    // distinct solutions: (wrapped angles in degrees, full unknown vector)
    let mut found: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    let mut best: Option<(Vec<f64>, f64)> = None;
    for s in starts {
        let (x, cost) = levenberg_marquardt(pb, s);
        if best.as_ref().is_none_or(|(_, c)| cost < *c) {
            best = Some((x.clone(), cost));
        }
        if cost.sqrt() < DIAGONAL_TOLERANCE {
            let key: Vec<f64> = x[..angles]
                .iter()
                .map(|v| wrap_deg(v.to_degrees()))
                .collect();
            let dup = found.iter().any(|(k, _)| {
                k.iter().zip(&key).all(|(a, b)| {
                    let d = (a - b).abs();
                    d.min(360.0 - d) < 1e-5
                })
            });
            if !dup {
                found.push((key, x));
            }
        }
    }
    found.sort_by(|a, b| {
        a.0.iter()
            .zip(&b.0)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    (
        found.into_iter().map(|(_, x)| x).collect(),
        best.map(|(x, _)| x),
    )
}

/// The postures (wrapped degrees) of the solutions `xs`, the largest
/// off-diagonal |M_ij| and coupling index among them, and the solved link
/// lengths.
fn summarise(
    pb: &Problem,
    xs: &[Vec<f64>],
    solve_length: Option<usize>,
) -> (Vec<Vec<f64>>, f64, f64, Vec<f64>) {
    let n = pb.arm.dof();
    let mut postures = Vec::new();
    let (mut worst_abs, mut worst_idx): (f64, f64) = (0.0, 0.0);
    let mut lengths = Vec::new();
    for x in xs {
        let (a, p) = pb.arm_at(x);
        let m = mass_matrix(&a, &p);
        for i in 0..n {
            for j in (i + 1)..n {
                worst_abs = worst_abs.max(m[(i, j)].abs());
            }
        }
        worst_idx = worst_idx.max(coupling_index(&m));
        if let Some(l) = solve_length {
            lengths.push(a.links[l].length_m);
        }
        postures.push(p.iter().map(|v| wrap_deg(v.to_degrees())).collect());
    }
    (postures, worst_abs, worst_idx, lengths)
}
