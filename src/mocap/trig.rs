//! A deterministic, fast `sin_cos` for forward kinematics.
//!
//! Forward kinematics evaluates two trigonometric functions per rotation
//! channel and frame, and the platform `sin_cos` dominated its time. This
//! one reduces the argument to [−π/4, π/4] (Cody–Waite, three-part π/2) and
//! evaluates the classic minimax kernels (the fdlibm coefficients, which are
//! public mathematical constants), accurate to about 1 ulp. Pure IEEE
//! arithmetic in a fixed order: the same bits on every build and platform,
//! which the platform library does not promise. Arguments beyond ±1e5 fall
//! back to the standard library.

// The constants are written with all the digits of their published form.
#![allow(clippy::excessive_precision)]

const S1: f64 = -1.666_666_666_666_663_24e-1;
const S2: f64 = 8.333_333_333_322_489_46e-3;
const S3: f64 = -1.984_126_982_985_794_93e-4;
const S4: f64 = 2.755_731_370_707_006_83e-6;
const S5: f64 = -2.505_076_025_340_686_34e-8;
const S6: f64 = 1.589_690_995_211_550_07e-10;

const C1: f64 = 4.166_666_666_666_660_19e-2;
const C2: f64 = -1.388_888_888_887_410_96e-3;
const C3: f64 = 2.480_158_728_947_672_94e-5;
const C4: f64 = -2.755_731_435_139_066_33e-7;
const C5: f64 = 2.087_572_321_298_174_73e-9;
const C6: f64 = -1.135_964_755_778_819_48e-11;

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
// π/2 split into three parts, the first two with trailing zero bits so that
// k·PIO2_1 and k·PIO2_2 are exact for |k| < 2^20.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17; // first 33 bits of π/2
const PIO2_2: f64 = 6.077_100_506_303_965_976_6e-11; // next 33 bits
const PIO2_3: f64 = 2.022_266_248_795_950_631_54e-21; // the rest

#[inline]
fn kernel_sin(x: f64) -> f64 {
    let z = x * x;
    let r = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    x + x * z * (S1 + z * r)
}

#[inline]
fn kernel_cos(x: f64) -> f64 {
    let z = x * x;
    let r = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + z * r)
}

/// 1.5·2^52: adding and subtracting it rounds to the nearest integer
/// (ties to even) in two IEEE operations, without a branch.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// One argument with |x| ≤ 1e5, branch-free so that [`sin_cos_batch`]
/// vectorises: reduce by k·π/2, evaluate both kernels, pick the quadrant by
/// exact arithmetic (multiplying by 0, 1 or −1 and adding ±0 is exact).
#[inline(always)]
fn reduced(x: f64) -> (f64, f64) {
    let kf = (x * FRAC_2_PI + ROUND_MAGIC) - ROUND_MAGIC;
    let r = ((x - kf * PIO2_1) - kf * PIO2_2) - kf * PIO2_3;
    let (s, c) = (kernel_sin(r), kernel_cos(r));
    let q = (kf as i32) & 3;
    let swap = (q & 1) as f64;
    let keep = 1.0 - swap;
    let sign_s = (1 - 2 * ((q >> 1) & 1)) as f64;
    let sign_c = (1 - 2 * (((q + 1) >> 1) & 1)) as f64;
    (
        (s * keep + c * swap) * sign_s,
        (c * keep + s * swap) * sign_c,
    )
}

/// (sin x, cos x).
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() > 1e5 {
        return x.sin_cos();
    }
    reduced(x)
}

/// `(s[i], c[i]) = sin_cos(x[i])` for every i, the same bits as [`sin_cos`],
/// in a loop the compiler vectorises.
///
/// # Panics
/// When the slices differ in length (a programming error).
#[inline(never)]
pub(crate) fn sin_cos_batch(x: &[f64], s: &mut [f64], c: &mut [f64]) {
    assert!(x.len() == s.len() && x.len() == c.len());
    let mut all_small = true;
    for i in 0..x.len() {
        let xi = x[i];
        all_small &= xi.abs() <= 1e5;
        let xr = if xi.abs() <= 1e5 { xi } else { 0.0 };
        let (a, b) = reduced(xr);
        s[i] = a;
        c[i] = b;
    }
    if !all_small {
        for i in 0..x.len() {
            if x[i].is_nan() || x[i].abs() > 1e5 {
                (s[i], c[i]) = x[i].sin_cos();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_equals_scalar_bit_for_bit() {
        let x: Vec<f64> = (0..1000)
            .map(|i| (i as f64 - 500.0) * 0.377 + if i == 7 { 1e7 } else { 0.0 })
            .collect();
        let (mut s, mut c) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        sin_cos_batch(&x, &mut s, &mut c);
        for i in 0..x.len() {
            let (a, b) = sin_cos(x[i]);
            assert_eq!(
                (s[i].to_bits(), c[i].to_bits()),
                (a.to_bits(), b.to_bits()),
                "{}",
                x[i]
            );
        }
    }

    #[test]
    fn agrees_with_the_platform_to_a_few_ulp() {
        let mut worst = 0.0f64;
        let mut x = -4000.0f64;
        while x < 4000.0 {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            x += 0.000_731_7;
        }
        // 4000 rad: |k| ≈ 2546; the reduction keeps ~1e-16 absolute error.
        assert!(worst < 4e-16, "worst difference {worst:e}");
        for x in [
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::PI,
            -std::f64::consts::PI,
            1e6,
            f64::NAN,
        ] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            if x.is_nan() {
                assert!(s.is_nan() && c.is_nan());
            } else {
                assert!((s - s0).abs() < 1e-15 && (c - c0).abs() < 1e-15, "{x}");
            }
        }
    }
}
