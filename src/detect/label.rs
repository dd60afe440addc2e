//! Connected components (8-connected) of the foreground, as runs.
//!
//! The frame is scanned once: each row's foreground pixels become runs
//! `[x0, x1)`, and runs that touch a run of the row above (8-connected:
//! their x ranges overlap when widened by one pixel) are merged with a
//! union-find. Only foreground runs are ever touched again, so the cost on a
//! sparse frame (a few targets on a light background) is the single
//! thresholding pass. `imageproc::region_labelling::connected_components`
//! is the reference in the tests (a proptest holds the two equal).
//!
//! ```
//! use modecap::detect::label::{label_runs, Run};
//! // two runs on consecutive rows touching diagonally: one component
//! let runs = [Run { y: 0, x0: 0, x1: 2 }, Run { y: 1, x0: 2, x1: 3 }];
//! let (labels, n) = label_runs(&runs);
//! assert_eq!(n, 1);
//! assert_eq!(labels, vec![0, 0]);
//! ```

use super::threshold::Levels;
use crate::rig::Polarity;
use image::GrayImage;

/// A horizontal run of foreground pixels `x0..x1` on row `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    pub y: u32,
    pub x0: u32,
    pub x1: u32,
}

/// A rectangle `x0..x1, y0..y1` (exclusive ends), in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Rect {
    /// `[x, y, width, height]` clipped to a `w` x `h` image.
    pub fn from_xywh_clipped(r: [u32; 4], w: u32, h: u32) -> Rect {
        let x0 = r[0].min(w);
        let y0 = r[1].min(h);
        Rect {
            x0,
            y0,
            x1: r[0].saturating_add(r[2]).min(w),
            y1: r[1].saturating_add(r[3]).min(h),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }
}

/// Extract the foreground runs of `img` inside `rect`, in row-major order.
///
/// Fast path: each row is scanned in chunks of 64 pixels against a bound on
/// the levels of the cells the chunk spans ([`Levels::span_bound`]; the
/// chunk's minimum or maximum, a branch-free fold the compiler vectorises);
/// only chunks holding a candidate pixel are tested pixel by pixel against
/// the exact level. [`extract_runs_naive`] is the reference.
pub fn extract_runs(img: &GrayImage, levels: &Levels, rect: Rect, runs: &mut Vec<Run>) {
    runs.clear();
    if rect.is_empty() {
        return;
    }
    const CHUNK: usize = 64;
    let w = img.width();
    let raw = img.as_raw();
    let dark = levels.polarity == Polarity::Dark;
    let mut col = Vec::with_capacity(levels.tiles_x as usize);
    for y in rect.y0..rect.y1 {
        let row = &raw[(y * w + rect.x0) as usize..(y * w + rect.x1) as usize];
        levels.row_columns(y, &mut col);
        let bound = levels.row_bound(&col);
        // candidates: v < bound (dark) or v > bound (light)
        let (lo, hi) = if dark {
            if bound <= 0 {
                continue;
            }
            (0u8, (bound - 1).min(255) as u8)
        } else {
            if bound >= 255 {
                continue;
            }
            ((bound + 1).max(0) as u8, 255u8)
        };
        let mut start: Option<u32> = None;
        let mut x = 0usize;
        while x < row.len() {
            let end = (x + CHUNK).min(row.len());
            let chunk = &row[x..end];
            // the chunk's extreme: a branch-free fold the compiler makes a
            // vector min or max (one per polarity), against the row's bound
            let extreme = if dark {
                chunk.iter().fold(u8::MAX, |m, &v| m.min(v))
            } else {
                chunk.iter().fold(u8::MIN, |m, &v| m.max(v))
            };
            let mut any = if dark { extreme <= hi } else { extreme >= lo };
            // then against its own: the levels of the cells it spans only
            // (with the fine cells of local contrast the row's darkest
            // target's level says little about the rest of the row)
            let (mut lo, mut hi) = (lo, hi);
            if any && levels.fixed.is_none() {
                let cb = levels.span_bound(&col, rect.x0 + x as u32, rect.x0 + end as u32);
                if dark {
                    hi = hi.min((cb - 1).clamp(0, 255) as u8);
                    any = cb > 0 && extreme <= hi;
                } else {
                    lo = lo.max((cb + 1).clamp(0, 255) as u8);
                    any = cb < 255 && extreme >= lo;
                }
            }
            if !any {
                if let Some(s) = start.take() {
                    runs.push(Run {
                        y,
                        x0: rect.x0 + s,
                        x1: rect.x0 + x as u32,
                    });
                }
                x = end;
                continue;
            }
            for (k, &v) in chunk.iter().enumerate() {
                let i = x + k;
                let fg = (v >= lo) & (v <= hi) && {
                    let l = levels.level_in_row(&col, rect.x0 + i as u32);
                    if dark {
                        (v as i16) < l
                    } else {
                        (v as i16) > l
                    }
                };
                match (fg, start) {
                    (true, None) => start = Some(i as u32),
                    (false, Some(s)) => {
                        runs.push(Run {
                            y,
                            x0: rect.x0 + s,
                            x1: rect.x0 + i as u32,
                        });
                        start = None;
                    }
                    _ => {}
                }
            }
            x = end;
        }
        if let Some(s) = start {
            runs.push(Run {
                y,
                x0: rect.x0 + s,
                x1: rect.x1,
            });
        }
    }
}

/// The foreground runs of `img` at `levels` found among the pixels of
/// `within` (row-major runs holding every foreground pixel of `levels`:
/// the runs of a fainter level of the same surround, which
/// [`super::contrast::faint_levels`]'s are), in row-major order: what
/// [`extract_runs`] gives over the runs' rect, at a cost that follows
/// `within`'s pixels instead of the frame's. [`extract_runs_naive`] is the
/// reference.
pub fn extract_runs_within(img: &GrayImage, levels: &Levels, within: &[Run], runs: &mut Vec<Run>) {
    runs.clear();
    let w = img.width();
    let raw = img.as_raw();
    let dark = levels.polarity == Polarity::Dark;
    let mut col = Vec::with_capacity(levels.tiles_x as usize);
    let mut row_y = None;
    for r in within {
        if row_y != Some(r.y) {
            levels.row_columns(r.y, &mut col);
            row_y = Some(r.y);
        }
        let row = &raw[(r.y * w) as usize..((r.y + 1) * w) as usize];
        // the bound of the run's cells first: most faint pixels are not
        // near the strict level, and pass without their own
        let bound = levels.span_bound(&col, r.x0, r.x1);
        let mut start: Option<u32> = None;
        for x in r.x0..r.x1 {
            let v = row[x as usize] as i16;
            let fg = if dark {
                v < bound && v < levels.level_in_row(&col, x)
            } else {
                v > bound && v > levels.level_in_row(&col, x)
            };
            match (fg, start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    runs.push(Run {
                        y: r.y,
                        x0: s,
                        x1: x,
                    });
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            runs.push(Run {
                y: r.y,
                x0: s,
                x1: r.x1,
            });
        }
    }
}

/// Reference for [`extract_runs`]: every pixel against its exact level.
pub fn extract_runs_naive(img: &GrayImage, levels: &Levels, rect: Rect, runs: &mut Vec<Run>) {
    runs.clear();
    let mut lv = Vec::new();
    for y in rect.y0..rect.y1 {
        levels.row_levels(y, rect.x0, rect.x1, &mut lv);
        let mut start: Option<u32> = None;
        for x in rect.x0..rect.x1 {
            let v = img.get_pixel(x, y)[0] as i16;
            let l = lv[(x - rect.x0) as usize];
            let fg = match levels.polarity {
                Polarity::Dark => v < l,
                Polarity::Light => v > l,
            };
            match (fg, start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    runs.push(Run { y, x0: s, x1: x });
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            runs.push(Run {
                y,
                x0: s,
                x1: rect.x1,
            });
        }
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Label runs (row-major order) into 8-connected components. Returns the
/// component of each run, numbered 0.. in order of first appearance, and the
/// number of components.
pub fn label_runs(runs: &[Run]) -> (Vec<u32>, usize) {
    let n = runs.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    // start of the previous row's runs and of the current row's runs
    let mut prev_start = 0usize;
    let mut cur_start = 0usize;
    for i in 0..n {
        let r = runs[i];
        if i > 0 && runs[i - 1].y != r.y {
            // a new row begins
            if runs[i - 1].y + 1 == r.y {
                prev_start = cur_start;
            } else {
                prev_start = i;
            }
            cur_start = i;
        }
        // runs of the previous row are prev_start..cur_start
        let mut j = prev_start;
        while j < cur_start {
            let p = runs[j];
            if p.x1 < r.x0 {
                // p ends left of r (not even diagonally touching): later r's
                // on this row start further right, so skip it for them too
                prev_start = j + 1;
                j += 1;
                continue;
            }
            if p.x0 > r.x1 {
                break;
            }
            let a = find(&mut parent, i as u32);
            let b = find(&mut parent, j as u32);
            if a != b {
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                parent[hi as usize] = lo;
            }
            j += 1;
        }
    }
    let mut labels = vec![0u32; n];
    let mut remap = vec![u32::MAX; n];
    let mut count = 0u32;
    for (i, label) in labels.iter_mut().enumerate() {
        let root = find(&mut parent, i as u32) as usize;
        if remap[root] == u32::MAX {
            remap[root] = count;
            count += 1;
        }
        *label = remap[root];
    }
    (labels, count as usize)
}

/// Per-component statistics, accumulated over its runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    pub area: u64,
    /// Bounding box (exclusive ends).
    pub bbox: Rect,
    /// Sums of x, y, x^2, y^2, xy over the pixel centres.
    pub sx: f64,
    pub sy: f64,
    pub sxx: f64,
    pub syy: f64,
    pub sxy: f64,
    /// Sum of grey levels over the blob's pixels.
    pub grey_sum: f64,
    /// Indices of its runs in the run list.
    pub runs: Vec<u32>,
}

impl Blob {
    pub fn centroid(&self) -> (f64, f64) {
        let a = self.area as f64;
        (self.sx / a, self.sy / a)
    }

    /// Central second moments (pixel centres, plus 1/12 for the pixel's own
    /// extent): (mu_xx, mu_yy, mu_xy) per unit area.
    pub fn covariance(&self) -> (f64, f64, f64) {
        let a = self.area as f64;
        let (cx, cy) = self.centroid();
        (
            self.sxx / a - cx * cx + 1.0 / 12.0,
            self.syy / a - cy * cy + 1.0 / 12.0,
            self.sxy / a - cx * cy,
        )
    }

    /// Moment circularity: A^2 / (2 pi J), J the polar moment about the
    /// centroid. 1 for a disk (the shape of least J for its area), below 1
    /// for ellipses (2ab/(a^2+b^2)), rings, and disks with a bar attached.
    pub fn circularity(&self) -> f64 {
        let (xx, yy, _) = self.covariance();
        let a = self.area as f64;
        let j = a * (xx + yy);
        if j <= 0.0 {
            return 0.0;
        }
        (a * a / (2.0 * std::f64::consts::PI * j)).min(1.0)
    }

    pub fn mean_grey(&self) -> f64 {
        self.grey_sum / self.area as f64
    }
}

/// Statistics of every component.
pub fn blob_stats(img: &GrayImage, runs: &[Run], labels: &[u32], n: usize) -> Vec<Blob> {
    let mut blobs: Vec<Blob> = (0..n)
        .map(|_| Blob {
            area: 0,
            bbox: Rect {
                x0: u32::MAX,
                y0: u32::MAX,
                x1: 0,
                y1: 0,
            },
            sx: 0.0,
            sy: 0.0,
            sxx: 0.0,
            syy: 0.0,
            sxy: 0.0,
            grey_sum: 0.0,
            runs: Vec::new(),
        })
        .collect();
    let w = img.width() as usize;
    let raw = img.as_raw();
    for (i, (r, &l)) in runs.iter().zip(labels).enumerate() {
        let b = &mut blobs[l as usize];
        let len = (r.x1 - r.x0) as f64;
        let (a, z) = (r.x0 as f64, r.x1 as f64 - 1.0);
        // sum of x and x^2 for x = a..=z
        let sx = len * (a + z) / 2.0;
        let sxx = (z * (z + 1.0) * (2.0 * z + 1.0) - (a - 1.0) * a * (2.0 * a - 1.0)) / 6.0;
        let y = r.y as f64;
        b.area += (r.x1 - r.x0) as u64;
        b.sx += sx;
        b.sy += len * y;
        b.sxx += sxx;
        b.syy += len * y * y;
        b.sxy += sx * y;
        let row = &raw[r.y as usize * w + r.x0 as usize..r.y as usize * w + r.x1 as usize];
        b.grey_sum += row.iter().map(|&v| v as u32).sum::<u32>() as f64;
        b.bbox.x0 = b.bbox.x0.min(r.x0);
        b.bbox.x1 = b.bbox.x1.max(r.x1);
        b.bbox.y0 = b.bbox.y0.min(r.y);
        b.bbox.y1 = b.bbox.y1.max(r.y + 1);
        b.runs.push(i as u32);
    }
    blobs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Threshold;
    use imageproc::region_labelling::{connected_components, Connectivity};
    use proptest::prelude::*;

    /// Label image from runs (0 = background, components 1..).
    fn label_image(w: u32, h: u32, runs: &[Run], labels: &[u32]) -> Vec<u32> {
        let mut out = vec![0u32; (w * h) as usize];
        for (r, &l) in runs.iter().zip(labels) {
            for x in r.x0..r.x1 {
                out[(r.y * w + x) as usize] = l + 1;
            }
        }
        out
    }

    /// Renumber a label image in order of first appearance (raster order).
    fn canonical(v: &[u32]) -> Vec<u32> {
        let mut map = std::collections::HashMap::new();
        v.iter()
            .map(|&l| {
                if l == 0 {
                    0
                } else {
                    let n = map.len() as u32 + 1;
                    *map.entry(l).or_insert(n)
                }
            })
            .collect()
    }

    fn binary(w: u32, h: u32, bits: &[bool]) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            image::Luma([if bits[(y * w + x) as usize] { 0 } else { 255 }])
        })
    }

    fn rle_labels(img: &GrayImage) -> Vec<u32> {
        let lv = Levels::estimate(img, Polarity::Dark, Threshold::Level(128), 16);
        let mut runs = Vec::new();
        let (w, h) = img.dimensions();
        extract_runs(
            img,
            &lv,
            Rect {
                x0: 0,
                y0: 0,
                x1: w,
                y1: h,
            },
            &mut runs,
        );
        let (labels, _) = label_runs(&runs);
        canonical(&label_image(w, h, &runs, &labels))
    }

    fn reference_labels(img: &GrayImage) -> Vec<u32> {
        // imageproc labels non-background pixels: make foreground non-zero
        let inv = GrayImage::from_fn(img.width(), img.height(), |x, y| {
            image::Luma([if img.get_pixel(x, y)[0] < 128 { 1 } else { 0 }])
        });
        let l = connected_components(&inv, Connectivity::Eight, image::Luma([0u8]));
        canonical(&l.pixels().map(|p| p[0]).collect::<Vec<_>>())
    }

    proptest! {
        // a fixed seed: the same cases on every run
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::default() })]
        // sizes from 2: imageproc 0.25's connected_components panics on a
        // 1 x 1 foreground image (its union-find is sized from the
        // background-free count); that case is pinned below by hand
        #[test]
        fn rle_matches_imageproc(w in 2u32..40, h in 2u32..30, density in 0.05f64..0.7, seed in any::<u64>()) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let bits: Vec<bool> = (0..w * h).map(|_| rng.gen_bool(density)).collect();
            let img = binary(w, h, &bits);
            prop_assert_eq!(rle_labels(&img), reference_labels(&img));
        }

        /// The chunked fast path equals the pixel-by-pixel reference, on
        /// smooth backgrounds with gradients, both polarities, any ROI.
        #[test]
        fn fast_runs_match_naive(w in 1u32..300, h in 1u32..20, seed in any::<u64>(), light in any::<bool>(), fixed in any::<bool>(), rx in 0u32..20, rw in 1u32..300, local in proptest::option::of(2.0f64..40.0)) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let g: f64 = rng.gen_range(-1.5..1.5);
            let img = GrayImage::from_fn(w, h, |x, _| {
                let base = 128.0 + g * x as f64 + rng.gen_range(-90.0..90.0) * (rng.gen_bool(0.2) as u8 as f64);
                image::Luma([base.clamp(0.0, 255.0) as u8])
            });
            let pol = if light { Polarity::Light } else { Polarity::Dark };
            let th = if fixed { Threshold::Level(rng.gen()) } else { Threshold::Auto };
            // the tiles' levels, or local contrast's fine cells (many
            // columns a row, each chunk bounded by its own)
            let lv = match local {
                Some(d) => crate::detect::contrast::local_levels(&img, pol, th, Some(d), 16),
                None => Levels::estimate(&img, pol, th, 16),
            };
            let rect = Rect::from_xywh_clipped([rx, 0, rw, h], w, h);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            extract_runs(&img, &lv, rect, &mut a);
            extract_runs_naive(&img, &lv, rect, &mut b);
            prop_assert_eq!(a, b);
        }

        /// The strict runs found among the faint level's runs equal the
        /// strict level's runs over the whole rect (the faint level holds
        /// every strict pixel).
        #[test]
        fn runs_within_the_faint_runs_match_naive(w in 1u32..300, h in 1u32..20, seed in any::<u64>(), light in any::<bool>(), d in 2.0f64..40.0) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let g: f64 = rng.gen_range(-1.5..1.5);
            let img = GrayImage::from_fn(w, h, |x, _| {
                let base = 128.0 + g * x as f64 + rng.gen_range(-90.0..90.0) * (rng.gen_bool(0.3) as u8 as f64);
                image::Luma([base.clamp(0.0, 255.0) as u8])
            });
            let pol = if light { Polarity::Light } else { Polarity::Dark };
            let lv = crate::detect::contrast::local_levels(&img, pol, Threshold::Auto, Some(d), 16);
            let faint = crate::detect::contrast::faint_levels(&lv).unwrap();
            let rect = Rect { x0: 0, y0: 0, x1: w, y1: h };
            let (mut f, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
            extract_runs(&img, &faint, rect, &mut f);
            extract_runs_within(&img, &lv, &f, &mut a);
            extract_runs_naive(&img, &lv, rect, &mut b);
            prop_assert_eq!(a, b);
        }

        #[test]
        fn stats_match_pixel_sums(w in 1u32..30, h in 1u32..30, seed in any::<u64>()) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let img = GrayImage::from_fn(w, h, |_, _| image::Luma([rng.gen()]));
            let lv = Levels::estimate(&img, Polarity::Dark, Threshold::Level(100), 16);
            let mut runs = Vec::new();
            extract_runs(&img, &lv, Rect { x0: 0, y0: 0, x1: w, y1: h }, &mut runs);
            let (labels, n) = label_runs(&runs);
            let blobs = blob_stats(&img, &runs, &labels, n);
            let lab = label_image(w, h, &runs, &labels);
            for (k, b) in blobs.iter().enumerate() {
                let mut area = 0u64;
                let (mut sx, mut sy, mut sxx, mut syy, mut sxy, mut g) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
                for y in 0..h {
                    for x in 0..w {
                        if lab[(y * w + x) as usize] == k as u32 + 1 {
                            let (xf, yf) = (x as f64, y as f64);
                            area += 1;
                            sx += xf; sy += yf; sxx += xf * xf; syy += yf * yf; sxy += xf * yf;
                            g += img.get_pixel(x, y)[0] as f64;
                        }
                    }
                }
                prop_assert_eq!(b.area, area);
                prop_assert!((b.sx - sx).abs() < 1e-9 && (b.sy - sy).abs() < 1e-9);
                prop_assert!((b.sxx - sxx).abs() < 1e-6 && (b.syy - syy).abs() < 1e-6 && (b.sxy - sxy).abs() < 1e-6);
                prop_assert!((b.grey_sum - g).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn single_pixel_and_empty_images() {
        let one = binary(1, 1, &[true]);
        assert_eq!(rle_labels(&one), vec![1]);
        let none = binary(3, 2, &[false; 6]);
        assert_eq!(rle_labels(&none), vec![0; 6]);
    }

    #[test]
    fn disk_circularity_is_near_one_and_a_bar_is_not() {
        let disk = GrayImage::from_fn(40, 40, |x, y| {
            let d = (x as f64 - 20.0).hypot(y as f64 - 20.0);
            image::Luma([if d < 10.0 { 0 } else { 255 }])
        });
        let bar = GrayImage::from_fn(40, 40, |x, y| {
            image::Luma([if (5..35).contains(&x) && (18..22).contains(&y) {
                0
            } else {
                255
            }])
        });
        let circ = |img: &GrayImage| {
            let lv = Levels::estimate(img, Polarity::Dark, Threshold::Level(128), 16);
            let mut runs = Vec::new();
            extract_runs(
                img,
                &lv,
                Rect {
                    x0: 0,
                    y0: 0,
                    x1: 40,
                    y1: 40,
                },
                &mut runs,
            );
            let (labels, n) = label_runs(&runs);
            assert_eq!(n, 1);
            blob_stats(img, &runs, &labels, n)[0].circularity()
        };
        assert!(circ(&disk) > 0.98, "{}", circ(&disk));
        assert!(circ(&bar) < 0.5, "{}", circ(&bar));
    }
}
