//! `wsmap inspect` on missing, damaged and unfinished files: exit status 2 and one line naming
//! the file, never a panic or an allocation failure, under a 4 GiB address-space limit.

use crate::common::*;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use wsmap_mcap::{Compression, ConfigurationBatch, ConfigurationLayout, MapWriter, WriterOptions};
use wsmap_test_support::Rng;

/// `wsmap inspect FILE` with its address space limited to 4 GiB, so a corrupt length that
/// makes it try a multi-gigabyte allocation fails (and the test sees it) instead of passing
/// on a machine with memory to spare.
fn inspect_limited(file: &Path) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wsmap"));
    cmd.arg("inspect").arg(file);
    #[cfg(unix)]
    limit(&mut cmd, libc::RLIMIT_AS as i32, ADDRESS_SPACE, false);
    cmd.output().expect("run wsmap inspect")
}

/// A small finished file: two zstd chunks, metadata, summary.
fn sample(dir: &Path, compression: Compression) -> PathBuf {
    let path = dir.join("good.mcap");
    let mut w = MapWriter::create(
        &path,
        WriterOptions {
            compression,
            chunk_size: 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let ch = w
        .add_configuration_channel("/c", ConfigurationLayout::new(2, 2, &["yoshikawa"]))
        .unwrap();
    for b in 0..4u64 {
        let index: Vec<u64> = (b * 30..b * 30 + 30).collect();
        let q: Vec<f64> = (0..60).map(|i| (i as f64 * 0.1).sin()).collect();
        let sigma: Vec<f64> = (0..60).map(|i| 1.0 / (i as f64 + 1.0)).collect();
        let m: Vec<f64> = (0..30).map(|i| i as f64).collect();
        w.write_configurations(
            ch,
            &ConfigurationBatch {
                index: &index,
                q: &q,
                sigma: &sigma,
                measures: &[&m],
                ..Default::default()
            },
        )
        .unwrap();
    }
    w.finish(true).unwrap()
}

/// The top-level records of a good file: (position, opcode, content length).
fn records(buf: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos < buf.len() - 8 {
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap()) as usize;
        out.push((pos, buf[pos], len));
        pos += 9 + len;
    }
    out
}

/// Checks the one-line error of a failed `wsmap inspect FILE`.
fn assert_clean_error(o: &Output, file: &Path, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: {err}");
    assert_eq!(err.lines().count(), 1, "{what}: one line: {err}");
    assert!(err.starts_with("wsmap: error: "), "{what}: {err}");
    assert!(
        err.contains(&file.display().to_string()),
        "{what}: names the file: {err}"
    );
    for bad in ["panicked", "memory allocation", "RUST_BACKTRACE"] {
        assert!(!err.contains(bad), "{what}: {err}");
    }
}

#[test]
fn missing_unreadable_and_empty_inputs_exit_2() {
    let dir = tmpdir("inspect-inputs");
    let missing = dir.join("missing.mcap");
    let o = inspect_limited(&missing);
    assert_clean_error(&o, &missing, "missing file");
    assert!(String::from_utf8_lossy(&o.stderr).contains("No such file"));

    let o = inspect_limited(&dir);
    assert_clean_error(&o, &dir, "a directory");

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let o = inspect_limited(&empty);
    assert_clean_error(&o, &empty, "empty file");

    let text = dir.join("text.mcap");
    std::fs::write(&text, b"mechanism = \"ur5.toml\"\n").unwrap();
    let o = inspect_limited(&text);
    assert_clean_error(&o, &text, "not MCAP");
    assert!(String::from_utf8_lossy(&o.stderr).contains("not an MCAP file"));
}

#[test]
fn a_good_file_reports_its_crcs() {
    let dir = tmpdir("inspect-good");
    let good = sample(&dir, Compression::Zstd);
    let o = inspect_limited(&good);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("integrity: ") && out.contains(" CRCs verified"),
        "{out}"
    );
    assert!(!out.contains("not verified"), "{out}");
}

#[test]
fn an_unfinished_file_says_so() {
    let dir = tmpdir("inspect-unfinished");
    let good = std::fs::read(sample(&dir, Compression::Zstd)).unwrap();
    let data_end = records(&good).iter().find(|r| r.1 == 0x0F).unwrap().0;
    // Everything a writer had flushed before it was killed, up to a record boundary.
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &good[..data_end]).unwrap();
    let o = inspect_limited(&cut);
    assert_clean_error(&o, &cut, "unfinished");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unfinished") && err.contains("interrupted"),
        "{err}"
    );
    // And cut in the middle of a record.
    std::fs::write(&cut, &good[..good.len() / 2]).unwrap();
    let o = inspect_limited(&cut);
    assert_clean_error(&o, &cut, "cut");
    assert!(String::from_utf8_lossy(&o.stderr).contains("truncated"));
}

/// A few hundred seeded mutations through the binary: each exits 2 with one clean line where
/// the library rejects the bytes, 0 where it accepts them (the library's own test checks which
/// it must reject). Runs under the 4 GiB address-space limit.
#[test]
fn damaged_files_exit_2_with_one_line() {
    let dir = tmpdir("inspect-damaged");
    let mut rng = Rng::new(0x13);
    let mut tried = 0;
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let good = std::fs::read(sample(&dir, compression)).unwrap();
        let recs = records(&good);
        let data_end = recs.iter().find(|r| r.1 == 0x0F).unwrap().0;
        let footer = recs.iter().find(|r| r.1 == 0x02).unwrap().0;
        let file = dir.join("damaged.mcap");
        for i in 0..100 {
            let mut b = good.clone();
            // Half of them with the data and summary CRCs zeroed ("not recorded"), so the
            // change behind them meets the structural checks instead of a CRC mismatch.
            if i % 2 == 1 {
                b[data_end + 9..data_end + 13].fill(0);
                b[footer + 25..footer + 29].fill(0);
            }
            let (pos, _, len) = recs[rng.below(recs.len() as u64) as usize];
            match i % 5 {
                0 => {
                    let p = rng.below(b.len() as u64) as usize;
                    b[p] ^= 1 + rng.below(255) as u8;
                }
                1 => b.truncate(rng.below(b.len() as u64) as usize),
                2 => b[pos + 1..pos + 9].copy_from_slice(&u64::MAX.to_le_bytes()),
                3 => {
                    // A 4-byte field near the start of a record (often a string length).
                    let off = pos + 9 + rng.below(len.clamp(1, 40) as u64) as usize;
                    let v = [u32::MAX, 0x7FFF_FFFF, 0x4000_0000, 0][rng.below(4) as usize];
                    if off + 4 <= b.len() {
                        b[off..off + 4].copy_from_slice(&v.to_le_bytes());
                    }
                }
                _ => {
                    let off = pos + 9 + rng.below(len.clamp(1, 40) as u64) as usize;
                    let v = [u64::MAX, 1 << 63, u64::MAX - 8, 0][rng.below(4) as usize];
                    if off + 8 <= b.len() {
                        b[off..off + 8].copy_from_slice(&v.to_le_bytes());
                    }
                }
            }
            std::fs::write(&file, &b).unwrap();
            let want = wsmap_mcap::inspect_bytes(&file, &b);
            let o = inspect_limited(&file);
            let what = format!("{compression:?} mutation {i}");
            match want {
                Err(_) => assert_clean_error(&o, &file, &what),
                Ok(_) => {
                    assert!(
                        o.status.success(),
                        "{what}: {}",
                        String::from_utf8_lossy(&o.stderr)
                    );
                }
            }
            tried += 1;
        }
    }
    assert_eq!(tried, 300);
}
