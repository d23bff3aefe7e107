#![doc = include_str!("../README.md")]

mod baseline;
mod config;
mod error;
mod skew;
mod vector_field;

pub use baseline::{Pessimistic, StateIntrinsic};
pub use config::{PlaneConfig, ShapingConfig, WConfig};
pub use error::ShapingError;
pub use skew::{SkewMatrix, check_plane, plane_bilinear};
pub use vector_field::{Alignment, PlanarField, Terms, VectorField, alpha, beta, psi};

use glam::Vec2;
use oracle::{BATCH_CHUNK, Oracle, batch_len, check_len};
use rayon::prelude::*;

/// A built shaping reward.
#[derive(Debug, Clone, PartialEq)]
pub enum Shaping {
    /// The vector-field reward.
    VectorField(VectorField),
    /// The state-intrinsic baseline.
    StateIntrinsic(StateIntrinsic),
    /// The pessimistic penalty `−λ·U(s')`.
    Pessimistic(Pessimistic),
    /// No shaping.
    None,
}

/// A loop over 2-D transitions, run with one reward kind's per-transition kernel
/// by [`Shaping::run_2d`].
pub trait TransitionLoop {
    /// What the loop returns.
    type Output;
    /// Runs the loop, computing each transition's reward as
    /// `reward(U(s), ∇U(s), U(s'), Δs)`.
    fn run<K: Fn(f32, Vec2, f32, Vec2) -> f32>(self, reward: K) -> Self::Output;
}

/// States of dimension at most this use a stack buffer for `∇U` in [`Shaping::reward`].
const STACK_DIM: usize = 16;

impl Shaping {
    /// Whether the reward needs `U(s')`.
    pub fn needs_next_value(&self) -> bool {
        match self {
            Self::VectorField(v) => v.needs_next_value(),
            Self::StateIntrinsic(_) | Self::Pessimistic(_) => true,
            Self::None => false,
        }
    }

    /// Whether the reward needs `U(s)` and `∇U(s)`.
    pub fn needs_gradient(&self) -> bool {
        matches!(self, Self::VectorField(_))
    }

    /// The dimension of `W`, if the reward has one.
    fn w_dim(&self) -> Option<usize> {
        match self {
            Self::VectorField(v) => Some(v.w.dim()),
            _ => None,
        }
    }

    /// The one dispatch on the reward kind for batches of 2-D transitions: runs
    /// `body` with this reward's per-transition kernel, chosen once, so that the
    /// body's loop is compiled once per kind with no branch inside it. This
    /// crate's batched reward and the box world's step both go through it; a new
    /// reward kind is one arm here, which the compiler asks for. The kernel
    /// needs `U(s')` only where [`Shaping::needs_next_value`] says so, and `U(s)`,
    /// `∇U(s)` only where [`Shaping::needs_gradient`] does.
    #[inline(always)]
    pub fn run_2d<L: TransitionLoop>(&self, body: L) -> L::Output {
        match self {
            Self::VectorField(v) => {
                let plane = v.planar();
                // One kernel per alignment kind, so that its match is not in the loop.
                match v.alignment {
                    Alignment::Gradient => {
                        body.run(|u, g, _, d| plane.terms(Alignment::Gradient, u, g, 0.0, d).total())
                    }
                    Alignment::PotentialDifference => {
                        body.run(|u, g, un, d| plane.terms(Alignment::PotentialDifference, u, g, un, d).total())
                    }
                }
            }
            Self::StateIntrinsic(b) => body.run(|_, _, un, _| b.reward(un)),
            Self::Pessimistic(p) => body.run(|_, _, un, _| p.reward(un)),
            Self::None => body.run(|_, _, _, _| 0.0),
        }
    }

    /// The reward of one 2-D transition `s → s'`.
    #[inline]
    pub fn reward_2d<O: Oracle + ?Sized>(&self, oracle: &O, s: Vec2, s_next: Vec2) -> f32 {
        match self {
            Self::VectorField(v) => {
                let (u, grad) = oracle.value_grad_2d(s);
                let u_next = if v.needs_next_value() { oracle.value_grad_2d(s_next).0 } else { 0.0 };
                v.terms_2d(u, grad, u_next, s_next - s).total()
            }
            Self::StateIntrinsic(b) => b.reward(oracle.value(&s_next.to_array())),
            Self::Pessimistic(p) => p.reward(oracle.value(&s_next.to_array())),
            Self::None => 0.0,
        }
    }

    /// The reward of one transition in any dimension.
    pub fn reward<O: Oracle + ?Sized>(&self, oracle: &O, s: &[f32], s_next: &[f32]) -> f32 {
        let d = s.len();
        debug_assert_eq!(s_next.len(), d);
        let mut stack = [0.0_f32; 2 * STACK_DIM];
        let mut heap = Vec::new();
        let scratch = if d <= STACK_DIM {
            &mut stack[..2 * d]
        } else {
            heap.resize(2 * d, 0.0);
            &mut heap[..]
        };
        self.reward_with(oracle, s, s_next, scratch).total()
    }

    /// One transition with a caller's scratch buffer of length `2d`; returns the two
    /// terms (for the baseline: `U(s')` and the unsafe penalty).
    fn reward_with<O: Oracle + ?Sized>(&self, oracle: &O, s: &[f32], s_next: &[f32], scratch: &mut [f32]) -> Terms {
        match self {
            Self::VectorField(v) => {
                let d = s.len();
                let (grad, delta) = scratch.split_at_mut(d);
                let u = oracle.value_grad(s, grad);
                let u_next = if v.needs_next_value() { oracle.value(s_next) } else { 0.0 };
                for ((x, a), b) in delta.iter_mut().zip(s).zip(s_next) {
                    *x = b - a;
                }
                v.terms(u, grad, u_next, delta)
            }
            Self::StateIntrinsic(b) => {
                let u_next = oracle.value(s_next);
                Terms { alignment: u_next, rotation: b.reward(u_next) - u_next }
            }
            Self::Pessimistic(p) => Terms { alignment: p.reward(oracle.value(s_next)), rotation: 0.0 },
            Self::None => Terms::default(),
        }
    }

    /// Fills `rewards[k]` with the reward of transition `k` of a batch: `states` and
    /// `next_states` are flat `N × d` slices. Runs in parallel on rayon.
    pub fn fill<O: Oracle + ?Sized>(
        &self,
        oracle: &O,
        states: &[f32],
        next_states: &[f32],
        rewards: &mut [f32],
    ) -> Result<(), ShapingError> {
        let d = self.check_batch(oracle, states, next_states)?;
        check_len("rewards", rewards.len(), states.len() / d)?;
        states
            .par_chunks(BATCH_CHUNK * d)
            .zip(next_states.par_chunks(BATCH_CHUNK * d))
            .zip(rewards.par_chunks_mut(BATCH_CHUNK))
            .for_each(|((s, sn), r)| {
                if d == 2 {
                    self.chunk_2d(oracle, s, sn, r, None);
                } else {
                    self.chunk(oracle, d, s, sn, r, None);
                }
            });
        Ok(())
    }

    /// Like [`Shaping::fill`], with the two terms split for diagnostics: for the
    /// vector field `first` is the alignment and `second` the rotation term; for the
    /// baseline `U(s')` and the unsafe penalty; both zero without shaping.
    pub fn fill_terms<O: Oracle + ?Sized>(
        &self,
        oracle: &O,
        states: &[f32],
        next_states: &[f32],
        first: &mut [f32],
        second: &mut [f32],
    ) -> Result<(), ShapingError> {
        let d = self.check_batch(oracle, states, next_states)?;
        let n = states.len() / d;
        check_len("first", first.len(), n)?;
        check_len("second", second.len(), n)?;
        states
            .par_chunks(BATCH_CHUNK * d)
            .zip(next_states.par_chunks(BATCH_CHUNK * d))
            .zip(first.par_chunks_mut(BATCH_CHUNK).zip(second.par_chunks_mut(BATCH_CHUNK)))
            .for_each(|((s, sn), (f, g))| {
                if d == 2 {
                    self.chunk_2d(oracle, s, sn, f, Some(g));
                } else {
                    self.chunk(oracle, d, s, sn, f, Some(g));
                }
            });
        Ok(())
    }

    /// One chunk of at most [`BATCH_CHUNK`] 2-D transitions. The oracle fills `U` and
    /// `∇U` as separate arrays (structure of arrays), the steps `Δs` are split into
    /// `Δx`, `Δy`, then one branch-free loop per reward kind turns them into rewards;
    /// every loop vectorises. Writes the total into `first`, or the two terms into
    /// `first` and `second`. Same arithmetic as [`Shaping::reward_2d`].
    // Indexed loops over slices cut to the same length `n`: the form LLVM vectorises.
    #[allow(clippy::needless_range_loop)]
    fn chunk_2d<O: Oracle + ?Sized>(
        &self,
        oracle: &O,
        s: &[f32],
        sn: &[f32],
        first: &mut [f32],
        second: Option<&mut [f32]>,
    ) {
        let n = first.len();
        SCRATCH.with_borrow_mut(|scratch| {
            let [u, u_next, gx, gy, dx, dy] = scratch.split(n);
            if self.needs_gradient() {
                oracle.value_grad_2d_chunk(s, u, gx, gy);
                for ((dx, dy), (a, b)) in
                    dx.iter_mut().zip(dy.iter_mut()).zip(s.chunks_exact(2).zip(sn.chunks_exact(2)))
                {
                    (*dx, *dy) = (b[0] - a[0], b[1] - a[1]);
                }
            }
            if self.needs_next_value() {
                oracle.value_2d_chunk(sn, u_next);
            }
            let (u, u_next, gx, gy, dx, dy) = (&u[..n], &u_next[..n], &gx[..n], &gy[..n], &dx[..n], &dy[..n]);
            let at = |k: usize| (u[k], Vec2::new(gx[k], gy[k]), u_next[k], Vec2::new(dx[k], dy[k]));
            let Some(second) = second else {
                self.run_2d(Totals { u, gx, gy, u_next, dx, dy, out: first });
                return;
            };
            match self {
                Self::VectorField(v) => {
                    let plane = v.planar();
                    let second = &mut second[..n];
                    for k in 0..n {
                        let (u, g, un, d) = at(k);
                        let t = plane.terms(v.alignment, u, g, un, d);
                        (first[k], second[k]) = (t.alignment, t.rotation);
                    }
                }
                Self::StateIntrinsic(b) => {
                    for ((x, y), &un) in first.iter_mut().zip(second.iter_mut()).zip(u_next) {
                        (*x, *y) = (un, b.reward(un) - un);
                    }
                }
                Self::Pessimistic(p) => {
                    for (out, &un) in first.iter_mut().zip(u_next) {
                        *out = p.reward(un);
                    }
                    second.fill(0.0);
                }
                Self::None => {
                    first.fill(0.0);
                    second.fill(0.0);
                }
            }
        });
    }

    /// One chunk of `d`-dimensional transitions, with one scratch buffer per chunk.
    fn chunk<O: Oracle + ?Sized>(
        &self,
        oracle: &O,
        d: usize,
        s: &[f32],
        sn: &[f32],
        first: &mut [f32],
        mut second: Option<&mut [f32]>,
    ) {
        let mut scratch = vec![0.0_f32; 2 * d];
        for (k, (a, b)) in s.chunks_exact(d).zip(sn.chunks_exact(d)).enumerate() {
            let t = self.reward_with(oracle, a, b, &mut scratch);
            match second.as_deref_mut() {
                Some(second) => (first[k], second[k]) = (t.alignment, t.rotation),
                None => first[k] = t.total(),
            }
        }
    }

    /// Checks the batch against the oracle and `W`; returns `d`.
    fn check_batch<O: Oracle + ?Sized>(
        &self,
        oracle: &O,
        states: &[f32],
        next_states: &[f32],
    ) -> Result<usize, ShapingError> {
        let d = oracle.dim();
        if let Some(w) = self.w_dim().filter(|&w| w != d) {
            return Err(ShapingError::Dimension { w, oracle: d });
        }
        let n = batch_len(states, d)?;
        check_len("next_states", next_states.len(), n * d)?;
        Ok(d)
    }
}

/// The total reward of a chunk of 2-D transitions, from its arrays.
struct Totals<'a> {
    u: &'a [f32],
    gx: &'a [f32],
    gy: &'a [f32],
    u_next: &'a [f32],
    dx: &'a [f32],
    dy: &'a [f32],
    out: &'a mut [f32],
}

impl TransitionLoop for Totals<'_> {
    type Output = ();

    // Indexed over slices cut to the same length: the form LLVM vectorises.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn run<K: Fn(f32, Vec2, f32, Vec2) -> f32>(self, reward: K) {
        let n = self.out.len();
        let (u, gx, gy, u_next, dx, dy) =
            (&self.u[..n], &self.gx[..n], &self.gy[..n], &self.u_next[..n], &self.dx[..n], &self.dy[..n]);
        for k in 0..n {
            self.out[k] = reward(u[k], Vec2::new(gx[k], gy[k]), u_next[k], Vec2::new(dx[k], dy[k]));
        }
    }
}

/// Per-thread scratch of the 2-D batched kernel: six arrays of [`BATCH_CHUNK`]
/// floats, allocated once per thread (zeroing them per chunk cost more than a fifth
/// of the whole reward).
struct Scratch(Vec<f32>);

impl Scratch {
    /// Six disjoint arrays of length `n ≤ BATCH_CHUNK`.
    fn split(&mut self, n: usize) -> [&mut [f32]; 6] {
        debug_assert!(n <= BATCH_CHUNK);
        let mut rest = &mut self.0[..];
        std::array::from_fn(|_| {
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(BATCH_CHUNK);
            rest = tail;
            &mut head[..n]
        })
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch(vec![0.0; 6 * BATCH_CHUNK]));
}

#[cfg(test)]
mod tests;
