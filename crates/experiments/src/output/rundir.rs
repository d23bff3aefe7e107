//! A run's directory: where each file goes, and the one way every file gets
//! there. A file is written under a temporary name in its own folder, synced to
//! disk, and renamed into place (`metrics::files`, which `cargo xtask` writes
//! through too); a folder (a checkpoint) is filled under a temporary name and
//! swapped with the old one in a single step. So a file that
//! exists under its own name is complete, and a kill at any instant leaves the
//! previous version or the new one, never neither.
//!
//! ```text
//! <dir>/config.json            the resolved run config
//! <dir>/train_metrics.csv      the frozen policy's metrics at every training evaluation
//! <dir>/eval/trajectories.csv  every evaluation transition
//! <dir>/summary.json           the final summaries
//! <dir>/checkpoints/latest/    the learner at the last evaluation (while training, or after a stop)
//! <dir>/checkpoints/final/     the learner at the end
//! <dir>/recording.rrd          the Rerun recording
//! <dir>/figures/*.png          the figures
//! ```

use std::fs::File;
use std::path::{Path, PathBuf};

use metrics::files::{parent, sync_dir};
pub use metrics::files::{persist, temporary_next_to, write_atomic};

use crate::error::RunError;

/// The layout of one run's directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The layout of the run directory `root`, which need not exist.
    pub fn at(root: &Path) -> Self {
        Self { root: root.to_path_buf() }
    }

    /// Creates `root` and its sub-folders (existing ones are kept).
    pub fn create(root: &Path) -> Result<Self, RunError> {
        for sub in ["eval", "figures", "checkpoints"] {
            let d = root.join(sub);
            std::fs::create_dir_all(&d).map_err(|e| RunError::io(&d, e))?;
        }
        Ok(Self { root: root.to_path_buf() })
    }

    /// Removes what a killed process left under temporary names (a file or a
    /// checkpoint folder being written: names that start with `.`), which is
    /// incomplete by definition.
    pub fn remove_temporaries(&self) -> Result<(), RunError> {
        for sub in ["", "eval", "figures", "checkpoints"] {
            let d = self.root.join(sub);
            for entry in std::fs::read_dir(&d).map_err(|e| RunError::io(&d, e))? {
                let path = entry.map_err(|e| RunError::io(&d, e))?.path();
                if !path.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')) {
                    continue;
                }
                let removed = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
                removed.map_err(|e| RunError::io(&path, e))?;
            }
        }
        Ok(())
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `config.json`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.json")
    }

    /// `train_metrics.csv`.
    pub fn train_metrics(&self) -> PathBuf {
        self.root.join("train_metrics.csv")
    }

    /// `eval/trajectories.csv`.
    pub fn trajectories(&self) -> PathBuf {
        self.root.join("eval").join("trajectories.csv")
    }

    /// `summary.json`.
    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }

    /// `checkpoints/<name>/`.
    pub fn checkpoint(&self, name: &str) -> PathBuf {
        self.root.join("checkpoints").join(name)
    }

    /// `recording.rrd`.
    pub fn recording(&self) -> PathBuf {
        self.root.join("recording.rrd")
    }

    /// `figures/<name>`.
    pub fn figure(&self, name: &str) -> PathBuf {
        self.root.join("figures").join(name)
    }

    /// The files a finished run owns besides `summary.json` (which is written
    /// after all of them) and its final checkpoint (which its manifest checks):
    /// [`metrics::files::FINISHED_RUN_FILES`] under this folder.
    pub fn finished_files(&self) -> Vec<PathBuf> {
        metrics::files::FINISHED_RUN_FILES.iter().map(|f| self.root.join(f)).collect()
    }
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned())
}

/// Makes `path` atomically with `make`, which writes the file at the temporary
/// path it is given (for writers that want a path, such as the PNG encoder).
pub fn write_with(path: &Path, make: impl FnOnce(&Path) -> Result<(), RunError>) -> Result<(), RunError> {
    let tmp = temporary_next_to(path)?;
    make(&tmp)?;
    Ok(persist(tmp, path)?)
}

/// Replaces the folder `path` with one that `make` fills (at the temporary path it
/// is given). On Linux the new folder and the old one are exchanged in one
/// `renameat2(RENAME_EXCHANGE)`, so `path` always holds a complete version;
/// elsewhere the old folder is moved aside first.
pub fn replace_dir(path: &Path, make: impl FnOnce(&Path) -> Result<(), RunError>) -> Result<(), RunError> {
    let dir = parent(path);
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{}.", file_name(path)))
        .tempdir_in(dir)
        .map_err(|e| RunError::io(dir, e))?;
    make(tmp.path())?;
    for entry in std::fs::read_dir(tmp.path()).map_err(|e| RunError::io(tmp.path(), e))? {
        let file = entry.map_err(|e| RunError::io(tmp.path(), e))?.path();
        if file.is_file() {
            File::open(&file).and_then(|f| f.sync_all()).map_err(|e| RunError::io(&file, e))?;
        }
    }
    sync_dir(tmp.path())?;
    if path.exists() {
        exchange(tmp.path(), path)?;
        // `tmp` now names the old version, which its drop deletes.
    } else {
        let new = tmp.keep();
        std::fs::rename(&new, path).map_err(|e| RunError::io(path, e))?;
    }
    Ok(sync_dir(dir)?)
}

/// Swaps the folders `a` and `b`: in one step on Linux (`renameat2` with
/// `RENAME_EXCHANGE`), through a third name elsewhere.
#[cfg(target_os = "linux")]
pub fn exchange(a: &Path, b: &Path) -> Result<(), RunError> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE).map_err(|e| RunError::io(b, e.into()))
}

/// Swaps the folders `a` and `b`: in one step on Linux (`renameat2` with
/// `RENAME_EXCHANGE`), through a third name elsewhere.
#[cfg(not(target_os = "linux"))]
pub fn exchange(a: &Path, b: &Path) -> Result<(), RunError> {
    let aside = parent(b).join(format!(".{}.old", file_name(b)));
    std::fs::rename(b, &aside).map_err(|e| RunError::io(b, e))?;
    std::fs::rename(a, b).map_err(|e| RunError::io(b, e))?;
    std::fs::rename(&aside, a).map_err(|e| RunError::io(a, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_writer_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("figure.png");
        write_atomic(&path, "old").unwrap();
        let r = write_with(&path, |tmp| {
            std::fs::write(tmp, "half").unwrap();
            Err(RunError::Figure("out of ink".into()))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_folder_is_replaced_in_one_step() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("latest");
        replace_dir(&path, |d| std::fs::write(d.join("a"), "1").map_err(|e| RunError::io(d, e))).unwrap();
        replace_dir(&path, |d| std::fs::write(d.join("b"), "2").map_err(|e| RunError::io(d, e))).unwrap();
        let names: Vec<_> = std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["b"]);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "the old version is gone");
        // A failure while filling keeps the old folder as it was.
        let r = replace_dir(&path, |_| Err(RunError::Figure("no".into())));
        assert!(r.is_err());
        assert!(path.join("b").is_file());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
