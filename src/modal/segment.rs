//! Stage 1, the segment: which window of the record is analysed, and the
//! record on the uniform grid of its median sample interval ([`Segment`],
//! from [`choose`]).
//!
//! Where the free decay is: the thesis excited the arm with a yoke, then
//! stopped it and let the arm ring down. The envelope (moving RMS over two
//! periods of the dominant mode, summed over channels after removing each
//! channel's median) grows while forced and decays once free; the free
//! decay starts one half-window after the envelope's maximum, so the window
//! lies wholly in the decay. A record that starts in free decay starts at
//! its first sample.

use super::error::ModalError;
use super::lines;
use super::records::Record;
use super::spectrum::FftPlans;
use super::{median, resample};

/// The analysed window of a record: its samples on their real times (the
/// fit's data) and resampled onto the uniform grid of the record's median
/// interval (the spectra's).
#[derive(Debug, Clone)]
pub(crate) struct Segment {
    /// The record's samples in the window (NaN where missing).
    pub(crate) record: Record,
    /// Time of the first and the last sample in the window.
    pub(crate) from_s: f64,
    pub(crate) to_s: f64,
    /// Median sample interval of the whole record.
    pub(crate) dt_s: f64,
    /// `to_s - from_s + dt_s`.
    pub(crate) duration_s: f64,
    /// The uniform grid `from_s, from_s + dt_s, ..` up to `to_s`.
    pub(crate) grid_s: Vec<f64>,
    /// Every channel linearly interpolated onto `grid_s`.
    pub(crate) grid_channels: Vec<Vec<f64>>,
    /// Why the window starts where it does (asked for, a release, the end
    /// of a hit or of a force pulse, the envelope's peak), in words.
    pub(crate) start_reason: String,
}

impl Segment {
    /// 1 / median sample interval.
    pub(crate) fn rate_hz(&self) -> f64 {
        1.0 / self.dt_s
    }
    /// The width of a Hann window's main lobe on the segment, 2 / T.
    pub(crate) fn lobe_hz(&self) -> f64 {
        2.0 / self.duration_s
    }
    /// The channels' samples, in channel order.
    pub(crate) fn channels(&self) -> Vec<&[f64]> {
        self.record
            .channels
            .iter()
            .map(|c| c.values.as_slice())
            .collect()
    }
    /// The channels' names, in channel order.
    pub(crate) fn names(&self) -> Vec<String> {
        self.record
            .channels
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }
    /// Finite samples, all channels.
    pub(crate) fn finite_samples(&self) -> usize {
        self.record
            .channels
            .iter()
            .map(|c| c.values.iter().filter(|v| v.is_finite()).count())
            .sum()
    }
    /// Grid points without a sample (dropped frames, empty cells), all channels.
    pub(crate) fn missing_samples(&self) -> usize {
        let slots = self.grid_s.len() * self.record.channels.len();
        slots - self.finite_samples().min(slots)
    }
}

/// The record's sampling: its median interval and the longest uniform grid
/// it may ask for.
struct Sampling<'a> {
    record: &'a Record,
    dt_s: f64,
    /// A record mostly made of gaps (a stray time far from the rest) would
    /// ask for an absurd grid: refuse it instead.
    max_grid: usize,
}

impl Sampling<'_> {
    /// The uniform grid from `a` to `b` s.
    fn uniform(&self, a: f64, b: f64) -> Result<Vec<f64>, ModalError> {
        let dt = self.dt_s;
        let span = ((b - a) / dt).floor();
        if !(span.is_finite() && span >= 0.0 && (span as usize) < self.max_grid) {
            return Err(ModalError::MostlyGaps {
                samples: self.record.time_s.len(),
                span_s: b - a,
                dt_s: dt,
            });
        }
        let m = span as usize + 1;
        Ok((0..m).map(|i| a + i as f64 * dt).collect())
    }
}

/// Every channel of `rec` interpolated onto `grid`.
fn to_grid(rec: &Record, grid: &[f64]) -> Vec<Vec<f64>> {
    rec.channels
        .iter()
        .map(|c| resample(&rec.time_s, &c.values, grid))
        .collect()
}

/// The sampling interval of `time_s`: the median interval; but where every
/// interval lies within 1 % of the median (a uniform record whose times
/// are written rounded, as LabVIEW's 6-decimal time column: 0.000605 and
/// 0.000606 s for 0.00060547 s), the mean interval over the whole record,
/// which the rounding does not bias.
pub(crate) fn sample_interval(time_s: &[f64]) -> f64 {
    let med = median(time_s.windows(2).map(|w| w[1] - w[0]).collect());
    let n = time_s.len();
    if n < 3 || !med.is_finite() {
        return med;
    }
    let uniform = time_s
        .windows(2)
        .all(|w| ((w[1] - w[0]) - med).abs() <= 0.01 * med);
    if uniform {
        (time_s[n - 1] - time_s[0]) / (n - 1) as f64
    } else {
        med
    }
}

/// A hit stands out of the response that follows it: its largest sample
/// (all channels pooled, each scaled by its RMS) is more than this many
/// times the pooled RMS over the next two periods of the dominant line,
/// and the record before it is quieter than that response (at most half
/// its RMS). A release from rest (largest at the start, about sqrt(2)
/// to 3 x its RMS) or a forced build-up is no hit.
pub(crate) const HIT_CREST: f64 = 5.0;

/// Where the analysis starts when no `from_s` is given, and why: after a
/// hit ([`hit_end`]), else the free-decay start of the record's dominant
/// line in `t0 .. t_end` ([`free_decay_start`]); a "free decay" of fewer
/// than ten periods of that line is no decay to analyse (hand excitation
/// that never stops, a record that ends at its loudest): then the whole
/// record.
fn analysis_start(
    sampling: &Sampling,
    t_end: f64,
    plans: &mut FftPlans,
) -> Result<(f64, String), ModalError> {
    let record = sampling.record;
    let t = &record.time_s;
    let names: Vec<String> = record.channels.iter().map(|c| c.name.clone()).collect();
    let whole = record.slice(t[0], t_end);
    let w0 = whole.time_s.first().copied().unwrap_or(t[0]);
    let g = sampling.uniform(w0, *whole.time_s.last().unwrap_or(&t_end))?;
    let gc = to_grid(&whole, &g);
    let sp = lines::spectra(&gc, 1.0 / sampling.dt_s, plans);
    let l = lines::pick(sp, &names, g.len() as f64 * sampling.dt_s, Some(1), 1, &[]);
    let Some(p) = l.fundamentals.first() else {
        return Ok((t[0], "the record's start (no spectral line)".into()));
    };
    let chans: Vec<&[f64]> = gc.iter().map(|c| c.as_slice()).collect();
    if let Some(h) = hit_end(&g, &chans, p.freq_hz) {
        if t_end - h.end_s >= 10.0 / p.freq_hz {
            return Ok((
                h.end_s,
                format!(
                    "after the hit at {:.4} s (its largest sample {:.1} x the RMS of the next two periods of {:.4} Hz): from where the response falls below {HIT_CREST} x that RMS",
                    h.peak_s, h.crest, p.freq_hz
                ),
            ));
        }
    }
    let (start, kind) = envelope_start(&g, &chans, p.freq_hz);
    Ok(if t_end - start < 10.0 / p.freq_hz {
        (
            w0,
            format!(
                "the whole record: the decay after the envelope's peak is shorter than ten periods of {:.4} Hz",
                p.freq_hz
            ),
        )
    } else {
        let why = match kind {
            StartKind::Free => format!(
                "the record's start: it starts free (the envelope of {:.4} Hz is highest at the start: a release)",
                p.freq_hz
            ),
            StartKind::AfterPeak => format!(
                "one window after the envelope's peak (moving RMS over two periods of {:.4} Hz): the motion builds up, then decays",
                p.freq_hz
            ),
        };
        (start, why)
    })
}

/// A hit found in a record ([`HIT_CREST`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Hit {
    /// Time of the largest sample.
    pub(crate) peak_s: f64,
    /// The first sample after it from which the pooled response stays
    /// below [`HIT_CREST`] x the RMS of the next two periods.
    pub(crate) end_s: f64,
    /// The largest sample over that RMS.
    pub(crate) crest: f64,
}

/// The hit in (t, channels) (uniform, NaN-free), given the dominant
/// frequency `freq_hz`, if there is one ([`HIT_CREST`]).
pub(crate) fn hit_end(time_s: &[f64], channels: &[&[f64]], freq_hz: f64) -> Option<Hit> {
    let n = time_s.len();
    if n < 8 || channels.is_empty() || freq_hz.is_nan() || freq_hz <= 0.0 {
        return None;
    }
    let z = pooled_scaled(channels, n);
    let (ip, zp) = z
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let dt = (time_s[n - 1] - time_s[0]) / (n - 1) as f64;
    let period = ((1.0 / (freq_hz * dt)).round() as usize).max(2);
    let rms = |a: usize, b: usize| {
        let b = b.min(n);
        (b > a).then(|| (z[a..b].iter().map(|v| v * v).sum::<f64>() / (b - a) as f64).sqrt())
    };
    let after = rms(ip + period / 2, ip + period / 2 + 2 * period)?;
    let crest = zp / after.max(1e-300);
    let quiet_before = ip < period || rms(0, ip - period / 2).is_none_or(|b| b < 0.5 * after);
    if crest <= HIT_CREST || !quiet_before {
        return None;
    }
    let bar = HIT_CREST * after;
    let last = (ip..(ip + 2 * period).min(n))
        .rev()
        .find(|&i| z[i] > bar)
        .unwrap_or(ip);
    let end = (last + 1).min(n - 1);
    Some(Hit {
        peak_s: time_s[ip],
        end_s: time_s[end],
        crest,
    })
}

/// A channel's finite values, sorted: its median (the upper one of an
/// even count, as [`median`]) at `len / 2`; empty when it has none.
fn sorted_finite(ch: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = ch.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

/// Per sample, sqrt of the mean over channels of ((y - median) / RMS)^2:
/// every channel weighs the same whatever its unit or size.
fn pooled_scaled(channels: &[&[f64]], n: usize) -> Vec<f64> {
    let mut z = vec![0.0; n];
    for ch in channels {
        let v = sorted_finite(ch);
        let Some(&med) = v.get(v.len() / 2) else {
            continue;
        };
        let ms = v.iter().map(|x| (x - med).powi(2)).sum::<f64>() / v.len() as f64;
        let s = ms.sqrt().max(1e-300);
        for (zi, y) in z.iter_mut().zip(ch.iter()) {
            if y.is_finite() {
                *zi += ((y - med) / s).powi(2);
            }
        }
    }
    z.iter()
        .map(|v| (v / channels.len() as f64).sqrt())
        .collect()
}

/// A force pulse ends where the force's distance from its median (its
/// value at rest) falls below this fraction of its peak (or below 5 x its
/// noise, from differences, where that is higher) for good.
pub(crate) const FORCE_END_FRACTION: f64 = 0.02;

/// The end of the force channel `force`'s pulse (one value per sample of
/// `record`, up to `t_end`) and why.
fn force_pulse_end(
    record: &Record,
    force: &[f64],
    t_end: f64,
) -> Result<(f64, String), ModalError> {
    let t = &record.time_s;
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(force)
        .filter(|(ti, f)| f.is_finite() && **ti <= t_end)
        .map(|(a, b)| (*a, *b))
        .collect();
    if pts.len() < 4 {
        return Err(ModalError::ChannelTooShort {
            channel: "the force channel".into(),
            values: pts.len(),
            from_s: t[0],
            to_s: t_end,
        });
    }
    let med = median(pts.iter().map(|p| p.1).collect());
    let noise = super::uncertainty::noise_std_from_differences(
        &pts.iter().map(|p| p.1).collect::<Vec<f64>>(),
    )
    .unwrap_or(0.0);
    let (ip, peak) = pts
        .iter()
        .enumerate()
        .map(|(i, p)| (i, (p.1 - med).abs()))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((0, 0.0));
    let bar = (FORCE_END_FRACTION * peak).max(5.0 * noise);
    let last = (ip..pts.len())
        .rev()
        .find(|&i| (pts[i].1 - med).abs() >= bar)
        .unwrap_or(ip);
    let end = (last + 1).min(pts.len() - 1);
    Ok((
        pts[end].0,
        format!(
            "the end of the force pulse (peak at {:.4} s; from {:.4} s the force stays within {:.3} of its rest value, {} % of the peak or 5 x its noise)",
            pts[ip].0,
            pts[end].0,
            bar,
            100.0 * FORCE_END_FRACTION
        ),
    ))
}

/// Stage 1: the window `from_s .. to_s` of `record` (each None: the
/// detected free-decay start, the record's end) and its uniform grid.
/// `force`: the values (one per sample of `record`) of a force channel
/// that is not analysed; with no `from_s` the window starts at the end of
/// its pulse ([`force_pulse_end`]). `record` must be valid
/// ([`Record::validate`]).
pub(crate) fn choose(
    record: &Record,
    from_s: Option<f64>,
    to_s: Option<f64>,
    force: Option<&[f64]>,
    plans: &mut FftPlans,
) -> Result<Segment, ModalError> {
    let t = &record.time_s;
    if t.len() < 16 {
        return Err(ModalError::TooFewSamples { samples: t.len() });
    }
    let dt = sample_interval(t);
    let sampling = Sampling {
        record,
        dt_s: dt,
        max_grid: 8 * t.len() + 1024,
    };
    let t_end = to_s.unwrap_or(t[t.len() - 1]).min(t[t.len() - 1]);
    let window_ok = from_s.is_none_or(|f| f < t_end) && t_end > t[0];
    if !window_ok {
        return Err(ModalError::WindowOutsideRecord {
            from_s,
            to_s,
            record_s: [t[0], t[t.len() - 1]],
        });
    }
    let (t_begin, start_reason) = match (from_s, force) {
        (Some(a), _) => (a.max(t[0]), format!("asked for (from {a} s)")),
        (None, Some(f)) => force_pulse_end(record, f, t_end)?,
        (None, None) => analysis_start(&sampling, t_end, plans)?,
    };
    let seg = record.slice(t_begin, t_end);
    if seg.time_s.len() < 16 {
        return Err(ModalError::SegmentTooShort {
            from_s: t_begin,
            to_s: t_end,
            samples: seg.time_s.len(),
        });
    }
    let a = seg.time_s[0];
    let b = seg.time_s[seg.time_s.len() - 1];
    let grid = sampling.uniform(a, b)?;
    let grid_channels = to_grid(&seg, &grid);
    for c in &seg.channels {
        let k = c.values.iter().filter(|v| v.is_finite()).count();
        if k < 16 {
            return Err(ModalError::ChannelTooShort {
                channel: c.name.clone(),
                values: k,
                from_s: a,
                to_s: b,
            });
        }
    }
    Ok(Segment {
        record: seg,
        from_s: a,
        to_s: b,
        dt_s: dt,
        duration_s: b - a + dt,
        grid_s: grid,
        grid_channels,
        start_reason,
    })
}

/// Start time (s) of the free decay in (t, channels), given the dominant
/// frequency `freq_hz`.
#[cfg(test)]
pub(crate) fn free_decay_start(time_s: &[f64], channels: &[&[f64]], freq_hz: f64) -> f64 {
    envelope_start(time_s, channels, freq_hz).0
}

/// Which of [`envelope_start`]'s cases held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StartKind {
    /// Free from the start (a release, or no build-up found).
    Free,
    /// One half-window after the envelope's maximum.
    AfterPeak,
}

/// [`free_decay_start`] and which case held.
fn envelope_start(time_s: &[f64], channels: &[&[f64]], freq_hz: f64) -> (f64, StartKind) {
    let n = time_s.len();
    let t_first = time_s.first().copied().unwrap_or(0.0);
    if n < 4 || freq_hz.is_nan() || freq_hz <= 0.0 {
        return (t_first, StartKind::Free);
    }
    let t0 = time_s[0];
    let half_s = 1.0 / freq_hz; // window = 2 periods
                                // energy per sample, summed over channels
    let mut e = vec![0.0; n];
    for ch in channels {
        let v = sorted_finite(ch);
        let Some(&med) = v.get(v.len() / 2) else {
            continue;
        };
        for i in 0..n {
            if ch[i].is_finite() {
                e[i] += (ch[i] - med).powi(2);
            }
        }
    }
    // moving mean by two pointers
    let (mut lo, mut hi, mut acc) = (0usize, 0usize, 0.0);
    let mut best = (f64::NEG_INFINITY, t0);
    let mut first: Option<f64> = None;
    for i in 0..n {
        while hi < n && time_s[hi] <= time_s[i] + half_s {
            acc += e[hi];
            hi += 1;
        }
        while time_s[lo] < time_s[i] - half_s {
            acc -= e[lo];
            lo += 1;
        }
        // only windows that fit in the record
        if time_s[i] - half_s < t0 || time_s[i] + half_s > time_s[n - 1] {
            continue;
        }
        let m = acc / (hi - lo) as f64;
        if first.is_none() {
            first = Some(m);
        }
        if m > best.0 {
            best = (m, time_s[i]);
        }
    }
    if !best.0.is_finite() {
        return (t0, StartKind::Free);
    }
    // maximum within the first window, or an envelope that starts near its
    // maximum (a release from rest: two modes beating make the envelope
    // wander, it does not build up): already free at the start
    let starts_high = first.is_some_and(|m| m >= 0.5 * best.0);
    if best.1 - t0 <= half_s * 1.01 || starts_high {
        (t0, StartKind::Free)
    } else {
        (best.1 + half_s, StartKind::AfterPeak)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn two_beating_modes_released_from_rest_start_free() {
        // the thesis arm released from rest: q1 at 0.91 Hz, q2 at 1.59 Hz,
        // 4 s; the envelope wanders but never builds up
        let t: Vec<f64> = (0..116).map(|i| i as f64 / 29.0).collect();
        let decay = |t: f64| (-0.0175 * 2.0 * PI * t).exp();
        let q1: Vec<f64> = t
            .iter()
            .map(|&t| 0.05 * decay(t) * (2.0 * PI * 0.912 * t).cos())
            .collect();
        let q2: Vec<f64> = t
            .iter()
            .map(|&t| 0.03 * decay(t) * (2.0 * PI * 1.586 * t).cos())
            .collect();
        assert_eq!(free_decay_start(&t, &[&q1, &q2], 0.912), 0.0);
        // the same from the bundled twin recording's true angles (0.05 and
        // 0.03 rad with the nonlinear terms): the first 4 s, 116 frames
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/fixtures/twin-2link-decoupled/truth_angles.csv"
        ))
        .unwrap();
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .take(116)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        let t: Vec<f64> = rows.iter().map(|r| r[1]).collect();
        let q1: Vec<f64> = rows.iter().map(|r| r[2]).collect();
        let q2: Vec<f64> = rows.iter().map(|r| r[3]).collect();
        assert_eq!(free_decay_start(&t, &[&q1, &q2], 0.912), 0.0);
    }

    #[test]
    fn finds_the_end_of_a_forced_build_up() {
        let f = 1.0;
        let t: Vec<f64> = (0..3000).map(|i| i as f64 / 50.0).collect();
        let stop = 20.0;
        let y: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t < stop {
                    0.01 * t * (2.0 * PI * f * t).sin()
                } else {
                    0.2 * (-0.05 * (t - stop)).exp() * (2.0 * PI * f * t).sin()
                }
            })
            .collect();
        let s = free_decay_start(&t, &[&y], f);
        assert!(s >= stop && s < stop + 2.5, "{s}");
        let z: Vec<f64> = t
            .iter()
            .map(|&t| (-0.05 * t).exp() * (2.0 * PI * t).cos())
            .collect();
        assert_eq!(free_decay_start(&t, &[&z], f), 0.0);
    }
}
