//! Sine and cosine of a phase in `[0, π]`, for the cosine hysteron.
//!
//! The cosine hysteron evaluates `cos x` and `sin x` of its band phase `x ∈ [0, π]` at every
//! derivative evaluation and every Newton iteration of the fraction's implicit equation: the
//! libm `sin_cos` (full argument reduction for any `x`) was ≈ 20 % of the emulator's run
//! time. On `[0, π]` the reduction is one exact subtraction (Sterbenz) onto `|y| ≤ π/4`,
//! where the fdlibm kernels (degree 13 and 14 minimax polynomials, error < 1 ulp on that
//! interval) apply. The result is platform-independent: plain `f64` arithmetic, no libm.

#![allow(
    clippy::excessive_precision,
    reason = "the fdlibm coefficients as published, digit for digit"
)]

/// `π/2` rounded to `f64`, and the rest of `π/2`.
const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
const PIO2_LO: f64 = 6.123_233_995_736_766e-17;
/// `π` rounded to `f64`, and the rest of `π`.
const PI_HI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.224_646_799_147_353_2e-16;

/// fdlibm `__kernel_sin` coefficients (`|x| ≤ π/4`).
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

/// fdlibm `__kernel_cos` coefficients (`|x| ≤ π/4`).
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

fn kernel_sin(x: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x + v * (S1 + z * r)
}

fn kernel_cos(x: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus_hz = 1.0 - hz;
    one_minus_hz + (((1.0 - one_minus_hz) - hz) + z * r)
}

/// `(sin x, cos x)` for `x` in `[0, π]`, each within about 1 ulp of the exact value (absolute
/// error ≤ 2.3e-16); outside that interval (or for NaN) it is the standard library's
/// `sin_cos`.
///
/// ```
/// use meshworm_sim::numerics::trig::sin_cos_half_turn;
/// let (s, c) = sin_cos_half_turn(1.0);
/// assert!((s - 1f64.sin()).abs() < 1e-15 && (c - 1f64.cos()).abs() < 1e-15);
/// let (s, c) = sin_cos_half_turn(std::f64::consts::PI);
/// assert!(s.abs() < 1e-15 && (c + 1.0).abs() < 1e-15);
/// ```
#[inline]
pub fn sin_cos_half_turn(x: f64) -> (f64, f64) {
    const QUARTER: f64 = std::f64::consts::FRAC_PI_4;
    const THREE_QUARTERS: f64 = 3.0 * std::f64::consts::FRAC_PI_4;
    if (0.0..=QUARTER).contains(&x) {
        (kernel_sin(x), kernel_cos(x))
    } else if x > QUARTER && x <= THREE_QUARTERS {
        // x − π/2 is exact (Sterbenz): sin x = cos y, cos x = −sin y
        let y = (x - PIO2_HI) - PIO2_LO;
        (kernel_cos(y), -kernel_sin(y))
    } else if x > THREE_QUARTERS && x <= PI_HI {
        // π − x is exact: sin x = sin z, cos x = −cos z
        let z = (PI_HI - x) + PI_LO;
        (kernel_sin(z), -kernel_cos(z))
    } else {
        x.sin_cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_standard_library_on_the_half_turn() {
        let n = 200_000;
        let mut worst = 0.0_f64;
        for i in 0..=n {
            let x = std::f64::consts::PI * f64::from(i) / f64::from(n);
            let (s, c) = sin_cos_half_turn(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        // both within about 1 ulp of the exact value: they differ by at most 2 ulp of 1
        assert!(worst <= 4.5e-16, "worst difference {worst:e}");
    }

    #[test]
    fn the_ends_of_the_pieces_are_continuous() {
        for x0 in [
            std::f64::consts::FRAC_PI_4,
            3.0 * std::f64::consts::FRAC_PI_4,
        ] {
            let below = sin_cos_half_turn(x0 - 1e-15);
            let above = sin_cos_half_turn(x0 + 1e-15);
            assert!((below.0 - above.0).abs() < 1e-14 && (below.1 - above.1).abs() < 1e-14);
        }
    }

    #[test]
    fn outside_the_half_turn_is_the_standard_library() {
        for x in [-1.0, 4.0, 1e6] {
            assert_eq!(sin_cos_half_turn(x), f64::sin_cos(x));
        }
        let (s, c) = sin_cos_half_turn(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
    }
}
