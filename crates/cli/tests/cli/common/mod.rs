//! Shared helpers of the CLI tests: run the built binary from the repository root.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// 4 GiB: a corrupt length that makes the binary try a multi-gigabyte allocation fails (and a
/// test sees it) instead of passing on a machine with memory to spare.
pub const ADDRESS_SPACE: u64 = 4 << 30;

pub use wsmap_test_support::repo_root as root;

pub fn wsmap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wsmap"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run wsmap")
}

/// A fresh scratch directory for one test.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wsmap-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Sets limit `resource` (`libc::RLIMIT_AS`, `RLIMIT_FSIZE`, …) to `bytes` in the child
/// before it execs; with `ignore_sigxfsz` a write past RLIMIT_FSIZE fails with EFBIG instead of
/// killing the child.
#[cfg(unix)]
pub fn limit(cmd: &mut Command, resource: i32, bytes: u64, ignore_sigxfsz: bool) {
    use std::os::unix::process::CommandExt;
    // SAFETY: only async-signal-safe calls (signal, setrlimit) between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            if ignore_sigxfsz {
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            }
            let lim = libc::rlimit {
                rlim_cur: bytes,
                rlim_max: bytes,
            };
            if libc::setrlimit(resource as _, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}
