//! Levenberg-Marquardt: damped Gauss-Newton steps on the normal equations,
//! with the damping schedule and the stop rules as data ([`Schedule`]) and
//! the problem behind a trait ([`LeastSquares`]).
//!
//! One iteration linearises the problem at the current point (J^T J and the
//! right-hand side), then tries steps `(J^T J + damping(lambda)) delta = rhs`,
//! raising lambda after every failed factorisation, inadmissible trial or
//! rejected cost, until a trial is accepted (lambda relaxed) or the trials
//! run out (the solver stops). It stops too when the problem says an
//! accepted step has converged, or the cost reaches
//! [`Schedule::cost_target`] before an iteration.
//!
//! The solver is generic over nalgebra's dimension: a problem with a fixed
//! number of unknowns works on stack matrices (`Const<8>` for the disk fit),
//! one sized at run time on heap ones (`Dyn`). The arithmetic is exactly the
//! loop each caller had before (same order of operations), so results are
//! bit-for-bit those of the hand-written loops it replaced.
//!
//! ```
//! use modecap::numeric::lm::{solve, LeastSquares, NormalEquations, Schedule};
//! use nalgebra::{Const, Matrix2, Vector2};
//!
//! /// Rosenbrock as least squares: r = (10 (y - x^2), 1 - x).
//! struct Rosenbrock;
//! impl LeastSquares<Const<2>> for Rosenbrock {
//!     type Eval = ();
//!     fn evaluate(&self, p: &Vector2<f64>) -> (f64, ()) {
//!         let r = [10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]];
//!         (r[0] * r[0] + r[1] * r[1], ())
//!     }
//!     fn normal_equations(&self, p: &Vector2<f64>, _: ()) -> NormalEquations<Const<2>> {
//!         // J = d r / d p: residuals driven to zero, rhs = -J^T r
//!         let j = Matrix2::new(-20.0 * p[0], 10.0, -1.0, 0.0);
//!         let r = Vector2::new(10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]);
//!         NormalEquations { jtj: j.transpose() * j, rhs: -(j.transpose() * r) }
//!     }
//! }
//! let out = solve(&Rosenbrock, Vector2::new(-1.2, 1.0), &Schedule::default());
//! assert!((out.x[0] - 1.0).abs() < 1e-9 && (out.x[1] - 1.0).abs() < 1e-9);
//! ```

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, DimMin, OMatrix, OVector};

/// The linearised problem at a point: a step `delta` solves
/// `(jtj + damping) delta = rhs`, and the trial point is `x + delta`.
///
/// With residuals r = data - model and J = d model / d x, `rhs = J^T r`;
/// with residuals r = f(x) to drive to zero and J = d f / d x, `rhs = -J^T r`.
#[derive(Debug, Clone)]
pub struct NormalEquations<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    /// J^T J (weighted, if the problem is).
    pub jtj: OMatrix<f64, D, D>,
    /// The right-hand side (see the type's documentation for the sign).
    pub rhs: OVector<f64, D>,
}

/// What is added to the diagonal of J^T J, given lambda.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Damping {
    /// Marquardt's scaling: `lambda * max(jtj_dd, floor)`.
    Scaled {
        /// The least diagonal entry used (keeps an unknown the cost does
        /// not depend on damped).
        floor: f64,
    },
    /// Levenberg's and Marquardt's together: `lambda * (1 + jtj_dd)`.
    OnePlusDiagonal,
}

/// How the damped normal equations are solved; a failed factorisation
/// counts as a rejected trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Factorization {
    /// Cholesky (the damped matrix must be positive definite).
    Cholesky,
    /// LU with partial pivoting.
    Lu,
}

/// How an accepted step lowers lambda (division and multiplication by the
/// reciprocal round differently, so both are kept).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Relax {
    /// `lambda / factor`.
    DivideBy(f64),
    /// `lambda * factor`.
    MultiplyBy(f64),
}

/// When a trial point replaces the current one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Acceptance {
    /// Its cost is finite and not above the current cost.
    NotWorse,
    /// Its cost is below the current cost.
    Lower,
}

/// The damping schedule and the stop rules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Lambda at the start.
    pub(crate) initial_lambda: f64,
    /// Lambda is multiplied by this after every failed trial.
    pub(crate) raise: f64,
    /// How lambda is lowered after an accepted trial ...
    pub(crate) relax: Relax,
    /// ... but not below this.
    pub(crate) min_lambda: f64,
    /// Most iterations (linearisations).
    pub(crate) max_iterations: usize,
    /// Most trials (lambda values) per iteration; when all fail, the solver stops.
    pub(crate) max_trials: usize,
    /// What lambda is scaled by on the diagonal.
    pub(crate) damping: Damping,
    /// How the damped normal equations are solved.
    pub(crate) factorization: Factorization,
    /// When a trial point is accepted.
    pub(crate) acceptance: Acceptance,
    /// Stop before an iteration when the cost is below this.
    pub(crate) cost_target: Option<f64>,
}

impl Default for Schedule {
    /// Marquardt-scaled damping from 1e-3, x10 up, /10 down to 1e-12, 200
    /// iterations of up to 30 trials, Cholesky, a trial accepted when not
    /// worse: the modal fit's schedule.
    fn default() -> Self {
        Schedule {
            initial_lambda: 1e-3,
            raise: 10.0,
            relax: Relax::DivideBy(10.0),
            min_lambda: 1e-12,
            max_iterations: 200,
            max_trials: 30,
            damping: Damping::Scaled { floor: 1e-300 },
            factorization: Factorization::Cholesky,
            acceptance: Acceptance::NotWorse,
            cost_target: None,
        }
    }
}

/// An accepted step, as the problem's convergence test sees it.
#[derive(Debug)]
pub struct Step<'a, D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    /// The point the step started from.
    pub from: &'a OVector<f64, D>,
    /// The step as solved (before [`LeastSquares::project`]).
    pub delta: &'a OVector<f64, D>,
    /// The cost at `from`.
    pub cost_before: f64,
    /// The cost at the accepted point.
    pub cost_after: f64,
}

/// A least-squares problem in the unknowns x.
pub trait LeastSquares<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    /// What an evaluation leaves for the linearisation at the same point
    /// (residuals, or the normal equations themselves when they come in the
    /// same pass); `()` if nothing.
    type Eval;
    /// The cost (sum of squared, possibly weighted, residuals) at `x`.
    fn evaluate(&self, x: &OVector<f64, D>) -> (f64, Self::Eval);
    /// The normal equations at `x`, which was last evaluated to `eval`.
    fn normal_equations(&self, x: &OVector<f64, D>, eval: Self::Eval) -> NormalEquations<D>;
    /// Move a trial point into the feasible set (clamp bounds); by default
    /// it stays as it is.
    fn project(&self, _trial: &mut OVector<f64, D>) {}
    /// Whether a trial point may be evaluated at all (an inadmissible one
    /// counts as a failed trial); by default every point may.
    fn admissible(&self, _trial: &OVector<f64, D>) -> bool {
        true
    }
    /// Whether an accepted step ends the solve; by default none does.
    fn converged(&self, _step: &Step<'_, D>) -> bool {
        false
    }

    /// Whether a step, solved but not yet tried, is so small that the
    /// solve ends with it taken untried: the trial's evaluation (the
    /// costliest part of an iteration) is saved, and the outcome's cost
    /// is that of the point the step left. By default none is. A problem
    /// says yes only for steps far below the accuracy it needs, for which
    /// [`LeastSquares::converged`] would say yes once the step is accepted.
    fn converged_untried(&self, _from: &OVector<f64, D>, _delta: &OVector<f64, D>) -> bool {
        false
    }
}

/// Where the solver stopped.
#[derive(Debug, Clone)]
pub struct Outcome<D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    /// Where the solver stopped: the last accepted point, or a last step
    /// taken untried from it.
    pub x: OVector<f64, D>,
    /// The cost at `x`; after a last step taken untried
    /// ([`LeastSquares::converged_untried`]), at the point before it.
    pub cost: f64,
    /// Iterations (linearisations) made.
    pub iterations: usize,
}

/// `a + damping(lambda)` solved for `rhs`, or None if the factorisation fails.
fn damped_step<D>(
    normal: &NormalEquations<D>,
    lambda: f64,
    schedule: &Schedule,
) -> Option<OVector<f64, D>>
where
    D: Dim + DimMin<D, Output = D>,
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    let jtj = &normal.jtj;
    let mut a = jtj.clone();
    for d in 0..jtj.nrows() {
        a[(d, d)] += match schedule.damping {
            Damping::Scaled { floor } => lambda * jtj[(d, d)].max(floor),
            Damping::OnePlusDiagonal => lambda * (1.0 + jtj[(d, d)]),
        };
    }
    match schedule.factorization {
        Factorization::Cholesky => a.cholesky().map(|ch| ch.solve(&normal.rhs)),
        Factorization::Lu => a.lu().solve(&normal.rhs),
    }
}

/// Minimise `problem` from `x0` with `schedule`.
pub fn solve<D, P>(problem: &P, x0: OVector<f64, D>, schedule: &Schedule) -> Outcome<D>
where
    D: Dim + DimMin<D, Output = D>,
    P: LeastSquares<D> + ?Sized,
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    let mut x = x0;
    let (mut cost, mut eval) = problem.evaluate(&x);
    let mut lambda = schedule.initial_lambda;
    let mut iterations = 0;
    for _ in 0..schedule.max_iterations {
        if schedule.cost_target.is_some_and(|t| cost < t) {
            break;
        }
        // a cancelled call stops here; its entry point returns no number
        if crate::progress::cancel_requested() {
            break;
        }
        iterations += 1;
        let normal = problem.normal_equations(&x, eval);
        let mut accepted = None;
        for _ in 0..schedule.max_trials {
            let Some(delta) = damped_step(&normal, lambda, schedule) else {
                lambda *= schedule.raise;
                continue;
            };
            let mut trial = &x + &delta;
            problem.project(&mut trial);
            if !problem.admissible(&trial) {
                lambda *= schedule.raise;
                continue;
            }
            if problem.converged_untried(&x, &delta) {
                return Outcome {
                    x: trial,
                    cost,
                    iterations,
                };
            }
            let (ct, et) = problem.evaluate(&trial);
            let ok = match schedule.acceptance {
                Acceptance::NotWorse => ct.is_finite() && ct <= cost,
                Acceptance::Lower => ct < cost,
            };
            if ok {
                let done = problem.converged(&Step {
                    from: &x,
                    delta: &delta,
                    cost_before: cost,
                    cost_after: ct,
                });
                lambda = match schedule.relax {
                    Relax::DivideBy(f) => lambda / f,
                    Relax::MultiplyBy(f) => lambda * f,
                }
                .max(schedule.min_lambda);
                accepted = Some((trial, ct, et, done));
                break;
            }
            lambda *= schedule.raise;
        }
        match accepted {
            Some((trial, ct, et, done)) => {
                x = trial;
                cost = ct;
                eval = et;
                if done {
                    break;
                }
            }
            None => break,
        }
    }
    Outcome {
        x,
        cost,
        iterations,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use nalgebra::{Const, DMatrix, DVector, Dyn, Matrix2, Vector2};
    use proptest::prelude::*;

    /// Rosenbrock as least squares: r = (10 (y - x^2), 1 - x), minimum 0 at (1, 1).
    struct Rosenbrock;

    impl Rosenbrock {
        fn residuals(p: &[f64]) -> [f64; 2] {
            [10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]]
        }
        fn jacobian(p: &[f64]) -> [[f64; 2]; 2] {
            [[-20.0 * p[0], 10.0], [-1.0, 0.0]]
        }
    }

    impl LeastSquares<Const<2>> for Rosenbrock {
        type Eval = [f64; 2];
        fn evaluate(&self, p: &Vector2<f64>) -> (f64, [f64; 2]) {
            let r = Self::residuals(p.as_slice());
            (r[0] * r[0] + r[1] * r[1], r)
        }
        fn normal_equations(&self, p: &Vector2<f64>, r: [f64; 2]) -> NormalEquations<Const<2>> {
            let j = Self::jacobian(p.as_slice());
            let j = Matrix2::new(j[0][0], j[0][1], j[1][0], j[1][1]);
            NormalEquations {
                jtj: j.transpose() * j,
                rhs: -(j.transpose() * Vector2::new(r[0], r[1])),
            }
        }
        fn converged(&self, s: &Step<'_, Const<2>>) -> bool {
            s.delta.norm() < 1e-14
        }
    }

    /// The same problem on heap matrices.
    struct RosenbrockDyn;

    impl LeastSquares<Dyn> for RosenbrockDyn {
        type Eval = [f64; 2];
        fn evaluate(&self, p: &DVector<f64>) -> (f64, [f64; 2]) {
            let r = Rosenbrock::residuals(p.as_slice());
            (r[0] * r[0] + r[1] * r[1], r)
        }
        fn normal_equations(&self, p: &DVector<f64>, r: [f64; 2]) -> NormalEquations<Dyn> {
            let j = Rosenbrock::jacobian(p.as_slice());
            let j = DMatrix::from_row_slice(2, 2, &[j[0][0], j[0][1], j[1][0], j[1][1]]);
            NormalEquations {
                jtj: j.transpose() * &j,
                rhs: -(j.transpose() * DVector::from_column_slice(&r)),
            }
        }
        fn converged(&self, s: &Step<'_, Dyn>) -> bool {
            s.delta.norm() < 1e-14
        }
    }

    /// y = a e^{-b t} on t = 0, 0.1, .., 3 (noise-free), unknowns (a, b).
    struct Exponential {
        t: Vec<f64>,
        y: Vec<f64>,
    }

    impl Exponential {
        fn new(a: f64, b: f64) -> Self {
            let t: Vec<f64> = (0..31).map(|i| i as f64 * 0.1).collect();
            let y = t.iter().map(|t| a * (-b * t).exp()).collect();
            Exponential { t, y }
        }
    }

    impl LeastSquares<Dyn> for Exponential {
        type Eval = ();
        fn evaluate(&self, p: &DVector<f64>) -> (f64, ()) {
            let c = self
                .t
                .iter()
                .zip(&self.y)
                .map(|(t, y)| (y - p[0] * (-p[1] * t).exp()).powi(2))
                .sum();
            (c, ())
        }
        fn normal_equations(&self, p: &DVector<f64>, _: ()) -> NormalEquations<Dyn> {
            let n = self.t.len();
            let mut j = DMatrix::zeros(n, 2);
            let mut r = DVector::zeros(n);
            for (i, (&t, &y)) in self.t.iter().zip(&self.y).enumerate() {
                let e = (-p[1] * t).exp();
                j[(i, 0)] = e;
                j[(i, 1)] = -p[0] * t * e;
                r[i] = y - p[0] * e;
            }
            NormalEquations {
                jtj: j.transpose() * &j,
                rhs: j.transpose() * r,
            }
        }
        fn converged(&self, s: &Step<'_, Dyn>) -> bool {
            s.delta.norm() < 1e-13
        }
    }

    #[test]
    fn rosenbrock_reaches_its_minimum_from_the_classic_start() {
        let out = solve(&Rosenbrock, Vector2::new(-1.2, 1.0), &Schedule::default());
        assert!((out.x[0] - 1.0).abs() < 1e-10, "{:?}", out.x);
        assert!((out.x[1] - 1.0).abs() < 1e-10, "{:?}", out.x);
        assert!(out.cost < 1e-20, "{}", out.cost);
        assert!(
            out.iterations > 5 && out.iterations < 200,
            "{}",
            out.iterations
        );
    }

    #[test]
    fn stack_and_heap_matrices_give_identical_iterates() {
        for schedule in [
            Schedule::default(),
            Schedule {
                damping: Damping::OnePlusDiagonal,
                factorization: Factorization::Lu,
                relax: Relax::MultiplyBy(0.3),
                acceptance: Acceptance::Lower,
                max_trials: 20,
                ..Schedule::default()
            },
        ] {
            let s = solve(&Rosenbrock, Vector2::new(-1.2, 1.0), &schedule);
            let d = solve(
                &RosenbrockDyn,
                DVector::from_column_slice(&[-1.2, 1.0]),
                &schedule,
            );
            assert_eq!(s.x.as_slice(), d.x.as_slice());
            assert_eq!(s.cost.to_bits(), d.cost.to_bits());
            assert_eq!(s.iterations, d.iterations);
        }
    }

    #[test]
    fn a_cost_target_stops_before_the_first_iteration() {
        let schedule = Schedule {
            cost_target: Some(1e-30),
            ..Schedule::default()
        };
        let out = solve(&Rosenbrock, Vector2::new(1.0, 1.0), &schedule);
        assert_eq!(out.iterations, 0);
        assert_eq!(out.x, Vector2::new(1.0, 1.0));
    }

    /// Projection and admissibility: a bound x <= 0.5 held by clamping, and
    /// trials beyond y > 2 refused; the solve ends on the bound.
    struct Bounded;

    impl LeastSquares<Const<2>> for Bounded {
        type Eval = [f64; 2];
        fn evaluate(&self, p: &Vector2<f64>) -> (f64, [f64; 2]) {
            Rosenbrock.evaluate(p)
        }
        fn normal_equations(&self, p: &Vector2<f64>, r: [f64; 2]) -> NormalEquations<Const<2>> {
            Rosenbrock.normal_equations(p, r)
        }
        fn project(&self, t: &mut Vector2<f64>) {
            t[0] = t[0].min(0.5);
        }
        fn admissible(&self, t: &Vector2<f64>) -> bool {
            t[1] <= 2.0
        }
    }

    #[test]
    fn projected_trials_stay_in_the_feasible_set() {
        let out = solve(&Bounded, Vector2::new(-1.2, 1.0), &Schedule::default());
        assert!(out.x[0] <= 0.5 && out.x[1] <= 2.0, "{:?}", out.x);
        // on the bound x = 0.5 the best y is x^2 = 0.25; the clamped steps
        // (the unconstrained step pulls x past the bound) crawl along it
        assert_eq!(out.x[0], 0.5);
        assert!((out.x[1] - 0.25).abs() < 1e-3, "{:?}", out.x);
    }

    proptest! {
        #[test]
        fn exponential_fit_recovers_its_parameters(
            a in 0.5f64..5.0,
            b in 0.1f64..2.0,
            da in -0.3f64..0.3,
            db in -0.3f64..0.3,
        ) {
            let pb = Exponential::new(a, b);
            let x0 = DVector::from_column_slice(&[a * (1.0 + da), b * (1.0 + db)]);
            let out = solve(&pb, x0, &Schedule::default());
            prop_assert!((out.x[0] - a).abs() < 1e-9 * a, "{:?} vs {a} {b}", out.x);
            prop_assert!((out.x[1] - b).abs() < 1e-9 * b, "{:?} vs {a} {b}", out.x);
        }
    }
}
