//! Faint disks (issue 24 point 4: disks of 80-120 inside links of
//! 190-225): which level a candidate region is taken at, by its shape.
//!
//! The candidate level of [`super::contrast`] asks a pixel to be darker
//! (lighter) than its surround by half the span to black (white): a bar or
//! a link of 0.6 of its table's grey is then never a candidate, nor is a
//! disk of 120 in a link of 190 (0.37 of the span). Contrast alone cannot
//! tell the two apart; shape can. So the candidates are also taken at a
//! fainter level ([`super::contrast::FAINT_CONTRAST_FRACTION`]), where both
//! are, and labelled and split the same way. A region of the faint level
//! replaces what the strict level found inside it when it is
//! *target-shaped* ([`is_target_shaped`]: the area of 0.4-1.6 expected
//! disks, the circularity of a disk) and the strict level holds no
//! target-shaped region overlapping it, or the strict level's cut of it is
//! noise ([`MAX_HOLE_FRACTION`]: holes deep inside it). A bar, a link, a disk with a bar
//! attached, or a table region is not target-shaped at the faint level and
//! stays as the strict level has it; a disk the strict level found (a
//! target-shaped region inside the faint one) stays as it is today. Only a
//! disk the strict level misses or leaves in specks becomes its faint
//! region. One pass, both levels, for every scene; [`choose_naive`] (by
//! pixels) is the reference of [`choose`] (by runs), held equal by a
//! proptest.

use super::label::Run;
use std::f64::consts::PI;

/// The smallest area of a target-shaped region, in expected disks.
pub const MIN_AREA_DISKS: f64 = 0.4;
/// The largest area of a target-shaped region, in expected disks.
pub const MAX_AREA_DISKS: f64 = 1.6;
/// The smallest moment circularity of a target-shaped region (that of
/// [`super::filter::FilterConfig`]'s test without a count).
pub const MIN_CIRCULARITY: f64 = 0.75;

/// Area and second-moment sums of one region (pixel centres).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    pub area_px: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
}

impl Moments {
    /// Add the pixels `x0..x1` of row `y`.
    fn add_run(&mut self, r: &Run) {
        let n = (r.x1 - r.x0) as f64;
        let (a, b) = (r.x0 as f64, r.x1 as f64 - 1.0);
        // sum of x and of x^2 over a..=b
        let s2 = |k: f64| k * (k + 1.0) * (2.0 * k + 1.0) / 6.0;
        let y = r.y as f64;
        self.area_px += n;
        self.sx += 0.5 * n * (a + b);
        self.sxx += s2(b) - s2(a - 1.0);
        self.sy += n * y;
        self.syy += n * y * y;
    }

    /// Add one pixel.
    fn add_pixel(&mut self, x: u32, y: u32) {
        self.add_run(&Run {
            y,
            x0: x,
            x1: x + 1,
        })
    }

    /// Moment circularity, A^2 / (2 pi J) (J the polar moment about the
    /// centroid, each pixel's own 1/6 included), as
    /// [`super::label::Blob::circularity`]: 1 for a disk.
    pub fn circularity(&self) -> f64 {
        let a = self.area_px;
        if a <= 0.0 {
            return 0.0;
        }
        let (cx, cy) = (self.sx / a, self.sy / a);
        let j = a * (self.sxx / a - cx * cx + self.syy / a - cy * cy + 1.0 / 6.0);
        if j <= 0.0 {
            return 0.0;
        }
        (a * a / (2.0 * PI * j)).min(1.0)
    }
}

/// Whether a region could be one target of `diameter_px`: its area
/// [`MIN_AREA_DISKS`]-[`MAX_AREA_DISKS`] disks, its circularity at least
/// [`MIN_CIRCULARITY`].
pub fn is_target_shaped(m: &Moments, diameter_px: f64) -> bool {
    let disk = PI * diameter_px * diameter_px / 4.0;
    m.area_px >= MIN_AREA_DISKS * disk
        && m.area_px <= MAX_AREA_DISKS * disk
        && m.circularity() >= MIN_CIRCULARITY
}

fn moments(runs: &[Run], labels: &[u32], n: usize) -> Vec<Moments> {
    let mut m = vec![Moments::default(); n];
    for (r, &l) in runs.iter().zip(labels) {
        if let Some(x) = m.get_mut(l as usize) {
            x.add_run(r);
        }
    }
    m
}

/// `(y, x0)` order of runs.
fn before(a: &Run, b: &Run) -> bool {
    (a.y, a.x1) <= (b.y, b.x0)
}

/// Each pair of overlapping runs of `a` and `b` (both row-major, each
/// without overlaps of its own), by their indices.
fn overlaps(a: &[Run], b: &[Run], mut f: impl FnMut(usize, usize)) {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if before(&a[i], &b[j]) {
            i += 1;
        } else if before(&b[j], &a[i]) {
            j += 1;
        } else {
            f(i, j);
            if a[i].x1 <= b[j].x1 {
                i += 1;
            } else {
                j += 1;
            }
        }
    }
}

/// The runs of `runs` (row-major, labelled) minus the pixels of `cut`
/// (row-major, without overlaps), each remnant with its run's label.
fn subtract(runs: &[Run], labels: &[u32], cut: &[Run], out: &mut Vec<(Run, u32)>) {
    let mut j = 0;
    for (r, &l) in runs.iter().zip(labels) {
        while j < cut.len() && (cut[j].y < r.y || (cut[j].y == r.y && cut[j].x1 <= r.x0)) {
            j += 1;
        }
        let mut x = r.x0;
        let mut k = j;
        while k < cut.len() && cut[k].y == r.y && cut[k].x0 < r.x1 {
            if cut[k].x0 > x {
                out.push((
                    Run {
                        y: r.y,
                        x0: x,
                        x1: cut[k].x0,
                    },
                    l,
                ));
            }
            x = x.max(cut[k].x1);
            k += 1;
        }
        if x < r.x1 {
            out.push((
                Run {
                    y: r.y,
                    x0: x,
                    x1: r.x1,
                },
                l,
            ));
        }
    }
}

/// The largest share of a faint region's pixels that may lie deep inside
/// it ([`HOLE_DEPTH_PX`] or more from its edge) and outside the strict
/// level's regions: more, and the strict level's cut of it is noise (a
/// disk at half the span: 95 in a link of 190), not a disk's solid core,
/// and the faint region is taken even where a strict region in it is
/// target-shaped. A disk the strict level finds has no such pixels (its
/// strict region ends within 1-2 px of the faint one's edge, and its
/// interior is several noise sigmas below the level).
pub const MAX_HOLE_FRACTION: f64 = 0.05;

/// How deep inside a faint region a pixel must be to count as a hole, px.
pub const HOLE_DEPTH_PX: usize = 2;

/// The buffers of [`is_holed`], kept from region to region and from frame
/// to frame (one set per thread).
#[derive(Debug, Default)]
struct HoleScratch {
    mask: Vec<u8>,
    core: Vec<u8>,
    barrier: Vec<bool>,
    open: Vec<bool>,
    stack: Vec<usize>,
    square: super::contrast::SquareScratch,
}

thread_local! {
    static HOLE_SCRATCH: std::cell::RefCell<HoleScratch> =
        std::cell::RefCell::new(HoleScratch::default());
}

/// The pixels of a `w` x `h` box that a 4-connected path of pixels not in
/// `barrier` joins to the box's edge, into `open` (`stack` the flood's):
/// the outside of the strict pixels. A non-strict pixel it does not reach
/// is enclosed by them: a hole in the strict cut, not the rim between a
/// solid strict disk and its wider faint region (a blurred edge puts the
/// faint level 2 px and more outside the strict one).
fn open_to_outside(
    barrier: &[bool],
    w: usize,
    h: usize,
    open: &mut Vec<bool>,
    stack: &mut Vec<usize>,
) {
    open.clear();
    open.resize(w * h, false);
    stack.clear();
    for i in 0..w * h {
        let (x, y) = (i % w, i / w);
        if (x == 0 || y == 0 || x + 1 == w || y + 1 == h) && !barrier[i] {
            open[i] = true;
            stack.push(i);
        }
    }
    while let Some(i) = stack.pop() {
        let (x, y) = (i % w, i / w);
        let mut visit = |j: usize| {
            if !barrier[j] && !open[j] {
                open[j] = true;
                stack.push(j);
            }
        };
        if x > 0 {
            visit(i - 1);
        }
        if x + 1 < w {
            visit(i + 1);
        }
        if y > 0 {
            visit(i - w);
        }
        if y + 1 < h {
            visit(i + w);
        }
    }
}

/// Whether the faint region `own` (its runs) is holed by its strict
/// pixels `strict` (runs inside it): more than [`MAX_HOLE_FRACTION`] of
/// its pixels at least [`HOLE_DEPTH_PX`] inside its edge (their square of
/// 2 [`HOLE_DEPTH_PX`] + 1 wholly in the region) are not strict and are
/// enclosed by strict pixels ([`open_to_outside`], in its box padded by
/// the depth). Its buffers are the thread's [`HoleScratch`].
fn is_holed(own: &[Run], strict: &[Run]) -> bool {
    let Some(y0) = own.iter().map(|r| r.y).min() else {
        return false;
    };
    let d = HOLE_DEPTH_PX;
    let x0 = own.iter().map(|r| r.x0).min().unwrap_or(0) as usize;
    let x1 = own.iter().map(|r| r.x1).max().unwrap_or(0) as usize;
    let y1 = own.iter().map(|r| r.y).max().unwrap_or(0) as usize + 1;
    // the box padded by the depth, so that the erosion sees its outside
    let (w, h) = (x1 - x0 + 2 * d, y1 - y0 as usize + 2 * d);
    let at = |x: u32, y: u32| (y as usize - y0 as usize + d) * w + x as usize - x0 + d;
    HOLE_SCRATCH.with(|sc| {
        let sc = &mut *sc.borrow_mut();
        sc.mask.clear();
        sc.mask.resize(w * h, 0);
        for r in own {
            sc.mask[at(r.x0, r.y)..at(r.x1, r.y)].fill(1);
        }
        super::contrast::square_extremum_2d_into(
            &sc.mask,
            w,
            h,
            d,
            false,
            &mut sc.square,
            &mut sc.core,
        );
        sc.barrier.clear();
        sc.barrier.resize(w * h, false);
        for r in strict {
            if r.x0 < r.x1 {
                sc.barrier[at(r.x0, r.y)..at(r.x1, r.y)].fill(true);
            }
        }
        open_to_outside(&sc.barrier, w, h, &mut sc.open, &mut sc.stack);
        let holes = (0..w * h)
            .filter(|&i| sc.core[i] == 1 && !sc.barrier[i] && !sc.open[i])
            .count();
        let area: usize = own.iter().map(|r| (r.x1 - r.x0) as usize).sum();
        holes as f64 > MAX_HOLE_FRACTION * area as f64
    })
}

/// Labelled runs: the runs (row-major), their labels, the number of labels.
pub type Labelled = (Vec<Run>, Vec<u32>, usize);

/// Which of the faint level's regions replace the strict level's (see the
/// module's text), for targets of `diameter_px`. Returns the strict
/// regions unchanged when no faint region is chosen; else the strict
/// regions less the chosen faint ones' pixels (a region left empty
/// dropped), then the chosen faint regions, labelled 0.. in that order,
/// runs row-major.
pub fn choose(strict: Labelled, faint: Labelled, diameter_px: f64) -> Labelled {
    let (s_runs, s_labels, s_n) = strict;
    let (f_runs, f_labels, f_n) = faint;
    let s_ok: Vec<bool> = moments(&s_runs, &s_labels, s_n)
        .iter()
        .map(|m| is_target_shaped(m, diameter_px))
        .collect();
    let mut chosen: Vec<bool> = moments(&f_runs, &f_labels, f_n)
        .iter()
        .map(|m| is_target_shaped(m, diameter_px))
        .collect();
    if !chosen.iter().any(|&c| c) {
        return (s_runs, s_labels, s_n);
    }
    let shaped = chosen.clone();
    let mut blocked = vec![false; f_n];
    // each faint region's strict pixels (the overlaps), for its holes
    let mut strict_in: Vec<Vec<Run>> = vec![Vec::new(); f_n];
    overlaps(&f_runs, &s_runs, |i, j| {
        let l = f_labels[i] as usize;
        if s_ok[s_labels[j] as usize] {
            blocked[l] = true;
        }
        if shaped[l] {
            let (a, b) = (f_runs[i], s_runs[j]);
            strict_in[l].push(Run {
                y: a.y,
                x0: a.x0.max(b.x0),
                x1: a.x1.min(b.x1),
            });
        }
    });
    let mut own: Vec<Vec<Run>> = vec![Vec::new(); f_n];
    for (r, &l) in f_runs.iter().zip(&f_labels) {
        if blocked[l as usize] && shaped[l as usize] {
            own[l as usize].push(*r);
        }
    }
    for l in 0..f_n {
        if blocked[l] && shaped[l] {
            chosen[l] = is_holed(&own[l], &strict_in[l]);
        }
    }
    if !chosen.iter().any(|&c| c) {
        return (s_runs, s_labels, s_n);
    }
    let cut: Vec<Run> = f_runs
        .iter()
        .zip(&f_labels)
        .filter(|(_, &l)| chosen[l as usize])
        .map(|(r, _)| *r)
        .collect();
    let mut tagged = Vec::with_capacity(s_runs.len() + cut.len());
    subtract(&s_runs, &s_labels, &cut, &mut tagged);
    let s_total = s_n as u32;
    tagged.extend(
        f_runs
            .iter()
            .zip(&f_labels)
            .filter(|(_, &l)| chosen[l as usize])
            .map(|(r, &l)| (*r, s_total + l)),
    );
    tagged.sort_by_key(|(r, _)| (r.y, r.x0));
    let mut ids = vec![u32::MAX; s_n + f_n];
    for (_, l) in &tagged {
        ids[*l as usize] = 0;
    }
    let mut next = 0u32;
    for id in ids.iter_mut().filter(|id| **id == 0) {
        *id = next;
        next += 1;
    }
    let labels = tagged.iter().map(|(_, l)| ids[*l as usize]).collect();
    let runs = tagged.into_iter().map(|(r, _)| r).collect();
    (runs, labels, next as usize)
}

/// The reference of [`choose`], by pixels of a `w` x `h` box: each pixel's
/// region in the result as `(false, strict label)` or `(true, faint
/// label)`, `None` outside every region.
pub fn choose_naive(
    strict: &[Option<u32>],
    faint: &[Option<u32>],
    w: usize,
    diameter_px: f64,
) -> Vec<Option<(bool, u32)>> {
    let shaped = |map: &[Option<u32>]| {
        let n = map
            .iter()
            .flatten()
            .map(|&l| l as usize + 1)
            .max()
            .unwrap_or(0);
        let mut m = vec![Moments::default(); n];
        for (i, l) in map.iter().enumerate() {
            if let Some(l) = l {
                m[*l as usize].add_pixel((i % w) as u32, (i / w) as u32);
            }
        }
        m.iter()
            .map(|m| is_target_shaped(m, diameter_px))
            .collect::<Vec<bool>>()
    };
    let (s_ok, mut chosen) = (shaped(strict), shaped(faint));
    let mut blocked = vec![false; chosen.len()];
    for (s, f) in strict.iter().zip(faint) {
        if let (Some(s), Some(f)) = (s, f) {
            if s_ok[*s as usize] {
                blocked[*f as usize] = true;
            }
        }
    }
    // each faint region's area and its holes: pixels not strict whose
    // square of 2 HOLE_DEPTH_PX + 1 lies wholly in the region and that no
    // 4-connected path of pixels outside the region's strict pixels joins
    // to the edge of the region's box padded by HOLE_DEPTH_PX
    let h = faint.len() / w.max(1);
    let d = HOLE_DEPTH_PX as i64;
    let mut area = vec![0usize; chosen.len()];
    let mut holes = vec![0usize; chosen.len()];
    let bbox = boxes_naive(faint, w, chosen.len());
    let enclosed =
        |f: u32, x: i64, y: i64| enclosed_naive(strict, faint, w, bbox[f as usize], f, (x, y));
    for (i, f) in faint.iter().enumerate() {
        let Some(f) = f else { continue };
        area[*f as usize] += 1;
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        let deep = (-d..=d).all(|dy| {
            (-d..=d).all(|dx| {
                let (xx, yy) = (x + dx, y + dy);
                xx >= 0
                    && yy >= 0
                    && (xx as usize) < w
                    && (yy as usize) < h
                    && faint[yy as usize * w + xx as usize] == Some(*f)
            })
        });
        if deep && strict[i].is_none() && enclosed(*f, x, y) {
            holes[*f as usize] += 1;
        }
    }
    for (k, c) in chosen.iter_mut().enumerate() {
        if blocked[k] && holes[k] as f64 <= MAX_HOLE_FRACTION * area[k] as f64 {
            *c = false;
        }
    }
    strict
        .iter()
        .zip(faint)
        .map(|(s, f)| match (s, f) {
            (_, Some(f)) if chosen[*f as usize] => Some((true, *f)),
            (Some(s), _) => Some((false, *s)),
            _ => None,
        })
        .collect()
}

/// Each of the `n` regions' box (x0, y0, x1, y1, inclusive) in the label
/// map `map` of width `w`.
fn boxes_naive(map: &[Option<u32>], w: usize, n: usize) -> Vec<(i64, i64, i64, i64)> {
    let mut bbox = vec![(i64::MAX, i64::MAX, i64::MIN, i64::MIN); n];
    for (i, f) in map.iter().enumerate() {
        if let Some(f) = f {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            let b = &mut bbox[*f as usize];
            *b = (b.0.min(x), b.1.min(y), b.2.max(x), b.3.max(y));
        }
    }
    bbox
}

/// [`choose_naive`]'s hole test: whether the pixel `at` of faint region
/// `f` (box `bbox`, x0 y0 x1 y1) is cut off from the edge of its box padded
/// by [`HOLE_DEPTH_PX`] by the region's strict pixels (4-connected flood).
fn enclosed_naive(
    strict: &[Option<u32>],
    faint: &[Option<u32>],
    w: usize,
    bbox: (i64, i64, i64, i64),
    f: u32,
    at: (i64, i64),
) -> bool {
    let h = faint.len() / w.max(1);
    let d = HOLE_DEPTH_PX as i64;
    let (x0, y0, x1, y1) = (bbox.0 - d, bbox.1 - d, bbox.2 + d, bbox.3 + d);
    let barrier = |xx: i64, yy: i64| {
        xx >= 0
            && yy >= 0
            && (xx as usize) < w
            && (yy as usize) < h
            && faint[yy as usize * w + xx as usize] == Some(f)
            && strict[yy as usize * w + xx as usize].is_some()
    };
    let mut seen = std::collections::HashSet::new();
    let mut stack = vec![at];
    seen.insert(at);
    while let Some((px, py)) = stack.pop() {
        if px == x0 || py == y0 || px == x1 || py == y1 {
            return false;
        }
        for q in [(px - 1, py), (px + 1, py), (px, py - 1), (px, py + 1)] {
            if !barrier(q.0, q.1) && seen.insert(q) {
                stack.push(q);
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The runs and labels of a label map (row-major, one run per
    /// maximal stretch of one label).
    fn runs_of(map: &[Option<u32>], w: usize) -> Labelled {
        let (mut runs, mut labels) = (Vec::new(), Vec::new());
        for (y, row) in map.chunks(w).enumerate() {
            let mut x = 0;
            while x < w {
                let v = row[x];
                let s = x;
                while x < w && row[x] == v {
                    x += 1;
                }
                if let Some(l) = v {
                    runs.push(Run {
                        y: y as u32,
                        x0: s as u32,
                        x1: x as u32,
                    });
                    labels.push(l);
                }
            }
        }
        let n = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
        (runs, labels, n)
    }

    /// A label map of rectangles and disks (later ones over earlier ones).
    fn paint(shapes: &[(u32, u32, u32, u32, bool)], w: usize, h: usize) -> Vec<Option<u32>> {
        let mut map = vec![None; w * h];
        for (k, &(x, y, a, b, round)) in shapes.iter().enumerate() {
            for yy in 0..h {
                for xx in 0..w {
                    let inside = if round {
                        (xx as f64 - x as f64).hypot(yy as f64 - y as f64) < a as f64
                    } else {
                        (x as usize..(x + a) as usize).contains(&xx)
                            && (y as usize..(y + b) as usize).contains(&yy)
                    };
                    if inside {
                        map[yy * w + xx] = Some(k as u32);
                    }
                }
            }
        }
        // labels 0.. for the shapes that are left
        let mut seen: Vec<u32> = map.iter().flatten().copied().collect();
        seen.sort_unstable();
        seen.dedup();
        map.iter()
            .map(|l| l.map(|l| seen.binary_search(&l).unwrap_or(0) as u32))
            .collect()
    }

    fn shape() -> impl Strategy<Value = (u32, u32, u32, u32, bool)> {
        (0u32..24, 0u32..16, 1u32..9, 1u32..9, any::<bool>())
    }

    proptest! {
        /// The choice by runs puts every pixel in the region the choice by
        /// pixels does (the same partition, the same pixels).
        #[test]
        fn choose_matches_the_choice_by_pixels(
            strict in proptest::collection::vec(shape(), 0..5),
            faint in proptest::collection::vec(shape(), 0..5),
            d in 3.0f64..9.0,
        ) {
            let (w, h) = (28usize, 20usize);
            let s = paint(&strict, w, h);
            let f = paint(&faint, w, h);
            let want = choose_naive(&s, &f, w, d);
            let (runs, labels, n) = choose(runs_of(&s, w), runs_of(&f, w), d);
            let mut got = vec![None; w * h];
            for (r, &l) in runs.iter().zip(&labels) {
                prop_assert!(l < n as u32);
                for x in r.x0..r.x1 {
                    prop_assert!(got[r.y as usize * w + x as usize].is_none());
                    got[r.y as usize * w + x as usize] = Some(l);
                }
            }
            for win in runs.windows(2) {
                prop_assert!((win[0].y, win[0].x1) <= (win[1].y, win[1].x0));
            }
            // a bijection between the result's labels and the reference's
            let mut pairs: Vec<(u32, (bool, u32))> = Vec::new();
            for (g, w) in got.iter().zip(&want) {
                prop_assert_eq!(g.is_some(), w.is_some());
                if let (Some(g), Some(w)) = (g, w) {
                    pairs.push((*g, *w));
                }
            }
            pairs.sort_unstable();
            pairs.dedup();
            let mut a: Vec<u32> = pairs.iter().map(|p| p.0).collect();
            let mut b: Vec<(bool, u32)> = pairs.iter().map(|p| p.1).collect();
            a.dedup();
            b.sort_unstable();
            b.dedup();
            prop_assert_eq!(a.len(), pairs.len());
            prop_assert_eq!(b.len(), pairs.len());
            prop_assert_eq!(a.len(), n);
        }
    }

    #[test]
    fn a_faint_disk_replaces_the_specks_inside_it() {
        // a faint disk (r 6) with two strict specks in it, and a strict
        // bar beside it
        let (w, h) = (40usize, 20usize);
        let faint = paint(&[(10, 10, 6, 0, true), (22, 4, 14, 3, false)], w, h);
        let strict = paint(
            &[
                (9, 9, 1, 1, false),
                (12, 11, 1, 1, false),
                (22, 4, 14, 3, false),
            ],
            w,
            h,
        );
        let (runs, labels, n) = choose(runs_of(&strict, w), runs_of(&faint, w), 12.0);
        assert_eq!(n, 2, "the bar and the disk");
        let area = |k: u32| -> u32 {
            runs.iter()
                .zip(&labels)
                .filter(|(_, &l)| l == k)
                .map(|(r, _)| r.x1 - r.x0)
                .sum()
        };
        let disk = faint.iter().filter(|l| **l == Some(0)).count() as u32;
        assert_eq!(area(0) + area(1), disk + 42);
        assert!(area(0) == disk || area(1) == disk);
    }

    #[test]
    fn a_disk_the_strict_level_cuts_at_the_noise_is_taken_whole() {
        // a faint disk (r 8) whose strict region (r 7.5) is target-shaped
        // but holed inside (a disk at half the span)
        let (w, h) = (24usize, 24usize);
        let faint = paint(&[(12, 12, 8, 0, true)], w, h);
        let mut strict = paint(&[(12, 12, 7, 0, true)], w, h);
        for (i, v) in strict.iter_mut().enumerate() {
            let (x, y) = (i % w, i / w);
            let r = (x as f64 - 12.0).hypot(y as f64 - 12.0);
            if r < 5.0 && (x + 2 * y) % 6 == 0 {
                *v = None;
            }
        }
        let (runs, labels, n) = choose(runs_of(&strict, w), runs_of(&faint, w), 16.0);
        assert_eq!(n, 1);
        assert!(labels.iter().all(|&l| l == 0));
        assert_eq!((runs, labels, n), runs_of(&faint, w));
        // solid, the strict region stands
        let strict = paint(&[(12, 12, 7, 0, true)], w, h);
        let s = runs_of(&strict, w);
        assert_eq!(choose(s.clone(), runs_of(&faint, w), 16.0), s);
    }

    #[test]
    fn a_solid_strict_disk_in_a_faint_region_3_px_wider_stands() {
        // a blurred black disk: the faint level (a quarter of the span)
        // sits 3 px outside the strict one (half of it), so a rim of
        // non-strict pixels lies deeper than HOLE_DEPTH_PX inside the
        // faint region; it is open to the outside, no hole (the thesis
        // twin's tip disk, 501 px strict, 674 px faint)
        let (w, h) = (40usize, 40usize);
        let faint = paint(&[(20, 20, 15, 0, true)], w, h);
        let strict = paint(&[(20, 20, 12, 0, true)], w, h);
        let s = runs_of(&strict, w);
        assert_eq!(choose(s.clone(), runs_of(&faint, w), 26.0), s);
    }

    #[test]
    fn a_strict_disk_is_kept_and_a_faint_bar_is_not_taken() {
        // a strict disk (r 5) inside its faint halo (r 6) with a faint bar
        // attached, and a lone faint bar: the strict level as it is
        let (w, h) = (48usize, 24usize);
        let faint = paint(
            &[
                (10, 10, 6, 0, true),
                (10, 9, 14, 3, false),
                (30, 3, 16, 4, false),
            ],
            w,
            h,
        );
        let strict = paint(&[(10, 10, 5, 0, true)], w, h);
        let s = runs_of(&strict, w);
        assert_eq!(choose(s.clone(), runs_of(&faint, w), 11.0), s);
        // and a lone faint disk is taken
        let faint = paint(&[(10, 10, 6, 0, true), (30, 10, 6, 0, true)], w, h);
        let (_, _, n) = choose(s, runs_of(&faint, w), 11.0);
        assert_eq!(n, 2);
    }
}
