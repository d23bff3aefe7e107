//! State marginal matching with one skill: `log p*(s′) − log q(s′)` on a
//! histogram.

use oracle::Oracle;
use serde::{Deserialize, Serialize};

/// Whether the centre of each cell of a histogram of `cells` per axis over
/// `[0, 1]^dim` (in `cell_of`'s order: in 2-D row by row, `y` major) lies in the
/// band `|U − u_mid| ≤ epsilon`.
pub(super) fn band(oracle: &dyn Oracle, cells: usize, dim: usize, u_mid: f32, epsilon: f32) -> Vec<bool> {
    let mut centre = vec![0.0f32; dim];
    (0..cells.pow(dim as u32))
        .map(|c| {
            let mut rest = c;
            for x in &mut centre {
                *x = ((rest % cells) as f32 + 0.5) / cells as f32;
                rest /= cells;
            }
            (oracle.value(&centre) - u_mid).abs() <= epsilon
        })
        .collect()
}

/// SMM's memory: the cells of the last `window` states and their counts.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmmState {
    /// The cells of the most recent states, a ring once full.
    pub recent: Vec<u32>,
    /// Where the next state goes in `recent` once it is full.
    pub next: usize,
    /// How many of `recent` are in each cell (empty until the first state).
    pub counts: Vec<u32>,
}

impl SmmState {
    /// For each state's histogram cell (`cells`) in order: enters it into the
    /// window of the last `window` states (the oldest leaving a full one), then
    /// adds `scale · (log p* − log q)` of its cell.
    pub(super) fn add(
        &mut self,
        scale: f32,
        window: usize,
        floor: f32,
        band: &[bool],
        cells: &[usize],
        rewards: &mut [f32],
    ) {
        let n_cells = band.len();
        if self.counts.is_empty() {
            self.counts = vec![0; n_cells];
        }
        let in_band = band.iter().filter(|&&b| b).count() as f64;
        for (r, &c) in rewards.iter_mut().zip(cells) {
            if self.recent.len() < window {
                self.recent.push(c as u32);
            } else {
                let old = std::mem::replace(&mut self.recent[self.next], c as u32);
                self.counts[old as usize] -= 1;
                self.next = (self.next + 1) % window;
            }
            self.counts[c] += 1;
            let q = (f64::from(self.counts[c]) + 1.0) / (self.recent.len() + n_cells) as f64;
            let uniform = f64::from(floor) / n_cells as f64;
            let target = if band[c] { (1.0 - f64::from(floor)) / in_band + uniform } else { uniform };
            *r += scale * (target.ln() - q.ln()) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::BonusConfig;

    fn smm(window: usize) -> BonusConfig {
        BonusConfig::Smm { scale: 2.0, cells: 10, window, u_mid: 0.5, epsilon: 0.1, floor: 0.01 }
    }

    #[test]
    fn the_smm_reward_is_the_log_ratio_of_the_band_target_to_the_smoothed_histogram() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let bonus = smm(3).build(&oracle).unwrap();
        let band = &bonus.band;
        let n_band = band.iter().filter(|&&b| b).count() as f64;
        // Cell centres 0.05, 0.15, …: (0.35, 0.45) has U = exp(−(0.15² + 0.05²)/(2·0.12²)) ≈ 0.42, in
        // the band; the corner (0.05, 0.05) is not.
        let (inside, corner) = (4 * 10 + 3, 0);
        assert!(band[inside] && !band[corner]);
        let mut state = bonus.state(0);
        let mut r = [0.0; 4];
        // Corner, inside, inside, then a fourth state pushes the corner out of the window of 3.
        bonus.add(&mut state, &[0.01, 0.02, 0.35, 0.45, 0.36, 0.44, 0.31, 0.48], 2, &mut r);
        let p_in = 0.99 / n_band + 0.01 / 100.0;
        let p_out: f64 = 0.01 / 100.0;
        let expected = [
            2.0 * (p_out.ln() - (2.0f64 / 101.0).ln()),
            2.0 * (p_in.ln() - (2.0f64 / 102.0).ln()),
            2.0 * (p_in.ln() - (3.0f64 / 103.0).ln()),
            2.0 * (p_in.ln() - (4.0f64 / 103.0).ln()),
        ];
        for (got, want) in r.iter().zip(expected) {
            assert!((f64::from(*got) - want).abs() < 1e-4, "{r:?} against {expected:?}");
        }
        let st = state.smm.as_ref().unwrap();
        assert_eq!(st.counts[corner], 0, "the oldest state left the window");
        assert_eq!(st.counts[inside], 3);
        assert_eq!(st.recent.len(), 3);
    }

    #[test]
    fn smm_pays_more_for_a_rare_band_cell_than_for_a_crowded_one_or_one_outside() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let bonus = smm(1000).build(&oracle).unwrap();
        let mut state = bonus.state(0);
        let mut crowd = [0.0; 50];
        bonus.add(&mut state, &[0.35, 0.45].repeat(50), 2, &mut crowd);
        let (mut rare, mut outside) = ([0.0], [0.0]);
        bonus.add(&mut state, &[0.65, 0.55], 2, &mut rare);
        bonus.add(&mut state, &[0.95, 0.95], 2, &mut outside);
        assert!(rare[0] > crowd[49] && rare[0] > outside[0], "{rare:?} {crowd:?} {outside:?}");
    }
}
