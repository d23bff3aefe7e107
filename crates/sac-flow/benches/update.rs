//! Full SAC updates per second at batch 256 per agent: the tanh-Gaussian actor
//! and the flow actor with 4 blocks, for one agent and for a batch of 8 (one
//! update of the batch updates all 8: seed-updates per second are 8 times its
//! rate), and the flows with 32 and 64 blocks for one agent (width 256,
//! embedding 64), 2-D observations and actions, on the CPU. The batches of 8 are
//! measured twice: as one learner on libtorch's threads, and as a `Team` of one
//! group per thread, each group on one libtorch thread (the numbers of which do
//! not depend on the thread count), 8 updates a call as in training. A team of 3
//! agents on the threads measures the case that does not divide evenly.
//! `benches/sac_update.py` runs the identical update in PyTorch, batched the same
//! way; `cargo xtask bench sac` runs both in one go.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sac_flow::{ActorConfig, FlowConfig, Minibatch, ReplayBuffer, Sac, SacConfig, Team};
use tch::Device;

/// Updates per `Team::update_many` call: the training step's `updates_per_step`.
const UPDATES_PER_CALL: usize = 8;

fn bench(c: &mut Criterion) {
    let threads: i32 = std::env::var("FRONTIER_TORCH_THREADS").ok().and_then(|t| t.parse().ok()).unwrap_or(2);
    // Before libtorch starts its worker threads, so that they inherit FTZ/DAZ.
    sac_flow::flush_denormals();
    tch::set_num_threads(threads);
    let mut replay = ReplayBuffer::new(10_000, 2, 2, 0).unwrap();
    let n = 10_000;
    let obs: Vec<f32> = (0..2 * n).map(|k| ((k * 7919 % 10_007) as f32) / 10_007.0).collect();
    let actions: Vec<f32> = (0..2 * n).map(|k| ((k * 104_729 % 10_007) as f32) / 50_035.0 - 0.1).collect();
    let rewards: Vec<f32> = (0..n).map(|k| ((k % 13) as f32) / 13.0).collect();
    let next: Vec<f32> = obs.iter().map(|x| (x + 0.01).min(1.0)).collect();
    replay.push_batch(&obs, &actions, &rewards, &next, &vec![false; n], &vec![false; n]).unwrap();

    let mut group = c.benchmark_group("sac_update_batch256");
    group.sample_size(10);
    let flow = |blocks| ActorConfig::Flow(FlowConfig::with_blocks(blocks));
    for (name, agents, actor) in [
        ("gaussian", 1, ActorConfig::Gaussian { hidden: 256 }),
        ("gaussian", 8, ActorConfig::Gaussian { hidden: 256 }),
        ("flow_k4", 1, flow(4)),
        ("flow_k4", 8, flow(4)),
        ("flow_k32", 1, flow(32)),
        ("flow_k64", 1, flow(64)),
    ] {
        let seeds: Vec<u64> = (0..agents).collect();
        let batch =
            Minibatch::concat(&seeds.iter().map(|_| replay.sample(256, Device::Cpu).unwrap()).collect::<Vec<_>>());
        let mut sac = Sac::batch(SacConfig { actor, ..SacConfig::paper() }, &seeds, 2, 2, Device::Cpu).unwrap();
        // Throughput in seed-updates: criterion's "elem/s" is seed-updates per second.
        group.throughput(Throughput::Elements(agents));
        group.bench_function(BenchmarkId::new(name, format!("S={agents}")), |b| b.iter(|| sac.update(&batch)));
    }
    // The same batches of 8 as teams: `threads` groups, one libtorch thread each,
    // and 3 agents, which do not divide over 2 threads (one group per agent, the
    // updates shared out). Each call is 8 updates, as a training step makes.
    tch::set_num_threads(1);
    for (name, agents, actor) in [
        ("gaussian", 8, ActorConfig::Gaussian { hidden: 256 }),
        ("flow_k4", 8, flow(4)),
        ("gaussian", 3, ActorConfig::Gaussian { hidden: 256 }),
    ] {
        let seeds: Vec<u64> = (0..agents).collect();
        let parts: Vec<Vec<Minibatch>> = (0..UPDATES_PER_CALL)
            .map(|_| seeds.iter().map(|_| replay.sample(256, Device::Cpu).unwrap()).collect())
            .collect();
        let config = SacConfig { actor, ..SacConfig::paper() };
        let mut team = Team::new(config, &seeds, threads as usize, 2, 2, Device::Cpu).unwrap();
        group.throughput(Throughput::Elements(agents * UPDATES_PER_CALL as u64));
        group.bench_function(BenchmarkId::new(name, format!("S={agents} team of {threads}")), |b| {
            b.iter(|| team.update_many(&parts, None))
        });
    }
    tch::set_num_threads(threads);
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
