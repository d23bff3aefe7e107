//! Every environment's random stream, stored so that one generator step runs across
//! environments in vector lanes.
//!
//! Each environment owns a xoshiro256++ stream (the generator of
//! `rand_xoshiro::Xoshiro256PlusPlus`, bit for bit). A batch keeps them in groups of
//! [`LANES`] environments, word by word (`s[j][lane]`): a structure of arrays inside
//! each group, so the generator's adds, shifts, xors and rotations are plain loops
//! over eight `u64` lanes: one AVX-512 instruction each where the compiler has
//! AVX-512, two AVX2 instructions each in the AVX2 kernel's hand-written draw
//! (`crate::noise`, which reads the words through [`Group::words_mut`]). The last group of a batch whose size is not a multiple of
//! eight carries streams no environment reads.

use rand::SeedableRng;
use rand::rand_core::{Rng, TryRng};
use rand_xoshiro::SplitMix64;
use serde::{Deserialize, Serialize};

/// Environments per group of streams (eight `u64` lanes: one 512-bit vector).
pub(crate) const LANES: usize = 8;

/// One environment's xoshiro256++ state: the four words `s`, in the layout (and the
/// serialised form) of `rand_xoshiro::Xoshiro256PlusPlus`, so a checkpoint written by
/// either restores into the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RngState {
    s: [u64; 4],
}

impl RngState {
    /// The state `Xoshiro256PlusPlus::seed_from_u64(seed)` starts from: four words of
    /// SplitMix64.
    pub(crate) fn seed_from_u64(seed: u64) -> Self {
        let mut mix = SplitMix64::seed_from_u64(seed);
        Self { s: std::array::from_fn(|_| mix.next_u64()) }
    }

    /// Whether the state can run: xoshiro's all-zero state is a fixed point.
    pub(crate) fn is_valid(&self) -> bool {
        self.s != [0; 4]
    }
}

/// One xoshiro256++ step of a state: returns the output and advances the state.
#[inline(always)]
fn next(s: &mut [u64; 4]) -> u64 {
    let out = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
    let t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = s[3].rotate_left(45);
    out
}

/// The streams of [`LANES`] environments, word by word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Group {
    s: [[u64; LANES]; 4],
}

impl Group {
    /// A group from the states of its lanes.
    pub(crate) fn from_states(states: [RngState; LANES]) -> Self {
        Self { s: std::array::from_fn(|j| std::array::from_fn(|l| states[l].s[j])) }
    }

    /// The state of lane `l`.
    pub(crate) fn state(&self, l: usize) -> RngState {
        RngState { s: std::array::from_fn(|j| self.s[j][l]) }
    }

    /// Sets the state of lane `l`.
    pub(crate) fn set_state(&mut self, l: usize, state: RngState) {
        for j in 0..4 {
            self.s[j][l] = state.s[j];
        }
    }

    /// One step of every lane's stream: the eight outputs.
    #[inline(always)]
    pub(crate) fn next(&mut self) -> [u64; LANES] {
        let [s0, s1, s2, s3] = &mut self.s;
        let mut out = [0; LANES];
        for l in 0..LANES {
            let mut s = [s0[l], s1[l], s2[l], s3[l]];
            out[l] = next(&mut s);
            [s0[l], s1[l], s2[l], s3[l]] = s;
        }
        out
    }

    /// The four state words of the group's lanes, `words_mut()[j][l]` (for the step's
    /// hand-vectorised draw, `crate::noise`).
    #[inline(always)]
    pub(crate) fn words_mut(&mut self) -> &mut [[u64; LANES]; 4] {
        &mut self.s
    }

    /// Lane `l`'s stream as a scalar generator for `rand`'s samplers; the state goes
    /// back into the group when the borrow ends.
    pub(crate) fn lane(&mut self, l: usize) -> Lane<'_> {
        let state = self.state(l).s;
        Lane { group: self, lane: l, state }
    }
}

/// One lane of a [`Group`] as a scalar xoshiro256++ generator (see [`Group::lane`]).
pub(crate) struct Lane<'a> {
    group: &'a mut Group,
    lane: usize,
    state: [u64; 4],
}

impl TryRng for Lane<'_> {
    type Error = std::convert::Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        // As `Xoshiro256PlusPlus`: the high half of the next `u64`.
        Ok((next(&mut self.state) >> 32) as u32)
    }

    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        Ok(next(&mut self.state))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        for chunk in dst.chunks_mut(8) {
            let bytes = next(&mut self.state).to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
        Ok(())
    }
}

impl Drop for Lane<'_> {
    fn drop(&mut self) {
        self.group.set_state(self.lane, RngState { s: self.state });
    }
}

/// The groups holding `states` (padded with `pad(index)` for the lanes past the end).
pub(crate) fn groups(states: &[RngState], pad: impl Fn(usize) -> RngState) -> Vec<Group> {
    (0..states.len().div_ceil(LANES))
        .map(|g| {
            Group::from_states(std::array::from_fn(|l| {
                let k = g * LANES + l;
                states.get(k).copied().unwrap_or_else(|| pad(k))
            }))
        })
        .collect()
}

/// The states of the first `n` lanes of `groups`.
pub(crate) fn states(groups: &[Group], n: usize) -> Vec<RngState> {
    (0..n).map(|k| groups[k / LANES].state(k % LANES)).collect()
}

#[cfg(test)]
mod tests {
    use rand::RngExt;
    use rand_xoshiro::Xoshiro256PlusPlus;

    use super::*;

    #[test]
    fn every_lane_is_rand_xoshiro_bit_for_bit() {
        let seeds: [u64; LANES] = std::array::from_fn(|l| 0x1234_5678 ^ (l as u64) << 40);
        let mut group = Group::from_states(seeds.map(RngState::seed_from_u64));
        let mut reference = seeds.map(Xoshiro256PlusPlus::seed_from_u64);
        for _ in 0..1000 {
            let out = group.next();
            for (l, r) in reference.iter_mut().enumerate() {
                assert_eq!(out[l], r.next_u64());
            }
        }
        // The scalar view draws what the crate's generator draws, through `rand`'s
        // samplers too, and leaves the lane where the crate's would be.
        for (l, r) in reference.iter_mut().enumerate() {
            let mut lane = group.lane(l);
            assert_eq!(lane.next_u32(), r.next_u32());
            assert_eq!(lane.random_range(0.25_f32..0.75).to_bits(), r.random_range(0.25_f32..0.75).to_bits());
            let (mut a, mut b) = ([0_u8; 13], [0_u8; 13]);
            lane.fill_bytes(&mut a);
            r.fill_bytes(&mut b);
            assert_eq!(a, b);
        }
        let out = group.next();
        for (l, r) in reference.iter_mut().enumerate() {
            assert_eq!(out[l], r.next_u64(), "lane {l} after its scalar draws");
        }
    }

    #[test]
    fn a_state_serialises_as_rand_xoshiro_does() {
        let mut reference = Xoshiro256PlusPlus::seed_from_u64(7);
        reference.next_u64();
        let json = serde_json::to_string(&reference).unwrap();
        let state: RngState = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&state).unwrap(), json);
        let mut group = Group::from_states([state; LANES]);
        assert_eq!(group.next()[3], reference.next_u64());
    }

    #[test]
    fn groups_round_trip_and_pad() {
        let states: Vec<_> = (0..13).map(RngState::seed_from_u64).collect();
        let g = groups(&states, |k| RngState::seed_from_u64(1000 + k as u64));
        assert_eq!(g.len(), 2);
        assert_eq!(super::states(&g, 13), states);
        assert_eq!(g[1].state(7), RngState::seed_from_u64(1015));
    }
}
