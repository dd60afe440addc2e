//! Frame timing: what the recording's timestamps say about its rate,
//! duplicates, dropped frames and ordering, and the `frame,time_s` sidecar.
//!
//! ```
//! use modecap::source::timing::TimingReport;
//! // 10 frames/s, frame 3 dropped
//! let t = [(0, 0.0), (1, 0.1), (2, 0.2), (4, 0.4), (5, 0.5)];
//! let r = TimingReport::from_times(t.iter().map(|&(f, s)| (f, s)), Some(10.0));
//! assert_eq!(r.dropped_frames, 1);
//! assert!((r.measured_fps.unwrap() - 10.0).abs() < 1e-9);
//! ```

use crate::error::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A gap in the frame times (dropped frames).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gap {
    /// Last frame before the gap.
    pub after_frame: u64,
    /// First frame after the gap.
    pub before_frame: u64,
    /// Missing frames (from the frame numbers, or from the time step).
    pub missing: u64,
}

/// The timing of a run of frames.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct TimingReport {
    /// Frames timed.
    pub(crate) frames: u64,
    /// The source's nominal rate (frames/s), when known
    /// ([`crate::source::SourceInfo::nominal_fps`]).
    pub(crate) nominal_fps: Option<f64>,
    /// (frames - 1) / (last time - first time), from the frames' own times
    /// and numbers: (last frame - first frame) / duration.
    pub measured_fps: Option<f64>,
    /// Median time step, seconds.
    pub(crate) median_step_s: Option<f64>,
    /// Time of the first frame (s); `None` without frames.
    pub(crate) first_time_s: Option<f64>,
    /// Time of the last frame (s); `None` without frames.
    pub(crate) last_time_s: Option<f64>,
    /// Frames with the same time as the previous one.
    pub duplicates: u64,
    /// Frames whose time is before the previous one's.
    pub non_monotonic: u64,
    /// Missing frames, summed over `gaps`.
    pub dropped_frames: u64,
    /// Every gap, in reading order.
    pub gaps: Vec<Gap>,
}

impl TimingReport {
    /// Analyse `(frame, time_s)` pairs in reading order.
    pub fn from_times(
        times: impl IntoIterator<Item = (u64, f64)>,
        nominal_fps: Option<f64>,
    ) -> Self {
        let v: Vec<(u64, f64)> = times.into_iter().collect();
        let mut r = TimingReport {
            frames: v.len() as u64,
            nominal_fps,
            ..TimingReport::default()
        };
        if v.is_empty() {
            return r;
        }
        r.first_time_s = Some(v[0].1);
        r.last_time_s = v.last().map(|p| p.1);
        let mut steps: Vec<f64> = v
            .windows(2)
            .map(|p| p[1].1 - p[0].1)
            .filter(|d| *d > 0.0)
            .collect();
        steps.sort_by(f64::total_cmp);
        r.median_step_s = steps.get(steps.len() / 2).copied();
        let period = nominal_fps.map(|f| 1.0 / f).or(r.median_step_s);
        for p in v.windows(2) {
            let (f0, t0) = p[0];
            let (f1, t1) = p[1];
            let dt = t1 - t0;
            if dt == 0.0 {
                r.duplicates += 1;
                continue;
            }
            if dt < 0.0 {
                r.non_monotonic += 1;
                continue;
            }
            // missing frames: from the numbers, or from the time step
            let by_number = f1.saturating_sub(f0).saturating_sub(1);
            let by_time = period
                .map(|p| ((dt / p).round() as i64 - 1).max(0) as u64)
                .unwrap_or(0);
            let missing = by_number.max(by_time);
            if missing > 0 {
                r.dropped_frames += missing;
                r.gaps.push(Gap {
                    after_frame: f0,
                    before_frame: f1,
                    missing,
                });
            }
        }
        let (f_first, t_first) = v[0];
        let (f_last, t_last) = v[v.len() - 1];
        if t_last > t_first {
            // frames per second from the span of frame slots (dropped ones included)
            let slots = (f_last.saturating_sub(f_first)).max(v.len() as u64 - 1) as f64;
            let slots = slots.max((v.len() as u64 - 1 + r.dropped_frames) as f64);
            r.measured_fps = Some(slots / (t_last - t_first));
        }
        r
    }
}

/// Read a `frame,time_s` sidecar CSV (header optional, `#` comments).
pub(crate) fn read_sidecar(path: &Path) -> Result<BTreeMap<u64, f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut out = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split([',', ';', '\t', ' ']).filter(|s| !s.is_empty());
        let (a, b) = (parts.next(), parts.next());
        let (Some(a), Some(b)) = (a, b) else {
            return Err(Error::input(
                path,
                format!("line {}: expected `frame,time_s`", i + 1),
            ));
        };
        let (fa, tb) = (a.parse::<u64>(), b.parse::<f64>());
        match (fa, tb) {
            (Ok(f), Ok(t)) if t.is_finite() => {
                if out.insert(f, t).is_some() {
                    return Err(Error::input(
                        path,
                        format!("line {}: frame {f} given twice", i + 1),
                    ));
                }
            }
            _ if out.is_empty() && i == 0 => continue, // header
            _ => {
                return Err(Error::input(
                    path,
                    format!(
                        "line {}: expected `frame,time_s` numbers, got `{line}`",
                        i + 1
                    ),
                ))
            }
        }
    }
    if out.is_empty() {
        return Err(Error::input(path, "no timestamps in the file"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicates_and_non_monotonic_are_counted() {
        let t = [(0, 0.0), (1, 0.1), (2, 0.1), (3, 0.05), (4, 0.4)];
        let r = TimingReport::from_times(t, Some(10.0));
        assert_eq!(r.duplicates, 1);
        assert_eq!(r.non_monotonic, 1);
        // 0.05 -> 0.4 at 10 fps: 3.5 steps, rounded to 4 -> 3 missing by time
        assert_eq!(r.dropped_frames, 3);
    }

    #[test]
    fn video_gap_from_times_only() {
        // frame numbers consecutive (read index), but one time step doubled
        let t: Vec<(u64, f64)> = (0..10u64)
            .map(|i| {
                (
                    i,
                    if i < 5 {
                        i as f64 / 30.0
                    } else {
                        (i + 1) as f64 / 30.0
                    },
                )
            })
            .collect();
        let r = TimingReport::from_times(t, Some(30.0));
        assert_eq!(r.dropped_frames, 1);
        assert_eq!(r.gaps[0].after_frame, 4);
        assert!((r.measured_fps.unwrap() - 30.0).abs() < 1e-9);
    }

    #[test]
    fn sidecar_parses_and_rejects() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        std::fs::write(&p, "frame,time_s\n1,0.0\n2,0.044\n").unwrap();
        let m = read_sidecar(&p).unwrap();
        assert_eq!(m.get(&2), Some(&0.044));
        std::fs::write(&p, "frame,time_s\n1,0.0\n2,abc\n").unwrap();
        let e = read_sidecar(&p).unwrap_err().to_string();
        assert!(e.contains("line 3"), "{e}");
    }
}
