//! Environment steps per second of a box-world batch: pure exploration,
//! vector-field shaping, simulator dynamics, autoreset — the step the numpy peer
//! (`benches/numpy_step.py`) times, with every SIMD kernel this CPU runs.
//! `cargo xtask bench boxworld` runs both.
//!
//! Each kernel is timed twice: called from a thread outside rayon's pool
//! (`boxworld_step`: each step of more than one chunk wakes a pool thread and puts
//! the caller to sleep until it is done), and with the calling thread one of the
//! pool's threads (`boxworld_step_in_pool`, a pool of as many threads built with
//! `ThreadPoolBuilder::use_current_thread`: the caller steps chunks itself and
//! nobody sleeps between steps), the way a program that steps big batches in a loop
//! is best run.

use boxworld::{Batch, BoxWorldConfig, Kernel};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use oracle::OracleConfig;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shaping::ShapingConfig;

const SIZES: [usize; 4] = [1, 64, 4096, 65536];

/// A pure-exploration batch of `n` environments stepping with `kernel`, and the
/// fixed actions it is stepped with.
fn batch(kernel: Kernel, n: usize) -> (Batch, Vec<f32>) {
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
    (batch, actions)
}

/// Every kernel at every size in one criterion group, each step run inside `pool`
/// where one is given (the calling thread being one of its threads).
fn step_group(c: &mut Criterion, name: &str, pool: Option<&rayon::ThreadPool>) {
    let mut group = c.benchmark_group(name);
    for kernel in Kernel::supported() {
        for n in SIZES {
            let (mut batch, actions) = batch(kernel, n);
            group.throughput(Throughput::Elements(n as u64));
            group.bench_with_input(BenchmarkId::new(kernel.name(), n), &n, |b, _| {
                let mut time = || b.iter(|| batch.step(&actions).unwrap());
                match pool {
                    Some(pool) => pool.install(time),
                    None => time(),
                }
            });
        }
    }
    group.finish();
}

fn bench(c: &mut Criterion) {
    step_group(c, "boxworld_step", None);
    // From here on this thread is a thread of `pool` (it cannot leave it again), so
    // the steps above were all timed first.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .use_current_thread()
        .build()
        .expect("a thread pool");
    step_group(c, "boxworld_step_in_pool", Some(&pool));
}

criterion_group!(benches, bench);
criterion_main!(benches);
