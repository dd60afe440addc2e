//! The thesis method (A3.6), kept for comparison: the logarithmic
//! decrement delta_n = ln(X_0 / X_n) / n over n cycles, averaged over
//! n = 25, 35 and 50 cycles as in thesis 4.4, with the corrected formula
//! xi = delta / sqrt(4 pi^2 + delta^2) (erratum 3; the thesis prints
//! xi = 2 pi delta). Peaks are either the sampled maxima (what the thesis
//! read) or refined by a parabola through the three samples around each.

use std::f64::consts::PI;

/// Damping ratio from a logarithmic decrement.
pub(crate) fn damping_from_decrement(delta: f64) -> f64 {
    delta / (4.0 * PI * PI + delta * delta).sqrt()
}

/// One positive peak per cycle of (t, y) (uniform or not; NaN skipped),
/// after removing the mean: local maxima at least 0.6 periods apart.
/// `interpolate` refines each by a parabola through its neighbours.
pub(crate) fn peaks(time_s: &[f64], y: &[f64], freq_hz: f64, interpolate: bool) -> Vec<(f64, f64)> {
    let pts = super::spectrum::finite_points(time_s, y);
    if pts.len() < 3 || freq_hz.is_nan() || freq_hz <= 0.0 {
        return Vec::new();
    }
    let mean = pts.iter().map(|p| p.1).sum::<f64>() / pts.len() as f64;
    let v: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1 - mean)).collect();
    let sep = 0.6 / freq_hz;
    let mut out: Vec<(f64, f64)> = Vec::new();
    for i in 1..v.len() - 1 {
        if !(v[i].1 > 0.0 && v[i].1 >= v[i - 1].1 && v[i].1 > v[i + 1].1) {
            continue;
        }
        let mut p = v[i];
        if interpolate {
            // parabola through three (possibly unevenly spaced) points
            let (t0, t1, t2) = (v[i - 1].0 - v[i].0, 0.0, v[i + 1].0 - v[i].0);
            let (y0, y1, y2) = (v[i - 1].1, v[i].1, v[i + 1].1);
            let d = (t0 - t1) * (t0 - t2) * (t1 - t2);
            if d != 0.0 {
                let a = (t2 * (y1 - y0) + t1 * (y0 - y2) + t0 * (y2 - y1)) / d;
                let b = (t2 * t2 * (y0 - y1) + t1 * t1 * (y2 - y0) + t0 * t0 * (y1 - y2)) / d;
                if a < 0.0 {
                    let tv = -b / (2.0 * a);
                    if tv.abs() <= (t2 - t0) {
                        p = (v[i].0 + tv, y1 - b * b / (4.0 * a));
                    }
                }
            }
        }
        match out.last_mut() {
            Some(last) if p.0 - last.0 < sep => {
                if p.1 > last.1 {
                    *last = p;
                }
            }
            _ => out.push(p),
        }
    }
    out
}

/// The thesis estimate: mean of xi over n = 25, 35, 50 cycles from the
/// first peak (those that fit; if none fits, over all available cycles).
pub(crate) fn thesis_damping(peaks: &[(f64, f64)]) -> Option<f64> {
    if peaks.len() < 3 {
        return None;
    }
    let avail = peaks.len() - 1;
    let mut ns: Vec<usize> = [25, 35, 50].into_iter().filter(|&n| n <= avail).collect();
    if ns.is_empty() {
        ns.push(avail);
    }
    let x0 = peaks[0].1;
    let xis: Vec<f64> = ns
        .iter()
        .filter(|&&n| peaks[n].1 > 0.0)
        .map(|&n| damping_from_decrement((x0 / peaks[n].1).ln() / n as f64))
        .collect();
    if xis.is_empty() {
        None
    } else {
        Some(xis.iter().sum::<f64>() / xis.len() as f64)
    }
}

/// A least-squares line through ln(peak) against cycle number, all peaks:
/// the decrement is minus its slope.
#[cfg(test)]
pub(crate) fn regression_damping(peaks: &[(f64, f64)]) -> Option<f64> {
    let p: Vec<(f64, f64)> = peaks
        .iter()
        .enumerate()
        .filter(|(_, p)| p.1 > 0.0)
        .map(|(i, p)| (i as f64, p.1.ln()))
        .collect();
    if p.len() < 3 {
        return None;
    }
    let n = p.len() as f64;
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n;
    let my = p.iter().map(|q| q.1).sum::<f64>() / n;
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    Some(damping_from_decrement(-sxy / sxx))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn corrected_formula_not_the_misprint() {
        // one cycle of xi = 0.00175: delta = 2 pi xi / sqrt(1 - xi^2)
        let xi: f64 = 0.00175;
        let delta = 2.0 * PI * xi / (1.0 - xi * xi).sqrt();
        assert!((damping_from_decrement(delta) - xi).abs() < 1e-15);
        assert!((2.0 * PI * delta - xi).abs() > 0.01);
    }

    #[test]
    fn interpolated_peaks_beat_sampled_ones() {
        let (f, xi, rate): (f64, f64, f64) = (0.9, 0.003, 30.0);
        let wn = 2.0 * PI * f;
        let wd = wn * (1.0 - xi * xi).sqrt();
        let t: Vec<f64> = (0..1800).map(|i| i as f64 / rate).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| 0.05 * (-xi * wn * t).exp() * (wd * t + 0.4).cos())
            .collect();
        let sampled = thesis_damping(&peaks(&t, &y, f, false)).unwrap();
        let interp = thesis_damping(&peaks(&t, &y, f, true)).unwrap();
        assert!((interp / xi - 1.0).abs() < 0.01, "{interp}");
        assert!(
            (interp - xi).abs() < (sampled - xi).abs(),
            "{sampled} {interp}"
        );
        let reg = regression_damping(&peaks(&t, &y, f, true)).unwrap();
        assert!((reg / xi - 1.0).abs() < 0.01, "{reg}");
    }
}
