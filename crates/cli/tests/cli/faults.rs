//! Fault tests: signals mid-run, a full disk, a read-only directory, concurrent writers of one
//! path, device and FIFO outputs, standard output on a full disk, thread bounds. Each checks
//! the documented exit status (docs/cli.md) and what is left at the output path.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common;
use common::{messages, robot_job, root, s, send, spawn, temps, tmpdir, wait_for_temp, wsmap};

/// A UR5 job far too long to finish during a test (5·10⁷ configurations), with a slice.
fn long_job(dir: &Path) -> PathBuf {
    robot_job(
        dir.join("long.toml"),
        "ur5",
        "[sampler]\nkind = \"random\"\ncount = 50000000\n[maps]\nvoxel_resolution = 0.1\n\
             [[maps.slices]]\ncolumns = [\"shoulder_lift\", \"elbow\"]\ncounts = [21, 21]\n\
             ranges = [[-3.0, 3.0], [-3.0, 3.0]]\n",
    )
}

/// A small UR5 job (`count` Sobol configurations).
fn small_job(dir: &Path, count: u64) -> PathBuf {
    robot_job(
        dir.join(format!("small-{count}.toml")),
        "ur5",
        &format!(
            "[sampler]\nkind = \"sobol\"\ncount = {count}\nseed = 3\n[maps]\nvoxel_resolution = 0.1\n"
        ),
    )
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn no_panic(o: &Output) {
    let e = stderr(o);
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "{e}"
    );
}

#[test]
fn sigint_and_sigterm_finish_a_valid_file_marked_incomplete() {
    for (sig, name, code) in [
        (libc::SIGINT, "SIGINT", 130),
        (libc::SIGTERM, "SIGTERM", 143),
    ] {
        let dir = tmpdir(&format!("signal-{name}"));
        let job = long_job(&dir);
        let out = dir.join("long.mcap");
        let mut child = spawn(&["run", s(&job), "-o", s(&out), "--quiet"]);
        wait_for_temp(&dir, &mut child);
        send(&child, sig);
        let o = child.wait_with_output().unwrap();
        no_panic(&o);
        assert_eq!(o.status.code(), Some(code), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(name), "{}", stderr(&o));
        assert!(temps(&dir).is_empty(), "{name}: temporary renamed");
        let ins = wsmap(&["inspect", s(&out)]);
        let text = String::from_utf8_lossy(&ins.stdout);
        assert!(ins.status.success(), "{}", stderr(&ins));
        assert!(text.contains("complete       false"), "{text}");
        // The slice is evaluated before the maps, so an interrupted run still has it.
        assert!(text.contains("/wsmap/map/slice/0"), "{text}");
        assert!(text.contains("/wsmap/map/voxels"), "{text}");
    }
}

#[test]
fn sigkill_leaves_a_recognisable_temporary_that_the_next_run_removes() {
    let dir = tmpdir("sigkill");
    let job = long_job(&dir);
    let out = dir.join("long.mcap");
    let mut child = spawn(&["run", s(&job), "-o", s(&out), "--quiet"]);
    let temp = wait_for_temp(&dir, &mut child);
    send(&child, libc::SIGKILL);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), None, "killed by a signal");
    assert!(!out.exists(), "nothing at the output path");
    let name = temp.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("long.mcap.") && name.ends_with(".wsmap-tmp"),
        "{name}"
    );
    assert!(temp.exists(), "SIGKILL cannot clean up");
    // The next run of the same output on this host removes it (its process is gone).
    let small = small_job(&dir, 2000);
    let o = wsmap(&["run", s(&small), "-o", s(&out), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(temps(&dir).is_empty(), "{:?}", temps(&dir));
    assert!(wsmap(&["inspect", s(&out)]).status.success());
}

/// A tmpfs of `size` mounted at `dir/name` (`ro` for read-only), unmounted on drop; `None`
/// where mounting is not allowed.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(dir: &Path, name: &str, opts: &str) -> Option<Self> {
        let at = dir.join(name);
        std::fs::create_dir_all(&at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", opts, "tmpfs"])
            .arg(&at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Mount(at))
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_is_exit_1_naming_the_file_and_leaves_nothing() {
    let dir = tmpdir("full-disk");
    // The built-in job with raw records writes ≈ 200 MB: far beyond 1 MiB.
    let (target, o) = match Mount::tmpfs(&dir, "fs", "size=1m") {
        Some(m) => {
            let out = m.0.join("ur5.mcap");
            let o = wsmap(&["run", "-o", s(&out), "--raw", "--quiet"]);
            assert!(
                stderr(&o).contains("No space left on device"),
                "{}",
                stderr(&o)
            );
            assert!(temps(&m.0).is_empty());
            (out, o)
        }
        None => {
            // No tmpfs (not root): a 1 MiB file-size limit, with SIGXFSZ ignored so the write
            // fails with EFBIG as on a quota.
            println!("no tmpfs mount allowed: using RLIMIT_FSIZE instead");
            let out = dir.join("ur5.mcap");
            let mut cmd = Command::new(env!("CARGO_BIN_EXE_wsmap"));
            cmd.args(["run", "-o", s(&out), "--raw", "--quiet"])
                .current_dir(root());
            common::limit(&mut cmd, libc::RLIMIT_FSIZE as i32, 1 << 20, true);
            let o = cmd.output().unwrap();
            assert!(stderr(&o).contains("File too large"), "{}", stderr(&o));
            assert!(temps(&dir).is_empty());
            (out, o)
        }
    };
    no_panic(&o);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains(s(&target)), "{}", stderr(&o));
    assert!(!target.exists());
}

#[test]
fn a_read_only_directory_is_exit_1_naming_the_file() {
    let dir = tmpdir("read-only");
    let small = small_job(&dir, 100);
    let mount = Mount::tmpfs(&dir, "ro", "ro,size=64k");
    let ro = match &mount {
        Some(m) => m.0.clone(),
        None => {
            use std::os::unix::fs::PermissionsExt;
            let ro = dir.join("ro-perm");
            std::fs::create_dir_all(&ro).unwrap();
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
            if std::fs::write(ro.join("probe"), b"").is_ok() {
                println!("skip: cannot make a read-only directory here (root without mount)");
                return;
            }
            ro
        }
    };
    let out = ro.join("out.mcap");
    let o = wsmap(&["run", s(&small), "-o", s(&out), "--quiet"]);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains(s(&out)), "{e}");
    assert!(
        e.contains("Read-only file system") || e.contains("Permission denied"),
        "{e}"
    );
    assert!(!out.exists());
}

#[test]
fn concurrent_writers_of_one_path_each_write_a_whole_file() {
    let dir = tmpdir("concurrent");
    let job = small_job(&dir, 200_000);
    let solo = dir.join("solo.mcap");
    let o = wsmap(&["run", s(&job), "-o", s(&solo), "--quiet", "--threads", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.join("shared.mcap");
    let args = ["run", s(&job), "-o", s(&out), "--quiet", "--threads", "1"];
    let (a, b) = (spawn(&args), spawn(&args));
    for o in [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()] {
        no_panic(&o);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(temps(&dir).is_empty(), "{:?}", temps(&dir));
    let ins = wsmap(&["inspect", s(&out)]);
    assert!(ins.status.success(), "{}", stderr(&ins));
    assert!(String::from_utf8_lossy(&ins.stdout).contains("complete       true"));
    // Whichever finished last, the file is that run's whole output.
    assert_eq!(messages(&out), messages(&solo));
}

#[test]
fn devices_and_fifos_are_refused_with_exit_2_and_left_alone() {
    let dir = tmpdir("devices");
    let small = small_job(&dir, 100);
    let fifo = dir.join("pipe.mcap");
    let c = std::ffi::CString::new(s(&fifo)).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    for target in [Path::new("/dev/null"), fifo.as_path()] {
        let started = Instant::now();
        let o = wsmap(&["run", s(&small), "-o", s(target), "--quiet"]);
        no_panic(&o);
        assert_eq!(o.status.code(), Some(2), "{target:?}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains(s(target)) && e.contains("regular files only"),
            "{e}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "refused, not blocked"
        );
    }
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    assert!(temps(&dir).is_empty());
    // `wsmap eval -o` shares the rule.
    let csv = dir.join("q.csv");
    std::fs::write(
        &csv,
        "shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3\n0,1,1,0,1,0\n",
    )
    .unwrap();
    let o = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/ur5.toml",
        "--configs",
        s(&csv),
        "--out",
        "/dev/null",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn standard_output_on_a_full_disk_is_exit_1_and_a_closed_pipe_is_quiet() {
    if !Path::new("/dev/full").exists() {
        println!("skip: no /dev/full");
        return;
    }
    let dir = tmpdir("stdout-full");
    let small = small_job(&dir, 100);
    let out = dir.join("small.mcap");
    for args in [
        vec!["run", s(&small), "-o", s(&out), "--quiet"],
        vec!["inspect", s(&out)],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_wsmap"))
            .args(&args)
            .current_dir(root())
            .stdout(std::fs::File::create("/dev/full").unwrap())
            .output()
            .unwrap();
        no_panic(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("cannot write to standard output: No space left on device"),
            "{}",
            stderr(&o)
        );
    }
    // The run's file is written before its report: it is there and complete.
    assert!(wsmap(&["inspect", s(&out)]).status.success());
    // A reader that goes away: no message, no panic.
    let mut child = Command::new(env!("CARGO_BIN_EXE_wsmap"))
        .args(["inspect", s(&out), "--job"])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
}

#[test]
fn thread_counts_are_bounded_with_an_error() {
    let dir = tmpdir("threads");
    let small = small_job(&dir, 100);
    let out = dir.join("t.mcap");
    for n in ["1000", "18446744073709551615"] {
        let o = wsmap(&["run", s(&small), "-o", s(&out), "--threads", n, "--quiet"]);
        no_panic(&o);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("--threads {n}: at most")),
            "{}",
            stderr(&o)
        );
    }
    let job = dir.join("many.toml");
    let text = std::fs::read_to_string(&small).unwrap();
    std::fs::write(&job, format!("threads = 100000\n{text}")).unwrap();
    let o = wsmap(&["run", s(&job), "-o", s(&out), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("many.toml: field `threads` = 100000"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists() && temps(&dir).is_empty());
    let o = wsmap(&["run", s(&small), "-o", s(&out), "--threads", "3", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The built-in example: the error alone, not announced first.
    let o = wsmap(&["run", "-o", s(&out), "--threads", "1000"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
}

#[test]
fn an_empty_shard_reads_back_as_empty_arrays() {
    let dir = tmpdir("empty-shard");
    let job = small_job(&dir, 3);
    let out = dir.join("empty.mcap");
    let o = wsmap(&[
        "run",
        s(&job),
        "-o",
        s(&out),
        "--raw",
        "--shard",
        "5/10",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let py = Command::new("python3")
        .arg("-c")
        .arg(format!(
            "import sys; sys.path.insert(0, 'scripts'); import read_wsmap as r\n\
             c = r.read_configurations({:?})\n\
             assert c['index'].shape == (0,) and c['q'].shape == (0, 6), c\n\
             print('ok')",
            s(&out)
        ))
        .current_dir(root())
        .output();
    match py {
        Ok(p) if String::from_utf8_lossy(&p.stderr).contains("No module named") => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI installs the Python reader"
            );
            println!("skip: the Python mcap reader is not installed");
        }
        Ok(p) => assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr)),
        Err(e) => println!("skip: python3: {e}"),
    }
}
