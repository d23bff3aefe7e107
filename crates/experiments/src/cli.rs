//! What the two binaries share: their common arguments ([`Common`]), the designs a
//! profile's folder holds, what they check of their arguments (plain folder names,
//! seed ranges), and how they move a finished run into place (the `.partial`
//! sibling a run is made in, so that the one it replaces stays until it is
//! complete).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};

/// The arguments of `frontier-reproduce` and `frontier-loop` alike (flattened into
/// each binary's own).
#[derive(Debug, Clone, clap::Args)]
pub struct Common {
    /// Config profile: a folder of `configs/` (`default`; `flow` for a 4-block flow
    /// actor; `paper` for Table 1).
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Number of seeds.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// The first seed (runs `first_seed, …, first_seed + seeds − 1`).
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Only this design (a `<design>.json` of the profile's folder, such as
    /// `vector-field` or `state-intrinsic`); every design of the folder by default.
    #[arg(long)]
    pub design: Option<String>,
    /// Output folder.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// `cpu`, `cuda` (the first CUDA device), `cuda:N` or `auto`.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Replace existing run folders, each only once its replacement is complete.
    #[arg(long)]
    pub force: bool,
    /// Continue every run of the command from its latest checkpoint (a loop: from
    /// its last finished round): an unfinished run goes on exactly where it stopped
    /// (and ends with the files the uninterrupted run would have written), a
    /// finished one is kept (one that lost a file is completed from its final
    /// checkpoint), a missing one starts. Refused for a run whose config differs
    /// from the one it was made with, or whose checkpoint differs from its
    /// manifest (the file is named).
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// libtorch's CPU threads for the learner. The default, 1, makes a run's numbers
    /// independent of the machine's core count: more threads split the matrix
    /// products' sums differently, and the runs drift apart within a few thousand
    /// updates. The environments always use every core (rayon) and stay
    /// deterministic.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(i32).range(1..))]
    pub learner_threads: i32,
    /// The repository's `configs/` folder.
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
}

impl Common {
    /// Checks the arguments (`what` names the scenario or task argument, `name` its
    /// value, which becomes part of paths), sets libtorch's threads, and gives the
    /// seeds and the device.
    pub fn check(&self, what: &str, name: &str) -> Result<(Vec<u64>, tch::Device)> {
        check_name(what, name)?;
        check_name("--profile", &self.profile)?;
        let seeds = seed_range(self.first_seed, self.seeds)?.collect();
        let device = sac_flow::parse_device(&self.device)?;
        tch::set_num_threads(self.learner_threads);
        Ok((seeds, device))
    }
}

/// The most seeds one command runs.
pub const MAX_SEEDS: u64 = 10_000;

/// A scenario or profile name becomes part of paths: it must be one plain folder
/// name, never a way out of `--configs` or `--out`.
pub fn check_name(flag: &str, name: &str) -> Result<()> {
    let plain = !name.is_empty()
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !plain {
        bail!("{flag}: expected a plain folder name (letters, digits, `-`, `_`), got `{name}`");
    }
    Ok(())
}

/// The seeds `first, …, first + count − 1`, refused when they would overflow.
pub fn seed_range(first: u64, count: u64) -> Result<std::ops::Range<u64>> {
    if count == 0 || count > MAX_SEEDS {
        bail!("--seeds: expected 1 to {MAX_SEEDS}, got {count}");
    }
    let end = first
        .checked_add(count)
        .ok_or_else(|| anyhow!("--first-seed {first} --seeds {count}: the last seed would pass {}", u64::MAX))?;
    Ok(first..end)
}

/// The designs of a profile's folder `dir` (`configs/<profile>/<scenario>/`): one
/// per `<design>.json`, every JSON file but `shared` (what the designs share,
/// `scenario.json` or `loop.json`), in [`metrics::design_order`]. Adding a design
/// is adding its file. With `only` (`--design`), just that one, which must be
/// among them.
pub fn designs(dir: &Path, shared: &str, only: Option<&str>) -> Result<Vec<String>> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let mut found = Vec::new();
    for entry in entries {
        let path = entry.with_context(|| format!("cannot read {}", dir.display()))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if let Some(design) = name.strip_suffix(".json")
            && name != shared
            && path.is_file()
        {
            check_name(&format!("the design file {}", path.display()), design)?;
            found.push(design.to_owned());
        }
    }
    found.sort_by(|a, b| metrics::design_order(a).cmp(&metrics::design_order(b)));
    if found.is_empty() {
        bail!("{} holds no design: expected a `<design>.json` beside {shared}", dir.display());
    }
    match only {
        None => Ok(found),
        Some(d) if found.iter().any(|x| x == d) => Ok(vec![d.to_owned()]),
        Some(d) => {
            bail!("--design: expected one of the designs in {} ({}), got `{d}`", dir.display(), found.join(", "))
        }
    }
}

/// The sibling a run is trained in when `--force` replaces an existing one: the
/// old run stays in place until the new one is complete.
pub fn partial_dir(dir: &Path) -> PathBuf {
    let name = dir.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    dir.with_file_name(format!("{name}.partial"))
}

/// Swaps the finished run in `partial` with the old one in `dir` (in one step on
/// Linux), then deletes the old one.
pub fn replace_run(partial: &Path, dir: &Path) -> Result<()> {
    if !dir.exists() {
        return std::fs::rename(partial, dir).with_context(|| format!("cannot move {} into place", partial.display()));
    }
    crate::output::rundir::exchange(partial, dir).map_err(|e| anyhow!(e))?;
    std::fs::remove_dir_all(partial)
        .with_context(|| format!("cannot remove the replaced run, now in {}", partial.display()))
}
