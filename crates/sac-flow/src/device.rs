//! Device choice, the CPU's denormal mode and the allocator's reuse of freed memory.

use tch::Device;

use crate::SacError;

/// `cpu`, `cuda` (the first CUDA device), `cuda:N` (device `N`) or `auto` (CUDA
/// when present, else the CPU). A CUDA device libtorch cannot see is an error.
pub fn parse_device(name: &str) -> Result<Device, SacError> {
    let cuda = |index: usize| {
        let visible = if tch::Cuda::is_available() { tch::Cuda::device_count().max(0) as usize } else { 0 };
        if index < visible {
            Ok(Device::Cuda(index))
        } else if visible == 0 {
            Err(SacError::field("device", "a CUDA device (none is visible to libtorch; use `cpu`)", name))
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
        "auto" => Ok(Device::cuda_if_available()),
        other => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(index)) => cuda(index),
            _ => Err(SacError::field("device", "`cpu`, `cuda`, `cuda:N` or `auto`", other)),
        },
    }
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
