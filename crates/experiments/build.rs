//! Gives every binary and test of this package a RUNPATH to libtorch (the same
//! script as `crates/sac-flow/build.rs`), so they run
//! without `LD_LIBRARY_PATH`. torch-sys (`links = "tch"`) exports the library folder
//! as `DEP_TCH_LIBTORCH_LIB` to packages that depend on it directly.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    let target = std::env::var("TARGET").unwrap_or_default();
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB")
        && !target.contains("windows")
    {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
