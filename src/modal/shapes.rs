//! Mode shapes: the complex amplitude of each channel in each mode,
//! normalised, and the modal assurance criterion (MAC).
//!
//! A channel's term e^{-a tau} (A cos w tau + B sin w tau) is
//! Re(C e^{(-a + i w) tau}) with C = A - i B.

use rustfft::num_complex::Complex64;

/// Complex amplitude C = A - i B of one channel's term at tau = 0.
pub(crate) fn complex_amplitude(a: f64, b: f64) -> Complex64 {
    Complex64::new(a, -b)
}

/// Scale `c` so its largest component is 1 + 0i (the phase of every
/// other component is relative to it). A zero vector stays zero.
#[cfg(test)]
pub(crate) fn normalise(c: &[Complex64]) -> Vec<Complex64> {
    let big = c
        .iter()
        .copied()
        .max_by(|x, y| x.norm().total_cmp(&y.norm()))
        .unwrap_or(Complex64::new(0.0, 0.0));
    if big.norm() == 0.0 {
        return c.to_vec();
    }
    c.iter().map(|z| z / big).collect()
}

/// MAC = |u^H v|^2 / ((u^H u)(v^H v)); 1 for parallel shapes, 0 for
/// orthogonal ones; NaN where it is not defined (either shape empty or
/// zero, or the lengths differ). The crate's one MAC: the report's
/// comparison of measured and predicted shapes uses it too ([`mac_real`]).
pub fn mac(u: &[Complex64], v: &[Complex64]) -> f64 {
    if u.is_empty() || u.len() != v.len() {
        return f64::NAN;
    }
    let uv: Complex64 = u.iter().zip(v).map(|(a, b)| a.conj() * b).sum();
    let uu: f64 = u.iter().map(|a| a.norm_sqr()).sum();
    let vv: f64 = v.iter().map(|a| a.norm_sqr()).sum();
    if !(uu > 0.0 && vv > 0.0) {
        return f64::NAN;
    }
    uv.norm_sqr() / (uu * vv)
}

/// MAC of real shapes (e.g. the model's undamped modes).
pub(crate) fn mac_real(u: &[f64], v: &[f64]) -> f64 {
    let c = |x: &[f64]| {
        x.iter()
            .map(|&r| Complex64::new(r, 0.0))
            .collect::<Vec<_>>()
    };
    mac(&c(u), &c(v))
}

/// MAC matrix: rows = `a` shapes, columns = `b` shapes.
#[cfg(test)]
pub(crate) fn mac_matrix(a: &[Vec<Complex64>], b: &[Vec<Complex64>]) -> Vec<Vec<f64>> {
    a.iter()
        .map(|u| b.iter().map(|v| mac(u, v)).collect())
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn mac_is_one_for_scaled_and_zero_for_orthogonal() {
        let u = vec![Complex64::new(1.0, 0.0), Complex64::new(-0.5, 0.0)];
        let v: Vec<_> = u.iter().map(|z| z * Complex64::new(0.0, -3.0)).collect();
        assert!((mac(&u, &v) - 1.0).abs() < 1e-12);
        assert!(mac_real(&[1.0, 0.0], &[0.0, 2.0]).abs() < 1e-15);
        assert!((mac_real(&[1.0, 1.0], &[1.0, 0.0]) - 0.5).abs() < 1e-12);
        // undefined: NaN, never a number that looks like a disagreement
        assert!(mac_real(&[], &[]).is_nan());
        assert!(mac_real(&[1.0, 0.0], &[0.0, 0.0]).is_nan());
        assert!(mac_real(&[1.0, 0.0], &[1.0]).is_nan());
        let n = normalise(&v);
        assert!((n[0] - Complex64::new(1.0, 0.0)).norm() < 1e-12);
        assert!((n[1] - Complex64::new(-0.5, 0.0)).norm() < 1e-12);
        assert_eq!(
            mac_matrix(std::slice::from_ref(&u), &[u.clone(), v]).len(),
            1
        );
    }
}
