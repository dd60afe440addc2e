//! Another lab's scene class (issue 24 point 4), with exact truth.
//!
//! A two-link arm in random poses (the links at 35 to 145 degrees to each
//! other), grey disks (80-120) on the base pivot, the elbow and the tip,
//! each set inside a light link (190-225) that is a capsule 1.6 disk
//! diameters wide (a rim of 0.3 diameter all round, round ends around
//! the base and tip disks), over a near-black table (28); blur 1 px,
//! noise 2.5 grey levels, vignetting down to 0.65 of the centre's light
//! in the corners, and a block of 12 bright (235) glyph-sized rectangles
//! burned into the top-left corner (a text overlay). Optionally a dark
//! seam (the table's grey) where the links overlap at the elbow, from the
//! elbow's disk across its rim to the table.
//!
//! The colour variant ([`LabScene::rgb_frame`]): the same scene as an RGB
//! frame, the links, the table and the glyphs neutral, each disk in its
//! own colour ([`LabScene::disk_rgb`]; the issue's lab: a red-orange elbow,
//! a dark half-saturated green tip, [`hsv_rgb`]), noise independent per
//! channel.
//!
//! ```
//! use modecap::synth::lab::LabScene;
//! let scene = LabScene::new(320, 240, 20.0, 1);
//! let r = scene.renderer();
//! let (img, truth) = scene.frame(&r, 0);
//! assert_eq!(img.dimensions(), (320, 240));
//! assert_eq!(truth.len(), 3);
//! ```

use super::render::{quantise, Palette, RenderParams, Renderer};
use image::{GrayImage, RgbImage};
use rand::{Rng, SeedableRng};

/// The glyphs' grey.
pub(crate) const GLYPH_GREY: u8 = 235;

/// One scene of the class: its size, disk, greys, seam and seed.
#[derive(Debug, Clone, PartialEq)]
pub struct LabScene {
    pub(crate) width_px: u32,
    pub(crate) height_px: u32,
    pub diameter_px: f64,
    /// Each link's length (centre to centre), px.
    pub link_px: f64,
    pub disk_grey: f32,
    pub link_grey: f32,
    pub(crate) background_grey: f32,
    pub(crate) blur_px: f64,
    pub(crate) noise_grey: f64,
    /// Fraction of the light lost in the corners.
    pub(crate) vignetting: f64,
    /// Width of the elbow's seam, px (0 = none).
    pub seam_px: f64,
    /// Burn the glyph block into the top-left corner.
    pub(crate) glyphs: bool,
    pub(crate) seed: u64,
    /// The colour variant's disks (R, G, B, 0-255; base, elbow, tip) for
    /// [`LabScene::rgb_frame`]; `None`: each `disk_grey` in every channel.
    pub disk_rgb: Option<[[f32; 3]; 3]>,
}

/// The RGB (0-255) of a colour given as hue (deg), saturation and value
/// (0-1), the HSV of a colour picker.
pub fn hsv_rgb(hue_deg: f64, saturation: f64, value: f64) -> [f32; 3] {
    let h = hue_deg.rem_euclid(360.0) / 60.0;
    let c = value * saturation;
    let x = c * (1.0 - (h % 2.0 - 1.0).abs());
    let m = value - c;
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    [r, g, b].map(|v| (255.0 * (v + m)) as f32)
}

impl LabScene {
    /// The scene of issue 24 at a size and a disk diameter (links of about
    /// three frame heights in eight), disks 100 in links 205.
    pub fn new(width_px: u32, height_px: u32, diameter_px: f64, seed: u64) -> Self {
        LabScene {
            width_px,
            height_px,
            diameter_px,
            link_px: 0.36 * height_px.min(width_px) as f64,
            disk_grey: 100.0,
            link_grey: 205.0,
            background_grey: 28.0,
            blur_px: 1.0,
            noise_grey: 2.5,
            vignetting: 0.35,
            seam_px: 0.0,
            glyphs: true,
            seed,
            disk_rgb: None,
        }
    }

    /// The renderer of the scene's static part.
    pub fn renderer(&self) -> Renderer {
        self.renderer_with_disks(self.disk_grey)
    }

    /// The two renderers of [`LabScene::rgb_frame`]: the scene with its
    /// disks at grey 0 and at grey 100.
    pub fn rgb_renderers(&self) -> [Renderer; 2] {
        [
            self.renderer_with_disks(0.0),
            self.renderer_with_disks(100.0),
        ]
    }

    fn renderer_with_disks(&self, disk_grey: f32) -> Renderer {
        Renderer::new(RenderParams {
            width_px: self.width_px,
            height_px: self.height_px,
            disk_radius_px: 0.5 * self.diameter_px,
            palette: Palette {
                background_grey: self.background_grey,
                link_grey: self.link_grey,
                disk_grey,
                link_width_frac: 1.6,
                seam_px: self.seam_px,
            },
            draw_links: true,
            gradient: 0.0,
            gradient_angle_rad: 0.0,
            blur_px: self.blur_px,
            noise_grey: self.noise_grey,
            distractors: Vec::new(),
            vignetting: self.vignetting,
            clutter: Vec::new(),
        })
    }

    /// The glyph block: 2 rows of 6 rectangles (a third by half a disk
    /// diameter each, 3 px apart) from 8 px off the top-left corner.
    pub(crate) fn glyph_rects(&self) -> Vec<[u32; 4]> {
        let gw = ((self.diameter_px / 3.0).round() as u32).max(3);
        let gh = ((self.diameter_px / 2.0).round() as u32).max(5);
        (0..12)
            .map(|i| {
                let (c, r) = (i % 6, i / 6);
                [8 + c * (gw + 3), 8 + r * (gh + 4), gw, gh]
            })
            .collect()
    }

    /// Frame `k`'s pose: target centres, base first. The base sits at the
    /// frame's centre; the first link's direction is uniform, the second's
    /// angle to it 35 to 145 degrees either way; poses that would put a
    /// link's rim within 4 px of the frame's edge or near the glyph block
    /// are drawn again.
    pub(crate) fn pose(&self, k: usize) -> Vec<[f64; 2]> {
        let mut rng =
            rand::rngs::StdRng::seed_from_u64(self.seed ^ (k as u64).wrapping_mul(0x9E37));
        let (w, h) = (self.width_px as f64, self.height_px as f64);
        let reach = 0.8 * self.diameter_px + 4.0;
        let glyph = self.glyph_rects();
        let gx = glyph.iter().map(|g| g[0] + g[2]).max().unwrap_or(0) as f64;
        let gy = glyph.iter().map(|g| g[1] + g[3]).max().unwrap_or(0) as f64;
        let base = [0.5 * w, 0.5 * h];
        loop {
            let a1: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            let rel: f64 = rng.gen_range(35f64..145.0).to_radians();
            let a2 = a1 + if rng.gen_bool(0.5) { rel } else { -rel };
            let elbow = [
                base[0] + self.link_px * a1.cos(),
                base[1] + self.link_px * a1.sin(),
            ];
            let tip = [
                elbow[0] + self.link_px * a2.cos(),
                elbow[1] + self.link_px * a2.sin(),
            ];
            let pose = vec![base, elbow, tip];
            let inside = pose
                .iter()
                .all(|p| p[0] >= reach && p[1] >= reach && p[0] <= w - reach && p[1] <= h - reach);
            let clear_of_glyphs = pose
                .iter()
                .all(|p| p[0] > gx + reach + 4.0 || p[1] > gy + reach + 4.0);
            if inside && (!self.glyphs || clear_of_glyphs) {
                return pose;
            }
        }
    }

    /// Frame `k` (its own noise seed) and its truth.
    pub fn frame(&self, renderer: &Renderer, k: usize) -> (GrayImage, Vec<[f64; 2]>) {
        let pose = self.pose(k);
        let mut img = renderer.render(&[&pose[..]], self.seed.wrapping_add(1000 + k as u64));
        for (x, y) in self.glyph_pixels() {
            img.put_pixel(x, y, image::Luma([GLYPH_GREY]));
        }
        (img, pose)
    }

    /// The pixels of the glyph block (none without glyphs).
    fn glyph_pixels(&self) -> Vec<(u32, u32)> {
        if !self.glyphs {
            return Vec::new();
        }
        let mut out = Vec::new();
        for [x, y, gw, gh] in self.glyph_rects() {
            for yy in y..(y + gh).min(self.height_px) {
                for xx in x..(x + gw).min(self.width_px) {
                    out.push((xx, yy));
                }
            }
        }
        out
    }

    /// Frame `k` of the colour variant and its truth (base, elbow, tip),
    /// from [`LabScene::rgb_renderers`]. The radiance is affine in the
    /// disks' grey (exact coverage, then illumination and blur, all
    /// linear), so the disks' own share of a pixel is the difference of
    /// the two renderers' radiances over 100; each channel is the radiance
    /// with disks at 0 plus that share times the channel's level of the
    /// disk the pixel is nearest to (the disks are far apart next to the
    /// blur), then its own noise (seeds apart per channel) and
    /// quantisation.
    pub fn rgb_frame(&self, renderers: &[Renderer; 2], k: usize) -> (RgbImage, Vec<[f64; 2]>) {
        let pose = self.pose(k);
        let a = renderers[0].radiance(&[&pose[..]]);
        let b = renderers[1].radiance(&[&pose[..]]);
        let grey = [self.disk_grey; 3];
        let rgb = self.disk_rgb.unwrap_or([grey; 3]);
        let (w, h) = (self.width_px, self.height_px);
        let nearest = |i: usize| {
            let (x, y) = ((i % w as usize) as f64, (i / w as usize) as f64);
            (0..pose.len())
                .min_by(|&p, &q| {
                    let d = |j: usize| (pose[j][0] - x).hypot(pose[j][1] - y);
                    d(p).total_cmp(&d(q))
                })
                .unwrap_or(0)
        };
        let owner: Vec<usize> = (0..a.len()).map(nearest).collect();
        let channels: Vec<GrayImage> = (0..3)
            .map(|c| {
                let rad: Vec<f32> = a
                    .iter()
                    .zip(&b)
                    .zip(&owner)
                    .map(|((&a, &b), &o)| a + (b - a) / 100.0 * rgb[o.min(2)][c])
                    .collect();
                let seed = self
                    .seed
                    .wrapping_add(1000 + k as u64)
                    .wrapping_add(0x51_7cc1 * (c as u64 + 1));
                quantise(&rad, w, h, self.noise_grey, seed)
            })
            .collect();
        let mut img = RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([0, 1, 2].map(|c| channels[c].get_pixel(x, y)[0]))
        });
        for (x, y) in self.glyph_pixels() {
            img.put_pixel(x, y, image::Rgb([GLYPH_GREY; 3]));
        }
        (img, pose)
    }
}
