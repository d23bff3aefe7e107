//! The training driver: a vectorised box-world batch feeding a SAC learner, with
//! random warm-up, several gradient updates per batch step and periodic
//! frozen-policy evaluation (`docs/design.md`, "The metrics"). [`train_batch`]
//! trains several seeds of one configuration as one: one box-world batch holds
//! every seed's environments and one learner every seed's agent, and each seed
//! computes exactly what it computes alone ([`train`]).

use boxworld::{Batch, BatchState, Dynamics};
use glam::Vec2;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::{ReplayBuffer, Sac, Team, UpdateStats, stream_seed};
use serde::{Deserialize, Serialize};

use crate::metrics::Summary;

/// A point of the training curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Gradient updates so far.
    pub updates: u64,
    /// Environment transitions so far.
    pub env_steps: usize,
    /// The frozen policy's metrics on the simulator.
    pub summary: Summary,
}

pub mod bonus;
pub mod checkpoint;
pub mod constraint;
mod evaluate;
mod experiment;
pub mod memory;

pub use evaluate::{EvalPolicy, Evaluation, Stepped, evaluate_all};
pub use experiment::{Experiment, World};

pub use crate::config::{LrSchedule, RecordConfig, RunConfig, TrainConfig};
pub use crate::error::RunError;

/// The result of a training run.
pub struct Trained {
    /// The learner at the end (or when the run was stopped).
    pub sac: Sac,
    /// Evaluations during training.
    pub curve: Vec<EvalPoint>,
    /// Environment transitions taken.
    pub env_steps: usize,
    /// Whether [`Observer::stop`] ended the run early.
    pub stopped: bool,
    /// The periodic evaluation (deterministic, simulator) taken at the last
    /// update, if one fell there: the final evaluation on the simulator is the
    /// same, so it need not be run again.
    pub last_eval: Option<Evaluation>,
}

/// What a caller sees of a training run while it happens. Every method has a
/// default that does nothing.
pub trait Observer {
    /// After every batch step: transitions and updates so far.
    fn step(&mut self, _env_steps: usize, _updates: u64) {}
    /// Every `record.log_every_updates` updates: the mean statistics since the last call.
    fn stats(&mut self, _updates: u64, _stats: &UpdateStats) -> Result<(), RunError> {
        Ok(())
    }
    /// After every periodic evaluation (a good moment for a checkpoint), with
    /// each evaluation episode's visited states.
    fn eval(&mut self, _point: &EvalPoint, _states: &[Vec<Vec2>]) -> Result<(), RunError> {
        Ok(())
    }
    /// Whenever the run reaches a checkpoint (every `train.checkpoint_every_updates`
    /// updates, when stopped, and at the end): everything needed to continue it.
    fn checkpoint(&mut self, _snapshot: &Snapshot<'_>) -> Result<(), RunError> {
        Ok(())
    }
    /// Checked after every batch step: `true` ends the run early (for `Ctrl-C`).
    fn stop(&self) -> bool {
        false
    }
}

/// The driver's own state between two batch steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopState {
    /// The next batch step.
    pub step: usize,
    /// Environment transitions so far.
    pub env_steps: usize,
    /// The update count of the next periodic evaluation.
    pub next_eval: u64,
    /// The update count of the next periodic checkpoint.
    pub next_checkpoint: u64,
    /// The training statistics since they were last reported.
    pub stats: StatsMean,
    /// The training curve so far.
    pub curve: Vec<EvalPoint>,
    /// The stream of the warm-up's random actions.
    pub warmup: Xoshiro256PlusPlus,
    /// The exploration bonus's memory (`bonus` of the config; empty, and left
    /// out of a checkpoint, for none).
    #[serde(default, skip_serializing_if = "bonus::BonusState::is_empty")]
    pub bonus: bonus::BonusState,
    /// The constraint's multiplier (`constraint` of the config; left out of a
    /// checkpoint for none).
    #[serde(default, skip_serializing_if = "constraint::ConstraintState::is_empty")]
    pub constraint: constraint::ConstraintState,
}

/// A run at a checkpoint, borrowed: the learner (networks, optimisers,
/// temperature, counters), the replay buffer with its sampling stream, the
/// environments with theirs, and the driver's state.
pub struct Snapshot<'a> {
    /// The learner; the run's agent is [`Snapshot::agent`] of it.
    pub sac: &'a Sac,
    /// Which of the learner's agents is this run's.
    pub agent: usize,
    /// The replay buffer.
    pub replay: &'a ReplayBuffer,
    /// The training environments.
    pub envs: BatchState,
    /// The driver.
    pub state: &'a LoopState,
}

/// A run at a checkpoint, owned: what [`train`] continues from.
pub struct Resume {
    /// The learner.
    pub sac: Sac,
    /// The replay buffer.
    pub replay: ReplayBuffer,
    /// The training environments.
    pub envs: BatchState,
    /// The driver.
    pub state: LoopState,
    /// The wall time of the work the checkpoint keeps, over every process that
    /// worked on the run (zero for a checkpoint that does not record it).
    pub wall_time: std::time::Duration,
}

/// An [`Observer`] that only sees the evaluations.
impl<F: FnMut(&EvalPoint)> Observer for F {
    fn eval(&mut self, point: &EvalPoint, _states: &[Vec<Vec2>]) -> Result<(), RunError> {
        self(point);
        Ok(())
    }
}

/// Running sums of [`UpdateStats`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StatsMean {
    sum: [f64; 6],
    n: u32,
}

impl StatsMean {
    fn add(&mut self, s: &UpdateStats) {
        for (acc, x) in
            self.sum.iter_mut().zip([s.critic_loss, s.actor_loss, s.alpha_loss, s.alpha, s.entropy, s.q_mean])
        {
            *acc += x;
        }
        self.n += 1;
    }

    fn take(&mut self) -> UpdateStats {
        let n = f64::from(self.n.max(1));
        let [critic_loss, actor_loss, alpha_loss, alpha, entropy, q_mean] = self.sum.map(|x| x / n);
        *self = Self::default();
        UpdateStats { critic_loss, actor_loss, alpha_loss, alpha, entropy, q_mean }
    }
}

/// Fails when an update's statistics are not finite numbers: a diverging learner
/// stops with its cause instead of training on for hours.
fn check_finite(updates: u64, s: &UpdateStats) -> Result<(), RunError> {
    for (quantity, value) in [
        ("critic loss", s.critic_loss),
        ("actor loss", s.actor_loss),
        ("temperature loss", s.alpha_loss),
        ("temperature α", s.alpha),
        ("mean Q", s.q_mean),
    ] {
        if !value.is_finite() {
            return Err(RunError::Diverged { updates, quantity, value });
        }
    }
    Ok(())
}

/// The gradient updates of a whole run: every batch step from the first one that
/// starts at or after the warm-up does `updates_per_step`.
pub fn total_updates(t: &TrainConfig) -> u64 {
    (t.env_steps.div_ceil(t.n_envs).saturating_sub(t.warmup_steps.div_ceil(t.n_envs)) * t.updates_per_step) as u64
}

/// Trains the run of `experiment`, reporting to `observer` as it goes, from the
/// start or from a checkpoint (`resume`, of this same configuration).
///
/// Every random stream is named and derived from `train.seed` and
/// `learner.seed` with [`stream_seed`]: `envs` (the training environments),
/// `replay` (minibatch sampling), `warmup` (the random actions before learning),
/// `bonus` (the exploration bonus's random networks, for RND), `eval` (the
/// evaluation environments), and the learner's own (see [`Sac::new`]).
/// A run continued from a checkpoint therefore takes exactly the steps, and
/// writes exactly the numbers, of the uninterrupted run.
pub fn train(
    experiment: &Experiment,
    device: tch::Device,
    observer: &mut impl Observer,
    resume: Option<Resume>,
) -> Result<Trained, RunError> {
    let member = Member { experiment, observer, resume };
    Ok(train_batch(vec![member], device, 1)?.pop().expect("one member, one result"))
}

/// One run of a [`train_batch`]: its experiment, its observer and where it
/// continues from.
pub struct Member<'a> {
    /// The run.
    pub experiment: &'a Experiment,
    /// What sees it.
    pub observer: &'a mut dyn Observer,
    /// Its checkpoint, or `None` to start it.
    pub resume: Option<Resume>,
}

/// Trains several runs that differ only in their seeds as one batch: one
/// box-world batch steps every run's environments ([`Batch::with_seeds`]) and
/// one learner holds every run's agent ([`Sac::batch`]); each run keeps its own
/// replay buffer, warm-up stream, statistics, curve, observer and checkpoint.
/// Each run takes exactly the steps it takes alone in [`train`] (the learner's
/// agents compute what single learners compute, and the environments' streams
/// are the runs' own), so its files are the same either way.
///
/// The learner's agents are spread over up to `threads` threads ([`Team`]),
/// which changes no number: a run's files are the same for any `threads`.
///
/// The runs must have one configuration but for `train.seed` and
/// `learner.seed`, one world, and start together: all from the start, or all
/// from checkpoints at the same step. Anything else is an error, before any step.
pub fn train_batch(members: Vec<Member<'_>>, device: tch::Device, threads: usize) -> Result<Vec<Trained>, RunError> {
    let Some(first) = members.first() else {
        return Ok(Vec::new());
    };
    let head = first.experiment;
    let run = head.config();
    let at = |m: &Member<'_>| m.resume.as_ref().map(|r| (r.state.step, r.sac.updates()));
    for (k, m) in members.iter().enumerate() {
        let e = m.experiment;
        let mut config = e.config().clone();
        (config.train.seed, config.learner.seed) = (run.train.seed, run.learner.seed);
        if &config != run || e.oracle() != head.oracle() || e.world != head.world {
            return Err(RunError::Batch(format!(
                "run {k} differs from run 0 in more than its seeds (its config, oracle or world); such runs train apart"
            )));
        }
        if at(m) != at(first) {
            return Err(RunError::Batch(format!(
                "run {k} continues from {:?} and run 0 from {:?} (batch step, updates); the runs of a batch start together",
                at(m),
                at(first)
            )));
        }
    }
    let t = &run.train;
    let learner = &run.learner;
    let n = t.n_envs;
    let experiments: Vec<&Experiment> = members.iter().map(|m| m.experiment).collect();
    let seed_of = |e: &Experiment| (e.config().train.seed, e.config().learner.seed);
    let env_seeds: Vec<u64> = experiments.iter().map(|e| stream_seed(seed_of(e).0, "envs", 0)).collect();
    let mut batch = Batch::with_seeds(run.env.clone(), head.oracle().clone(), head.shaping().clone(), n, &env_seeds)?;
    batch.set_drift(head.drift(Dynamics::Simulator))?;
    let od = batch.obs_dim();
    // The action has one component per axis of the world.
    let ad = batch.dim();
    let mut observers: Vec<&mut dyn Observer> = Vec::with_capacity(members.len());
    let (mut sacs, mut replays, mut states, mut envs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for m in members {
        observers.push(m.observer);
        let (train_seed, learner_seed) = seed_of(m.experiment);
        match m.resume {
            Some(r) => {
                sacs.push(r.sac);
                replays.push(r.replay);
                envs.push(r.envs);
                states.push(r.state);
            }
            None => {
                replays.push(ReplayBuffer::new(
                    learner.replay_capacity,
                    od,
                    ad,
                    stream_seed(learner_seed, "replay", 0),
                )?);
                states.push(LoopState {
                    step: 0,
                    env_steps: 0,
                    next_eval: t.eval_every_updates as u64,
                    next_checkpoint: t.checkpoint_every_updates as u64,
                    stats: StatsMean::default(),
                    curve: Vec::new(),
                    warmup: Xoshiro256PlusPlus::seed_from_u64(stream_seed(train_seed, "warmup", 0)),
                    bonus: m.experiment.bonus().state(stream_seed(train_seed, "bonus", 0)),
                    constraint: m.experiment.config().constraint.state(),
                });
            }
        }
    }
    let mut team = if sacs.is_empty() {
        let seeds: Vec<u64> = experiments.iter().map(|e| seed_of(e).1).collect();
        Team::new(learner.clone(), &seeds, threads, od, ad, device)?
    } else {
        batch.restore(BatchState::concat(&envs))?;
        Team::from_learners(sacs, threads)?
    };
    let lim = run.env.action_limit;
    let mut obs = batch.obs().to_vec();
    let steps = t.env_steps.div_ceil(n);
    let total_updates = total_updates(t);
    let every_checkpoint = t.checkpoint_every_updates as u64;
    // Each run's latest periodic evaluation, with its update count.
    let mut latest: Vec<Option<(u64, Evaluation)>> = (0..states.len()).map(|_| None).collect();
    // The batch step and the counters are the same for every run; `states[0]`
    // holds them for all.
    loop {
        // The periodic evaluation, when the updates reach it. It comes first, so
        // that one given up by a stop is the first thing a resumed run does (it
        // depends on nothing but the learner, so it gives the same numbers).
        let mut given_up = false;
        if t.eval_every_updates > 0 && team.updates() >= states[0].next_eval {
            let stop = || observers.iter().any(|o| o.stop());
            match evaluate_all(&experiments, team.groups_mut(), Dynamics::Simulator, EvalPolicy::Deterministic, &stop)?
            {
                None => given_up = true,
                Some(evaluations) => {
                    for (((evaluation, state), observer), latest) in
                        evaluations.into_iter().zip(&mut states).zip(&mut observers).zip(&mut latest)
                    {
                        state.next_eval += t.eval_every_updates as u64;
                        let point = EvalPoint {
                            updates: team.updates(),
                            env_steps: state.env_steps,
                            summary: evaluation.summary,
                        };
                        observer.eval(&point, &evaluation.states)?;
                        state.curve.push(point);
                        *latest = Some((team.updates(), evaluation));
                    }
                }
            }
        }
        // A checkpoint on the cadence, when stopped and at the end, taken between
        // two batch steps. A run stopped during its last evaluation is stopped, not
        // done: that evaluation is still to make.
        let step = states[0].step;
        let stopped = given_up || (step < steps && observers.iter().any(|o| o.stop()));
        let done = step >= steps && !stopped;
        let due = every_checkpoint > 0 && team.updates() >= states[0].next_checkpoint;
        if due {
            let next = (team.updates() / every_checkpoint + 1) * every_checkpoint;
            states.iter_mut().for_each(|s| s.next_checkpoint = next);
        }
        if due || done || stopped {
            let all = batch.state();
            for (k, observer) in observers.iter_mut().enumerate() {
                let envs = all.slice(k * n, n);
                let (sac, agent) = team.agent(k).expect("an agent per run");
                observer.checkpoint(&Snapshot { sac, agent, replay: &replays[k], envs, state: &states[k] })?;
            }
        }
        if done || stopped {
            let updates = team.updates();
            return Ok(states
                .into_iter()
                .zip(team.into_agents()?)
                .zip(latest)
                .map(|((state, sac), latest)| Trained {
                    env_steps: state.env_steps,
                    curve: state.curve,
                    sac,
                    stopped,
                    last_eval: latest.filter(|(at, _)| *at == updates).map(|(_, e)| e),
                })
                .collect());
        }
        let learning = states[0].env_steps >= t.warmup_steps;
        let actions: Vec<f32> = if learning {
            sac_flow::guarded("acting", || team.act(&obs, false))?
        } else {
            states
                .iter_mut()
                .flat_map(|s| (0..ad * n).map(|_| s.warmup.random_range(-lim..=lim)).collect::<Vec<_>>())
                .collect()
        };
        batch.step(&actions)?;
        for (k, replay) in replays.iter_mut().enumerate() {
            let (a, b) = (k * n, (k + 1) * n);
            let mut rewards = batch.rewards()[a..b].to_vec();
            let next = &batch.final_obs()[a * od..b * od];
            experiments[k].bonus().add(&mut states[k].bonus, next, od, &mut rewards);
            experiments[k].config().constraint.observe(&mut states[k].constraint, experiments[k].oracle(), next, od);
            replay.push_batch(
                &obs[a * od..b * od],
                &actions[ad * a..ad * b],
                &rewards,
                &batch.final_obs()[a * od..b * od],
                &batch.terminated()[a..b],
                &batch.truncated()[a..b],
            )?;
        }
        obs.copy_from_slice(batch.obs());
        for s in &mut states {
            s.step += 1;
            s.env_steps = s.step * n;
        }
        if learning {
            // The step's updates in one call, so that the team can share them out
            // over its threads; the replays do not change between them.
            let first = team.updates();
            let scales: Option<Vec<f64>> = (t.lr_schedule == LrSchedule::Linear).then(|| {
                (0..t.updates_per_step as u64).map(|j| 1.0 - (first + j) as f64 / total_updates.max(1) as f64).collect()
            });
            let mut parts = (0..t.updates_per_step)
                .map(|_| replays.iter_mut().map(|r| r.sample(learner.batch_size, device)).collect())
                .collect::<Result<Vec<Vec<_>>, _>>()?;
            // A constraint's penalty, with the multiplier of this step.
            for part in &mut parts {
                for (k, b) in part.iter_mut().enumerate() {
                    let c = &experiments[k].config().constraint;
                    if !c.is_none() {
                        b.rewards = c.penalise(&states[k].constraint, experiments[k].oracle(), &b.rewards, &b.next_obs);
                    }
                }
            }
            let every = run.record.log_every_updates as u64;
            let updated = sac_flow::guarded("updating", || Ok(team.update_many(&parts, scales.as_deref())))?;
            for (after, stats) in (first + 1..).zip(updated) {
                for ((s, state), observer) in stats.iter().zip(&mut states).zip(&mut observers) {
                    check_finite(after, s)?;
                    state.stats.add(s);
                    if every > 0 && after % every == 0 {
                        observer.stats(after, &state.stats.take())?;
                    }
                }
            }
        }
        for (observer, state) in observers.iter_mut().zip(&states) {
            observer.step(state.env_steps, team.updates());
        }
    }
}
