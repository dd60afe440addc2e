//! Which blobs are targets: size (from the rig's scale and disk diameter),
//! moment circularity, contrast against the local background, region of
//! interest, and, when the rig gives a count, the `count` most target-like.
//!
//! Without a count a blob must pass every test. With a count the tests are
//! loosened (real targets are not always perfect disks: a ball whose top is
//! lit, a dot seen at an angle, a disk half in shadow) and the candidates
//! are ranked by how far they are from the expected size and shape; the best
//! `count` are kept, the others are rejected as surplus.
//!
//! ```
//! use modecap::detect::filter::{score, Measures};
//! let disk = Measures { area_px: 314.0, circularity: 0.99, contrast: 0.8, touches_border: false, cut_by_image_edge: false };
//! let bar = Measures { area_px: 314.0, circularity: 0.4, contrast: 0.8, touches_border: false, cut_by_image_edge: false };
//! assert!(score(&disk, Some(314.0)) < score(&bar, Some(314.0)));
//! ```

use serde::Serialize;

/// Why a blob is not a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    TooSmall,
    TooLarge,
    NotRound,
    LowContrast,
    TouchesBorder,
    /// A plausible target, but more target-like ones fill `[targets] count`.
    Surplus,
    /// The grey-level fit failed (the blob-moment centre was not used).
    FitFailed,
}

impl Reason {
    pub(crate) fn as_str(&self) -> &'static str {
        match self {
            Reason::TooSmall => "too_small",
            Reason::TooLarge => "too_large",
            Reason::NotRound => "not_round",
            Reason::LowContrast => "low_contrast",
            Reason::TouchesBorder => "touches_border",
            Reason::Surplus => "surplus",
            Reason::FitFailed => "fit_failed",
        }
    }
}

/// Limits of the tests.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FilterConfig {
    /// Expected target diameter in pixels (none: no size test beyond `min_area_px`).
    pub expected_diameter_px: Option<f64>,
    /// Blob area / expected area must lie in this range.
    pub(crate) area_ratio: (f64, f64),
    /// ... and with a count (loose limits).
    pub(crate) area_ratio_with_count: (f64, f64),
    pub(crate) min_circularity: f64,
    pub(crate) min_circularity_with_count: f64,
    /// Relative contrast (background - blob) / background (dark targets).
    pub(crate) min_contrast: f64,
    pub(crate) min_contrast_with_count: f64,
    /// Smallest blob considered at all, pixels.
    pub(crate) min_area_px: f64,
    pub count: Option<usize>,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            expected_diameter_px: None,
            area_ratio: (0.4, 2.0),
            area_ratio_with_count: (0.15, 5.0),
            min_circularity: 0.75,
            min_circularity_with_count: 0.35,
            min_contrast: 0.25,
            min_contrast_with_count: 0.1,
            min_area_px: 6.0,
            count: None,
        }
    }
}

/// What the filter looks at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measures {
    pub area_px: f64,
    pub circularity: f64,
    /// Relative contrast, 0..1.
    pub contrast: f64,
    pub touches_border: bool,
    /// A disk cut by the edge of the image (centre within a radius of it).
    pub cut_by_image_edge: bool,
}

/// Target-likeness: 0 for a perfect disk of the expected size; larger is worse.
pub fn score(m: &Measures, expected_area_px: Option<f64>) -> f64 {
    let size = match expected_area_px {
        Some(e) if e > 0.0 => (m.area_px / e).ln().abs(),
        _ => 0.0,
    };
    let border = if m.touches_border { 1.0 } else { 0.0 };
    size + 2.0 * (1.0 - m.circularity).max(0.0) + (0.5 - m.contrast).max(0.0) + border
}

impl FilterConfig {
    pub(crate) fn expected_area_px(&self) -> Option<f64> {
        self.expected_diameter_px
            .map(|d| std::f64::consts::PI * d * d / 4.0)
    }

    /// The hard tests; `None` = passes.
    pub(crate) fn check(&self, m: &Measures) -> Option<Reason> {
        let counted = self.count.is_some();
        if m.area_px < self.min_area_px {
            return Some(Reason::TooSmall);
        }
        let (lo, hi) = if counted {
            self.area_ratio_with_count
        } else {
            self.area_ratio
        };
        if let Some(e) = self.expected_area_px() {
            if m.area_px < lo * e {
                return Some(Reason::TooSmall);
            }
            if m.area_px > hi * e {
                return Some(Reason::TooLarge);
            }
        }
        let min_c = if counted {
            self.min_circularity_with_count
        } else {
            self.min_circularity
        };
        if m.circularity < min_c {
            return Some(Reason::NotRound);
        }
        let min_k = if counted {
            self.min_contrast_with_count
        } else {
            self.min_contrast
        };
        if m.contrast < min_k {
            return Some(Reason::LowContrast);
        }
        // a disk cut by the image edge has a biased centre: not a
        // measurement, even when a count asks for the most target-like
        if m.cut_by_image_edge || (m.touches_border && !counted) {
            return Some(Reason::TouchesBorder);
        }
        None
    }

    /// Indices of the kept candidates (in their original order) among those
    /// that passed [`FilterConfig::check`]; the rest are surplus.
    pub(crate) fn select(&self, passed: &[Measures]) -> Vec<bool> {
        let Some(count) = self.count else {
            return vec![true; passed.len()];
        };
        let e = self.expected_area_px();
        let mut order: Vec<usize> = (0..passed.len()).collect();
        order.sort_by(|&a, &b| {
            score(&passed[a], e)
                .total_cmp(&score(&passed[b], e))
                .then(a.cmp(&b))
        });
        let mut keep = vec![false; passed.len()];
        for &i in order.iter().take(count) {
            keep[i] = true;
        }
        keep
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(area: f64, circ: f64, contrast: f64) -> Measures {
        Measures {
            area_px: area,
            circularity: circ,
            contrast,
            touches_border: false,
            cut_by_image_edge: false,
        }
    }

    #[test]
    fn hard_limits_name_the_reason() {
        let f = FilterConfig {
            expected_diameter_px: Some(20.0),
            ..FilterConfig::default()
        };
        let e = f.expected_area_px().unwrap();
        assert_eq!(f.check(&m(e, 0.99, 0.8)), None);
        assert_eq!(f.check(&m(0.2 * e, 0.99, 0.8)), Some(Reason::TooSmall));
        assert_eq!(f.check(&m(3.0 * e, 0.99, 0.8)), Some(Reason::TooLarge));
        assert_eq!(f.check(&m(e, 0.5, 0.8)), Some(Reason::NotRound));
        assert_eq!(f.check(&m(e, 0.99, 0.1)), Some(Reason::LowContrast));
        assert_eq!(f.check(&m(3.0, 0.99, 0.8)), Some(Reason::TooSmall));
    }

    #[test]
    fn with_a_count_the_most_target_like_are_kept() {
        let f = FilterConfig {
            expected_diameter_px: Some(20.0),
            count: Some(2),
            ..FilterConfig::default()
        };
        let e = f.expected_area_px().unwrap();
        // a half-shadowed disk (half the area, less round) passes the loose limits
        let half = m(0.5 * e, 0.7, 0.6);
        assert_eq!(f.check(&half), None);
        let c = [m(e, 0.98, 0.8), half, m(1.6 * e, 0.5, 0.3)];
        assert_eq!(f.select(&c), vec![true, true, false]);
        // but a disk cut by the frame edge is never measured, count or not:
        // its centre is biased towards the inside (the tracker bridges it)
        let cut = Measures {
            touches_border: true,
            cut_by_image_edge: true,
            ..m(e, 0.98, 0.8)
        };
        assert_eq!(f.check(&cut), Some(Reason::TouchesBorder));
    }
}
