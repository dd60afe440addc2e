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

use super::label::{label_runs, Run};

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
#[cfg(test)]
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

/// The spans `[x0, x1)` of each row of a box, row by row (each row's
/// sorted, disjoint and not touching).
#[derive(Debug, Clone, Default)]
struct Rows {
    start: Vec<usize>,
    span: Vec<(u32, u32)>,
}

impl Rows {
    /// From runs in row-major order with rows `0..h` (touching spans of
    /// one row merged).
    fn from_runs(runs: impl Iterator<Item = (u32, u32, u32)>, h: usize) -> Rows {
        let mut out = Rows {
            start: Vec::with_capacity(h + 1),
            span: Vec::new(),
        };
        out.start.push(0);
        for (y, x0, x1) in runs {
            while out.start.len() <= y as usize {
                out.start.push(out.span.len());
            }
            let in_row = out.start[y as usize] < out.span.len();
            match out.span.last_mut() {
                Some(last) if in_row && last.1 >= x0 => last.1 = last.1.max(x1),
                _ => out.span.push((x0, x1)),
            }
        }
        while out.start.len() <= h {
            out.start.push(out.span.len());
        }
        out
    }

    fn row(&self, y: usize) -> &[(u32, u32)] {
        &self.span[self.start[y]..self.start[y + 1]]
    }
}

/// The intersection of two rows' spans, into `out` (touching spans merged).
fn intersect(a: &[(u32, u32)], b: &[(u32, u32)], out: &mut Vec<(u32, u32)>) {
    out.clear();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let (lo, hi) = (a[i].0.max(b[j].0), a[i].1.min(b[j].1));
        if lo < hi {
            push_span(out, (lo, hi));
        }
        if a[i].1 <= b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
}

/// Append a span to sorted spans, merged with the last if they touch.
fn push_span(out: &mut Vec<(u32, u32)>, s: (u32, u32)) {
    match out.last_mut() {
        Some(last) if last.1 >= s.0 => last.1 = last.1.max(s.1),
        _ => out.push(s),
    }
}

/// The erosion of a component's rows `f` (box `w` x `h`) by a square of
/// 2 `radius` + 1, windows clamped to the box as
/// [`super::contrast::square_extremum_2d`]'s (a span at the box's edge is
/// not eroded from it): the core's runs, row-major, box coordinates.
fn erode(f: &Rows, w: u32, h: usize, radius: usize) -> Vec<Run> {
    let r = radius as u32;
    let mut across = Vec::with_capacity(f.span.len());
    for y in 0..h {
        for &(a, b) in f.row(y) {
            let lo = if a == 0 { 0 } else { a + r };
            let hi = if b == w { w } else { b.saturating_sub(r) };
            if lo < hi {
                across.push((y as u32, lo, hi));
            }
        }
    }
    let across = Rows::from_runs(across.into_iter(), h);
    let (mut cur, mut next) = (Vec::new(), Vec::new());
    let mut core = Vec::new();
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(radius), (y + radius).min(h - 1));
        cur.clear();
        cur.extend_from_slice(across.row(lo));
        for yy in lo + 1..=hi {
            if cur.is_empty() {
                break;
            }
            intersect(&cur, across.row(yy), &mut next);
            std::mem::swap(&mut cur, &mut next);
        }
        core.extend(cur.iter().map(|&(x0, x1)| Run {
            y: y as u32,
            x0,
            x1,
        }));
    }
    core
}

/// One core's runs (row-major, box coordinates) dilated by a square of
/// 2 `g` + 1 and clipped to the `w` x `h` box, row by row: (y, spans).
fn dilate(core: &[Run], g: u32, w: u32, h: u32, mut f: impl FnMut(usize, &[(u32, u32)])) {
    let (Some(first), Some(last)) = (core.first(), core.last()) else {
        return;
    };
    let (y0, y1) = (first.y.saturating_sub(g), (last.y + g + 1).min(h));
    let mut spans: Vec<(u32, u32)> = Vec::new();
    let mut row = Vec::new();
    let mut lo = 0;
    for y in y0..y1 {
        // the core's runs of rows y - g ..= y + g
        while core[lo].y + g < y {
            lo += 1;
        }
        spans.clear();
        spans.extend(
            core[lo..]
                .iter()
                .take_while(|r| r.y <= y + g)
                .map(|r| (r.x0.saturating_sub(g), (r.x1 + g).min(w))),
        );
        spans.sort_unstable();
        row.clear();
        for &s in &spans {
            push_span(&mut row, s);
        }
        f(y as usize, &row);
    }
}

/// Spans `a` less spans `b` (both sorted and disjoint), into `out`.
fn subtract_spans(a: &[(u32, u32)], b: &[(u32, u32)], out: &mut Vec<(u32, u32)>) {
    out.clear();
    let mut j = 0;
    for &(x0, x1) in a {
        while j < b.len() && b[j].1 <= x0 {
            j += 1;
        }
        let mut x = x0;
        let mut k = j;
        while k < b.len() && b[k].0 < x1 {
            if b[k].0 > x {
                out.push((x, b[k].0));
            }
            x = x.max(b[k].1);
            k += 1;
        }
        if x < x1 {
            out.push((x, x1));
        }
    }
}

/// The component's rows `f` labelled: each grown core `k` claims (as
/// `2 + k`) the pixels of `f` its dilation by `g` reaches and no earlier
/// core has claimed; the rest is 1. Per row, sorted segments
/// `(x0, x1, value)` covering the row's spans.
fn claim(f: &Rows, cores: &[Vec<Run>], g: u32, w: u32, h: usize) -> Vec<Vec<(u32, u32, u32)>> {
    let mut taken: Vec<Vec<(u32, u32, u32)>> = vec![Vec::new(); h];
    let (mut inside, mut fresh, mut held) = (Vec::new(), Vec::new(), Vec::new());
    for (k, core) in cores.iter().enumerate() {
        dilate(core, g, w, h as u32, |y, grown| {
            intersect(grown, f.row(y), &mut inside);
            held.clear();
            held.extend(taken[y].iter().map(|&(a, b, _)| (a, b)));
            subtract_spans(&inside, &held, &mut fresh);
            let t = &mut taken[y];
            t.extend(fresh.iter().map(|&(a, b)| (a, b, 2 + k as u32)));
            t.sort_unstable();
        });
    }
    let mut out = Vec::with_capacity(h);
    for (y, t) in taken.into_iter().enumerate() {
        let mut row = Vec::with_capacity(t.len() * 2 + 1);
        let mut j = 0;
        for &(a, b) in f.row(y) {
            let mut x = a;
            while j < t.len() && t[j].0 < b {
                if t[j].0 > x {
                    row.push((x, t[j].0, 1));
                }
                row.push(t[j]);
                x = t[j].1;
                j += 1;
            }
            if x < b {
                row.push((x, b, 1));
            }
        }
        out.push(row);
    }
    out
}

/// The value at `x` of a labelled row (0 outside its segments), the
/// segments searched from `*j` on (`x` nondecreasing between calls).
fn value_at(row: &[(u32, u32, u32)], x: u32, j: &mut usize) -> u32 {
    while *j < row.len() && row[*j].1 <= x {
        *j += 1;
    }
    match row.get(*j) {
        Some(&(a, _, v)) if a <= x => v,
        _ => 0,
    }
}

/// Each piece's edge pixels and those of them that touch the rest of the
/// component or another piece (4-neighbours; the box's edge is an edge),
/// as [`pieces_naive`] counts them.
fn edge_contact(rows: &[Vec<(u32, u32, u32)>], w: u32, n: usize) -> (Vec<usize>, Vec<usize>) {
    let (mut edge, mut contact) = (vec![0usize; n], vec![0usize; n]);
    let h = rows.len();
    for (y, row) in rows.iter().enumerate() {
        let (mut ju, mut jd) = (0, 0);
        for (i, &(a, b, v)) in row.iter().enumerate() {
            if v < 2 {
                continue;
            }
            let left = if i > 0 && row[i - 1].1 == a {
                row[i - 1].2
            } else {
                0
            };
            let right = match row.get(i + 1) {
                Some(&(c, _, u)) if c == b => u,
                _ => 0,
            };
            for x in a..b {
                let mut nb = [None; 4];
                nb[0] = (x > 0).then_some(if x > a { v } else { left });
                nb[1] = (x + 1 < w).then_some(if x + 1 < b { v } else { right });
                nb[2] = (y > 0).then(|| value_at(&rows[y - 1], x, &mut ju));
                nb[3] = (y + 1 < h).then(|| value_at(&rows[y + 1], x, &mut jd));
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
    }
    (edge, contact)
}

/// The pieces of one component (its runs `own`, row-major, box `e`): its
/// runs as [`pieces_naive`]'s label map would give them (value 1 the
/// rest, 2.. each grown core; maximal runs of one value, row-major, image
/// coordinates), or `None` where it does not split: the opening leaves it
/// whole (one core that grows back over all of it), leaves no core, or
/// leaves no piece whose area lies in `target_px` (a target's, px). By
/// runs, so that the cost follows the component's runs, not its box (a
/// dark table's box can be most of the frame).
fn pieces(own: &[Run], e: &Extent, radius: usize, target_px: [f64; 2]) -> Option<Vec<(u32, Run)>> {
    let (w, h) = (e.x1 - e.x0, (e.y1 - e.y0) as usize);
    let f = Rows::from_runs(
        own.iter().map(|r| (r.y - e.y0, r.x0 - e.x0, r.x1 - e.x0)),
        h,
    );
    let core_runs = erode(&f, w, h, radius);
    let (labels, n) = label_runs(&core_runs);
    if n == 0 {
        return None;
    }
    let cores: Vec<Vec<Run>> = by_label(&labels, n)
        .iter()
        .map(|idx| idx.iter().map(|&i| core_runs[i]).collect())
        .collect();
    let mut rows = claim(&f, &cores, radius as u32 + 1, w, h);
    // a piece bounded mostly by the rest of its component is a part of
    // a larger region carved by the opening (the dark screen between
    // bright digits), not a disk joined to it by a seam (see [`pieces_naive`])
    let (edge, contact) = edge_contact(&rows, w, n);
    let back: Vec<bool> = (0..n)
        .map(|k| contact[k] as f64 > MAX_CONTACT_FRACTION * edge[k] as f64)
        .collect();
    let (mut sizes, mut rest) = (vec![0usize; n], 0usize);
    for seg in rows.iter_mut().flatten() {
        if seg.2 >= 2 && back[(seg.2 - 2) as usize] {
            seg.2 = 1;
        }
        match seg.2 {
            1 => rest += (seg.1 - seg.0) as usize,
            v => sizes[(v - 2) as usize] += (seg.1 - seg.0) as usize,
        }
    }
    if (n == 1 && rest == 0)
        || !sizes
            .iter()
            .any(|&a| (a as f64) >= target_px[0] && (a as f64) <= target_px[1])
    {
        return None;
    }
    let mut out: Vec<(u32, Run)> = Vec::new();
    for (y, row) in rows.iter().enumerate() {
        let y = e.y0 + y as u32;
        for &(a, b, v) in row {
            match out.last_mut() {
                Some((u, r)) if *u == v && r.y == y && r.x1 == e.x0 + a => r.x1 = e.x0 + b,
                _ => out.push((
                    v,
                    Run {
                        y,
                        x0: e.x0 + a,
                        x1: e.x0 + b,
                    },
                )),
            }
        }
    }
    Some(out)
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
    let mut own = Vec::new();
    let target = [0.4 * disk_area, 1.6 * disk_area];
    for (k, e) in ext.iter().enumerate().filter(|(k, _)| big[*k]) {
        own.clear();
        own.extend(members[k].iter().map(|&i| runs[i]));
        split[k] = pieces(&own, e, radius, target);
    }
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
        /// The pieces by runs agree with the reference's label map (its
        /// maximal runs of one value), on disks, blocks and a seam.
        #[test]
        fn pieces_match_the_reference(
            blobs in proptest::collection::vec((0u32..40, 0u32..30, 2u32..9), 1..5),
            blocks in proptest::collection::vec((0u32..40, 0u32..30, 1u32..20, 1u32..12), 0..4),
            seam_y in 0u32..30,
            radius in 0usize..4,
            lo in 5.0f64..40.0,
        ) {
            let mut px = Vec::new();
            for &(cx, cy, r) in &blobs {
                disk_runs(cx as f64, cy as f64, r as f64, &mut px);
            }
            for &(x, y, bw, bh) in &blocks {
                for yy in y..y + bh {
                    for xx in x..x + bw {
                        px.push((xx, yy));
                    }
                }
            }
            for x in 0..40 {
                px.push((x, seam_y));
            }
            let runs = to_runs(px);
            let (labels, n) = label_runs(&runs);
            let ext = extents(&runs, &labels, n);
            let members = by_label(&labels, n);
            for (k, e) in ext.iter().enumerate() {
                let own: Vec<Run> = members[k].iter().map(|&i| runs[i]).collect();
                let target = [lo, 3.0 * lo];
                let want = pieces_naive(&own, e, radius, target).map(|map| {
                    let mut out = Vec::new();
                    runs_of(&map, (e.x1 - e.x0) as usize, e.x0, e.y0, &mut out);
                    out
                });
                prop_assert_eq!(pieces(&own, e, radius, target), want);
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
