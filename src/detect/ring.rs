//! A target against the ring around it (issue 12 point 1).
//!
//! Since issue 24 the detector no longer retries failed fits here: its
//! candidates are measured against their surround from the start
//! ([`super::contrast`]). These helpers (the ring's level, whether it
//! differs from a background) remain for tools that read a ring.
//!
//! The automatic levels measure a disk against its tile's background: the
//! surface most of the tile shows. A disk set in a link of another grey
//! (light disks in a dark link over a light table) is surrounded by the
//! link, not by the table, and the level between the tile's table and the
//! link cuts the disk deep, near its own level, and the table beyond the
//! rim too: the grey-level fit of such a blob fails. So where a target's
//! fit fails, the ring just outside it is read (the median of the pixels
//! [`RING_INNER_PX`] to [`RING_OUTER_PX`] beyond its radius); where the
//! ring lies on the far side of the tile's background from the target
//! (darker than it for light targets, lighter for dark ones) by more than
//! [`RING_DIFFERENCE`] of the target's contrast ([`differs`]), the disk is
//! thresholded again in a window around it at the automatic level of the
//! ring ([`levels`]) and fitted there, against the ring. A fit that works
//! is never redone: today's scenes keep their results to the bit.

use super::threshold::{Levels, AUTO_NOISE_SIGMAS, AUTO_SPAN_FRACTION};
use crate::rig::Polarity;
use image::GrayImage;

/// Where the ring starts beyond the target's radius, px (past the edge's
/// blur).
pub const RING_INNER_PX: f64 = 1.5;
/// Where it ends, px: within a rim of a few pixels.
pub const RING_OUTER_PX: f64 = 3.5;
/// How far beyond the tile's background the ring must lie, as a fraction
/// of the target's contrast against the ring.
pub const RING_DIFFERENCE: f32 = 0.25;

/// The median grey level of the ring around a disk of radius `r_px` at
/// (x, y); `None` with fewer than 8 pixels of it in the image.
pub fn ring_level(img: &GrayImage, x: f64, y: f64, r_px: f64) -> Option<f32> {
    annulus_median(img, x, y, r_px + RING_INNER_PX, r_px + RING_OUTER_PX, 8).map(f32::from)
}

/// The median grey level of the pixels whose centres lie from `r0_px` to
/// `r1_px` (both included) from (x, y); `None` with fewer than
/// `min_pixels` of them in the image. `r0_px` = 0: a disk's.
pub fn annulus_median(
    img: &GrayImage,
    x: f64,
    y: f64,
    r0_px: f64,
    r1_px: f64,
    min_pixels: usize,
) -> Option<u8> {
    let (w, h) = img.dimensions();
    let (r0, r1) = (r0_px, r1_px);
    let xa = (x - r1).floor().max(0.0) as u32;
    let ya = (y - r1).floor().max(0.0) as u32;
    let xb = ((x + r1).ceil() as i64 + 1).clamp(0, w as i64) as u32;
    let yb = ((y + r1).ceil() as i64 + 1).clamp(0, h as i64) as u32;
    let mut v = Vec::new();
    for py in ya..yb {
        for px in xa..xb {
            let d = (px as f64 - x).hypot(py as f64 - y);
            if d >= r0 && d <= r1 {
                v.push(img.get_pixel(px, py)[0]);
            }
        }
    }
    if v.len() < min_pixels {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable(mid).1)
}

/// The span from a grey level to black (dark targets) or white (light).
fn span(polarity: Polarity, v: f32) -> f32 {
    match polarity {
        Polarity::Dark => v,
        Polarity::Light => 255.0 - v,
    }
}

/// The automatic level of a background `bg` (the rule of
/// [`Levels::estimate`]'s automatic mode).
fn auto_level(polarity: Polarity, bg: f32, noise_sigma: f32) -> f32 {
    let d = (AUTO_SPAN_FRACTION * span(polarity, bg)).max(AUTO_NOISE_SIGMAS * noise_sigma);
    match polarity {
        Polarity::Dark => bg - d,
        Polarity::Light => bg + d,
    }
}

/// Whether the ring (grey level `ring`) around a target whose blob's mean
/// is `blob_mean` is not the tile's background `background`: it lies on
/// the far side of it from the target (lighter for dark targets, darker
/// for light ones) by more than [`RING_DIFFERENCE`] of the target's
/// contrast against the ring and by six noise sigmas.
pub fn differs(
    polarity: Polarity,
    background: f64,
    ring: f32,
    blob_mean: f32,
    noise_sigma: f32,
) -> bool {
    let beyond = span(polarity, ring) - span(polarity, background as f32);
    beyond > (RING_DIFFERENCE * (blob_mean - ring).abs()).max(AUTO_NOISE_SIGMAS * noise_sigma)
}

/// Levels of one tile covering a window of `size_px`: the ring as the
/// background, its automatic level (the rule of
/// [`Levels::estimate`]'s automatic mode).
pub fn levels(polarity: Polarity, ring: f32, noise_sigma: f32, size_px: u32) -> Levels {
    let level = auto_level(polarity, ring, noise_sigma);
    Levels {
        polarity,
        tile_px: size_px.max(1),
        tiles_x: 1,
        tiles_y: 1,
        background: vec![ring],
        level: vec![level],
        noise_sigma,
        fixed: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_of_a_disk_in_a_rim_is_the_rim() {
        // a light disk (r 10) in a dark rim (to r 16) over a light table
        let img = GrayImage::from_fn(60, 60, |x, y| {
            let d = (x as f64 - 30.2).hypot(y as f64 - 29.7);
            image::Luma([if d < 10.0 {
                200
            } else if d < 16.0 {
                40
            } else {
                220
            }])
        });
        let ring = ring_level(&img, 30.2, 29.7, 10.0).unwrap();
        assert_eq!(ring, 40.0);
        // measured against a table-like background: the wrong level
        // against a tile whose background is half table, half rim
        assert!(differs(Polarity::Light, 90.0, ring, 200.0, 3.0));
        // against the rim's own level, or a ring on the target's side
        assert!(!differs(Polarity::Light, 45.0, ring, 200.0, 3.0));
        assert!(!differs(Polarity::Dark, 130.0, ring, 20.0, 3.0));
        let lv = levels(Polarity::Light, ring, 3.0, 60);
        assert!(lv.is_foreground(200, 30, 30) && !lv.is_foreground(40, 30, 30));
        assert_eq!(lv.background_at(5.0, 55.0), 40.0);
    }
}
