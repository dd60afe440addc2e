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
pub struct Xoshiro256pp {
    s: [u64; 4],
}

impl Xoshiro256pp {
    pub fn seed_from_u64(seed: u64) -> Self {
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
    pub fn next_u64(&mut self) -> u64 {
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
pub fn normal_quantile(p: f64) -> f64 {
    let q = p - 0.5;
    if q.abs() <= 0.425 {
        let r = 0.180625 - q * q;
        return q
            * (((((((r * 2509.080_928_730_122_7 + 33430.575_583_588_128) * r
                + 67265.770_927_008_700)
                * r
                + 45921.953_931_549_871)
                * r
                + 13731.693_765_509_461)
                * r
                + 1971.590_950_306_551_3)
                * r
                + 133.141_667_891_784_38)
                * r
                + 3.387_132_872_796_366_5)
            / (((((((r * 5226.495_278_852_545_5 + 28729.085_735_721_943) * r
                + 39307.895_800_092_710)
                * r
                + 21213.794_301_586_595)
                * r
                + 5394.196_021_424_751_1)
                * r
                + 687.187_007_492_057_91)
                * r
                + 42.313_330_701_600_911)
                * r
                + 1.0);
    }
    let mut r = if q < 0.0 { p } else { 1.0 - p };
    r = (-r.ln()).sqrt();
    let v = if r <= 5.0 {
        r -= 1.6;
        (((((((r * 7.745_450_142_783_414_1e-4 + 0.022_723_844_989_269_184) * r
            + 0.241_780_725_177_450_61)
            * r
            + 1.270_458_252_452_368_4)
            * r
            + 3.647_848_324_763_204_5)
            * r
            + 5.769_497_221_460_691_4)
            * r
            + 4.630_337_846_156_545_3)
            * r
            + 1.423_437_110_749_683_5)
            / (((((((r * 1.050_750_071_644_416_9e-9 + 5.475_938_084_995_344_9e-4) * r
                + 0.015_198_666_563_616_457)
                * r
                + 0.148_103_976_427_480_07)
                * r
                + 0.689_767_334_985_100_05)
                * r
                + 1.676_384_830_183_803_8)
                * r
                + 2.053_191_626_637_758_8)
                * r
                + 1.0)
    } else {
        r -= 5.0;
        (((((((r * 2.010_334_399_292_288_1e-7 + 2.711_555_568_743_487_6e-5) * r
            + 0.001_242_660_947_388_078_4)
            * r
            + 0.026_532_189_526_576_123)
            * r
            + 0.296_560_571_828_504_89)
            * r
            + 1.784_826_539_917_291_3)
            * r
            + 5.463_784_911_164_114_4)
            * r
            + 6.657_904_643_501_103_3)
            / (((((((r * 2.044_263_103_389_939_7e-15 + 1.421_511_758_316_446_0e-7) * r
                + 1.846_318_317_510_054_8e-5)
                * r
                + 7.868_691_311_456_132_6e-4)
                * r
                + 0.014_875_361_290_850_615)
                * r
                + 0.136_929_880_922_735_81)
                * r
                + 0.599_832_206_555_887_94)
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
pub fn normal_table() -> &'static [f32] {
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
pub fn add_noise_and_quantise(radiance: &[f32], out: &mut [u8], sigma: f32, seed: u64) {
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
