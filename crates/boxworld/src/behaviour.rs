//! A behaviour policy for collecting an offline dataset: a random walk that stays
//! in a region of the box (a union of rectangles), as a cautious data-collection
//! policy would.

use glam::Vec2;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::{Batch, BoxWorldError, Transitions};

/// An axis-aligned rectangle `[lo, hi]` of the plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rect {
    /// Lower-left corner.
    pub lo: [f32; 2],
    /// Upper-right corner.
    pub hi: [f32; 2],
}

impl Rect {
    fn contains(&self, p: Vec2) -> bool {
        (self.lo[0]..=self.hi[0]).contains(&p.x) && (self.lo[1]..=self.hi[1]).contains(&p.y)
    }

    fn nearest(&self, p: Vec2) -> Vec2 {
        p.clamp(Vec2::from_array(self.lo), Vec2::from_array(self.hi))
    }
}

/// Uniform random actions in `[−limit, limit]²`, kept inside a region: a step
/// that would leave it has its `x`, then its `y`, then both components reversed,
/// the first that stays inside is taken; when none does (the noise carried the
/// agent out), it steps straight back towards the region's nearest point. Seeded:
/// the same seed gives the same actions for the same positions.
#[derive(Debug, Clone)]
pub struct RegionWalk {
    region: Vec<Rect>,
    limit: f32,
    rng: Xoshiro256PlusPlus,
}

impl RegionWalk {
    /// A walk in the union of `region` (rectangles inside `[0, 1]²`) with actions
    /// up to `limit` per axis.
    pub fn new(region: Vec<Rect>, limit: f32, seed: u64) -> Result<Self, BoxWorldError> {
        if region.is_empty() {
            return Err(BoxWorldError::field("region", "at least one rectangle", region));
        }
        for (i, r) in region.iter().enumerate() {
            let inside = |x: f32| x.is_finite() && (0.0..=1.0).contains(&x);
            if !(r.lo.iter().chain(&r.hi).all(|&x| inside(x)) && r.lo[0] < r.hi[0] && r.lo[1] < r.hi[1]) {
                return Err(BoxWorldError::field(format!("region[{i}]"), "lo < hi, both inside [0, 1]²", r));
            }
        }
        if !(limit.is_finite() && limit > 0.0) {
            return Err(BoxWorldError::field("limit", "a finite number > 0", limit));
        }
        Ok(Self { region, limit, rng: Xoshiro256PlusPlus::seed_from_u64(seed) })
    }

    /// Whether `p` lies in the region.
    pub fn contains(&self, p: Vec2) -> bool {
        self.region.iter().any(|r| r.contains(p))
    }

    /// One action per position (flat `N × 2` both).
    pub fn act(&mut self, positions: &[f32], actions: &mut [f32]) -> Result<(), BoxWorldError> {
        crate::error::check_len("actions", actions.len(), positions.len())?;
        let l = self.limit;
        for (s, a) in positions.chunks_exact(2).zip(actions.chunks_exact_mut(2)) {
            let s = Vec2::new(s[0], s[1]);
            let draw = Vec2::new(self.rng.random_range(-l..=l), self.rng.random_range(-l..=l));
            let choice = [draw, Vec2::new(-draw.x, draw.y), Vec2::new(draw.x, -draw.y), -draw]
                .into_iter()
                .find(|c| self.contains(s + *c))
                .unwrap_or_else(|| {
                    let target = self
                        .region
                        .iter()
                        .map(|r| r.nearest(s))
                        .min_by(|p, q| p.distance_squared(s).total_cmp(&q.distance_squared(s)))
                        .expect("the region is not empty");
                    (target - s).clamp(Vec2::splat(-l), Vec2::splat(l))
                });
            a.copy_from_slice(&choice.to_array());
        }
        Ok(())
    }

    /// Steps `batch` for `steps` steps under this policy and returns every
    /// transition `(s, a, s')`, `s'` being where the step ended (before any reset).
    /// The batch must have no time embedding (its observations are positions).
    pub fn collect(&mut self, batch: &mut Batch, steps: usize) -> Result<Transitions, BoxWorldError> {
        if batch.obs_dim() != 2 {
            return Err(BoxWorldError::field(
                "time_embedding",
                "none (observations are the positions)",
                batch.obs_dim(),
            ));
        }
        let mut data = Transitions::new(2);
        let mut actions = vec![0.0; 2 * batch.len()];
        for _ in 0..steps {
            let before = batch.positions().to_vec();
            self.act(&before, &mut actions)?;
            batch.step(&actions)?;
            data.push_batch(&before, &actions, batch.final_obs()).expect("finite values of matching lengths");
        }
        Ok(data)
    }
}
