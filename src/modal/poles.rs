//! Stage 3, start poles: the matrix pencil ([`super::pencil`]) on a
//! decimated copy of the segment's uniform grid, each target line matched
//! to the nearest pencil pole.

use super::pencil::{self, Pole};

/// `c` divided by its RMS about its mean (unchanged if that is 0): the
/// pencil's channels weigh alike whatever their units or sizes (one of
/// order 1e-4 beside one of 1e-2), as the fit's own weights (1 / noise)
/// make them.
pub(crate) fn scaled_by_rms(c: Vec<f64>) -> Vec<f64> {
    let n = c.len().max(1) as f64;
    let m = c.iter().sum::<f64>() / n;
    let rms = (c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt();
    if rms > 0.0 && rms.is_finite() {
        c.into_iter().map(|v| v / rms).collect()
    } else {
        c
    }
}

/// Starting poles: the matrix pencil on a decimated uniform grid (each
/// channel scaled by its RMS, [`scaled_by_rms`]), each
/// spectral line matched to the nearest pencil pole; a line without a
/// match starts at its interpolated frequency with xi = 0.005.
pub(crate) fn start_poles(
    grid_ch: &[Vec<f64>],
    dt_s: f64,
    targets_hz: &[f64],
    lobe_hz: f64,
) -> Vec<Pole> {
    let f_max = targets_hz.iter().cloned().fold(0.0, f64::max);
    let n = grid_ch.first().map(|c| c.len()).unwrap_or(0);
    let rate = 1.0 / dt_s;
    let by_alias = ((rate / (6.0 * f_max.max(1e-9))).floor() as usize).max(1);
    let by_size = n.div_ceil(450).max(1);
    // decimate (starting values only, aliasing of noise is harmless) but
    // keep >= 6 samples per period of the fastest line; truncate the rest
    let d = by_alias.min(by_size);
    let dec: Vec<Vec<f64>> = grid_ch
        .iter()
        .map(|c| c.iter().step_by(d).take(450).copied().collect())
        .map(scaled_by_rms)
        .collect();
    let order = 2 * targets_hz.len() + 1 + 6;
    let found = pencil::matrix_pencil(&dec, dt_s * d as f64, order).unwrap_or_default();
    targets_hz
        .iter()
        .map(|&f| {
            found
                .iter()
                .filter(|p| {
                    let xi = p.damping_ratio();
                    (p.natural_frequency_hz() - f).abs() < lobe_hz.max(0.02 * f)
                        && xi > -0.01
                        && xi < 0.2
                })
                .min_by(|a, b| {
                    (a.natural_frequency_hz() - f)
                        .abs()
                        .total_cmp(&(b.natural_frequency_hz() - f).abs())
                })
                .copied()
                .map(|p| Pole {
                    decay_per_s: p.decay_per_s.max(0.0),
                    ..p
                })
                .unwrap_or_else(|| Pole::from_modal(f, 0.005))
        })
        .collect()
}
