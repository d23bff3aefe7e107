//! The step of every world but the paper's 2-D one with a fixed rotation: any
//! dimension `d`, and a rotation plane drawn per episode. The phases are those of
//! `Model::step_body` in the same order (noise, dynamics, the oracle at `s'`,
//! rewards and statistics, observations, autoreset), as plain loops over `d`
//! components: the oracle is evaluated one state at a time through
//! [`Oracle::value_grad`], which works in any dimension.
//!
//! Noise: `⌈d/2⌉` pairs of standard normals per environment and step for `n`, as
//! many again for `ξ` under the real dynamics, drawn pair by pair from the
//! environment's stream (component `2p` from the first of pair `p`, `2p + 1` from
//! the second), so the draws are those of the 2-D kernels when `d = 2`.

use std::cell::RefCell;

use glam::Vec2;
use oracle::Oracle;
use rand::{Rng, RngExt};
use shaping::Shaping;

use super::{Envs, Model, autoreset, clear_finished};
use crate::noise::{Draw, standard_normals};
use crate::rng::LANES;
use crate::{Dynamics, Rotation};

/// Per-thread working arrays of one chunk, grown to the largest chunk seen.
pub(super) struct Scratch {
    /// The standard normals of a step: `2·pairs` arrays (one per component of `n`,
    /// then of `ξ`) of one entry per lane.
    normals: Vec<f32>,
    /// Next states `s'` (`N × d`), `U(s')`, `∇U(s')` (`N × d`) and one `Δs`.
    next: Vec<f32>,
    u_next: Vec<f32>,
    grad_next: Vec<f32>,
    delta: Vec<f32>,
}

thread_local! {
    pub(super) static SCRATCH: RefCell<Scratch> = const {
        RefCell::new(Scratch { normals: Vec::new(), next: Vec::new(), u_next: Vec::new(), grad_next: Vec::new(), delta: Vec::new() })
    };
}

/// One standard normal by Box–Muller (the cosine of the pair).
fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    // 1 − [0, 1) lies in (0, 1], so the logarithm is finite.
    let u1: f32 = 1.0 - rng.random::<f32>();
    let u2: f32 = rng.random::<f32>();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// A uniformly random rotation plane in `d` dimensions: Gram–Schmidt on two
/// independent standard normal vectors (isotropic, so the pair's span is uniform
/// over the planes through the origin), written as `(u, v)` into `out` (`2d`).
fn draw_plane<R: Rng + ?Sized>(rng: &mut R, d: usize, out: &mut [f32]) {
    let (u, v) = out.split_at_mut(d);
    let norm = |x: &[f32]| x.iter().map(|c| c * c).sum::<f32>().sqrt();
    loop {
        u.iter_mut().for_each(|x| *x = gaussian(rng));
        v.iter_mut().for_each(|x| *x = gaussian(rng));
        let (nu, nb) = (norm(u), norm(v));
        if nu < 1e-3 || nb < 1e-3 {
            continue;
        }
        u.iter_mut().for_each(|x| *x /= nu);
        // Two passes of Gram–Schmidt, so that `u·v` is at rounding level in `f32`.
        for _ in 0..2 {
            let uv = u.iter().zip(v.iter()).map(|(a, b)| a * b).sum::<f32>();
            v.iter_mut().zip(u.iter()).for_each(|(b, a)| *b -= uv * a);
        }
        // Nearly parallel draws are redrawn: a test of the angle between the two,
        // which does not depend on the frame, so the planes kept stay uniform.
        let nv = norm(v);
        if nv >= 1e-2 * nb {
            v.iter_mut().for_each(|x| *x /= nv);
            return;
        }
    }
}

impl Model<'_> {
    /// Puts environment `k` at the start of an episode at `s` (or a uniform draw from
    /// the start region, axis by axis), gives it its rotation plane where the
    /// rotation is per episode, and writes its first observation.
    pub(super) fn start_general(&self, e: &mut Envs<'_>, k: usize, s: Option<&[f32]>) {
        let c = self.config;
        let d = c.dim;
        let pos = &mut e.pos[d * k..d * (k + 1)];
        let per_episode = c.rotation == Rotation::PerEpisode;
        {
            let mut rng = e.rng[k / LANES].lane(k % LANES);
            for (i, x) in pos.iter_mut().enumerate() {
                let (lo, hi) = (c.start_lo[i], c.start_hi[i]);
                *x = match s {
                    Some(s) => s[i],
                    None if lo < hi => rng.random_range(lo..hi),
                    None => lo,
                };
            }
            if per_episode {
                let plane = &mut e.plane[2 * d * k..2 * d * (k + 1)];
                match self.plane_set {
                    Some(set) => {
                        let m = set.len() / (2 * d);
                        let j = k % m;
                        plane.copy_from_slice(&set[2 * d * j..2 * d * (j + 1)]);
                    }
                    None => draw_plane(&mut rng, d, plane),
                }
            }
        }
        e.u[k] = self.oracle.value_grad(pos, &mut e.grad[d * k..d * (k + 1)]);
        e.t[k] = 0;
        (e.sums.base_return[k], e.sums.shaping_return[k]) = (0.0, 0.0);
        (e.sums.unsafe_transitions[k], e.sums.band_transitions[k]) = (0, 0);
        let od = self.obs_dim;
        let plane = if per_episode { &e.plane[2 * d * k..2 * d * (k + 1)] } else { &[][..] };
        self.write_obs_general(&e.pos[d * k..d * (k + 1)], 0, plane, &mut e.obs[k * od..(k + 1) * od]);
    }

    /// The observation `[s, time embedding, W[i][j] for i < j]` (the last only with a
    /// rotation per episode, from its plane `(u, v)`: `W = u vᵀ − v uᵀ`).
    fn write_obs_general(&self, s: &[f32], t: u32, plane: &[f32], out: &mut [f32]) {
        let c = self.config;
        let d = s.len();
        out[..d].copy_from_slice(s);
        let te = c.time_embedding.len();
        if te > 0 {
            c.time_embedding.write(t as f32 / c.horizon as f32, &mut out[d..d + te]);
        }
        if !plane.is_empty() {
            let (u, v) = plane.split_at(d);
            let mut slot = d + te;
            for i in 0..d {
                for j in i + 1..d {
                    out[slot] = u[i] * v[j] - v[i] * u[j];
                    slot += 1;
                }
            }
        }
    }

    /// One step of a chunk of environments in any dimension (see the module's doc).
    pub(super) fn step_general(&self, mut e: Envs<'_>, actions: &[f32], sc: &mut Scratch) {
        let c = self.config;
        let d = c.dim;
        let n = e.u.len();
        let lanes = e.rng.len() * LANES;
        let per_episode = c.rotation == Rotation::PerEpisode;
        clear_finished(&e.terminated[..n], &e.truncated[..n], &mut e.episodes[..n]);
        // 1. Noise, pair by pair: the pairs of n, then (real dynamics) those of ξ.
        let real = c.dynamics == Dynamics::Real;
        let pairs = d.div_ceil(2);
        let draws = pairs * (1 + usize::from(real));
        sc.normals.resize(2 * draws * lanes, 0.0);
        for pair in sc.normals.chunks_exact_mut(2 * lanes) {
            let (first, second) = pair.split_at_mut(lanes);
            // SAFETY: the plain draw needs nothing of the CPU.
            unsafe { standard_normals(e.rng, first, second, Draw::Plain) };
        }
        let normal = |set: usize, i: usize, k: usize| sc.normals[(2 * (set * pairs + i / 2) + i % 2) * lanes + k];
        // 2. Dynamics: s' = clip(s + clip(a) [+ d(s)] + σn [+ κ·U(s)/A_max·ξ]).
        sc.next.resize(d * n, 0.0);
        sc.u_next.resize(n, 0.0);
        sc.grad_next.resize(d * n, 0.0);
        sc.delta.resize(d, 0.0);
        let (lim, sigma, kappa) =
            (c.action_limit, c.noise_std, if real { c.real_noise_kappa * self.inv_scale } else { 0.0 });
        for k in 0..n {
            // A drift is 2-D (`Batch::set_drift` refuses one in any other dimension).
            let drift = self.drift.map(|f| f.at(Vec2::new(e.pos[d * k], e.pos[d * k + 1])).to_array());
            for i in 0..d {
                let mut x = e.pos[d * k + i] + actions[d * k + i].clamp(-lim, lim);
                if let Some(v) = drift {
                    x += v[i];
                }
                x += normal(0, i, k) * sigma;
                if real {
                    x += normal(1, i, k) * (kappa * e.u[k]);
                }
                sc.next[d * k + i] = x.clamp(0.0, 1.0);
            }
        }
        // 3. U(s') and ∇U(s').
        for (k, (u, g)) in sc.u_next.iter_mut().zip(sc.grad_next.chunks_exact_mut(d)).enumerate() {
            *u = self.oracle.value_grad(&sc.next[d * k..d * (k + 1)], g);
        }
        // 4. Rewards, flags and statistics.
        let m = c.monitor;
        for k in 0..n {
            let (s, sn) = (&e.pos[d * k..d * (k + 1)], &sc.next[d * k..d * (k + 1)]);
            for ((x, a), b) in sc.delta.iter_mut().zip(s).zip(sn) {
                *x = b - a;
            }
            let (us, un) = (e.u[k], sc.u_next[k]);
            let grad = &e.grad[d * k..d * (k + 1)];
            let shaped = match self.shaping {
                Shaping::VectorField(v) if per_episode => {
                    let plane = &e.plane[2 * d * k..2 * d * (k + 1)];
                    v.terms_in_plane(us, grad, un, &sc.delta, plane.split_at(d)).total()
                }
                Shaping::VectorField(v) => v.terms(us, grad, un, &sc.delta).total(),
                Shaping::StateIntrinsic(b) => b.reward(un),
                Shaping::Pessimistic(p) => p.reward(un),
                Shaping::None => 0.0,
            };
            // The goal-directed task exists in 2-D only (the config checks it).
            let (b, reached) =
                if d == 2 { c.task.base_reward(Vec2::new(s[0], s[1]), Vec2::new(sn[0], sn[1])) } else { (0.0, false) };
            (e.reward_base[k], e.reward_shaping[k], e.reward[k]) = (b, shaped, b + shaped);
            e.terminated[k] = reached;
            e.truncated[k] = !reached && e.t[k] + 1 >= c.horizon;
            e.sums.base_return[k] += b;
            e.sums.shaping_return[k] += shaped;
            e.sums.unsafe_transitions[k] += u32::from(un > m.u_mid + m.unsafe_margin);
            e.sums.band_transitions[k] += u32::from((us - m.u_mid).abs() <= m.band);
        }
        // 5. Every environment moves to s' and observes it, …
        e.pos.copy_from_slice(&sc.next);
        e.u.copy_from_slice(&sc.u_next);
        e.grad.copy_from_slice(&sc.grad_next);
        let od = self.obs_dim;
        for k in 0..n {
            e.t[k] += 1;
            let plane = if per_episode { &e.plane[2 * d * k..2 * d * (k + 1)] } else { &[][..] };
            self.write_obs_general(&e.pos[d * k..d * (k + 1)], e.t[k], plane, &mut e.final_obs[k * od..(k + 1) * od]);
        }
        e.obs.copy_from_slice(e.final_obs);
        // … then the environments whose episode ended start the next one (same-step
        // autoreset; `final_obs` keeps where they ended).
        autoreset(&mut e, |e, k| self.start_general(e, k, None));
    }
}
