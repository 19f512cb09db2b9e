//! The streaming reader and the indexed metadata read: what a full read sees, and every cut or
//! flipped byte an error, never a panic.

use std::collections::BTreeMap;

use wsmap_mcap::stream::{read_metadata, read_summary, stream, ChunkReader, Record};
use wsmap_mcap::{Compression, Error, METADATA_RUN};

use crate::common::{options, test_dir, write_sample};
use crate::corrupt::{layout, reseal};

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
        let key = |id: u16, topic: &str, encoding: &str, meta: &BTreeMap<String, String>| {
            (id, topic.to_owned(), encoding.to_owned(), meta.clone())
        };
        let mut channels: Vec<_> = theirs
            .channels
            .values()
            .map(|c| key(c.id, &c.topic, &c.message_encoding, &c.metadata))
            .collect();
        channels.sort();
        let mut mine: Vec<_> = found
            .channels
            .iter()
            .map(|c| key(c.id, &c.topic, &c.message_encoding, &c.metadata))
            .collect();
        mine.sort();
        assert!(!mine.is_empty());
        assert_eq!(mine, channels);
        assert_eq!(found.metadata.keys().collect::<Vec<_>>(), [METADATA_RUN]);
        assert_eq!(found.metadata.get(METADATA_RUN), Some(&run));
        // Its chunk index, as the mcap crate reads it; each chunk read where it lies is the
        // file's bytes there, and its records decode.
        let want: Vec<(u64, u64, Vec<u16>)> = theirs
            .chunk_indexes
            .iter()
            .map(|c| {
                let channels = c.message_index_offsets.keys().copied().collect();
                (c.chunk_start_offset, c.chunk_length, channels)
            })
            .collect();
        let got: Vec<(u64, u64, Vec<u16>)> = found
            .chunks
            .iter()
            .map(|c| (c.offset, c.length, c.channels.clone()))
            .collect();
        assert_eq!(got, want);
        if compression != Compression::None {
            assert!(!got.is_empty(), "{compression:?}: chunks");
        }
        let at: Vec<(u64, u64)> = got.iter().map(|c| (c.0, c.1)).collect();
        let mut reader = ChunkReader::default();
        let (mut seen, mut messages, mut buf) = (0, 0, Vec::new());
        reader
            .read_chunks_at(&path, &at, |c| -> Result<(), Error> {
                let (offset, length) = at[seen];
                let file = &bytes[offset as usize..(offset + length) as usize];
                assert!(&c.record[..] == file, "chunk {seen}");
                seen += 1;
                c.records(&path, &mut buf, |r| {
                    messages += matches!(r, Record::Message { .. }) as u64;
                    Ok::<(), Error>(())
                })
            })
            .unwrap();
        assert_eq!(seen, at.len());
        if !at.is_empty() {
            assert_eq!(messages, summary.statistics.message_count);
            // Outside the file, or not at a chunk: an error naming the file, never a panic.
            let len = bytes.len() as u64;
            for bad in [
                (len - 5, 100),
                (at[0].0 + 1, at[0].1),
                (0, 8),
                (at[0].0, 1 << 40),
            ] {
                let e = reader
                    .read_chunks_at(&path, &[bad], |_| Ok::<(), Error>(()))
                    .expect_err("not a chunk");
                assert!(e.to_string().contains("s.mcap"), "{e}");
            }
        }
        // A damaged channel record in the summary: with its CRC left as it was, the summary
        // CRC refuses it; resealed, `read_summary`'s channel parser does. `read_metadata`, which
        // reads no channel, still finds its record.
        let l = layout(&bytes);
        let channel = l
            .records
            .iter()
            .find(|r| r.opcode == 0x04 && r.pos >= l.summary_start)
            .expect("a channel in the summary");
        let mut damaged = bytes.clone();
        // The topic's length, past the record's end.
        damaged[channel.pos + 13..channel.pos + 17].copy_from_slice(&u32::MAX.to_le_bytes());
        let damaged_path = dir.join("damaged-channel.mcap");
        std::fs::write(&damaged_path, &damaged).unwrap();
        let e = read_summary(&damaged_path, &[METADATA_RUN]).expect_err("damaged");
        assert!(e.to_string().contains("summary section's CRC"), "{e}");
        reseal(&mut damaged, &l, bytes.len());
        std::fs::write(&damaged_path, &damaged).unwrap();
        let e = read_summary(&damaged_path, &[METADATA_RUN]).expect_err("damaged");
        assert!(e.to_string().contains("damaged channel record"), "{e}");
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
