//! Fast, portable Gaussian sensor noise.
//!
//! A frame needs one normal deviate per pixel (300 000 at 640x480), which a
//! cryptographic generator plus a ziggurat makes the most expensive step of
//! rendering. Here: xoshiro256++ (a fixed, published algorithm, so the output
//! never changes with a dependency's version) and a table of the 2^16
//! normal quantiles Phi^-1((i + 1/2) / 2^16), drawn 16 bits at a time, four
//! deviates per 64-bit draw. The table is rescaled to unit variance; its
//! tails end at +-4.3 sigma (a frame of 300 000 pixels expects 5 pixels
//! beyond that, each at most a grey level or two with sigma ~2: nothing a
//! detector could tell apart).

use std::sync::OnceLock;

/// xoshiro256++ (Blackman and Vigna), seeded through SplitMix64.
#[derive(Debug, Clone)]
pub(crate) struct Xoshiro256pp {
    s: [u64; 4],
}

impl Xoshiro256pp {
    pub(crate) fn seed_from_u64(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Xoshiro256pp {
            s: [next(), next(), next(), next()],
        }
    }

    #[inline]
    pub(crate) fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }
}

/// Inverse of the standard normal CDF (Wichura's AS 241, PPND16: about
/// 1e-16 relative accuracy) for 0 < p < 1.
#[allow(clippy::excessive_precision, clippy::unreadable_literal)]
pub(crate) fn normal_quantile(p: f64) -> f64 {
    let q = p - 0.5;
    if q.abs() <= 0.425 {
        let r = 0.180625 - q * q;
        return q
            * (((((((r * 2509.0809287301227 + 33430.575583588128) * r + 67265.770927008700)
                * r
                + 45921.953931549871)
                * r
                + 13731.693765509461)
                * r
                + 1971.5909503065513)
                * r
                + 133.14166789178438)
                * r
                + 3.3871328727963665)
            / (((((((r * 5226.4952788525455 + 28729.085735721943) * r + 39307.895800092710)
                * r
                + 21213.794301586595)
                * r
                + 5394.1960214247511)
                * r
                + 687.18700749205791)
                * r
                + 42.313330701600911)
                * r
                + 1.0);
    }
    let mut r = if q < 0.0 { p } else { 1.0 - p };
    r = (-r.ln()).sqrt();
    let v = if r <= 5.0 {
        r -= 1.6;
        (((((((r * 7.7454501427834141e-4 + 0.022723844989269184) * r + 0.24178072517745061) * r
            + 1.2704582524523684)
            * r
            + 3.6478483247632045)
            * r
            + 5.7694972214606914)
            * r
            + 4.6303378461565453)
            * r
            + 1.4234371107496835)
            / (((((((r * 1.0507500716444169e-9 + 5.4759380849953449e-4) * r
                + 0.015198666563616457)
                * r
                + 0.14810397642748007)
                * r
                + 0.68976733498510005)
                * r
                + 1.6763848301838038)
                * r
                + 2.0531916266377588)
                * r
                + 1.0)
    } else {
        r -= 5.0;
        (((((((r * 2.0103343992922881e-7 + 2.7115555687434876e-5) * r + 0.0012426609473880784)
            * r
            + 0.026532189526576123)
            * r
            + 0.29656057182850489)
            * r
            + 1.7848265399172913)
            * r
            + 5.4637849111641144)
            * r
            + 6.6579046435011033)
            / (((((((r * 2.0442631033899397e-15 + 1.4215117583164460e-7) * r
                + 1.8463183175100548e-5)
                * r
                + 7.8686913114561326e-4)
                * r
                + 0.014875361290850615)
                * r
                + 0.13692988092273581)
                * r
                + 0.59983220655588794)
                * r
                + 1.0)
    };
    if q < 0.0 {
        -v
    } else {
        v
    }
}

const TABLE_BITS: u32 = 16;

/// The 2^16 quantiles, scaled to unit variance.
pub(crate) fn normal_table() -> &'static [f32] {
    static TABLE: OnceLock<Vec<f32>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let n = 1usize << TABLE_BITS;
        let v: Vec<f64> = (0..n)
            .map(|i| normal_quantile((i as f64 + 0.5) / n as f64))
            .collect();
        let var = v.iter().map(|x| x * x).sum::<f64>() / n as f64;
        let s = 1.0 / var.sqrt();
        v.into_iter().map(|x| (x * s) as f32).collect()
    })
}

/// Add noise of sigma `sigma` to `radiance` and quantise to 8 bits (round
/// half up, clip to 0-255) into `out`.
pub(crate) fn add_noise_and_quantise(radiance: &[f32], out: &mut [u8], sigma: f32, seed: u64) {
    let table = normal_table();
    let mut rng = Xoshiro256pp::seed_from_u64(seed);
    let mask = (1u64 << TABLE_BITS) - 1;
    let mut r_chunks = radiance.chunks_exact(4);
    let mut o_chunks = out.chunks_exact_mut(4);
    for (r, o) in (&mut r_chunks).zip(&mut o_chunks) {
        let bits = rng.next_u64();
        for (j, (v, q)) in r.iter().zip(o.iter_mut()).enumerate() {
            let n = table[((bits >> (16 * j)) & mask) as usize];
            *q = (v + sigma * n + 0.5).clamp(0.0, 255.0) as u8;
        }
    }
    let bits = rng.next_u64();
    for (j, (v, q)) in r_chunks
        .remainder()
        .iter()
        .zip(o_chunks.into_remainder())
        .enumerate()
    {
        let n = table[((bits >> (16 * j)) & mask) as usize];
        *q = (v + sigma * n + 0.5).clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_reference_output() {
        // reference implementation (prng.di.unimi.it) from state 1, 2, 3, 4
        let mut r = Xoshiro256pp { s: [1, 2, 3, 4] };
        assert_eq!(r.next_u64(), 41943041);
        assert_eq!(r.next_u64(), 58720359);
        assert_eq!(r.next_u64(), 3588806011781223);
    }

    #[test]
    fn quantiles_are_accurate() {
        // Phi(1.959963984540054) = 0.975, Phi(-3.090232306167813) = 0.001
        assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-13);
        assert!((normal_quantile(0.001) + 3.090_232_306_167_813_5).abs() < 1e-12);
        assert!((normal_quantile(1e-10) + 6.361_340_902_404_056).abs() < 1e-10);
        assert_eq!(normal_quantile(0.5), 0.0);
    }

    #[test]
    fn noise_has_the_requested_moments() {
        let n = 400_000;
        let radiance = vec![100.0f32; n];
        let mut out = vec![0u8; n];
        add_noise_and_quantise(&radiance, &mut out, 4.0, 9);
        let mean = out.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let var = out.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64;
        // sampling error of the mean 4 / sqrt(n) = 0.006; the variance gains
        // 1/12 from 8-bit rounding: 16 + 0.083, sampling error ~0.04
        assert!((mean - 100.0).abs() < 0.03, "mean {mean}");
        assert!((var - 16.083).abs() < 0.2, "variance {var}");
        // Gaussian shape: 68.3 % within one sigma (|v - 100| <= 4 after rounding
        // counts +-4.5: P = 0.7389 for sigma 4 ... use the exact rounded bins)
        let within = out.iter().filter(|&&v| (v as i32 - 100).abs() <= 4).count() as f64 / n as f64;
        let p = 2.0 * phi(4.5 / 4.0) - 1.0;
        assert!((within - p).abs() < 0.003, "{within} vs {p}");
    }

    fn phi(x: f64) -> f64 {
        // bisection on the quantile function: good to 1e-12
        let (mut lo, mut hi) = (1e-12, 1.0 - 1e-12);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if normal_quantile(mid) < x {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}
