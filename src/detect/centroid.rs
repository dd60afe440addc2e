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
use nalgebra::{SMatrix, SVector, U8};

/// The fitted disk.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DiskFit {
    pub x_px: f64,
    pub y_px: f64,
    pub radius_px: f64,
    /// Edge blur sigma (includes the pixel's own extent, about 0.29 px).
    pub edge_sigma_px: f64,
    /// Depth: 1 - disk level / background (dark); negative for light disks.
    pub depth: f64,
    /// Background grey level at the centre.
    pub background: f64,
    /// RMS residual of the fit, grey levels.
    pub rms_residual: f64,
    /// Pixels used / window pixels.
    pub used_fraction: f64,
    /// Number of 10-degree sectors left out (bars, neighbours).
    pub excluded_sectors: u32,
    pub iterations: u32,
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
pub const MAX_EXCLUDED_SECTORS: u32 = 24;

/// erfc with the Numerical Recipes Chebyshev approximation (relative error
/// below 1.2e-7 everywhere).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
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
pub fn half_erfc_and_gauss(u: f64) -> (f64, f64) {
    let z = u.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let g = (-z * z).exp();
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let h = 0.5 * poly * g;
    (if u >= 0.0 { h } else { 1.0 - h }, g)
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
    let mut last = Err(FitFailure::Inconsistent);
    for margin in [5.0_f64.max(0.35 * r_init), 3.0] {
        let f = fit_disk_window(img, req, class, margin);
        match f {
            Ok(f)
                if (f.radius_px - r_init).abs() <= 0.2 * r_init + 1.0
                    && within_extent(&f, req)
                    && f.excluded_sectors <= MAX_EXCLUDED_SECTORS =>
            {
                return Ok(f)
            }
            Ok(_) => last = Err(FitFailure::Inconsistent),
            Err(e) => last = Err(e),
        }
    }
    last
}

/// Whether the fitted disk lies within the blob's extent (see [`fit_disk`]).
fn within_extent(f: &DiskFit, req: &FitRequest) -> bool {
    let Some([x0, y0, x1, y1]) = req.blob_extent_px else {
        return true;
    };
    let tol = 1.0 + 1.5 * f.edge_sigma_px;
    f.x_px - f.radius_px >= x0 - tol
        && f.y_px - f.radius_px >= y0 - tol
        && f.x_px + f.radius_px <= x1 + tol
        && f.y_px + f.radius_px <= y1 + tol
}

/// +1 for dark targets, -1 for light ones: the sign that makes "darker
/// than the background" positive.
fn polarity_sign(p: Polarity) -> f64 {
    match p {
        Polarity::Dark => 1.0,
        Polarity::Light => -1.0,
    }
}

/// The 10-degree sector of the direction (dx, dy).
fn sector_of(dx: f64, dy: f64) -> usize {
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
}

/// The window of `margin` px around the requested disk and its samples.
fn window_samples(
    img: &GrayImage,
    req: &FitRequest,
    class: &dyn Fn(u32, u32) -> PixelClass,
    margin: f64,
) -> Window {
    let (w, h) = img.dimensions();
    let r_init = req.radius_px.max(1.5);
    let reach = r_init + margin;
    let x0 = (req.x_px - reach).floor().max(0.0) as u32;
    let y0 = (req.y_px - reach).floor().max(0.0) as u32;
    let x1 = ((req.x_px + reach).ceil() as i64 + 1).clamp(0, w as i64) as u32;
    let y1 = ((req.y_px + reach).ceil() as i64 + 1).clamp(0, h as i64) as u32;
    let (ww, wh) = ((x1 - x0) as usize, (y1 - y0) as usize);
    // foreign pixels, dilated by 2 (their blurred edges are not background)
    let mut foreign = vec![false; ww * wh];
    let mut own_far = [false; SECTORS];
    let mut foreign_near = [false; SECTORS];
    for y in y0..y1 {
        for x in x0..x1 {
            let dx = x as f64 - req.x_px;
            let dy = y as f64 - req.y_px;
            let r0 = (dx * dx + dy * dy).sqrt();
            // only pixels that can matter: within 3 px of the samples
            if r0 > reach + 3.0 || r0 < r_init - 7.5 {
                continue;
            }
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
                }
                PixelClass::Own if r0 > r_init + 2.0 => own_far[sector_of(dx, dy)] = true,
                _ => {}
            }
        }
    }
    let mut all = Vec::with_capacity(ww * wh);
    for y in y0..y1 {
        for x in x0..x1 {
            let dx = x as f64 - req.x_px;
            let dy = y as f64 - req.y_px;
            let r0 = (dx * dx + dy * dy).sqrt();
            // the deep interior says little about the centre: keep a ring of
            // 4.5 px inside the edge (enough for the depth)
            if r0 > reach
                || r0 < r_init - 4.5
                || foreign[(y - y0) as usize * ww + (x - x0) as usize]
            {
                continue;
            }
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
    let Window {
        samples: all,
        pixels: window,
        own_far,
        foreign_near,
    } = window_samples(img, req, class, margin);
    let sign = polarity_sign(req.polarity);
    let (mut excluded, contrast) = ring_exclusions(&all, req, margin, &own_far, &foreign_near);
    let dilate = |ex: &[bool; SECTORS]| {
        let mut out = *ex;
        for k in 0..SECTORS {
            if ex[k] {
                out[(k + 1) % SECTORS] = true;
                out[(k + SECTORS - 1) % SECTORS] = true;
            }
        }
        out
    };
    let mut excl = dilate(&excluded);
    let inner = (r_init - 3.0).max(0.0);
    let mut fit = None;
    for pass in 0..2 {
        let used: Vec<Sample> = all
            .iter()
            .copied()
            .filter(|s| !(excl[s.sector as usize] && s.r0 > inner))
            .collect();
        let f = lm_fit(&used, req, r_init)?;
        let n_excl = excl.iter().filter(|&&e| e).count() as u32;
        let result = DiskFit {
            used_fraction: used.len() as f64 / window,
            excluded_sectors: n_excl,
            ..f
        };
        fit = Some(result);
        if pass == 1 {
            break;
        }
        // residual check per sector, on the edge ring
        let mut res_sum = [0.0f64; SECTORS];
        let mut res_n = [0u32; SECTORS];
        for s in &used {
            let r = (s.x - result.x_px).hypot(s.y - result.y_px);
            if (r - result.radius_px).abs() < 3.0 * result.edge_sigma_px + 1.5 {
                let m = model_value(&result, s.x, s.y);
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
            let noise = req.noise_sigma.max(result.rms_residual) / (res_n[k] as f64).sqrt();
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
    fit.ok_or(FitFailure::Diverged)
}

/// Parameters: cx, cy, R, s, a, b0, bx, by (background plane about the
/// initial centre).
type P = SVector<f64, 8>;

fn model_value(f: &DiskFit, x: f64, y: f64) -> f64 {
    // the background plane is not kept in DiskFit; the residual check uses
    // the local level, which is what matters at the edge
    let r = (x - f.x_px).hypot(y - f.y_px);
    let e = 0.5 * erfc((r - f.radius_px) / (std::f64::consts::SQRT_2 * f.edge_sigma_px));
    f.background * (1.0 - f.depth * e)
}

fn eval(p: &P, s: &Sample, ox: f64, oy: f64) -> (f64, [f64; 8]) {
    let (cx, cy, rr, sg, a, b0, bx, by) = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]);
    let dx = s.x - cx;
    let dy = s.y - cy;
    let r = (dx * dx + dy * dy).sqrt();
    let k = std::f64::consts::SQRT_2 * sg;
    let u = (r - rr) / k;
    // one exp for the value and the slope (the fit's inner loop)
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
        let mut jtj = SMatrix::<f64, 8, 8>::zeros();
        let mut jtr = P::zeros();
        let mut c = 0.0;
        for s in self.samples {
            let (m, g) = eval(p, s, ox, oy);
            let r = s.v - m;
            c += r * r;
            for i in 0..8 {
                jtr[i] += g[i] * r;
                for j in i..8 {
                    jtj[(i, j)] += g[i] * g[j];
                }
            }
        }
        for i in 0..8 {
            for j in 0..i {
                jtj[(i, j)] = jtj[(j, i)];
            }
        }
        (c, lm::NormalEquations { jtj, rhs: jtr })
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
        s.delta[0].hypot(s.delta[1]).max(s.delta[2].abs()) < 1e-4
    }
}

fn lm_fit(samples: &[Sample], req: &FitRequest, r_init: f64) -> Result<DiskFit, FitFailure> {
    if samples.len() < 30 {
        return Err(FitFailure::TooFewPixels);
    }
    let (ox, oy) = (req.x_px, req.y_px);
    let bg0 = req.background.max(1.0);
    // initial depth from the darkest (brightest) samples near the centre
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
    let a0 = 1.0 - core / bg0;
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

/// Background-subtracted grey-weighted centroid over a disk of radius
/// `radius_px` around (x, y): weights `max(0, background - v)` for dark
/// targets. Simple, and biased where something else dark is in the window.
pub fn weighted_centroid(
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
}
