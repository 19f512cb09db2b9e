//! Shared helpers of the CLI tests: run the built binary from the repository root.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// 4 GiB: a corrupt length that makes the binary try a multi-gigabyte allocation fails (and a
/// test sees it) instead of passing on a machine with memory to spare.
pub const ADDRESS_SPACE: u64 = 4 << 30;

pub use wsmap_test_support::repo_root as root;
pub use wsmap_test_support::ScratchDir;

pub fn wsmap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wsmap"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run wsmap")
}

/// A fresh scratch directory for one test (removed at its end unless it fails).
pub fn tmpdir(name: &str) -> ScratchDir {
    ScratchDir::new(&format!("cli-test-{name}"))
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

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

pub fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_wsmap"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Temporary output files in `dir`.
pub fn temps(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(wsmap_mcap::TEMP_SUFFIX))
        .collect();
    v.sort();
    v
}

/// Waits until the run has started writing (its temporary file exists): no fixed sleep that a
/// fast machine could outrun.
pub fn wait_for_temp(dir: &Path, child: &mut Child) -> PathBuf {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(t) = temps(dir).pop() {
            return t;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("wsmap ended ({status}) before writing");
        }
        assert!(Instant::now() < deadline, "no temporary file after 60 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

pub fn send(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    let r = unsafe { libc::kill(child.id() as i32, sig) };
    assert_eq!(r, 0, "kill: {}", std::io::Error::last_os_error());
}

/// Every message (topic, bytes) of an MCAP file, in order.
pub fn messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    let buf = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.data.into_owned())
        })
        .collect()
}

/// `data/jobs/NAME.toml` with `edits` (from → to) applied, written into `dir` with absolute
/// mechanism paths.
/// Writes the job file `job`: the mechanism `data/robots/{robot}.toml` (by its absolute path),
/// then `rest` (its sampler, maps and output tables).
pub fn robot_job(job: PathBuf, robot: &str, rest: &str) -> PathBuf {
    let mechanism = root().join(format!("data/robots/{robot}.toml"));
    std::fs::write(&job, format!("mechanism = {:?}\n{rest}", s(&mechanism))).unwrap();
    job
}

pub fn job_from(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let text = std::fs::read_to_string(root().join(format!("data/jobs/{name}.toml"))).unwrap();
    let mut text = text.replace(
        "\"../robots/",
        &format!("\"{}/", root().join("data/robots").display()),
    );
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no {from:?}");
        text = text.replace(from, to);
    }
    let job = dir.join(format!("{name}.toml"));
    std::fs::write(&job, text).unwrap();
    job
}

pub fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}
