//! A vectorisable `exp` for the non-positive exponents of Gaussian kernels and basis
//! functions (GP kernels, RBF policies).
//!
//! The kernel matrix of a batched prediction needs `M·N` exponentials per GP (144 000
//! at N = 360), and the scalar libm `exp` took a third of the prediction time. This
//! one is branch-free, so the compiler vectorises the loop over particles: Cody–Waite
//! range reduction `x = k ln2 + r`, |r| ≤ ln2/2, a degree-13 Taylor polynomial for
//! `e^r` (Estrin's scheme), and `2^k` built from the exponent bits. Accuracy: within 2 ulp of libm's
//! `exp` on [−700, 0] (tested); arguments below −700 give ~1e-304 instead of a
//! subnormal, which no kernel value distinguishes from zero.

const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
const LOG2_E: f64 = std::f64::consts::LOG2_E;

/// `e^x` for `x ≤ 0` (larger `x` is clamped to 0, smaller to −700).
#[inline(always)]
pub fn exp_nonpositive(x: f64) -> f64 {
    let x = x.clamp(-700.0, 0.0);
    // Round to nearest by the 1.5·2^52 trick: the integer k lands in the low mantissa
    // bits of `t`, with no call to `round` (which does not vectorise).
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let t = x * LOG2_E + MAGIC;
    let k = t - MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Σ r^i / i!, i = 0..13, by Estrin's scheme: four levels of independent
    // multiply-adds instead of a 13-deep Horner chain, so vector lanes stay busy.
    const C: [f64; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = (C[0] + C[1] * r) + r2 * (C[2] + C[3] * r);
    let q1 = (C[4] + C[5] * r) + r2 * (C[6] + C[7] * r);
    let q2 = (C[8] + C[9] * r) + r2 * (C[10] + C[11] * r);
    let q3 = C[12] + C[13] * r;
    let p = (q0 + r4 * q1) + r8 * (q2 + r4 * q3);
    // 2^k: k + 1023 in the exponent field (k ≥ −1010 here, so no underflow).
    let scale = f64::from_bits((t.to_bits().wrapping_add(1023)) << 52);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm_to_2_ulp() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for i in 0..=n {
            let x = -700.0 * (i as f64 / n as f64).powi(3);
            let (a, b) = (exp_nonpositive(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 2.0 * f64::EPSILON, "max relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(3.0), 1.0);
        assert!(exp_nonpositive(-1e5) < 1e-300);
    }
}
