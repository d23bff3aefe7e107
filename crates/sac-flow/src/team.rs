//! A batch of agents spread over threads: the agents, in order, are split into
//! groups of consecutive agents, each group one batched [`Sac`], and every update
//! runs the groups side by side, one thread each.
//!
//! On a CPU, libtorch's own threads split each matrix product's sums, and the
//! result then depends on how many threads there are. Groups on threads do not
//! split anything: each group runs on one thread as it would alone, and on one
//! libtorch thread an agent computes the same numbers in any batch
//! ([`Sac::batch`]). So a team's numbers are those of the one batch of all its
//! agents, whatever the number of threads, while every core does its share.
//!
//! The learner's noise comes from libtorch's one global generator, reseeded for
//! every draw ([`Sac::new`]); a team draws every group's noise on the calling
//! thread, in agent order, before the groups start.

use tch::Device;

use crate::{Minibatch, Sac, SacConfig, SacError, UpdateStats};

/// `S` agents in up to `threads` groups (see the module docs). Every group has
/// the same configuration (but for the seeds) and the same counters.
#[derive(Debug)]
pub struct Team {
    groups: Vec<Sac>,
}

/// The sizes of `groups` groups of `agents` agents, as even as can be, the larger
/// ones first.
fn group_sizes(agents: usize, groups: usize) -> Vec<usize> {
    let groups = groups.clamp(1, agents.max(1));
    (0..groups).map(|g| agents / groups + usize::from(g < agents % groups)).collect()
}

impl Team {
    /// How many groups (threads) a team of `agents` agents on `device` has when
    /// given `threads`: one on a GPU, else `threads` but at most one per agent.
    pub fn group_count(agents: usize, threads: usize, device: Device) -> usize {
        if device == Device::Cpu { threads.clamp(1, agents.max(1)) } else { 1 }
    }

    /// `seeds.len()` fresh agents of `config`, agent `k` with seed `seeds[k]`, in
    /// up to `threads` groups (one group on a GPU, where libtorch's own streams
    /// already run the work side by side). Agent `k` is exactly the agent
    /// [`Sac::batch`] makes for its seed.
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
        let mut groups = Vec::new();
        let mut at = 0;
        for n in group_sizes(seeds.len(), Self::group_count(seeds.len(), threads, device)) {
            groups.push(Sac::batch(config.clone(), &seeds[at..at + n], obs_dim, act_dim, device)?);
            at += n;
        }
        Ok(Self { groups })
    }

    /// The agents of `learners`, in order, regrouped into up to `threads` groups
    /// (each continuing exactly as it would have). The learners must be of one
    /// configuration but for the seeds, and at the same counters ([`Sac::stack`]).
    /// A learner whose size is already a group's is kept as it is.
    pub fn from_learners(learners: Vec<Sac>, threads: usize) -> Result<Self, SacError> {
        check_threads(threads)?;
        crate::sac::check_same_learners("learners", &learners)?;
        let agents: usize = learners.iter().map(Sac::agents).sum();
        let device = learners.first().map_or(Device::Cpu, Sac::device);
        let sizes = group_sizes(agents, Self::group_count(agents, threads, device));
        if learners.iter().map(Sac::agents).eq(sizes.iter().copied()) {
            return Ok(Self { groups: learners });
        }
        let mut singles = Vec::with_capacity(agents);
        for l in learners {
            singles.extend(l.split()?);
        }
        let mut singles = singles.into_iter();
        let groups =
            sizes.into_iter().map(|n| Sac::stack(singles.by_ref().take(n).collect())).collect::<Result<_, _>>()?;
        Ok(Self { groups })
    }

    /// The number of agents `S`.
    pub fn agents(&self) -> usize {
        self.groups.iter().map(Sac::agents).sum()
    }

    /// The groups, in agent order: how many threads an update uses.
    pub fn groups(&self) -> &[Sac] {
        &self.groups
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
    /// minibatch, `[1, B, ·]`), the groups on their own threads; each agent's
    /// statistics, in order. The same as [`Sac::update`] of one learner holding
    /// every agent, bit for bit on the CPU with one libtorch thread.
    ///
    /// # Panics
    ///
    /// When there is not one minibatch per agent.
    pub fn update(&mut self, minibatches: &[Minibatch]) -> Vec<UpdateStats> {
        assert_eq!(minibatches.len(), self.agents(), "one minibatch per agent");
        let mut work = Vec::with_capacity(self.groups.len());
        let mut at = 0;
        for g in &self.groups {
            let b = Minibatch::concat(&minibatches[at..at + g.agents()]);
            at += g.agents();
            // On this thread, in agent order: the generator is global.
            let noise = g.update_noise(b.shape().1);
            work.push((b, noise));
        }
        let libtorch_threads = tch::get_num_threads();
        std::thread::scope(|scope| {
            let mut groups = self.groups.iter_mut().zip(work);
            let (first, (b0, noise0)) = groups.next().expect("a group");
            let others: Vec<_> = groups
                .map(|(g, (b, noise))| {
                    scope.spawn(move || {
                        // A new thread starts from the default floating-point mode
                        // and libtorch thread count: make them this thread's.
                        crate::flush_denormals();
                        tch::set_num_threads(libtorch_threads);
                        g.update_with(&b, noise)
                    })
                })
                .collect();
            let mut stats = first.update_with(&b0, noise0);
            for handle in others {
                match handle.join() {
                    Ok(s) => stats.extend(s),
                    Err(panic) => std::panic::resume_unwind(panic),
                }
            }
            stats
        })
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
    fn groups_are_as_even_as_can_be_larger_first() {
        assert_eq!(group_sizes(3, 2), vec![2, 1]);
        assert_eq!(group_sizes(8, 2), vec![4, 4]);
        assert_eq!(group_sizes(5, 3), vec![2, 2, 1]);
        assert_eq!(group_sizes(2, 8), vec![1, 1]);
        assert_eq!(group_sizes(1, 1), vec![1]);
    }
}
