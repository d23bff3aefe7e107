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
    if cuda.is_file() {
        sac_flow::load_cuda().unwrap();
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
    } else {
        let e = sac_flow::load_cuda().unwrap_err();
        assert!(e.contains("no CUDA backend") && e.contains("libtorch_cuda.so"), "{e}");
        let e = sac_flow::parse_device("cuda").unwrap_err().to_string();
        assert!(e.contains("no CUDA backend"), "{e}");
        assert_eq!(sac_flow::parse_device("auto").unwrap(), tch::Device::Cpu);
    }
}
