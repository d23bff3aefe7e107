//! `cargo xtask sweep SWEEP.json`: a grid of config overlays × reward designs ×
//! seeds, expanded into a numbered task list that is the same on every machine, and
//! run locally (a number of workers) or as a Slurm job array.
//!
//! Every task is one `frontier-reproduce` run (one design, one seed, one thread)
//! into `<out>/<overlay>/<scenario>/<design>/seed-<k>/`, the layout `cargo xtask
//! results <out>` tabulates (each overlay is a set). A task whose run directory
//! holds a finished `summary.json` and every other file a finished run owns is
//! skipped; any other is resumed (from its latest checkpoint, or, for a finished
//! run that lost a file, from its final one, which makes the file again). So a sweep can be started again after any failure, and a
//! Slurm array task that is requeued does no work twice.

use std::collections::VecDeque;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use metrics::files::merge;
use serde::Deserialize;
use serde_json::{Map, Value};

use crate::{cargo_with_libtorch, release_binary, root, run};

/// A sweep file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// The scenario: a folder of the profile (`pure-exploration`, `goal-directed`).
    pub scenario: String,
    /// The config profile the overlays apply to.
    #[serde(default = "default_profile")]
    pub profile: String,
    /// The reward designs to run (`vector-field`, `state-intrinsic`).
    pub designs: Vec<String>,
    /// Seeds per overlay and design: `first_seed, …, first_seed + seeds − 1`.
    pub seeds: u64,
    /// The first seed.
    #[serde(default)]
    pub first_seed: u64,
    /// Seeds each task trains as one batch (`frontier-reproduce --seeds K`):
    /// each seed gets the numbers it has alone, in less time than K tasks of
    /// one seed. A design's last task holds what is left.
    #[serde(default = "one_seed")]
    pub seeds_per_task: u64,
    /// Applied to every task, before its overlay (for example a shorter `train`).
    #[serde(default = "empty_object")]
    pub set: Value,
    /// The grid's first axis; one overlay with an empty `set` when omitted.
    #[serde(default = "one_overlay")]
    pub overlays: Vec<Overlay>,
    /// Where the runs go, relative to the current folder like every output of
    /// `cargo xtask` (default: `runs/sweeps/<file stem>`; `--out` overrides it).
    pub out: Option<PathBuf>,
    /// The configs folder the profile is read from, relative to the sweep file
    /// (default: the repository's `configs/`).
    pub configs: Option<PathBuf>,
}

/// One value of the grid's first axis: a named change to the profile's configs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overlay {
    /// Its folder name under `out` (letters, digits, `.`, `_`, `-`).
    pub name: String,
    /// Merged into the configs: `shaping`, `bonus` and `constraint` into each design's file,
    /// the other sections (`oracle`, `env`, `learner`, `train`, `record`) into
    /// `scenario.json`.
    #[serde(default = "empty_object")]
    pub set: Value,
}

fn one_seed() -> u64 {
    1
}

fn default_profile() -> String {
    "default".into()
}

fn empty_object() -> Value {
    Value::Object(Map::new())
}

fn one_overlay() -> Vec<Overlay> {
    vec![Overlay { name: "base".into(), set: empty_object() }]
}

/// The config sections an overlay may set.
const SECTIONS: [&str; 8] = ["oracle", "shaping", "bonus", "constraint", "env", "learner", "train", "record"];

/// The sections that belong to a design (its file), not to the scenario.
const DESIGN_SECTIONS: [&str; 3] = ["shaping", "bonus", "constraint"];

/// One batch of runs of the grid: one design and overlay, consecutive seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// Its number: overlays outermost, then designs, then seeds.
    pub id: usize,
    /// Index into the sweep's overlays.
    pub overlay: usize,
    /// The reward design.
    pub design: String,
    /// The first seed.
    pub seed: u64,
    /// How many seeds, from `seed` on.
    pub seeds: u64,
}

/// Where a task stands, from its run directories.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Every run with a finished `summary.json` and every file a finished run
    /// owns: skipped.
    Done,
    /// Any other run directory: the task is run again, which resumes what was
    /// started and keeps what is finished.
    Started,
    /// Nothing yet.
    New,
}

/// A checked sweep with its paths resolved.
#[derive(Debug)]
pub struct Sweep {
    /// The file as read.
    pub file: SweepFile,
    /// The sweep file's absolute path.
    pub path: PathBuf,
    /// The output folder.
    pub out: PathBuf,
    /// The configs folder.
    pub configs: PathBuf,
    /// Every task, in order.
    pub tasks: Vec<Task>,
}

impl Sweep {
    /// Reads and checks `path`; every error names the field. `out` overrides the
    /// file's output folder.
    pub fn load(path: &Path, repo_configs: &Path, out: Option<&Path>) -> Result<Self> {
        let path = std::path::absolute(path).with_context(|| format!("{}: not a usable path", path.display()))?;
        let text =
            fs::read_to_string(&path).with_context(|| format!("cannot read the sweep file {}", path.display()))?;
        // A key named twice is refused first (serde would keep the last).
        metrics::files::parse_json(&text).with_context(|| format!("{}: not a valid sweep file", path.display()))?;
        let file: SweepFile =
            serde_json::from_str(&text).with_context(|| format!("{}: not a valid sweep file", path.display()))?;
        let here = path.parent().expect("a file has a folder");
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("sweep");
        let out = out.map(Path::to_path_buf).or_else(|| file.out.clone());
        let out = std::path::absolute(out.unwrap_or_else(|| Path::new("runs").join("sweeps").join(stem)))?;
        let configs = file.configs.as_ref().map_or_else(|| repo_configs.to_path_buf(), |c| here.join(c));
        let sweep = Self { tasks: expand(&file), file, path, out, configs };
        sweep.check()?;
        Ok(sweep)
    }

    fn check(&self) -> Result<()> {
        let f = &self.file;
        let name = self.path.display();
        if f.seeds == 0 {
            bail!("{name}: seeds: must be at least 1, got 0");
        }
        if f.seeds_per_task == 0 {
            bail!("{name}: seeds_per_task: must be at least 1, got 0");
        }
        if f.designs.is_empty() {
            bail!("{name}: designs: must name at least one design (`vector-field`, `state-intrinsic`)");
        }
        let scenario = self.configs.join(&f.profile).join(&f.scenario);
        if !scenario.join("scenario.json").is_file() {
            bail!(
                "{name}: scenario/profile: {} has no scenario.json (profile {:?}, scenario {:?})",
                scenario.display(),
                f.profile,
                f.scenario
            );
        }
        for (i, d) in f.designs.iter().enumerate() {
            if !safe_name(d) || !scenario.join(format!("{d}.json")).is_file() {
                bail!("{name}: designs[{i}]: {d:?} is not a design of {} (no {d}.json there)", scenario.display());
            }
            if f.designs[..i].contains(d) {
                bail!("{name}: designs[{i}]: {d:?} is listed twice");
            }
        }
        check_set(&f.set, &format!("{name}: set"))?;
        if f.overlays.is_empty() {
            bail!("{name}: overlays: must hold at least one overlay (or be left out)");
        }
        for (i, o) in f.overlays.iter().enumerate() {
            if !safe_name(&o.name) {
                bail!("{name}: overlays[{i}].name: {:?} must be letters, digits, `.`, `_` or `-`", o.name);
            }
            if f.overlays[..i].iter().any(|p| p.name == o.name) {
                bail!("{name}: overlays[{i}].name: {:?} is used twice", o.name);
            }
            check_set(&o.set, &format!("{name}: overlays[{i}].set"))?;
        }
        Ok(())
    }

    /// The run directory of `task`'s first seed.
    pub fn run_dir(&self, task: &Task) -> PathBuf {
        self.seed_dir(task, task.seed)
    }

    /// The run directories of each of `task`'s seeds.
    pub fn run_dirs(&self, task: &Task) -> Vec<PathBuf> {
        (task.seed..task.seed + task.seeds).map(|seed| self.seed_dir(task, seed)).collect()
    }

    fn seed_dir(&self, task: &Task, seed: u64) -> PathBuf {
        self.set_dir(task.overlay).join(&self.file.scenario).join(&task.design).join(format!("seed-{seed}"))
    }

    /// The overlays' names, in order.
    pub fn overlay_names(&self) -> Vec<String> {
        self.file.overlays.iter().map(|o| o.name.clone()).collect()
    }

    /// The overlays' output folders (`<out>/<overlay>`), in order.
    pub fn overlay_dirs(&self) -> Vec<PathBuf> {
        (0..self.file.overlays.len()).map(|i| self.set_dir(i)).collect()
    }

    fn set_dir(&self, overlay: usize) -> PathBuf {
        self.out.join(&self.file.overlays[overlay].name)
    }

    /// Where `task` stands: done when each of its runs is, new when none has a
    /// directory, started otherwise.
    pub fn state(&self, task: &Task) -> State {
        let states: Vec<State> = self.run_dirs(task).iter().map(|d| run_state(d)).collect();
        if states.iter().all(|s| *s == State::Done) {
            State::Done
        } else if states.iter().all(|s| *s == State::New) {
            State::New
        } else {
            State::Started
        }
    }
    /// The log file of task `id`.
    pub fn log(&self, id: usize) -> PathBuf {
        self.out.join("logs").join(format!("task-{id}.log"))
    }

    /// Prints the plan: every task, its run directory and where it stands.
    pub fn print_plan(&self) {
        let f = &self.file;
        println!(
            "sweep {}: {} overlay(s) × {} design(s) × {} seed(s) = {} tasks, {} on profile {:?} → {}",
            self.path.display(),
            f.overlays.len(),
            f.designs.len(),
            f.seeds,
            self.tasks.len(),
            f.scenario,
            f.profile,
            self.out.display()
        );
        for t in &self.tasks {
            let state = match self.state(t) {
                State::Done => "done",
                State::Started => "resumes",
                State::New => "new",
            };
            let dir = self.run_dir(t);
            let rel = dir.strip_prefix(&self.out).unwrap_or(&dir);
            let more = if t.seeds > 1 { format!(" … seed-{}", t.seed + t.seeds - 1) } else { String::new() };
            println!("  task {:>3}  {:<8} {}{more}", t.id, state, rel.display());
        }
    }

    /// Writes each overlay's configs under `<out>/<overlay>/configs/<profile>/<scenario>/`.
    pub fn write_configs(&self) -> Result<()> {
        let f = &self.file;
        let src = self.configs.join(&f.profile).join(&f.scenario);
        for (i, o) in f.overlays.iter().enumerate() {
            let dst = self.overlay_configs(i).join(&f.profile).join(&f.scenario);
            fs::create_dir_all(&dst).with_context(|| format!("cannot create {}", dst.display()))?;
            let (general, shaping) = split(&f.set, &o.set);
            let mut scenario = crate::read_json(&src.join("scenario.json"))?;
            merge(&mut scenario, general.clone());
            write_json(&dst.join("scenario.json"), &scenario)?;
            for d in &f.designs {
                let mut design = crate::read_json(&src.join(format!("{d}.json")))?;
                if let Some(d) = &shaping {
                    merge(&mut design, d.clone());
                }
                write_json(&dst.join(format!("{d}.json")), &design)?;
            }
        }
        Ok(())
    }

    fn overlay_configs(&self, overlay: usize) -> PathBuf {
        self.set_dir(overlay).join("configs")
    }

    /// The `frontier-reproduce` command of `task`: its seeds as one batch, on
    /// one thread, resuming.
    pub fn command(&self, task: &Task, binary: &Path) -> Command {
        let f = &self.file;
        let mut cmd = Command::new(binary);
        cmd.arg(&f.scenario)
            .args(["--profile", &f.profile, "--design", &task.design])
            .arg("--configs")
            .arg(self.overlay_configs(task.overlay))
            .args(["--first-seed", &task.seed.to_string(), "--seeds", &task.seeds.to_string(), "--resume"])
            .args(["--learner-threads", "1", "--agent-threads", "1"])
            .arg("--out")
            .arg(self.set_dir(task.overlay))
            .env("RAYON_NUM_THREADS", "1")
            .env("OMP_NUM_THREADS", "1");
        cmd
    }

    /// Runs task `id` unless it is done; its output goes to its log.
    pub fn run_task(&self, id: usize, binary: &Path) -> Result<State> {
        let Some(task) = self.tasks.get(id) else {
            bail!("--task-id: this sweep has tasks 0 to {}, got {id}", self.tasks.len() - 1);
        };
        let state = self.state(task);
        if state == State::Done {
            return Ok(state);
        }
        let log = self.log(id);
        fs::create_dir_all(log.parent().expect("logs/ is a folder"))?;
        let file = fs::OpenOptions::new().create(true).append(true).open(&log)?;
        let status = self
            .command(task, binary)
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file)
            .status()
            .with_context(|| format!("cannot start {}", binary.display()))?;
        if status.code() == Some(130) {
            bail!(
                "task {id} ({}) was interrupted and kept its checkpoints; the same command continues it (its output is in {})",
                self.run_dir(task).display(),
                log.display()
            );
        }
        if !status.success() {
            bail!(
                "task {id} ({}) failed with {status}; its output is in {}",
                self.run_dir(task).display(),
                log.display()
            );
        }
        Ok(state)
    }

    /// Runs every task that is not done with `workers` at a time, reporting each
    /// one's end with the rate and an estimate of the time left.
    pub fn run_local(&self, workers: usize, binary: &Path) -> Result<()> {
        let todo: VecDeque<usize> = self.tasks.iter().filter(|t| self.state(t) != State::Done).map(|t| t.id).collect();
        let total = todo.len();
        println!("{total} task(s) to run, {workers} at a time; logs in {}", self.out.join("logs").display());
        let queue = Mutex::new(todo);
        let failures = Mutex::new(Vec::new());
        let finished = Mutex::new(0_usize);
        let start = Instant::now();
        std::thread::scope(|s| {
            for _ in 0..workers.min(total.max(1)) {
                s.spawn(|| {
                    loop {
                        let Some(id) = queue.lock().unwrap().pop_front() else { break };
                        let task_start = Instant::now();
                        let result = self.run_task(id, binary);
                        let mut n = finished.lock().unwrap();
                        *n += 1;
                        let elapsed = start.elapsed().as_secs_f64();
                        let eta = elapsed / *n as f64 * (total - *n) as f64;
                        match result {
                            Ok(_) => println!(
                                "task {id} done in {:.0} s ({} of {total}; {:.2} tasks/min, ETA {eta:.0} s)",
                                task_start.elapsed().as_secs_f64(),
                                *n,
                                *n as f64 / elapsed * 60.0
                            ),
                            Err(e) => {
                                println!("task {id} FAILED ({} of {total}): {e:#}", *n);
                                failures.lock().unwrap().push(id);
                            }
                        }
                    }
                });
            }
        });
        let failures = failures.into_inner().unwrap();
        if !failures.is_empty() {
            bail!("{} task(s) failed: {failures:?}; run the sweep again to resume them", failures.len());
        }
        println!("all {} tasks done; `cargo xtask results {}` tabulates them", self.tasks.len(), self.out.display());
        Ok(())
    }

    /// Writes the `sbatch` script of the whole array: each array task runs
    /// `xtask sweep FILE --task-id $SLURM_ARRAY_TASK_ID` (this very binary).
    pub fn write_sbatch(&self, xtask: &Path, binary: &Path) -> Result<PathBuf> {
        // `#SBATCH` lines take no quoting: a log path with a space would be cut there.
        if self.out.to_string_lossy().chars().any(char::is_whitespace) {
            bail!(
                "--slurm: the output folder {} has a space in its path, which `#SBATCH --output` cannot take; choose another with --out",
                self.out.display()
            );
        }
        let script = self.out.join("sweep.sbatch");
        let name = self.path.file_stem().and_then(|s| s.to_str()).unwrap_or("sweep");
        let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', r"'\''"));
        let text = format!(
            "#!/bin/bash\n\
             # Written by `cargo xtask sweep {file} --slurm`: one array task per run of the sweep.\n\
             #SBATCH --job-name=frontier-{name}\n\
             #SBATCH --array=0-{last}\n\
             #SBATCH --cpus-per-task=1\n\
             #SBATCH --output={logs}/task-%a.slurm.log\n\
             exec {xtask} sweep {file} --out {out} --task-id \"$SLURM_ARRAY_TASK_ID\" --binary {binary}\n",
            file = quote(&self.path),
            last = self.tasks.len() - 1,
            logs = self.out.join("logs").display(),
            xtask = quote(xtask),
            out = quote(&self.out),
            binary = quote(binary),
        );
        fs::create_dir_all(self.out.join("logs"))?;
        fs::write(&script, text).with_context(|| format!("cannot write {}", script.display()))?;
        Ok(script)
    }
}

/// Whether `program --version` runs and succeeds here (`sbatch` for `--slurm`).
pub fn runs(program: &str) -> bool {
    Command::new(program).arg("--version").output().is_ok_and(|o| o.status.success())
}

/// The task list: overlays outermost, then designs, then seeds.
/// Where the run in `dir` stands.
fn run_state(dir: &Path) -> State {
    // Done when its summary reads as a finished run's (the types the run wrote
    // it with) and every file a finished run owns is in place; a finished run
    // that lost one is resumed, which makes it again from the final checkpoint.
    let whole = || {
        metrics::files::FINISHED_RUN_FILES
            .iter()
            .chain([&metrics::files::FINAL_CHECKPOINT_MANIFEST])
            .all(|f| dir.join(f).is_file())
    };
    match metrics::SummaryFile::read(&dir.join("summary.json")) {
        Ok(summary) if summary.finished().is_some() && whole() => State::Done,
        _ if dir.exists() => State::Started,
        _ => State::New,
    }
}

fn expand(f: &SweepFile) -> Vec<Task> {
    let mut tasks = Vec::new();
    for overlay in 0..f.overlays.len() {
        for design in &f.designs {
            let end = f.first_seed + f.seeds;
            // `seeds_per_task` 0 is refused once the file is checked.
            let per_task = f.seeds_per_task.max(1);
            for seed in (f.first_seed..end).step_by(per_task as usize) {
                let seeds = per_task.min(end - seed);
                tasks.push(Task { id: tasks.len(), overlay, design: design.clone(), seed, seeds });
            }
        }
    }
    tasks
}

fn safe_name(s: &str) -> bool {
    !s.is_empty() && s != "." && s != ".." && s.chars().all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
}

fn check_set(set: &Value, at: &str) -> Result<()> {
    let Some(map) = set.as_object() else { bail!("{at}: must be an object of config sections, got {set}") };
    for (k, v) in map {
        if !SECTIONS.contains(&k.as_str()) {
            bail!("{at}.{k}: not a config section (expected one of {})", SECTIONS.join(", "));
        }
        if !v.is_object() {
            bail!("{at}.{k}: must be an object, got {v}");
        }
    }
    Ok(())
}

/// The sweep's and an overlay's changes, merged, split into what goes into
/// `scenario.json` and the `shaping` section that goes into each design's file.
fn split(common: &Value, overlay: &Value) -> (Value, Option<Value>) {
    let mut all = common.clone();
    merge(&mut all, overlay.clone());
    let mut design = Map::new();
    if let Some(m) = all.as_object_mut() {
        for section in DESIGN_SECTIONS {
            if let Some(v) = m.remove(section) {
                design.insert(section.to_string(), v);
            }
        }
    }
    (all, (!design.is_empty()).then_some(Value::Object(design)))
}

fn write_json(path: &Path, value: &Value) -> Result<()> {
    Ok(metrics::files::write_atomic(path, serde_json::to_string_pretty(value)?)?)
}

/// `cargo xtask sweep`: see `Task::Sweep` in `main.rs`.
#[allow(clippy::too_many_arguments)]
pub fn main(
    file: &Path,
    out: Option<&Path>,
    workers: usize,
    slurm: bool,
    sbatch: &[String],
    task_id: Option<usize>,
    plan: bool,
    binary: Option<PathBuf>,
) -> Result<()> {
    let sweep = Sweep::load(file, &root().join("configs"), out)?;
    if let Some(id) = task_id {
        // One array task: the binary was built (or named) by whoever submitted it.
        let binary = binary.unwrap_or_else(release_binary);
        sweep.write_configs()?;
        let state = sweep.run_task(id, &binary)?;
        let dir = sweep.run_dir(&sweep.tasks[id]);
        match state {
            State::Done => println!("task {id}: already done ({}), skipped", dir.display()),
            _ => println!("task {id}: done ({})", dir.display()),
        }
        return Ok(());
    }
    sweep.print_plan();
    if plan {
        return Ok(());
    }
    // Refused before the build, not after it.
    if slurm && !runs("sbatch") {
        bail!("--slurm: `sbatch` cannot run on this machine; it needs a Slurm client ({SLURM_HINT})");
    }
    let binary = match binary {
        Some(b) => b,
        None => {
            let mut build = cargo_with_libtorch()?;
            build.args(["build", "--release", "--locked", "--package", "experiments", "--bin", "frontier-reproduce"]);
            run(build)?;
            release_binary()
        }
    };
    let binary = std::path::absolute(&binary)?;
    sweep.write_configs()?;
    if !slurm {
        return sweep.run_local(workers, &binary);
    }
    let script = sweep.write_sbatch(&std::env::current_exe()?, &binary)?;
    let out = Command::new("sbatch").arg("--parsable").args(sbatch).arg(&script).output().map_err(|e| {
        anyhow::anyhow!("cannot run `sbatch` ({e}): --slurm needs a Slurm client on this machine ({SLURM_HINT})")
    })?;
    if !out.status.success() {
        bail!("`sbatch {}` failed: {}", script.display(), String::from_utf8_lossy(&out.stderr).trim());
    }
    let job = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    println!(
        "submitted job array {job} ({} tasks, script {}): `squeue -j {job}` shows it, `cargo xtask sweep {} --out {} --plan` what is done",
        sweep.tasks.len(),
        script.display(),
        file.display(),
        sweep.out.display()
    );
    Ok(())
}
/// How to get a Slurm to try the sweep on.
pub const SLURM_HINT: &str =
    "for a one-node cluster on this machine, run `.ci/slurm-up` as root (Debian's slurmctld, slurmd and munge)";

#[cfg(test)]
mod tests {
    use super::*;

    /// `json` written as a sweep file into a fresh folder and loaded, its runs
    /// under `<folder>/<out>`: the folder, the file and the sweep.
    fn written(json: &str, out: &str) -> (tempfile::TempDir, PathBuf, Result<Sweep>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.json");
        fs::write(&path, json).unwrap();
        let s = Sweep::load(&path, &crate::root().join("configs"), Some(&dir.path().join(out)));
        (dir, path, s)
    }

    fn sweep(json: &str) -> Result<Sweep> {
        written(json, "runs").2
    }

    #[test]
    fn the_grid_expands_overlays_then_designs_then_seeds() {
        let s = sweep(
            r#"{"scenario": "pure-exploration", "designs": ["vector-field", "state-intrinsic"], "seeds": 2, "first_seed": 5,
                "overlays": [{"name": "a"}, {"name": "b", "set": {"shaping": {"k_align": 2.0}}}]}"#,
        )
        .unwrap();
        let ids: Vec<(usize, usize, &str, u64)> =
            s.tasks.iter().map(|t| (t.id, t.overlay, t.design.as_str(), t.seed)).collect();
        assert_eq!(ids.len(), 8);
        assert_eq!(ids[0], (0, 0, "vector-field", 5));
        assert_eq!(ids[1], (1, 0, "vector-field", 6));
        assert_eq!(ids[2], (2, 0, "state-intrinsic", 5));
        assert_eq!(ids[7], (7, 1, "state-intrinsic", 6));
        assert!(s.run_dir(&s.tasks[7]).ends_with("b/pure-exploration/state-intrinsic/seed-6"));
    }

    #[test]
    fn seeds_per_task_groups_consecutive_seeds_and_a_task_is_done_only_when_each_is() {
        let s = sweep(
            r#"{"scenario": "pure-exploration", "designs": ["vector-field", "state-intrinsic"], "seeds": 5, "first_seed": 100,
                "seeds_per_task": 2}"#,
        )
        .unwrap();
        let groups: Vec<(&str, u64, u64)> = s.tasks.iter().map(|t| (t.design.as_str(), t.seed, t.seeds)).collect();
        assert_eq!(
            groups,
            [
                ("vector-field", 100, 2),
                ("vector-field", 102, 2),
                ("vector-field", 104, 1),
                ("state-intrinsic", 100, 2),
                ("state-intrinsic", 102, 2),
                ("state-intrinsic", 104, 1)
            ]
        );
        let dirs = s.run_dirs(&s.tasks[1]);
        assert!(dirs[0].ends_with("base/pure-exploration/vector-field/seed-102"));
        assert!(dirs[1].ends_with("base/pure-exploration/vector-field/seed-103"));
        let cmd = s.command(&s.tasks[1], Path::new("/bin/true"));
        let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        let at = args.iter().position(|a| a == "--first-seed").unwrap();
        assert_eq!(args[at + 1..at + 4], ["102", "--seeds", "2"]);
        assert_eq!(s.state(&s.tasks[1]), State::New);
        // One seed started, the other not yet: the task is started.
        fs::create_dir_all(&dirs[1]).unwrap();
        assert_eq!(s.state(&s.tasks[1]), State::Started);
        let e = format!(
            "{:#}",
            sweep(r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 2, "seeds_per_task": 0}"#)
                .unwrap_err()
        );
        assert!(e.contains("seeds_per_task"), "{e}");
    }

    #[test]
    fn slurm_is_refused_before_any_work_without_sbatch_or_with_a_space_in_the_output() {
        assert!(!runs("sbatch-that-does-not-exist"), "a missing client is detected");
        let (_dir, _, s) =
            written(r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 1}"#, "with space");
        let s = s.unwrap();
        let e = format!("{:#}", s.write_sbatch(Path::new("/bin/true"), Path::new("/bin/true")).unwrap_err());
        assert!(e.contains("space") && e.contains("--out"), "{e}");
        assert!(!s.out.exists(), "nothing was written");
    }

    #[test]
    fn the_shipped_sweeps_load() {
        let dir = crate::root().join("configs/sweeps");
        let mut n = 0;
        for entry in fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let s = Sweep::load(&path, &crate::root().join("configs"), None).unwrap_or_else(|e| panic!("{e:#}"));
            assert!(!s.tasks.is_empty());
            n += 1;
        }
        assert!(n > 0, "{} holds no sweep", dir.display());
    }

    #[test]
    fn bad_sweeps_are_refused_naming_the_field() {
        let cases = [
            (r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 0}"#, "seeds"),
            (r#"{"scenario": "nowhere", "designs": ["vector-field"], "seeds": 1}"#, "scenario"),
            (r#"{"scenario": "pure-exploration", "designs": ["vector-feld"], "seeds": 1}"#, "designs[0]"),
            (r#"{"scenario": "pure-exploration", "designs": [], "seeds": 1}"#, "designs"),
            (
                r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 1, "overlays": [{"name": "a/b"}]}"#,
                "overlays[0].name",
            ),
            (
                r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 1, "overlays": [{"name": "a"}, {"name": "a"}]}"#,
                "overlays[1].name",
            ),
            (
                r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 1, "overlays": [{"name": "a", "set": {"trian": {}}}]}"#,
                "overlays[0].set.trian",
            ),
            (
                r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 1, "set": {"train": 3}}"#,
                "set.train",
            ),
        ];
        for (json, field) in cases {
            let e = format!("{:#}", sweep(json).unwrap_err());
            assert!(e.contains(field), "{json}: the error must name {field}: {e}");
        }
        let e = format!(
            "{:#}",
            sweep(r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seedz": 1}"#).unwrap_err()
        );
        assert!(e.contains("seedz"), "{e}");
    }

    #[test]
    fn overlays_merge_shaping_into_the_designs_and_the_rest_into_the_scenario() {
        let (_dir, _, s) = written(
            r#"{"scenario": "pure-exploration", "designs": ["vector-field"], "seeds": 1, "set": {"train": {"env_steps": 999}},
                "overlays": [{"name": "k2", "set": {"shaping": {"k_align": 2.0}, "train": {"n_envs": 4}}}]}"#,
            "runs",
        );
        let s = s.unwrap();
        s.write_configs().unwrap();
        let at = s.out.join("k2/configs/default/pure-exploration");
        let scenario = crate::read_json(&at.join("scenario.json")).unwrap();
        assert_eq!(scenario["train"]["env_steps"], 999);
        assert_eq!(scenario["train"]["n_envs"], 4);
        assert_eq!(scenario["train"]["warmup_steps"], 5000, "untouched fields stay");
        assert!(scenario.get("shaping").is_none());
        let design = crate::read_json(&at.join("vector-field.json")).unwrap();
        assert_eq!(design["shaping"]["k_align"], 2.0);
        assert_eq!(design["shaping"]["kind"], "vector_field");
        assert_eq!(s.state(&s.tasks[0]), State::New);
    }

    #[test]
    fn an_interrupted_task_says_that_the_same_command_continues_it() {
        let (dir, _, s) = written(TINY, "runs");
        let s = s.unwrap();
        s.write_configs().unwrap();
        // A binary stopped by Ctrl-C exits with 130, its checkpoints kept.
        let stopped = dir.path().join("stopped.sh");
        fs::write(&stopped, "#!/bin/sh\nexit 130\n").unwrap();
        fs::set_permissions(&stopped, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
        let e = format!("{:#}", s.run_task(0, &stopped).unwrap_err());
        assert!(
            e.contains("task 0") && e.contains("interrupted") && e.contains("the same command continues it"),
            "{e}"
        );
        // Any other failure is reported as one, with its status.
        let failed = dir.path().join("failed.sh");
        fs::write(&failed, "#!/bin/sh\nexit 3\n").unwrap();
        fs::set_permissions(&failed, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
        let e = format!("{:#}", s.run_task(0, &failed).unwrap_err());
        assert!(e.contains("failed with exit status: 3") && !e.contains("interrupted"), "{e}");
    }

    /// A sweep small enough to run in seconds: 2 overlays × 2 designs × 1 seed.
    const TINY: &str = r#"{"scenario": "pure-exploration", "designs": ["vector-field", "state-intrinsic"], "seeds": 1,
        "set": {"train": {"n_envs": 2, "env_steps": 300, "warmup_steps": 100, "updates_per_step": 1, "eval_every_updates": 50,
                          "eval_episodes": 2, "checkpoint_every_updates": 50},
                "learner": {"actor": {"kind": "gaussian", "hidden": 16}, "critic_hidden": 16, "batch_size": 16}},
        "overlays": [{"name": "tau-0.005"}, {"name": "tau-0.05", "set": {"learner": {"tau": 0.05}}}]}"#;

    fn finished_summary(dir: &Path) -> metrics::RunSummary {
        let s = metrics::SummaryFile::read(&dir.join("summary.json")).unwrap();
        s.finished().cloned().unwrap_or_else(|| panic!("{}: {s:?} is not a finished run", dir.display()))
    }

    /// The binaries the Slurm test runs, from `cargo xtask test`.
    fn binaries() -> (PathBuf, PathBuf) {
        let get =
            |k: &str| PathBuf::from(std::env::var_os(k).unwrap_or_else(|| panic!("{k} is set by `cargo xtask test`")));
        (get("FRONTIER_XTASK"), get("FRONTIER_REPRODUCE"))
    }

    #[test]
    #[ignore = "needs a Slurm cluster and the built binaries: run by `cargo xtask test`"]
    fn a_slurm_array_runs_every_task_and_a_rerun_does_nothing_twice() {
        let (xtask, binary) = binaries();
        let (_dir, path, s) = written(TINY, "runs");
        let s = s.unwrap();
        assert_eq!(s.tasks.len(), 4);
        s.write_configs().unwrap();
        let script = s.write_sbatch(&xtask, &binary).unwrap();
        let out = Command::new("sbatch").arg("--parsable").arg(&script).output().expect("sbatch runs");
        assert!(out.status.success(), "sbatch: {}", String::from_utf8_lossy(&out.stderr));
        let job = String::from_utf8_lossy(&out.stdout).trim().to_owned();
        // Wait for the array to leave the queue (at most 10 minutes).
        let start = Instant::now();
        loop {
            let q = Command::new("squeue").args(["-h", "-j", &job]).output().expect("squeue runs");
            if q.status.success() && String::from_utf8_lossy(&q.stdout).trim().is_empty() {
                break;
            }
            assert!(start.elapsed().as_secs() < 600, "job {job} still queued after 10 minutes");
            std::thread::sleep(std::time::Duration::from_secs(2));
        }
        for t in &s.tasks {
            let log =
                fs::read_to_string(s.out.join("logs").join(format!("task-{}.slurm.log", t.id))).unwrap_or_default();
            assert_eq!(s.state(t), State::Done, "task {} did not finish; its Slurm log:\n{log}", t.id);
            assert!(
                log.contains(&format!("task {}: done", t.id)),
                "task {} was not run by its array task:\n{log}",
                t.id
            );
            finished_summary(&s.run_dir(t));
            let config = crate::read_json(&s.run_dir(t).join("config.json")).unwrap();
            assert_eq!(config["learner"]["tau"], if t.overlay == 0 { 0.005 } else { 0.05 }, "task {}'s overlay", t.id);
            assert_eq!(config["train"]["env_steps"], 300);
        }
        // Again, as a requeued array task would: nothing is run twice.
        let before = fs::metadata(s.run_dir(&s.tasks[3]).join("summary.json")).unwrap().modified().unwrap();
        let again = Command::new(&xtask)
            .args(["sweep"])
            .arg(&path)
            .arg("--out")
            .arg(&s.out)
            .args(["--task-id", "3", "--binary"])
            .arg(&binary)
            .output()
            .unwrap();
        assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
        assert!(String::from_utf8_lossy(&again.stdout).contains("already done"));
        let after = fs::metadata(s.run_dir(&s.tasks[3]).join("summary.json")).unwrap().modified().unwrap();
        assert_eq!(before, after);
    }

    #[test]
    #[ignore = "needs the built binaries: run by `cargo xtask test`"]
    fn a_local_sweep_runs_every_task_and_resumes_a_broken_one() {
        let (_, binary) = binaries();
        let (_dir, _, s) = written(TINY, "runs");
        let s = s.unwrap();
        s.write_configs().unwrap();
        s.run_local(2, &binary).unwrap();
        let summaries: Vec<metrics::RunSummary> = s.tasks.iter().map(|t| finished_summary(&s.run_dir(t))).collect();
        // A task whose summary is gone (a run killed before its end) is run again,
        // from its checkpoint, to the same numbers; the others are skipped.
        fs::remove_file(s.run_dir(&s.tasks[1]).join("summary.json")).unwrap();
        assert_eq!(s.state(&s.tasks[1]), State::Started);
        // A finished task that lost a file it owns is not done: it is resumed,
        // which makes the file again.
        let recording = s.run_dir(&s.tasks[2]).join("recording.rrd");
        fs::remove_file(&recording).unwrap();
        assert_eq!(s.state(&s.tasks[2]), State::Started);
        let written = |t: &Task| fs::metadata(s.run_dir(t).join("summary.json")).and_then(|m| m.modified()).ok();
        let before: Vec<_> = s.tasks.iter().map(written).collect();
        s.run_local(2, &binary).unwrap();
        assert_eq!(finished_summary(&s.run_dir(&s.tasks[1])).simulator, summaries[1].simulator);
        assert!(recording.is_file(), "the lost recording of task 2 was not made again");
        assert_eq!(s.state(&s.tasks[2]), State::Done);
        assert_eq!(finished_summary(&s.run_dir(&s.tasks[2])).simulator, summaries[2].simulator);
        for (k, (t, before)) in s.tasks.iter().zip(before).enumerate() {
            if k != 1 && k != 2 {
                assert_eq!(written(t), before, "task {k} was finished but ran again");
            }
        }
    }

    #[test]
    #[ignore = "needs the built binaries: run by `cargo xtask test`"]
    fn a_local_sweep_of_batches_trains_each_task_s_seeds_together_and_keeps_what_is_finished() {
        let (_, binary) = binaries();
        let batched = TINY
            .replace(r#""seeds": 1,"#, r#""seeds": 3, "seeds_per_task": 2,"#)
            .replace(r#"["vector-field", "state-intrinsic"]"#, r#"["vector-field"]"#)
            .replace(r#", {"name": "tau-0.05", "set": {"learner": {"tau": 0.05}}}"#, "");
        let (_dir, _, s) = written(&batched, "runs");
        let s = s.unwrap();
        let seeds: Vec<(u64, u64)> = s.tasks.iter().map(|t| (t.seed, t.seeds)).collect();
        assert_eq!(seeds, [(0, 2), (2, 1)], "seeds 0 and 1 in one task, 2 alone");
        s.write_configs().unwrap();
        s.run_local(2, &binary).unwrap();
        let log = fs::read_to_string(s.log(0)).unwrap();
        assert!(log.contains("2 seeds trained as one batch"), "{log}");
        let dirs = s.run_dirs(&s.tasks[0]);
        let summaries: Vec<metrics::RunSummary> = dirs.iter().map(|d| finished_summary(d)).collect();
        // One seed of the batch lost its summary: the task is started, and running
        // it again makes that seed whole and leaves the other as it was.
        fs::remove_file(dirs[1].join("summary.json")).unwrap();
        assert_eq!(s.state(&s.tasks[0]), State::Started);
        assert_eq!(s.state(&s.tasks[1]), State::Done);
        let written = |d: &Path| fs::metadata(d.join("summary.json")).and_then(|m| m.modified()).unwrap();
        let kept = written(&dirs[0]);
        s.run_local(2, &binary).unwrap();
        assert_eq!(s.state(&s.tasks[0]), State::Done);
        assert_eq!(finished_summary(&dirs[1]).simulator, summaries[1].simulator);
        assert_eq!(written(&dirs[0]), kept, "the finished seed of the batch was run again");
    }
}
