//! Device choice, the CPU's denormal mode and the allocator's reuse of freed memory.

use tch::Device;

use crate::SacError;

/// `cpu`, `cuda` (the first CUDA device), `cuda:N` (device `N`) or `auto` (CUDA
/// when present, else the CPU). A CUDA device libtorch cannot see is an error,
/// which says whether libtorch has a CUDA backend at all ([`load_cuda`]).
pub fn parse_device(name: &str) -> Result<Device, SacError> {
    let cuda = |index: usize| {
        load_cuda().map_err(|why| SacError::field("device", format!("a CUDA device ({why}; use `cpu`)"), name))?;
        let visible = if tch::Cuda::is_available() { tch::Cuda::device_count().max(0) as usize } else { 0 };
        if index < visible {
            Ok(Device::Cuda(index))
        } else if visible == 0 {
            Err(SacError::field(
                "device",
                "a CUDA device (libtorch's CUDA backend is loaded but sees no GPU; use `cpu`)",
                name,
            ))
        } else {
            Err(SacError::field(
                "device",
                format!("`cuda:0` to `cuda:{}` (libtorch sees {visible})", visible - 1),
                name,
            ))
        }
    };
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => cuda(0),
        "auto" => Ok(if load_cuda().is_ok() { Device::cuda_if_available() } else { Device::Cpu }),
        other => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(index)) => cuda(index),
            _ => Err(SacError::field("device", "`cpu`, `cuda`, `cuda:N` or `auto`", other)),
        },
    }
}

/// Loads libtorch's CUDA backend, `libtorch_cuda.so` from the folder of the
/// `libtorch_cpu.so` this process runs on, unless it is loaded already, and
/// says why not when it cannot be (the folder, the file and the loader's
/// message).
///
/// libtorch registers its CUDA devices only when that library is loaded, and a
/// Rust binary does not load it by itself: it calls no symbol of it, so the
/// linker leaves it out of the binary's dependencies (as tch-rs documents in
/// <https://github.com/LaurentMazare/tch-rs/issues/980>). This
/// loads it when a CUDA device is asked for, so the CPU default never needs it.
pub fn load_cuda() -> Result<(), String> {
    // Not `tch::utils::has_cuda()` first: libtorch looks its CUDA hooks up once,
    // on the first question, and would keep the stub it found before the load.
    let maps = std::fs::read_to_string("/proc/self/maps").map_err(|e| format!("cannot read /proc/self/maps ({e})"))?;
    if maps.lines().any(|l| l.ends_with("/libtorch_cuda.so")) {
        return Ok(());
    }
    let cpu = maps
        .lines()
        .filter_map(|l| l.split_whitespace().nth(5))
        .find(|p| p.ends_with("/libtorch_cpu.so"))
        .ok_or("this process has no libtorch_cpu.so loaded")?;
    let dir = std::path::Path::new(cpu).parent().ok_or("libtorch_cpu.so has no folder")?;
    let lib = dir.join("libtorch_cuda.so");
    if !lib.is_file() {
        return Err(format!("the libtorch in {} has no CUDA backend: there is no libtorch_cuda.so", dir.display()));
    }
    let path = std::ffi::CString::new(lib.as_os_str().as_encoded_bytes()).map_err(|e| e.to_string())?;
    // SAFETY: `path` is a valid C string; `dlopen` runs the library's
    // initialisers, which register libtorch's CUDA hooks, and the handle is
    // kept for the life of the process (never closed).
    let handle = unsafe { libc::dlopen(path.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
    if handle.is_null() {
        // SAFETY: `dlerror` returns the message of the failed `dlopen` above (a
        // C string owned by the loader) or null.
        let why = unsafe { libc::dlerror() };
        let why = if why.is_null() {
            "unknown error".to_string()
        } else {
            // SAFETY: a non-null `dlerror` result is a NUL-terminated string.
            unsafe { std::ffi::CStr::from_ptr(why) }.to_string_lossy().into_owned()
        };
        return Err(format!(
            "{} cannot be loaded: {why} (the CUDA libraries libtorch was built with are not installed; \
             in the frontier repository, `cargo xtask setup --cuda` adds them)",
            lib.display()
        ));
    }
    Ok(())
}

/// Sets flush-to-zero and denormals-are-zero (MXCSR bits 15 and 6) on the calling
/// thread; threads it starts afterwards (libtorch's intra-op pool) inherit them.
///
/// The far-field gradients of a Gaussian `U` are tiny, and denormal floats make
/// the CPU's arithmetic ~15× slower (`docs/design.md`: a PyTorch update took 120 ms
/// instead of 8 ms without `torch.set_flush_denormal(True)`, which tch does not expose).
pub fn flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    {
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr only read and write the SSE control register; the
        // new value differs from the old one in the FTZ and DAZ bits only.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack, preserves_flags));
            csr |= 0x8040;
            std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, preserves_flags, readonly));
        }
    }
}

/// Tells glibc's allocator to keep the memory of freed tensors for the next ones,
/// process-wide: blocks up to 32 MiB come from the heap rather than from fresh
/// `mmap`s, and up to 512 MiB of freed heap stay mapped.
///
/// Every operation of an update allocates its result, and a batch of 8 agents'
/// activations (`[8, 256, 256]` floats, 2 MiB) is above glibc's default `mmap`
/// threshold: without this, each such tensor is a fresh mapping whose pages the
/// kernel zeroes on first touch, and a batched update spends about a fifth of its
/// time there (`docs/performance.md`). The numbers computed do not change. Called
/// by [`crate::Sac::batch`]; a no-op outside glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; these values are
        // within glibc's documented ranges (the mmap threshold's maximum is 32 MiB
        // on 64-bit systems).
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
            libc::mallopt(libc::M_TOP_PAD, 64 << 20);
        }
    }
}
