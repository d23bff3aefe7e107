#![doc = include_str!("../README.md")]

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
