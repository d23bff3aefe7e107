//! Build-script helper: gives a package's binaries and tests a RUNPATH to libtorch,
//! so they run without `LD_LIBRARY_PATH`.
//!
//! torch-sys (`links = "tch"`) exports the library folder as `DEP_TCH_LIBTORCH_LIB`,
//! but only to packages that depend on it directly, and `cargo:rustc-link-arg`
//! applies only to the package whose build script prints it. So every package that
//! links tch into a binary or test depends on `torch-sys` and calls [`emit`] from its
//! `build.rs`:
//!
//! ```no_run
//! // build.rs, in `fn main`:
//! torch_rpath::emit();
//! ```

/// Prints the cargo directives that add libtorch's folder to the RUNPATH (not on
/// Windows, which has no RUNPATH).
pub fn emit() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    let target = std::env::var("TARGET").unwrap_or_default();
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB")
        && !target.contains("windows")
    {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
