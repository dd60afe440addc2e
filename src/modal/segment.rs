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
pub struct Segment {
    /// The record's samples in the window (NaN where missing).
    pub record: Record,
    /// Time of the first and the last sample in the window.
    pub from_s: f64,
    pub to_s: f64,
    /// Median sample interval of the whole record.
    pub dt_s: f64,
    /// `to_s - from_s + dt_s`.
    pub duration_s: f64,
    /// The uniform grid `from_s, from_s + dt_s, ..` up to `to_s`.
    pub grid_s: Vec<f64>,
    /// Every channel linearly interpolated onto `grid_s`.
    pub grid_channels: Vec<Vec<f64>>,
}

impl Segment {
    /// 1 / median sample interval.
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.dt_s
    }
    /// The width of a Hann window's main lobe on the segment, 2 / T.
    pub fn lobe_hz(&self) -> f64 {
        2.0 / self.duration_s
    }
    /// The channels' samples, in channel order.
    pub fn channels(&self) -> Vec<&[f64]> {
        self.record
            .channels
            .iter()
            .map(|c| c.values.as_slice())
            .collect()
    }
    /// The channels' names, in channel order.
    pub fn names(&self) -> Vec<String> {
        self.record
            .channels
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }
    /// Finite samples, all channels.
    pub fn finite_samples(&self) -> usize {
        self.record
            .channels
            .iter()
            .map(|c| c.values.iter().filter(|v| v.is_finite()).count())
            .sum()
    }
    /// Grid points without a sample (dropped frames, empty cells), all channels.
    pub fn missing_samples(&self) -> usize {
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

/// Where the analysis starts when no `from_s` is given: the free-decay
/// start of the record's dominant line in `t0 .. t_end`; a "free decay" of
/// fewer than ten periods of that line is no decay to analyse (hand
/// excitation that never stops, a record that ends at its loudest): then
/// the whole record.
fn analysis_start(
    sampling: &Sampling,
    t_end: f64,
    plans: &mut FftPlans,
) -> Result<f64, ModalError> {
    let record = sampling.record;
    let t = &record.time_s;
    let names: Vec<String> = record.channels.iter().map(|c| c.name.clone()).collect();
    let whole = record.slice(t[0], t_end);
    let w0 = whole.time_s.first().copied().unwrap_or(t[0]);
    let g = sampling.uniform(w0, *whole.time_s.last().unwrap_or(&t_end))?;
    let gc = to_grid(&whole, &g);
    let sp = lines::spectra(&gc, 1.0 / sampling.dt_s, plans);
    let l = lines::pick(sp, &names, g.len() as f64 * sampling.dt_s, Some(1), 1, &[]);
    Ok(match l.fundamentals.first() {
        Some(p) => {
            let chans: Vec<&[f64]> = gc.iter().map(|c| c.as_slice()).collect();
            let start = free_decay_start(&g, &chans, p.freq_hz);
            if t_end - start < 10.0 / p.freq_hz {
                w0
            } else {
                start
            }
        }
        None => t[0],
    })
}

/// Stage 1: the window `from_s .. to_s` of `record` (each None: the
/// detected free-decay start, the record's end) and its uniform grid.
/// `record` must be valid ([`Record::validate`]).
pub fn choose(
    record: &Record,
    from_s: Option<f64>,
    to_s: Option<f64>,
    plans: &mut FftPlans,
) -> Result<Segment, ModalError> {
    let t = &record.time_s;
    if t.len() < 16 {
        return Err(ModalError::TooFewSamples { samples: t.len() });
    }
    let dt = median(t.windows(2).map(|w| w[1] - w[0]).collect());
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
    let t_begin = match from_s {
        Some(a) => a.max(t[0]),
        None => analysis_start(&sampling, t_end, plans)?,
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
    })
}

/// Start time (s) of the free decay in (t, channels), given the dominant
/// frequency `freq_hz`.
pub fn free_decay_start(time_s: &[f64], channels: &[&[f64]], freq_hz: f64) -> f64 {
    let n = time_s.len();
    if n < 4 || freq_hz.is_nan() || freq_hz <= 0.0 {
        return time_s.first().copied().unwrap_or(0.0);
    }
    let t0 = time_s[0];
    let half_s = 1.0 / freq_hz; // window = 2 periods
                                // energy per sample, summed over channels
    let mut e = vec![0.0; n];
    for ch in channels {
        let mut v: Vec<f64> = ch.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        let med = v[v.len() / 2];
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
        return t0;
    }
    // maximum within the first window, or an envelope that starts near its
    // maximum (a release from rest: two modes beating make the envelope
    // wander, it does not build up): already free at the start
    let starts_high = first.is_some_and(|m| m >= 0.5 * best.0);
    if best.1 - t0 <= half_s * 1.01 || starts_high {
        t0
    } else {
        best.1 + half_s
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
