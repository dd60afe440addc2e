//! `inspect`: look at a few frames and propose the `[targets]` section,
//! ranking blobs as a person would.
//!
//! Every reading of the inspected frame (the grey image; with a colour
//! frame also the red, green and blue channels and each named colour's
//! image) is searched in both polarities with no count and no expected
//! size, so only the hard tests (round, contrasted, not on the border)
//! decide. Runs of three or more blobs of similar sizes side by side
//! (centres within [`CROWD_SPACING`] diameters) are set aside: targets on
//! a structure lie apart, the strokes of text, a timestamp or a logo lie
//! side by side, so text is never proposed. The remaining round blobs of each reading are
//! grouped by size (diameters within 25 % of each other). A group ranks,
//! in this order: of the expected count when the rig's `[arm]` gives one
//! (links + 1); large enough to carry a sub-pixel fit
//! ([`MIN_FIT_DIAMETER_PX`]); consistent over the frames after the
//! inspected one (the best `CONFIRMED_GROUPS` are looked for again in
//! up to [`DEFAULT_FRAMES`] frames: the same count and size in at least
//! half of them); the largest; the most contrasted. The grey image's group
//! is kept unless another reading's ranks better before the size, or is
//! half as large again (`OTHER_READING_FACTOR`). Its size is `count`,
//! its median diameter `diameter_px`. The proposal is then run as a rig
//! would run it (count and diameter set), and the result (targets,
//! rejected blobs and why) is returned for the debug image.

use crate::detect::{filter, Analysis, Detection, Detector, DetectorConfig};
use crate::rig::{Hue, ImageChannel, Polarity, Rig, TargetColors, Threshold, NAMED_COLORS};
use crate::source::{self, SourceOptions};
use image::GrayImage;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a frame could not be inspected.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The input cannot be opened or the frame cannot be read.
    #[error(transparent)]
    Source(#[from] crate::Error),
    /// The targets found cannot be put in a chain for the rig's arm
    /// (tracking's chain order refused them).
    #[error(transparent)]
    ChainOrder(crate::track::TrackError),
    /// The input has no frame of that number.
    #[error("{}: no frame {frame} (the input ends before it)", path.display())]
    NoSuchFrame {
        /// The input.
        path: PathBuf,
        /// The frame number asked for.
        frame: u64,
    },
    /// No reading of the frame holds a round, contrasted blob.
    #[error("{}: frame {frame}: no round blob found in any channel or colour, dark or light: nothing to propose (is the frame in focus, are the targets in view?)", path.display())]
    NoTargets {
        /// The input.
        path: PathBuf,
        /// The frame inspected.
        frame: u64,
    },
}

/// How the detector reads the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reading {
    /// A channel (`[targets] channel`), grey for a grey frame.
    ImageChannel(ImageChannel),
    /// A named colour's image (`[targets] color`).
    Color(&'static str),
}

impl Reading {
    fn options(&self) -> SourceOptions {
        match *self {
            Reading::ImageChannel(c) => SourceOptions {
                channel: c,
                ..SourceOptions::default()
            },
            Reading::Color(name) => SourceOptions {
                colors: Some(TargetColors::All(named_hue(name))),
                ..SourceOptions::default()
            },
        }
    }

    /// The TOML value's text (`"gray"`, `"red"`).
    pub fn name(&self) -> &'static str {
        match self {
            Reading::ImageChannel(ImageChannel::Gray) => "gray",
            Reading::ImageChannel(ImageChannel::Red) => "red",
            Reading::ImageChannel(ImageChannel::Green) => "green",
            Reading::ImageChannel(ImageChannel::Blue) => "blue",
            Reading::Color(n) => n,
        }
    }
}

/// The proposed `[targets]` keys.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// `count`: how many targets (the chosen group's size).
    pub count: usize,
    /// Light for colour readings (a colour's image is light where it is).
    pub polarity: Polarity,
    /// What the targets are read from: `channel` or `color`.
    pub reading: Reading,
    /// Median fitted diameter of the group.
    pub diameter_px: f64,
    /// Kept from the rig (`[targets] roi_px`).
    pub roi_px: Option<[u32; 4]>,
    /// When each target is a distinct colour: `[targets] order`, the
    /// colours' names base pivot first (`colour_order`); it replaces
    /// `color`, `channel` and `polarity`.
    pub order: Option<ColourOrder>,
}

/// Per-target colours proposed as `[targets] order`.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourOrder {
    /// Colour names, base pivot first (chain order with an `[arm]`, else
    /// reading order).
    pub names: Vec<&'static str>,
    /// How the first was told to be the base pivot.
    pub base: BaseBy,
}

/// How a proposed `order` found its base pivot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaseBy {
    /// The target that moves least over the following frames (chain order).
    Motion {
        /// The frames the motion was measured over.
        frames: usize,
    },
    /// One frame only: the chain's order from its link lengths, its base
    /// a guess (check it).
    OneFrame,
    /// No `[arm]`: top to bottom, left to right.
    ReadingOrder,
}

impl Proposal {
    /// The `[targets]` section, as TOML.
    pub fn to_toml(&self) -> String {
        let mut s = String::from("[targets]\n");
        let _ = writeln!(s, "count = {}", self.count);
        if let Some(o) = &self.order {
            let names: Vec<String> = o.names.iter().map(|n| format!("\"{n}\"")).collect();
            let _ = writeln!(s, "order = [{}]", names.join(", "));
        }
        match self.reading {
            _ if self.order.is_some() => {}
            Reading::Color(n) => {
                let _ = writeln!(s, "color = \"{n}\"");
            }
            Reading::ImageChannel(c) => {
                let _ = writeln!(s, "polarity = \"{}\"", polarity_name(self.polarity));
                if c != ImageChannel::Gray {
                    let _ = writeln!(s, "channel = \"{}\"", self.reading.name());
                }
            }
        }
        let _ = writeln!(s, "diameter_px = {:.1}", self.diameter_px);
        if let Some([x, y, w, h]) = self.roi_px {
            let _ = writeln!(s, "roi_px = [{x}, {y}, {w}, {h}]");
        }
        s
    }
}

fn polarity_name(p: Polarity) -> &'static str {
    match p {
        Polarity::Dark => "dark",
        Polarity::Light => "light",
    }
}

/// One reading and polarity searched: what it held.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateSummary {
    /// The channel or colour searched.
    pub reading: Reading,
    /// Dark or light blobs.
    pub polarity: Polarity,
    /// Blobs that passed the hard tests (round, contrasted, inside).
    pub round_blobs: usize,
    /// Of those, the ones set aside as text or a pattern: runs of
    /// [`CROWD_RUN`] or more blobs side by side (`uncrowded`).
    pub crowded: usize,
    /// The best size group's size and median diameter.
    pub group: usize,
    /// Its median fitted diameter (px).
    pub diameter_px: f64,
    /// The group's mean contrast (grey levels) times circularity.
    pub quality: f64,
    /// Frames this reading was searched in (1 unless its group was among
    /// the best, looked for again in the frames after the inspected one).
    pub frames: usize,
    /// Of those, the frames whose best group had the same count and size.
    pub consistent_frames: usize,
}

/// A `[targets]` key the proposal changes in the given rig.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// The key's name within `[targets]` (`count`, `diameter_px`).
    pub key: &'static str,
    /// The rig's value (or what it leaves to the default), as TOML text.
    pub from: String,
    /// The proposed value, as text.
    pub to: String,
}

/// What `inspect` found in one frame.
#[derive(Debug, Clone)]
pub struct Inspection {
    /// The input.
    pub path: PathBuf,
    /// The frame inspected (its number).
    pub frame: u64,
    /// How many frames the best groups were looked for in (the inspected
    /// one and those after it).
    pub frames_seen: usize,
    /// The proposed `[targets]` section.
    pub proposal: Proposal,
    /// Every reading and polarity searched, in the order tried.
    pub candidates: Vec<CandidateSummary>,
    /// The expected count the choice preferred (the rig's `[arm]`), if any.
    pub expected_count: Option<usize>,
    /// The proposal run as a rig would run it on this frame.
    pub analysis: Analysis,
    /// The image it read (for the debug image).
    pub image: GrayImage,
    /// With a rig: the keys the proposal changes.
    pub changes: Vec<Change>,
}

/// How many frames `inspect` looks at by default (the inspected one and
/// the ones after it, when the input has them).
pub const DEFAULT_FRAMES: usize = 5;

/// Look at frame `frame` of `input` (the first frame when `None`) and
/// the [`DEFAULT_FRAMES`] - 1 after it, and propose the `[targets]`
/// section; see [`inspect_frames`].
pub fn inspect(
    input: &Path,
    frame: Option<u64>,
    rig: Option<&Rig>,
) -> Result<Inspection, InspectError> {
    inspect_frames(input, frame, DEFAULT_FRAMES, rig)
}

/// One reading and polarity's group in the inspected frame, ranked.
struct Scored {
    /// Index into the readings.
    k: usize,
    polarity: Polarity,
    group: Vec<Detection>,
    key: GroupKey,
}

/// Look at frame `frame` of `input` (the first frame when `None`) and up
/// to `frames` - 1 frames after it, and propose the `[targets]` section;
/// with `rig`, its `[arm]` gives the expected count, its `roi_px` is
/// kept, and the changes are listed.
pub fn inspect_frames(
    input: &Path,
    frame: Option<u64>,
    frames: usize,
    rig: Option<&Rig>,
) -> Result<Inspection, InspectError> {
    let roi_px = rig.and_then(|r| r.targets.as_ref()).and_then(|t| t.roi_px);
    let expected = rig.and_then(|r| r.arm.as_ref()).map(|a| a.links.len() + 1);
    let first = read_frame(input, frame, Reading::ImageChannel(ImageChannel::Gray))?;
    let number = first.frame;
    let mut readings = readings_of(input, number, first.image)?;
    let (mut candidates, mut scored, colour_blobs) = search_readings(&readings, roi_px, expected);
    confirm_over_frames(
        input,
        number,
        frames,
        &readings,
        roi_px,
        &mut scored,
        &mut candidates,
    )?;
    let Some(Scored {
        k, polarity, group, ..
    }) = choose(scored)
    else {
        return Err(InspectError::NoTargets {
            path: input.to_path_buf(),
            frame: number,
        });
    };
    let (reading, image) = readings.swap_remove(k);
    let mut count = group.len();
    let mut diameter_px = median_diameter(&group);
    let mut order = None;
    let mut ran = None;
    if let Some((colours, d)) = distinct_colours(&colour_blobs, expected) {
        // one target per colour, as many as or closer to the count than the
        // best single reading's group: an `order` of colours
        let off = |n: usize| expected.map_or(0, |e| e.abs_diff(n));
        if off(colours.len()) < off(count)
            || (off(colours.len()) == off(count) && colours.len() >= count)
        {
            count = colours.len();
            diameter_px = d;
            let (o, a, img) = colour_order(input, number, rig, colours, d)?;
            order = Some(o);
            ran = Some((a, img));
        }
    }
    let proposal = Proposal {
        count,
        polarity,
        reading,
        diameter_px,
        roi_px,
        order,
    };
    let (analysis, image) = ran.unwrap_or_else(|| proposed_analysis(&proposal, image));
    let changes = rig.map_or_else(Vec::new, |r| changes(r, &proposal));
    Ok(Inspection {
        path: input.to_path_buf(),
        frame: number,
        frames_seen: candidates.iter().map(|c| c.frames).max().unwrap_or(1),
        proposal,
        candidates,
        expected_count: expected,
        analysis,
        image,
        changes,
    })
}

/// What the proposal's own detector finds in the chosen reading's `image`
/// (the frame `inspect.png` annotates when no colour order was run).
fn proposed_analysis(proposal: &Proposal, image: GrayImage) -> (Analysis, GrayImage) {
    let det = Detector::new(search_config(
        proposal.reading,
        proposal.polarity,
        proposal.roi_px,
        Some(proposal.count),
        Some(proposal.diameter_px),
    ));
    (det.detect(&image), image)
}

/// Every reading of frame `number`: the grey image, and with a colour
/// frame the red, green and blue channels and each named colour's image.
fn readings_of(
    input: &Path,
    number: u64,
    grey: GrayImage,
) -> Result<Vec<(Reading, GrayImage)>, InspectError> {
    let mut readings = vec![(Reading::ImageChannel(ImageChannel::Gray), grey)];
    let rgb: Vec<GrayImage> = [ImageChannel::Red, ImageChannel::Green, ImageChannel::Blue]
        .iter()
        .map(|&c| read_frame(input, Some(number), Reading::ImageChannel(c)).map(|f| f.image))
        .collect::<Result<_, _>>()?;
    if !is_grey(&rgb) {
        for (c, img) in [ImageChannel::Red, ImageChannel::Green, ImageChannel::Blue]
            .into_iter()
            .zip(rgb)
        {
            readings.push((Reading::ImageChannel(c), img));
        }
        for (name, _) in NAMED_COLORS {
            let f = read_frame(input, Some(number), Reading::Color(name))?;
            readings.push((Reading::Color(name), f.image));
        }
    }
    Ok(readings)
}

/// The polarities searched in a reading (a colour's image is light where
/// the colour is).
fn polarities(reading: Reading) -> &'static [Polarity] {
    match reading {
        Reading::Color(_) => &[Polarity::Light],
        Reading::ImageChannel(_) => &[Polarity::Dark, Polarity::Light],
    }
}

/// Each reading and polarity of the inspected frame searched with no
/// count and no size: the summaries, the groups, and each named colour's
/// round blobs.
#[allow(clippy::type_complexity)]
fn search_readings(
    readings: &[(Reading, GrayImage)],
    roi_px: Option<[u32; 4]>,
    expected: Option<usize>,
) -> (
    Vec<CandidateSummary>,
    Vec<Scored>,
    Vec<(&'static str, Vec<Detection>)>,
) {
    let mut candidates = Vec::new();
    let mut scored = Vec::new();
    let mut colour_blobs = Vec::new();
    for (k, (reading, img)) in readings.iter().enumerate() {
        for &pol in polarities(*reading) {
            let det = Detector::new(search_config(*reading, pol, roi_px, None, None));
            let a = det.detect(img);
            let (blobs, crowded) = uncrowded(&a);
            if let Reading::Color(name) = reading {
                colour_blobs.push((*name, blobs.clone()));
            }
            let group = best_group(&blobs, expected);
            let key = GroupKey::of(&group, expected);
            candidates.push(CandidateSummary {
                reading: *reading,
                polarity: pol,
                round_blobs: a.targets.len(),
                crowded,
                group: group.len(),
                diameter_px: median_diameter(&group),
                quality: key.quality,
                frames: 1,
                consistent_frames: 1,
            });
            if !group.is_empty() {
                scored.push(Scored {
                    k,
                    polarity: pol,
                    group,
                    key,
                });
            }
        }
    }
    (candidates, scored, colour_blobs)
}

/// How many of the best groups of the inspected frame are looked for in
/// the frames after it.
const CONFIRMED_GROUPS: usize = 4;

/// The best [`CONFIRMED_GROUPS`] groups looked for again in up to
/// `frames` - 1 frames after frame `number` (each in its own reading and
/// polarity): a frame agrees when its best group has the same count and
/// a median diameter within [`GROUP_RATIO`]. A group is consistent when
/// at least half the frames seen agree (a still image: its one frame).
#[allow(clippy::too_many_arguments)]
fn confirm_over_frames(
    input: &Path,
    number: u64,
    frames: usize,
    readings: &[(Reading, GrayImage)],
    roi_px: Option<[u32; 4]>,
    scored: &mut [Scored],
    candidates: &mut [CandidateSummary],
) -> Result<(), InspectError> {
    scored.sort_by(|a, b| b.key.rank(&a.key));
    let mut several = false;
    for s in scored.iter_mut().take(CONFIRMED_GROUPS) {
        let reading = readings[s.k].0;
        let det = Detector::new(search_config(reading, s.polarity, roi_px, None, None));
        let d0 = median_diameter(&s.group);
        let mut seen = 1;
        let mut agree = 1;
        let mut src = source::open(input, &reading.options())?;
        while let Some(p) = src.next_pending() {
            if seen >= frames {
                break;
            }
            let f = p.resolve()?;
            if f.frame <= number {
                continue;
            }
            seen += 1;
            let (blobs, _) = uncrowded(&det.detect(&f.image));
            let g = best_group(&blobs, Some(s.group.len()));
            if g.len() == s.group.len() && (median_diameter(&g) / d0).ln().abs() <= GROUP_RATIO.ln()
            {
                agree += 1;
            }
        }
        s.key.consistent = 2 * agree >= seen;
        several |= seen > 1;
        if let Some(c) = candidates
            .iter_mut()
            .find(|c| c.reading == reading && c.polarity == s.polarity)
        {
            c.frames = seen;
            c.consistent_frames = agree;
        }
    }
    // a group not looked for again is not known to be consistent
    for s in scored.iter_mut().skip(CONFIRMED_GROUPS) {
        s.key.consistent = !several;
    }
    Ok(())
}

/// The best group, trying the readings in order: the grey image's group
/// is kept unless another reading's ranks better on more than size, or
/// is [`OTHER_READING_FACTOR`] times as large.
fn choose(scored: Vec<Scored>) -> Option<Scored> {
    let mut ordered = scored;
    ordered.sort_by_key(|s| s.k);
    let mut best: Option<Scored> = None;
    for s in ordered {
        let beats = |b: &Scored| {
            if b.k == 0 && s.k != 0 && s.key.same_rank_but_size(&b.key) {
                s.key.len as f64 >= OTHER_READING_FACTOR * b.key.len as f64
            } else {
                s.key.better_than(&b.key)
            }
        };
        if best.as_ref().is_none_or(beats) {
            best = Some(s);
        }
    }
    best
}

/// Colour names and the positions of their targets (px).
type Places = Vec<(&'static str, [f64; 2])>;

/// Targets each of a distinct colour: the blobs of every named colour's
/// image, each place kept in the colour that sees it most contrasted (a
/// red disk also shows in the orange image, less contrasted), grouped by
/// size as the readings are ([`best_group`]). Returns the group's colours
/// and positions and its median diameter when it has two or more places,
/// each of its own colour.
fn distinct_colours(
    colour_blobs: &[(&'static str, Vec<Detection>)],
    expected: Option<usize>,
) -> Option<(Places, f64)> {
    let mut places: Vec<(&'static str, Detection)> = Vec::new();
    for (name, blobs) in colour_blobs {
        for b in blobs {
            match places.iter_mut().find(|(_, q)| {
                (b.x_px - q.x_px).hypot(b.y_px - q.y_px) < 0.5 * b.diameter_px.max(q.diameter_px)
            }) {
                Some(place) if b.contrast > place.1.contrast => *place = (name, b.clone()),
                Some(_) => {}
                None => places.push((name, b.clone())),
            }
        }
    }
    let all: Vec<Detection> = places.iter().map(|(_, d)| d.clone()).collect();
    let group = best_group(&all, expected);
    let chosen: Places = places
        .iter()
        .filter(|(_, d)| group.iter().any(|g| g == d))
        .map(|(n, d)| (*n, [d.x_px, d.y_px]))
        .collect();
    let mut names: Vec<&str> = chosen.iter().map(|(n, _)| *n).collect();
    names.sort_unstable();
    names.dedup();
    (chosen.len() >= 2 && names.len() == chosen.len()).then(|| (chosen, median_diameter(&group)))
}

/// How many frames after the inspected one tell the base pivot by motion.
pub const ORDER_MOTION_FRAMES: usize = 12;

/// The distinct colours in chain order (an `[arm]` of as many targets):
/// the base pivot the one that moves least over the next
/// [`ORDER_MOTION_FRAMES`] frames of the input (each colour's target found
/// in its colour's image), then the order whose consecutive distances best
/// match the links; from one frame the chain's order by the links alone.
/// Without such an arm, reading order.
fn colour_order(
    input: &Path,
    number: u64,
    rig: Option<&Rig>,
    colours: Places,
    diameter_px: f64,
) -> Result<(ColourOrder, Analysis, GrayImage), InspectError> {
    let n = colours.len();
    let pts: Vec<[f64; 2]> = colours.iter().map(|(_, p)| *p).collect();
    let arm = rig
        .and_then(|r| r.arm.as_ref())
        .filter(|a| a.links.len() + 1 == n);
    let hues: Vec<Hue> = colours.iter().map(|(name, _)| named_hue(name)).collect();
    let opts = SourceOptions {
        colors: Some(TargetColors::PerTarget(hues)),
        ..SourceOptions::default()
    };
    let mut cfg = search_config(
        Reading::Color(colours[0].0),
        Polarity::Light,
        None,
        None,
        Some(diameter_px),
    );
    cfg.per_target_colors = n;
    let det = Detector::new(cfg);
    let mut src = source::open(input, &opts)?;
    let mut seen: Vec<Vec<[f64; 2]>> = vec![Vec::new(); n];
    let mut frames = 0;
    let mut first: Option<(Analysis, GrayImage)> = None;
    while let Some(p) = src.next_pending() {
        let f = p.resolve()?;
        if f.frame < number {
            continue;
        }
        let a = det.analyse_frame(&f);
        if first.is_none() {
            first = Some((a.clone(), f.image.clone()));
        }
        for t in &a.targets {
            if let Some(k) = t.color.filter(|&k| k < n) {
                seen[k].push([t.x_px, t.y_px]);
            }
        }
        frames += 1;
        if frames > ORDER_MOTION_FRAMES {
            break;
        }
    }
    let motion: Vec<f64> = seen
        .iter()
        .map(|v| {
            let m = v.len().max(1) as f64;
            let c = [
                v.iter().map(|p| p[0]).sum::<f64>() / m,
                v.iter().map(|p| p[1]).sum::<f64>() / m,
            ];
            (v.iter()
                .map(|p| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2))
                .sum::<f64>()
                / m)
                .sqrt()
        })
        .collect();
    let (analysis, image) = first.ok_or_else(|| InspectError::NoSuchFrame {
        path: input.to_path_buf(),
        frame: number,
    })?;
    let Some(arm) = arm else {
        let idx = crate::track::identity::reading_order(&pts, 0.5 * diameter_px);
        let names = idx.iter().map(|&i| colours[i].0).collect();
        let o = ColourOrder {
            names,
            base: BaseBy::ReadingOrder,
        };
        return Ok((o, analysis, image));
    };
    let moved = frames > 1 && seen.iter().all(|v| v.len() == frames);
    let motion = if moved { motion } else { vec![0.0; n] };
    let lengths: Vec<f64> = arm.links.iter().map(|l| l.length_m).collect();
    let scale = rig.and_then(Rig::nominal_scale_px_per_m);
    let idx = crate::track::identity::chain_order(&pts, &motion, &lengths, scale)
        .map_err(InspectError::ChainOrder)?;
    let o = ColourOrder {
        names: idx.iter().map(|&i| colours[i].0).collect(),
        base: if moved {
            BaseBy::Motion { frames }
        } else {
            BaseBy::OneFrame
        },
    };
    Ok((o, analysis, image))
}

/// The hue of a named colour, with the default tolerance.
fn named_hue(name: &str) -> Hue {
    Hue {
        hue_deg: NAMED_COLORS
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0.0, |(_, h)| *h),
        tolerance_deg: crate::rig::DEFAULT_COLOR_TOLERANCE_DEG,
    }
}

/// The frame numbered `frame` (the first when `None`), read as `reading`.
fn read_frame(
    input: &Path,
    frame: Option<u64>,
    reading: Reading,
) -> Result<source::Frame, InspectError> {
    let mut src = source::open(input, &reading.options())?;
    while let Some(p) = src.next_pending() {
        let f = p.resolve()?;
        if frame.is_none_or(|n| f.frame == n) {
            return Ok(f);
        }
        if frame.is_some_and(|n| f.frame > n) {
            break;
        }
    }
    Err(InspectError::NoSuchFrame {
        path: input.to_path_buf(),
        frame: frame.unwrap_or(0),
    })
}

/// Whether the red, green and blue channels agree (a grey frame).
fn is_grey(rgb: &[GrayImage]) -> bool {
    let [r, g, b] = rgb else {
        return true;
    };
    r.iter()
        .zip(g.iter())
        .zip(b.iter())
        .all(|((&r, &g), &b)| r.abs_diff(g) <= 2 && g.abs_diff(b) <= 2)
}

/// The detector of one reading: the rig's thresholds (a colour image's
/// fixed chroma level), no count or size unless given.
fn search_config(
    reading: Reading,
    polarity: Polarity,
    roi_px: Option<[u32; 4]>,
    count: Option<usize>,
    diameter_px: Option<f64>,
) -> DetectorConfig {
    let threshold = match reading {
        Reading::Color(_) => Threshold::Level(
            (source::planes::HUE_IMAGE_OFFSET + source::planes::HUE_THRESHOLD_CHROMA).round() as u8,
        ),
        Reading::ImageChannel(_) => Threshold::Auto,
    };
    DetectorConfig {
        polarity,
        threshold,
        roi_px,
        filter: filter::FilterConfig {
            expected_diameter_px: diameter_px,
            count,
            ..filter::FilterConfig::default()
        },
        fit: true,
        ellipse: false,
        vanishing_line_px: None,
        per_target_colors: 0,
        hue_image: false,
    }
}

/// Largest ratio of diameters within one group.
const GROUP_RATIO: f64 = 1.25;
/// How much larger a channel's or colour's group must be to win over the
/// grey image's at the same rank otherwise: a channel picks up a few
/// stray blobs of the targets' size that grey does not (coloured
/// connectors, cables), so a few more is no reason to prefer it.
const OTHER_READING_FACTOR: f64 = 1.5;
/// Smallest median diameter of a group that carries a sub-pixel fit (a
/// disk edge of fewer pixels is text, a speck, a screw head).
pub const MIN_FIT_DIAMETER_PX: f64 = 8.0;
/// Targets on a structure lie apart (a link, a beam between them); the
/// strokes of text, a timestamp or a logo lie side by side. Two round
/// blobs are neighbours when their sizes are within a factor
/// `CROWD_SIZE_RATIO` and their centres closer than this many mean
/// diameters; a run of [`CROWD_RUN`] or more blobs linked by neighbours is
/// set aside. (The blobs that are not round are left out: counted as
/// neighbours, the ends of the links beside a disk set it aside.)
pub const CROWD_SPACING: f64 = 2.5;
const CROWD_SIZE_RATIO: f64 = 2.0;
/// The fewest blobs of a run set aside as text: a pair (a dot beside a
/// screw head, two targets close together) is kept.
pub const CROWD_RUN: usize = 3;

/// The round blobs of `a` not in a run of neighbours ([`CROWD_SPACING`]),
/// and how many were.
fn uncrowded(a: &Analysis) -> (Vec<Detection>, usize) {
    uncrowded_among(&a.targets)
}

/// [`uncrowded`] of `targets`.
fn uncrowded_among(targets: &[Detection]) -> (Vec<Detection>, usize) {
    let all: Vec<[f64; 3]> = targets
        .iter()
        .map(|t| [t.x_px, t.y_px, t.diameter_px])
        .collect();
    let runs = run_sizes(&all);
    let keep: Vec<Detection> = (0..targets.len())
        .filter(|&i| runs[i] < CROWD_RUN)
        .map(|i| targets[i].clone())
        .collect();
    let n = targets.len() - keep.len();
    (keep, n)
}

/// For each blob `[x, y, diameter]`, the size of its run: the connected
/// component of the neighbour relation ([`CROWD_SPACING`]).
fn run_sizes(blobs: &[[f64; 3]]) -> Vec<usize> {
    let near = |a: &[f64; 3], b: &[f64; 3]| {
        let mean = 0.5 * (a[2] + b[2]);
        (a[2] / b[2]).ln().abs() <= CROWD_SIZE_RATIO.ln()
            && (a[0] - b[0]).hypot(a[1] - b[1]) < CROWD_SPACING * mean
    };
    let mut run = vec![usize::MAX; blobs.len()];
    let mut sizes = Vec::new();
    for start in 0..blobs.len() {
        if run[start] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        run[start] = id;
        let mut stack = vec![start];
        let mut size = 0;
        while let Some(i) = stack.pop() {
            size += 1;
            for j in 0..blobs.len() {
                if run[j] == usize::MAX && near(&blobs[i], &blobs[j]) {
                    run[j] = id;
                    stack.push(j);
                }
            }
        }
        sizes.push(size);
    }
    run.iter().map(|&r| sizes[r]).collect()
}

/// The most consistent group of similar-sized blobs: for each blob, those
/// within [`GROUP_RATIO`] of its diameter; the best by [`GroupKey`].
fn best_group(blobs: &[Detection], expected: Option<usize>) -> Vec<Detection> {
    let mut best: Option<(GroupKey, Vec<Detection>)> = None;
    for seed in blobs {
        let g: Vec<Detection> = blobs
            .iter()
            .filter(|b| (b.diameter_px / seed.diameter_px).ln().abs() <= GROUP_RATIO.ln())
            .cloned()
            .collect();
        let key = GroupKey::of(&g, expected);
        if best.as_ref().is_none_or(|(b, _)| key.better_than(b)) {
            best = Some((key, g));
        }
    }
    best.map(|(_, g)| g).unwrap_or_default()
}

/// How good a group is, in this order: off the expected count (fewer is
/// better), large enough for a sub-pixel fit ([`MIN_FIT_DIAMETER_PX`]),
/// consistent over the frames looked at, its size (more), its mean
/// contrast times circularity (more).
#[derive(Debug, Clone, Copy)]
struct GroupKey {
    off_count: usize,
    fits: bool,
    consistent: bool,
    len: usize,
    quality: f64,
}

impl GroupKey {
    fn of(g: &[Detection], expected: Option<usize>) -> Self {
        let n = g.len().max(1) as f64;
        GroupKey {
            off_count: expected.map_or(0, |e| e.abs_diff(g.len())),
            fits: median_diameter(g) >= MIN_FIT_DIAMETER_PX,
            consistent: true,
            len: g.len(),
            quality: g.iter().map(|d| d.contrast * d.circularity).sum::<f64>() / n,
        }
    }

    /// `Greater` when `self` is the better group.
    fn rank(&self, o: &GroupKey) -> std::cmp::Ordering {
        o.off_count
            .cmp(&self.off_count)
            .then(self.fits.cmp(&o.fits))
            .then(self.consistent.cmp(&o.consistent))
            .then(self.len.cmp(&o.len))
            .then(self.quality.total_cmp(&o.quality))
    }

    fn better_than(&self, o: &GroupKey) -> bool {
        self.rank(o) == std::cmp::Ordering::Greater
    }

    /// Equal in everything before the size.
    fn same_rank_but_size(&self, o: &GroupKey) -> bool {
        self.off_count == o.off_count && self.fits == o.fits && self.consistent == o.consistent
    }
}

fn median_diameter(g: &[Detection]) -> f64 {
    let mut d: Vec<f64> = g.iter().map(|t| t.diameter_px).collect();
    d.sort_by(f64::total_cmp);
    match d.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => d[n / 2],
        n => 0.5 * (d[n / 2 - 1] + d[n / 2]),
    }
}

/// The `[targets]` keys of `rig` the proposal changes.
fn changes(rig: &Rig, p: &Proposal) -> Vec<Change> {
    let t = rig.targets_or_default();
    let mut out = Vec::new();
    let mut change = |key, from: String, to: String| {
        if from != to {
            out.push(Change { key, from, to });
        }
    };
    change(
        "count",
        rig.expected_target_count()
            .map_or("(unset)".into(), |c| c.to_string()),
        p.count.to_string(),
    );
    let rig_color = match &t.colors {
        Some(TargetColors::All(h)) => Some(format!("{:.0} deg", h.hue_deg)),
        Some(TargetColors::PerTarget(_)) => Some("(an order of colours)".into()),
        None => None,
    };
    match p.reading {
        _ if p.order.is_some() => {
            let names = p
                .order
                .as_ref()
                .map_or(String::new(), |o| o.names.join(", "));
            change(
                "order",
                rig_color.unwrap_or("(unset)".into()),
                format!("[{names}]"),
            );
        }
        Reading::Color(name) => {
            let hue = NAMED_COLORS
                .iter()
                .find(|(n, _)| *n == name)
                .map_or(0.0, |(_, h)| *h);
            change(
                "color",
                rig_color.unwrap_or("(unset)".into()),
                format!("{hue:.0} deg (\"{name}\")"),
            );
        }
        Reading::ImageChannel(c) => {
            if let Some(rc) = rig_color {
                change("color", rc, "(unset)".into());
            }
            change(
                "polarity",
                polarity_name(t.polarity).into(),
                polarity_name(p.polarity).into(),
            );
            change(
                "channel",
                Reading::ImageChannel(t.channel).name().into(),
                Reading::ImageChannel(c).name().into(),
            );
        }
    }
    let scale = rig.nominal_scale_px_per_m();
    let d = t.diameter_px.or(scale.map(|s| s * t.diameter_m));
    let from = d.map_or("(unset)".into(), |d| format!("{d:.1}"));
    let to = format!("{:.1}", p.diameter_px);
    change("diameter_px", from, to);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_order_refusal_keeps_tracking_s_text_and_type() {
        let t = crate::track::TrackError::ChainCount {
            links: 2,
            tracked: 4,
        };
        let e = InspectError::ChainOrder(t.clone());
        assert_eq!(
            e.to_string(),
            "chain order: 2 links need 3 targets, 4 are tracked"
        );
        assert!(matches!(e, InspectError::ChainOrder(ref got) if *got == t));
    }

    fn blob(d: f64, contrast: f64) -> Detection {
        Detection {
            diameter_px: d,
            contrast,
            ..Detection::at(0.0, 0.0)
        }
    }

    #[test]
    fn the_group_of_the_expected_count_wins_over_a_larger_one() {
        // four blobs of 10 px, three disks of 25 px (one 20 % larger)
        let blobs = [10.0, 10.2, 9.9, 10.1, 25.0, 25.3, 30.0].map(|d| blob(d, 100.0));
        let alone = best_group(&blobs, None);
        assert_eq!(alone.len(), 4);
        let counted = best_group(&blobs, Some(3));
        assert_eq!(counted.len(), 3);
        assert!((median_diameter(&counted) - 25.3).abs() < 1e-12);
    }

    #[test]
    fn specks_too_small_for_a_fit_lose_to_fewer_disks() {
        // four specks of 6 px (text, screw heads) and three disks of 25 px
        let blobs = [6.0, 6.2, 5.9, 6.1, 25.0, 25.3, 24.8].map(|d| blob(d, 100.0));
        let g = best_group(&blobs, None);
        assert_eq!(g.len(), 3, "{g:?}");
        assert!(g.iter().all(|b| b.diameter_px > 20.0), "{g:?}");
    }

    fn blob_at(x: f64, y: f64, d: f64) -> Detection {
        Detection {
            diameter_px: d,
            ..Detection::at(x, y)
        }
    }

    #[test]
    fn a_run_of_glyphs_is_set_aside_and_spread_targets_kept() {
        // a line of 8 glyph blobs 14 px across, 18 px apart (a timestamp),
        // three 25 px disks 120 px apart (an arm), one disk 60 px from a
        // glyph of another size (a factor 4: not its neighbour)
        let mut blobs: Vec<Detection> = (0..8)
            .map(|i| blob_at(20.0 + 18.0 * i as f64, 20.0, 14.0))
            .collect();
        blobs.extend(
            [[300.0, 200.0], [420.0, 200.0], [420.0, 320.0]].map(|[x, y]| blob_at(x, y, 25.0)),
        );
        blobs.push(blob_at(200.0, 40.0, 60.0));
        let (kept, crowded) = uncrowded_among(&blobs);
        assert_eq!(crowded, 8);
        assert_eq!(kept.len(), 4);
        assert_eq!(best_group(&kept, None).len(), 3);
        // three equal disks in a row 2 diameters apart are a run, 3 apart
        // are not; a pair 2 apart (a dot beside a screw head) is kept
        let row = |n: usize, gap: f64| {
            let b: Vec<Detection> = (0..n)
                .map(|i| blob_at(gap * 20.0 * i as f64, 0.0, 20.0))
                .collect();
            uncrowded_among(&b).1
        };
        assert_eq!(row(3, 2.0), 3);
        assert_eq!(row(3, 3.0), 0);
        assert_eq!(row(2, 2.0), 0);
    }

    #[test]
    fn the_rank_puts_the_count_then_the_fit_then_consistency_first() {
        let disks: Vec<Detection> = (0..3).map(|_| blob(25.0, 50.0)).collect();
        let specks: Vec<Detection> = (0..9).map(|_| blob(5.0, 200.0)).collect();
        let d = GroupKey::of(&disks, None);
        let s = GroupKey::of(&specks, None);
        assert!(d.better_than(&s));
        let mut shaky = d;
        shaky.consistent = false;
        let two = GroupKey::of(&disks[..2], None);
        assert!(
            two.better_than(&shaky),
            "a consistent pair over an inconsistent trio"
        );
        assert!(
            GroupKey::of(&specks[..3], Some(3)).better_than(&GroupKey::of(&disks[..2], Some(3)))
        );
    }

    #[test]
    fn at_equal_size_the_more_contrasted_group_wins() {
        let blobs = [10.0, 10.0, 40.0, 40.0].map(|d| blob(d, if d > 20.0 { 150.0 } else { 30.0 }));
        let g = best_group(&blobs, None);
        assert!(g.iter().all(|b| b.diameter_px == 40.0), "{g:?}");
    }
}
