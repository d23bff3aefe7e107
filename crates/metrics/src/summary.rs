//! `summary.json`, the last file a run writes: a typed [`RunSummary`] that the run
//! writes and every tool reads back, or the [`Interrupted`] note of a run that was
//! stopped before its end.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::episode::Summary;

/// The dynamics a frozen policy was evaluated on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dynamics {
    /// The simulator the policy was trained in.
    Simulator,
    /// The "real" dynamics, whose gap from the simulator `U` bounds.
    Real,
}

impl Dynamics {
    /// Both, in the order a run evaluates them.
    pub const ALL: [Self; 2] = [Self::Simulator, Self::Real];

    /// Its name in files and entity paths: `simulator`, `real`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Simulator => "simulator",
            Self::Real => "real",
        }
    }
}

/// How the frozen policy chose its actions in an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Policy {
    /// The actor's mode (its deterministic action): what the claims judge.
    Deterministic,
    /// Actions sampled from the actor.
    Sampled,
}

/// The final evaluations of a policy on both dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnBothDynamics {
    /// On the "real" dynamics.
    pub real: Summary,
    /// On the simulator.
    pub simulator: Summary,
}

impl OnBothDynamics {
    /// The evaluation on `dynamics`.
    pub fn on(&self, dynamics: Dynamics) -> &Summary {
        match dynamics {
            Dynamics::Simulator => &self.simulator,
            Dynamics::Real => &self.real,
        }
    }
}

/// What a finished run reports (its `summary.json`). The fields are in the
/// file's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSummary {
    /// The final temperature `α` (absent in runs made before it was written here;
    /// their final checkpoint has it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Environment transitions of training.
    pub env_steps: u64,
    /// The deterministic policy on the "real" dynamics.
    pub real: Summary,
    /// The deterministic policy on the simulator.
    pub simulator: Summary,
    /// The policy with sampled actions, on both dynamics.
    pub stochastic: OnBothDynamics,
    /// Gradient updates of training.
    pub updates: u64,
    /// Wall time of the run, in seconds.
    pub wall_time_s: f64,
}

impl RunSummary {
    /// The evaluation of `policy` on `dynamics`.
    pub fn evaluation(&self, policy: Policy, dynamics: Dynamics) -> &Summary {
        match (policy, dynamics) {
            (Policy::Deterministic, Dynamics::Simulator) => &self.simulator,
            (Policy::Deterministic, Dynamics::Real) => &self.real,
            (Policy::Sampled, d) => self.stochastic.on(d),
        }
    }
}

/// What a run stopped before its end (Ctrl-C, SIGTERM) leaves as its
/// `summary.json`, so that no tool takes it for a finished one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interrupted {
    /// Always `true`: the key that tells this note from a summary.
    pub interrupted: bool,
    /// Gradient updates when it stopped.
    pub updates: u64,
    /// Environment transitions when it stopped.
    pub env_steps: u64,
    /// Wall time until it stopped, in seconds.
    pub wall_time_s: f64,
}

/// A run's `summary.json`: the summary of a finished run, or the note of an
/// interrupted one.
#[derive(Debug, Clone, PartialEq)]
pub enum SummaryFile {
    /// The run finished (boxed: a summary is ten times the size of the note).
    Finished(Box<RunSummary>),
    /// The run was stopped; `--resume` continues it.
    Interrupted(Interrupted),
}

/// A `summary.json` that cannot be read as one.
#[derive(Debug, thiserror::Error)]
pub enum SummaryError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a run summary.
    #[error("{path}: not a run summary: {problem}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong, from the parser (the field and line).
        problem: String,
    },
}

impl SummaryFile {
    /// Parses a `summary.json`'s text; `path` names it in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, SummaryError> {
        let format = |e: serde_json::Error| SummaryError::Format { path: path.into(), problem: e.to_string() };
        let value: serde_json::Value = serde_json::from_str(text).map_err(format)?;
        if value.get("interrupted").is_some() {
            serde_json::from_value(value).map(Self::Interrupted).map_err(format)
        } else {
            // From the text, not the value: the parser's error then names the line.
            serde_json::from_str(text).map(|s| Self::Finished(Box::new(s))).map_err(format)
        }
    }

    /// Reads the `summary.json` at `path`.
    pub fn read(path: &Path) -> Result<Self, SummaryError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SummaryError::Io { path: name.clone(), source })?;
        Self::from_json(&text, &name)
    }

    /// The file's text: pretty JSON with every object's keys in alphabetical order.
    pub fn to_json(&self) -> String {
        let value = match self {
            Self::Finished(s) => serde_json::to_value(s),
            Self::Interrupted(i) => serde_json::to_value(i),
        }
        .expect("a summary is plain data");
        // Through a `Value`, whose objects keep their keys sorted.
        serde_json::to_string_pretty(&value).expect("a JSON value prints")
    }

    /// The summary, if the run finished.
    pub fn finished(&self) -> Option<&RunSummary> {
        match self {
            Self::Finished(s) => Some(s),
            Self::Interrupted(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::summarize;

    fn finished() -> RunSummary {
        let s = summarize(&[]);
        RunSummary {
            alpha: Some(0.25),
            env_steps: 480,
            real: s,
            simulator: Summary { coverage: 0.5, ..s },
            stochastic: OnBothDynamics { real: s, simulator: s },
            updates: 100,
            wall_time_s: 1.5,
        }
    }

    #[test]
    fn a_summary_reads_back_as_it_was_written_with_sorted_keys() {
        let file = SummaryFile::Finished(Box::new(finished()));
        let text = file.to_json();
        assert_eq!(SummaryFile::from_json(&text, "s.json").unwrap(), file);
        let keys: Vec<&str> =
            text.lines().filter(|l| l.starts_with("  \"")).map(|l| l.split('"').nth(1).unwrap()).collect();
        assert_eq!(keys, ["alpha", "env_steps", "real", "simulator", "stochastic", "updates", "wall_time_s"]);
        assert!(text.contains("\"coverage\": 0.5") && text.contains("\"parking_index\": null"), "{text}");
        assert_eq!(file.finished().unwrap().evaluation(Policy::Deterministic, Dynamics::Simulator).coverage, 0.5);
    }

    #[test]
    fn an_interrupted_run_is_told_from_a_finished_one() {
        let note =
            SummaryFile::Interrupted(Interrupted { interrupted: true, updates: 3, env_steps: 40, wall_time_s: 0.1 });
        assert_eq!(SummaryFile::from_json(&note.to_json(), "s.json").unwrap(), note);
        assert!(note.finished().is_none());
    }

    #[test]
    fn a_file_that_is_not_a_summary_is_named_with_its_problem() {
        let mut v = serde_json::to_value(finished()).unwrap();
        v["simulator"].as_object_mut().unwrap().remove("coverage");
        let e = SummaryFile::from_json(&v.to_string(), "runs/x/summary.json").unwrap_err().to_string();
        assert!(e.contains("runs/x/summary.json") && e.contains("coverage"), "{e}");
        let e = SummaryFile::from_json("{\"updates\": 1, \"extra\": 2}", "s.json").unwrap_err().to_string();
        assert!(e.contains("not a run summary"), "{e}");
        let e = SummaryFile::read(Path::new("/nonexistent/summary.json")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/summary.json"), "{e}");
    }
}
