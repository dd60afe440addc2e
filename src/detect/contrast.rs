//! Candidates by local contrast at the target's scale (issue 24 point 1).
//!
//! A target is a disk that differs from the ring around it, whatever the
//! frame shows elsewhere. So the surround each pixel is measured against
//! is a grey-level closing (dark targets; an opening for light ones) with
//! a square element somewhat larger than the disk ([`element_px`]): the
//! closing fills every dark feature narrower than the element (a disk, a
//! narrow link) with the grey around it and leaves wider dark regions (a
//! table, a background) as they are. A disk inside a light link over a
//! near-black table is then measured against the link, a disk on a plain
//! table against the table, with one rule and no retry.
//!
//! The closing runs on a grid of cells of about a sixth of the disk
//! ([`cell_px`]): each cell holds its block's maximum (dark targets;
//! minimum for light ones), and the grid is dilated then eroded with the
//! van Herk / Gil-Werman running extremum ([`running_extremum`], three
//! comparisons per cell whatever the element's size; [`running_extremum_naive`]
//! is its reference, held equal by a proptest). The cells' surround becomes
//! a [`Levels`] map (one "tile" per cell, interpolated between cell
//! centres as the tiles are): a pixel is a candidate where it is darker
//! (lighter) than its surround by [`CONTRAST_FRACTION`] of the span from
//! the surround to black (white) and by six noise sigmas. The labels,
//! filters and the sub-pixel fit then run on these candidates, the fit's
//! background being the surround at the blob's centre: the disk's ring.
//!
//! ```
//! use modecap::detect::contrast::local_levels;
//! use modecap::rig::{Polarity, Threshold};
//! // a grey disk (90) in a light link (200) over a near-black table (28)
//! // wider than the element (74 px for 20 px disks)
//! let img = image::GrayImage::from_fn(120, 240, |x, y| {
//!     let d = (x as f64 - 60.0).hypot(y as f64 - 120.0);
//!     let in_link = (y as f64 - 120.0).abs() < 16.0;
//!     image::Luma([if d < 10.0 { 90 } else if in_link { 200 } else { 28 }])
//! });
//! let lv = local_levels(&img, Polarity::Dark, Threshold::Auto, Some(20.0), 60);
//! assert!(lv.is_foreground(90, 60, 120)); // the disk, against its link
//! assert!(!lv.is_foreground(28, 60, 5)); // the table, against itself
//! assert!(!lv.is_foreground(200, 40, 120)); // the link
//! ```

use super::threshold::{Levels, AUTO_NOISE_SIGMAS};
use crate::rig::{Polarity, Threshold};
use image::GrayImage;

/// Fraction of the span from the surround to black (dark targets) or to
/// white (light ones) by which a candidate pixel differs from its
/// surround: half, the rule of the tiles' automatic level
/// ([`super::threshold::AUTO_SPAN_FRACTION`]), so that a link or bar
/// narrower than the element and darker than its table by less than half
/// (a bar of 0.6 of the table's grey, a link of 150 over 200) is never a
/// candidate at this level. A disk lighter than half its ring (120 in a
/// link of 190, 0.37 of the span) is a candidate at
/// [`FAINT_CONTRAST_FRACTION`], where its shape decides ([`super::faint`]).
pub(crate) const CONTRAST_FRACTION: f32 = 0.5;

/// The fainter candidate level's fraction of the span ([`faint_levels`]):
/// a quarter, so that the issue's lightest disk (120 in a link of 190,
/// 0.37 of the span) is a candidate with 23 grey levels to spare (9 noise
/// sigmas at 2.5), 15 where vignetting leaves 0.65 of the light, and the
/// region is still inside the disk's half-depth contour (0.18 of the
/// span), as the sub-pixel fit's extent test expects.
pub(crate) const FAINT_CONTRAST_FRACTION: f32 = 0.25;

/// The expected diameter when the rig gives none, px (the element is then
/// [`element_px`] of it).
pub(crate) const DEFAULT_DIAMETER_PX: f64 = 40.0;

/// The side of the closing's square element for targets of `diameter_px`:
/// 3.5 diameters and 4 px, so that it fills the disk from its ring and a
/// dark blob a few times a target's size (a distractor, which is then a
/// candidate rejected as too large, not the caps a smaller square leaves
/// of it).
pub(crate) fn element_px(diameter_px: f64) -> f64 {
    3.5 * diameter_px + 4.0
}

/// The side of a grid cell, px: a sixth of the diameter (at least 1, at
/// most 16), so that the cells resolve a rim of a quarter diameter.
pub(crate) fn cell_px(diameter_px: f64) -> u32 {
    ((diameter_px / 6.0).floor() as u32).clamp(1, 16)
}

/// `out[i]` = the maximum (`max`) or minimum of `src[i - half ..= i + half]`
/// (the indices inside `src`), by van Herk / Gil-Werman: the window's
/// extremum from a forward prefix and a backward suffix within blocks of
/// the window's length, three comparisons per element whatever `half` is.
#[cfg(test)]
pub(crate) fn running_extremum(src: &[u8], half: usize, max: bool, out: &mut Vec<u8>) {
    if max {
        extremum::<true>(src, half, out)
    } else {
        extremum::<false>(src, half, out)
    }
}

/// [`running_extremum`] for one kind (the comparison chosen at compile
/// time): blocks of the window's length `w` from the start of `src`;
/// `g` the extremum from a block's start to each index, `h` from each
/// index to its block's end (or the end of `src`). A window
/// `[lo, hi]` (clamped to `src`) spans at most two blocks, so its
/// extremum is `op(h[lo], g[hi])` across two blocks; within one, `g[hi]`
/// from the block's start or `h[lo]` to its end.
#[cfg(test)]
fn extremum<const MAX: bool>(src: &[u8], half: usize, out: &mut Vec<u8>) {
    let (mut g, mut h) = (Vec::new(), Vec::new());
    extremum_with::<MAX>(src, half, out, &mut g, &mut h)
}

/// [`extremum`] with its prefix and suffix buffers `g`, `h` given (reused
/// from row to row).
fn extremum_with<const MAX: bool>(
    src: &[u8],
    half: usize,
    out: &mut Vec<u8>,
    g: &mut Vec<u8>,
    h: &mut Vec<u8>,
) {
    let n = src.len();
    out.clear();
    if n == 0 {
        return;
    }
    let op = |a: u8, b: u8| if MAX { a.max(b) } else { a.min(b) };
    let w = 2 * half + 1;
    g.clear();
    g.resize(n, 0);
    h.clear();
    h.resize(n, 0);
    for (gb, sb) in g.chunks_mut(w).zip(src.chunks(w)) {
        let mut m = sb[0];
        for (o, &v) in gb.iter_mut().zip(sb) {
            m = op(m, v);
            *o = m;
        }
    }
    for (hb, sb) in h.chunks_mut(w).zip(src.chunks(w)) {
        let mut m = sb[sb.len() - 1];
        for (o, &v) in hb.iter_mut().zip(sb).rev() {
            m = op(m, v);
            *o = m;
        }
    }
    let at = |i: usize| {
        let (lo, hi) = (i.saturating_sub(half), (i + half).min(n - 1));
        if lo / w != hi / w {
            op(h[lo], g[hi])
        } else if lo == 0 {
            g[hi]
        } else {
            // one block, not from its start: it ends at the block's end
            // (a whole block, or the last one cut by the end of `src`)
            h[lo]
        }
    };
    // the windows inside `src` on both sides (half < i < n - half): `w`
    // long, so either across two blocks or one whole block, where
    // `h[lo]` and `g[hi]` are both the block's extremum; either way
    // `op(h[lo], g[hi])`, with no division (element-wise over two
    // slices, which the compiler vectorises)
    let (a, b) = (
        (half + 1).min(n),
        n.saturating_sub(half).max(half + 1).min(n),
    );
    out.extend((0..a).map(at));
    out.extend(
        h[a - half.min(a)..]
            .iter()
            .zip(&g[(a + half).min(n)..])
            .take(b - a)
            .map(|(&x, &y)| op(x, y)),
    );
    out.extend((b..n).map(at));
}

/// The running extremum of a `w` x `h` row-major array over a
/// (2 half + 1)-square (windows clamped to the array): each row by
/// [`running_extremum`], then the columns by the same van Herk / Gil-Werman
/// blocks taken a whole row at a time (element-wise over rows, which the
/// compiler vectorises; no column is gathered). [`square_extremum_naive`]
/// is its reference.
pub(crate) fn square_extremum_2d(
    src: &[u8],
    w: usize,
    h: usize,
    half: usize,
    max: bool,
) -> Vec<u8> {
    let mut out = Vec::new();
    square_extremum_2d_into(
        src,
        w,
        h,
        half,
        max,
        &mut SquareScratch::default(),
        &mut out,
    );
    out
}

/// The buffers of [`square_extremum_2d_into`], kept from call to call.
#[derive(Debug, Default)]
pub(crate) struct SquareScratch {
    rows: Vec<u8>,
    line: Vec<u8>,
    g: Vec<u8>,
    h: Vec<u8>,
    vg: Vec<u8>,
    vs: Vec<u8>,
}

/// [`square_extremum_2d`] into `out`, with its buffers in `scratch`.
pub(crate) fn square_extremum_2d_into(
    src: &[u8],
    w: usize,
    h: usize,
    half: usize,
    max: bool,
    scratch: &mut SquareScratch,
    out: &mut Vec<u8>,
) {
    if max {
        square_2d::<true>(src, w, h, half, scratch, out)
    } else {
        square_2d::<false>(src, w, h, half, scratch, out)
    }
}

fn square_2d<const MAX: bool>(
    src: &[u8],
    w: usize,
    h: usize,
    half: usize,
    sc: &mut SquareScratch,
    out: &mut Vec<u8>,
) {
    out.clear();
    let n = w * h;
    if n == 0 {
        return;
    }
    sc.rows.clear();
    sc.rows.reserve(n);
    for r in src[..n].chunks(w) {
        extremum_with::<MAX>(r, half, &mut sc.line, &mut sc.g, &mut sc.h);
        sc.rows.extend_from_slice(&sc.line);
    }
    vertical::<MAX>(&sc.rows, w, h, half, &mut sc.vg, &mut sc.vs, out)
}

/// Each column's running extremum over 2 half + 1 rows, by whole rows:
/// `g` the extremum from a block of rows' start, `s` to its end.
fn vertical<const MAX: bool>(
    src: &[u8],
    w: usize,
    h: usize,
    half: usize,
    g: &mut Vec<u8>,
    s: &mut Vec<u8>,
    out: &mut Vec<u8>,
) {
    let op = |a: &mut u8, b: u8| *a = if MAX { (*a).max(b) } else { (*a).min(b) };
    let bw = 2 * half + 1;
    g.clear();
    g.extend_from_slice(src);
    s.clear();
    s.extend_from_slice(src);
    for y in 0..h {
        if y % bw != 0 {
            let (done, rest) = g.split_at_mut(y * w);
            let prev = &done[(y - 1) * w..];
            rest[..w].iter_mut().zip(prev).for_each(|(a, &b)| op(a, b));
        }
    }
    for y in (0..h).rev() {
        if y % bw != bw - 1 && y + 1 < h {
            let (head, after) = s.split_at_mut((y + 1) * w);
            let next = &after[..w];
            head[y * w..]
                .iter_mut()
                .zip(next)
                .for_each(|(a, &b)| op(a, b));
        }
    }
    out.clear();
    out.resize(w * h, 0);
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(half), (y + half).min(h - 1));
        let o = &mut out[y * w..(y + 1) * w];
        if lo / bw != hi / bw {
            o.copy_from_slice(&s[lo * w..(lo + 1) * w]);
            o.iter_mut()
                .zip(&g[hi * w..(hi + 1) * w])
                .for_each(|(a, &b)| op(a, b));
        } else if lo == 0 {
            o.copy_from_slice(&g[hi * w..(hi + 1) * w]);
        } else {
            o.copy_from_slice(&s[lo * w..(lo + 1) * w]);
        }
    }
}

/// The reference of [`square_extremum_2d`]: rows, then each column
/// gathered, by [`running_extremum_naive`].
#[cfg(test)]
pub(crate) fn square_extremum_naive(
    src: &[u8],
    w: usize,
    h: usize,
    half: usize,
    max: bool,
) -> Vec<u8> {
    let mut rows = Vec::with_capacity(w * h);
    let mut line = Vec::new();
    for r in src[..w * h].chunks(w.max(1)) {
        running_extremum_naive(r, half, max, &mut line);
        rows.extend_from_slice(&line);
    }
    let mut out = rows.clone();
    let mut col = Vec::with_capacity(h);
    for x in 0..w {
        col.clear();
        col.extend((0..h).map(|y| rows[y * w + x]));
        running_extremum_naive(&col, half, max, &mut line);
        for (y, &v) in line.iter().enumerate() {
            out[y * w + x] = v;
        }
    }
    out
}

/// The reference of [`running_extremum`]: each window scanned.
#[cfg(test)]
pub(crate) fn running_extremum_naive(src: &[u8], half: usize, max: bool, out: &mut Vec<u8>) {
    out.clear();
    let n = src.len();
    out.extend((0..n).map(|i| {
        let w = &src[i.saturating_sub(half)..(i + half + 1).min(n)];
        if max {
            *w.iter().max().unwrap_or(&0)
        } else {
            *w.iter().min().unwrap_or(&255)
        }
    }));
}

/// A grid of `cols` x `rows` cells (row-major).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Grid {
    pub(crate) cols: usize,
    pub(crate) rows: usize,
    pub(crate) cells: Vec<u8>,
}

/// Each `cell` x `cell` block's maximum (`max`) or minimum: the block's
/// rows folded element by element (a vector max or min), then each
/// block's columns.
pub(crate) fn pool(img: &GrayImage, cell: u32, max: bool) -> Grid {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let c = cell.max(1) as usize;
    let (cols, rows) = (w.div_ceil(c), h.div_ceil(c));
    let id = if max { 0u8 } else { 255u8 };
    let mut cells = vec![id; cols * rows];
    let raw = img.as_raw();
    let mut acc = vec![id; w];
    for cy in 0..rows {
        acc.fill(id);
        for y in cy * c..((cy + 1) * c).min(h) {
            let row = &raw[y * w..(y + 1) * w];
            if max {
                acc.iter_mut().zip(row).for_each(|(a, &v)| *a = (*a).max(v));
            } else {
                acc.iter_mut().zip(row).for_each(|(a, &v)| *a = (*a).min(v));
            }
        }
        let out = &mut cells[cy * cols..(cy + 1) * cols];
        for (o, block) in out.iter_mut().zip(acc.chunks(c)) {
            *o = if max {
                block.iter().fold(0u8, |m, &v| m.max(v))
            } else {
                block.iter().fold(255u8, |m, &v| m.min(v))
            };
        }
    }
    Grid { cols, rows, cells }
}

/// The grid's running extremum over a (2 half + 1)-cell square
/// ([`square_extremum_2d`]).
fn square_extremum(g: &Grid, half: usize, max: bool) -> Grid {
    Grid {
        cols: g.cols,
        rows: g.rows,
        cells: square_extremum_2d(&g.cells, g.cols, g.rows, half, max),
    }
}

/// The closing (dark targets) or opening (light) of the grid with a
/// (2 half + 1)-cell square.
pub(crate) fn close_grid(g: &Grid, half: usize, polarity: Polarity) -> Grid {
    let dark = polarity == Polarity::Dark;
    square_extremum(&square_extremum(g, half, dark), half, !dark)
}

/// The candidate level of a surround `s` (see [`CONTRAST_FRACTION`]).
pub(crate) fn candidate_level(polarity: Polarity, s: f32, noise_sigma: f32) -> f32 {
    level_at_fraction(polarity, s, noise_sigma, CONTRAST_FRACTION)
}

/// The level `fraction` of the span from a surround `s` to black (dark
/// targets) or white, and at least six noise sigmas from it.
fn level_at_fraction(polarity: Polarity, s: f32, noise_sigma: f32, fraction: f32) -> f32 {
    let floor = AUTO_NOISE_SIGMAS * noise_sigma;
    match polarity {
        Polarity::Dark => s - (fraction * s).max(floor),
        Polarity::Light => s + (fraction * (255.0 - s)).max(floor),
    }
}

/// The same surround's levels at [`FAINT_CONTRAST_FRACTION`] (see
/// [`super::faint`]); `None` for a fixed threshold.
pub(crate) fn faint_levels(levels: &Levels) -> Option<Levels> {
    if levels.fixed.is_some() {
        return None;
    }
    let level = levels
        .background
        .iter()
        .map(|&s| {
            level_at_fraction(
                levels.polarity,
                s,
                levels.noise_sigma,
                FAINT_CONTRAST_FRACTION,
            )
        })
        .collect();
    Some(Levels {
        level,
        ..levels.clone()
    })
}

/// The levels of `img` for targets of `diameter_px` (the rig's, else
/// [`DEFAULT_DIAMETER_PX`]): the noise from the tiles of
/// [`Levels::estimate`] (`tile_px`), the surround from the closing of the
/// cell grid. A fixed threshold is kept as it is.
pub fn local_levels(
    img: &GrayImage,
    polarity: Polarity,
    threshold: Threshold,
    diameter_px: Option<f64>,
    tile_px: u32,
) -> Levels {
    let base = Levels::estimate(img, polarity, threshold, tile_px);
    if base.fixed.is_some() || img.width() == 0 || img.height() == 0 {
        return base;
    }
    let d = diameter_px.unwrap_or(DEFAULT_DIAMETER_PX).max(2.0);
    let cell = cell_px(d);
    let grid = pool(img, cell, polarity == Polarity::Dark);
    let half = ((0.5 * element_px(d)) / cell as f64).ceil() as usize;
    let closed = close_grid(&grid, half, polarity);
    let background: Vec<f32> = closed.cells.iter().map(|&v| v as f32).collect();
    let level = background
        .iter()
        .map(|&s| candidate_level(polarity, s, base.noise_sigma))
        .collect();
    Levels {
        polarity,
        tile_px: cell,
        tiles_x: closed.cols as u32,
        tiles_y: closed.rows as u32,
        background,
        level,
        noise_sigma: base.noise_sigma,
        fixed: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The running extremum agrees with the window scanned.
        #[test]
        fn running_extremum_matches_the_naive_scan(
            src in proptest::collection::vec(any::<u8>(), 0..80),
            half in 0usize..12,
            max in any::<bool>(),
        ) {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            running_extremum(&src, half, max, &mut a);
            running_extremum_naive(&src, half, max, &mut b);
            prop_assert_eq!(a, b);
        }

        /// The square extremum by whole rows agrees with the columns
        /// gathered and scanned.
        #[test]
        fn square_extremum_matches_the_naive_scan(
            w in 0usize..40, h in 0usize..40, half in 0usize..10,
            max in any::<bool>(), seed in any::<u64>(), sparse in any::<bool>(),
        ) {
            let mut s = seed | 1;
            let src: Vec<u8> = (0..w * h).map(|_| {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                if sparse { (s % 7 == 0) as u8 } else { (s % 256) as u8 }
            }).collect();
            prop_assert_eq!(
                square_extremum_2d(&src, w, h, half, max),
                square_extremum_naive(&src, w, h, half, max)
            );
        }

        /// The grid's closing is at least the grid (dark) and at most it
        /// for the opening (light), and the pooled cells hold their
        /// blocks' extremes.
        #[test]
        fn closing_bounds_the_grid(
            w in 1u32..30, h in 1u32..20, cell in 1u32..5, half in 0usize..4,
            seed in any::<u64>(), dark in any::<bool>(),
        ) {
            let mut s = seed | 1;
            let img = GrayImage::from_fn(w, h, |_, _| {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                image::Luma([(s % 256) as u8])
            });
            let g = pool(&img, cell, dark);
            for (i, &v) in g.cells.iter().enumerate() {
                let (cx, cy) = ((i % g.cols) as u32 * cell, (i / g.cols) as u32 * cell);
                let vals: Vec<u8> = (cy..(cy + cell).min(h))
                    .flat_map(|y| (cx..(cx + cell).min(w)).map(move |x| (x, y)))
                    .map(|(x, y)| img.get_pixel(x, y)[0])
                    .collect();
                let e = if dark { *vals.iter().max().unwrap() } else { *vals.iter().min().unwrap() };
                prop_assert_eq!(v, e);
            }
            let pol = if dark { Polarity::Dark } else { Polarity::Light };
            let c = close_grid(&g, half, pol);
            for (a, b) in c.cells.iter().zip(&g.cells) {
                let ok = if dark { a >= b } else { a <= b };
                prop_assert!(ok, "closed {} vs {}", a, b);
            }
        }
    }

    #[test]
    fn a_disk_narrower_than_the_element_is_filled_and_a_wide_region_is_not() {
        // a dark disk (d 20) in a light band over a dark table that is
        // wider (104 px above and below the band) than the element (74 px)
        let img = GrayImage::from_fn(160, 240, |x, y| {
            let d = (x as f64 - 80.0).hypot(y as f64 - 120.0);
            let band = (y as f64 - 120.0).abs() < 16.0;
            image::Luma([if d < 10.0 {
                80
            } else if band {
                200
            } else {
                28
            }])
        });
        let lv = local_levels(&img, Polarity::Dark, Threshold::Auto, Some(20.0), 60);
        assert!((lv.background_at(80.0, 120.0) - 200.0).abs() < 1.0);
        assert!((lv.background_at(80.0, 5.0) - 28.0).abs() < 1.0);
        let mask = lv.mask(&img);
        let fg = |x: u32, y: u32| mask[(y * 160 + x) as usize];
        assert!(fg(80, 120) && fg(72, 120) && !fg(92, 120));
        assert!(!fg(10, 10) && !fg(40, 120));
    }
}
