//! Tracking: per-frame detections in, named trajectories out.
//!
//! One file per job, the [`Tracker`] here orchestrating them frame by frame:
//!
//! - `warmup`: with clutter in the first frames, choose the targets among
//!   the candidates after `warmup_frames` frames;
//! - [`motion`]: constant-velocity filters and the neighbourhood-consensus
//!   prediction of each target;
//! - [`assign`]: the cost matrix and the gated global assignment (never
//!   greedy);
//! - [`identity`]: who is who (chain order with an arm, reading order
//!   without, `[targets] order` over both) and the link checks (chain fit,
//!   warm-up choice by the chain, rigid links);
//! - [`gaps`]: at the end, gaps bridged by interpolation over a memory of
//!   several frames;
//! - `config`: [`TrackerConfig`], every tuning number named.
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
//!     diameter_px: 20.0, circularity: 1.0, contrast: 100.0, color: None };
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
pub(crate) mod config;
pub mod gaps;
pub mod identity;
pub mod identity_frame;
pub mod motion;
pub(crate) mod warmup;

pub use config::TrackerConfig;

use crate::detect::{Detection, FrameDetections};
use crate::error::Result;
use assign::CostMatrix;
use identity::{ChainIdentity, ChainLink, FrameView, IdentityReport};
use motion::ConstantVelocity;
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
    /// Column (px) in the image as recorded (lens distortion not removed);
    /// NaN when missing.
    pub x_px: f64,
    /// Row (px), likewise; NaN when missing.
    pub y_px: f64,
    /// Whether the position was measured, bridged or is missing.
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
pub(crate) struct SearchWindow {
    pub(crate) x_px: f64,
    pub(crate) y_px: f64,
    pub(crate) radius_px: f64,
}

/// What goes wrong in tracking. Wrapped as [`crate::Error::Stage`] (no
/// path), which renders the same text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// Frames must come in increasing frame-number order.
    #[error("tracker: frame {frame} after frame {last}: frames must come in increasing order")]
    FrameOrder {
        /// The frame received.
        frame: u64,
        /// The frame received before it.
        last: u64,
    },
    /// A detection with a NaN or infinite coordinate.
    #[error("tracker: frame {frame}: a detection has a non-finite position")]
    NonFinitePosition {
        /// The frame of the detection.
        frame: u64,
    },
    /// `[targets] order` does not list every tracked target once.
    #[error("[targets] order lists {listed} targets, {tracked} are tracked")]
    OrderLength {
        /// Targets `order` lists.
        listed: usize,
        /// Targets tracked.
        tracked: usize,
    },
    /// `[targets] order` names a target that does not exist.
    #[error("[targets] order: {index} is not a target number")]
    OrderIndex {
        /// The number given.
        index: usize,
    },
    /// A chain of `links` links needs `links + 1` targets.
    #[error("chain order: {links} links need {} targets, {tracked} are tracked", links + 1)]
    ChainCount {
        /// The arm's links.
        links: usize,
        /// Targets tracked.
        tracked: usize,
    },
    /// An assignment's cost matrix has the wrong size.
    #[error("assignment: {costs} costs for a {rows} x {cols} matrix")]
    CostShape {
        /// Costs given.
        costs: usize,
        /// Rows of the matrix.
        rows: usize,
        /// Columns of the matrix.
        cols: usize,
    },
    /// An assignment cost is NaN or infinite.
    #[error("assignment: costs must be finite")]
    NonFiniteCost,
    /// A gated assignment needs one gate per row.
    #[error("gated assignment: {gates} gates for {rows} rows")]
    GateCount {
        /// Gates given.
        gates: usize,
        /// Rows of the cost matrix.
        rows: usize,
    },
    /// A gate is negative, NaN or infinite.
    #[error("gated assignment: gates must be finite and non-negative")]
    BadGate,
    /// With an arm: no frame could be named whole, every one fitting more
    /// than one chain order with motion too large to follow.
    #[error("the arm's targets cannot be told apart in any of the {frames} frames (first: frame {first_frame}): each pose fits more than one chain order (equal links at a joint angle near +-120 deg), and neither the motion (frames too far apart to follow it) nor the link lengths (a joint too still to show which pair of targets is rigidly linked) tells them apart; give [targets] order, film at a higher frame rate, or at a posture where the links are not interchangeable")]
    IdentitiesUndetermined {
        /// How many frames could not be named.
        frames: usize,
        /// The first of them (frame number).
        first_frame: u64,
    },
}

impl From<TrackError> for crate::Error {
    fn from(e: TrackError) -> Self {
        crate::Error::stage(None, e)
    }
}

/// Named trajectories: `points[target][k]` is target `target` in the k-th
/// frame received (`frames[k]`, `times_s[k]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tracks {
    /// Frame number of each frame received, in order.
    pub frames: Vec<u64>,
    /// Its time (s).
    pub times_s: Vec<f64>,
    /// One trajectory per target (in identity order; with an arm, base
    /// first along the chain), each one point per frame.
    pub points: Vec<Vec<TrackPoint>>,
}

/// How many points of some [`Tracks`] have each flag.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FlagCounts {
    /// [`PointFlag::Measured`].
    pub measured: usize,
    /// [`PointFlag::Interpolated`] or [`PointFlag::Predicted`].
    pub bridged: usize,
    /// [`PointFlag::Missing`].
    pub missing: usize,
}

impl FlagCounts {
    /// All points.
    pub(crate) fn total(&self) -> usize {
        self.measured + self.bridged + self.missing
    }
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

    /// Count of points with each flag.
    pub fn flag_counts(&self) -> FlagCounts {
        let mut c = FlagCounts::default();
        for p in self.points.iter().flatten() {
            match p.flag {
                PointFlag::Measured => c.measured += 1,
                PointFlag::Interpolated | PointFlag::Predicted => c.bridged += 1,
                PointFlag::Missing => c.missing += 1,
            }
        }
        c
    }
}

/// The rows of the tracked targets, one per frame received, stored flat:
/// the rows before the targets were found are empty, every later one has
/// a point per slot (no allocation per frame: a `Vec` per row cost a
/// third of the streaming tracker's memory).
#[derive(Debug, Clone, Default)]
struct History {
    /// empty rows, before the first full one
    empty: usize,
    /// points per full row
    width: usize,
    /// full rows
    full: usize,
    points: Vec<TrackPoint>,
    /// rows expected in all ([`Tracker::reserve_frames`])
    expected: usize,
}

impl History {
    /// Number of rows.
    fn len(&self) -> usize {
        self.empty + self.full
    }

    /// Append a row: an empty one before the first full one, then each
    /// as wide as the first (the slots are made once).
    fn push(&mut self, row: &[TrackPoint]) {
        if self.full == 0 && row.is_empty() {
            self.empty += 1;
            return;
        }
        if self.full == 0 {
            self.width = row.len();
            let rows = self.expected.saturating_sub(self.empty).max(1);
            self.points.reserve_exact(rows * self.width);
        }
        debug_assert_eq!(row.len(), self.width, "a row of another width");
        let fill = std::iter::repeat(TrackPoint::missing());
        self.points
            .extend(row.iter().copied().chain(fill).take(self.width));
        self.full += 1;
    }

    /// Row `k` (empty before the first full row or past the end).
    fn row(&self, k: usize) -> &[TrackPoint] {
        match k.checked_sub(self.empty) {
            Some(i) if i < self.full => &self.points[i * self.width..(i + 1) * self.width],
            _ => &[],
        }
    }

    /// Row `k`, mutable.
    fn row_mut(&mut self, k: usize) -> &mut [TrackPoint] {
        match k.checked_sub(self.empty) {
            Some(i) if i < self.full => &mut self.points[i * self.width..(i + 1) * self.width],
            _ => &mut [],
        }
    }

    /// Every row, in order.
    fn rows(&self) -> impl Iterator<Item = &[TrackPoint]> + '_ {
        (0..self.len()).map(|k| self.row(k))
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
    /// with an arm: the links between slots and their first-frame lengths
    links: Vec<ChainLink>,
    frames: Vec<u64>,
    times_s: Vec<f64>,
    /// per frame, per slot (empty before initialisation)
    history: History,
    last_frame: Option<u64>,
    /// frames held back while choosing among too many candidates
    pending: Vec<FrameDetections>,
    /// with an arm: identities from the chain where motion prediction fails
    chain: Option<ChainIdentity>,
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
            history: History::default(),
            last_frame: None,
            pending: Vec::new(),
            chain: None,
        }
    }

    /// Make room for `frames` frames (a source's frame count), so the
    /// record does not grow by doubling (up to twice its size). A hint:
    /// more frames still fit, and room past 2^22 frames is not made.
    pub(crate) fn reserve_frames(&mut self, frames: u64) {
        let n = frames.min(1 << 22) as usize;
        self.frames
            .reserve_exact(n.saturating_sub(self.frames.len()));
        self.times_s
            .reserve_exact(n.saturating_sub(self.times_s.len()));
        self.history.expected = n;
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
    pub(crate) fn search_windows(&self, frame: u64) -> Option<Vec<SearchWindow>> {
        if self.slots.is_empty()
            || self
                .chain
                .as_ref()
                .is_some_and(|c| c.recently_unpredictable(self.history.len(), &self.cfg))
        {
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
                return Err(TrackError::FrameOrder {
                    frame: det.frame,
                    last,
                }
                .into());
            }
        }
        if det
            .targets
            .iter()
            .any(|d| !(d.x_px.is_finite() && d.y_px.is_finite()))
        {
            return Err(TrackError::NonFinitePosition { frame: det.frame }.into());
        }
        self.last_frame = Some(det.frame);
        self.frames.push(det.frame);
        self.times_s.push(det.time_s);
        if self.slots.is_empty() {
            if let Some(n) = self.cfg.color_identities {
                // the tracks start at the first frame that shows every colour
                let first = identity::by_color(n, &det.targets, None);
                if first.iter().any(Option::is_none) {
                    self.history.push(&[]);
                    return Ok(Vec::new());
                }
                let chosen = first.iter().flatten().map(|&j| det.targets[j].clone());
                let row = self.initialise(det, chosen.collect());
                self.history.push(&row);
                return self.last_row();
            }
            let want = self.cfg.count.unwrap_or(det.targets.len());
            if self.pending.is_empty() {
                if want == 0 || det.targets.len() < want {
                    self.history.push(&[]);
                    return Ok(Vec::new());
                }
                if det.targets.len() == want && identity::fits_the_chain(&det.targets, &self.cfg) {
                    let row = self.initialise(det, det.targets.clone());
                    self.history.push(&row);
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
        self.history.push(&row);
        self.last_row()
    }

    fn last_row(&self) -> Result<Vec<TrackPoint>> {
        if self.slots.is_empty() {
            return Ok(Vec::new());
        }
        let ids = self.identities()?;
        let row = self.history.row(self.history.len() - 1);
        Ok(ids.iter().map(|&s| row[s]).collect())
    }

    /// Choose the targets among the candidates of the first held-back frame
    /// ([`warmup`]), then track the held-back frames.
    fn resolve_pending(&mut self) -> Result<()> {
        let pending = std::mem::take(&mut self.pending);
        let Some(first) = pending.first() else {
            return Ok(());
        };
        let want = self.cfg.count.unwrap_or(first.targets.len());
        let chosen = warmup::choose_targets(&pending, want, &self.cfg);
        let row = self.initialise(first, chosen);
        self.history.push(&row);
        for f in &pending[1..] {
            let row = self.step(f)?;
            self.history.push(&row);
        }
        Ok(())
    }

    /// Start one slot per chosen detection (in first-frame reading order),
    /// the spacing, the rigid links and the gate; returns the first row.
    fn initialise(&mut self, det: &FrameDetections, chosen: Vec<Detection>) -> Vec<TrackPoint> {
        let pts: Vec<[f64; 2]> = chosen.iter().map(|d| [d.x_px, d.y_px]).collect();
        // slots in first-frame reading order
        let refs: Vec<&Detection> = chosen.iter().collect();
        let tol = row_tolerance(&refs);
        let order = match self.cfg.color_identities {
            // chosen in colour order: the slots are the identities
            Some(_) => (0..pts.len()).collect(),
            None => identity::reading_order(&pts, tol),
        };
        self.slots = order
            .iter()
            .map(|&i| {
                let filter = ConstantVelocity::new(pts[i], det.frame, self.cfg.velocity_gain)
                    .with_max_extrapolated_frames(self.cfg.max_extrapolated_frames);
                let mut s = Slot {
                    filter,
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
        let slot_pts: Vec<[f64; 2]> = order.iter().map(|&i| pts[i]).collect();
        self.links = identity::first_frame_links(&slot_pts, &self.cfg);
        self.chain = if self.cfg.chain_identities && self.cfg.color_identities.is_none() {
            ChainIdentity::new(&slot_pts, self.spacing_px, &self.cfg)
        } else {
            None
        };
        self.gate_px = match self.cfg.gate_px {
            Some(g) => g,
            None => {
                let dmin = min_distance(&pts);
                if dmin.is_finite() {
                    (self.cfg.gate_fraction_of_spacing * dmin).max(self.cfg.min_gate_px)
                } else {
                    self.cfg.lone_target_gate_px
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

    /// One frame after initialisation: predict ([`predict`]), gate and
    /// assign ([`assign`]), break wrong matches of rigid links
    /// ([`identity::enforce_links`]), update the matched slots.
    fn step(&mut self, det: &FrameDetections) -> Result<Vec<TrackPoint>> {
        let frame = det.frame;
        let n = self.slots.len();
        let last: Vec<[f64; 2]> = self.slots.iter().map(|s| s.filter.position_px).collect();
        let cv: Vec<[f64; 2]> = self.slots.iter().map(|s| s.filter.predict(frame)).collect();
        let preds =
            motion::consensus_predictions(&last, &cv, self.spacing_px, &det.targets, &self.cfg);
        let gates: Vec<f64> = self
            .slots
            .iter()
            .map(|s| self.slot_gate(s, frame))
            .collect();
        let gmax = gates.iter().cloned().fold(0.0, f64::max);
        let cost = CostMatrix::squared_distances(&preds, &det.targets, gmax);
        let gates_sq: Vec<f64> = gates.iter().map(|g| g * g).collect();
        let mut chosen: Vec<Option<usize>> = if self.cfg.color_identities.is_some() {
            identity::by_color(n, &det.targets, Some(&cv))
        } else {
            let mut a = assign::gated_assignment(&cost.cost, n, cost.cols, &gates_sq)?;
            identity::enforce_links(&mut a, &cost, &det.targets, &self.links, &self.cfg);
            a.iter().map(|c| c.map(|jj| cost.candidates[jj])).collect()
        };
        if let Some(chain) = self.chain.as_mut() {
            let px: Vec<[f64; 2]> = det.targets.iter().map(|d| [d.x_px, d.y_px]).collect();
            let (chain_pts, _) = self.cfg.chain_points(&px);
            let prev = self.frames.len().checked_sub(2).map(|k| self.frames[k]);
            let fresh: Vec<bool> = self
                .slots
                .iter()
                .map(|s| Some(s.filter.last_frame) == prev)
                .collect();
            let view = FrameView {
                index: self.history.len(),
                detections: &det.targets,
                chain_pts: &chain_pts,
                predicted_px: &cv,
                fresh: &fresh,
            };
            chain.review(&mut chosen, &view, &self.cfg);
        }
        let mut row = Vec::with_capacity(n);
        for (i, slot) in self.slots.iter_mut().enumerate() {
            match chosen[i] {
                Some(j) => {
                    let d = &det.targets[j];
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
    pub(crate) fn identities(&self) -> Result<Vec<usize>> {
        let n = self.slots.len();
        let reading: Vec<usize> = (0..n).collect();
        if self.cfg.color_identities.is_some() {
            return Ok(reading);
        }
        if let Some(order) = &self.cfg.order {
            return Ok(identity::apply_order(&reading, order)?);
        }
        // frames named by the chain: its map, which they were named with
        if let Some(ids) = self.chain.as_ref().and_then(|c| c.identities()) {
            return Ok(ids.to_vec());
        }
        match &self.cfg.link_lengths_m {
            Some(l) if l.len() + 1 == n => {
                let mean: Vec<[f64; 2]> = self.slots.iter().map(|s| s.mean).collect();
                let motion: Vec<f64> = self.slots.iter().map(|s| s.rms_motion_px()).collect();
                let (mean, scale) = self.cfg.chain_points(&mean);
                Ok(identity::chain_order(&mean, &motion, l, scale)?)
            }
            _ => Ok(reading),
        }
    }

    /// End of the input: identities from all frames, gaps interpolated
    /// ([`gaps`]).
    pub fn finish(self) -> Result<Tracks> {
        self.finish_with_report().map(|(t, _)| t)
    }

    /// Tracked smoothly (no colours, no chain identities): the chain order
    /// `ids` checked against the rivals the targets' mean positions allow;
    /// an error when the record cannot decide between them.
    fn checked_chain_order(&self, ids: Vec<usize>) -> Result<Vec<usize>> {
        let n = self.slots.len();
        // tracked smoothly: check the chain order against the rivals
        // the mean positions allow
        let mean: Vec<[f64; 2]> = self.slots.iter().map(|s| s.mean).collect();
        let positions: Vec<Vec<Option<[f64; 2]>>> = self
            .history
            .rows()
            .filter(|row| row.len() == n)
            .map(|row| {
                row.iter()
                    .map(|p| (p.flag == PointFlag::Measured).then_some([p.x_px, p.y_px]))
                    .collect()
            })
            .collect();
        match identity::settle_by_constancy(&ids, &mean, &positions, &self.cfg) {
            identity::Constancy::Kept => Ok(ids),
            identity::Constancy::Changed(v) => Ok(v),
            identity::Constancy::Undecided => {
                let first = self
                    .history
                    .rows()
                    .position(|row| row.len() == n)
                    .unwrap_or(0);
                Err(TrackError::IdentitiesUndetermined {
                    frames: positions.len(),
                    first_frame: self.frames.get(first).copied().unwrap_or(0),
                }
                .into())
            }
        }
    }

    /// [`Tracker::finish`], with what the chain found where motion
    /// prediction did not hold ([`IdentityReport`]): there, gaps are not
    /// interpolated, and points whose identity rested on a guess are
    /// missing. An error when no frame could be named whole
    /// ([`TrackError::IdentitiesUndetermined`]).
    pub fn finish_with_report(mut self) -> Result<(Tracks, IdentityReport)> {
        self.resolve_pending()?;
        let n = self.slots.len();
        let mut ids = if n > 0 {
            self.identities()?
        } else {
            Vec::new()
        };
        if n > 0
            && self.cfg.color_identities.is_none()
            && self.chain.as_ref().is_none_or(|c| c.identities().is_none())
        {
            ids = self.checked_chain_order(ids)?;
        }
        let frames = self.frames;
        let (report, breaks, ambiguous) =
            chain_report(self.chain.as_ref(), &mut self.history, &frames);
        let whole = self
            .history
            .rows()
            .filter(|row| row.len() == n && row.iter().all(|p| p.flag == PointFlag::Measured))
            .count();
        if n > 0 && whole == 0 && !ambiguous.is_empty() {
            return Err(TrackError::IdentitiesUndetermined {
                frames: ambiguous.len(),
                first_frame: frames[ambiguous[0]],
            }
            .into());
        }
        let mut points = Vec::with_capacity(n);
        for &s in &ids {
            let mut track: Vec<TrackPoint> = self
                .history
                .rows()
                .map(|row| row.get(s).copied().unwrap_or_else(TrackPoint::missing))
                .collect();
            gaps::bridge_gaps_within(&mut track, &frames, self.cfg.memory_frames, &breaks);
            points.push(track);
        }
        drop(self.history);
        let (mut frames, mut times_s) = (frames, self.times_s);
        // grown by doubling while streaming: kept exact
        frames.shrink_to_fit();
        times_s.shrink_to_fit();
        let tracks = Tracks {
            frames,
            times_s,
            points,
        };
        Ok((tracks, report))
    }
}

/// What the chain tracker saw, for the identity report: the frames it
/// could not predict (where a gap may not be bridged, `breaks` by history
/// index) and the ambiguous ones (history indices, sorted, deduplicated),
/// whose unverified points are set missing in `history`.
fn chain_report(
    chain: Option<&ChainIdentity>,
    history: &mut History,
    frames: &[u64],
) -> (IdentityReport, Vec<bool>, Vec<usize>) {
    let mut report = IdentityReport::default();
    let mut breaks = vec![false; frames.len()];
    let mut ambiguous: Vec<usize> = Vec::new();
    if let Some(c) = chain {
        for &k in &c.unpredictable {
            breaks[k] = true;
            report.unpredictable_frames.push(frames[k]);
        }
        report.max_miss_spacings = c.max_miss_spacings;
        ambiguous.extend(c.ambiguous.iter().map(|(k, _)| *k));
        if let Some((before, slots)) = c.unverified() {
            for &s in slots {
                for k in 0..before.min(history.len()) {
                    if let Some(p) = history.row_mut(k).get_mut(s) {
                        if p.flag == PointFlag::Measured {
                            *p = TrackPoint::missing();
                            ambiguous.push(k);
                        }
                    }
                }
            }
        }
    }
    ambiguous.sort_unstable();
    ambiguous.dedup();
    report.ambiguous_frames = ambiguous.iter().map(|&k| frames[k]).collect();
    (report, breaks, ambiguous)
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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn det(x: f64, y: f64) -> Detection {
        Detection::at(x, y)
    }

    /// The flat rows hold what a row per frame held: empty rows first,
    /// then full ones, each readable and writable in place.
    #[test]
    fn flat_history_keeps_the_rows() {
        let pt = |x: f64| TrackPoint {
            x_px: x,
            y_px: -x,
            flag: PointFlag::Measured,
        };
        let mut rows: Vec<Vec<TrackPoint>> = vec![Vec::new(), Vec::new()];
        rows.extend((0..5).map(|k| (0..3).map(|i| pt((10 * k + i) as f64)).collect()));
        for expected in [0, 4, 7, 100] {
            let mut h = History {
                expected,
                ..History::default()
            };
            for r in &rows {
                h.push(r);
            }
            assert_eq!(h.len(), rows.len());
            assert!(h.rows().zip(&rows).all(|(a, b)| a == b.as_slice()));
            assert!(h.row(rows.len()).is_empty());
            h.row_mut(3)[1] = TrackPoint::missing();
            assert_eq!(h.row(3)[1].flag, PointFlag::Missing);
            assert!(h.row_mut(0).is_empty());
            assert_eq!(h.row(4), rows[4].as_slice());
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

    /// A frame-count hint only makes room: the tracks are the same with
    /// no hint, a short one and a long one (frames before the targets are
    /// found, a target lost and bridged).
    #[test]
    fn reserving_frames_leaves_the_tracks_as_they_are() {
        let run = |hint: Option<u64>| {
            let mut t = Tracker::new(TrackerConfig {
                count: Some(2),
                ..TrackerConfig::default()
            });
            if let Some(n) = hint {
                t.reserve_frames(n);
            }
            for f in 0..12u64 {
                let x = 100.0 + 3.0 * f as f64;
                let targets = match f {
                    0 => vec![det(x, 100.0)],
                    5 => vec![det(x, 100.0)],
                    _ => vec![det(x, 100.0), det(400.0, 100.0 + f as f64)],
                };
                t.push(&frame(f, targets)).unwrap();
            }
            t.finish().unwrap()
        };
        let plain = run(None);
        assert_eq!(plain.points[1][5].flag, PointFlag::Interpolated);
        assert_eq!(plain.points[0][0].flag, PointFlag::Missing);
        // compared as printed: a missing point's NaN is never == itself
        for hint in [1, 12, 1000] {
            assert_eq!(
                format!("{:?}", run(Some(hint))),
                format!("{plain:?}"),
                "hint {hint}"
            );
        }
    }

    #[test]
    fn frames_must_increase_and_positions_be_finite() {
        let mut t = Tracker::new(TrackerConfig::default());
        t.push(&frame(3, vec![det(1.0, 2.0)])).unwrap();
        let e = t.push(&frame(3, vec![det(1.0, 2.0)])).unwrap_err();
        assert!(matches!(
            e.stage_error::<TrackError>(),
            Some(TrackError::FrameOrder { frame: 3, last: 3 })
        ));
        assert_eq!(
            e.to_string(),
            "tracker: frame 3 after frame 3: frames must come in increasing order"
        );
        let e = t.push(&frame(4, vec![det(f64::NAN, 2.0)])).unwrap_err();
        assert!(matches!(
            e.stage_error::<TrackError>(),
            Some(TrackError::NonFinitePosition { frame: 4 })
        ));
        assert_eq!(
            e.to_string(),
            "tracker: frame 4: a detection has a non-finite position"
        );
    }

    #[test]
    fn a_bad_order_is_a_typed_error_with_the_same_text() {
        let mut t = Tracker::new(TrackerConfig {
            count: Some(2),
            order: Some(vec![0, 1, 2]),
            ..TrackerConfig::default()
        });
        let e = t
            .push(&frame(0, vec![det(1.0, 2.0), det(100.0, 2.0)]))
            .unwrap_err();
        assert!(matches!(
            e.stage_error::<TrackError>(),
            Some(TrackError::OrderLength {
                listed: 3,
                tracked: 2
            })
        ));
        assert_eq!(
            e.to_string(),
            "[targets] order lists 3 targets, 2 are tracked"
        );
    }

    #[test]
    fn flag_counts_name_each_flag() {
        let p = |flag| TrackPoint {
            x_px: 0.0,
            y_px: 0.0,
            flag,
        };
        let tracks = Tracks {
            frames: vec![0, 1, 2],
            times_s: vec![0.0, 1.0, 2.0],
            points: vec![
                vec![
                    p(PointFlag::Measured),
                    p(PointFlag::Interpolated),
                    p(PointFlag::Predicted),
                ],
                vec![
                    p(PointFlag::Measured),
                    p(PointFlag::Measured),
                    TrackPoint::missing(),
                ],
            ],
        };
        let c = tracks.flag_counts();
        assert_eq!(
            c,
            FlagCounts {
                measured: 3,
                bridged: 2,
                missing: 1
            }
        );
        assert_eq!(c.total(), 6);
    }
}
