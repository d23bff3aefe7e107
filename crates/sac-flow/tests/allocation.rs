//! A learner libtorch cannot allocate is an error, not a panic. Alone in its
//! process: it lowers the process's address-space limit for the one call.

use sac_flow::{SacConfig, SacError};

fn vm_size() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmSize:")).unwrap();
    line["VmSize:".len()..].trim().trim_end_matches("kB").trim().parse::<u64>().unwrap() * 1024
}

#[test]
#[cfg(target_os = "linux")]
fn a_learner_too_big_for_the_memory_left_is_an_error() {
    // libtorch loaded first, so that the limit applies to the learner alone.
    let _warm =
        sac_flow::Sac::new(SacConfig { critic_hidden: 8, ..SacConfig::default() }, 2, 2, tch::Device::Cpu).unwrap();
    // Networks, targets and moments of about 240 MB; 64 MB left to allocate.
    let config = SacConfig { critic_hidden: 2048, ..SacConfig::default() };
    let mut old = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: `getrlimit` and `setrlimit` read and write the structs they are given.
    unsafe {
        assert_eq!(libc::getrlimit(libc::RLIMIT_AS, &raw mut old), 0);
        let tight = libc::rlimit { rlim_cur: vm_size() + (64 << 20), rlim_max: old.rlim_max };
        assert_eq!(libc::setrlimit(libc::RLIMIT_AS, &raw const tight), 0);
    }
    let built = sac_flow::Sac::new(config, 2, 2, tch::Device::Cpu);
    // SAFETY: as above.
    unsafe { assert_eq!(libc::setrlimit(libc::RLIMIT_AS, &raw const old), 0) };
    let Err(err) = built else { panic!("a learner of about 240 MB was built with 64 MB left") };
    assert!(matches!(err, SacError::Torch(_)), "{err}");
    assert!(err.to_string().contains("building the learner"), "{err}");
}
