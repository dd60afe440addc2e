//! Tracking: per-frame detections in, named trajectories out.
//!
//! predict (constant velocity, [`predict`]) -> gated global assignment
//! ([`assign`], never greedy) -> gaps bridged with a memory of several frames
//! -> identities ([`identity`]: chain order with an arm, reading order
//! without, `[targets] order` over both).
//!
//! Feed a [`Tracker`] the frames in order; each [`Tracker::push`] returns that
//! frame's points by identity (flag [`PointFlag::Predicted`] for a target not
//! seen in it). [`Tracker::finish`] returns the [`Tracks`]: gaps of up to
//! `memory_frames` between two measurements are filled by linear
//! interpolation ([`PointFlag::Interpolated`]), longer ones and the ends are
//! [`PointFlag::Missing`]. A target lost for longer than the memory keeps
//! its identity and is picked up again near where it was last seen.
//!
//! ```
//! use modecap::detect::{Detection, FrameDetections};
//! use modecap::track::{Tracker, TrackerConfig, PointFlag};
//! let det = |x: f64, y: f64| Detection { x_px: x, y_px: y, area_px: 300.0,
//!     diameter_px: 20.0, circularity: 1.0, contrast: 100.0 };
//! let mut t = Tracker::new(TrackerConfig { count: Some(2), ..TrackerConfig::default() });
//! for k in 0..5u64 {
//!     let dx = k as f64;
//!     // the detector lists the targets in any order; in frame 2 one is missing
//!     let mut targets = vec![det(300.0 - dx, 100.0), det(100.0 + dx, 50.0)];
//!     if k == 2 { targets.pop(); }
//!     t.push(&FrameDetections { frame: k, time_s: k as f64 / 30.0, targets,
//!         rejected: Vec::new(), summary: Default::default() }).unwrap();
//! }
//! let tracks = t.finish().unwrap();
//! // identity 0 is the top target (reading order); frame 2 is interpolated
//! assert_eq!(tracks.points[0][2].flag, PointFlag::Interpolated);
//! assert!((tracks.points[0][2].x_px - 102.0).abs() < 1e-9);
//! assert!((tracks.points[1][4].x_px - 296.0).abs() < 1e-9);
//! ```

pub mod assign;
pub mod debug;
pub mod identity;
pub mod predict;

use crate::detect::{Detection, FrameDetections};
use crate::error::{Error, Result};
use crate::rig::Rig;
use predict::ConstantVelocity;
use serde::Serialize;

/// How a point of a track was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PointFlag {
    /// A detection.
    Measured,
    /// Not detected in this frame: the motion prediction (streaming only).
    Predicted,
    /// Not detected: interpolated between measurements (in [`Tracks`]).
    Interpolated,
    /// Unknown (before the first, after the last measurement, or a gap
    /// longer than the memory); the coordinates are NaN.
    Missing,
}

impl PointFlag {
    /// The lower-case name used in CSV files.
    pub fn as_str(self) -> &'static str {
        match self {
            PointFlag::Measured => "measured",
            PointFlag::Predicted => "predicted",
            PointFlag::Interpolated => "interpolated",
            PointFlag::Missing => "missing",
        }
    }
}

/// One target in one frame, image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub x_px: f64,
    pub y_px: f64,
    pub flag: PointFlag,
}

impl TrackPoint {
    fn missing() -> Self {
        TrackPoint {
            x_px: f64::NAN,
            y_px: f64::NAN,
            flag: PointFlag::Missing,
        }
    }

    /// The position, unless missing.
    pub fn position_px(&self) -> Option<[f64; 2]> {
        (self.flag != PointFlag::Missing).then_some([self.x_px, self.y_px])
    }
}

/// A window where a detector may look for a target in the next frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SearchWindow {
    pub x_px: f64,
    pub y_px: f64,
    pub radius_px: f64,
}

/// Tracker settings. [`TrackerConfig::from_rig`] fills them from a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// How many targets to track (`[targets] count`, or links + 1). None:
    /// every detection of the first non-empty frame. With more detections
    /// than that, see `warmup_frames`.
    pub count: Option<usize>,
    /// Largest step (px) a target may make from its prediction between two
    /// frames. None: 0.45 x the smallest distance between two targets in the
    /// first frame, so that a detection can never be taken for a neighbour.
    pub gate_px: Option<f64>,
    /// The gate grows by this fraction per frame a target has been missing ...
    pub gate_growth_per_missed_frame: f64,
    /// ... up to this factor.
    pub max_gate_factor: f64,
    /// Gaps of up to this many frames between two measurements are
    /// interpolated.
    pub memory_frames: u64,
    /// Velocity gain of the alpha-beta predictor, (0, 1].
    pub velocity_gain: f64,
    /// With an arm: its link lengths, base first (chain-order identities).
    pub link_lengths_m: Option<Vec<f64>>,
    /// Image scale for the chain order (None: fitted).
    pub scale_px_per_m: Option<f64>,
    /// `[targets] order`: identity i = target `order[i]` in first-frame
    /// reading order.
    pub order: Option<Vec<usize>>,
    /// When the first frame with enough detections has more than `count`,
    /// the targets are chosen after this many frames: those followed through
    /// most of them (clutter comes and goes), then the roundest.
    pub warmup_frames: usize,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            count: None,
            gate_px: None,
            gate_growth_per_missed_frame: 0.25,
            max_gate_factor: 2.0,
            memory_frames: 60,
            velocity_gain: 0.5,
            link_lengths_m: None,
            scale_px_per_m: None,
            order: None,
            warmup_frames: 10,
        }
    }
}

impl TrackerConfig {
    /// Settings from a rig: target count, arm link lengths, image scale and
    /// `[targets] order`.
    pub fn from_rig(rig: &Rig) -> Self {
        TrackerConfig {
            count: rig.expected_target_count(),
            link_lengths_m: rig
                .arm
                .as_ref()
                .map(|a| a.links.iter().map(|l| l.length_m).collect()),
            scale_px_per_m: rig.camera.as_ref().and_then(|c| c.scale_px_per_m()),
            order: rig.targets.as_ref().and_then(|t| t.order.clone()),
            ..TrackerConfig::default()
        }
    }
}

/// Named trajectories: `points[target][k]` is target `target` in the k-th
/// frame received (`frames[k]`, `times_s[k]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tracks {
    pub frames: Vec<u64>,
    pub times_s: Vec<f64>,
    pub points: Vec<Vec<TrackPoint>>,
}

impl Tracks {
    /// Number of targets.
    pub fn target_count(&self) -> usize {
        self.points.len()
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// All targets' positions in frame index `k` (NaN when missing).
    pub fn positions_px(&self, k: usize) -> Vec<[f64; 2]> {
        self.points
            .iter()
            .map(|t| t.get(k).map_or([f64::NAN; 2], |p| [p.x_px, p.y_px]))
            .collect()
    }

    /// Count of points with each flag: measured, interpolated, missing.
    pub fn flag_counts(&self) -> [usize; 3] {
        let mut c = [0; 3];
        for p in self.points.iter().flatten() {
            match p.flag {
                PointFlag::Measured => c[0] += 1,
                PointFlag::Interpolated | PointFlag::Predicted => c[1] += 1,
                PointFlag::Missing => c[2] += 1,
            }
        }
        c
    }
}

/// One tracked target while tracking.
#[derive(Debug, Clone)]
struct Slot {
    filter: ConstantVelocity,
    // running mean and sum of squared deviations of measured positions
    n: u64,
    mean: [f64; 2],
    m2: f64,
    first_px: [f64; 2],
}

impl Slot {
    fn observe(&mut self, z: [f64; 2]) {
        self.n += 1;
        let d = [z[0] - self.mean[0], z[1] - self.mean[1]];
        self.mean[0] += d[0] / self.n as f64;
        self.mean[1] += d[1] / self.n as f64;
        self.m2 += d[0] * (z[0] - self.mean[0]) + d[1] * (z[1] - self.mean[1]);
    }

    fn rms_motion_px(&self) -> f64 {
        if self.n > 1 {
            (self.m2 / self.n as f64).sqrt()
        } else {
            0.0
        }
    }
}

/// The streaming tracker. See the module documentation.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    slots: Vec<Slot>,
    gate_px: f64,
    /// median distance from a target to its nearest neighbour, first frame
    spacing_px: f64,
    /// with an arm: the links as slot pairs and their first-frame lengths
    links: Vec<(usize, usize, f64)>,
    frames: Vec<u64>,
    times_s: Vec<f64>,
    /// per frame, per slot (empty before initialisation)
    history: Vec<Vec<TrackPoint>>,
    last_frame: Option<u64>,
    /// frames held back while choosing among too many candidates
    pending: Vec<FrameDetections>,
}

impl Tracker {
    /// A tracker with these settings.
    pub fn new(cfg: TrackerConfig) -> Self {
        Tracker {
            cfg,
            slots: Vec::new(),
            gate_px: 0.0,
            spacing_px: 0.0,
            links: Vec::new(),
            frames: Vec::new(),
            times_s: Vec::new(),
            history: Vec::new(),
            last_frame: None,
            pending: Vec::new(),
        }
    }

    /// Whether the targets have been found (a first frame with enough
    /// detections).
    pub fn is_initialised(&self) -> bool {
        !self.slots.is_empty()
    }

    /// The gate radius (px) for a target seen in the previous frame.
    pub fn gate_px(&self) -> f64 {
        self.gate_px
    }

    fn slot_gate(&self, s: &Slot, frame: u64) -> f64 {
        let missed = s.filter.frames_since(frame).saturating_sub(1) as f64;
        self.gate_px
            * (1.0 + self.cfg.gate_growth_per_missed_frame * missed).min(self.cfg.max_gate_factor)
    }

    /// Where to look for each target (by identity) in `frame`: a window of
    /// the gate radius around its constant-velocity prediction. None while
    /// not initialised or when some target was missed in the last frame
    /// (search the full frame then). For smooth motion (an arm vibrating);
    /// a structure shaken by more than the gate per frame needs full frames.
    pub fn search_windows(&self, frame: u64) -> Option<Vec<SearchWindow>> {
        if self.slots.is_empty() {
            return None;
        }
        let ids = self.identities().ok()?;
        ids.iter()
            .map(|&s| {
                let slot = &self.slots[s];
                if self
                    .last_frame
                    .is_some_and(|lf| slot.filter.last_frame < lf)
                {
                    return None;
                }
                let p = slot.filter.predict(frame);
                Some(SearchWindow {
                    x_px: p[0],
                    y_px: p[1],
                    radius_px: self.slot_gate(slot, frame),
                })
            })
            .collect()
    }

    /// Process the next frame (frame numbers must increase). Returns the
    /// frame's points by identity (empty until initialised).
    pub fn push(&mut self, det: &FrameDetections) -> Result<Vec<TrackPoint>> {
        if let Some(last) = self.last_frame {
            if det.frame <= last {
                return Err(Error::invalid(format!(
                    "tracker: frame {} after frame {last}: frames must come in increasing order",
                    det.frame
                )));
            }
        }
        for d in &det.targets {
            if !(d.x_px.is_finite() && d.y_px.is_finite()) {
                return Err(Error::invalid(format!(
                    "tracker: frame {}: a detection has a non-finite position",
                    det.frame
                )));
            }
        }
        self.last_frame = Some(det.frame);
        self.frames.push(det.frame);
        self.times_s.push(det.time_s);
        if self.slots.is_empty() {
            let want = self.cfg.count.unwrap_or(det.targets.len());
            if self.pending.is_empty() {
                if want == 0 || det.targets.len() < want {
                    self.history.push(Vec::new());
                    return Ok(Vec::new());
                }
                if det.targets.len() == want && self.fits_the_chain(&det.targets) {
                    let row = self.initialise(det, det.targets.clone());
                    self.history.push(row);
                    return self.last_row();
                }
            }
            self.pending.push(det.clone());
            if self.pending.len() < self.cfg.warmup_frames.max(1) {
                return Ok(Vec::new());
            }
            self.resolve_pending()?;
            return self.last_row();
        }
        let row = self.step(det)?;
        self.history.push(row);
        self.last_row()
    }

    /// With an arm: do these detections make the chain (every link within
    /// 10 % of its length)? A hidden target and a stray blob in the first
    /// frame would otherwise start a wrong track. Without an arm: yes.
    fn fits_the_chain(&self, d: &[Detection]) -> bool {
        match &self.cfg.link_lengths_m {
            Some(l) if l.len() + 1 == d.len() => {
                let p: Vec<[f64; 2]> = d.iter().map(|t| [t.x_px, t.y_px]).collect();
                identity::chain_fit_error(&p, l, self.cfg.scale_px_per_m).is_none_or(|e| e < 0.1)
            }
            _ => true,
        }
    }

    fn last_row(&self) -> Result<Vec<TrackPoint>> {
        if self.slots.is_empty() {
            return Ok(Vec::new());
        }
        let ids = self.identities()?;
        let row = &self.history[self.history.len() - 1];
        Ok(ids.iter().map(|&s| row[s]).collect())
    }

    /// Choose the targets among the candidates of the first held-back frame
    /// (followed through the others), then track the held-back frames.
    fn resolve_pending(&mut self) -> Result<()> {
        let pending = std::mem::take(&mut self.pending);
        let Some(first) = pending.first() else {
            return Ok(());
        };
        let want = self.cfg.count.unwrap_or(first.targets.len());
        let pts: Vec<[f64; 2]> = first.targets.iter().map(|d| [d.x_px, d.y_px]).collect();
        // follow each candidate within 0.45 x the median nearest-neighbour
        // distance (clutter packed together must not shrink it)
        let r = 0.45 * median_nn_distance(&pts).max(2.0);
        let mut score: Vec<(usize, usize)> = (0..pts.len())
            .map(|i| {
                let mut pos = pts[i];
                let mut hits = 0;
                for f in &pending[1..] {
                    let near = f
                        .targets
                        .iter()
                        .map(|d| ([d.x_px, d.y_px], (d.x_px - pos[0]).hypot(d.y_px - pos[1])))
                        .filter(|(_, dist)| *dist <= r)
                        .min_by(|a, b| a.1.total_cmp(&b.1));
                    if let Some((p, _)) = near {
                        pos = p;
                        hits += 1;
                    }
                }
                (i, hits)
            })
            .collect();
        // persistent = followed through 80 % of the frames; among those, the
        // roundest
        let need = (0.8 * (pending.len() - 1) as f64).floor() as usize;
        score.sort_by(|a, b| {
            let (da, db) = (&first.targets[a.0], &first.targets[b.0]);
            (b.1 >= need)
                .cmp(&(a.1 >= need))
                .then(db.circularity.total_cmp(&da.circularity))
                .then(b.1.cmp(&a.1))
                .then(db.contrast.total_cmp(&da.contrast))
        });
        let mut chosen: Vec<Detection> = score
            .iter()
            .take(want)
            .map(|(i, _)| first.targets[*i].clone())
            .collect();
        // with an arm: among the persistent candidates, the ones that make
        // the chain (a static round blob is no target just for being round)
        if let Some(l) = &self.cfg.link_lengths_m {
            let persistent: Vec<usize> = score
                .iter()
                .filter(|(_, h)| *h >= need)
                .map(|(i, _)| *i)
                .collect();
            if l.len() + 1 == want && persistent.len() > want {
                let p: Vec<[f64; 2]> = persistent.iter().map(|&i| pts[i]).collect();
                if let Some(sub) = identity::best_chain_subset(&p, l, self.cfg.scale_px_per_m) {
                    chosen = sub
                        .iter()
                        .map(|&k| first.targets[persistent[k]].clone())
                        .collect();
                }
            }
        }
        let row = self.initialise(first, chosen);
        self.history.push(row);
        for f in &pending[1..] {
            let row = self.step(f)?;
            self.history.push(row);
        }
        Ok(())
    }

    fn initialise(&mut self, det: &FrameDetections, chosen: Vec<Detection>) -> Vec<TrackPoint> {
        let pts: Vec<[f64; 2]> = chosen.iter().map(|d| [d.x_px, d.y_px]).collect();
        // slots in first-frame reading order
        let refs: Vec<&Detection> = chosen.iter().collect();
        let tol = row_tolerance(&refs);
        let order = identity::reading_order(&pts, tol);
        self.slots = order
            .iter()
            .map(|&i| {
                let mut s = Slot {
                    filter: ConstantVelocity::new(pts[i], det.frame, self.cfg.velocity_gain),
                    n: 0,
                    mean: [0.0, 0.0],
                    m2: 0.0,
                    first_px: pts[i],
                };
                s.observe(pts[i]);
                s
            })
            .collect();
        self.spacing_px = median_nn_distance(&pts);
        // with an arm: which slots the links join (best chain ordering of the
        // first frame), and how long they are
        self.links.clear();
        if let Some(l) = &self.cfg.link_lengths_m {
            let slot_pts: Vec<[f64; 2]> = order.iter().map(|&i| pts[i]).collect();
            if l.len() + 1 == slot_pts.len() {
                if let Some(o) = identity::best_chain_order(&slot_pts, l, self.cfg.scale_px_per_m) {
                    for w in o.windows(2) {
                        let (a, b) = (slot_pts[w[0]], slot_pts[w[1]]);
                        self.links
                            .push((w[0], w[1], (a[0] - b[0]).hypot(a[1] - b[1])));
                    }
                }
            }
        }
        self.gate_px = match self.cfg.gate_px {
            Some(g) => g,
            None => {
                let dmin = min_distance(&pts);
                if dmin.is_finite() {
                    (0.45 * dmin).max(1.0)
                } else {
                    50.0
                }
            }
        };
        self.slots
            .iter()
            .map(|s| TrackPoint {
                x_px: s.first_px[0],
                y_px: s.first_px[1],
                flag: PointFlag::Measured,
            })
            .collect()
    }

    /// Predictions by neighbourhood consensus. Targets on one structure move
    /// together: a building frame shaken by hand moves its top storey by 80 %
    /// of the dot spacing between two frames, in any direction, so that no
    /// per-target gate can separate a target from its neighbour. Each
    /// target's displacement is chosen among hypotheses (its constant-velocity
    /// prediction, and the offsets to the detections within 0.95 spacing of
    /// it or of its 4 nearest neighbours) as the translation that brings its
    /// neighbourhood (targets within 6.5 spacings) closest to detections, each
    /// term clipped at 0.3 spacing. A shift by one spacing (the alias of a
    /// regular row of dots) leaves the end of the row without a detection,
    /// so it loses to the true displacement.
    fn consensus_predictions(&self, frame: u64, det: &FrameDetections) -> Vec<[f64; 2]> {
        let n = self.slots.len();
        let last: Vec<[f64; 2]> = self.slots.iter().map(|s| s.filter.position_px).collect();
        let cv: Vec<[f64; 2]> = self.slots.iter().map(|s| s.filter.predict(frame)).collect();
        let s = self.spacing_px;
        if !(s.is_finite() && s > 0.0) || n < 2 || det.targets.is_empty() {
            return cv;
        }
        let d: Vec<[f64; 2]> = det.targets.iter().map(|t| [t.x_px, t.y_px]).collect();
        let dist2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
        let reach2 = (0.95 * s).powi(2);
        // each slot's own hypotheses: displacement vectors
        let own: Vec<Vec<[f64; 2]>> = (0..n)
            .map(|i| {
                let mut h = vec![[cv[i][0] - last[i][0], cv[i][1] - last[i][1]]];
                for p in &d {
                    if dist2(*p, last[i]) <= reach2 || dist2(*p, cv[i]) <= reach2 {
                        h.push([p[0] - last[i][0], p[1] - last[i][1]]);
                    }
                }
                h
            })
            .collect();
        let clip2 = (0.3 * s).powi(2);
        let hood2 = (6.5 * s).powi(2);
        (0..n)
            .map(|i| {
                let mut by_dist: Vec<(f64, usize)> =
                    (0..n).map(|j| (dist2(last[i], last[j]), j)).collect();
                by_dist.sort_by(|a, b| a.0.total_cmp(&b.0));
                let hood: Vec<usize> = by_dist
                    .iter()
                    .filter(|(d2, _)| *d2 <= hood2)
                    .map(|(_, j)| *j)
                    .collect();
                let v0 = own[i][0];
                let mut best = (f64::INFINITY, f64::INFINITY, v0);
                for &(_, k) in by_dist.iter().take(5) {
                    for v in &own[k] {
                        let cost: f64 = hood
                            .iter()
                            .map(|&j| {
                                let q = [last[j][0] + v[0], last[j][1] + v[1]];
                                d.iter().map(|p| dist2(*p, q)).fold(clip2, f64::min)
                            })
                            .sum();
                        let tie = dist2(*v, v0);
                        if cost < best.0 - 1e-9 || (cost <= best.0 + 1e-9 && tie < best.1) {
                            best = (cost, tie, *v);
                        }
                    }
                }
                [last[i][0] + best.2[0], last[i][1] + best.2[1]]
            })
            .collect()
    }

    /// The links are rigid: a matched pair of linked targets whose distance
    /// is off its first-frame length by more than max(5 px, 5 %) holds a
    /// wrong detection (a stray blob taken for a hidden target). The target
    /// with the most such links (then the larger assignment cost) is left
    /// unmatched, until no link is broken.
    fn enforce_links(
        &self,
        a: &mut [Option<usize>],
        cost: &[f64],
        m: usize,
        cand: &[usize],
        det: &FrameDetections,
    ) {
        if self.links.is_empty() {
            return;
        }
        loop {
            let mut broken = vec![0usize; a.len()];
            for &(i, j, len) in &self.links {
                if let (Some(ai), Some(aj)) = (a[i], a[j]) {
                    let (p, q) = (&det.targets[cand[ai]], &det.targets[cand[aj]]);
                    let d = (p.x_px - q.x_px).hypot(p.y_px - q.y_px);
                    if (d - len).abs() > (0.05 * len).max(5.0) {
                        broken[i] += 1;
                        broken[j] += 1;
                    }
                }
            }
            let worst = (0..a.len()).filter(|&i| broken[i] > 0).max_by(|&x, &y| {
                let cx = a[x].map_or(0.0, |j| cost[x * m + j]);
                let cy = a[y].map_or(0.0, |j| cost[y * m + j]);
                broken[x].cmp(&broken[y]).then(cx.total_cmp(&cy))
            });
            match worst {
                Some(i) => a[i] = None,
                None => return,
            }
        }
    }

    fn step(&mut self, det: &FrameDetections) -> Result<Vec<TrackPoint>> {
        let frame = det.frame;
        let n = self.slots.len();
        let preds = self.consensus_predictions(frame, det);
        let gates: Vec<f64> = self
            .slots
            .iter()
            .map(|s| self.slot_gate(s, frame))
            .collect();
        let gmax = gates.iter().cloned().fold(0.0, f64::max);
        // only detections within some gate take part
        let cand: Vec<usize> = det
            .targets
            .iter()
            .enumerate()
            .filter(|(_, d)| {
                preds
                    .iter()
                    .any(|p| (d.x_px - p[0]).hypot(d.y_px - p[1]) <= gmax)
            })
            .map(|(j, _)| j)
            .collect();
        let m = cand.len();
        let mut cost = vec![0.0; n * m];
        for (i, p) in preds.iter().enumerate() {
            for (jj, &j) in cand.iter().enumerate() {
                let d = &det.targets[j];
                cost[i * m + jj] = (d.x_px - p[0]).powi(2) + (d.y_px - p[1]).powi(2);
            }
        }
        let gates_sq: Vec<f64> = gates.iter().map(|g| g * g).collect();
        let mut a = assign::gated_assignment(&cost, n, m, &gates_sq)?;
        self.enforce_links(&mut a, &cost, m, &cand, det);
        let mut row = Vec::with_capacity(n);
        for (i, slot) in self.slots.iter_mut().enumerate() {
            match a[i] {
                Some(jj) => {
                    let d = &det.targets[cand[jj]];
                    let z = [d.x_px, d.y_px];
                    slot.filter.update(z, frame);
                    slot.observe(z);
                    row.push(TrackPoint {
                        x_px: z[0],
                        y_px: z[1],
                        flag: PointFlag::Measured,
                    });
                }
                None => {
                    if slot.filter.frames_since(frame) > self.cfg.memory_frames {
                        row.push(TrackPoint::missing());
                    } else {
                        row.push(TrackPoint {
                            x_px: preds[i][0],
                            y_px: preds[i][1],
                            flag: PointFlag::Predicted,
                        });
                    }
                }
            }
        }
        Ok(row)
    }

    /// The slot of each identity, from what has been seen so far. With an
    /// arm the base is the target that moves least, so the chain order may
    /// change during the first frames; [`Tracker::finish`] uses all frames.
    pub fn identities(&self) -> Result<Vec<usize>> {
        let n = self.slots.len();
        let reading: Vec<usize> = (0..n).collect();
        if let Some(order) = &self.cfg.order {
            return identity::apply_order(&reading, order);
        }
        match &self.cfg.link_lengths_m {
            Some(l) if l.len() + 1 == n => {
                let mean: Vec<[f64; 2]> = self.slots.iter().map(|s| s.mean).collect();
                let motion: Vec<f64> = self.slots.iter().map(|s| s.rms_motion_px()).collect();
                identity::chain_order(&mean, &motion, l, self.cfg.scale_px_per_m)
            }
            _ => Ok(reading),
        }
    }

    /// End of the input: identities from all frames, gaps interpolated.
    pub fn finish(mut self) -> Result<Tracks> {
        self.resolve_pending()?;
        let n = self.slots.len();
        let ids = if n > 0 {
            self.identities()?
        } else {
            Vec::new()
        };
        let frames = self.frames;
        let nf = frames.len();
        let mut points = Vec::with_capacity(n);
        for &s in &ids {
            let mut track: Vec<TrackPoint> = self
                .history
                .iter()
                .map(|row| row.get(s).copied().unwrap_or_else(TrackPoint::missing))
                .collect();
            let measured: Vec<usize> = (0..nf)
                .filter(|&k| track[k].flag == PointFlag::Measured)
                .collect();
            for p in track.iter_mut() {
                if p.flag != PointFlag::Measured {
                    *p = TrackPoint::missing();
                }
            }
            for w in measured.windows(2) {
                let (a, b) = (w[0], w[1]);
                if b == a + 1 || frames[b] - frames[a] > self.cfg.memory_frames + 1 {
                    continue;
                }
                let (pa, pb) = (track[a], track[b]);
                let span = (frames[b] - frames[a]) as f64;
                for k in a + 1..b {
                    let t = (frames[k] - frames[a]) as f64 / span;
                    track[k] = TrackPoint {
                        x_px: pa.x_px + t * (pb.x_px - pa.x_px),
                        y_px: pa.y_px + t * (pb.y_px - pa.y_px),
                        flag: PointFlag::Interpolated,
                    };
                }
            }
            points.push(track);
        }
        Ok(Tracks {
            frames,
            times_s: self.times_s,
            points,
        })
    }
}

/// Smallest distance between two points (infinite for fewer than two).
fn min_distance(pts: &[[f64; 2]]) -> f64 {
    let mut dmin = f64::INFINITY;
    for (i, a) in pts.iter().enumerate() {
        for b in &pts[i + 1..] {
            dmin = dmin.min((a[0] - b[0]).hypot(a[1] - b[1]));
        }
    }
    dmin
}

/// Median over the points of the distance to the nearest other point.
fn median_nn_distance(pts: &[[f64; 2]]) -> f64 {
    let mut nn: Vec<f64> = pts
        .iter()
        .enumerate()
        .map(|(i, a)| {
            pts.iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite())
        .collect();
    if nn.is_empty() {
        return f64::INFINITY;
    }
    nn.sort_by(f64::total_cmp);
    nn[nn.len() / 2]
}

/// Row tolerance for reading order: the median target diameter (at least 1 px).
fn row_tolerance(d: &[&Detection]) -> f64 {
    let mut v: Vec<f64> = d
        .iter()
        .map(|d| d.diameter_px)
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2].max(1.0)
}

/// Track a whole sequence of frames.
pub fn track_all<'a>(
    cfg: TrackerConfig,
    frames: impl IntoIterator<Item = &'a FrameDetections>,
) -> Result<Tracks> {
    let mut t = Tracker::new(cfg);
    for f in frames {
        t.push(f)?;
    }
    t.finish()
}

/// Write `tracks.csv` atomically: `frame,time_s,target,x_px,y_px[,x_m,y_m],flag`,
/// one row per frame and target (empty coordinates when missing). With a
/// camera model the world coordinates are added, after undistorting through
/// `lens` when given.
pub fn write_tracks_csv(
    path: &std::path::Path,
    tracks: &Tracks,
    camera: Option<&crate::camera::CameraModel>,
    lens: Option<&crate::camera::LensModel>,
) -> Result<()> {
    use std::io::Write;
    crate::io::write_atomic_with(path, |w| {
        write!(w, "frame,time_s,target,x_px,y_px")?;
        if camera.is_some() {
            write!(w, ",x_m,y_m")?;
        }
        writeln!(w, ",flag")?;
        for (k, (&frame, &t)) in tracks.frames.iter().zip(&tracks.times_s).enumerate() {
            for (id, track) in tracks.points.iter().enumerate() {
                let p = track[k];
                write!(w, "{frame},{t:.6},{id},")?;
                match p.position_px() {
                    Some(xy) => write!(w, "{:.6},{:.6}", xy[0], xy[1])?,
                    None => write!(w, ",")?,
                }
                if let Some(cam) = camera {
                    match p.position_px() {
                        Some(xy) => {
                            let u = lens.map_or(xy, |l| l.undistort_px(xy));
                            let m = cam.image_to_world(u);
                            write!(w, ",{:.9},{:.9}", m[0], m[1])?;
                        }
                        None => write!(w, ",,")?,
                    }
                }
                writeln!(w, ",{}", p.flag.as_str())?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn det(x: f64, y: f64) -> Detection {
        Detection {
            x_px: x,
            y_px: y,
            area_px: 300.0,
            diameter_px: 20.0,
            circularity: 1.0,
            contrast: 100.0,
        }
    }

    fn frame(f: u64, targets: Vec<Detection>) -> FrameDetections {
        FrameDetections {
            frame: f,
            time_s: f as f64,
            targets,
            rejected: Vec::new(),
            summary: Default::default(),
        }
    }

    #[test]
    fn search_windows_follow_the_prediction_and_fall_back_when_lost() {
        let mut t = Tracker::new(TrackerConfig {
            count: Some(2),
            memory_frames: 5,
            ..TrackerConfig::default()
        });
        assert!(t.search_windows(0).is_none());
        for f in 0..4u64 {
            t.push(&frame(
                f,
                vec![det(100.0 + 3.0 * f as f64, 100.0), det(400.0, 100.0)],
            ))
            .unwrap();
        }
        let w = t.search_windows(4).unwrap();
        assert!((w[0].x_px - 112.0).abs() < 1e-9 && (w[0].y_px - 100.0).abs() < 1e-9);
        assert!((w[0].radius_px - 0.45 * 300.0).abs() < 1e-9);
        // a dropped frame (4) is no miss: windows are still offered for 5
        assert!(t.search_windows(5).is_some());
        // target 1 disappears: full frames until it is back
        for f in 4..12u64 {
            t.push(&frame(f, vec![det(100.0 + 3.0 * f as f64, 100.0)]))
                .unwrap();
            assert!(t.search_windows(f + 1).is_none());
        }
        // it comes back where it was: same identity, the long gap stays missing
        let row = t
            .push(&frame(12, vec![det(400.5, 100.0), det(136.0, 100.0)]))
            .unwrap();
        assert_eq!(row[1].flag, PointFlag::Measured);
        assert_eq!(row[1].x_px, 400.5);
        let tracks = t.finish().unwrap();
        assert_eq!(tracks.points[1][6].flag, PointFlag::Missing);
        assert_eq!(tracks.points[1][12].flag, PointFlag::Measured);
    }

    #[test]
    fn frames_must_increase_and_positions_be_finite() {
        let mut t = Tracker::new(TrackerConfig::default());
        t.push(&frame(3, vec![det(1.0, 2.0)])).unwrap();
        assert!(t.push(&frame(3, vec![det(1.0, 2.0)])).is_err());
        assert!(t.push(&frame(4, vec![det(f64::NAN, 2.0)])).is_err());
    }
}
