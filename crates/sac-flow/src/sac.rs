//! The SAC agent (Haarnoja et al. 2018, with automatic temperature): actor, twin
//! critics with Polyak-averaged targets, `log α`, one optimiser each, and the update
//! written top to bottom in the order of the paper (after CleanRL's
//! `sac_continuous_action.py`).

use std::path::Path;

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

use crate::adam::Adam;
use crate::batched::Builder;
use crate::critic::{TwinQ, polyak};
use crate::error::{check_finite, check_len};
use crate::{ActorConfig, FlowActor, GaussianActor, Minibatch, SacConfig, SacError, Squash, TemperatureLoss};

/// Held while libtorch's process-wide random generator is seeded and drawn from
/// (a learner's initial values, its noise draws): two threads seeding it at once
/// would each draw from the other's seed.
static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Either policy network.
#[derive(Debug)]
pub enum Policy {
    /// The normalizing flow (boxed: it is much larger than the Gaussian).
    Flow(Box<FlowActor>),
    /// The tanh-Gaussian.
    Gaussian(GaussianActor),
}

impl Policy {
    /// The policy of `config` with its parameters from `b`.
    fn new(b: &Builder<'_>, config: &SacConfig, obs_dim: i64, act_dim: i64) -> Self {
        let squash = Squash::new(config.action_limit, config.entropy_of);
        match config.actor {
            ActorConfig::Flow(shape) => {
                Self::Flow(Box::new(FlowActor::new(b, obs_dim, act_dim, &shape, squash, config.base_std)))
            }
            ActorConfig::Gaussian { hidden } => {
                Self::Gaussian(GaussianActor::new(b, obs_dim, act_dim, hidden as i64, squash))
            }
        }
    }

    /// The reparameterised sample for standard normal `noise` (`[S, B, d]`) and its
    /// log-probability `[S, B]`.
    pub fn sample(&self, obs: &Tensor, noise: &Tensor) -> (Tensor, Tensor) {
        match self {
            Self::Flow(f) => f.sample(obs, noise),
            Self::Gaussian(g) => g.sample(obs, noise),
        }
    }

    /// The deterministic action.
    pub fn deterministic(&self, obs: &Tensor) -> Tensor {
        match self {
            Self::Flow(f) => f.deterministic(obs),
            Self::Gaussian(g) => g.deterministic(obs),
        }
    }
}

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// `Σ_i mean (Q_i − y)²` over both critics (SAC eq. 5 without its `½`, as in CleanRL).
    pub critic_loss: f64,
    /// `mean(α·log π − min Q)`.
    pub actor_loss: f64,
    /// `mean(−log α·(log π + H̄))`.
    pub alpha_loss: f64,
    /// The temperature after the update.
    pub alpha: f64,
    /// `−mean log π`, the policy's entropy estimate.
    pub entropy: f64,
    /// `mean Q1(s, a)` of the batch.
    pub q_mean: f64,
}

/// The contents of `sac.json` in a checkpoint (of one agent).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    config: SacConfig,
    obs_dim: usize,
    act_dim: usize,
    updates: u64,
    /// Stochastic [`Sac::act`] calls so far: the index of the next one's noise stream.
    #[serde(default)]
    samples: u64,
}

/// The files of a checkpoint directory.
const FILES: [&str; 4] = ["actor.safetensors", "critic.safetensors", "target.safetensors", "alpha.safetensors"];
/// The optimiser-state files, for the actor, the critics and the temperature.
const OPTIMIZER_FILES: [&str; 3] = ["actor.adam.safetensors", "critic.adam.safetensors", "alpha.adam.safetensors"];

/// The seed of the random stream `stream`, draw `index`, of a run seeded with
/// `seed`: splitmix64 over the seed, the stream's name and the index. Every random
/// stream of a run is one of these, so a checkpoint needs only the indices.
pub fn stream_seed(seed: u64, stream: &str, index: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    // FNV-1a of the name.
    let name = stream.bytes().fold(0xCBF2_9CE4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01B3));
    mix(mix(mix(seed) ^ name) ^ index)
}

/// `S` independent SAC learners trained as one: every agent has its own
/// parameters, optimiser moments, temperature and random streams (its own seed),
/// held in tensors with the agents in front ([`crate::Builder`]), and one update
/// updates all of them with batched products. `S = 1` is the single learner.
/// [`crate::Team`] spreads a batch's agents over threads.
pub struct Sac {
    config: SacConfig,
    seeds: Vec<u64>,
    obs_dim: usize,
    act_dim: usize,
    device: Device,
    actor_vs: nn::VarStore,
    actor: Policy,
    actor_opt: Adam,
    critic_vs: nn::VarStore,
    critic: TwinQ,
    critic_opt: Adam,
    target_vs: nn::VarStore,
    target: TwinQ,
    alpha_vs: nn::VarStore,
    log_alpha: Tensor,
    alpha_opt: Adam,
    updates: u64,
    samples: u64,
}

impl std::fmt::Debug for Sac {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sac")
            .field("config", &self.config)
            .field("seeds", &self.seeds)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

impl Sac {
    /// A fresh learner (one agent, seeded with `config.seed`) for
    /// `obs_dim`-dimensional observations and `act_dim`-dimensional actions.
    ///
    /// Randomness: libtorch draws from one global generator, whose state tch cannot
    /// save. The learner therefore reseeds it before each use, from a named stream
    /// of the agent's seed ([`stream_seed`]): `init` for the parameters, `update`
    /// with the update's number, `act` with the number of the stochastic
    /// [`Sac::act`] call. The learner's randomness is then a function of its
    /// counters, which a checkpoint holds, and a resumed run draws what the
    /// uninterrupted one would have drawn.
    pub fn new(config: SacConfig, obs_dim: usize, act_dim: usize, device: Device) -> Result<Self, SacError> {
        let seed = config.seed;
        Self::batch(config, &[seed], obs_dim, act_dim, device)
    }

    /// `seeds.len()` fresh agents of `config`, agent `k` with seed `seeds[k]` (in
    /// place of `config.seed`). Agent `k` draws exactly what `Sac::new` with its
    /// seed draws: the same initial parameters and, on the same minibatches, the
    /// same noise.
    ///
    /// A failure inside libtorch (memory it cannot allocate, for one) is an error,
    /// not a panic.
    pub fn batch(
        config: SacConfig,
        seeds: &[u64],
        obs_dim: usize,
        act_dim: usize,
        device: Device,
    ) -> Result<Self, SacError> {
        crate::guarded("building the learner", || Self::build(config, seeds, obs_dim, act_dim, device))
    }

    fn build(
        config: SacConfig,
        seeds: &[u64],
        obs_dim: usize,
        act_dim: usize,
        device: Device,
    ) -> Result<Self, SacError> {
        config.validate()?;
        if seeds.is_empty() {
            return Err(SacError::field("seeds", "at least one agent", 0));
        }
        for (name, x) in [("obs_dim", obs_dim), ("act_dim", act_dim)] {
            if x == 0 {
                return Err(SacError::field(name, "at least 1", x));
            }
        }
        crate::flush_denormals();
        crate::keep_freed_memory();
        let (od, ad) = (obs_dim as i64, act_dim as i64);
        let make = |actor: &Builder<'_>, critic: &Builder<'_>| {
            let policy = Policy::new(actor, &config, od, ad);
            let twin = TwinQ::new(critic, od, ad, config.critic_hidden as i64, config.action_limit);
            (policy, twin)
        };
        // Each agent's values in the order one agent creates them, from its seed.
        let (mut actor_values, mut critic_values) = (Vec::new(), Vec::new());
        // libtorch has one generator per process: held while it is seeded and drawn
        // from, so that learners made on several threads at once get their own values.
        let _generator = GENERATOR.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        for &seed in seeds {
            tch::manual_seed(stream_seed(seed, "init", 0) as i64);
            let (a, c) = (Builder::record(device), Builder::record(device));
            make(&a, &c);
            actor_values.push(a.recorded());
            critic_values.push(c.recorded());
        }
        let actor_vs = nn::VarStore::new(device);
        let critic_vs = nn::VarStore::new(device);
        let (actor, critic) =
            make(&Builder::stack(&actor_vs, actor_values), &Builder::stack(&critic_vs, shallow(&critic_values)));
        let mut target_vs = nn::VarStore::new(device);
        let target = TwinQ::new(
            &Builder::stack(&target_vs, critic_values),
            od,
            ad,
            config.critic_hidden as i64,
            config.action_limit,
        );
        target_vs.freeze();
        let alpha_vs = nn::VarStore::new(device);
        let log_alpha =
            alpha_vs.root().var("log_alpha", &[seeds.len() as i64, 1], nn::Init::Const(config.initial_alpha.ln()));
        let actor_opt = Adam::new(&actor_vs, config.actor_lr);
        let critic_opt = Adam::new(&critic_vs, config.critic_lr);
        let alpha_opt = Adam::new(&alpha_vs, config.alpha_lr);
        Ok(Self {
            config: SacConfig { seed: seeds[0], ..config },
            seeds: seeds.to_vec(),
            obs_dim,
            act_dim,
            device,
            actor_vs,
            actor,
            actor_opt,
            critic_vs,
            critic,
            critic_opt,
            target_vs,
            target,
            alpha_vs,
            log_alpha,
            alpha_opt,
            updates: 0,
            samples: 0,
        })
    }

    /// Each agent's trained parameters: the actor's and the twin critic's
    /// (what [`SacConfig::parameter_counts`] estimates).
    pub fn parameter_counts(&self) -> (usize, usize) {
        let count = |vs: &nn::VarStore| -> usize {
            vs.trainable_variables().iter().map(|t| t.numel()).sum::<usize>() / self.agents()
        };
        (count(&self.actor_vs), count(&self.critic_vs))
    }

    /// The number of agents `S`.
    pub fn agents(&self) -> usize {
        self.seeds.len()
    }

    /// Each agent's seed.
    pub fn seeds(&self) -> &[u64] {
        &self.seeds
    }

    /// `draws` tensors of standard normal noise `[S, rows, act_dim]`: agent `k`'s
    /// rows are drawn, in order, from the stream `stream`, draw `index`, of its seed.
    pub fn noise(&self, stream: &str, index: u64, rows: i64, draws: usize) -> Vec<Tensor> {
        let opts = (Kind::Float, self.device);
        let _generator = GENERATOR.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let per_agent: Vec<Vec<Tensor>> = self
            .seeds
            .iter()
            .map(|&seed| {
                tch::manual_seed(stream_seed(seed, stream, index) as i64);
                (0..draws).map(|_| Tensor::randn([rows, self.act_dim as i64], opts)).collect()
            })
            .collect();
        (0..draws).map(|j| Tensor::stack(&per_agent.iter().map(|a| &a[j]).collect::<Vec<_>>(), 0)).collect()
    }

    /// The critic target `y = r + γ(1 − done)(min_i Q̄_i(s', a') − α log π(a'|s'))`,
    /// `a' ~ π(·|s')` from the standard normal `noise`, where `done` is
    /// `terminated`, or also `truncated` when the run does not bootstrap at the
    /// horizon.
    pub fn critic_target(&self, b: &Minibatch, noise: &Tensor) -> Tensor {
        tch::no_grad(|| {
            let (next_a, next_logp) = self.actor.sample(&b.next_obs, noise);
            let alpha = self.log_alpha.exp();
            let next_v = self.target.min(&b.next_obs, &next_a) - alpha * next_logp;
            let done = if self.config.bootstrap_at_horizon {
                b.terminated.shallow_clone()
            } else {
                b.terminated.maximum(&b.truncated)
            };
            &b.rewards + (1.0 - done) * self.config.gamma * next_v
        })
    }

    /// One SAC update of every agent, agent `k` on its own minibatch (`b` is
    /// `[S, B, ·]`), and what it measured, per agent. Its noise is the stream
    /// `update`, draw [`Sac::updates`], of each agent's seed.
    ///
    /// # Panics
    ///
    /// When `b` does not hold one minibatch per agent.
    pub fn update(&mut self, b: &Minibatch) -> Vec<UpdateStats> {
        let noise = self.update_noise(0, b.shape().1);
        self.update_with(b, noise)
    }

    /// The noise of the update `ahead` updates after the next one (0: the next),
    /// for minibatches of `rows` transitions: the critic target's and the
    /// actor's, `[S, rows, act_dim]` each.
    pub(crate) fn update_noise(&self, ahead: u64, rows: i64) -> Vec<Tensor> {
        self.noise("update", self.updates + ahead, rows, 2)
    }

    /// [`Sac::update`] with its noise drawn beforehand ([`Sac::update_noise`]):
    /// this part draws nothing from libtorch's generator, so learners can run it
    /// side by side on threads ([`crate::Team`]).
    pub(crate) fn update_with(&mut self, b: &Minibatch, noise: Vec<Tensor>) -> Vec<UpdateStats> {
        let agents = b.shape().0;
        assert_eq!(
            agents as usize,
            self.agents(),
            "the minibatch holds {agents} agents' transitions, the learner has {}",
            self.agents()
        );
        let c = &self.config;
        // Each agent's losses are means over its own minibatch, `[S]`; their sum has
        // each agent's gradient in that agent's slice of the parameters.
        let per_agent = |x: Tensor| x.mean_dim([1].as_slice(), false, Kind::Float);

        // 1. Critics: J_Q = Σ_i E[(Q_i(s, a) − y)²], y from the targets: SAC eq. 5
        //    without its ½, as in CleanRL (Adam's steps do not depend on the factor;
        //    the logged loss and a gradient-norm clip do).
        let y = self.critic_target(b, &noise[0]);
        let (q1, q2) = self.critic.both(&b.obs, &b.actions);
        let critic_loss = per_agent((&q1 - &y).square()) + per_agent((&q2 - &y).square());
        self.critic_opt.minimize(&critic_loss.sum(Kind::Float), c.max_grad_norm);

        // 2. Actor: J_π = E[α·log π(ã|s) − min_i Q_i(s, ã)], ã reparameterised (SAC eq. 7).
        let alpha = self.log_alpha.exp().detach();
        let (a_pi, logp) = self.actor.sample(&b.obs, &noise[1]);
        let q_pi = self.critic.min(&b.obs, &a_pi);
        let actor_loss = per_agent(&alpha * &logp - q_pi);
        self.actor_opt.minimize(&actor_loss.sum(Kind::Float), c.max_grad_norm);

        // 3. Temperature: J(α) = E[−log α·(log π + H̄)], log π held fixed (SAC eq. 18);
        //    or CleanRL's E[−α·(log π + H̄)].
        let logp = logp.detach();
        let scale = match c.temperature_loss {
            TemperatureLoss::LogAlpha => -&self.log_alpha,
            TemperatureLoss::Alpha => -self.log_alpha.exp(),
        };
        let alpha_loss = per_agent(scale * (&logp + c.target_entropy));
        self.alpha_opt.minimize(&alpha_loss.sum(Kind::Float), c.max_grad_norm);

        // 4. Targets: θ̄ ← τ·θ + (1 − τ)·θ̄.
        polyak(&self.target_vs, &self.critic_vs, c.tau);
        self.updates += 1;

        let values = |t: Tensor| {
            Vec::<f64>::try_from(t.detach().to_kind(Kind::Double).to_device(Device::Cpu)).expect("a [S] tensor")
        };
        let entropy = per_agent(-logp);
        let q_mean = per_agent(q1.detach());
        let columns = [critic_loss, actor_loss, alpha_loss, entropy, q_mean].map(values);
        let alphas = self.alphas();
        (0..self.agents())
            .map(|k| UpdateStats {
                critic_loss: columns[0][k],
                actor_loss: columns[1][k],
                alpha_loss: columns[2][k],
                alpha: alphas[k],
                entropy: columns[3][k],
                q_mean: columns[4][k],
            })
            .collect()
    }

    /// Actions for a batch of observations of every agent (`S × N × obs_dim`, agent
    /// by agent, → `S × N × act_dim`), sampled or deterministic, with no gradient:
    /// the boundary from plain numbers to tensors. A sampled call's noise is the
    /// stream `act`, draw [`Sac::samples`], of each agent's seed.
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> Result<Vec<f32>, SacError> {
        let s = self.agents();
        let n = obs.len() / (s * self.obs_dim);
        check_len("obs", obs.len(), s * n * self.obs_dim)?;
        check_finite("obs", obs)?;
        let t = Tensor::from_slice(obs).view([s as i64, n as i64, self.obs_dim as i64]).to_device(self.device);
        let a = if deterministic {
            tch::no_grad(|| self.actor.deterministic(&t))
        } else {
            let noise = self.noise("act", self.samples, n as i64, 1);
            self.samples += 1;
            tch::no_grad(|| self.actor.sample(&t, &noise[0]).0)
        };
        Ok(Vec::<f32>::try_from(a.to_device(Device::Cpu).flatten(0, -1))?)
    }

    /// Actions of the agents of several learners (`learners[0]`'s agents first),
    /// for their observations in the same order, one learner after another
    /// ([`Sac::act`]).
    pub fn act_each(learners: &mut [Sac], obs: &[f32], deterministic: bool) -> Result<Vec<f32>, SacError> {
        let agents: usize = learners.iter().map(Sac::agents).sum();
        let Some(obs_dim) = learners.first().map(|l| l.obs_dim) else {
            return Ok(Vec::new());
        };
        let n = obs.len() / (agents * obs_dim);
        check_len("obs", obs.len(), agents * n * obs_dim)?;
        let mut actions = Vec::with_capacity(agents * n * learners[0].act_dim);
        let mut at = 0;
        for l in learners {
            let len = l.agents() * n * obs_dim;
            actions.extend(l.act(&obs[at..at + len], deterministic)?);
            at += len;
        }
        Ok(actions)
    }

    /// Where the learner's tensors live.
    pub fn device(&self) -> Device {
        self.device
    }

    /// Agent `k`'s temperature `α = exp(log α)`.
    pub fn alpha(&self, k: usize) -> f64 {
        self.log_alpha.exp().double_value(&[k as i64, 0])
    }

    /// Every agent's temperature.
    pub fn alphas(&self) -> Vec<f64> {
        let alpha = self.log_alpha.exp().detach().to_kind(Kind::Double).to_device(Device::Cpu).flatten(0, -1);
        Vec::<f64>::try_from(alpha).expect("one temperature per agent")
    }

    /// The configuration (its `seed` is agent 0's; [`Sac::seeds`] has them all).
    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    /// Sets every learning rate (actor, critics, temperature) to `scale` times its
    /// configured value: one step of a learning-rate schedule. `1` restores the
    /// configured rates.
    pub fn set_learning_rate_scale(&mut self, scale: f64) {
        self.actor_opt.set_lr(self.config.actor_lr * scale);
        self.critic_opt.set_lr(self.config.critic_lr * scale);
        self.alpha_opt.set_lr(self.config.alpha_lr * scale);
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Stochastic [`Sac::act`] calls so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The target critics `Q̄`.
    pub fn target_critic(&self) -> &TwinQ {
        &self.target
    }

    /// The policy network.
    pub fn policy(&self) -> &Policy {
        &self.actor
    }

    /// The variables of the actor, critics, targets and temperature, by store
    /// (agents in front).
    pub fn stores(&self) -> [&nn::VarStore; 4] {
        [&self.actor_vs, &self.critic_vs, &self.target_vs, &self.alpha_vs]
    }

    /// A one-agent learner holding agent `k`: its parameters, optimiser moments,
    /// temperature, seed and the counters, continuing exactly as agent `k` would.
    pub fn agent(&self, k: usize) -> Result<Sac, SacError> {
        if k >= self.agents() {
            return Err(SacError::field("agent", format!("below {}", self.agents()), k));
        }
        let config = SacConfig { seed: self.seeds[k], ..self.config.clone() };
        let mut one = Self::batch(config, &[self.seeds[k]], self.obs_dim, self.act_dim, self.device)?;
        one.copy_agent(0, self, k);
        Ok(one)
    }

    /// The learners `agents` as the agents of one batch, in order (one learner is
    /// returned as it is). They must share their configuration but for the seed,
    /// their shapes and their counters.
    pub fn stack(mut agents: Vec<Sac>) -> Result<Sac, SacError> {
        check_same_learners("agents", &agents)?;
        match agents.len() {
            0 => return Err(SacError::field("agents", "at least one learner", 0)),
            1 => return Ok(agents.pop().expect("one learner")),
            _ => {}
        }
        let first = &agents[0];
        let seeds: Vec<u64> = agents.iter().flat_map(|a| a.seeds.iter().copied()).collect();
        let mut batch = Self::batch(first.config.clone(), &seeds, first.obs_dim, first.act_dim, first.device)?;
        let mut j = 0;
        for a in &agents {
            for k in 0..a.agents() {
                batch.copy_agent(j, a, k);
                j += 1;
            }
        }
        Ok(batch)
    }

    /// Every agent as a one-agent learner, in order ([`Sac::agent`]; a one-agent
    /// learner is returned as it is).
    pub fn split(self) -> Result<Vec<Sac>, SacError> {
        if self.agents() == 1 {
            return Ok(vec![self]);
        }
        (0..self.agents()).map(|k| self.agent(k)).collect()
    }

    /// Overwrites agent `j` with agent `k` of `src` (a learner of the same shapes):
    /// every variable, every optimiser moment and the counters.
    fn copy_agent(&mut self, j: usize, src: &Sac, k: usize) {
        let (j, k) = (j as i64, k as i64);
        tch::no_grad(|| {
            for (dst, from) in self.stores().into_iter().zip(src.stores()) {
                let from = from.variables();
                for (name, var) in dst.variables() {
                    var.select(0, j).copy_(&from[&name].select(0, k));
                }
            }
        });
        for (dst, from) in [&mut self.actor_opt, &mut self.critic_opt, &mut self.alpha_opt].into_iter().zip([
            &src.actor_opt,
            &src.critic_opt,
            &src.alpha_opt,
        ]) {
            dst.copy_agent(j, from, k);
        }
        (self.updates, self.samples) = (src.updates, src.samples);
    }

    /// Saves a one-agent learner into `dir`, as [`Sac::save_agent`] does.
    pub fn save(&self, dir: &Path) -> Result<(), SacError> {
        self.save_agent(0, dir)
    }

    /// Saves agent `k`'s actor, critics, targets, `log α`, the three optimisers'
    /// moments (safetensors, each variable without the agent dimension) and its
    /// configuration and counters (`sac.json`) into the directory `dir`, creating
    /// it: everything [`Sac::load`] needs to continue exactly where this agent is.
    /// A checkpoint of one agent is the same whatever batch it was trained in. The
    /// files are written in place: to replace a checkpoint safely, save into a
    /// fresh folder and swap it in (the `experiments` crate does).
    pub fn save_agent(&self, k: usize, dir: &Path) -> Result<(), SacError> {
        if k >= self.agents() {
            return Err(SacError::field("agent", format!("below {}", self.agents()), k));
        }
        let io = |path: &Path, e: std::io::Error| SacError::Checkpoint { path: path.into(), problem: e.to_string() };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        for (file, vs) in FILES.iter().zip(self.stores()) {
            let path = dir.join(file);
            let mut named: Vec<(String, Tensor)> =
                vs.variables().into_iter().map(|(name, t)| (name, t.detach().select(0, k as i64))).collect();
            named.sort_by(|a, b| a.0.cmp(&b.0));
            Tensor::write_safetensors(&named, &path)
                .map_err(|e| SacError::Checkpoint { path, problem: e.to_string() })?;
        }
        for (file, opt) in OPTIMIZER_FILES.iter().zip([&self.actor_opt, &self.critic_opt, &self.alpha_opt]) {
            opt.save(&dir.join(file), k)?;
        }
        let manifest = Manifest {
            config: SacConfig { seed: self.seeds[k], ..self.config.clone() },
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            updates: self.updates,
            samples: self.samples,
        };
        let json = serde_json::to_string_pretty(&manifest).expect("the manifest serialises");
        std::fs::write(dir.join("sac.json"), json).map_err(|e| io(&dir.join("sac.json"), e))
    }

    /// Loads a checkpoint written by [`Sac::save`] or [`Sac::save_agent`] onto
    /// `device`, as a one-agent learner (libtorch's generator is left reseeded from
    /// the agent's `init` stream; every later draw reseeds it anyway). A
    /// missing, truncated or mismatched file is an error that names it. A
    /// checkpoint without optimiser state (written before it was saved) loads for
    /// evaluation, with fresh moments.
    pub fn load(dir: &Path, device: Device) -> Result<Self, SacError> {
        Self::load_batch(&[dir], device)
    }

    /// Loads one agent's checkpoint from each of `dirs` into one learner (agent `k`
    /// from `dirs[k]`). The checkpoints must be of the same configuration but for
    /// the seed, and at the same update and sample counts.
    pub fn load_batch(dirs: &[&Path], device: Device) -> Result<Self, SacError> {
        if dirs.is_empty() {
            return Err(SacError::field("dirs", "at least one checkpoint", 0));
        }
        let agents = dirs.iter().map(|d| Self::load_one(d, device)).collect::<Result<Vec<_>, _>>()?;
        if let Some(k) = agents.iter().position(|a| !same_learner(a, &agents[0])) {
            return Err(SacError::Checkpoint {
                path: dirs[k].join("sac.json"),
                problem: format!(
                    "not the same learner as {} (configurations differ beyond the seed, or the counters do)",
                    dirs[0].join("sac.json").display()
                ),
            });
        }
        Self::stack(agents)
    }

    /// Loads one agent's checkpoint.
    fn load_one(dir: &Path, device: Device) -> Result<Self, SacError> {
        let manifest_path = dir.join("sac.json");
        let text = std::fs::read_to_string(&manifest_path)
            .map_err(|e| SacError::Checkpoint { path: manifest_path.clone(), problem: e.to_string() })?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| SacError::Checkpoint {
            path: manifest_path.clone(),
            problem: format!("not a frontier SAC manifest: {e}"),
        })?;
        let seed = m.config.seed;
        let mut sac = Self::batch(m.config, &[seed], m.obs_dim, m.act_dim, device)?;
        for (file, vs) in FILES.iter().zip(sac.stores()) {
            load_variables(vs, &dir.join(file), 0)?;
        }
        for (file, opt) in OPTIMIZER_FILES.iter().zip([&mut sac.actor_opt, &mut sac.critic_opt, &mut sac.alpha_opt]) {
            let path = dir.join(file);
            if path.exists() {
                opt.load(&path, 0, m.updates)?;
            }
        }
        sac.updates = m.updates;
        sac.samples = m.samples;
        Ok(sac)
    }
}

/// Fails, naming `learners[k]` (`name` is the argument's name), unless every
/// learner can be an agent of one batch with the first.
pub(crate) fn check_same_learners(name: &str, learners: &[Sac]) -> Result<(), SacError> {
    match learners.iter().position(|a| !same_learner(a, &learners[0])) {
        None => Ok(()),
        Some(k) => Err(SacError::field(
            format!("{name}[{k}]"),
            format!("the configuration (but for the seed), shapes and counters of {name}[0]"),
            format!("{:?}", learners[k]),
        )),
    }
}

/// Whether two learners can be agents of one batch.
fn same_learner(a: &Sac, b: &Sac) -> bool {
    SacConfig { seed: b.config.seed, ..a.config.clone() } == b.config
        && (a.obs_dim, a.act_dim, a.updates, a.samples) == (b.obs_dim, b.act_dim, b.updates, b.samples)
}

/// The same tensors, shared.
fn shallow(values: &[Vec<Tensor>]) -> Vec<Vec<Tensor>> {
    values.iter().map(|a| a.iter().map(Tensor::shallow_clone).collect()).collect()
}

/// Copies the variables of the safetensors file `path` into agent `k`'s slice of
/// the store's variables; every variable must be there, with its shape.
fn load_variables(vs: &nn::VarStore, path: &Path, k: usize) -> Result<(), SacError> {
    let bad = |problem: String| SacError::Checkpoint { path: path.into(), problem };
    if !path.exists() {
        return Err(bad("missing".into()));
    }
    let tensors: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path)
        .map_err(|e| bad(format!("cannot load ({e}); truncated, or written for another network shape")))?
        .into_iter()
        .collect();
    for (name, var) in vs.variables() {
        let src = tensors
            .get(&name)
            .ok_or_else(|| bad(format!("cannot load (`{name}` is missing); written for another network shape")))?;
        let shape = &var.size()[1..];
        if src.size() != shape {
            return Err(bad(format!(
                "cannot load (`{name}` has shape {:?}, expected {shape:?}); written for another network shape",
                src.size()
            )));
        }
        tch::no_grad(|| var.select(0, k as i64).copy_(&src.to_device(var.device())));
    }
    Ok(())
}
