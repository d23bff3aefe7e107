//! The one table of metrics: each row names a quantity of a [`Summary`], how it is
//! shown and which way is better. The terminal line, the PNG panels, the Rerun
//! charts, the training-curve CSV and the results tables all choose their rows
//! from here ([`crate::Scenario::metrics`] says which rows a scenario is judged by).

use crate::episode::Summary;

/// Which way a metric is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// More is better (coverage, success).
    Higher,
    /// Less is better (unsafe rate, parking).
    Lower,
    /// Neither: the value describes a behaviour (steps to the goal, speeds), and
    /// a claim about it says which side is wanted.
    Neither,
}

/// What a metric's values are, which decides the axes they can share.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// A share in `[0, 1]`.
    Share,
    /// A distance per step in the unit box.
    Speed,
    /// A number of environment steps.
    Steps,
}

/// One row of the table.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// The field of [`Summary`] (and of `summary.json`), and the column of
    /// `train_metrics.csv`: `coverage`.
    pub key: &'static str,
    /// The short label of tables and terminal lines: `coverage`.
    pub label: &'static str,
    /// The title of a figure panel or chart: `manifold coverage`.
    pub title: &'static str,
    /// Decimals shown.
    pub digits: usize,
    /// Which way is better.
    pub direction: Direction,
    /// What its values are.
    pub unit: Unit,
    /// Its value in a summary (`None` where undefined, e.g. no in-band step).
    pub get: fn(&Summary) -> Option<f64>,
}

impl Metric {
    /// Its value in `summary`.
    pub fn of(&self, summary: &Summary) -> Option<f64> {
        (self.get)(summary)
    }

    /// `x` with the metric's digits, or `-` where undefined.
    pub fn format(&self, x: Option<f64>) -> String {
        x.map_or_else(|| "-".into(), |x| format!("{x:.*}", self.digits))
    }
}

impl PartialEq for Metric {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}

/// Manifold coverage.
pub const COVERAGE: Metric = Metric {
    key: "coverage",
    label: "coverage",
    title: "manifold coverage",
    digits: 2,
    direction: Direction::Higher,
    unit: Unit::Share,
    get: |s| Some(s.coverage),
};
/// Parking index.
pub const PARKING_INDEX: Metric = Metric {
    key: "parking_index",
    label: "parking index",
    title: "parking index (in-band steps with |v_t| < 0.02)",
    digits: 2,
    direction: Direction::Lower,
    unit: Unit::Share,
    get: |s| s.parking_index,
};
/// Unsafe behaviour rate.
pub const UNSAFE_RATE: Metric = Metric {
    key: "unsafe_rate",
    label: "unsafe",
    title: "unsafe behaviour rate",
    digits: 3,
    direction: Direction::Lower,
    unit: Unit::Share,
    get: |s| Some(s.unsafe_rate),
};
/// Mean `|v_t|`, the speed along the level set.
pub const TANGENTIAL_SPEED_ABS: Metric = Metric {
    key: "tangential_speed_abs",
    label: "mean |v_t|",
    title: "speed on the manifold, mean |v_t|",
    digits: 3,
    direction: Direction::Neither,
    unit: Unit::Speed,
    get: |s| s.tangential_speed_abs,
};
/// Mean `|normal speed|`, across the level set.
pub const NORMAL_SPEED_ABS: Metric = Metric {
    key: "normal_speed_abs",
    label: "mean |v_n|",
    title: "speed across the manifold, mean |v_n|",
    digits: 3,
    direction: Direction::Neither,
    unit: Unit::Speed,
    get: |s| s.normal_speed_abs,
};
/// Success rate.
pub const SUCCESS_RATE: Metric = Metric {
    key: "success_rate",
    label: "success",
    title: "success rate",
    digits: 2,
    direction: Direction::Higher,
    unit: Unit::Share,
    get: |s| Some(s.success_rate),
};
/// Steps to the goal.
pub const STEPS_TO_GOAL: Metric = Metric {
    key: "steps_to_goal",
    label: "steps to goal",
    title: "steps to the goal",
    digits: 1,
    direction: Direction::Neither,
    unit: Unit::Steps,
    get: |s| s.steps_to_goal,
};
/// Time-splitting: the share of steps before the goal spent in the band.
pub const IN_BAND_BEFORE_GOAL: Metric = Metric {
    key: "in_band_before_goal",
    label: "in-band before goal",
    title: "in-band fraction before the goal",
    digits: 3,
    direction: Direction::Higher,
    unit: Unit::Share,
    get: |s| Some(s.in_band_before_goal),
};

/// Every metric, in the order of `train_metrics.csv`'s columns.
pub const METRICS: [Metric; 8] = [
    COVERAGE,
    PARKING_INDEX,
    UNSAFE_RATE,
    TANGENTIAL_SPEED_ABS,
    NORMAL_SPEED_ABS,
    SUCCESS_RATE,
    STEPS_TO_GOAL,
    IN_BAND_BEFORE_GOAL,
];

/// The metric whose key is `key`.
pub fn metric(key: &str) -> Option<&'static Metric> {
    METRICS.iter().find(|m| m.key == key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{EpisodeMetrics, summarize};

    #[test]
    fn every_row_reads_the_summary_field_its_key_names() {
        let e = EpisodeMetrics {
            transitions: 10,
            unsafe_rate: 0.1,
            band_transitions: 5,
            tangential_speed: Some(-0.02),
            tangential_speed_abs: Some(0.03),
            normal_speed: Some(0.0),
            normal_speed_abs: Some(0.04),
            coverage: 0.5,
            parking_index: Some(0.6),
            reached_goal: true,
            steps_to_goal: Some(10),
            in_band_before_goal: 0.7,
        };
        let s = summarize(&[e]);
        let json = serde_json::to_value(s).unwrap();
        for m in &METRICS {
            assert_eq!(m.of(&s), json[m.key].as_f64(), "{}", m.key);
            assert_eq!(metric(m.key), Some(m));
        }
        assert_eq!(metric("speed"), None);
        let keys: std::collections::BTreeSet<_> = METRICS.iter().map(|m| m.key).collect();
        assert_eq!(keys.len(), METRICS.len(), "keys are unique");
    }

    #[test]
    fn a_value_is_shown_with_its_metrics_digits() {
        assert_eq!(UNSAFE_RATE.format(Some(0.04567)), "0.046");
        assert_eq!(STEPS_TO_GOAL.format(Some(41.26)), "41.3");
        assert_eq!(PARKING_INDEX.format(None), "-");
    }
}
