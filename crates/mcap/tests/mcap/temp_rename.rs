//! Temp-file-and-rename behaviour and error reporting.

use crate::common;

use std::path::Path;

use common::*;
use wsmap_mcap::*;

fn one_batch(w: &mut MapWriter) {
    let layout = ConfigurationLayout::new(DIM_Q as u32, DIM_SIGMA as u32, &MEASURES);
    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout)
        .unwrap();
    Columns::new(0, 10).write(w, ch).unwrap();
}

/// The temporary files in `dir` (any writer's).
fn temps(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(TEMP_SUFFIX))
        .collect();
    v.sort();
    v
}

#[test]
fn nothing_at_final_path_until_finish() {
    let dir = test_dir("nothing_at_final_path_until_finish");
    let path = dir.join("run.mcap");
    let mut w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    assert_eq!(w.path(), path);
    let temp = w.temp_path().to_owned();
    assert_eq!(
        temp.parent(),
        Some(dir.as_path()),
        "same directory: atomic rename"
    );
    let name = temp.file_name().unwrap().to_string_lossy().into_owned();
    let pid = format!("-{}-", std::process::id());
    assert!(
        name.starts_with("run.mcap.") && name.ends_with(TEMP_SUFFIX) && name.contains(&pid),
        "recognisable temporary name: {name}"
    );
    one_batch(&mut w);
    assert!(!path.exists(), "final path must not exist before finish");
    assert_eq!(temps(&dir), std::slice::from_ref(&temp));
    let done = w.finish(true).unwrap();
    assert_eq!(done, path);
    assert!(path.exists());
    assert!(temps(&dir).is_empty(), "temp file renamed away");
    assert_eq!(inspect(&path).unwrap().complete(), Some(true));
}

#[test]
fn concurrent_writers_of_one_path_do_not_share_a_temporary_file() {
    let dir = test_dir("concurrent_writers_of_one_path");
    let path = dir.join("run.mcap");
    let mut a = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    let mut b = MapWriter::create(&path, options(Compression::Lz4)).unwrap();
    assert_ne!(a.temp_path(), b.temp_path());
    one_batch(&mut a);
    one_batch(&mut b);
    b.finish(true).unwrap();
    assert_eq!(inspect(&path).unwrap().compressions, ["lz4"]);
    // The later finish wins, with a whole file; the first is never corrupted by the second.
    a.finish(false).unwrap();
    let s = inspect(&path).unwrap();
    assert_eq!(
        (s.compressions.as_slice(), s.complete()),
        (&["zstd".to_string()][..], Some(false))
    );
    let buf = std::fs::read(&path).unwrap();
    assert_eq!(mcap::MessageStream::new(&buf).unwrap().count(), 1);
    assert!(temps(&dir).is_empty());
}

#[test]
fn finish_false_marks_file_incomplete() {
    let dir = test_dir("finish_false_marks_file_incomplete");
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Zstd), false);
    let s = inspect(&path).unwrap();
    assert_eq!(s.complete(), Some(false));
    assert_eq!(s.metadata(METADATA_RUN).unwrap()[KEY_COMPLETE], "false");
    // Still a full, readable file.
    assert_eq!(s.statistics.message_count, 7);
    let buf = std::fs::read(&path).unwrap();
    assert_eq!(mcap::MessageStream::new(&buf).unwrap().count(), 7);
}

#[test]
fn drop_without_finish_leaves_nothing() {
    let dir = test_dir("drop_without_finish_leaves_nothing");
    let path = dir.join("run.mcap");
    let mut w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    one_batch(&mut w);
    drop(w);
    assert!(!path.exists());
    assert!(
        !dir.join("run.mcap.tmp").exists(),
        "temp file removed on drop"
    );
}

#[test]
fn panic_while_writing_leaves_nothing() {
    let dir = test_dir("panic_while_writing_leaves_nothing");
    let path = dir.join("run.mcap");
    let p = path.clone();
    let result = std::panic::catch_unwind(move || {
        let mut w = MapWriter::create(&p, options(Compression::Lz4)).unwrap();
        one_batch(&mut w);
        panic!("engine bug");
    });
    assert!(result.is_err());
    assert!(!path.exists());
    assert!(!dir.join("run.mcap.tmp").exists());
}

#[test]
fn an_existing_file_is_only_replaced_on_success() {
    let dir = test_dir("an_existing_file_is_only_replaced_on_success");
    let path = dir.join("run.mcap");
    std::fs::write(&path, b"previous result").unwrap();
    let mut w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    one_batch(&mut w);
    drop(w);
    assert_eq!(std::fs::read(&path).unwrap(), b"previous result");
    let w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    w.finish(true).unwrap();
    assert!(inspect(&path).is_ok());
}

#[cfg(target_os = "linux")]
#[test]
fn stale_temporaries_of_dead_processes_are_removed() {
    let dir = test_dir("stale_temporaries_of_dead_processes_are_removed");
    let path = dir.join("run.mcap");
    // This host's tag, as the writer spells it.
    let w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    let name = w
        .temp_path()
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    drop(w);
    let host = name
        .strip_prefix("run.mcap.")
        .and_then(|n| n.strip_suffix(TEMP_SUFFIX))
        .and_then(|n| n.rsplitn(3, '-').nth(2))
        .unwrap()
        .to_owned();
    // No process has pid 4 000 000 000 (Linux caps pids at 2²²); pid 1 always runs.
    let dead = dir.join(format!("run.mcap.{host}-4000000000-0{TEMP_SUFFIX}"));
    let live = dir.join(format!("run.mcap.{host}-1-0{TEMP_SUFFIX}"));
    let other_host = dir.join(format!("run.mcap.elsewhere-4000000000-0{TEMP_SUFFIX}"));
    let other_file = dir.join(format!("other.mcap.{host}-4000000000-0{TEMP_SUFFIX}"));
    for p in [&dead, &live, &other_host, &other_file] {
        std::fs::write(p, vec![0xAB; 1000]).unwrap();
    }
    let path = write_sample(&path, options(Compression::Zstd), true);
    assert!(inspect(path).is_ok());
    assert!(!dead.exists(), "a dead run's temporary file is removed");
    assert!(live.exists() && other_host.exists() && other_file.exists());
}

fn assert_create_error(path: &Path) {
    let err = MapWriter::create(path, WriterOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, Error::Create { .. }), "{err:?}");
    assert!(
        msg.contains(&path.display().to_string()),
        "names the path: {msg}"
    );
}

#[test]
fn missing_directory_is_a_clear_error() {
    let dir = test_dir("missing_directory_is_a_clear_error");
    let path = dir.join("no/such/dir/run.mcap");
    assert_create_error(&path);
    let msg = MapWriter::create(&path, WriterOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("No such file or directory"), "{msg}");
    assert!(!path.exists());
}

#[test]
fn directory_as_output_is_rejected() {
    let dir = test_dir("directory_as_output_is_rejected");
    let err = MapWriter::create(&dir, WriterOptions::default()).unwrap_err();
    assert!(matches!(err, Error::InvalidPath { .. }), "{err:?}");
    assert!(err.to_string().contains(&dir.display().to_string()));
    assert!(matches!(
        MapWriter::create("/", WriterOptions::default()),
        Err(Error::InvalidPath { .. })
    ));
}

#[cfg(unix)]
#[test]
fn read_only_directory_is_a_clear_error() {
    use std::os::unix::fs::PermissionsExt;
    let dir = test_dir("read_only_directory_is_a_clear_error");
    let ro = dir.join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    let path = ro.join("run.mcap");
    match MapWriter::create(&path, WriterOptions::default()) {
        Err(err) => {
            assert!(matches!(err, Error::Create { .. }), "{err:?}");
            let msg = err.to_string();
            assert!(msg.contains(&path.display().to_string()), "{msg}");
            assert!(msg.contains("ermission denied"), "{msg}");
        }
        // root ignores directory permissions; the /proc test below still covers root.
        Ok(w) => {
            drop(w);
            println!("skip: running with CAP_DAC_OVERRIDE (root), a 0555 directory is writable");
        }
    }
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[cfg(target_os = "linux")]
#[test]
fn unwritable_filesystem_is_a_clear_error() {
    // procfs refuses new files even for root.
    assert_create_error(Path::new("/proc/wsmap-mcap-test/run.mcap"));
    assert_create_error(Path::new("/proc/run.mcap"));
}

/// A full file system: a 256 KiB tmpfs mounted at `dir/fs` and filled up, unmounted on drop.
/// `None` (the test skips, saying so) where mounting is not allowed.
#[cfg(target_os = "linux")]
struct FullDisk(std::path::PathBuf);

#[cfg(target_os = "linux")]
impl FullDisk {
    fn mount(dir: &Path) -> Option<Self> {
        let at = dir.join("fs");
        std::fs::create_dir_all(&at).unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs"])
            .arg(&at)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            println!("skip: cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN)");
            return None;
        }
        let disk = FullDisk(at);
        // Fill it: every later write fails with ENOSPC, as on a full disk.
        let mut f = std::fs::File::create(disk.0.join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while std::io::Write::write_all(&mut f, &block).is_ok() {}
        Some(disk)
    }
}

#[cfg(target_os = "linux")]
impl Drop for FullDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// Runs a small job on a full file system. Returns the first error. `copy`: with a writer
/// made to copy chunks (a merge's), whose every byte goes through its spliced file.
#[cfg(target_os = "linux")]
fn full_disk_job(name: &str, rows: usize, copy: bool) -> Option<(Error, std::path::PathBuf)> {
    let dir = test_dir(name);
    let disk = FullDisk::mount(&dir)?;
    let path = disk.0.join("run.mcap");
    let options = WriterOptions {
        copy_chunks: copy,
        ..options(Compression::Zstd)
    };
    // The buffered header fits in memory, so create() itself succeeds.
    let mut w = MapWriter::create(&path, options).unwrap();
    let job = |w: &mut MapWriter| -> Result<()> {
        let layout = ConfigurationLayout::new(DIM_Q as u32, DIM_SIGMA as u32, &MEASURES);
        let ch = w.add_configuration_channel(TOPIC_CONFIGURATIONS, layout)?;
        Columns::new(0, rows).write(w, ch)?;
        Columns::new(0, rows).write(w, ch)
    };
    let err = match job(&mut w) {
        Err(first) => {
            // Every later call fails fast, repeating the first error.
            let again = w.add_grid_channel(TOPIC_SLICE).unwrap_err();
            assert!(matches!(again, Error::Poisoned { .. }), "{again:?}");
            assert!(again.to_string().contains("No space left"), "{again}");
            let fin = w.finish(true).unwrap_err();
            assert!(matches!(fin, Error::Poisoned { .. }), "{fin:?}");
            first
        }
        Ok(()) => w.finish(true).unwrap_err(),
    };
    assert!(!path.exists(), "nothing at the final path");
    assert!(temps(&disk.0).is_empty(), "temp removed");
    Some((err, path))
}

#[cfg(target_os = "linux")]
#[test]
fn full_disk_is_an_error_not_a_panic() {
    // Small and large (~20 MB, beyond the 8 MiB write buffer) batches, for a run's writer and
    // a merge's.
    for (name, rows, copy) in [
        ("full_disk_small", 5, false),
        ("full_disk_large", 250_000, false),
        ("full_disk_small_copy", 5, true),
        ("full_disk_large_copy", 250_000, true),
    ] {
        let Some((err, path)) = full_disk_job(name, rows, copy) else {
            return;
        };
        let msg = err.to_string();
        assert!(matches!(err, Error::Write { .. }), "{err:?}");
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(msg.contains("No space left on device"), "{msg}");
    }
}

#[cfg(target_os = "linux")]
#[test]
fn full_disk_at_finish_is_reported() {
    let dir = test_dir("full_disk_at_finish_is_reported");
    let Some(disk) = FullDisk::mount(&dir) else {
        return;
    };
    let path = disk.0.join("run.mcap");
    // Nothing but the buffered header before finish: the failure must come from finish.
    let w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    let err = w.finish(false).unwrap_err();
    assert!(matches!(err, Error::Write { .. }), "{err:?}");
    assert!(err.to_string().contains("No space left on device"), "{err}");
    assert!(!path.exists());
    assert!(temps(&disk.0).is_empty());
}

#[cfg(unix)]
#[test]
fn non_regular_targets_are_refused_and_left_alone() {
    let dir = test_dir("non_regular_targets_are_refused");
    let fifo = dir.join("pipe.mcap");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    let mut targets = vec![std::path::PathBuf::from("/dev/null")];
    if made {
        targets.push(fifo.clone());
    }
    for t in &targets {
        let err = MapWriter::create(t, WriterOptions::default()).unwrap_err();
        assert!(matches!(err, Error::InvalidPath { .. }), "{t:?}: {err:?}");
        let msg = err.to_string();
        assert!(
            msg.contains(&t.display().to_string()) && msg.contains("regular files only"),
            "{msg}"
        );
    }
    if made {
        use std::os::unix::fs::FileTypeExt;
        assert!(
            std::fs::metadata(&fifo).unwrap().file_type().is_fifo(),
            "FIFO untouched"
        );
    }
    assert!(temps(&dir).is_empty());
}

#[cfg(unix)]
#[test]
fn a_symlink_to_a_file_replaces_the_file_and_keeps_the_link() {
    let dir = test_dir("a_symlink_to_a_file_replaces_the_file");
    let real = dir.join("real.mcap");
    std::fs::write(&real, b"old").unwrap();
    let link = dir.join("link.mcap");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    write_sample(&link, options(Compression::Zstd), true);
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(inspect(&real).is_ok());
    assert!(temps(&dir).is_empty());
}

#[test]
fn inspect_reports_bad_files_by_path() {
    let dir = test_dir("inspect_reports_bad_files_by_path");
    let missing = dir.join("missing.mcap");
    let err = inspect(&missing).unwrap_err();
    assert!(matches!(err, Error::Read { .. }), "{err:?}");
    assert!(err.to_string().contains(&missing.display().to_string()));

    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"not an mcap file at all, just some bytes").unwrap();
    let err = inspect(&garbage).unwrap_err();
    assert!(matches!(err, Error::Corrupt { offset: 0, .. }), "{err:?}");
    assert!(err.to_string().contains(&garbage.display().to_string()));

    // A truncated file (as a killed writer would leave) is rejected, not misread.
    let good = write_sample(&dir.join("good.mcap"), options(Compression::Zstd), true);
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = inspect(&cut).unwrap_err();
    assert!(matches!(err, Error::Truncated { .. }), "{err:?}");
    assert!(err.to_string().contains("truncated"), "{err}");
}
