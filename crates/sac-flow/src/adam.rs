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
//!
//! On the CPU each variable's step is four passes over its memory instead of
//! thirteen libtorch operations, with exactly their results (see `step_fused`);
//! elsewhere it is those operations.

use std::path::Path;

use tch::{Device, Kind, Tensor, nn};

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
        let c = Constants { bias2_sqrt: bias2.sqrt(), step_size: self.lr / bias1 };
        tch::no_grad(|| {
            for ((((_, p), m), v), g) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v).zip(grads) {
                if g.defined() && !step_fused(p, m, v, g, c) {
                    step_op_by_op(p, m, v, g, c);
                }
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

/// What a step's arithmetic needs beside the tensors: `√(1 − β₂ᵗ)` and
/// `lr / (1 − β₁ᵗ)`, in `f64` as they are computed.
#[derive(Clone, Copy, Debug)]
struct Constants {
    bias2_sqrt: f64,
    step_size: f64,
}

/// One variable's step as libtorch operations, one pass over memory each: for
/// tensors [`step_fused`] does not take (on a GPU, say).
fn step_op_by_op(p: &mut Tensor, m: &mut Tensor, v: &mut Tensor, g: &Tensor, c: Constants) {
    let _ = m.g_mul_scalar_(BETA1).g_add_(&(g * (1.0 - BETA1)));
    let _ = v.g_mul_scalar_(BETA2).g_add_(&(g.square() * (1.0 - BETA2)));
    let denom = (v.sqrt() / c.bias2_sqrt).g_add_scalar_(EPS);
    let _ = p.g_sub_(&(&*m / denom * c.step_size));
}

/// One variable's step in four passes over memory instead of thirteen, when the
/// variable, its moments and its gradient are `f32` tensors in the CPU's memory
/// with the same shape, the first three contiguous and not overlapping (the
/// gradient is made contiguous if it is not); `false`, with nothing touched,
/// otherwise. The passes: the moments (here), libtorch's `√v`, the step's size
/// (here, into the square root's memory) and libtorch's `θ −= …`, so that the
/// variable is written by libtorch, which counts its in-place changes for
/// autograd.
///
/// It computes exactly what [`step_op_by_op`] computes, bit for bit: the same
/// `f32` operations in the same order, each rounded on its own (libtorch's
/// kernels round each operation, with the scalars converted to `f32` first, and
/// Rust never fuses a multiply and an add). The square root has to be
/// libtorch's: its kernel on the CPU (MKL's) is not correctly rounded, and the
/// CPU's square-root instruction would move about one value in six by an ulp.
/// What this saves is the other passes and their temporary tensors: the 4-block
/// flow's actor has 0.76 M parameters an agent, so each of its arrays (about
/// 3 MB) went through the caches thirteen times a step.
fn step_fused(p: &mut Tensor, m: &mut Tensor, v: &mut Tensor, g: &Tensor, c: Constants) -> bool {
    let cpu_f32 = |t: &Tensor| t.device() == Device::Cpu && t.kind() == Kind::Float;
    if ![&*p, &*m, &*v, g].into_iter().all(cpu_f32)
        || m.size() != p.size()
        || v.size() != p.size()
        || g.size() != p.size()
    {
        return false;
    }
    if ![&*p, &*m, &*v].into_iter().all(Tensor::is_contiguous) {
        return false;
    }
    let n = p.numel();
    if n == 0 {
        return true;
    }
    let g = if g.is_contiguous() { g.shallow_clone() } else { g.contiguous() };
    let range = |t: &Tensor| {
        let start = t.data_ptr() as usize;
        start..start + n * std::mem::size_of::<f32>()
    };
    let ranges = [range(p), range(m), range(v), range(&g)];
    let overlap = |a: &std::ops::Range<usize>, b: &std::ops::Range<usize>| a.start < b.end && b.start < a.end;
    if (0..4).any(|i| (i + 1..4).any(|j| overlap(&ranges[i], &ranges[j]))) {
        return false;
    }
    // The scalars as libtorch's `f32` kernels use them.
    let (b1, c1) = (BETA1 as f32, (1.0 - BETA1) as f32);
    let (b2, c2) = (BETA2 as f32, (1.0 - BETA2) as f32);
    let (bias2_sqrt, eps, step_size) = (c.bias2_sqrt as f32, EPS as f32, c.step_size as f32);
    {
        // SAFETY: `m`, `v` and `g` are contiguous `f32` tensors of `n > 0`
        // elements in the CPU's memory, so each data pointer is valid and aligned
        // for `n` floats; their byte ranges do not overlap, so the mutable slices
        // alias nothing. The tensors outlive the slices, and no other code touches
        // them during the step (the optimiser owns the moments; the gradient is
        // this step's).
        let (m, v, g) = unsafe { (floats_mut(m, n), floats_mut(v, n), floats(&g, n)) };
        for ((m, v), &g) in m.iter_mut().zip(v.iter_mut()).zip(g) {
            *m = *m * b1 + g * c1;
            *v = *v * b2 + g * g * c2;
        }
    }
    // `contiguous` is a no-op here: libtorch gives a contiguous result for a
    // contiguous input.
    let mut delta = v.sqrt().contiguous();
    {
        // SAFETY: as above, for `m` and for `delta`, a fresh tensor of `n` floats
        // that overlaps nothing.
        let (m, delta) = unsafe { (floats(m, n), floats_mut(&mut delta, n)) };
        for (&m, delta) in m.iter().zip(delta.iter_mut()) {
            *delta = m / (*delta / bias2_sqrt + eps) * step_size;
        }
    }
    let _ = p.g_sub_(&delta);
    true
}

/// The `n` floats of the contiguous `f32` CPU tensor `t`, to write.
///
/// # Safety
///
/// `t` must be a contiguous `f32` tensor of `n` elements in the CPU's memory that
/// nothing else reads or writes while the slice lives, and it must outlive it.
unsafe fn floats_mut(t: &mut Tensor, n: usize) -> &mut [f32] {
    // SAFETY: the caller's promise.
    unsafe { std::slice::from_raw_parts_mut(t.data_ptr().cast::<f32>(), n) }
}

/// The `n` floats of the contiguous `f32` CPU tensor `t`, to read.
///
/// # Safety
///
/// As [`floats_mut`], except that others may read it too.
unsafe fn floats(t: &Tensor, n: usize) -> &[f32] {
    // SAFETY: the caller's promise.
    unsafe { std::slice::from_raw_parts(t.data_ptr().cast::<f32>(), n) }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(t: &Tensor) -> Vec<u32> {
        Vec::<f32>::try_from(t.flatten(0, -1)).unwrap().into_iter().map(f32::to_bits).collect()
    }

    /// Gradients of every scale a training run meets, and some it should not
    /// (down to subnormal squares), with exact zeros among them.
    fn gradient(shape: &[i64]) -> Tensor {
        let opts = (Kind::Float, Device::Cpu);
        let scale = (Tensor::rand(shape, opts) * 50.0 - 40.0).exp();
        let zero = Tensor::rand(shape, opts).lt(0.05);
        (Tensor::randn(shape, opts) * scale).masked_fill(&zero, 0.0)
    }

    #[test]
    fn fused_step_takes_bit_for_bit_the_steps_of_the_libtorch_operations() {
        tch::manual_seed(7);
        let shape = [3_i64, 257, 129];
        let p0 = Tensor::randn(shape, (Kind::Float, Device::Cpu));
        let (mut pa, mut ma, mut va) = (p0.copy(), p0.zeros_like(), p0.zeros_like());
        let (mut pb, mut mb, mut vb) = (p0.copy(), p0.zeros_like(), p0.zeros_like());
        for t in 1..=30 {
            let t = f64::from(t);
            let c = Constants { bias2_sqrt: (1.0 - BETA2.powf(t)).sqrt(), step_size: 3e-4 / (1.0 - BETA1.powf(t)) };
            // Every third gradient a transposed view, as autograd can return one.
            let g = if t as i64 % 3 == 0 { gradient(&[3, 129, 257]).transpose(1, 2) } else { gradient(&shape) };
            assert!(
                step_fused(&mut pa, &mut ma, &mut va, &g, c),
                "step {t}: contiguous CPU floats take the fused step"
            );
            step_op_by_op(&mut pb, &mut mb, &mut vb, &g, c);
            for (name, a, b) in [("θ", &pa, &pb), ("m", &ma, &mb), ("v", &va, &vb)] {
                assert!(bits(a) == bits(b), "step {t}: {name} differs from the libtorch operations' result");
            }
        }
        assert!(pa.not_equal_tensor(&p0).any().int64_value(&[]) == 1, "the steps moved the variable");
    }

    /// The variable is changed in place the way autograd can see: a graph that
    /// saved its old value refuses to run backward after the step.
    #[test]
    fn a_graph_from_before_a_step_sees_that_the_variable_changed() {
        let vs = nn::VarStore::new(Device::Cpu);
        let theta = vs.root().var_copy("theta", &Tensor::from_slice(&[1.0_f32, -2.0, 0.5]));
        let mut adam = Adam::new(&vs, 0.1);
        let stale = (&theta * &theta).sum(Kind::Float);
        adam.minimize(&(&theta * &theta).sum(Kind::Float), None);
        let err = stale.f_backward().expect_err("backward through a graph that saw the old variable");
        assert!(err.to_string().contains("inplace"), "{err}");
    }

    #[test]
    fn fused_step_declines_what_it_cannot_take() {
        let opts = (Kind::Float, Device::Cpu);
        let c = Constants { bias2_sqrt: 0.03, step_size: 1e-3 };
        let (mut p, mut m, mut v) =
            (Tensor::ones([4, 6], opts), Tensor::zeros([4, 6], opts), Tensor::zeros([4, 6], opts));
        let g = Tensor::ones([4, 6], opts);
        let mut strided = m.transpose(0, 1).contiguous().transpose(0, 1);
        assert!(!step_fused(&mut p.to_kind(Kind::Double), &mut m, &mut v, &g, c), "a double variable");
        assert!(!step_fused(&mut p, &mut strided, &mut v, &g, c), "strided moments");
        assert!(!step_fused(&mut p, &mut m, &mut v, &Tensor::ones([24], opts), c), "a gradient of another shape");
        let (mut same_as_p, same_as_v) = (p.shallow_clone(), v.shallow_clone());
        assert!(!step_fused(&mut p, &mut same_as_p, &mut v, &g, c), "moments that are the variable");
        assert!(!step_fused(&mut p, &mut m, &mut v, &same_as_v, c), "a gradient that is a moment");
        assert!(bits(&p) == bits(&Tensor::ones([4, 6], opts)), "a declined step touches nothing");
        let mut empty = Tensor::zeros([0, 3], opts);
        let (mut m0, mut v0) = (empty.zeros_like(), empty.zeros_like());
        assert!(step_fused(&mut empty, &mut m0, &mut v0, &Tensor::zeros([0, 3], opts), c), "an empty variable");
    }
}
