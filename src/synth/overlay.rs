//! Burned-in overlays: what a recorder or a video tool writes into the
//! pixels after the camera (a date and time that changes every frame, a
//! frame counter, a logo). They are drawn after the sensor noise and the
//! 8-bit quantisation, as a digital video recorder does: sharp, white
//! strokes with a black outline, never blurred, never lit.
//!
//! The glyphs are a 5 x 7 pixel font, scaled by a whole factor.
//!
//! ```
//! use modecap::synth::overlay::{Overlay, text_size_px};
//! let mut img = image::GrayImage::from_pixel(320, 240, image::Luma([100]));
//! let o = Overlay::for_frame_size(320, 240);
//! o.draw(&mut img, 12, 29.0);
//! // white strokes in the top-left corner, nothing at the centre
//! assert!(img.pixels().any(|p| p[0] >= 240));
//! assert_eq!(img.get_pixel(160, 120)[0], 100);
//! assert_eq!(text_size_px("12:00", 2), (5 * 6 * 2 - 2, 14));
//! ```

use image::GrayImage;
use serde::Serialize;

/// Grey level of the strokes and of their outline.
pub(crate) const STROKE_GREY: u8 = 245;
pub(crate) const OUTLINE_GREY: u8 = 10;

/// A 5 x 7 glyph: 7 rows, 5 bits each (most significant bit left).
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        _ => [0; 7],
    }
}

/// Width and height in pixels of `text` at `scale` (one blank glyph
/// column between characters).
pub fn text_size_px(text: &str, scale: u32) -> (u32, u32) {
    let n = text.chars().count() as u32;
    ((n * 6).saturating_sub(1) * scale, 7 * scale)
}

/// The stroke mask of `text` at `scale`, `w` x `h` (row-major).
fn text_mask(text: &str, scale: u32) -> (Vec<bool>, u32, u32) {
    let (w, h) = text_size_px(text, scale);
    let mut mask = vec![false; (w * h) as usize];
    for (i, c) in text.chars().enumerate() {
        let g = glyph(c);
        let x0 = i as u32 * 6 * scale;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5u32 {
                if bits & (0x10 >> col) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let x = x0 + col * scale + dx;
                        let y = row as u32 * scale + dy;
                        if x < w && y < h {
                            mask[(y * w + x) as usize] = true;
                        }
                    }
                }
            }
        }
    }
    (mask, w, h)
}

/// Draw `text` with its top-left corner at (x0, y0): the strokes in
/// [`STROKE_GREY`], with an outline of `outline` px in [`OUTLINE_GREY`].
pub(crate) fn draw_text(
    img: &mut GrayImage,
    text: &str,
    x0: i64,
    y0: i64,
    scale: u32,
    outline: u32,
) {
    let (mask, w, h) = text_mask(text, scale);
    let o = outline as i64;
    let (iw, ih) = (img.width() as i64, img.height() as i64);
    let at = |x: i64, y: i64| -> bool {
        x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && mask[(y * w as i64 + x) as usize]
    };
    for y in -o..h as i64 + o {
        for x in -o..w as i64 + o {
            let (px, py) = (x0 + x, y0 + y);
            if px < 0 || py < 0 || px >= iw || py >= ih {
                continue;
            }
            let v = if at(x, y) {
                Some(STROKE_GREY)
            } else if (-o..=o).any(|dy| (-o..=o).any(|dx| at(x + dx, y + dy))) {
                Some(OUTLINE_GREY)
            } else {
                None
            };
            if let Some(v) = v {
                img.put_pixel(px as u32, py as u32, image::Luma([v]));
            }
        }
    }
}

/// The overlay of a recording: a date and time with milliseconds and a
/// frame counter in the top-left corner, a logo (a word in larger letters)
/// in the bottom-right one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Overlay {
    /// Glyph pixel size of the corner text (the logo's is 1.5 times it).
    pub(crate) scale: u32,
    /// Outline width, px.
    pub(crate) outline_px: u32,
    /// Top-left corner of the text block.
    pub(crate) text_xy_px: [u32; 2],
    /// The logo's word and its top-left corner.
    pub(crate) logo: String,
    pub(crate) logo_xy_px: [u32; 2],
}

/// Seconds of the clock the overlay shows at frame time 0 (10:00:00).
const CLOCK_START_S: f64 = 36_000.0;

impl Overlay {
    /// Text about 4 % of the frame height tall (a recorder's usual size).
    pub fn for_frame_size(w: u32, h: u32) -> Overlay {
        let scale = ((h as f64 * 0.04) / 7.0).round().max(1.0) as u32;
        let outline_px = scale.div_ceil(2);
        let logo = "LABCAM".to_string();
        let ls = (3 * scale).div_ceil(2);
        let (lw, lh) = text_size_px(&logo, ls);
        let m = 4 * scale;
        Overlay {
            scale,
            outline_px,
            text_xy_px: [m, m],
            logo_xy_px: [w.saturating_sub(lw + m), h.saturating_sub(lh + m)],
            logo,
        }
    }

    /// The two lines of corner text at `time_s`.
    pub(crate) fn lines(&self, frame: u64, time_s: f64) -> [String; 2] {
        let ms_total = ((CLOCK_START_S + time_s.max(0.0)) * 1000.0).round() as u64;
        let (ms, s) = (ms_total % 1000, ms_total / 1000);
        [
            format!(
                "2026-12-15 {:02}:{:02}:{:02}.{ms:03}",
                (s / 3600) % 24,
                (s / 60) % 60,
                s % 60
            ),
            format!("CAM 1  FRAME {frame:06}"),
        ]
    }

    /// The rectangles `[x0, y0, x1, y1]` (exclusive ends) the overlay may
    /// write, outline included: the text block and the logo.
    pub fn regions_px(&self) -> [[u32; 4]; 2] {
        let o = self.outline_px;
        let longest = self
            .lines(0, 0.0)
            .iter()
            .map(|l| l.len())
            .max()
            .unwrap_or(0);
        let (tw, th) = text_size_px(&"0".repeat(longest), self.scale);
        let gap = 3 * self.scale;
        let [tx, ty] = self.text_xy_px;
        let ls = (3 * self.scale).div_ceil(2);
        let (lw, lh) = text_size_px(&self.logo, ls);
        let [lx, ly] = self.logo_xy_px;
        [
            [
                tx.saturating_sub(o),
                ty.saturating_sub(o),
                tx + tw + o,
                ty + 2 * th + gap + o,
            ],
            [
                lx.saturating_sub(o),
                ly.saturating_sub(o),
                lx + lw + o,
                ly + lh + o,
            ],
        ]
    }

    /// Burn the overlay of frame `frame` (shown at `time_s`) into `img`.
    pub fn draw(&self, img: &mut GrayImage, frame: u64, time_s: f64) {
        let [tx, ty] = self.text_xy_px.map(|v| v as i64);
        let th = 7 * self.scale as i64;
        let gap = 3 * self.scale as i64;
        for (i, line) in self.lines(frame, time_s).iter().enumerate() {
            draw_text(
                img,
                line,
                tx,
                ty + i as i64 * (th + gap),
                self.scale,
                self.outline_px,
            );
        }
        let ls = (3 * self.scale).div_ceil(2);
        let [lx, ly] = self.logo_xy_px.map(|v| v as i64);
        draw_text(img, &self.logo, lx, ly, ls, self.outline_px);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overlay_stays_in_its_regions() {
        let (w, h) = (640u32, 480u32);
        let o = Overlay::for_frame_size(w, h);
        let mut img = GrayImage::from_pixel(w, h, image::Luma([100]));
        o.draw(&mut img, 123_456, 3.448);
        let regions = o.regions_px();
        let mut changed = 0;
        for (x, y, p) in img.enumerate_pixels() {
            if p[0] != 100 {
                changed += 1;
                assert!(
                    regions
                        .iter()
                        .any(|r| x >= r[0] && x < r[2] && y >= r[1] && y < r[3]),
                    "pixel ({x}, {y}) outside the overlay's regions"
                );
            }
        }
        assert!(changed > 500, "{changed}");
        assert_eq!(o.lines(7, 3.448)[0], "2026-12-15 10:00:03.448");
        assert_eq!(o.lines(7, 3.448)[1], "CAM 1  FRAME 000007");
    }
}
