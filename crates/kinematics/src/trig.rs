//! `sin` and `cos` of one angle together, inlined: FK's hot path calls libm's `sincos` once per
//! joint, and the call costs about as much as the rest of the joint's transform.
//!
//! The kernels are fdlibm's (`__kernel_sin`, `__kernel_cos`: minimax polynomials on
//! `[-pi/4, pi/4]`, under one ulp), after a Cody–Waite reduction by multiples of `pi/2`. Only
//! `+`, `-` and `*` are used, so results are the same on every machine. Angles beyond
//! `REDUCE_MAX` (no joint has them) go to the standard library.

// The constants keep fdlibm's published digits, so they can be checked against its source.
#![allow(clippy::excessive_precision)]

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
/// The first 33 bits of `pi/2`, and the rest (fdlibm's `pio2_1`, `pio2_1t`).
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17;
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11;
/// Adding and subtracting `1.5 * 2^52` rounds a float of magnitude below `2^51` to an integer.
const ROUNDER: f64 = 6_755_399_441_055_744.0;
/// Largest |x| reduced here: `n * PIO2_HI` stays exact for `n < 2^20`.
const REDUCE_MAX: f64 = 1.0e5;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `(sin x, cos x)` for `|x| <= pi/4`.
#[inline(always)]
fn kernel(x: f64) -> (f64, f64) {
    let z = x * x;
    let v = z * x;
    let r = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    let sin = x + v * (S1 + z * r);
    let rc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cos = w + (((1.0 - w) - hz) + z * rc);
    (sin, cos)
}

/// `(sin x, cos x)`, within about one ulp of the exact values.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() > REDUCE_MAX {
        return x.sin_cos();
    }
    // round to nearest (even) by the 1.5 * 2^52 trick: libm's `round` is a call
    let n = (x * FRAC_2_PI + ROUNDER) - ROUNDER;
    let r = (x - n * PIO2_HI) - n * PIO2_LO;
    let (s, c) = kernel(r);
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// [`sin_cos`] of every lane, without branches (the same bits, lane by lane): the quadrant comes
/// from the low mantissa bits of the rounded quotient, and selects by masks.
#[inline(always)]
pub(crate) fn sin_cos_lanes<const L: usize>(x: &[f64; L]) -> ([f64; L], [f64; L]) {
    if x.iter().any(|x| x.is_nan() || x.abs() > REDUCE_MAX) {
        let mut s = [0.0; L];
        let mut c = [0.0; L];
        for k in 0..L {
            (s[k], c[k]) = sin_cos(x[k]);
        }
        return (s, c);
    }
    let mut sin = [0.0; L];
    let mut cos = [0.0; L];
    for k in 0..L {
        let big = x[k] * FRAC_2_PI + ROUNDER;
        let n = big - ROUNDER;
        // `big`'s mantissa holds 2^51 + n, so its two low bits are n mod 4
        let quadrant = big.to_bits() & 3;
        let r = (x[k] - n * PIO2_HI) - n * PIO2_LO;
        let (s, c) = kernel(r);
        let swap = quadrant & 1 != 0;
        let (s, c) = (if swap { c } else { s }, if swap { s } else { c });
        let sign_sin = (quadrant >> 1) << 63;
        let sign_cos = (((quadrant + 1) >> 1) & 1) << 63;
        sin[k] = f64::from_bits(s.to_bits() ^ sign_sin);
        cos[k] = f64::from_bits(c.to_bits() ^ sign_cos);
    }
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the standard library over the range joints use and beyond: within 2e-16 absolute
    /// (about one ulp of values near 1).
    #[test]
    fn matches_std_within_an_ulp() {
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for i in 0..=n {
            let x = -50.0 + 100.0 * i as f64 / n as f64;
            let (s, c) = sin_cos(x);
            let (es, ec) = x.sin_cos();
            worst = worst.max((s - es).abs()).max((c - ec).abs());
        }
        assert!(worst <= 2.5e-16, "worst error {worst:e}");
    }

    /// The lane version gives the scalar version's bits.
    #[test]
    fn lanes_match_scalar_bits() {
        for i in 0..20_000 {
            let x: [f64; 4] = std::array::from_fn(|k| -40.0 + (4 * i + k) as f64 * 0.001_000_7);
            let (s, c) = sin_cos_lanes(&x);
            for k in 0..4 {
                let (es, ec) = sin_cos(x[k]);
                assert_eq!(
                    (s[k].to_bits(), c[k].to_bits()),
                    (es.to_bits(), ec.to_bits()),
                    "{}",
                    x[k]
                );
            }
        }
        let odd = [f64::NAN, 1.0e7, 0.5, -0.5];
        let (s, c) = sin_cos_lanes(&odd);
        assert!(s[0].is_nan() && c[0].is_nan());
        assert_eq!((s[1], c[1]), 1.0e7f64.sin_cos());
        assert_eq!((s[2], c[2]), sin_cos(0.5));
    }

    #[test]
    fn special_values() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        let big = 1.0e7;
        assert_eq!(sin_cos(big), big.sin_cos());
        let (s, c) = sin_cos(std::f64::consts::FRAC_PI_2);
        assert!((s - 1.0).abs() < 1e-16 && c.abs() < 1e-16);
    }
}
