//! A branch-free `exp` for non-positive arguments that the compiler can vectorise.
//!
//! Every exponent in the kernel is `shift - distance <= 0` (the log-sum-exp shift of docs/algorithm.md),
//! so only `x <= 0` matters. Range reduction `x = n ln 2 + r`, `|r| <= ln 2 / 2`, then a
//! degree-10 Taylor polynomial (truncation error below 3e-13 relative, far inside the
//! kernel's 1e-10 budget) and `2^n` built from
//! the exponent bits. Arguments below -708 return 0 (the value would be subnormal, and it is
//! at least 1e-300 times smaller than the largest term of the same sum, which is 1).

pub(crate) const LOG2E: f64 = std::f64::consts::LOG2_E;
// ln 2 split so that `n * LN2_HI` is exact for |n| < 2^11.
pub(crate) const LN2_HI: f64 = 6.931_471_803_691_238e-1;
pub(crate) const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// 1.5 * 2^52: adding it rounds to the nearest integer, held in the low mantissa bits.
pub(crate) const ROUND: f64 = 6_755_399_441_055_744.0;
/// Horner coefficients of `1 + r + r^2/2! + ... + r^10/10!`, highest degree first.
const POLY: [f64; 11] = [
    1.0 / 3_628_800.0,
    1.0 / 362_880.0,
    1.0 / 40_320.0,
    1.0 / 5_040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    0.5,
    1.0,
    1.0,
];

/// The polynomial's coefficients, for the vector back ends (the same steps, lane by lane).
#[inline(always)]
pub(crate) fn exp_poly_coefficients() -> &'static [f64; 11] {
    &POLY
}
/// Arguments below this give 0.
pub const UNDERFLOW: f64 = -708.0;

/// `exp(x)` for `x <= 0` (also correct for small positive `x`), to about 3e-13 relative.
///
/// Uses `f64::mul_add`: one instruction where the CPU has FMA (the kernel's fast paths enable
/// it), a slower exactly-rounded library call elsewhere, with the same result either way.
#[inline(always)]
pub fn exp_nonpos(x: f64) -> f64 {
    exp_impl::<true>(x)
}

/// [`exp_nonpos`] with separate multiplies and adds, for code compiled without FMA (where
/// `f64::mul_add` is a slow library call). Differs from it in the last bits only.
#[inline(always)]
pub fn exp_nonpos_unfused(x: f64) -> f64 {
    exp_impl::<false>(x)
}

#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

#[inline(always)]
fn exp_impl<const FMA: bool>(x: f64) -> f64 {
    let xc = if x < UNDERFLOW { UNDERFLOW } else { x };
    let t = xc * LOG2E + ROUND;
    let n = t - ROUND;
    let r = madd::<FMA>(-n, LN2_LO, madd::<FMA>(-n, LN2_HI, xc));
    // Horner on 1 + r + r^2/2! + ... + r^10/10! (fused multiply-adds: exactly rounded, so
    // every code path gives the same bits).
    let mut p = POLY[0];
    for &c in &POLY[1..] {
        p = madd::<FMA>(p, r, c);
    }
    // The low bits of `t` hold n + 2^51 (two's complement for negative n after the offset).
    let ni = (t.to_bits() as i64).wrapping_sub(ROUND.to_bits() as i64);
    let scale = f64::from_bits(((ni + 1023) << 52) as u64);
    let y = p * scale;
    if x < UNDERFLOW { 0.0 } else { y }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_exp() {
        let mut worst: f64 = 0.0;
        let mut x = -707.9;
        while x <= 0.5 {
            let (a, b, c) = (exp_nonpos(x), x.exp(), exp_nonpos_unfused(x));
            worst = worst.max(((a - b) / b).abs()).max(((c - b) / b).abs());
            x += 0.0137;
        }
        for &x in &[0.0, -1e-300, -1e-10, -0.5 * std::f64::consts::LN_2, -1.0, -30.5, -700.0] {
            let (a, b) = (exp_nonpos(x), f64::exp(x));
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 5e-13, "worst relative error {worst}");
    }

    #[test]
    fn underflow_and_infinity_give_zero() {
        assert_eq!(exp_nonpos(-709.0), 0.0);
        assert_eq!(exp_nonpos(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp_nonpos(0.0), 1.0);
    }
}
