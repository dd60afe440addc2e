//! Nonlinear products: lines at integer combinations of the modes.
//!
//! A structure that is not quite linear (the arm's velocity-squared terms,
//! a pendulum's sine) puts lines into its record at integer combinations
//! of its modes: 2 f1, f1 + f2, f2 - f1, 3 f1, 2 f1 + f2, ... Such a line
//! has no pole of its own: the product of modes i and j rings with
//! e^{(lambda_i + lambda_j) t}, the difference with
//! e^{(lambda_i + conj(lambda_j)) t}, so its frequency is the combination of
//! the parents' frequencies and its decay the sum of their decays weighted
//! by the absolute coefficients. A [`Combination`] holds the integer
//! coefficient of each mode; the fit ([`super::fit`]) ties the product's
//! pole to its parents', so a product adds only its per-channel amplitude
//! and phase to the model.

use super::pencil::Pole;
use serde::Serialize;

/// A product of the modes' poles: `n[i]` net factors lambda_i (negative:
/// conj(lambda_i)) and `pairs[i]` further pairs lambda_i conj(lambda_i).
/// Its line sits at sum_i n_i f_i with decay sum_i (|n_i| + 2 pairs_i) a_i.
/// f1 - f1 (n = 0, pairs = [1, 0]) is the zero-frequency product: the
/// centre of the motion moving with the squared envelope of mode 1.
/// Oriented so that the frequency is positive (n and -n are the same real
/// line).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct Combination {
    pub(crate) n: Vec<i32>,
    pub(crate) pairs: Vec<u32>,
}

impl Combination {
    /// The line at sum n_i f_i (no extra pairs).
    pub(crate) fn new(n: Vec<i32>) -> Self {
        let pairs = vec![0; n.len()];
        Combination { n, pairs }
    }

    /// Mode `i` itself (of `modes`).
    pub(crate) fn unit(modes: usize, i: usize) -> Self {
        let mut v = vec![0; modes];
        v[i] = 1;
        Combination::new(v)
    }

    /// f_i - f_i: the zero-frequency product of mode `i` (of `modes`).
    pub(crate) fn dc(modes: usize, i: usize) -> Self {
        let mut c = Combination::new(vec![0; modes]);
        c.pairs[i] = 1;
        c
    }

    /// Whether the line sits at zero frequency (all n_i = 0).
    pub fn is_dc(&self) -> bool {
        self.n.iter().all(|&k| k == 0)
    }

    /// sum |n_i| + 2 pairs_i: 2 for 2 f1, f1 + f2, f2 - f1, f1 - f1.
    #[cfg(test)]
    pub(crate) fn order(&self) -> u32 {
        self.n.iter().map(|k| k.unsigned_abs()).sum::<u32>() + 2 * self.pairs.iter().sum::<u32>()
    }

    /// Number of distinct modes involved.
    #[cfg(test)]
    pub(crate) fn parents(&self) -> usize {
        self.n
            .iter()
            .zip(&self.pairs)
            .filter(|(&k, &p)| k != 0 || p != 0)
            .count()
    }

    /// The weight of mode i's decay in the product's: |n_i| + 2 pairs_i.
    pub(crate) fn decay_weight(&self, i: usize) -> f64 {
        (self.n[i].unsigned_abs() + 2 * self.pairs[i]) as f64
    }

    /// Decay rate sum (|n_i| + 2 pairs_i) a_i (1/s).
    pub(crate) fn decay_per_s(&self, poles: &[Pole]) -> f64 {
        poles
            .iter()
            .enumerate()
            .map(|(i, p)| self.decay_weight(i) * p.decay_per_s)
            .sum()
    }

    /// Angular frequency sum n_i w_i (rad/s, damped).
    pub(crate) fn omega_rad_s(&self, poles: &[Pole]) -> f64 {
        self.n
            .iter()
            .zip(poles)
            .map(|(&k, p)| k as f64 * p.omega_rad_s)
            .sum()
    }

    /// The product's pole.
    pub fn pole(&self, poles: &[Pole]) -> Pole {
        Pole {
            decay_per_s: self.decay_per_s(poles),
            omega_rad_s: self.omega_rad_s(poles),
        }
    }

    /// "2 f1", "f1 + f2", "f2 - f1", "2 f1 - f2": positive terms first;
    /// each pair appended as "+ f1 - f1".
    pub(crate) fn label(&self) -> String {
        let term = |k: i32, i: usize| {
            if k.abs() == 1 {
                format!("f{}", i + 1)
            } else {
                format!("{} f{}", k.abs(), i + 1)
            }
        };
        let mut s = String::new();
        for (sign, positive) in [(1, true), (-1, false)] {
            for (i, &k) in self.n.iter().enumerate() {
                if k * sign <= 0 {
                    continue;
                }
                if s.is_empty() {
                    s = term(k, i);
                } else {
                    s.push_str(if positive { " + " } else { " - " });
                    s.push_str(&term(k, i));
                }
            }
        }
        for (i, &p) in self.pairs.iter().enumerate() {
            for _ in 0..p {
                if !s.is_empty() {
                    s.push_str(" + ");
                }
                s.push_str(&format!("f{0} - f{0}", i + 1));
            }
        }
        s
    }

    /// This combination oriented so that its frequency at `poles` is
    /// positive; None when it is zero without being a pure pair product
    /// (n != 0 with sum n_i w_i = 0).
    pub(crate) fn oriented(mut self, poles: &[Pole]) -> Option<Self> {
        let w = self.omega_rad_s(poles);
        if w < 0.0 {
            self.n.iter_mut().for_each(|k| *k = -*k);
        }
        (w != 0.0 || self.is_dc()).then_some(self)
    }
}

/// Every combination of exactly `order` (>= 2) of `modes` modes without
/// pairs, up to sign, oriented to a positive frequency at `poles`, sorted by
/// frequency; at order 2 also each mode's zero-frequency product f_i - f_i
/// (first).
pub fn of_order(order: u32, poles: &[Pole]) -> Vec<Combination> {
    let m = poles.len();
    let mut out: Vec<Combination> = Vec::new();
    let mut v = vec![0i32; m];
    fn rec(i: usize, left: i32, v: &mut Vec<i32>, poles: &[Pole], out: &mut Vec<Combination>) {
        if i == v.len() {
            if left == 0 && v.iter().any(|&k| k != 0) {
                if let Some(c) = Combination::new(v.clone()).oriented(poles) {
                    if !out.contains(&c) {
                        out.push(c);
                    }
                }
            }
            return;
        }
        for n in -left..=left {
            v[i] = n;
            rec(i + 1, left - n.abs(), v, poles, out);
        }
        v[i] = 0;
    }
    rec(0, order as i32, &mut v, poles, &mut out);
    out.sort_by(|a, b| a.omega_rad_s(poles).total_cmp(&b.omega_rad_s(poles)));
    if order == 2 {
        let dc = (0..m).map(|i| Combination::dc(m, i));
        out = dc.chain(out).collect();
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn combinations_of_two_modes_their_poles_and_labels() {
        let p = [Pole::from_modal(0.9, 0.002), Pole::from_modal(1.6, 0.003)];
        let two: Vec<String> = of_order(2, &p).iter().map(|c| c.label()).collect();
        assert_eq!(
            two,
            ["f1 - f1", "f2 - f2", "f2 - f1", "2 f1", "f1 + f2", "2 f2"]
        );
        let dc = Combination::dc(2, 1);
        assert!(dc.is_dc() && dc.order() == 2);
        assert!((dc.pole(&p).decay_per_s - 2.0 * p[1].decay_per_s).abs() < 1e-15);
        assert_eq!(dc.pole(&p).omega_rad_s, 0.0);
        let three: Vec<String> = of_order(3, &p).iter().map(|c| c.label()).collect();
        assert_eq!(
            three,
            [
                "2 f1 - f2",
                "2 f2 - f1",
                "3 f1",
                "2 f1 + f2",
                "f1 + 2 f2",
                "3 f2"
            ]
        );
        // a difference decays with the sum of the parents' decays
        let d = Combination::new(vec![-1, 1]);
        let q = d.pole(&p);
        assert!((q.decay_per_s - p[0].decay_per_s - p[1].decay_per_s).abs() < 1e-15);
        assert!((q.omega_rad_s - (p[1].omega_rad_s - p[0].omega_rad_s)).abs() < 1e-12);
        assert_eq!(d.order(), 2);
        assert_eq!(d.parents(), 2);
        assert_eq!(Combination::new(vec![1, -1]).oriented(&p).unwrap(), d);
        assert_eq!(Combination::unit(2, 1).label(), "f2");
        let one: Vec<String> = of_order(2, &p[..1]).iter().map(|c| c.label()).collect();
        assert_eq!(one, ["f1 - f1", "2 f1"]);
    }
}
