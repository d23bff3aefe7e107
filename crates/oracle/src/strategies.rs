//! proptest strategies for oracles (feature `proptest`), exported once, as nalgebra
//! exports its own, so that every crate's property tests draw their bumps the same
//! way.

use std::ops::{Range, RangeInclusive};

use proptest::prelude::*;

use crate::{AnyOracle, BumpConfig, OracleConfig};

/// A Gaussian bump in `d` dimensions: every coordinate of its centre in `center`,
/// its width `σ` in `sigma` and its height in `amplitude`.
pub fn bump(
    d: usize,
    center: Range<f32>,
    sigma: Range<f32>,
    amplitude: Range<f32>,
) -> impl Strategy<Value = BumpConfig> {
    (prop::collection::vec(center, d), sigma, amplitude).prop_map(|(center, sigma, amplitude)| BumpConfig {
        center,
        sigma,
        amplitude,
    })
}

/// A sum of `count` bumps drawn from `bump`, built (the ranges of [`bump`] must
/// give valid bumps: `σ > 0`, a finite centre).
pub fn sum_of_bumps(
    bump: impl Strategy<Value = BumpConfig>,
    count: RangeInclusive<usize>,
) -> impl Strategy<Value = AnyOracle> {
    prop::collection::vec(bump, count)
        .prop_map(|bumps| OracleConfig::SumOfBumps { bumps }.build().expect("the strategy gives valid bumps"))
}
