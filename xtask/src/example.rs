//! `cargo xtask example NAME`: one of the library crates' examples, in release
//! mode, with libtorch installed first when its crate links it.

use anyhow::{Result, bail};

use crate::{cargo, cargo_with_libtorch, packages, run};

/// `cargo run --release` of the example `name`, from whichever package has it.
pub fn main(name: &str, args: &[String]) -> Result<()> {
    let packages = packages::workspace()?;
    let Some(p) = packages.iter().find(|p| p.examples.iter().any(|e| e == name)) else {
        let known: Vec<&str> = packages.iter().flat_map(|p| p.examples.iter().map(String::as_str)).collect();
        bail!("no example is called {name:?}; the examples are: {}", known.join(", "));
    };
    let mut cmd = if p.links_libtorch { cargo_with_libtorch()? } else { cargo() };
    cmd.args(["run", "--release", "--locked", "--package", &p.name, "--example", name, "--"]).args(args);
    run(cmd)
}
