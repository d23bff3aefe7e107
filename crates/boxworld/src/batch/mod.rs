//! A batch of `N` box-world environments stepped in parallel over flat buffers.
//!
//! The state is stored as a structure of arrays (positions, `U`, `∇U`, step index,
//! episode accumulators), so that each phase of a step is a loop over contiguous
//! arrays: noise (one RNG stream per environment, vectorised Box–Muller), dynamics,
//! the oracle at the new states (the oracle's vectorised chunk kernel), rewards and
//! statistics, then observations and autoreset.
//!
//! The 2-D world with a fixed rotation, the paper's, steps through SIMD kernels
//! compiled for each CPU level; every other world (`d > 2`, or a rotation plane
//! drawn per episode) through the plain loops of `general`, the same phases in the
//! same order.

mod general;

use std::cell::RefCell;

use glam::Vec2;
use oracle::{AnyOracle, Oracle};
use rand::RngExt;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use shaping::{Shaping, TransitionLoop, check_plane};

use crate::error::check_len;
use crate::noise::{Draw, standard_normals};
use crate::rng::{self, Group, LANES, RngState};
use crate::{BoxWorldConfig, BoxWorldError, Drift, Dynamics, Kernel, Rotation, TaskConfig};

/// Environments per rayon task. Chunks are fixed, so the work split — and with one
/// RNG per environment, every number — is the same on any thread count. A multiple
/// of the RNG's group of eight lanes.
pub const ENV_CHUNK: usize = 1024;
const _: () = assert!(ENV_CHUNK.is_multiple_of(LANES));

/// Statistics of one finished episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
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

/// The RNG of environment `index` of a batch seeded with `seed`. `index ↦ index·φ`
/// is injective modulo 2⁶⁴, so the environments of a batch get distinct streams;
/// `seed_from_u64` expands the 64 bits with SplitMix64.
fn env_rng(seed: u64, index: usize) -> RngState {
    RngState::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The stream of a lane past the last environment (computed, never read).
fn pad_rng(index: usize) -> RngState {
    env_rng(0, index)
}

/// Everything a batch carries from one step to the next: positions, the oracle
/// at them, time steps, every environment's RNG stream, the running episode
/// statistics and the observations. [`Batch::restore`] of a [`Batch::state`]
/// continues exactly where the batch was (a checkpoint holds one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchState {
    /// `N × d` positions.
    pub pos: Vec<f32>,
    /// `U` at each position.
    pub u: Vec<f32>,
    /// `∂U/∂x` at each position (the 2-D world with a fixed rotation; empty otherwise).
    pub gx: Vec<f32>,
    /// `∂U/∂y` at each position (as `gx`).
    pub gy: Vec<f32>,
    /// `∇U` at each position, `N × d` (every other world; empty in the one of `gx`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub grad: Vec<f32>,
    /// Each environment's rotation plane `(u, v)`, `N × 2d` (with a rotation drawn per
    /// episode; empty otherwise).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plane: Vec<f32>,
    /// Steps into the current episode.
    pub t: Vec<u32>,
    /// Each environment's random stream (xoshiro256++).
    pub rng: Vec<RngState>,
    /// The running episode statistics.
    pub episode: Vec<EpisodeStats>,
    /// `N × obs_dim` observations.
    pub obs: Vec<f32>,
}

impl BatchState {
    /// The environments of `parts`, one after another: the state of a batch made
    /// of those batches side by side ([`Batch::with_seeds`]).
    pub fn concat(parts: &[BatchState]) -> BatchState {
        let mut all = BatchState {
            pos: Vec::new(),
            u: Vec::new(),
            gx: Vec::new(),
            gy: Vec::new(),
            grad: Vec::new(),
            plane: Vec::new(),
            t: Vec::new(),
            rng: Vec::new(),
            episode: Vec::new(),
            obs: Vec::new(),
        };
        for p in parts {
            all.pos.extend_from_slice(&p.pos);
            all.u.extend_from_slice(&p.u);
            all.gx.extend_from_slice(&p.gx);
            all.gy.extend_from_slice(&p.gy);
            all.grad.extend_from_slice(&p.grad);
            all.plane.extend_from_slice(&p.plane);
            all.t.extend_from_slice(&p.t);
            all.rng.extend_from_slice(&p.rng);
            all.episode.extend_from_slice(&p.episode);
            all.obs.extend_from_slice(&p.obs);
        }
        all
    }

    /// Environments `start..start + len` of this state, as the state of a batch of
    /// `len` environments.
    ///
    /// # Panics
    ///
    /// When the range does not lie within the state's environments.
    pub fn slice(&self, start: usize, len: usize) -> BatchState {
        let n = self.u.len();
        assert!(start + len <= n, "environments {start}..{} of a state of {n}", start + len);
        let per_env = |v: &[f32]| v.len() / n.max(1);
        let cut = |v: &[f32]| v[per_env(v) * start..per_env(v) * (start + len)].to_vec();
        let r = start..start + len;
        BatchState {
            pos: cut(&self.pos),
            u: self.u[r.clone()].to_vec(),
            gx: cut(&self.gx),
            gy: cut(&self.gy),
            grad: cut(&self.grad),
            plane: cut(&self.plane),
            t: self.t[r.clone()].to_vec(),
            rng: self.rng[r.clone()].to_vec(),
            episode: self.episode[r].to_vec(),
            obs: cut(&self.obs),
        }
    }
}

/// The per-environment state and outputs of a contiguous run of environments (the
/// whole batch, or one rayon task's chunk of it).
struct Envs<'a> {
    // State.
    pos: &'a mut [f32],
    u: &'a mut [f32],
    gx: &'a mut [f32],
    gy: &'a mut [f32],
    /// `∇U`, `N × d`, and the rotation planes, `N × 2d`, where the world has them.
    grad: &'a mut [f32],
    plane: &'a mut [f32],
    t: &'a mut [u32],
    /// The streams of these environments, `LANES` per group (the last group may
    /// hold lanes past the end).
    rng: &'a mut [Group],
    sums: Sums<'a>,
    // Outputs of the last step.
    obs: &'a mut [f32],
    final_obs: &'a mut [f32],
    reward: &'a mut [f32],
    reward_base: &'a mut [f32],
    reward_shaping: &'a mut [f32],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    episodes: &'a mut [Option<EpisodeStats>],
}

/// The running episode's sums, one array per statistic (its length is the step
/// index `t`), so that a step updates them in vector lanes.
struct Sums<'a> {
    base_return: &'a mut [f32],
    shaping_return: &'a mut [f32],
    unsafe_transitions: &'a mut [u32],
    band_transitions: &'a mut [u32],
}

impl<'a> Sums<'a> {
    fn split_at(self, k: usize) -> (Self, Self) {
        let (b0, b1) = self.base_return.split_at_mut(k);
        let (s0, s1) = self.shaping_return.split_at_mut(k);
        let (u0, u1) = self.unsafe_transitions.split_at_mut(k);
        let (n0, n1) = self.band_transitions.split_at_mut(k);
        (
            Sums { base_return: b0, shaping_return: s0, unsafe_transitions: u0, band_transitions: n0 },
            Sums { base_return: b1, shaping_return: s1, unsafe_transitions: u1, band_transitions: n1 },
        )
    }
}

impl<'a> Envs<'a> {
    /// Environments `..k` and `k..`, `k` a multiple of the streams' groups of
    /// [`LANES`].
    fn split_at(self, k: usize, l: Layout) -> (Self, Self) {
        debug_assert!(k.is_multiple_of(LANES));
        let obs_dim = l.obs;
        let (pos0, pos1) = self.pos.split_at_mut(l.dim * k);
        let (u0, u1) = self.u.split_at_mut(k);
        let (gx0, gx1) = self.gx.split_at_mut(l.planar_grad * k);
        let (gy0, gy1) = self.gy.split_at_mut(l.planar_grad * k);
        let (grad0, grad1) = self.grad.split_at_mut(l.grad * k);
        let (plane0, plane1) = self.plane.split_at_mut(l.plane * k);
        let (t0, t1) = self.t.split_at_mut(k);
        let (rng0, rng1) = self.rng.split_at_mut(k / LANES);
        let (sums0, sums1) = self.sums.split_at(k);
        let (obs0, obs1) = self.obs.split_at_mut(k * obs_dim);
        let (fin0, fin1) = self.final_obs.split_at_mut(k * obs_dim);
        let (r0, r1) = self.reward.split_at_mut(k);
        let (rb0, rb1) = self.reward_base.split_at_mut(k);
        let (rs0, rs1) = self.reward_shaping.split_at_mut(k);
        let (te0, te1) = self.terminated.split_at_mut(k);
        let (tr0, tr1) = self.truncated.split_at_mut(k);
        let (ep0, ep1) = self.episodes.split_at_mut(k);
        (
            Envs {
                pos: pos0,
                u: u0,
                gx: gx0,
                gy: gy0,
                grad: grad0,
                plane: plane0,
                t: t0,
                rng: rng0,
                sums: sums0,
                obs: obs0,
                final_obs: fin0,
                reward: r0,
                reward_base: rb0,
                reward_shaping: rs0,
                terminated: te0,
                truncated: tr0,
                episodes: ep0,
            },
            Envs {
                pos: pos1,
                u: u1,
                gx: gx1,
                gy: gy1,
                grad: grad1,
                plane: plane1,
                t: t1,
                rng: rng1,
                sums: sums1,
                obs: obs1,
                final_obs: fin1,
                reward: r1,
                reward_base: rb1,
                reward_shaping: rs1,
                terminated: te1,
                truncated: tr1,
                episodes: ep1,
            },
        )
    }
}

/// How many values each environment has in the arrays of a batch whose length
/// depends on the world: positions, `gx`/`gy`, `∇U`, planes and observations.
#[derive(Debug, Clone, Copy)]
struct Layout {
    dim: usize,
    planar_grad: usize,
    grad: usize,
    plane: usize,
    obs: usize,
}

impl Layout {
    fn of(config: &BoxWorldConfig) -> Self {
        let d = config.dim;
        let fast = is_fast(config);
        let per_episode = config.rotation == Rotation::PerEpisode;
        Self {
            dim: d,
            planar_grad: usize::from(fast),
            grad: if fast { 0 } else { d },
            plane: if per_episode { 2 * d } else { 0 },
            obs: config.obs_dim(),
        }
    }
}

/// Whether a world steps through the 2-D SIMD kernels: the paper's 2-D world with a
/// fixed rotation.
fn is_fast(config: &BoxWorldConfig) -> bool {
    config.dim == 2 && config.rotation == Rotation::Fixed
}

/// Per-thread working arrays of one chunk, allocated once per thread.
struct Scratch {
    /// Noise `n` and, for the real dynamics, `ξ`.
    nx: Vec<f32>,
    ny: Vec<f32>,
    xix: Vec<f32>,
    xiy: Vec<f32>,
    /// The drift `d(s)`, where the batch has one.
    drift_x: Vec<f32>,
    drift_y: Vec<f32>,
    /// Next states `s'` (`[x, y, …]`), `U(s')`, `∇U(s')`.
    next: Vec<f32>,
    u_next: Vec<f32>,
    gx_next: Vec<f32>,
    gy_next: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch {
        nx: vec![0.0; ENV_CHUNK],
        ny: vec![0.0; ENV_CHUNK],
        xix: vec![0.0; ENV_CHUNK],
        xiy: vec![0.0; ENV_CHUNK],
        drift_x: vec![0.0; ENV_CHUNK],
        drift_y: vec![0.0; ENV_CHUNK],
        next: vec![0.0; 2 * ENV_CHUNK],
        u_next: vec![0.0; ENV_CHUNK],
        gx_next: vec![0.0; ENV_CHUNK],
        gy_next: vec![0.0; ENV_CHUNK],
    });
}

/// What every environment of a step reads: the configuration, oracle and reward.
struct Model<'a> {
    config: &'a BoxWorldConfig,
    oracle: &'a AnyOracle,
    shaping: &'a Shaping,
    drift: Option<&'a Drift>,
    inv_scale: f32,
    obs_dim: usize,
    /// The rotation planes a deployment fixed (see [`Batch::set_planes`]).
    plane_set: Option<&'a [f32]>,
}

impl<'a> Model<'a> {
    /// Borrows the parts of a batch that every environment reads (a free constructor,
    /// so that the batch's buffers stay free to borrow mutably beside it).
    fn new(
        config: &'a BoxWorldConfig,
        oracle: &'a AnyOracle,
        shaping: &'a Shaping,
        drift: Option<&'a Drift>,
        plane_set: Option<&'a [f32]>,
    ) -> Self {
        Self { config, oracle, shaping, drift, inv_scale: 1.0 / oracle.scale(), obs_dim: config.obs_dim(), plane_set }
    }

    /// Starts an episode in environment `k` (see [`Model::start`] and
    /// [`Model::start_general`]).
    fn begin(&self, e: &mut Envs<'_>, k: usize, s: Option<&[f32]>) {
        if is_fast(self.config) {
            self.start(e, k, s.map(|p| Vec2::new(p[0], p[1])));
        } else {
            self.start_general(e, k, s);
        }
    }

    /// Puts environment `k` at the start of an episode at `s` (or a uniform draw from
    /// the start region) and writes its first observation.
    fn start(&self, e: &mut Envs<'_>, k: usize, s: Option<Vec2>) {
        let s = s.unwrap_or_else(|| {
            let (lo, hi) = (&self.config.start_lo, &self.config.start_hi);
            let mut rng = e.rng[k / LANES].lane(k % LANES);
            let x = if lo[0] < hi[0] { rng.random_range(lo[0]..hi[0]) } else { lo[0] };
            let y = if lo[1] < hi[1] { rng.random_range(lo[1]..hi[1]) } else { lo[1] };
            Vec2::new(x, y)
        });
        let (u, grad) = self.oracle.value_grad_2d(s);
        (e.pos[2 * k], e.pos[2 * k + 1], e.u[k], e.gx[k], e.gy[k], e.t[k]) = (s.x, s.y, u, grad.x, grad.y, 0);
        (e.sums.base_return[k], e.sums.shaping_return[k]) = (0.0, 0.0);
        (e.sums.unsafe_transitions[k], e.sums.band_transitions[k]) = (0, 0);
        let od = self.obs_dim;
        self.write_obs(s, 0, &mut e.obs[k * od..(k + 1) * od]);
    }

    #[inline(always)]
    fn write_obs(&self, s: Vec2, t: u32, out: &mut [f32]) {
        out[0] = s.x;
        out[1] = s.y;
        if self.obs_dim > 2 {
            self.config.time_embedding.write(t as f32 / self.config.horizon as f32, &mut out[2..]);
        }
    }

    /// One step of a chunk of environments with the given kernel, which this CPU
    /// must support (`Batch` only ever holds such a kernel).
    fn step(&self, e: Envs<'_>, actions: &[f32], kernel: Kernel) {
        debug_assert!(kernel.is_supported());
        if !is_fast(self.config) {
            general::SCRATCH.with_borrow_mut(|sc| self.step_general(e, actions, sc));
            return;
        }
        SCRATCH.with_borrow_mut(|sc| match kernel {
            // SAFETY: the CPU supports the kernel's target features (checked when the
            // batch's kernel was set).
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => unsafe { self.step_avx512(e, actions, sc) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { self.step_avx2(e, actions, sc) },
            // SAFETY: the plain draw needs nothing of the CPU.
            _ => unsafe { self.step_body(e, actions, sc, Draw::Plain) },
        });
    }

    /// [`Model::step_body`] compiled for `x86-64-v4`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,f16c,lzcnt,movbe,avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    fn step_avx512(&self, e: Envs<'_>, actions: &[f32], sc: &mut Scratch) {
        // SAFETY: the plain draw needs nothing of the CPU.
        unsafe { self.step_body(e, actions, sc, Draw::Plain) };
    }

    /// [`Model::step_body`] compiled for `x86-64-v3`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,f16c,lzcnt,movbe")]
    fn step_avx2(&self, e: Envs<'_>, actions: &[f32], sc: &mut Scratch) {
        // SAFETY: compiled with AVX2 enabled.
        unsafe { self.step_body(e, actions, sc, Draw::Avx2) };
    }

    /// One step of a chunk of environments (`docs/design.md`). Everything it calls in
    /// its loops is inlined into it (no closure bodies of its own), so each kernel
    /// compiles all of it for its target.
    ///
    /// # Safety
    ///
    /// The CPU must support what `draw` uses ([`Draw::Avx2`]: AVX2).
    #[inline(always)]
    unsafe fn step_body(&self, mut e: Envs<'_>, actions: &[f32], sc: &mut Scratch, draw: Draw) {
        let n = e.u.len();
        let lanes = e.rng.len() * LANES;
        let c = self.config;
        // 0. The episodes the last step ended are reported no more: exactly the slots
        // whose flags are set (after a reset none is), eight flags at a time.
        clear_finished(&e.terminated[..n], &e.truncated[..n], &mut e.episodes[..n]);
        // 1. Noise: per environment, one draw for n and (real dynamics) one for ξ
        // (for every lane of the streams' groups; lanes past `n` are not read).
        let (nx, ny, xix, xiy) = (&mut sc.nx[..lanes], &mut sc.ny[..lanes], &mut sc.xix[..lanes], &mut sc.xiy[..lanes]);
        // SAFETY: the caller's promise.
        unsafe { standard_normals(e.rng, nx, ny, draw) };
        let real = c.dynamics == Dynamics::Real;
        if real {
            // SAFETY: as above.
            unsafe { standard_normals(e.rng, xix, xiy, draw) };
        }
        // 2. Dynamics: s' = clip(s + clip(a) [+ d(s)] + σn [+ κ·U(s)/A_max·ξ]). The
        // slices are cut to their exact lengths first so that the loops carry no bounds
        // checks; the drift, where there is one, is read first into the scratch.
        if let Some(d) = self.drift {
            for k in 0..n {
                let v = d.at(Vec2::new(e.pos[2 * k], e.pos[2 * k + 1]));
                (sc.drift_x[k], sc.drift_y[k]) = (v.x, v.y);
            }
        }
        let drifting = self.drift.is_some();
        let (drift_x, drift_y) = (&sc.drift_x[..n], &sc.drift_y[..n]);
        // Where the observation is `s'` itself, the next states are written straight
        // into `final_obs`, which saves a copy (`final_obs` is taken out of `e` for
        // the step and put back before the autoreset).
        let od = self.obs_dim;
        let final_obs = std::mem::take(&mut e.final_obs);
        let next = if od == 2 { &mut final_obs[..2 * n] } else { &mut sc.next[..2 * n] };
        let (pos, u, actions) = (&e.pos[..2 * n], &e.u[..n], &actions[..2 * n]);
        let (nx, ny, xix, xiy) = (&nx[..n], &ny[..n], &xix[..n], &xiy[..n]);
        let (lim, sigma, kappa) =
            (c.action_limit, c.noise_std, if real { c.real_noise_kappa * self.inv_scale } else { 0.0 });
        for k in 0..n {
            let a = Vec2::new(actions[2 * k], actions[2 * k + 1]).clamp(Vec2::splat(-lim), Vec2::splat(lim));
            let s = Vec2::new(pos[2 * k], pos[2 * k + 1]);
            let mut sn = s + a;
            if drifting {
                sn += Vec2::new(drift_x[k], drift_y[k]);
            }
            sn += Vec2::new(nx[k], ny[k]) * sigma;
            if real {
                sn += Vec2::new(xix[k], xiy[k]) * (kappa * u[k]);
            }
            let sn = sn.clamp(Vec2::ZERO, Vec2::ONE);
            (next[2 * k], next[2 * k + 1]) = (sn.x, sn.y);
        }
        // 3. U(s') and ∇U(s') with the oracle's vectorised kernel.
        let (u_next, gx_next, gy_next) = (&mut sc.u_next[..n], &mut sc.gx_next[..n], &mut sc.gy_next[..n]);
        self.oracle.value_grad_2d_chunk(next, u_next, gx_next, gy_next);
        // 4. Rewards, flags and statistics, one monomorphic loop per task × reward.
        let tr = Transitions { next, u_next };
        match c.task {
            TaskConfig::PureExploration => self.rewards(&mut e, &tr, |_, _| (0.0, false)),
            task @ TaskConfig::GoalDirected { .. } => self.rewards(&mut e, &tr, move |s, sn| task.base_reward(s, sn)),
        }
        // 5. Every environment moves to s' and observes it (block copies), …
        e.pos.copy_from_slice(next);
        e.u.copy_from_slice(u_next);
        e.gx.copy_from_slice(gx_next);
        e.gy.copy_from_slice(gy_next);
        for t in &mut e.t[..n] {
            *t += 1;
        }
        if od != 2 {
            for (k, (out, sn)) in final_obs.chunks_exact_mut(od).zip(sc.next[..2 * n].chunks_exact(2)).enumerate() {
                self.write_obs(Vec2::new(sn[0], sn[1]), e.t[k], out);
            }
        }
        e.final_obs = final_obs;
        e.obs.copy_from_slice(e.final_obs);
        // … then the environments whose episode ended start the next one (same-step
        // autoreset); `final_obs` keeps where they ended. About one in `H` ends per
        // step, so the flags are scanned eight at a time and most blocks skipped.
        autoreset(&mut e, |e, k| self.start(e, k, None));
    }

    /// Runs the reward loop with the shaping kernel, chosen once per chunk
    /// ([`Shaping::run_2d`]).
    #[inline(always)]
    fn rewards<B: Fn(Vec2, Vec2) -> (f32, bool)>(&self, e: &mut Envs<'_>, tr: &Transitions<'_>, base: B) {
        self.shaping.run_2d(RewardLoop { model: self, e, tr, base: &base });
    }

    #[inline(always)]
    fn reward_loop<B, S>(&self, e: &mut Envs<'_>, tr: &Transitions<'_>, base: &B, shape: S)
    where
        B: Fn(Vec2, Vec2) -> (f32, bool),
        S: Fn(f32, Vec2, f32, Vec2) -> f32,
    {
        let m = self.config.monitor;
        let horizon = self.config.horizon;
        let n = e.u.len();
        let (pos, u, gx, gy, t) = (&e.pos[..2 * n], &e.u[..n], &e.gx[..n], &e.gy[..n], &e.t[..n]);
        let (next, u_next) = (&tr.next[..2 * n], &tr.u_next[..n]);
        let (reward, reward_base, reward_shaping) =
            (&mut e.reward[..n], &mut e.reward_base[..n], &mut e.reward_shaping[..n]);
        let (terminated, truncated) = (&mut e.terminated[..n], &mut e.truncated[..n]);
        let (base_return, shaping_return) = (&mut e.sums.base_return[..n], &mut e.sums.shaping_return[..n]);
        let (unsafe_transitions, band_transitions) =
            (&mut e.sums.unsafe_transitions[..n], &mut e.sums.band_transitions[..n]);
        for k in 0..n {
            let s = Vec2::new(pos[2 * k], pos[2 * k + 1]);
            let sn = Vec2::new(next[2 * k], next[2 * k + 1]);
            let (us, un) = (u[k], u_next[k]);
            let (b, reached) = base(s, sn);
            let shaped = shape(us, Vec2::new(gx[k], gy[k]), un, sn - s);
            (reward_base[k], reward_shaping[k], reward[k]) = (b, shaped, b + shaped);
            terminated[k] = reached;
            truncated[k] = !reached && t[k] + 1 >= horizon;
            base_return[k] += b;
            shaping_return[k] += shaped;
            unsafe_transitions[k] += (un > m.u_mid + m.unsafe_margin) as u32;
            band_transitions[k] += ((us - m.u_mid).abs() <= m.band) as u32;
        }
    }
}

/// A chunk's reward loop ([`Model::reward_loop`]) waiting for its shaping kernel.
struct RewardLoop<'m, 'e, 'x, B> {
    model: &'m Model<'m>,
    e: &'x mut Envs<'e>,
    tr: &'x Transitions<'x>,
    base: &'x B,
}

impl<B: Fn(Vec2, Vec2) -> (f32, bool)> TransitionLoop for RewardLoop<'_, '_, '_, B> {
    type Output = ();

    #[inline(always)]
    fn run<K: Fn(f32, Vec2, f32, Vec2) -> f32>(self, reward: K) {
        self.model.reward_loop(self.e, self.tr, self.base, reward);
    }
}

/// Steps `e` in chunks of [`ENV_CHUNK`] environments, halving the run at a chunk
/// boundary for rayon until one chunk is left: the chunks, and so every number, are
/// the same on any thread count.
fn step_chunks(model: &Model<'_>, e: Envs<'_>, actions: &[f32], kernel: Kernel, layout: Layout) {
    let n = e.u.len();
    if n <= ENV_CHUNK {
        model.step(e, actions, kernel);
        return;
    }
    let mid = n.div_ceil(ENV_CHUNK) / 2 * ENV_CHUNK;
    let (first, second) = e.split_at(mid, layout);
    let (a_first, a_second) = actions.split_at(layout.dim * mid);
    rayon::join(
        || step_chunks(model, first, a_first, kernel, layout),
        || step_chunks(model, second, a_second, kernel, layout),
    );
}

/// Reports the episodes that ended in this step and starts the next one in their
/// environments with `start` (same-step autoreset). About one in `H` ends per
/// step, so the flags are scanned eight at a time and most blocks skipped.
#[inline(always)]
fn autoreset(e: &mut Envs<'_>, mut start: impl FnMut(&mut Envs<'_>, usize)) {
    let n = e.u.len();
    for block in 0..n.div_ceil(8) {
        let (lo, hi) = (8 * block, (8 * block + 8).min(n));
        if !any_set(&e.terminated[lo..hi], &e.truncated[lo..hi]) {
            continue;
        }
        for k in lo..hi {
            if e.terminated[k] | e.truncated[k] {
                e.episodes[k] = Some(EpisodeStats {
                    base_return: e.sums.base_return[k],
                    shaping_return: e.sums.shaping_return[k],
                    length: e.t[k],
                    unsafe_transitions: e.sums.unsafe_transitions[k],
                    band_transitions: e.sums.band_transitions[k],
                    terminated: e.terminated[k],
                });
                start(e, k);
            }
        }
    }
}

/// Whether every value is finite, checked 256 at a time without early exits so that
/// the check runs in vector lanes.
fn all_finite(values: &[f32]) -> bool {
    // Finite: the exponent bits are not all ones.
    const EXPONENT: u32 = 0x7F80_0000;
    values.chunks(256).all(|c| c.iter().fold(0, |bad, v| bad | u32::from(v.to_bits() & EXPONENT == EXPONENT)) == 0)
}

/// Whether a flag of a block of up to eight environments is set, in either array.
/// Each array's eight flags are read as one 64-bit word, so a block costs a few
/// instructions.
#[inline(always)]
fn any_set(a: &[bool], b: &[bool]) -> bool {
    word(a) | word(b) != 0
}

/// Up to eight flags as the bytes of one word (zero where none is set).
#[inline(always)]
fn word(flags: &[bool]) -> u64 {
    match <&[bool; 8]>::try_from(flags) {
        Ok(full) => u64::from_ne_bytes(full.map(u8::from)),
        Err(_) => flags.iter().fold(0, |w, &f| w << 8 | u64::from(f)),
    }
}

/// Clears the finished-episode slots whose flags are set (the slots the step that set
/// the flags filled).
#[inline(always)]
fn clear_finished(terminated: &[bool], truncated: &[bool], episodes: &mut [Option<EpisodeStats>]) {
    let n = episodes.len();
    for block in 0..n.div_ceil(8) {
        let (lo, hi) = (8 * block, (8 * block + 8).min(n));
        if any_set(&terminated[lo..hi], &truncated[lo..hi]) {
            episodes[lo..hi].fill(None);
        }
    }
}

/// The next states of a chunk and `U` there.
struct Transitions<'a> {
    next: &'a [f32],
    u_next: &'a [f32],
}

/// A batch of `N` box-world environments.
///
/// Flat, preallocated buffers: observations `N × obs_dim`, actions `N × d`, rewards
/// and flags `N`; a step allocates nothing. Autoreset is same-step: after the step
/// that ends an episode, [`Batch::obs`] holds the new episode's first observation,
/// [`Batch::final_obs`] the observation the old one ended in, and
/// [`Batch::episodes`] its statistics.
pub struct Batch {
    config: BoxWorldConfig,
    oracle: AnyOracle,
    shaping: Shaping,
    drift: Option<Drift>,
    pos: Vec<f32>,
    u: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    grad: Vec<f32>,
    plane: Vec<f32>,
    /// The rotation planes of a deployment (see [`Batch::set_planes`]).
    plane_set: Option<Vec<f32>>,
    t: Vec<u32>,
    rng: Vec<Group>,
    kernel: Kernel,
    /// The running episode's sums (see `Sums`).
    base_return: Vec<f32>,
    shaping_return: Vec<f32>,
    unsafe_transitions: Vec<u32>,
    band_transitions: Vec<u32>,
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
        f.debug_struct("Batch").field("n", &self.len()).field("config", &self.config).finish_non_exhaustive()
    }
}

impl Batch {
    /// `n` environments with RNG streams from `(seed, index)`, reset.
    pub fn new(
        config: BoxWorldConfig,
        oracle: AnyOracle,
        shaping: Shaping,
        n: usize,
        seed: u64,
    ) -> Result<Self, BoxWorldError> {
        config.validate()?;
        if n == 0 {
            return Err(BoxWorldError::field("n", "at least one environment", n));
        }
        let d = config.dim;
        if oracle.dim() != d {
            return Err(BoxWorldError::OracleDimension { oracle: oracle.dim(), world: d });
        }
        if let Shaping::VectorField(v) = &shaping
            && v.w.dim() != d
        {
            return Err(shaping::ShapingError::Dimension { w: v.w.dim(), oracle: d }.into());
        }
        if config.rotation == Rotation::PerEpisode && !matches!(shaping, Shaping::VectorField(_)) {
            return Err(BoxWorldError::field(
                "rotation",
                "\"fixed\" unless the shaping is the vector field (only its reward has a rotation)",
                "per_episode",
            ));
        }
        let l = Layout::of(&config);
        let od = config.obs_dim();
        let mut batch = Self {
            pos: vec![0.0; d * n],
            u: vec![0.0; n],
            gx: vec![0.0; l.planar_grad * n],
            gy: vec![0.0; l.planar_grad * n],
            grad: vec![0.0; l.grad * n],
            plane: vec![0.0; l.plane * n],
            plane_set: None,
            t: vec![0; n],
            rng: rng::groups(&(0..n).map(|i| env_rng(seed, i)).collect::<Vec<_>>(), pad_rng),
            kernel: Kernel::preferred(),
            base_return: vec![0.0; n],
            shaping_return: vec![0.0; n],
            unsafe_transitions: vec![0; n],
            band_transitions: vec![0; n],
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
            drift: None,
        };
        batch.reset();
        Ok(batch)
    }

    /// `n` environments for each of `seeds`, side by side: environments
    /// `k·n .. (k + 1)·n` have the random streams, and so the trajectories under
    /// the same actions, of `Batch::new(…, n, seeds[k])`'s environments. One
    /// batch steps several seeds' environments at once.
    pub fn with_seeds(
        config: BoxWorldConfig,
        oracle: AnyOracle,
        shaping: Shaping,
        n: usize,
        seeds: &[u64],
    ) -> Result<Self, BoxWorldError> {
        if seeds.is_empty() {
            return Err(BoxWorldError::field("seeds", "at least one seed", 0));
        }
        let mut batch = Self::new(config, oracle, shaping, n * seeds.len(), seeds[0])?;
        let streams: Vec<RngState> = seeds.iter().flat_map(|&seed| (0..n).map(move |i| env_rng(seed, i))).collect();
        batch.rng = rng::groups(&streams, pad_rng);
        batch.reset();
        Ok(batch)
    }

    /// The model and every buffer, split so they can be borrowed together.
    fn parts(&mut self) -> (Model<'_>, Envs<'_>) {
        (
            Model::new(&self.config, &self.oracle, &self.shaping, self.drift.as_ref(), self.plane_set.as_deref()),
            Envs {
                pos: &mut self.pos,
                u: &mut self.u,
                gx: &mut self.gx,
                gy: &mut self.gy,
                grad: &mut self.grad,
                plane: &mut self.plane,
                t: &mut self.t,
                rng: &mut self.rng,
                sums: Sums {
                    base_return: &mut self.base_return,
                    shaping_return: &mut self.shaping_return,
                    unsafe_transitions: &mut self.unsafe_transitions,
                    band_transitions: &mut self.band_transitions,
                },
                obs: &mut self.obs,
                final_obs: &mut self.final_obs,
                reward: &mut self.reward,
                reward_base: &mut self.reward_base,
                reward_shaping: &mut self.reward_shaping,
                terminated: &mut self.terminated,
                truncated: &mut self.truncated,
                episodes: &mut self.episodes,
            },
        )
    }

    /// Starts a new episode in every environment (continuing each RNG stream).
    pub fn reset(&mut self) -> &[f32] {
        let (model, mut e) = self.parts();
        for k in 0..e.u.len() {
            model.begin(&mut e, k, None);
        }
        self.after_reset();
        &self.obs
    }

    /// Starts a new episode in every environment at the given positions (`N × d`,
    /// inside the box): for evaluation from fixed starts and for tests.
    pub fn reset_to(&mut self, positions: &[f32]) -> Result<&[f32], BoxWorldError> {
        let d = self.dim();
        check_len("positions", positions.len(), d * self.len())?;
        if let Some(k) = positions.iter().position(|p| !(p.is_finite() && (0.0..=1.0).contains(p))) {
            return Err(BoxWorldError::field(format!("positions[{k}]"), "a coordinate in [0, 1]", positions[k]));
        }
        let (model, mut e) = self.parts();
        for (k, p) in positions.chunks_exact(d).enumerate() {
            model.begin(&mut e, k, Some(p));
        }
        self.after_reset();
        Ok(&self.obs)
    }

    /// The state between steps, for a checkpoint.
    pub fn state(&self) -> BatchState {
        BatchState {
            pos: self.pos.clone(),
            u: self.u.clone(),
            gx: self.gx.clone(),
            gy: self.gy.clone(),
            grad: self.grad.clone(),
            plane: self.plane.clone(),
            t: self.t.clone(),
            rng: rng::states(&self.rng, self.len()),
            episode: (0..self.len())
                .map(|k| EpisodeStats {
                    base_return: self.base_return[k],
                    shaping_return: self.shaping_return[k],
                    length: self.t[k],
                    unsafe_transitions: self.unsafe_transitions[k],
                    band_transitions: self.band_transitions[k],
                    terminated: false,
                })
                .collect(),
            obs: self.obs.clone(),
        }
    }

    /// Continues from `state` (written by [`Batch::state`] of a batch with this
    /// configuration and size). The last step's outputs are cleared, as after a
    /// reset. Every length is checked before anything changes.
    pub fn restore(&mut self, state: BatchState) -> Result<(), BoxWorldError> {
        let n = self.len();
        let l = Layout::of(&self.config);
        check_len("state.pos", state.pos.len(), l.dim * n)?;
        check_len("state.gx", state.gx.len(), l.planar_grad * n)?;
        check_len("state.gy", state.gy.len(), l.planar_grad * n)?;
        check_len("state.grad", state.grad.len(), l.grad * n)?;
        check_len("state.plane", state.plane.len(), l.plane * n)?;
        if l.plane > 0
            && let Some((k, _)) = state
                .plane
                .chunks_exact(l.plane)
                .enumerate()
                .find(|(_, p)| check_plane(&p[..l.dim], &p[l.dim..]).is_err())
        {
            return Err(BoxWorldError::field(
                format!("state.plane[{k}]"),
                "an orthonormal pair (u, v) spanning a rotation plane",
                &state.plane[k * l.plane..(k + 1) * l.plane],
            ));
        }
        for (name, len) in [
            ("state.u", state.u.len()),
            ("state.t", state.t.len()),
            ("state.rng", state.rng.len()),
            ("state.episode", state.episode.len()),
        ] {
            check_len(name, len, n)?;
        }
        check_len("state.obs", state.obs.len(), n * self.obs_dim())?;
        if let Some(k) = state.rng.iter().position(|r| !r.is_valid()) {
            return Err(BoxWorldError::field(
                format!("state.rng[{k}]"),
                "a xoshiro256++ state other than all zeros",
                state.rng[k],
            ));
        }
        if let Some(k) = (0..n).find(|&k| state.episode[k].length != state.t[k]) {
            return Err(BoxWorldError::field(
                format!("state.episode[{k}].length"),
                format!("the running episode's length, state.t[{k}] = {}", state.t[k]),
                state.episode[k].length,
            ));
        }
        self.rng = rng::groups(&state.rng, pad_rng);
        for (k, ep) in state.episode.iter().enumerate() {
            (self.base_return[k], self.shaping_return[k]) = (ep.base_return, ep.shaping_return);
            (self.unsafe_transitions[k], self.band_transitions[k]) = (ep.unsafe_transitions, ep.band_transitions);
        }
        BatchState {
            pos: self.pos,
            u: self.u,
            gx: self.gx,
            gy: self.gy,
            grad: self.grad,
            plane: self.plane,
            t: self.t,
            rng: _,
            episode: _,
            obs: self.obs,
        } = state;
        self.after_reset();
        Ok(())
    }

    fn after_reset(&mut self) {
        self.final_obs.copy_from_slice(&self.obs);
        for buf in [&mut self.reward, &mut self.reward_base, &mut self.reward_shaping] {
            buf.fill(0.0);
        }
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.episodes.fill(None);
    }

    /// Steps every environment with `actions` (`N × d`, finite; clipped to the
    /// action limit). On an error nothing is stepped.
    ///
    /// A batch of more than [`ENV_CHUNK`] environments is stepped in chunks on
    /// rayon's current thread pool. Called from a thread outside the pool, each step
    /// wakes a pool thread and puts the caller to sleep until it is done; a program
    /// that steps big batches in a loop is faster as one of the pool's threads
    /// (`rayon::ThreadPoolBuilder::new().use_current_thread().build_global()` at
    /// its start): 14–45 % more steps per second at `N = 65 536` on two cores
    /// in four runs (`docs/performance.md`). The numbers are the same either way.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), BoxWorldError> {
        let n = self.len();
        let layout = Layout::of(&self.config);
        let d = layout.dim;
        check_len("actions", actions.len(), d * n)?;
        let kernel = self.kernel;
        let (model, e) = self.parts();
        // The check that every action is finite, and then the step. The check runs in
        // parallel only where it costs more than sharing it out.
        let check_and_step = || {
            let finite = if n >= 16 * ENV_CHUNK {
                actions.par_chunks(d * ENV_CHUNK).all(all_finite)
            } else {
                all_finite(actions)
            };
            if finite {
                step_chunks(&model, e, actions, kernel, layout);
            }
            finite
        };
        // A step of more than one chunk enters the thread pool once for both parts:
        // each entry from outside the pool puts the calling thread to sleep and wakes
        // it again.
        let finite = if n > ENV_CHUNK { rayon::scope(|_| check_and_step()) } else { check_and_step() };
        if !finite {
            let k = actions.iter().position(|a| !a.is_finite()).expect("a value that is not finite");
            return Err(BoxWorldError::InvalidAction { env: k / d, component: k % d, value: actions[k] });
        }
        Ok(())
    }

    /// The SIMD kernel the batch steps with: at first [`Kernel::preferred`]. Every
    /// kernel gives the same trajectories, bit for bit.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Steps with `kernel` from now on (to compare kernels, or to rule one out); an
    /// error if this CPU cannot run it, and then nothing changes.
    pub fn set_kernel(&mut self, kernel: Kernel) -> Result<(), BoxWorldError> {
        if !kernel.is_supported() {
            let supported: Vec<_> = Kernel::supported().iter().map(|k| k.name()).collect();
            return Err(BoxWorldError::field(
                "kernel",
                format!("a kernel this CPU supports ({})", supported.join(", ")),
                kernel.name(),
            ));
        }
        self.kernel = kernel;
        Ok(())
    }

    /// Number of environments `N`.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// Always false: a batch has at least one environment.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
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

    /// Adds the drift `d(s)` to every step from now on (`None`: no drift, the
    /// default): a world the simulator does not know, or a simulator's learned
    /// correction.
    ///
    /// A drift is a field over the 2-D box: an error for any other dimension, and
    /// then nothing changes.
    pub fn set_drift(&mut self, drift: Option<Drift>) -> Result<(), BoxWorldError> {
        if drift.is_some() && self.dim() != 2 {
            return Err(BoxWorldError::field(
                "drift",
                "none: a drift is 2-dimensional",
                format!("dim = {}", self.dim()),
            ));
        }
        self.drift = drift;
        Ok(())
    }

    /// Fixes the rotation planes of the episodes from the next reset on: environment
    /// `k` uses plane `k mod M` of `planes` (`M × 2d`, each an orthonormal pair
    /// `(u, v)`) in every episode, in place of a random draw; `None` goes back to
    /// drawing. For a deployment that cycles a frozen policy through a chosen set of
    /// planes. An error, before anything changes, unless the rotation is drawn per
    /// episode and every plane is an orthonormal pair.
    pub fn set_planes(&mut self, planes: Option<Vec<f32>>) -> Result<(), BoxWorldError> {
        let width = 2 * self.dim();
        if let Some(p) = &planes {
            if self.config.rotation != Rotation::PerEpisode {
                return Err(BoxWorldError::field(
                    "rotation",
                    "\"per_episode\" for a batch given rotation planes",
                    "fixed",
                ));
            }
            if p.is_empty() || !p.len().is_multiple_of(width) {
                return Err(BoxWorldError::field(
                    "planes",
                    format!("one or more planes of {width} numbers (u then v, d = {} each)", self.dim()),
                    format!("{} numbers", p.len()),
                ));
            }
            for (k, pair) in p.chunks_exact(width).enumerate() {
                if let Err(e) = check_plane(&pair[..width / 2], &pair[width / 2..]) {
                    return Err(BoxWorldError::field(
                        format!("planes[{k}]"),
                        "an orthonormal pair (u, v)",
                        e.to_string(),
                    ));
                }
            }
        }
        self.plane_set = planes;
        Ok(())
    }

    /// Each environment's rotation plane `(u, v)`, `N × 2d`: the current episode's
    /// (empty unless the rotation is drawn per episode).
    pub fn planes(&self) -> &[f32] {
        &self.plane
    }

    /// The dimension `d` of states and actions.
    pub fn dim(&self) -> usize {
        self.config.dim
    }

    /// The drift added to every step, if any.
    pub fn drift(&self) -> Option<&Drift> {
        self.drift.as_ref()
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
    pub fn steps_in_episode(&self) -> &[u32] {
        &self.t
    }

    /// Current positions `s`, `N × d` (after autoreset).
    pub fn positions(&self) -> &[f32] {
        &self.pos
    }
}
