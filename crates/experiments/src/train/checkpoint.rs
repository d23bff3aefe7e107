//! A run's checkpoint folder: everything a run needs to continue exactly where it
//! was (`docs/design.md`, "Checkpoints and resume").
//!
//! ```text
//! actor|critic|target|alpha.safetensors   the networks and log α
//! actor|critic|alpha.adam.safetensors     the optimisers' moments
//! sac.json                                the learner's config and counters (updates, sampled actions)
//! replay.safetensors, replay.json         the replay buffer, its position and its sampling stream
//! state.json                              the environments (positions, times, random streams, running
//!                                         episode statistics), the driver (step, curve, warm-up stream,
//!                                         statistics since the last report) and the recording's history
//! ```
//!
//! A checkpoint is written into a fresh folder and swapped in whole
//! ([`crate::output::rundir::replace_dir`]): the folder under its own name is always a
//! complete checkpoint.

use std::path::Path;

use boxworld::BatchState;
use sac_flow::{ReplayBuffer, Sac};
use serde::{Deserialize, Serialize};

use crate::error::RunError;
use crate::output::record::RecordHistory;
use crate::output::rundir::replace_dir;
use crate::train::{LoopState, Resume, Snapshot};

/// The contents of `state.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    envs: BatchState,
    driver: LoopState,
    recording: RecordHistory,
}

/// Borrowed, for writing.
#[derive(Serialize)]
struct StateRef<'a> {
    envs: &'a BatchState,
    driver: &'a LoopState,
    recording: &'a RecordHistory,
}

/// Replaces the checkpoint folder `dir` with `snapshot` and the recording's
/// `history`, in one step.
pub fn save(dir: &Path, snapshot: &Snapshot<'_>, history: &RecordHistory) -> Result<(), RunError> {
    replace_dir(dir, |tmp| {
        snapshot.sac.save_agent(snapshot.agent, tmp)?;
        snapshot.replay.save(tmp)?;
        let state = StateRef { envs: &snapshot.envs, driver: snapshot.state, recording: history };
        let path = tmp.join("state.json");
        std::fs::write(&path, serde_json::to_vec(&state)?).map_err(|e| RunError::io(&path, e))
    })
}

/// Loads a checkpoint written by [`save`], its learner onto `device`.
pub fn load(dir: &Path, device: tch::Device) -> Result<(Resume, RecordHistory), RunError> {
    let sac = Sac::load(dir, device)?;
    let replay = ReplayBuffer::load(dir)?;
    let path = dir.join("state.json");
    let text = std::fs::read(&path).map_err(|e| RunError::io(&path, e))?;
    let state: State = serde_json::from_slice(&text).map_err(|e| {
        RunError::Record(format!(
            "{} is not a frontier checkpoint state ({e}); the checkpoint cannot be continued",
            path.display()
        ))
    })?;
    Ok((Resume { sac, replay, envs: state.envs, state: state.driver }, state.recording))
}

/// Whether `dir` holds a checkpoint that [`load`] can continue (older checkpoints
/// held only the learner).
pub fn is_resumable(dir: &Path) -> bool {
    dir.join("state.json").is_file()
}
