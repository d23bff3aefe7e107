//! `cargo xtask results RUNS --publish SET`: copies the finished runs under
//! `RUNS` into `docs/results/SET/`, keeping their layout
//! (`<scenario>/<design>/seed-<k>/`, or a frontier loop's `<task>/<design>/seed-<k>/`),
//! with only the files the tables and the comparison read:
//! [`PUBLISHED_FILES`]. Recordings, figures, datasets and the other checkpoints
//! stay in `runs/`: they are large and can be made again from the run.
//!
//! A run still training (no `summary.json`) or interrupted (`"interrupted": true`)
//! is left out and named. A seed the set already holds with the same files is
//! left as it is, so a sweep's seeds can be published as they finish. One that
//! holds other files is refused, all of them named before anything is copied,
//! unless `--force`; then each one is replaced only once its new copy is
//! complete, so a crash leaves either the old run or the new one, never a
//! mixture.

use std::path::{Component, Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The files of a run folder that are published, where the run has them: the
/// summary (required), the resolved config, the training curves, a frontier
/// loop's rounds, and the final temperature (for runs whose summary lacks it).
pub const PUBLISHED_FILES: [&str; 5] =
    ["summary.json", "config.json", "train_metrics.csv", "rounds.csv", "checkpoints/final/alpha.safetensors"];

/// What [`publish`] did.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct Published {
    /// The run folders written, relative to the set's folder.
    pub runs: Vec<PathBuf>,
    /// The run folders left out because they have not finished.
    pub unfinished: Vec<PathBuf>,
    /// The run folders the set already held with the same files.
    pub unchanged: Vec<PathBuf>,
}

/// Refuses a set name that is empty, absolute, climbs out of the results folder
/// or holds anything but letters, digits, `.`, `_`, `-` and `/`.
fn check_set(set: &str) -> Result<()> {
    let ok_chars = set.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '/'));
    let ok_parts = Path::new(set).components().all(|c| matches!(c, Component::Normal(_)));
    if set.is_empty() || !ok_chars || !ok_parts || set.ends_with('/') {
        bail!(
            "--publish: `{set}` is not a set name (expected a relative folder name such as `gd-reversed-w`, \
             of letters, digits, `.`, `_`, `-`, with `/` between parts)"
        );
    }
    Ok(())
}

/// Every run folder under `dir` (a folder named `seed-<k>`), sorted.
fn run_folders(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let entries = crate::sorted_entries(dir)?;
    for p in entries.into_iter().filter(|p| p.is_dir()) {
        let is_run = p
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("seed-"))
            .is_some_and(|k| k.parse::<u64>().is_ok());
        if is_run {
            out.push(p);
        } else {
            run_folders(&p, out)?;
        }
    }
    Ok(())
}

/// Whether the run folder holds a finished run's `summary.json`.
fn finished(run: &Path) -> Result<bool> {
    let path = run.join("summary.json");
    if !path.is_file() {
        return Ok(false);
    }
    let summary = crate::read_json(&path)?;
    Ok(summary.get("interrupted").and_then(serde_json::Value::as_bool) != Some(true))
}

/// Copies the finished runs under `from` into `results/set/`; see the module's
/// documentation.
pub fn publish(from: &Path, results: &Path, set: &str, force: bool) -> Result<Published> {
    check_set(set)?;
    if !from.is_dir() {
        bail!("RUNS {}: not a folder (expected the runs to publish, as <scenario>/<design>/seed-<k>/)", from.display());
    }
    let (from_abs, results_abs) = (std::path::absolute(from)?, std::path::absolute(results)?);
    if from_abs.starts_with(&results_abs) {
        bail!(
            "RUNS {}: already under {}; --publish copies runs from a runs/ folder into it",
            from.display(),
            results.display()
        );
    }
    let mut folders = Vec::new();
    run_folders(from, &mut folders)?;
    let mut done = Published::default();
    let mut ready = Vec::new();
    for run in folders {
        let rel = run.strip_prefix(from).expect("found under from").to_path_buf();
        if finished(&run)? {
            ready.push(rel);
        } else {
            done.unfinished.push(rel);
        }
    }
    if ready.is_empty() {
        bail!(
            "RUNS {}: no finished run (a `seed-<k>/` folder with a summary.json) to publish{}",
            from.display(),
            if done.unfinished.is_empty() { String::new() } else { format!("; {} unfinished", done.unfinished.len()) }
        );
    }
    let dest = results.join(set);
    let (mut todo, mut taken) = (Vec::new(), Vec::new());
    for rel in ready {
        if !dest.join(&rel).exists() {
            todo.push(rel);
        } else if same_files(&from.join(&rel), &dest.join(&rel))? {
            done.unchanged.push(rel);
        } else {
            taken.push(dest.join(&rel).display().to_string());
            todo.push(rel);
        }
    }
    if !taken.is_empty() && !force {
        bail!("already published with other files (pass --force to replace them): {}", taken.join(", "));
    }
    for rel in todo {
        copy_run(&from.join(&rel), &dest.join(&rel))?;
        done.runs.push(rel);
    }
    Ok(done)
}

/// Whether the published folder `to` holds exactly the files of `from` that
/// are published, with the same bytes.
fn same_files(from: &Path, to: &Path) -> Result<bool> {
    for file in PUBLISHED_FILES {
        let read = |p: PathBuf| -> Result<Option<Vec<u8>>> {
            match std::fs::read(&p) {
                Ok(bytes) => Ok(Some(bytes)),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(e) => Err(e).with_context(|| format!("cannot read {}", p.display())),
            }
        };
        if read(from.join(file))? != read(to.join(file))? {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Copies one run's published files into a temporary folder beside `to`, then
/// puts it in `to`'s place (moving an old `to` aside first, and removing it once
/// the new one is in place).
fn copy_run(from: &Path, to: &Path) -> Result<()> {
    let parent = to.parent().expect("a run folder has a parent");
    std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    let name = to.file_name().expect("a run folder has a name").to_string_lossy().into_owned();
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}.publishing-"))
        .tempdir_in(parent)
        .with_context(|| format!("cannot create a temporary folder in {}", parent.display()))?;
    for file in PUBLISHED_FILES {
        let src = from.join(file);
        if !src.is_file() {
            continue;
        }
        let dst = tmp.path().join(file);
        std::fs::create_dir_all(dst.parent().expect("a file has a parent"))?;
        std::fs::copy(&src, &dst).with_context(|| format!("cannot copy {} to {}", src.display(), dst.display()))?;
    }
    let old = parent.join(format!(".{name}.replaced"));
    if to.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).with_context(|| format!("cannot remove {}", old.display()))?;
        }
        std::fs::rename(to, &old).with_context(|| format!("cannot move {} aside", to.display()))?;
    }
    let tmp = tmp.keep();
    std::fs::rename(&tmp, to).with_context(|| format!("cannot move {} to {}", tmp.display(), to.display()))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).with_context(|| format!("cannot remove {}", old.display()))?;
    }
    Ok(())
}

/// `cargo xtask results RUNS --publish SET [--force]`, into `docs/results`.
pub fn main(from: &Path, set: &str, force: bool) -> Result<()> {
    let results = crate::root().join("docs").join("results");
    let done = publish(from, &results, set, force)?;
    for rel in &done.unfinished {
        eprintln!("left out, not finished: {}", from.join(rel).display());
    }
    for rel in &done.unchanged {
        println!("already published, unchanged: {}", results.join(set).join(rel).display());
    }
    for rel in &done.runs {
        println!("published {}", results.join(set).join(rel).display());
    }
    println!(
        "{} runs published in docs/results/{set}/. Their tables appear in docs/results.md under a line \
         `<!-- cargo xtask results: {set}/<scenario> -->` once `cargo xtask results --write docs/results.md` runs.",
        done.runs.len()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(dir: &Path, rel: &str, summary: &str) {
        let d = dir.join(rel);
        std::fs::create_dir_all(d.join("checkpoints/final")).unwrap();
        std::fs::create_dir_all(d.join("figures")).unwrap();
        std::fs::write(d.join("summary.json"), summary).unwrap();
        std::fs::write(d.join("config.json"), "{}").unwrap();
        std::fs::write(d.join("train_metrics.csv"), "updates\n1\n").unwrap();
        std::fs::write(d.join("checkpoints/final/alpha.safetensors"), b"a").unwrap();
        std::fs::write(d.join("checkpoints/final/actor.safetensors"), b"big").unwrap();
        std::fs::write(d.join("recording.rrd"), b"big").unwrap();
        std::fs::write(d.join("figures/visitation.png"), b"png").unwrap();
    }

    fn files(dir: &Path) -> Vec<String> {
        let mut out = Vec::new();
        for e in walk(dir) {
            out.push(e.strip_prefix(dir).unwrap().display().to_string());
        }
        out.sort();
        out
    }

    fn walk(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() { out.extend(walk(&p)) } else { out.push(p) }
        }
        out
    }

    #[test]
    fn only_finished_runs_and_only_the_read_files_are_published() {
        let tmp = tempfile::tempdir().unwrap();
        let (from, results) = (tmp.path().join("runs"), tmp.path().join("results"));
        run(&from, "goal-directed/vector-field/seed-100", r#"{"a": 1}"#);
        run(&from, "goal-directed/vector-field/seed-101", r#"{"interrupted": true}"#);
        std::fs::create_dir_all(from.join("goal-directed/vector-field/seed-102/checkpoints")).unwrap();
        std::fs::create_dir_all(from.join("configs")).unwrap();
        let done = publish(&from, &results, "gd-x", false).unwrap();
        assert_eq!(done.runs, [PathBuf::from("goal-directed/vector-field/seed-100")]);
        assert_eq!(
            done.unfinished,
            [
                PathBuf::from("goal-directed/vector-field/seed-101"),
                PathBuf::from("goal-directed/vector-field/seed-102")
            ]
        );
        let seed = "gd-x/goal-directed/vector-field/seed-100";
        assert_eq!(
            files(&results),
            [
                format!("{seed}/checkpoints/final/alpha.safetensors"),
                format!("{seed}/config.json"),
                format!("{seed}/summary.json"),
                format!("{seed}/train_metrics.csv"),
            ]
        );
        assert_eq!(std::fs::read_to_string(results.join(seed).join("summary.json")).unwrap(), r#"{"a": 1}"#);
    }

    #[test]
    fn a_published_seed_is_replaced_only_with_force() {
        let tmp = tempfile::tempdir().unwrap();
        let (from, results) = (tmp.path().join("runs"), tmp.path().join("results"));
        run(&from, "pure-exploration/count/seed-0", r#"{"v": "new"}"#);
        run(&from, "pure-exploration/count/seed-1", r#"{"v": "new"}"#);
        let old = results.join("s/pure-exploration/count/seed-1");
        std::fs::create_dir_all(&old).unwrap();
        std::fs::write(old.join("summary.json"), r#"{"v": "old"}"#).unwrap();
        std::fs::write(old.join("notes.txt"), "mine").unwrap();
        let e = publish(&from, &results, "s", false).unwrap_err().to_string();
        assert!(e.contains("--force") && e.contains("seed-1"), "{e}");
        assert!(!e.contains("seed-0"), "{e}");
        // Nothing was copied: the refusal comes before any work.
        assert!(!results.join("s/pure-exploration/count/seed-0").exists());
        assert!(old.join("notes.txt").exists());
        publish(&from, &results, "s", true).unwrap();
        assert_eq!(std::fs::read_to_string(old.join("summary.json")).unwrap(), r#"{"v": "new"}"#);
        assert!(!old.join("notes.txt").exists());
        // No temporary or set-aside folder is left beside the runs.
        let mut names: Vec<String> = std::fs::read_dir(results.join("s/pure-exploration/count"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["seed-0", "seed-1"]);
    }

    #[test]
    fn a_seed_published_with_the_same_files_is_left_as_it_is() {
        let tmp = tempfile::tempdir().unwrap();
        let (from, results) = (tmp.path().join("runs"), tmp.path().join("results"));
        run(&from, "goal-directed/smm/seed-100", r#"{"v": 1}"#);
        assert_eq!(publish(&from, &results, "s", false).unwrap().runs.len(), 1);
        // The sweep's next seeds finish: publishing again adds them, keeps the first.
        run(&from, "goal-directed/smm/seed-101", r#"{"v": 2}"#);
        let done = publish(&from, &results, "s", false).unwrap();
        assert_eq!(done.runs, [PathBuf::from("goal-directed/smm/seed-101")]);
        assert_eq!(done.unchanged, [PathBuf::from("goal-directed/smm/seed-100")]);
        // A published file that differs is not "the same".
        std::fs::write(from.join("goal-directed/smm/seed-100/train_metrics.csv"), "updates\n2\n").unwrap();
        let e = publish(&from, &results, "s", false).unwrap_err().to_string();
        assert!(e.contains("seed-100") && !e.contains("seed-101"), "{e}");
    }

    #[test]
    fn bad_arguments_are_named() {
        let tmp = tempfile::tempdir().unwrap();
        let (from, results) = (tmp.path().join("runs"), tmp.path().join("results"));
        for set in ["", "../out", "/abs", "a b", "x/"] {
            let e = publish(&from, &results, set, false).unwrap_err().to_string();
            assert!(e.starts_with("--publish:"), "{set:?}: {e}");
        }
        let e = publish(&from, &results, "s", false).unwrap_err().to_string();
        assert!(e.starts_with("RUNS") && e.contains("not a folder"), "{e}");
        std::fs::create_dir_all(from.join("goal-directed/apt/seed-3")).unwrap();
        let e = publish(&from, &results, "s", false).unwrap_err().to_string();
        assert!(e.contains("no finished run") && e.contains("1 unfinished"), "{e}");
        std::fs::create_dir_all(results.join("default")).unwrap();
        let e = publish(&results.join("default"), &results, "s", false).unwrap_err().to_string();
        assert!(e.contains("already under"), "{e}");
    }
}
