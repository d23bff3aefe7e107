//! A batch of agents spread over threads. The agents, in order, are split into
//! groups of consecutive agents, each group one batched [`Sac`], and an update
//! runs the groups side by side on the team's threads.
//!
//! On a CPU, libtorch's own threads split each matrix product's sums, and the
//! result then depends on how many threads there are. Groups on threads do not
//! split anything: each group runs on one thread as it would alone, and on one
//! libtorch thread an agent computes the same numbers in any batch
//! ([`Sac::batch`]). So a team's numbers are those of the one batch of all its
//! agents, whatever the number of threads, while every core does its share.
//!
//! How the agents are grouped: where the `T` threads divide the `S` agents
//! evenly, into `T` groups of `S / T`, one per thread. Where they do not (three
//! agents on two threads), groups of unequal sizes would leave the threads with
//! the smaller ones waiting for the largest at every update, so every agent is a
//! group of its own, and the updates of one call ([`Team::update_many`]) are
//! shared out as the threads come free: a free thread takes the next update of
//! the free group with the most updates left. A group's updates still run one
//! after the other, in order, whichever thread runs each. Three agents doing 8
//! updates on two threads: about 12 updates a thread, where two groups of 2 and 1
//! would take the time of 16 (batching two agents on one thread saves little).
//!
//! The learner's noise comes from libtorch's one global generator, reseeded for
//! every draw ([`Sac::new`]); a team draws every group's noise on the calling
//! thread, in agent order, before the threads start.

use std::collections::VecDeque;
use std::sync::Mutex;

use tch::{Device, Tensor};

use crate::{Minibatch, Sac, SacConfig, SacError, UpdateStats};

/// `S` agents on up to `threads` threads (see the module docs). Every group has
/// the same configuration (but for the seeds) and the same counters.
#[derive(Debug)]
pub struct Team {
    groups: Vec<Sac>,
    threads: usize,
}

/// The sizes of the groups of `agents` agents on `threads` threads: equal groups,
/// one per thread, where the threads divide the agents evenly, else one agent a
/// group (see the module docs).
fn group_sizes(agents: usize, threads: usize) -> Vec<usize> {
    let threads = threads.clamp(1, agents.max(1));
    if agents.is_multiple_of(threads) { vec![agents / threads; threads] } else { vec![1; agents] }
}

/// One group's part in a call of [`Team::update_many`].
struct Slot<'a> {
    /// The learner, while no thread is updating it.
    learner: Option<&'a mut Sac>,
    /// The minibatch and noise of each update still to do, the next first.
    work: VecDeque<(Minibatch, Vec<Tensor>)>,
    /// The statistics of each update done, in order.
    stats: Vec<Vec<UpdateStats>>,
}

/// One thread's share of a call: until no free group has updates left, takes
/// the next update of the free group with the most left (the first of those),
/// and runs it, after setting its learning-rate scale.
fn work_on(slots: &Mutex<Vec<Slot<'_>>>, scales: Option<&[f64]>) {
    loop {
        // A lock poisoned by another thread's panic: that panic is the one the
        // team passes on.
        let Ok(mut all) = slots.lock() else { return };
        let Some(g) = (0..all.len())
            .filter(|&g| all[g].learner.is_some() && !all[g].work.is_empty())
            .max_by_key(|&g| (all[g].work.len(), std::cmp::Reverse(g)))
        else {
            return;
        };
        let slot = &mut all[g];
        let (sac, (b, noise), j) = (
            slot.learner.take().expect("a free group"),
            slot.work.pop_front().expect("an update left"),
            slot.stats.len(),
        );
        drop(all);
        if let Some(scales) = scales {
            sac.set_learning_rate_scale(scales[j]);
        }
        let stats = sac.update_with(&b, noise);
        let Ok(mut all) = slots.lock() else { return };
        all[g].stats.push(stats);
        all[g].learner = Some(sac);
    }
}

impl Team {
    /// How many threads a team of `agents` agents on `device` runs on when given
    /// `threads`: one on a GPU, else `threads` but at most one per agent.
    pub fn thread_count(agents: usize, threads: usize, device: Device) -> usize {
        if device == Device::Cpu { threads.clamp(1, agents.max(1)) } else { 1 }
    }

    /// `seeds.len()` fresh agents of `config`, agent `k` with seed `seeds[k]`, on
    /// up to `threads` threads (one on a GPU, where libtorch's own streams already
    /// run the work side by side, and all agents one group there). Agent `k` is
    /// exactly the agent [`Sac::batch`] makes for its seed.
    pub fn new(
        config: SacConfig,
        seeds: &[u64],
        threads: usize,
        obs_dim: usize,
        act_dim: usize,
        device: Device,
    ) -> Result<Self, SacError> {
        check_threads(threads)?;
        if seeds.is_empty() {
            return Err(SacError::field("seeds", "at least one agent", 0));
        }
        let threads = Self::thread_count(seeds.len(), threads, device);
        let mut groups = Vec::new();
        let mut at = 0;
        for n in group_sizes(seeds.len(), threads) {
            groups.push(Sac::batch(config.clone(), &seeds[at..at + n], obs_dim, act_dim, device)?);
            at += n;
        }
        Ok(Self { groups, threads })
    }

    /// The agents of `learners`, in order, regrouped for up to `threads` threads
    /// (each continuing exactly as it would have). The learners must be of one
    /// configuration but for the seeds, and at the same counters ([`Sac::stack`]).
    /// Learners whose sizes are already the groups' are kept as they are.
    pub fn from_learners(learners: Vec<Sac>, threads: usize) -> Result<Self, SacError> {
        check_threads(threads)?;
        crate::sac::check_same_learners("learners", &learners)?;
        let agents: usize = learners.iter().map(Sac::agents).sum();
        let device = learners.first().map_or(Device::Cpu, Sac::device);
        let threads = Self::thread_count(agents, threads, device);
        let sizes = group_sizes(agents, threads);
        if learners.iter().map(Sac::agents).eq(sizes.iter().copied()) {
            return Ok(Self { groups: learners, threads });
        }
        let mut singles = Vec::with_capacity(agents);
        for l in learners {
            singles.extend(l.split()?);
        }
        let mut singles = singles.into_iter();
        let groups =
            sizes.into_iter().map(|n| Sac::stack(singles.by_ref().take(n).collect())).collect::<Result<_, _>>()?;
        Ok(Self { groups, threads })
    }

    /// The number of agents `S`.
    pub fn agents(&self) -> usize {
        self.groups.iter().map(Sac::agents).sum()
    }

    /// The groups, in agent order.
    pub fn groups(&self) -> &[Sac] {
        &self.groups
    }

    /// How many threads an update uses.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The groups, mutably (for [`Sac::act_each`] and the like).
    pub fn groups_mut(&mut self) -> &mut [Sac] {
        &mut self.groups
    }

    /// Updates done so far (every agent has done as many).
    pub fn updates(&self) -> u64 {
        self.groups[0].updates()
    }

    /// Each agent's seed, in order.
    pub fn seeds(&self) -> Vec<u64> {
        self.groups.iter().flat_map(|g| g.seeds().iter().copied()).collect()
    }

    /// The group that holds agent `k`, and `k`'s place in it.
    pub fn agent(&self, k: usize) -> Option<(&Sac, usize)> {
        let mut k = k;
        for g in &self.groups {
            if k < g.agents() {
                return Some((g, k));
            }
            k -= g.agents();
        }
        None
    }

    /// Sets every group's learning rates ([`Sac::set_learning_rate_scale`]).
    pub fn set_learning_rate_scale(&mut self, scale: f64) {
        self.groups.iter_mut().for_each(|g| g.set_learning_rate_scale(scale));
    }

    /// One SAC update of every agent, agent `k` on `minibatches[k]` (a one-agent
    /// minibatch, `[1, B, ·]`), on the team's threads; each agent's statistics, in
    /// order. The same as [`Sac::update`] of one learner holding every agent, bit
    /// for bit on the CPU with one libtorch thread.
    ///
    /// # Panics
    ///
    /// When there is not one minibatch per agent.
    pub fn update(&mut self, minibatches: &[Minibatch]) -> Vec<UpdateStats> {
        self.update_many(&[minibatches], None).pop().expect("one update")
    }

    /// `minibatches.len()` SAC updates of every agent in a row, agent `k`'s `j`-th
    /// on `minibatches[j][k]` (one-agent minibatches), each after setting every
    /// learning rate to `learning_rate_scales[j]` times its configured value
    /// ([`Sac::set_learning_rate_scale`]) when scales are given; the statistics of
    /// update `j`, agent by agent, at `[j]`. The same as as many calls of
    /// [`Team::update`] (and of [`Team::set_learning_rate_scale`] before each),
    /// bit for bit, but the work of all of them is shared out over the threads at
    /// once (see the module docs).
    ///
    /// # Panics
    ///
    /// When an update has not one minibatch per agent, or when scales are given
    /// but not one per update.
    pub fn update_many<B: AsRef<[Minibatch]>>(
        &mut self,
        minibatches: &[B],
        learning_rate_scales: Option<&[f64]>,
    ) -> Vec<Vec<UpdateStats>> {
        let updates = minibatches.len();
        let agents = self.agents();
        assert!(minibatches.iter().all(|b| b.as_ref().len() == agents), "one minibatch per agent for every update");
        if let Some(scales) = learning_rate_scales {
            assert_eq!(scales.len(), updates, "one learning-rate scale per update");
        }
        // On this thread, in agent order: the generator is global.
        let mut at = 0;
        let slots: Vec<Slot<'_>> = self
            .groups
            .iter_mut()
            .map(|g| {
                let n = g.agents();
                let work = (0..updates)
                    .map(|j| {
                        let b = Minibatch::concat(&minibatches[j].as_ref()[at..at + n]);
                        let noise = g.update_noise(j as u64, b.shape().1);
                        (b, noise)
                    })
                    .collect();
                at += n;
                Slot { learner: Some(g), work, stats: Vec::with_capacity(updates) }
            })
            .collect();
        let slots = Mutex::new(slots);
        let libtorch_threads = tch::get_num_threads();
        std::thread::scope(|scope| {
            let others: Vec<_> = (1..self.threads)
                .map(|_| {
                    scope.spawn(|| {
                        // A new thread starts from the default floating-point mode
                        // and libtorch thread count: make them this thread's.
                        crate::flush_denormals();
                        tch::set_num_threads(libtorch_threads);
                        work_on(&slots, learning_rate_scales);
                    })
                })
                .collect();
            work_on(&slots, learning_rate_scales);
            for handle in others {
                if let Err(panic) = handle.join() {
                    std::panic::resume_unwind(panic);
                }
            }
        });
        let slots = slots.into_inner().expect("no thread panicked");
        (0..updates).map(|j| slots.iter().flat_map(|s| s.stats[j].iter().copied()).collect()).collect()
    }

    /// Actions for every agent's observations (`S × N × obs_dim`, agent by agent),
    /// as [`Sac::act`] of one learner holding every agent.
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> Result<Vec<f32>, SacError> {
        Sac::act_each(&mut self.groups, obs, deterministic)
    }

    /// Every agent as a one-agent learner, in order.
    pub fn into_agents(self) -> Result<Vec<Sac>, SacError> {
        let mut agents = Vec::new();
        for g in self.groups {
            agents.extend(g.split()?);
        }
        Ok(agents)
    }
}

/// `threads` must be at least 1.
fn check_threads(threads: usize) -> Result<(), SacError> {
    if threads == 0 { Err(SacError::field("threads", "at least 1", 0)) } else { Ok(()) }
}

#[cfg(test)]
mod tests {
    use super::group_sizes;

    #[test]
    fn groups_are_one_per_thread_where_the_threads_divide_the_agents_else_one_per_agent() {
        assert_eq!(group_sizes(8, 2), vec![4, 4]);
        assert_eq!(group_sizes(6, 3), vec![2, 2, 2]);
        assert_eq!(group_sizes(3, 2), vec![1, 1, 1]);
        assert_eq!(group_sizes(5, 3), vec![1; 5]);
        assert_eq!(group_sizes(2, 8), vec![1, 1]);
        assert_eq!(group_sizes(1, 1), vec![1]);
    }
}
