//! The paper's Assumption 1: `U_mid` is a regular value, `‖∇U‖ ≥ g0` on the level set.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::{LevelSetGrid, Oracle, OracleError, extract_level_set};

/// What a regularity check found on the level set `U = u_mid`.
#[derive(Debug, Clone, PartialEq)]
pub struct RegularityReport {
    /// Smallest `‖∇U‖` over the level-set points checked.
    pub min_grad_norm: f32,
    /// The point where it was found.
    pub at: Vec<f32>,
    /// How many level-set points were checked.
    pub points_checked: usize,
}

fn check(u_mid: f32, g0: f32, report: Option<RegularityReport>) -> Result<RegularityReport, OracleError> {
    let report = report.ok_or(OracleError::EmptyLevelSet { u_mid })?;
    if report.min_grad_norm < g0 {
        return Err(OracleError::NotRegular { u_mid, min_grad_norm: report.min_grad_norm, at: report.at, g0 });
    }
    Ok(report)
}

fn validate_g0(g0: f32) -> Result<(), OracleError> {
    if g0.is_finite() && g0 >= 0.0 { Ok(()) } else { Err(OracleError::field("g0", "a finite number >= 0", g0)) }
}

/// Checks Assumption 1 for a 2-D oracle on the level set extracted by marching
/// squares over `grid`. Fails when the level set is empty in the box or when
/// `min ‖∇U‖ < g0` on it.
pub fn check_regularity<O: Oracle + ?Sized>(
    oracle: &O,
    u_mid: f32,
    g0: f32,
    grid: &LevelSetGrid,
) -> Result<RegularityReport, OracleError> {
    validate_g0(g0)?;
    let curves = extract_level_set(oracle, u_mid, grid)?;
    let points: Vec<_> = curves.iter().flat_map(|c| &c.points).collect();
    let best =
        points.iter().map(|p| (oracle.value_grad_2d(**p).1.length(), **p)).min_by(|a, b| a.0.total_cmp(&b.0)).map(
            |(g, p)| RegularityReport { min_grad_norm: g, at: p.to_array().to_vec(), points_checked: points.len() },
        );
    check(u_mid, g0, best)
}

/// Checks Assumption 1 in any dimension: `samples` seeded uniform points of the box
/// `[lo, hi]` are projected onto the level set by Newton steps along `∇U`
/// (`s ← s − (U(s) − u_mid)·∇U/‖∇U‖²`), and `‖∇U‖` is measured where they converge.
pub fn check_regularity_sampled<O: Oracle + ?Sized>(
    oracle: &O,
    u_mid: f32,
    g0: f32,
    lo: &[f32],
    hi: &[f32],
    samples: usize,
    seed: u64,
) -> Result<RegularityReport, OracleError> {
    validate_g0(g0)?;
    let d = oracle.dim();
    crate::check_len("lo", lo.len(), d)?;
    crate::check_len("hi", hi.len(), d)?;
    if let Some(i) = (0..d).find(|&i| !(lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i])) {
        return Err(OracleError::field(
            format!("hi[{i}]"),
            format!("a finite number above lo[{i}] = {}", lo[i]),
            hi[i],
        ));
    }
    if !u_mid.is_finite() {
        return Err(OracleError::field("u_mid", "a finite number", u_mid));
    }
    let tolerance = 1e-5 * u_mid.abs().max(1.0);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let (mut s, mut grad) = (vec![0.0_f32; d], vec![0.0_f32; d]);
    let mut best: Option<RegularityReport> = None;
    let mut converged = 0;
    for _ in 0..samples {
        for i in 0..d {
            s[i] = rng.random_range(lo[i]..hi[i]);
        }
        for _ in 0..64 {
            let u = oracle.value_grad(&s, &mut grad);
            let g2: f32 = grad.iter().map(|g| g * g).sum();
            if (u - u_mid).abs() <= tolerance {
                converged += 1;
                let g = g2.sqrt();
                if best.as_ref().is_none_or(|b| g < b.min_grad_norm) {
                    best = Some(RegularityReport { min_grad_norm: g, at: s.clone(), points_checked: 0 });
                }
                break;
            }
            if g2 <= f32::MIN_POSITIVE {
                break;
            }
            let step = (u - u_mid) / g2;
            s.iter_mut().zip(&grad).for_each(|(x, g)| *x -= step * g);
            if (0..d).any(|i| !(lo[i]..=hi[i]).contains(&s[i])) {
                break;
            }
        }
    }
    if let Some(b) = best.as_mut() {
        b.points_checked = converged;
    }
    check(u_mid, g0, best)
}
