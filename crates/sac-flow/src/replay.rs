//! A replay buffer of plain `f32` storage with seeded uniform sampling.
//!
//! It keeps `terminated` and `truncated` apart: only a termination stops the
//! critic target from bootstrapping (unless the run treats the horizon as a true
//! end, see `SacConfig::bootstrap_at_horizon`).

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use tch::{Device, Tensor};

use crate::SacError;
use crate::error::{check_finite, check_len};

/// A minibatch of transitions as tensors on one device.
#[derive(Debug)]
pub struct Minibatch {
    /// `[B, obs_dim]`.
    pub obs: Tensor,
    /// `[B, act_dim]`.
    pub actions: Tensor,
    /// `[B]`.
    pub rewards: Tensor,
    /// `[B, obs_dim]`: where each transition ended.
    pub next_obs: Tensor,
    /// `[B]`, 1.0 where the episode terminated.
    pub terminated: Tensor,
    /// `[B]`, 1.0 where it was truncated (the horizon).
    pub truncated: Tensor,
}

/// A ring buffer of transitions.
#[derive(Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<f32>,
    truncated: Vec<f32>,
    len: usize,
    head: usize,
    rng: Xoshiro256PlusPlus,
}

impl ReplayBuffer {
    /// An empty buffer for `capacity` transitions; storage grows as it fills.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize, seed: u64) -> Result<Self, SacError> {
        for (name, x) in [("capacity", capacity), ("obs_dim", obs_dim), ("act_dim", act_dim)] {
            if x == 0 {
                return Err(SacError::field(name, "at least 1", x));
            }
        }
        Ok(Self {
            capacity,
            obs_dim,
            act_dim,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            len: 0,
            head: 0,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        })
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds `N` transitions (flat slices, `N` inferred from `rewards`); checks every
    /// length and rejects non-finite numbers before storing anything.
    pub fn push_batch(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rewards: &[f32],
        next_obs: &[f32],
        terminated: &[bool],
        truncated: &[bool],
    ) -> Result<(), SacError> {
        let n = rewards.len();
        check_len("obs", obs.len(), n * self.obs_dim)?;
        check_len("actions", actions.len(), n * self.act_dim)?;
        check_len("next_obs", next_obs.len(), n * self.obs_dim)?;
        check_len("terminated", terminated.len(), n)?;
        check_len("truncated", truncated.len(), n)?;
        check_finite("obs", obs)?;
        check_finite("actions", actions)?;
        check_finite("rewards", rewards)?;
        check_finite("next_obs", next_obs)?;
        let (od, ad) = (self.obs_dim, self.act_dim);
        for k in 0..n {
            let i = self.head;
            let put = |buf: &mut Vec<f32>, width: usize, src: &[f32]| {
                if buf.len() < (i + 1) * width {
                    buf.extend_from_slice(src);
                } else {
                    buf[i * width..(i + 1) * width].copy_from_slice(src);
                }
            };
            put(&mut self.obs, od, &obs[k * od..(k + 1) * od]);
            put(&mut self.next_obs, od, &next_obs[k * od..(k + 1) * od]);
            put(&mut self.actions, ad, &actions[k * ad..(k + 1) * ad]);
            put(&mut self.rewards, 1, &rewards[k..k + 1]);
            put(&mut self.terminated, 1, &[f32::from(u8::from(terminated[k]))]);
            put(&mut self.truncated, 1, &[f32::from(u8::from(truncated[k]))]);
            self.head = (self.head + 1) % self.capacity;
            self.len = (self.len + 1).min(self.capacity);
        }
        Ok(())
    }

    /// `batch` transitions drawn uniformly with replacement, as tensors on `device`.
    pub fn sample(&mut self, batch: usize, device: Device) -> Result<Minibatch, SacError> {
        if self.len == 0 {
            return Err(SacError::EmptyBuffer { len: 0 });
        }
        if batch == 0 {
            return Err(SacError::field("batch", "at least 1", batch));
        }
        let (od, ad) = (self.obs_dim, self.act_dim);
        let idx: Vec<usize> = (0..batch).map(|_| self.rng.random_range(0..self.len)).collect();
        let gather = |src: &[f32], width: usize| {
            let mut out = Vec::with_capacity(batch * width);
            for &i in &idx {
                out.extend_from_slice(&src[i * width..(i + 1) * width]);
            }
            Tensor::from_slice(&out).view([batch as i64, width as i64]).to_device(device)
        };
        let flat = |src: &[f32]| gather(src, 1).view([batch as i64]);
        Ok(Minibatch {
            obs: gather(&self.obs, od),
            actions: gather(&self.actions, ad),
            rewards: flat(&self.rewards),
            next_obs: gather(&self.next_obs, od),
            terminated: flat(&self.terminated),
            truncated: flat(&self.truncated),
        })
    }
}
