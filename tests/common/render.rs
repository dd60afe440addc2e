//! A small, accurate renderer of blurred disks and bars for detection tests
//! (the full digital twin lives in src/synth; this one has no dependencies
//! on it). Disks are rendered from the exact radial profile of a disk
//! convolved with a Gaussian (numerical integral of the Rice density), bars
//! from the exact blurred-rectangle product of normal CDFs; both are
//! integrated over each pixel's area on a 4 x 4 grid (the blurred image is
//! smooth, so that grid is exact to ~1e-5). Illumination is multiplicative,
//! noise Gaussian, then quantised to 8 bits.
#![allow(dead_code)]

use image::GrayImage;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

#[derive(Clone, Debug)]
pub struct Disk {
    pub x: f64,
    pub y: f64,
    pub r: f64,
    /// Reflectance (0 = black, 1 = background).
    pub reflectance: f64,
}

#[derive(Clone, Debug)]
pub struct Bar {
    /// Start point (e.g. a disk centre), direction angle, length, half width.
    pub x: f64,
    pub y: f64,
    pub angle: f64,
    pub length: f64,
    pub half_width: f64,
    pub reflectance: f64,
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub width: u32,
    pub height: u32,
    /// Background grey level at the left edge.
    pub background: f64,
    /// Illumination falls by this fraction from left to right (0.2 = 20 %).
    pub gradient: f64,
    pub blur_sigma: f64,
    pub noise_sigma: f64,
    pub seed: u64,
    pub disks: Vec<Disk>,
    pub bars: Vec<Bar>,
}

impl Scene {
    pub fn new(width: u32, height: u32) -> Self {
        Scene {
            width,
            height,
            background: 200.0,
            gradient: 0.0,
            blur_sigma: 1.0,
            noise_sigma: 0.0,
            seed: 1,
            disks: Vec::new(),
            bars: Vec::new(),
        }
    }
}

/// c[0] + t (c[1] + t (c[2] + ...)), innermost first: the operations of
/// the nested form in its order (rustfmt takes seconds on the nested form).
fn horner(t: f64, c: &[f64]) -> f64 {
    let (last, rest) = c.split_last().expect("coefficients");
    rest.iter().rev().fold(*last, |p, &ci| ci + t * p)
}

/// exp(-x) I0(x), Abramowitz & Stegun 9.8.1 / 9.8.2.
fn i0e(x: f64) -> f64 {
    let ax = x.abs();
    if ax < 3.75 {
        let t = (x / 3.75).powi(2);
        let i0 = 1.0
            + t * horner(
                t,
                &[
                    3.515_622_9,
                    3.089_942_4,
                    1.206_749_2,
                    0.265_973_2,
                    0.036_076_8,
                    0.004_581_3,
                ],
            );
        i0 * (-ax).exp()
    } else {
        let t = 3.75 / ax;
        let c = [
            0.398_942_28,
            0.013_285_92,
            0.002_253_19,
            -0.001_575_65,
            0.009_162_81,
            -0.020_577_06,
            0.026_355_37,
            -0.016_476_33,
            0.003_923_77,
        ];
        horner(t, &c) / ax.sqrt()
    }
}

/// Normal CDF via erfc.
fn phi(x: f64) -> f64 {
    0.5 * modecap::detect::centroid::erfc(-x / std::f64::consts::SQRT_2)
}

/// Radial profile of a disk of radius `r` blurred by `s`: a table of the
/// covered fraction at distance d from the centre.
struct Profile {
    d0: f64,
    step: f64,
    v: Vec<f64>,
    r: f64,
    s: f64,
}

impl Profile {
    fn new(r: f64, s: f64) -> Self {
        let d0 = (r - 8.0 * s).max(0.0);
        let d1 = r + 8.0 * s;
        let step = 0.01;
        let n = ((d1 - d0) / step).ceil() as usize + 2;
        let mut v = Vec::with_capacity(n);
        for k in 0..n {
            let d = d0 + k as f64 * step;
            // integral over rho in [0, r] of rho/s^2 exp(-(rho-d)^2/2s^2) I0e(rho d / s^2)
            let a = (d - 9.0 * s).max(0.0);
            let b = r.min(d + 9.0 * s);
            let val = if b <= a {
                0.0
            } else {
                let m = 200;
                let h = (b - a) / m as f64;
                let f = |rho: f64| {
                    rho / (s * s)
                        * (-(rho - d).powi(2) / (2.0 * s * s)).exp()
                        * i0e(rho * d / (s * s))
                };
                let mut acc = f(a) + f(b);
                for i in 1..m {
                    acc += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
                }
                acc * h / 3.0
            };
            v.push(val.clamp(0.0, 1.0));
        }
        Profile { d0, step, v, r, s }
    }

    fn at(&self, d: f64) -> f64 {
        if d < self.d0 {
            return 1.0;
        }
        if d > self.r + 8.0 * self.s {
            return 0.0;
        }
        let t = (d - self.d0) / self.step;
        let i = t.floor() as usize;
        let f = t - i as f64;
        let a = self.v[i.min(self.v.len() - 1)];
        let b = self.v[(i + 1).min(self.v.len() - 1)];
        a + (b - a) * f
    }
}

/// The noise-free float image (grey levels).
pub fn render_float(sc: &Scene) -> Vec<f64> {
    let (w, h) = (sc.width as usize, sc.height as usize);
    let s = sc.blur_sigma.max(1e-3);
    let mut dark = vec![0.0f64; w * h];
    const SUB: usize = 4;
    let offs: Vec<f64> = (0..SUB)
        .map(|i| (i as f64 + 0.5) / SUB as f64 - 0.5)
        .collect();
    for disk in &sc.disks {
        let prof = Profile::new(disk.r, s);
        let reach = disk.r + 8.0 * s + 1.0;
        let x0 = (disk.x - reach).floor().max(0.0) as usize;
        let x1 = ((disk.x + reach).ceil() as usize + 1).min(w);
        let y0 = (disk.y - reach).floor().max(0.0) as usize;
        let y1 = ((disk.y + reach).ceil() as usize + 1).min(h);
        for y in y0..y1 {
            for x in x0..x1 {
                let mut acc = 0.0;
                for oy in &offs {
                    for ox in &offs {
                        acc += prof.at((x as f64 + ox - disk.x).hypot(y as f64 + oy - disk.y));
                    }
                }
                let c = acc / (SUB * SUB) as f64 * (1.0 - disk.reflectance);
                let p = &mut dark[y * w + x];
                // the strongest object wins (light objects have c < 0)
                if c.abs() > p.abs() {
                    *p = c;
                }
            }
        }
    }
    for bar in &sc.bars {
        let (sn, cs) = bar.angle.sin_cos();
        let ex = bar.x + bar.length * cs;
        let ey = bar.y + bar.length * sn;
        let reach = bar.half_width + 6.0 * s + 1.0;
        let x0 = (bar.x.min(ex) - reach).floor().max(0.0) as usize;
        let x1 = ((bar.x.max(ex) + reach).ceil() as usize + 1).min(w);
        let y0 = (bar.y.min(ey) - reach).floor().max(0.0) as usize;
        let y1 = ((bar.y.max(ey) + reach).ceil() as usize + 1).min(h);
        for y in y0..y1 {
            for x in x0..x1 {
                let mut acc = 0.0;
                for oy in &offs {
                    for ox in &offs {
                        let dx = x as f64 + ox - bar.x;
                        let dy = y as f64 + oy - bar.y;
                        let u = dx * cs + dy * sn;
                        let v = -dx * sn + dy * cs;
                        acc += (phi(u / s) - phi((u - bar.length) / s))
                            * (phi((v + bar.half_width) / s) - phi((v - bar.half_width) / s));
                    }
                }
                let c = acc / (SUB * SUB) as f64 * (1.0 - bar.reflectance);
                let p = &mut dark[y * w + x];
                if c.abs() > p.abs() {
                    *p = c;
                }
            }
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let light = sc.background * (1.0 - sc.gradient * x as f64 / w as f64);
            out[y * w + x] = light * (1.0 - dark[y * w + x]);
        }
    }
    out
}

/// Render to 8 bits with noise.
pub fn render(sc: &Scene) -> GrayImage {
    let f = render_float(sc);
    let mut rng = rand::rngs::StdRng::seed_from_u64(sc.seed);
    let noise = Normal::new(0.0, sc.noise_sigma.max(0.0)).ok();
    let data: Vec<u8> = f
        .iter()
        .map(|&v| {
            let n = match (&noise, sc.noise_sigma > 0.0) {
                (Some(d), true) => d.sample(&mut rng),
                _ => 0.0,
            };
            (v + n).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    GrayImage::from_raw(sc.width, sc.height, data).expect("buffer size")
}
