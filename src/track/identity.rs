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
//! - **Colours** (`[targets] order` of colours) override everything:
//!   identity i is the detection of colour i in every frame
//!   ([`by_color`]); no prediction, chain or link check is needed, so
//!   sparse or fast footage keeps its identities.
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
//!   holds a wrong detection, which is left unmatched;
//! - **identities without motion prediction** ([`ChainIdentity`]): when
//!   frames are far apart (snapshots a second apart) or the arm moves a
//!   good part of a link between frames, a target lands far from its
//!   prediction; each such frame is then named by what does not change:
//!   the base pivot stays where it was, the links keep their lengths, the
//!   chain its order. A frame whose pose fits two chain orders (equal links
//!   at a joint angle near +-120 deg) is reported, its undecidable targets
//!   left unidentified.
//!
//! With a plane calibration (`TrackerConfig::plane`) the link lengths are
//! compared on the plane, in metres; otherwise in pixels, through the image
//! scale when known.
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
pub(crate) const EXHAUSTIVE_CHAIN_MAX_LINKS: usize = 7;

/// The subset search ([`best_chain_subset`], [`chain_fit_error`]) gives up
/// beyond this many orderings.
pub(crate) const MAX_CHAIN_ORDERINGS: f64 = 200_000.0;

/// A rigid link between two tracker slots and its first-frame length, in
/// the chain's units ([`TrackerConfig::chain_points`]: px, or plane metres
/// with a plane calibration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ChainLink {
    /// The slot at its end nearer the base.
    pub(crate) a: usize,
    /// The slot at its end nearer the tip.
    pub(crate) b: usize,
    /// The distance between them in the first frame, in chain units.
    pub(crate) length: f64,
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

/// Per-target colours fix the identities: identity i takes the detection of
/// colour i, the one nearest `predicted_px[i]` when there are several (the
/// highest contrast without a prediction); an identity whose colour is not
/// seen stays unmatched.
pub(crate) fn by_color(
    n: usize,
    detections: &[Detection],
    predicted_px: Option<&[[f64; 2]]>,
) -> Vec<Option<usize>> {
    (0..n)
        .map(|i| {
            let cost = |d: &Detection| match predicted_px.and_then(|p| p.get(i)) {
                Some(p) => (d.x_px - p[0]).hypot(d.y_px - p[1]),
                None => -d.contrast,
            };
            detections
                .iter()
                .enumerate()
                .filter(|(_, d)| d.color == Some(i))
                .min_by(|a, b| cost(a.1).total_cmp(&cost(b.1)))
                .map(|(j, _)| j)
        })
        .collect()
}

/// Apply a `[targets] order` to points numbered in reading order: returns the
/// slot of each identity.
pub(crate) fn apply_order(reading: &[usize], order: &[usize]) -> Result<Vec<usize>> {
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
pub(crate) fn chain_order(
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
pub(crate) fn best_chain_subset(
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
pub(crate) fn chain_fit_error(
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
pub(crate) fn best_chain_order(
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
pub(crate) fn fits_the_chain(detections: &[Detection], cfg: &TrackerConfig) -> bool {
    match &cfg.link_lengths_m {
        Some(l) if l.len() + 1 == detections.len() => {
            let px: Vec<[f64; 2]> = detections.iter().map(|t| [t.x_px, t.y_px]).collect();
            let (p, scale) = cfg.chain_points(&px);
            chain_fit_error(&p, l, scale).is_none_or(|e| e < cfg.chain_fit_tolerance)
        }
        _ => true,
    }
}

/// The warm-up choice by the chain: with an arm of `want - 1` links and
/// more than `want` persistent candidates (`persistent_px`), the indices of
/// the `want` that make the chain best (sorted). None without an arm, when
/// the count does not call for a choice, or when the search is too large.
pub(crate) fn choose_chain(
    persistent_px: &[[f64; 2]],
    want: usize,
    cfg: &TrackerConfig,
) -> Option<Vec<usize>> {
    let l = cfg.link_lengths_m.as_ref()?;
    if l.len() + 1 == want && persistent_px.len() > want {
        let (p, scale) = cfg.chain_points(persistent_px);
        best_chain_subset(&p, l, scale)
    } else {
        None
    }
}

/// The rigid links of the first frame: which slots (points `slot_px`, one
/// per slot) the links of `cfg.link_lengths_m` join, by the best chain
/// ordering, and how long they are. Empty without an arm or for another
/// count.
pub(crate) fn first_frame_links(slot_px: &[[f64; 2]], cfg: &TrackerConfig) -> Vec<ChainLink> {
    let mut links = Vec::new();
    if let Some(l) = &cfg.link_lengths_m {
        if l.len() + 1 == slot_px.len() {
            let (p, scale) = cfg.chain_points(slot_px);
            if let Some(o) = best_chain_order(&p, l, scale) {
                for w in o.windows(2) {
                    let (a, b) = (p[w[0]], p[w[1]]);
                    links.push(ChainLink {
                        a: w[0],
                        b: w[1],
                        length: (a[0] - b[0]).hypot(a[1] - b[1]),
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
pub(crate) fn enforce_links(
    assignment: &mut [Option<usize>],
    cost: &CostMatrix,
    detections: &[Detection],
    links: &[ChainLink],
    cfg: &TrackerConfig,
) {
    let a = assignment;
    if links.is_empty() {
        return;
    }
    let px: Vec<[f64; 2]> = detections.iter().map(|d| [d.x_px, d.y_px]).collect();
    let (pts, _) = cfg.chain_points(&px);
    let tol_units = cfg.link_tolerance_px / cfg.px_per_chain_unit();
    loop {
        let mut broken = vec![0usize; a.len()];
        for link in links {
            let (i, j, len) = (link.a, link.b, link.length);
            if let (Some(ai), Some(aj)) = (a[i], a[j]) {
                let (p, q) = (pts[cost.candidates[ai]], pts[cost.candidates[aj]]);
                let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                if (d - len).abs() > (cfg.link_tolerance_fraction * len).max(tol_units) {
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

/// Identities from the chain when motion prediction does not hold: frames
/// far apart (snapshots a second apart) or an arm that moves a good part of
/// a link between frames, so that a target lands far from its prediction.
///
/// What does not change names the targets instead: the **base pivot**
/// stays where it was in the first frame (within
/// `base_tolerance_spacings`), the **links** keep their lengths (within
/// `chain_fit_tolerance`), and the **chain order** runs from the base to
/// the tip. Among the detections, the base is the one at the base's place,
/// and the joints and the tip follow by the link lengths; every order of
/// them is tried. When two orders fit within `chain_ambiguity_margin` of
/// each other (equal links at a joint angle near +-120 deg: the joint and
/// the tip are interchangeable), the targets on which they differ are left
/// unidentified in that frame and the frame is reported, never guessed.
///
/// Which slot is the base (with equal first and last links either end of
/// the first frame's chain could be) is settled by the same rule: the end
/// still found at its first place while the other is not. Until a frame
/// needs the chain, nothing here changes the motion tracker's result: smooth
/// footage is tracked exactly as without it.
#[derive(Debug, Clone)]
pub(crate) struct ChainIdentity {
    links_m: Vec<f64>,
    /// Metres to chain units, fixed at the first frame.
    scale: f64,
    /// The candidate identity maps: `maps[m][k]` is the slot of chain
    /// position k (0 = base pivot, then the joints, the tip last).
    maps: Vec<Vec<usize>>,
    /// The base slot, once settled.
    base: Option<usize>,
    /// Each slot's first position, px.
    first_px: Vec<[f64; 2]>,
    base_tol_px: f64,
    spacing_px: f64,
    /// The first frame (index) named by the chain.
    started: Option<usize>,
    /// Slots whose identity before frame index `unverified_before` rested
    /// on a guess (the first frame's chain fitted more than one order).
    unverified: Vec<usize>,
    unverified_before: Option<usize>,
    last_unpredictable: Option<usize>,
    /// Frame indices where motion prediction did not hold.
    pub(crate) unpredictable: Vec<usize>,
    /// The largest prediction miss, spacings.
    pub(crate) max_miss_spacings: f64,
    /// Frame indices where some targets were left unidentified, and which
    /// slots.
    pub(crate) ambiguous: Vec<(usize, Vec<usize>)>,
}

/// Every chain order of `points` that starts at `base` (an index, or any
/// point when None) and fits `links_m` at `scale` within `accept` (largest
/// relative link-length error), with its error; None when the search is
/// too large (more than [`MAX_CHAIN_ORDERINGS`]).
pub(crate) fn fitting_chains(
    points: &[[f64; 2]],
    links_m: &[f64],
    scale: f64,
    base: Option<usize>,
    accept: f64,
) -> Option<Vec<(f64, Vec<usize>)>> {
    let m = links_m.len() + 1;
    let k = points.len();
    if k < m {
        return Some(Vec::new());
    }
    let mut work: f64 = if base.is_some() { 1.0 } else { k as f64 };
    for i in 1..m {
        work *= (k - i) as f64;
    }
    if work > MAX_CHAIN_ORDERINGS {
        return None;
    }
    let mut out = Vec::new();
    let mut cur = Vec::with_capacity(m);
    let mut used = vec![false; k];
    let starts: Vec<usize> = match base {
        Some(b) => vec![b],
        None => (0..k).collect(),
    };
    for b in starts {
        used[b] = true;
        cur.push(b);
        grow(
            points, links_m, scale, accept, &mut cur, &mut used, &mut out,
        );
        cur.pop();
        used[b] = false;
    }
    Some(out)
}

/// Depth-first extension of a partial chain, pruned as soon as a link is
/// off by more than `accept`.
fn grow(
    points: &[[f64; 2]],
    l: &[f64],
    scale: f64,
    accept: f64,
    cur: &mut Vec<usize>,
    used: &mut Vec<bool>,
    out: &mut Vec<(f64, Vec<usize>)>,
) {
    let depth = cur.len();
    if depth == l.len() + 1 {
        let d = chain_distances(points, cur);
        let e = d
            .iter()
            .zip(l)
            .map(|(d, l)| ((d / scale - l) / l).abs())
            .fold(0.0, f64::max);
        out.push((e, cur.clone()));
        return;
    }
    let last = points[cur[depth - 1]];
    let want = l[depth - 1];
    for i in 0..points.len() {
        if used[i] {
            continue;
        }
        let d = (points[i][0] - last[0]).hypot(points[i][1] - last[1]);
        if ((d / scale - want) / want).abs() > accept {
            continue;
        }
        used[i] = true;
        cur.push(i);
        grow(points, l, scale, accept, cur, used, out);
        cur.pop();
        used[i] = false;
    }
}

/// The fitting chains within `margin` of the best one.
fn best_within(mut fits: Vec<(f64, Vec<usize>)>, margin: f64) -> Vec<Vec<usize>> {
    let best = fits.iter().map(|f| f.0).fold(f64::INFINITY, f64::min);
    fits.retain(|f| f.0 <= best + margin);
    fits.into_iter().map(|f| f.1).collect()
}

/// What the motion tracker made of a frame, for [`ChainIdentity::review`].
pub(crate) struct FrameView<'a> {
    /// Index of the frame among those received.
    pub(crate) index: usize,
    /// The frame's detections.
    pub(crate) detections: &'a [Detection],
    /// The detections in chain units ([`TrackerConfig::chain_points`]).
    pub(crate) chain_pts: &'a [[f64; 2]],
    /// The slots' constant-velocity predictions, px.
    pub(crate) predicted_px: &'a [[f64; 2]],
    /// Whether each slot was measured in the frame before: only those
    /// predictions say whether motion prediction holds (a target back from
    /// a gap is predicted from an old velocity).
    pub(crate) fresh: &'a [bool],
}

impl ChainIdentity {
    /// The chain identity of a tracker whose slots start at `slot_px` (in
    /// first-frame reading order). None without an arm of
    /// `slot_px.len() - 1` links, or when the first frame fits no chain.
    pub(crate) fn new(slot_px: &[[f64; 2]], spacing_px: f64, cfg: &TrackerConfig) -> Option<Self> {
        let l = cfg.link_lengths_m.as_ref()?;
        if l.len() + 1 != slot_px.len() || !(spacing_px.is_finite() && spacing_px > 0.0) {
            return None;
        }
        let (p, scale) = cfg.chain_points(slot_px);
        let scale = match scale {
            Some(s) => s,
            None => {
                let o = best_chain_order(&p, l, None)?;
                chain_scale(&chain_distances(&p, &o), l, None)
            }
        };
        let maps = match &cfg.order {
            Some(o) => vec![apply_order(&(0..slot_px.len()).collect::<Vec<_>>(), o).ok()?],
            None => {
                let fits = fitting_chains(&p, l, scale, None, cfg.chain_fit_tolerance)?;
                best_within(fits, cfg.chain_ambiguity_margin)
            }
        };
        if maps.is_empty() {
            return None;
        }
        let base = (maps.len() == 1).then(|| maps[0][0]);
        Some(ChainIdentity {
            links_m: l.clone(),
            scale,
            maps,
            base,
            first_px: slot_px.to_vec(),
            base_tol_px: (cfg.base_tolerance_spacings * spacing_px).max(cfg.min_base_tolerance_px),
            spacing_px,
            started: None,
            unverified: Vec::new(),
            unverified_before: None,
            last_unpredictable: None,
            unpredictable: Vec::new(),
            max_miss_spacings: 0.0,
            ambiguous: Vec::new(),
        })
    }

    /// The slot of each chain position, once the chain has named some
    /// frame and the map is settled.
    pub(crate) fn identities(&self) -> Option<&[usize]> {
        (self.started.is_some() && self.maps.len() == 1).then(|| self.maps[0].as_slice())
    }

    /// Whether motion prediction failed within the last
    /// `unpredictable_memory_frames` frames before `index`.
    pub(crate) fn recently_unpredictable(&self, index: usize, cfg: &TrackerConfig) -> bool {
        self.last_unpredictable
            .is_some_and(|u| index <= u + cfg.unpredictable_memory_frames)
    }

    /// Slots whose points before a frame index are unverified (see
    /// [`ChainIdentity::review`]), with that index.
    pub(crate) fn unverified(&self) -> Option<(usize, &[usize])> {
        match self.unverified_before {
            Some(k) if !self.unverified.is_empty() => Some((k, &self.unverified)),
            _ => None,
        }
    }

    /// The detection nearest to `p` (px) within the base tolerance.
    fn at_place(&self, detections: &[Detection], p: [f64; 2]) -> Option<usize> {
        detections
            .iter()
            .enumerate()
            .map(|(j, d)| (j, (d.x_px - p[0]).hypot(d.y_px - p[1])))
            .filter(|(_, e)| *e <= self.base_tol_px)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)
    }

    /// The largest distance (spacings) of a chosen detection from its
    /// slot's prediction, over the slots measured in the frame before.
    fn miss(&self, chosen: &[Option<usize>], f: &FrameView) -> f64 {
        chosen
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.map(|j| (i, j)))
            .filter(|&(i, _)| f.fresh.get(i).copied().unwrap_or(false))
            .map(|(i, j)| {
                let (d, p) = (&f.detections[j], f.predicted_px[i]);
                (d.x_px - p[0]).hypot(d.y_px - p[1]) / self.spacing_px
            })
            .fold(0.0, f64::max)
    }

    /// Review the motion tracker's choice for one frame (`chosen[slot]`: a
    /// detection index) and replace it by the chain's where motion
    /// prediction does not hold. See the type's documentation.
    pub(crate) fn review(
        &mut self,
        chosen: &mut [Option<usize>],
        f: &FrameView,
        cfg: &TrackerConfig,
    ) {
        let k = f.index;
        let complete = chosen.iter().all(|c| c.is_some());
        let mut miss = self.miss(chosen, f);
        let fast = miss > cfg.unpredictable_spacings || self.recently_unpredictable(k, cfg);
        if complete && !fast && self.maps.len() > 1 {
            self.keep_fitting_maps(chosen, f, cfg);
        }
        if self.base.is_none() {
            self.settle_base_by_place(f.detections);
        }
        let bases: Vec<usize> = self.maps.iter().map(|m| m[0]).collect();
        // every moving target missed at once: the arm jumped, or all of it
        // is hidden; only a full chain with its base in place tells which
        let all_moving_missed = chosen
            .iter()
            .enumerate()
            .all(|(i, c)| c.is_none() || bases.contains(&i));
        // a slot left unmatched while detections are left over: the motion
        // may have outrun the gate (a target a link length away)
        let matched = chosen.iter().flatten().count();
        let left_over = !complete && f.detections.len() > matched;
        let ambiguous_before = self.ambiguous.len();
        if fast || (!complete && (all_moving_missed || left_over)) {
            match self.name_by_chain(f, cfg, fast) {
                Some(named) => {
                    chosen.copy_from_slice(&named);
                    self.started.get_or_insert(k);
                    miss = miss.max(self.miss(chosen, f));
                }
                None if fast => {
                    // nothing to check the motion's guess against
                    chosen.iter_mut().for_each(|c| *c = None);
                    self.ambiguous.push((k, (0..chosen.len()).collect()));
                }
                None => {}
            }
        }
        self.drop_moved_bases(chosen, f.detections);
        let ambiguous_now = self.ambiguous.len() > ambiguous_before;
        if miss > cfg.unpredictable_spacings || ambiguous_now {
            self.unpredictable.push(k);
            self.last_unpredictable = Some(k);
            self.max_miss_spacings = self.max_miss_spacings.max(miss);
        }
    }

    /// Keep the maps whose chain fits a frame where every slot is matched.
    fn keep_fitting_maps(&mut self, chosen: &[Option<usize>], f: &FrameView, cfg: &TrackerConfig) {
        let pts: Vec<[f64; 2]> = chosen
            .iter()
            .map(|c| c.map_or([f64::NAN; 2], |j| f.chain_pts[j]))
            .collect();
        let errs: Vec<f64> = self
            .maps
            .iter()
            .map(|m| {
                chain_distances(&pts, m)
                    .iter()
                    .zip(&self.links_m)
                    .map(|(d, l)| ((d / self.scale - l) / l).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        let best = errs.iter().cloned().fold(f64::INFINITY, f64::min);
        if !best.is_finite() {
            return;
        }
        let limit = (best + cfg.chain_ambiguity_margin).min(cfg.chain_fit_tolerance.max(best));
        let mut i = 0;
        self.maps.retain(|_| {
            i += 1;
            errs[i - 1] <= limit
        });
        self.settle_base_if_agreed();
    }

    fn settle_base_if_agreed(&mut self) {
        if let Some(first) = self.maps.first() {
            let b = first[0];
            if self.maps.iter().all(|m| m[0] == b) {
                self.base = Some(b);
            }
        }
    }

    /// The base is the end still found at its first place while the other
    /// ends are not.
    fn settle_base_by_place(&mut self, detections: &[Detection]) {
        let mut ends: Vec<usize> = self.maps.iter().map(|m| m[0]).collect();
        ends.sort_unstable();
        ends.dedup();
        let present: Vec<usize> = ends
            .iter()
            .copied()
            .filter(|&b| self.at_place(detections, self.first_px[b]).is_some())
            .collect();
        if ends.len() > 1 && present.len() == 1 {
            let b = present[0];
            self.maps.retain(|m| m[0] == b);
            self.base = Some(b);
        }
    }

    /// A base candidate measured away from its first place is no base.
    fn drop_moved_bases(&mut self, chosen: &[Option<usize>], detections: &[Detection]) {
        if self.maps.len() < 2 {
            return;
        }
        let tol = self.base_tol_px;
        let first = &self.first_px;
        let kept: Vec<Vec<usize>> = self
            .maps
            .iter()
            .filter(|m| {
                chosen[m[0]].is_none_or(|j| {
                    let d = &detections[j];
                    (d.x_px - first[m[0]][0]).hypot(d.y_px - first[m[0]][1]) <= tol
                })
            })
            .cloned()
            .collect();
        if !kept.is_empty() {
            self.maps = kept;
            self.settle_base_if_agreed();
        }
    }

    /// Name the frame's detections by the chain: for each candidate base
    /// found at its place, the orders of the other detections that fit the
    /// links; then per slot the detection every fitting order agrees on
    /// (None where they differ: reported). With `partial`, when no full
    /// chain is seen, the longest chain from the base that is (a hidden
    /// tip). None when no chain with its base in place is seen.
    fn name_by_chain(
        &mut self,
        f: &FrameView,
        cfg: &TrackerConfig,
        partial: bool,
    ) -> Option<Vec<Option<usize>>> {
        let n = self.first_px.len();
        let mut bases: Vec<usize> = self.maps.iter().map(|m| m[0]).collect();
        bases.sort_unstable();
        bases.dedup();
        let placed: Vec<(usize, usize)> = bases
            .iter()
            .filter_map(|&b| {
                self.at_place(f.detections, self.first_px[b])
                    .map(|j| (b, j))
            })
            .collect();
        let lowest = if partial { 1 } else { self.links_m.len() };
        let mut options: Vec<(usize, Vec<Vec<usize>>)> = Vec::new();
        for links in (lowest..=self.links_m.len()).rev() {
            for &(b, bj) in &placed {
                let fits = fitting_chains(
                    f.chain_pts,
                    &self.links_m[..links],
                    self.scale,
                    Some(bj),
                    cfg.chain_fit_tolerance,
                )?;
                if !fits.is_empty() {
                    options.push((b, best_within(fits, cfg.chain_ambiguity_margin)));
                }
            }
            if !options.is_empty() {
                break;
            }
        }
        if options.is_empty() {
            return None;
        }
        if options.len() == 1 {
            self.settle_map(options[0].0, f.index);
        }
        let mut slot_options: Vec<Vec<Option<usize>>> = Vec::new();
        for (b, orders) in &options {
            for m in self.maps.iter().filter(|m| m[0] == *b) {
                for o in orders {
                    let mut v = vec![None; n];
                    for (pos, &det) in o.iter().enumerate() {
                        v[m[pos]] = Some(det);
                    }
                    if !slot_options.contains(&v) {
                        slot_options.push(v);
                    }
                }
            }
        }
        let first = slot_options.first()?.clone();
        let mut out = first.clone();
        let mut undecided = Vec::new();
        for (slot, o) in out.iter_mut().enumerate() {
            if slot_options.iter().any(|v| v[slot] != first[slot]) {
                *o = None;
                undecided.push(slot);
            }
        }
        if !undecided.is_empty() {
            self.ambiguous.push((f.index, undecided));
        }
        Some(out)
    }

    /// The chain names frame `index` from base slot `b`: the base is
    /// settled, and of the maps from it one is kept. The others (the first
    /// frame fitted several orders from this base) are the same chain under
    /// other slot names: the points the slots where they differ carried
    /// before this frame are unverified.
    fn settle_map(&mut self, b: usize, index: usize) {
        self.maps.retain(|m| m[0] == b);
        self.base = Some(b);
        if self.maps.len() > 1 {
            let keep = self.maps[0].clone();
            for m in &self.maps[1..] {
                for (x, y) in keep.iter().zip(m) {
                    if x != y && !self.unverified.contains(x) {
                        self.unverified.push(*x);
                    }
                }
            }
            self.maps.truncate(1);
            self.unverified_before = Some(index);
        }
    }
}

/// What the link lengths' constancy says about a smoothly tracked chain
/// ([`settle_by_constancy`]).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Constancy {
    /// The order of the mean positions has no rival: keep it.
    Kept,
    /// Another order from the same base keeps its link lengths steadier.
    Changed(Vec<usize>),
    /// Rival orders keep their lengths equally steady: the targets cannot
    /// be told apart.
    Undecided,
}

/// The chain order `ids` (slot of each position, base first) of a smoothly
/// tracked recording comes from the slots' mean positions. Where another
/// order from the same base fits those as well (within
/// `chain_ambiguity_margin`: equal links at a mean joint angle near +-120
/// deg), the one whose link lengths stay steadiest over the frames is the
/// chain (a rigid link keeps its length; the distance between two targets
/// it does not join changes as the joint between them moves): `positions`
/// are the slots' measured positions per frame (px, None where not
/// measured).
pub(crate) fn settle_by_constancy(
    ids: &[usize],
    mean_px: &[[f64; 2]],
    positions: &[Vec<Option<[f64; 2]>>],
    cfg: &TrackerConfig,
) -> Constancy {
    let Some(l) = cfg.link_lengths_m.as_ref() else {
        return Constancy::Kept;
    };
    if cfg.order.is_some() || l.len() + 1 != ids.len() || ids.len() != mean_px.len() {
        return Constancy::Kept;
    }
    let (pts, scale) = cfg.chain_points(mean_px);
    let scale = scale.unwrap_or_else(|| chain_scale(&chain_distances(&pts, ids), l, None));
    let Some(fits) = fitting_chains(&pts, l, scale, Some(ids[0]), cfg.chain_fit_tolerance) else {
        return Constancy::Kept;
    };
    let rivals = best_within(fits, cfg.chain_ambiguity_margin);
    if rivals.len() < 2 {
        return Constancy::Kept;
    }
    // relative variance of each order's link lengths over the frames
    let frames: Vec<Vec<[f64; 2]>> = positions
        .iter()
        .filter(|row| row.iter().all(|p| p.is_some()))
        .map(|row| {
            let px: Vec<[f64; 2]> = row.iter().map(|p| p.unwrap_or([f64::NAN; 2])).collect();
            cfg.chain_points(&px).0
        })
        .collect();
    if frames.len() < 2 {
        return Constancy::Undecided;
    }
    let mut scored: Vec<(f64, &Vec<usize>)> = rivals
        .iter()
        .map(|o| {
            let mut v = 0.0;
            for (i, li) in l.iter().enumerate() {
                let d: Vec<f64> = frames
                    .iter()
                    .map(|p| {
                        let (a, b) = (p[o[i]], p[o[i + 1]]);
                        (a[0] - b[0]).hypot(a[1] - b[1]) / scale / li
                    })
                    .collect();
                let m = d.iter().sum::<f64>() / d.len() as f64;
                v += d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / d.len() as f64;
            }
            (v, o)
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    // clearly steadier: a quarter of the rival's variance, and above the
    // noise (a relative length variance of 1e-8 is 0.03 px on 300 px)
    if scored[1].0 > 4.0 * scored[0].0 && scored[1].0 > 1e-8 {
        if scored[0].1.as_slice() == ids {
            Constancy::Kept
        } else {
            Constancy::Changed(scored[0].1.clone())
        }
    } else {
        Constancy::Undecided
    }
}

/// What [`ChainIdentity`] found in a whole recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IdentityReport {
    /// Frames (numbers) where motion prediction did not hold.
    pub unpredictable_frames: Vec<u64>,
    /// The largest prediction miss, first-frame spacings.
    pub max_miss_spacings: f64,
    /// Frames (numbers) with targets left unidentified.
    pub ambiguous_frames: Vec<u64>,
}

impl IdentityReport {
    /// The report as warnings (none for smooth footage).
    pub fn warnings(&self) -> Vec<crate::warning::Warning> {
        use crate::warning::Warning;
        let mut w = Vec::new();
        if let Some(&first_frame) = self.unpredictable_frames.first() {
            w.push(Warning::UnpredictableMotion {
                frames: self.unpredictable_frames.len(),
                first_frame,
                max_miss_spacings: self.max_miss_spacings,
            });
        }
        if !self.ambiguous_frames.is_empty() {
            w.push(Warning::AmbiguousIdentities {
                count: self.ambiguous_frames.len(),
                frames: self
                    .ambiguous_frames
                    .iter()
                    .take(crate::warning::Warning::MAX_LISTED_FRAMES)
                    .copied()
                    .collect(),
            });
        }
        w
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
            .any(|l| (l.a.min(l.b), l.a.max(l.b)) == (1, 2) && l.length == 300.0));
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

    #[test]
    fn fitting_chains_from_a_fixed_base() {
        // equal links, joint angle 120 deg: joint and tip interchangeable
        let l = [0.3, 0.3];
        let a = 60f64.to_radians();
        let eq = [[0.0, 0.0], [300.0, 0.0], [300.0 * a.cos(), 300.0 * a.sin()]];
        let fits = fitting_chains(&eq, &l, 1000.0, Some(0), 0.1).unwrap();
        assert_eq!(best_within(fits, 0.03).len(), 2);
        // at 131 deg the other order is 18 % off: one chain
        let b = 49f64.to_radians();
        let p = [
            [0.0, 0.0],
            [300.0, 0.0],
            [300.0 - 300.0 * b.cos(), 300.0 * b.sin()],
        ];
        let fits = fitting_chains(&p, &l, 1000.0, Some(0), 0.1).unwrap();
        assert_eq!(best_within(fits, 0.03), vec![vec![0, 1, 2]]);
        // from any base, the chain and its reversal
        let fits = fitting_chains(&p, &l, 1000.0, None, 0.1).unwrap();
        assert_eq!(best_within(fits, 0.03).len(), 2);
        // too few points: none
        assert!(fitting_chains(&p[..2], &l, 1000.0, None, 0.1)
            .unwrap()
            .is_empty());
    }

    #[test]
    fn constancy_tells_the_joint_from_the_tip() {
        let cfg = TrackerConfig {
            link_lengths_m: Some(vec![0.3, 0.3]),
            scale_px_per_m: Some(1000.0),
            ..TrackerConfig::default()
        };
        // a joint angle vibrating about 120 deg: slot 1 the joint, 2 the tip
        let frames: Vec<Vec<Option<[f64; 2]>>> = (0..50)
            .map(|k| {
                let q1 = 0.2 * (k as f64 * 0.3).sin();
                let q2 = 120f64.to_radians() + 0.05 * (k as f64 * 0.7).cos();
                let j = [300.0 * q1.cos(), 300.0 * q1.sin()];
                let t = [
                    j[0] + 300.0 * (q1 + q2).cos(),
                    j[1] + 300.0 * (q1 + q2).sin(),
                ];
                vec![Some([0.0, 0.0]), Some(j), Some(t)]
            })
            .collect();
        let mean: Vec<[f64; 2]> = (0..3)
            .map(|i| {
                let n = frames.len() as f64;
                let (x, y) = frames.iter().fold((0.0, 0.0), |a, f| {
                    let p = f[i].unwrap();
                    (a.0 + p[0], a.1 + p[1])
                });
                [x / n, y / n]
            })
            .collect();
        assert_eq!(
            settle_by_constancy(&[0, 2, 1], &mean, &frames, &cfg),
            Constancy::Changed(vec![0, 1, 2])
        );
        assert_eq!(
            settle_by_constancy(&[0, 1, 2], &mean, &frames, &cfg),
            Constancy::Kept
        );
        // a rigid joint: nothing tells them apart
        let rigid: Vec<Vec<Option<[f64; 2]>>> = frames
            .iter()
            .enumerate()
            .map(|(k, _)| {
                let q1 = 0.2 * (k as f64 * 0.3).sin();
                let q2 = 120f64.to_radians();
                let j = [300.0 * q1.cos(), 300.0 * q1.sin()];
                let t = [
                    j[0] + 300.0 * (q1 + q2).cos(),
                    j[1] + 300.0 * (q1 + q2).sin(),
                ];
                vec![Some([0.0, 0.0]), Some(j), Some(t)]
            })
            .collect();
        assert_eq!(
            settle_by_constancy(&[0, 1, 2], &mean, &rigid, &cfg),
            Constancy::Undecided
        );
    }
}
