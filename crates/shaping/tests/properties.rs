//! The paper's identities as property tests (`docs/architecture.md`, "Property tests"): skew-symmetry, Theorem 1
//! claim 1, Lemma 1, and the signs of `α` and `β`.

use glam::Vec2;
use oracle::{AnyOracle, LevelSetGrid, Oracle, check_regularity, extract_level_set, strategies};
use proptest::prelude::*;
use shaping::{Alignment, Shaping, SkewMatrix, VectorField, alpha, beta, psi};

/// Slack for `f32` rounding in sums of a few hundred terms of size ≤ ~10.
const ROUNDING: f32 = 2e-5;

/// A skew matrix of dimension `d` from any of the builders.
fn skew(d: usize) -> impl Strategy<Value = SkewMatrix> {
    let even = d.is_multiple_of(2);
    prop_oneof![
        any::<u64>().prop_map(move |seed| SkewMatrix::random(d, seed).unwrap()),
        prop::collection::vec((0..d, 0..d, -3.0_f32..3.0), 1..4).prop_map(move |planes| {
            let planes: Vec<_> = planes.into_iter().filter(|(i, j, _)| i != j).collect();
            SkewMatrix::planes(d, &planes).unwrap()
        }),
        Just(if even { SkewMatrix::block_symplectic(d).unwrap() } else { SkewMatrix::random(d, 1).unwrap() }),
        prop::collection::vec(-2.0_f32..2.0, d * d).prop_map(move |a| {
            // A − Aᵀ is skew for every A.
            let rows: Vec<Vec<f32>> = (0..d).map(|i| (0..d).map(|j| a[i * d + j] - a[j * d + i]).collect()).collect();
            SkewMatrix::from_rows(&rows).unwrap()
        }),
    ]
}

/// One to `max` bumps in `d` dimensions, well inside the unit box.
fn bumps(d: usize, max: usize) -> impl Strategy<Value = AnyOracle> {
    strategies::sum_of_bumps(strategies::bump(d, 0.15..0.85, 0.06..0.25, 0.3..2.0), 1..=max)
}

/// A step of length 10^[−3, −1] in a random direction.
fn step(d: usize) -> impl Strategy<Value = Vec<f32>> {
    (prop::collection::vec(-1.0_f32..1.0, d), -3.0_f32..-1.0).prop_map(|(dir, log_len)| {
        let norm = dir.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-3);
        dir.iter().map(|x| x / norm * 10f32.powf(log_len)).collect()
    })
}

/// An orthonormal pair `(u, v)` in `d ≥ 2` dimensions, by Gram–Schmidt from two
/// random directions (rejected where they are nearly parallel).
fn plane(d: usize) -> impl Strategy<Value = (Vec<f32>, Vec<f32>)> {
    (prop::collection::vec(-1.0_f32..1.0, d), prop::collection::vec(-1.0_f32..1.0, d))
        .prop_filter("two independent directions", |(a, b)| {
            let (na, nb, ab) = (dot(a, a), dot(b, b), dot(a, b));
            na > 1e-2 && nb > 1e-2 && na * nb - ab * ab > 1e-2 * na * nb
        })
        .prop_map(|(a, b)| {
            let na = dot(&a, &a).sqrt();
            let u: Vec<f32> = a.iter().map(|x| x / na).collect();
            let ub = dot(&u, &b);
            let v: Vec<f32> = b.iter().zip(&u).map(|(x, y)| x - ub * y).collect();
            let nv = dot(&v, &v).sqrt();
            (u, v.iter().map(|x| x / nv).collect())
        })
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `⟨∇U(s), W∇U(s)⟩ = 0` for every skew `W` and state (paper §4).
    #[test]
    fn rotational_flow_is_orthogonal_to_the_gradient(
        (u, w, s) in (1_usize..=6).prop_flat_map(|d| (bumps(d, 3), skew(d), prop::collection::vec(0.0_f32..1.0, d)))
    ) {
        let d = u.dim();
        let (mut g, mut wg) = (vec![0.0; d], vec![0.0; d]);
        u.value_grad(&s, &mut g);
        w.apply(&g, &mut wg);
        let scale = dot(&g, &g) * w.as_slice().iter().fold(1.0_f32, |m, x| m.max(x.abs())) * d as f32;
        prop_assert!(dot(&g, &wg).abs() <= 1e-5 * scale.max(1e-12), "<g, Wg> = {}", dot(&g, &wg));
        prop_assert!(w.bilinear(&g, &g).abs() <= 1e-5 * scale.max(1e-12));
    }

    /// The rotation of a plane `(u, v)` is the skew matrix `u vᵀ − v uᵀ`: the reward
    /// with the plane in place of `W` is the reward with that matrix, and its flow
    /// is tangent to the level set (`⟨∇U, W_plane ∇U⟩ = 0`).
    #[test]
    fn a_rotation_plane_is_the_skew_matrix_it_spans(
        (u, (pu, pv), s, delta, u_mid) in (2_usize..=5).prop_flat_map(|d| (bumps(d, 3), plane(d), prop::collection::vec(0.0_f32..1.0, d), step(d), 0.1_f32..0.9))
    ) {
        let d = u.dim();
        let w = SkewMatrix::from_plane(&pu, &pv).unwrap();
        for i in 0..d {
            for j in 0..d {
                prop_assert!((w.get(i, j) + w.get(j, i)).abs() <= 1e-7);
            }
        }
        let field = VectorField::new(u_mid, w).unwrap().with_coefficients(1.5, 2.0).unwrap();
        let mut g = vec![0.0; d];
        let us = u.value_grad(&s, &mut g);
        let by_matrix = field.terms(us, &g, 0.0, &delta);
        let by_plane = field.terms_in_plane(us, &g, 0.0, &delta, (&pu, &pv));
        let scale = dot(&g, &g).sqrt() * dot(&delta, &delta).sqrt();
        prop_assert_eq!(by_matrix.alignment, by_plane.alignment);
        prop_assert!((by_matrix.rotation - by_plane.rotation).abs() <= ROUNDING * scale.max(1e-6),
            "rotation {} by the matrix, {} by the plane", by_matrix.rotation, by_plane.rotation);
        let tangent = field.terms_in_plane(us, &g, 0.0, &g, (&pu, &pv)).rotation;
        prop_assert!(tangent.abs() <= ROUNDING * dot(&g, &g).max(1e-12), "<g, W g> = {tangent}");
    }

    /// Theorem 1, claim 1: `|α(s)⟨∇U, Δs⟩ + Ψ(s') − Ψ(s)| ≤ (L_Ψ/2)‖Δs‖²`, with
    /// `L_Ψ = G² + H` from the oracle's global bounds (see `CurvatureBounds`).
    #[test]
    fn alignment_is_a_potential_difference_up_to_second_order(
        (u, s, delta, u_mid) in (1_usize..=4).prop_flat_map(|d| (bumps(d, 3), prop::collection::vec(0.0_f32..1.0, d), step(d), 0.1_f32..0.9))
    ) {
        let d = u.dim();
        let field = VectorField::new(u_mid, SkewMatrix::zeros(d)).unwrap();
        let s_next: Vec<f32> = s.iter().zip(&delta).map(|(a, b)| a + b).collect();
        let mut g = vec![0.0; d];
        let us = u.value_grad(&s, &mut g);
        let un = u.value(&s_next);
        let align = field.terms(us, &g, un, &delta).alignment;
        let eps = align + psi(un, u_mid) - psi(us, u_mid);
        let l_psi = u.curvature_bounds().unwrap().psi_curvature();
        let bound = 0.5 * l_psi * dot(&delta, &delta);
        prop_assert!(eps.abs() <= bound + 1e-6, "|ε| = {} > L/2‖Δs‖² = {bound}", eps.abs());
        // And α agrees with the paper's literal definition sign(U_mid − U)·tanh|U − U_mid|.
        let literal = (u_mid - us).signum() * (us - u_mid).abs().tanh();
        prop_assert!((alpha(us, u_mid) - literal).abs() <= 1e-6);
    }

    /// Lemma 1, closed loops: the alignment reward summed around a closed polygon
    /// telescopes, `Σ α⟨∇U, Δs⟩ = Σ ε`, so it is bounded by `Σ (L_Ψ/2)‖Δs‖²` (which
    /// goes to 0 as the polygon is subdivided); the potential-difference form sums to 0.
    #[test]
    fn alignment_sums_to_zero_around_closed_polygons(
        u in bumps(2, 3),
        vertices in prop::collection::vec((0.0_f32..1.0, 0.0_f32..1.0), 3..7),
        u_mid in 0.2_f32..0.8,
    ) {
        let gradient = Shaping::VectorField(VectorField::new(u_mid, SkewMatrix::planar()).unwrap().with_coefficients(1.0, 0.0).unwrap());
        let potential = Shaping::VectorField(
            VectorField::new(u_mid, SkewMatrix::planar()).unwrap().with_coefficients(1.0, 0.0).unwrap().with_alignment(Alignment::PotentialDifference),
        );
        let l_psi = u.curvature_bounds().unwrap().psi_curvature();
        let pts: Vec<Vec2> = vertices.iter().map(|&(x, y)| Vec2::new(x, y)).collect();
        let (mut sum, mut sum_pot, mut bound, mut variation) = (0.0_f32, 0.0_f32, 0.0_f32, 0.0_f32);
        let per_edge = 400;
        for k in 0..pts.len() {
            let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
            for m in 0..per_edge {
                let s = a.lerp(b, m as f32 / per_edge as f32);
                let sn = a.lerp(b, (m + 1) as f32 / per_edge as f32);
                let r = gradient.reward_2d(&u, s, sn);
                sum += r;
                variation += r.abs();
                sum_pot += potential.reward_2d(&u, s, sn);
                bound += 0.5 * l_psi * (sn - s).length_squared();
            }
        }
        prop_assert!(sum.abs() <= bound + ROUNDING, "loop sum {sum}, bound {bound}, variation {variation}");
        prop_assert!(sum_pot.abs() <= ROUNDING, "potential-difference loop sum {sum_pot}");
    }

    /// Lemma 1 on the level set, and the rotational term: along any piece of the
    /// level set `U = U_mid` the alignment reward is ≈ 0, while the rotational reward
    /// is `Σ β⟨W∇U, Δs⟩ ≈ w·∮‖∇U‖ > 0` when the curve is traversed in `W`'s direction
    /// (the superlevel set on its left for `w > 0`), and negative against it.
    #[test]
    fn rotation_pays_for_orbiting_in_ws_direction(u in bumps(2, 3), u_mid in 0.2_f32..0.8, weight in prop_oneof![0.2_f32..3.0, -3.0_f32..-0.2]) {
        let grid = LevelSetGrid::unit_square(256);
        prop_assume!(check_regularity(&u, u_mid, 0.5, &grid).is_ok());
        let field = VectorField::new(u_mid, SkewMatrix::plane(2, 0, 1, weight).unwrap()).unwrap();
        let reward = Shaping::VectorField(field.clone());
        let against = Shaping::VectorField(VectorField { w: field.w.negated(), ..field.clone() });
        for curve in extract_level_set(&u, u_mid, &grid).unwrap() {
            let n = 512;
            let mut pts = curve.resample(n);
            if curve.closed { pts.push(pts[0]); }
            // Orient the curve so that {U > U_mid} lies on its left.
            let (a, b) = (pts[0], pts[1]);
            let left = (a + b) * 0.5 + (b - a).perp().normalize_or_zero() * 1e-3;
            if u.value_grad_2d(left).0 < u_mid { pts.reverse(); }
            let (mut rot, mut rot_against, mut align, mut expected) = (0.0_f32, 0.0_f32, 0.0_f32, 0.0_f32);
            let Shaping::VectorField(v) = &reward else { unreachable!() };
            for w in pts.windows(2) {
                let (s, sn) = (w[0], w[1]);
                let (us, g) = u.value_grad_2d(s);
                let t = v.terms_2d(us, g, 0.0, sn - s);
                rot += t.rotation;
                align += t.alignment;
                rot_against += against.reward_2d(&u, s, sn) - t.alignment;
                expected += weight * g.length() * (sn - s).length();
                // β = 1 on the level set.
                prop_assert!((beta(us, u_mid) - 1.0).abs() < 1e-3);
            }
            prop_assert!(expected.abs() > 0.0);
            prop_assert!(rot.signum() == weight.signum() && rot_against.signum() == -weight.signum(), "rot {rot}, against {rot_against}, w {weight}");
            prop_assert!((rot - expected).abs() <= 0.05 * expected.abs(), "rotation {rot} vs w·∮‖∇U‖ = {expected}");
            prop_assert!((rot + rot_against).abs() <= 1e-3 * expected.abs());
            prop_assert!(align.abs() <= 0.01 * expected.abs() + ROUNDING, "alignment on the level set {align}");
        }
    }

    /// `α > 0` below the level, `α < 0` above it; `β = 1` on it and `0 < β ≤ 1`
    /// everywhere — checked on the reward itself: a step along `∇U` has the sign of `α`,
    /// a step along `W∇U` is paid `β·‖W∇U‖·h`.
    #[test]
    fn signs_of_alpha_and_beta_in_the_reward(u in bumps(2, 3), s in (0.0_f32..1.0, 0.0_f32..1.0), u_mid in 0.1_f32..0.9) {
        let field = VectorField::new(u_mid, SkewMatrix::planar()).unwrap();
        let s = Vec2::new(s.0, s.1);
        let (us, g) = u.value_grad_2d(s);
        prop_assume!(g.length() > 1e-3 && (us - u_mid).abs() > 1e-4);
        let h = 1e-3 / g.length();
        let t = field.terms_2d(us, g, 0.0, g * h);
        if us < u_mid {
            prop_assert!(t.alignment > 0.0 && alpha(us, u_mid) > 0.0);
        } else {
            prop_assert!(t.alignment < 0.0 && alpha(us, u_mid) < 0.0);
        }
        let wg = SkewMatrix::planar().apply_2d(g);
        let t = field.terms_2d(us, g, 0.0, wg * h);
        let b = t.rotation / (wg.length_squared() * h);
        prop_assert!((b - beta(us, u_mid)).abs() <= 1e-4, "β from the reward {b} vs β {}", beta(us, u_mid));
        prop_assert!(b > 0.0 && b <= 1.0 + 1e-6);
        prop_assert!((b - (1.0 - (us - u_mid).tanh().abs())).abs() <= 1e-4);
    }

    #[test]
    fn alpha_and_beta_as_functions(u in -2.0_f32..4.0, u_mid in -1.0_f32..2.0) {
        prop_assume!(u != u_mid);
        prop_assert_eq!(alpha(u, u_mid) > 0.0, u < u_mid);
        prop_assert!(beta(u, u_mid) > 0.0 && beta(u, u_mid) < 1.0);
        prop_assert_eq!(beta(u_mid, u_mid), 1.0);
        prop_assert_eq!(alpha(u_mid, u_mid), 0.0);
        prop_assert!(psi(u, u_mid) > 0.0 && psi(u_mid, u_mid) == 0.0);
    }
}
