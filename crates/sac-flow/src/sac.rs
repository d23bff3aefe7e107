//! The SAC agent (Haarnoja et al. 2018, with automatic temperature): actor, twin
//! critics with Polyak-averaged targets, `log α`, one optimiser each, and the update
//! written top to bottom in the order of the paper (after CleanRL's
//! `sac_continuous_action.py`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Device, Kind, Tensor};

use crate::adam::Adam;
use crate::critic::{TwinQ, polyak};
use crate::error::{check_finite, check_len};
use crate::{ActorConfig, FlowActor, GaussianActor, Minibatch, SacConfig, SacError, Squash, TemperatureLoss};

/// Either policy network.
#[derive(Debug)]
pub enum Policy {
    /// The normalizing flow (boxed: it is much larger than the Gaussian).
    Flow(Box<FlowActor>),
    /// The tanh-Gaussian.
    Gaussian(GaussianActor),
}

impl Policy {
    /// A reparameterised sample and its log-probability `[B]`.
    pub fn sample(&self, obs: &Tensor) -> (Tensor, Tensor) {
        match self {
            Self::Flow(f) => f.sample(obs),
            Self::Gaussian(g) => g.sample(obs),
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

/// The contents of `sac.json` in a checkpoint.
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

/// A SAC learner. tch objects never leave the thread that owns it.
pub struct Sac {
    config: SacConfig,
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
        f.debug_struct("Sac").field("config", &self.config).field("updates", &self.updates).finish_non_exhaustive()
    }
}

impl Sac {
    /// A fresh learner for `obs_dim`-dimensional observations and `act_dim`-dimensional
    /// actions. Its initial parameters come from the stream `init` of `config.seed`.
    ///
    /// Randomness: libtorch draws from one global generator, whose state tch cannot
    /// save. The learner therefore reseeds it before each use, from a named stream
    /// of `config.seed` ([`stream_seed`]): `init` for the parameters, `update` with
    /// the update's number, `act` with the number of the stochastic [`Sac::act`]
    /// call. The learner's randomness is then a function of its counters, which a
    /// checkpoint holds, and a resumed run draws what the uninterrupted one would
    /// have drawn.
    pub fn new(config: SacConfig, obs_dim: usize, act_dim: usize, device: Device) -> Result<Self, SacError> {
        tch::manual_seed(stream_seed(config.seed, "init", 0) as i64);
        Self::build(config, obs_dim, act_dim, device)
    }

    /// The networks and optimisers, initialised from libtorch's generator as it is.
    fn build(config: SacConfig, obs_dim: usize, act_dim: usize, device: Device) -> Result<Self, SacError> {
        config.validate()?;
        for (name, x) in [("obs_dim", obs_dim), ("act_dim", act_dim)] {
            if x == 0 {
                return Err(SacError::field(name, "at least 1", x));
            }
        }
        crate::flush_denormals();
        let (od, ad) = (obs_dim as i64, act_dim as i64);
        let actor_vs = nn::VarStore::new(device);
        let squash = Squash::new(config.action_limit, config.entropy_of);
        let actor = match config.actor {
            ActorConfig::Flow(shape) => {
                Policy::Flow(Box::new(FlowActor::new(&actor_vs.root(), od, ad, &shape, squash, config.base_std)))
            }
            ActorConfig::Gaussian { hidden } => {
                Policy::Gaussian(GaussianActor::new(&actor_vs.root(), od, ad, hidden as i64, squash))
            }
        };
        let critic_vs = nn::VarStore::new(device);
        let critic = TwinQ::new(&critic_vs.root(), od, ad, config.critic_hidden as i64, config.action_limit);
        let mut target_vs = nn::VarStore::new(device);
        let target = TwinQ::new(&target_vs.root(), od, ad, config.critic_hidden as i64, config.action_limit);
        target_vs.copy(&critic_vs)?;
        target_vs.freeze();
        let alpha_vs = nn::VarStore::new(device);
        let log_alpha = alpha_vs.root().var("log_alpha", &[1], nn::Init::Const(config.initial_alpha.ln()));
        let actor_opt = Adam::new(&actor_vs, config.actor_lr);
        let critic_opt = Adam::new(&critic_vs, config.critic_lr);
        let alpha_opt = Adam::new(&alpha_vs, config.alpha_lr);
        Ok(Self {
            config,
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

    /// The critic target `y = r + γ(1 − done)(min_i Q̄_i(s', a') − α log π(a'|s'))`,
    /// `a' ~ π(·|s')`, where `done` is `terminated`, or also `truncated` when the run
    /// does not bootstrap at the horizon.
    pub fn critic_target(&self, b: &Minibatch) -> Tensor {
        tch::no_grad(|| {
            let (next_a, next_logp) = self.actor.sample(&b.next_obs);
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

    /// One SAC update on a minibatch. Its noise is the stream `update`, draw
    /// [`Sac::updates`].
    pub fn update(&mut self, b: &Minibatch) -> UpdateStats {
        tch::manual_seed(stream_seed(self.config.seed, "update", self.updates) as i64);
        let c = &self.config;

        // 1. Critics: J_Q = Σ_i E[(Q_i(s, a) − y)²], y from the targets: SAC eq. 5
        //    without its ½, as in CleanRL (Adam's steps do not depend on the factor;
        //    the logged loss and a gradient-norm clip do).
        let y = self.critic_target(b);
        let (q1, q2) = self.critic.both(&b.obs, &b.actions);
        let critic_loss = (&q1 - &y).square().mean(Kind::Float) + (&q2 - &y).square().mean(Kind::Float);
        self.critic_opt.minimize(&critic_loss, c.max_grad_norm);

        // 2. Actor: J_π = E[α·log π(ã|s) − min_i Q_i(s, ã)], ã reparameterised (SAC eq. 7).
        let alpha = self.log_alpha.exp().detach();
        let (a_pi, logp) = self.actor.sample(&b.obs);
        let q_pi = self.critic.min(&b.obs, &a_pi);
        let actor_loss = (&alpha * &logp - q_pi).mean(Kind::Float);
        self.actor_opt.minimize(&actor_loss, c.max_grad_norm);

        // 3. Temperature: J(α) = E[−log α·(log π + H̄)], log π held fixed (SAC eq. 18);
        //    or CleanRL's E[−α·(log π + H̄)].
        let logp = logp.detach();
        let scale = match c.temperature_loss {
            TemperatureLoss::LogAlpha => -&self.log_alpha,
            TemperatureLoss::Alpha => -self.log_alpha.exp(),
        };
        let alpha_loss = (scale * (&logp + c.target_entropy)).mean(Kind::Float);
        self.alpha_opt.minimize(&alpha_loss, c.max_grad_norm);

        // 4. Targets: θ̄ ← τ·θ + (1 − τ)·θ̄.
        polyak(&self.target_vs, &self.critic_vs, c.tau);
        self.updates += 1;

        UpdateStats {
            critic_loss: critic_loss.double_value(&[]),
            actor_loss: actor_loss.double_value(&[]),
            alpha_loss: alpha_loss.double_value(&[]),
            alpha: self.alpha(),
            entropy: -logp.mean(Kind::Float).double_value(&[]),
            q_mean: q1.mean(Kind::Float).double_value(&[]),
        }
    }

    /// Actions for a batch of observations (`N × obs_dim` → `N × act_dim`), sampled or
    /// deterministic, with no gradient: the boundary from plain numbers to tensors.
    /// A sampled call's noise is the stream `act`, draw [`Sac::samples`].
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> Result<Vec<f32>, SacError> {
        let n = obs.len() / self.obs_dim;
        check_len("obs", obs.len(), n * self.obs_dim)?;
        check_finite("obs", obs)?;
        let t = Tensor::from_slice(obs).view([n as i64, self.obs_dim as i64]).to_device(self.device);
        if !deterministic {
            tch::manual_seed(stream_seed(self.config.seed, "act", self.samples) as i64);
            self.samples += 1;
        }
        let a = tch::no_grad(|| if deterministic { self.actor.deterministic(&t) } else { self.actor.sample(&t).0 });
        Ok(Vec::<f32>::try_from(a.to_device(Device::Cpu).flatten(0, -1))?)
    }

    /// The current temperature `α = exp(log α)`.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp().double_value(&[0])
    }

    /// The configuration.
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

    /// The variables of the actor, critics, targets and temperature, by store.
    pub fn stores(&self) -> [&nn::VarStore; 4] {
        [&self.actor_vs, &self.critic_vs, &self.target_vs, &self.alpha_vs]
    }

    /// Saves actor, critics, targets, `log α`, the three optimisers' moments
    /// (safetensors) and the configuration and counters (`sac.json`) into the
    /// directory `dir`, creating it: everything [`Sac::load`] needs to continue
    /// exactly where this learner is. The files are written in place: to replace a
    /// checkpoint safely, save into a fresh folder and swap it in (the
    /// `experiments` crate does).
    pub fn save(&self, dir: &Path) -> Result<(), SacError> {
        let io = |path: &Path, e: std::io::Error| SacError::Checkpoint { path: path.into(), problem: e.to_string() };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        for (file, vs) in FILES.iter().zip(self.stores()) {
            let path = dir.join(file);
            vs.save(&path).map_err(|e| SacError::Checkpoint { path, problem: e.to_string() })?;
        }
        for (file, opt) in OPTIMIZER_FILES.iter().zip([&self.actor_opt, &self.critic_opt, &self.alpha_opt]) {
            opt.save(&dir.join(file))?;
        }
        let manifest = Manifest {
            config: self.config.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            updates: self.updates,
            samples: self.samples,
        };
        let json = serde_json::to_string_pretty(&manifest).expect("the manifest serialises");
        std::fs::write(dir.join("sac.json"), json).map_err(|e| io(&dir.join("sac.json"), e))
    }

    /// Loads a checkpoint written by [`Sac::save`] onto `device`, leaving libtorch's
    /// generator unseeded. A missing, truncated or mismatched file is an error that
    /// names it. A checkpoint without optimiser state (written before it was saved)
    /// loads for evaluation, with fresh moments.
    pub fn load(dir: &Path, device: Device) -> Result<Self, SacError> {
        let manifest_path = dir.join("sac.json");
        let text = std::fs::read_to_string(&manifest_path)
            .map_err(|e| SacError::Checkpoint { path: manifest_path.clone(), problem: e.to_string() })?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| SacError::Checkpoint {
            path: manifest_path.clone(),
            problem: format!("not a frontier SAC manifest: {e}"),
        })?;
        let mut sac = Self::build(m.config, m.obs_dim, m.act_dim, device)?;
        for (file, vs) in
            FILES.iter().zip([&mut sac.actor_vs, &mut sac.critic_vs, &mut sac.target_vs, &mut sac.alpha_vs])
        {
            let path: PathBuf = dir.join(file);
            if !path.exists() {
                return Err(SacError::Checkpoint { path, problem: "missing".into() });
            }
            vs.load(&path).map_err(|e| SacError::Checkpoint {
                path: path.clone(),
                problem: format!("cannot load ({e}); truncated, or written for another network shape"),
            })?;
        }
        for (file, opt) in OPTIMIZER_FILES.iter().zip([&mut sac.actor_opt, &mut sac.critic_opt, &mut sac.alpha_opt]) {
            let path = dir.join(file);
            if path.exists() {
                opt.load(&path, m.updates)?;
            }
        }
        sac.updates = m.updates;
        sac.samples = m.samples;
        Ok(sac)
    }
}
