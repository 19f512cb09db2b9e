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

#[test]
fn nothing_at_final_path_until_finish() {
    let dir = test_dir("nothing_at_final_path_until_finish");
    let path = dir.join("run.mcap");
    let mut w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    assert_eq!(w.path(), path);
    assert_eq!(w.temp_path(), dir.join("run.mcap.tmp"));
    one_batch(&mut w);
    assert!(!path.exists(), "final path must not exist before finish");
    assert!(dir.join("run.mcap.tmp").exists());
    let done = w.finish(true).unwrap();
    assert_eq!(done, path);
    assert!(path.exists());
    assert!(!dir.join("run.mcap.tmp").exists(), "temp file renamed away");
    assert_eq!(inspect(&path).unwrap().complete(), Some(true));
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

#[test]
fn stale_temp_file_is_overwritten() {
    let dir = test_dir("stale_temp_file_is_overwritten");
    std::fs::write(dir.join("run.mcap.tmp"), vec![0xAB; 10_000]).unwrap();
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Zstd), true);
    assert!(inspect(path).is_ok());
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

/// Runs a small job against a temp file that is a symlink to /dev/full, where every write
/// fails with ENOSPC as on a full disk. Returns the first error.
#[cfg(target_os = "linux")]
fn full_disk_job(name: &str, rows: usize) -> Option<(Error, std::path::PathBuf)> {
    let dir = test_dir(name);
    if !Path::new("/dev/full").exists() {
        println!("skip: no /dev/full");
        return None;
    }
    let path = dir.join("run.mcap");
    std::os::unix::fs::symlink("/dev/full", dir.join("run.mcap.tmp")).unwrap();
    // The buffered header fits in memory, so create() itself succeeds.
    let mut w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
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
    assert!(
        std::fs::symlink_metadata(dir.join("run.mcap.tmp")).is_err(),
        "temp removed"
    );
    Some((err, path))
}

#[cfg(target_os = "linux")]
#[test]
fn full_disk_is_an_error_not_a_panic() {
    // Small and large (~20 MB, beyond the 8 MiB write buffer) batches.
    for (name, rows) in [("full_disk_small", 5), ("full_disk_large", 250_000)] {
        let Some((err, path)) = full_disk_job(name, rows) else {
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
    if !Path::new("/dev/full").exists() {
        println!("skip: no /dev/full");
        return;
    }
    let path = dir.join("run.mcap");
    std::os::unix::fs::symlink("/dev/full", dir.join("run.mcap.tmp")).unwrap();
    // Nothing but the buffered header before finish: the failure must come from finish.
    let w = MapWriter::create(&path, options(Compression::Zstd)).unwrap();
    let err = w.finish(false).unwrap_err();
    assert!(matches!(err, Error::Write { .. }), "{err:?}");
    assert!(err.to_string().contains("No space left on device"), "{err}");
    assert!(!path.exists());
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
