//! The twin's coloured targets: RGB frames of the same scenario, each
//! target disk in its own colour over neutral links and background.
//!
//! [`write_colour_frames`] renders every recorded frame of
//! [`super::scenario::build`]'s scenario (the poses, and so the truth, of
//! [`super::generate`] with the same rig and spec) as an RGB PNG over the
//! grey frame of the same number: per channel, the background and the
//! links in their grey, each disk in its colour's level, with exact area
//! coverage, the optics blur (`spec.blur_px`) and sensor noise
//! (`spec.noise_grey`, independent per channel), quantised to 8 bits. A
//! square camera only; a sharp exposure (no motion blur), no distractors
//! or occluders.

use super::render::disk_coverage;
use super::scenario;
use super::{SynthError, SynthSpec};
use crate::error::{Error, Result};
use crate::files::atomic::write_atomic;
use crate::rig::Rig;
use image::RgbImage;
use std::path::Path;

/// The greys of a colour scene (0-255).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourScene {
    pub background_grey: f32,
    pub link_grey: f32,
    /// Link width as a fraction of the disk diameter.
    pub link_width_frac: f64,
}

impl Default for ColourScene {
    /// Light links over a near-black background (the lab).
    fn default() -> Self {
        ColourScene {
            background_grey: 25.0,
            link_grey: 215.0,
            link_width_frac: 0.6,
        }
    }
}

/// The twin's RGB for each of `[targets]`'s named colours
/// ([`crate::rig::NAMED_COLORS`]): saturated, each within 10 degrees of
/// its name's hue, chroma 139-178.
pub(crate) const NAMED_RGB: [(&str, [u8; 3]); 8] = [
    ("red", [215, 40, 35]),
    ("orange", [230, 130, 30]),
    ("yellow", [215, 205, 40]),
    ("green", [40, 190, 60]),
    ("cyan", [40, 190, 200]),
    ("blue", [40, 70, 220]),
    ("purple", [140, 50, 210]),
    ("magenta", [210, 50, 200]),
];

/// The colour names [`parse_colour`] knows, comma-separated.
pub(crate) fn colour_names() -> String {
    NAMED_RGB.map(|(n, _)| n).join(", ")
}

/// A colour to render: a name of [`NAMED_RGB`] or `#rrggbb`.
pub fn parse_colour(text: &str) -> Result<[u8; 3]> {
    let t = text.trim().to_ascii_lowercase();
    if let Some((_, rgb)) = NAMED_RGB.iter().find(|(n, _)| *n == t) {
        return Ok(*rgb);
    }
    let hex = t.strip_prefix('#').filter(|h| h.len() == 6);
    let byte = |h: &str, i: usize| u8::from_str_radix(&h[2 * i..2 * i + 2], 16).ok();
    match hex.and_then(|h| Some([byte(h, 0)?, byte(h, 1)?, byte(h, 2)?])) {
        Some(rgb) => Ok(rgb),
        None => Err(SynthError::UnknownColour {
            text: text.to_string(),
        }
        .into()),
    }
}

/// Write the RGB frames of `rig` + `spec` into `out_dir`'s frames
/// directory, target i (base first) in `colours[i]`; returns how many.
pub fn write_colour_frames(
    rig: &Rig,
    spec: &SynthSpec,
    colours: &[[u8; 3]],
    scene: ColourScene,
    out_dir: &Path,
) -> Result<usize> {
    let sc = scenario::build(rig, spec)?;
    if sc.projection.is_some() {
        return Err(SynthError::ColourNeedsSquareCamera.into());
    }
    let dir = out_dir.join(crate::files::names::FRAMES_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut written = 0;
    for (k, pose) in sc.targets_px.iter().enumerate() {
        let frame = k as u64;
        if sc.dropped.contains(&frame) {
            continue;
        }
        if pose.len() != colours.len() {
            return Err(SynthError::ColourCount {
                colours: colours.len(),
                targets: pose.len(),
            }
            .into());
        }
        let seed = spec.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ frame;
        let img = render_rgb(spec, sc.disk_radius_px, pose, colours, scene, seed);
        let mut bytes = Vec::new();
        img.write_with_encoder(image::codecs::png::PngEncoder::new(&mut bytes))
            .map_err(|e| SynthError::PngEncoding(e.to_string()))?;
        write_atomic(&super::frame_path(out_dir, frame, "png"), &bytes)?;
        written += 1;
    }
    Ok(written)
}

/// One RGB frame of `pose` (target centres, px).
pub(crate) fn render_rgb(
    spec: &SynthSpec,
    radius_px: f64,
    pose: &[[f64; 2]],
    colours: &[[u8; 3]],
    scene: ColourScene,
    seed: u64,
) -> RgbImage {
    let (w, h) = (spec.width_px as usize, spec.height_px as usize);
    let kernel = gaussian(spec.blur_px);
    let mut out = RgbImage::new(spec.width_px, spec.height_px);
    for c in 0..3 {
        let mut v = vec![scene.background_grey; w * h];
        let half_w = scene.link_width_frac * radius_px;
        for seg in pose.windows(2) {
            paint_bar(&mut v, w, h, seg[0], seg[1], half_w, scene.link_grey);
        }
        for (p, col) in pose.iter().zip(colours) {
            paint_disk(&mut v, w, h, *p, radius_px, f32::from(col[c]));
        }
        let v = blur(&v, w, h, &kernel);
        let q = super::render::quantise(
            &v,
            spec.width_px,
            spec.height_px,
            spec.noise_grey,
            seed.wrapping_mul(3).wrapping_add(c as u64),
        );
        for (px, q) in out.pixels_mut().zip(q.iter()) {
            px.0[c] = *q;
        }
    }
    out
}

fn paint_disk(v: &mut [f32], w: usize, h: usize, c: [f64; 2], r: f64, grey: f32) {
    let x0 = (c[0] - r - 1.0).floor().max(0.0) as usize;
    let x1 = ((c[0] + r + 2.0).ceil().max(0.0) as usize).min(w);
    let y0 = (c[1] - r - 1.0).floor().max(0.0) as usize;
    let y1 = ((c[1] + r + 2.0).ceil().max(0.0) as usize).min(h);
    for y in y0..y1 {
        for x in x0..x1 {
            let cov = disk_coverage(x as f64, y as f64, c, r) as f32;
            let p = &mut v[y * w + x];
            *p += (grey - *p) * cov;
        }
    }
}

/// A bar from `a` to `b` of half-width `half_w`, a one-pixel edge ramp.
fn paint_bar(v: &mut [f32], w: usize, h: usize, a: [f64; 2], b: [f64; 2], half_w: f64, grey: f32) {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len = d[0].hypot(d[1]);
    if len.is_nan() || len <= 1e-9 {
        return;
    }
    let u = [d[0] / len, d[1] / len];
    let m = half_w + 1.0;
    let x0 = (a[0].min(b[0]) - m).floor().max(0.0) as usize;
    let x1 = ((a[0].max(b[0]) + m).ceil().max(0.0) as usize).min(w);
    let y0 = (a[1].min(b[1]) - m).floor().max(0.0) as usize;
    let y1 = ((a[1].max(b[1]) + m).ceil().max(0.0) as usize).min(h);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = [x as f64 - a[0], y as f64 - a[1]];
            let along = p[0] * u[0] + p[1] * u[1];
            let across = (p[0] * u[1] - p[1] * u[0]).abs();
            let sd = (across - half_w).max(-along).max(along - len);
            let cov = (0.5 - sd).clamp(0.0, 1.0) as f32;
            let q = &mut v[y * w + x];
            *q += (grey - *q) * cov;
        }
    }
}

/// A normalised Gaussian of sigma `s` px (radius 3 sigma; [1] for none).
fn gaussian(s: f64) -> Vec<f32> {
    if s <= 0.0 {
        return vec![1.0];
    }
    let r = (3.0 * s).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * s * s)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter().map(|v| (v / sum) as f32).collect()
}

/// Separable blur, edges clamped.
fn blur(v: &[f32], w: usize, h: usize, k: &[f32]) -> Vec<f32> {
    if k.len() == 1 {
        return v.to_vec();
    }
    let r = (k.len() / 2) as i64;
    let clamp = |i: i64, n: usize| i.clamp(0, n as i64 - 1) as usize;
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = k
                .iter()
                .enumerate()
                .map(|(j, kv)| kv * v[y * w + clamp(x as i64 + j as i64 - r, w)])
                .sum();
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = k
                .iter()
                .enumerate()
                .map(|(j, kv)| kv * tmp[clamp(y as i64 + j as i64 - r, h) * w + x])
                .sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{Hue, NAMED_COLORS};

    #[test]
    fn named_colours_have_their_names_hues() {
        for ((n, rgb), (name, hue_deg)) in NAMED_RGB.iter().zip(NAMED_COLORS) {
            assert_eq!(*n, name);
            let (h, chroma) = Hue::of_rgb(*rgb);
            let named = Hue {
                hue_deg,
                tolerance_deg: 0.0,
            };
            let got = Hue {
                hue_deg: h,
                tolerance_deg: 0.0,
            };
            assert!(got.distance_deg(&named) < 10.0, "{name}: {h}");
            assert!(chroma > 130.0, "{name}: {chroma}");
        }
    }

    #[test]
    fn colours_parse_by_name_or_hex() {
        assert_eq!(parse_colour("Red").unwrap(), [215, 40, 35]);
        assert_eq!(parse_colour("#0a10ff").unwrap(), [10, 16, 255]);
        for bad in ["pink", "#12345", "#12345g", ""] {
            let e = parse_colour(bad).unwrap_err().to_string();
            assert!(e.contains("#rrggbb"), "{bad}: {e}");
        }
    }
}
