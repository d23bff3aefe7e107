//! Gives this package's binaries and tests a RUNPATH to libtorch (see `torch-rpath`).

fn main() {
    torch_rpath::emit();
}
