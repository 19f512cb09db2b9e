//! Reading a wsmap MCAP file front to back in flat memory (a read buffer and one chunk),
//! for `wsmap merge`: channels, messages and metadata, every chunk's CRC checked before its
//! records are used, and the data section's CRC at its end.
//!
//! The records used are parsed here with checked lengths, not by the mcap crate's parsers
//! (which trust lengths: see `check.rs`); other records are skipped unparsed.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::Error;

/// Largest record (or decompressed chunk) accepted: wsmap writes chunks of a few MiB.
const RECORD_LIMIT: usize = 1 << 30;

/// One record of interest, borrowed from the reader's buffers.
#[derive(Debug)]
pub enum Record<'a> {
    /// A channel: its id, topic, message encoding and metadata.
    Channel {
        /// Channel id, as messages name it.
        id: u16,
        /// Topic.
        topic: &'a str,
        /// Message encoding.
        message_encoding: &'a str,
        /// Channel metadata (e.g. a configuration channel's layout).
        metadata: BTreeMap<String, String>,
    },
    /// A message on channel `channel_id`.
    Message {
        /// Its channel's id.
        channel_id: u16,
        /// The message data.
        data: &'a [u8],
    },
    /// A metadata record.
    Metadata {
        /// Record name.
        name: String,
        /// Its key/value pairs.
        metadata: BTreeMap<String, String>,
    },
}

struct Fields<'a>(&'a [u8]);

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let (head, rest) = self.0.split_at_checked(n)?;
        self.0 = rest;
        Some(head)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn str(&mut self) -> Option<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).ok()
    }
}

/// A `Map<string, string>`: its byte length, then key/value strings.
fn string_map(f: &mut Fields<'_>) -> Option<BTreeMap<String, String>> {
    let len = f.u32()? as usize;
    let mut map = Fields(f.take(len)?);
    let mut out = BTreeMap::new();
    while !map.0.is_empty() {
        let k = map.str()?.to_owned();
        let v = map.str()?.to_owned();
        out.insert(k, v);
    }
    Some(out)
}

fn parse(opcode: u8, data: &[u8]) -> Option<Option<Record<'_>>> {
    let mut f = Fields(data);
    Some(match opcode {
        op::CHANNEL => {
            let id = f.u16()?;
            let _schema = f.u16()?;
            let topic = f.str()?;
            let message_encoding = f.str()?;
            let metadata = string_map(&mut f)?;
            Some(Record::Channel {
                id,
                topic,
                message_encoding,
                metadata,
            })
        }
        op::MESSAGE => {
            let channel_id = f.u16()?;
            // sequence (4), log time (8), publish time (8)
            f.take(20)?;
            Some(Record::Message {
                channel_id,
                data: f.0,
            })
        }
        op::METADATA => {
            let name = f.str()?.to_owned();
            let metadata = string_map(&mut f)?;
            Some(Record::Metadata { name, metadata })
        }
        _ => None,
    })
}

/// Reads `path` front to back, calling `on_record` for every channel, message and metadata
/// record of the data section, in file order. Fails naming the file if it cannot be read,
/// is not MCAP, is damaged (a CRC, a record) or ends early (an unfinished file); an error from
/// `on_record` stops the read and is returned as it is.
pub fn stream<E: From<Error>>(
    path: &Path,
    mut on_record: impl FnMut(Record<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let read_err = |source| Error::Read {
        path: path.to_owned(),
        source,
    };
    let invalid = |reason: String| Error::Invalid {
        path: path.to_owned(),
        reason,
    };
    let mut file = std::fs::File::open(path).map_err(read_err)?;
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    let mut offset = 0u64;
    let mut in_data = true;
    while let Some(event) = reader.next_event() {
        match event {
            Err(mcap::McapError::UnexpectedEof) => {
                return Err(Error::Truncated {
                    path: path.to_owned(),
                    offset,
                    reason: "the file ends early (unfinished, or cut off)".to_owned(),
                }
                .into())
            }
            Err(e) => return Err(invalid(e.to_string()).into()),
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need.clamp(1 << 16, 1 << 22));
                let n = file.read(buf).map_err(read_err)?;
                offset += n as u64;
                reader.notify_read(n);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                if opcode == op::DATA_END {
                    in_data = false;
                }
                if !in_data {
                    continue;
                }
                match parse(opcode, data) {
                    None => {
                        return Err(
                            invalid(format!("a damaged record (opcode {opcode:#04x})")).into()
                        )
                    }
                    Some(None) => {}
                    Some(Some(record)) => on_record(record)?,
                }
            }
        }
    }
    Ok(())
}

/// The metadata record `name` of a finished file, read through its summary section's index
/// (the footer, the summary and one record: flat memory, no chunk decompressed). `None` when
/// the file has no such record; an error when it is unreadable, unfinished or not MCAP.
/// Lengths are checked; CRCs are not (a full read, [`stream`] or [`crate::inspect`], checks
/// them).
pub fn read_metadata(path: &Path, name: &str) -> Result<Option<BTreeMap<String, String>>, Error> {
    Ok(summary_inner(path, &[name], false)?.and_then(|mut s| s.metadata.remove(name)))
}

/// A channel record, owned (see [`FileSummary`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id, as messages name it.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
}

/// A chunk as the summary's chunk index lists it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkEntry {
    /// Where its chunk record starts in the file.
    pub offset: u64,
    /// The chunk record's length, opcode and length prefix included.
    pub length: u64,
    /// The channels it holds messages of.
    pub channels: Vec<u16>,
}

/// What [`read_summary`] found in a file's summary section.
#[derive(Clone, Debug, Default)]
pub struct FileSummary {
    /// The summary section's channel records, in its order.
    pub channels: Vec<ChannelInfo>,
    /// Its chunk index records, in its order.
    pub chunks: Vec<ChunkEntry>,
    /// Where the summary section starts (the data section ends before it).
    pub summary_start: u64,
    /// The metadata records asked for that the file has, by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// The channels and chunk index of a finished file and its metadata records named in `names`
/// (the first index entry of each name), read through its summary section as
/// [`read_metadata`] reads one record, the summary's CRC checked. `None` when the file has no
/// summary section.
pub fn read_summary(path: &Path, names: &[&str]) -> Result<Option<FileSummary>, Error> {
    summary_inner(path, names, true)
}

/// [`read_summary`]; `full`: the whole summary, its CRC checked, with its channels and chunk
/// index (else only the metadata records named, the rest skipped unparsed).
fn summary_inner(path: &Path, names: &[&str], full: bool) -> Result<Option<FileSummary>, Error> {
    use std::io::{Seek, SeekFrom};
    let read_err = |source| Error::Read {
        path: path.to_owned(),
        source,
    };
    let invalid = |reason: &str| Error::Invalid {
        path: path.to_owned(),
        reason: reason.to_owned(),
    };
    let mut file = std::fs::File::open(path).map_err(read_err)?;
    let len = file.metadata().map_err(read_err)?.len();
    use crate::check::{MAGIC, RECORD_HEAD, TAIL};
    // The Footer record (opcode, length, summary start, summary offset start, CRC).
    const FOOTER: u64 = (TAIL - MAGIC.len()) as u64;
    if len < (MAGIC.len() + TAIL) as u64 {
        return Err(invalid("too short for an MCAP file"));
    }
    let mut tail = [0u8; TAIL];
    let at = |file: &mut std::fs::File, pos: u64, buf: &mut [u8]| -> Result<(), Error> {
        file.seek(SeekFrom::Start(pos)).map_err(read_err)?;
        file.read_exact(buf).map_err(read_err)
    };
    at(&mut file, len - TAIL as u64, &mut tail)?;
    if &tail[FOOTER as usize..] != MAGIC || tail[0] != op::FOOTER {
        return Err(Error::Truncated {
            path: path.to_owned(),
            offset: len,
            reason: "no footer (an unfinished or cut-off file, or not MCAP)".to_owned(),
        });
    }
    let word = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8"));
    let summary_start = word(&tail[RECORD_HEAD..RECORD_HEAD + 8]);
    let footer_at = len - TAIL as u64;
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start >= footer_at || footer_at - summary_start > 1 << 30 {
        return Err(invalid("a summary section outside the file"));
    }
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    at(&mut file, summary_start, &mut summary)?;
    // The footer's summary CRC (0: none), over the summary and the footer up to it: a caller
    // that reads chunks where the summary says they are relies on it.
    let want = u32::from_le_bytes(
        tail[RECORD_HEAD + 16..RECORD_HEAD + 20]
            .try_into()
            .expect("4"),
    );
    if full && want != 0 {
        let mut crc = crc32fast::Hasher::new();
        crc.update(&summary);
        crc.update(&tail[..RECORD_HEAD + 16]);
        if crc.finalize() != want {
            return Err(invalid("the summary section's CRC does not match"));
        }
    }
    let mut found = FileSummary {
        summary_start,
        ..FileSummary::default()
    };
    let mut rest = &summary[..];
    while let Some((&opcode, after)) = rest.split_first() {
        let (n, after) = after
            .split_at_checked(8)
            .ok_or_else(|| invalid("a damaged summary record"))?;
        let n = usize::try_from(word(n)).unwrap_or(usize::MAX);
        let (body, after) = after
            .split_at_checked(n)
            .ok_or_else(|| invalid("a summary record longer than the section"))?;
        rest = after;
        if opcode == op::CHUNK_INDEX && full {
            let mut f = Fields(body);
            let entry = (|| {
                f.take(16)?;
                let offset = word(f.take(8)?);
                let length = word(f.take(8)?);
                let n = f.u32()? as usize;
                let map = f.take(n).filter(|m| m.len() % 10 == 0)?;
                let channels = map
                    .chunks_exact(10)
                    .map(|e| u16::from_le_bytes([e[0], e[1]]))
                    .collect();
                Some(ChunkEntry {
                    offset,
                    length,
                    channels,
                })
            })()
            .ok_or_else(|| invalid("a damaged chunk index"))?;
            found.chunks.push(entry);
            continue;
        }
        if opcode == op::CHANNEL && full {
            match parse(opcode, body) {
                Some(Some(Record::Channel {
                    id,
                    topic,
                    message_encoding,
                    metadata,
                })) => found.channels.push(ChannelInfo {
                    id,
                    topic: topic.to_owned(),
                    message_encoding: message_encoding.to_owned(),
                    metadata,
                }),
                _ => return Err(invalid("a damaged channel record in the summary")),
            }
            continue;
        }
        if opcode != op::METADATA_INDEX {
            continue;
        }
        let mut f = Fields(body);
        let (offset, length) = match (f.take(8), f.take(8)) {
            (Some(o), Some(l)) => (word(o), word(l)),
            _ => return Err(invalid("a damaged metadata index")),
        };
        let Some(name) = f
            .str()
            .filter(|n| names.contains(n) && !found.metadata.contains_key(*n))
        else {
            continue;
        };
        if length > 1 << 30 || offset.saturating_add(length) > summary_start || length < 9 {
            return Err(invalid(
                "a metadata index pointing outside the data section",
            ));
        }
        let mut record = vec![0u8; length as usize];
        at(&mut file, offset, &mut record)?;
        if record[0] != op::METADATA {
            return Err(invalid("a metadata index pointing at another record"));
        }
        match parse(op::METADATA, &record[9..]) {
            Some(Some(Record::Metadata { name: n, metadata })) if n == name => {
                found.metadata.insert(n, metadata);
            }
            _ => return Err(invalid("a damaged metadata record")),
        }
        if !full && found.metadata.len() == names.len() {
            // All that was asked for (the rest of the summary is not read).
            break;
        }
    }
    Ok(Some(found))
}

/// A chunk record of a file's data section, as [`stream_chunks`] read it.
#[derive(Debug)]
pub struct RawChunk<'a> {
    /// Where the chunk record starts in the file.
    pub offset: u64,
    /// The CRC-32 of `record` as it was read, when the read hashed it (a whole read, for the
    /// data section's CRC); `None` otherwise.
    pub crc: Option<u32>,
    /// The chunk record, opcode and length included. The callback may swap the buffer for
    /// another (e.g. to hand the chunk on without copying it); the reader reads the next chunk
    /// into whichever buffer it is left.
    pub record: &'a mut Vec<u8>,
    /// The message index records that follow it.
    pub indexes: &'a [u8],
    /// Its messages as the indexes list them: (channel id, log time), in the chunk's order.
    pub messages: Vec<(u16, u64)>,
    /// The first message's offset in the chunk's records (the bytes before it are other
    /// records: schemas, channels); `None` without messages.
    pub first_offset: Option<u64>,
}

/// One top-level item of a data section (see [`stream_chunks`]).
#[derive(Debug)]
pub enum Item<'a> {
    /// A chunk, compressed as it is in the file.
    Chunk(RawChunk<'a>),
    /// A channel, message or metadata record outside chunks.
    Record(Record<'a>),
}

impl RawChunk<'_> {
    /// Decompresses the chunk (its CRC checked) and calls `on_record` for each channel,
    /// message and metadata record in it; `buf` is reused between chunks. `path` names the
    /// file in errors.
    pub fn records<E: From<Error>>(
        &self,
        path: &Path,
        buf: &mut Vec<u8>,
        mut on_record: impl FnMut(Record<'_>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        let invalid = |reason: String| Error::Invalid {
            path: path.to_owned(),
            reason,
        };
        let body = &self.record[crate::check::RECORD_HEAD..];
        let mut f = Fields(body);
        let header = (|| {
            f.take(16)?;
            let size = u64::from_le_bytes(f.take(8)?.try_into().ok()?);
            let crc = f.u32()?;
            let codec = f.str()?;
            let len = u64::from_le_bytes(f.take(8)?.try_into().ok()?);
            (len == f.0.len() as u64).then_some((size, crc, codec, f.0))
        })();
        let (size, crc, codec, data) =
            header.ok_or_else(|| invalid("a damaged chunk record".to_owned()))?;
        if size > RECORD_LIMIT as u64 {
            return Err(invalid(format!("a chunk of {size} bytes uncompressed")).into());
        }
        let records: &[u8] = match codec {
            "" => data,
            "zstd" | "lz4" => {
                crate::check::decompress_into(codec, data, size as usize, buf)
                    .map_err(|e| invalid(format!("a chunk: {e}")))?;
                buf
            }
            other => return Err(invalid(format!("a chunk compressed with {other:?}")).into()),
        };
        if records.len() as u64 != size {
            return Err(invalid("a chunk shorter than its uncompressed size".to_owned()).into());
        }
        if crc != 0 && crc32fast::hash(records) != crc {
            return Err(invalid("a chunk's CRC does not match its records".to_owned()).into());
        }
        let mut rest = records;
        while !rest.is_empty() {
            let opcode = rest[0];
            let len = rest
                .get(1..9)
                .map(|b| u64::from_le_bytes(b.try_into().expect("8")))
                .and_then(|n| usize::try_from(n).ok())
                .filter(|&n| n <= rest.len() - 9)
                .ok_or_else(|| invalid("a damaged record in a chunk".to_owned()))?;
            let (record, after) = rest[9..].split_at(len);
            rest = after;
            match parse(opcode, record) {
                None => {
                    return Err(invalid(format!("a damaged record (opcode {opcode:#04x})")).into())
                }
                Some(None) => {}
                Some(Some(r)) => on_record(r)?,
            }
        }
        Ok(())
    }
}

/// Reads `path`'s data section front to back without decompressing it: each chunk, with the
/// message index records after it, and each channel, message or metadata record outside
/// chunks, in file order (memory: a read buffer and one compressed chunk). The data section's
/// CRC is checked at its end (after every item was handed over: a caller that wrote them out
/// drops its output on this error). Fails naming the file as [`stream`] does.
pub fn stream_chunks<E: From<Error>>(
    path: &Path,
    on_item: impl FnMut(Item<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    ChunkReader::default().read(path, on_item)
}

/// The buffers of [`stream_chunks`], kept from one file to the next (one allocation for many
/// files' chunks, not one per file).
#[derive(Default)]
pub struct ChunkReader {
    chunk: Vec<u8>,
    indexes: Vec<u8>,
    body: Vec<u8>,
    /// The data section's CRC as the last whole read found it: `Some(0)` when the file has
    /// none (MCAP allows that), which leaves data passed on still compressed unchecked.
    data_crc: Option<u32>,
}

impl ChunkReader {
    /// The data section's CRC of the last [`ChunkReader::read`] that reached its end (`0`:
    /// the file has none).
    pub fn data_crc(&self) -> Option<u32> {
        self.data_crc
    }

    /// [`stream_chunks`] with these buffers.
    pub fn read<E: From<Error>>(
        &mut self,
        path: &Path,
        on_item: impl FnMut(Item<'_>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        chunks_inner(self, path, None, on_item)
    }

    /// The chunk records of `path` at `chunks` (offset and length, as [`ChunkEntry`] lists
    /// them), each handed to `on_chunk` as [`ChunkReader::read`] hands chunks (without their
    /// message indexes): the chunks a caller needs, read without walking the data section.
    /// Each must be a whole, well-formed chunk record inside the file; the data section's CRC
    /// is not checked (each chunk's own CRC is, when its records are read).
    pub fn read_chunks_at<E: From<Error>>(
        &mut self,
        path: &Path,
        chunks: &[(u64, u64)],
        mut on_chunk: impl FnMut(RawChunk<'_>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        use std::io::{Seek, SeekFrom};
        let read_err = |source| Error::Read {
            path: path.to_owned(),
            source,
        };
        let mut file = std::fs::File::open(path).map_err(read_err)?;
        let len = file.metadata().map_err(read_err)?.len();
        for &(offset, length) in chunks {
            let invalid = |reason: String| Error::Invalid {
                path: path.to_owned(),
                reason: format!("the chunk at byte {offset}: {reason}"),
            };
            if length > RECORD_LIMIT as u64 {
                return Err(invalid(format!("a record of {length} bytes")).into());
            }
            if offset.saturating_add(length) > len {
                return Err(invalid(format!("{length} bytes, past the end of the file")).into());
            }
            let record = &mut self.chunk;
            // Zeroed only where it grows (the read overwrites it).
            record.resize(length as usize, 0);
            file.seek(SeekFrom::Start(offset)).map_err(read_err)?;
            file.read_exact(record).map_err(read_err)?;
            crate::splice::parse_chunk(record, &[]).map_err(invalid)?;
            on_chunk(RawChunk {
                offset,
                crc: None,
                record,
                indexes: &[],
                messages: Vec::new(),
                first_offset: None,
            })?;
        }
        Ok(())
    }

    /// [`ChunkReader::read`], but a chunk's compressed records are read only when
    /// `wanted(messages, first_offset)` (as in [`RawChunk`]) says so; the others are skipped
    /// unread (seeked over) and not handed to `on_item`. The data section's CRC is then not
    /// checked.
    pub fn read_wanted<E: From<Error>>(
        &mut self,
        path: &Path,
        mut wanted: impl FnMut(&[(u16, u64)], Option<u64>) -> bool,
        on_item: impl FnMut(Item<'_>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        chunks_inner(self, path, Some(&mut wanted), on_item)
    }
}

type Wanted<'w> = &'w mut dyn FnMut(&[(u16, u64)], Option<u64>) -> bool;

fn chunks_inner<E: From<Error>>(
    bufs: &mut ChunkReader,
    path: &Path,
    mut wanted: Option<Wanted<'_>>,
    mut on_item: impl FnMut(Item<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    use crate::check::{MAGIC, RECORD_HEAD};
    let invalid = |reason: String| Error::Invalid {
        path: path.to_owned(),
        reason,
    };
    let file = std::fs::File::open(path).map_err(|source| Error::Read {
        path: path.to_owned(),
        source,
    })?;
    let mut input = Input {
        path,
        reader: std::io::BufReader::with_capacity(1 << 20, file),
        offset: 0,
    };
    let mut magic = [0u8; 8];
    if !input.fill(&mut magic)? || &magic != MAGIC {
        return Err(invalid("not an MCAP file (no magic)".to_owned()).into());
    }
    let mut crc = crc32fast::Hasher::new();
    crc.update(&magic);
    let ChunkReader {
        chunk,
        indexes,
        body,
        data_crc,
    } = bufs;
    *data_crc = None;
    // A record head read past a chunk's indexes, for the next turn.
    let mut held: Option<[u8; RECORD_HEAD]> = None;
    loop {
        let head = match held.take() {
            Some(h) => h,
            None => {
                let mut h = [0u8; RECORD_HEAD];
                if !input.fill(&mut h)? {
                    return Err(input.truncated().into());
                }
                h
            }
        };
        if head[0] == op::DATA_END {
            input.read_body(&head, body)?;
            let want = body
                .get(RECORD_HEAD..RECORD_HEAD + 4)
                .map(|b| u32::from_le_bytes(b.try_into().expect("4")))
                .ok_or_else(|| invalid("a damaged data end record".to_owned()))?;
            if want != 0 && wanted.is_none() && crc.finalize() != want {
                return Err(invalid("the data section's CRC does not match".to_owned()).into());
            }
            if wanted.is_none() {
                *data_crc = Some(want);
            }
            return Ok(());
        }
        if head[0] != op::CHUNK {
            input.read_body(&head, body)?;
            crc.update(body);
            match parse(head[0], &body[RECORD_HEAD..]) {
                None => {
                    return Err(
                        invalid(format!("a damaged record (opcode {:#04x})", head[0])).into(),
                    )
                }
                Some(None) => {}
                Some(Some(r)) => on_item(Item::Record(r))?,
            }
            continue;
        }
        // Where the body starts, to come back to (skipping) or hash (reading).
        let body_at = input.offset;
        let len = u64::from_le_bytes(head[1..].try_into().expect("8"));
        // The chunk's own CRC, folded into the data section's: the caller may copy the
        // chunk without hashing it again.
        let mut chunk_crc = None;
        if wanted.is_some() {
            input.skip(len)?;
        } else {
            input.read_body(&head, chunk)?;
            let c = crc32fast::hash(chunk);
            crc.combine(&crc32fast::Hasher::new_with_initial_len(
                c,
                chunk.len() as u64,
            ));
            chunk_crc = Some(c);
        }
        indexes.clear();
        let mut messages: Vec<(u16, u64, u64)> = Vec::new();
        loop {
            let mut h = [0u8; RECORD_HEAD];
            if !input.fill(&mut h)? {
                return Err(input.truncated().into());
            }
            if h[0] != op::MESSAGE_INDEX {
                held = Some(h);
                break;
            }
            input.read_body(&h, body)?;
            crc.update(body);
            let mut f = Fields(&body[RECORD_HEAD..]);
            let channel = f
                .u16()
                .ok_or_else(|| invalid("a damaged message index".to_owned()))?;
            let n = f
                .u32()
                .ok_or_else(|| invalid("a damaged message index".to_owned()))?
                as usize;
            let entries = f
                .take(n)
                .filter(|e| e.len() % 16 == 0 && f.0.is_empty())
                .ok_or_else(|| invalid("a damaged message index".to_owned()))?;
            for e in entries.chunks_exact(16) {
                let word = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8"));
                messages.push((channel, word(&e[..8]), word(&e[8..])));
            }
            indexes.extend_from_slice(body);
        }
        messages.sort_by_key(|m| m.2);
        let listed: Vec<(u16, u64)> = messages.iter().map(|m| (m.0, m.1)).collect();
        if let Some(wanted) = wanted.as_mut() {
            if !wanted(&listed, messages.first().map(|m| m.2)) {
                continue;
            }
            // Back for the body, then on past the indexes (and the head held after them).
            let after = input.offset;
            input.seek_to(body_at - RECORD_HEAD as u64)?;
            let mut h = [0u8; RECORD_HEAD];
            if !input.fill(&mut h)? || h != head {
                return Err(invalid("the file changed while read".to_owned()).into());
            }
            input.read_body(&head, chunk)?;
            input.seek_to(after)?;
        }
        // Its header and indexes well formed, so that a copy of it is too.
        crate::splice::parse_chunk(chunk, indexes).map_err(|e| {
            invalid(format!(
                "the chunk at byte {}: {e}",
                body_at - RECORD_HEAD as u64
            ))
        })?;
        on_item(Item::Chunk(RawChunk {
            offset: body_at - RECORD_HEAD as u64,
            crc: chunk_crc,
            record: chunk,
            indexes,
            first_offset: messages.first().map(|m| m.2),
            messages: listed,
        }))?;
    }
}

/// A file read front to back, its position kept for errors.
struct Input<'p> {
    path: &'p Path,
    reader: std::io::BufReader<std::fs::File>,
    offset: u64,
}

impl Input<'_> {
    fn truncated(&self) -> Error {
        Error::Truncated {
            path: self.path.to_owned(),
            offset: self.offset,
            reason: "the file ends early (unfinished, or cut off)".to_owned(),
        }
    }

    /// Skips `n` bytes (they must be there).
    fn skip(&mut self, n: u64) -> Result<(), Error> {
        self.check_left(n)?;
        self.seek_to(self.offset + n)
    }

    /// An error unless the file holds `n` more bytes: checked before a length read from the
    /// file is skipped or allocated, so that a damaged one costs neither.
    fn check_left(&mut self, n: u64) -> Result<(), Error> {
        let len = self
            .reader
            .get_ref()
            .metadata()
            .map_err(|source| Error::Read {
                path: self.path.to_owned(),
                source,
            })?
            .len();
        if self.offset.saturating_add(n) > len {
            self.offset = len;
            return Err(self.truncated());
        }
        Ok(())
    }

    fn seek_to(&mut self, to: u64) -> Result<(), Error> {
        let by = to as i64 - self.offset as i64;
        self.reader
            .seek_relative(by)
            .map_err(|source| Error::Read {
                path: self.path.to_owned(),
                source,
            })?;
        self.offset = to;
        Ok(())
    }

    /// Reads exactly `buf.len()` bytes; false at a clean end of file.
    fn fill(&mut self, buf: &mut [u8]) -> Result<bool, Error> {
        let mut got = 0;
        while got < buf.len() {
            match self.reader.read(&mut buf[got..]) {
                Ok(0) if got == 0 => return Ok(false),
                Ok(0) => {
                    self.offset += got as u64;
                    return Err(self.truncated());
                }
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(Error::Read {
                        path: self.path.to_owned(),
                        source,
                    })
                }
            }
        }
        self.offset += got as u64;
        Ok(true)
    }

    /// Reads the record whose head is `head` (its body next in the file) into `into`, head
    /// included; `into` is overwritten, its length set to the record's.
    fn read_body(
        &mut self,
        head: &[u8; crate::check::RECORD_HEAD],
        into: &mut Vec<u8>,
    ) -> Result<(), Error> {
        let len = u64::from_le_bytes(head[1..].try_into().expect("8"));
        if len > RECORD_LIMIT as u64 {
            return Err(Error::Invalid {
                path: self.path.to_owned(),
                reason: format!("a record of {len} bytes (opcode {:#04x})", head[0]),
            });
        }
        self.check_left(len)?;
        let need = head.len() + len as usize;
        if into.capacity() < need {
            // Room to spare, so that a buffer passed around (see `RawChunk::record`) is
            // allocated once, not grown chunk by chunk.
            *into = Vec::with_capacity(need + need / 4);
        }
        // Zeroed only where it grows: a reused buffer's bytes are overwritten by the read.
        if into.len() < need {
            into.resize(need, 0);
        } else {
            into.truncate(need);
        }
        into[..head.len()].copy_from_slice(head);
        if !self.fill(&mut into[head.len()..])? && len > 0 {
            return Err(self.truncated());
        }
        Ok(())
    }
}
