//! Band by band: a long free decay whose lines are spread over a wide band
//! and die out at very different times (a hammer hit on a beam: lines
//! from 6 Hz to 800 Hz, the high ones gone in 3 s of a 48 s record, the
//! low one ringing for 30 s) is identified as a person doing modal
//! testing would: one band at a time.
//!
//! 1. [`plan`]: the segment's lines are grouped into bands, split wherever
//!    two neighbouring lines are [`GAP_RATIO`] apart or more; the edges
//!    lie at the geometric mean of the neighbours, the first band starts
//!    at 0 and the last ends at the Nyquist frequency, so the bands tile
//!    the axis and a line the whole segment's spectrum missed still falls
//!    in one;
//! 2. [`survey`]: each band is band-passed (Butterworth high- and low-pass
//!    of order [`ORDER`] at its edges, run **backwards** from the
//!    segment's end as [`super::decimate`] does, so that a damped sinusoid
//!    keeps its pole and no sample before the segment enters), and its
//!    segment ends where its envelope sinks into its own floor: the last
//!    block of [`END_BLOCKS`] whose RMS exceeds [`END_FACTOR`] x the median
//!    block RMS of the segment's last quarter, on any channel; it is then
//!    decimated as far as its top edge allows ([`ALIAS_ATTENUATION_DB`]);
//! 3. each band's lines are picked on its own segment ([`super::lines::pick`]
//!    and the early windows) and fitted there by the free-decay estimator
//!    (its joint fit, steady lines, products and drifts, all within the
//!    band); a line of a neighbouring band that leaks through the filter is
//!    fitted with the band as a guest and dropped;
//! 4. [`join`]: every band's own poles (and drifts, products among its own
//!    modes) are put in one model, whose coefficients, residuals and white
//!    covariance are computed on every sample of the whole segment
//!    ([`super::fit::at_full_rate`]), so the diagnostics see the record as
//!    it is.
//!
//! The band-wise path is taken ([`survey`] returns the bands) only where
//! the joint fit over the whole segment is wrong: a segment of
//! [`super::decimate::MIN_SAMPLES`] or more, complete and uniform, no
//! number of modes asked for, two bands or more, and band segments whose
//! lengths differ by [`SPREAD`] or more (a band that has sunk into its
//! noise while another still rings: one fit over the whole segment fits
//! noise for the first and lets the second's slight drift be explained by
//! extra components). Every twin record is shorter, and so is fitted as
//! before.

use super::decimate::{self, Biquad};
use super::error::ModalError;
use super::estimator::{Estimate, Estimator};
use super::fit::{self, Fit, Layout, Obs};
use super::lines;
use super::pencil::Pole;
use super::products::Combination;
use super::segment::Segment;
use super::spectrum::FftPlans;
use super::ModalOptions;

/// Neighbouring lines whose frequency ratio is this or more go to
/// different bands (the band edge between them lies sqrt(ratio) from each:
/// 1.14 x, where a Butterworth of order [`ORDER`] passes the band's own
/// line within 0.3 % and holds the neighbour's to 7 %).
pub const GAP_RATIO: f64 = 1.3;
/// The order of each edge's Butterworth (even).
pub const ORDER: usize = 20;
/// Attenuation (dB) of what folds onto a decimated band.
pub const ALIAS_ATTENUATION_DB: f64 = 80.0;
/// Blocks over the segment for a band's envelope.
pub const END_BLOCKS: usize = 256;
/// A band's segment ends after its last block whose RMS exceeds this
/// times its floor (the median block RMS of the segment's last quarter).
pub const END_FACTOR: f64 = 3.0;
/// The band-wise path is taken where the longest band segment is this many
/// times the shortest or more.
pub const SPREAD: f64 = 2.0;
/// A band segment holds at least this many periods of its lowest line.
pub const MIN_CYCLES: f64 = 100.0;
/// A band segment holds at least this many (decimated) samples.
pub const MIN_BAND_SAMPLES: usize = 512;

/// One band of the plan: its edges and the lines of the segment's
/// spectrum in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub lo_hz: f64,
    pub hi_hz: f64,
    pub lines_hz: Vec<f64>,
}

/// The bands of a segment whose spectrum shows lines at `lines_hz` (any
/// order), below `nyquist_hz` (see the module documentation).
pub fn plan(lines_hz: &[f64], nyquist_hz: f64) -> Vec<Band> {
    let mut f: Vec<f64> = lines_hz
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0 && *x < nyquist_hz)
        .collect();
    f.sort_by(f64::total_cmp);
    let mut groups: Vec<Vec<f64>> = Vec::new();
    for x in f {
        match groups.last_mut() {
            Some(g) if x / g[g.len() - 1] < GAP_RATIO => g.push(x),
            _ => groups.push(vec![x]),
        }
    }
    let edge = |a: &[f64], b: &[f64]| (a[a.len() - 1] * b[0]).sqrt();
    let n = groups.len();
    (0..n)
        .map(|i| Band {
            lo_hz: if i == 0 {
                0.0
            } else {
                edge(&groups[i - 1], &groups[i])
            },
            hi_hz: if i + 1 == n {
                nyquist_hz
            } else {
                edge(&groups[i], &groups[i + 1])
            },
            lines_hz: groups[i].clone(),
        })
        .collect()
}

impl Band {
    /// Whether `hz` lies in the band.
    pub fn holds(&self, hz: f64) -> bool {
        hz >= self.lo_hz && hz < self.hi_hz
    }
    /// Whether the band has a low-pass edge at `rate_hz`.
    fn has_top(&self, rate_hz: f64) -> bool {
        self.hi_hz < 0.45 * rate_hz
    }
    /// The band-pass: a high-pass at the lower edge (none for the first
    /// band), a low-pass at the upper (none near the Nyquist frequency).
    pub fn sections(&self, rate_hz: f64) -> Vec<Biquad> {
        let mut s = Vec::new();
        if self.lo_hz > 0.0 {
            s.extend(decimate::butterworth(ORDER, self.lo_hz / rate_hz, true));
        }
        if self.has_top(rate_hz) {
            s.extend(decimate::butterworth(ORDER, self.hi_hz / rate_hz, false));
        }
        s
    }
    /// Samples at the segment's end spoilt by the filter's start-up (its
    /// lowest edge's slowest pole).
    pub fn settle_samples(&self, rate_hz: f64) -> usize {
        let lowest = if self.lo_hz > 0.0 {
            self.lo_hz
        } else if self.has_top(rate_hz) {
            self.hi_hz
        } else {
            return 0;
        };
        decimate::settle_samples(ORDER, lowest / rate_hz)
    }
    /// The decimation factor: the largest that keeps what folds onto the
    /// band [`ALIAS_ATTENUATION_DB`] down (the low-pass at the upper edge
    /// is down by that at hi 10^(A / (20 n))); 1 without a low-pass.
    pub fn factor(&self, rate_hz: f64) -> usize {
        if !self.has_top(rate_hz) {
            return 1;
        }
        let stop = self.hi_hz * 10f64.powf(ALIAS_ATTENUATION_DB / (20.0 * ORDER as f64));
        ((rate_hz / (stop + self.hi_hz)).floor() as usize).max(1)
    }
}

/// A band and its own part of the segment: band-passed, cut where its
/// envelope sinks into its floor, decimated.
#[derive(Debug, Clone)]
pub struct BandSegment {
    pub band: Band,
    /// Samples of the whole-rate segment the band keeps (from its start).
    pub samples: usize,
    /// Where its envelope sinks into its floor (samples from the start,
    /// [`envelope_end`], before the least length is imposed).
    pub envelope_samples: usize,
    /// Samples of the whole-rate segment before its end's start-up
    /// transient (the band's tail runs from `samples` to here).
    pub usable: usize,
    pub factor: usize,
    /// Per channel: the band-passed samples 0, D, 2 D, .. below `usable`.
    pub channels: Vec<Vec<f64>>,
}

impl BandSegment {
    /// The band's own segment of `seg` (uniform, complete): its samples
    /// below `samples`.
    pub fn segment(&self, seg: &Segment) -> Segment {
        self.part(seg, 0, self.samples)
    }
    /// The band's tail: from its end to `usable`, where only what does not
    /// decay (or decays slowly) is left.
    pub fn tail(&self, seg: &Segment) -> Segment {
        self.part(seg, self.samples, self.usable)
    }
    /// Whether the band's tail holds [`MIN_BAND_SAMPLES`] decimated
    /// samples or more (a band segment cut at its usable end has none: the
    /// footbridge hammer record's, which panicked on the empty tail).
    pub fn has_tail(&self) -> bool {
        let (a, b) = (
            self.samples.div_ceil(self.factor),
            self.usable.div_ceil(self.factor),
        );
        b.saturating_sub(a) >= MIN_BAND_SAMPLES
    }
    /// The band-passed whole-rate samples `from..to` of `seg`, decimated.
    fn part(&self, seg: &Segment, from: usize, to: usize) -> Segment {
        let (a, b) = (from.div_ceil(self.factor), to.div_ceil(self.factor));
        let grid: Vec<f64> = seg.grid_s[..to]
            .iter()
            .step_by(self.factor)
            .skip(a)
            .copied()
            .collect();
        let channels = self
            .channels
            .iter()
            .map(|c| c[a..b.min(c.len())].to_vec())
            .collect();
        decimate::uniform_segment(seg, grid, channels, seg.dt_s * self.factor as f64)
    }
}

/// Where the envelope of `x` (band-passed, its first `usable` samples
/// valid) sinks into its floor ([`END_FACTOR`]): the end of the last block
/// above it, in samples; 0 where no block is (noise alone, or a line of
/// constant amplitude: nothing decays into the floor); `usable` where the
/// segment is too short for a floor (fewer than 4 blocks).
pub fn envelope_end(x: &[f64], usable: usize) -> usize {
    let len = (usable / END_BLOCKS).max(1);
    let rms: Vec<f64> = x[..usable.min(x.len())]
        .chunks_exact(len)
        .map(|b| (b.iter().map(|v| v * v).sum::<f64>() / len as f64).sqrt())
        .collect();
    if rms.len() < 4 {
        return usable;
    }
    let floor = super::median(rms[rms.len() - rms.len() / 4..].to_vec());
    rms.iter()
        .rposition(|&r| r > END_FACTOR * floor)
        .map_or(0, |b| ((b + 1) * len).min(usable))
}

/// The bands of `seg` whose spectrum shows lines at `lines_hz`, each with
/// its own segment, where the band-wise path is taken (see the module
/// documentation); None where the joint fit over the whole segment is
/// kept.
pub fn survey(seg: &Segment, lines_hz: &[f64]) -> Option<Vec<BandSegment>> {
    let n = seg.grid_s.len();
    if n < decimate::MIN_SAMPLES
        || seg.missing_samples() > 0
        || seg.record.time_s.len().abs_diff(n) > 1
    {
        return None;
    }
    let rate = seg.rate_hz();
    let bands = plan(lines_hz, 0.5 * rate);
    if bands.len() < 2 {
        return None;
    }
    let cuts: Vec<BandSegment> = bands
        .into_iter()
        .map(|band| band_segment(seg, band))
        .collect();
    let (shortest, longest) = cuts.iter().fold((usize::MAX, 0), |(a, b), s| {
        (a.min(s.envelope_samples), b.max(s.envelope_samples))
    });
    if (longest as f64) < SPREAD * shortest as f64 {
        return None;
    }
    Some(cuts)
}

/// `band`'s own part of `seg` cut at its envelope's end.
fn band_segment(seg: &Segment, band: Band) -> BandSegment {
    cut_band_to(seg, band, None)
}

/// `band`'s own part of `seg` cut at `samples`, or where None at its
/// envelope's end ([`envelope_end`], at least [`MIN_CYCLES`] of its lowest
/// line and [`MIN_BAND_SAMPLES`]).
fn cut_band_to(seg: &Segment, band: Band, samples: Option<usize>) -> BandSegment {
    let (n, rate) = (seg.grid_s.len(), seg.rate_hz());
    let sections = band.sections(rate);
    let usable = n.saturating_sub(band.settle_samples(rate)).max(1);
    let factor = band.factor(rate);
    let lowest_hz = band.lines_hz.first().copied().unwrap_or(band.hi_hz);
    let least = ((MIN_CYCLES / lowest_hz * rate).ceil() as usize).max(MIN_BAND_SAMPLES * factor);
    let mut end = 0;
    let filtered: Vec<Vec<f64>> = seg
        .grid_channels
        .iter()
        .map(|c| {
            let mut y = c.clone();
            decimate::filter_backwards(&sections, &mut y);
            end = end.max(envelope_end(&y, usable));
            y
        })
        .collect();
    let envelope_samples = end.min(usable);
    let samples = samples.unwrap_or(end.max(least)).min(usable);
    let channels = filtered
        .into_iter()
        .map(|y| y[..usable].iter().step_by(factor).copied().collect())
        .collect();
    BandSegment {
        band,
        samples,
        envelope_samples,
        usable,
        factor,
        channels,
    }
}

/// One band's estimate and which of its fitted modes are its own (in the
/// band; the rest are guests that leaked through the filter).
struct BandFit {
    est: Estimate,
    own: Vec<usize>,
    /// Per fitted mode: steady ([`steady`]).
    steady: Vec<bool>,
    /// Fitted on the band's tail ([`tail_fit`]): steady lines only, no drift.
    tail: bool,
}

/// Whether mode `k` of `f` does not decay: its decay rate within
/// [`super::estimator::STEADY_Z`] sigma of zero, or below (the band's own
/// test; the whole segment decays, or the band-wise path is not taken).
fn steady(f: &Fit, k: usize) -> bool {
    let i = f.layout.decay(k);
    let sd = f.covariance[(i, i)].max(0.0).sqrt();
    f.poles[k].decay_per_s <= super::estimator::STEADY_Z * sd
}

/// The free-decay estimate of `seg` band by band where [`survey`] takes
/// that path (its lines `lines_hz`), with the words for the result's
/// method; None where it does not.
pub fn estimate(
    seg: &Segment,
    lines_hz: &[f64],
    opts: &ModalOptions,
    plans: &mut FftPlans,
) -> Result<Option<(Estimate, String)>, ModalError> {
    if opts.modes.is_some() {
        return Ok(None);
    }
    let Some(mut bands) = survey(seg, lines_hz) else {
        return Ok(None);
    };
    let mut passes = 1;
    let (bands, picked) = loop {
        let picked: Vec<(Segment, lines::Lines)> = bands
            .iter()
            .map(|b| {
                let bs = b.segment(seg);
                let l = band_lines(&bs, &b.band, opts, plans);
                (bs, l)
            })
            .collect();
        let own: Vec<f64> = bands
            .iter()
            .zip(&picked)
            .flat_map(|(b, (_, l))| {
                l.fundamentals
                    .iter()
                    .chain(&l.ambiguous)
                    .map(|p| p.freq_hz)
                    .filter(|&f| b.band.holds(f))
                    .collect::<Vec<_>>()
            })
            .collect();
        let again = plan(&own, 0.5 * seg.rate_hz());
        if passes >= PLAN_PASSES || same_plan(&again, &bands) {
            break (bands, picked);
        }
        passes += 1;
        bands = again.into_iter().map(|b| band_segment(seg, b)).collect();
    };
    let mut fits = Vec::new();
    let mut words = Vec::new();
    for (b, (bs, l)) in bands.iter().zip(&picked) {
        words.push(format!(
            "{:.1}-{:.1} Hz on {:.3}-{:.3} s ({}x)",
            b.band.lo_hz, b.band.hi_hz, bs.from_s, bs.to_s, b.factor
        ));
        let Some(f) = band_fit(bs, &b.band, l)? else {
            continue;
        };
        let decay_hz: Vec<f64> = f
            .own
            .iter()
            .map(|&k| f.est.fit.poles[k].natural_frequency_hz())
            .collect();
        let lobe_hz = bs.lobe_hz();
        fits.push(f);
        // a band whose segment runs to its usable end has no tail
        if !b.has_tail() {
            continue;
        }
        if let Some(t) = tail_fit(&b.tail(seg), &b.band, &decay_hz, lobe_hz, opts, plans)? {
            words.push(format!(
                "its tail {:.3}-{:.3} s: {} steady line(s)",
                b.tail(seg).from_s,
                seg.grid_s[b.usable - 1],
                t.own.len()
            ));
            fits.push(t);
        }
    }
    if fits.is_empty() {
        return Ok(None);
    }
    let est = join(seg, &fits)?;
    let note = format!(
        "; band by band ({} bands from the lines of {passes} plan(s), each band-passed by Butterworths of order {ORDER} run backwards, cut where its envelope sinks into its floor, decimated, and fitted on its own: {}), the coefficients, residuals and sigma of all bands' poles on every sample",
        bands.len(),
        words.join(", ")
    );
    Ok(Some((est, note)))
}

/// The plan may be made again from the lines the bands' own segments
/// show, at most this many times in all, until it no longer changes
/// ([`same_plan`]). Measured on the cantilever hit (BENCHMARKS.md, session
/// 15): a second pass splits the wide top band at its real lines, but its
/// bands' own spectra also show the sidebands of mode 1 around each line
/// (f +- 6.6 Hz, a product whose parent lies in another band, so the
/// band's pick takes it for a fundamental) and weak lines between 10 and
/// 30 Hz, and the fits then take minutes: one pass until the bands can
/// tell a cross-band product from a mode.
pub const PLAN_PASSES: usize = 1;

/// Whether `plan` has as many bands as `bands`, each edge within 2 % of
/// theirs.
fn same_plan(plan: &[Band], bands: &[BandSegment]) -> bool {
    let near = |a: f64, b: f64| (a - b).abs() <= 0.02 * a.abs().max(b.abs());
    plan.len() == bands.len()
        && plan
            .iter()
            .zip(bands)
            .all(|(p, b)| near(p.lo_hz, b.band.lo_hz) && near(p.hi_hz, b.band.hi_hz))
}

/// The lines of one band's segment `bs` ([`super::lines::pick`] and the
/// early windows, the blind bars, the expected lines in the band).
fn band_lines(
    bs: &Segment,
    band: &Band,
    opts: &ModalOptions,
    plans: &mut FftPlans,
) -> lines::Lines {
    let expected: Vec<f64> = opts
        .expected_hz
        .iter()
        .copied()
        .filter(|&f| band.holds(f))
        .collect();
    let sp = lines::spectra(&bs.grid_channels, bs.rate_hz(), plans);
    let mut l = lines::pick(
        sp,
        &bs.names(),
        bs.duration_s,
        None,
        opts.max_modes,
        &expected,
    );
    super::early_lines(&mut l, bs, opts.max_modes, plans);
    l
}

/// The free-decay estimate of one band's segment `bs` at its lines `l`;
/// None where no line stands in the band. Its own modes: those in the band
/// whose damping ratio is at most [`super::estimator::MAX_DAMPING`] (a
/// wider pole is no mode).
fn band_fit(bs: &Segment, band: &Band, l: &lines::Lines) -> Result<Option<BandFit>, ModalError> {
    if !l.fundamentals.iter().any(|p| band.holds(p.freq_hz)) {
        return Ok(None);
    }
    let targets = lines::targets(l);
    let est = Estimator::FreeDecay.estimate(bs, &targets)?;
    let own: Vec<usize> = (0..est.modes())
        .filter(|&k| {
            let p = est.fit.poles[k];
            band.holds(p.omega_rad_s / std::f64::consts::TAU)
                && p.damping_ratio() <= super::estimator::MAX_DAMPING
        })
        .collect();
    let steady = (0..est.modes())
        .map(|k| est.steady.get(k).copied().unwrap_or(false) || steady(&est.fit, k))
        .collect();
    Ok((!own.is_empty()).then_some(BandFit {
        est,
        own,
        steady,
        tail: false,
    }))
}

/// The steady lines of a band's tail `tail` (after its decay, where only
/// what does not decay is left: the mains' 120 Hz beside a beam's 117 Hz
/// mode): the tail's lines ([`super::lines::pick`]) in the band and more
/// than `lobe_hz` (the band segment's lobe) from its decaying lines
/// `decay_hz`, fitted on the tail by the free-decay estimator, those that
/// do not decay ([`steady`]) and stand out of the tail's noise
/// ([`tail_significant`]) kept. None where the tail is short or holds
/// none.
fn tail_fit(
    tail: &Segment,
    band: &Band,
    decay_hz: &[f64],
    lobe_hz: f64,
    opts: &ModalOptions,
    plans: &mut FftPlans,
) -> Result<Option<BandFit>, ModalError> {
    if tail.grid_s.len() < MIN_BAND_SAMPLES {
        return Ok(None);
    }
    let sp = lines::spectra(&tail.grid_channels, tail.rate_hz(), plans);
    let l = lines::pick(
        sp,
        &tail.names(),
        tail.duration_s,
        None,
        opts.max_modes,
        &[],
    );
    let new: Vec<f64> = l
        .fundamentals
        .iter()
        .map(|p| p.freq_hz)
        .filter(|&f| band.holds(f) && decay_hz.iter().all(|d| (d - f).abs() > lobe_hz))
        .collect();
    if new.is_empty() {
        return Ok(None);
    }
    let targets = lines::LineTargets {
        modes: new.len(),
        freq_hz: new,
        expected_hz: Vec::new(),
        ambiguous_hz: Vec::new(),
    };
    let est = Estimator::FreeDecay.estimate(tail, &targets)?;
    let steady: Vec<bool> = (0..est.modes()).map(|k| steady(&est.fit, k)).collect();
    let significant = tail_significant(tail, band, &est.fit, plans);
    let own: Vec<usize> = (0..est.modes())
        .filter(|&k| {
            steady[k]
                && significant[k]
                && band.holds(est.fit.poles[k].omega_rad_s / std::f64::consts::TAU)
        })
        .collect();
    Ok((!own.is_empty()).then_some(BandFit {
        est,
        own,
        steady,
        tail: true,
    }))
}

/// False-alarm probability per band of a steady line on its tail
/// ([`tail_significant`]): at most one band in a thousand of pure noise
/// gains a spurious steady line.
pub const TAIL_FALSE_ALARM: f64 = 1e-3;

/// Per mode of `f` (fitted on the band's tail `tail`): whether its
/// amplitude stands out of the tail's residual noise. The chi-square of
/// its 2 C coefficients against their covariance (white residuals,
/// [`super::select::component_chi2`]), divided by the residual's power near
/// it over its mean ([`super::sandwich::power_ratio`], floored at
/// [`super::select::MIN_COLOUR`]: the band-passed tail's residual is not
/// white over the decimated band), must exceed the 1 - p quantile of 2 C
/// degrees of freedom, p = [`TAIL_FALSE_ALARM`] / m. The tail's lines were
/// found as the highest peaks of its spectrum in the band and each line's
/// frequency is free in the fit, so a noise peak is the largest of every
/// independent bin searched, not of the few candidates: m (Bonferroni) is
/// the band's independent bins on the tail, its width times the tail's
/// duration (at least the candidates' count).
fn tail_significant(tail: &Segment, band: &Band, f: &Fit, plans: &mut FftPlans) -> Vec<bool> {
    let chans = tail.channels();
    let obs = Obs::new(&tail.record.time_s, &chans, tail.from_s);
    let hz: Vec<f64> = f
        .poles
        .iter()
        .map(|p| p.omega_rad_s / std::f64::consts::TAU)
        .collect();
    let colour = super::sandwich::power_ratio(tail, &obs, f, &hz, plans);
    let top = band.hi_hz.min(0.5 * tail.rate_hz());
    let bins = ((top - band.lo_hz) * tail.duration_s)
        .max(hz.len() as f64)
        .max(1.0);
    let p = TAIL_FALSE_ALARM / bins;
    (0..f.modes())
        .map(|k| {
            let c = colour
                .get(k)
                .copied()
                .unwrap_or(1.0)
                .max(super::select::MIN_COLOUR);
            let dof = f.layout.coeff_indices(k).len();
            super::select::component_chi2(f, k) / c > super::select::chi2_quantile(dof, p)
        })
        .collect()
}

/// Mode `k`'s pole and drift of `f` moved to the drift reference `ref_s`
/// (s after the fit's start): the instantaneous frequency w + g (e^{-2 a
/// (tau - tau_m)} - 1) is the same with g' = g e^{2 a (tau_m - ref)} and
/// w' = w - g + g'.
pub fn drift_at(f: &Fit, k: usize, ref_s: f64) -> (Pole, f64) {
    let (p, g) = (f.poles[k], f.drift_rad_s.get(k).copied().unwrap_or(0.0));
    if g == 0.0 {
        return (p, 0.0);
    }
    let g2 = g * (2.0 * p.decay_per_s * (f.layout.drift_ref_s - ref_s)).exp();
    let moved = Pole {
        decay_per_s: p.decay_per_s,
        omega_rad_s: p.omega_rad_s - g + g2,
    };
    (moved, g2)
}

/// One model of every band's own modes (the modes first, then the
/// expected lines, each band's in its order), their drifts (at one
/// reference, [`drift_at`]) and the products among a band's own modes,
/// fitted linearly on every sample of `seg`.
fn join(seg: &Segment, fits: &[BandFit]) -> Result<Estimate, ModalError> {
    let mut order: Vec<(usize, usize)> = Vec::new();
    for expected in [false, true] {
        for (b, f) in fits.iter().enumerate() {
            order.extend(
                f.own
                    .iter()
                    .filter(|&&k| f.est.is_expected(k) == expected)
                    .map(|&k| (b, k)),
            );
        }
    }
    let ref_s = fits
        .iter()
        .find(|f| !f.tail && f.est.fit.layout.drift_count() > 0)
        .map_or(0.0, |f| f.est.fit.layout.drift_ref_s);
    let (poles, drifts): (Vec<Pole>, Vec<f64>) = order
        .iter()
        .map(|&(b, k)| match fits[b].tail {
            true => (fits[b].est.fit.poles[k], 0.0),
            false => drift_at(&fits[b].est.fit, k, ref_s),
        })
        .unzip();
    let drift_on: Vec<bool> = order
        .iter()
        .map(|&(b, k)| !fits[b].tail && fits[b].est.fit.layout.drift[k])
        .collect();
    let products = joined_products(fits, &order);
    let chans = seg.channels();
    let layout = Layout::new(poles.len(), chans.len())
        .with_products(products)
        .with_drift(drift_on, ref_s);
    let proto = Fit {
        layout,
        poles,
        drift_rad_s: drifts,
        offsets: Vec::new(),
        coeffs: Vec::new(),
        t_ref_s: seg.from_s,
        covariance: nalgebra::DMatrix::zeros(0, 0),
        residual_std: Vec::new(),
        samples: Vec::new(),
        weights: Vec::new(),
        iterations: fits.iter().map(|f| f.est.fit.iterations).sum(),
    };
    let obs = Obs::new(&seg.record.time_s, &chans, seg.from_s);
    let fit = fit::at_full_rate(&proto, &obs, seg.from_s).map_err(|source| ModalError::Fit {
        from_s: seg.from_s,
        to_s: seg.to_s,
        source,
    })?;
    let flag = |get: &dyn Fn(&Estimate, usize) -> bool| -> Vec<bool> {
        order.iter().map(|&(b, k)| get(&fits[b].est, k)).collect()
    };
    Ok(Estimate {
        fit,
        expected: flag(&|e, k| e.is_expected(k)),
        steady: order.iter().map(|&(b, k)| fits[b].steady[k]).collect(),
    })
}

/// Each band's products whose parents are all its own modes, renumbered to
/// the joined modes `order` ((band, mode) per joined mode).
fn joined_products(fits: &[BandFit], order: &[(usize, usize)]) -> Vec<Combination> {
    let mut out = Vec::new();
    for (b, f) in fits.iter().enumerate().filter(|(_, f)| !f.tail) {
        for c in f.est.products() {
            let parents: Vec<usize> = (0..c.n.len())
                .filter(|&i| c.n[i] != 0 || c.pairs.get(i).copied().unwrap_or(0) != 0)
                .collect();
            let mapped: Option<Vec<usize>> = parents
                .iter()
                .map(|&i| order.iter().position(|&o| o == (b, i)))
                .collect();
            let Some(mapped) = mapped else {
                continue;
            };
            let mut n = vec![0; order.len()];
            let mut pairs = vec![0; order.len()];
            for (&i, &j) in parents.iter().zip(&mapped) {
                n[j] = c.n[i];
                pairs[j] = c.pairs.get(i).copied().unwrap_or(0);
            }
            out.push(Combination { n, pairs });
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::modal::records::{Channel, Record};
    use crate::modal::{identify, segment};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use std::f64::consts::TAU;

    /// A hammer-like record: 1 kHz, 30 s, one channel, six decaying lines
    /// (f Hz, xi, amplitude) from 5 Hz to 430 Hz whose decay rates differ
    /// 10x, a steady 100 Hz line (the mains) beside the 93 Hz mode, white
    /// noise 1e-4.
    const LINES: [(f64, f64, f64); 6] = [
        (5.0, 0.006, 0.5),
        (31.0, 0.002, 0.8),
        (93.0, 0.002, 1.0),
        (172.0, 0.0012, 0.6),
        (285.0, 0.0009, 0.7),
        (430.0, 0.001, 0.4),
    ];
    const MAINS: (f64, f64) = (100.0, 0.003);

    fn hammer() -> Record {
        let (rate, n) = (1000.0, 30_000);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(25);
        let noise = Normal::new(0.0, 1e-4).unwrap();
        let t: Vec<f64> = (0..n).map(|i| i as f64 / rate).collect();
        let y = t
            .iter()
            .map(|&t| {
                LINES
                    .iter()
                    .enumerate()
                    .map(|(k, &(f, xi, a))| {
                        let p = Pole::from_modal(f, xi);
                        a * (-p.decay_per_s * t).exp() * (p.omega_rad_s * t + 0.4 * k as f64).cos()
                    })
                    .sum::<f64>()
                    + MAINS.1 * (TAU * MAINS.0 * t + 1.0).sin()
                    + noise.sample(&mut rng)
            })
            .collect();
        Record::new(
            "hammer.csv",
            t,
            vec![Channel {
                name: "acc".into(),
                values: y,
            }],
        )
    }

    #[test]
    fn the_plan_splits_at_wide_gaps_with_edges_between_the_neighbours() {
        let p = plan(&[41.4, 6.6, 116.9, 120.0, 41.44, 900.0], 826.0);
        let groups: Vec<Vec<f64>> = p.iter().map(|b| b.lines_hz.clone()).collect();
        assert_eq!(
            groups,
            vec![vec![6.6], vec![41.4, 41.44], vec![116.9, 120.0]]
        );
        assert_eq!(p[0].lo_hz, 0.0);
        assert!((p[0].hi_hz - (6.6f64 * 41.4).sqrt()).abs() < 1e-12);
        assert!((p[1].hi_hz - (41.44f64 * 116.9).sqrt()).abs() < 1e-12);
        assert_eq!(p[2].hi_hz, 826.0);
        // 1.29 apart: one band
        assert_eq!(plan(&[10.0, 12.9], 50.0).len(), 1);
        assert_eq!(plan(&[10.0, 13.0], 50.0).len(), 2);
        assert!(plan(&[], 50.0).is_empty());
    }

    #[test]
    fn a_band_pass_keeps_its_line_and_holds_the_neighbours_down() {
        // The bilinear Butterworth of order n at fc: |H|^2 = 1 / (1 + r^2n),
        // r = tan(pi f / fs) / tan(pi fc / fs) for the low-pass, 1 / r for
        // the high-pass. tan is convex on (0, pi / 2), so r < f / fc below
        // fc and r > f / fc above: each edge holds a neighbour at least as
        // far down as the analog prototype, (f / fc)^n. The edges lie at
        // the geometric means of the neighbours: 31 Hz is (31 / 93)^(n / 2)
        // = 3^-10 = 1.69e-5 from the high-pass, 172 Hz (93 / 172)^10 =
        // 2.1e-3 from the low-pass.
        let rate = 1000.0;
        let b = &plan(&[31.0, 93.0, 172.0], 500.0)[1];
        let s = b.sections(rate);
        let h = |f: f64| decimate::sections_response(&s, f / rate);
        let n = ORDER as i32;
        let tan = |f: f64| (std::f64::consts::PI * f / rate).tan();
        let exact = |f: f64| {
            let hp = 1.0 / (1.0 + (tan(b.lo_hz) / tan(f)).powi(2 * n)).sqrt();
            let lp = 1.0 / (1.0 + (tan(f) / tan(b.hi_hz)).powi(2 * n)).sqrt();
            hp * lp
        };
        for f in [31.0, 60.0, 93.0, 120.0, 172.0] {
            assert!(
                (h(f) / exact(f) - 1.0).abs() < 1e-6,
                "{f}: {} {}",
                h(f),
                exact(f)
            );
        }
        assert!((h(93.0) - 1.0).abs() < 3e-3, "{}", h(93.0));
        let analog = |near: f64, far: f64| (near / far).powi(n / 2);
        assert!(h(31.0) <= analog(31.0, 93.0), "{}", h(31.0));
        assert!(h(172.0) <= analog(93.0, 172.0), "{}", h(172.0));
        // what folds onto the band after decimation is 80 dB down
        let d = b.factor(rate);
        assert!(d >= 2);
        assert!(h(rate / d as f64 - b.hi_hz) <= 1e-4 * (1.0 + 1e-9));
    }

    #[test]
    fn an_envelope_ends_where_it_sinks_into_its_floor() {
        // a 50 Hz line decaying 1 /s from amplitude 1 over white noise
        // 1e-3: sqrt(2) x 3 x 1e-3 RMS is reached at ln(1 / (3 sqrt 2 e-3)) = 5.45 s
        let (rate, n) = (1000.0, 20_000);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 1e-3).unwrap();
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / rate;
                (-t).exp() * (TAU * 50.0 * t).cos() + noise.sample(&mut rng)
            })
            .collect();
        let end = envelope_end(&x, n) as f64 / rate;
        assert!((end - 5.45).abs() < 0.3, "{end}");
        // noise alone never rises above 3 x its own median block RMS
        let quiet: Vec<f64> = (0..n).map(|_| noise.sample(&mut rng)).collect();
        assert!(
            envelope_end(&quiet, n) < n / 8,
            "{}",
            envelope_end(&quiet, n)
        );
    }

    #[test]
    fn a_drift_moved_to_another_reference_keeps_its_instantaneous_frequency() {
        let p = Pole::from_modal(6.6, 0.004);
        let mut f = Fit {
            layout: Layout::new(1, 1).with_drift(vec![true], 12.0),
            poles: vec![p],
            drift_rad_s: vec![-0.05],
            offsets: Vec::new(),
            coeffs: Vec::new(),
            t_ref_s: 0.0,
            covariance: nalgebra::DMatrix::zeros(0, 0),
            residual_std: Vec::new(),
            samples: Vec::new(),
            weights: Vec::new(),
            iterations: 0,
        };
        let freq = |w: f64, g: f64, tm: f64, tau: f64| {
            w + g * ((-2.0 * p.decay_per_s * (tau - tm)).exp() - 1.0)
        };
        let (q, g2) = drift_at(&f, 0, 3.0);
        for tau in [0.0, 2.0, 7.5, 30.0] {
            let a = freq(p.omega_rad_s, -0.05, 12.0, tau);
            let b = freq(q.omega_rad_s, g2, 3.0, tau);
            assert!((a - b).abs() < 1e-12, "{tau}: {a} {b}");
        }
        f.drift_rad_s = vec![0.0];
        assert_eq!(drift_at(&f, 0, 3.0), (p, 0.0));
    }

    #[test]
    fn a_decay_with_similar_decay_times_is_not_taken_band_by_band() {
        // the same lines, every one decaying 0.3 /s: no band dies out early
        let (rate, n) = (1000.0, 30_000);
        let t: Vec<f64> = (0..n).map(|i| i as f64 / rate).collect();
        let y = t
            .iter()
            .map(|&t| {
                LINES
                    .iter()
                    .map(|&(f, _, a)| a * (-0.3 * t).exp() * (TAU * f * t).cos())
                    .sum::<f64>()
                    + 1e-4 * (TAU * 333.3 * t).sin()
            })
            .collect();
        let rec = Record::new(
            "slow.csv",
            t,
            vec![Channel {
                name: "acc".into(),
                values: y,
            }],
        );
        let mut plans = FftPlans::new();
        let seg = segment::choose(&rec, Some(0.0), None, None, &mut plans).unwrap();
        let hz: Vec<f64> = LINES.iter().map(|l| l.0).collect();
        assert!(survey(&seg, &hz).is_none());
    }

    #[test]
    fn a_hammer_hit_is_identified_band_by_band_with_its_mains_apart() {
        let r = identify(&hammer(), &ModalOptions::default()).unwrap();
        let found: Vec<(f64, f64)> = r
            .modes
            .iter()
            .map(|m| (m.frequency_hz, m.damping_ratio))
            .collect();
        assert!(r.method.contains("band by band"), "{}", r.method);
        assert_eq!(r.modes.len(), LINES.len(), "{found:?}");
        for (&(f, xi, _), m) in LINES.iter().zip(&r.modes) {
            assert!((m.frequency_hz / f - 1.0).abs() < 1e-5, "{f} Hz: {found:?}");
            assert!(
                (m.damping_ratio / xi - 1.0).abs() < 0.02,
                "{f} Hz xi {xi}: {found:?}"
            );
        }
        let steady: Vec<f64> = r.steady_lines.iter().map(|m| m.frequency_hz).collect();
        assert_eq!(steady.len(), 1, "{steady:?}");
        assert!((steady[0] / MAINS.0 - 1.0).abs() < 1e-5, "{steady:?}");
        assert!(r.residual_to_noise[0] < 1.1, "{:?}", r.residual_to_noise);
    }
}
