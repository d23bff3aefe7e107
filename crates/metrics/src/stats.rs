//! Aggregates over seeds that hold up to a reviewer: the interquartile mean (IQM)
//! and its stratified bootstrap confidence interval, the method of Agarwal et
//! al. (2021), *Deep Reinforcement Learning at the Edge of the Statistical
//! Precipice*, computed the way their `rliable` package computes it.
//!
//! Scores come as a matrix `scores[task][run]`: one row per task (a stratum),
//! one column per independent run (a seed). The IQM is the mean of the middle
//! half of all scores pooled: sorted, with `⌊n/4⌋` cut from each end (SciPy's
//! `trim_mean(·, 0.25)`). A bootstrap replicate resamples, within each task
//! independently, its runs with replacement and recomputes the statistic on the
//! pooled replicate; the interval is the percentile interval of the replicates
//! (linear interpolation between order statistics, NumPy's default). With one
//! task, the stratified bootstrap is the plain one over seeds.
//!
//! ```
//! use metrics::stats::{iqm, stratified_bootstrap};
//! let coverage = [[0.91, 0.88, 0.95, 0.12, 0.90, 0.93, 0.89, 0.94]];
//! // One failed seed (0.12) moves the IQM far less than it moves the mean.
//! assert!((iqm(&coverage.concat()) - 0.9075).abs() < 1e-12);
//! let ci = stratified_bootstrap(&coverage, iqm, 2000, 0.95, 7).unwrap();
//! assert!(ci.lo <= ci.estimate && ci.estimate <= ci.hi);
//! ```

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Bootstrap replicates per reported interval (`rliable`'s default).
pub const REPS: usize = 50_000;
/// The confidence level of every reported interval.
pub const CONFIDENCE: f64 = 0.95;
/// The random stream of the reported intervals: the same scores give the same
/// interval.
pub const SEED: u64 = 2021;

/// The IQM of one design's seeds with its reported interval ([`REPS`]
/// replicates, [`CONFIDENCE`], stream [`SEED`]).
pub fn iqm_interval(scores: &[f64]) -> Result<Interval, StatsError> {
    stratified_bootstrap(&[scores], iqm, REPS, CONFIDENCE, SEED)
}

/// A point estimate with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Interval {
    /// The statistic on the scores themselves.
    pub estimate: f64,
    /// The interval's lower end.
    pub lo: f64,
    /// The interval's upper end.
    pub hi: f64,
}

/// Scores that cannot be aggregated, naming what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    /// No task, or a task without runs.
    #[error("scores: every task needs at least one run, got {0}")]
    Empty(String),
    /// A score that is NaN or infinite.
    #[error("scores[{task}][{run}]: expected a finite number, got {value}")]
    NotFinite {
        /// The task (row).
        task: usize,
        /// The run (column).
        run: usize,
        /// The value.
        value: f64,
    },
    /// A confidence level outside (0, 1) or no replicates.
    #[error("{field}: {expected}, got {got}")]
    Setting {
        /// The argument.
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// What it was.
        got: String,
    },
}

/// The interquartile mean of `scores`: the mean of what is left when `⌊n/4⌋`
/// scores are cut from each end of the sorted scores (NaN if `scores` is empty).
pub fn iqm(scores: &[f64]) -> f64 {
    let mut sorted = scores.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = sorted.len() / 4;
    let middle = &sorted[cut..sorted.len() - cut];
    middle.iter().sum::<f64>() / middle.len() as f64
}

/// The arithmetic mean of `scores`.
pub fn mean(scores: &[f64]) -> f64 {
    scores.iter().sum::<f64>() / scores.len() as f64
}

/// The `q`-quantile (`0 ≤ q ≤ 1`) of sorted `values`, interpolating linearly
/// between the order statistics at `q·(n − 1)` (NumPy's default method).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = q * (sorted.len() - 1) as f64;
    let (i, frac) = (h.floor() as usize, h - h.floor());
    match sorted.get(i + 1) {
        Some(next) => sorted[i] + frac * (next - sorted[i]),
        None => sorted[i],
    }
}

/// `statistic` of the pooled `scores[task][run]` with its `confidence` (e.g.
/// 0.95) percentile interval from `reps` stratified bootstrap replicates, drawn
/// from the random stream `seed`: the same arguments give the same interval.
pub fn stratified_bootstrap(
    scores: &[impl AsRef<[f64]>],
    statistic: impl Fn(&[f64]) -> f64,
    reps: usize,
    confidence: f64,
    seed: u64,
) -> Result<Interval, StatsError> {
    let rows: Vec<&[f64]> = scores.iter().map(AsRef::as_ref).collect();
    if rows.is_empty() || rows.iter().any(|r| r.is_empty()) {
        let sizes: Vec<usize> = rows.iter().map(|r| r.len()).collect();
        return Err(StatsError::Empty(format!("{} task(s) with {sizes:?} run(s)", rows.len())));
    }
    for (task, row) in rows.iter().enumerate() {
        if let Some((run, &value)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(StatsError::NotFinite { task, run, value });
        }
    }
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(StatsError::Setting {
            field: "confidence",
            expected: "a level strictly between 0 and 1",
            got: confidence.to_string(),
        });
    }
    if reps == 0 {
        return Err(StatsError::Setting { field: "reps", expected: "at least 1 replicate", got: "0".into() });
    }
    let pooled: Vec<f64> = rows.concat();
    let estimate = statistic(&pooled);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut replicate = Vec::with_capacity(pooled.len());
    let mut replicates: Vec<f64> = (0..reps)
        .map(|_| {
            replicate.clear();
            for row in &rows {
                replicate.extend((0..row.len()).map(|_| row[rng.random_range(0..row.len())]));
            }
            statistic(&replicate)
        })
        .collect();
    replicates.sort_by(f64::total_cmp);
    let tail = (1.0 - confidence) / 2.0;
    Ok(Interval { estimate, lo: quantile(&replicates, tail), hi: quantile(&replicates, 1.0 - tail) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_iqm_cuts_a_quarter_from_each_end_and_rounds_the_cut_down() {
        // n = 8: two cut from each end.
        assert_eq!(iqm(&[8.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0]), (3.0 + 4.0 + 5.0 + 6.0) / 4.0);
        // n = 10: ⌊2.5⌋ = 2 cut from each end, six left.
        let ten: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(iqm(&ten), (3..=8).map(f64::from).sum::<f64>() / 6.0);
        // n < 4: nothing is cut.
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), 3.0);
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [0.0, 10.0, 20.0, 30.0];
        assert_eq!(quantile(&v, 0.0), 0.0);
        assert_eq!(quantile(&v, 1.0), 30.0);
        assert!((quantile(&v, 0.5) - 15.0).abs() < 1e-12);
        assert!((quantile(&v, 0.025) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn equal_scores_have_a_zero_width_interval_and_a_seed_fixes_the_interval() {
        let ci = stratified_bootstrap(&[[0.5; 6]], iqm, 500, 0.95, 1).unwrap();
        assert_eq!((ci.estimate, ci.lo, ci.hi), (0.5, 0.5, 0.5));
        let scores = [vec![0.11, 0.93, 0.42, 0.77, 0.35, 0.58, 0.64, 0.29], vec![0.21, 0.84, 0.66, 0.47, 0.52]];
        let a = stratified_bootstrap(&scores, iqm, 1000, 0.95, 3).unwrap();
        assert_eq!(a, stratified_bootstrap(&scores, iqm, 1000, 0.95, 3).unwrap());
        assert_ne!(a, stratified_bootstrap(&scores, iqm, 1000, 0.95, 4).unwrap());
        assert!(a.lo < a.estimate && a.estimate < a.hi, "{a:?}");
    }

    #[test]
    fn resampling_stays_within_each_task() {
        // Task 0 is all 0, task 1 all 1: every stratified replicate pools four 0s
        // and four 1s, so the mean is exactly 0.5 in every replicate. A bootstrap
        // that pooled before resampling would spread it.
        let scores = [[0.0; 4], [1.0; 4]];
        let ci = stratified_bootstrap(&scores, mean, 2000, 0.95, 9).unwrap();
        assert_eq!((ci.lo, ci.hi), (0.5, 0.5));
    }

    #[test]
    fn the_interval_narrows_with_more_seeds_and_covers_the_truth() {
        // Scores drawn around 0.8 with a spread of 0.1: the interval from 40 seeds
        // is narrower than from 10, and both contain 0.8.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let draw = |n: usize, rng: &mut Xoshiro256PlusPlus| -> Vec<f64> {
            (0..n).map(|_| 0.8 + 0.1 * (rng.random::<f64>() - 0.5) * 2.0).collect()
        };
        let (few, many) = (draw(10, &mut rng), draw(40, &mut rng));
        let a = stratified_bootstrap(&[few], iqm, 4000, 0.95, 1).unwrap();
        let b = stratified_bootstrap(&[many], iqm, 4000, 0.95, 1).unwrap();
        assert!(b.hi - b.lo < a.hi - a.lo, "{a:?} {b:?}");
        assert!(a.lo < 0.8 && 0.8 < a.hi && b.lo < 0.8 && 0.8 < b.hi, "{a:?} {b:?}");
    }

    #[test]
    fn bad_scores_and_settings_are_errors_naming_them() {
        let e = stratified_bootstrap(&[[0.1, f64::NAN]], iqm, 10, 0.95, 0).unwrap_err();
        assert_eq!(e.to_string(), "scores[0][1]: expected a finite number, got NaN");
        let empty: [[f64; 0]; 1] = [[]];
        assert!(stratified_bootstrap(&empty, iqm, 10, 0.95, 0).unwrap_err().to_string().contains("at least one run"));
        assert!(stratified_bootstrap(&[[0.1]], iqm, 10, 1.0, 0).unwrap_err().to_string().starts_with("confidence:"));
        assert!(stratified_bootstrap(&[[0.1]], iqm, 0, 0.9, 0).unwrap_err().to_string().starts_with("reps:"));
    }
}
