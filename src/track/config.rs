//! Tracker settings: what a rig says (count, arm, scale, order) and the
//! tuning numbers, each named and documented, with the values every output
//! so far was made with as defaults.

use crate::rig::Rig;

/// Tracker settings. [`TrackerConfig::from_rig`] fills them from a rig;
/// the rest are the tuning defaults of [`TrackerConfig::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// How many targets to track (`[targets] count`, or links + 1). None:
    /// every detection of the first non-empty frame. With more detections
    /// than that, see `warmup_frames`.
    pub count: Option<usize>,
    /// Largest step (px) a target may make from its prediction between two
    /// frames. None: `gate_fraction_of_spacing` x the smallest distance
    /// between two targets in the first frame (at least `min_gate_px`), so
    /// that a detection can never be taken for a neighbour;
    /// `lone_target_gate_px` for a single target.
    pub gate_px: Option<f64>,
    /// The automatic gate as a fraction of the smallest first-frame distance
    /// between two targets (below 0.5: the gates of two neighbours never
    /// overlap). Default 0.45.
    pub gate_fraction_of_spacing: f64,
    /// Smallest automatic gate, px. Default 1.
    pub min_gate_px: f64,
    /// The automatic gate when a single target is tracked (no spacing to
    /// scale it by), px. Default 50.
    pub lone_target_gate_px: f64,
    /// The gate grows by this fraction per frame a target has been missing ...
    pub gate_growth_per_missed_frame: f64,
    /// ... up to this factor.
    pub max_gate_factor: f64,
    /// Gaps of up to this many frames between two measurements are
    /// interpolated.
    pub memory_frames: u64,
    /// Velocity gain of the alpha-beta predictor, (0, 1].
    pub velocity_gain: f64,
    /// A missing target's velocity is extrapolated for at most this many
    /// frames; then its prediction holds still. Default 3
    /// ([`super::motion::MAX_EXTRAPOLATED_FRAMES`]).
    pub max_extrapolated_frames: u64,
    /// Consensus prediction: a detection is a displacement hypothesis for a
    /// target when it lies within this many first-frame spacings (median
    /// nearest-neighbour distance) of the target's last position or of its
    /// prediction. Default 0.95.
    pub consensus_reach_spacings: f64,
    /// Consensus prediction: hypotheses are gathered from the target and its
    /// nearest neighbours, this many targets in all (the target itself
    /// included). Default 5.
    pub consensus_hypothesis_sources: usize,
    /// Consensus prediction: a hypothesis is scored on the targets within
    /// this many spacings of the target (its neighbourhood). Default 6.5.
    pub consensus_neighbourhood_spacings: f64,
    /// Consensus prediction: each neighbour's distance to its nearest
    /// detection counts up to this many spacings (a hidden neighbour costs
    /// no more than that). Default 0.3.
    pub consensus_clip_spacings: f64,
    /// With an arm: its link lengths, base first (chain-order identities).
    pub link_lengths_m: Option<Vec<f64>>,
    /// Image scale for the chain order (None: fitted).
    pub scale_px_per_m: Option<f64>,
    /// With an arm: a first frame of exactly `count` detections starts the
    /// tracks only if every link of their best chain is within this
    /// fraction of its length (else the warm-up chooses). Default 0.1.
    pub chain_fit_tolerance: f64,
    /// With an arm: a link is broken (a wrong detection in a matched pair)
    /// when its length is off its first-frame length by more than
    /// max(`link_tolerance_px`, this fraction of it). Default 0.05.
    pub link_tolerance_fraction: f64,
    /// See `link_tolerance_fraction`, px. Default 5.
    pub link_tolerance_px: f64,
    /// `[targets] order`: identity i = target `order[i]` in first-frame
    /// reading order.
    pub order: Option<Vec<usize>>,
    /// Per-target colours (`[targets] order` of colours): how many; then
    /// identity i is the detection of colour i in every frame
    /// ([`crate::detect::Detection::color`]), with or without motion
    /// prediction.
    pub color_identities: Option<usize>,
    /// When the first frame with enough detections has more than `count`,
    /// the targets are chosen after this many frames: those followed through
    /// most of them (clutter comes and goes), then the roundest.
    pub warmup_frames: usize,
    /// Warm-up: a candidate is followed to the nearest detection within this
    /// fraction of the first frame's median nearest-neighbour distance.
    /// Default 0.45.
    pub warmup_follow_fraction: f64,
    /// Warm-up: that median distance counts as at least this much, px
    /// (clutter packed together must not shrink the radius). Default 2.
    pub warmup_min_spacing_px: f64,
    /// Warm-up: a candidate is persistent when followed through at least
    /// this fraction of the held-back frames after the first (rounded
    /// down). Default 0.8.
    pub warmup_persistence: f64,
    /// With an arm and a camera not square to the plane: the plane
    /// calibration's homography, so that the chain checks compare link
    /// lengths on the plane (metres) rather than in the foreshortened image.
    pub plane: Option<crate::camera::Homography>,
    /// The lens the detections are undistorted through before `plane`.
    pub lens: Option<crate::camera::LensModel>,
    /// Motion prediction does not hold in a frame when a target lands
    /// further than this many first-frame spacings (median nearest-neighbour
    /// distance) from its constant-velocity prediction: frames far apart, or
    /// an arm too fast. With an arm the frame's identities then come from
    /// the chain ([`super::identity::ChainIdentity`]). Default 0.25.
    pub unpredictable_spacings: f64,
    /// After such a frame, this many more frames are checked against the
    /// chain too. Default 10.
    pub unpredictable_memory_frames: usize,
    /// The base pivot does not move: a base target is within this many
    /// spacings of its first position (at least `min_base_tolerance_px`).
    /// Default 0.03.
    pub base_tolerance_spacings: f64,
    /// See `base_tolerance_spacings`, px. Default 3.
    pub min_base_tolerance_px: f64,
    /// Two chain orders whose largest relative link-length errors differ by
    /// less than this cannot be told apart by the link lengths. Default 0.03.
    pub chain_ambiguity_margin: f64,
    /// With an arm, name the frames motion prediction cannot follow by the
    /// chain ([`super::identity::ChainIdentity`]). Default true; false:
    /// motion prediction alone.
    pub chain_identities: bool,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            count: None,
            gate_px: None,
            gate_fraction_of_spacing: 0.45,
            min_gate_px: 1.0,
            lone_target_gate_px: 50.0,
            gate_growth_per_missed_frame: 0.25,
            max_gate_factor: 2.0,
            memory_frames: 60,
            velocity_gain: 0.5,
            max_extrapolated_frames: super::motion::MAX_EXTRAPOLATED_FRAMES,
            consensus_reach_spacings: 0.95,
            consensus_hypothesis_sources: 5,
            consensus_neighbourhood_spacings: 6.5,
            consensus_clip_spacings: 0.3,
            link_lengths_m: None,
            scale_px_per_m: None,
            chain_fit_tolerance: 0.1,
            link_tolerance_fraction: 0.05,
            link_tolerance_px: 5.0,
            order: None,
            color_identities: None,
            warmup_frames: 10,
            warmup_follow_fraction: 0.45,
            warmup_min_spacing_px: 2.0,
            warmup_persistence: 0.8,
            plane: None,
            lens: None,
            unpredictable_spacings: 0.25,
            unpredictable_memory_frames: 10,
            base_tolerance_spacings: 0.03,
            min_base_tolerance_px: 3.0,
            chain_ambiguity_margin: 0.03,
            chain_identities: true,
        }
    }
}

impl TrackerConfig {
    /// Settings from a rig: target count, arm link lengths, image scale,
    /// plane calibration (fitted on the points as given; `measure` refits
    /// it through the lens) and `[targets] order`.
    pub fn from_rig(rig: &Rig) -> Self {
        TrackerConfig {
            count: rig.expected_target_count(),
            link_lengths_m: rig
                .arm
                .as_ref()
                .map(|a| a.links.iter().map(|l| l.length_m).collect()),
            scale_px_per_m: rig.nominal_scale_px_per_m(),
            order: rig.targets.as_ref().and_then(|t| t.order.clone()),
            color_identities: match rig.targets.as_ref().and_then(|t| t.colors.as_ref()) {
                Some(crate::rig::TargetColors::PerTarget(h)) => Some(h.len()),
                _ => None,
            },
            plane: rig.plane_fit().map(|f| f.homography),
            ..TrackerConfig::default()
        }
    }

    /// Detections in the units the chain checks use: plane metres with a
    /// plane calibration (undistorted through `lens` first), else pixels;
    /// and the scale from metres to those units (1 on the plane, the image
    /// scale if known, else None: fitted).
    pub(crate) fn chain_points(&self, px: &[[f64; 2]]) -> (Vec<[f64; 2]>, Option<f64>) {
        match &self.plane {
            Some(h) => (
                px.iter()
                    .map(|p| {
                        let u = self.lens.as_ref().map_or(*p, |l| l.undistort_px(*p));
                        h.image_to_world(u)
                    })
                    .collect(),
                Some(1.0),
            ),
            None => (px.to_vec(), self.scale_px_per_m),
        }
    }

    /// Pixels per chain unit (for tolerances given in pixels).
    pub(crate) fn px_per_chain_unit(&self) -> f64 {
        match &self.plane {
            Some(_) => self.scale_px_per_m.unwrap_or(1.0),
            None => 1.0,
        }
    }
}
