//! Target identities and the checks that keep them: who is who, and whether
//! the detections can be the arm.
//!
//! - **Reading order** (no arm): top to bottom, then left to right. Points
//!   whose y differ by less than `row_tolerance_px` form one row, so a
//!   slightly tilted row of dots still reads left to right.
//! - **Chain order** (with an arm of n links and n + 1 targets): 0 = the
//!   base pivot (the target that moves least), then each joint, then the
//!   tip: among the orders starting at the base, the one whose consecutive
//!   distances best match the link lengths (in pixels through the image
//!   scale, or up to a fitted scale when there is none).
//! - `[targets] order` overrides both: identity i is the target numbered
//!   `order[i]` in first-frame reading order.
//!
//! With an arm, the link lengths also check the detections:
//!
//! - **chain fit** ([`fits_the_chain`]): a first frame starts the tracks only
//!   if its detections make the chain, so that a hidden target and a stray
//!   blob cannot start a wrong track;
//! - **warm-up choice** ([`choose_chain`]): among the candidates that
//!   persist through the warm-up frames, the ones that make the chain;
//! - **rigid links** ([`first_frame_links`], [`enforce_links`]): a matched
//!   pair of linked targets whose distance is off its first-frame length
//!   holds a wrong detection, which is left unmatched.
//!
//! ```
//! use modecap::track::identity::reading_order;
//! let pts = [[50.0, 10.0], [10.0, 12.0], [30.0, 80.0]];
//! assert_eq!(reading_order(&pts, 5.0), vec![1, 0, 2]);
//! ```

use super::assign::CostMatrix;
use super::{TrackError, TrackerConfig};
use crate::detect::Detection;

type Result<T> = std::result::Result<T, TrackError>;

/// Chain orders of up to this many links are found by trying every order
/// that starts at the base; longer chains greedily, link by link.
pub const EXHAUSTIVE_CHAIN_MAX_LINKS: usize = 7;

/// The subset search ([`best_chain_subset`], [`chain_fit_error`]) gives up
/// beyond this many orderings.
pub const MAX_CHAIN_ORDERINGS: f64 = 200_000.0;

/// A rigid link between two tracker slots and its first-frame length, px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub a: usize,
    pub b: usize,
    pub length_px: f64,
}

/// Indices of `points` (px, y down) in reading order.
pub fn reading_order(points: &[[f64; 2]], row_tolerance_px: f64) -> Vec<usize> {
    let mut by_y: Vec<usize> = (0..points.len()).collect();
    by_y.sort_by(|&a, &b| points[a][1].total_cmp(&points[b][1]));
    let mut out = Vec::with_capacity(points.len());
    let mut row: Vec<usize> = Vec::new();
    let mut last_y = f64::NEG_INFINITY;
    for i in by_y {
        if !row.is_empty() && points[i][1] - last_y > row_tolerance_px {
            row.sort_by(|&a, &b| points[a][0].total_cmp(&points[b][0]));
            out.append(&mut row);
        }
        last_y = points[i][1];
        row.push(i);
    }
    row.sort_by(|&a, &b| points[a][0].total_cmp(&points[b][0]));
    out.append(&mut row);
    out
}

/// Apply a `[targets] order` to points numbered in reading order: returns the
/// slot of each identity.
pub fn apply_order(reading: &[usize], order: &[usize]) -> Result<Vec<usize>> {
    if order.len() != reading.len() {
        return Err(TrackError::OrderLength {
            listed: order.len(),
            tracked: reading.len(),
        });
    }
    order
        .iter()
        .map(|&k| {
            reading
                .get(k)
                .copied()
                .ok_or(TrackError::OrderIndex { index: k })
        })
        .collect()
}

/// Chain order of n + 1 targets for links of `link_lengths_m`.
///
/// `mean_px` are the targets' mean positions, `motion_px` a measure of how
/// much each moves (e.g. RMS distance from its mean); `scale_px_per_m` the
/// image scale if known. Returns the target index of identity 0 (base),
/// 1, ..., n (tip).
pub fn chain_order(
    mean_px: &[[f64; 2]],
    motion_px: &[f64],
    link_lengths_m: &[f64],
    scale_px_per_m: Option<f64>,
) -> Result<Vec<usize>> {
    let n = link_lengths_m.len();
    if mean_px.len() != n + 1 || motion_px.len() != n + 1 {
        return Err(TrackError::ChainCount {
            links: n,
            tracked: mean_px.len(),
        });
    }
    // the base: least motion (ties: the first)
    let mut base = 0;
    for (i, m) in motion_px.iter().enumerate() {
        if *m < motion_px[base] {
            base = i;
        }
    }
    let dist =
        |a: usize, b: usize| (mean_px[a][0] - mean_px[b][0]).hypot(mean_px[a][1] - mean_px[b][1]);
    let cost = |order: &[usize]| chain_cost(mean_px, order, link_lengths_m, scale_px_per_m);
    let rest: Vec<usize> = (0..=n).filter(|&i| i != base).collect();
    if n <= EXHAUSTIVE_CHAIN_MAX_LINKS {
        // exhaustive over the orders that start at the base
        let mut best: Option<(f64, Vec<usize>)> = None;
        let mut perm = rest.clone();
        permute(&mut perm, 0, &mut |p| {
            let mut order = Vec::with_capacity(n + 1);
            order.push(base);
            order.extend_from_slice(p);
            let c = cost(&order);
            if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                best = Some((c, order));
            }
        });
        Ok(best.map(|(_, o)| o).unwrap_or_else(|| vec![base]))
    } else {
        // greedy: the next target is the one at the best-matching distance
        let scale = scale_px_per_m.unwrap_or(1.0);
        let mut order = vec![base];
        let mut left = rest;
        for l in link_lengths_m {
            let cur = order[order.len() - 1];
            let pick = left
                .iter()
                .enumerate()
                .min_by(|a, b| {
                    let ca = if scale_px_per_m.is_some() {
                        (dist(cur, *a.1) - l * scale).abs()
                    } else {
                        dist(cur, *a.1)
                    };
                    let cb = if scale_px_per_m.is_some() {
                        (dist(cur, *b.1) - l * scale).abs()
                    } else {
                        dist(cur, *b.1)
                    };
                    ca.total_cmp(&cb)
                })
                .map(|(k, _)| k);
            if let Some(k) = pick {
                order.push(left.remove(k));
            }
        }
        Ok(order)
    }
}

/// Among candidate points, the n + 1 whose best ordering matches the link
/// lengths best (scale as in [`chain_order`]); None when the search would
/// be too large (more than [`MAX_CHAIN_ORDERINGS`]) or there are too few
/// points.
pub fn best_chain_subset(
    points_px: &[[f64; 2]],
    link_lengths_m: &[f64],
    scale_px_per_m: Option<f64>,
) -> Option<Vec<usize>> {
    best_chain_subset_order(points_px, link_lengths_m, scale_px_per_m).map(|mut v| {
        v.sort_unstable();
        v
    })
}

/// How well `points_px` (exactly n + 1 of them) can form the chain: the
/// largest relative link-length error of their best ordering (scale as in
/// [`chain_order`]). None for a wrong count or a search too large.
pub fn chain_fit_error(
    points_px: &[[f64; 2]],
    link_lengths_m: &[f64],
    scale_px_per_m: Option<f64>,
) -> Option<f64> {
    if points_px.len() != link_lengths_m.len() + 1 {
        return None;
    }
    let sub = best_chain_subset_order(points_px, link_lengths_m, scale_px_per_m)?;
    let d = chain_distances(points_px, &sub);
    let s = chain_scale(&d, link_lengths_m, scale_px_per_m);
    Some(
        d.iter()
            .zip(link_lengths_m)
            .map(|(d, l)| ((d / s - l) / l).abs())
            .fold(0.0, f64::max),
    )
}

/// The best ordering (a chain) of exactly n + 1 points for these links.
pub fn best_chain_order(
    points_px: &[[f64; 2]],
    link_lengths_m: &[f64],
    scale_px_per_m: Option<f64>,
) -> Option<Vec<usize>> {
    if points_px.len() != link_lengths_m.len() + 1 {
        return None;
    }
    best_chain_subset_order(points_px, link_lengths_m, scale_px_per_m)
}

fn best_chain_subset_order(
    points_px: &[[f64; 2]],
    link_lengths_m: &[f64],
    scale_px_per_m: Option<f64>,
) -> Option<Vec<usize>> {
    let k = points_px.len();
    let m = link_lengths_m.len() + 1;
    if k < m || m < 2 {
        return None;
    }
    let mut work: f64 = 1.0;
    for i in 0..m {
        work *= (k - i) as f64;
    }
    if work > MAX_CHAIN_ORDERINGS {
        return None;
    }
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut cur = Vec::with_capacity(m);
    let mut used = vec![false; k];
    select(
        points_px,
        link_lengths_m,
        scale_px_per_m,
        &mut cur,
        &mut used,
        &mut best,
    );
    best.map(|(_, v)| v)
}

/// With an arm (`cfg.link_lengths_m` for exactly `detections.len() - 1`
/// links): do these detections make the chain, every link within
/// `cfg.chain_fit_tolerance` of its length? A search too large counts as
/// yes. Without an arm, or for another count: yes.
pub fn fits_the_chain(detections: &[Detection], cfg: &TrackerConfig) -> bool {
    match &cfg.link_lengths_m {
        Some(l) if l.len() + 1 == detections.len() => {
            let p: Vec<[f64; 2]> = detections.iter().map(|t| [t.x_px, t.y_px]).collect();
            chain_fit_error(&p, l, cfg.scale_px_per_m).is_none_or(|e| e < cfg.chain_fit_tolerance)
        }
        _ => true,
    }
}

/// The warm-up choice by the chain: with an arm of `want - 1` links and
/// more than `want` persistent candidates (`persistent_px`), the indices of
/// the `want` that make the chain best (sorted). None without an arm, when
/// the count does not call for a choice, or when the search is too large.
pub fn choose_chain(
    persistent_px: &[[f64; 2]],
    want: usize,
    cfg: &TrackerConfig,
) -> Option<Vec<usize>> {
    let l = cfg.link_lengths_m.as_ref()?;
    if l.len() + 1 == want && persistent_px.len() > want {
        best_chain_subset(persistent_px, l, cfg.scale_px_per_m)
    } else {
        None
    }
}

/// The rigid links of the first frame: which slots (points `slot_px`, one
/// per slot) the links of `cfg.link_lengths_m` join, by the best chain
/// ordering, and how long they are. Empty without an arm or for another
/// count.
pub fn first_frame_links(slot_px: &[[f64; 2]], cfg: &TrackerConfig) -> Vec<Link> {
    let mut links = Vec::new();
    if let Some(l) = &cfg.link_lengths_m {
        if l.len() + 1 == slot_px.len() {
            if let Some(o) = best_chain_order(slot_px, l, cfg.scale_px_per_m) {
                for w in o.windows(2) {
                    let (a, b) = (slot_px[w[0]], slot_px[w[1]]);
                    links.push(Link {
                        a: w[0],
                        b: w[1],
                        length_px: (a[0] - b[0]).hypot(a[1] - b[1]),
                    });
                }
            }
        }
    }
    links
}

/// The links are rigid: a matched pair of linked targets whose distance is
/// off its first-frame length by more than max(`cfg.link_tolerance_px`,
/// `cfg.link_tolerance_fraction` x length) holds a wrong detection (a stray
/// blob taken for a hidden target). The target with the most such links
/// (then the larger assignment cost) is left unmatched, until no link is
/// broken. `assignment[i]` is target i's column of `cost`, whose
/// `candidates` index `detections`.
pub fn enforce_links(
    assignment: &mut [Option<usize>],
    cost: &CostMatrix,
    detections: &[Detection],
    links: &[Link],
    cfg: &TrackerConfig,
) {
    let a = assignment;
    if links.is_empty() {
        return;
    }
    loop {
        let mut broken = vec![0usize; a.len()];
        for link in links {
            let (i, j, len) = (link.a, link.b, link.length_px);
            if let (Some(ai), Some(aj)) = (a[i], a[j]) {
                let (p, q) = (
                    &detections[cost.candidates[ai]],
                    &detections[cost.candidates[aj]],
                );
                let d = (p.x_px - q.x_px).hypot(p.y_px - q.y_px);
                if (d - len).abs() > (cfg.link_tolerance_fraction * len).max(cfg.link_tolerance_px)
                {
                    broken[i] += 1;
                    broken[j] += 1;
                }
            }
        }
        let worst = (0..a.len()).filter(|&i| broken[i] > 0).max_by(|&x, &y| {
            let cx = a[x].map_or(0.0, |j| cost.at(x, j));
            let cy = a[y].map_or(0.0, |j| cost.at(y, j));
            broken[x].cmp(&broken[y]).then(cx.total_cmp(&cy))
        });
        match worst {
            Some(i) => a[i] = None,
            None => return,
        }
    }
}

/// Distances between consecutive points of `order`.
fn chain_distances(points: &[[f64; 2]], order: &[usize]) -> Vec<f64> {
    order
        .windows(2)
        .map(|w| (points[w[0]][0] - points[w[1]][0]).hypot(points[w[0]][1] - points[w[1]][1]))
        .collect()
}

/// The image scale (px/m): the known one, else the least-squares fit of
/// the link distances `d` to the lengths `l` (1 if that is degenerate).
fn chain_scale(d: &[f64], l: &[f64], scale: Option<f64>) -> f64 {
    scale.unwrap_or_else(|| {
        let num: f64 = d.iter().zip(l).map(|(d, l)| d * l).sum();
        let den: f64 = l.iter().map(|l| l * l).sum();
        if den > 0.0 && num > 0.0 {
            num / den
        } else {
            1.0
        }
    })
}

/// Squared link-length misfit (m^2) of the chain `order` at the scale.
fn chain_cost(points: &[[f64; 2]], order: &[usize], l: &[f64], scale: Option<f64>) -> f64 {
    let d = chain_distances(points, order);
    let s = chain_scale(&d, l, scale);
    d.iter().zip(l).map(|(d, l)| (d / s - l).powi(2)).sum()
}

fn select(
    points: &[[f64; 2]],
    l: &[f64],
    scale: Option<f64>,
    cur: &mut Vec<usize>,
    used: &mut Vec<bool>,
    best: &mut Option<(f64, Vec<usize>)>,
) {
    if cur.len() == l.len() + 1 {
        let c = chain_cost(points, cur, l, scale);
        if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
            *best = Some((c, cur.clone()));
        }
        return;
    }
    for i in 0..points.len() {
        if !used[i] {
            used[i] = true;
            cur.push(i);
            select(points, l, scale, cur, used, best);
            cur.pop();
            used[i] = false;
        }
    }
}

fn permute(v: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
    if k == v.len() {
        f(v);
        return;
    }
    for i in k..v.len() {
        v.swap(k, i);
        permute(v, k + 1, f);
        v.swap(k, i);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn reading_order_tolerates_a_tilted_row() {
        // two rows of three, each tilted by 4 px
        let pts = [
            [100.0, 54.0],
            [0.0, 50.0],
            [50.0, 52.0],
            [0.0, 150.0],
            [100.0, 146.0],
            [50.0, 148.0],
        ];
        assert_eq!(reading_order(&pts, 10.0), vec![1, 2, 0, 3, 5, 4]);
    }

    #[test]
    fn chain_from_link_lengths_and_motion() {
        // base at (0,0) still; links 0.3 and 0.2 m at 1000 px/m, shuffled
        let pts = [[300.0, 200.0], [0.0, 0.0], [300.0, 0.0]];
        let motion = [5.0, 0.01, 1.0];
        let o = chain_order(&pts, &motion, &[0.3, 0.2], Some(1000.0)).unwrap();
        assert_eq!(o, vec![1, 2, 0]);
        // same without the scale
        let o = chain_order(&pts, &motion, &[0.3, 0.2], None).unwrap();
        assert_eq!(o, vec![1, 2, 0]);
        assert!(matches!(
            chain_order(&pts, &motion, &[0.3], None),
            Err(TrackError::ChainCount {
                links: 1,
                tracked: 3
            })
        ));
    }

    #[test]
    fn chain_subset_leaves_out_clutter() {
        // a 2-link chain of 0.3 and 0.2 m at 1000 px/m, plus two round blobs
        let pts = [
            [900.0, 50.0],
            [0.0, 0.0],
            [300.0, 0.0],
            [120.0, 40.0],
            [300.0, 200.0],
        ];
        let s = best_chain_subset(&pts, &[0.3, 0.2], Some(1000.0)).unwrap();
        assert_eq!(s, vec![1, 2, 4]);
        assert!(best_chain_subset(&pts[..2], &[0.3, 0.2], None).is_none());
        let good = [pts[1], pts[2], pts[4]];
        assert!(chain_fit_error(&good, &[0.3, 0.2], Some(1000.0)).unwrap() < 1e-12);
        let bad = [pts[1], pts[2], pts[0]];
        assert!(chain_fit_error(&bad, &[0.3, 0.2], Some(1000.0)).unwrap() > 0.1);
    }

    fn det(x: f64, y: f64) -> Detection {
        Detection::at(x, y)
    }

    #[test]
    fn the_chain_fit_and_the_rigid_links_catch_a_stray_blob() {
        let cfg = TrackerConfig {
            link_lengths_m: Some(vec![0.3, 0.2]),
            scale_px_per_m: Some(1000.0),
            ..TrackerConfig::default()
        };
        let good = [det(0.0, 0.0), det(300.0, 0.0), det(300.0, 200.0)];
        assert!(fits_the_chain(&good, &cfg));
        let bad = [det(0.0, 0.0), det(300.0, 0.0), det(300.0, 260.0)];
        assert!(!fits_the_chain(&bad, &cfg));
        assert!(fits_the_chain(&bad, &TrackerConfig::default()));
        // the first frame's links, between slots
        let slot_px = [[300.0, 200.0], [0.0, 0.0], [300.0, 0.0]];
        let links = first_frame_links(&slot_px, &cfg);
        assert_eq!(links.len(), 2);
        assert!(links
            .iter()
            .any(|l| (l.a.min(l.b), l.a.max(l.b)) == (1, 2) && l.length_px == 300.0));
        // slot 2 is matched to a blob 42 px off: both its links break, so it
        // is left unmatched
        let dets = [det(300.0, 200.0), det(0.0, 0.0), det(330.0, 30.0)];
        let cost = CostMatrix::squared_distances(&slot_px, &dets, 50.0);
        let mut a = vec![Some(0), Some(1), Some(2)];
        enforce_links(&mut a, &cost, &dets, &links, &cfg);
        assert_eq!(a, vec![Some(0), Some(1), None]);
        // within max(5 px, 5 %) of their lengths nothing breaks
        let dets = [det(300.0, 200.0), det(0.0, 0.0), det(300.0, 4.0)];
        let cost = CostMatrix::squared_distances(&slot_px, &dets, 50.0);
        let mut a = vec![Some(0), Some(1), Some(2)];
        enforce_links(&mut a, &cost, &dets, &links, &cfg);
        assert_eq!(a, vec![Some(0), Some(1), Some(2)]);
        // the warm-up choice by the chain leaves out a round blob
        let persistent = [[900.0, 50.0], [0.0, 0.0], [300.0, 0.0], [300.0, 200.0]];
        assert_eq!(choose_chain(&persistent, 3, &cfg), Some(vec![1, 2, 3]));
        assert_eq!(choose_chain(&persistent[1..], 3, &cfg), None);
    }

    #[test]
    fn order_override() {
        let reading = vec![4, 2, 0, 1, 3];
        assert_eq!(
            apply_order(&reading, &[2, 0, 1, 4, 3]).unwrap(),
            vec![0, 4, 2, 3, 1]
        );
        assert!(matches!(
            apply_order(&reading, &[0, 1]),
            Err(TrackError::OrderLength {
                listed: 2,
                tracked: 5
            })
        ));
        assert!(matches!(
            apply_order(&reading, &[0, 1, 2, 3, 5]),
            Err(TrackError::OrderIndex { index: 5 })
        ));
    }
}
