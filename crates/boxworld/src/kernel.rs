//! The step's SIMD kernels, chosen at run time.
//!
//! The step of a chunk of environments is one function compiled three times: for
//! the baseline x86-64 (SSE2, which every x86-64 CPU has, and every other target),
//! for AVX2 (with the rest of the `x86-64-v3` level: FMA, BMI1/2, F16C, LZCNT,
//! MOVBE) and for AVX-512 (`x86-64-v4`: F, BW, CD, DQ, VL). A batch starts with
//! [`Kernel::preferred`]: AVX2 where the CPU has it, so the default build runs on any
//! x86-64 and is as fast as one built for `x86-64-v3` where it can be.
//!
//! The AVX-512 kernel is there to be chosen ([`crate::Batch::set_kernel`]), not the
//! default: the compiler uses 512-bit vectors in it, and of the machines we measured
//! on (`docs/performance.md`), on an Intel CPU it was no faster than AVX2 at any
//! batch size and slower at some, as wide vectors often are on CPUs that lower their
//! clock for them, and on an AMD CPU with AVX-512 it was ahead in some runs and
//! behind in others, with no steady difference.
//!
//! Every kernel gives the same trajectories bit for bit: the step uses only
//! IEEE-754 operations that round the same at every vector width (no fused
//! multiply-add is written, and Rust never fuses a multiplication and an addition
//! on its own), and no reduction changes order.

use std::fmt;
use std::str::FromStr;

/// One compilation of the step (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// The target's baseline: SSE2 (four `f32` lanes) on x86-64.
    Portable,
    /// AVX2 and the rest of `x86-64-v3` (eight `f32` lanes).
    Avx2,
    /// AVX-512 F, BW, CD, DQ and VL on top of `x86-64-v3` (sixteen `f32` lanes).
    Avx512,
}

impl Kernel {
    /// Every kernel, narrowest first.
    pub const ALL: [Kernel; 3] = [Kernel::Portable, Kernel::Avx2, Kernel::Avx512];

    /// Whether this CPU can run the kernel.
    pub fn is_supported(self) -> bool {
        match self {
            Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                    && std::arch::is_x86_feature_detected!("bmi1")
                    && std::arch::is_x86_feature_detected!("bmi2")
                    && std::arch::is_x86_feature_detected!("f16c")
                    && std::arch::is_x86_feature_detected!("lzcnt")
                    && std::arch::is_x86_feature_detected!("movbe")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                Kernel::Avx2.is_supported()
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512cd")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The kernels this CPU can run, narrowest first.
    pub fn supported() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.is_supported()).collect()
    }

    /// The kernel a new batch steps with: AVX2 where this CPU has it, else the
    /// portable one (see the module documentation for why not AVX-512).
    pub fn preferred() -> Kernel {
        if Kernel::Avx2.is_supported() { Kernel::Avx2 } else { Kernel::Portable }
    }

    /// The kernel's name, as [`Kernel::from_str`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }
}

impl fmt::Display for Kernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Kernel {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Kernel::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown kernel `{s}`: expected one of portable, avx2, avx512"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_the_preferred_is_supported() {
        for k in Kernel::ALL {
            assert_eq!(k.name().parse::<Kernel>().unwrap(), k);
        }
        assert!("avx".parse::<Kernel>().unwrap_err().contains("portable, avx2, avx512"));
        assert!(Kernel::preferred().is_supported());
        assert_eq!(Kernel::supported().first(), Some(&Kernel::Portable));
        assert_eq!(Kernel::Avx2.is_supported(), Kernel::preferred() == Kernel::Avx2);
        // The levels nest: a CPU with AVX-512 has AVX2.
        assert!(!Kernel::Avx512.is_supported() || Kernel::Avx2.is_supported());
    }
}
