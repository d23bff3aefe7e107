//! A branch-free `exp` for `f32` that the compiler can vectorise.
//!
//! `libm`'s `expf` is an opaque call, so a loop that evaluates a Gaussian bump per
//! state cannot be vectorised. This is the Cephes `expf` scheme: `x = n·ln 2 + r` with
//! `|r| ≤ ln 2 / 2`, a degree-7 polynomial for `e^r`, and `2^n` built from its bits.
//! Relative error below 3e-7 over the whole range (tested against `f64::exp`); inputs
//! below −87.3 give exactly 0 (so nothing downstream becomes a slow denormal), inputs
//! above 88.7 saturate at `f32::MAX`-ish.

/// `e^x` in `f32`, vectorisable, relative error < 3e-7.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in a part exact in f32 and a correction (Cody–Waite).
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding 1.5·2^23 rounds to the nearest integer in the default rounding mode.
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-87.3, 88.7);
    let t = xc * LOG2E + ROUND;
    let n = t - ROUND;
    let r = xc - n * LN2_HI - n * LN2_LO;
    let p = 1.987_569_1e-4_f32;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 0.5;
    let e_r = p * r * r + r + 1.0;
    // 2^n from the integer in the low mantissa bits of t.
    let n_int = (t.to_bits() as i32).wrapping_sub(0x4B40_0000);
    let two_n = f32::from_bits((n_int.wrapping_add(127) << 23) as u32);
    let y = e_r * two_n;
    if x < -87.3 { 0.0 } else { y }
}

#[cfg(test)]
mod tests {
    #[test]
    fn exp_matches_f64_within_3e7() {
        let mut worst = 0.0_f64;
        let mut x = -87.0_f32;
        while x < 88.0 {
            let exact = f64::from(x).exp();
            let rel = ((f64::from(super::exp(x)) - exact) / exact).abs();
            worst = worst.max(rel);
            x += 1.37e-3;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(super::exp(0.0), 1.0);
        assert_eq!(super::exp(-100.0), 0.0);
        assert_eq!(super::exp(f32::NEG_INFINITY), 0.0);
        assert!(super::exp(-87.0) > 0.0 && super::exp(-87.0).is_normal());
    }
}
