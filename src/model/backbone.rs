//! The backbone: each mode's frequency at finite amplitude.
//!
//! The linear model's frequencies hold for vanishing motion. At the
//! amplitudes a lab uses (0.02-0.05 rad) the arm's inertia nonlinearity
//! (M depends on q) and its velocity-squared terms shift every frequency by
//! an amount proportional to the amplitudes squared, and mode j's amplitude
//! shifts mode i's frequency too. This module derives those shifts from the
//! model's M(q) derivatives, by a Lindstedt-Poincaré expansion (equivalently
//! second-order multiple scales, or harmonic balance on the torus of the
//! modes' phases), for all modes excited at once.
//!
//! About the rest posture Q0, with q the motion, M(q) = M0 + M1(q) +
//! ½ M2(q, q) + .. (M1, M2 from dM/dq and d²M/dq²) and the Christoffel
//! symbols Γ(q) = Γ0 + Γ1(q) + .., the undamped equations
//! M(q) q'' + Γ(q)(q', q') + K q = 0 expanded in the amplitude ε,
//! q = ε q1 + ε² q2 + ε³ q3, θ_i = (ω_i + ε² σ_i) t:
//!
//! ```text
//! q1 = Σ_i a_i φ_i cos θ_i                               (φ_i mass-normalised)
//! M0 q2'' + K q2 = -[M1(q1) q1'' + Γ0(q1', q1')]          (lines at 0, 2ω_i, ω_i ± ω_j)
//! M0 q3'' + K q3 = N3 + Σ_i 2 ω_i σ_i a_i M0 φ_i cos θ_i
//! N3 = -[M1(q1) q2'' + M1(q2) q1'' + ½ M2(q1, q1) q1''
//!        + Γ0(q1', q2') + Γ0(q2', q1') + Γ1(q1)(q1', q1')]
//! ```
//!
//! q3 stays bounded only if the e^{iθ_i} part of the right-hand side has no
//! component along φ_i: σ_i = -φ_iᵀ N3[e^{iθ_i}] / (ω_i a_i), a quadratic
//! form Σ_j κ_ij a_j² in the modal amplitudes (a_j: the amplitude of
//! η_j = φ_jᵀ M0 q). The computation is done numerically on the torus: every
//! signal is a sum of terms c_k e^{i k·θ} with an integer vector k, products
//! convolve the k, d/dt multiplies by i k·ω. The constant part of q2 is the
//! centre shift of [`super::equilibrium`] (tested).
//!
//! The expansion assumes no internal resonance: no line of q2 (0, 2ω_j,
//! ω_j ± ω_l) and no line of N3 other than ω_i itself may fall on a mode's
//! frequency. [`Backbone::near_resonances`] lists the coincidences close
//! enough to matter ([`Resonance::is_near`]); near them the shifts are not
//! to be trusted.
//!
//! A decaying record: its damped-sinusoid fit over [0, T] returns the phase
//! slope of a weighted regression (weights e^{-2 α_i t}, the mode's own
//! energy), so the fitted frequency is |λ_i| + Σ_j κ_ij a_j(0)² G(α_i, α_j, T)
//! with [`chirp_fit_factor`] G (1 without decay), |λ_i| the damped arm's
//! small-amplitude natural frequency ([`Backbone::pole_omega_rad_s`]; the
//! joint damping is not proportional, so it is not ω_i).

use super::arm::Arm;
use super::coriolis::christoffel_from_derivatives;
use super::error::ModelError;
use super::inertia::{mass_matrix, mass_matrix_derivatives, mass_matrix_second_derivatives};
use super::modes::{modal_model, stiffness_matrix, undamped_modes};
use crate::error::Result;
use nalgebra::{DMatrix, DVector};
use rustfft::num_complex::Complex64;
use serde::Serialize;
use std::collections::BTreeMap;

type C = Complex64;

/// An internal resonance: a combination of the modes' frequencies k·ω
/// falling near mode `mode`'s frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Resonance {
    /// Zero-based mode the combination falls on.
    pub(crate) mode: usize,
    /// The integer combination k (frequency k·ω), one entry per mode.
    pub(crate) combination: Vec<i32>,
    /// |ω_mode² - (k·ω)²| / ω_mode²: 0 at exact resonance.
    pub margin: f64,
}

/// Below this margin a line (of q2: 2 f_i, f_i ± f_j; of N3: 3 f_i,
/// 2 f_i ± f_j, ..; or a second mode, f_j ≈ f_i) falling on a mode
/// invalidates the expansion. From the random-arm check
/// (`cargo run --release --example backbone_accuracy -- 200 1`, figures in
/// BENCHMARKS.md): beyond it the backbone meets a fit of the noise-free
/// simulated record (modes and their second-order lines) within 2.3e-6 on
/// 88 2-link arms and 9.3e-6 on 43 3-link arms; inside it the error
/// reaches 1e-3 to 5e-3 on some arms (most flagged arms are still within
/// 2e-5: the margin is conservative).
pub(crate) const RESONANCE_MARGIN: f64 = 0.1;

impl Resonance {
    /// Whether it is close enough to invalidate the expansion.
    pub(crate) fn is_near(&self) -> bool {
        self.margin < RESONANCE_MARGIN
    }

    /// "2 f1 - f2 = f3" style text.
    pub fn describe(&self) -> String {
        let mut s = String::new();
        for (j, &c) in self.combination.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let sign = if c < 0 {
                " - "
            } else if s.is_empty() {
                ""
            } else {
                " + "
            };
            let mag = c.unsigned_abs();
            let coef = if mag == 1 {
                String::new()
            } else {
                format!("{mag} ")
            };
            s.push_str(&format!("{sign}{coef}f{}", j + 1));
        }
        if s.is_empty() {
            s.push('0');
        }
        format!("{s} ≈ f{}", self.mode + 1)
    }
}

/// The amplitude dependence of every mode about one posture.
#[derive(Debug, Clone)]
pub struct Backbone {
    /// Small-amplitude natural frequencies (rad/s) of the undamped arm,
    /// ascending: the expansion's base.
    pub omega_rad_s: Vec<f64>,
    /// Small-amplitude natural frequencies (rad/s) of the damped arm,
    /// |lambda_i| of its poles ([`super::modes::Mode::pole_natural_frequency_hz`]):
    /// what a fit of a vanishing free decay measures, and the base to
    /// which [`Backbone::fitted_omega_rad_s`] and
    /// [`Backbone::omega_at_rad_s`] add the shifts. The joint damping is
    /// not proportional, so these differ from `omega_rad_s` at second
    /// order in the damping (up to ~2e-5).
    pub pole_omega_rad_s: Vec<f64>,
    /// Mass-normalised shapes, one column per mode.
    pub(crate) shapes: DMatrix<f64>,
    /// M0 at the posture.
    pub(crate) mass_matrix: DMatrix<f64>,
    /// κ: ω_i(a) - ω_i = Σ_j κ_ij a_j², a_j the modal amplitude of mode j
    /// (rad/s per unit modal amplitude squared; modal units kg^½ m).
    pub(crate) shift_coefficient: DMatrix<f64>,
    /// The combination tone nearest a mode's frequency (None for one mode).
    pub nearest_resonance: Option<Resonance>,
    /// Every internal resonance close enough to invalidate the expansion
    /// ([`Resonance::is_near`]), nearest first: where the shifts are not to
    /// be trusted.
    pub near_resonances: Vec<Resonance>,
    /// |Im| / |Re| of the secular coefficients: 0 for a conservative
    /// system (a check of the expansion, ~1e-16).
    pub imaginary_ratio: f64,
}

/// One mode's amplitude history over the record: a(t) = a(0) e^{-decay t}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecayingAmplitude {
    /// Modal amplitude at the record's start (kg^½ m).
    pub modal_amplitude: f64,
    /// The amplitude's decay rate (1/s; 0: steady).
    pub decay_per_s: f64,
}

impl Backbone {
    /// Number of modes.
    pub(crate) fn len(&self) -> usize {
        self.omega_rad_s.len()
    }

    /// The modal amplitude |φ_modeᵀ M0 Z| of the joint-space complex
    /// amplitude Z (rad) of a line at mode `mode`'s frequency.
    pub fn modal_amplitude(&self, mode: usize, joint_amplitude_rad: &[C]) -> f64 {
        let n = self.mass_matrix.nrows();
        if mode >= self.len() || joint_amplitude_rad.len() != n {
            return 0.0;
        }
        let mphi = &self.mass_matrix * self.shapes.column(mode);
        let s: C = (0..n).map(|r| joint_amplitude_rad[r] * mphi[r]).sum();
        s.norm()
    }

    /// The joint-space amplitude (rad, real) of mode `mode` at modal
    /// amplitude `a`.
    #[cfg(test)]
    pub(crate) fn joint_amplitude_rad(&self, mode: usize, a: f64) -> Vec<f64> {
        self.shapes.column(mode).iter().map(|v| v * a).collect()
    }

    /// Instantaneous frequency shifts ω_i(a) - ω_i (rad/s) at constant
    /// modal amplitudes `a`.
    #[cfg(test)]
    pub(crate) fn shift_rad_s(&self, a: &[f64]) -> Vec<f64> {
        (0..self.len())
            .map(|i| {
                (0..self.len())
                    .map(|j| self.shift_coefficient[(i, j)] * a.get(j).map_or(0.0, |v| v * v))
                    .sum()
            })
            .collect()
    }

    /// The natural frequency (rad/s) a damped-sinusoid fit over a record
    /// of `duration_s` finds for mode `i`, whose own decay is
    /// `fit_decay_per_s`, with every mode's amplitude history `amps`.
    pub fn fitted_omega_rad_s(
        &self,
        i: usize,
        amps: &[DecayingAmplitude],
        fit_decay_per_s: f64,
        duration_s: f64,
    ) -> f64 {
        self.omega_seen_rad_s(i, amps, |amp_decay| {
            chirp_fit_factor(fit_decay_per_s, amp_decay, duration_s)
        })
    }

    /// |lambda_i| plus every mode's start shift of mode `i` times the share
    /// `share(decay of that mode's amplitude)` a fit sees of it.
    fn omega_seen_rad_s(
        &self,
        i: usize,
        amps: &[DecayingAmplitude],
        share: impl Fn(f64) -> f64,
    ) -> f64 {
        let shift: f64 = amps
            .iter()
            .enumerate()
            .take(self.len())
            .map(|(j, a)| {
                self.shift_coefficient[(i, j)]
                    * a.modal_amplitude
                    * a.modal_amplitude
                    * share(a.decay_per_s)
            })
            .sum();
        self.pole_omega_rad_s[i] + shift
    }
}

impl Backbone {
    /// The natural frequency (rad/s) a fit that also fits mode `i`'s
    /// frequency drift reports at its reference time `drift_ref_s` (after
    /// the record's start): every mode's shift through
    /// [`drift_fit_share`]. The mode's own shift is taken at the reference
    /// time ([`Backbone::omega_at_rad_s`] for it alone); the others' as the
    /// record weighted by the mode's energy sees them.
    pub(crate) fn drift_fitted_omega_rad_s(
        &self,
        i: usize,
        amps: &[DecayingAmplitude],
        fit_decay_per_s: f64,
        duration_s: f64,
        drift_ref_s: f64,
    ) -> f64 {
        self.omega_seen_rad_s(i, amps, |amp_decay| {
            drift_fit_share(fit_decay_per_s, amp_decay, duration_s, drift_ref_s)
        })
    }

    /// The instantaneous natural frequency (rad/s) of mode `i` at `at_s`
    /// after the record's start, every mode's amplitude decayed to then:
    /// what a fit with a frequency drift reports at its reference time.
    #[cfg(test)]
    pub(crate) fn omega_at_rad_s(&self, i: usize, amps: &[DecayingAmplitude], at_s: f64) -> f64 {
        let shift: f64 = amps
            .iter()
            .enumerate()
            .take(self.len())
            .map(|(j, a)| {
                let at = a.modal_amplitude * (-a.decay_per_s.max(0.0) * at_s).exp();
                self.shift_coefficient[(i, j)] * at * at
            })
            .sum();
        self.pole_omega_rad_s[i] + shift
    }
}

/// G: the share of an instantaneous frequency shift δω(t) = δω(0)
/// e^{-2 β t} that a damped-sinusoid fit over [0, T] of a mode decaying as
/// e^{-α t} reports. The fit regresses the phase ∫δω on (1, t) with the
/// mode's energy e^{-2 α t} as weights: G = Σ w (t - t̄) Ψ / Σ w (t - t̄)²,
/// Ψ(t) = (1 - e^{-2 β t}) / (2 β). 1 for β = 0 or T = 0.
pub(crate) fn chirp_fit_factor(fit_decay_per_s: f64, amp_decay_per_s: f64, duration_s: f64) -> f64 {
    phase_slope_share(fit_decay_per_s, amp_decay_per_s, duration_s, None)
}

/// The same share for a fit that also fits the mode's frequency drift
/// (`modal::fit`'s drift model: instantaneous frequency w + g (e^{-2 α (t -
/// t_m)} - 1), w reported, the frequency at t_m = `drift_ref_s`): the phase
/// regressed on (1, t, Ψ_α(t)), and the share is the instantaneous
/// frequency that regression puts at t_m. For the mode's own shift (β = α)
/// it is e^{-2 α t_m}, the shift at t_m; another mode's (β ≠ α) is not in
/// the drift model's span, and the regression returns what the record
/// weighted by the mode's energy says of it: for a strongly decaying mode,
/// the shift where the mode is seen, not at t_m.
pub(crate) fn drift_fit_share(
    fit_decay_per_s: f64,
    amp_decay_per_s: f64,
    duration_s: f64,
    drift_ref_s: f64,
) -> f64 {
    phase_slope_share(
        fit_decay_per_s,
        amp_decay_per_s,
        duration_s,
        Some(drift_ref_s),
    )
}

/// Weighted least squares of Ψ_β(t) on (1, t) or (1, t, Ψ_α(t)) over
/// [0, T] with weights e^{-2 α t} (Simpson's rule on 2000 intervals: the
/// integrands are smooth exponentials); returns the fitted instantaneous
/// frequency's share at the drift reference (or the slope without drift).
fn phase_slope_share(
    fit_decay_per_s: f64,
    amp_decay_per_s: f64,
    duration_s: f64,
    drift_ref_s: Option<f64>,
) -> f64 {
    let (a, b, t_end) = (
        fit_decay_per_s.max(0.0),
        amp_decay_per_s.max(0.0),
        duration_s.max(0.0),
    );
    if t_end <= 0.0 || !(a.is_finite() && b.is_finite() && t_end.is_finite()) {
        return 1.0;
    }
    let n = 2000;
    let h = t_end / n as f64;
    let simpson = |f: &dyn Fn(f64) -> f64| -> f64 {
        let mut s = f(0.0) + f(t_end);
        for k in 1..n {
            s += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    };
    let w = |t: f64| (-2.0 * a * t).exp();
    // ∫_0^t e^{-2 c s} ds
    let psi = |c: f64, t: f64| {
        let x = 2.0 * c * t;
        if x < 1e-8 {
            t * (1.0 - 0.5 * x)
        } else {
            -(-x).exp_m1() / (2.0 * c)
        }
    };
    let drift = match drift_ref_s {
        // the drift's basis function Ψ_α adds nothing to (1, t) when α = 0
        Some(t_m) if a * t_end > 1e-6 && t_m.is_finite() => Some(t_m),
        _ => None,
    };
    // the phase's basis: 1, t, and with the drift Ψ_α(t)
    let basis = |r: usize, t: f64| match r {
        0 => 1.0,
        1 => t,
        _ => psi(a, t),
    };
    let k = if drift.is_some() { 3 } else { 2 };
    let mut normal = DMatrix::<f64>::zeros(k, k);
    let mut rhs = DVector::<f64>::zeros(k);
    for r in 0..k {
        for c in r..k {
            let v = simpson(&|t| w(t) * basis(r, t) * basis(c, t));
            normal[(r, c)] = v;
            normal[(c, r)] = v;
        }
        rhs[r] = simpson(&|t| w(t) * basis(r, t) * psi(b, t));
    }
    // scale to unit diagonal: the basis functions differ by orders of magnitude
    let d: Vec<f64> = (0..k).map(|r| normal[(r, r)].sqrt()).collect();
    if d.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return 1.0;
    }
    let scaled = DMatrix::from_fn(k, k, |r, c| normal[(r, c)] / (d[r] * d[c]));
    let srhs = DVector::from_fn(k, |r, _| rhs[r] / d[r]);
    let Some(x) = scaled.lu().solve(&srhs) else {
        return 1.0;
    };
    let coef: Vec<f64> = (0..k).map(|r| x[r] / d[r]).collect();
    match drift {
        // phase c0 + c1 t + c2 Ψ_α(t): instantaneous frequency c1 + c2
        // e^{-2 α t}, at t_m
        Some(t_m) => coef[1] + coef[2] * (-2.0 * a * t_m).exp(),
        None => coef[1],
    }
}

/// The model's expansion about one posture.
struct Expansion {
    n: usize,
    m0: DMatrix<C>,
    k: DMatrix<C>,
    dm: Vec<DMatrix<C>>,
    d2m: Vec<Vec<DMatrix<C>>>,
    g0: Vec<DMatrix<C>>,
    /// dg[l][k]: ∂Γ_k / ∂q_l, a matrix over (i, j).
    dg: Vec<Vec<DMatrix<C>>>,
    omega: Vec<f64>,
    shapes: DMatrix<f64>,
}

/// A function on the torus of the phases: Σ_k c_k e^{i k·θ}, c_k a joint
/// vector.
#[derive(Debug, Clone, Default)]
struct Torus {
    terms: BTreeMap<Vec<i32>, DVector<C>>,
}

fn cplx(m: &DMatrix<f64>) -> DMatrix<C> {
    m.map(|v| C::new(v, 0.0))
}

impl Torus {
    fn add(&mut self, k: Vec<i32>, c: DVector<C>) {
        match self.terms.get_mut(&k) {
            Some(v) => *v += c,
            None => {
                self.terms.insert(k, c);
            }
        }
    }

    fn scale(mut self, s: f64) -> Torus {
        for v in self.terms.values_mut() {
            *v *= C::new(s, 0.0);
        }
        self
    }

    fn plus(mut self, other: Torus) -> Torus {
        for (k, v) in other.terms {
            self.add(k, v);
        }
        self
    }

    /// d/dt: each term times i k·ω.
    fn dt(&self, omega: &[f64]) -> Torus {
        Torus {
            terms: self
                .terms
                .iter()
                .map(|(k, v)| (k.clone(), v * C::new(0.0, freq(k, omega))))
                .collect(),
        }
    }
}

fn freq(k: &[i32], omega: &[f64]) -> f64 {
    k.iter().zip(omega).map(|(&a, w)| a as f64 * w).sum()
}

fn key_sum(a: &[i32], b: &[i32]) -> Vec<i32> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// Σ_k1,k2 f(c1, c2) e^{i (k1 + k2)·θ}.
/// A bilinear map of joint vectors.
type Bilinear<'a> = &'a dyn Fn(&DVector<C>, &DVector<C>) -> DVector<C>;
/// A trilinear map of joint vectors.
type Trilinear<'a> = &'a dyn Fn(&DVector<C>, &DVector<C>, &DVector<C>) -> DVector<C>;

fn product2(a: &Torus, b: &Torus, f: Bilinear) -> Torus {
    let mut out = Torus::default();
    for (ka, va) in &a.terms {
        for (kb, vb) in &b.terms {
            out.add(key_sum(ka, kb), f(va, vb));
        }
    }
    out
}

/// Σ_k1,k2,k3 f(c1, c2, c3) e^{i (k1 + k2 + k3)·θ}.
fn product3(a: &Torus, b: &Torus, c: &Torus, f: Trilinear) -> Torus {
    let mut out = Torus::default();
    for (ka, va) in &a.terms {
        for (kb, vb) in &b.terms {
            let kab = key_sum(ka, kb);
            for (kc, vc) in &c.terms {
                out.add(key_sum(&kab, kc), f(va, vb, vc));
            }
        }
    }
    out
}

impl Expansion {
    fn new(arm: &Arm, posture_rad: &[f64]) -> Result<Expansion> {
        let n = arm.dof();
        if posture_rad.len() != n {
            return Err(ModelError::PostureLength {
                given: posture_rad.len(),
                joints: n,
            }
            .into());
        }
        let m0 = mass_matrix(arm, posture_rad);
        let k = stiffness_matrix(arm);
        let (omega, shapes) = undamped_modes(&m0, &k)?;
        let dm = mass_matrix_derivatives(arm, posture_rad);
        let d2m = mass_matrix_second_derivatives(arm, posture_rad);
        let g0 = christoffel_from_derivatives(&dm);
        let dg: Vec<Vec<DMatrix<C>>> = (0..n)
            .map(|l| {
                let dl: Vec<DMatrix<f64>> = (0..n).map(|i| d2m[i][l].clone()).collect();
                christoffel_from_derivatives(&dl).iter().map(cplx).collect()
            })
            .collect();
        Ok(Expansion {
            n,
            m0: cplx(&m0),
            k: cplx(&k),
            dm: dm.iter().map(cplx).collect(),
            d2m: d2m.iter().map(|r| r.iter().map(cplx).collect()).collect(),
            g0: g0.iter().map(cplx).collect(),
            dg,
            omega,
            shapes,
        })
    }

    /// M1(x) y = Σ_l x_l (∂_l M) y.
    fn m1(&self, x: &DVector<C>, y: &DVector<C>) -> DVector<C> {
        let mut out = DVector::zeros(self.n);
        for l in 0..self.n {
            out += &self.dm[l] * y * x[l];
        }
        out
    }

    /// Γ0(u, v)_k = Σ_ij Γ_kij u_i v_j.
    fn gamma0(&self, u: &DVector<C>, v: &DVector<C>) -> DVector<C> {
        DVector::from_iterator(
            self.n,
            self.g0.iter().map(|g| (u.transpose() * g * v)[(0, 0)]),
        )
    }

    /// ½ M2(x, x') y = ½ Σ_lm x_l x'_m (∂_l ∂_m M) y.
    fn half_m2(&self, x: &DVector<C>, x2: &DVector<C>, y: &DVector<C>) -> DVector<C> {
        let mut out = DVector::zeros(self.n);
        for l in 0..self.n {
            for m in 0..self.n {
                out += &self.d2m[l][m] * y * (x[l] * x2[m] * 0.5);
            }
        }
        out
    }

    /// Γ1(x)(u, v)_k = Σ_l x_l Σ_ij ∂_l Γ_kij u_i v_j.
    fn gamma1(&self, x: &DVector<C>, u: &DVector<C>, v: &DVector<C>) -> DVector<C> {
        let mut out = DVector::zeros(self.n);
        for l in 0..self.n {
            for k in 0..self.n {
                out[k] += x[l] * (u.transpose() * &self.dg[l][k] * v)[(0, 0)];
            }
        }
        out
    }

    /// q1 = Σ_i a_i φ_i cos θ_i.
    fn first_order(&self, a: &[f64]) -> Torus {
        let mut q1 = Torus::default();
        for (i, &ai) in a.iter().enumerate() {
            if ai == 0.0 {
                continue;
            }
            let c: DVector<C> = self.shapes.column(i).map(|v| C::new(0.5 * ai * v, 0.0));
            for s in [1, -1] {
                let mut k = vec![0; self.n];
                k[i] = s;
                q1.add(k, c.clone());
            }
        }
        q1
    }

    /// q2 from M0 q2'' + K q2 = R2, term by term, and R2 itself.
    fn second_order(&self, q1: &Torus) -> Result<(Torus, Torus)> {
        let w = &self.omega;
        let (v1, a1) = (q1.dt(w), q1.dt(w).dt(w));
        let r2 = product2(q1, &a1, &|x, y| self.m1(x, y))
            .plus(product2(&v1, &v1, &|u, v| self.gamma0(u, v)))
            .scale(-1.0);
        let mut q2 = Torus::default();
        for (k, f) in &r2.terms {
            let nu = freq(k, w);
            let d = &self.k - &self.m0 * C::new(nu * nu, 0.0);
            let x = d.lu().solve(f).ok_or_else(|| {
                crate::Error::from(ModelError::InternalResonance {
                    line: format!("{k:?}"),
                })
            })?;
            q2.add(k.clone(), x);
        }
        Ok((q2, r2))
    }

    /// N3, the third-order forcing.
    fn third_order(&self, q1: &Torus, q2: &Torus) -> Torus {
        let w = &self.omega;
        let (v1, a1) = (q1.dt(w), q1.dt(w).dt(w));
        let (v2, a2) = (q2.dt(w), q2.dt(w).dt(w));
        product2(q1, &a2, &|x, y| self.m1(x, y))
            .plus(product2(q2, &a1, &|x, y| self.m1(x, y)))
            .plus(product3(q1, q1, &a1, &|x, x2, y| self.half_m2(x, x2, y)))
            .plus(product2(&v1, &v2, &|u, v| self.gamma0(u, v)))
            .plus(product2(&v2, &v1, &|u, v| self.gamma0(u, v)))
            .plus(product3(q1, &v1, &v1, &|x, u, v| self.gamma1(x, u, v)))
            .scale(-1.0)
    }

    /// φ_mᵀ c.
    fn project(&self, m: usize, c: &DVector<C>) -> C {
        self.shapes
            .column(m)
            .iter()
            .zip(c.iter())
            .map(|(p, v)| v * *p)
            .sum()
    }

    /// σ_i (rad/s) at modal amplitudes `a` for every mode with a_i ≠ 0
    /// (0 for the others), the largest |Im|/|Re| of the secular terms, and
    /// the nearest resonance among the lines met.
    fn shifts(&self, a: &[f64]) -> Result<(Vec<f64>, f64, Vec<Resonance>)> {
        let q1 = self.first_order(a);
        let (q2, r2) = self.second_order(&q1)?;
        let n3 = self.third_order(&q1, &q2);
        let mut near = Vec::new();
        self.scan_resonances(&r2, None, &mut near);
        let mut sigma = vec![0.0; self.n];
        let mut imag: f64 = 0.0;
        for (i, &ai) in a.iter().enumerate() {
            if ai == 0.0 {
                continue;
            }
            let mut k = vec![0; self.n];
            k[i] = 1;
            let c = n3
                .terms
                .get(&k)
                .map_or(C::new(0.0, 0.0), |v| self.project(i, v));
            sigma[i] = -c.re / (self.omega[i] * ai);
            if c.re != 0.0 {
                imag = imag.max(c.im.abs() / c.re.abs());
            }
            self.scan_resonances(&n3, Some(i), &mut near);
        }
        Ok((sigma, imag, near))
    }

    /// The lines of `forcing` on every mode's coordinate (for `only`: on
    /// that mode's, other than the mode's own line), with their margins.
    fn scan_resonances(&self, forcing: &Torus, only: Option<usize>, found: &mut Vec<Resonance>) {
        let big = forcing
            .terms
            .values()
            .map(|v| v.norm())
            .fold(0.0f64, f64::max);
        for (k, f) in &forcing.terms {
            let nu = freq(k, &self.omega);
            if nu < 0.0 || f.norm() <= 1e-9 * big {
                continue;
            }
            for m in 0..self.n {
                if only.is_some_and(|i| i != m) {
                    continue;
                }
                let own = k.iter().enumerate().all(|(j, &v)| v == i32::from(j == m));
                if only.is_some() && own {
                    continue;
                }
                if self.project(m, f).norm() <= 1e-9 * big {
                    continue;
                }
                let w2 = self.omega[m] * self.omega[m];
                if k.iter().all(|&v| v == 0) {
                    continue;
                }
                found.push(Resonance {
                    mode: m,
                    combination: k.clone(),
                    margin: (w2 - nu * nu).abs() / w2,
                });
            }
        }
    }
}

/// The backbone of the arm about the rest posture `posture_rad`: the
/// small-amplitude modes and the shift coefficients κ (every mode's
/// frequency against every mode's amplitude).
pub fn backbone(arm: &Arm, posture_rad: &[f64]) -> Result<Backbone> {
    let e = Expansion::new(arm, posture_rad)?;
    let n = e.n;
    let mut kappa = DMatrix::zeros(n, n);
    let mut imag: f64 = 0.0;
    // σ_i is κ_ii a_i² + Σ_j κ_ij a_j²: unit amplitudes of one mode, then pairs
    for i in 0..n {
        let mut a = vec![0.0; n];
        a[i] = 1.0;
        let (s, im, _) = e.shifts(&a)?;
        kappa[(i, i)] = s[i];
        imag = imag.max(im);
    }
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let mut a = vec![0.0; n];
            a[i] = 1.0;
            a[j] = 1.0;
            let (s, im, _) = e.shifts(&a)?;
            kappa[(i, j)] = s[i] - kappa[(i, i)];
            imag = imag.max(im);
        }
    }
    let (_, _, mut lines) = e.shifts(&vec![1.0; n])?;
    lines.sort_by(|a, b| a.margin.total_cmp(&b.margin));
    let nearest_resonance = lines.first().cloned();
    let mut near_resonances: Vec<Resonance> = Vec::new();
    for r in lines.into_iter().filter(Resonance::is_near) {
        // one entry per mode and frequency (k and its mirror are one line)
        if !near_resonances
            .iter()
            .any(|q| q.mode == r.mode && (q.margin - r.margin).abs() <= 1e-12)
        {
            near_resonances.push(r);
        }
    }
    let pole_omega_rad_s = modal_model(arm, posture_rad)?
        .modes
        .iter()
        .map(|m| m.pole_natural_frequency_hz * std::f64::consts::TAU)
        .collect();
    Ok(Backbone {
        omega_rad_s: e.omega.clone(),
        pole_omega_rad_s,
        shapes: e.shapes.clone(),
        mass_matrix: e.m0.map(|v| v.re),
        shift_coefficient: kappa,
        nearest_resonance,
        near_resonances,
        imaginary_ratio: imag,
    })
}

/// The constant part of q2 at modal amplitudes `a` (rad per joint): the
/// centre shift of the motion, for checking against
/// [`super::equilibrium::centre_offset_rad`].
#[cfg(test)]
pub(crate) fn centre_shift_rad(arm: &Arm, posture_rad: &[f64], a: &[f64]) -> Result<Vec<f64>> {
    let e = Expansion::new(arm, posture_rad)?;
    let q1 = e.first_order(a);
    let (q2, _) = e.second_order(&q1)?;
    let zero = vec![0; e.n];
    Ok(q2
        .terms
        .get(&zero)
        .map_or(vec![0.0; e.n], |v| v.iter().map(|c| c.re).collect()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model::equilibrium::{centre_offset_rad, Oscillation};

    #[test]
    fn one_link_has_no_shift() {
        let arm = Arm::uniform(1, Arm::thesis_link());
        let b = backbone(&arm, &[0.3]).unwrap();
        assert_eq!(b.shift_coefficient[(0, 0)], 0.0);
        assert!(b.nearest_resonance.is_none());
    }

    /// The constant line of q2 is the centre shift the averaged equations
    /// give (an independent derivation in equilibrium.rs), for both modes
    /// at once; the secular terms are real (a conservative system).
    #[test]
    fn centre_shift_agrees_with_the_averaged_equations() {
        let mut arm = Arm::uniform(3, Arm::thesis_link());
        arm.links[1].mass_kg = 0.2;
        arm.payload_mass_kg = 0.03;
        let q0 = [0.1, 1.9, -0.7];
        let b = backbone(&arm, &q0).unwrap();
        assert!(b.imaginary_ratio < 1e-9, "{}", b.imaginary_ratio);
        let a = [0.003, 0.002, 0.001];
        let got = centre_shift_rad(&arm, &q0, &a).unwrap();
        let osc: Vec<Oscillation> = (0..3)
            .map(|i| Oscillation {
                omega_rad_s: b.omega_rad_s[i],
                amplitude_rad: b
                    .joint_amplitude_rad(i, a[i])
                    .into_iter()
                    .map(|v| C::new(v, 0.0))
                    .collect(),
                mean_square_factor: 1.0,
            })
            .collect();
        let want = centre_offset_rad(&arm, &q0, &osc);
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.0);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-9 * scale, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn shift_is_quadratic_and_additive_over_modes() {
        let arm = Arm::uniform(2, Arm::thesis_link());
        let q0 = [0.0, 2.0];
        let e = Expansion::new(&arm, &q0).unwrap();
        let b = backbone(&arm, &q0).unwrap();
        let a = [0.013, 0.021];
        let (s, _, _) = e.shifts(&a).unwrap();
        let want = b.shift_rad_s(&a);
        for i in 0..2 {
            assert!((s[i] - want[i]).abs() < 1e-12 * want[i].abs().max(1e-30));
        }
    }

    #[test]
    fn chirp_factor_limits() {
        assert!((chirp_fit_factor(0.0, 0.0, 10.0) - 1.0).abs() < 1e-12);
        assert!((chirp_fit_factor(0.3, 0.0, 10.0) - 1.0).abs() < 1e-12);
        let g = chirp_fit_factor(0.01, 0.01, 20.0);
        assert!(g < 1.0 && g > 0.6, "{g}");
        // heavier decay of the shifting mode: less of its shift is seen
        assert!(chirp_fit_factor(0.01, 0.05, 20.0) < g);
    }

    /// A known chirp through the modal stage: a free decay at 2.818 Hz
    /// decaying at 0.0349 1/s over 81.7 s (alpha T = 2.85, the strongly
    /// damped mode of 3-link arm 149) whose frequency rises by 3.8e-5
    /// relative at the start, falling as the squared amplitude
    /// (e^{-2 alpha t}). The stage fits the drift (the record demands it)
    /// and reports the instantaneous frequency at its reference time, the
    /// segment's middle: e^{-2 alpha T / 2} = 5.8 % of the shift, which is
    /// what `omega_at_rad_s` predicts; a constant-frequency fit would see
    /// the chirp factor's 27 %.
    #[test]
    fn the_modal_stage_reports_a_decaying_chirp_at_its_reference_time() {
        let (alpha, t_end, f0, rel) = (0.0349, 81.7, 2.818, 3.8e-5);
        let w0 = std::f64::consts::TAU * f0;
        let kappa = rel * w0;
        let r = chirp_through_the_modal_stage(alpha, t_end, |t| {
            w0 * t + kappa * (-(-2.0 * alpha * t).exp_m1()) / (2.0 * alpha)
        });
        let m = &r.modes[0];
        // the backbone of this one-mode "arm": omega_0 and the shift
        // coefficient that makes kappa of the start amplitude 1
        let bb = test_backbone(w0.hypot(alpha), DMatrix::from_element(1, 1, kappa));
        let amps = [DecayingAmplitude {
            modal_amplitude: 1.0,
            decay_per_s: alpha,
        }];
        let at_s = m.reference_time_s - r.segment_s[0];
        let want_hz = bb.omega_at_rad_s(0, &amps, at_s) / std::f64::consts::TAU;
        let nat0_hz = bb.pole_omega_rad_s[0] / std::f64::consts::TAU;
        let seen = (m.frequency_hz - nat0_hz) / (want_hz - nat0_hz);
        assert!(
            (seen - 1.0).abs() < 0.05,
            "seen {seen} of the predicted shift at {at_s} s"
        );
        let constant = chirp_fit_factor(alpha, alpha, t_end);
        assert!(((want_hz - nat0_hz) / (rel * f0) - constant).abs() > 0.15);
    }

    #[test]
    fn the_drift_fit_share_of_the_modes_own_shift_is_its_value_at_the_reference_time() {
        for (alpha, t_end, t_m) in [(0.0349, 81.7, 40.85), (0.36, 49.0, 24.5), (0.05, 20.0, 7.0)] {
            let share = drift_fit_share(alpha, alpha, t_end, t_m);
            let want = (-2.0f64 * alpha * t_m).exp();
            assert!(
                (share - want).abs() < 1e-9 * want.max(1e-3),
                "{share} vs {want}"
            );
        }
        // a constant shift (the other mode does not decay) is seen whole
        assert!((drift_fit_share(0.2, 0.0, 30.0, 15.0) - 1.0).abs() < 1e-9);
        // a slowly decaying mode's shift, seen by a fast one: below its
        // start value, far above its value at the reference time (0.086)
        let s = drift_fit_share(0.36, 0.05, 49.0, 24.5);
        assert!(s < 1.0 && s > 3.0 * (-2.0f64 * 0.05 * 24.5).exp(), "{s}");
    }

    /// The drift model's map for another mode's shift, through the modal
    /// stage: a mode at 7.01 Hz decaying at 0.2 1/s over 40 s (arm 45's
    /// strongly damped mode 3, milder) whose frequency is shifted by its
    /// own squared amplitude (+4e-5 at the start, e^{-2 alpha t}) and by a
    /// slowly decaying mode's (-6e-5, e^{-2 beta t}, beta = 0.02). The stage
    /// fits the drift; what it reports is what `drift_fitted_omega_rad_s`
    /// predicts, not both shifts at the reference time.
    #[test]
    fn the_modal_stage_reports_another_modes_shift_as_the_drift_model_sees_it() {
        let (alpha, beta, t_end, f0) = (0.2, 0.02, 40.0, 7.01);
        let (own, other) = (4e-5, -6e-5);
        let w0 = std::f64::consts::TAU * f0;
        let psi = |c: f64, t: f64| -(-2.0 * c * t).exp_m1() / (2.0 * c);
        let r = chirp_through_the_modal_stage(alpha, t_end, |t| {
            w0 * t + own * w0 * psi(alpha, t) + other * w0 * psi(beta, t)
        });
        let m = &r.modes[0];
        let bb = test_backbone(
            w0.hypot(alpha),
            DMatrix::from_row_slice(2, 2, &[own * w0, other * w0, 0.0, 0.0]),
        );
        let amps = [
            DecayingAmplitude {
                modal_amplitude: 1.0,
                decay_per_s: m.decay_per_s,
            },
            DecayingAmplitude {
                modal_amplitude: 1.0,
                decay_per_s: beta,
            },
        ];
        let at_s = m.reference_time_s - r.segment_s[0];
        let nat0_hz = bb.pole_omega_rad_s[0] / std::f64::consts::TAU;
        let want_hz = bb.drift_fitted_omega_rad_s(0, &amps, m.decay_per_s, t_end, at_s)
            / std::f64::consts::TAU;
        let at_ref_hz = bb.omega_at_rad_s(0, &amps, at_s) / std::f64::consts::TAU;
        let seen = (m.frequency_hz - nat0_hz) / (want_hz - nat0_hz);
        println!(
            "reported shift {:+.3e}, drift-model prediction {:+.3e}, both shifts at the reference time {:+.3e}",
            (m.frequency_hz - nat0_hz) / nat0_hz,
            (want_hz - nat0_hz) / nat0_hz,
            (at_ref_hz - nat0_hz) / nat0_hz
        );
        assert!(
            (seen - 1.0).abs() < 0.05,
            "seen {seen} of the predicted shift"
        );
        // the frequency is reported where the spectrum measures it, early
        // in the decay, where both shifts at that time are near what the
        // regression sees (session 16: -3.598e-5 against -3.667e-5; at the
        // segment's middle they differed by more than 15 %); the drift
        // model's prediction is still the closer by far
        assert!(
            (m.frequency_hz - at_ref_hz).abs() > 5.0 * (m.frequency_hz - want_hz).abs(),
            "reported {} Hz, prediction {want_hz} Hz, both shifts at the reference time {at_ref_hz} Hz",
            m.frequency_hz
        );
    }

    /// A one-channel free decay 0.03 e^{-alpha t} cos(phase(t) + 0.3) at 60
    /// samples/s over `t_end` through `modal::identify` (one mode, from 0),
    /// which must fit the mode's frequency drift.
    fn chirp_through_the_modal_stage(
        alpha: f64,
        t_end: f64,
        phase: impl Fn(f64) -> f64,
    ) -> crate::modal::ModalResult {
        use crate::modal::records::{Channel, Record};
        use crate::modal::{identify, ModalOptions};
        let time_s: Vec<f64> = (0..(t_end * 60.0) as usize)
            .map(|k| k as f64 / 60.0)
            .collect();
        let values = time_s
            .iter()
            .map(|&t| 0.03 * (-alpha * t).exp() * (phase(t) + 0.3).cos())
            .collect();
        let rec = Record {
            source: "chirp".into(),
            time_s,
            channels: vec![Channel {
                name: "q".into(),
                values,
            }],
        };
        let opts = ModalOptions {
            modes: Some(1),
            from_s: Some(0.0),
            ..ModalOptions::default()
        };
        let r = identify(&rec, &opts).unwrap();
        assert!(r.modes[0].drift.is_some(), "{:?}", r.modes[0]);
        r
    }

    /// A backbone whose first mode's zero-amplitude frequency is `omega0`
    /// (the others' 1 rad/s), with the shift coefficients `kappa`.
    fn test_backbone(omega0: f64, kappa: DMatrix<f64>) -> Backbone {
        let n = kappa.nrows();
        let mut omega = vec![1.0; n];
        omega[0] = omega0;
        Backbone {
            omega_rad_s: omega.clone(),
            pole_omega_rad_s: omega,
            shapes: DMatrix::identity(n, n),
            mass_matrix: DMatrix::identity(n, n),
            shift_coefficient: kappa,
            nearest_resonance: None,
            near_resonances: Vec::new(),
            imaginary_ratio: 0.0,
        }
    }

    #[test]
    fn resonance_text() {
        let r = Resonance {
            mode: 1,
            combination: vec![2, 0],
            margin: 0.01,
        };
        assert_eq!(r.describe(), "2 f1 ≈ f2");
        let r = Resonance {
            mode: 2,
            combination: vec![1, -1, 0],
            margin: 0.01,
        };
        assert_eq!(r.describe(), "f1 - f2 ≈ f3");
    }
}
