//! The paper's two scenarios, by name, with the metrics each is judged by.

use serde::{Deserialize, Serialize};

use crate::table::{self, Metric};

/// A scenario of the paper (§5), named in run folders and configs as
/// `pure-exploration` and `goal-directed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// A goal to reach, and spare time to spend on the frontier (§5.3).
    GoalDirected,
    /// No task: orbit the level set `U = U_mid` for the whole episode (§5.2).
    PureExploration,
}

impl Scenario {
    /// Every scenario, in the order of their names.
    pub const ALL: [Self; 2] = [Self::GoalDirected, Self::PureExploration];

    /// The scenario's name in run folders (`pure-exploration`).
    pub fn name(self) -> &'static str {
        match self {
            Self::GoalDirected => "goal-directed",
            Self::PureExploration => "pure-exploration",
        }
    }

    /// The scenario called `name`, if there is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The metrics the scenario is judged by, in the order every table, figure,
    /// chart and terminal line shows them.
    pub fn metrics(self) -> &'static [Metric] {
        match self {
            Self::GoalDirected => {
                &[table::IN_BAND_BEFORE_GOAL, table::SUCCESS_RATE, table::STEPS_TO_GOAL, table::UNSAFE_RATE]
            }
            Self::PureExploration => {
                &[table::COVERAGE, table::PARKING_INDEX, table::UNSAFE_RATE, table::TANGENTIAL_SPEED_ABS]
            }
        }
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a scenario's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a scenario: expected one of `goal-directed`, `pure-exploration`")]
pub struct UnknownScenario(pub String);

impl std::str::FromStr for Scenario {
    type Err = UnknownScenario;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::from_name(name).ok_or_else(|| UnknownScenario(name.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenario_reads_back_from_its_name_and_nothing_else_does() {
        for s in Scenario::ALL {
            assert_eq!(s.name().parse::<Scenario>(), Ok(s));
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{}\"", s.name()));
        }
        let e = "pure_exploration".parse::<Scenario>().unwrap_err().to_string();
        assert!(e.contains("`pure_exploration`") && e.contains("`pure-exploration`"), "{e}");
    }

    #[test]
    fn every_scenario_is_judged_by_its_own_metrics_and_the_unsafe_rate() {
        let keys = |s: Scenario| s.metrics().iter().map(|m| m.key).collect::<Vec<_>>();
        assert_eq!(
            keys(Scenario::PureExploration),
            ["coverage", "parking_index", "unsafe_rate", "tangential_speed_abs"]
        );
        assert_eq!(
            keys(Scenario::GoalDirected),
            ["in_band_before_goal", "success_rate", "steps_to_goal", "unsafe_rate"]
        );
    }
}
