//! Rig files: one experiment setup in TOML (`calibration/*.toml`).
//!
//! A rig has up to three sections: `[arm]` (the dynamic model's parameters),
//! `[camera]` (image scale, rate, lens) and `[targets]` (what the detector
//! looks for). A command needs only the sections it uses. Unknown keys are
//! errors (they are usually typos), and every value is validated; errors name
//! the file and the key.
//!
//! ```
//! let rig = modecap::rig::Rig::from_toml_str(r#"
//! name = "one link"
//! [arm]
//! [[arm.link]]
//! length_m = 0.277
//! centroid_m = 0.1385
//! mass_kg = 0.129399
//! inertia_kg_m2 = 0.000799776
//! joint_stiffness_nm_per_rad = 0.326
//! joint_damping_ratio = 0.00175
//! "#, "inline.toml").unwrap();
//! assert_eq!(rig.arm().unwrap().links.len(), 1);
//! ```

use crate::error::{Error, Result};
use crate::model::arm::{Arm, Link};
use crate::numeric::homography::{Homography, HomographyFit};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Polarity of the targets against the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Dark targets on a light background (the thesis's black disks).
    #[default]
    Dark,
    /// Light targets on a dark background.
    Light,
}

/// Which image channel the detector reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ImageChannel {
    /// Luma (ITU-R BT.601 weights) of a colour image, or the grey image itself.
    #[default]
    Gray,
    /// The red channel (from Y'CbCr by the stream's matrix).
    Red,
    /// The green channel.
    Green,
    /// The blue channel.
    Blue,
}

/// What a target looks like in the image, for its sub-pixel centre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetShape {
    /// A round disk (a camera square to the plane).
    Disk,
    /// An ellipse (a camera at an angle to the plane): its centre, moved to
    /// the image of the disk's centre when `[camera]` has a plane
    /// calibration.
    Ellipse,
}

/// A target colour: a hue and how far from it a pixel's hue may be and
/// still count as that colour. Hues are measured in the opponent plane
/// a = R - (G + B) / 2, b = sqrt(3) / 2 (G - B): 0 deg red, 60 yellow, 120
/// green, 180 cyan, 240 blue, 300 magenta.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hue {
    /// The colour's hue (deg, 0-360: 0 red, 120 green, 240 blue).
    pub hue_deg: f64,
    /// Largest hue difference still counted as this colour (degrees,
    /// `[targets] color_tolerance_deg`, default
    /// [`DEFAULT_COLOR_TOLERANCE_DEG`]).
    pub tolerance_deg: f64,
}

/// The default `[targets] color_tolerance_deg`.
pub const DEFAULT_COLOR_TOLERANCE_DEG: f64 = 30.0;

/// Below this chroma (grey levels in the opponent plane) a colour given as
/// RGB has no hue to select by.
pub(crate) const MIN_COLOR_CHROMA: f64 = 24.0;

/// Named colours of `[targets] color` and `order` and their hues (deg).
pub const NAMED_COLORS: [(&str, f64); 8] = [
    ("red", 0.0),
    ("orange", 30.0),
    ("yellow", 60.0),
    ("green", 120.0),
    ("cyan", 180.0),
    ("blue", 240.0),
    ("purple", 270.0),
    ("magenta", 300.0),
];

impl Hue {
    /// The hue (deg, 0-360) and chroma (grey levels) of an RGB colour.
    pub(crate) fn of_rgb(rgb: [u8; 3]) -> (f64, f64) {
        let [r, g, b] = rgb.map(f64::from);
        let a = r - 0.5 * (g + b);
        let bb = 0.75f64.sqrt() * (g - b);
        (bb.atan2(a).to_degrees().rem_euclid(360.0), a.hypot(bb))
    }

    /// Smallest angle between two hues, degrees (0-180).
    pub(crate) fn distance_deg(&self, other: &Hue) -> f64 {
        let d = (self.hue_deg - other.hue_deg).rem_euclid(360.0);
        d.min(360.0 - d)
    }
}

/// Targets selected by colour (`[targets] color` or an `order` of colours).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetColors {
    /// `color`: every target has this colour; identities as without colour.
    All(Hue),
    /// `order = ["blue", "red", "green"]`: target i (base pivot first, the
    /// tip last) has colour i, so the colours fix the identities.
    PerTarget(Vec<Hue>),
}

impl TargetColors {
    /// The colours to make a colour image of, one per image.
    pub fn hues(&self) -> Vec<Hue> {
        match self {
            TargetColors::All(h) => vec![*h],
            TargetColors::PerTarget(h) => h.clone(),
        }
    }

    /// Whether each target has its own colour (which fixes its identity).
    pub fn per_target(&self) -> bool {
        matches!(self, TargetColors::PerTarget(_))
    }
}

/// Threshold: automatic (background-relative) or a fixed grey level.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub enum Threshold {
    /// Estimate the local background and threshold relative to it.
    #[default]
    Auto,
    /// A fixed grey level 0-255 (the thesis's "contrast level").
    Level(u8),
}

/// `[camera]`: how pixels relate to the plane of motion.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Camera {
    /// Image scale at the plane of motion.
    pub pixels_per_meter: Option<f64>,
    /// Nominal frame rate, for sources without timestamps.
    pub fps: Option<f64>,
    /// Optional lens model (a file written by `modecap calibrate`), resolved
    /// relative to the rig file's directory when relative.
    pub distortion_file: Option<PathBuf>,
    /// Rotation of the world x axis from the image x axis, degrees,
    /// counter-clockwise as seen from the camera.
    pub rotation_deg: f64,
    /// World origin in the image, pixels (default: the base pivot).
    pub origin_px: Option<[f64; 2]>,
    /// Alternative to `pixels_per_meter`: two image points ...
    pub scale_points_px: Option<[[f64; 2]; 2]>,
    /// ... and the true distance between them.
    pub scale_distance_m: Option<f64>,
    /// Plane calibration (a camera not square to the plane): image points,
    /// px, of known points of the plane of motion ...
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_points_px: Option<Vec<[f64; 2]>>,
    /// ... and their plane coordinates, m (x right, y up as seen from the
    /// camera).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_points_m: Option<Vec<[f64; 2]>>,
}

impl Camera {
    /// Whether `[camera]` gives a plane calibration (`plane_points_px` +
    /// `plane_points_m`).
    pub fn has_plane_calibration(&self) -> bool {
        self.plane_points_px.is_some() && self.plane_points_m.is_some()
    }

    /// The image scale, from `pixels_per_meter` or from two points and their
    /// distance.
    pub fn scale_px_per_m(&self) -> Option<f64> {
        if let Some(s) = self.pixels_per_meter {
            return Some(s);
        }
        match (self.scale_points_px, self.scale_distance_m) {
            (Some([a, b]), Some(d)) => Some(((a[0] - b[0]).hypot(a[1] - b[1])) / d),
            _ => None,
        }
    }
}

/// `[targets]`: what the detector looks for.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Targets {
    /// How many targets to keep (default with an `[arm]`: links + 1).
    pub count: Option<usize>,
    /// Dark or light targets (`polarity`, default dark).
    pub polarity: Polarity,
    /// The channel the detector reads (`channel`, default gray).
    pub channel: ImageChannel,
    /// Physical diameter of a target disk (default 25.4 mm, the thesis's).
    pub diameter_m: f64,
    /// Optional expected diameter in pixels (overrides diameter_m x scale).
    pub diameter_px: Option<f64>,
    /// `threshold`: `"auto"` (default) or a grey level 0-255.
    pub threshold: Threshold,
    /// Region of interest `[x, y, width, height]` in pixels.
    pub roi_px: Option<[u32; 4]>,
    /// Optional explicit identity order (see the tracker).
    pub order: Option<Vec<usize>>,
    /// Disk or ellipse (default: ellipse with a `[camera]` plane
    /// calibration, else disk).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape: Option<TargetShape>,
    /// Targets by colour (`color`, or an `order` of colours): then the
    /// detector reads a colour image per colour, where a target is light
    /// (`polarity` is then light).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub colors: Option<TargetColors>,
}

/// The default target diameter: the thesis's 1-inch disks.
pub(crate) const DEFAULT_TARGET_DIAMETER_M: f64 = 0.0254;

/// One experiment setup.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rig {
    /// Where the rig came from (for error messages and relative paths).
    pub path: PathBuf,
    /// `name`, or else the file's stem.
    pub name: String,
    /// `[arm]`: the model's links, if given.
    pub arm: Option<Arm>,
    /// `[camera]`: scale, plane calibration, lens, frame rate, if given.
    pub camera: Option<Camera>,
    /// `[targets]`, if given (the stages use the defaults otherwise).
    pub targets: Option<Targets>,
    /// `[camera]`'s plane calibration, fitted once when the rig is read
    /// (on the image points as given; [`Rig::plane_fit`]).
    #[serde(skip)]
    plane_fit: Option<HomographyFit>,
}

// ----- raw TOML shape ------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRig {
    name: Option<String>,
    description: Option<String>,
    arm: Option<RawArm>,
    camera: Option<RawCamera>,
    targets: Option<RawTargets>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArm {
    payload_mass_kg: Option<f64>,
    payload_inertia_kg_m2: Option<f64>,
    link: Option<Vec<RawLink>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    length_m: Option<f64>,
    centroid_m: Option<f64>,
    mass_kg: Option<f64>,
    inertia_kg_m2: Option<f64>,
    joint_stiffness_nm_per_rad: Option<f64>,
    joint_damping_ratio: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    pixels_per_meter: Option<f64>,
    fps: Option<f64>,
    distortion_file: Option<String>,
    rotation_deg: Option<f64>,
    origin_px: Option<[f64; 2]>,
    scale_points_px: Option<[[f64; 2]; 2]>,
    scale_distance_m: Option<f64>,
    plane_points_px: Option<Vec<[f64; 2]>>,
    plane_points_m: Option<Vec<[f64; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTargets {
    count: Option<i64>,
    polarity: Option<Polarity>,
    channel: Option<ImageChannel>,
    diameter_m: Option<f64>,
    diameter_px: Option<f64>,
    threshold: Option<toml::Value>,
    roi_px: Option<[i64; 4]>,
    order: Option<Vec<toml::Value>>,
    shape: Option<TargetShape>,
    color: Option<toml::Value>,
    color_tolerance_deg: Option<f64>,
}

struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Rig {
            path: self.path.to_path_buf(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn required(&self, key: &str, v: Option<f64>) -> Result<f64> {
        let v = v.ok_or_else(|| self.err(key, "missing (required)"))?;
        self.finite(key, v)
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be a finite number, got {v}")))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64> {
        let v = self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be positive, got {v}")))
        }
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<f64> {
        let v = self.finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must not be negative, got {v}")))
        }
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Pull the key name out of serde's "unknown field `x`" / "missing field `x`".
fn key_from_message(msg: &str) -> Option<String> {
    let start = msg.find('`')? + 1;
    let end = start + msg[start..].find('`')?;
    Some(msg[start..end].to_string())
}

impl Rig {
    /// `[camera]`'s plane calibration (`plane_points_px` + `plane_points_m`),
    /// fitted once when the rig was read, on the image points as given
    /// (`measure` fits it again only through a lens model, on the
    /// undistorted points). None without a plane calibration.
    pub fn plane_fit(&self) -> Option<&HomographyFit> {
        self.plane_fit.as_ref()
    }

    /// The image scale to size targets and links with:
    /// [`Camera::scale_px_per_m`], else the plane calibration's local scale
    /// (square root of the area ratio) at the centre of its plane points.
    pub(crate) fn nominal_scale_px_per_m(&self) -> Option<f64> {
        let camera = self.camera.as_ref()?;
        if let Some(s) = camera.scale_px_per_m() {
            return Some(s);
        }
        let m = camera.plane_points_m.as_ref()?;
        let fit = self.plane_fit()?;
        let n = m.len() as f64;
        let c = [
            m.iter().map(|p| p[0]).sum::<f64>() / n,
            m.iter().map(|p| p[1]).sum::<f64>() / n,
        ];
        Some(fit.homography.scale_px_per_m(c))
    }

    /// Read and validate a rig file.
    pub fn load(path: impl AsRef<Path>) -> Result<Rig> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text, path)
    }

    /// Parse and validate rig text; `path` is used in error messages.
    pub fn from_toml_str(text: &str, path: impl AsRef<Path>) -> Result<Rig> {
        let path = path.as_ref();
        let ctx = Ctx { path };
        let raw: RawRig = toml::from_str(text).map_err(|e| {
            let msg = e.message().replace('\n', " ");
            let line = e.span().map(|s| line_of(text, s.start));
            let key = key_from_message(&msg).unwrap_or_else(|| "(syntax)".to_string());
            let message = match line {
                Some(l) => format!("line {l}: {msg}"),
                None => msg,
            };
            Error::Rig {
                path: path.to_path_buf(),
                key,
                message,
            }
        })?;
        let _ = raw.description;
        let arm = raw.arm.map(|a| parse_arm(&ctx, a)).transpose()?;
        let (camera, plane_fit) = match raw.camera.map(|c| parse_camera(&ctx, c)).transpose()? {
            Some((c, fit)) => (Some(c), fit),
            None => (None, None),
        };
        let targets = raw.targets.map(|t| parse_targets(&ctx, t)).transpose()?;
        if let (Some(arm), Some(t)) = (&arm, &targets) {
            if let Some(c) = t.count {
                if c != arm.links.len() + 1 {
                    return Err(ctx.err(
                        "targets.count",
                        format!(
                            "the arm has {} links, so {} targets (base pivot, joints, tip); got {c}",
                            arm.links.len(),
                            arm.links.len() + 1
                        ),
                    ));
                }
            }
            if let Some(TargetColors::PerTarget(h)) = &t.colors {
                if h.len() != arm.links.len() + 1 {
                    return Err(ctx.err(
                        "targets.order",
                        format!(
                            "the arm has {} links, so {} targets (base pivot, joints, tip), one colour each; got {} colours",
                            arm.links.len(),
                            arm.links.len() + 1,
                            h.len()
                        ),
                    ));
                }
            }
        }
        Ok(Rig {
            path: path.to_path_buf(),
            name: raw.name.unwrap_or_else(|| {
                path.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default()
            }),
            arm,
            camera,
            targets,
            plane_fit,
        })
    }

    /// The `[arm]` section, or an error naming the file.
    pub fn arm(&self) -> Result<&Arm> {
        self.arm.as_ref().ok_or_else(|| Error::Rig {
            path: self.path.clone(),
            key: "arm".into(),
            message: "this command needs an [arm] section".into(),
        })
    }

    /// The `[camera]` section, or an error naming the file.
    pub fn camera(&self) -> Result<&Camera> {
        self.camera.as_ref().ok_or_else(|| Error::Rig {
            path: self.path.clone(),
            key: "camera".into(),
            message: "this command needs a [camera] section".into(),
        })
    }

    /// The `[targets]` section, or the defaults.
    pub(crate) fn targets_or_default(&self) -> Targets {
        self.targets.clone().unwrap_or(Targets {
            diameter_m: DEFAULT_TARGET_DIAMETER_M,
            ..Targets::default()
        })
    }

    /// How many targets to expect: `[targets] count`, else one per colour
    /// of an `order` of colours, else links + 1.
    pub fn expected_target_count(&self) -> Option<usize> {
        self.targets
            .as_ref()
            .and_then(|t| {
                t.count.or(match &t.colors {
                    Some(TargetColors::PerTarget(h)) => Some(h.len()),
                    _ => None,
                })
            })
            .or_else(|| self.arm.as_ref().map(|a| a.links.len() + 1))
    }

    /// Resolve a path given in the rig relative to the rig's directory.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path
                .parent()
                .map(|d| d.join(p))
                .unwrap_or_else(|| p.to_path_buf())
        }
    }
}

fn parse_arm(ctx: &Ctx, a: RawArm) -> Result<Arm> {
    let raw_links = a
        .link
        .ok_or_else(|| ctx.err("arm.link", "missing: give at least one [[arm.link]]"))?;
    if raw_links.is_empty() {
        return Err(ctx.err("arm.link", "at least one link is needed"));
    }
    let mut links = Vec::with_capacity(raw_links.len());
    for (i, l) in raw_links.into_iter().enumerate() {
        let k = |name: &str| format!("arm.link[{}].{name}", i + 1);
        let length_m = ctx.positive(&k("length_m"), ctx.required(&k("length_m"), l.length_m)?)?;
        let centroid_m = ctx.required(&k("centroid_m"), l.centroid_m)?;
        if !(0.0..=length_m).contains(&centroid_m) {
            return Err(ctx.err(
                k("centroid_m"),
                format!("must lie on the link (0 to {length_m} m), got {centroid_m}"),
            ));
        }
        let mass_kg = ctx.positive(&k("mass_kg"), ctx.required(&k("mass_kg"), l.mass_kg)?)?;
        let inertia_kg_m2 = ctx.non_negative(
            &k("inertia_kg_m2"),
            ctx.required(&k("inertia_kg_m2"), l.inertia_kg_m2)?,
        )?;
        let stiffness = ctx.positive(
            &k("joint_stiffness_nm_per_rad"),
            ctx.required(
                &k("joint_stiffness_nm_per_rad"),
                l.joint_stiffness_nm_per_rad,
            )?,
        )?;
        let damping = ctx.non_negative(
            &k("joint_damping_ratio"),
            ctx.required(&k("joint_damping_ratio"), l.joint_damping_ratio)?,
        )?;
        if damping >= 1.0 {
            return Err(ctx.err(
                k("joint_damping_ratio"),
                format!("must be below 1 (an underdamped joint), got {damping}"),
            ));
        }
        links.push(Link {
            length_m,
            centroid_m,
            mass_kg,
            inertia_kg_m2,
            stiffness_nm_per_rad: stiffness,
            damping_ratio: damping,
        });
    }
    let payload_mass_kg =
        ctx.non_negative("arm.payload_mass_kg", a.payload_mass_kg.unwrap_or(0.0))?;
    let payload_inertia_kg_m2 = ctx.non_negative(
        "arm.payload_inertia_kg_m2",
        a.payload_inertia_kg_m2.unwrap_or(0.0),
    )?;
    Ok(Arm {
        links,
        payload_mass_kg,
        payload_inertia_kg_m2,
    })
}

/// The `[camera]` section and its plane calibration (fitted here, once).
fn parse_camera(ctx: &Ctx, c: RawCamera) -> Result<(Camera, Option<HomographyFit>)> {
    let pixels_per_meter = c
        .pixels_per_meter
        .map(|v| ctx.positive("camera.pixels_per_meter", v))
        .transpose()?;
    let fps = c.fps.map(|v| ctx.positive("camera.fps", v)).transpose()?;
    let rotation_deg = ctx.finite("camera.rotation_deg", c.rotation_deg.unwrap_or(0.0))?;
    if let Some(o) = c.origin_px {
        ctx.finite("camera.origin_px", o[0])?;
        ctx.finite("camera.origin_px", o[1])?;
    }
    let scale_distance_m = c
        .scale_distance_m
        .map(|v| ctx.positive("camera.scale_distance_m", v))
        .transpose()?;
    if let Some(pts) = c.scale_points_px {
        for p in pts.iter().flatten() {
            ctx.finite("camera.scale_points_px", *p)?;
        }
        let d = (pts[0][0] - pts[1][0]).hypot(pts[0][1] - pts[1][1]);
        if d <= 0.0 {
            return Err(ctx.err("camera.scale_points_px", "the two points coincide"));
        }
    }
    if c.scale_points_px.is_some() != scale_distance_m.is_some() {
        return Err(ctx.err(
            "camera.scale_points_px",
            "give both scale_points_px and scale_distance_m, or neither",
        ));
    }
    if pixels_per_meter.is_some() && scale_distance_m.is_some() {
        return Err(ctx.err(
            "camera.pixels_per_meter",
            "give either pixels_per_meter or scale_points_px + scale_distance_m, not both",
        ));
    }
    let square = [
        ("camera.pixels_per_meter", pixels_per_meter.is_some()),
        ("camera.scale_points_px", c.scale_points_px.is_some()),
        ("camera.rotation_deg", c.rotation_deg.is_some()),
        ("camera.origin_px", c.origin_px.is_some()),
    ];
    let plane_fit = check_plane_points(ctx, &c.plane_points_px, &c.plane_points_m, &square)?;
    let camera = Camera {
        pixels_per_meter,
        fps,
        distortion_file: c.distortion_file.map(PathBuf::from),
        rotation_deg,
        origin_px: c.origin_px,
        scale_points_px: c.scale_points_px,
        scale_distance_m,
        plane_points_px: c.plane_points_px,
        plane_points_m: c.plane_points_m,
    };
    Ok((camera, plane_fit))
}

/// `[camera] plane_points_px` + `plane_points_m`: both or neither, one
/// plane point per image point, at least four, finite, fixing a
/// homography; and then none of the square camera's keys (`square`: each
/// key and whether it is given), which the plane coordinates replace.
fn check_plane_points(
    ctx: &Ctx,
    px: &Option<Vec<[f64; 2]>>,
    m: &Option<Vec<[f64; 2]>>,
    square: &[(&str, bool)],
) -> Result<Option<HomographyFit>> {
    let (px, m) = match (px, m) {
        (None, None) => return Ok(None),
        (Some(px), Some(m)) => (px, m),
        _ => {
            return Err(ctx.err(
                "camera.plane_points_px",
                "give both plane_points_px and plane_points_m (the same points in the image and on the plane), or neither",
            ))
        }
    };
    if let Some((key, _)) = square.iter().find(|(_, given)| *given) {
        return Err(ctx.err(
            *key,
            "a plane calibration (plane_points_px + plane_points_m) fixes the scale, rotation and origin: give either it or this key, not both",
        ));
    }
    use crate::numeric::homography::HomographyError as H;
    match Homography::fit(px, m) {
        Ok(fit) => Ok(Some(fit)),
        Err(e @ (H::CountMismatch { .. } | H::Mirrored)) => {
            Err(ctx.err("camera.plane_points_m", e.to_string()))
        }
        Err(e) => Err(ctx.err("camera.plane_points_px", e.to_string())),
    }
}

fn parse_targets(ctx: &Ctx, t: RawTargets) -> Result<Targets> {
    let count = match t.count {
        None => None,
        Some(c) if (1..=10_000).contains(&c) => Some(c as usize),
        Some(c) => return Err(ctx.err("targets.count", format!("must be 1 to 10000, got {c}"))),
    };
    let diameter_m = ctx.positive(
        "targets.diameter_m",
        t.diameter_m.unwrap_or(DEFAULT_TARGET_DIAMETER_M),
    )?;
    let diameter_px = t
        .diameter_px
        .map(|v| ctx.positive("targets.diameter_px", v))
        .transpose()?;
    let threshold = match t.threshold.clone() {
        None => Threshold::Auto,
        Some(toml::Value::String(s)) if s == "auto" => Threshold::Auto,
        Some(toml::Value::Integer(i)) if (0..=255).contains(&i) => Threshold::Level(i as u8),
        Some(v) => {
            return Err(ctx.err(
                "targets.threshold",
                format!("must be \"auto\" or a grey level 0-255, got {v}"),
            ))
        }
    };
    let roi_px = match t.roi_px {
        None => None,
        Some(r) => {
            if r.iter().any(|&v| !(0..=1_000_000).contains(&v)) || r[2] == 0 || r[3] == 0 {
                return Err(ctx.err(
                    "targets.roi_px",
                    format!("must be [x, y, width, height] with non-negative values and a non-empty size, got {r:?}"),
                ));
            }
            Some([r[0] as u32, r[1] as u32, r[2] as u32, r[3] as u32])
        }
    };
    let (order, colors) = parse_order_and_colors(ctx, &t, count)?;
    let polarity = match (&colors, t.polarity) {
        (Some(_), Some(_)) => return Err(ctx.err(
            "targets.polarity",
            "colour targets are found as bright spots in their colour's image: leave polarity out",
        )),
        (Some(_), None) => Polarity::Light,
        (None, p) => p.unwrap_or_default(),
    };
    if colors.is_some() && t.channel.is_some() {
        return Err(ctx.err(
            "targets.channel",
            "colour targets (color, or an order of colours) replace the channel: give one or the other",
        ));
    }
    Ok(Targets {
        count,
        polarity,
        channel: t.channel.unwrap_or_default(),
        diameter_m,
        diameter_px,
        threshold,
        roi_px,
        order,
        shape: t.shape,
        colors,
    })
}

/// `[targets] order` (a permutation of target numbers, or one colour per
/// target), `color` and `color_tolerance_deg`.
fn parse_order_and_colors(
    ctx: &Ctx,
    t: &RawTargets,
    count: Option<usize>,
) -> Result<(Option<Vec<usize>>, Option<TargetColors>)> {
    let tolerance_deg = ctx.positive(
        "targets.color_tolerance_deg",
        t.color_tolerance_deg.unwrap_or(DEFAULT_COLOR_TOLERANCE_DEG),
    )?;
    if tolerance_deg >= 90.0 {
        return Err(ctx.err(
            "targets.color_tolerance_deg",
            format!("must be below 90 deg, got {tolerance_deg}"),
        ));
    }
    if t.color_tolerance_deg.is_some() && t.color.is_none() && !order_has_colors(&t.order) {
        return Err(ctx.err(
            "targets.color_tolerance_deg",
            "applies to colour targets only: give color, or an order of colours",
        ));
    }
    let all = t
        .color
        .as_ref()
        .map(|v| parse_color(ctx, "targets.color", v, true, tolerance_deg))
        .transpose()?;
    let Some(o) = &t.order else {
        return Ok((None, all.map(TargetColors::All)));
    };
    if !order_has_colors(&t.order) {
        let n = o.len();
        let mut seen = vec![false; n];
        let mut out = Vec::with_capacity(n);
        for v in o {
            match v.as_integer() {
                Some(i) if i >= 0 && (i as usize) < n && !seen[i as usize] => {
                    seen[i as usize] = true;
                    out.push(i as usize);
                }
                _ => {
                    return Err(ctx.err(
                        "targets.order",
                        format!(
                            "must be a permutation of 0..{n} (or one colour per target), got {o:?}"
                        ),
                    ))
                }
            }
        }
        return Ok((Some(out), all.map(TargetColors::All)));
    }
    if all.is_some() {
        return Err(ctx.err(
            "targets.color",
            "give either color (every target one colour) or an order of colours (one per target), not both",
        ));
    }
    let hues = o
        .iter()
        .enumerate()
        .map(|(i, v)| {
            parse_color(
                ctx,
                &format!("targets.order[{}]", i + 1),
                v,
                false,
                tolerance_deg,
            )
        })
        .collect::<Result<Vec<Hue>>>()?;
    if let Some(c) = count.filter(|&c| c != hues.len()) {
        return Err(ctx.err(
            "targets.order",
            format!("lists {} colours for count = {c} targets: give one colour per target, base pivot first", hues.len()),
        ));
    }
    for (i, a) in hues.iter().enumerate() {
        for (j, b) in hues.iter().enumerate().skip(i + 1) {
            let d = a.distance_deg(b);
            if d <= tolerance_deg {
                return Err(ctx.err(
                    "targets.order",
                    format!(
                        "colours {} and {} are {d:.0} deg apart in hue, within color_tolerance_deg = {tolerance_deg}: each would be taken for the other (give colours further apart or a smaller tolerance)",
                        i + 1,
                        j + 1
                    ),
                ));
            }
        }
    }
    Ok((None, Some(TargetColors::PerTarget(hues))))
}

/// Whether `order` lists colours (strings or RGB arrays) rather than numbers.
fn order_has_colors(order: &Option<Vec<toml::Value>>) -> bool {
    order
        .as_ref()
        .is_some_and(|o| o.iter().any(|v| !v.is_integer()))
}

/// `"#rrggbb"` as its red, green and blue bytes (None for anything else).
fn hex_rgb(s: &str) -> Option<[u8; 3]> {
    let h = s
        .strip_prefix('#')
        .filter(|h| h.len() == 6 && h.bytes().all(|c| c.is_ascii_hexdigit()))?;
    let c = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).unwrap_or(0);
    Some([c(0), c(2), c(4)])
}

/// One colour: a name ([`NAMED_COLORS`]), `"#rrggbb"`, `[r, g, b]`, or
/// (where `hue_number`) a hue in degrees.
fn parse_color(
    ctx: &Ctx,
    key: &str,
    v: &toml::Value,
    hue_number: bool,
    tolerance_deg: f64,
) -> Result<Hue> {
    let names = NAMED_COLORS.map(|(n, _)| n).join(", ");
    let hue = |hue_deg: f64| Hue {
        hue_deg: hue_deg.rem_euclid(360.0),
        tolerance_deg,
    };
    let from_rgb = |rgb: [u8; 3]| {
        let (h, chroma) = Hue::of_rgb(rgb);
        if chroma < MIN_COLOR_CHROMA {
            Err(ctx.err(
                key,
                format!("{rgb:?} is nearly grey (chroma {chroma:.0}, at least {MIN_COLOR_CHROMA} needed): it has no hue to find targets by"),
            ))
        } else {
            Ok(hue(h))
        }
    };
    match v {
        toml::Value::String(s) => {
            let s = s.trim().to_ascii_lowercase();
            if let Some((_, h)) = NAMED_COLORS.iter().find(|(n, _)| *n == s) {
                return Ok(hue(*h));
            }
            match hex_rgb(&s) {
                Some(rgb) => from_rgb(rgb),
                None => Err(ctx.err(
                    key,
                    format!(
                        "unknown colour \"{s}\": give one of {names}, \"#rrggbb\" or [r, g, b]"
                    ),
                )),
            }
        }
        toml::Value::Array(a) if a.len() == 3 => {
            let c: Vec<Option<u8>> = a
                .iter()
                .map(|x| x.as_integer().and_then(|i| u8::try_from(i).ok()))
                .collect();
            match c[..] {
                [Some(r), Some(g), Some(b)] => from_rgb([r, g, b]),
                _ => Err(ctx.err(
                    key,
                    format!("an RGB colour is three integers 0-255, got {v}"),
                )),
            }
        }
        toml::Value::Integer(_) | toml::Value::Float(_) if hue_number => {
            let h = v
                .as_float()
                .or(v.as_integer().map(|i| i as f64))
                .unwrap_or(f64::NAN);
            if (0.0..=360.0).contains(&h) {
                Ok(hue(h))
            } else {
                Err(ctx.err(key, format!("a hue is 0 to 360 deg, got {v}")))
            }
        }
        _ => Err(ctx.err(
            key,
            format!(
                "must be a colour ({names}, \"#rrggbb\" or [r, g, b]{}), got {v}",
                if hue_number {
                    ", or a hue in degrees"
                } else {
                    ""
                }
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINK: &str = "[[arm.link]]\nlength_m = 0.277\ncentroid_m = 0.1385\nmass_kg = 0.129399\ninertia_kg_m2 = 0.000799776\njoint_stiffness_nm_per_rad = 0.326\njoint_damping_ratio = 0.00175\n";

    fn rig(extra: &str) -> Result<Rig> {
        Rig::from_toml_str(&format!("name = \"t\"\n[arm]\n{LINK}{extra}"), "t.toml")
    }

    #[test]
    fn parses_a_full_rig() {
        let r = Rig::from_toml_str(
            &format!(
                "name = \"t\"\n[arm]\npayload_mass_kg = 0.01\n{LINK}{LINK}\n[camera]\npixels_per_meter = 1000.0\nfps = 29.0\n[targets]\ncount = 3\npolarity = \"dark\"\nchannel = \"red\"\nthreshold = 80\nroi_px = [0, 0, 640, 480]\n"
            ),
            "t.toml",
        )
        .unwrap();
        let arm = r.arm().unwrap();
        assert_eq!(arm.links.len(), 2);
        assert_eq!(arm.payload_mass_kg, 0.01);
        assert_eq!(r.camera().unwrap().pixels_per_meter, Some(1000.0));
        let t = r.targets.unwrap();
        assert_eq!(t.threshold, Threshold::Level(80));
        assert_eq!(t.channel, ImageChannel::Red);
        assert_eq!(t.diameter_m, DEFAULT_TARGET_DIAMETER_M);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = rig("[camera]\npixels_per_metre = 3.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.toml") && e.contains("pixels_per_metre"),
            "{e}"
        );
    }

    #[test]
    fn bad_values_name_the_key() {
        let cases = [
            (
                "mass_kg = 0.129399",
                "mass_kg = -1.0",
                "arm.link[1].mass_kg",
            ),
            ("length_m = 0.277", "length_m = nan", "arm.link[1].length_m"),
            (
                "centroid_m = 0.1385",
                "centroid_m = 0.5",
                "arm.link[1].centroid_m",
            ),
            (
                "joint_stiffness_nm_per_rad = 0.326",
                "joint_stiffness_nm_per_rad = inf",
                "arm.link[1].joint_stiffness_nm_per_rad",
            ),
            ("mass_kg = 0.129399\n", "", "arm.link[1].mass_kg"),
        ];
        for (from, to, key) in cases {
            let text = format!("[arm]\n{}", LINK.replace(from, to));
            let e = Rig::from_toml_str(&text, "bad.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.toml") && e.contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn target_count_must_match_the_arm() {
        let e = rig("[targets]\ncount = 5\n").unwrap_err().to_string();
        assert!(e.contains("targets.count"), "{e}");
    }

    #[test]
    fn two_point_scale() {
        let r = Rig::from_toml_str(
            "[camera]\nscale_points_px = [[0.0, 0.0], [300.0, 400.0]]\nscale_distance_m = 0.5\n",
            "c.toml",
        )
        .unwrap();
        assert!((r.camera().unwrap().scale_px_per_m().unwrap() - 1000.0).abs() < 1e-12);
        assert!(r.arm().is_err());
    }

    const PLANE: &str = "plane_points_px = [[100.0, 400.0], [540.0, 410.0], [480.0, 90.0], [150.0, 80.0]]\nplane_points_m = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.4], [0.0, 0.4]]\n";

    #[test]
    fn plane_calibration_keys() {
        let r = rig(&format!("[camera]\nfps = 30.0\n{PLANE}")).unwrap();
        let c = r.camera().unwrap();
        assert!(c.has_plane_calibration());
        assert_eq!(c.scale_px_per_m(), None);
        let s = r.nominal_scale_px_per_m().unwrap();
        assert!(r.plane_fit().is_some_and(|f| f.points == 4));
        assert!(s > 700.0 && s < 1000.0, "{s}");
        let bad = |extra: &str, key: &str, words: &str| {
            let e = rig(&format!("[camera]\n{extra}")).unwrap_err().to_string();
            assert!(
                e.contains("t.toml") && e.contains(key) && e.contains(words),
                "{key}: {e}"
            );
        };
        bad(
            "plane_points_px = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n",
            "camera.plane_points_px",
            "give both",
        );
        bad(
            &PLANE.replace("[0.0, 0.4]]", "[0.0, 0.4], [0.2, 0.2]]"),
            "camera.plane_points_m",
            "5 plane points",
        );
        bad(
            "plane_points_px = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]\nplane_points_m = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]\n",
            "camera.plane_points_px",
            "at least 4",
        );
        bad(
            "plane_points_px = [[0.0, 100.0], [100.0, 100.0], [200.0, 100.0], [0.0, 0.0]]\nplane_points_m = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]]\n",
            "camera.plane_points_px",
            "degenerate",
        );
        bad(
            &PLANE.replace("[0.5, 0.4], [0.0, 0.4]]", "[0.5, -0.4], [0.0, -0.4]]"),
            "camera.plane_points_m",
            "mirrored",
        );
        bad(
            &format!("pixels_per_meter = 1000.0\n{PLANE}"),
            "camera.pixels_per_meter",
            "not both",
        );
        bad(
            &format!("rotation_deg = 5.0\n{PLANE}"),
            "camera.rotation_deg",
            "not both",
        );
        bad(
            &format!("origin_px = [1.0, 2.0]\n{PLANE}"),
            "camera.origin_px",
            "not both",
        );
        // the target shape
        let r = rig("[targets]\nshape = \"ellipse\"\n").unwrap();
        assert_eq!(r.targets.unwrap().shape, Some(TargetShape::Ellipse));
        assert!(rig("[targets]\nshape = \"oval\"\n").is_err());
    }

    #[test]
    fn colour_keys() {
        let t = |extra: &str| rig(&format!("[targets]\n{extra}")).map(|r| r.targets.unwrap());
        let all = t("color = \"red\"\n").unwrap();
        assert_eq!(all.polarity, Polarity::Light);
        assert_eq!(
            all.colors,
            Some(TargetColors::All(Hue {
                hue_deg: 0.0,
                tolerance_deg: DEFAULT_COLOR_TOLERANCE_DEG
            }))
        );
        // RGB and hex give the hue of the opponent plane; a number is a hue
        let hue = |extra: &str| match t(extra).unwrap().colors {
            Some(TargetColors::All(h)) => h.hue_deg,
            c => panic!("{c:?}"),
        };
        assert!((hue("color = [0, 200, 0]\n") - 120.0).abs() < 1e-9);
        assert!((hue("color = \"#0000ff\"\n") - 240.0).abs() < 1e-9);
        assert_eq!(hue("color = 200\ncolor_tolerance_deg = 15\n"), 200.0);
        // one colour per target fixes the identities, base first
        let per = Rig::from_toml_str(
            "[targets]\norder = [\"blue\", \"red\", [0, 160, 0]]\n",
            "c.toml",
        )
        .unwrap()
        .targets
        .unwrap();
        let Some(TargetColors::PerTarget(h)) = &per.colors else {
            panic!("{per:?}")
        };
        assert_eq!(
            h.iter().map(|h| h.hue_deg.round()).collect::<Vec<_>>(),
            [240.0, 0.0, 120.0]
        );
        assert_eq!(per.order, None);
        let r = Rig::from_toml_str("[targets]\norder = [\"red\", \"green\"]\n", "c.toml").unwrap();
        assert_eq!(r.expected_target_count(), Some(2));
        // numbers stay a permutation
        assert_eq!(t("order = [1, 0]\n").unwrap().order, Some(vec![1, 0]));
        let bad = |extra: &str, key: &str, words: &str| {
            let e = t(extra).unwrap_err().to_string();
            assert!(
                e.contains("t.toml") && e.contains(key) && e.contains(words),
                "{key}: {e}"
            );
        };
        bad("color = \"mauve\"\n", "targets.color", "unknown colour");
        bad("color = [120, 120, 128]\n", "targets.color", "nearly grey");
        bad("color = [300, 0, 0]\n", "targets.color", "three integers");
        bad("color = 400\n", "targets.color", "0 to 360");
        bad(
            "color = \"red\"\npolarity = \"dark\"\n",
            "targets.polarity",
            "leave polarity out",
        );
        bad(
            "color = \"red\"\nchannel = \"red\"\n",
            "targets.channel",
            "one or the other",
        );
        bad(
            "color_tolerance_deg = 20\n",
            "targets.color_tolerance_deg",
            "colour targets only",
        );
        bad(
            "color = \"red\"\ncolor_tolerance_deg = 95\n",
            "targets.color_tolerance_deg",
            "below 90",
        );
        bad(
            "order = [\"red\", \"orange\"]\n",
            "targets.order",
            "30 deg apart",
        );
        bad(
            "order = [\"red\", \"green\", \"blue\"]\n",
            "targets.order",
            "one colour each",
        );
        bad(
            "order = [\"red\", 1]\n",
            "targets.order[2]",
            "must be a colour",
        );
        bad(
            "color = \"red\"\norder = [\"red\", \"green\"]\n",
            "targets.color",
            "not both",
        );
        bad(
            "count = 2\norder = [\"red\", \"green\", \"blue\"]\n",
            "targets.order",
            "count = 2",
        );
    }
}
