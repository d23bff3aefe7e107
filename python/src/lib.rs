//! `frontier._native`: the compiled half of the Python package `frontier`.
//!
//! It holds the Rust oracles, rewards and box world behind a small surface that
//! the package's Python modules (`frontier/*.py`) wrap with the user-facing
//! classes, docstrings and argument checks. Arrays cross as C-contiguous
//! `float32` numpy arrays: an input that already is one is read in place, and
//! every output is a new array that takes over the Rust buffer it was computed
//! in. Work on a batch releases the GIL and runs on the module's thread pool
//! (`batch_work`). Every error is a `ValueError` naming the argument or field,
//! never a panic.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use boxworld::{Batch, BoxWorldConfig};
use oracle::{AnyOracle, GpConfig, GpOracle, GridOracle, LevelSetGrid, Oracle, OracleConfig};
use shaping::{Shaping, ShapingConfig};

/// The thread pool the module's batches run on: as many threads as rayon's
/// global pool would have (`RAYON_NUM_THREADS`, else one per CPU), one of them
/// the Python thread that imported the module (made so at import). That thread
/// then works on its own batches itself, where a caller outside a pool hands the
/// work over and sleeps until a worker wakes it. A batch called from another
/// Python thread still runs on the pool, from outside it. A process forked from
/// the importing thread (multiprocessing's `fork`) runs its batches on that one
/// thread, where a pool of threads the child does not have would never answer.
/// `None` where the pool could not be built (then rayon's global pool runs the
/// batch).
fn pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| rayon::ThreadPoolBuilder::new().use_current_thread().build().ok()).as_ref()
}

/// Runs `work` on a batch with the GIL released, on the module's pool ([`pool`]).
fn batch_work<R: Send>(py: Python<'_>, work: impl FnOnce() -> R + Send) -> R {
    py.detach(|| match pool() {
        Some(pool) => pool.install(work),
        None => work(),
    })
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Reads a JSON document into `T`, the error naming the field (`what.field`).
fn from_json<T: serde::de::DeserializeOwned>(what: &str, json: &str) -> PyResult<T> {
    serde_json::from_str(json).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// The rows of a C-contiguous `(N, d)` array with `d` columns, borrowed in place;
/// the error names `name`.
fn layout<'a>(name: &str, array: &'a PyReadonlyArray2<'_, f32>, d: usize) -> PyResult<&'a [f32]> {
    let shape = array.shape();
    if shape[1] != d {
        return Err(PyValueError::new_err(format!(
            "{name}: expected an array of shape (N, {d}), got shape ({}, {})",
            shape[0], shape[1]
        )));
    }
    array.as_slice().map_err(|_| PyValueError::new_err(format!("{name}: expected a C-contiguous array")))
}

/// [`layout`], with only finite entries: the error names the first bad one.
fn rows<'a>(name: &str, array: &'a PyReadonlyArray2<'_, f32>, d: usize) -> PyResult<&'a [f32]> {
    let values = layout(name, array, d)?;
    // A branch-free pass first (it vectorises); the position only on failure.
    let finite = values.chunks(1024).all(|c| c.iter().fold(true, |ok, x| ok & x.is_finite()));
    if !finite && let Some(k) = values.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}[{}, {}]: expected a finite number, got {}",
            k / d.max(1),
            k % d.max(1),
            values[k]
        )));
    }
    Ok(values)
}

/// A `(N,)` array of `f32`.
type Vector<'py> = Bound<'py, PyArray1<f32>>;

/// An `(N, d)` array of `f32`.
type Matrix<'py> = Bound<'py, PyArray2<f32>>;

/// A new `(n, d)` array that owns `values`.
fn matrix(py: Python<'_>, values: Vec<f32>, n: usize, d: usize) -> PyResult<Bound<'_, PyArray2<f32>>> {
    PyArray1::from_vec(py, values).reshape([n, d])
}

/// The oracle behind a Python `frontier.oracle.Oracle`.
enum Inner {
    /// One the box world can step with.
    Analytic(AnyOracle),
    /// A Gaussian process fitted on a dataset (sample it on a grid for the box world).
    Gp(GpOracle),
}

/// An uncertainty oracle `U`.
#[pyclass(module = "frontier._native", frozen)]
struct NativeOracle {
    inner: Inner,
}

impl NativeOracle {
    fn get(&self) -> &dyn Oracle {
        match &self.inner {
            Inner::Analytic(o) => o,
            Inner::Gp(o) => o,
        }
    }
}

#[pymethods]
impl NativeOracle {
    /// An analytic oracle from its JSON configuration
    /// (`{"kind": "gaussian", …}` or `{"kind": "sum_of_bumps", …}`).
    #[staticmethod]
    fn from_config(config: &str) -> PyResult<Self> {
        let config: OracleConfig = from_json("oracle", config)?;
        Ok(Self { inner: Inner::Analytic(config.build().map_err(value_error)?) })
    }

    /// A Gaussian process fitted on the rows of `states`, with the hyperparameters
    /// of a JSON `GpConfig`.
    #[staticmethod]
    fn fit_gp(config: &str, states: PyReadonlyArray2<'_, f32>) -> PyResult<Self> {
        let config: GpConfig = from_json("gaussian process", config)?;
        let d = states.shape()[1];
        if !(1..=oracle::MAX_DIM).contains(&d) {
            return Err(PyValueError::new_err(format!(
                "states: expected 1 to {} columns (the state's dimension), got {d}",
                oracle::MAX_DIM
            )));
        }
        if states.shape()[0] == 0 {
            return Err(PyValueError::new_err("states: expected at least one row, got none"));
        }
        let s = rows("states", &states, d)?;
        Ok(Self { inner: Inner::Gp(GpOracle::fit(config, d, s).map_err(value_error)?) })
    }

    /// A 2-D table of `source` on `(cells[0] + 1) × (cells[1] + 1)` points of the box
    /// `[lo, hi]`, read by bicubic interpolation.
    #[staticmethod]
    fn grid(source: &NativeOracle, lo: [f32; 2], hi: [f32; 2], cells: [usize; 2]) -> PyResult<Self> {
        if source.get().dim() != 2 {
            return Err(PyValueError::new_err(format!(
                "oracle: expected a 2-D oracle to tabulate, got one of dimension {}",
                source.get().dim()
            )));
        }
        let o = source.get();
        let grid = GridOracle::sample(lo, hi, cells, |p| o.value(&p.to_array())).map_err(value_error)?;
        Ok(Self { inner: Inner::Analytic(AnyOracle::Grid(grid)) })
    }

    /// The state's dimension `d`.
    #[getter]
    fn dim(&self) -> usize {
        self.get().dim()
    }

    /// `U`'s typical magnitude (the prior's standard deviation of a Gaussian process).
    #[getter]
    fn scale(&self) -> f32 {
        self.get().scale()
    }

    /// The number of inducing points of a Gaussian process (`None` otherwise).
    #[getter]
    fn inducing(&self) -> Option<usize> {
        match &self.inner {
            Inner::Gp(gp) => Some(gp.inducing()),
            Inner::Analytic(_) => None,
        }
    }

    /// An interval that holds every value of `U`: `(low, high, high_attained)`.
    /// A level `U = u` can exist only for `low < u < high`.
    fn bounds(&self) -> (f32, f32, bool) {
        match &self.inner {
            Inner::Analytic(AnyOracle::Gaussian(b)) => (0.0, b.amplitude(), true),
            Inner::Analytic(AnyOracle::SumOfBumps(s)) => (0.0, s.bumps().iter().map(|b| b.amplitude()).sum(), false),
            Inner::Analytic(AnyOracle::Grid(g)) => (-g.scale(), g.scale(), false),
            Inner::Gp(gp) => (0.0, gp.config().prior_std, false),
        }
    }

    /// `U` at each row of `states` (`(N, d)`).
    fn value<'py>(&self, py: Python<'py>, states: PyReadonlyArray2<'py, f32>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let o = self.get();
        let s = rows("states", &states, o.dim())?;
        let mut u = vec![0.0_f32; states.shape()[0]];
        batch_work(py, || o.value_batch(s, &mut u)).map_err(value_error)?;
        Ok(PyArray1::from_vec(py, u))
    }

    /// `U` and `∇U` at each row of `states`: arrays `(N,)` and `(N, d)`.
    fn value_grad<'py>(
        &self,
        py: Python<'py>,
        states: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Vector<'py>, Matrix<'py>)> {
        let o = self.get();
        let d = o.dim();
        let s = rows("states", &states, d)?;
        let n = states.shape()[0];
        let (mut u, mut g) = (vec![0.0_f32; n], vec![0.0_f32; n * d]);
        batch_work(py, || o.value_grad_batch(s, &mut u, &mut g)).map_err(value_error)?;
        Ok((PyArray1::from_vec(py, u), matrix(py, g, n, d)?))
    }

    /// The level set `U = level` of a 2-D oracle over the box `[lo, hi]`, by marching
    /// squares on `resolution` cells per axis: one `(K, 2)` array per connected
    /// piece, and whether it is a closed loop.
    fn level_set<'py>(
        &self,
        py: Python<'py>,
        level: f32,
        lo: [f32; 2],
        hi: [f32; 2],
        resolution: usize,
    ) -> PyResult<Vec<(Bound<'py, PyArray2<f32>>, bool)>> {
        let grid = LevelSetGrid { lo, hi, resolution };
        let pieces = oracle::extract_level_set(self.get(), level, &grid).map_err(value_error)?;
        pieces
            .into_iter()
            .map(|p| {
                let k = p.points.len();
                Ok((matrix(py, p.points.iter().flat_map(|q| q.to_array()).collect(), k, 2)?, p.closed))
            })
            .collect()
    }
}

/// A reward `r'(s, s')` of the shaping crate.
#[pyclass(module = "frontier._native", frozen)]
struct NativeShaping {
    shaping: Shaping,
    config: ShapingConfig,
    dim: usize,
}

#[pymethods]
impl NativeShaping {
    /// The reward of a JSON `ShapingConfig` for states of dimension `dim`.
    #[new]
    fn new(config: &str, dim: usize) -> PyResult<Self> {
        let config: ShapingConfig = from_json("shaping", config)?;
        let shaping = config.build(dim).map_err(value_error)?;
        Ok(Self { shaping, config, dim })
    }

    /// The state's dimension.
    #[getter]
    fn dim(&self) -> usize {
        self.dim
    }

    /// Its configuration, as JSON.
    fn config(&self) -> PyResult<String> {
        serde_json::to_string(&self.config).map_err(value_error)
    }

    /// `r'` of each transition `states[k] → next_states[k]` under `oracle`.
    fn reward<'py>(
        &self,
        py: Python<'py>,
        oracle: &NativeOracle,
        states: PyReadonlyArray2<'py, f32>,
        next_states: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let (o, s, sn) = self.transitions(oracle, &states, &next_states)?;
        let mut r = vec![0.0_f32; states.shape()[0]];
        batch_work(py, || self.shaping.fill(o, s, sn, &mut r)).map_err(value_error)?;
        Ok(PyArray1::from_vec(py, r))
    }

    /// The two terms of each transition's reward (the vector field: alignment and
    /// rotation; the state-intrinsic baseline: `U(s')` and the unsafe penalty).
    fn terms<'py>(
        &self,
        py: Python<'py>,
        oracle: &NativeOracle,
        states: PyReadonlyArray2<'py, f32>,
        next_states: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Vector<'py>, Vector<'py>)> {
        let (o, s, sn) = self.transitions(oracle, &states, &next_states)?;
        let n = states.shape()[0];
        let (mut a, mut b) = (vec![0.0_f32; n], vec![0.0_f32; n]);
        batch_work(py, || self.shaping.fill_terms(o, s, sn, &mut a, &mut b)).map_err(value_error)?;
        Ok((PyArray1::from_vec(py, a), PyArray1::from_vec(py, b)))
    }
}

impl NativeShaping {
    /// The oracle and the two batches of states, checked against each other.
    fn transitions<'a>(
        &self,
        oracle: &'a NativeOracle,
        states: &'a PyReadonlyArray2<'_, f32>,
        next_states: &'a PyReadonlyArray2<'_, f32>,
    ) -> PyResult<(&'a dyn Oracle, &'a [f32], &'a [f32])> {
        let o = oracle.get();
        if o.dim() != self.dim {
            return Err(PyValueError::new_err(format!(
                "oracle: expected an oracle of dimension {} (the reward's), got {}",
                self.dim,
                o.dim()
            )));
        }
        let s = rows("states", states, self.dim)?;
        let sn = rows("next_states", next_states, self.dim)?;
        if states.shape()[0] != next_states.shape()[0] {
            return Err(PyValueError::new_err(format!(
                "next_states: expected {} rows (as many as states), got {}",
                states.shape()[0],
                next_states.shape()[0]
            )));
        }
        Ok((o, s, sn))
    }
}

/// `n` box-world environments stepped together (the Rust `boxworld::Batch`).
#[pyclass(module = "frontier._native")]
struct NativeBoxWorld {
    batch: Batch,
}

/// Where a step's outputs go: the data of six new arrays (observations, the
/// three rewards, `terminated`, `truncated`), not yet written.
struct StepOutputs {
    obs: Out<f32>,
    rewards: Out<f32>,
    base: Out<f32>,
    shaped: Out<f32>,
    terminated: Out<bool>,
    truncated: Out<bool>,
}

/// The data pointer of a new array that only this step writes (the threads of
/// the pool each write their own chunk of it).
#[derive(Clone, Copy)]
struct Out<T>(*mut T);

impl<T> Out<T> {
    /// The pointer to element `k` (a method, so that a closure takes the whole
    /// `Out`, which may cross threads, and not its bare pointer).
    ///
    /// # Safety
    ///
    /// `k` is within the array.
    unsafe fn at(self, k: usize) -> *mut T {
        // SAFETY: the caller's contract.
        unsafe { self.0.add(k) }
    }
}

// SAFETY: each pointer is to an array the GIL-holding caller made and nothing
// else has seen yet; [`copy`] writes disjoint chunks of it from the pool's threads.
unsafe impl<T> Send for Out<T> {}
// SAFETY: as for `Send`.
unsafe impl<T> Sync for Out<T> {}

impl StepOutputs {
    /// Copies the batch's outputs of its last step, in parallel chunks.
    ///
    /// # Safety
    ///
    /// Each pointer is to the data of a C-contiguous array of as many elements as
    /// the batch's output it receives, that nothing reads or writes meanwhile.
    unsafe fn fill_from(self, batch: &Batch) {
        // SAFETY: the caller's contract.
        unsafe {
            copy(self.obs, batch.obs());
            copy(self.rewards, batch.rewards());
            copy(self.base, batch.base_rewards());
            copy(self.shaped, batch.shaping_rewards());
            copy(self.terminated, batch.terminated());
            copy(self.truncated, batch.truncated());
        }
    }
}

/// Copies `src` to `dst`, split over the thread pool in chunks of 16 384. It
/// writes through the pointer only, so `dst` may be uninitialised memory.
///
/// # Safety
///
/// `dst` points to `src.len()` elements that nothing else reads or writes
/// meanwhile.
unsafe fn copy<T: Copy + Send + Sync>(dst: Out<T>, src: &[T]) {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 14;
    src.par_chunks(CHUNK).enumerate().for_each(|(i, s)| {
        // SAFETY: chunk `i` of `dst` is in bounds (the caller's contract) and no
        // other chunk overlaps it.
        unsafe { std::ptr::copy_nonoverlapping(s.as_ptr(), dst.at(i * CHUNK), s.len()) }
    });
}

/// The arrays one step leaves: observations, rewards (total, base, shaping),
/// `terminated`, `truncated`.
type StepArrays<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

/// Finished episodes' statistics: which environment finished one, and its base
/// return, shaping return, length, unsafe and in-band transitions, and whether it
/// ended at the goal.
type EpisodeArrays<'py> = (
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray1<bool>>,
);

#[pymethods]
impl NativeBoxWorld {
    /// `n` environments of the JSON `BoxWorldConfig` `config`, with random streams
    /// from `seed`, reset.
    #[new]
    fn new(config: &str, oracle: &NativeOracle, shaping: &NativeShaping, n: usize, seed: u64) -> PyResult<Self> {
        let config: BoxWorldConfig = from_json("config", config)?;
        let Inner::Analytic(o) = &oracle.inner else {
            return Err(PyValueError::new_err(
                "oracle: expected a Gaussian bump, a sum of bumps or a grid; tabulate a Gaussian process with \
                 `frontier.oracle.Grid` first",
            ));
        };
        let batch = Batch::new(config, o.clone(), shaping.shaping.clone(), n, seed).map_err(value_error)?;
        Ok(Self { batch })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }

    /// The state's dimension.
    #[getter]
    fn dim(&self) -> usize {
        self.batch.dim()
    }

    /// Length of one observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.batch.obs_dim()
    }

    /// The action bound `a_max`: actions are clipped to `[−a_max, a_max]^d`.
    #[getter]
    fn action_limit(&self) -> f32 {
        self.batch.config().action_limit
    }

    /// The configuration, as JSON.
    fn config(&self) -> PyResult<String> {
        serde_json::to_string(self.batch.config()).map_err(value_error)
    }

    /// The current observations.
    fn obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        matrix(py, self.batch.obs().to_vec(), self.batch.len(), self.batch.obs_dim())
    }

    /// Starts a new episode everywhere (continuing each random stream); the
    /// observations.
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let obs = self.batch.reset().to_vec();
        matrix(py, obs, self.batch.len(), self.batch.obs_dim())
    }

    /// Starts a new episode everywhere at `positions` (`(n, d)`, in the box).
    fn reset_to<'py>(
        &mut self,
        py: Python<'py>,
        positions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let p = rows("positions", &positions, self.batch.dim())?;
        let obs = self.batch.reset_to(p).map_err(value_error)?.to_vec();
        matrix(py, obs, self.batch.len(), self.batch.obs_dim())
    }

    /// One step of every environment under `actions` (`(n, d)`), with the same-step
    /// autoreset: an environment whose episode ended starts its next one at once,
    /// its observation is the new episode's first, and its last one is in
    /// [`NativeBoxWorld::final_obs`].
    fn step<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray2<'py, f32>) -> PyResult<StepArrays<'py>> {
        let (n, d, od) = (self.batch.len(), self.batch.dim(), self.batch.obs_dim());
        if actions.shape()[0] != n {
            return Err(PyValueError::new_err(format!(
                "actions: expected an array of shape ({n}, {d}), got shape ({}, {})",
                actions.shape()[0],
                actions.shape()[1]
            )));
        }
        // The step checks that every action is finite (in parallel) before it moves.
        let a = layout("actions", &actions, d)?;
        // The arrays handed back are made here, left unwritten, and filled in the
        // thread pool right after the step (in the same entry into the pool): the
        // copy out of the batch is then spread over its threads too.
        // SAFETY: every element of the six arrays is written below (through
        // their data pointers, never read) before they are returned; on an error
        // they are dropped unread.
        let (obs, rewards, base, shaped, terminated, truncated) = unsafe {
            (
                PyArray2::<f32>::new(py, [n, od], false),
                PyArray1::<f32>::new(py, [n], false),
                PyArray1::<f32>::new(py, [n], false),
                PyArray1::<f32>::new(py, [n], false),
                PyArray1::<bool>::new(py, [n], false),
                PyArray1::<bool>::new(py, [n], false),
            )
        };
        let outputs = StepOutputs {
            obs: Out(obs.data()),
            rewards: Out(rewards.data()),
            base: Out(base.data()),
            shaped: Out(shaped.data()),
            terminated: Out(terminated.data()),
            truncated: Out(truncated.data()),
        };
        let batch = &mut self.batch;
        batch_work(py, || {
            batch.step(a)?;
            // SAFETY: the six arrays were made above, C-contiguous, of the
            // batch's sizes (`n · obs_dim` and `n`), and no one else has them.
            unsafe { outputs.fill_from(batch) };
            Ok(())
        })
        .map_err(|e| match e {
            boxworld::BoxWorldError::InvalidAction { env, component, value } => {
                PyValueError::new_err(format!("actions[{env}, {component}]: expected a finite number, got {value}"))
            }
            other => value_error(other),
        })?;
        Ok((obs, rewards, base, shaped, terminated, truncated))
    }

    /// The last step's final observations: where an episode ended, its last
    /// observation (elsewhere what the buffer held before).
    fn final_obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        matrix(py, self.batch.final_obs().to_vec(), self.batch.len(), self.batch.obs_dim())
    }

    /// The episodes the last step finished.
    fn episodes<'py>(&self, py: Python<'py>) -> EpisodeArrays<'py> {
        let eps = self.batch.episodes();
        let get = |f: &dyn Fn(&boxworld::EpisodeStats) -> f32| eps.iter().map(|e| e.as_ref().map_or(0.0, f)).collect();
        let count = |f: &dyn Fn(&boxworld::EpisodeStats) -> u32| eps.iter().map(|e| e.as_ref().map_or(0, f)).collect();
        (
            PyArray1::from_vec(py, eps.iter().map(Option::is_some).collect()),
            PyArray1::from_vec(py, get(&|e| e.base_return)),
            PyArray1::from_vec(py, get(&|e| e.shaping_return)),
            PyArray1::from_vec(py, count(&|e| e.length)),
            PyArray1::from_vec(py, count(&|e| e.unsafe_transitions)),
            PyArray1::from_vec(py, count(&|e| e.band_transitions)),
            PyArray1::from_vec(py, eps.iter().map(|e| e.is_some_and(|e| e.terminated)).collect()),
        )
    }

    /// Every environment's position (`(n, d)`).
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        matrix(py, self.batch.positions().to_vec(), self.batch.len(), self.batch.dim())
    }
}

/// The compiled half of `frontier`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The importing thread joins the pool now, not whichever thread runs a
    // batch first (which may be short-lived).
    pool();
    m.add_class::<NativeOracle>()?;
    m.add_class::<NativeShaping>()?;
    m.add_class::<NativeBoxWorld>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
