//! Sub-pixel centres from the grey levels.
//!
//! The thesis's "centre of black density" of the binary blob is biased by
//! the threshold's staircase edge (0.07 px RMS with noise 3 and blur 1) and
//! by link bars touching the disk (0.14 px). Here the grey levels around the
//! blob are fitted by least squares (Levenberg-Marquardt, analytic Jacobian)
//! with a blurred-disk model under a planar, multiplicative illumination:
//!
//! ```text
//! I(x, y) = (b0 + bx (x - x̄) + by (y - ȳ)) * (1 - a E(r)),
//! E(r) = erfc((r - R) / (sqrt(2) s)) / 2,   r = |(x, y) - (cx, cy)|
//! ```
//!
//! with the centre (cx, cy), radius R, edge blur s, depth a (positive for
//! dark disks, negative for light ones) and the background plane. Angular
//! sectors where something dark (a link bar, another target) touches the
//! disk are found in a ring just outside it and left out of the fit, as are
//! pixels of other blobs; after a first fit, sectors whose residuals stay
//! large are left out too and the fit is repeated.
//!
//! [`weighted_centroid`] (background-subtracted grey-weighted centroid) is
//! the fallback when the fit fails, and the simple reference in the tests.

use crate::numeric::lm;
use crate::rig::Polarity;
use image::GrayImage;
use nalgebra::{Const, SMatrix, SVector, U10, U8};

/// The fitted disk.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DiskFit {
    pub(crate) x_px: f64,
    pub(crate) y_px: f64,
    pub(crate) radius_px: f64,
    /// Edge blur sigma (includes the pixel's own extent, about 0.29 px).
    pub(crate) edge_sigma_px: f64,
    /// Depth: 1 - disk level / background (dark); negative for light disks.
    pub(crate) depth: f64,
    /// Background grey level at the centre.
    pub(crate) background: f64,
    /// RMS residual of the fit, grey levels.
    pub(crate) rms_residual: f64,
    /// Pixels used / window pixels.
    pub(crate) used_fraction: f64,
    /// Number of 10-degree sectors left out (bars, neighbours).
    pub(crate) excluded_sectors: u32,
    pub(crate) iterations: u32,
}

/// Why a fit was not used.
#[derive(Debug, Clone, PartialEq)]
pub enum FitFailure {
    TooFewPixels,
    Diverged,
    Singular,
    /// The fitted radius disagrees with the blob's size.
    Inconsistent,
}

const SECTORS: usize = 36;

/// At most this many of the 36 sectors may be left out of a fit (the edge
/// must be seen over a third of the circle or more).
pub(crate) const MAX_EXCLUDED_SECTORS: u32 = 24;

/// Where another blob would leave more than [`MAX_EXCLUDED_SECTORS`]
/// sectors out (it surrounds the disk: a dark table beyond the light rim
/// a disk is set in), only its pixels this close to the disk's initial
/// edge (px) leave their sector out; further ones leave out only
/// themselves and the pixels within 2 px of them.
pub(crate) const FOREIGN_TOUCH_PX: f64 = 3.0;

/// erfc with the Numerical Recipes Chebyshev approximation (relative error
/// below 1.2e-7 everywhere).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    // Horner from the innermost coefficient out: the operations of the
    // nested form in its order (rustfmt takes tens of seconds on the
    // nested form itself)
    let mut p = 0.170_872_77;
    for c in [
        -0.822_152_23,
        1.488_515_87,
        -1.135_203_98,
        0.278_868_07,
        -0.186_288_06,
        0.096_784_18,
        0.374_091_96,
        1.000_023_68,
    ] {
        p = c + t * p;
    }
    let r = t * (-z * z - 1.265_512_23 + t * p).exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

const FRAC_1_SQRT_PI: f64 = 0.5 * std::f64::consts::FRAC_2_SQRT_PI;

/// `(erfc(u) / 2, exp(-u^2))` with one exponential: Abramowitz and Stegun
/// 7.1.26 (absolute error below 1.5e-7 in erfc, i.e. 2e-5 grey levels on a
/// 255 contrast, far below any noise), whose factor exp(-u^2) is also the
/// Gaussian the slope needs. [`erfc`] is the reference in the tests.
#[inline]
pub(crate) fn half_erfc_and_gauss(u: f64) -> (f64, f64) {
    let z = u.abs();
    let g = (-z * z).exp();
    (half_erfc_from(u, erfc_t(z), g), g)
}

/// The rational variable of Abramowitz and Stegun 7.1.26, t = 1 / (1 +
/// p |u|).
#[inline]
fn erfc_t(z: f64) -> f64 {
    1.0 / (1.0 + 0.327_591_1 * z)
}

/// erfc(u) / 2 from t = [`erfc_t`] (|u|) and g = exp(-u^2).
#[inline]
fn half_erfc_from(u: f64, t: f64, g: f64) -> f64 {
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let h = 0.5 * poly * g;
    if u >= 0.0 {
        h
    } else {
        1.0 - h
    }
}

/// Inputs of one fit.
#[derive(Debug, Clone)]
pub struct FitRequest {
    /// Initial centre and radius (from the blob's moments and area).
    pub x_px: f64,
    pub y_px: f64,
    pub radius_px: f64,
    /// Local background and noise (from the threshold's estimate).
    pub background: f64,
    pub noise_sigma: f64,
    pub polarity: Polarity,
    /// The thresholded blob's pixel-centre extent `[x_min, y_min, x_max,
    /// y_max]`, if known: the fitted disk must lie within it (see
    /// [`fit_disk`]).
    pub blob_extent_px: Option<[f64; 4]>,
}

/// A pixel sample in the fit window.
#[derive(Clone, Copy)]
struct Sample {
    x: f64,
    y: f64,
    v: f64,
    sector: u8,
    r0: f64,
}

/// What a pixel in the fit window is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelClass {
    /// Not thresholded.
    Background,
    /// Part of the blob being fitted.
    Own,
    /// Part of another blob (a neighbour, a link dark enough to threshold).
    Foreign,
}

/// Fit the blurred-disk model. `class(x, y)` says whether a pixel belongs
/// to the blob, to another blob (left out, with a 2-pixel margin, and its
/// angular sector too) or to neither.
///
/// The fitted radius must agree with the blob's equivalent radius (within
/// 20 % + 1 px), and the fitted disk must lie within the blob's extent
/// (when [`FitRequest::blob_extent_px`] is given) but for the blob's
/// threshold shrinkage, 1 px + 1.5 edge sigmas: the blob is thresholded at
/// half the span or deeper, so it never reaches beyond the disk's
/// half-depth contour by more than that. A fit pulled away by a non-uniform
/// surrounding (a target on a small white patch in a dark scene, whose
/// dark surround the disk stretches into) is repeated on a tighter window,
/// and if it still disagrees the fit is refused
/// ([`FitFailure::Inconsistent`]). So is a fit that sees the disk's edge
/// over less than a third of the circle (more than [`MAX_EXCLUDED_SECTORS`]
/// sectors left out): the centre is then barely constrained across the
/// missing arc.
pub fn fit_disk(
    img: &GrayImage,
    req: &FitRequest,
    class: &dyn Fn(u32, u32) -> PixelClass,
) -> Result<DiskFit, FitFailure> {
    let r_init = req.radius_px.max(1.5);
    fit_in_margins(
        r_init,
        |margin| fit_disk_window(img, req, class, margin),
        |f| {
            (f.radius_px - r_init).abs() <= 0.2 * r_init + 1.0
                && within_extent([f.x_px, f.y_px], [f.radius_px; 2], f.edge_sigma_px, req)
                && f.excluded_sectors <= MAX_EXCLUDED_SECTORS
        },
    )
}

/// The fit of a target in a window `5 px or 0.35 r` around its disk, then
/// in a tighter one of 3 px (a neighbour or a link inside the first): the
/// first result `accept` takes, else the last failure (an unaccepted fit
/// is [`FitFailure::Inconsistent`]).
fn fit_in_margins<F>(
    r_init: f64,
    fit: impl Fn(f64) -> Result<F, FitFailure>,
    accept: impl Fn(&F) -> bool,
) -> Result<F, FitFailure> {
    let mut last = Err(FitFailure::Inconsistent);
    for margin in [5.0_f64.max(0.35 * r_init), 3.0] {
        match fit(margin) {
            Ok(f) if accept(&f) => return Ok(f),
            Ok(_) => last = Err(FitFailure::Inconsistent),
            Err(e) => last = Err(e),
        }
    }
    last
}

/// Whether a fitted shape centred at `centre_px` with half-extents
/// `half_px` (x, y) lies within the blob's extent, to 1 px plus 1.5 edge
/// widths (see [`fit_disk`]).
fn within_extent(
    centre_px: [f64; 2],
    half_px: [f64; 2],
    edge_sigma_px: f64,
    req: &FitRequest,
) -> bool {
    let Some([x0, y0, x1, y1]) = req.blob_extent_px else {
        return true;
    };
    let tol = 1.0 + 1.5 * edge_sigma_px;
    let ([x, y], [hx, hy]) = (centre_px, half_px);
    x - hx >= x0 - tol && y - hy >= y0 - tol && x + hx <= x1 + tol && y + hy <= y1 + tol
}

/// +1 for dark targets, -1 for light ones: the sign that makes "darker
/// than the background" positive.
fn polarity_sign(p: Polarity) -> f64 {
    match p {
        Polarity::Dark => 1.0,
        Polarity::Light => -1.0,
    }
}

/// tan(10 j deg), j = 1..8: the sector boundaries inside a quadrant.
const SECTOR_TANS: [f64; 8] = [
    0.176_326_980_708_464_98,
    0.363_970_234_266_202_34,
    0.577_350_269_189_625_7,
    0.839_099_631_177_279_9,
    1.191_753_592_594_21,
    1.732_050_807_568_876_7,
    2.747_477_419_454_621_6,
    5.671_281_819_617_707,
];

/// The 10-degree sector of the direction (dx, dy): sector k holds the
/// angles of (-dx, -dy) from 10 k to 10 (k + 1) degrees, i.e. of
/// atan2(dy, dx) + pi, as [`sector_of_reference`] computes it. Without the
/// arctangent (the window's per-pixel cost): the quadrant from the signs
/// (quadrants are 9 sectors), then the sector within it from the
/// boundaries' tangents.
#[inline]
fn sector_of(dx: f64, dy: f64) -> usize {
    const _: () = assert!(SECTORS == 36);
    let (vx, vy) = (-dx, -dy);
    if vx == 0.0 && vy == 0.0 {
        return SECTORS / 2;
    }
    // rotate into the first quadrant: (a, b), a > 0, b >= 0 (or a = 0 on
    // the quadrant's far edge, handled as its own boundary below)
    let (base, a, b) = if vx > 0.0 && vy >= 0.0 {
        (0, vx, vy)
    } else if vx <= 0.0 && vy > 0.0 {
        (9, vy, -vx)
    } else if vx < 0.0 && vy <= 0.0 {
        (18, -vx, -vy)
    } else {
        (27, -vy, vx)
    };
    let within: usize = SECTOR_TANS.iter().map(|&t| (b > a * t) as usize).sum();
    base + within
}

/// The sector by the arctangent (the reference of [`sector_of`]'s test).
#[cfg(test)]
fn sector_of_reference(dx: f64, dy: f64) -> usize {
    let ang = dy.atan2(dx);
    (((ang + std::f64::consts::PI) / (2.0 * std::f64::consts::PI)) * SECTORS as f64).floor()
        as usize
        % SECTORS
}

/// The samples of a fit window and what surrounds the disk.
struct Window {
    /// Pixels of the edge ring and its surround, foreign ones left out.
    samples: Vec<Sample>,
    /// Pixels in the window.
    pixels: f64,
    /// Sectors where the blob's own pixels reach beyond the disk.
    own_far: [bool; SECTORS],
    /// Sectors where another blob's pixels come near.
    foreign_near: [bool; SECTORS],
    /// Sectors where another blob's pixels come within
    /// [`FOREIGN_TOUCH_PX`] of the disk's edge.
    foreign_touch: [bool; SECTORS],
}

/// The initial ellipse of an ellipse fit as a metric: the elliptical
/// radius `r_init |A0^-1 d|` of an offset d (A0 the blob's moment ellipse,
/// scaled to the equivalent radius r_init), so that the window, its rings
/// and sectors follow the ellipse as they follow a disk.
#[derive(Debug, Clone, Copy)]
struct Metric {
    /// r_init A0^-1.
    m: [[f64; 2]; 2],
    /// A0 / r_init (its inverse), for the window's extent.
    a: [[f64; 2]; 2],
}

impl Metric {
    fn new(shape: [[f64; 2]; 2], r_init: f64) -> Option<Metric> {
        let inv = inverse2(shape)?;
        Some(Metric {
            m: scale2(inv, r_init),
            a: scale2(shape, 1.0 / r_init),
        })
    }

    /// Half-widths in x and y of the ellipse of elliptical radius `r`.
    fn reach_px(&self, r: f64) -> [f64; 2] {
        let a = &self.a;
        [r * a[0][0].hypot(a[0][1]), r * a[1][0].hypot(a[1][1])]
    }
}

fn inverse2(a: [[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    if !(det.is_finite() && det.abs() > 1e-300) {
        return None;
    }
    Some([
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ])
}

fn scale2(a: [[f64; 2]; 2], k: f64) -> [[f64; 2]; 2] {
    [[k * a[0][0], k * a[0][1]], [k * a[1][0], k * a[1][1]]]
}

/// The squared radius of an offset (dx, dy) and the direction its sector
/// is taken along: Euclidean for a disk, elliptical with a [`Metric`]. The
/// window's ring tests compare squares, so only the pixels kept pay for a
/// square root.
#[inline]
fn radial_squared(dx: f64, dy: f64, metric: Option<&Metric>) -> (f64, f64, f64) {
    match metric {
        None => (dx * dx + dy * dy, dx, dy),
        Some(m) => {
            let u = m.m[0][0] * dx + m.m[0][1] * dy;
            let v = m.m[1][0] * dx + m.m[1][1] * dy;
            (u * u + v * v, u, v)
        }
    }
}

/// The window of `margin` px around the requested disk and its samples.
fn window_samples(
    img: &GrayImage,
    req: &FitRequest,
    class: &dyn Fn(u32, u32) -> PixelClass,
    margin: f64,
    metric: Option<&Metric>,
) -> Window {
    let (w, h) = img.dimensions();
    let r_init = req.radius_px.max(1.5);
    let reach = r_init + margin;
    // in pixels: the window holds the elliptical radius `reach` (+ 3)
    let [ex, ey] = metric.map_or([reach, reach], |m| m.reach_px(reach + 3.0));
    let x0 = (req.x_px - ex).floor().max(0.0) as u32;
    let y0 = (req.y_px - ey).floor().max(0.0) as u32;
    let x1 = ((req.x_px + ex).ceil() as i64 + 1).clamp(0, w as i64) as u32;
    let y1 = ((req.y_px + ey).ceil() as i64 + 1).clamp(0, h as i64) as u32;
    let (ww, wh) = ((x1 - x0) as usize, (y1 - y0) as usize);
    // the ring tests on squared radii (r < a for a <= 0 never holds)
    let inner_square = |a: f64| if a > 0.0 { a * a } else { f64::NEG_INFINITY };
    let (outer2, inner2) = ((reach + 3.0) * (reach + 3.0), inner_square(r_init - 7.5));
    // foreign pixels, dilated by 2 (their blurred edges are not background)
    let mut foreign = vec![false; ww * wh];
    let mut own_far = [false; SECTORS];
    let mut foreign_near = [false; SECTORS];
    let mut foreign_touch = [false; SECTORS];
    for y in y0..y1 {
        for x in x0..x1 {
            let (r2, dx, dy) = radial_squared(x as f64 - req.x_px, y as f64 - req.y_px, metric);
            // only pixels that can matter: within 3 px of the samples
            if r2 > outer2 || r2 < inner2 {
                continue;
            }
            let r0 = r2.sqrt();
            match class(x, y) {
                PixelClass::Foreign => {
                    let (lx, ly) = ((x - x0) as usize, (y - y0) as usize);
                    for yy in ly.saturating_sub(2)..(ly + 3).min(wh) {
                        for xx in lx.saturating_sub(2)..(lx + 3).min(ww) {
                            foreign[yy * ww + xx] = true;
                        }
                    }
                    if r0 <= reach + 2.0 {
                        foreign_near[sector_of(dx, dy)] = true;
                    }
                    if r0 <= (r_init + FOREIGN_TOUCH_PX).min(reach + 2.0) {
                        foreign_touch[sector_of(dx, dy)] = true;
                    }
                }
                PixelClass::Own if r0 > r_init + 2.0 => own_far[sector_of(dx, dy)] = true,
                _ => {}
            }
        }
    }
    let mut all = Vec::with_capacity(ww * wh);
    let (reach2, ring2) = (reach * reach, inner_square(r_init - 4.5));
    for y in y0..y1 {
        for x in x0..x1 {
            let (r2, dx, dy) = radial_squared(x as f64 - req.x_px, y as f64 - req.y_px, metric);
            // the deep interior says little about the centre: keep a ring of
            // 4.5 px inside the edge (enough for the depth)
            if r2 > reach2 || r2 < ring2 || foreign[(y - y0) as usize * ww + (x - x0) as usize] {
                continue;
            }
            let r0 = r2.sqrt();
            all.push(Sample {
                x: x as f64,
                y: y as f64,
                v: img.get_pixel(x, y)[0] as f64,
                sector: sector_of(dx, dy) as u8,
                r0,
            });
        }
    }
    Window {
        samples: all,
        pixels: ((x1 - x0) * (y1 - y0)).max(1) as f64,
        own_far,
        foreign_near,
        foreign_touch,
    }
}

/// Sectors to leave out of the fit, and the disk's contrast (grey levels).
fn ring_exclusions(
    all: &[Sample],
    req: &FitRequest,
    margin: f64,
    own_far: &[bool; SECTORS],
    foreign_near: &[bool; SECTORS],
) -> ([bool; SECTORS], f64) {
    let r_init = req.radius_px.max(1.5);
    let reach = r_init + margin;
    // sectors where the ring just outside the disk is darker (lighter) than
    // the background: something touches the disk there
    let sign = polarity_sign(req.polarity);
    let mut ring_sum = [0.0f64; SECTORS];
    let mut ring_n = [0u32; SECTORS];
    for s in all {
        if s.r0 > r_init + 2.5_f64.min(margin - 1.0) && s.r0 <= reach {
            ring_sum[s.sector as usize] += s.v;
            ring_n[s.sector as usize] += 1;
        }
    }
    let mut means: Vec<f64> = (0..SECTORS)
        .filter(|&k| ring_n[k] > 0)
        .map(|k| ring_sum[k] / ring_n[k] as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let ring_bg = if means.is_empty() {
        req.background
    } else {
        // the brighter (dark targets) half of the sectors is background
        match req.polarity {
            Polarity::Dark => means[((means.len() * 9) / 10).min(means.len() - 1)],
            Polarity::Light => means[means.len() / 10],
        }
    };
    // the disk's depth in grey levels, from its core
    let core: Vec<f64> = all
        .iter()
        .filter(|s| s.r0 < (r_init - 3.0).max(0.5 * r_init))
        .map(|s| s.v)
        .collect();
    let contrast = if core.is_empty() {
        8.0 * req.noise_sigma
    } else {
        let m = core.iter().sum::<f64>() / core.len() as f64;
        (ring_bg - m).abs().max(8.0 * req.noise_sigma)
    };
    let mut excluded = [false; SECTORS];
    for k in 0..SECTORS {
        if own_far[k] || foreign_near[k] {
            excluded[k] = true;
            continue;
        }
        if ring_n[k] == 0 {
            continue;
        }
        let m = ring_sum[k] / ring_n[k] as f64;
        let deficit = sign * (ring_bg - m);
        let noise = req.noise_sigma / (ring_n[k] as f64).sqrt();
        if deficit > (0.08 * contrast).max(5.0 * noise) {
            excluded[k] = true;
        }
    }
    (excluded, contrast)
}

fn fit_disk_window(
    img: &GrayImage,
    req: &FitRequest,
    class: &dyn Fn(u32, u32) -> PixelClass,
    margin: f64,
) -> Result<DiskFit, FitFailure> {
    let r_init = req.radius_px.max(1.5);
    fit_window(img, req, class, margin, None, &|used| {
        lm_fit(used, req, r_init)
    })
}

/// The sectors `ex` and their neighbours.
fn dilate(ex: &[bool; SECTORS]) -> [bool; SECTORS] {
    let mut out = *ex;
    for k in 0..SECTORS {
        if ex[k] {
            out[(k + 1) % SECTORS] = true;
            out[(k + SECTORS - 1) % SECTORS] = true;
        }
    }
    out
}

/// A fitted edge model, as the window fit's residual check sees it.
trait EdgeFit: Copy {
    /// Signed distance from (x, y) to the fitted edge, px (negative inside).
    fn edge_distance(&self, x: f64, y: f64) -> f64;
    /// The model's grey level at (x, y) (the local background level).
    fn value(&self, x: f64, y: f64) -> f64;
    fn edge_sigma(&self) -> f64;
    fn rms(&self) -> f64;
    fn with_usage(self, used_fraction: f64, excluded_sectors: u32) -> Self;
}

impl EdgeFit for DiskFit {
    fn edge_distance(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - self.x_px, y - self.y_px);
        (dx * dx + dy * dy).sqrt() - self.radius_px
    }
    fn value(&self, x: f64, y: f64) -> f64 {
        model_value(self, x, y)
    }
    fn edge_sigma(&self) -> f64 {
        self.edge_sigma_px
    }
    fn rms(&self) -> f64 {
        self.rms_residual
    }
    fn with_usage(self, used_fraction: f64, excluded_sectors: u32) -> Self {
        DiskFit {
            used_fraction,
            excluded_sectors,
            ..self
        }
    }
}

/// The fit in one window: samples ([`window_samples`]), sectors touched by
/// something else left out ([`ring_exclusions`], dilated by a sector),
/// `fit` on the rest, then the sectors whose edge residuals stay large left
/// out too and the fit repeated once.
fn fit_window<F: EdgeFit>(
    img: &GrayImage,
    req: &FitRequest,
    class: &dyn Fn(u32, u32) -> PixelClass,
    margin: f64,
    metric: Option<&Metric>,
    fit: &dyn Fn(&[Sample]) -> Result<F, FitFailure>,
) -> Result<F, FitFailure> {
    let r_init = req.radius_px.max(1.5);
    let Window {
        samples: all,
        pixels: window,
        own_far,
        foreign_near,
        foreign_touch,
    } = window_samples(img, req, class, margin, metric);
    let sign = polarity_sign(req.polarity);
    let (mut excluded, mut contrast) = ring_exclusions(&all, req, margin, &own_far, &foreign_near);
    let count = |ex: &[bool; SECTORS]| dilate(ex).iter().filter(|&&e| e).count() as u32;
    if count(&excluded) > MAX_EXCLUDED_SECTORS {
        // another blob all round, but beyond the disk's edge zone: a disk
        // set in a light rim narrower than the window (a link over a dark
        // table); its pixels are left out, the sectors' edges kept
        (excluded, contrast) = ring_exclusions(&all, req, margin, &own_far, &foreign_touch);
    }
    let mut excl = dilate(&excluded);
    let inner = (r_init - 3.0).max(0.0);
    let mut out = None;
    for pass in 0..2 {
        let used: Vec<Sample> = all
            .iter()
            .copied()
            .filter(|s| !(excl[s.sector as usize] && s.r0 > inner))
            .collect();
        let f = fit(&used)?;
        let n_excl = excl.iter().filter(|&&e| e).count() as u32;
        let result = f.with_usage(used.len() as f64 / window, n_excl);
        out = Some(result);
        if pass == 1 {
            break;
        }
        // residual check per sector, on the edge ring
        let mut res_sum = [0.0f64; SECTORS];
        let mut res_n = [0u32; SECTORS];
        for s in &used {
            if result.edge_distance(s.x, s.y).abs() < 3.0 * result.edge_sigma() + 1.5 {
                let m = result.value(s.x, s.y);
                res_sum[s.sector as usize] += sign * (m - s.v);
                res_n[s.sector as usize] += 1;
            }
        }
        let mut more = excluded;
        let mut changed = false;
        for k in 0..SECTORS {
            if res_n[k] == 0 || excl[k] {
                continue;
            }
            let mean = res_sum[k] / res_n[k] as f64;
            let noise = req.noise_sigma.max(result.rms()) / (res_n[k] as f64).sqrt();
            if mean > (0.03 * contrast).max(5.0 * noise) {
                more[k] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        excluded = more;
        excl = dilate(&excluded);
    }
    out.ok_or(FitFailure::Diverged)
}

/// Parameters: cx, cy, R, s, a, b0, bx, by (background plane about the
/// initial centre).
type P = SVector<f64, 8>;

fn model_value(f: &DiskFit, x: f64, y: f64) -> f64 {
    // the background plane is not kept in DiskFit; the residual check uses
    // the local level, which is what matters at the edge
    let e = 0.5 * erfc(f.edge_distance(x, y) / (std::f64::consts::SQRT_2 * f.edge_sigma_px));
    f.background * (1.0 - f.depth * e)
}

/// The disk model's constants for one parameter vector: what [`eval`]
/// needs per sample, the divisions done once.
#[derive(Clone, Copy)]
struct DiskTrial {
    cx: f64,
    cy: f64,
    radius: f64,
    /// 1 / (sqrt(2) s).
    inv_k: f64,
    depth: f64,
    b0: f64,
    bx: f64,
    by: f64,
    ox: f64,
    oy: f64,
}

impl DiskTrial {
    fn new(p: &P, ox: f64, oy: f64) -> Self {
        DiskTrial {
            cx: p[0],
            cy: p[1],
            radius: p[2],
            inv_k: 1.0 / (std::f64::consts::SQRT_2 * p[3]),
            depth: p[4],
            b0: p[5],
            bx: p[6],
            by: p[7],
            ox,
            oy,
        }
    }
}

/// The model's value and gradient at one sample (the fit's inner loop):
/// one square root, one reciprocal and one exponential a sample. With
/// c = bg a E'(u) / k, the gradient in (cx, cy, R, s) is c (dx / r,
/// dy / r, 1, sqrt(2) u), since k / s = sqrt(2). [`eval_reference`] is the
/// term-by-term form it is tested against; [`eval_batch`] computes the same
/// numbers a batch at a time.
#[cfg(test)]
fn eval(t: &DiskTrial, s: &Sample) -> (f64, [f64; 8]) {
    let r = t.radius_of(s);
    let u = t.edge_u(r);
    let (e, g) = half_erfc_and_gauss(u);
    t.value_and_gradient(s, r, u, e, g)
}

/// Samples per batch of [`eval_batch`].
const BATCH: usize = 32;

/// [`eval`] on up to [`BATCH`] samples, in three passes: the radii and
/// the erfc variable (square roots and divisions, which the compiler
/// vectorises and the processor overlaps), the exponentials, then values
/// and gradients. Each number is computed as [`eval`] computes it.
#[inline]
fn eval_batch(t: &DiskTrial, chunk: &[Sample], out: &mut [(f64, [f64; 8]); BATCH]) {
    let n = chunk.len().min(BATCH);
    let mut r = [0.0; BATCH];
    let mut u = [0.0; BATCH];
    let mut tt = [0.0; BATCH];
    for (((r, u), tt), s) in r.iter_mut().zip(&mut u).zip(&mut tt).zip(&chunk[..n]) {
        *r = t.radius_of(s);
        *u = t.edge_u(*r);
        *tt = erfc_t(u.abs());
    }
    let mut g = [0.0; BATCH];
    for (g, &u) in g.iter_mut().zip(&u[..n]) {
        let z = u.abs();
        *g = (-z * z).exp();
    }
    for (i, (o, s)) in out.iter_mut().zip(&chunk[..n]).enumerate() {
        let e = half_erfc_from(u[i], tt[i], g[i]);
        *o = t.value_and_gradient(s, r[i], u[i], e, g[i]);
    }
}

impl DiskTrial {
    #[inline]
    fn radius_of(&self, s: &Sample) -> f64 {
        let dx = s.x - self.cx;
        let dy = s.y - self.cy;
        (dx * dx + dy * dy).sqrt()
    }

    /// (r - R) / (sqrt(2) s).
    #[inline]
    fn edge_u(&self, r: f64) -> f64 {
        (r - self.radius) * self.inv_k
    }

    /// The value and gradient given the sample's radius r, u, e = E(u)
    /// and g = exp(-u^2).
    #[inline]
    fn value_and_gradient(&self, s: &Sample, r: f64, u: f64, e: f64, g: f64) -> (f64, [f64; 8]) {
        let (dx, dy) = (s.x - self.cx, s.y - self.cy);
        let (px, py) = (s.x - self.ox, s.y - self.oy);
        let bg = self.b0 + self.bx * px + self.by * py;
        let one = 1.0 - self.depth * e;
        // bg a dE/du / k, dE/du = -exp(-u^2) / sqrt(pi)
        let c = -bg * self.depth * g * FRAC_1_SQRT_PI * self.inv_k;
        let c_r = if r > 1e-9 { c / r } else { 0.0 };
        (
            bg * one,
            [
                c_r * dx,
                c_r * dy,
                c,
                c * u * std::f64::consts::SQRT_2,
                -bg * e,
                one,
                one * px,
                one * py,
            ],
        )
    }
}

/// [`eval`] term by term, as the model's derivatives read (the reference
/// of its test).
#[cfg(test)]
fn eval_reference(p: &P, s: &Sample, ox: f64, oy: f64) -> (f64, [f64; 8]) {
    let (cx, cy, rr, sg, a, b0, bx, by) = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]);
    let dx = s.x - cx;
    let dy = s.y - cy;
    let r = (dx * dx + dy * dy).sqrt();
    let k = std::f64::consts::SQRT_2 * sg;
    let u = (r - rr) / k;
    let (e, g) = half_erfc_and_gauss(u);
    let de_du = -g * FRAC_1_SQRT_PI;
    let bg = b0 + bx * (s.x - ox) + by * (s.y - oy);
    let m = bg * (1.0 - a * e);
    // dm/dr = -bg a de/du / k
    let dm_dr = -bg * a * de_du / k;
    let (drx, dry) = if r > 1e-9 {
        (-dx / r, -dy / r)
    } else {
        (0.0, 0.0)
    };
    let one = 1.0 - a * e;
    (
        m,
        [
            dm_dr * drx,
            dm_dr * dry,
            bg * a * de_du / k,
            bg * a * de_du * u / sg,
            -bg * e,
            one,
            one * (s.x - ox),
            one * (s.y - oy),
        ],
    )
}

/// The disk fit's damping schedule: Marquardt scaling floored at 1e-12,
/// lambda x10 up and x0.3 down to 1e-9, 40 iterations of up to 10 trials.
const DISK_SCHEDULE: lm::Schedule = lm::Schedule {
    initial_lambda: 1e-3,
    raise: 10.0,
    relax: lm::Relax::MultiplyBy(0.3),
    min_lambda: 1e-9,
    max_iterations: 40,
    max_trials: 10,
    damping: lm::Damping::Scaled { floor: 1e-12 },
    factorization: lm::Factorization::Cholesky,
    acceptance: lm::Acceptance::NotWorse,
    cost_target: None,
};

/// The cost and the normal equations (J^T J, J^T r) of a model over the
/// window's samples, `model(chunk, out)` giving its value and gradient at
/// each sample of a chunk of up to [`BATCH`]: the one pass the disk and
/// the ellipse fits share. The sums run over the samples in order.
#[inline]
fn normal_sums<const N: usize>(
    samples: &[Sample],
    model: impl Fn(&[Sample], &mut [(f64, [f64; N]); BATCH]),
) -> (f64, lm::NormalEquations<Const<N>>) {
    let mut jtj = SMatrix::<f64, N, N>::zeros();
    let mut jtr = SVector::<f64, N>::zeros();
    let mut c = 0.0;
    let mut out = [(0.0, [0.0; N]); BATCH];
    for chunk in samples.chunks(BATCH) {
        model(chunk, &mut out);
        for (s, (m, g)) in chunk.iter().zip(&out) {
            let r = s.v - m;
            c += r * r;
            for i in 0..N {
                jtr[i] += g[i] * r;
                for j in i..N {
                    jtj[(i, j)] += g[i] * g[j];
                }
            }
        }
    }
    for i in 0..N {
        for j in 0..i {
            jtj[(i, j)] = jtj[(j, i)];
        }
    }
    (c, lm::NormalEquations { jtj, rhs: jtr })
}

/// The blurred-disk model on the window's samples, for [`lm::solve`].
struct DiskProblem<'a> {
    samples: &'a [Sample],
    /// The initial centre (the background plane's origin).
    origin: (f64, f64),
    r_init: f64,
}

impl lm::LeastSquares<U8> for DiskProblem<'_> {
    /// The normal equations come in the same pass as the cost (the
    /// Jacobian of an accepted trial is the next iteration's).
    type Eval = lm::NormalEquations<U8>;

    fn evaluate(&self, p: &P) -> (f64, lm::NormalEquations<U8>) {
        let (ox, oy) = self.origin;
        let t = DiskTrial::new(p, ox, oy);
        normal_sums(self.samples, |chunk, out| eval_batch(&t, chunk, out))
    }

    fn normal_equations(&self, _: &P, eval: lm::NormalEquations<U8>) -> lm::NormalEquations<U8> {
        eval
    }

    fn project(&self, q: &mut P) {
        q[3] = q[3].clamp(0.2, 0.5 * self.r_init + 3.0);
        q[2] = q[2].max(0.5);
    }

    /// 1e-4 px: two orders below the accuracy sought (0.015 px).
    fn converged(&self, s: &lm::Step<'_, U8>) -> bool {
        disk_step_converged(s.delta)
    }

    /// The same test before the step is tried: a step of the centre and
    /// radius below 1e-4 px is taken untried, which saves the last of the
    /// usual five evaluations (the fit ends at the same point; its rms
    /// residual is that of the point before the step).
    fn converged_untried(&self, _: &P, delta: &P) -> bool {
        disk_step_converged(delta)
    }
}

/// Whether a step of the disk fit moves the centre and the radius by less
/// than 1e-4 px.
fn disk_step_converged(delta: &P) -> bool {
    delta[0].hypot(delta[1]).max(delta[2].abs()) < 1e-4
}

/// The fits' starting background and depth: the request's background, and
/// the depth of the mean of the samples near the centre (all samples when
/// none is that near).
fn initial_levels(samples: &[Sample], req: &FitRequest, r_init: f64) -> (f64, f64) {
    let bg0 = req.background.max(1.0);
    let inner: Vec<f64> = samples
        .iter()
        .filter(|s| s.r0 < (r_init - 3.0).max(0.5 * r_init))
        .map(|s| s.v)
        .collect();
    let core = if inner.is_empty() {
        samples.iter().map(|s| s.v).sum::<f64>() / samples.len() as f64
    } else {
        inner.iter().sum::<f64>() / inner.len() as f64
    };
    (bg0, 1.0 - core / bg0)
}

fn lm_fit(samples: &[Sample], req: &FitRequest, r_init: f64) -> Result<DiskFit, FitFailure> {
    if samples.len() < 30 {
        return Err(FitFailure::TooFewPixels);
    }
    let (ox, oy) = (req.x_px, req.y_px);
    let (bg0, a0) = initial_levels(samples, req, r_init);
    let p0 = P::from_column_slice(&[ox, oy, r_init, 1.0, a0, bg0, 0.0, 0.0]);
    let problem = DiskProblem {
        samples,
        origin: (ox, oy),
        r_init,
    };
    let out = lm::solve(&problem, p0, &DISK_SCHEDULE);
    let (p, c, iterations) = (out.x, out.cost, out.iterations as u32);
    let dist = (p[0] - ox).hypot(p[1] - oy);
    if !p.iter().all(|v| v.is_finite()) || dist > 0.5 * r_init + 2.0 || p[2] > 2.0 * r_init + 3.0 {
        return Err(FitFailure::Diverged);
    }
    if (p[4] <= 0.0 && req.polarity == Polarity::Dark)
        || (p[4] >= 0.0 && req.polarity == Polarity::Light)
    {
        return Err(FitFailure::Singular);
    }
    Ok(DiskFit {
        x_px: p[0],
        y_px: p[1],
        radius_px: p[2],
        edge_sigma_px: p[3],
        depth: p[4],
        background: p[5] + p[6] * (p[0] - ox) + p[7] * (p[1] - oy),
        rms_residual: (c / samples.len() as f64).sqrt(),
        used_fraction: 1.0,
        excluded_sectors: 0,
        iterations,
    })
}

/// The fitted ellipse (a disk seen at an angle).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub(crate) struct EllipseFit {
    /// The ellipse's centre (not the image of the disk's centre under
    /// perspective: see [`crate::camera::homography::projected_centre`]).
    pub(crate) x_px: f64,
    pub(crate) y_px: f64,
    /// Semi-axis matrix A, symmetric positive definite: the edge is the
    /// centre + A u for unit vectors u.
    pub(crate) shape_px: [[f64; 2]; 2],
    pub(crate) edge_sigma_px: f64,
    pub(crate) depth: f64,
    pub(crate) background: f64,
    pub(crate) rms_residual: f64,
    pub(crate) used_fraction: f64,
    pub(crate) excluded_sectors: u32,
    pub(crate) iterations: u32,
}

impl EllipseFit {
    /// The radius of the disk of the same area, sqrt(a b).
    pub(crate) fn equivalent_radius_px(&self) -> f64 {
        let a = &self.shape_px;
        (a[0][0] * a[1][1] - a[0][1] * a[1][0]).abs().sqrt()
    }

    /// The semi-axes, major first.
    pub(crate) fn semi_axes_px(&self) -> (f64, f64) {
        let a = &self.shape_px;
        let m = 0.5 * (a[0][0] + a[1][1]);
        let d = (0.25 * (a[0][0] - a[1][1]).powi(2) + a[0][1] * a[1][0]).sqrt();
        (m + d, m - d)
    }

    /// The inverse shape B = A^-1 (`|B (p - centre)| = 1` on the edge).
    fn inverse_shape(&self) -> [[f64; 2]; 2] {
        inverse2(self.shape_px).unwrap_or([[0.0; 2]; 2])
    }
}

/// First-order signed distance from offset d to the ellipse |B d| = 1:
/// (rho - 1) rho / |B^2 d| with rho = |B d| (exact for a circle, good to
/// second order in the distance for an ellipse).
#[inline]
fn ellipse_distance(b: &[[f64; 2]; 2], dx: f64, dy: f64) -> f64 {
    let w = [b[0][0] * dx + b[0][1] * dy, b[1][0] * dx + b[1][1] * dy];
    let v = [
        b[0][0] * w[0] + b[0][1] * w[1],
        b[1][0] * w[0] + b[1][1] * w[1],
    ];
    let rho = w[0].hypot(w[1]);
    let n = v[0].hypot(v[1]);
    if n > 1e-12 {
        (rho - 1.0) * rho / n
    } else {
        -1.0 / (b[0][0].abs() + b[1][1].abs()).max(1e-12)
    }
}

impl EdgeFit for EllipseFit {
    fn edge_distance(&self, x: f64, y: f64) -> f64 {
        ellipse_distance(&self.inverse_shape(), x - self.x_px, y - self.y_px)
    }
    fn value(&self, x: f64, y: f64) -> f64 {
        let e =
            0.5 * erfc(self.edge_distance(x, y) / (std::f64::consts::SQRT_2 * self.edge_sigma_px));
        self.background * (1.0 - self.depth * e)
    }
    fn edge_sigma(&self) -> f64 {
        self.edge_sigma_px
    }
    fn rms(&self) -> f64 {
        self.rms_residual
    }
    fn with_usage(self, used_fraction: f64, excluded_sectors: u32) -> Self {
        EllipseFit {
            used_fraction,
            excluded_sectors,
            ..self
        }
    }
}

/// The ellipse of a uniform blob from its central second moments
/// `(mu_xx, mu_yy, mu_xy)` (a uniform ellipse of semi-axis matrix A has
/// covariance A^2 / 4), scaled to the equivalent radius `r_px`. None for
/// a degenerate blob.
pub(crate) fn moment_shape(cov: (f64, f64, f64), r_px: f64) -> Option<[[f64; 2]; 2]> {
    let (xx, yy, xy) = cov;
    let m = 0.5 * (xx + yy);
    let d = (0.25 * (xx - yy).powi(2) + xy * xy).sqrt();
    let (l1, l2) = (m + d, m - d);
    if !(l2 > 0.0 && l1.is_finite()) {
        return None;
    }
    // sqrt of the covariance: V diag(sqrt l) V^T, with V from the 2x2 eigen
    let (s1, s2) = (l1.sqrt(), l2.sqrt());
    let theta = 0.5 * (2.0 * xy).atan2(xx - yy);
    let (sn, cs) = theta.sin_cos();
    let a = [
        [s1 * cs * cs + s2 * sn * sn, (s1 - s2) * sn * cs],
        [(s1 - s2) * sn * cs, s1 * sn * sn + s2 * cs * cs],
    ];
    let k = r_px / (s1 * s2).sqrt();
    Some(scale2(a, k))
}

/// Fit a blurred ellipse: the model of [`fit_disk`] with the distance to a
/// circle replaced by the distance to an ellipse (first order, see
/// [`EllipseFit`]), ten unknowns. `shape` is the initial semi-axis matrix
/// ([`moment_shape`] of the blob). The same window, sectors and checks as
/// [`fit_disk`], in the elliptical radius of the initial ellipse; the
/// checks use the equivalent radius and the ellipse's bounding box, and an
/// ellipse thinner than 1:4 is refused.
pub(crate) fn fit_ellipse(
    img: &GrayImage,
    req: &FitRequest,
    shape: [[f64; 2]; 2],
    class: &dyn Fn(u32, u32) -> PixelClass,
) -> Result<EllipseFit, FitFailure> {
    let r_init = req.radius_px.max(1.5);
    let metric = Metric::new(shape, r_init).ok_or(FitFailure::Singular)?;
    let b0 = scale2(metric.m, 1.0 / r_init);
    fit_in_margins(
        r_init,
        |margin| {
            fit_window(img, req, class, margin, Some(&metric), &|used| {
                lm_fit_ellipse(used, req, r_init, b0)
            })
        },
        |f| {
            (f.equivalent_radius_px() - r_init).abs() <= 0.2 * r_init + 1.0
                && ellipse_within_extent(f, req)
                && f.semi_axes_px().1 >= 0.25 * f.semi_axes_px().0
                && f.excluded_sectors <= MAX_EXCLUDED_SECTORS
        },
    )
}

/// [`within_extent`] for an ellipse: its bounding box.
fn ellipse_within_extent(f: &EllipseFit, req: &FitRequest) -> bool {
    let a = &f.shape_px;
    let half = [a[0][0].hypot(a[0][1]), a[1][0].hypot(a[1][1])];
    within_extent([f.x_px, f.y_px], half, f.edge_sigma_px, req)
}

/// Parameters of the ellipse fit: cx, cy, b11, b12, b22 (B = A^-1), s, a,
/// b0, bx, by.
type P10 = SVector<f64, 10>;

/// The model and its gradient at one sample (see [`eval`] for the disk).
fn eval_ellipse(p: &P10, s: &Sample, ox: f64, oy: f64) -> (f64, [f64; 10]) {
    let (cx, cy, b11, b12, b22) = (p[0], p[1], p[2], p[3], p[4]);
    let (sg, a, b0, bx, by) = (p[5], p[6], p[7], p[8], p[9]);
    let (d1, d2) = (s.x - cx, s.y - cy);
    let w = [b11 * d1 + b12 * d2, b12 * d1 + b22 * d2];
    let v = [b11 * w[0] + b12 * w[1], b12 * w[0] + b22 * w[1]];
    let rho = w[0].hypot(w[1]);
    let n = v[0].hypot(v[1]).max(1e-12);
    let rho_s = rho.max(1e-12);
    let delta = (rho - 1.0) * rho / n;
    // d w / d theta and d v / d theta for theta = cx, cy, b11, b12, b22
    let dw = [[-b11, -b12], [-b12, -b22], [d1, 0.0], [d2, d1], [0.0, d2]];
    // dB/dtheta w for the shape parameters (0 for the centre)
    let dbw = [
        [0.0, 0.0],
        [0.0, 0.0],
        [w[0], 0.0],
        [w[1], w[0]],
        [0.0, w[1]],
    ];
    let mut ddelta = [0.0; 5];
    for k in 0..5 {
        let dv = [
            b11 * dw[k][0] + b12 * dw[k][1] + dbw[k][0],
            b12 * dw[k][0] + b22 * dw[k][1] + dbw[k][1],
        ];
        let drho = (w[0] * dw[k][0] + w[1] * dw[k][1]) / rho_s;
        let dn = (v[0] * dv[0] + v[1] * dv[1]) / n;
        ddelta[k] = ((2.0 * rho - 1.0) * drho - delta * dn) / n;
    }
    let k = std::f64::consts::SQRT_2 * sg;
    let u = delta / k;
    let (e, g) = half_erfc_and_gauss(u);
    let de_du = -g * FRAC_1_SQRT_PI;
    let bg = b0 + bx * (s.x - ox) + by * (s.y - oy);
    let m = bg * (1.0 - a * e);
    let dm_ddelta = -bg * a * de_du / k;
    let one = 1.0 - a * e;
    let mut grad = [0.0; 10];
    for i in 0..5 {
        grad[i] = dm_ddelta * ddelta[i];
    }
    grad[5] = bg * a * de_du * u / sg;
    grad[6] = -bg * e;
    grad[7] = one;
    grad[8] = one * (s.x - ox);
    grad[9] = one * (s.y - oy);
    (m, grad)
}

/// The blurred-ellipse model on the window's samples.
struct EllipseProblem<'a> {
    samples: &'a [Sample],
    origin: (f64, f64),
    r_init: f64,
}

impl lm::LeastSquares<U10> for EllipseProblem<'_> {
    type Eval = lm::NormalEquations<U10>;

    fn evaluate(&self, p: &P10) -> (f64, lm::NormalEquations<U10>) {
        let (ox, oy) = self.origin;
        normal_sums(self.samples, |chunk, out| {
            for (o, s) in out.iter_mut().zip(chunk) {
                *o = eval_ellipse(p, s, ox, oy);
            }
        })
    }

    fn normal_equations(
        &self,
        _: &P10,
        eval: lm::NormalEquations<U10>,
    ) -> lm::NormalEquations<U10> {
        eval
    }

    fn project(&self, q: &mut P10) {
        q[5] = q[5].clamp(0.2, 0.5 * self.r_init + 3.0);
    }

    /// B must stay positive definite.
    fn admissible(&self, q: &P10) -> bool {
        q[2] > 0.0 && q[4] > 0.0 && q[2] * q[4] - q[3] * q[3] > 0.0
    }

    /// 1e-4 px in the centre and in the semi-axes (dA = -A dB A).
    fn converged(&self, s: &lm::Step<'_, U10>) -> bool {
        let r2 = self.r_init * self.r_init;
        let shape = s.delta[2].abs().max(s.delta[3].abs()).max(s.delta[4].abs()) * r2;
        s.delta[0].hypot(s.delta[1]).max(shape) < 1e-4
    }
}

fn lm_fit_ellipse(
    samples: &[Sample],
    req: &FitRequest,
    r_init: f64,
    b_init: [[f64; 2]; 2],
) -> Result<EllipseFit, FitFailure> {
    if samples.len() < 40 {
        return Err(FitFailure::TooFewPixels);
    }
    let (ox, oy) = (req.x_px, req.y_px);
    let (bg0, a0) = initial_levels(samples, req, r_init);
    let p0 = P10::from_column_slice(&[
        ox,
        oy,
        b_init[0][0],
        0.5 * (b_init[0][1] + b_init[1][0]),
        b_init[1][1],
        1.0,
        a0,
        bg0,
        0.0,
        0.0,
    ]);
    let problem = EllipseProblem {
        samples,
        origin: (ox, oy),
        r_init,
    };
    let out = lm::solve(&problem, p0, &DISK_SCHEDULE);
    let (p, c, iterations) = (out.x, out.cost, out.iterations as u32);
    let shape = inverse2([[p[2], p[3]], [p[3], p[4]]]).ok_or(FitFailure::Singular)?;
    let f = EllipseFit {
        x_px: p[0],
        y_px: p[1],
        shape_px: shape,
        edge_sigma_px: p[5],
        depth: p[6],
        background: p[7] + p[8] * (p[0] - ox) + p[9] * (p[1] - oy),
        rms_residual: (c / samples.len() as f64).sqrt(),
        used_fraction: 1.0,
        excluded_sectors: 0,
        iterations,
    };
    let dist = (p[0] - ox).hypot(p[1] - oy);
    if !p.iter().all(|v| v.is_finite())
        || dist > 0.5 * r_init + 2.0
        || f.semi_axes_px().0 > 2.0 * r_init + 3.0
    {
        return Err(FitFailure::Diverged);
    }
    if (p[6] <= 0.0 && req.polarity == Polarity::Dark)
        || (p[6] >= 0.0 && req.polarity == Polarity::Light)
    {
        return Err(FitFailure::Singular);
    }
    Ok(f)
}

/// Background-subtracted grey-weighted centroid over a disk of radius
/// `radius_px` around (x, y): weights `max(0, background - v)` for dark
/// targets. Simple, and biased where something else dark is in the window.
pub(crate) fn weighted_centroid(
    img: &GrayImage,
    x: f64,
    y: f64,
    radius_px: f64,
    background: f64,
    polarity: Polarity,
) -> Option<(f64, f64)> {
    let (w, h) = img.dimensions();
    let x0 = (x - radius_px).floor().max(0.0) as u32;
    let y0 = (y - radius_px).floor().max(0.0) as u32;
    let x1 = ((x + radius_px).ceil() as i64 + 1).clamp(0, w as i64) as u32;
    let y1 = ((y + radius_px).ceil() as i64 + 1).clamp(0, h as i64) as u32;
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for yy in y0..y1 {
        for xx in x0..x1 {
            if (xx as f64 - x).hypot(yy as f64 - y) > radius_px {
                continue;
            }
            let v = img.get_pixel(xx, yy)[0] as f64;
            let wgt = match polarity {
                Polarity::Dark => (background - v).max(0.0),
                Polarity::Light => (v - background).max(0.0),
            };
            sw += wgt;
            sx += wgt * xx as f64;
            sy += wgt * yy as f64;
        }
    }
    (sw > 0.0).then(|| (sx / sw, sy / sw))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sectors_without_the_arctangent_are_the_arctangent_s() {
        // pixel offsets from fractional and whole centres, the axes and
        // the origin included
        let mut n = 0;
        for (cx, cy) in [
            (0.0, 0.0),
            (0.25, 0.75),
            (0.5, 0.0),
            (0.0, 0.5),
            (0.123, 0.877),
        ] {
            for y in -60..=60 {
                for x in -60..=60 {
                    let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                    assert_eq!(
                        sector_of(dx, dy),
                        sector_of_reference(dx, dy),
                        "({dx}, {dy})"
                    );
                    n += 1;
                }
            }
        }
        assert_eq!(n, 5 * 121 * 121);
        // just off every boundary, both sides
        for k in 0..SECTORS {
            let ang = (k as f64 * 10.0).to_radians() + std::f64::consts::PI;
            for eps in [1e-9, -1e-9] {
                let (dy, dx) = (ang + eps).sin_cos();
                assert_eq!(
                    sector_of(dx, dy),
                    sector_of_reference(dx, dy),
                    "k {k} eps {eps}"
                );
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn the_fast_sector_is_the_arctangent_s(dx in -100.0..100.0f64, dy in -100.0..100.0f64) {
            proptest::prop_assert_eq!(sector_of(dx, dy), sector_of_reference(dx, dy));
        }
    }

    proptest::proptest! {
        /// The inner loop's factored gradient is the model's derivative
        /// term by term, at any centre, radius, edge width, depth and
        /// background plane, on and off the edge.
        #[test]
        fn the_fast_disk_model_is_the_term_by_term_one(
            cx in -3.0..3.0f64, cy in -3.0..3.0f64, radius in 1.0..40.0f64,
            sigma in 0.2..5.0f64, depth in -1.0..1.0f64, b0 in 1.0..250.0f64,
            bx in -2.0..2.0f64, by in -2.0..2.0f64,
            sx in -50.0..50.0f64, sy in -50.0..50.0f64, v in 0.0..255.0f64,
        ) {
            let p = P::from_column_slice(&[cx, cy, radius, sigma, depth, b0, bx, by]);
            let (ox, oy) = (0.4, -0.7);
            let s = Sample { x: sx, y: sy, v, sector: 0, r0: 0.0 };
            let (m, g) = eval(&DiskTrial::new(&p, ox, oy), &s);
            let (m_ref, g_ref) = eval_reference(&p, &s, ox, oy);
            proptest::prop_assert!((m - m_ref).abs() <= 1e-12 * m_ref.abs().max(1.0));
            let scale = g_ref.iter().fold(1e-300f64, |a, b| a.max(b.abs()));
            for (a, b) in g.iter().zip(&g_ref) {
                proptest::prop_assert!((a - b).abs() <= 1e-12 * scale, "{:?} vs {:?}", g, g_ref);
            }
        }
    }

    #[test]
    fn the_batched_disk_model_is_the_per_sample_one_bit_for_bit() {
        // 75 samples on and off the edge: two whole batches and a partial one
        let p = P::from_column_slice(&[0.3, -0.2, 12.0, 1.1, 0.8, 190.0, 0.1, -0.05]);
        let t = DiskTrial::new(&p, 0.4, -0.7);
        let samples: Vec<Sample> = (0..75)
            .map(|i| {
                let (a, rad) = (i as f64 * 0.37, 7.0 + 0.13 * i as f64);
                Sample {
                    x: rad * a.cos(),
                    y: rad * a.sin(),
                    v: 100.0 + i as f64,
                    sector: 0,
                    r0: 0.0,
                }
            })
            .collect();
        let mut out = [(0.0, [0.0; 8]); BATCH];
        let mut n = 0;
        for chunk in samples.chunks(BATCH) {
            eval_batch(&t, chunk, &mut out);
            for (o, s) in out.iter().zip(chunk) {
                assert_eq!(*o, eval(&t, s));
                n += 1;
            }
        }
        assert_eq!(n, 75);
    }

    #[test]
    fn erfc_matches_known_values() {
        // reference values (Abramowitz & Stegun table 7.1)
        for (x, want) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122),
            (1.0, 0.157_299_207),
            (2.0, 0.004_677_735),
            (-1.0, 1.842_700_793),
        ] {
            assert!((erfc(x) - want).abs() < 2e-7, "erfc({x}) = {}", erfc(x));
        }
    }

    #[test]
    fn one_exp_erfc_matches_the_reference() {
        let mut worst: f64 = 0.0;
        for i in -4000..=4000 {
            let u = i as f64 * 1e-3;
            let (h, g) = half_erfc_and_gauss(u);
            worst = worst.max((2.0 * h - erfc(u)).abs());
            assert!((g - (-u * u).exp()).abs() < 1e-15);
        }
        assert!(worst < 2e-7, "worst {worst}");
    }

    /// A blurred disk rendered exactly from the model itself: the fit must
    /// recover it to numerical precision (a test of the Jacobian and solver).
    #[test]
    fn recovers_the_model_exactly() {
        let (cx, cy, rr, sg) = (30.37, 28.81, 11.3, 1.05);
        let img = GrayImage::from_fn(64, 60, |x, y| {
            let r = (x as f64 - cx).hypot(y as f64 - cy);
            let bg = 180.0 + 0.3 * x as f64;
            let e = 0.5 * erfc((r - rr) / (std::f64::consts::SQRT_2 * sg));
            image::Luma([(bg * (1.0 - 0.85 * e)).round() as u8])
        });
        let req = FitRequest {
            x_px: 30.0,
            y_px: 29.0,
            radius_px: 11.0,
            background: 190.0,
            noise_sigma: 1.0,
            polarity: Polarity::Dark,
            blob_extent_px: None,
        };
        let f = fit_disk(&img, &req, &|_, _| PixelClass::Background).unwrap();
        // quantisation to integers is the only error: well below 0.005 px
        assert!(
            (f.x_px - cx).abs() < 0.005 && (f.y_px - cy).abs() < 0.005,
            "{f:?}"
        );
        assert!((f.radius_px - rr).abs() < 0.02, "{f:?}");
        assert_eq!(f.excluded_sectors, 0);
    }

    /// The extent check: a disk the blob could not have come from (the
    /// blob's extent is smaller than the fitted disk by more than the
    /// threshold's shrinkage) is refused; the true extent is accepted. On
    /// the real `building-frame` sequence, fits stretched into the dark edge
    /// of a target's small white patch were caught only by this check (see
    /// `tests/detect.rs`, `real_building_frame_fits_keep_the_dot_size`).
    #[test]
    fn a_fit_beyond_the_blob_extent_is_refused() {
        let (cx, cy, rr, sg) = (40.3, 38.6, 10.6, 1.0);
        let img = GrayImage::from_fn(80, 80, |x, y| {
            let r = (x as f64 - cx).hypot(y as f64 - cy);
            let e = 0.5 * erfc((r - rr) / (std::f64::consts::SQRT_2 * sg));
            image::Luma([(200.0 * (1.0 - 0.96 * e)).round() as u8])
        });
        // pixel-centre extent of the thresholded blob (below 100)
        let mut ext = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for (x, y, p) in img.enumerate_pixels() {
            if p[0] < 100 {
                ext = [
                    ext[0].min(x as f64),
                    ext[1].min(y as f64),
                    ext[2].max(x as f64),
                    ext[3].max(y as f64),
                ];
            }
        }
        let mut req = FitRequest {
            x_px: cx + 0.4,
            y_px: cy - 0.3,
            radius_px: rr,
            background: 200.0,
            noise_sigma: 1.0,
            polarity: Polarity::Dark,
            blob_extent_px: Some(ext),
        };
        let f = fit_disk(&img, &req, &|_, _| PixelClass::Background).unwrap();
        assert!((f.x_px - cx).abs() < 0.01 && (f.y_px - cy).abs() < 0.01);
        // a blob 4 px shorter at the bottom cannot hold this disk
        req.blob_extent_px = Some([ext[0], ext[1], ext[2], ext[3] - 4.0]);
        assert_eq!(
            fit_disk(&img, &req, &|_, _| PixelClass::Background),
            Err(FitFailure::Inconsistent)
        );
    }

    /// The ellipse model's analytic gradient against central differences.
    #[test]
    fn ellipse_gradient_matches_finite_differences() {
        let p =
            P10::from_column_slice(&[30.2, 28.7, 0.085, 0.012, 0.072, 1.1, 0.8, 190.0, 0.3, -0.2]);
        for (x, y) in [(41.0, 30.0), (25.0, 17.0), (33.0, 40.0), (19.0, 29.0)] {
            let s = Sample {
                x,
                y,
                v: 0.0,
                sector: 0,
                r0: 0.0,
            };
            let (_, g) = eval_ellipse(&p, &s, 30.0, 29.0);
            for i in 0..10 {
                let h = 1e-6 * p[i].abs().max(1e-3);
                let (mut a, mut b) = (p, p);
                a[i] += h;
                b[i] -= h;
                let fd = (eval_ellipse(&a, &s, 30.0, 29.0).0 - eval_ellipse(&b, &s, 30.0, 29.0).0)
                    / (2.0 * h);
                let tol = 1e-5 * (1.0 + fd.abs());
                assert!(
                    (g[i] - fd).abs() < tol,
                    "({x},{y}) param {i}: {} vs {fd}",
                    g[i]
                );
            }
        }
    }

    /// A blurred ellipse rendered from the model itself is recovered, the
    /// shape included; a circle by the same fit too.
    #[test]
    fn recovers_an_ellipse_exactly() {
        let (cx, cy) = (31.37, 29.61);
        let a = [[13.1, 1.4], [1.4, 10.2]];
        let b = inverse2(a).unwrap();
        let img = GrayImage::from_fn(64, 60, |x, y| {
            let d = ellipse_distance(&b, x as f64 - cx, y as f64 - cy);
            let bg = 180.0 + 0.3 * x as f64;
            let e = 0.5 * erfc(d / (std::f64::consts::SQRT_2 * 1.05));
            image::Luma([(bg * (1.0 - 0.85 * e)).round() as u8])
        });
        let req = FitRequest {
            x_px: 31.0,
            y_px: 30.0,
            radius_px: 11.5,
            background: 190.0,
            noise_sigma: 1.0,
            polarity: Polarity::Dark,
            blob_extent_px: None,
        };
        let shape0 = moment_shape((40.0, 28.0, 3.0), 11.5).unwrap();
        let f = fit_ellipse(&img, &req, shape0, &|_, _| PixelClass::Background).unwrap();
        assert!(
            (f.x_px - cx).abs() < 0.005 && (f.y_px - cy).abs() < 0.005,
            "{f:?}"
        );
        for (got, want) in f.shape_px.iter().flatten().zip(a.iter().flatten()) {
            assert!((got - want).abs() < 0.03, "{f:?}");
        }
        let (ma, mi) = f.semi_axes_px();
        assert!(ma > mi && (ma * mi).sqrt() - f.equivalent_radius_px() < 1e-9);
        // a disk: the ellipse fit finds it round
        let (dx, dy, rr) = (30.37, 28.81, 11.3);
        let img = GrayImage::from_fn(64, 60, |x, y| {
            let r = (x as f64 - dx).hypot(y as f64 - dy);
            let e = 0.5 * erfc((r - rr) / (std::f64::consts::SQRT_2 * 1.05));
            image::Luma([(185.0 * (1.0 - 0.85 * e)).round() as u8])
        });
        let req = FitRequest {
            x_px: 30.0,
            y_px: 29.0,
            radius_px: 11.0,
            ..req
        };
        let f = fit_ellipse(&img, &req, [[11.0, 0.0], [0.0, 11.0]], &|_, _| {
            PixelClass::Background
        })
        .unwrap();
        assert!((f.x_px - dx).abs() < 0.005 && (f.y_px - dy).abs() < 0.005);
        let (ma, mi) = f.semi_axes_px();
        assert!(
            (ma - rr).abs() < 0.03 && (mi - rr).abs() < 0.03,
            "{ma} {mi}"
        );
    }

    #[test]
    fn moment_shape_of_a_uniform_ellipse() {
        // semi-axes 12 and 8 at 30 deg: covariance A^2 / 4
        let (s, c) = 30f64.to_radians().sin_cos();
        let (a, b) = (12.0, 8.0);
        let xx = (a * a * c * c + b * b * s * s) / 4.0;
        let yy = (a * a * s * s + b * b * c * c) / 4.0;
        let xy = (a * a - b * b) * s * c / 4.0;
        let m = moment_shape((xx, yy, xy), (a * b).sqrt()).unwrap();
        let want = [
            [a * c * c + b * s * s, (a - b) * s * c],
            [(a - b) * s * c, a * s * s + b * c * c],
        ];
        for i in 0..2 {
            for j in 0..2 {
                assert!((m[i][j] - want[i][j]).abs() < 1e-9, "{m:?} {want:?}");
            }
        }
        assert!(moment_shape((1.0, -1.0, 0.0), 3.0).is_none());
    }
}
