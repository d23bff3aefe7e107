//! Standard normal noise for a chunk of environments, one RNG stream each.
//!
//! Box–Muller: each environment draws one `u64` from its own stream (so the numbers
//! do not depend on the thread count), its two 32-bit halves give `u₁ ∈ (0, 1]` and
//! `u₂ ∈ [0, 1)` with 24 bits each, and `(z₁, z₂) = √(−2 ln u₁)·(cos 2πu₂, sin 2πu₂)`.
//! With 24-bit uniforms the largest `|z|` is `√(48 ln 2) ≈ 5.77`: the tails beyond
//! 5.77σ (probability 8e-9) are cut off.
//!
//! Everything here is a loop over lanes with no calls and no branches (the `ln` and
//! `sin`/`cos` are polynomials, written out below), so the compiler vectorises it at
//! whatever width the kernel it is compiled into allows (`crate::Kernel`); only the
//! AVX2 kernel's draw of the uniforms is written with intrinsics ([`Draw`]). Only
//! IEEE-754 additions, multiplications, square roots and bit operations are used,
//! never a fused multiply-add, so every kernel gives the same bits.
//!
//! Ziggurat sampling (`rand_distr::StandardNormal`) cost ≈ 57 instructions per
//! normal and cannot be vectorised; this costs ≈ 10.

use crate::rng::{Group, LANES};

const TWO_POW_M24: f32 = 1.0 / 16_777_216.0;

/// How the uniforms are drawn: in plain code, which the compiler vectorises where
/// the kernel's instructions allow it (with AVX-512's 64-bit rotations, wholly), or
/// with AVX2 intrinsics. Under AVX2 the compiler keeps the generator's 64-bit
/// rotations and the conversion of its outputs to floats scalar, lane by lane, so
/// the AVX2 kernel writes them out: the same integer operations, so the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Draw {
    Plain,
    /// Only for code compiled with AVX2 (the `Kernel::Avx2` kernel and above).
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

/// Fills `zx[k]`, `zy[k]` with two independent standard normals from lane `k` of
/// `groups` (`zx` and `zy` have one entry per lane, `LANES` per group).
///
/// # Safety
///
/// With [`Draw::Avx2`], the CPU must support AVX2.
#[inline(always)]
pub(crate) unsafe fn standard_normals(groups: &mut [Group], zx: &mut [f32], zy: &mut [f32], draw: Draw) {
    let n = groups.len() * LANES;
    assert!(zx.len() == n && zy.len() == n);
    // Uniforms first (one draw per stream), in place.
    match draw {
        Draw::Plain => uniforms(groups, zx, zy),
        // SAFETY: the caller's promise.
        #[cfg(target_arch = "x86_64")]
        Draw::Avx2 => unsafe { uniforms_avx2(groups, zx, zy) },
    }
    // Then Box–Muller, in indexed loops (no iterator adapters), so that they are
    // whole wherever this is inlined.
    for k in 0..n {
        let r = (-2.0 * ln_unit(zx[k])).sqrt();
        let (sin, cos) = sin_cos_turn(std::f32::consts::TAU * zy[k]);
        (zx[k], zy[k]) = (r * cos, r * sin);
    }
}

/// `zx[k] = u₁ ∈ (0, 1]` and `zy[k] = u₂ ∈ [0, 1)` from one draw of lane `k`'s
/// stream: its bits 40–63 and 8–31, over 2²⁴.
#[inline(always)]
fn uniforms(groups: &mut [Group], zx: &mut [f32], zy: &mut [f32]) {
    for (g, group) in groups.iter_mut().enumerate() {
        let bits = group.next();
        for l in 0..LANES {
            // Both halves are below 2²⁵, so the conversion through `i32` is exact.
            zx[g * LANES + l] = (((bits[l] >> 40) as i32) + 1) as f32 * TWO_POW_M24; // (0, 1]
            zy[g * LANES + l] = (((bits[l] >> 8) & 0xFF_FFFF) as i32) as f32 * TWO_POW_M24; // [0, 1)
        }
    }
}

/// [`uniforms`] with AVX2 intrinsics: a group's eight streams as two vectors of
/// four `u64` lanes per state word, xoshiro256++'s step on them (each rotation as
/// two shifts and an or), and the eight outputs' halves packed into eight `i32`
/// lanes and converted together.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn uniforms_avx2(groups: &mut [Group], zx: &mut [f32], zy: &mut [f32]) {
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2")]
    #[inline]
    fn rotl<const L: i32, const R: i32>(x: __m256i) -> __m256i {
        _mm256_or_si256(_mm256_slli_epi64::<L>(x), _mm256_srli_epi64::<R>(x))
    }
    /// One xoshiro256++ step of four lanes (`rng::next`, lane by lane).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn step(s: &mut [__m256i; 4]) -> __m256i {
        let out = _mm256_add_epi64(rotl::<23, 41>(_mm256_add_epi64(s[0], s[3])), s[0]);
        let t = _mm256_slli_epi64::<17>(s[1]);
        s[2] = _mm256_xor_si256(s[2], s[0]);
        s[3] = _mm256_xor_si256(s[3], s[1]);
        s[1] = _mm256_xor_si256(s[1], s[2]);
        s[0] = _mm256_xor_si256(s[0], s[3]);
        s[2] = _mm256_xor_si256(s[2], t);
        s[3] = rotl::<45, 19>(s[3]);
        out
    }
    /// The low 32 bits of the four `u64` lanes of `a` and then of `b`, in order.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn pack(a: __m256i, b: __m256i) -> __m256i {
        // Dwords 0 and 2 of each 128-bit half: a0 a1 b0 b1 | a2 a3 b2 b3.
        let lo = _mm256_shuffle_ps::<0b10_00_10_00>(_mm256_castsi256_ps(a), _mm256_castsi256_ps(b));
        // 64-bit blocks 0 2 1 3: a0 a1 a2 a3 b0 b1 b2 b3.
        _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_castps_si256(lo))
    }

    // The lengths were checked by `standard_normals`, the only caller; the slices
    // below are bounds-checked as well.
    let scale = _mm256_set1_ps(TWO_POW_M24);
    let (one, mask) = (_mm256_set1_epi32(1), _mm256_set1_epi64x(0xFF_FFFF));
    for (g, group) in groups.iter_mut().enumerate() {
        let words = group.words_mut();
        let mut out = [_mm256_setzero_si256(); 2];
        for (h, out) in out.iter_mut().enumerate() {
            // Lanes 4h..4h + 4 of each word: four `u64`, 32 bytes, in bounds.
            let lanes = 4 * h..4 * h + 4;
            let mut s = [_mm256_setzero_si256(); 4];
            for (j, s) in s.iter_mut().enumerate() {
                // SAFETY: reads 32 bytes of the four-element slice (unaligned load).
                *s = unsafe { _mm256_loadu_si256(words[j][lanes.clone()].as_ptr().cast()) };
            }
            *out = step(&mut s);
            for (j, s) in s.iter().enumerate() {
                // SAFETY: writes 32 bytes into the four-element slice.
                unsafe { _mm256_storeu_si256(words[j][lanes.clone()].as_mut_ptr().cast(), *s) };
            }
        }
        let hi = pack(_mm256_srli_epi64::<40>(out[0]), _mm256_srli_epi64::<40>(out[1]));
        let lo = pack(
            _mm256_and_si256(_mm256_srli_epi64::<8>(out[0]), mask),
            _mm256_and_si256(_mm256_srli_epi64::<8>(out[1]), mask),
        );
        let u1 = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_add_epi32(hi, one)), scale);
        let u2 = _mm256_mul_ps(_mm256_cvtepi32_ps(lo), scale);
        let lanes = g * LANES..(g + 1) * LANES;
        // SAFETY: each writes eight `f32`, 32 bytes, into an eight-element slice.
        unsafe {
            _mm256_storeu_ps(zx[lanes.clone()].as_mut_ptr(), u1);
            _mm256_storeu_ps(zy[lanes].as_mut_ptr(), u2);
        }
    }
}

/// `ln x` for a normal `x ∈ (0, 1]` (Cephes' `logf`: `x = m·2^e` with
/// `m ∈ [√½, √2)`, a degree-8 polynomial in `m − 1`, `e·ln 2` in two parts). The
/// operations and constants are those of `wide::f32x8::ln`, in the same order.
#[inline(always)]
#[allow(clippy::excessive_precision, reason = "the constants as wide writes them, so they round to the same floats")]
fn ln_unit(x: f32) -> f32 {
    const P: [f32; 9] = [
        3.333_333_117_4e-1,
        -2.499_999_399_3e-1,
        2.000_071_476_5e-1,
        -1.666_805_766_5e-1,
        1.424_932_278_7e-1,
        -1.242_014_084_6e-1,
        1.167_699_874e-1,
        -1.151_461_031e-1,
        7.037_683_629_2e-2,
    ];
    const LN2_HI: f32 = 0.693_359_375;
    const LN2_LO: f32 = -2.121_944_40e-4;
    let bits = x.to_bits();
    // m ∈ [½, 1) and the exponent e with x = m·2^(e+1).
    let m = f32::from_bits((bits & 0x007F_FFFF) | 0x3F00_0000);
    let e = ((bits >> 23) as i32 - 127) as f32;
    let big = m > std::f32::consts::SQRT_2 * 0.5;
    let m = if big { m } else { m + m };
    let e = if big { e + 1.0 } else { e };
    let t = m - 1.0;
    // Estrin's scheme, as wide's `polynomial_8!`.
    let (t2, t4) = (t * t, t * t * (t * t));
    let t8 = t4 * t4;
    let hi = t2 * (P[7] * t + P[6]) + (t * P[5] + P[4]);
    let lo = t8 * P[8] + (t2 * (t * P[3] + P[2]) + (t * P[1] + P[0]));
    let poly = t4 * hi + lo;
    let res = t2 * t * poly;
    let res = e * LN2_LO + res;
    let res = res + (t - t2 * 0.5);
    e * LN2_HI + res
}

/// `(sin x, cos x)` for `x ∈ [0, 2π)` (Cephes' `sinf`/`cosf`: the quadrant
/// `q = round(x·2/π)`, `x − q·π/2` in three parts, degree-7 and degree-8
/// polynomials). The operations and constants are those of `wide::f32x8::sin_cos`,
/// in the same order.
#[inline(always)]
#[allow(clippy::excessive_precision, reason = "the constants as wide writes them, so they round to the same floats")]
fn sin_cos_turn(x: f32) -> (f32, f32) {
    const DP1: f32 = 0.785_156_25 * 2.0;
    const DP2: f32 = 2.418_756_484_985_351_562_5e-4 * 2.0;
    const DP3: f32 = 3.774_894_977_445_941_08e-8 * 2.0;
    const S: [f32; 3] = [-1.666_665_461_1e-1, 8.332_160_873_6e-3, -1.951_529_589_1e-4];
    const C: [f32; 3] = [4.166_664_568_298_827e-2, -1.388_731_625_493_765e-3, 2.443_315_711_809_948e-5];
    // Adding 1.5·2²³ rounds to the nearest integer, ties to even.
    const ROUND: f32 = 12_582_912.0;
    let rounded = x * (2.0 / std::f32::consts::PI) + ROUND;
    let q = rounded - ROUND;
    // The integer q from the low mantissa bits of `rounded` (as `q as i32`, without
    // the conversion's saturation checks).
    let qi = (rounded.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let r = ((x - q * DP1) - q * DP2) - q * DP3;
    let r2 = r * r;
    let s = (r2 * r2 * S[2] + (r2 * S[1] + S[0])) * (r * r2) + r;
    let c = (r2 * r2 * C[2] + (r2 * C[1] + C[0])) * (r2 * r2) + (1.0 - 0.5 * r2);
    let swap = qi & 1 != 0;
    let (sin, cos) = if swap { (c, s) } else { (s, c) };
    // sin changes sign in quadrants 2 and 3, cos in quadrants 1 and 2.
    let sin = f32::from_bits(sin.to_bits() ^ (((qi as u32) & 2) << 30));
    let cos = f32::from_bits(cos.to_bits() ^ ((((qi + 1) as u32) & 2) << 30));
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use wide::f32x8;

    use super::*;
    use crate::rng::{RngState, groups};

    fn streams(n: usize) -> Vec<Group> {
        groups(&(0..n as u64).map(RngState::seed_from_u64).collect::<Vec<_>>(), |k| RngState::seed_from_u64(k as u64))
    }

    #[test]
    fn moments_of_a_standard_normal() {
        let n = 1 << 20;
        let mut rngs = streams(1000);
        let (mut zx, mut zy) = (vec![0.0; 1000], vec![0.0; 1000]);
        let (mut m1, mut m2, mut m4, mut cross, mut count) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        let mut beyond_3 = 0usize;
        while (count as usize) < n {
            unsafe { standard_normals(&mut rngs, &mut zx, &mut zy, Draw::Plain) };
            for (&x, &y) in zx.iter().zip(&zy) {
                for z in [f64::from(x), f64::from(y)] {
                    m1 += z;
                    m2 += z * z;
                    m4 += z * z * z * z;
                    beyond_3 += (z.abs() > 3.0) as usize;
                    count += 1.0;
                }
                cross += f64::from(x) * f64::from(y);
            }
        }
        let (mean, var, kurt) = (m1 / count, m2 / count, m4 / count);
        assert!(mean.abs() < 3e-3, "mean {mean}");
        assert!((var - 1.0).abs() < 5e-3, "variance {var}");
        assert!((kurt - 3.0).abs() < 0.05, "fourth moment {kurt}");
        assert!((cross / (count / 2.0)).abs() < 5e-3, "x and y correlated");
        // P(|z| > 3) = 0.0027
        let tail = beyond_3 as f64 / count;
        assert!((tail - 0.0027).abs() < 3e-4, "tail {tail}");
    }

    /// The polynomials are wide's `ln` and `sin_cos` (which the noise was drawn with
    /// before it ran in every kernel), bit for bit, on a fine grid of the 24-bit
    /// uniforms and at both ends.
    #[test]
    fn ln_and_sin_cos_are_wides_bit_for_bit() {
        let mut ks: Vec<u32> = (0..1 << 24).step_by(61).collect();
        ks.extend([0, 1, 2, (1 << 24) - 2, (1 << 24) - 1]);
        for block in ks.chunks(8) {
            let u1: [f32; 8] = std::array::from_fn(|l| (block.get(l).copied().unwrap_or(0) + 1) as f32 * TWO_POW_M24);
            let u2: [f32; 8] = std::array::from_fn(|l| block.get(l).copied().unwrap_or(0) as f32 * TWO_POW_M24);
            let ln = f32x8::from(u1).ln().to_array();
            let (sin, cos) = (f32x8::splat(std::f32::consts::TAU) * f32x8::from(u2)).sin_cos();
            let (sin, cos) = (sin.to_array(), cos.to_array());
            for l in 0..8 {
                assert_eq!(ln_unit(u1[l]).to_bits(), ln[l].to_bits(), "ln({})", u1[l]);
                let (s, c) = sin_cos_turn(std::f32::consts::TAU * u2[l]);
                assert_eq!(
                    (s.to_bits(), c.to_bits()),
                    (sin[l].to_bits(), cos[l].to_bits()),
                    "sin_cos at u = {}",
                    u2[l]
                );
            }
        }
    }

    /// The AVX2 draw is the plain one, bit for bit, streams included (where this CPU
    /// has AVX2; the kernels' trajectories are compared in `crate::tests` too).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_draw_is_the_plain_one() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("not compared: this CPU has no AVX2");
            crate::tests::require_kernels(&[crate::Kernel::Portable]);
            return;
        }
        let (mut plain, mut avx2) = (streams(64), streams(64));
        let (mut px, mut py, mut ax, mut ay) = (vec![0.0; 64], vec![0.0; 64], vec![0.0; 64], vec![0.0; 64]);
        for _ in 0..1000 {
            unsafe {
                standard_normals(&mut plain, &mut px, &mut py, Draw::Plain);
                standard_normals(&mut avx2, &mut ax, &mut ay, Draw::Avx2);
            }
            assert!(plain == avx2, "the streams moved apart");
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&px), bits(&py)), (bits(&ax), bits(&ay)));
        }
    }

    #[test]
    fn the_streams_are_rand_xoshiros() {
        let mut rngs = streams(16);
        let mut reference: Vec<_> = (0..16).map(rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64).collect();
        let (mut zx, mut zy) = (vec![0.0; 16], vec![0.0; 16]);
        unsafe { standard_normals(&mut rngs, &mut zx, &mut zy, Draw::Plain) };
        for (k, r) in reference.iter_mut().enumerate() {
            let bits = rand::Rng::next_u64(r);
            let u1 = ((bits >> 40) + 1) as f32 * TWO_POW_M24;
            let u2 = ((bits >> 8) & 0xFF_FFFF) as f32 * TWO_POW_M24;
            let rad = (-2.0 * ln_unit(u1)).sqrt();
            let (s, c) = sin_cos_turn(std::f32::consts::TAU * u2);
            assert_eq!((zx[k], zy[k]), (rad * c, rad * s));
        }
    }
}
