//! libtorch's CUDA backend, checked on any machine: a Rust binary does not load
//! `libtorch_cuda.so` by itself (it calls no symbol of it), so `--device cuda`
//! would see no GPU even on a machine with one. `load_cuda` loads it.

/// What libtorch says when asked for a tensor on the first GPU (`None`: it made one).
fn cuda_tensor_error() -> Option<String> {
    tch::Tensor::f_zeros([1], (tch::Kind::Float, tch::Device::Cuda(0))).err().map(|e| e.to_string())
}

#[test]
fn the_cuda_backend_is_loaded_when_asked_for_and_named_when_absent() {
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    let cpu = maps
        .lines()
        .filter_map(|l| l.split_whitespace().nth(5))
        .find(|p| p.ends_with("/libtorch_cpu.so"))
        .expect("the test binary runs on libtorch_cpu.so")
        .to_string();
    let cuda = std::path::Path::new(&cpu).with_file_name("libtorch_cuda.so");
    // Before: the binary's own dependencies do not bring the backend in, and
    // libtorch has no CUDA operators at all.
    assert!(!maps.contains("libtorch_cuda.so"), "libtorch_cuda.so was loaded without being asked for");
    let before = cuda_tensor_error().expect("no CUDA tensor without the backend");
    assert!(before.contains("'CUDA' backend"), "{before}");
    if !cuda.is_file() {
        let e = sac_flow::load_cuda().unwrap_err();
        assert!(e.contains("no CUDA backend") && e.contains("libtorch_cuda.so"), "{e}");
        let e = sac_flow::parse_device("cuda").unwrap_err().to_string();
        assert!(e.contains("no CUDA backend"), "{e}");
        assert_eq!(sac_flow::parse_device("auto").unwrap(), tch::Device::Cpu);
        return;
    }
    match sac_flow::load_cuda() {
        Err(e) => {
            // The backend is there but the CUDA libraries it needs are not (the
            // CPU set-up): the loader's message names what is missing, and the
            // error what to do.
            assert!(
                e.contains("cannot be loaded") && e.contains("libtorch_cuda.so") && e.contains("setup --cuda"),
                "{e}"
            );
            let e = sac_flow::parse_device("cuda").unwrap_err().to_string();
            assert!(e.contains("device") && e.contains("setup --cuda"), "{e}");
            assert_eq!(sac_flow::parse_device("auto").unwrap(), tch::Device::Cpu);
            let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
            assert!(!maps.contains("libtorch_cuda.so"), "a failed load left libtorch_cuda.so mapped");
        }
        Ok(()) => {
            let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
            assert!(maps.contains(&*cuda.to_string_lossy()), "not loaded from libtorch_cpu.so's folder");
            // After: libtorch's CUDA backend answers, with a GPU (a tensor) or with
            // the driver's own error, never with a missing backend or hooks.
            if let Some(after) = cuda_tensor_error() {
                assert!(!after.contains("'CUDA' backend") && !after.contains("without ATen_cuda"), "{after}");
                let e = sac_flow::parse_device("cuda").unwrap_err().to_string();
                assert!(e.contains("device") && e.contains("CUDA backend is loaded but sees no GPU"), "{e}");
            }
            // A second call is a no-op.
            sac_flow::load_cuda().unwrap();
        }
    }
}

/// The dynamic section's entries of kind `tag` (`NEEDED`, `RUNPATH`) of this test
/// binary, linked as every binary of the workspace is, read by `readelf`.
fn dynamic(tag: &str) -> Vec<String> {
    let exe = std::env::current_exe().unwrap();
    let out = std::process::Command::new("readelf").arg("-d").arg(&exe).output().expect("readelf runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains(&format!("({tag})")))
        .filter_map(|l| Some(l.split_once('[')?.1.trim_end_matches(']').to_string()))
        .collect()
}

#[test]
fn a_binary_starts_on_libtorchs_cpu_libraries_alone_found_through_its_runpath() {
    let needed = dynamic("NEEDED");
    assert!(needed.iter().any(|n| n == "libtorch_cpu.so") && needed.iter().any(|n| n == "libc10.so"), "{needed:?}");
    // Nothing that would pull CUDA in at start-up: not the backend, nor the
    // `libtorch.so` that depends on it.
    assert!(!needed.iter().any(|n| n.contains("cuda") || n == "libtorch.so"), "{needed:?}");
    let runpath = dynamic("RUNPATH");
    assert!(
        runpath.iter().flat_map(|r| r.split(':')).any(|d| std::path::Path::new(d).join("libtorch_cpu.so").is_file()),
        "no RUNPATH folder holds libtorch_cpu.so: {runpath:?}"
    );
    // And every library it loads is found (`ldd` resolves the whole tree).
    let out = std::process::Command::new("ldd").arg(std::env::current_exe().unwrap()).output().expect("ldd runs");
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && !tree.contains("not found"), "{tree}");
}
