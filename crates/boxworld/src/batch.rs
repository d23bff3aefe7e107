//! A batch of `N` box-world environments stepped in parallel over flat buffers.

use glam::Vec2;
use oracle::{AnyOracle, Oracle};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use shaping::Shaping;

use crate::error::check_len;
use crate::{BoxWorldConfig, BoxWorldError, Dynamics, TaskConfig, TimeEmbedding};

/// Environments per rayon task. Chunks are fixed, so the work split — and with one
/// RNG per environment, every number — is the same on any thread count.
pub const ENV_CHUNK: usize = 1024;

/// Statistics of one finished episode.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpisodeStats {
    /// Sum of base (task) rewards.
    pub base_return: f32,
    /// Sum of shaping rewards.
    pub shaping_return: f32,
    /// Number of steps.
    pub length: u32,
    /// Transitions with `U(s') > U_mid + unsafe_margin`.
    pub unsafe_transitions: u32,
    /// Transitions starting in the band `|U(s) − U_mid| ≤ band`.
    pub band_transitions: u32,
    /// Whether the episode ended by reaching the goal (not by the horizon).
    pub terminated: bool,
}

/// One environment's private state.
#[derive(Debug, Clone)]
struct Env {
    s: Vec2,
    /// `U(s)` and `∇U(s)` of the current state, computed once when it was entered.
    u: f32,
    grad: Vec2,
    t: u32,
    rng: Xoshiro256PlusPlus,
    episode: EpisodeStats,
}

/// The RNG of environment `index` of a batch seeded with `seed`. `index ↦ index·φ`
/// is injective modulo 2⁶⁴, so the environments of a batch get distinct streams;
/// `seed_from_u64` expands the 64 bits with SplitMix64.
fn env_rng(seed: u64, index: usize) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// What every environment of a step reads: the configuration, oracle and reward.
struct Model<'a> {
    config: &'a BoxWorldConfig,
    oracle: &'a AnyOracle,
    shaping: &'a Shaping,
    inv_scale: f32,
    obs_dim: usize,
}

impl<'a> Model<'a> {
    /// Borrows the parts of a batch that every environment reads (a free constructor,
    /// so that the batch's buffers stay free to borrow mutably beside it).
    fn new(config: &'a BoxWorldConfig, oracle: &'a AnyOracle, shaping: &'a Shaping) -> Self {
        Self { config, oracle, shaping, inv_scale: 1.0 / oracle.scale(), obs_dim: config.obs_dim() }
    }

    /// Steps every environment of a chunk.
    fn run(&self, c: Chunk<'_>) {
        let od = self.obs_dim;
        let rows = c
            .envs
            .iter_mut()
            .zip(c.actions.chunks_exact(2))
            .zip(c.obs.chunks_exact_mut(od).zip(c.final_obs.chunks_exact_mut(od)))
            .zip(c.reward.iter_mut().zip(c.reward_base.iter_mut()).zip(c.reward_shaping.iter_mut()))
            .zip(c.terminated.iter_mut().zip(c.truncated.iter_mut()).zip(c.episodes.iter_mut()));
        for ((((env, action), (obs, final_obs)), ((reward, reward_base), reward_shaping)), ((terminated, truncated), episode)) in rows {
            self.step(env, action, Row { obs, final_obs, reward, reward_base, reward_shaping, terminated, truncated, episode });
        }
    }

    fn reset(&self, env: &mut Env) {
        let (lo, hi) = (self.config.start_lo, self.config.start_hi);
        let x = if lo[0] < hi[0] { env.rng.random_range(lo[0]..hi[0]) } else { lo[0] };
        let y = if lo[1] < hi[1] { env.rng.random_range(lo[1]..hi[1]) } else { lo[1] };
        self.place(env, Vec2::new(x, y));
    }

    fn place(&self, env: &mut Env, s: Vec2) {
        let (u, grad) = self.oracle.value_grad_2d(s);
        (env.s, env.u, env.grad, env.t, env.episode) = (s, u, grad, 0, EpisodeStats::default());
    }

    #[inline]
    fn write_obs(&self, s: Vec2, t: u32, out: &mut [f32]) {
        out[0] = s.x;
        out[1] = s.y;
        if self.obs_dim > 2 {
            self.config.time_embedding.write(t as f32 / self.config.horizon as f32, &mut out[2..]);
        }
    }

    /// One environment's step (SPEC §4), in a fixed order of RNG draws.
    #[inline]
    fn step(&self, env: &mut Env, action: &[f32], out: Row<'_>) {
        let c = self.config;
        let lim = c.action_limit;
        let a = Vec2::new(action[0], action[1]).clamp(Vec2::splat(-lim), Vec2::splat(lim));
        let n = Vec2::new(env.rng.sample(StandardNormal), env.rng.sample(StandardNormal));
        let mut s_next = env.s + a + n * c.noise_std;
        if c.dynamics == Dynamics::Real {
            let xi = Vec2::new(env.rng.sample(StandardNormal), env.rng.sample(StandardNormal));
            s_next += xi * (c.real_noise_kappa * env.u * self.inv_scale);
        }
        let s_next = s_next.clamp(Vec2::ZERO, Vec2::ONE);
        let (u_next, grad_next) = self.oracle.value_grad_2d(s_next);

        let (base, reached) = c.task.base_reward(env.s, s_next);
        let shaped = self.shaping.reward_2d_from(env.u, env.grad, u_next, s_next - env.s);
        let m = c.monitor;
        let ep = &mut env.episode;
        ep.base_return += base;
        ep.shaping_return += shaped;
        ep.length += 1;
        ep.unsafe_transitions += (u_next > m.u_mid + m.unsafe_margin) as u32;
        ep.band_transitions += ((env.u - m.u_mid).abs() <= m.band) as u32;
        env.t += 1;
        let truncated = !reached && env.t >= c.horizon;

        *out.reward_base = base;
        *out.reward_shaping = shaped;
        *out.reward = base + shaped;
        *out.terminated = reached;
        *out.truncated = truncated;
        self.write_obs(s_next, env.t, out.final_obs);
        if reached || truncated {
            ep.terminated = reached;
            *out.episode = Some(*ep);
            self.reset(env);
            self.write_obs(env.s, 0, out.obs);
        } else {
            *out.episode = None;
            (env.s, env.u, env.grad) = (s_next, u_next, grad_next);
            out.obs.copy_from_slice(out.final_obs);
        }
    }
}

/// A contiguous run of environments with their slices of every buffer.
struct Chunk<'a> {
    envs: &'a mut [Env],
    actions: &'a [f32],
    obs: &'a mut [f32],
    final_obs: &'a mut [f32],
    reward: &'a mut [f32],
    reward_base: &'a mut [f32],
    reward_shaping: &'a mut [f32],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    episodes: &'a mut [Option<EpisodeStats>],
}

/// The outputs of one environment.
struct Row<'a> {
    obs: &'a mut [f32],
    final_obs: &'a mut [f32],
    reward: &'a mut f32,
    reward_base: &'a mut f32,
    reward_shaping: &'a mut f32,
    terminated: &'a mut bool,
    truncated: &'a mut bool,
    episode: &'a mut Option<EpisodeStats>,
}

/// A batch of `N` box-world environments.
///
/// Flat, preallocated buffers: observations `N × obs_dim`, actions `N × 2`, rewards
/// and flags `N`; a step allocates nothing. Autoreset is same-step: after the step
/// that ends an episode, [`Batch::obs`] holds the new episode's first observation,
/// [`Batch::final_obs`] the observation the old one ended in, and
/// [`Batch::episodes`] its statistics.
pub struct Batch {
    config: BoxWorldConfig,
    oracle: AnyOracle,
    shaping: Shaping,
    envs: Vec<Env>,
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    reward: Vec<f32>,
    reward_base: Vec<f32>,
    reward_shaping: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    episodes: Vec<Option<EpisodeStats>>,
}

impl std::fmt::Debug for Batch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Batch").field("n", &self.envs.len()).field("config", &self.config).finish_non_exhaustive()
    }
}

impl Batch {
    /// `n` environments with RNG streams from `(seed, index)`, reset.
    pub fn new(config: BoxWorldConfig, oracle: AnyOracle, shaping: Shaping, n: usize, seed: u64) -> Result<Self, BoxWorldError> {
        config.validate()?;
        if n == 0 {
            return Err(BoxWorldError::field("n", "at least one environment", n));
        }
        if oracle.dim() != 2 {
            return Err(BoxWorldError::OracleDimension(oracle.dim()));
        }
        if let Shaping::VectorField(v) = &shaping {
            if v.w.dim() != 2 {
                return Err(shaping::ShapingError::Dimension { w: v.w.dim(), oracle: 2 }.into());
            }
        }
        let od = config.obs_dim();
        let env = |i| Env { s: Vec2::ZERO, u: 0.0, grad: Vec2::ZERO, t: 0, rng: env_rng(seed, i), episode: EpisodeStats::default() };
        let mut batch = Self {
            envs: (0..n).map(env).collect(),
            obs: vec![0.0; n * od],
            final_obs: vec![0.0; n * od],
            reward: vec![0.0; n],
            reward_base: vec![0.0; n],
            reward_shaping: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            episodes: vec![None; n],
            config,
            oracle,
            shaping,
        };
        batch.reset();
        Ok(batch)
    }

    /// Starts a new episode in every environment (continuing each RNG stream).
    pub fn reset(&mut self) -> &[f32] {
        let od = self.config.obs_dim();
        let model = Model::new(&self.config, &self.oracle, &self.shaping);
        for (env, obs) in self.envs.iter_mut().zip(self.obs.chunks_exact_mut(od)) {
            model.reset(env);
            model.write_obs(env.s, 0, obs);
        }
        self.final_obs.copy_from_slice(&self.obs);
        self.clear_step_outputs();
        &self.obs
    }

    /// Starts a new episode in every environment at the given positions (`N × 2`,
    /// inside the box): for evaluation from fixed starts and for tests.
    pub fn reset_to(&mut self, positions: &[f32]) -> Result<&[f32], BoxWorldError> {
        check_len("positions", positions.len(), 2 * self.envs.len())?;
        if let Some(k) = positions.iter().position(|p| !(p.is_finite() && (0.0..=1.0).contains(p))) {
            return Err(BoxWorldError::field(format!("positions[{k}]"), "a coordinate in [0, 1]", positions[k]));
        }
        let od = self.config.obs_dim();
        let model = Model::new(&self.config, &self.oracle, &self.shaping);
        for ((env, obs), p) in self.envs.iter_mut().zip(self.obs.chunks_exact_mut(od)).zip(positions.chunks_exact(2)) {
            model.place(env, Vec2::new(p[0], p[1]));
            model.write_obs(env.s, 0, obs);
        }
        self.final_obs.copy_from_slice(&self.obs);
        self.clear_step_outputs();
        Ok(&self.obs)
    }

    fn clear_step_outputs(&mut self) {
        for buf in [&mut self.reward, &mut self.reward_base, &mut self.reward_shaping] {
            buf.fill(0.0);
        }
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.episodes.fill(None);
    }

    /// Steps every environment with `actions` (`N × 2`, finite; clipped to the
    /// action limit). On an error nothing is stepped.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), BoxWorldError> {
        let n = self.envs.len();
        check_len("actions", actions.len(), 2 * n)?;
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(BoxWorldError::InvalidAction { env: k / 2, component: k % 2, value: actions[k] });
        }
        let od = self.config.obs_dim();
        let model = Model::new(&self.config, &self.oracle, &self.shaping);
        if n <= ENV_CHUNK {
            // One chunk: no need to go through the thread pool.
            model.run(Chunk {
                envs: &mut self.envs,
                actions,
                obs: &mut self.obs,
                final_obs: &mut self.final_obs,
                reward: &mut self.reward,
                reward_base: &mut self.reward_base,
                reward_shaping: &mut self.reward_shaping,
                terminated: &mut self.terminated,
                truncated: &mut self.truncated,
                episodes: &mut self.episodes,
            });
        } else {
            let c = ENV_CHUNK;
            self.envs
                .par_chunks_mut(c)
                .zip(actions.par_chunks(2 * c))
                .zip(self.obs.par_chunks_mut(c * od))
                .zip(self.final_obs.par_chunks_mut(c * od))
                .zip(self.reward.par_chunks_mut(c))
                .zip(self.reward_base.par_chunks_mut(c))
                .zip(self.reward_shaping.par_chunks_mut(c))
                .zip(self.terminated.par_chunks_mut(c))
                .zip(self.truncated.par_chunks_mut(c))
                .zip(self.episodes.par_chunks_mut(c))
                .for_each(|(((((((((envs, actions), obs), final_obs), reward), reward_base), reward_shaping), terminated), truncated), episodes)| {
                    model.run(Chunk { envs, actions, obs, final_obs, reward, reward_base, reward_shaping, terminated, truncated, episodes });
                });
        }
        Ok(())
    }

    /// Number of environments `N`.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a batch has at least one environment.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Length of one observation.
    pub fn obs_dim(&self) -> usize {
        self.config.obs_dim()
    }

    /// The configuration.
    pub fn config(&self) -> &BoxWorldConfig {
        &self.config
    }

    /// The oracle `U`.
    pub fn oracle(&self) -> &AnyOracle {
        &self.oracle
    }

    /// The shaping reward.
    pub fn shaping(&self) -> &Shaping {
        &self.shaping
    }

    /// Switches between simulator and real dynamics (for evaluation).
    pub fn set_dynamics(&mut self, dynamics: Dynamics) {
        self.config.dynamics = dynamics;
    }

    /// Current observations, `N × obs_dim` (after autoreset).
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    /// The observation each environment reached in the last step, before autoreset:
    /// the `s'` of every transition (equal to [`Batch::obs`] where no episode ended).
    pub fn final_obs(&self) -> &[f32] {
        &self.final_obs
    }

    /// Total rewards of the last step, base plus shaping.
    pub fn rewards(&self) -> &[f32] {
        &self.reward
    }

    /// Base (task) rewards of the last step.
    pub fn base_rewards(&self) -> &[f32] {
        &self.reward_base
    }

    /// Shaping rewards of the last step.
    pub fn shaping_rewards(&self) -> &[f32] {
        &self.reward_shaping
    }

    /// Whether the last step reached the goal (a true end: no bootstrapping).
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Whether the last step hit the horizon without reaching the goal.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// The statistics of the episodes the last step ended, one slot per environment.
    pub fn episodes(&self) -> &[Option<EpisodeStats>] {
        &self.episodes
    }

    /// Current step index `t` within the episode of each environment.
    pub fn steps_in_episode(&self) -> impl ExactSizeIterator<Item = u32> + '_ {
        self.envs.iter().map(|e| e.t)
    }

    /// Current positions `s` (`N` points), after autoreset.
    pub fn positions(&self) -> impl ExactSizeIterator<Item = Vec2> + '_ {
        self.envs.iter().map(|e| e.s)
    }
}

// Compile-time check that the task and embedding stay cheap to copy into workers.
const _: () = {
    const fn copy<T: Copy>() {}
    copy::<TaskConfig>();
    copy::<TimeEmbedding>();
};
