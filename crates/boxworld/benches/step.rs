//! Environment steps per second of a box-world batch: pure exploration,
//! vector-field shaping, simulator dynamics, autoreset — the step the numpy peer
//! (`benches/numpy_step.py`) times, with every SIMD kernel this CPU runs.
//! `cargo xtask bench boxworld` runs both.

use boxworld::{Batch, BoxWorldConfig, Kernel};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use oracle::OracleConfig;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shaping::ShapingConfig;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("boxworld_step");
    for kernel in Kernel::supported() {
        for n in [1_usize, 64, 4096, 65536] {
            let mut batch = Batch::new(
                BoxWorldConfig::default(),
                OracleConfig::pure_exploration().build().unwrap(),
                ShapingConfig::vector_field().build(2).unwrap(),
                n,
                0,
            )
            .unwrap();
            batch.set_kernel(kernel).unwrap();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
            let actions: Vec<f32> = (0..2 * n).map(|_| rng.random_range(-0.1..0.1)).collect();
            group.throughput(Throughput::Elements(n as u64));
            group.bench_with_input(BenchmarkId::new(kernel.name(), n), &n, |b, _| {
                b.iter(|| batch.step(&actions).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
