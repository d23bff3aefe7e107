//! Standard normal noise for a chunk of environments, one RNG stream each.
//!
//! Box–Muller, vectorised: each environment draws one `u64` from its own stream
//! (so the numbers do not depend on the thread count), its two 32-bit halves give
//! `u₁ ∈ (0, 1]` and `u₂ ∈ [0, 1)` with 24 bits each, and
//! `(z₁, z₂) = √(−2 ln u₁)·(cos 2πu₂, sin 2πu₂)` is evaluated eight lanes at a time
//! with `wide`. With 24-bit uniforms the largest `|z|` is `√(48 ln 2) ≈ 5.77`: the
//! tails beyond 5.77σ (probability 8e-9) are cut off.
//!
//! Ziggurat sampling (`rand_distr::StandardNormal`) cost ≈ 57 instructions per
//! normal and cannot be vectorised; this costs ≈ 10.

use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;
use wide::f32x8;

const TWO_POW_M24: f32 = 1.0 / 16_777_216.0;

/// Fills `zx[k]`, `zy[k]` with two independent standard normals from `rngs[k]`.
pub(crate) fn standard_normals(rngs: &mut [Xoshiro256PlusPlus], zx: &mut [f32], zy: &mut [f32]) {
    debug_assert!(rngs.len() == zx.len() && rngs.len() == zy.len());
    // Uniforms first (one draw per stream), in place.
    for (rng, (a, b)) in rngs.iter_mut().zip(zx.iter_mut().zip(zy.iter_mut())) {
        let bits = rng.next_u64();
        *a = (((bits >> 40) + 1) as f32) * TWO_POW_M24; // (0, 1]
        *b = (((bits >> 8) & 0xFF_FFFF) as f32) * TWO_POW_M24; // [0, 1)
    }
    // Then Box–Muller, eight lanes at a time; a short tail is padded to eight.
    let mut chunks_x = zx.chunks_mut(8);
    let mut chunks_y = zy.chunks_mut(8);
    while let (Some(cx), Some(cy)) = (chunks_x.next(), chunks_y.next()) {
        let (mut u1, mut u2) = ([1.0_f32; 8], [0.0_f32; 8]);
        u1[..cx.len()].copy_from_slice(cx);
        u2[..cy.len()].copy_from_slice(cy);
        let (u1, u2) = (f32x8::from(u1), f32x8::from(u2));
        let r = (f32x8::splat(-2.0) * u1.ln()).sqrt();
        let (sin, cos) = (f32x8::splat(std::f32::consts::TAU) * u2).sin_cos();
        let (x, y) = ((r * cos).to_array(), (r * sin).to_array());
        let len = cx.len();
        cx.copy_from_slice(&x[..len]);
        cy.copy_from_slice(&y[..len]);
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn moments_of_a_standard_normal() {
        let n = 1 << 20;
        let mut rngs: Vec<_> = (0..1000).map(Xoshiro256PlusPlus::seed_from_u64).collect();
        let (mut zx, mut zy) = (vec![0.0; 1000], vec![0.0; 1000]);
        let (mut m1, mut m2, mut m4, mut cross, mut count) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        let mut beyond_3 = 0usize;
        while (count as usize) < n {
            standard_normals(&mut rngs, &mut zx, &mut zy);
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

    #[test]
    fn short_chunks_are_padded_not_dropped() {
        let mut rngs: Vec<_> = (0..13).map(Xoshiro256PlusPlus::seed_from_u64).collect();
        let (mut zx, mut zy) = (vec![f32::NAN; 13], vec![f32::NAN; 13]);
        standard_normals(&mut rngs, &mut zx, &mut zy);
        assert!(zx.iter().chain(&zy).all(|z| z.is_finite() && z.abs() < 6.0));
    }
}
