//! Throughput of the batched oracle + vector-field reward: shaped
//! transitions per second for one and three bumps at batch 4 096 and 65 536, on the
//! global rayon pool (all cores).
//!
//! `cargo bench -p frontier-shaping --bench shaping`

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use oracle::OracleConfig;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shaping::ShapingConfig;

/// Uniform states in the unit square and next states one random action away.
fn transitions(n: usize) -> (Vec<f32>, Vec<f32>) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let states: Vec<f32> = (0..2 * n).map(|_| rng.random_range(0.0..1.0)).collect();
    let next = states.iter().map(|x| x + rng.random_range(-0.1..0.1)).collect();
    (states, next)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("vector_field_fill");
    for (name, oracle) in
        [("one_bump", OracleConfig::pure_exploration()), ("three_bumps", OracleConfig::goal_directed())]
    {
        let u = oracle.build().unwrap();
        for config in [ShapingConfig::vector_field(), ShapingConfig::state_intrinsic()] {
            let kind =
                if matches!(config, ShapingConfig::VectorField { .. }) { "vector_field" } else { "state_intrinsic" };
            let reward = config.build(2).unwrap();
            for n in [4096_usize, 65536] {
                let (states, next) = transitions(n);
                let mut out = vec![0.0_f32; n];
                group.throughput(Throughput::Elements(n as u64));
                group.bench_with_input(BenchmarkId::new(format!("{kind}/{name}"), n), &n, |b, _| {
                    b.iter(|| reward.fill(&u, &states, &next, &mut out).unwrap());
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
