//! Adam (Kingma & Ba 2015, Algorithm 1) over the trainable variables of a
//! `VarStore`, with its state in the open: the moment estimates and the step count
//! go into a checkpoint, so that a resumed run takes exactly the steps the
//! uninterrupted one would have taken. (libtorch's own optimiser, which tch wraps,
//! keeps its state where a checkpoint cannot reach it.)
//!
//! With `β₁ = 0.9`, `β₂ = 0.999`, `ε = 1e-8` and no weight decay, as everywhere in
//! this project:
//!
//! ```text
//! m ← β₁ m + (1 − β₁) g          v ← β₂ v + (1 − β₂) g²
//! θ ← θ − lr / (1 − β₁ᵗ) · m / (√v / √(1 − β₂ᵗ) + ε)
//! ```
//!
//! Every variable has the agents in front (see [`crate::Builder`]). The steps are
//! elementwise, so each agent has its own moments; the gradient-norm clip is taken
//! per agent, over that agent's slice of every variable. All agents step together,
//! so they share the step count.

use std::path::Path;

use tch::{Kind, Tensor, nn};

use crate::SacError;

/// The first-moment decay `β₁`.
pub const BETA1: f64 = 0.9;
/// The second-moment decay `β₂`.
pub const BETA2: f64 = 0.999;
/// The denominator's `ε`.
pub const EPS: f64 = 1e-8;

/// One Adam optimiser. The variables are kept in the order of their names, so the
/// state file and the clip norm's sum do not depend on a hash map's order.
pub struct Adam {
    lr: f64,
    steps: u64,
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adam").field("lr", &self.lr).field("steps", &self.steps).finish_non_exhaustive()
    }
}

impl Adam {
    /// An optimiser with learning rate `lr` for every trainable variable of `vs`,
    /// with zero moments.
    pub fn new(vs: &nn::VarStore, lr: f64) -> Self {
        let mut params: Vec<(String, Tensor)> = vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let zeros = |p: &[(String, Tensor)]| p.iter().map(|(_, t)| t.zeros_like()).collect::<Vec<_>>();
        let (m, v) = (zeros(&params), zeros(&params));
        Self { lr, steps: 0, params, m, v }
    }

    /// The learning rate of the next step.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Overwrites agent `j`'s moments with agent `k`'s of `src` (an optimiser of
    /// the same variables), and takes its step count.
    pub fn copy_agent(&mut self, j: i64, src: &Adam, k: i64) {
        tch::no_grad(|| {
            for (dst, from) in self.m.iter_mut().zip(&src.m).chain(self.v.iter_mut().zip(&src.v)) {
                dst.select(0, j).copy_(&from.select(0, k));
            }
        });
        self.steps = src.steps;
    }

    /// One descent step on `loss`: back-propagate to this optimiser's variables
    /// only (the gradients come back as tensors; nothing accumulates in the
    /// variables' `.grad`, and no gradient is computed for the variables of other
    /// networks the loss passes through), clip their joint norm per agent to
    /// `max_grad_norm` if one is set, step.
    pub fn minimize(&mut self, loss: &Tensor, max_grad_norm: Option<f64>) {
        let params: Vec<&Tensor> = self.params.iter().map(|(_, p)| p).collect();
        let grads = Tensor::run_backward(&[loss], &params, false, false);
        if let Some(max) = max_grad_norm {
            clip_grad_norm(&grads, max);
        }
        self.step(&grads);
    }

    /// One Adam step with `grads`, one per variable in the order of their names
    /// (an undefined gradient leaves its variable and its moments as they are).
    pub fn step(&mut self, grads: &[Tensor]) {
        assert_eq!(grads.len(), self.params.len(), "one gradient per variable");
        self.steps += 1;
        let t = self.steps as f64;
        let (bias1, bias2) = (1.0 - BETA1.powf(t), 1.0 - BETA2.powf(t));
        let step_size = self.lr / bias1;
        tch::no_grad(|| {
            for ((((_, p), m), v), g) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v).zip(grads) {
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(BETA1).g_add_(&(g * (1.0 - BETA1)));
                let _ = v.g_mul_scalar_(BETA2).g_add_(&(g.square() * (1.0 - BETA2)));
                let denom = (v.sqrt() / bias2.sqrt()).g_add_scalar_(EPS);
                let _ = p.g_sub_(&(&*m / denom * step_size));
            }
        });
    }

    /// Writes agent `agent`'s moments to the safetensors file `path` (`m.<name>`,
    /// `v.<name>`, without the agent dimension; the step count is the caller's to
    /// keep).
    pub fn save(&self, path: &Path, agent: usize) -> Result<(), SacError> {
        let mut named: Vec<(String, Tensor)> = Vec::with_capacity(2 * self.params.len());
        for ((name, _), (m, v)) in self.params.iter().zip(self.m.iter().zip(&self.v)) {
            named.push((format!("m.{name}"), m.select(0, agent as i64)));
            named.push((format!("v.{name}"), v.select(0, agent as i64)));
        }
        Tensor::write_safetensors(&named, path)
            .map_err(|e| SacError::Checkpoint { path: path.into(), problem: e.to_string() })
    }

    /// Reads agent `agent`'s moments, written by [`Adam::save`], and sets the step
    /// count. Every variable's moments must be there, with its shape.
    pub fn load(&mut self, path: &Path, agent: usize, steps: u64) -> Result<(), SacError> {
        let bad = |problem: String| SacError::Checkpoint { path: path.into(), problem };
        let tensors: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path)
            .map_err(|e| bad(format!("cannot read the optimiser state ({e})")))?
            .into_iter()
            .collect();
        if tensors.len() != 2 * self.params.len() {
            return Err(bad(format!("holds {} moment tensors, expected {}", tensors.len(), 2 * self.params.len())));
        }
        for ((name, p), (m, v)) in self.params.iter().zip(self.m.iter_mut().zip(&mut self.v)) {
            for (prefix, dst) in [("m", &mut *m), ("v", &mut *v)] {
                let key = format!("{prefix}.{name}");
                let src = tensors.get(&key).ok_or_else(|| bad(format!("`{key}` is missing")))?;
                let shape = &p.size()[1..];
                if src.size() != shape || src.kind() != Kind::Float {
                    return Err(bad(format!("`{key}` has shape {:?}, expected {shape:?}", src.size())));
                }
                tch::no_grad(|| dst.select(0, agent as i64).copy_(&src.to_device(p.device())));
            }
        }
        self.steps = steps;
        Ok(())
    }
}

/// Scales each agent's gradients (the agents are the first dimension) so that
/// their joint L2 norm, over that agent's slice of every gradient, is at most `max`.
pub fn clip_grad_norm(grads: &[Tensor], max: f64) {
    tch::no_grad(|| {
        let grads: Vec<&Tensor> = grads.iter().filter(|g| g.defined()).collect();
        let Some(agents) = grads.first().map(|g| g.size()[0]) else {
            return;
        };
        for k in 0..agents {
            let slices: Vec<Tensor> = grads.iter().map(|g| g.select(0, k)).collect();
            // In the variable's own layout (a gradient can come back as a transposed
            // view): a norm sums in memory order, so this is the order in which a
            // gradient accumulated into the variable's `.grad` would be summed.
            let norms: Vec<Tensor> = slices.iter().map(|g| g.contiguous().norm()).collect();
            let total = Tensor::stack(&norms, 0).norm().double_value(&[]);
            let coef = max / (total + 1e-6);
            if coef < 1.0 {
                for mut g in slices {
                    let _ = g.g_mul_scalar_(coef);
                }
            }
        }
    });
}
