//! From a decoder's planes to the detector's one 8-bit channel: the one
//! place where colour is turned into the grey image that detection reads.
//!
//! Every decoder hands its frame over as [`Planes`], borrowed as it left
//! them (no conversion on the way): a video decoder its Y'CbCr planes
//! (luma full size, chroma subsampled), an image decoder a grey plane or
//! packed RGB. [`to_channel`] makes the requested [`ImageChannel`] of it:
//! - grey: the luma plane itself (expanded from studio range 16-235 to
//!   0-255 when the stream is limited range, so that a grey level means the
//!   same in a video and in a PNG); from RGB, BT.601 luma;
//! - red, green, blue: from Y'CbCr by the stream's matrix (BT.601, BT.709
//!   or BT.2020, with its range), the chroma sample of each pixel taken as
//!   is (nearest, as FFmpeg's unscaled YUV-to-RGB conversion does), so red
//!   reads only Y and V, blue only Y and U.
//!
//!
//! Colour targets (`[targets] color`, or an `order` of colours) are read
//! from a colour image instead ([`to_hue`], [`frame_images`]): per pixel,
//! its chroma towards the colour's hue less a penalty for the hue
//! difference, so a pixel of that hue is light, a grey, white or black one
//! sits at [`HUE_IMAGE_OFFSET`] and one of another hue below it. The value
//! is a linear function of R'G'B' on each side of the hue, so a disk's
//! edge, mixed with a neutral link or background, keeps its shape: the
//! detector's disk fit works on it as on a grey image. From Y'CbCr it is a
//! function of the chroma planes alone (the luma cancels), sample for
//! sample the same as from the R'G'B' those planes encode.

use crate::rig::{Hue, ImageChannel, TargetColors};
use image::GrayImage;

/// One 8-bit plane: `height` rows of `width` samples, `stride` bytes apart.
#[derive(Debug, Clone, Copy)]
pub struct Plane<'a> {
    /// The samples, row after row: at least `(height - 1) * stride` bytes
    /// plus one row's.
    pub data: &'a [u8],
    /// Bytes from the start of one row to the next.
    pub stride: usize,
    /// Samples (pixels) per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl<'a> Plane<'a> {
    /// Row `y` (exactly `width` samples; the caller keeps `y < height`).
    #[inline]
    fn row(&self, y: usize) -> &'a [u8] {
        let start = y * self.stride;
        &self.data[start..start + self.width as usize]
    }

    /// Is `data` long enough for `height` rows of `width` samples?
    fn is_complete(&self, samples_per_pixel: usize) -> bool {
        let row = self.width as usize * samples_per_pixel;
        self.height == 0
            || (self.stride >= row
                && self.data.len() >= (self.height as usize - 1) * self.stride + row)
    }
}

/// Y'CbCr matrix coefficients (the luma weights of red and blue).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Matrix {
    /// ITU-R BT.601 (SD video): Kr 0.299, Kb 0.114.
    Bt601,
    /// ITU-R BT.709 (HD video): Kr 0.2126, Kb 0.0722.
    Bt709,
    /// ITU-R BT.2020 (UHD video): Kr 0.2627, Kb 0.0593.
    Bt2020,
}

impl Matrix {
    /// (Kr, Kb): Y' = Kr R' + (1 - Kr - Kb) G' + Kb B'.
    fn weights(self) -> (f64, f64) {
        match self {
            Matrix::Bt601 => (0.299, 0.114),
            Matrix::Bt709 => (0.2126, 0.0722),
            Matrix::Bt2020 => (0.2627, 0.0593),
        }
    }
}

/// A decoded frame's samples, borrowed from the decoder.
#[derive(Debug, Clone, Copy)]
pub enum Planes<'a> {
    /// Planar 8-bit Y'CbCr; chroma planes subsampled by 2^shift in x and y.
    Yuv {
        /// Luma, full size.
        y: Plane<'a>,
        /// Blue-difference chroma (U).
        cb: Plane<'a>,
        /// Red-difference chroma (V).
        cr: Plane<'a>,
        /// log2 of the chroma subsampling in x and y ((1, 1) for 4:2:0).
        chroma_shift: (u8, u8),
        /// Studio range (Y' 16-235, C 16-240) rather than full range.
        limited: bool,
        /// The stream's colour matrix.
        matrix: Matrix,
    },
    /// One grey plane.
    Gray(Plane<'a>),
    /// Packed 8-bit pixels of `bytes_per_pixel` bytes, red, green and blue
    /// at the offsets `rgb` (RGB: [0, 1, 2], BGR: [2, 1, 0]).
    Packed {
        /// The pixels; its `width` counts pixels, not bytes.
        plane: Plane<'a>,
        /// Bytes per pixel (3 for RGB, 4 for RGBA).
        bytes_per_pixel: usize,
        /// Byte offsets of red, green and blue within a pixel.
        rgb: [usize; 3],
    },
}

impl Planes<'_> {
    /// The picture's size (that of its luma or only plane).
    pub fn dimensions(&self) -> (u32, u32) {
        let p = match self {
            Planes::Yuv { y, .. } => y,
            Planes::Gray(p) | Planes::Packed { plane: p, .. } => p,
        };
        (p.width, p.height)
    }

    /// Are all planes as long as their sizes say (and the chroma planes
    /// large enough for the luma plane)?
    pub fn is_consistent(&self) -> bool {
        match self {
            Planes::Yuv {
                y,
                cb,
                cr,
                chroma_shift: (sx, sy),
                ..
            } => {
                let (cw, ch) = (
                    (y.width as usize).div_ceil(1 << sx),
                    (y.height as usize).div_ceil(1 << sy),
                );
                y.is_complete(1)
                    && [cb, cr].iter().all(|c| {
                        c.is_complete(1) && c.width as usize >= cw && c.height as usize >= ch
                    })
            }
            Planes::Gray(p) => p.is_complete(1),
            Planes::Packed {
                plane,
                bytes_per_pixel,
                rgb,
            } => {
                *bytes_per_pixel >= 1
                    && rgb.iter().all(|&o| o < *bytes_per_pixel)
                    && plane.is_complete(*bytes_per_pixel)
            }
        }
    }
}

/// The chroma part of one colour channel: value = Y'e + kb (Cb - 128) +
/// kr (Cr - 128), with Y'e the luma expanded to 0-255 (see [`luma16`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coefficients {
    kb: f64,
    kr: f64,
}

/// The coefficients of `channel` for `matrix` and range, derived from the
/// matrix's luma weights: R' = Y' + 2 (1 - Kr) Cr, B' = Y' + 2 (1 - Kb) Cb,
/// G' = (Y' - Kr R' - Kb B') / Kg; studio range scales chroma by 255/224.
fn coefficients(channel: ImageChannel, matrix: Matrix, limited: bool) -> Coefficients {
    let (kr, kb) = matrix.weights();
    let kg = 1.0 - kr - kb;
    let cs = if limited { 255.0 / 224.0 } else { 1.0 };
    let (b, r) = match channel {
        ImageChannel::Gray => (0.0, 0.0),
        ImageChannel::Red => (0.0, 2.0 * (1.0 - kr)),
        ImageChannel::Blue => (2.0 * (1.0 - kb), 0.0),
        ImageChannel::Green => (-2.0 * kb * (1.0 - kb) / kg, -2.0 * kr * (1.0 - kr) / kg),
    };
    Coefficients {
        kb: b * cs,
        kr: r * cs,
    }
}

/// Fractional bits of the 16-bit fixed-point values below.
const FRAC: u32 = 4;

/// Luma expanded to 0-255, in 1/16 levels: studio range (Y' - 16) x 298 /
/// 256 (= 255/219 to 3e-4), Y' below 16 or above 235 clamped; full range
/// Y' itself.
#[inline]
fn luma16(y: u8, limited: bool) -> i16 {
    if limited {
        ((y.saturating_sub(16).min(219) as u16 * 298) >> (8 - FRAC)) as i16
    } else {
        (y as i16) << FRAC
    }
}

/// A 1/16-level value to 0-255, rounded and clamped.
#[inline]
fn from16(v: i16) -> u8 {
    ((v.saturating_add(1 << (FRAC - 1))) >> FRAC).clamp(0, 255) as u8
}

/// Studio-range luma 16-235 to 0-255, appended to `dst`.
#[inline(always)]
fn expand_luma(src: &[u8], dst: &mut Vec<u8>) {
    dst.extend(src.iter().map(|&s| from16(luma16(s, true))));
}

/// One row of a colour channel, appended to `out`: the luma row plus the
/// chroma term of each pixel (in 1/16 levels, already spread over the
/// pixels it covers). Written as one map over the zipped rows (no index,
/// no bounds check) and split on the range outside it, so that the
/// compiler makes it a vector loop (16 pixels a step with SSE2).
#[inline(always)]
fn colour_row(y: &[u8], chroma16: &[i16], limited: bool, out: &mut Vec<u8>) {
    let px = y.iter().zip(chroma16);
    if limited {
        out.extend(px.map(|(&y, &c)| from16(luma16(y, true).saturating_add(c))));
    } else {
        out.extend(px.map(|(&y, &c)| from16(luma16(y, false).saturating_add(c))));
    }
}

/// The chroma terms k (v - 128) of one colour channel, per chroma value,
/// each as the pair of pixels one chroma sample covers in 4:2:x: one
/// look-up and one 4-byte store per chroma sample. A term whose
/// coefficient is 0 (red has no Cb term, blue no Cr term) is left out.
struct ChromaTables {
    cb: Option<[[i16; 2]; 256]>,
    cr: Option<[[i16; 2]; 256]>,
}

impl ChromaTables {
    fn new(k: Coefficients) -> Self {
        let pairs = |k: f64| {
            let t = chroma_table(k);
            (k != 0.0).then(|| t.map(|v| [v, v]))
        };
        ChromaTables {
            cb: pairs(k.kb),
            cr: pairs(k.kr),
        }
    }

    /// The term of chroma sample (cb, cr).
    #[inline]
    fn term(&self, cb: u8, cr: u8) -> i16 {
        self.cb.map_or(0, |t| t[cb as usize][0]) + self.cr.map_or(0, |t| t[cr as usize][0])
    }
}

/// The chroma terms of one chroma row, spread over the `width` pixels they
/// cover (`sx`: subsampling shift in x), as pairs of pixels (the last
/// pair's second pixel is past the row when `width` is odd).
#[inline(always)]
fn chroma_row(cb: &[u8], cr: &[u8], sx: u8, t: &ChromaTables, width: usize, out: &mut [[i16; 2]]) {
    if sx != 1 {
        for (x, o) in out.as_flattened_mut().iter_mut().enumerate().take(width) {
            *o = t.term(cb[x >> sx], cr[x >> sx]);
        }
        return;
    }
    // 4:2:x: pair i is the two pixels of chroma sample i
    match (&t.cb, &t.cr) {
        (None, Some(tr)) => {
            for (o, &v) in out.iter_mut().zip(cr) {
                *o = tr[v as usize];
            }
        }
        (Some(tb), None) => {
            for (o, &v) in out.iter_mut().zip(cb) {
                *o = tb[v as usize];
            }
        }
        (Some(tb), Some(tr)) => {
            for ((o, &b), &r) in out.iter_mut().zip(cb).zip(cr) {
                let (b, r) = (tb[b as usize], tr[r as usize]);
                *o = [b[0] + r[0], b[1] + r[1]];
            }
        }
        (None, None) => out.fill([0, 0]),
    }
}

/// A 256-entry table of k (v - 128) in 1/16 levels.
fn chroma_table(k: f64) -> [i16; 256] {
    let mut t = [0i16; 256];
    for (v, e) in t.iter_mut().enumerate() {
        *e = (k * (v as f64 - 128.0) * f64::from(1u16 << FRAC)).round() as i16;
    }
    t
}

/// BT.601 luma with integer weights 77/150/29 that sum to 256, so that a
/// grey pixel stays exactly itself, or one channel of an RGB pixel.
#[inline]
pub fn rgb_channel(r: u8, g: u8, b: u8, ch: ImageChannel) -> u8 {
    match ch {
        ImageChannel::Gray => ((77 * r as u32 + 150 * g as u32 + 29 * b as u32 + 128) >> 8) as u8,
        ImageChannel::Red => r,
        ImageChannel::Green => g,
        ImageChannel::Blue => b,
    }
}

/// The requested channel of a decoded frame, as one 8-bit image the size
/// of the picture. The planes must be consistent ([`Planes::is_consistent`]);
/// the decoders check that before calling.
///
/// On an x86-64 processor with AVX2 the same code is compiled for it and
/// chosen at run time (32 pixels a vector step instead of 16); the result
/// is the same to the bit ([`to_channel_portable`] is the baseline build).
pub fn to_channel(planes: &Planes, channel: ImageChannel) -> GrayImage {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked on the line above.
        return unsafe { to_channel_avx2(planes, channel) };
    }
    to_channel_portable(planes, channel)
}

/// [`to_channel`] compiled for AVX2.
///
/// # Safety
/// The processor must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn to_channel_avx2(planes: &Planes, channel: ImageChannel) -> GrayImage {
    channel_image(planes, channel)
}

/// [`to_channel`] for the baseline instruction set (SSE2 on x86-64).
pub fn to_channel_portable(planes: &Planes, channel: ImageChannel) -> GrayImage {
    channel_image(planes, channel)
}

/// The body of [`to_channel`], inlined into each instruction set's build.
#[inline(always)]
fn channel_image(planes: &Planes, channel: ImageChannel) -> GrayImage {
    let (w, h) = planes.dimensions();
    let (wu, hu) = (w as usize, h as usize);
    // every row is appended to it (no zeroing first)
    let mut out: Vec<u8> = Vec::with_capacity(wu * hu);
    if wu == 0 {
        return GrayImage::new(w, h);
    }
    match *planes {
        Planes::Gray(p) => {
            for y in 0..hu {
                out.extend_from_slice(p.row(y));
            }
        }
        Planes::Yuv { y, limited, .. } if channel == ImageChannel::Gray => {
            for row in 0..hu {
                if limited {
                    expand_luma(y.row(row), &mut out);
                } else {
                    out.extend_from_slice(y.row(row));
                }
            }
        }
        Planes::Yuv {
            y,
            cb,
            cr,
            chroma_shift: (sx, sy),
            limited,
            matrix,
        } => {
            let t = ChromaTables::new(coefficients(channel, matrix, limited));
            let mut c16 = vec![[0i16; 2]; wu.div_ceil(2)];
            let mut c_row = usize::MAX;
            for row in 0..hu {
                let c = row >> sy;
                if c != c_row {
                    chroma_row(cb.row(c), cr.row(c), sx, &t, wu, &mut c16);
                    c_row = c;
                }
                colour_row(y.row(row), &c16.as_flattened()[..wu], limited, &mut out);
            }
        }
        Planes::Packed {
            plane,
            bytes_per_pixel,
            rgb: [r, g, b],
        } => {
            for row in 0..hu {
                let src = &plane.data[row * plane.stride..][..wu * bytes_per_pixel];
                out.extend(
                    src.chunks_exact(bytes_per_pixel)
                        .map(|p| rgb_channel(p[r], p[g], p[b], channel)),
                );
            }
        }
    }
    debug_assert_eq!(out.len(), wu * hu);
    GrayImage::from_raw(w, h, out).unwrap_or_else(|| GrayImage::new(w, h))
}

/// The level of a neutral (grey, white or black) pixel in a colour image.
pub const HUE_IMAGE_OFFSET: f64 = 32.0;

/// The detector's automatic threshold on a colour image: this chroma
/// (grey levels towards the hue) above [`HUE_IMAGE_OFFSET`].
pub const HUE_THRESHOLD_CHROMA: f64 = 40.0;

/// Weights of R', G', B' in the hue image's two parts: `along` (the chroma
/// towards the hue) and `across` (the chroma perpendicular to it); each
/// set sums to zero, so a neutral pixel gives 0 in both.
fn hue_weights(h: Hue) -> ([f64; 3], [f64; 3]) {
    let (s, c) = h.hue_deg.to_radians().sin_cos();
    let r3 = 0.75f64.sqrt();
    (
        [c, -0.5 * c + r3 * s, -0.5 * c - r3 * s],
        [-s, 0.5 * s + r3 * c, 0.5 * s - r3 * c],
    )
}

/// Chroma across the hue (grey levels) not yet penalised: the sensor
/// noise's, so that a pixel of the target's own hue is not made noisier by
/// the penalty (a rectified noise) while another hue, of any real chroma,
/// still is.
pub const HUE_ACROSS_DEAD_ZONE: f64 = 10.0;

/// One colour-image value from its two chroma parts: along - (|across| -
/// [`HUE_ACROSS_DEAD_ZONE`]) / tan(tolerance), offset and clamped to
/// 0-255, so that a hue beyond the tolerance falls below the neutral level.
#[inline]
fn hue_value(along: f64, across: f64, k: f64) -> u8 {
    (HUE_IMAGE_OFFSET + along - k * (across.abs() - HUE_ACROSS_DEAD_ZONE).max(0.0))
        .round()
        .clamp(0.0, 255.0) as u8
}

/// The colour image of `hue` of a decoded frame (see the module
/// documentation), the size of the picture. The planes must be consistent.
pub fn to_hue(planes: &Planes, hue: Hue) -> GrayImage {
    let (w, h) = planes.dimensions();
    let (wu, hu) = (w as usize, h as usize);
    let (along, across) = hue_weights(hue);
    let k = 1.0 / hue.tolerance_deg.to_radians().tan();
    let dot = |w: &[f64; 3], v: [f64; 3]| w[0] * v[0] + w[1] * v[1] + w[2] * v[2];
    let mut out = vec![0u8; wu * hu];
    match *planes {
        Planes::Gray(_) => out.fill(hue_value(0.0, 0.0, k)),
        Planes::Packed {
            plane,
            bytes_per_pixel,
            rgb: [r, g, b],
        } => {
            for (row, o) in out.chunks_exact_mut(wu.max(1)).enumerate() {
                let src = &plane.data[row * plane.stride..][..wu * bytes_per_pixel];
                for (o, p) in o.iter_mut().zip(src.chunks_exact(bytes_per_pixel)) {
                    let v = [p[r], p[g], p[b]].map(f64::from);
                    *o = hue_value(dot(&along, v), dot(&across, v), k);
                }
            }
        }
        Planes::Yuv {
            cb,
            cr,
            chroma_shift: (sx, sy),
            limited,
            matrix,
            ..
        } => {
            // each channel is Y'e + kb (Cb - 128) + kr (Cr - 128); the
            // weights sum to zero, so Y'e cancels
            let ch = [ImageChannel::Red, ImageChannel::Green, ImageChannel::Blue]
                .map(|c| coefficients(c, matrix, limited));
            let kb = ch.map(|c| c.kb);
            let kr = ch.map(|c| c.kr);
            let (ab, ar) = (dot(&along, kb), dot(&along, kr));
            let (xb, xr) = (dot(&across, kb), dot(&across, kr));
            for (row, o) in out.chunks_exact_mut(wu.max(1)).enumerate() {
                let (cbr, crr) = (cb.row(row >> sy), cr.row(row >> sy));
                for (x, o) in o.iter_mut().enumerate() {
                    let (u, v) = (
                        f64::from(cbr[x >> sx]) - 128.0,
                        f64::from(crr[x >> sx]) - 128.0,
                    );
                    *o = hue_value(ab * u + ar * v, xb * u + xr * v, k);
                }
            }
        }
    }
    GrayImage::from_raw(w, h, out).unwrap_or_else(|| GrayImage::new(w, h))
}

/// What the detector reads of a frame ([`frame_images`]).
#[derive(Debug, Clone)]
pub struct FrameImages {
    /// The image: the channel, or with colour targets the colour image
    /// (with per-target colours the brightest of their colour images).
    pub image: GrayImage,
    /// With per-target colours, each colour's image in the order given;
    /// else empty.
    pub colors: Vec<GrayImage>,
    /// With colour targets, the frame's grey image (the channel), where a
    /// target found in a colour image is measured when it stands out more
    /// there ([`crate::detect::Detector::analyse_frame`]); else None.
    pub grey: Option<GrayImage>,
}

/// What the detector reads of a frame: the image (the channel, or with
/// colour targets the colour image; with per-target colours the brightest
/// of their colour images), with per-target colours each colour's image in
/// the order given, and with colour targets the channel's grey image.
pub fn frame_images(
    planes: &Planes,
    channel: ImageChannel,
    colors: Option<&TargetColors>,
) -> FrameImages {
    match colors {
        None => FrameImages {
            image: to_channel(planes, channel),
            colors: Vec::new(),
            grey: None,
        },
        Some(TargetColors::All(h)) => FrameImages {
            image: to_hue(planes, *h),
            colors: Vec::new(),
            grey: Some(to_channel(planes, channel)),
        },
        Some(TargetColors::PerTarget(hues)) => {
            let images: Vec<GrayImage> = hues.iter().map(|h| to_hue(planes, *h)).collect();
            let (w, h) = planes.dimensions();
            let mut max = GrayImage::new(w, h);
            for img in &images {
                for (m, v) in max.iter_mut().zip(img.iter()) {
                    *m = (*m).max(*v);
                }
            }
            FrameImages {
                image: max,
                colors: images,
                grey: Some(to_channel(planes, channel)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(data: &[u8], w: u32, h: u32) -> Plane<'_> {
        Plane {
            data,
            stride: w as usize,
            width: w,
            height: h,
        }
    }

    /// The float reference: R'G'B' from Y'CbCr by the matrix's definition.
    fn reference(y: u8, cb: u8, cr: u8, m: Matrix, limited: bool) -> [f64; 3] {
        let (kr, kb) = m.weights();
        let (yy, b, r) = if limited {
            (
                (y as f64 - 16.0) / 219.0,
                (cb as f64 - 128.0) / 224.0,
                (cr as f64 - 128.0) / 224.0,
            )
        } else {
            (
                y as f64 / 255.0,
                (cb as f64 - 128.0) / 255.0,
                (cr as f64 - 128.0) / 255.0,
            )
        };
        // invert Y = kr R + kg G + kb B, Cb = (B - Y) / (2 (1 - kb)), Cr = (R - Y) / (2 (1 - kr))
        let rr = yy + 2.0 * (1.0 - kr) * r;
        let bb = yy + 2.0 * (1.0 - kb) * b;
        let gg = (yy - kr * rr - kb * bb) / (1.0 - kr - kb);
        [rr, gg, bb].map(|v| (v * 255.0).clamp(0.0, 255.0))
    }

    /// The naive per-pixel reference of [`to_channel`]: each pixel on its
    /// own, its chroma sample looked up in the 256-entry tables.
    fn naive_channel(planes: &Planes, channel: ImageChannel) -> Vec<u8> {
        let (w, h) = planes.dimensions();
        let mut out = Vec::new();
        for row in 0..h as usize {
            for x in 0..w as usize {
                out.push(match *planes {
                    Planes::Gray(p) => p.data[row * p.stride + x],
                    Planes::Packed {
                        plane,
                        bytes_per_pixel,
                        rgb,
                    } => {
                        let px = &plane.data[row * plane.stride + x * bytes_per_pixel..];
                        rgb_channel(px[rgb[0]], px[rgb[1]], px[rgb[2]], channel)
                    }
                    Planes::Yuv {
                        y,
                        cb,
                        cr,
                        chroma_shift: (sx, sy),
                        limited,
                        matrix,
                    } => {
                        let yv = y.data[row * y.stride + x];
                        if channel == ImageChannel::Gray {
                            if limited {
                                from16(luma16(yv, true))
                            } else {
                                yv
                            }
                        } else {
                            let k = coefficients(channel, matrix, limited);
                            let (tb, tr) = (chroma_table(k.kb), chroma_table(k.kr));
                            let at = |p: &Plane| p.data[(row >> sy) * p.stride + (x >> sx)];
                            let c = tb[at(&cb) as usize] + tr[at(&cr) as usize];
                            from16(luma16(yv, limited).saturating_add(c))
                        }
                    }
                });
            }
        }
        out
    }

    /// A frame's planes: sizes, strides (with padding), chroma
    /// subsampling, range, matrix and samples all drawn at random.
    #[derive(Debug, Clone)]
    struct RandomFrame {
        w: u32,
        h: u32,
        pad: usize,
        shift: (u8, u8),
        limited: bool,
        matrix: Matrix,
        y: Vec<u8>,
        cb: Vec<u8>,
        cr: Vec<u8>,
    }

    impl RandomFrame {
        fn chroma_size(&self) -> (u32, u32) {
            (
                self.w.div_ceil(1 << self.shift.0),
                self.h.div_ceil(1 << self.shift.1),
            )
        }

        fn planes(&self) -> Planes<'_> {
            let (cw, ch) = self.chroma_size();
            Planes::Yuv {
                y: Plane {
                    data: &self.y,
                    stride: self.w as usize + self.pad,
                    width: self.w,
                    height: self.h,
                },
                cb: Plane {
                    data: &self.cb,
                    stride: cw as usize + self.pad,
                    width: cw,
                    height: ch,
                },
                cr: Plane {
                    data: &self.cr,
                    stride: cw as usize + self.pad,
                    width: cw,
                    height: ch,
                },
                chroma_shift: self.shift,
                limited: self.limited,
                matrix: self.matrix,
            }
        }
    }

    fn random_frame() -> impl proptest::strategy::Strategy<Value = RandomFrame> {
        use proptest::prelude::*;
        (
            1u32..80,
            1u32..7,
            0usize..5,
            prop::sample::select(vec![(0u8, 0u8), (1, 0), (1, 1), (2, 0)]),
            any::<bool>(),
            prop::sample::select(vec![Matrix::Bt601, Matrix::Bt709, Matrix::Bt2020]),
            any::<u64>(),
        )
            .prop_map(|(w, h, pad, shift, limited, matrix, seed)| {
                let mut f = RandomFrame {
                    w,
                    h,
                    pad,
                    shift,
                    limited,
                    matrix,
                    y: Vec::new(),
                    cb: Vec::new(),
                    cr: Vec::new(),
                };
                let (cw, ch) = f.chroma_size();
                let mut state = seed | 1;
                // samples over the whole range, the clamps included
                let mut sample = || {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 24) as u8
                };
                f.y = (0..(w as usize + pad) * h as usize)
                    .map(|_| sample())
                    .collect();
                f.cb = (0..(cw as usize + pad) * ch as usize)
                    .map(|_| sample())
                    .collect();
                f.cr = (0..(cw as usize + pad) * ch as usize)
                    .map(|_| sample())
                    .collect();
                f
            })
    }

    proptest::proptest! {
        #[test]
        fn every_channel_is_the_naive_per_pixel_conversion_bit_for_bit(f in random_frame()) {
            let planes = f.planes();
            proptest::prop_assert!(planes.is_consistent());
            for ch in [ImageChannel::Gray, ImageChannel::Red, ImageChannel::Green, ImageChannel::Blue] {
                let naive = naive_channel(&planes, ch);
                let got = to_channel(&planes, ch).into_raw();
                proptest::prop_assert_eq!(&got, &naive, "{:?} {:?}", ch, f);
                // the baseline build, whichever build to_channel chose
                let portable = to_channel_portable(&planes, ch).into_raw();
                proptest::prop_assert_eq!(&portable, &naive, "{:?} {:?}", ch, f);
            }
            // the same samples as one grey plane and as packed RGB
            let gray = Planes::Gray(Plane { data: &f.y, stride: f.w as usize + f.pad, width: f.w, height: f.h });
            proptest::prop_assert_eq!(to_channel(&gray, ImageChannel::Red).into_raw(), naive_channel(&gray, ImageChannel::Red));
            let w3 = f.w / 3;
            if w3 > 0 {
                let packed = Planes::Packed {
                    plane: Plane { data: &f.y, stride: f.w as usize + f.pad, width: w3, height: f.h },
                    bytes_per_pixel: 3,
                    rgb: [2, 1, 0],
                };
                for ch in [ImageChannel::Gray, ImageChannel::Green] {
                    proptest::prop_assert_eq!(to_channel(&packed, ch).into_raw(), naive_channel(&packed, ch));
                }
            }
        }
    }

    #[test]
    fn colour_channels_match_the_matrix_definition_to_0_7_level() {
        for m in [Matrix::Bt601, Matrix::Bt709, Matrix::Bt2020] {
            for limited in [true, false] {
                for (y, cb, cr) in [
                    (16, 128, 128),
                    (235, 128, 128),
                    (81, 90, 240),
                    (145, 54, 34),
                    (41, 240, 110),
                    (126, 200, 30),
                ] {
                    let (yd, bd, rd) = ([y], [cb], [cr]);
                    let planes = Planes::Yuv {
                        y: plane(&yd, 1, 1),
                        cb: plane(&bd, 1, 1),
                        cr: plane(&rd, 1, 1),
                        chroma_shift: (0, 0),
                        limited,
                        matrix: m,
                    };
                    let want = reference(y, cb, cr, m, limited);
                    for (i, ch) in [ImageChannel::Red, ImageChannel::Green, ImageChannel::Blue]
                        .into_iter()
                        .enumerate()
                    {
                        let got = to_channel(&planes, ch).into_raw()[0] as f64;
                        // rounding (0.5), the 1/16-level fixed point and
                        // 298/256 for 255/219: at most 0.67
                        assert!(
                            (got - want[i]).abs() <= 0.7,
                            "{m:?} limited {limited} ({y},{cb},{cr}) {ch:?}: {got} vs {}",
                            want[i]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn grey_is_the_luma_plane_expanded_from_studio_range() {
        let yd: Vec<u8> = (0..=255).collect();
        let chroma = vec![128u8; 128];
        let planes = |limited| Planes::Yuv {
            y: plane(&yd, 256, 1),
            cb: plane(&chroma, 128, 1),
            cr: plane(&chroma, 128, 1),
            chroma_shift: (1, 1),
            limited,
            matrix: Matrix::Bt709,
        };
        let full = to_channel(&planes(false), ImageChannel::Gray).into_raw();
        assert_eq!(full, yd);
        let studio = to_channel(&planes(true), ImageChannel::Gray).into_raw();
        for (y, &g) in studio.iter().enumerate() {
            let want = ((y as f64 - 16.0) * 255.0 / 219.0).clamp(0.0, 255.0);
            assert!((g as f64 - want).abs() <= 0.7, "Y' {y}: {g} vs {want}");
        }
        // no colour: every channel is the grey image
        for ch in [ImageChannel::Red, ImageChannel::Green, ImageChannel::Blue] {
            assert_eq!(to_channel(&planes(true), ch).into_raw(), studio, "{ch:?}");
        }
    }

    #[test]
    fn subsampled_chroma_is_taken_per_2x2_block_and_strides_are_honoured() {
        // 4x2 luma with a stride of 6, 2x1 chroma: the left block red, the right blue
        const YD: [u8; 12] = [100, 100, 100, 100, 0, 0, 100, 100, 100, 100, 0, 0];
        let yuv = |y: &'static [u8]| Planes::Yuv {
            y: Plane {
                data: y,
                stride: 6,
                width: 4,
                height: 2,
            },
            cb: plane(&[128, 240], 2, 1),
            cr: plane(&[240, 128], 2, 1),
            chroma_shift: (1, 1),
            limited: false,
            matrix: Matrix::Bt601,
        };
        let planes = yuv(&YD);
        assert!(planes.is_consistent());
        let red = to_channel(&planes, ImageChannel::Red).into_raw();
        let blue = to_channel(&planes, ImageChannel::Blue).into_raw();
        for row in 0..2 {
            assert_eq!(&red[row * 4..row * 4 + 4], &[255, 255, 100, 100]);
            assert_eq!(&blue[row * 4..row * 4 + 4], &[100, 100, 255, 255]);
        }
        // short planes are refused before conversion
        let short = yuv(&YD[..9]);
        assert!(!short.is_consistent());
    }

    #[test]
    fn packed_rgb_and_bgr_give_the_same_channels() {
        let rgb = [10u8, 20, 30, 200, 100, 50];
        let bgr = [30u8, 20, 10, 50, 100, 200];
        for ch in [
            ImageChannel::Gray,
            ImageChannel::Red,
            ImageChannel::Green,
            ImageChannel::Blue,
        ] {
            let a = to_channel(
                &Planes::Packed {
                    plane: Plane {
                        data: &rgb,
                        stride: 6,
                        width: 2,
                        height: 1,
                    },
                    bytes_per_pixel: 3,
                    rgb: [0, 1, 2],
                },
                ch,
            );
            let b = to_channel(
                &Planes::Packed {
                    plane: Plane {
                        data: &bgr,
                        stride: 6,
                        width: 2,
                        height: 1,
                    },
                    bytes_per_pixel: 3,
                    rgb: [2, 1, 0],
                },
                ch,
            );
            assert_eq!(a, b, "{ch:?}");
        }
    }

    #[test]
    fn colour_images_from_rgb_and_from_ycbcr_agree_and_select_the_hue() {
        use crate::rig::Hue;
        let px: [[u8; 3]; 6] = [
            [215, 40, 35],
            [40, 190, 60],
            [40, 70, 220],
            [128, 128, 128],
            [250, 250, 250],
            [230, 140, 30],
        ];
        let rgb: Vec<u8> = px.iter().flatten().copied().collect();
        let packed = Planes::Packed {
            plane: plane(&rgb, 6, 1),
            bytes_per_pixel: 3,
            rgb: [0, 1, 2],
        };
        // full-range BT.601 Y'CbCr of the same pixels, 4:4:4
        let (kr, kb) = Matrix::Bt601.weights();
        let ycc = |p: &[u8; 3]| {
            let [r, g, b] = p.map(f64::from);
            let y = kr * r + (1.0 - kr - kb) * g + kb * b;
            let q = |v: f64| v.round().clamp(0.0, 255.0) as u8;
            [
                q(y),
                q(128.0 + (b - y) / (2.0 * (1.0 - kb))),
                q(128.0 + (r - y) / (2.0 * (1.0 - kr))),
            ]
        };
        let c: Vec<[u8; 3]> = px.iter().map(ycc).collect();
        let (yd, bd, rd): (Vec<u8>, Vec<u8>, Vec<u8>) = (
            c.iter().map(|v| v[0]).collect(),
            c.iter().map(|v| v[1]).collect(),
            c.iter().map(|v| v[2]).collect(),
        );
        let yuv = Planes::Yuv {
            y: plane(&yd, 6, 1),
            cb: plane(&bd, 6, 1),
            cr: plane(&rd, 6, 1),
            chroma_shift: (0, 0),
            limited: false,
            matrix: Matrix::Bt601,
        };
        for hue_deg in [0.0, 120.0, 240.0, 30.0] {
            let h = Hue {
                hue_deg,
                tolerance_deg: 30.0,
            };
            let a = to_hue(&packed, h).into_raw();
            let b = to_hue(&yuv, h).into_raw();
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                // the chroma planes' rounding: at most a few levels
                assert!(x.abs_diff(*y) <= 4, "hue {hue_deg} pixel {i}: {x} vs {y}");
            }
            // grey and white sit at the neutral level
            for i in [3, 4] {
                assert!(
                    a[i].abs_diff(HUE_IMAGE_OFFSET as u8) <= 1,
                    "{hue_deg}: {a:?}"
                );
            }
        }
        let red = to_hue(
            &packed,
            Hue {
                hue_deg: 0.0,
                tolerance_deg: 30.0,
            },
        )
        .into_raw();
        // the red disk far above the threshold, green and blue below neutral
        assert!(
            red[0] as f64 > HUE_IMAGE_OFFSET + 3.0 * HUE_THRESHOLD_CHROMA,
            "{red:?}"
        );
        assert!(
            red[1] < HUE_IMAGE_OFFSET as u8 && red[2] < HUE_IMAGE_OFFSET as u8,
            "{red:?}"
        );
        // orange (30 deg) is red's neighbour, not red
        assert!(
            (red[5] as f64) < HUE_IMAGE_OFFSET + HUE_THRESHOLD_CHROMA,
            "{red:?}"
        );
        // per-target colours: one image each, the frame image their brightest
        let hues = vec![
            Hue {
                hue_deg: 0.0,
                tolerance_deg: 30.0,
            },
            Hue {
                hue_deg: 120.0,
                tolerance_deg: 30.0,
            },
        ];
        let FrameImages {
            image: img,
            colors: each,
            grey,
        } = frame_images(
            &packed,
            ImageChannel::Gray,
            Some(&TargetColors::PerTarget(hues)),
        );
        // and the grey image, where the centres are measured
        assert_eq!(
            grey.map(|g| g.into_raw()),
            Some(to_channel(&packed, ImageChannel::Gray).into_raw())
        );
        assert_eq!(each.len(), 2);
        assert_eq!(each[0].as_raw(), &red);
        for (i, m) in img.as_raw().iter().enumerate() {
            assert_eq!(*m, each[0].as_raw()[i].max(each[1].as_raw()[i]));
        }
    }
}
