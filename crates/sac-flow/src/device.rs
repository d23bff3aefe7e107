//! Device choice and the CPU's denormal mode.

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
