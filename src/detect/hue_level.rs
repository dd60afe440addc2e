//! The level of a colour image (issue 24 point 4, colour disks).
//!
//! A colour image ([`crate::source::planes::to_hue`]) holds every neutral
//! pixel (the links, the table, white glyphs) at
//! [`HUE_IMAGE_OFFSET`] and a pixel of the colour's hue above it by its
//! chroma towards that hue. Its candidate level was fixed at
//! [`HUE_THRESHOLD_CHROMA`] above the neutral level: a saturated disk
//! (chroma 140-180) is then a candidate at a quarter of its depth, but a
//! dark, half-saturated green disk (hue 120 deg, saturation 0.4-0.5, value
//! 0.25-0.3: chroma 25-38) never is, and a red-orange one (hue 15-19 deg
//! from red, saturation 0.6-0.8, value 0.5: 46-86 after the hue penalty)
//! is cut at up to 0.9 of its depth, in noisy pieces.
//!
//! So the level is half the chroma of the image's brightest region of
//! whole cells ([`peak_chroma`]: the largest of the cells' minima, cells
//! of [`super::contrast::cell_px`] of the targets' diameter, so that a
//! noise spike is not a peak), at least [`HUE_NOISE_SIGMAS`] noise sigmas
//! and at most the fixed chroma: where the image holds a saturated target
//! the level is today's, where its brightest target is faint the level is
//! at that target's half-depth contour, the contour the disk fit's extent
//! test expects.
//!
//! ```
//! use modecap::detect::hue_level::hue_level;
//! // a faint green disk (chroma 30 above the neutral 32), noise-free
//! let img = image::GrayImage::from_fn(80, 80, |x, y| {
//!     let d = (x as f64 - 40.0).hypot(y as f64 - 40.0);
//!     image::Luma([if d < 12.0 { 62 } else { 32 }])
//! });
//! assert_eq!(hue_level(&img, Some(24.0), 1.0), 47);
//! ```

use super::contrast::{cell_px, pool, DEFAULT_DIAMETER_PX};
use crate::source::planes::{HUE_IMAGE_OFFSET, HUE_THRESHOLD_CHROMA};
use image::GrayImage;

/// The least distance of a colour image's level from the neutral level,
/// in noise sigmas (the grey levels' automatic threshold's,
/// [`super::threshold::AUTO_NOISE_SIGMAS`]).
pub(crate) const HUE_NOISE_SIGMAS: f64 = 6.0;

/// The chroma of the image's brightest region of whole cells of a sixth
/// of `diameter_px` (the rig's, else
/// [`DEFAULT_DIAMETER_PX`]): the largest of the cells' minima, less the
/// neutral level (0 when nothing is above it).
pub(crate) fn peak_chroma(img: &GrayImage, diameter_px: Option<f64>) -> f64 {
    let cell = cell_px(diameter_px.unwrap_or(DEFAULT_DIAMETER_PX).max(2.0));
    // cells cut by the image's edge are part-cells: their minimum is of
    // fewer pixels, as good a floor
    let grid = pool(img, cell, false);
    let peak = grid.cells.iter().copied().max().unwrap_or(0);
    (peak as f64 - HUE_IMAGE_OFFSET).max(0.0)
}

/// The candidate level of a colour image (see the module's text): the
/// neutral level plus half the peak chroma, at least
/// [`HUE_NOISE_SIGMAS`] x `noise_sigma` and at most
/// [`HUE_THRESHOLD_CHROMA`].
pub fn hue_level(img: &GrayImage, diameter_px: Option<f64>, noise_sigma: f64) -> u8 {
    let half = 0.5 * peak_chroma(img, diameter_px);
    let chroma = half
        .max(HUE_NOISE_SIGMAS * noise_sigma)
        .min(HUE_THRESHOLD_CHROMA);
    (HUE_IMAGE_OFFSET + chroma).round().clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disk(chroma: u8) -> GrayImage {
        GrayImage::from_fn(90, 90, |x, y| {
            let d = (x as f64 - 45.0).hypot(y as f64 - 45.0);
            image::Luma([if d < 14.0 { 32 + chroma } else { 32 }])
        })
    }

    #[test]
    fn a_saturated_disk_keeps_the_fixed_level() {
        let fixed = (HUE_IMAGE_OFFSET + HUE_THRESHOLD_CHROMA).round() as u8;
        assert_eq!(hue_level(&disk(150), Some(28.0), 3.0), fixed);
        assert_eq!(hue_level(&disk(80), Some(28.0), 3.0), fixed);
    }

    #[test]
    fn a_faint_disk_is_cut_at_half_its_chroma_above_the_noise() {
        assert_eq!(hue_level(&disk(30), Some(28.0), 1.0), 47);
        // six noise sigmas: 18 above the neutral level
        assert_eq!(hue_level(&disk(30), Some(28.0), 3.0), 50);
        // an image of neutral pixels only: the noise's level
        assert_eq!(hue_level(&disk(0), Some(28.0), 3.0), 50);
    }

    #[test]
    fn a_lone_bright_pixel_is_not_a_peak() {
        let mut img = disk(30);
        img.put_pixel(5, 5, image::Luma([250]));
        assert_eq!(hue_level(&img, Some(28.0), 1.0), 47);
    }
}
