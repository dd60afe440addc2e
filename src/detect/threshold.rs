//! Threshold: which pixels may belong to a target.
//!
//! Two modes. A fixed grey level (the thesis's "contrast level"), or
//! automatic: the background is estimated locally, per tile, as the tile's
//! 90th percentile for dark targets (10th for light ones): the surface the
//! targets sit on, even where it is only a patch around each target in a
//! darker scene, and robust while targets cover less than 90 % of a tile.
//! When these levels do not find the targets' count, the detector tries
//! [`Levels::with_surround`]: where a tile's background is darker than the
//! level of a neighbouring tile's, that neighbour's is taken (a light link
//! over a dark table: the targets on the link differ from the link around
//! them, not from the table).
//! The noise comes from the tiles' median absolute deviation, and a pixel is foreground when
//! it is darker (lighter, for `light` targets) than its local background by
//! half the available span (background to black, or to white) and by at
//! least six noise sigmas. Otsu's global split does not work for small dark
//! targets under uneven light (it splits the background into its lit and
//! shaded halves); a local, background-relative level does.
//!
//! The result is a [`Levels`] map that yields, per row, the per-pixel
//! threshold, so that the labeller can extract runs of foreground pixels
//! without materialising a mask.
//!
//! ```
//! use image::GrayImage;
//! use modecap::detect::threshold::Levels;
//! use modecap::rig::{Polarity, Threshold};
//! let mut img = GrayImage::from_pixel(64, 64, image::Luma([200]));
//! img.put_pixel(10, 10, image::Luma([20]));
//! let lv = Levels::estimate(&img, Polarity::Dark, Threshold::Auto, 32);
//! assert!(lv.is_foreground(20, 10, 10));
//! assert!(!lv.is_foreground(200, 30, 30));
//! ```

use crate::rig::{Polarity, Threshold};
use image::GrayImage;

/// Per-tile background, noise and threshold levels.
#[derive(Debug, Clone, PartialEq)]
pub struct Levels {
    pub polarity: Polarity,
    /// Tile size in pixels (the grid of tile centres).
    pub tile_px: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
    /// Background grey level per tile (row-major), at the tile centres.
    pub background: Vec<f32>,
    /// Threshold level per tile (row-major). Fixed mode: all equal.
    pub level: Vec<f32>,
    /// Robust noise sigma, grey levels.
    pub noise_sigma: f32,
    /// Fixed level (no interpolation needed).
    pub fixed: Option<u8>,
}

/// Fraction of the span between the background and black (dark targets) or
/// white (light targets) at which the automatic threshold sits.
pub const AUTO_SPAN_FRACTION: f32 = 0.5;
/// Minimum distance of the automatic threshold from the background, in noise
/// sigmas.
pub const AUTO_NOISE_SIGMAS: f32 = 6.0;

/// Quantile of the background: the surface the targets sit on.
pub const BACKGROUND_QUANTILE: f64 = 0.9;

/// The histogram of the samples of `raw` (rows of `width`) in columns
/// `xs` and rows `ys`, every `step`-th row and column from the first, and
/// their number. Counted into four histograms in turn and summed: a
/// background tile puts most samples in one bin, and one histogram would
/// make each increment wait for the store of the one before it.
fn tile_histogram(
    raw: &[u8],
    width: usize,
    xs: std::ops::Range<usize>,
    ys: std::ops::Range<usize>,
    step: usize,
) -> ([u32; 256], u32) {
    let mut parts = [[0u32; 256]; 4];
    let mut n = 0usize;
    let [p0, p1, p2, p3] = &mut parts;
    for y in ys.step_by(step) {
        let row = &raw[y * width..][xs.clone()];
        // four samples a step, one into each histogram
        let mut quads = row.chunks_exact(4 * step);
        for q in quads.by_ref() {
            p0[q[0] as usize] += 1;
            p1[q[step] as usize] += 1;
            p2[q[2 * step] as usize] += 1;
            p3[q[3 * step] as usize] += 1;
        }
        n += 4 * (row.len() / (4 * step));
        for &v in quads.remainder().iter().step_by(step) {
            p0[v as usize] += 1;
            n += 1;
        }
    }
    let mut hist = parts[0];
    for part in &parts[1..] {
        for (h, &c) in hist.iter_mut().zip(part) {
            *h += c;
        }
    }
    (hist, n as u32)
}

fn quantile_of_hist(hist: &[u32; 256], n: u32, q: f64) -> u8 {
    let want = ((n as f64 * q).ceil() as u32).clamp(1, n.max(1));
    let mut acc = 0;
    for (v, &c) in hist.iter().enumerate() {
        acc += c;
        if acc >= want {
            return v as u8;
        }
    }
    255
}

fn median_of_hist(hist: &[u32; 256], n: u32) -> (u8, f32) {
    let half = n.div_ceil(2);
    let mut acc = 0;
    let mut med = 0u8;
    for (v, &c) in hist.iter().enumerate() {
        acc += c;
        if acc >= half {
            med = v as u8;
            break;
        }
    }
    // median absolute deviation from the histogram
    let mut dev = [0u32; 256];
    for (v, &c) in hist.iter().enumerate() {
        dev[(v as i32 - med as i32).unsigned_abs() as usize] += c;
    }
    let mut acc = 0;
    let mut mad = 0.0;
    for (d, &c) in dev.iter().enumerate() {
        acc += c;
        if acc >= half {
            mad = d as f32;
            break;
        }
    }
    (med, mad)
}

/// Each tile's background, or where that is darker (dark targets; lighter
/// for light ones) than the automatic level of its brightest (darkest)
/// neighbour among the eight, that neighbour's: the surround of a target is
/// the surface it sits on, even where that is a light link across a dark
/// scene that fills most of the tiles around it (issue 12). Interpolating
/// between the link's tile and a dark one would put the level between the
/// two and lose the targets on the link. Tiles that differ by less (a
/// gradient, vignetting, a patchy table) keep their own background.
fn envelope(map: &[f32], tiles_x: u32, tiles_y: u32, polarity: Polarity) -> Vec<f32> {
    let (tx, ty) = (tiles_x as usize, tiles_y as usize);
    // the span from the background to black (dark) or white (light)
    let span = |b: f32| match polarity {
        Polarity::Dark => b,
        Polarity::Light => 255.0 - b,
    };
    let mut out = map.to_vec();
    for y in 0..ty {
        for x in 0..tx {
            let own = map[y * tx + x];
            let mut best = own;
            for yy in y.saturating_sub(1)..(y + 2).min(ty) {
                for xx in x.saturating_sub(1)..(x + 2).min(tx) {
                    let v = map[yy * tx + xx];
                    if span(v) > span(best) {
                        best = v;
                    }
                }
            }
            if span(own) < (1.0 - AUTO_SPAN_FRACTION) * span(best) {
                out[y * tx + x] = best;
            }
        }
    }
    out
}

/// The automatic level of each tile's background.
fn auto_levels(background: &[f32], polarity: Polarity, noise_sigma: f32) -> Vec<f32> {
    background
        .iter()
        .map(|&b| match polarity {
            Polarity::Dark => {
                let d = (AUTO_SPAN_FRACTION * b).max(AUTO_NOISE_SIGMAS * noise_sigma);
                b - d
            }
            Polarity::Light => {
                let d = (AUTO_SPAN_FRACTION * (255.0 - b)).max(AUTO_NOISE_SIGMAS * noise_sigma);
                b + d
            }
        })
        .collect()
}

impl Levels {
    /// The automatic levels with each tile's surround taken from its
    /// neighbours where they are much lighter (dark targets; darker for
    /// light ones): see `envelope`. None where nothing changes (or with a
    /// fixed level). The detector uses them when the tiles' own levels do
    /// not find `[targets] count`.
    pub fn with_surround(&self) -> Option<Levels> {
        if self.fixed.is_some() {
            return None;
        }
        let background = envelope(&self.background, self.tiles_x, self.tiles_y, self.polarity);
        if background == self.background {
            return None;
        }
        Some(Levels {
            level: auto_levels(&background, self.polarity, self.noise_sigma),
            background,
            ..self.clone()
        })
    }

    /// Estimate the levels of `img`. `tile_px` is the background tile size
    /// (use a few target diameters).
    pub fn estimate(
        img: &GrayImage,
        polarity: Polarity,
        threshold: Threshold,
        tile_px: u32,
    ) -> Self {
        let tile_px = tile_px.max(8);
        let (w, h) = img.dimensions();
        let tiles_x = w.div_ceil(tile_px).max(1);
        let tiles_y = h.div_ceil(tile_px).max(1);
        let n_tiles = (tiles_x * tiles_y) as usize;
        let mut background = vec![0f32; n_tiles];
        let mut mads = Vec::with_capacity(n_tiles);
        let raw = img.as_raw();
        let step = if tile_px >= 64 {
            4
        } else if tile_px >= 48 {
            3
        } else if tile_px >= 24 {
            2
        } else {
            1
        };
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let x0 = tx * tile_px;
                let x1 = (x0 + tile_px).min(w);
                let y0 = ty * tile_px;
                let y1 = (y0 + tile_px).min(h);
                // every 2nd to 4th row and column (by tile size): still
                // hundreds of samples per tile at a fraction of the cost
                let (hist, n) = tile_histogram(
                    raw,
                    w as usize,
                    x0 as usize..x1 as usize,
                    y0 as usize..y1 as usize,
                    step,
                );
                let (_, mad) = median_of_hist(&hist, n);
                let q = match polarity {
                    Polarity::Dark => BACKGROUND_QUANTILE,
                    Polarity::Light => 1.0 - BACKGROUND_QUANTILE,
                };
                background[(ty * tiles_x + tx) as usize] = quantile_of_hist(&hist, n, q) as f32;
                mads.push(mad);
            }
        }
        mads.sort_by(f32::total_cmp);
        let noise_sigma = (1.4826 * mads.get(mads.len() / 2).copied().unwrap_or(0.0)).max(0.5);
        let (level, fixed) = match threshold {
            Threshold::Level(l) => (vec![l as f32; n_tiles], Some(l)),
            Threshold::Auto => (auto_levels(&background, polarity, noise_sigma), None),
        };
        Levels {
            polarity,
            tile_px,
            tiles_x,
            tiles_y,
            background,
            level,
            noise_sigma,
            fixed,
        }
    }

    /// Bilinear interpolation of a per-tile map at pixel (x, y): first along
    /// y at the two tile columns, then along x (the same arithmetic as
    /// [`Levels::row_levels`], so both agree bit for bit).
    fn interp(&self, map: &[f32], x: f32, y: f32) -> f32 {
        let t = self.tile_px as f32;
        let gy = ((y + 0.5) / t - 0.5).clamp(0.0, (self.tiles_y - 1) as f32);
        let iy = (gy as u32).min(self.tiles_y.saturating_sub(2));
        let fy = gy - iy as f32;
        let iy1 = (iy + 1).min(self.tiles_y - 1);
        let gx = ((x + 0.5) / t - 0.5).clamp(0.0, (self.tiles_x - 1) as f32);
        let ix = (gx as u32).min(self.tiles_x.saturating_sub(2));
        let fx = gx - ix as f32;
        let ix1 = (ix + 1).min(self.tiles_x - 1);
        let col = |i: u32| {
            map[(iy * self.tiles_x + i) as usize] * (1.0 - fy)
                + map[(iy1 * self.tiles_x + i) as usize] * fy
        };
        col(ix) * (1.0 - fx) + col(ix1) * fx
    }

    /// Local background grey level at (x, y).
    pub fn background_at(&self, x: f64, y: f64) -> f64 {
        self.interp(&self.background, x as f32, y as f32) as f64
    }

    /// Threshold level at (x, y).
    pub fn level_at(&self, x: u32, y: u32) -> f32 {
        match self.fixed {
            Some(l) => l as f32,
            None => self.interp(&self.level, x as f32, y as f32),
        }
    }

    /// Is grey value `v` at (x, y) foreground?
    pub fn is_foreground(&self, v: u8, x: u32, y: u32) -> bool {
        let l = self.level_at(x, y);
        match self.polarity {
            Polarity::Dark => (v as f32) < l,
            Polarity::Light => (v as f32) > l,
        }
    }

    /// The levels of row `y` interpolated along y at every tile column (the
    /// first half of the bilinear interpolation; see [`Levels::level_in_row`]).
    pub fn row_columns(&self, y: u32, col: &mut Vec<f32>) {
        col.clear();
        let t = self.tile_px as f32;
        let gy = ((y as f32 + 0.5) / t - 0.5).clamp(0.0, (self.tiles_y - 1) as f32);
        let iy = (gy as u32).min(self.tiles_y.saturating_sub(2));
        let fy = gy - iy as f32;
        let iy1 = (iy + 1).min(self.tiles_y - 1);
        // the two tile rows zipped (the arithmetic of `interp`, vectorised)
        let tx = self.tiles_x as usize;
        let (a, b) = (iy as usize * tx, iy1 as usize * tx);
        col.extend(
            self.level[a..a + tx]
                .iter()
                .zip(&self.level[b..b + tx])
                .map(|(&p, &q)| p * (1.0 - fy) + q * fy),
        );
    }

    /// The integer level at `x` of a row whose [`Levels::row_columns`] are
    /// `col`: a pixel is foreground iff `v < level` (dark) or `v > level`
    /// (light). Dark uses ceil(level), light floor(level): for integer v
    /// that is the float comparison of [`Levels::is_foreground`].
    #[inline]
    pub fn level_in_row(&self, col: &[f32], x: u32) -> i16 {
        let l = match self.fixed {
            Some(l) => return l as i16,
            None => {
                let (ix, ix1, fx) = self.tile_columns(x);
                col[ix] * (1.0 - fx) + col[ix1] * fx
            }
        };
        match self.polarity {
            Polarity::Dark => ceil_level(l),
            Polarity::Light => floor_level(l),
        }
    }

    /// The two tile columns pixel column `x` interpolates between and its
    /// weight on the second (the x half of the bilinear interpolation).
    /// Both columns are nondecreasing in `x`.
    #[inline]
    fn tile_columns(&self, x: u32) -> (usize, usize, f32) {
        let t = self.tile_px as f32;
        let gx = ((x as f32 + 0.5) / t - 0.5).clamp(0.0, (self.tiles_x - 1) as f32);
        let ix = (gx as u32).min(self.tiles_x.saturating_sub(2));
        let fx = gx - ix as f32;
        let ix1 = (ix + 1).min(self.tiles_x - 1) as usize;
        (ix as usize, ix1, fx)
    }

    /// [`Levels::row_bound`] of the pixels `x0..x1` of a row (`x0 < x1`)
    /// whose [`Levels::row_columns`] are `col`: over the tile columns they
    /// interpolate between only, so a stretch of a row far from its
    /// darkest (lightest) targets' cells is passed over whole.
    pub fn span_bound(&self, col: &[f32], x0: u32, x1: u32) -> i16 {
        if self.fixed.is_some() {
            return self.row_bound(col);
        }
        let (first, _, _) = self.tile_columns(x0);
        let (_, last, _) = self.tile_columns(x1.saturating_sub(1).max(x0));
        self.row_bound(&col[first..=last])
    }

    /// A bound on a row's levels: no pixel with `v >= bound` (dark) or
    /// `v <= bound` (light) is foreground. One unit of slack covers the
    /// rounding of the interpolation.
    pub fn row_bound(&self, col: &[f32]) -> i16 {
        if let Some(l) = self.fixed {
            return l as i16;
        }
        match self.polarity {
            Polarity::Dark => {
                let m = col.iter().copied().fold(f32::MIN, f32::max);
                ceil_level(m) + 1
            }
            Polarity::Light => {
                let m = col.iter().copied().fold(f32::MAX, f32::min);
                floor_level(m) - 1
            }
        }
    }

    /// Fill `out[x - x0]` for x in x0..x1 of row y with the integer levels
    /// of [`Levels::level_in_row`].
    pub fn row_levels(&self, y: u32, x0: u32, x1: u32, out: &mut Vec<i16>) {
        out.clear();
        let mut col = Vec::new();
        self.row_columns(y, &mut col);
        out.extend((x0..x1).map(|x| self.level_in_row(&col, x)));
    }

    /// The binary mask (true = foreground), for debug output and tests.
    pub fn mask(&self, img: &GrayImage) -> Vec<bool> {
        let (w, h) = img.dimensions();
        let mut out = Vec::with_capacity((w * h) as usize);
        let mut lv = Vec::new();
        for y in 0..h {
            self.row_levels(y, 0, w, &mut lv);
            for x in 0..w {
                let v = img.get_pixel(x, y)[0] as i16;
                out.push(match self.polarity {
                    Polarity::Dark => v < lv[x as usize],
                    Polarity::Light => v > lv[x as usize],
                });
            }
        }
        out
    }
}

/// `l.ceil().clamp(-1.0, 256.0) as i16`, by integers (no call to the
/// library's `ceilf` a pixel: the build has no rounding instruction): the
/// clamp first (ceil and a clamp to integer bounds commute), then the
/// truncation toward zero raised by one where it lies below. NaN gives 0
/// as the float form does. [`floor_level`] likewise.
#[inline]
fn ceil_level(l: f32) -> i16 {
    let c = l.clamp(-1.0, 256.0);
    let t = c as i32;
    (if (t as f32) < c { t + 1 } else { t }) as i16
}

/// `l.floor().clamp(-1.0, 256.0) as i16`, by integers (see [`ceil_level`]).
#[inline]
fn floor_level(l: f32) -> i16 {
    let c = l.clamp(-1.0, 256.0);
    let t = c as i32;
    (if (t as f32) > c { t - 1 } else { t }) as i16
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The tile histogram, pixel by pixel.
    fn tile_histogram_naive(
        raw: &[u8],
        width: usize,
        xs: std::ops::Range<usize>,
        ys: std::ops::Range<usize>,
        step: usize,
    ) -> ([u32; 256], u32) {
        let mut hist = [0u32; 256];
        let mut n = 0;
        for y in ys.step_by(step) {
            for x in xs.clone().step_by(step) {
                hist[raw[y * width + x] as usize] += 1;
                n += 1;
            }
        }
        (hist, n)
    }

    proptest! {
        #[test]
        fn the_tile_histogram_counts_every_sample_it_takes(
            w in 1usize..40,
            h in 1usize..30,
            seed in any::<u64>(),
            levels in 1u32..256,
            corner in (0usize..40, 0usize..30),
            size in (0usize..40, 0usize..30),
            step in 1usize..5,
        ) {
            let mut state = seed | 1;
            let raw: Vec<u8> = (0..w * h)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state % levels as u64) as u8
                })
                .collect();
            let x0 = corner.0.min(w);
            let y0 = corner.1.min(h);
            let xs = x0..(x0 + size.0).min(w);
            let ys = y0..(y0 + size.1).min(h);
            let fast = tile_histogram(&raw, w, xs.clone(), ys.clone(), step);
            let naive = tile_histogram_naive(&raw, w, xs, ys, step);
            prop_assert_eq!(fast.1, naive.1);
            prop_assert_eq!(fast.0.to_vec(), naive.0.to_vec());
        }
    }

    /// Otsu's level, as the reference the issue measured against.
    fn otsu(img: &GrayImage) -> u8 {
        let mut hist = [0f64; 256];
        for p in img.pixels() {
            hist[p[0] as usize] += 1.0;
        }
        let n: f64 = hist.iter().sum();
        let total: f64 = hist.iter().enumerate().map(|(i, c)| i as f64 * c).sum();
        let (mut wb, mut sb, mut best, mut lvl) = (0.0, 0.0, -1.0, 0u8);
        for (t, &c) in hist.iter().enumerate() {
            wb += c;
            if wb == 0.0 || wb == n {
                continue;
            }
            sb += t as f64 * c;
            let mb = sb / wb;
            let mf = (total - sb) / (n - wb);
            let v = wb * (n - wb) * (mb - mf).powi(2);
            if v > best {
                best = v;
                lvl = t as u8;
            }
        }
        lvl
    }

    /// Small dark disks on a background lit from the left (220) to the right (120).
    fn uneven() -> (GrayImage, Vec<(u32, u32)>) {
        let (w, h) = (240u32, 120u32);
        let centres = vec![(30, 30), (120, 60), (210, 90)];
        let img = GrayImage::from_fn(w, h, |x, y| {
            let bg = 220.0 - 100.0 * x as f64 / w as f64;
            let inside = centres
                .iter()
                .any(|&(cx, cy)| (x as f64 - cx as f64).hypot(y as f64 - cy as f64) < 5.0);
            image::Luma([if inside { (0.15 * bg) as u8 } else { bg as u8 }])
        });
        (img, centres)
    }

    #[test]
    fn otsu_splits_the_background_but_auto_finds_the_targets() {
        let (img, centres) = uneven();
        let o = otsu(&img);
        let fg_otsu = img.pixels().filter(|p| p[0] <= o).count();
        // Otsu marks a large part of the shaded background (the targets are ~240 px)
        assert!(fg_otsu > 2000, "otsu level {o}: {fg_otsu} px");
        let lv = Levels::estimate(&img, Polarity::Dark, Threshold::Auto, 32);
        let mask = lv.mask(&img);
        let n = mask.iter().filter(|&&m| m).count();
        let disk_px = img.pixels().filter(|p| p[0] < 50).count();
        assert_eq!(n, disk_px);
        for (cx, cy) in centres {
            assert!(mask[(cy * img.width() + cx) as usize]);
        }
    }

    #[test]
    fn light_polarity_and_fixed_level() {
        let mut img = GrayImage::from_pixel(40, 40, image::Luma([30]));
        img.put_pixel(5, 5, image::Luma([220]));
        let lv = Levels::estimate(&img, Polarity::Light, Threshold::Auto, 16);
        assert!(lv.is_foreground(220, 5, 5));
        assert!(!lv.is_foreground(40, 5, 5));
        let lv = Levels::estimate(&img, Polarity::Dark, Threshold::Level(100), 16);
        assert!(lv.is_foreground(99, 0, 0) && !lv.is_foreground(100, 0, 0));
    }

    proptest! {
        #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::default() })]
        /// The integer row levels agree with the float comparison.
        /// The integer roundings equal the float forms they replace.
        #[test]
        fn integer_roundings_match_the_float_forms(a in any::<f32>(), b in -400.0f32..400.0) {
            for l in [a, b, b.round(), b + 0.5] {
                prop_assert_eq!(ceil_level(l), l.ceil().clamp(-1.0, 256.0) as i16);
                prop_assert_eq!(floor_level(l), l.floor().clamp(-1.0, 256.0) as i16);
            }
        }

        #[test]
        fn row_levels_match_pointwise(seed in 0u64..1000, light in any::<bool>()) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let img = GrayImage::from_fn(50, 37, |_, _| image::Luma([rng.gen()]));
            let pol = if light { Polarity::Light } else { Polarity::Dark };
            let lv = Levels::estimate(&img, pol, Threshold::Auto, 16);
            let mask = lv.mask(&img);
            for y in 0..37 {
                for x in 0..50 {
                    let v = img.get_pixel(x, y)[0];
                    prop_assert_eq!(mask[(y * 50 + x) as usize], lv.is_foreground(v, x, y));
                }
            }
        }
    }
}
