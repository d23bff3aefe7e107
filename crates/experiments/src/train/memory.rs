//! The memory a run needs, estimated from its config before any work, and
//! checked against what this process may use: a config too big for the machine
//! is refused with the estimate and the fields that drive it, instead of failing
//! inside libtorch or the allocator part-way through (`docs/reproduction.md`,
//! "Everything is checked before anything starts").
//!
//! The estimate is the sum of the parts below, each an upper bound for its
//! data (the formulas are in [`parts`]); the allocator's and libtorch's own
//! overheads come on top as a fixed reserve.

use crate::config::RunConfig;
use crate::error::ConfigError;
use crate::output::record::VISITATION_CELLS;

/// Memory of the program itself with libtorch loaded (resident, measured: about
/// 140 MB for a small run), rounded up.
const PROGRAM: f64 = 0.3 * GIB;

/// Address space a process takes beyond what it stores (libtorch's code, thread
/// stacks, the allocator's per-thread arenas), for a limit on the address space
/// rather than on resident memory (measured: 1.1 GB for a small run).
const ADDRESS_SPACE: f64 = 2.0 * GIB;

const GIB: f64 = (1u64 << 30) as f64;

/// One part of a run's memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// What it holds.
    pub what: &'static str,
    /// The config fields that set its size.
    pub fields: &'static str,
    /// Its size in bytes.
    pub bytes: f64,
}

/// The parts of the memory the runs `runs` need when they are trained together
/// (one learner with an agent per run, as a batch of seeds is), the program's
/// own memory aside.
pub fn parts(runs: &[&RunConfig]) -> Vec<Part> {
    let mut parts: Vec<Part> = Vec::new();
    let mut add = |what: &'static str, fields: &'static str, bytes: f64| match parts.iter_mut().find(|p| p.what == what)
    {
        Some(p) => p.bytes += bytes,
        None => parts.push(Part { what, fields, bytes }),
    };
    let agents = runs.len() as f64;
    for run in runs {
        let (t, env) = (&run.train, &run.env);
        let od = env.obs_dim();
        let learner = run.learner.memory(od, 2, t.env_steps);
        add(
            "the networks with their gradients and Adam moments",
            "learner.critic_hidden, learner.actor",
            learner.networks,
        );
        add("one update's minibatch and activations", "learner.batch_size, learner.critic_hidden", learner.update);
        add("the replay buffer", "learner.replay_capacity, train.env_steps", learner.replay);
        // Per environment: its observation, final observation and action, its
        // rewards and flags, its random stream and episode statistics.
        add("the training environments", "train.n_envs", t.n_envs as f64 * ((2 * od + 12) as f64 * 4.0 + 128.0));
        // An evaluation keeps every step of every episode: its state (8 bytes)
        // and its rewards and flags (12). The batch's evaluation holds one per
        // agent, the latest one is kept, and the final evaluations keep the two
        // deterministic ones and hand each to the recording; the
        // trajectories file (one line of about 110 characters per step of the
        // four final evaluations) is made in memory.
        let steps = t.eval_episodes as f64 * (f64::from(env.horizon) + 1.0);
        let copies = 2.0 * agents + 3.0;
        add(
            "the evaluations and eval/trajectories.csv",
            "train.eval_episodes, env.horizon",
            steps * (20.0 * copies + 4.0 * 110.0) / agents,
        );
        // Every evaluation's visitation density (a 64² grid of f32) is kept for the
        // recording and written into each checkpoint's state.json as text (up
        // to 12 characters a number).
        let evaluations = crate::train::total_updates(t) as f64 / t.eval_every_updates.max(1) as f64 + 4.0;
        let cells = (VISITATION_CELLS * VISITATION_CELLS) as f64;
        add(
            "the recording's visitation history",
            "train.eval_every_updates, train.env_steps",
            evaluations * cells * (4.0 + 2.0 * 12.0),
        );
        // The metrics' level-set grid (a value and its marching-squares cell
        // per grid point) and sample points; the scene's heat map (a value and a
        // colour per cell) and arrows. Shared by a batch.
        let m = &run.metrics;
        let grid = (m.grid_resolution as f64 + 1.0).powi(2) * 24.0 + m.coverage_points as f64 * 32.0;
        add(
            "the metrics' grid and level-set points",
            "metrics.grid_resolution, metrics.coverage_points",
            grid / agents,
        );
        let r = &run.record;
        let maps = (r.heat_resolution as f64).powi(2) * 24.0 + (r.arrows_per_axis as f64).powi(2) * 64.0;
        add("the recording's maps", "record.heat_resolution, record.arrows_per_axis", maps / agents);
    }
    parts
}

/// The memory this process may still use, in bytes, and what sets it: the
/// machine's available memory, the control group's limit, or the limit on the
/// process's address space, whichever is least. `None` when none can be read.
pub fn available() -> Option<(f64, &'static str)> {
    let mut limits: Vec<(f64, &'static str)> = Vec::new();
    let kib = |text: &str, key: &str| -> Option<f64> {
        let line = text.lines().find(|l| l.starts_with(key))?;
        Some(line[key.len()..].trim().trim_end_matches("kB").trim().parse::<f64>().ok()? * 1024.0)
    };
    if let Ok(text) = std::fs::read_to_string("/proc/meminfo")
        && let Some(bytes) = kib(&text, "MemAvailable:")
    {
        limits.push((bytes - PROGRAM, "the memory the machine has available (MemAvailable)"));
    }
    let read = |p: &str| std::fs::read_to_string(p).ok().and_then(|s| s.trim().parse::<f64>().ok());
    if let (Some(max), Some(current)) = (read("/sys/fs/cgroup/memory.max"), read("/sys/fs/cgroup/memory.current")) {
        limits.push((max - current - PROGRAM, "the control group's memory limit (memory.max)"));
    }
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: `getrlimit` writes into the struct it is given.
    if unsafe { libc::getrlimit(libc::RLIMIT_AS, &raw mut limit) } == 0 && limit.rlim_cur != libc::RLIM_INFINITY {
        let used = std::fs::read_to_string("/proc/self/status").ok().and_then(|t| kib(&t, "VmSize:")).unwrap_or(0.0);
        let left = limit.rlim_cur as f64 - used.max(ADDRESS_SPACE);
        limits.push((left, "the process's address-space limit (RLIMIT_AS, ulimit -v)"));
    }
    limits.into_iter().min_by(|a, b| a.0.total_cmp(&b.0))
}

/// Refuses runs that, trained together, need more memory than this process may
/// use ([`available`]), naming the fields of the largest part and listing every
/// part. Nothing is checked where no limit can be read.
pub fn check(runs: &[&RunConfig]) -> Result<(), ConfigError> {
    let Some((free, what)) = available() else {
        return Ok(());
    };
    check_against(runs, free, what)
}

/// [`check`] against `free` bytes, limited by `what`.
pub fn check_against(runs: &[&RunConfig], free: f64, what: &str) -> Result<(), ConfigError> {
    let mut parts = parts(runs);
    let need: f64 = parts.iter().map(|p| p.bytes).sum();
    if need <= free {
        return Ok(());
    }
    parts.sort_by(|a, b| b.bytes.total_cmp(&a.bytes));
    let list: Vec<String> = parts
        .iter()
        .filter(|p| p.bytes >= 0.01 * need)
        .map(|p| format!("{} {} ({})", p.what, size(p.bytes), p.fields))
        .collect();
    let seeds = if runs.len() > 1 { format!(" ({} seeds trained as one batch)", runs.len()) } else { String::new() };
    Err(ConfigError {
        field: parts[0].fields.split(", ").next().unwrap_or("learner").to_string(),
        problem: format!(
            "the run{seeds} needs about {} of memory, more than the {} left by {what}: {}. Lower the fields of the largest part{}",
            size(need),
            size(free.max(0.0)),
            list.join("; "),
            if runs.len() > 1 { ", or train the seeds apart (--separate-seeds)" } else { "" }
        ),
    })
}

/// `bytes` for a reader: `1.5 GiB`, `320 MiB`.
fn size(bytes: f64) -> String {
    if bytes >= GIB { format!("{:.1} GiB", bytes / GIB) } else { format!("{:.0} MiB", bytes / (1u64 << 20) as f64) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default profile's goal-directed vector-field run.
    fn default_run() -> RunConfig {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default/goal-directed");
        RunConfig::from_profile(&dir, "vector-field").unwrap()
    }

    #[test]
    fn the_default_run_fits_in_a_gigabyte() {
        let run = default_run();
        let need: f64 = parts(&[&run]).iter().map(|p| p.bytes).sum();
        assert!(need < GIB, "{need}");
        assert!(check_against(&[&run], GIB, "a test").is_ok());
    }

    #[test]
    fn a_run_too_big_is_refused_naming_the_fields_that_drive_it() {
        let mut run = default_run();
        run.learner.critic_hidden = 16_384;
        let e = check_against(&[&run], 8.0 * GIB, "a test's limit").unwrap_err();
        assert_eq!(e.field, "learner.critic_hidden", "{e}");
        assert!(e.problem.contains("more than the 8.0 GiB left by a test's limit"), "{e}");
        assert!(e.problem.contains("the networks with their gradients and Adam moments"), "{e}");

        let mut run = default_run();
        run.train.eval_episodes = 1 << 20;
        let e = check_against(&[&run], 8.0 * GIB, "a test's limit").unwrap_err();
        assert_eq!(e.field, "train.eval_episodes", "{e}");

        // A batch of seeds needs each seed's learner.
        let mut run = default_run();
        run.learner.critic_hidden = 4096;
        let one: f64 = parts(&[&run]).iter().map(|p| p.bytes).sum();
        assert!(check_against(&[&run], 1.2 * one, "a test").is_ok());
        let e = check_against(&[&run, &run], 1.2 * one, "a test").unwrap_err();
        assert!(e.problem.contains("2 seeds trained as one batch") && e.problem.contains("--separate-seeds"), "{e}");
    }

    /// What `config::limits` promises: each maximum, the other fields at the
    /// default profile's values, fits in 16 GB.
    #[test]
    fn every_documented_maximum_fits_in_16_gb() {
        use crate::config::limits;
        use sac_flow::{ActorConfig, FlowConfig};
        type Set = fn(&mut RunConfig);
        let maxima: [(&str, Set); 12] = [
            ("train.n_envs", |r| r.train.n_envs = limits::ENVS),
            ("train.eval_episodes", |r| r.train.eval_episodes = limits::EVAL_EPISODES),
            ("env.horizon", |r| r.env.horizon = boxworld::MAX_HORIZON),
            ("learner.batch_size", |r| r.learner.batch_size = limits::BATCH),
            ("learner.replay_capacity", |r| r.learner.replay_capacity = limits::REPLAY),
            ("learner.critic_hidden", |r| r.learner.critic_hidden = limits::WIDTH),
            ("learner.actor.hidden (flow)", |r| {
                r.learner.actor = ActorConfig::Flow(FlowConfig { hidden: limits::WIDTH, ..FlowConfig::default() })
            }),
            ("learner.actor.blocks", |r| {
                r.learner.actor = ActorConfig::Flow(FlowConfig { blocks: limits::BLOCKS, ..FlowConfig::default() })
            }),
            ("metrics.grid_resolution", |r| r.metrics.grid_resolution = limits::GRID),
            ("metrics.coverage_points", |r| r.metrics.coverage_points = limits::POINTS),
            ("record.heat_resolution", |r| r.record.heat_resolution = limits::GRID),
            ("record.arrows_per_axis", |r| r.record.arrows_per_axis = limits::GRID),
        ];
        for (field, set) in maxima {
            let mut run = default_run();
            set(&mut run);
            assert!(check_against(&[&run], 16e9, "16 GB").is_ok(), "{field}: {:?}", parts(&[&run]));
        }
    }

    #[test]
    fn a_limit_is_read_on_linux() {
        let (free, what) = available().expect("/proc/meminfo");
        assert!(free > 0.0, "{free} {what}");
    }
}
