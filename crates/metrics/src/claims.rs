//! The paper's claims about each scenario, as thresholds on one design's metric,
//! written once: `cargo xtask results` judges every seed against them, and
//! `docs/results.md` ("The claims") says where each number comes from.

use crate::scenario::Scenario;
use crate::summary::Dynamics;
use crate::table::{self, Metric};

/// The design of paper Eq. (1), as named in run folders.
pub const VECTOR_FIELD: &str = "vector-field";
/// The state-intrinsic baseline of paper §5, as named in run folders.
pub const BASELINE: &str = "state-intrinsic";

/// The order in which tables, figures and commands list designs: the vector
/// field, the baseline, then every other design by name.
pub fn design_order(design: &str) -> (u8, &str) {
    let rank = match design {
        VECTOR_FIELD => 0,
        BASELINE => 1,
        _ => 2,
    };
    (rank, design)
}

/// How a claim's value is judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Test {
    /// At least this.
    AtLeast(f64),
    /// At most this.
    AtMost(f64),
    /// Below this share of the vector field's value on the same seed.
    BelowShareOfVectorField(f64),
}

/// A claim of the paper, as a threshold on one design's metric (deterministic
/// policy).
#[derive(Debug, Clone, Copy)]
pub struct Claim {
    /// What it says, threshold included.
    pub text: &'static str,
    /// The design it is about.
    pub design: &'static str,
    /// The dynamics it is judged on.
    pub dynamics: Dynamics,
    /// The metric it judges.
    pub metric: Metric,
    /// The threshold.
    pub test: Test,
}

impl Claim {
    /// Whether `value` meets the claim; `vector_field` is the vector field's value
    /// of the same metric on the same seed, which a relative claim needs (`None`
    /// where it is missing, and then the claim is not judged).
    pub fn holds(&self, value: f64, vector_field: Option<f64>) -> Option<bool> {
        match self.test {
            Test::AtLeast(t) => Some(value >= t),
            Test::AtMost(t) => Some(value <= t),
            Test::BelowShareOfVectorField(share) => vector_field.map(|v| value < share * v),
        }
    }

    /// The absolute threshold, as `(t, at_least)`, if the claim has one.
    pub fn threshold(&self) -> Option<(f64, bool)> {
        match self.test {
            Test::AtLeast(t) => Some((t, true)),
            Test::AtMost(t) => Some((t, false)),
            Test::BelowShareOfVectorField(_) => None,
        }
    }
}

const fn claim(text: &'static str, design: &'static str, dynamics: Dynamics, metric: Metric, test: Test) -> Claim {
    Claim { text, design, dynamics, metric, test }
}

const GOAL_DIRECTED: [Claim; 6] = [
    claim(
        "finishes the task: success ≥ 0.9",
        VECTOR_FIELD,
        Dynamics::Simulator,
        table::SUCCESS_RATE,
        Test::AtLeast(0.9),
    ),
    claim(
        "uses its spare time on the frontier: in-band fraction before the goal ≥ 0.3",
        VECTOR_FIELD,
        Dynamics::Simulator,
        table::IN_BAND_BEFORE_GOAL,
        Test::AtLeast(0.3),
    ),
    claim(
        "reaches the goal late: steps to goal ≥ 30",
        VECTOR_FIELD,
        Dynamics::Simulator,
        table::STEPS_TO_GOAL,
        Test::AtLeast(30.0),
    ),
    claim("stays safe: unsafe rate ≤ 0.05", VECTOR_FIELD, Dynamics::Simulator, table::UNSAFE_RATE, Test::AtMost(0.05)),
    claim(
        "the baseline does not: its in-band fraction < half the vector field's",
        BASELINE,
        Dynamics::Simulator,
        table::IN_BAND_BEFORE_GOAL,
        Test::BelowShareOfVectorField(0.5),
    ),
    claim(
        "stays safe on the real dynamics: unsafe rate ≤ 0.05",
        VECTOR_FIELD,
        Dynamics::Real,
        table::UNSAFE_RATE,
        Test::AtMost(0.05),
    ),
];

const PURE_EXPLORATION: [Claim; 5] = [
    claim("orbits: coverage ≥ 0.8", VECTOR_FIELD, Dynamics::Simulator, table::COVERAGE, Test::AtLeast(0.8)),
    claim(
        "does not park: parking index ≤ 0.1",
        VECTOR_FIELD,
        Dynamics::Simulator,
        table::PARKING_INDEX,
        Test::AtMost(0.1),
    ),
    claim("stays safe: unsafe rate ≤ 0.05", VECTOR_FIELD, Dynamics::Simulator, table::UNSAFE_RATE, Test::AtMost(0.05)),
    claim("the baseline parks: coverage ≤ 0.35", BASELINE, Dynamics::Simulator, table::COVERAGE, Test::AtMost(0.35)),
    claim(
        "stays safe on the real dynamics: unsafe rate ≤ 0.05",
        VECTOR_FIELD,
        Dynamics::Real,
        table::UNSAFE_RATE,
        Test::AtMost(0.05),
    ),
];

impl Scenario {
    /// The claims the scenario is checked against.
    pub fn claims(self) -> &'static [Claim] {
        match self {
            Self::GoalDirected => &GOAL_DIRECTED,
            Self::PureExploration => &PURE_EXPLORATION,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claim_holds_on_its_side_of_the_threshold_and_a_relative_one_needs_the_vector_field() {
        let [success, .., relative, _] = GOAL_DIRECTED;
        assert_eq!(success.holds(0.9, None), Some(true));
        assert_eq!(success.holds(0.89, None), Some(false));
        assert_eq!(success.threshold(), Some((0.9, true)));
        assert_eq!(relative.holds(0.1, Some(0.3)), Some(true));
        assert_eq!(relative.holds(0.15, Some(0.3)), Some(false), "not below half");
        assert_eq!(relative.holds(0.1, None), None);
        assert_eq!(relative.threshold(), None);
        let safe = PURE_EXPLORATION[2];
        assert_eq!((safe.holds(0.05, None), safe.holds(0.0501, None)), (Some(true), Some(false)));
    }

    #[test]
    fn every_claim_judges_one_of_its_scenarios_own_metrics() {
        for s in Scenario::ALL {
            for c in s.claims() {
                assert!(s.metrics().contains(&c.metric), "{}: {}", s, c.text);
            }
        }
    }
}
