//! Where the free decay is: the thesis excited the arm with a yoke, then
//! stopped it and let the arm ring down. The envelope (moving RMS over two
//! periods of the dominant mode, summed over channels after removing each
//! channel's median) grows while forced and decays once free; the free
//! decay starts one half-window after the envelope's maximum, so the window
//! lies wholly in the decay. A record that starts in free decay starts at
//! its first sample.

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
