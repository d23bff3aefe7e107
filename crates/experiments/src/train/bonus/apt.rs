//! Active pre-training's particle-based entropy bonus `log(1 + d̄/m)`.

use serde::{Deserialize, Serialize};

/// APT's memory: the most recent states (a ring once full) and the running
/// mean of the neighbour distance.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AptState {
    /// The most recent positions.
    pub particles: Vec<[f32; 2]>,
    /// Where the next position goes once `particles` is full.
    pub next: usize,
    /// Mean distances seen so far.
    pub seen: u64,
    /// Their mean.
    pub mean: f64,
}

impl AptState {
    /// Enters this step's positions among the particles, then adds to each
    /// reward `scale · log(1 + d̄/m)`: `d̄` the mean distance to its `k` nearest
    /// other particles (fewer while there are fewer), `m` the running mean of
    /// `d̄` with this step's included.
    pub(super) fn add(&mut self, scale: f32, k: usize, capacity: usize, positions: &[[f32; 2]], rewards: &mut [f32]) {
        let slots: Vec<usize> = positions
            .iter()
            .map(|&p| {
                if self.particles.len() < capacity {
                    self.particles.push(p);
                    self.particles.len() - 1
                } else {
                    let slot = self.next;
                    self.particles[slot] = p;
                    self.next = (slot + 1) % capacity;
                    slot
                }
            })
            .collect();
        let mut distances = Vec::with_capacity(self.particles.len());
        let means: Vec<f64> = positions
            .iter()
            .zip(&slots)
            .map(|(p, &own)| {
                distances.clear();
                distances.extend(
                    self.particles
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != own)
                        .map(|(_, q)| (p[0] - q[0]).hypot(p[1] - q[1])),
                );
                let k = k.min(distances.len());
                if k == 0 {
                    return 0.0;
                }
                if k < distances.len() {
                    distances.select_nth_unstable_by(k - 1, f32::total_cmp);
                }
                let nearest = &mut distances[..k];
                nearest.sort_unstable_by(f32::total_cmp);
                nearest.iter().map(|&d| f64::from(d)).sum::<f64>() / k as f64
            })
            .collect();
        for &d in &means {
            self.seen += 1;
            self.mean += (d - self.mean) / self.seen as f64;
        }
        for (r, d) in rewards.iter_mut().zip(means) {
            if self.mean > 0.0 {
                *r += scale * (d / self.mean).ln_1p() as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::BonusConfig;

    #[test]
    fn apt_pays_the_log_of_the_mean_neighbour_distance_over_its_running_mean() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let bonus = BonusConfig::Apt { scale: 0.5, k: 2, particles: 4 }.build(&oracle).unwrap();
        let mut state = bonus.state(0);
        // Four particles on a line at 0, 0.1, 0.3, 0.6: each one's two nearest others.
        let mut r = [0.0; 4];
        bonus.add(&mut state, &[0.0, 0.0, 0.1, 0.0, 0.3, 0.0, 0.6, 0.0], 2, &mut r);
        let d: [f64; 4] = [(0.1 + 0.3) / 2.0, (0.1 + 0.2) / 2.0, (0.2 + 0.3) / 2.0, (0.3 + 0.5) / 2.0];
        let m = d.iter().sum::<f64>() / 4.0;
        for (got, di) in r.iter().zip(d) {
            let want = 0.5 * (1.0 + di / m).ln();
            assert!((f64::from(*got) - want).abs() < 1e-5, "{r:?}");
        }
        // A fifth state, at 0.9, replaces the oldest (0, 0): its two nearest others are 0.3 and 0.6 away.
        let mut r = [0.0];
        bonus.add(&mut state, &[0.9, 0.0], 2, &mut r);
        let d5 = (0.3 + 0.6) / 2.0;
        let m5 = (m * 4.0 + d5) / 5.0;
        assert!((f64::from(r[0]) - 0.5 * (1.0 + d5 / m5).ln()).abs() < 1e-5, "{r:?}");
        let st = state.apt.as_ref().unwrap();
        assert_eq!(st.particles[0], [0.9, 0.0]);
        assert_eq!(st.next, 1);
    }
}
