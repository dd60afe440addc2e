//! The one singular value decomposition of the crate, checked before it is
//! used.
//!
//! nalgebra's SVD (0.34 and 0.35 alike) returns, for some well-conditioned
//! matrices, orthonormal U and V whose U S V^H is not the matrix, and its
//! `solve` then gives a wrong least-squares solution without an error
//! (dimforge/nalgebra#1117). Found on the bundled demo's own record: the
//! 18 x 18 triangular factor of the free-decay fit's linear system
//! (condition 5) came back with |U S V^T - A| = 1.2e-3 |A|, and the modal
//! fit's residual was 2.4 x the noise where the right solution's is 1.0 x
//! (the regression fixture `fixtures/numeric/svd-nalgebra-1117.csv`).
//!
//! nalgebra's is also loose where it is right: 5.5e-12 of the norm on a
//! random 4 x 4 matrix, where faer's (a well-kept crate, a different
//! algorithm) is 9e-16. So every SVD of the crate is faer's, handed back
//! in nalgebra's [`SVD`] (so `solve`, `pseudo_inverse` and the rank work
//! as before), and checked: U S V^H must give the matrix back to
//! [`RECOMPOSE_TOL`] of its norm, or the caller gets an error instead of a
//! silently wrong answer.

use nalgebra::{Complex, ComplexField, DMatrix, DVector, Dyn, SVD};

/// Largest |U S V^H - A|_F / |A|_F accepted (a correct decomposition
/// is within ~1e-15 of it at the sizes used here).
pub(crate) const RECOMPOSE_TOL: f64 = 1e-10;

/// A decomposition that failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("singular value decomposition of a {rows} x {cols} matrix: {what}")]
pub(crate) struct SvdFailure {
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    pub(crate) what: String,
}

/// The scalars decomposed here (real and complex f64).
pub(crate) trait SvdScalar: ComplexField<RealField = f64> + Copy {
    /// faer's thin decomposition of `a`, as (U, S, V^H).
    fn faer_thin_svd(a: &DMatrix<Self>) -> Option<(DMatrix<Self>, DVector<f64>, DMatrix<Self>)>;
}

impl SvdScalar for f64 {
    fn faer_thin_svd(a: &DMatrix<f64>) -> Option<(DMatrix<f64>, DVector<f64>, DMatrix<f64>)> {
        let m = faer::Mat::<f64>::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
        let svd = m.thin_svd().ok()?;
        let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
        Some((
            DMatrix::from_fn(u.nrows(), u.ncols(), |i, j| u[(i, j)]),
            DVector::from_fn(s.nrows(), |i, _| s[i]),
            DMatrix::from_fn(v.ncols(), v.nrows(), |i, j| v[(j, i)]),
        ))
    }
}

impl SvdScalar for Complex<f64> {
    fn faer_thin_svd(
        a: &DMatrix<Complex<f64>>,
    ) -> Option<(DMatrix<Complex<f64>>, DVector<f64>, DMatrix<Complex<f64>>)> {
        let m = faer::Mat::<faer::c64>::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
        let svd = m.thin_svd().ok()?;
        let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
        Some((
            DMatrix::from_fn(u.nrows(), u.ncols(), |i, j| u[(i, j)]),
            DVector::from_fn(s.nrows(), |i, _| s[i].re),
            DMatrix::from_fn(v.ncols(), v.nrows(), |i, j| v[(j, i)].conj()),
        ))
    }
}

/// |U S V^H - A|_F / |A|_F of `svd` (infinite without U or V).
pub(crate) fn recompose_error<T: SvdScalar>(svd: &SVD<T, Dyn, Dyn>, a: &DMatrix<T>) -> f64 {
    let norm = a.norm();
    match svd.clone().recompose() {
        Ok(r) if norm > 0.0 => (r - a).norm() / norm,
        Ok(r) => r.norm(),
        Err(_) => f64::INFINITY,
    }
}

/// The thin SVD of `a` (U, singular values largest first, V^H), checked
/// (see the module documentation).
pub(crate) fn svd<T: SvdScalar>(a: &DMatrix<T>) -> Result<SVD<T, Dyn, Dyn>, SvdFailure> {
    let fail = |what: &str| SvdFailure {
        rows: a.nrows(),
        cols: a.ncols(),
        what: what.to_string(),
    };
    if a.iter()
        .any(|v| !(v.real().is_finite() && v.imaginary().is_finite()))
    {
        return Err(fail("non-finite entries"));
    }
    let (u, singular_values, v_t) = T::faer_thin_svd(a).ok_or_else(|| fail("did not converge"))?;
    let theirs = SVD {
        u: Some(u),
        v_t: Some(v_t),
        singular_values,
    };
    let err = recompose_error(&theirs, a);
    if err <= RECOMPOSE_TOL {
        Ok(theirs)
    } else {
        Err(fail(&format!(
            "U S V^H misses the matrix by {err:.1e} of its norm"
        )))
    }
}

/// Least squares min |A x - b| (singular values below `eps` taken as
/// zero) by the checked [`svd`].
pub(crate) fn solve(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    eps: f64,
) -> Result<DMatrix<f64>, SvdFailure> {
    let d = svd(a)?;
    d.solve(b, eps).map_err(|e| SvdFailure {
        rows: a.nrows(),
        cols: a.ncols(),
        what: e.to_string(),
    })
}

/// The pseudo-inverse of `a` (singular values below `eps` taken as zero)
/// by the checked [`svd`].
pub(crate) fn pseudo_inverse(a: &DMatrix<f64>, eps: f64) -> Result<DMatrix<f64>, SvdFailure> {
    let d = svd(a)?;
    d.pseudo_inverse(eps).map_err(|e| SvdFailure {
        rows: a.nrows(),
        cols: a.ncols(),
        what: e.to_string(),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The triangular factor nalgebra decomposes wrongly (module docs).
    fn nalgebra_1117() -> DMatrix<f64> {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/fixtures/numeric/svd-nalgebra-1117.csv"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let rows: Vec<Vec<f64>> = text
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
            .collect();
        let n = rows.len();
        DMatrix::from_row_slice(n, rows[0].len(), &rows.concat())
    }

    #[test]
    fn the_demo_factor_is_decomposed_right_and_solved_as_by_back_substitution() {
        let a = nalgebra_1117();
        assert_eq!(a.shape(), (18, 18));
        let theirs = recompose_error(&a.clone().svd(true, true), &a);
        let d = svd(&a).unwrap();
        let ours = recompose_error(&d, &a);
        println!("|U S V^T - A| / |A|: nalgebra's {theirs:.2e}, ours {ours:.2e}");
        assert!(ours < 1e-14);
        assert!(d
            .singular_values
            .as_slice()
            .windows(2)
            .all(|w| w[0] >= w[1]));
        // the factor is upper triangular: back substitution is the reference
        let b = DMatrix::from_fn(18, 1, |i, _| (i as f64 * 0.7).sin());
        let x = solve(&a, &b, 1e-12).unwrap();
        let xb = a.solve_upper_triangular(&b).unwrap();
        assert!((&x - &xb).norm() < 1e-12 * xb.norm(), "{x} vs {xb}");
    }

    #[test]
    fn complex_matrices_are_decomposed_too() {
        let a = DMatrix::from_fn(5, 4, |i, j| {
            Complex::new((i * 3 + j) as f64 * 0.1, (i as f64 - j as f64).cos())
        });
        let d = svd(&a).unwrap();
        assert!(recompose_error(&d, &a) < 1e-14);
        assert!(d.singular_values.iter().all(|&s| s >= 0.0));
        assert!(d
            .singular_values
            .as_slice()
            .windows(2)
            .all(|w| w[0] >= w[1]));
    }

    #[test]
    fn bad_input_is_an_error_naming_the_shape() {
        let mut a = DMatrix::<f64>::identity(3, 2);
        a[(1, 1)] = f64::NAN;
        let e = svd(&a).unwrap_err();
        assert_eq!((e.rows, e.cols), (3, 2));
        assert!(e.to_string().contains("non-finite"), "{e}");
    }

    proptest! {
        /// On random matrices the checked decomposition reproduces the
        /// matrix, and its solution is the normal equations' one.
        #[test]
        fn random_matrices_recompose(rows in 1usize..9, cols in 1usize..9, seed in 0u64..1000) {
            let a = DMatrix::from_fn(rows, cols, |i, j| {
                ((seed as f64 + 1.0) * (i as f64 + 0.37) * (j as f64 + 1.91)).sin()
            });
            let d = svd(&a).unwrap();
            prop_assert!(recompose_error(&d, &a) < 1e-14);
            if rows >= cols {
                let g = a.transpose() * &a;
                let b = DMatrix::from_fn(rows, 1, |i, _| i as f64 - 1.5);
                if g.clone().cholesky().is_some() && d.singular_values.min() > 1e-3 {
                    let x = solve(&a, &b, 1e-12).unwrap();
                    let xn = g.cholesky().unwrap().solve(&(a.transpose() * &b));
                    prop_assert!((&x - &xn).norm() < 1e-6 * (1.0 + xn.norm()));
                }
            }
        }
    }
}
