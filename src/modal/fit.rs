//! Nonlinear least squares (Levenberg-Marquardt) of the modal model jointly
//! over all channels, on the actual sample times:
//!
//! y_c(t) = o_c + sum_k e^{-d_k tau} (A_ck cos phi_k(tau) + B_ck sin phi_k(tau)),
//! tau = t - t_ref,
//!
//! where component k is either a mode i (d = a_i, phi = phi_i) or a product
//! ([`super::products::Combination`] n: d = sum |n_i| a_i, phi = sum n_i
//! phi_i, no pole of its own). A mode's phase is w_i tau, or with its
//! frequency drift fitted ([`Layout::drift`])
//!
//! phi_i(tau) = w_i tau + g_i G(a_i, tau),
//! G(a, tau) = int_0^tau (e^{-2 a (s - tau_m)} - 1) ds,
//!
//! an instantaneous angular frequency w_i + g_i (e^{-2 a_i (tau - tau_m)} - 1)
//! linear in the mode's squared envelope (the backbone of a weakly
//! nonlinear mode, sampled as its amplitude decays), equal to w_i at the
//! segment's middle tau_m ([`Layout::drift_ref_s`]).
//!
//! Shared poles (a_i, w_i), per-channel coefficients (A, B) and a
//! per-channel constant offset o_c (the equilibrium the decay settles to).
//! Channels are weighted by 1 / sigma_c, sigma_c re-estimated from the
//! residuals of a first unweighted pass, so a noisy channel does not swamp
//! a clean one. NaN samples are skipped.
//!
//! The parameter layout ([`Layout`]): [a_1, w_1, .., a_m, w_m, then g_i of
//! every drifting mode, then per channel c: o_c, A_c1, B_c1, .., A_cK,
//! B_cK] over the K = m + products components. The solver is the crate's
//! one Levenberg-Marquardt ([`crate::numeric::lm`]) on its default schedule;
//! a trial step is admitted when every parameter is finite and every
//! component's frequency is positive, the zero-frequency products
//! (f_i - f_i, zero by construction) excepted.

use super::error::NumericalFailure;
use super::pencil::Pole;
use super::products::Combination;
use crate::numeric::lm;
use crate::numeric::svd::{self, SvdFailure};
use nalgebra::{DMatrix, DVector, Dyn};
use std::ops::Range;

/// The fitted model and its statistics.
#[derive(Debug, Clone)]
pub struct Fit {
    /// Where each parameter sits in [`Fit::params`] and [`Fit::covariance`].
    pub(crate) layout: Layout,
    /// The modes' poles (at the drift reference when a drift is fitted).
    pub poles: Vec<Pole>,
    /// Per mode: the drift g_i (rad/s; 0 where none is fitted).
    pub(crate) drift_rad_s: Vec<f64>,
    /// Per channel.
    pub(crate) offsets: Vec<f64>,
    /// Per channel, per component (modes, then products): (A, B).
    pub coeffs: Vec<Vec<(f64, f64)>>,
    /// Reference time of the coefficients (tau = 0).
    pub(crate) t_ref_s: f64,
    /// Covariance of all parameters (in [`Fit::layout`]), scaled by the
    /// weighted residual variance (white residuals).
    pub(crate) covariance: DMatrix<f64>,
    /// Residual standard deviation per channel (channel units).
    pub(crate) residual_std: Vec<f64>,
    /// Finite samples per channel.
    pub samples: Vec<usize>,
    /// The channel weights 1 / sigma_c of the last pass.
    pub(crate) weights: Vec<f64>,
    pub(crate) iterations: usize,
}

impl Fit {
    /// The fitted parameter vector (in [`Fit::layout`]).
    pub(crate) fn params(&self) -> Vec<f64> {
        self.layout
            .pack(&self.poles, &self.drift_rad_s, &self.offsets, &self.coeffs)
    }
    /// The pole of every component (modes, then products).
    pub(crate) fn component_poles(&self) -> Vec<Pole> {
        self.layout
            .components()
            .iter()
            .map(|c| c.pole(&self.poles))
            .collect()
    }
    /// Modes in the model.
    pub(crate) fn modes(&self) -> usize {
        self.layout.modes
    }
}

/// Where each parameter of the fit sits in the parameter vector, the one
/// place that knows the packing: `[a_1, w_1, .., a_m, w_m]` (the modes'
/// poles: decay and damped angular frequency), then the drift g_i of each
/// drifting mode, then per channel c: `[o_c, A_c1, B_c1, .., A_cK, B_cK]`
/// (offset, cosine and sine coefficient of every component: the modes,
/// then the products).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Modes (free poles).
    pub(crate) modes: usize,
    /// Per mode: whether its frequency drift is fitted.
    pub(crate) drift: Vec<bool>,
    /// Lines at combinations of the modes, their poles tied to the modes'.
    pub(crate) products: Vec<Combination>,
    pub(crate) channels: usize,
    /// tau_m: where a drifting mode's frequency is w_i (s after t_ref).
    pub(crate) drift_ref_s: f64,
}

impl Layout {
    /// `modes` damped sinusoids with free poles, no products, no drift.
    pub fn new(modes: usize, channels: usize) -> Self {
        Layout {
            modes,
            drift: vec![false; modes],
            products: Vec::new(),
            channels,
            drift_ref_s: 0.0,
        }
    }
    /// The same with `products` tied to the modes.
    pub fn with_products(mut self, products: Vec<Combination>) -> Self {
        self.products = products;
        self
    }
    /// The same with the drift of the flagged modes fitted about `ref_s`.
    pub(crate) fn with_drift(mut self, drift: Vec<bool>, ref_s: f64) -> Self {
        self.drift = drift;
        self.drift_ref_s = ref_s;
        self
    }
    /// Every component's combination: the modes (unit vectors), then the products.
    pub(crate) fn components(&self) -> Vec<Combination> {
        (0..self.modes)
            .map(|i| Combination::unit(self.modes, i))
            .chain(self.products.iter().cloned())
            .collect()
    }
    /// Number of components (modes and products).
    pub(crate) fn component_count(&self) -> usize {
        self.modes + self.products.len()
    }
    /// Number of parameters.
    pub(crate) fn len(&self) -> usize {
        self.offset(self.channels)
    }
    /// Number of nonlinear parameters (poles and drifts; they lead the vector).
    pub(crate) fn pole_params(&self) -> usize {
        2 * self.modes + self.drift_count()
    }
    /// Modes whose drift is fitted.
    pub(crate) fn drift_count(&self) -> usize {
        self.drift.iter().filter(|&&d| d).count()
    }
    /// Index of the decay a_k of mode k.
    pub(crate) fn decay(&self, k: usize) -> usize {
        2 * k
    }
    /// Index of the damped angular frequency w_k of mode k.
    pub(crate) fn omega(&self, k: usize) -> usize {
        2 * k + 1
    }
    /// Index of mode k's drift g_k, if fitted.
    pub(crate) fn drift_index(&self, k: usize) -> Option<usize> {
        self.drift
            .get(k)
            .copied()
            .unwrap_or(false)
            .then(|| 2 * self.modes + self.drift[..k].iter().filter(|&&d| d).count())
    }
    /// Whether component k sits at zero frequency (a pair product
    /// f_i - f_i: one coefficient, no sine).
    pub(crate) fn is_dc(&self, k: usize) -> bool {
        k >= self.modes && self.products[k - self.modes].is_dc()
    }
    /// Coefficients of component k in each channel: 2 (A, B), 1 (A) at DC.
    pub(crate) fn width(&self, k: usize) -> usize {
        if self.is_dc(k) {
            1
        } else {
            2
        }
    }
    /// Parameters of one channel: its offset and the components' coefficients.
    pub(crate) fn channel_block(&self) -> usize {
        1 + (0..self.component_count())
            .map(|k| self.width(k))
            .sum::<usize>()
    }
    /// Index of the offset o_c of channel c (the start of its block).
    pub(crate) fn offset(&self, c: usize) -> usize {
        self.pole_params() + c * self.channel_block()
    }
    /// Index of the cosine coefficient A_ck.
    pub(crate) fn cos_coeff(&self, c: usize, k: usize) -> usize {
        self.offset(c) + 1 + (0..k).map(|j| self.width(j)).sum::<usize>()
    }
    /// Index of the sine coefficient B_ck (None at DC).
    pub(crate) fn sin_coeff(&self, c: usize, k: usize) -> Option<usize> {
        (!self.is_dc(k)).then(|| self.cos_coeff(c, k) + 1)
    }
    /// The coefficient indices of component k over all channels (A, B per channel).
    pub(crate) fn coeff_indices(&self, k: usize) -> Vec<usize> {
        (0..self.channels)
            .flat_map(|c| std::iter::once(self.cos_coeff(c, k)).chain(self.sin_coeff(c, k)))
            .collect()
    }
    /// The vector of the modes' `poles` and `drift` (per mode, rad/s;
    /// ignored where not fitted; may be empty), per-channel `offsets` and
    /// `coeffs` (per channel, per component: (A, B)).
    pub(crate) fn pack(
        &self,
        poles: &[Pole],
        drift: &[f64],
        offsets: &[f64],
        coeffs: &[Vec<(f64, f64)>],
    ) -> Vec<f64> {
        let mut p = vec![0.0; self.len()];
        for (k, pole) in poles.iter().enumerate().take(self.modes) {
            p[self.decay(k)] = pole.decay_per_s;
            p[self.omega(k)] = pole.omega_rad_s;
            if let Some(i) = self.drift_index(k) {
                p[i] = drift.get(k).copied().unwrap_or(0.0);
            }
        }
        for c in 0..self.channels {
            p[self.offset(c)] = offsets.get(c).copied().unwrap_or(0.0);
            for k in 0..self.component_count() {
                let (a, b) = coeffs
                    .get(c)
                    .and_then(|v| v.get(k))
                    .copied()
                    .unwrap_or((0.0, 0.0));
                p[self.cos_coeff(c, k)] = a;
                if let Some(i) = self.sin_coeff(c, k) {
                    p[i] = b;
                }
            }
        }
        p
    }
    /// The modes' poles in `params`.
    pub(crate) fn poles(&self, params: &[f64]) -> Vec<Pole> {
        (0..self.modes)
            .map(|k| Pole {
                decay_per_s: params[self.decay(k)],
                omega_rad_s: params[self.omega(k)],
            })
            .collect()
    }
    /// The modes' drifts in `params` (0 where not fitted).
    pub(crate) fn drifts(&self, params: &[f64]) -> Vec<f64> {
        (0..self.modes)
            .map(|k| self.drift_index(k).map_or(0.0, |i| params[i]))
            .collect()
    }
    /// The per-channel offsets in `params`.
    pub(crate) fn offsets(&self, params: &[f64]) -> Vec<f64> {
        (0..self.channels).map(|c| params[self.offset(c)]).collect()
    }
    /// The (A, B) coefficients in `params`, per channel, per component.
    pub(crate) fn coeffs(&self, params: &[f64]) -> Vec<Vec<(f64, f64)>> {
        (0..self.channels)
            .map(|c| {
                (0..self.component_count())
                    .map(|k| {
                        let b = self.sin_coeff(c, k).map_or(0.0, |i| params[i]);
                        (params[self.cos_coeff(c, k)], b)
                    })
                    .collect()
            })
            .collect()
    }
    /// The 2x2 block (cov_aa, cov_aw, cov_ww) of mode k's pole in a
    /// covariance matrix of this layout.
    pub(crate) fn pole_covariance(&self, cov: &DMatrix<f64>, k: usize) -> (f64, f64, f64) {
        let (a, w) = (self.decay(k), self.omega(k));
        (cov[(a, a)], cov[(a, w)], cov[(w, w)])
    }
}

/// Observations: (channel, tau, value) for every finite sample.
pub struct Obs {
    pub(crate) chan: Vec<usize>,
    pub(crate) tau: Vec<f64>,
    pub(crate) y: Vec<f64>,
}

impl Obs {
    pub fn new(time_s: &[f64], channels: &[&[f64]], t_ref_s: f64) -> Obs {
        let mut o = Obs {
            chan: Vec::new(),
            tau: Vec::new(),
            y: Vec::new(),
        };
        for (c, ch) in channels.iter().enumerate() {
            for (&t, &v) in time_s.iter().zip(ch.iter()) {
                if v.is_finite() && t.is_finite() {
                    o.chan.push(c);
                    o.tau.push(t - t_ref_s);
                    o.y.push(v);
                }
            }
        }
        o
    }
    pub(crate) fn len(&self) -> usize {
        self.y.len()
    }
}

/// int_0^tau e^{-c s} ds and int_0^tau s e^{-c s} ds, stable for small c tau.
fn exp_integrals(c: f64, tau: f64) -> (f64, f64) {
    let x = c * tau;
    if x.abs() < 1e-4 {
        (
            tau * (1.0 - x / 2.0 + x * x / 6.0),
            tau * tau * (0.5 - x / 3.0 + x * x / 8.0),
        )
    } else {
        let e = (-x).exp();
        (-(-x).exp_m1() / c, (-(-x).exp_m1() - x * e) / (c * c))
    }
}

/// G(a, tau) = int_0^tau (e^{-2 a (s - tau_m)} - 1) ds and dG/da.
pub(crate) fn drift_phase(a: f64, tau: f64, tau_m: f64) -> (f64, f64) {
    let c = 2.0 * a;
    let (g1, h) = exp_integrals(c, tau);
    let em = (c * tau_m).exp();
    (em * g1 - tau, 2.0 * tau_m * em * g1 - 2.0 * em * h)
}

/// Per mode at one tau: the phase, d phase / d a, and G (d phase / d g).
fn mode_phases(params: &[f64], layout: &Layout, tau: f64, out: &mut [(f64, f64, f64)]) {
    for (k, o) in out.iter_mut().enumerate().take(layout.modes) {
        let (a, w) = (params[layout.decay(k)], params[layout.omega(k)]);
        *o = match layout.drift_index(k) {
            Some(i) => {
                let (g, dg) = drift_phase(a, tau, layout.drift_ref_s);
                (w * tau + params[i] * g, params[i] * dg, g)
            }
            None => (w * tau, 0.0, 0.0),
        };
    }
}

/// One component as the model evaluates it: the modes it is made of and
/// where its coefficients sit in a channel's block. An oscillating
/// component is e^{-d tau} (A cos phi + B sin phi); a zero-frequency one
/// A (e^{-d (tau - tau_m)} - 1), zero at the reference so that the offsets
/// stay the motion's centre there.
struct Component {
    /// (mode q, its decay weight w_q, its frequency multiple n_q) for every
    /// mode the component involves: d = sum w_q a_q, phi = sum n_q phi_q.
    modes: Vec<(usize, u32, i32)>,
    /// Index of A from the channel's offset (B follows it, but at DC).
    a_from_offset: usize,
    dc: bool,
    /// At DC, e^{d tau_m}: e^{-d (tau - tau_m)} = e^{d tau_m} prod_q
    /// (e^{-a_q tau})^{w_q}.
    dc_scale: f64,
}

impl Component {
    /// Every component of `layout` at `params`.
    fn all(layout: &Layout, params: &[f64]) -> Vec<Component> {
        let mut a_from_offset = 1;
        layout
            .components()
            .iter()
            .enumerate()
            .map(|(k, comb)| {
                let modes: Vec<(usize, u32, i32)> = (0..layout.modes)
                    .filter(|&q| comb.decay_weight(q) != 0.0)
                    .map(|q| (q, comb.n[q].unsigned_abs() + 2 * comb.pairs[q], comb.n[q]))
                    .collect();
                let dc = layout.is_dc(k);
                let d: f64 = modes
                    .iter()
                    .map(|&(q, w, _)| w as f64 * params[layout.decay(q)])
                    .sum();
                let c = Component {
                    modes,
                    a_from_offset,
                    dc,
                    dc_scale: if dc {
                        (d * layout.drift_ref_s).exp()
                    } else {
                        1.0
                    },
                };
                a_from_offset += layout.width(k);
                c
            })
            .collect()
    }

    /// e^{-d tau}, cos phi and sin phi from each mode's e^{-a_q tau},
    /// cos phi_q and sin phi_q (`rot`): products of the modes' own, so a
    /// product line costs no exponential or sine of its own.
    #[inline]
    fn rotation(&self, rot: &[(f64, f64, f64)]) -> (f64, f64, f64) {
        let (mut e, mut co, mut s) = (1.0, 1.0, 0.0);
        for &(q, w, n) in &self.modes {
            let (eq, cq, sq) = rot[q];
            for _ in 0..w {
                e *= eq;
            }
            let sq = if n < 0 { -sq } else { sq };
            for _ in 0..n.unsigned_abs() {
                (co, s) = (co * cq - s * sq, co * sq + s * cq);
            }
        }
        (e, co, s)
    }
}

/// Model values of the observations `rows` and, if `jac` is given (as
/// many rows as `rows`, zeroed), the Jacobian d model / d params written
/// into it: row r of both is observation `rows.start + r`.
fn model_into(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    rows: Range<usize>,
    jac: Option<&mut DMatrix<f64>>,
) -> Vec<f64> {
    model_into_columns(obs, params, layout, rows, jac, false)
}

/// [`model_into`]; with `compact`, the Jacobian has only the columns a
/// row of one channel can touch: the pole parameters, then that channel's
/// block (its offset and coefficients), `pole_params + channel_block`
/// columns in all ([`compact_columns`] maps them back).
fn model_into_columns(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    rows: Range<usize>,
    mut jac: Option<&mut DMatrix<f64>>,
    compact: bool,
) -> Vec<f64> {
    let comps = Component::all(layout, params);
    let drift: Vec<Option<usize>> = (0..layout.modes).map(|q| layout.drift_index(q)).collect();
    let mut ph = vec![(0.0, 0.0, 0.0); layout.modes];
    let mut rot = vec![(0.0, 0.0, 0.0); layout.modes];
    let mut m = vec![0.0; rows.len()];
    let tau_m = layout.drift_ref_s;
    for (r, i) in rows.enumerate() {
        let c = obs.chan[i];
        let tau = obs.tau[i];
        let base = layout.offset(c);
        let jbase = if compact { layout.pole_params() } else { base };
        let mut v = params[base];
        mode_phases(params, layout, tau, &mut ph);
        for (q, o) in rot.iter_mut().enumerate() {
            let (s, co) = ph[q].0.sin_cos();
            *o = ((-params[layout.decay(q)] * tau).exp(), co, s);
        }
        if let Some(j) = jac.as_mut() {
            j[(r, jbase)] = 1.0;
        }
        for cp in &comps {
            let ia = base + cp.a_from_offset;
            let ja = jbase + cp.a_from_offset;
            let ca = params[ia];
            let (e, co, s) = cp.rotation(&rot);
            if cp.dc {
                // zero frequency: A (e^{-d (tau - tau_m)} - 1)
                let e = e * cp.dc_scale;
                if let Some(j) = jac.as_mut() {
                    for &(q, w, _) in &cp.modes {
                        j[(r, layout.decay(q))] += -(w as f64) * (tau - tau_m) * ca * e;
                    }
                    j[(r, ja)] = e - 1.0;
                }
                v += ca * (e - 1.0);
                continue;
            }
            let cb = params[ia + 1];
            let term = e * (ca * co + cb * s);
            if let Some(j) = jac.as_mut() {
                let dphase = e * (-ca * s + cb * co);
                for &(q, w, n) in &cp.modes {
                    let nq = n as f64;
                    j[(r, layout.decay(q))] += -(w as f64) * tau * term + nq * ph[q].1 * dphase;
                    j[(r, layout.omega(q))] += nq * tau * dphase;
                    if let Some(g) = drift[q] {
                        j[(r, g)] += nq * ph[q].2 * dphase;
                    }
                }
                j[(r, ja)] = e * co;
                j[(r, ja + 1)] = e * s;
            }
            v += term;
        }
        m[r] = v;
    }
    m
}

/// Model values at every observation.
pub(crate) fn model(obs: &Obs, params: &[f64], layout: &Layout) -> Vec<f64> {
    model_into(obs, params, layout, 0..obs.len(), None)
}

/// Model values and the whole Jacobian d model / d params (observations x
/// parameters: for tests and short records; the fit itself works on
/// blocks of it, [`for_each_block`]).
#[cfg(test)]
pub(crate) fn model_and_jacobian(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
) -> (Vec<f64>, DMatrix<f64>) {
    let mut jac = DMatrix::<f64>::zeros(obs.len(), layout.len());
    let m = model_into(obs, params, layout, 0..obs.len(), Some(&mut jac));
    (m, jac)
}

/// Observations per block of Jacobian rows. The fit never holds the whole
/// Jacobian (observations x parameters, tens of MB for a long record with
/// its products), only one block of it and what it accumulates from the
/// blocks (J^T J, J^T r, a few columns): its memory does not grow with the
/// record's length beyond the observations themselves.
pub(crate) const BLOCK_ROWS: usize = 2048;

/// The row ranges of the blocks of `n` observations.
pub(crate) fn blocks(n: usize) -> impl Iterator<Item = Range<usize>> {
    (0..n)
        .step_by(BLOCK_ROWS)
        .map(move |first| first..(first + BLOCK_ROWS).min(n))
}

/// The weighted residuals (y - model) w_c and Jacobian rows (scaled by
/// w_c) of the observations `rows`.
pub(crate) fn weighted_block(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    w: &[f64],
    rows: Range<usize>,
) -> (DVector<f64>, DMatrix<f64>) {
    let first = rows.start;
    let n = rows.len();
    let mut jac = DMatrix::<f64>::zeros(n, layout.len());
    let m = model_into(obs, params, layout, rows, Some(&mut jac));
    let wr = DVector::from_fn(n, |r, _| w[obs.chan[first + r]]);
    let residual = DVector::from_fn(n, |r, _| (obs.y[first + r] - m[r]) * wr[r]);
    for mut col in jac.column_iter_mut() {
        col.component_mul_assign(&wr);
    }
    (residual, jac)
}

/// The row ranges of blocks of at most [`BLOCK_ROWS`] observations of one
/// channel each (the observations of a channel are consecutive in
/// [`Obs::new`]; a block ends where the channel changes).
fn channel_blocks(obs: &Obs) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut first = 0;
    for i in 1..=obs.len() {
        if i == obs.len() || obs.chan[i] != obs.chan[first] || i - first == BLOCK_ROWS {
            if i > first {
                out.push(first..i);
            }
            first = i;
        }
    }
    out
}

/// Where the columns of a compact Jacobian block of channel `c`
/// ([`model_into_columns`]) sit in the whole parameter vector.
fn compact_columns(layout: &Layout, c: usize) -> Vec<usize> {
    let p = layout.pole_params();
    (0..p)
        .chain(layout.offset(c)..layout.offset(c) + layout.channel_block())
        .collect()
}

/// One block of the weighted problem of one channel ([`channel_blocks`])
/// with only the Jacobian columns its rows touch: observations
/// `first..first + n` of `channel`, their residuals (y - model) w_c, and
/// the Jacobian's columns `columns` (the poles, then the channel's own
/// block) scaled by w_c.
pub(crate) struct ChannelBlock<'a> {
    pub(crate) first: usize,
    pub(crate) residual: &'a DVector<f64>,
    pub(crate) jacobian: &'a DMatrix<f64>,
    pub(crate) columns: &'a [usize],
}

/// The weighted residuals and compact Jacobian blocks of `obs` at
/// `params` ([`ChannelBlock`]), handed to `visit` in observation order.
pub(crate) fn for_each_channel_block(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    w: &[f64],
    mut visit: impl FnMut(ChannelBlock<'_>),
) {
    let nk = layout.pole_params() + layout.channel_block();
    let mut jac = DMatrix::<f64>::zeros(0, nk);
    let columns: Vec<Vec<usize>> = (0..layout.channels)
        .map(|c| compact_columns(layout, c))
        .collect();
    for rows in channel_blocks(obs) {
        // a cancelled call stops here; identify() returns Error::Cancelled
        if crate::progress::cancel_requested() {
            return;
        }
        let c = obs.chan[rows.start];
        let (first, n) = (rows.start, rows.len());
        if jac.nrows() != n {
            jac = DMatrix::<f64>::zeros(n, nk);
        } else {
            jac.fill(0.0);
        }
        let m = model_into_columns(obs, params, layout, rows, Some(&mut jac), true);
        let wc = w[c];
        let residual = DVector::from_fn(n, |r, _| (obs.y[first + r] - m[r]) * wc);
        jac *= wc;
        visit(ChannelBlock {
            first,
            residual: &residual,
            jacobian: &jac,
            columns: &columns[c],
        });
    }
}

/// J_w^T J_w and J_w^T r_w of the weighted problem, accumulated block by
/// block, each block of one channel and with only the columns that
/// channel's rows touch ([`for_each_channel_block`]), so the cost per
/// observation is (poles + one channel's block)^2 rather than (poles +
/// every channel's block)^2: linear in samples x channels. The whole
/// Jacobian's J^T J is the test's reference.
pub(crate) fn normal_equations(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
    w: &[f64],
) -> (DMatrix<f64>, DVector<f64>) {
    let np = layout.len();
    let nk = layout.pole_params() + layout.channel_block();
    let mut jtj = DMatrix::<f64>::zeros(np, np);
    let mut rhs = DVector::<f64>::zeros(np);
    let mut small = DMatrix::<f64>::zeros(nk, nk);
    let mut small_rhs = DVector::<f64>::zeros(nk);
    for_each_channel_block(obs, params, layout, w, |b| {
        small.gemm_tr(1.0, b.jacobian, b.jacobian, 0.0);
        small_rhs.gemv_tr(1.0, b.jacobian, b.residual, 0.0);
        for (a, &ia) in b.columns.iter().enumerate() {
            rhs[ia] += small_rhs[a];
            for (c, &ic) in b.columns.iter().enumerate() {
                jtj[(ia, ic)] += small[(a, c)];
            }
        }
    });
    (jtj, rhs)
}

/// The weighted information matrix J_w^T J_w.
pub(crate) fn information(obs: &Obs, params: &[f64], layout: &Layout, w: &[f64]) -> DMatrix<f64> {
    normal_equations(obs, params, layout, w).0
}

/// Offsets and coefficients by linear least squares for the nonlinear
/// parameters (poles, drifts) of `params`; returns the whole vector.
/// Channel c's basis is the model's Jacobian columns of its offset and
/// coefficients (the model is linear in them), taken block by block (one
/// channel's rows each, [`channel_blocks`]) into a QR factorisation
/// ([`RowsQr`]).
fn linear_coefficients(
    obs: &Obs,
    params: &[f64],
    layout: &Layout,
) -> Result<Vec<f64>, NumericalFailure> {
    let mut params = params.to_vec();
    let q = layout.channel_block();
    let p = layout.pole_params();
    let mut per_channel: Vec<RowsQr> = (0..layout.channels).map(|_| RowsQr::new(q)).collect();
    let mut rows = vec![0usize; layout.channels];
    let mut finite = true;
    for block in channel_blocks(obs) {
        if crate::progress::cancel_requested() {
            break; // identify() returns Error::Cancelled
        }
        let c = obs.chan[block.start];
        let (first, n) = (block.start, block.len());
        let mut jac = DMatrix::<f64>::zeros(n, p + q);
        let m = model_into_columns(obs, &params, layout, block, Some(&mut jac), true);
        let a = jac.columns(p, q).into_owned();
        // y = residual + the model, which is a x (linear in these)
        let base = layout.offset(c);
        let x = DVector::<f64>::from_fn(q, |j, _| params[base + j]);
        let y = DVector::<f64>::from_fn(n, |r, _| obs.y[first + r] - m[r]) + &a * x;
        finite &= a.iter().chain(y.iter()).all(|v| v.is_finite());
        rows[c] += n;
        per_channel[c].push(&a, &y);
    }
    if !finite {
        return Err(NumericalFailure(
            "linear coefficients: non-finite basis (a pole out of range)".into(),
        ));
    }
    for (c, ls) in per_channel.iter().enumerate() {
        if rows[c] < q {
            return Err(NumericalFailure(format!(
                "channel {c}: {} samples for {q} coefficients",
                rows[c]
            )));
        }
        let x = ls
            .solve(1e-12)
            .map_err(|e| NumericalFailure(format!("linear coefficients: {e}")))?;
        let base = layout.offset(c);
        for j in 0..q {
            params[base + j] = x[j];
        }
    }
    Ok(params)
}

/// Least squares min |A x - y| from blocks of rows of A and y, holding
/// only the triangle R of A's QR factorisation and Q^T y: the same
/// solution (to rounding) as a factorisation of the whole A, in memory
/// independent of its number of rows.
struct RowsQr {
    r: DMatrix<f64>,
    qty: DVector<f64>,
}

impl RowsQr {
    fn new(cols: usize) -> Self {
        RowsQr {
            r: DMatrix::zeros(0, cols),
            qty: DVector::zeros(0),
        }
    }

    /// Append the rows `a` (with right-hand side `y`).
    fn push(&mut self, a: &DMatrix<f64>, y: &DVector<f64>) {
        let (k, n) = (self.r.nrows(), self.r.ncols());
        let mut m = DMatrix::<f64>::zeros(k + a.nrows(), n);
        m.rows_mut(0, k).copy_from(&self.r);
        m.rows_mut(k, a.nrows()).copy_from(a);
        let mut rhs = DVector::<f64>::zeros(k + a.nrows());
        rhs.rows_mut(0, k).copy_from(&self.qty);
        rhs.rows_mut(k, a.nrows()).copy_from(y);
        let qr = m.qr();
        qr.q_tr_mul(&mut rhs);
        let r = qr.r();
        self.qty = rhs.rows(0, r.nrows()).into_owned();
        self.r = r;
    }

    /// The solution, singular values of A below `eps` taken as zero.
    fn solve(&self, eps: f64) -> Result<DVector<f64>, SvdFailure> {
        let q = DMatrix::from_column_slice(self.qty.len(), 1, self.qty.as_slice());
        let x = svd::solve(&self.r, &q, eps)?;
        Ok(x.column(0).into_owned())
    }
}

fn weighted_cost(obs: &Obs, m: &[f64], w: &[f64]) -> f64 {
    (0..obs.len())
        .map(|i| {
            let r = (obs.y[i] - m[i]) * w[obs.chan[i]];
            r * r
        })
        .sum()
}

/// The weighted least-squares problem of one pass, for [`lm::solve`].
struct WeightedFit<'a> {
    obs: &'a Obs,
    layout: &'a Layout,
    /// Per-channel weights 1 / sigma_c.
    w: &'a [f64],
}

impl lm::LeastSquares<Dyn> for WeightedFit<'_> {
    type Eval = ();

    fn evaluate(&self, x: &DVector<f64>) -> (f64, ()) {
        let m = model(self.obs, x.as_slice(), self.layout);
        (weighted_cost(self.obs, &m, self.w), ())
    }

    fn normal_equations(&self, x: &DVector<f64>, _: ()) -> lm::NormalEquations<Dyn> {
        let (jtj, rhs) = normal_equations(self.obs, x.as_slice(), self.layout, self.w);
        lm::NormalEquations { jtj, rhs }
    }

    /// Every parameter finite, and every component's frequency positive
    /// (the decay may go slightly negative in noise) but the
    /// zero-frequency products' (f1 - f1: zero by construction, at every
    /// trial; were they held to it, no step of a model with one would ever
    /// be admitted and its poles would stay at their start).
    fn admissible(&self, trial: &DVector<f64>) -> bool {
        if trial.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let poles = self.layout.poles(trial.as_slice());
        poles.iter().all(|p| p.omega_rad_s > 0.0)
            && self
                .layout
                .products
                .iter()
                .filter(|c| !c.is_dc())
                .all(|c| c.omega_rad_s(&poles) > 0.0)
    }

    /// The cost no longer falls (relative 1e-14) or the poles no longer
    /// move (relative 1e-11).
    fn converged(&self, s: &lm::Step<'_, Dyn>) -> bool {
        let rel = (s.cost_before - s.cost_after) / s.cost_before.max(1e-300);
        let step_rel = (0..2 * self.layout.modes)
            .map(|k| (s.delta[k] / s.from[k].abs().max(1e-12)).abs())
            .fold(0.0, f64::max);
        rel < 1e-14 || step_rel < 1e-11
    }
}

/// Levenberg-Marquardt from `params`, channel weights `w`, on the default
/// schedule ([`lm::Schedule::default`] is this fit's). Returns the
/// parameters, the weighted information matrix J_w^T J_w at the solution
/// and the iterations.
fn levenberg_marquardt(
    obs: &Obs,
    params: Vec<f64>,
    layout: &Layout,
    w: &[f64],
) -> (Vec<f64>, DMatrix<f64>, usize) {
    let problem = WeightedFit { obs, layout, w };
    let out = lm::solve(
        &problem,
        DVector::from_vec(params),
        &lm::Schedule::default(),
    );
    let params = out.x.as_slice().to_vec();
    let info = information(obs, &params, layout, w);
    (params, info, out.iterations)
}

/// Residual std per channel (each channel charged its own block and a
/// share of the shared parameters) and the samples per channel.
fn residual_std(obs: &Obs, params: &[f64], layout: &Layout) -> (Vec<f64>, Vec<usize>) {
    let n_chan = layout.channels;
    let m = model(obs, params, layout);
    let mut ss = vec![0.0; n_chan];
    let mut cnt = vec![0usize; n_chan];
    for i in 0..obs.len() {
        let r = obs.y[i] - m[i];
        ss[obs.chan[i]] += r * r;
        cnt[obs.chan[i]] += 1;
    }
    let per = layout.channel_block() as f64 + layout.pole_params() as f64 / n_chan as f64;
    let sd = (0..n_chan)
        .map(|c| (ss[c] / (cnt[c] as f64 - per).max(1.0)).sqrt())
        .collect();
    (sd, cnt)
}

/// Channel weights 1 / sigma_c; a channel fitted exactly (a constant, a
/// noise-free signal) gets its sigma floored at 1e-6 of the largest, so a
/// weight stays finite.
fn weights(sd: &[f64]) -> Vec<f64> {
    let top = sd
        .iter()
        .cloned()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let floor = (1e-6 * top).max(1e-300);
    sd.iter()
        .map(|s| {
            if s.is_finite() {
                1.0 / s.max(floor)
            } else {
                0.0
            }
        })
        .collect()
}

/// Where a fit starts: the modes' poles and drifts (per mode, rad/s; empty: 0).
#[derive(Debug, Clone, Default)]
pub struct Start {
    pub poles: Vec<Pole>,
    pub drift_rad_s: Vec<f64>,
}

/// Fit `start` poles (and everything linear) to the channels: a sum of
/// damped sinusoids with free poles.
#[cfg(test)]
pub(crate) fn fit_damped_sinusoids(
    time_s: &[f64],
    channels: &[&[f64]],
    start: &[Pole],
    t_ref_s: f64,
) -> Result<Fit, NumericalFailure> {
    let layout = Layout::new(start.len(), channels.len());
    let obs = Obs::new(time_s, channels, t_ref_s);
    let start = Start {
        poles: start.to_vec(),
        drift_rad_s: Vec::new(),
    };
    fit_model(&obs, &layout, &start, t_ref_s)
}

/// Fit the model of `layout` to `obs` from `start` (everything linear by
/// least squares first), in two weighted passes.
pub fn fit_model(
    obs: &Obs,
    layout: &Layout,
    start: &Start,
    t_ref_s: f64,
) -> Result<Fit, NumericalFailure> {
    let np = layout.len();
    if crate::progress::cancel_requested() {
        return Err(NumericalFailure("stopped on request".into()));
    }
    if obs.len() < np + 2 {
        return Err(NumericalFailure(format!(
            "{} samples for {np} parameters",
            obs.len()
        )));
    }
    let p0 = linear_coefficients(
        obs,
        &layout.pack(&start.poles, &start.drift_rad_s, &[], &[]),
        layout,
    )?;
    // pass 1: equal weights scaled by the first residual level
    let (sd0, _) = residual_std(obs, &p0, layout);
    let w0 = weights(&sd0);
    let (p1, _, it1) = levenberg_marquardt(obs, p0, layout, &w0);
    if crate::progress::cancel_requested() {
        // identify() returns Error::Cancelled; skip the covariance's work
        return Err(NumericalFailure("stopped on request".into()));
    }
    // pass 2: weights from the converged residuals
    let (sd1, _) = residual_std(obs, &p1, layout);
    let w1 = weights(&sd1);
    let (p, jtj, it2) = levenberg_marquardt(obs, p1, layout, &w1);
    let (sd, samples) = residual_std(obs, &p, layout);
    // covariance: s^2 (J_w^T J_w)^-1 with s^2 the weighted residual variance
    let m = model(obs, &p, layout);
    let wrss = weighted_cost(obs, &m, &w1);
    let s2 = wrss / (obs.len() as f64 - np as f64).max(1.0);
    let inv = invert_spd(&jtj)?;
    let covariance = inv * s2;
    Ok(Fit {
        poles: layout.poles(&p),
        drift_rad_s: layout.drifts(&p),
        offsets: layout.offsets(&p),
        coeffs: layout.coeffs(&p),
        layout: layout.clone(),
        t_ref_s,
        covariance,
        residual_std: sd,
        samples,
        weights: w1,
        iterations: it1 + it2,
    })
}

/// `fit`, found on a decimated copy of the record ([`super::decimate`]),
/// moved onto the whole-rate observations `obs` (tau from `t_ref_s`): its
/// poles and drifts as they are (the drift reference moved with t_ref),
/// the offsets and coefficients by linear least squares on `obs`, and the
/// residual std, weights and white covariance recomputed there as
/// [`fit_model`] leaves them.
pub(crate) fn at_full_rate(fit: &Fit, obs: &Obs, t_ref_s: f64) -> Result<Fit, NumericalFailure> {
    let mut layout = fit.layout.clone();
    layout.drift_ref_s += fit.t_ref_s - t_ref_s;
    let p0 = layout.pack(&fit.poles, &fit.drift_rad_s, &[], &[]);
    let p = linear_coefficients(obs, &p0, &layout)?;
    let (sd, samples) = residual_std(obs, &p, &layout);
    let w = weights(&sd);
    let jtj = information(obs, &p, &layout, &w);
    let m = model(obs, &p, &layout);
    let s2 = weighted_cost(obs, &m, &w) / (obs.len() as f64 - layout.len() as f64).max(1.0);
    let covariance = invert_spd(&jtj)? * s2;
    Ok(Fit {
        poles: layout.poles(&p),
        drift_rad_s: layout.drifts(&p),
        offsets: layout.offsets(&p),
        coeffs: layout.coeffs(&p),
        layout,
        t_ref_s,
        covariance,
        residual_std: sd,
        samples,
        weights: w,
        iterations: fit.iterations,
    })
}

/// Inverse of a symmetric positive (semi)definite matrix, by Cholesky with
/// Jacobi scaling (the columns differ by orders of magnitude).
pub(crate) fn invert_spd(a: &DMatrix<f64>) -> Result<DMatrix<f64>, NumericalFailure> {
    if a.iter().any(|v| !v.is_finite()) {
        return Err(NumericalFailure(
            "covariance: non-finite information matrix".into(),
        ));
    }
    let n = a.nrows();
    let d: Vec<f64> = (0..n).map(|i| a[(i, i)].max(1e-300).sqrt()).collect();
    let mut s = a.clone();
    for i in 0..n {
        for j in 0..n {
            s[(i, j)] /= d[i] * d[j];
        }
    }
    let inv = match s.clone().cholesky() {
        Some(c) => c.inverse(),
        None => svd::pseudo_inverse(&s, 1e-14)
            .map_err(|e| NumericalFailure(format!("covariance: {e}")))?,
    };
    let mut out = inv;
    for i in 0..n {
        for j in 0..n {
            out[(i, j)] /= d[i] * d[j];
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn recovers_poles_offsets_and_coefficients_from_a_rough_start() {
        let p = [Pole::from_modal(0.9, 0.002), Pole::from_modal(1.6, 0.005)];
        let t: Vec<f64> = (0..600).map(|i| i as f64 / 30.0).collect();
        let ch = |o: f64, a: [f64; 4]| -> Vec<f64> {
            t.iter()
                .map(|&t| {
                    o + (0..2)
                        .map(|k| {
                            (-p[k].decay_per_s * t).exp()
                                * (a[2 * k] * (p[k].omega_rad_s * t).cos()
                                    + a[2 * k + 1] * (p[k].omega_rad_s * t).sin())
                        })
                        .sum::<f64>()
                        // deterministic small "noise"
                        + 1e-5 * ((t * 1234.567).sin())
                })
                .collect()
        };
        let c1 = ch(0.5, [0.04, 0.01, -0.01, 0.005]);
        let c2 = ch(-1.2, [-0.02, 0.0, 0.03, 0.01]);
        let start = [
            Pole::from_modal(0.901, 0.003),
            Pole::from_modal(1.598, 0.004),
        ];
        let f = fit_damped_sinusoids(&t, &[&c1, &c2], &start, 0.0).unwrap();
        assert!((f.poles[0].natural_frequency_hz() - 0.9).abs() < 1e-6);
        assert!((f.poles[1].damping_ratio() - 0.005).abs() < 5e-5);
        assert!((f.offsets[0] - 0.5).abs() < 1e-5 && (f.offsets[1] + 1.2).abs() < 1e-5);
        assert!((f.coeffs[1][1].0 - 0.03).abs() < 1e-4);
        assert!(f.residual_std[0] < 2e-5);
    }

    /// A model with a zero-frequency product (f1 - f1, with 2 f1 and
    /// f1 + f2) fitted from start poles off the record's: the poles must
    /// move to the record's (they stayed at the start while the admissible
    /// test held the zero-frequency product's frequency to be positive).
    #[test]
    fn a_model_with_a_zero_frequency_product_moves_its_poles() {
        let l = Layout::new(2, 2).with_products(vec![
            Combination::new(vec![2, 0]),
            Combination::new(vec![1, 1]),
            Combination::dc(2, 0),
        ]);
        let t: Vec<f64> = (0..600).map(|i| i as f64 / 30.0).collect();
        let zeros = vec![0.0; t.len()];
        let grid = Obs::new(&t, &[&zeros, &zeros], 0.0);
        let truth = [Pole::from_modal(0.9, 0.004), Pole::from_modal(1.6, 0.005)];
        let coeffs: Vec<Vec<(f64, f64)>> = (0..2)
            .map(|c| {
                (0..5)
                    .map(|k| (0.04 / (1 + k + c) as f64, 0.01 - 0.003 * k as f64))
                    .collect()
            })
            .collect();
        let m = model(&grid, &l.pack(&truth, &[], &[0.3, -0.7], &coeffs), &l);
        // deterministic small "noise"
        let y: Vec<f64> = m
            .iter()
            .enumerate()
            .map(|(i, v)| v + 1e-5 * (i as f64 * 1.2345).sin())
            .collect();
        let (y1, y2) = y.split_at(t.len());
        let obs = Obs::new(&t, &[y1, y2], 0.0);
        let start = Start {
            poles: vec![
                Pole::from_modal(0.9005, 0.005),
                Pole::from_modal(1.599, 0.004),
            ],
            drift_rad_s: Vec::new(),
        };
        let f = fit_model(&obs, &l, &start, 0.0).unwrap();
        for (p, q) in f.poles.iter().zip(&truth) {
            let df = p.natural_frequency_hz() - q.natural_frequency_hz();
            assert!(df.abs() < 1e-6, "{p:?} vs {q:?}");
            assert!((p.damping_ratio() - q.damping_ratio()).abs() < 5e-5);
        }
        assert!(f.residual_std.iter().all(|&s| s < 2e-5));
    }

    #[test]
    fn layout_packs_every_parameter_once_and_unpacks_it() {
        let l = Layout::new(2, 3);
        assert_eq!(l.len(), 4 + 3 * 5);
        let mut seen = vec![false; l.len()];
        for k in 0..2 {
            for i in [l.decay(k), l.omega(k)] {
                assert!(!seen[i]);
                seen[i] = true;
            }
        }
        for c in 0..3 {
            assert!(!seen[l.offset(c)]);
            seen[l.offset(c)] = true;
            for k in 0..2 {
                for i in [l.cos_coeff(c, k), l.sin_coeff(c, k).unwrap()] {
                    assert!(!seen[i]);
                    seen[i] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        let poles = vec![Pole::from_modal(0.9, 0.01), Pole::from_modal(1.6, 0.02)];
        let offsets = vec![0.1, -0.2, 0.3];
        let coeffs: Vec<Vec<(f64, f64)>> = (0..3)
            .map(|c| (0..2).map(|k| (c as f64 + 0.5, k as f64 - 0.25)).collect())
            .collect();
        let p = l.pack(&poles, &[], &offsets, &coeffs);
        assert_eq!(l.poles(&p), poles);
        assert_eq!(l.offsets(&p), offsets);
        assert_eq!(l.coeffs(&p), coeffs);
        // the documented order: poles first, then each channel's block
        assert_eq!(p[0], poles[0].decay_per_s);
        assert_eq!(p[4], offsets[0]);
        assert_eq!(p[4 + 5], offsets[1]);
    }

    #[test]
    fn jacobian_with_products_and_drift_matches_finite_differences() {
        let l = Layout::new(2, 2)
            .with_products(vec![
                Combination::new(vec![2, 0]),
                Combination::new(vec![-1, 1]),
                Combination::dc(2, 0),
            ])
            .with_drift(vec![true, false], 4.0);
        let t: Vec<f64> = (0..200).map(|i| i as f64 / 25.0).collect();
        let zeros = vec![0.0; t.len()];
        let obs = Obs::new(&t, &[&zeros, &zeros], 0.0);
        let poles = [Pole::from_modal(0.9, 0.01), Pole::from_modal(1.6, 0.02)];
        let coeffs: Vec<Vec<(f64, f64)>> = (0..2)
            .map(|c| {
                (0..5)
                    .map(|k| (0.03 + 0.01 * (c + k) as f64, -0.02 + 0.005 * k as f64))
                    .collect()
            })
            .collect();
        let p = l.pack(&poles, &[0.004, 0.0], &[0.1, -0.2], &coeffs);
        assert_eq!(l.drift_index(0), Some(4));
        assert_eq!(l.drift_index(1), None);
        assert_eq!(l.len(), 5 + 2 * 10);
        assert_eq!(l.sin_coeff(1, 4), None);
        let (_, j) = model_and_jacobian(&obs, &p, &l);
        for k in 0..l.len() {
            let h = 1e-6 * p[k].abs().max(1e-3);
            let (mut a, mut b) = (p.clone(), p.clone());
            a[k] += h;
            b[k] -= h;
            let (ma, mb) = (model(&obs, &a, &l), model(&obs, &b, &l));
            for i in (0..obs.len()).step_by(37) {
                let fd = (ma[i] - mb[i]) / (2.0 * h);
                assert!(
                    (fd - j[(i, k)]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "param {k} obs {i}: {fd} vs {}",
                    j[(i, k)]
                );
            }
        }
        // the drift phase: G(a, tau) has zero slope at tau_m (the frequency
        // there is w) and vanishes with the decay
        let (g0, _) = drift_phase(0.05, 4.0 + 1e-4, 4.0);
        let (g1, _) = drift_phase(0.05, 4.0 - 1e-4, 4.0);
        assert!(((g0 - g1) / 2e-4).abs() < 1e-6);
        assert!(drift_phase(0.0, 3.0, 4.0).0.abs() < 1e-12);
    }

    /// The model term by term as its documentation writes it: each
    /// component's own e^{-d tau} and sin/cos of its own phase sum_q n_q phi_q.
    fn model_reference(obs: &Obs, p: &[f64], l: &Layout) -> Vec<f64> {
        let comps = l.components();
        let mut ph = vec![(0.0, 0.0, 0.0); l.modes];
        (0..obs.len())
            .map(|i| {
                let (c, tau) = (obs.chan[i], obs.tau[i]);
                mode_phases(p, l, tau, &mut ph);
                let mut v = p[l.offset(c)];
                for (k, comb) in comps.iter().enumerate() {
                    let d: f64 = (0..l.modes)
                        .map(|q| comb.decay_weight(q) * p[l.decay(q)])
                        .sum();
                    let phase: f64 = (0..l.modes).map(|q| comb.n[q] as f64 * ph[q].0).sum();
                    let a = p[l.cos_coeff(c, k)];
                    v += match l.sin_coeff(c, k) {
                        None => a * ((-d * (tau - l.drift_ref_s)).exp() - 1.0),
                        Some(ib) => (-d * tau).exp() * (a * phase.cos() + p[ib] * phase.sin()),
                    };
                }
                v
            })
            .collect()
    }

    #[test]
    fn products_built_from_the_modes_rotations_equal_their_own_exponentials() {
        let mut with_pair = Combination::new(vec![1, -1]);
        with_pair.pairs = vec![0, 1];
        let l = Layout::new(2, 3)
            .with_products(vec![
                Combination::new(vec![2, 0]),
                Combination::new(vec![-1, 1]),
                Combination::new(vec![3, -2]),
                with_pair,
                Combination::dc(2, 1),
                Combination::new(vec![0, 4]),
            ])
            .with_drift(vec![false, true], 7.0);
        // 30 s at 60 samples/s: phases up to 4 x 2 pi x 1.6 x 30 rad
        let t: Vec<f64> = (0..1800).map(|i| i as f64 / 60.0 - 2.0).collect();
        let zeros = vec![0.0; t.len()];
        let obs = Obs::new(&t, &[&zeros, &zeros, &zeros], 0.0);
        let poles = [Pole::from_modal(0.9, 0.01), Pole::from_modal(1.6, 0.03)];
        let coeffs: Vec<Vec<(f64, f64)>> = (0..3)
            .map(|c| {
                (0..8)
                    .map(|k| (0.03 - 0.01 * (c + k) as f64, 0.02 - 0.007 * k as f64))
                    .collect()
            })
            .collect();
        let p = l.pack(&poles, &[0.0, -0.003], &[0.1, -0.2, 0.05], &coeffs);
        let fast = model(&obs, &p, &l);
        let reference = model_reference(&obs, &p, &l);
        let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (i, (f, r)) in fast.iter().zip(&reference).enumerate() {
            assert!((f - r).abs() < 1e-12 * scale, "obs {i}: {f} vs {r}");
        }
    }

    /// A layout with products and a drift, and a record of two channels
    /// longer than two blocks (and not a multiple of one).
    fn long_problem() -> (Layout, Obs, Vec<f64>) {
        let l = Layout::new(2, 2)
            .with_products(vec![Combination::new(vec![2, 0]), Combination::dc(2, 0)])
            .with_drift(vec![true, false], 4.0);
        let t: Vec<f64> = (0..2 * BLOCK_ROWS + 517).map(|i| i as f64 / 60.0).collect();
        let y1: Vec<f64> = t
            .iter()
            .map(|t| 0.03 * (5.7 * t).cos() + 1e-3 * (31.0 * t).sin())
            .collect();
        let y2: Vec<f64> = t.iter().map(|t| -0.02 * (10.0 * t).sin() + 0.4).collect();
        let obs = Obs::new(&t, &[&y1, &y2], 0.0);
        let poles = [Pole::from_modal(0.9, 0.01), Pole::from_modal(1.6, 0.02)];
        let coeffs: Vec<Vec<(f64, f64)>> = (0..2)
            .map(|c| {
                (0..4)
                    .map(|k| (0.01 * (1 + c + k) as f64, -0.004 * k as f64))
                    .collect()
            })
            .collect();
        let p = l.pack(&poles, &[0.003, 0.0], &[0.1, 0.3], &coeffs);
        (l, obs, p)
    }

    #[test]
    fn blocks_add_up_to_the_whole_jacobian() {
        let (l, obs, p) = long_problem();
        let w = [2.0, 0.5];
        let (m, mut j) = model_and_jacobian(&obs, &p, &l);
        let r = DVector::from_fn(obs.len(), |i, _| (obs.y[i] - m[i]) * w[obs.chan[i]]);
        for i in 0..obs.len() {
            for c in 0..l.len() {
                j[(i, c)] *= w[obs.chan[i]];
            }
        }
        let (jtj, rhs) = normal_equations(&obs, &p, &l, &w);
        let (jtj0, rhs0) = (j.transpose() * &j, j.transpose() * &r);
        let scale = jtj0.amax();
        assert!(
            (&jtj - &jtj0).amax() <= 1e-12 * scale,
            "{}",
            (&jtj - &jtj0).amax() / scale
        );
        assert!((&rhs - &rhs0).amax() <= 1e-12 * rhs0.amax());
        // the normal equations' blocks: one channel each, in order, all rows
        let cb = channel_blocks(&obs);
        assert!(cb.len() > 2, "{cb:?}");
        assert!(cb
            .iter()
            .all(|b| b.len() <= BLOCK_ROWS && b.clone().all(|i| obs.chan[i] == obs.chan[b.start])));
        assert!(cb.windows(2).all(|w| w[0].end == w[1].start));
        assert_eq!((cb[0].start, cb[cb.len() - 1].end), (0, obs.len()));
        let n_blocks = blocks(obs.len()).count();
        assert_eq!(n_blocks, obs.len().div_ceil(BLOCK_ROWS));
        assert!(blocks(obs.len()).all(|b| b.len() <= BLOCK_ROWS));
    }

    #[test]
    fn least_squares_from_blocks_of_rows_is_the_whole_solution() {
        // a tall, badly scaled basis fed in uneven blocks (one shorter
        // than the columns) against the Householder QR of the whole matrix
        let (rows, cols) = (3000, 7);
        let a = DMatrix::from_fn(rows, cols, |i, j| {
            let t = i as f64 / 100.0;
            10f64.powi(j as i32 - 3)
                * ((t * (j + 1) as f64).sin() + 0.1 * ((i * (j + 3)) % 7) as f64)
        });
        let y = DVector::from_fn(rows, |i, _| (i as f64 * 0.37).cos() + 0.01 * i as f64);
        let whole = {
            let qr = a.clone().qr();
            let mut qty = y.clone();
            qr.q_tr_mul(&mut qty);
            qr.r()
                .solve_upper_triangular(&qty.rows(0, cols).into_owned())
                .unwrap()
        };
        let mut ls = RowsQr::new(cols);
        let mut start = 0;
        for len in [3, 1000, 1, 1500, 496] {
            ls.push(
                &a.rows(start, len).into_owned(),
                &y.rows(start, len).into_owned(),
            );
            start += len;
        }
        assert_eq!(start, rows);
        let x = ls.solve(1e-12).unwrap();
        // the same fitted values and residual (the columns' scales span
        // 1e6, so single small coefficients agree only to ~cond x eps)
        let (fit, fit0) = (&a * &x, &a * &whole);
        assert!(
            (&fit - &fit0).norm() <= 1e-12 * fit0.norm(),
            "{}",
            (&fit - &fit0).norm() / fit0.norm()
        );
        let (res, res0) = ((&y - &fit).norm(), (&y - &fit0).norm());
        assert!((res - res0).abs() <= 1e-12 * res0, "{res} vs {res0}");
        for k in 0..cols {
            assert!(
                (x[k] - whole[k]).abs() <= 1e-7 * whole[k].abs(),
                "{k}: {} vs {}",
                x[k],
                whole[k]
            );
        }
    }

    #[test]
    fn linear_coefficients_recover_a_long_records_amplitudes() {
        let (l, obs0, p) = long_problem();
        // the record is the model itself at p: the coefficients come back
        let y = model(&obs0, &p, &l);
        let obs = Obs { y, ..obs0 };
        let n_lin = l.pole_params();
        let mut start = p.clone();
        for v in start.iter_mut().skip(n_lin) {
            *v = 0.0;
        }
        let q = linear_coefficients(&obs, &start, &l).unwrap();
        for k in 0..l.len() {
            assert!(
                (q[k] - p[k]).abs() < 1e-9 * (1.0 + p[k].abs()),
                "{k}: {} vs {}",
                q[k],
                p[k]
            );
        }
    }

    #[test]
    fn spd_inverse_of_badly_scaled_matrix() {
        let a = DMatrix::from_row_slice(2, 2, &[1e12, 1e3, 1e3, 1e-2]);
        let i = invert_spd(&a).unwrap();
        let e = &a * &i - DMatrix::<f64>::identity(2, 2);
        assert!(e.abs().max() < 1e-9, "{e}");
    }
}
