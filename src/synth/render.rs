//! Rendering one frame of the digital twin.
//!
//! The image model, in the order light goes through it:
//!
//! 1. **Reflectance** of the scene (0-255 grey levels under uniform light):
//!    the lit background, static distractors and clutter (cables, a
//!    stopwatch), the links as bars from target centre to target centre
//!    (with round ends when they are wider than the disks: a rim of the
//!    link's grey around each disk), and the target disks on top.
//!    Disks are anti-aliased *exactly*: each pixel gets the area of the disk
//!    inside its square (analytic, [`disk_coverage`]), so the grey-level
//!    centroid of an isolated disk is its true centre.
//! 2. **Illumination**: an optional linear gradient multiplies the
//!    reflectance (`1 +- gradient / 2` from one side of the frame to the
//!    other), and optional vignetting (`1 - v r^2 / r_corner^2`, r from the
//!    frame's centre: the corners get `1 - v` of the light).
//! 3. **Optics**: a separable Gaussian blur (`blur_px` = sigma, clamp-to-edge).
//! 4. **Sensor**: additive Gaussian noise (`noise_grey` = sigma in grey levels),
//!    then rounding to 8 bits with clipping to 0-255.
//!
//! Pixel centres are at integer coordinates, pixel (i, j) covers
//! [i - 0.5, i + 0.5) x [j - 0.5, j + 0.5), y points down (see the crate
//! docs and [`crate::camera`]).
//!
//! Only the arm moves, so the blurred static scene is computed once; each frame
//! re-renders and re-blurs only the rectangle around the arm (blur is linear
//! and local, so this is exactly the full-frame result), then adds noise.

use image::GrayImage;
use serde::Serialize;

/// A camera not square to the plane of motion: the plane -> image
/// homography and the arm's sizes on the plane. With it the disks are
/// drawn as the exact ellipses the circles project to (area coverage of
/// each pixel, analytic: [`ellipse_coverage`]) and the link bars as the
/// quadrilaterals the plane's rectangles project to; the poses stay the
/// images of the target centres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub(crate) struct Projection {
    pub(crate) homography: crate::camera::Homography,
    /// Disk radius on the plane, m.
    pub(crate) disk_radius_m: f64,
    /// Half the width of a link bar on the plane, m.
    pub(crate) link_half_width_m: f64,
}

/// Grey levels (reflectance under uniform light, 0-255) of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Palette {
    /// The lit table top.
    pub background_grey: f32,
    /// The links (aluminium bars, lighter than the targets).
    pub link_grey: f32,
    /// The black target disks.
    pub disk_grey: f32,
    /// Width of a link bar as a fraction of the target diameter.
    pub link_width_frac: f64,
    /// Where two links wider than their disks overlap at a joint: a dark
    /// seam of this width (px, the table's grey) from the joint's disk
    /// across its rim to the table, along the outer bisector of the joint
    /// (issue 24: it joins the disk to the table). 0 = none.
    #[serde(skip_serializing_if = "is_zero_f64")]
    pub seam_px: f64,
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

impl Default for Palette {
    fn default() -> Self {
        Palette {
            background_grey: 200.0,
            link_grey: 150.0,
            disk_grey: 30.0,
            link_width_frac: 0.45,
            seam_px: 0.0,
        }
    }
}

/// The kind of a distractor (something dark that is not a target).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DistractorKind {
    /// A large dark ellipse, as dark as a target but several times its area.
    Blob,
    /// A faint, soft-edged darkening (a stain on the table, a shadow).
    Smudge,
    /// A small dark speck, a fraction of a target's area.
    Speck,
}

/// A smudge reaches this many semi-axes from its centre (and no further).
const SMUDGE_EXTENT: f64 = 1.6;

/// A static distractor, placed away from every target at every frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Distractor {
    pub(crate) kind: DistractorKind,
    pub x_px: f64,
    pub y_px: f64,
    /// Semi-axes of the ellipse.
    pub(crate) semi_major_px: f64,
    pub(crate) semi_minor_px: f64,
    pub(crate) angle_rad: f64,
    /// Grey level at the centre (Blob, Speck) or darkening depth (Smudge).
    pub(crate) grey: f32,
}

impl Distractor {
    /// Radius of a circle that holds the whole distractor, its soft edge included.
    pub fn extent_px(&self) -> f64 {
        match self.kind {
            DistractorKind::Smudge => SMUDGE_EXTENT * self.semi_major_px,
            _ => self.semi_major_px + 1.0,
        }
    }
}

/// Something opaque between the camera and the arm for a few frames (a hand,
/// a tool): a disk of grey `grey`, lighter than the targets, drawn over the
/// arm, so that the targets under it are hidden.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Occluder {
    pub(crate) x_px: f64,
    pub(crate) y_px: f64,
    pub(crate) radius_px: f64,
    pub(crate) grey: f32,
    /// First and last frame (inclusive) it is there.
    pub first_frame: u64,
    pub last_frame: u64,
    /// The target it was placed over.
    pub target: usize,
    /// Every target whose disk it covers wholly at every frame of its window.
    pub hides_targets: Vec<usize>,
}

impl Occluder {
    pub fn active_at(&self, frame: u64) -> bool {
        (self.first_frame..=self.last_frame).contains(&frame)
    }
}

/// Everything about the image that does not change from frame to frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RenderParams {
    pub width_px: u32,
    pub height_px: u32,
    pub disk_radius_px: f64,
    pub palette: Palette,
    /// Draw link bars between consecutive targets.
    pub draw_links: bool,
    /// Total fractional change of the illumination across the frame (0 = uniform).
    pub gradient: f64,
    /// Direction of increasing light, radians from the image x axis (y down).
    pub gradient_angle_rad: f64,
    /// Optics: Gaussian sigma in pixels (0 = sharp).
    pub blur_px: f64,
    /// Sensor noise sigma in grey levels (0 = none).
    pub noise_grey: f64,
    pub distractors: Vec<Distractor>,
    /// Fraction of the light lost in the frame's corners, falling off with
    /// the square of the distance from the centre (0 = none).
    pub vignetting: f64,
    /// Static objects that are not targets: cables, a stopwatch.
    pub clutter: Vec<Clutter>,
}

/// A static object in the scene that is not a target (lab clutter).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Clutter {
    /// A cable: a quadratic Bezier curve of constant width.
    Cable {
        /// Start, control and end point.
        points_px: [[f64; 2]; 3],
        width_px: f64,
        grey: f32,
    },
    /// A stopwatch seen from above: a light face in a dark bezel, two dark
    /// hands and a hub, a crown on top.
    Stopwatch {
        x_px: f64,
        y_px: f64,
        radius_px: f64,
        /// Directions of the long and the short hand, from the image x axis.
        hand_angles_rad: [f64; 2],
    },
}

/// Points along a cable's curve, one or more per pixel of its length.
fn bezier_points(p: &[[f64; 2]; 3]) -> Vec<[f64; 2]> {
    let len =
        (p[1][0] - p[0][0]).hypot(p[1][1] - p[0][1]) + (p[2][0] - p[1][0]).hypot(p[2][1] - p[1][1]);
    let n = (len.ceil() as usize).clamp(2, 100_000);
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let (a, b, c) = ((1.0 - t) * (1.0 - t), 2.0 * t * (1.0 - t), t * t);
            [
                a * p[0][0] + b * p[1][0] + c * p[2][0],
                a * p[0][1] + b * p[1][1] + c * p[2][1],
            ]
        })
        .collect()
}

impl Clutter {
    /// The centre and radius of a circle holding the whole object.
    pub fn bounds_px(&self) -> ([f64; 2], f64) {
        match self {
            Clutter::Cable {
                points_px,
                width_px,
                ..
            } => {
                let pts = bezier_points(points_px);
                let c = [
                    0.5 * (points_px[0][0] + points_px[2][0]),
                    0.5 * (points_px[0][1] + points_px[2][1]),
                ];
                let r = pts
                    .iter()
                    .map(|q| (q[0] - c[0]).hypot(q[1] - c[1]))
                    .fold(0.0, f64::max);
                (c, r + 0.5 * width_px + 1.0)
            }
            Clutter::Stopwatch {
                x_px,
                y_px,
                radius_px,
                ..
            } => ([*x_px, *y_px], 1.3 * radius_px + 1.0),
        }
    }

    /// Points along the object for clearance checks, with the distance
    /// they stand for (the object lies within that distance of them).
    pub fn clearance_points(&self) -> Vec<([f64; 2], f64)> {
        match self {
            Clutter::Cable {
                points_px,
                width_px,
                ..
            } => bezier_points(points_px)
                .into_iter()
                .map(|q| (q, 0.5 * width_px + 1.0))
                .collect(),
            _ => {
                let (c, r) = self.bounds_px();
                vec![(c, r)]
            }
        }
    }
}

fn paint_clutter(refl: &mut Vec<f32>, w: usize, h: usize, c: &Clutter) {
    let mut patch = Patch {
        rect: PaintRect {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        },
        data: std::mem::take(refl),
    };
    match c {
        Clutter::Cable {
            points_px,
            width_px,
            grey,
        } => {
            let pts = bezier_points(points_px);
            let half = 0.5 * width_px;
            let (centre, r) = c.bounds_px();
            let rect = rect_around(centre[0], centre[0], centre[1], centre[1], r + 1.0, w, h);
            for y in rect.y0..rect.y1 {
                for x in rect.x0..rect.x1 {
                    let d = pts
                        .windows(2)
                        .map(|s| segment_distance([x as f64, y as f64], s[0], s[1]))
                        .fold(f64::MAX, f64::min);
                    let cov = (0.5 - (d - half)).clamp(0.0, 1.0) as f32;
                    if cov > 0.0 {
                        let v = &mut patch.data[y * w + x];
                        *v += (grey - *v) * cov;
                    }
                }
            }
        }
        Clutter::Stopwatch {
            x_px,
            y_px,
            radius_px,
            hand_angles_rad,
        } => {
            let (cx, cy, r) = (*x_px, *y_px, *radius_px);
            paint_bar(
                &mut patch,
                [cx, cy - r],
                [cx, cy - 1.25 * r],
                0.12 * r,
                60.0,
            );
            paint_disk(&mut patch, [cx, cy], r, 35.0);
            paint_disk(&mut patch, [cx, cy], 0.86 * r, 225.0);
            for (a, len) in hand_angles_rad.iter().zip([0.78, 0.55]) {
                let tip = [cx + len * r * a.cos(), cy + len * r * a.sin()];
                paint_bar(&mut patch, [cx, cy], tip, 0.03 * r + 0.5, 30.0);
            }
            paint_disk(&mut patch, [cx, cy], 0.07 * r + 0.5, 30.0);
        }
    }
    *refl = patch.data;
}

/// Distance from `p` to the segment `a`-`b` (a point where they coincide).
pub(crate) fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = d[0] * d[0] + d[1] * d[1];
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * d[0]).hypot(p[1] - a[1] - t * d[1])
}

/// Area of the disk (centre `c`, radius `r`) inside the pixel square
/// centred on (`px`, `py`): exact, by integrating the chord lengths.
///
/// ```
/// use modecap::synth::render::disk_coverage;
/// assert!((disk_coverage(0.0, 0.0, [0.0, 0.0], 5.0) - 1.0).abs() < 1e-12);
/// assert!(disk_coverage(9.0, 0.0, [0.0, 0.0], 5.0) == 0.0);
/// // a huge disk whose edge passes through the pixel centre: half the pixel,
/// // less the sliver the curved edge cuts off, 1 / (24 r) to first order
/// let r = 1000.0;
/// let expect = 0.5 - 1.0 / (24.0 * r);
/// assert!((disk_coverage(r, 0.0, [0.0, 0.0], r) - expect).abs() < 1e-9);
/// ```
pub fn disk_coverage(px: f64, py: f64, c: [f64; 2], r: f64) -> f64 {
    let x0 = px - 0.5 - c[0];
    let x1 = px + 0.5 - c[0];
    let y0 = py - 0.5 - c[1];
    let y1 = py + 0.5 - c[1];
    if x1 <= -r || x0 >= r || y1 <= -r || y0 >= r {
        return 0.0;
    }
    // fully inside: the farthest corner is inside the circle
    let fx = x0.abs().max(x1.abs());
    let fy = y0.abs().max(y1.abs());
    if fx * fx + fy * fy <= r * r {
        return 1.0;
    }
    (below_integral(x0, x1, y1, r) - below_integral(x0, x1, y0, r)).clamp(0.0, 1.0)
}

/// int_0^x sqrt(r^2 - t^2) dt for |x| <= r.
fn half_chord_antiderivative(x: f64, r: f64) -> f64 {
    let x = x.clamp(-r, r);
    // (r - x)(r + x) and atan2 stay accurate near |x| = r, where
    // r^2 - x^2 and asin(x / r) lose digits
    let s = ((r - x) * (r + x)).max(0.0).sqrt();
    0.5 * (x * s + r * r * x.atan2(s))
}

/// Area of the disk (centred at 0, radius r) with a <= x <= b and y <= yl.
fn below_integral(a: f64, b: f64, yl: f64, r: f64) -> f64 {
    let a = a.max(-r);
    let b = b.min(r);
    if b <= a {
        return 0.0;
    }
    if yl >= r {
        // the whole chord: 2 h(x)
        return 2.0 * (half_chord_antiderivative(b, r) - half_chord_antiderivative(a, r));
    }
    if yl <= -r {
        return 0.0;
    }
    // h(x) = sqrt(r^2 - x^2); xs where h(xs) = |yl|
    let xs = (r * r - yl * yl).max(0.0).sqrt();
    let g = |x: f64| half_chord_antiderivative(x, r);
    // on |x| < xs the chord is cut by the line: length yl + h(x)
    let inner = |lo: f64, hi: f64| -> f64 {
        let lo = lo.max(-xs);
        let hi = hi.min(xs);
        if hi <= lo {
            0.0
        } else {
            yl * (hi - lo) + g(hi) - g(lo)
        }
    };
    let mut area = inner(a, b);
    if yl > 0.0 {
        // on |x| >= xs the whole chord lies below the line: 2 h(x)
        let outer = |lo: f64, hi: f64| -> f64 {
            if hi <= lo {
                0.0
            } else {
                2.0 * (g(hi) - g(lo))
            }
        };
        area += outer(a, b.min(-xs)) + outer(a.max(xs), b);
    }
    area
}

/// An axis-aligned pixel rectangle, half-open: [x0, x1) x [y0, y1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PaintRect {
    pub(crate) x0: usize,
    pub(crate) y0: usize,
    pub(crate) x1: usize,
    pub(crate) y1: usize,
}

impl PaintRect {
    fn width(&self) -> usize {
        self.x1 - self.x0
    }
    fn height(&self) -> usize {
        self.y1 - self.y0
    }
    fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }
}

/// The pixel rectangle holding [xmin, xmax] x [ymin, ymax] grown by `margin`,
/// clipped to the image.
fn rect_around(
    xmin: f64,
    xmax: f64,
    ymin: f64,
    ymax: f64,
    margin: f64,
    w: usize,
    h: usize,
) -> PaintRect {
    let clip = |v: f64, n: usize| -> usize {
        if v.is_nan() || v <= 0.0 {
            0
        } else if v >= n as f64 {
            n
        } else {
            v as usize
        }
    };
    PaintRect {
        x0: clip((xmin - margin).floor(), w),
        y0: clip((ymin - margin).floor(), h),
        x1: clip((xmax + margin).ceil() + 1.0, w),
        y1: clip((ymax + margin).ceil() + 1.0, h),
    }
}

/// A float image restricted to a rectangle of the full frame.
struct Patch {
    rect: PaintRect,
    data: Vec<f32>,
}

impl Patch {
    fn stride(&self) -> usize {
        self.rect.width()
    }
}

/// Gaussian kernel, radius ceil(4 sigma), normalised to sum 1.
fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let radius = (4.0 * sigma).ceil() as i64;
    let mut k: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    for v in &mut k {
        *v /= s;
    }
    k.into_iter().map(|v| v as f32).collect()
}

/// Blur `patch` in place with clamp-to-edge at the patch borders. Callers
/// make the patch extend a kernel radius beyond the pixels they keep, or to
/// the image border (where clamping is the image's own edge rule).
fn blur_patch(patch: &mut Patch, kernel: &[f32], scratch: &mut Vec<f32>) {
    if kernel.len() <= 1 || patch.rect.is_empty() {
        return;
    }
    let w = patch.rect.width();
    let h = patch.rect.height();
    let r = kernel.len() / 2;
    scratch.clear();
    scratch.resize(w * h, 0.0);
    // horizontal: data -> scratch
    for y in 0..h {
        let row = &patch.data[y * w..(y + 1) * w];
        let out = &mut scratch[y * w..(y + 1) * w];
        if w > 2 * r {
            // interior: one shifted, scaled row per tap (vectorises)
            let inner = &mut out[r..w - r];
            inner.fill(0.0);
            for (i, kv) in kernel.iter().enumerate() {
                for (o, sv) in inner.iter_mut().zip(&row[i..i + w - 2 * r]) {
                    *o += kv * sv;
                }
            }
        }
        for x in (0..r.min(w)).chain((w.saturating_sub(r)).max(r.min(w))..w) {
            let mut acc = 0.0f32;
            for (i, kv) in kernel.iter().enumerate() {
                let xi = (x + i).saturating_sub(r).min(w - 1);
                acc += kv * row[xi];
            }
            out[x] = acc;
        }
    }
    // vertical: scratch -> data
    for y in 0..h {
        let out = &mut patch.data[y * w..(y + 1) * w];
        out.fill(0.0);
        for (i, kv) in kernel.iter().enumerate() {
            let yi = (y + i).saturating_sub(r).min(h - 1);
            let src = &scratch[yi * w..(yi + 1) * w];
            for (o, s) in out.iter_mut().zip(src) {
                *o += kv * s;
            }
        }
    }
}

/// The static part of the scene and the per-frame renderer.
#[derive(Debug, Clone)]
pub struct Renderer {
    params: RenderParams,
    /// Reflectance of the static scene (background + distractors), full frame.
    static_reflectance: Vec<f32>,
    /// Illumination factor per pixel (1 without a gradient).
    illumination: Vec<f32>,
    /// Blurred radiance of the static scene.
    static_blurred: Vec<f32>,
    kernel: Vec<f32>,
    /// A tilted camera (None: square to the plane).
    projection: Option<Projection>,
}

/// One pose of the arm in the image: target centres, base pivot first.
pub(crate) type Pose = [[f64; 2]];

impl Renderer {
    /// Precompute the static scene.
    pub fn new(params: RenderParams) -> Renderer {
        let w = params.width_px as usize;
        let h = params.height_px as usize;
        let bg = params.palette.background_grey;
        let mut refl = vec![bg; w * h];
        for d in &params.distractors {
            paint_distractor(&mut refl, w, h, d);
        }
        for c in &params.clutter {
            paint_clutter(&mut refl, w, h, c);
        }
        let illumination = illumination_field(&params);
        let kernel = gaussian_kernel(params.blur_px);
        let mut full = Patch {
            rect: PaintRect {
                x0: 0,
                y0: 0,
                x1: w,
                y1: h,
            },
            data: refl.iter().zip(&illumination).map(|(r, l)| r * l).collect(),
        };
        let mut scratch = Vec::new();
        blur_patch(&mut full, &kernel, &mut scratch);
        Renderer {
            params,
            static_reflectance: refl,
            illumination,
            static_blurred: full.data,
            kernel,
            projection: None,
        }
    }

    /// The same scene seen by a camera not square to the plane.
    pub(crate) fn with_projection(mut self, projection: Projection) -> Renderer {
        self.projection = Some(projection);
        self
    }

    /// How far (px) a target's disk (or the round end of a link wider than
    /// it) reaches from its centre's image, at most, over `poses`.
    fn disk_reach_px(&self, poses: &[&Pose]) -> f64 {
        let Some(pr) = &self.projection else {
            let r = self.params.disk_radius_px;
            let link_half_w = self.params.palette.link_width_frac * r;
            return if self.params.draw_links {
                r.max(link_half_w)
            } else {
                r
            };
        };
        let mut reach = self.params.disk_radius_px;
        for pose in poses {
            for p in pose.iter() {
                let w = pr.homography.image_to_world(*p);
                if let Some((e, a)) =
                    crate::camera::homography::circle_image(&pr.homography, w, pr.disk_radius_m)
                {
                    let ext = (e[0] - p[0]).abs().max((e[1] - p[1]).abs())
                        + a[0][0].hypot(a[0][1]).max(a[1][0].hypot(a[1][1]));
                    reach = reach.max(ext);
                }
            }
        }
        reach
    }

    /// Render the noise-free radiance (float grey levels, before noise and
    /// quantisation) of a frame whose exposure saw the arm in `poses` (one
    /// pose: a sharp frame; several: motion blur, their average).
    pub fn radiance(&self, poses: &[&Pose]) -> Vec<f32> {
        self.radiance_with(poses, &[])
    }

    /// [`Renderer::radiance`] with occluders in front of the arm.
    pub(crate) fn radiance_with(&self, poses: &[&Pose], occluders: &[Occluder]) -> Vec<f32> {
        let w = self.params.width_px as usize;
        let h = self.params.height_px as usize;
        let mut out = self.static_blurred.clone();
        if poses.is_empty() || w == 0 || h == 0 {
            return out;
        }
        let r_disk = self.disk_reach_px(poses);
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for pose in poses {
            for p in pose.iter() {
                xmin = xmin.min(p[0]);
                xmax = xmax.max(p[0]);
                ymin = ymin.min(p[1]);
                ymax = ymax.max(p[1]);
            }
        }
        for o in occluders {
            // grow the box so that the occluder (radius + ramp) fits in it
            let g = (o.radius_px + 1.0 - r_disk).max(0.0);
            xmin = xmin.min(o.x_px - g);
            xmax = xmax.max(o.x_px + g);
            ymin = ymin.min(o.y_px - g);
            ymax = ymax.max(o.y_px + g);
        }
        if !(xmin.is_finite() && xmax.is_finite() && ymin.is_finite() && ymax.is_finite()) {
            return out;
        }
        let kr = (self.kernel.len() / 2) as f64;
        let keep = rect_around(xmin, xmax, ymin, ymax, r_disk + 2.0 + kr, w, h);
        if keep.is_empty() {
            return out;
        }
        let work = rect_around(xmin, xmax, ymin, ymax, r_disk + 2.0 + 2.0 * kr, w, h);
        let mut patch = Patch {
            rect: work,
            data: Vec::with_capacity(work.width() * work.height()),
        };
        for y in work.y0..work.y1 {
            patch
                .data
                .extend_from_slice(&self.static_reflectance[y * w + work.x0..y * w + work.x1]);
        }
        if poses.len() == 1 {
            self.paint_arm(&mut patch, poses[0]);
        } else {
            let base = patch.data.clone();
            let mut acc = vec![0.0f32; base.len()];
            for pose in poses {
                patch.data.copy_from_slice(&base);
                self.paint_arm(&mut patch, pose);
                for (a, v) in acc.iter_mut().zip(&patch.data) {
                    *a += v;
                }
            }
            let inv = 1.0 / poses.len() as f32;
            for (d, a) in patch.data.iter_mut().zip(&acc) {
                *d = a * inv;
            }
        }
        for o in occluders {
            paint_occluder(&mut patch, o);
        }
        let stride = patch.stride();
        for (yy, y) in (work.y0..work.y1).enumerate() {
            let row = &mut patch.data[yy * stride..(yy + 1) * stride];
            let ill = &self.illumination[y * w + work.x0..y * w + work.x1];
            for (v, l) in row.iter_mut().zip(ill) {
                *v *= l;
            }
        }
        let mut scratch = Vec::new();
        blur_patch(&mut patch, &self.kernel, &mut scratch);
        for y in keep.y0..keep.y1 {
            let src_row = (y - work.y0) * stride;
            let src = &patch.data[src_row + keep.x0 - work.x0..src_row + keep.x1 - work.x0];
            out[y * w + keep.x0..y * w + keep.x1].copy_from_slice(src);
        }
        out
    }

    /// Render a frame: radiance, then sensor noise from `noise_seed` and
    /// 8-bit quantisation.
    pub fn render(&self, poses: &[&Pose], noise_seed: u64) -> GrayImage {
        self.render_with(poses, &[], noise_seed)
    }

    /// [`Renderer::render`] with occluders in front of the arm.
    pub(crate) fn render_with(
        &self,
        poses: &[&Pose],
        occluders: &[Occluder],
        noise_seed: u64,
    ) -> GrayImage {
        let radiance = self.radiance_with(poses, occluders);
        quantise(
            &radiance,
            self.params.width_px,
            self.params.height_px,
            self.params.noise_grey,
            noise_seed,
        )
    }

    /// An interlaced frame: even rows (0, 2, ...) from the exposure of
    /// `even_poses`, odd rows from `odd_poses` (the two video fields), then
    /// noise and quantisation.
    pub(crate) fn render_interlaced(
        &self,
        even_poses: &[&Pose],
        odd_poses: &[&Pose],
        occluders: &[Occluder],
        noise_seed: u64,
    ) -> GrayImage {
        let w = self.params.width_px as usize;
        let mut radiance = self.radiance_with(even_poses, occluders);
        let odd = self.radiance_with(odd_poses, occluders);
        if w > 0 {
            for (dst, src) in radiance
                .chunks_exact_mut(w)
                .zip(odd.chunks_exact(w))
                .skip(1)
                .step_by(2)
            {
                dst.copy_from_slice(src);
            }
        }
        quantise(
            &radiance,
            self.params.width_px,
            self.params.height_px,
            self.params.noise_grey,
            noise_seed,
        )
    }

    fn paint_arm(&self, patch: &mut Patch, pose: &Pose) {
        if let Some(pr) = &self.projection {
            return self.paint_arm_projected(patch, pose, pr);
        }
        let pal = &self.params.palette;
        let r = self.params.disk_radius_px;
        if self.params.draw_links {
            let half_w = pal.link_width_frac * r;
            for seg in pose.windows(2) {
                paint_bar(patch, seg[0], seg[1], half_w, pal.link_grey);
            }
            // a link wider than its disks has round ends: a light rim of
            // the link's grey all around each disk (a narrower link's ends
            // lie under the disk, so nothing is drawn)
            if half_w > r && pose.len() >= 2 {
                for p in pose.iter() {
                    paint_disk(patch, *p, half_w, pal.link_grey);
                }
                if pal.seam_px > 0.0 {
                    for j in pose.windows(3) {
                        paint_seam(patch, j, half_w, pal);
                    }
                }
            }
        }
        for p in pose.iter() {
            paint_disk(patch, *p, r, pal.disk_grey);
        }
    }
}

impl Renderer {
    /// [`Renderer::paint_arm`] through a tilted camera: the pose's points
    /// back on the plane, the bars and disks drawn there and projected.
    fn paint_arm_projected(&self, patch: &mut Patch, pose: &Pose, pr: &Projection) {
        let pal = &self.params.palette;
        let h = &pr.homography;
        let world: Vec<[f64; 2]> = pose.iter().map(|p| h.image_to_world(*p)).collect();
        if self.params.draw_links {
            for seg in world.windows(2) {
                let (a, b) = (seg[0], seg[1]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                if len.is_nan() || len <= 1e-12 {
                    continue;
                }
                let nx = -(b[1] - a[1]) / len * pr.link_half_width_m;
                let ny = (b[0] - a[0]) / len * pr.link_half_width_m;
                let quad = [
                    h.world_to_image([a[0] + nx, a[1] + ny]),
                    h.world_to_image([b[0] + nx, b[1] + ny]),
                    h.world_to_image([b[0] - nx, b[1] - ny]),
                    h.world_to_image([a[0] - nx, a[1] - ny]),
                ];
                paint_quad(patch, &quad, pal.link_grey);
            }
        }
        for w in &world {
            if let Some((e, a)) = crate::camera::homography::circle_image(h, *w, pr.disk_radius_m) {
                paint_ellipse(patch, e, a, pal.disk_grey);
            }
        }
    }
}

/// The seam of a joint `j` (its neighbours either side): a bar of
/// `seam_px` in the table's grey from the joint's centre to 2 px beyond
/// its link's round end, along the bisector of the outer angle (the disk,
/// painted after it, covers its inner part).
fn paint_seam(patch: &mut Patch, j: &[[f64; 2]], half_w: f64, pal: &Palette) {
    let unit = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy);
        [dx / l, dy / l]
    };
    let (u, v) = (unit(j[1], j[0]), unit(j[1], j[2]));
    let (sx, sy) = (-(u[0] + v[0]), -(u[1] + v[1]));
    let l = sx.hypot(sy);
    if l.is_nan() || l <= 1e-9 {
        return;
    }
    let reach = half_w + 2.0;
    let end = [j[1][0] + sx / l * reach, j[1][1] + sy / l * reach];
    paint_bar(patch, j[1], end, 0.5 * pal.seam_px, pal.background_grey);
}

/// Signed area of the intersection of the unit disk (centred at the origin)
/// with the triangle (origin, a, b): positive for a counter-clockwise
/// (a, b). Where the segment is inside the disk the triangle counts, where
/// it is outside the disk's sector.
fn disk_triangle_area(a: [f64; 2], b: [f64; 2]) -> f64 {
    let cross = |p: [f64; 2], q: [f64; 2]| p[0] * q[1] - p[1] * q[0];
    let dot = |p: [f64; 2], q: [f64; 2]| p[0] * q[0] + p[1] * q[1];
    let sector = |p: [f64; 2], q: [f64; 2]| 0.5 * cross(p, q).atan2(dot(p, q));
    let d = [b[0] - a[0], b[1] - a[1]];
    let qa = dot(d, d);
    if qa <= 0.0 {
        return 0.0;
    }
    let qb = dot(a, d);
    let qc = dot(a, a) - 1.0;
    let disc = qb * qb - qa * qc;
    if disc <= 0.0 {
        return sector(a, b);
    }
    let sq = disc.sqrt();
    let (t1, t2) = ((-qb - sq) / qa, (-qb + sq) / qa);
    if t2 <= 0.0 || t1 >= 1.0 {
        return sector(a, b);
    }
    let p1 = [a[0] + t1.max(0.0) * d[0], a[1] + t1.max(0.0) * d[1]];
    let p2 = [a[0] + t2.min(1.0) * d[0], a[1] + t2.min(1.0) * d[1]];
    sector(a, p1) + 0.5 * cross(p1, p2) + sector(p2, b)
}

/// Area of the intersection of the unit disk with a convex polygon.
fn disk_polygon_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| disk_triangle_area(poly[i], poly[(i + 1) % n]))
        .sum::<f64>()
        .abs()
}

/// Area of the ellipse `centre + A u` (|u| <= 1, A symmetric positive
/// definite) inside the pixel square centred on (`px`, `py`): exact, as
/// the unit disk's intersection with the square mapped by A^-1 (a
/// parallelogram), times |det A|.
///
/// ```
/// use modecap::synth::render::{disk_coverage, ellipse_coverage};
/// // a circle is the special case
/// let (c, r) = ([0.3, -0.2], 3.7);
/// let a = [[r, 0.0], [0.0, r]];
/// for (x, y) in [(3.0, 0.0), (2.0, 2.0), (-4.0, 1.0), (0.0, 0.0)] {
///     assert!((ellipse_coverage(x, y, c, a) - disk_coverage(x, y, c, r)).abs() < 1e-12);
/// }
/// ```
pub fn ellipse_coverage(px: f64, py: f64, centre: [f64; 2], a: [[f64; 2]; 2]) -> f64 {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    if det.is_nan() || det == 0.0 {
        return 0.0;
    }
    let inv = [
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ];
    let to_u = |x: f64, y: f64| {
        let (dx, dy) = (x - centre[0], y - centre[1]);
        [
            inv[0][0] * dx + inv[0][1] * dy,
            inv[1][0] * dx + inv[1][1] * dy,
        ]
    };
    let corners = [
        to_u(px - 0.5, py - 0.5),
        to_u(px + 0.5, py - 0.5),
        to_u(px + 0.5, py + 0.5),
        to_u(px - 0.5, py + 0.5),
    ];
    if corners.iter().all(|u| u[0] * u[0] + u[1] * u[1] <= 1.0) {
        return 1.0;
    }
    (det.abs() * disk_polygon_area(&corners)).clamp(0.0, 1.0)
}

/// Composite the ellipse `centre + A u` of grey `grey` over the patch with
/// exact area coverage ([`ellipse_coverage`]).
fn paint_ellipse(patch: &mut Patch, centre: [f64; 2], a: [[f64; 2]; 2], grey: f32) {
    let rect = patch.rect;
    let stride = patch.stride();
    let (hx, hy) = (a[0][0].hypot(a[0][1]), a[1][0].hypot(a[1][1]));
    // the smallest semi-axis bounds how far a pixel reaches in the unit
    // disk's frame: pixels far in or out skip the exact area
    let tr = 0.5 * (a[0][0] + a[1][1]);
    let dd = (0.25 * (a[0][0] - a[1][1]).powi(2) + a[0][1] * a[1][0]).sqrt();
    let b_min = tr - dd;
    if b_min.is_nan() || b_min <= 0.0 {
        return;
    }
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let inv = [
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ];
    let half_diag = std::f64::consts::FRAC_1_SQRT_2 / b_min;
    let x0 = ((centre[0] - hx - 1.0).floor().max(rect.x0 as f64)) as usize;
    let x1 = ((centre[0] + hx + 2.0).ceil().min(rect.x1 as f64)).max(x0 as f64) as usize;
    let y0 = ((centre[1] - hy - 1.0).floor().max(rect.y0 as f64)) as usize;
    let y1 = ((centre[1] + hy + 2.0).ceil().min(rect.y1 as f64)).max(y0 as f64) as usize;
    for y in y0..y1 {
        let row = (y - rect.y0) * stride;
        for x in x0..x1 {
            let (dx, dy) = (x as f64 - centre[0], y as f64 - centre[1]);
            let u = [
                inv[0][0] * dx + inv[0][1] * dy,
                inv[1][0] * dx + inv[1][1] * dy,
            ];
            let rho = u[0].hypot(u[1]);
            let cov = if rho - half_diag >= 1.0 {
                0.0
            } else if rho + half_diag <= 1.0 {
                1.0
            } else {
                ellipse_coverage(x as f64, y as f64, centre, a)
            } as f32;
            if cov > 0.0 {
                let v = &mut patch.data[row + x - rect.x0];
                *v += (grey - *v) * cov;
            }
        }
    }
}

/// Composite a convex quadrilateral (corners in order) with coverage from
/// the signed distance to its edges (a one-pixel ramp, as [`paint_bar`]).
fn paint_quad(patch: &mut Patch, quad: &[[f64; 2]; 4], grey: f32) {
    let rect = patch.rect;
    let stride = patch.stride();
    // outward normals: orient by the signed area
    let area: f64 = (0..4)
        .map(|i| {
            let (p, q) = (quad[i], quad[(i + 1) % 4]);
            p[0] * q[1] - p[1] * q[0]
        })
        .sum();
    let sgn = if area >= 0.0 { 1.0 } else { -1.0 };
    let mut edges = [[0.0f64; 3]; 4];
    for (i, e) in edges.iter_mut().enumerate() {
        let (p, q) = (quad[i], quad[(i + 1) % 4]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let l = dx.hypot(dy);
        if l.is_nan() || l <= 0.0 {
            return;
        }
        // outward normal of a counter-clockwise polygon (y down as given)
        let n = [sgn * dy / l, -sgn * dx / l];
        *e = [n[0], n[1], -(n[0] * p[0] + n[1] * p[1])];
    }
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in quad {
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    let x0 = ((xmin - 1.0).floor().max(rect.x0 as f64)) as usize;
    let x1 = ((xmax + 2.0).ceil().min(rect.x1 as f64)).max(x0 as f64) as usize;
    let y0 = ((ymin - 1.0).floor().max(rect.y0 as f64)) as usize;
    let y1 = ((ymax + 2.0).ceil().min(rect.y1 as f64)).max(y0 as f64) as usize;
    for y in y0..y1 {
        let row = (y - rect.y0) * stride;
        for x in x0..x1 {
            let sd = edges
                .iter()
                .map(|e| e[0] * x as f64 + e[1] * y as f64 + e[2])
                .fold(f64::MIN, f64::max);
            let cov = (0.5 - sd).clamp(0.0, 1.0) as f32;
            if cov > 0.0 {
                let v = &mut patch.data[row + x - rect.x0];
                *v += (grey - *v) * cov;
            }
        }
    }
}

/// Add sensor noise (sigma `noise_grey`, from a generator seeded with `seed`)
/// and quantise to 8 bits (round half up, clip to 0-255).
pub(crate) fn quantise(radiance: &[f32], w: u32, h: u32, noise_grey: f64, seed: u64) -> GrayImage {
    let mut buf = vec![0u8; radiance.len()];
    if noise_grey > 0.0 {
        super::noise::add_noise_and_quantise(radiance, &mut buf, noise_grey as f32, seed);
    } else {
        for (o, v) in buf.iter_mut().zip(radiance) {
            *o = (v + 0.5).clamp(0.0, 255.0) as u8;
        }
    }
    GrayImage::from_raw(w, h, buf).unwrap_or_else(|| GrayImage::new(w, h))
}

/// Composite a disk of grey `grey` over the patch with exact area coverage.
fn paint_disk(patch: &mut Patch, c: [f64; 2], r: f64, grey: f32) {
    let rect = patch.rect;
    let stride = patch.stride();
    let x0 = ((c[0] - r - 1.0).floor().max(rect.x0 as f64)) as usize;
    let x1 = ((c[0] + r + 2.0).ceil().min(rect.x1 as f64)).max(x0 as f64) as usize;
    let y0 = ((c[1] - r - 1.0).floor().max(rect.y0 as f64)) as usize;
    let y1 = ((c[1] + r + 2.0).ceil().min(rect.y1 as f64)).max(y0 as f64) as usize;
    for y in y0..y1 {
        let row = (y - rect.y0) * stride;
        for x in x0..x1 {
            let cov = disk_coverage(x as f64, y as f64, c, r) as f32;
            if cov > 0.0 {
                let v = &mut patch.data[row + x - rect.x0];
                *v += (grey - *v) * cov;
            }
        }
    }
}

/// Composite a bar (a rectangle from `a` to `b`, half-width `half_w`) with
/// coverage from the signed distance to its edge (a one-pixel ramp).
fn paint_bar(patch: &mut Patch, a: [f64; 2], b: [f64; 2], half_w: f64, grey: f32) {
    let rect = patch.rect;
    let stride = patch.stride();
    let d = [b[0] - a[0], b[1] - a[1]];
    let len = d[0].hypot(d[1]);
    if len.is_nan() || len <= 1e-9 {
        return;
    }
    let u = [d[0] / len, d[1] / len];
    let m = half_w + 1.0;
    let x0 = ((a[0].min(b[0]) - m).floor().max(rect.x0 as f64)) as usize;
    let x1 = ((a[0].max(b[0]) + m).ceil() + 1.0)
        .min(rect.x1 as f64)
        .max(x0 as f64) as usize;
    let y0 = ((a[1].min(b[1]) - m).floor().max(rect.y0 as f64)) as usize;
    let y1 = ((a[1].max(b[1]) + m).ceil() + 1.0)
        .min(rect.y1 as f64)
        .max(y0 as f64) as usize;
    for y in y0..y1 {
        let row = (y - rect.y0) * stride;
        let ry = y as f64 - a[1];
        // on this row only |across| <= m can be covered: an x interval
        let (mut xa, mut xb) = (x0, x1);
        if u[1].abs() > 1e-6 {
            let c0 = a[0] + ry * u[0] / u[1];
            let half = m / u[1].abs();
            xa = xa.max((c0 - half).floor().max(0.0) as usize);
            xb = xb.min(((c0 + half).ceil() + 1.0).max(0.0) as usize);
        }
        for x in xa..xb.max(xa) {
            let rx = x as f64 - a[0];
            let along = rx * u[0] + ry * u[1];
            let across = (-rx * u[1] + ry * u[0]).abs();
            // signed distance to the rectangle [0, len] x [-half_w, half_w]
            let dx = (-along).max(along - len);
            let dy = across - half_w;
            let sd = if dx > 0.0 && dy > 0.0 {
                dx.hypot(dy)
            } else {
                dx.max(dy)
            };
            let cov = (0.5 - sd).clamp(0.0, 1.0) as f32;
            if cov > 0.0 {
                let v = &mut patch.data[row + x - rect.x0];
                *v += (grey - *v) * cov;
            }
        }
    }
}

fn paint_occluder(patch: &mut Patch, o: &Occluder) {
    let rect = patch.rect;
    let stride = patch.stride();
    let r = o.radius_px;
    let x0 = ((o.x_px - r - 1.0).floor().max(rect.x0 as f64)) as usize;
    let x1 = ((o.x_px + r + 2.0).ceil().min(rect.x1 as f64)).max(x0 as f64) as usize;
    let y0 = ((o.y_px - r - 1.0).floor().max(rect.y0 as f64)) as usize;
    let y1 = ((o.y_px + r + 2.0).ceil().min(rect.y1 as f64)).max(y0 as f64) as usize;
    for y in y0..y1 {
        let row = (y - rect.y0) * stride;
        for x in x0..x1 {
            let cov = disk_coverage(x as f64, y as f64, [o.x_px, o.y_px], r) as f32;
            if cov > 0.0 {
                let v = &mut patch.data[row + x - rect.x0];
                *v += (o.grey - *v) * cov;
            }
        }
    }
}

fn paint_distractor(refl: &mut [f32], w: usize, h: usize, d: &Distractor) {
    let ext = d.extent_px();
    let rect = rect_around(d.x_px, d.x_px, d.y_px, d.y_px, ext + 1.0, w, h);
    let (s, c) = d.angle_rad.sin_cos();
    for y in rect.y0..rect.y1 {
        for x in rect.x0..rect.x1 {
            let rx = x as f64 - d.x_px;
            let ry = y as f64 - d.y_px;
            let u = (c * rx + s * ry) / d.semi_major_px;
            let v = (-s * rx + c * ry) / d.semi_minor_px;
            let rho = (u * u + v * v).sqrt();
            let v_ref = &mut refl[y * w + x];
            match d.kind {
                DistractorKind::Smudge => {
                    // a soft Gaussian darkening of depth `grey` grey levels
                    // (sigma = semi-axis / 2), shifted to reach exactly zero
                    // at the extent so that nothing leaks beyond it
                    let floor = (-2.0 * SMUDGE_EXTENT * SMUDGE_EXTENT).exp();
                    let g = ((-2.0 * rho * rho).exp() - floor).max(0.0) / (1.0 - floor);
                    *v_ref = (*v_ref - d.grey * g as f32).max(0.0);
                }
                _ => {
                    // a hard-edged ellipse, one-pixel ramp in normalised radius
                    let edge = (rho - 1.0) * d.semi_minor_px;
                    let cov = (0.5 - edge).clamp(0.0, 1.0) as f32;
                    *v_ref += (d.grey - *v_ref) * cov;
                }
            }
        }
    }
}

fn illumination_field(p: &RenderParams) -> Vec<f32> {
    let mut field = gradient_field(p);
    let w = p.width_px as usize;
    let h = p.height_px as usize;
    if p.vignetting > 0.0 && w > 0 && h > 0 {
        let cx = 0.5 * (w as f64 - 1.0);
        let cy = 0.5 * (h as f64 - 1.0);
        let corner2 = (cx * cx + cy * cy).max(1.0);
        for y in 0..h {
            for x in 0..w {
                let r2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                field[y * w + x] *= (1.0 - p.vignetting * r2 / corner2) as f32;
            }
        }
    }
    field
}

fn gradient_field(p: &RenderParams) -> Vec<f32> {
    let w = p.width_px as usize;
    let h = p.height_px as usize;
    if p.gradient == 0.0 || w == 0 || h == 0 {
        return vec![1.0; w * h];
    }
    let (uy, ux) = p.gradient_angle_rad.sin_cos();
    let cx = 0.5 * (w as f64 - 1.0);
    let cy = 0.5 * (h as f64 - 1.0);
    // half the frame's extent along u, so that the field spans 1 +- gradient/2
    let half = 0.5 * (ux.abs() * (w as f64 - 1.0) + uy.abs() * (h as f64 - 1.0));
    let scale = if half > 0.0 {
        0.5 * p.gradient / half
    } else {
        0.0
    };
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let t = (x as f64 - cx) * ux + (y as f64 - cy) * uy;
            out.push((1.0 + scale * t) as f32);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Naive reference: coverage by 400 x 400 supersampling.
    fn coverage_supersampled(px: f64, py: f64, c: [f64; 2], r: f64) -> f64 {
        let n = 400;
        let mut inside = 0usize;
        for i in 0..n {
            for j in 0..n {
                let x = px - 0.5 + (i as f64 + 0.5) / n as f64;
                let y = py - 0.5 + (j as f64 + 0.5) / n as f64;
                if (x - c[0]).powi(2) + (y - c[1]).powi(2) < r * r {
                    inside += 1;
                }
            }
        }
        inside as f64 / (n * n) as f64
    }

    #[test]
    fn analytic_coverage_matches_supersampling() {
        let c = [0.3, -0.2];
        let r = 3.7;
        for (px, py) in [
            (3.0, 0.0),
            (2.0, 2.0),
            (-4.0, 1.0),
            (0.0, -4.0),
            (-3.0, -3.0),
            (1.0, 3.0),
        ] {
            let a = disk_coverage(px, py, c, r);
            let s = coverage_supersampled(px, py, c, r);
            // supersampling error ~ edge length / n: < 0.005 at n = 400
            assert!((a - s).abs() < 0.005, "({px},{py}): {a} vs {s}");
        }
    }

    #[test]
    fn coverage_sums_to_disk_area() {
        for (c, r) in [
            ([0.25, 0.4], 12.7),
            ([-0.49, 0.01], 0.8),
            ([3.1, -2.6], 5.5),
        ] {
            let mut sum = 0.0;
            for y in -20..=20 {
                for x in -20..=20 {
                    sum += disk_coverage(x as f64, y as f64, c, r);
                }
            }
            let area = std::f64::consts::PI * r * r;
            assert!((sum - area).abs() < 1e-9 * area, "{sum} vs {area}");
        }
    }

    #[test]
    fn coverage_first_moment_is_the_centre() {
        for c in [[0.25, 0.4], [-0.45, 0.1], [0.0, -0.33]] {
            let r = 12.7;
            let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for y in -20..=20 {
                for x in -20..=20 {
                    let v = disk_coverage(x as f64, y as f64, c, r);
                    s += v;
                    sx += v * x as f64;
                    sy += v * y as f64;
                }
            }
            let e = (sx / s - c[0]).abs().max((sy / s - c[1]).abs());
            // Box sampling is exact in area, not in first moment: an edge
            // pixel's partial area has its own centroid off the pixel centre.
            // For r = 12.7 px those offsets leave ~3e-4 px (measured).
            assert!(e < 1e-3, "{c:?}: moment error {e}");
        }
    }

    #[test]
    fn blur_equals_naive_clamped_convolution() {
        let (w, h) = (23usize, 17usize);
        let data: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 101) as f32).collect();
        let k = gaussian_kernel(1.1);
        let r = (k.len() / 2) as i64;
        let mut p = Patch {
            rect: PaintRect {
                x0: 0,
                y0: 0,
                x1: w,
                y1: h,
            },
            data: data.clone(),
        };
        let mut s = Vec::new();
        blur_patch(&mut p, &k, &mut s);
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut acc = 0.0f64;
                for (j, kj) in k.iter().enumerate() {
                    for (i, ki) in k.iter().enumerate() {
                        let xx = (x + i as i64 - r).clamp(0, w as i64 - 1) as usize;
                        let yy = (y + j as i64 - r).clamp(0, h as i64 - 1) as usize;
                        acc += (*ki as f64) * (*kj as f64) * data[yy * w + xx] as f64;
                    }
                }
                let got = p.data[y as usize * w + x as usize] as f64;
                assert!((got - acc).abs() < 1e-3, "({x},{y}): {got} vs {acc}");
            }
        }
    }

    #[test]
    fn bar_area_is_its_rectangle() {
        // a diagonal bar well inside the patch: covered area = length x width
        // (the one-pixel ramp is symmetric about the edge)
        let mut p = Patch {
            rect: PaintRect {
                x0: 0,
                y0: 0,
                x1: 120,
                y1: 100,
            },
            data: vec![0.0; 120 * 100],
        };
        let (a, b) = ([20.3, 80.6], [95.1, 15.2]);
        paint_bar(&mut p, a, b, 5.7, 1.0);
        let area: f64 = p.data.iter().map(|v| *v as f64).sum();
        let expect = (b[0] - a[0]).hypot(b[1] - a[1]) * 2.0 * 5.7;
        assert!((area - expect).abs() < 0.01 * expect, "{area} vs {expect}");
    }

    #[test]
    fn blur_preserves_a_constant() {
        let mut p = Patch {
            rect: PaintRect {
                x0: 0,
                y0: 0,
                x1: 13,
                y1: 9,
            },
            data: vec![100.0; 13 * 9],
        };
        let mut s = Vec::new();
        blur_patch(&mut p, &gaussian_kernel(1.3), &mut s);
        assert!(p.data.iter().all(|v| (v - 100.0).abs() < 1e-3));
    }

    fn params(w: u32, h: u32) -> RenderParams {
        RenderParams {
            width_px: w,
            height_px: h,
            disk_radius_px: 12.7,
            palette: Palette::default(),
            draw_links: true,
            gradient: 0.2,
            gradient_angle_rad: 0.5,
            blur_px: 1.2,
            noise_grey: 0.0,
            distractors: vec![],
            vignetting: 0.0,
            clutter: vec![],
        }
    }

    #[test]
    fn roi_render_equals_full_frame_render() {
        // The renderer re-blurs only a rectangle around the arm; compare
        // with blurring the whole sharp frame.
        let p = params(160, 120);
        let r = Renderer::new(p.clone());
        let pose = [[40.3, 60.2], [90.7, 55.1], [110.2, 20.9]];
        let fast = r.radiance(&[&pose]);
        let w = 160usize;
        let mut patch = Patch {
            rect: PaintRect {
                x0: 0,
                y0: 0,
                x1: 160,
                y1: 120,
            },
            data: r.static_reflectance.clone(),
        };
        r.paint_arm(&mut patch, &pose);
        for (v, l) in patch.data.iter_mut().zip(&r.illumination) {
            *v *= l;
        }
        let mut s = Vec::new();
        blur_patch(&mut patch, &r.kernel, &mut s);
        let max = fast
            .iter()
            .zip(&patch.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max < 1e-3, "max difference {max}");
        assert_eq!(fast.len(), w * 120);
    }

    #[test]
    fn gradient_spans_the_requested_fraction() {
        let mut p = params(100, 50);
        p.gradient = 0.3;
        p.gradient_angle_rad = 0.0;
        let f = illumination_field(&p);
        let max = f.iter().copied().fold(f32::MIN, f32::max);
        let min = f.iter().copied().fold(f32::MAX, f32::min);
        assert!((max - 1.15).abs() < 1e-5 && (min - 0.85).abs() < 1e-5);
    }

    #[test]
    fn ellipse_coverage_is_exact_in_area_and_moment() {
        let c = [0.31, -0.27];
        let a = [[9.3, 2.1], [2.1, 6.4]];
        let (mut sum, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in -16..=16 {
            for x in -16..=16 {
                let v = ellipse_coverage(x as f64, y as f64, c, a);
                assert!((0.0..=1.0).contains(&v));
                sum += v;
                sx += v * x as f64;
                sy += v * y as f64;
            }
        }
        let area = std::f64::consts::PI * (a[0][0] * a[1][1] - a[0][1] * a[1][0]);
        assert!((sum - area).abs() < 1e-9 * area, "{sum} vs {area}");
        // against supersampling, pixel by pixel on the edge
        let inv = {
            let d = a[0][0] * a[1][1] - a[0][1] * a[1][0];
            [[a[1][1] / d, -a[0][1] / d], [-a[1][0] / d, a[0][0] / d]]
        };
        for (px, py) in [(9.0, 2.0), (-3.0, 6.0), (0.0, -7.0), (-9.0, -3.0)] {
            let n = 300;
            let mut inside = 0;
            for i in 0..n {
                for j in 0..n {
                    let x = px - 0.5 + (i as f64 + 0.5) / n as f64 - c[0];
                    let y = py - 0.5 + (j as f64 + 0.5) / n as f64 - c[1];
                    let u = inv[0][0] * x + inv[0][1] * y;
                    let v = inv[1][0] * x + inv[1][1] * y;
                    if u * u + v * v < 1.0 {
                        inside += 1;
                    }
                }
            }
            let s = inside as f64 / (n * n) as f64;
            let e = ellipse_coverage(px, py, c, a);
            assert!((e - s).abs() < 0.007, "({px},{py}): {e} vs {s}");
        }
        // the coverage-weighted pixel centres are off the ellipse's centre
        // by the box-sampling bias (about 1e-3 px here), the same as
        // supersampled coverage gives
        let n = 128;
        let (mut ssum, mut ssx, mut ssy) = (0.0, 0.0, 0.0);
        for y in -16..=16 {
            for x in -16..=16 {
                let mut inside = 0;
                for i in 0..n {
                    for j in 0..n {
                        let dx = x as f64 - 0.5 + (i as f64 + 0.5) / n as f64 - c[0];
                        let dy = y as f64 - 0.5 + (j as f64 + 0.5) / n as f64 - c[1];
                        let u = inv[0][0] * dx + inv[0][1] * dy;
                        let v = inv[1][0] * dx + inv[1][1] * dy;
                        if u * u + v * v < 1.0 {
                            inside += 1;
                        }
                    }
                }
                let s = inside as f64 / (n * n) as f64;
                ssum += s;
                ssx += s * x as f64;
                ssy += s * y as f64;
            }
        }
        let (bx, by) = (sx / sum - ssx / ssum, sy / sum - ssy / ssum);
        assert!(bx.abs() < 1e-4 && by.abs() < 1e-4, "{bx} {by}");
    }

    #[test]
    fn a_projected_disk_is_drawn_where_its_ellipse_is() {
        use crate::camera::homography::circle_image;
        // a similarity seen as a homography: the projected renderer draws
        // the same disks as the square one
        let cam = crate::camera::CameraModel {
            scale_px_per_m: 500.0,
            rotation_rad: 0.3,
            origin_px: [80.0, 60.0],
        };
        let h = crate::camera::Homography::from_similarity(&cam);
        let mut p = params(160, 120);
        p.draw_links = false;
        let square = Renderer::new(p.clone());
        let projected = Renderer::new(p.clone()).with_projection(Projection {
            homography: h,
            disk_radius_m: p.disk_radius_px / 500.0,
            link_half_width_m: 0.0,
        });
        let pose = [[40.3, 60.2], [90.7, 55.1]];
        let a = square.radiance(&[&pose]);
        let b = projected.radiance(&[&pose]);
        let max = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(max < 1e-3, "max difference {max}");
        let (e, _) = circle_image(&h, h.image_to_world(pose[0]), p.disk_radius_px / 500.0).unwrap();
        assert!((e[0] - pose[0][0]).hypot(e[1] - pose[0][1]) < 1e-9);
    }
}
