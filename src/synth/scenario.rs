//! The scenario of a synthetic recording: what the arm does and where the
//! camera sees it. Simulates the nonlinear model at the rig's parameters,
//! maps every target (base pivot, joints, tip) to pixels through
//! [`CameraModel`] (a square camera) or the homography of a tilted pinhole
//! camera ([`tilted_homography`]), picks the dropped frames and places the
//! distractors.

use super::overlay::Overlay;
use super::render::{segment_distance, Clutter, Distractor, DistractorKind, Occluder, Projection};
use super::{SynthError, SynthSpec, Tilt};
use crate::camera::{CameraModel, Homography};
use crate::error::Result;
use crate::model::inertia::joint_positions;
use crate::model::simulate::{simulate, Response, Simulation};
use crate::model::Arm;
use crate::rig::Rig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fraction of the frame the arm's motion envelope fills when the rig gives
/// no scale.
pub(crate) const DEFAULT_FILL: f64 = 0.8;

/// Sub-steps per frame interval used to sample the exposure for motion blur.
pub const MOTION_SUBSTEPS: usize = 16;

/// Independent random streams derived from the one seed.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stream {
    Drops = 1,
    Scene = 2,
    Noise = 3,
    Occlusions = 4,
    Clutter = 5,
}

/// SplitMix64 finaliser: decorrelates nearby seeds.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of one stream (and, for noise, one frame): independent of the
/// order or the thread in which frames are rendered.
pub(crate) fn stream_seed(seed: u64, stream: Stream, frame: u64) -> u64 {
    mix(mix(seed ^ mix(stream as u64)) ^ frame)
}

/// Calibration marks of a tilted twin: points of the plane (m) and their
/// images (px), for a rig's `[camera] plane_points_m` / `plane_points_px`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlaneMarks {
    pub points_m: Vec<[f64; 2]>,
    pub points_px: Vec<[f64; 2]>,
}

/// Everything decided before rendering.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The square camera (with a tilt: the one the tilted camera is turned
    /// from; its scale holds at the aim point across the tilt axis).
    pub(crate) camera: CameraModel,
    /// A tilted camera: the plane -> image homography and the arm's sizes
    /// on the plane.
    pub(crate) projection: Option<Projection>,
    /// With a tilt: calibration marks on the plane (m) and their images
    /// (px), the corners and edge midpoints of the motion's envelope grown
    /// by two disk diameters.
    pub(crate) plane_marks: Option<PlaneMarks>,
    /// The disk radius at the square camera's scale (the tilted camera's
    /// ellipses differ across the image).
    pub disk_radius_px: f64,
    /// The simulated response at the frame rate: sample k is frame k.
    pub(crate) response: Response,
    /// Target centres in pixels per frame (base pivot, joints, tip).
    pub targets_px: Vec<Vec<[f64; 2]>>,
    /// Frame numbers the "capture card" dropped (never frame 0).
    pub(crate) dropped: Vec<u64>,
    pub(crate) distractors: Vec<Distractor>,
    /// Occlusion events (a hand over a target for a few frames).
    pub(crate) occluders: Vec<Occluder>,
    pub(crate) gradient_angle_rad: f64,
    /// With motion blur: target centres at `MOTION_SUBSTEPS` sub-steps per
    /// frame interval (sample k * MOTION_SUBSTEPS is frame k).
    pub(crate) substep_targets_px: Option<Vec<Vec<[f64; 2]>>>,
    /// Half-width of the exposure in sub-steps (exposure = 2 n + 1 samples).
    pub(crate) exposure_half_substeps: usize,
    /// Interlaced fields at -+ MOTION_SUBSTEPS / 4 sub-steps.
    pub(crate) interlace: bool,
    /// Number of (frame, target) pairs whose disk is not wholly inside the image.
    pub targets_outside_frame: usize,
    /// Static lab clutter (cables, a stopwatch), away from the arm.
    pub clutter: Vec<Clutter>,
    /// Text burned into every frame after the camera.
    pub overlay: Option<Overlay>,
}

impl Scenario {
    /// The occluders in front of the arm at frame `k`.
    pub(crate) fn occluders_at(&self, k: usize) -> Vec<Occluder> {
        self.occluders
            .iter()
            .filter(|o| o.active_at(k as u64))
            .cloned()
            .collect()
    }

    /// The poses the exposure of frame `k` sees (one without motion blur).
    pub fn exposure_poses(&self, k: usize) -> Vec<&[[f64; 2]]> {
        self.exposure_poses_at(k, 0)
    }

    /// The poses seen by an exposure centred `offset` sub-steps
    /// (1 / (fps MOTION_SUBSTEPS) s each) after the time of frame `k`.
    pub fn exposure_poses_at(&self, k: usize, offset: i64) -> Vec<&[[f64; 2]]> {
        match &self.substep_targets_px {
            Some(sub) if !sub.is_empty() => {
                let n = self.exposure_half_substeps as i64;
                let centre = (k * MOTION_SUBSTEPS) as i64 + offset;
                let last = sub.len() as i64 - 1;
                (-n..=n)
                    .map(|j| {
                        // before t = 0 the arm is held at q(0); past the end it
                        // is clamped to the last sample
                        let i = (centre + j).clamp(0, last) as usize;
                        sub[i].as_slice()
                    })
                    .collect()
            }
            _ => self
                .targets_px
                .get(k)
                .map(|p| vec![p.as_slice()])
                .unwrap_or_default(),
        }
    }
}

/// The simulation `spec` asks for, at `rate_hz`.
pub(crate) fn simulation_for(spec: &SynthSpec, rate_hz: f64) -> Simulation {
    Simulation {
        rate_hz,
        ..spec.motion.clone()
    }
}

fn world_points(arm: &Arm, posture: &[f64], resp: &Response) -> Vec<Vec<[f64; 2]>> {
    resp.q_rad
        .iter()
        .map(|q| {
            let p: Vec<f64> = posture.iter().zip(q).map(|(a, b)| a + b).collect();
            joint_positions(arm, &p)
        })
        .collect()
}

/// Build the camera: the spec's or the rig's scale (or one that makes the motion envelope
/// fill [`DEFAULT_FILL`] of the frame), the rig's rotation, and the rig's
/// origin (or one that centres the envelope).
fn camera_for(
    rig: &Rig,
    spec: &SynthSpec,
    world: &[Vec<[f64; 2]>],
    diameter_m: f64,
) -> Result<CameraModel> {
    let cam = rig.camera.clone().unwrap_or_default();
    let rotation_rad = cam.rotation_deg.to_radians();
    let w = spec.width_px as f64;
    let h = spec.height_px as f64;
    let bbox = |c: &CameraModel| -> [f64; 4] {
        let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
        for pose in world {
            for p in pose {
                let q = c.world_to_image(*p);
                b[0] = b[0].min(q[0]);
                b[1] = b[1].max(q[0]);
                b[2] = b[2].min(q[1]);
                b[3] = b[3].max(q[1]);
            }
        }
        b
    };
    let scale_px_per_m = match spec.scale_px_per_m.or(cam.scale_px_per_m()) {
        Some(s) => s,
        None => {
            let unit = CameraModel {
                scale_px_per_m: 1.0,
                rotation_rad,
                origin_px: [0.0, 0.0],
            };
            let b = bbox(&unit);
            let bw = b[1] - b[0] + diameter_m;
            let bh = b[3] - b[2] + diameter_m;
            DEFAULT_FILL * (w / bw).min(h / bh)
        }
    };
    if !(scale_px_per_m.is_finite() && scale_px_per_m > 0.0) {
        return Err(SynthError::ImageScale { scale_px_per_m }.into());
    }
    let origin_px = match cam.origin_px {
        Some(o) => o,
        None => {
            let c0 = CameraModel {
                scale_px_per_m,
                rotation_rad,
                origin_px: [0.0, 0.0],
            };
            let b = bbox(&c0);
            [
                0.5 * (w - 1.0) - 0.5 * (b[0] + b[1]),
                0.5 * (h - 1.0) - 0.5 * (b[2] + b[3]),
            ]
        }
    };
    Ok(CameraModel {
        scale_px_per_m,
        rotation_rad,
        origin_px,
    })
}

fn to_pixels(
    project: &dyn Fn([f64; 2]) -> [f64; 2],
    world: &[Vec<[f64; 2]>],
) -> Vec<Vec<[f64; 2]>> {
    world
        .iter()
        .map(|pose| pose.iter().map(|p| project(*p)).collect())
        .collect()
}

/// Rotate `v` about the unit axis `k` by `angle` (Rodrigues).
fn rotate(v: [f64; 3], k: [f64; 3], angle: f64) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    let kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
    let x = [
        k[1] * v[2] - k[2] * v[1],
        k[2] * v[0] - k[0] * v[2],
        k[0] * v[1] - k[1] * v[0],
    ];
    [
        v[0] * c + x[0] * s + k[0] * kv * (1.0 - c),
        v[1] * c + x[1] * s + k[1] * kv * (1.0 - c),
        v[2] * c + x[2] * s + k[2] * kv * (1.0 - c),
    ]
}

/// The plane -> image homography of the pinhole camera `tilt` turns from
/// the square camera `cam` (see [`Tilt`]): principal point at the image
/// centre, f = scale x distance, square pixels, no distortion. At zero
/// tilt it is `cam`'s similarity.
pub(crate) fn tilted_homography(
    cam: &CameraModel,
    width_px: u32,
    height_px: u32,
    tilt: &Tilt,
) -> Result<Homography> {
    let c = [
        0.5 * (width_px as f64 - 1.0),
        0.5 * (height_px as f64 - 1.0),
    ];
    let aim = cam.image_to_world(c);
    let (sp, cp) = cam.rotation_rad.sin_cos();
    // the square camera's axes in the world (z up, towards the camera):
    // image x, image y (down), optical axis (down onto the plane)
    let xc = [cp, -sp, 0.0];
    let yc = [-sp, -cp, 0.0];
    let zc = [0.0, 0.0, -1.0];
    let (sa, ca) = tilt.axis_deg.to_radians().sin_cos();
    let k = [ca * xc[0] + sa * yc[0], ca * xc[1] + sa * yc[1], 0.0];
    let t = tilt.tilt_deg.to_radians();
    let r = [rotate(xc, k, t), rotate(yc, k, t), rotate(zc, k, t)];
    let d = tilt.distance_m;
    let centre = [aim[0] - d * r[2][0], aim[1] - d * r[2][1], -d * r[2][2]];
    let tr: Vec<f64> = r
        .iter()
        .map(|row| -(row[0] * centre[0] + row[1] * centre[1] + row[2] * centre[2]))
        .collect();
    let f = cam.scale_px_per_m * d;
    let mut h = [[0.0; 3]; 3];
    for j in 0..2 {
        h[0][j] = f * r[0][j] + c[0] * r[2][j];
        h[1][j] = f * r[1][j] + c[1] * r[2][j];
        h[2][j] = r[2][j];
    }
    h[0][2] = f * tr[0] + c[0] * tr[2];
    h[1][2] = f * tr[1] + c[1] * tr[2];
    h[2][2] = tr[2];
    Homography::new(h).ok_or_else(|| SynthError::TiltUnseen.into())
}

/// Calibration marks for a tilted twin: the corners and edge midpoints of
/// the world box around `world` grown by `margin_m`, and their images.
fn plane_marks(h: &Homography, world: &[Vec<[f64; 2]>], margin_m: f64) -> PlaneMarks {
    let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
    for p in world.iter().flatten() {
        b = [
            b[0].min(p[0]),
            b[1].max(p[0]),
            b[2].min(p[1]),
            b[3].max(p[1]),
        ];
    }
    let (x0, x1, y0, y1) = (
        b[0] - margin_m,
        b[1] + margin_m,
        b[2] - margin_m,
        b[3] + margin_m,
    );
    let (xm, ym) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let m = vec![
        [x0, y0],
        [xm, y0],
        [x1, y0],
        [x1, ym],
        [x1, y1],
        [xm, y1],
        [x0, y1],
        [x0, ym],
    ];
    let points_px = m.iter().map(|w| h.world_to_image(*w)).collect();
    PlaneMarks {
        points_m: m,
        points_px,
    }
}

/// Place `n` distractors (blob, smudge, speck, blob, ...) where none comes
/// within `clearance_px` (plus its own extent) of the arm, links included, at
/// any frame.
fn place_distractors(
    n: usize,
    rng: &mut ChaCha8Rng,
    spec: &SynthSpec,
    targets_px: &[Vec<[f64; 2]>],
    r_disk: f64,
) -> Result<Vec<Distractor>> {
    let w = spec.width_px as f64;
    let h = spec.height_px as f64;
    let clearance = r_disk + 3.0 * spec.blur_px + 4.0;
    let disk_grey = spec.palette.disk_grey;
    // thin the envelope: every segment of every frame is too many for
    // thousands of tries on long recordings, and consecutive frames overlap
    let segments = arm_segments(targets_px);
    let mut out: Vec<Distractor> = Vec::with_capacity(n);
    for i in 0..n {
        let kind = match i % 3 {
            0 => DistractorKind::Blob,
            1 => DistractorKind::Smudge,
            _ => DistractorKind::Speck,
        };
        let (a, b, grey) = match kind {
            DistractorKind::Blob => (
                r_disk * rng.gen_range(2.2..3.0),
                r_disk * rng.gen_range(1.3..1.9),
                disk_grey + 5.0,
            ),
            DistractorKind::Smudge => (
                r_disk * rng.gen_range(2.0..3.2),
                r_disk * rng.gen_range(1.3..2.0),
                rng.gen_range(12.0..25.0),
            ),
            DistractorKind::Speck => {
                let s = (r_disk * rng.gen_range(0.12..0.22)).max(1.0);
                (s, s * rng.gen_range(0.7..1.0), disk_grey + 10.0)
            }
        };
        let angle_rad = rng.gen_range(0.0..std::f64::consts::PI);
        let mut placed = None;
        for _ in 0..4000 {
            let proto = Distractor {
                kind,
                x_px: 0.0,
                y_px: 0.0,
                semi_major_px: a,
                semi_minor_px: b,
                angle_rad,
                grey,
            };
            let ext = proto.extent_px();
            if 2.0 * ext + 4.0 >= w.min(h) {
                break;
            }
            let x = rng.gen_range(ext + 2.0..w - ext - 2.0);
            let y = rng.gen_range(ext + 2.0..h - ext - 2.0);
            let far_from_arm = segments
                .iter()
                .all(|(p, q)| segment_distance([x, y], *p, *q) > ext + clearance);
            let far_from_others = out
                .iter()
                .all(|o| (o.x_px - x).hypot(o.y_px - y) > o.extent_px() + ext + 2.0);
            if far_from_arm && far_from_others {
                placed = Some(Distractor {
                    x_px: x,
                    y_px: y,
                    ..proto
                });
                break;
            }
        }
        match placed {
            Some(d) => out.push(d),
            None => {
                return Err(SynthError::NoRoomForDistractor {
                    index: i + 1,
                    kind,
                    width_px: spec.width_px,
                    height_px: spec.height_px,
                }
                .into())
            }
        }
    }
    Ok(out)
}

/// The arm's envelope as segments: every link of every frame, or of every
/// `len / 2000`-th frame (and the last) in long recordings.
fn arm_segments(targets_px: &[Vec<[f64; 2]>]) -> Vec<([f64; 2], [f64; 2])> {
    let step = (targets_px.len() / 2000).max(1);
    targets_px
        .iter()
        .step_by(step)
        .chain(targets_px.last())
        .flat_map(|pose| {
            let mut s: Vec<([f64; 2], [f64; 2])> = pose.windows(2).map(|w| (w[0], w[1])).collect();
            if pose.len() == 1 {
                s.push((pose[0], pose[0]));
            }
            s
        })
        .collect()
}

/// Place `n` clutter objects (cable, cable, stopwatch, ...) where none
/// comes within `clearance` of the arm at any frame, of a distractor, of
/// the overlay's text or of another object.
fn place_clutter(
    n: usize,
    rng: &mut ChaCha8Rng,
    spec: &SynthSpec,
    targets_px: &[Vec<[f64; 2]>],
    r_disk: f64,
    avoid: &[([f64; 2], f64)],
) -> Result<Vec<Clutter>> {
    let (w, h) = (spec.width_px as f64, spec.height_px as f64);
    let clearance = r_disk + 3.0 * spec.blur_px + 4.0;
    let segments = arm_segments(targets_px);
    // cables stand out from the table: dark on a light one, light on a dark one
    let cable_grey = if spec.palette.background_grey > 127.0 {
        25.0
    } else {
        170.0
    };
    let mut out: Vec<Clutter> = Vec::with_capacity(n);
    for i in 0..n {
        let mut placed = None;
        for _ in 0..4000 {
            let c = if i % 3 == 2 {
                let r = r_disk * rng.gen_range(1.8..2.6);
                Clutter::Stopwatch {
                    x_px: rng.gen_range(0.0..w),
                    y_px: rng.gen_range(0.0..h),
                    radius_px: r,
                    hand_angles_rad: [
                        rng.gen_range(0.0..std::f64::consts::TAU),
                        rng.gen_range(0.0..std::f64::consts::TAU),
                    ],
                }
            } else {
                let len = r_disk * rng.gen_range(6.0..16.0);
                let a = rng.gen_range(0.0..std::f64::consts::TAU);
                let p0 = [rng.gen_range(0.0..w), rng.gen_range(0.0..h)];
                let p2 = [p0[0] + len * a.cos(), p0[1] + len * a.sin()];
                let bend = rng.gen_range(-0.4..0.4) * len;
                let p1 = [
                    0.5 * (p0[0] + p2[0]) - bend * a.sin(),
                    0.5 * (p0[1] + p2[1]) + bend * a.cos(),
                ];
                Clutter::Cable {
                    points_px: [p0, p1, p2],
                    width_px: (0.3 * r_disk).max(2.0) * rng.gen_range(0.8..1.3),
                    grey: cable_grey,
                }
            };
            let (centre, r) = c.bounds_px();
            let inside = centre[0] - r > 1.0
                && centre[1] - r > 1.0
                && centre[0] + r < w - 2.0
                && centre[1] + r < h - 2.0;
            if !inside {
                continue;
            }
            let pts = c.clearance_points();
            let clear = pts.iter().all(|(q, e)| {
                segments
                    .iter()
                    .all(|(a, b)| segment_distance(*q, *a, *b) > e + clearance)
                    && avoid
                        .iter()
                        .all(|(p, pr)| (p[0] - q[0]).hypot(p[1] - q[1]) > pr + e + 2.0)
            });
            let apart = out.iter().all(|o| {
                let (oc, or) = o.bounds_px();
                (oc[0] - centre[0]).hypot(oc[1] - centre[1]) > or + r + 2.0
            });
            if clear && apart {
                placed = Some(c);
                break;
            }
        }
        match placed {
            Some(c) => out.push(c),
            None => {
                return Err(SynthError::NoRoomForClutter {
                    index: i + 1,
                    width_px: spec.width_px,
                    height_px: spec.height_px,
                }
                .into())
            }
        }
    }
    Ok(out)
}

/// Place `n` occlusion events: each hides one target (chosen at random) for
/// 4 to 12 frames, never frame 0, never overlapping another event in time.
fn place_occluders(
    n: usize,
    rng: &mut ChaCha8Rng,
    targets_px: &[Vec<[f64; 2]>],
    r_disk: f64,
    grey: f32,
) -> Result<Vec<Occluder>> {
    let frames = targets_px.len();
    let count = targets_px.first().map_or(0, |p| p.len());
    let mut out: Vec<Occluder> = Vec::with_capacity(n);
    if n == 0 {
        return Ok(out);
    }
    if count == 0 || frames < 8 {
        return Err(SynthError::OcclusionsTooShort { frames }.into());
    }
    for i in 0..n {
        let mut placed = None;
        for _ in 0..200 {
            let len = rng.gen_range(4..=12usize).min(frames - 2);
            let first = rng.gen_range(1..frames - len);
            let last = first + len - 1;
            // one event at a time, with a frame of daylight between events
            if out
                .iter()
                .any(|o| first as u64 <= o.last_frame + 1 && o.first_frame <= last as u64 + 1)
            {
                continue;
            }
            let target = rng.gen_range(0..count);
            let window = &targets_px[first..=last];
            let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for pose in window {
                let p = pose[target];
                xmin = xmin.min(p[0]);
                xmax = xmax.max(p[0]);
                ymin = ymin.min(p[1]);
                ymax = ymax.max(p[1]);
            }
            let c = [0.5 * (xmin + xmax), 0.5 * (ymin + ymax)];
            let reach = window
                .iter()
                .map(|pose| (pose[target][0] - c[0]).hypot(pose[target][1] - c[1]))
                .fold(0.0, f64::max);
            let radius_px = 1.6 * r_disk + reach + 3.0;
            let hides_targets = (0..count)
                .filter(|&j| {
                    window.iter().all(|pose| {
                        (pose[j][0] - c[0]).hypot(pose[j][1] - c[1]) + r_disk + 1.0 <= radius_px
                    })
                })
                .collect();
            placed = Some(Occluder {
                x_px: c[0],
                y_px: c[1],
                radius_px,
                grey,
                first_frame: first as u64,
                last_frame: last as u64,
                target,
                hides_targets,
            });
            break;
        }
        match placed {
            Some(o) => out.push(o),
            None => {
                return Err(SynthError::NoRoomForOcclusion {
                    index: i + 1,
                    frames,
                }
                .into())
            }
        }
    }
    out.sort_by_key(|o| o.first_frame);
    Ok(out)
}

/// The tilted camera of `spec` and the arm's sizes on the plane; an error
/// when some target would be at or behind the camera's horizon.
fn projection_for(
    camera: &CameraModel,
    spec: &SynthSpec,
    tilt: &Tilt,
    world: &[Vec<[f64; 2]>],
    disk_radius_px: f64,
) -> Result<Projection> {
    let homography = tilted_homography(camera, spec.width_px, spec.height_px, tilt)?;
    let disk_radius_m = disk_radius_px / camera.scale_px_per_m;
    for w in world.iter().flatten() {
        if crate::camera::homography::circle_image(&homography, *w, disk_radius_m).is_none()
            || homography.depth(*w) <= 0.0
        {
            return Err(SynthError::TiltHorizon {
                tilt_deg: tilt.tilt_deg,
                distance_m: tilt.distance_m,
                x_m: w[0],
                y_m: w[1],
            }
            .into());
        }
    }
    Ok(Projection {
        homography,
        disk_radius_m,
        link_half_width_m: 0.5 * spec.palette.link_width_frac * 2.0 * disk_radius_m,
    })
}

/// An error unless the spec gives one posture, initial angle and initial
/// velocity per joint of the rig's arm (`joints` of them).
fn check_joint_values(spec: &SynthSpec, joints: usize) -> Result<()> {
    for (name, v) in [
        ("posture", &spec.motion.posture_rad),
        ("initial angles", &spec.motion.initial_rad),
        ("initial velocities", &spec.motion.initial_rad_s),
    ] {
        if v.len() != joints {
            return Err(SynthError::JointValues {
                what: name,
                given: v.len(),
                joints,
            }
            .into());
        }
    }
    Ok(())
}

/// The frames dropped from a recording of `frames` frames: each frame
/// after the first with probability `spec.drop_fraction`, from the spec's
/// seed (frame 0 is never dropped).
fn dropped_frames(spec: &SynthSpec, frames: usize) -> Vec<u64> {
    let mut drops = ChaCha8Rng::seed_from_u64(stream_seed(spec.seed, Stream::Drops, 0));
    (1..frames as u64)
        .filter(|_| spec.drop_fraction > 0.0 && drops.gen::<f64>() < spec.drop_fraction)
        .collect()
}

/// The spec's clutter, placed clear of the targets' paths, of the
/// distractors and of the overlay's text.
fn clutter_clear_of(
    spec: &SynthSpec,
    distractors: &[Distractor],
    overlay: Option<&Overlay>,
    targets_px: &[Vec<[f64; 2]>],
    disk_radius_px: f64,
) -> Result<Vec<Clutter>> {
    let mut avoid: Vec<([f64; 2], f64)> = distractors
        .iter()
        .map(|d| ([d.x_px, d.y_px], d.extent_px()))
        .collect();
    for r in overlay.iter().flat_map(|o| o.regions_px()) {
        let c = [0.5 * (r[0] + r[2]) as f64, 0.5 * (r[1] + r[3]) as f64];
        avoid.push((c, 0.5 * ((r[2] - r[0]) as f64).hypot((r[3] - r[1]) as f64)));
    }
    let mut clutter_rng = ChaCha8Rng::seed_from_u64(stream_seed(spec.seed, Stream::Clutter, 0));
    place_clutter(
        spec.clutter,
        &mut clutter_rng,
        spec,
        targets_px,
        disk_radius_px,
        &avoid,
    )
}

/// How many target positions (over all frames) put part of their disk
/// outside the frame.
fn count_outside_frame(
    spec: &SynthSpec,
    targets_px: &[Vec<[f64; 2]>],
    disk_radius_px: f64,
) -> usize {
    let (w, h) = (spec.width_px as f64, spec.height_px as f64);
    targets_px
        .iter()
        .flatten()
        .filter(|p| {
            p[0] - disk_radius_px < -0.5
                || p[1] - disk_radius_px < -0.5
                || p[0] + disk_radius_px > w - 0.5
                || p[1] + disk_radius_px > h - 0.5
        })
        .count()
}

/// The targets' image positions at [`MOTION_SUBSTEPS`] per frame (for
/// motion blur and interlacing): the arm simulated again at that rate.
fn substep_targets(
    arm: &crate::model::Arm,
    spec: &SynthSpec,
    project: &impl Fn([f64; 2]) -> [f64; 2],
) -> Result<Vec<Vec<[f64; 2]>>> {
    let sub = simulate(
        arm,
        &simulation_for(spec, spec.fps * MOTION_SUBSTEPS as f64),
    )?;
    Ok(to_pixels(
        project,
        &world_points(arm, &spec.motion.posture_rad, &sub),
    ))
}

/// The spec's occluders: hands passing over the targets, lighter than
/// the targets and the links, darker than the table.
fn hands(
    spec: &SynthSpec,
    targets_px: &[Vec<[f64; 2]>],
    disk_radius_px: f64,
) -> Result<Vec<Occluder>> {
    let mut occ = ChaCha8Rng::seed_from_u64(stream_seed(spec.seed, Stream::Occlusions, 0));
    let hand_grey = 0.5 * (spec.palette.link_grey + spec.palette.background_grey);
    place_occluders(
        spec.occlusions,
        &mut occ,
        targets_px,
        disk_radius_px,
        hand_grey,
    )
}

/// Decide everything about the recording that `spec` describes.
pub fn build(rig: &Rig, spec: &SynthSpec) -> Result<Scenario> {
    spec.validate()?;
    let arm = rig.arm()?;
    check_joint_values(spec, arm.dof())?;
    let response = simulate(arm, &simulation_for(spec, spec.fps))?;
    let world = world_points(arm, &spec.motion.posture_rad, &response);
    let targets = rig.targets_or_default();
    let camera = camera_for(rig, spec, &world, targets.diameter_m)?;
    let disk_radius_px = 0.5
        * targets
            .diameter_px
            .unwrap_or(targets.diameter_m * camera.scale_px_per_m);
    let projection = match &spec.tilt {
        Some(t) => Some(projection_for(&camera, spec, t, &world, disk_radius_px)?),
        None => None,
    };
    let project = |w: [f64; 2]| match &projection {
        Some(p) => p.homography.world_to_image(w),
        None => camera.world_to_image(w),
    };
    let targets_px = to_pixels(&project, &world);
    let plane_marks = projection
        .as_ref()
        .map(|p| plane_marks(&p.homography, &world, 4.0 * p.disk_radius_m));

    let exposure_half_substeps = (spec.motion_blur * MOTION_SUBSTEPS as f64 / 2.0).round() as usize;
    let substep_targets_px = if exposure_half_substeps > 0 || spec.interlace {
        Some(substep_targets(arm, spec, &project)?)
    } else {
        None
    };

    let dropped = dropped_frames(spec, targets_px.len());

    let mut scene = ChaCha8Rng::seed_from_u64(stream_seed(spec.seed, Stream::Scene, 0));
    let gradient_angle_rad = scene.gen_range(0.0..std::f64::consts::TAU);
    let distractors = place_distractors(
        spec.distractors,
        &mut scene,
        spec,
        &targets_px,
        disk_radius_px,
    )?;

    let overlay = spec
        .overlay
        .then(|| Overlay::for_frame_size(spec.width_px, spec.height_px));
    let clutter = clutter_clear_of(
        spec,
        &distractors,
        overlay.as_ref(),
        &targets_px,
        disk_radius_px,
    )?;

    let occluders = hands(spec, &targets_px, disk_radius_px)?;

    let targets_outside_frame = count_outside_frame(spec, &targets_px, disk_radius_px);

    Ok(Scenario {
        camera,
        projection,
        plane_marks,
        disk_radius_px,
        response,
        targets_px,
        dropped,
        distractors,
        occluders,
        gradient_angle_rad,
        substep_targets_px,
        exposure_half_substeps,
        interlace: spec.interlace,
        targets_outside_frame,
        clutter,
        overlay,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_seeds_differ() {
        let a = stream_seed(7, Stream::Noise, 0);
        let b = stream_seed(7, Stream::Noise, 1);
        let c = stream_seed(8, Stream::Noise, 0);
        let d = stream_seed(7, Stream::Drops, 0);
        assert!(a != b && a != c && a != d && b != c);
    }

    #[test]
    fn distance_to_a_segment() {
        assert!((segment_distance([0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!((segment_distance([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]) - 5.0).abs() < 1e-12);
        assert!((segment_distance([2.0, 0.0], [-1.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_tilted_camera_turns_from_the_square_one() {
        let cam = CameraModel {
            scale_px_per_m: 1000.0,
            rotation_rad: 0.4,
            origin_px: [200.0, 300.0],
        };
        let flat = tilted_homography(&cam, 640, 480, &Tilt::new(0.0)).unwrap();
        for w in [[0.0, 0.0], [0.2, -0.1], [-0.15, 0.3]] {
            let (a, b) = (cam.world_to_image(w), flat.world_to_image(w));
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9, "{a:?} {b:?}");
        }
        let t = tilted_homography(&cam, 640, 480, &Tilt::new(25.0)).unwrap();
        // the aim point stays at the image centre
        let aim = cam.image_to_world([319.5, 239.5]);
        let c = t.world_to_image(aim);
        assert!((c[0] - 319.5).abs() < 1e-9 && (c[1] - 239.5).abs() < 1e-9);
        // the top of the image is the far side: smaller scale there
        let top = t.image_to_world([319.5, 40.0]);
        let bottom = t.image_to_world([319.5, 440.0]);
        assert!(t.scale_px_per_m(top) < t.scale_px_per_m(bottom));
        // across the tilt axis, at the aim point, lengths shrink by cos(tilt)
        let j = t.jacobian(aim);
        let along_y = [-(0.4f64).sin(), -(0.4f64).cos()];
        let dy = [
            j[0][0] * along_y[0] + j[0][1] * along_y[1],
            j[1][0] * along_y[0] + j[1][1] * along_y[1],
        ];
        assert!((dy[0].hypot(dy[1]) - 1000.0 * 25f64.to_radians().cos()).abs() < 1e-6);
    }
}
