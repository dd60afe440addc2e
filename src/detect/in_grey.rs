//! Colour targets measured in the grey image: a target found in a colour
//! image (`[targets] color` or an `order` of colours) is named by its
//! colour, but its centre is measured again in the frame's grey image
//! ([`crate::source::Frame::grey`]) where the disk stands out more there
//! against the noise.
//!
//! A colour image's contrast is the target's chroma: a dark, half-saturated
//! green disk (value 0.25-0.3, saturation 0.4-0.5) is 25-38 levels above a
//! colour image's neutral background, against a noise of about 3, while in
//! the grey image it is 130-170 levels below the light link it sits in. A
//! centre's Cramer-Rao bound scales with noise / contrast at a given edge,
//! so the grey image's centre is 4-5x better there. Where the grey image
//! shows the disk less well (a red disk of the grey of its link, a disk
//! quartered in colours), the colour image's centre stays.
//!
//! Both contrasts are read alike, [`stand_out`]: the median of the disk's
//! core (within [`CORE_FRACTION`] of its radius) against the median of its
//! ring ([`super::ring::ring_level`]), over that image's noise. The grey
//! image is then searched in a window ([`window_half_px`]) around the
//! colour centre by the same detector (local contrast, labels,
//! the fit against the disk's ring), with the polarity the disk shows
//! there; the detection taken is the one within [`MAX_SHIFT_FRACTION`] of a
//! diameter of the colour centre whose diameter is within
//! [`MAX_DIAMETER_CHANGE`] of the colour fit's: the same disk, or none.

use super::label::Rect;
use super::{contrast, ring, Detection, Detector};
use crate::rig::{Polarity, Threshold};
use image::GrayImage;

/// The disk's core: pixels within this fraction of its radius.
pub const CORE_FRACTION: f64 = 0.6;
/// The half-width of the grey image's search window around a colour
/// centre, px: the disk's radius, half the local-contrast closing's
/// element ([`contrast::element_px`]) and two of its grid cells, so that
/// the surround the disk is measured against is the full frame's (a
/// window of three diameters cuts the element: the centres in it were
/// 0.06 px off, against 0.01 px in this one, on the lab colour twin).
pub fn window_half_px(diameter_px: f64) -> f64 {
    0.5 * diameter_px
        + 0.5 * contrast::element_px(diameter_px)
        + 2.0 * contrast::cell_px(diameter_px) as f64
}
/// The grey centre is the same disk's when it lies within this fraction of
/// a diameter of the colour centre (the colour centre's error is a few
/// hundredths of a pixel; a neighbour's centre is a diameter or more away).
pub const MAX_SHIFT_FRACTION: f64 = 0.1;
/// ... and when its diameter is within this fraction of the colour fit's
/// (a quartered disk's dark quarters, or the disk merged with its link's
/// shadow, are not the disk).
pub const MAX_DIAMETER_CHANGE: f64 = 0.15;

/// How a disk stands out in an image: its core's median less its ring's
/// (signed: negative for a dark disk), over the image's noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandOut {
    /// Core median less ring median, grey levels.
    pub contrast: f32,
    /// The image's noise sigma, grey levels.
    pub noise_sigma: f32,
}

impl StandOut {
    /// |contrast| / noise.
    pub fn snr(&self) -> f32 {
        self.contrast.abs() / self.noise_sigma.max(0.5)
    }
}

/// The core and ring medians of a disk of radius `r_px` at (x, y) in
/// `img` ([`StandOut`]); None where the disk's core or ring is not in the
/// image.
pub fn stand_out(img: &GrayImage, x: f64, y: f64, r_px: f64, noise_sigma: f32) -> Option<StandOut> {
    let ring = ring::ring_level(img, x, y, r_px)?;
    let core = f32::from(ring::annulus_median(
        img,
        x,
        y,
        0.0,
        CORE_FRACTION * r_px,
        4,
    )?);
    Some(StandOut {
        contrast: core - ring,
        noise_sigma,
    })
}

/// An image's noise sigma from its horizontal neighbours' differences:
/// 1.4826 x their median absolute value / sqrt 2 (a flat region's
/// differences are the noise's; the edges of a disk and its link are a
/// small fraction of a window's pairs, which the median ignores).
pub fn difference_noise(img: &GrayImage) -> f32 {
    let w = img.width() as usize;
    let mut d: Vec<u8> = Vec::with_capacity(img.as_raw().len());
    if w > 0 {
        for row in img.as_raw().chunks_exact(w) {
            d.extend(row.windows(2).map(|p| p[1].abs_diff(p[0])));
        }
    }
    if d.is_empty() {
        return 0.0;
    }
    let mid = d.len() / 2;
    let m = *d.select_nth_unstable(mid).1 as f32;
    1.4826 * m / std::f32::consts::SQRT_2
}

impl Detector {
    /// Each of `targets`, found in `colour`, measured again in `grey`
    /// where the disk stands out more there ([`stand_out`]). The targets
    /// keep their colours, areas and contrasts: only the centre and the
    /// diameter are the grey image's.
    pub(crate) fn measure_in_grey(
        &self,
        colour: &GrayImage,
        grey: &GrayImage,
        targets: &mut [Detection],
    ) {
        for t in targets.iter_mut() {
            if let Some((x, y, d)) = self.grey_centre(colour, grey, t) {
                t.x_px = x;
                t.y_px = y;
                t.diameter_px = d;
            }
        }
    }

    /// The centre and diameter of target `t` in `grey`, or None where the
    /// colour image shows it at least as well, or the grey image's
    /// detection is not the same disk.
    fn grey_centre(
        &self,
        colour: &GrayImage,
        grey: &GrayImage,
        t: &Detection,
    ) -> Option<(f64, f64, f64)> {
        let d = t.diameter_px;
        if !(d.is_finite() && d >= 2.0) || grey.dimensions() != colour.dimensions() {
            return None;
        }
        let (w, h) = grey.dimensions();
        let half = window_half_px(d);
        let win = Rect {
            x0: (t.x_px - half).floor().max(0.0) as u32,
            y0: (t.y_px - half).floor().max(0.0) as u32,
            x1: ((t.x_px + half).ceil().max(0.0) as u32 + 1).min(w),
            y1: ((t.y_px + half).ceil().max(0.0) as u32 + 1).min(h),
        };
        if win.is_empty() {
            return None;
        }
        let sub = image::imageops::crop_imm(grey, win.x0, win.y0, win.x1 - win.x0, win.y1 - win.y0)
            .to_image();
        let (sw, sh) = sub.dimensions();
        let tile = sw.max(sh);
        let (sx, sy) = (t.x_px - win.x0 as f64, t.y_px - win.y0 as f64);
        // both images' noise from the same window, the same way
        let colour_sub =
            image::imageops::crop_imm(colour, win.x0, win.y0, win.x1 - win.x0, win.y1 - win.y0)
                .to_image();
        let in_colour = stand_out(&colour_sub, sx, sy, 0.5 * d, difference_noise(&colour_sub))?;
        let in_grey = stand_out(&sub, sx, sy, 0.5 * d, difference_noise(&sub))?;
        if in_grey.snr() <= in_colour.snr() {
            return None;
        }
        let polarity = if in_grey.contrast < 0.0 {
            Polarity::Dark
        } else {
            Polarity::Light
        };
        let mut config = self.config.clone();
        config.polarity = polarity;
        config.threshold = Threshold::Auto;
        config.roi_px = None;
        config.per_target_colors = 0;
        config.hue_image = false;
        config.filter.count = None;
        let det = Detector::new(config);
        let levels = contrast::local_levels(&sub, polarity, Threshold::Auto, Some(d), tile);
        let a = det.detect_whole(&sub, levels);
        a.targets
            .iter()
            .filter(|g| (g.diameter_px / d - 1.0).abs() <= MAX_DIAMETER_CHANGE)
            .map(|g| ((g.x_px - sx).hypot(g.y_px - sy), g))
            .filter(|(shift, _)| *shift <= MAX_SHIFT_FRACTION * d)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, g)| {
                (
                    g.x_px + win.x0 as f64,
                    g.y_px + win.y0 as f64,
                    g.diameter_px,
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::DetectorConfig;

    fn disk(w: u32, h: u32, cx: f64, cy: f64, r: f64, inside: f64, outside: f64) -> GrayImage {
        // an antialiased disk: each pixel's coverage on a 4 x 4 grid
        GrayImage::from_fn(w, h, |x, y| {
            let mut n = 0;
            for i in 0..4 {
                for j in 0..4 {
                    let px = x as f64 - 0.375 + 0.25 * i as f64;
                    let py = y as f64 - 0.375 + 0.25 * j as f64;
                    n += ((px - cx).hypot(py - cy) <= r) as u32;
                }
            }
            let c = n as f64 / 16.0;
            image::Luma([(c * inside + (1.0 - c) * outside).round() as u8])
        })
    }

    fn detector(d: f64) -> Detector {
        let mut config = DetectorConfig {
            polarity: Polarity::Light,
            threshold: Threshold::Auto,
            roi_px: None,
            filter: Default::default(),
            fit: true,
            ellipse: false,
            vanishing_line_px: None,
            per_target_colors: 0,
            hue_image: true,
        };
        config.filter.expected_diameter_px = Some(d);
        Detector::new(config)
    }

    #[test]
    fn a_disk_that_stands_out_more_in_grey_is_measured_there() {
        // the colour image: a faint disk (chroma 30) off by 0.3 px in x
        // from the truth, as a noisy colour centre might be; the grey
        // image: the disk 120 levels dark in a light link
        let (cx, cy, r) = (40.37, 41.81, 11.0);
        let colour = disk(80, 80, cx + 0.3, cy, r, 130.0, 100.0);
        let grey = disk(80, 80, cx, cy, r, 80.0, 200.0);
        let det = detector(2.0 * r);
        let mut t = vec![Detection {
            x_px: cx + 0.3,
            y_px: cy,
            area_px: 380.0,
            diameter_px: 2.0 * r,
            circularity: 1.0,
            contrast: 30.0,
            color: Some(1),
        }];
        det.measure_in_grey(&colour, &grey, &mut t);
        assert!((t[0].x_px - cx).abs() < 0.02, "{:?}", t[0]);
        assert!((t[0].y_px - cy).abs() < 0.02, "{:?}", t[0]);
        assert!((t[0].diameter_px - 2.0 * r).abs() < 0.2, "{:?}", t[0]);
        assert_eq!(t[0].color, Some(1));
    }

    #[test]
    fn a_disk_of_its_links_grey_keeps_its_colour_centre() {
        // the grey image shows nothing there: the colour centre stays
        let (cx, cy, r) = (40.37, 41.81, 11.0);
        let colour = disk(80, 80, cx, cy, r, 170.0, 100.0);
        let grey = GrayImage::from_pixel(80, 80, image::Luma([150]));
        let det = detector(2.0 * r);
        let before = Detection {
            x_px: cx,
            y_px: cy,
            area_px: 380.0,
            diameter_px: 2.0 * r,
            circularity: 1.0,
            contrast: 70.0,
            color: Some(0),
        };
        let mut t = vec![before.clone()];
        det.measure_in_grey(&colour, &grey, &mut t);
        assert_eq!(t[0], before);
    }

    #[test]
    fn another_disk_in_the_grey_window_is_not_taken_for_the_target() {
        // the grey image's disk lies 0.3 diameters from the colour centre
        // (another disk, as a neighbour's would): it stands out there, is
        // detected, and is not the target: the colour centre stays
        let (cx, cy, r) = (40.0, 40.0, 8.0);
        let colour = disk(96, 96, cx, cy, r, 160.0, 100.0);
        let grey = disk(96, 96, cx + 0.6 * r, cy, r, 60.0, 200.0);
        let det = detector(2.0 * r);
        let before = Detection {
            x_px: cx,
            y_px: cy,
            area_px: 200.0,
            diameter_px: 2.0 * r,
            circularity: 1.0,
            contrast: 60.0,
            color: Some(0),
        };
        let mut t = vec![before.clone()];
        det.measure_in_grey(&colour, &grey, &mut t);
        assert_eq!(t[0], before);
        // at the colour centre it is taken
        let grey = disk(96, 96, cx + 0.05, cy, r, 60.0, 200.0);
        det.measure_in_grey(&colour, &grey, &mut t);
        assert!((t[0].x_px - cx - 0.05).abs() < 0.02, "{:?}", t[0]);
    }
}
