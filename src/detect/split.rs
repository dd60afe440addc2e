//! Touching structures (issue 24 point 2): a disk joined to another dark
//! region by a seam, a shadow or the end of its link is separated from it
//! before it is measured.
//!
//! A component larger than a target could be (its box more than a disk
//! and two opening radii across, or its area more than 1.5 disks) is
//! opened at the disk's scale: its mask eroded by a square of
//! (2 e + 1) px ([`opening_radius_px`], e about an eighth of the diameter),
//! which cuts every seam or strip up to 2 e px wide, and each core left is
//! grown back by e + 1 within the component (the one pixel more keeps the
//! disk's whole edge, which a square's opening would nibble). Each grown core becomes its own
//! component, and what is left of the component (the seam, the strip, the
//! region it joined) another, so that the fit of the disk treats it as a
//! foreign blob: left out, with its sector, instead of pulling the centre.
//! Components of a target's size are left as they are (today's scenes keep
//! their labels to the run), and so are larger ones whose opening leaves
//! no piece of a target's area (a large dark blob stays too large).

use super::contrast::{square_extremum_2d_into, SquareScratch};
use super::label::{label_runs, Run};
use std::cell::RefCell;

/// The largest share of a piece's edge that may meet the rest of its
/// component (the seam or the region it was cut from): more, and the piece
/// is given back to the rest (see [`pieces`]). A disk joined by a seam of
/// up to a quarter diameter meets it over less than a tenth of its edge;
/// the hole of a digit on a phone's dark screen in `building-frame` met the
/// screen over 0.15-0.3 of its edge and was taken for a dot.
pub const MAX_CONTACT_FRACTION: f64 = 0.15;

/// The opening's radius for targets of `diameter_px`: an eighth of the
/// diameter, at least 2 px.
pub fn opening_radius_px(diameter_px: f64) -> usize {
    ((diameter_px / 8.0).round() as usize).max(2)
}

/// One component's box and area.
#[derive(Debug, Clone, Copy)]
struct Extent {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    area: u64,
}

fn extents(runs: &[Run], labels: &[u32], n: usize) -> Vec<Extent> {
    let mut e = vec![
        Extent {
            x0: u32::MAX,
            y0: u32::MAX,
            x1: 0,
            y1: 0,
            area: 0,
        };
        n
    ];
    for (r, &l) in runs.iter().zip(labels) {
        let x = &mut e[l as usize];
        x.x0 = x.x0.min(r.x0);
        x.x1 = x.x1.max(r.x1);
        x.y0 = x.y0.min(r.y);
        x.y1 = x.y1.max(r.y + 1);
        x.area += (r.x1 - r.x0) as u64;
    }
    e
}

/// The buffers of [`pieces`], kept from component to component and from
/// frame to frame (one set per thread): a component's box can be a large
/// part of the frame (a dark table, a screen), and each buffer is as large.
#[derive(Debug, Default)]
struct Scratch {
    mask: Vec<u8>,
    core: Vec<u8>,
    map: Vec<u32>,
    grow_in: Vec<u8>,
    grown: Vec<u8>,
    core_runs: Vec<Run>,
    tagged: Vec<(u32, Run)>,
    mine: Vec<Run>,
    square: SquareScratch,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// The indices of the items of each label `0..n` (in their order).
fn by_label(labels: &[u32], n: usize) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new(); n];
    for (i, &l) in labels.iter().enumerate() {
        if let Some(v) = out.get_mut(l as usize) {
            v.push(i);
        }
    }
    out
}

/// The runs of each nonzero value of a label map over a box at (x0, y0):
/// (value, run).
fn runs_of<T: Copy + PartialEq + Into<u32>>(
    map: &[T],
    w: usize,
    x0: u32,
    y0: u32,
    out: &mut Vec<(u32, Run)>,
) {
    for (y, row) in map.chunks(w).enumerate() {
        let mut x = 0;
        while x < w {
            let v = row[x];
            let s = x;
            while x < w && row[x] == v {
                x += 1;
            }
            let v: u32 = v.into();
            if v != 0 {
                out.push((
                    v,
                    Run {
                        y: y0 + y as u32,
                        x0: x0 + s as u32,
                        x1: x0 + x as u32,
                    },
                ));
            }
        }
    }
}

/// The pieces of one component (its runs `own`, box `e`): a label map of
/// the box (0 outside the component, 1 the rest, 2.. each grown core)
/// left in `sc.map`, and whether it splits the component: not when the
/// opening leaves it whole (one core that grows back over all of it),
/// leaves no core, or leaves no piece whose area lies in `target_px` (a
/// target's, px).
fn pieces(own: &[Run], e: &Extent, radius: usize, target_px: [f64; 2], sc: &mut Scratch) -> bool {
    let (w, h) = ((e.x1 - e.x0) as usize, (e.y1 - e.y0) as usize);
    sc.mask.clear();
    sc.mask.resize(w * h, 0);
    for r in own {
        let row = (r.y - e.y0) as usize * w;
        sc.mask[row + (r.x0 - e.x0) as usize..row + (r.x1 - e.x0) as usize].fill(1);
    }
    square_extremum_2d_into(&sc.mask, w, h, radius, false, &mut sc.square, &mut sc.core);
    sc.tagged.clear();
    runs_of(&sc.core, w, 0, 0, &mut sc.tagged);
    sc.core_runs.clear();
    sc.core_runs.extend(sc.tagged.iter().map(|(_, r)| *r));
    let (labels, n) = label_runs(&sc.core_runs);
    if n == 0 {
        return false;
    }
    // 0 outside the component, 1 inside (the rest, until a core claims it)
    sc.map.clear();
    sc.map.extend(sc.mask.iter().map(|&v| v as u32));
    let map = &mut sc.map;
    let g = radius + 1;
    for (k, idx) in by_label(&labels, n).iter().enumerate() {
        // the core's box grown by the growth radius: each core is grown
        // in its own box (a component can leave many cores)
        sc.mine.clear();
        sc.mine.extend(idx.iter().map(|&i| sc.core_runs[i]));
        let mine = &sc.mine;
        let bx0 = mine
            .iter()
            .map(|r| r.x0 as usize)
            .min()
            .unwrap_or(0)
            .saturating_sub(g);
        let by0 = mine
            .iter()
            .map(|r| r.y as usize)
            .min()
            .unwrap_or(0)
            .saturating_sub(g);
        let bx1 = (mine.iter().map(|r| r.x1 as usize).max().unwrap_or(0) + g).min(w);
        let by1 = (mine.iter().map(|r| r.y as usize + 1).max().unwrap_or(0) + g).min(h);
        let (bw, bh) = (bx1 - bx0, by1 - by0);
        sc.grow_in.clear();
        sc.grow_in.resize(bw * bh, 0);
        for r in mine {
            let row = (r.y as usize - by0) * bw;
            sc.grow_in[row + r.x0 as usize - bx0..row + r.x1 as usize - bx0].fill(1);
        }
        square_extremum_2d_into(&sc.grow_in, bw, bh, g, true, &mut sc.square, &mut sc.grown);
        for y in 0..bh {
            let grown = &sc.grown[y * bw..(y + 1) * bw];
            let row = &mut map[(by0 + y) * w + bx0..(by0 + y) * w + bx1];
            // inside the component (map not 0) and not yet claimed
            for (m, &gv) in row.iter_mut().zip(grown) {
                if gv == 1 && *m == 1 {
                    *m = 2 + k as u32;
                }
            }
        }
    }
    // a piece bounded mostly by the rest of its component is a part of
    // a larger region carved by the opening (the dark screen between
    // bright digits), not a disk joined to it by a seam: a disk's piece
    // meets the rest only where the seam was (a few pixels of its edge)
    let (mut edge, mut contact) = (vec![0usize; n], vec![0usize; n]);
    for y in 0..h {
        for x in 0..w {
            let v = map[y * w + x];
            if v < 2 {
                continue;
            }
            let nb = [
                (x > 0).then(|| map[y * w + x - 1]),
                (x + 1 < w).then(|| map[y * w + x + 1]),
                (y > 0).then(|| map[(y - 1) * w + x]),
                (y + 1 < h).then(|| map[(y + 1) * w + x]),
            ];
            let mut on_edge = false;
            let mut touching = false;
            for u in nb {
                match u {
                    Some(u) if u == v => {}
                    Some(0) | None => on_edge = true,
                    Some(_) => touching = true,
                }
            }
            if on_edge || touching {
                edge[(v - 2) as usize] += 1;
                contact[(v - 2) as usize] += touching as usize;
            }
        }
    }
    // the pieces given back, the rest and each piece's area in one pass
    let mut sizes = vec![0usize; n];
    let mut rest = 0usize;
    for v in map.iter_mut() {
        if *v >= 2 {
            let k = (*v - 2) as usize;
            if contact[k] as f64 > MAX_CONTACT_FRACTION * edge[k] as f64 {
                *v = 1;
            } else {
                sizes[k] += 1;
            }
        }
        rest += (*v == 1) as usize;
    }
    if n == 1 && rest == 0 {
        return false;
    }
    // kept only where a piece could be a target: a larger blob opened
    // (a dark region, a distractor) stays one, too large
    sizes
        .iter()
        .any(|&a| (a as f64) >= target_px[0] && (a as f64) <= target_px[1])
}

/// The reference of [`pieces`]: the same steps with fresh buffers, each
/// pass on its own (the map, or `None` where it does not split).
#[cfg(test)]
fn pieces_naive(own: &[Run], e: &Extent, radius: usize, target_px: [f64; 2]) -> Option<Vec<u32>> {
    let (w, h) = ((e.x1 - e.x0) as usize, (e.y1 - e.y0) as usize);
    let mut mask = vec![0u8; w * h];
    for r in own {
        let row = (r.y - e.y0) as usize * w;
        mask[row + (r.x0 - e.x0) as usize..row + (r.x1 - e.x0) as usize].fill(1);
    }
    let core = super::contrast::square_extremum_naive(&mask, w, h, radius, false);
    let mut tagged = Vec::new();
    runs_of(&core, w, 0, 0, &mut tagged);
    let core_runs: Vec<Run> = tagged.iter().map(|(_, r)| *r).collect();
    let (labels, n) = label_runs(&core_runs);
    if n == 0 {
        return None;
    }
    let mut map: Vec<u32> = mask.iter().map(|&v| v as u32).collect();
    let g = radius + 1;
    for (k, idx) in by_label(&labels, n).iter().enumerate() {
        let mine: Vec<Run> = idx.iter().map(|&i| core_runs[i]).collect();
        let bx0 = mine
            .iter()
            .map(|r| r.x0 as usize)
            .min()
            .unwrap_or(0)
            .saturating_sub(g);
        let by0 = mine
            .iter()
            .map(|r| r.y as usize)
            .min()
            .unwrap_or(0)
            .saturating_sub(g);
        let bx1 = (mine.iter().map(|r| r.x1 as usize).max().unwrap_or(0) + g).min(w);
        let by1 = (mine.iter().map(|r| r.y as usize + 1).max().unwrap_or(0) + g).min(h);
        let (bw, bh) = (bx1 - bx0, by1 - by0);
        let mut m = vec![0u8; bw * bh];
        for r in &mine {
            let row = (r.y as usize - by0) * bw;
            m[row + r.x0 as usize - bx0..row + r.x1 as usize - bx0].fill(1);
        }
        let grown = super::contrast::square_extremum_naive(&m, bw, bh, g, true);
        for y in 0..bh {
            for x in 0..bw {
                let i = (by0 + y) * w + bx0 + x;
                if grown[y * bw + x] == 1 && mask[i] == 1 && map[i] == 1 {
                    map[i] = 2 + k as u32;
                }
            }
        }
    }
    let (mut edge, mut contact) = (vec![0usize; n], vec![0usize; n]);
    for y in 0..h {
        for x in 0..w {
            let v = map[y * w + x];
            if v < 2 {
                continue;
            }
            let nb = [
                (x > 0).then(|| map[y * w + x - 1]),
                (x + 1 < w).then(|| map[y * w + x + 1]),
                (y > 0).then(|| map[(y - 1) * w + x]),
                (y + 1 < h).then(|| map[(y + 1) * w + x]),
            ];
            let (mut on_edge, mut touching) = (false, false);
            for u in nb {
                match u {
                    Some(u) if u == v => {}
                    Some(0) | None => on_edge = true,
                    Some(_) => touching = true,
                }
            }
            if on_edge || touching {
                edge[(v - 2) as usize] += 1;
                contact[(v - 2) as usize] += touching as usize;
            }
        }
    }
    for v in map.iter_mut().filter(|v| **v >= 2) {
        let k = (*v - 2) as usize;
        if contact[k] as f64 > MAX_CONTACT_FRACTION * edge[k] as f64 {
            *v = 1;
        }
    }
    let rest = map.iter().filter(|&&v| v == 1).count();
    if n == 1 && rest == 0 {
        return None;
    }
    let mut sizes = vec![0usize; n];
    for &v in &map {
        if v >= 2 {
            sizes[(v - 2) as usize] += 1;
        }
    }
    sizes
        .iter()
        .any(|&a| (a as f64) >= target_px[0] && (a as f64) <= target_px[1])
        .then_some(map)
}

/// The runs and labels with every component larger than a target of
/// `diameter_px` split into its opened pieces and their rest (see the
/// module's text). Returns the runs (row-major), their labels and the
/// number of components; unchanged when nothing is split.
pub fn separate(
    runs: Vec<Run>,
    labels: Vec<u32>,
    n: usize,
    diameter_px: f64,
) -> (Vec<Run>, Vec<u32>, usize) {
    let radius = opening_radius_px(diameter_px);
    let span = diameter_px + 2.0 * radius as f64 + 3.0;
    let disk_area = std::f64::consts::PI * diameter_px * diameter_px / 4.0;
    let area = 1.5 * disk_area;
    let ext = extents(&runs, &labels, n);
    let big: Vec<bool> = ext
        .iter()
        .map(|e| {
            e.area > 0
                && ((e.x1 - e.x0) as f64 > span
                    || (e.y1 - e.y0) as f64 > span
                    || e.area as f64 > area)
        })
        .collect();
    if !big.iter().any(|&b| b) {
        return (runs, labels, n);
    }
    // each split component's pieces as runs: (piece tag, run)
    let mut split: Vec<Option<Vec<(u32, Run)>>> = vec![None; n];
    let members = by_label(&labels, n);
    SCRATCH.with(|sc| {
        let mut sc = sc.borrow_mut();
        let mut own = Vec::new();
        for (k, e) in ext.iter().enumerate().filter(|(k, _)| big[*k]) {
            own.clear();
            own.extend(members[k].iter().map(|&i| runs[i]));
            let target = [0.4 * disk_area, 1.6 * disk_area];
            if pieces(&own, e, radius, target, &mut sc) {
                let mut piece_runs = Vec::new();
                runs_of(&sc.map, (e.x1 - e.x0) as usize, e.x0, e.y0, &mut piece_runs);
                split[k] = Some(piece_runs);
            }
        }
    });
    if split.iter().all(|s| s.is_none()) {
        return (runs, labels, n);
    }
    // (original label, piece tag: 0 = whole, 1 = rest, 2.. = cores)
    let mut tagged: Vec<((u32, u32), Run)> = runs
        .iter()
        .zip(&labels)
        .filter(|(_, &l)| split[l as usize].is_none())
        .map(|(r, &l)| ((l, 0), *r))
        .collect();
    for (k, piece_runs) in split.iter().enumerate() {
        if let Some(piece_runs) = piece_runs {
            tagged.extend(piece_runs.iter().map(|(v, r)| ((k as u32, *v), *r)));
        }
    }
    tagged.sort_by_key(|(_, r)| (r.y, r.x0));
    let mut ids: Vec<(u32, u32)> = tagged.iter().map(|(t, _)| *t).collect();
    ids.sort_unstable();
    ids.dedup();
    let labels = tagged
        .iter()
        .map(|(t, _)| ids.binary_search(t).unwrap_or(0) as u32)
        .collect();
    let runs = tagged.into_iter().map(|(_, r)| r).collect();
    (runs, labels, ids.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The pieces with reused buffers (twice in a row, so that the
        /// second call sees the first's leftovers) agree with the
        /// reference's fresh buffers and separate passes.
        #[test]
        fn pieces_match_the_reference(
            blobs in proptest::collection::vec((0u32..40, 0u32..30, 2u32..9), 1..5),
            seam_y in 0u32..30,
            radius in 1usize..4,
        ) {
            let mut px = Vec::new();
            for &(cx, cy, r) in &blobs {
                disk_runs(cx as f64, cy as f64, r as f64, &mut px);
            }
            for x in 0..40 {
                px.push((x, seam_y));
            }
            let runs = to_runs(px);
            let (labels, n) = label_runs(&runs);
            let ext = extents(&runs, &labels, n);
            let members = by_label(&labels, n);
            let mut sc = Scratch::default();
            for _ in 0..2 {
                for (k, e) in ext.iter().enumerate() {
                    let own: Vec<Run> = members[k].iter().map(|&i| runs[i]).collect();
                    let target = [20.0, 120.0];
                    let want = pieces_naive(&own, e, radius, target);
                    let got = pieces(&own, e, radius, target, &mut sc);
                    prop_assert_eq!(got, want.is_some());
                    if let Some(map) = want {
                        prop_assert_eq!(&sc.map, &map);
                    }
                }
            }
        }
    }

    fn disk_runs(cx: f64, cy: f64, r: f64, out: &mut Vec<(u32, u32)>) {
        for y in 0..80u32 {
            for x in 0..120u32 {
                if (x as f64 - cx).hypot(y as f64 - cy) < r {
                    out.push((x, y));
                }
            }
        }
    }

    fn to_runs(mut px: Vec<(u32, u32)>) -> Vec<Run> {
        px.sort_by_key(|&(x, y)| (y, x));
        px.dedup();
        let mut runs: Vec<Run> = Vec::new();
        for (x, y) in px {
            match runs.last_mut() {
                Some(r) if r.y == y && r.x1 == x => r.x1 += 1,
                _ => runs.push(Run {
                    y,
                    x0: x,
                    x1: x + 1,
                }),
            }
        }
        runs
    }

    #[test]
    fn a_disk_joined_by_a_seam_to_a_region_is_cut_from_it() {
        // a disk (r 12) at (30, 40), a 2 px seam to a large region at the right
        let mut px = Vec::new();
        disk_runs(30.0, 40.0, 12.0, &mut px);
        for x in 30..80 {
            px.push((x, 40));
            px.push((x, 41));
        }
        for y in 10..70 {
            for x in 80..115 {
                px.push((x, y));
            }
        }
        let runs = to_runs(px);
        let (labels, n) = label_runs(&runs);
        assert_eq!(n, 1);
        let (runs2, labels2, n2) = separate(runs.clone(), labels, n, 24.0);
        assert_eq!(n2, 3, "disk, region, and the rest (the seam)");
        assert_eq!(
            runs2.iter().map(|r| r.x1 - r.x0).sum::<u32>(),
            runs.iter().map(|r| r.x1 - r.x0).sum::<u32>()
        );
        // the disk's piece: centred on the disk
        let at = |x: u32, y: u32| {
            runs2
                .iter()
                .zip(&labels2)
                .find(|(r, _)| r.y == y && r.x0 <= x && x < r.x1)
                .map(|(_, &l)| l)
        };
        let disk = at(30, 30).unwrap();
        assert_eq!(at(30, 50), Some(disk));
        assert_ne!(at(60, 40), Some(disk));
        assert_ne!(at(100, 40), Some(disk));
        let (mut sx, mut na) = (0.0, 0.0);
        for (r, &l) in runs2.iter().zip(&labels2) {
            if l == disk {
                for x in r.x0..r.x1 {
                    sx += x as f64;
                    na += 1.0;
                }
            }
        }
        assert!((sx / na - 30.0).abs() < 0.6, "{}", sx / na);
    }

    #[test]
    fn a_lone_disk_is_left_whole() {
        let mut px = Vec::new();
        disk_runs(50.0, 40.0, 12.0, &mut px);
        let runs = to_runs(px);
        let (labels, n) = label_runs(&runs);
        let (runs2, labels2, n2) = separate(runs.clone(), labels.clone(), n, 24.0);
        assert_eq!((runs2, labels2, n2), (runs, labels, n));
    }
}
