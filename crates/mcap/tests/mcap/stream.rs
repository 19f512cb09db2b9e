//! The streaming reader and the indexed metadata read: what a full read sees, and every cut or
//! flipped byte an error, never a panic.

use std::collections::BTreeMap;

use wsmap_mcap::stream::{read_metadata, read_summary, stream, Record};
use wsmap_mcap::{Compression, Error, METADATA_RUN};

use crate::common::{options, test_dir, write_sample};

fn read_all(path: &std::path::Path) -> Result<(usize, Vec<String>), Error> {
    let (mut messages, mut names) = (0, Vec::new());
    stream(path, |r| -> Result<(), Error> {
        match r {
            Record::Message { .. } => messages += 1,
            Record::Metadata { name, .. } => names.push(name),
            Record::Channel { .. } => {}
        }
        Ok(())
    })?;
    Ok((messages, names))
}

#[test]
fn streaming_and_indexed_reads_agree_with_the_file() {
    let dir = test_dir("stream");
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let path = write_sample(&dir.join("s.mcap"), options(compression), true);
        let summary = wsmap_mcap::inspect(&path).unwrap();
        let (messages, names) = read_all(&path).unwrap();
        assert_eq!(messages as u64, summary.statistics.message_count);
        assert!(names.iter().any(|n| n == METADATA_RUN), "{names:?}");
        let run: BTreeMap<String, String> = read_metadata(&path, METADATA_RUN).unwrap().unwrap();
        assert_eq!(Some(&run), summary.metadata(METADATA_RUN));
        assert_eq!(read_metadata(&path, "no such record").unwrap(), None);
        // The summary's channels and the records asked for, as the mcap crate reads them.
        let bytes = std::fs::read(&path).unwrap();
        let theirs = mcap::Summary::read(&bytes).unwrap().unwrap();
        let found = read_summary(&path, &[METADATA_RUN, "no such record"])
            .unwrap()
            .unwrap();
        let mut channels: Vec<_> = theirs
            .channels
            .values()
            .map(|c| {
                (
                    c.id,
                    c.topic.clone(),
                    c.message_encoding.clone(),
                    c.metadata.clone(),
                )
            })
            .collect();
        channels.sort();
        let mut mine: Vec<_> = found
            .channels
            .iter()
            .map(|c| {
                (
                    c.id,
                    c.topic.clone(),
                    c.message_encoding.clone(),
                    c.metadata.clone(),
                )
            })
            .collect();
        mine.sort();
        assert!(!mine.is_empty());
        assert_eq!(mine, channels);
        assert_eq!(found.metadata.keys().collect::<Vec<_>>(), [METADATA_RUN]);
        assert_eq!(found.metadata.get(METADATA_RUN), Some(&run));
        // A damaged channel record in the summary: `read_summary` says so; `read_metadata`,
        // which does not read channels, still finds its record.
        let summary_start = {
            let footer = bytes.len() - 8 - 29;
            u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize
        };
        let mut damaged = bytes.clone();
        let mut at = summary_start;
        loop {
            let len = u64::from_le_bytes(damaged[at + 1..at + 9].try_into().unwrap()) as usize;
            if damaged[at] == 0x04 {
                // The topic's length, past the record's end.
                damaged[at + 13..at + 17].copy_from_slice(&u32::MAX.to_le_bytes());
                break;
            }
            at += 9 + len;
        }
        let damaged_path = dir.join("damaged-channel.mcap");
        std::fs::write(&damaged_path, &damaged).unwrap();
        assert!(read_summary(&damaged_path, &[METADATA_RUN]).is_err());
        assert_eq!(
            read_metadata(&damaged_path, METADATA_RUN).unwrap(),
            Some(run.clone())
        );

        // Every cut is an error for both readers; flipped bytes never panic.
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.join("cut.mcap");
        // About 100 cuts and 100 flips per file, spread over every record.
        let step = bytes.len() / 100 + 1;
        for n in (0..bytes.len()).step_by(step) {
            std::fs::write(&cut, &bytes[..n]).unwrap();
            assert!(
                read_all(&cut).is_err(),
                "streamed {n} bytes of {}",
                bytes.len()
            );
            assert!(
                read_metadata(&cut, METADATA_RUN).is_err(),
                "indexed {n} bytes"
            );
            assert!(
                read_summary(&cut, &[METADATA_RUN]).is_err(),
                "summary of {n} bytes"
            );
        }
        let flipped = dir.join("flipped.mcap");
        for i in (0..bytes.len()).step_by(step) {
            let mut b = bytes.clone();
            b[i] ^= 0x5a;
            std::fs::write(&flipped, &b).unwrap();
            let _ = read_all(&flipped);
            let _ = read_metadata(&flipped, METADATA_RUN);
            let _ = read_summary(&flipped, &[METADATA_RUN]);
        }
    }
}
