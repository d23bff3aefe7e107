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
//! time.json                               the wall time of the work kept, over every process so far
//! manifest.json                           every other file's size and SHA-256, written last
//! ```
//!
//! A checkpoint is written into a fresh folder and swapped in whole
//! ([`crate::output::rundir::replace_dir`]): the folder under its own name is always a
//! complete checkpoint. What can still happen to it afterwards — a file deleted,
//! cut short or changed by hand, a disk error — is caught by the manifest, which
//! [`load`] checks before it reads anything else: a checkpoint that differs from its
//! manifest is an error naming the file, never a silently different run.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;
use std::time::Duration;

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

/// The contents of `time.json`: how long the work this checkpoint keeps took,
/// over every process that worked on the run. It is apart from `state.json`,
/// which holds only what the run's numbers depend on, so that file is the same
/// on every machine and at every speed.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Time {
    wall_time_s: f64,
}

/// The manifest's name in a checkpoint folder.
pub const MANIFEST: &str = "manifest.json";

/// The contents of `manifest.json`: every file of the checkpoint, by name.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    files: BTreeMap<String, FileEntry>,
}

/// One file's size and SHA-256 (lower-case hex).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FileEntry {
    bytes: u64,
    sha256: String,
}

impl FileEntry {
    /// How the file at `path` (called `name`) differs from this entry, which
    /// `record` holds: `None` when it is the file that was written. An I/O error
    /// other than a missing file is an error.
    pub(crate) fn differs(&self, path: &Path, name: &str, record: &str) -> Result<Option<String>, RunError> {
        let got = match describe(path) {
            Ok(got) => got,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Some(format!("{name} is missing"))),
            Err(e) => return Err(RunError::io(path, e)),
        };
        Ok(if got.bytes != self.bytes {
            Some(format!("{name} has {} bytes where {record} says {} (cut short or changed)", got.bytes, self.bytes))
        } else if got.sha256 != self.sha256 {
            Some(format!("{name} has changed since it was written (its SHA-256 differs from the one {record} records)"))
        } else {
            None
        })
    }
}

/// The size and hash of the file at `path`.
pub(crate) fn describe(path: &Path) -> std::io::Result<FileEntry> {
    use sha2::Digest;
    let mut file = std::fs::File::open(path)?;
    let mut hasher = sha2::Sha256::new();
    let mut buffer = vec![0u8; 1 << 20];
    let mut bytes = 0u64;
    loop {
        let n = file.read(&mut buffer)?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
        bytes += n as u64;
    }
    let sha256 = hasher.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok(FileEntry { bytes, sha256 })
}

/// Writes `dir`'s manifest, listing every file now in it.
fn write_manifest(dir: &Path) -> Result<(), RunError> {
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(dir).map_err(|e| RunError::io(dir, e))? {
        let path = entry.map_err(|e| RunError::io(dir, e))?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name != MANIFEST && path.is_file() {
            files.insert(name, describe(&path).map_err(|e| RunError::io(&path, e))?);
        }
    }
    let path = dir.join(MANIFEST);
    std::fs::write(&path, serde_json::to_vec_pretty(&Manifest { files })?).map_err(|e| RunError::io(&path, e))
}

/// Checks that the checkpoint folder `dir` holds every file its manifest lists,
/// each with the size and hash it was written with.
pub fn verify(dir: &Path) -> Result<(), RunError> {
    let broken = |problem: String| RunError::Checkpoint { dir: dir.to_path_buf(), problem };
    let path = dir.join(MANIFEST);
    let text = match std::fs::read(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(broken(format!(
                "{MANIFEST} is missing (the folder is not a whole checkpoint, or a frontier older than the manifest wrote it)"
            )));
        }
        Err(e) => return Err(RunError::io(&path, e)),
    };
    let manifest: Manifest = metrics::files::parse_json(&String::from_utf8_lossy(&text))
        .and_then(serde_json::from_value)
        .map_err(|e| broken(format!("{MANIFEST} is not a checkpoint manifest ({e})")))?;
    if manifest.files.is_empty() {
        return Err(broken(format!("{MANIFEST} lists no files")));
    }
    for (name, want) in &manifest.files {
        if Path::new(name).file_name().is_none_or(|n| n != name.as_str()) || name == MANIFEST {
            return Err(broken(format!("{MANIFEST} lists {name:?}, which is not a file of the folder")));
        }
        if let Some(problem) = want.differs(&dir.join(name), name, MANIFEST)? {
            return Err(broken(problem));
        }
    }
    Ok(())
}

/// Replaces the checkpoint folder `dir` with `snapshot`, the recording's
/// `history` and the run's `wall_time` so far, in one step.
pub fn save(dir: &Path, snapshot: &Snapshot<'_>, history: &RecordHistory, wall_time: Duration) -> Result<(), RunError> {
    replace_dir(dir, |tmp| {
        snapshot.sac.save_agent(snapshot.agent, tmp)?;
        snapshot.replay.save(tmp)?;
        let state = StateRef { envs: &snapshot.envs, driver: snapshot.state, recording: history };
        let path = tmp.join("state.json");
        std::fs::write(&path, serde_json::to_vec(&state)?).map_err(|e| RunError::io(&path, e))?;
        let path = tmp.join("time.json");
        let time = Time { wall_time_s: wall_time.as_secs_f64() };
        std::fs::write(&path, serde_json::to_vec(&time)?).map_err(|e| RunError::io(&path, e))?;
        write_manifest(tmp)
    })
}

/// Loads a checkpoint written by [`save`], its learner onto `device`, once its
/// files are checked against its manifest ([`verify`]).
pub fn load(dir: &Path, device: tch::Device) -> Result<(Resume, RecordHistory), RunError> {
    verify(dir)?;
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
    // A checkpoint written before `time.json` existed records no time.
    let path = dir.join("time.json");
    let wall_time = match std::fs::read(&path) {
        Ok(text) => {
            let time: Time = serde_json::from_slice(&text)
                .map_err(|e| RunError::Record(format!("{} is not a checkpoint's time record ({e})", path.display())))?;
            Duration::try_from_secs_f64(time.wall_time_s).map_err(|e| {
                RunError::Record(format!("{} holds the wall time {} ({e})", path.display(), time.wall_time_s))
            })?
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Duration::ZERO,
        Err(e) => return Err(RunError::io(&path, e)),
    };
    Ok((Resume { sac, replay, envs: state.envs, state: state.driver, wall_time }, state.recording))
}
