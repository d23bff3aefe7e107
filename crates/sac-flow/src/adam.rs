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

    /// One descent step on `loss`: zero the gradients, back-propagate, clip their
    /// joint norm to `max_grad_norm` if one is set, step.
    pub fn minimize(&mut self, loss: &Tensor, max_grad_norm: Option<f64>) {
        self.zero_grad();
        loss.backward();
        if let Some(max) = max_grad_norm {
            self.clip_grad_norm(max);
        }
        self.step();
    }

    /// Zeroes every variable's gradient.
    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
    }

    /// Scales the gradients so that their joint L2 norm is at most `max`.
    pub fn clip_grad_norm(&self, max: f64) {
        tch::no_grad(|| {
            let norms: Vec<Tensor> =
                self.params.iter().map(|(_, p)| p.grad()).filter(Tensor::defined).map(|g| g.norm()).collect();
            if norms.is_empty() {
                return;
            }
            let total = Tensor::stack(&norms, 0).norm().double_value(&[]);
            let coef = max / (total + 1e-6);
            if coef < 1.0 {
                for (_, p) in &self.params {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(coef);
                    }
                }
            }
        });
    }

    /// One Adam step on the current gradients (a variable without a gradient keeps
    /// its value and its moments).
    pub fn step(&mut self) {
        self.steps += 1;
        let t = self.steps as f64;
        let (bias1, bias2) = (1.0 - BETA1.powf(t), 1.0 - BETA2.powf(t));
        let step_size = self.lr / bias1;
        tch::no_grad(|| {
            for (((_, p), m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(BETA1).g_add_(&(&g * (1.0 - BETA1)));
                let _ = v.g_mul_scalar_(BETA2).g_add_(&(g.square() * (1.0 - BETA2)));
                let denom = (v.sqrt() / bias2.sqrt()).g_add_scalar_(EPS);
                let _ = p.g_sub_(&(&*m / denom * step_size));
            }
        });
    }

    /// Writes the moments to the safetensors file `path` (`m.<name>`, `v.<name>`;
    /// the step count is the caller's to keep).
    pub fn save(&self, path: &Path) -> Result<(), SacError> {
        let mut named: Vec<(String, &Tensor)> = Vec::with_capacity(2 * self.params.len());
        for ((name, _), (m, v)) in self.params.iter().zip(self.m.iter().zip(&self.v)) {
            named.push((format!("m.{name}"), m));
            named.push((format!("v.{name}"), v));
        }
        Tensor::write_safetensors(&named, path)
            .map_err(|e| SacError::Checkpoint { path: path.into(), problem: e.to_string() })
    }

    /// Reads moments written by [`Adam::save`] and sets the step count. Every
    /// variable's moments must be there, with its shape.
    pub fn load(&mut self, path: &Path, steps: u64) -> Result<(), SacError> {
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
                if src.size() != p.size() || src.kind() != Kind::Float {
                    return Err(bad(format!("`{key}` has shape {:?}, expected {:?}", src.size(), p.size())));
                }
                tch::no_grad(|| dst.copy_(&src.to_device(p.device())));
            }
        }
        self.steps = steps;
        Ok(())
    }
}
