//! Chunks copied verbatim into a [`crate::MapWriter`]'s file (see
//! [`crate::MapWriter::copy_chunk`]), and the summary section that then has to be written
//! anew: the mcap crate's writer counts neither the copied chunks nor their messages, nor
//! their bytes in the data section's CRC.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Cursor, Seek, SeekFrom, Write};
use std::sync::{Arc, Mutex};

use binrw::BinWrite;
use mcap::records::{self, op, ChunkIndex};

use crate::check::{MAGIC, RECORD_HEAD};
use crate::pieces::PieceFile;
use crate::writeback::Writeback;

/// The file under the mcap writer of a writer that copies chunks: every byte (the mcap
/// writer's and the copied ones alike) passes here, counted and hashed, so the position and
/// the data section's CRC are the whole file's. The mcap writer is set not to seek
/// (`disable_seeking`: chunks are assembled in memory), so the bytes come in file order.
pub(crate) struct Spliced {
    file: BufWriter<PieceFile>,
    position: u64,
    crc: crc32fast::Hasher,
    writeback: Writeback,
}

/// What the mcap writer writes to.
pub(crate) enum Sink {
    /// A plain buffered file (runs: the mcap writer seeks back to each chunk's header).
    Plain(BufWriter<PieceFile>),
    /// Shared with the [`crate::MapWriter`], which writes the copied chunks into it.
    Shared(Arc<Mutex<Spliced>>),
}

impl Spliced {
    pub(crate) fn new(file: BufWriter<PieceFile>) -> Self {
        Self {
            writeback: Writeback::new(&file.get_ref().0),
            file,
            position: 0,
            crc: crc32fast::Hasher::new(),
        }
    }

    pub(crate) fn position(&self) -> u64 {
        self.position
    }

    /// The CRC of every byte so far.
    pub(crate) fn crc(&self) -> u32 {
        self.crc.clone().finalize()
    }

    pub(crate) fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        if buf.len() >= 1 << 16 {
            // A chunk: to the file directly, not copied into the buffer first.
            return self.write_hashed(buf, crc32fast::hash(buf));
        }
        self.file.write_all(buf)?;
        self.crc.update(buf);
        self.position += buf.len() as u64;
        Ok(())
    }

    /// [`Spliced::write_all`] of bytes whose CRC-32 is `crc` (checked in debug builds), to the
    /// file directly (the buffer flushed first).
    pub(crate) fn write_hashed(&mut self, buf: &[u8], crc: u32) -> io::Result<()> {
        debug_assert_eq!(
            crc32fast::hash(buf),
            crc,
            "the CRC given for a copied chunk"
        );
        self.file.flush()?;
        self.file.get_mut().write_all(buf)?;
        self.crc.combine(&crc32fast::Hasher::new_with_initial_len(
            crc,
            buf.len() as u64,
        ));
        self.position += buf.len() as u64;
        // Every byte so far is in the file.
        self.writeback.written(self.position);
        Ok(())
    }

    pub(crate) fn into_file(self) -> io::Result<File> {
        Ok(self.file.into_inner().map_err(|e| e.into_error())?.0)
    }
}

fn lock(s: &Mutex<Spliced>) -> std::sync::MutexGuard<'_, Spliced> {
    // A panic while holding it leaves bytes half-written either way; the writer is then
    // dropped and its temporary file removed.
    s.lock().unwrap_or_else(|e| e.into_inner())
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Self::Plain(f) => f.write(buf),
            Self::Shared(s) => lock(s).write_all(buf).map(|()| buf.len()),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match self {
            Self::Plain(f) => f.flush(),
            Self::Shared(s) => lock(s).file.flush(),
        }
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match self {
            Self::Plain(f) => f.seek(pos),
            Self::Shared(s) => match pos {
                SeekFrom::Current(0) => Ok(lock(s).position),
                _ => Err(io::Error::new(
                    io::ErrorKind::Unsupported,
                    "a writer that copies chunks only appends",
                )),
            },
        }
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        match self {
            Self::Plain(f) => f.stream_position(),
            Self::Shared(s) => Ok(lock(s).position),
        }
    }
}

/// A chunk record and the message index records after it, as [`parse_chunk`] found them.
pub(crate) struct CopiedChunk {
    /// The chunk's index entry, its offsets relative to the chunk record's start.
    pub index: ChunkIndex,
    /// Messages per channel.
    pub counts: BTreeMap<u16, u64>,
}

/// Reads the header of the chunk record `chunk` (opcode and length included) and the message
/// index records `indexes` that follow it. `Err` says what is wrong.
pub(crate) fn parse_chunk(chunk: &[u8], indexes: &[u8]) -> Result<CopiedChunk, String> {
    let word = |b: &[u8], at: usize| -> Option<u64> {
        Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
    };
    let bad = |what: &str| format!("a damaged chunk record ({what})");
    if chunk.first() != Some(&op::CHUNK)
        || word(chunk, 1) != Some(chunk.len().saturating_sub(RECORD_HEAD) as u64)
    {
        return Err(bad("its opcode or length"));
    }
    let body = &chunk[RECORD_HEAD..];
    let start = word(body, 0).ok_or_else(|| bad("too short"))?;
    let end = word(body, 8).ok_or_else(|| bad("too short"))?;
    let uncompressed_size = word(body, 16).ok_or_else(|| bad("too short"))?;
    // uncompressed CRC (4 bytes) at 24, then the compression string.
    let name_len = body
        .get(28..32)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4")) as usize)
        .ok_or_else(|| bad("too short"))?;
    let compression = body
        .get(32..32 + name_len)
        .and_then(|b| std::str::from_utf8(b).ok())
        .ok_or_else(|| bad("its compression"))?
        .to_owned();
    let compressed_size = word(body, 32 + name_len).ok_or_else(|| bad("too short"))?;
    if (body.len() - (40 + name_len)) as u64 != compressed_size {
        return Err(bad("its records' length"));
    }
    let mut message_index_offsets = BTreeMap::new();
    let mut counts = BTreeMap::new();
    let mut at = 0usize;
    while at < indexes.len() {
        let rest = &indexes[at..];
        let len = word(rest, 1).ok_or("a damaged message index")? as usize;
        if rest[0] != op::MESSAGE_INDEX || len < 6 || rest.len() - RECORD_HEAD < len {
            return Err("a damaged message index".to_owned());
        }
        let body = &rest[RECORD_HEAD..RECORD_HEAD + len];
        let channel = u16::from_le_bytes([body[0], body[1]]);
        let entries = u32::from_le_bytes(body[2..6].try_into().expect("4")) as usize;
        if entries != len - 6 || !entries.is_multiple_of(16) {
            return Err("a damaged message index".to_owned());
        }
        if message_index_offsets
            .insert(channel, (chunk.len() + at) as u64)
            .is_some()
        {
            return Err(format!("two message indexes of channel {channel}"));
        }
        counts.insert(channel, (entries / 16) as u64);
        at += RECORD_HEAD + len;
    }
    Ok(CopiedChunk {
        index: ChunkIndex {
            message_start_time: start,
            message_end_time: end,
            chunk_start_offset: 0,
            chunk_length: chunk.len() as u64,
            message_index_offsets,
            message_index_length: indexes.len() as u64,
            compression,
            compressed_size,
            uncompressed_size,
        },
        counts,
    })
}

fn record<T>(out: &mut Vec<u8>, opcode: u8, body: &T)
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    let mut buf = Vec::new();
    body.write_le(&mut Cursor::new(&mut buf))
        .expect("encoding into a Vec cannot fail");
    out.push(opcode);
    out.extend_from_slice(&(buf.len() as u64).to_le_bytes());
    out.extend_from_slice(&buf);
}

/// The end of a file whose data section ends at `data_end` with CRC `data_crc`: the DataEnd
/// record, the summary section (as the mcap writer writes it: schemas, channels, statistics,
/// chunk indexes, metadata indexes, summary offsets) and the footer. `summary` is the mcap
/// writer's; `copied` the chunks it did not see, with their messages per channel.
pub(crate) fn tail(
    data_end: u64,
    data_crc: u32,
    summary: &mcap::Summary,
    copied: &[ChunkIndex],
    copied_counts: &BTreeMap<u16, u64>,
) -> Vec<u8> {
    let mut out = Vec::new();
    record(
        &mut out,
        op::DATA_END,
        &records::DataEnd {
            data_section_crc: data_crc,
        },
    );
    let summary_start = data_end + out.len() as u64;
    let mut offsets = Vec::new();
    let mut group = |out: &mut Vec<u8>, opcode: u8, from: usize| {
        if out.len() > from {
            offsets.push(records::SummaryOffset {
                group_opcode: opcode,
                group_start: data_end + from as u64,
                group_length: (out.len() - from) as u64,
            });
        }
    };

    let from = out.len();
    let mut schemas: Vec<_> = summary.schemas.values().collect();
    schemas.sort_by_key(|s| s.id);
    for s in schemas {
        let mut header = Vec::new();
        records::SchemaHeader {
            id: s.id,
            name: s.name.clone(),
            encoding: s.encoding.clone(),
        }
        .write_le(&mut Cursor::new(&mut header))
        .expect("encoding into a Vec cannot fail");
        out.push(op::SCHEMA);
        out.extend_from_slice(&((header.len() + 4 + s.data.len()) as u64).to_le_bytes());
        out.extend_from_slice(&header);
        out.extend_from_slice(&(s.data.len() as u32).to_le_bytes());
        out.extend_from_slice(&s.data);
    }
    group(&mut out, op::SCHEMA, from);

    let from = out.len();
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    for c in channels {
        record(
            &mut out,
            op::CHANNEL,
            &records::Channel {
                id: c.id,
                schema_id: c.schema.as_ref().map_or(0, |s| s.id),
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                metadata: c.metadata.clone(),
            },
        );
    }
    group(&mut out, op::CHANNEL, from);

    let mut chunks: Vec<ChunkIndex> = summary
        .chunk_indexes
        .iter()
        .chain(copied)
        .cloned()
        .collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let mut stats = summary.stats.clone().unwrap_or_default();
    let had_messages = stats.message_count > 0;
    for (&ch, &n) in copied_counts {
        *stats.channel_message_counts.entry(ch).or_insert(0) += n;
        stats.message_count += n;
    }
    for (i, c) in copied.iter().enumerate() {
        if i == 0 && !had_messages {
            (stats.message_start_time, stats.message_end_time) =
                (c.message_start_time, c.message_end_time);
        }
        stats.message_start_time = stats.message_start_time.min(c.message_start_time);
        stats.message_end_time = stats.message_end_time.max(c.message_end_time);
    }
    stats.chunk_count = chunks.len() as u32;
    let from = out.len();
    record(&mut out, op::STATISTICS, &stats);
    group(&mut out, op::STATISTICS, from);

    let from = out.len();
    for c in &chunks {
        record(&mut out, op::CHUNK_INDEX, c);
    }
    group(&mut out, op::CHUNK_INDEX, from);

    let from = out.len();
    for m in &summary.metadata_indexes {
        record(&mut out, op::METADATA_INDEX, m);
    }
    group(&mut out, op::METADATA_INDEX, from);

    let summary_offset_start = data_end + out.len() as u64;
    for o in offsets {
        record(&mut out, op::SUMMARY_OFFSET, &o);
    }
    // The footer's CRC covers the summary section and the footer up to the CRC itself.
    out.push(op::FOOTER);
    out.extend_from_slice(&20u64.to_le_bytes());
    out.extend_from_slice(&summary_start.to_le_bytes());
    out.extend_from_slice(&summary_offset_start.to_le_bytes());
    let from = (summary_start - data_end) as usize;
    let crc = crc32fast::hash(&out[from..]);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(MAGIC);
    out
}
