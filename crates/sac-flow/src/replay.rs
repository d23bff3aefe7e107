//! A replay buffer of plain `f32` storage with seeded uniform sampling.
//!
//! It keeps `terminated` and `truncated` apart: only a termination stops the
//! critic target from bootstrapping (unless the run treats the horizon as a true
//! end, see `SacConfig::bootstrap_at_horizon`).

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use tch::{Device, Tensor};

use crate::SacError;
use crate::error::{check_finite, check_len};

/// A minibatch of transitions for each of `S` agents, as tensors on one device.
#[derive(Debug)]
pub struct Minibatch {
    /// `[S, B, obs_dim]`.
    pub obs: Tensor,
    /// `[S, B, act_dim]`.
    pub actions: Tensor,
    /// `[S, B]`.
    pub rewards: Tensor,
    /// `[S, B, obs_dim]`: where each transition ended.
    pub next_obs: Tensor,
    /// `[S, B]`, 1.0 where the episode terminated.
    pub terminated: Tensor,
    /// `[S, B]`, 1.0 where it was truncated (the horizon).
    pub truncated: Tensor,
}

impl Minibatch {
    /// The agents' minibatches side by side: agent `k` of the result is the `k`-th
    /// agent of `parts`, in order. Every part must have the same batch size. One
    /// part is shared, not copied.
    pub fn concat(parts: &[Minibatch]) -> Minibatch {
        let cat = |f: fn(&Minibatch) -> &Tensor| match parts {
            [one] => f(one).shallow_clone(),
            _ => Tensor::cat(&parts.iter().map(f).collect::<Vec<_>>(), 0),
        };
        Minibatch {
            obs: cat(|b| &b.obs),
            actions: cat(|b| &b.actions),
            rewards: cat(|b| &b.rewards),
            next_obs: cat(|b| &b.next_obs),
            terminated: cat(|b| &b.terminated),
            truncated: cat(|b| &b.truncated),
        }
    }

    /// The number of agents `S` and the batch size `B`.
    pub fn shape(&self) -> (i64, i64) {
        let size = self.rewards.size();
        (size[0], size.get(1).copied().unwrap_or(0))
    }
}

/// The contents of `replay.json` in a checkpoint: everything but the transitions.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    len: usize,
    head: usize,
    rng: Xoshiro256PlusPlus,
}

/// The transition arrays of `replay.safetensors`, with their widths.
const ARRAYS: [&str; 6] = ["obs", "next_obs", "actions", "rewards", "terminated", "truncated"];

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

    /// `batch` transitions drawn uniformly with replacement, as tensors on `device`:
    /// one agent's minibatch (`S = 1`; [`Minibatch::concat`] joins several).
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
            Tensor::from_slice(&out).view([1, batch as i64, width as i64]).to_device(device)
        };
        let flat = |src: &[f32]| gather(src, 1).view([1, batch as i64]);
        Ok(Minibatch {
            obs: gather(&self.obs, od),
            actions: gather(&self.actions, ad),
            rewards: flat(&self.rewards),
            next_obs: gather(&self.next_obs, od),
            terminated: flat(&self.terminated),
            truncated: flat(&self.truncated),
        })
    }

    fn arrays(&self) -> [(&'static str, &Vec<f32>); 6] {
        [
            (ARRAYS[0], &self.obs),
            (ARRAYS[1], &self.next_obs),
            (ARRAYS[2], &self.actions),
            (ARRAYS[3], &self.rewards),
            (ARRAYS[4], &self.terminated),
            (ARRAYS[5], &self.truncated),
        ]
    }

    /// Saves the buffer, its position and its sampling stream into `dir`
    /// (`replay.safetensors`, `replay.json`), creating it: [`ReplayBuffer::load`]
    /// gives back a buffer that samples what this one would.
    pub fn save(&self, dir: &Path) -> Result<(), SacError> {
        let io = |path: &Path, problem: String| SacError::Checkpoint { path: path.into(), problem };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e.to_string()))?;
        let tensors: Vec<(&str, Tensor)> = self.arrays().map(|(name, v)| (name, Tensor::from_slice(v))).into();
        let path = dir.join("replay.safetensors");
        Tensor::write_safetensors(&tensors, &path).map_err(|e| io(&path, e.to_string()))?;
        let manifest = Manifest {
            capacity: self.capacity,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            len: self.len,
            head: self.head,
            rng: self.rng.clone(),
        };
        let path = dir.join("replay.json");
        let json = serde_json::to_string_pretty(&manifest).expect("the replay manifest serialises");
        std::fs::write(&path, json).map_err(|e| io(&path, e.to_string()))
    }

    /// Loads a buffer written by [`ReplayBuffer::save`]. A missing or inconsistent
    /// file is an error that names it.
    pub fn load(dir: &Path) -> Result<Self, SacError> {
        let path = dir.join("replay.json");
        let bad = |path: &Path, problem: String| SacError::Checkpoint { path: path.into(), problem };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(&path, e.to_string()))?;
        let m: Manifest =
            serde_json::from_str(&text).map_err(|e| bad(&path, format!("not a frontier replay manifest: {e}")))?;
        let mut replay = Self::new(m.capacity, m.obs_dim, m.act_dim, 0)?;
        if m.len > m.capacity || m.head >= m.capacity {
            return Err(bad(&path, format!("len {} and head {} do not fit capacity {}", m.len, m.head, m.capacity)));
        }
        (replay.len, replay.head, replay.rng) = (m.len, m.head, m.rng);
        let path = dir.join("replay.safetensors");
        let mut tensors: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(&path)
            .map_err(|e| bad(&path, format!("cannot read the transitions ({e})")))?
            .into_iter()
            .collect();
        let (od, ad) = (m.obs_dim, m.act_dim);
        let widths = [od, od, ad, 1, 1, 1];
        let mut arrays = Vec::with_capacity(6);
        for (name, width) in ARRAYS.iter().zip(widths) {
            let t = tensors.remove(*name).ok_or_else(|| bad(&path, format!("`{name}` is missing")))?;
            let v = Vec::<f32>::try_from(t).map_err(|e| bad(&path, format!("`{name}`: {e}")))?;
            if v.len() != m.len * width {
                return Err(bad(&path, format!("`{name}` holds {} numbers, expected {}", v.len(), m.len * width)));
            }
            arrays.push(v);
        }
        let mut it = arrays.into_iter();
        let mut next = || it.next().expect("six arrays");
        (replay.obs, replay.next_obs, replay.actions) = (next(), next(), next());
        (replay.rewards, replay.terminated, replay.truncated) = (next(), next(), next());
        Ok(replay)
    }
}
