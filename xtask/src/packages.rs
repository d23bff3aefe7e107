//! The workspace's packages as `cargo metadata` describes them: which are
//! libraries for crates.io, which examples they ship, and the Rust version they
//! promise.

use std::process::Command;

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// One workspace package, as far as `cargo xtask test` needs it.
pub struct Package {
    /// The package name (`frontier-oracle`), not the library's (`oracle`).
    pub name: String,
    /// Whether it may be published (no `publish = false`).
    pub publishable: bool,
    /// Its example targets.
    pub examples: Vec<String>,
    /// Its `rust-version`, if it states one.
    pub rust_version: Option<String>,
    /// Whether it depends on `tch` (and so needs libtorch to build).
    pub links_libtorch: bool,
}

/// Every package of the workspace.
pub fn workspace() -> Result<Vec<Package>> {
    let out = super::cargo()
        .args(["metadata", "--format-version", "1", "--no-deps", "--locked"])
        .output()
        .context("could not run `cargo metadata`")?;
    if !out.status.success() {
        bail!("`cargo metadata` failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    let meta: Value = serde_json::from_slice(&out.stdout).context("`cargo metadata` printed no JSON")?;
    let packages = meta["packages"].as_array().context("`cargo metadata` listed no packages")?;
    Ok(packages
        .iter()
        .map(|p| Package {
            name: p["name"].as_str().unwrap_or_default().to_owned(),
            // `null`: any registry; `[]`: `publish = false`.
            publishable: p["publish"].as_array().is_none_or(|r| !r.is_empty()),
            examples: p["targets"]
                .as_array()
                .into_iter()
                .flatten()
                .filter(|t| t["kind"].as_array().is_some_and(|k| k.iter().any(|k| k == "example")))
                .filter_map(|t| t["name"].as_str().map(str::to_owned))
                .collect(),
            rust_version: p["rust_version"].as_str().map(str::to_owned),
            links_libtorch: p["dependencies"]
                .as_array()
                .is_some_and(|d| d.iter().any(|d| d["name"] == "tch" && d["kind"].is_null())),
        })
        .collect())
}

/// `rustc --version`'s number (`1.95.0`).
pub fn rustc_version() -> Result<String> {
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let out = Command::new(rustc).arg("--version").output().context("could not run `rustc --version`")?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.split_whitespace().nth(1).map(str::to_owned).with_context(|| format!("unexpected `rustc --version`: {text}"))
}

/// Whether `rustc` (`1.95.0`, `1.96.0-nightly`) is the release `rust_version`
/// (`1.95` or `1.95.0`) names.
pub fn is_release(rustc: &str, rust_version: &str) -> bool {
    let numbers = |v: &str| -> Vec<u64> { v.split(['.', '-']).map_while(|p| p.parse().ok()).collect() };
    let (have, want) = (numbers(rustc), numbers(rust_version));
    have.len() >= want.len() && have[..want.len()] == want[..] && !rustc.contains('-')
}

#[cfg(test)]
mod tests {
    use super::is_release;

    #[test]
    fn a_toolchain_is_the_minimum_release_only_when_its_numbers_match() {
        assert!(is_release("1.95.0", "1.95"));
        assert!(is_release("1.95.2", "1.95"));
        assert!(is_release("1.95.0", "1.95.0"));
        assert!(!is_release("1.96.0", "1.95"));
        assert!(!is_release("1.95.0-nightly", "1.95"));
        assert!(!is_release("1.9.5", "1.95"));
    }
}
