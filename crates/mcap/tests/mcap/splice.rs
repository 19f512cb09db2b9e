//! Chunks copied as they are ([`MapWriter::copy_chunk`]) and [`stream_chunks`]: the copy's
//! messages are the source's, header and bytes; its summary, statistics and CRCs are right for
//! wsmap's check and for the mcap crate; a cut or damaged file is an error, never a panic.

use std::path::{Path, PathBuf};

use wsmap_mcap::stream::{stream_chunks, Item, Record};
use wsmap_mcap::*;

use crate::common::{options, test_dir, Columns, DIM_Q, DIM_SIGMA, MEASURES};

fn layout() -> ConfigurationLayout {
    ConfigurationLayout::new(DIM_Q as u32, DIM_SIGMA as u32, &MEASURES)
}

/// Twelve batches, in MCAP chunks of four (the channel records in one of their own).
fn source(dir: &Path, compression: Compression) -> PathBuf {
    let opts = WriterOptions {
        chunk_size: 1 << 20,
        ..options(compression)
    };
    let mut w = MapWriter::create(dir.join("source.mcap"), opts).unwrap();
    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout())
        .unwrap();
    w.end_chunk().unwrap();
    for i in 0..12 {
        Columns::new(i * 1000, 50 + i as usize)
            .write(&mut w, ch)
            .unwrap();
        if i % 4 == 3 {
            w.end_chunk().unwrap();
        }
    }
    w.finish(true).unwrap()
}

/// Each message: channel id, sequence, log time, publish time, topic, data.
fn messages(path: &Path) -> Vec<(u16, u32, u64, u64, String, Vec<u8>)> {
    let buf = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let c = &m.channel;
            (
                c.id,
                m.sequence,
                m.log_time,
                m.publish_time,
                c.topic.clone(),
                m.data.into_owned(),
            )
        })
        .collect()
}

/// `source` into a new file: its chunks of only raw records copied, the others' records
/// decoded and written again; then one message on a channel of the copy's own.
fn copy(source: &Path, to: &Path, compression: Compression) -> (PathBuf, u64) {
    let opts = WriterOptions {
        copy_chunks: true,
        ..options(compression)
    };
    let mut w = MapWriter::create(to, opts).unwrap();
    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout())
        .unwrap();
    let id = w.channel_id(ch).unwrap();
    let mut copied = 0;
    let mut batch = OwnedBatch::new(MEASURES.len());
    let mut buf = Vec::new();
    stream_chunks(source, |item| -> Result<()> {
        match item {
            Item::Chunk(c) if c.first_offset == Some(0) => {
                copied += 1;
                w.copy_chunk(ch, c.record, c.indexes)
            }
            Item::Chunk(c) => c.records(source, &mut buf, |r| -> Result<()> {
                if let Record::Message { channel_id, data } = r {
                    assert_eq!(channel_id, id);
                    batch.decode_into(data, &layout()).unwrap();
                    let mut cols = Vec::new();
                    w.write_configurations(ch, &batch.view(&mut cols))?;
                }
                Ok(())
            }),
            Item::Record(_) => Ok(()),
        }
    })
    .unwrap();
    let own = w.add_binary_channel("/own", "own", "own-1").unwrap();
    w.write_binary(own, b"after the copies").unwrap();
    (w.finish(true).unwrap(), copied)
}

#[test]
fn copied_chunks_make_a_valid_file_with_the_source_messages() {
    let dir = test_dir("splice");
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let src = source(&dir, compression);
        let (dst, copied) = copy(&src, &dir.join("copy.mcap"), compression);
        assert_eq!(copied, 3);
        let (want, got) = (messages(&src), messages(&dst));
        assert_eq!(got.len(), want.len() + 1);
        assert_eq!(got[..want.len()], want[..]);
        let last = &got[want.len()];
        assert_eq!(
            (last.1, last.2, last.3),
            (0, 12, 12),
            "numbered after the copies"
        );

        // wsmap's check: every CRC, every chunk index against its chunk.
        let s = inspect(&dst).unwrap();
        assert!(s.unverified_crcs.is_empty(), "{:?}", s.unverified_crcs);
        assert_eq!(s.statistics.message_count, 13);
        assert_eq!(s.statistics.chunk_count, 5);
        assert_eq!(s.channels[0].2, 12);
        // The mcap crate's summary reader agrees.
        let buf = std::fs::read(&dst).unwrap();
        let summary = mcap::Summary::read(&buf).unwrap().unwrap();
        let stats = summary.stats.unwrap();
        assert_eq!(summary.chunk_indexes.len(), 5);
        assert_eq!((stats.message_start_time, stats.message_end_time), (0, 12));
        for c in &summary.chunk_indexes {
            assert_eq!(buf[c.chunk_start_offset as usize], 0x06, "a chunk record");
            for &at in c.message_index_offsets.values() {
                assert_eq!(buf[at as usize], 0x07, "a message index record");
            }
        }
    }
}

#[test]
fn copying_needs_the_option_and_a_whole_chunk() {
    let dir = test_dir("splice-refusals");
    let src = source(&dir, Compression::Zstd);
    let mut chunks = Vec::new();
    stream_chunks(&src, |item| -> Result<()> {
        if let Item::Chunk(c) = item {
            chunks.push((c.record.to_vec(), c.indexes.to_vec()));
        }
        Ok(())
    })
    .unwrap();
    let (record, indexes) = &chunks[1];
    let mut w = MapWriter::create(dir.join("plain.mcap"), options(Compression::Zstd)).unwrap();
    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout())
        .unwrap();
    assert!(w.copy_chunk(ch, record, indexes).is_err());
    let opts = WriterOptions {
        copy_chunks: true,
        ..options(Compression::Zstd)
    };
    let mut w = MapWriter::create(dir.join("copy.mcap"), opts).unwrap();
    let other = w.add_binary_channel("/first", "first", "first-1").unwrap();
    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout())
        .unwrap();
    // Messages of channel 1, which is another channel here.
    assert!(w.copy_chunk(ch, record, indexes).is_err());
    let _ = other;
    let mut w = MapWriter::create(dir.join("copy2.mcap"), {
        WriterOptions {
            copy_chunks: true,
            ..options(Compression::Zstd)
        }
    })
    .unwrap();
    let ch = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout())
        .unwrap();
    assert!(w
        .copy_chunk(ch, &record[..record.len() - 1], indexes)
        .is_err());
    assert!(w
        .copy_chunk(ch, record, &indexes[..indexes.len() - 1])
        .is_err());
    assert!(w.copy_chunk(ch, record, &[]).is_err(), "no messages");
}

#[test]
fn every_cut_of_a_file_is_an_error_for_stream_chunks() {
    let dir = test_dir("splice-cuts");
    let src = source(&dir, Compression::Zstd);
    let (dst, _) = copy(&src, &dir.join("copy.mcap"), Compression::Zstd);
    let read = |p: &Path| -> Result<usize> {
        let mut n = 0;
        let mut buf = Vec::new();
        stream_chunks(p, |item| -> Result<()> {
            if let Item::Chunk(c) = item {
                c.records(p, &mut buf, |_| -> Result<()> {
                    n += 1;
                    Ok(())
                })?;
            }
            Ok(())
        })?;
        Ok(n)
    };
    assert!(read(&dst).unwrap() > 13);
    let bytes = std::fs::read(&dst).unwrap();
    // The data section ends at the DataEnd record: cuts before it are errors.
    let data_end = bytes
        .windows(13)
        .rposition(|w| w[0] == 0x0f && w[1..9] == 4u64.to_le_bytes())
        .unwrap();
    let cut = dir.join("cut.mcap");
    let step = data_end / 150 + 1;
    for n in (0..data_end).step_by(step) {
        std::fs::write(&cut, &bytes[..n]).unwrap();
        assert!(read(&cut).is_err(), "read {n} bytes of {}", bytes.len());
    }
    for i in (0..bytes.len()).step_by(step) {
        let mut b = bytes.clone();
        b[i] ^= 0x5a;
        std::fs::write(&cut, &b).unwrap();
        // In the data section, the data section's CRC (or a chunk's) catches it.
        let r = read(&cut);
        if i < data_end {
            assert!(r.is_err(), "flipped byte {i}");
        }
    }
}
