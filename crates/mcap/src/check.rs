//! The pre-scan of [`inspect`](crate::inspect): every length, offset and CRC of an MCAP file
//! checked against the file's bytes before the mcap crate parses any of it.
//!
//! # Why a scan of our own
//!
//! The mcap crate (0.26) trusts what it reads:
//!
//! * `mcap::read::metadata` (and `attachment`) compute `offset + length` of an index entry
//!   unchecked and slice the file with it: a MetadataIndex length of 2⁶⁴−1 wraps the sum below
//!   the offset and panics with "slice index starts at … but ends at …".
//! * Its record parser (`parse_record`, via binrw) reserves a string's declared length before
//!   reading it: a corrupt `u32` string length inside a 100-byte record allocates up to 4 GiB,
//!   which aborts the process under a memory limit.
//! * `parse_record` of an Attachment slices `body[header_len..body.len() - 4]`, which panics
//!   when the body ends right after the header; `Summary::read` calls it on any record of the
//!   summary section, whatever its opcode.
//! * `Summary::read` checks neither the summary CRC nor the data-section CRC, and never looks
//!   at the chunks, so their CRCs go unchecked too.
//!
//! So [`scan`] walks the file itself: every record's opcode and length, with each length
//! checked (in checked arithmetic) against the bytes left before it is used; every field of
//! every record the crate would parse, string, array and map lengths included; the magic at
//! both ends; the footer and the section boundaries; every CRC; every index entry against the
//! record it points at; and each chunk, decompressed (its size bounded, below) and walked.
//! Only a file that passes is handed to the crate. Nothing is allocated in proportion to a
//! length read from the file except decompressed chunk data, which grows only as bytes
//! actually decompress, up to the chunk's declared `uncompressed_size`, in fallible steps.
//!
//! # CRCs of 0
//!
//! The MCAP spec says a CRC field of 0 means "not computed". Such a file is valid, so the scan
//! accepts it, but it lists each CRC it could not verify in [`Scan::unverified`] (and `wsmap
//! inspect` prints them). Files that `wsmap run` writes have every CRC computed.

use std::io::Read;

use mcap::records::op;

/// The 8 bytes at both ends of an MCAP file (major version `0`).
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Opcode (1) and length (8) in front of every record.
pub(crate) const RECORD_HEAD: usize = 9;
/// The footer's content: summary_start, summary_offset_start, summary_crc.
pub(crate) const FOOTER_BODY: usize = 8 + 8 + 4;
/// The Footer record and the end magic.
pub(crate) const TAIL: usize = RECORD_HEAD + FOOTER_BODY + MAGIC.len();
/// A length field at least this large cannot come from a cut-off file; it is corrupt.
const ABSURD_LENGTH: u64 = 1 << 48;
/// Most bytes one byte of a zstd frame can stand for: a 4-byte RLE block (3-byte header and
/// the byte) decodes to at most 128 KiB.
const ZSTD_MAX_RATIO: u64 = 32 * 1024;
/// Most bytes one byte of an lz4 frame can stand for (a match length grows by 255 per byte).
const LZ4_MAX_RATIO: u64 = 256;
/// Decompressed chunk data is allocated (fallibly) in steps of at most this much.
const DECOMPRESS_STEP: usize = 4 << 20;

/// Why a file was rejected, and where.
#[derive(Debug)]
pub(crate) enum Fault {
    /// The bytes at `offset` are wrong.
    Corrupt { offset: u64, reason: String },
    /// The file ends early: unfinished (its writer was interrupted) or cut off.
    Truncated { offset: u64, reason: String },
}

fn corrupt(offset: usize, reason: impl Into<String>) -> Fault {
    Fault::Corrupt {
        offset: offset as u64,
        reason: reason.into(),
    }
}

fn truncated(offset: usize, reason: impl Into<String>) -> Fault {
    Fault::Truncated {
        offset: offset as u64,
        reason: reason.into(),
    }
}

type Check<T = ()> = Result<T, Fault>;

/// What [`scan`] verified.
#[derive(Debug, Default)]
pub(crate) struct Scan {
    /// CRCs computed and found to match.
    pub verified: usize,
    /// The CRCs recorded as 0 ("not computed"), e.g. `chunk at byte 1234`.
    pub unverified: Vec<String>,
}

impl Scan {
    fn crc(&mut self, what: impl FnOnce() -> String, saved: u32, bytes: &[u8]) -> Result<(), u32> {
        if saved == 0 {
            self.unverified.push(what());
            return Ok(());
        }
        let calculated = crc32fast::hash(bytes);
        if calculated != saved {
            return Err(calculated);
        }
        self.verified += 1;
        Ok(())
    }
}

/// The record names of the spec, for messages.
fn name(opcode: u8) -> String {
    match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        other => return format!("record of opcode 0x{other:02x}"),
    }
    .to_owned()
}

/// Opcodes the spec defines (0x01–0x0F). Others are skipped as unknown records, except 0x00,
/// which no writer uses and a zeroed region of a file is full of.
fn known(opcode: u8) -> bool {
    (op::HEADER..=op::DATA_END).contains(&opcode)
}

/// One record: its opcode at `pos`, its content at `body`.
#[derive(Clone, Copy, Debug)]
struct Rec {
    pos: usize,
    opcode: u8,
    body: usize,
    end: usize,
}

impl Rec {
    fn name(&self) -> String {
        name(self.opcode)
    }
}

/// Where a walk runs out of bytes: the end of a section (corrupt) or of the file (truncated).
#[derive(Clone, Copy)]
enum Limit {
    /// The end of a section, described as e.g. "before the footer".
    Section(&'static str),
    /// The end of a file with no valid tail: running past it means the file was cut off.
    Eof,
}

/// The record at `pos`, whose opcode, length and content must fit before `end`.
fn record_at(buf: &[u8], pos: usize, end: usize, limit: Limit) -> Check<Rec> {
    let left = end - pos;
    if left < RECORD_HEAD {
        return Err(match limit {
            Limit::Eof => truncated(
                end,
                format!(
                    "the file ends {left} bytes into the opcode and length of a record: it is \
                     truncated or unfinished (was its writer interrupted?)"
                ),
            ),
            Limit::Section(what) => corrupt(
                pos,
                format!("{left} bytes left {what}: too few for a record's opcode and length"),
            ),
        });
    }
    let opcode = buf[pos];
    let len = u64::from_le_bytes(buf[pos + 1..pos + RECORD_HEAD].try_into().expect("8 bytes"));
    let room = (left - RECORD_HEAD) as u64;
    if len > room {
        let what = name(opcode);
        return Err(match limit {
            Limit::Eof if len < ABSURD_LENGTH => truncated(
                pos,
                format!(
                    "the file ends inside a {what} record of length {len} ({} bytes missing): \
                     it is truncated or unfinished (was its writer interrupted?)",
                    len - room
                ),
            ),
            Limit::Eof => corrupt(
                pos + 1,
                format!("{what} length {len} exceeds the {room} bytes left in the file"),
            ),
            Limit::Section(s) => corrupt(
                pos + 1,
                format!("{what} length {len} exceeds the {room} bytes left {s}"),
            ),
        });
    }
    let body = pos + RECORD_HEAD;
    Ok(Rec {
        pos,
        opcode,
        body,
        end: body + len as usize,
    })
}

/// Reads the fields of one record's content, each checked against the bytes left in it.
struct Fields<'a> {
    buf: &'a [u8],
    /// File offset of `buf[0]`, for messages.
    base: usize,
    /// Inside a decompressed chunk there is no file offset: messages give `base`, the chunk's.
    pinned: bool,
    pos: usize,
    record: &'a str,
}

impl<'a> Fields<'a> {
    fn new(buf: &'a [u8], base: usize, record: &'a str) -> Self {
        Self {
            buf,
            base,
            pinned: false,
            pos: 0,
            record,
        }
    }

    fn of(file: &'a [u8], r: &Rec, record: &'a str) -> Self {
        Self::new(&file[r.body..r.end], r.body, record)
    }

    fn at(&self) -> usize {
        if self.pinned {
            self.base
        } else {
            self.base + self.pos
        }
    }

    fn left(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: u64, field: &str) -> Check<&'a [u8]> {
        let left = self.left();
        if n > left as u64 {
            return Err(corrupt(
                self.at(),
                format!(
                    "{} {field} needs {n} bytes, {left} left in the record",
                    self.record
                ),
            ));
        }
        let s = &self.buf[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(s)
    }

    fn u8(&mut self, field: &str) -> Check<u8> {
        Ok(self.take(1, field)?[0])
    }

    fn u16(&mut self, field: &str) -> Check<u16> {
        Ok(u16::from_le_bytes(
            self.take(2, field)?.try_into().expect("2"),
        ))
    }

    fn u32(&mut self, field: &str) -> Check<u32> {
        Ok(u32::from_le_bytes(
            self.take(4, field)?.try_into().expect("4"),
        ))
    }

    fn u64(&mut self, field: &str) -> Check<u64> {
        Ok(u64::from_le_bytes(
            self.take(8, field)?.try_into().expect("8"),
        ))
    }

    /// A length prefix and the bytes it counts.
    fn sized(&mut self, len: u64, at: usize, field: &str) -> Check<&'a [u8]> {
        let left = self.left();
        if len > left as u64 {
            return Err(corrupt(
                at,
                format!(
                    "{} {field} length {len} exceeds the {left} bytes left in the record",
                    self.record
                ),
            ));
        }
        self.take(len, field)
    }

    fn bytes32(&mut self, field: &str) -> Check<&'a [u8]> {
        let at = self.at();
        let len = self.u32(field)?;
        self.sized(len.into(), at, field)
    }

    fn bytes64(&mut self, field: &str) -> Check<&'a [u8]> {
        let at = self.at();
        let len = self.u64(field)?;
        self.sized(len, at, field)
    }

    fn string(&mut self, field: &str) -> Check<&'a str> {
        let at = self.at();
        let b = self.bytes32(field)?;
        std::str::from_utf8(b).map_err(|e| {
            corrupt(
                at + 4 + e.valid_up_to(),
                format!("{} {field} is not UTF-8", self.record),
            )
        })
    }

    /// A `u32` byte length and entries that fill it exactly, each read by `entry`.
    fn map(&mut self, field: &str, mut entry: impl FnMut(&mut Fields<'a>) -> Check) -> Check {
        let at = self.at();
        let bytes = self.bytes32(field)?;
        let mut inner = Fields::new(bytes, at + 4, self.record);
        inner.pinned = self.pinned;
        if self.pinned {
            inner.base = self.base;
        }
        while inner.left() > 0 {
            entry(&mut inner)?;
        }
        Ok(())
    }

    fn string_map(&mut self, field: &str) -> Check {
        self.map(field, |f| {
            f.string(field)?;
            f.string(field)?;
            Ok(())
        })
    }

    /// A map or array of fixed-size entries: its byte length must be a multiple of `size`.
    fn fixed_map(&mut self, field: &str, size: usize) -> Check {
        let at = self.at();
        let bytes = self.bytes32(field)?;
        if bytes.len() % size != 0 {
            return Err(corrupt(
                at,
                format!(
                    "{} {field} length {} is not a multiple of its {size}-byte entries",
                    self.record,
                    bytes.len()
                ),
            ));
        }
        Ok(())
    }
}

/// A Chunk's header fields and where its compressed records are.
struct ChunkInfo {
    rec: Rec,
    uncompressed_size: u64,
    crc: u32,
    compression: String,
    /// File range of the `records` field.
    records: std::ops::Range<usize>,
}

/// An index entry's target, to check against the records walked.
struct Target {
    opcode: u8,
    end: usize,
    /// Metadata name, or MessageIndex channel id, for the cross-checks.
    key: String,
}

/// Checks the fields of a record found in the data section or inside a chunk, returning what
/// the cross-checks need.
fn data_record(fields: &mut Fields<'_>, opcode: u8) -> Check<String> {
    let f = fields;
    match opcode {
        op::HEADER => {
            f.string("profile")?;
            f.string("library")?;
        }
        op::SCHEMA => {
            f.u16("id")?;
            f.string("name")?;
            f.string("encoding")?;
            f.bytes32("data")?;
        }
        op::CHANNEL => {
            f.u16("id")?;
            f.u16("schema_id")?;
            f.string("topic")?;
            f.string("message_encoding")?;
            f.string_map("metadata")?;
        }
        op::MESSAGE => {
            f.u16("channel_id")?;
            f.u32("sequence")?;
            f.u64("log_time")?;
            f.u64("publish_time")?;
        }
        op::MESSAGE_INDEX => {
            let id = f.u16("channel_id")?;
            f.fixed_map("records", 16)?;
            return Ok(id.to_string());
        }
        op::METADATA => {
            let n = f.string("name")?.to_owned();
            f.string_map("metadata")?;
            return Ok(n);
        }
        op::ATTACHMENT => {
            f.u64("log_time")?;
            f.u64("create_time")?;
            f.string("name")?;
            f.string("media_type")?;
            f.bytes64("data")?;
            f.u32("crc")?;
        }
        op::DATA_END => {
            f.u32("data_section_crc")?;
        }
        _ => {}
    }
    Ok(String::new())
}

/// Checks a summary-section record's fields.
fn summary_record(f: &mut Fields<'_>, opcode: u8) -> Check {
    match opcode {
        op::SCHEMA | op::CHANNEL => {
            data_record(f, opcode)?;
        }
        op::CHUNK_INDEX => {
            for field in [
                "message_start_time",
                "message_end_time",
                "chunk_start_offset",
                "chunk_length",
            ] {
                f.u64(field)?;
            }
            f.fixed_map("message_index_offsets", 10)?;
            f.u64("message_index_length")?;
            f.string("compression")?;
            f.u64("compressed_size")?;
            f.u64("uncompressed_size")?;
        }
        op::ATTACHMENT_INDEX => {
            for field in ["offset", "length", "log_time", "create_time", "data_size"] {
                f.u64(field)?;
            }
            f.string("name")?;
            f.string("media_type")?;
        }
        op::STATISTICS => {
            f.u64("message_count")?;
            f.u16("schema_count")?;
            for field in [
                "channel_count",
                "attachment_count",
                "metadata_count",
                "chunk_count",
            ] {
                f.u32(field)?;
            }
            f.u64("message_start_time")?;
            f.u64("message_end_time")?;
            f.fixed_map("channel_message_counts", 10)?;
        }
        op::METADATA_INDEX => {
            f.u64("offset")?;
            f.u64("length")?;
            f.string("name")?;
        }
        _ => {}
    }
    Ok(())
}

/// Scans the whole file `buf`; `Ok` means the mcap crate may parse it.
pub(crate) fn scan(buf: &[u8]) -> Check<Scan> {
    let len = buf.len();
    let mut scan = Scan::default();

    // The leading magic.
    if len < MAGIC.len() || buf[..MAGIC.len()] != MAGIC[..] {
        let n = len.min(MAGIC.len());
        if buf[..n] == MAGIC[..n] {
            let what = if len == 0 {
                "the file is empty"
            } else {
                "the file ends inside the MCAP magic"
            };
            return Err(truncated(
                len,
                format!("{what}: it is truncated or unfinished"),
            ));
        }
        return Err(corrupt(
            0,
            "not an MCAP file: it does not start with the MCAP magic",
        ));
    }

    // The tail: a Footer of the fixed size and the end magic. Without it the file is
    // truncated (or its tail damaged): the walk below finds out which.
    let tail = len >= MAGIC.len() + TAIL
        && buf[len - MAGIC.len()..] == MAGIC[..]
        && buf[len - TAIL] == op::FOOTER
        && buf[len - TAIL + 1..len - TAIL + RECORD_HEAD] == (FOOTER_BODY as u64).to_le_bytes();
    let footer = len - TAIL.min(len);
    let (data_limit, limit) = if tail {
        (footer, Limit::Section("before the footer"))
    } else {
        (len, Limit::Eof)
    };

    // The data section: Header first, up to and including DataEnd.
    let mut records: Vec<(usize, Target)> = Vec::new();
    let mut chunks = Vec::new();
    let mut pos = MAGIC.len();
    let data_end = loop {
        if pos == data_limit {
            return Err(if tail {
                corrupt(
                    pos,
                    "the data section has no DataEnd record before the footer",
                )
            } else if records.is_empty() {
                truncated(
                    pos,
                    "the file ends after its magic, with no Header: it is truncated or unfinished",
                )
            } else {
                truncated(
                    pos,
                    format!(
                        "the file ends after {} records, with no DataEnd record, summary or \
                         footer: it is unfinished (was its writer interrupted?) or truncated",
                        records.len()
                    ),
                )
            });
        }
        let r = record_at(buf, pos, data_limit, limit)?;
        let name = r.name();
        if records.is_empty() && r.opcode != op::HEADER {
            return Err(corrupt(
                pos,
                format!("the first record is a {name}, not a Header"),
            ));
        }
        let allowed = match r.opcode {
            op::HEADER => records.is_empty(),
            op::FOOTER
            | op::CHUNK_INDEX
            | op::ATTACHMENT_INDEX
            | op::STATISTICS
            | op::METADATA_INDEX
            | op::SUMMARY_OFFSET => false,
            0 => false,
            _ => true,
        };
        if !allowed {
            return Err(corrupt(pos, format!("a {name} record in the data section")));
        }
        let mut f = Fields::of(buf, &r, &name);
        let key = if r.opcode == op::CHUNK {
            f.u64("message_start_time")?;
            f.u64("message_end_time")?;
            let uncompressed_size = f.u64("uncompressed_size")?;
            let crc = f.u32("uncompressed_crc")?;
            let compression = f.string("compression")?.to_owned();
            let at = f.at();
            let data = f.bytes64("records")?;
            let start = at + 8;
            chunks.push(ChunkInfo {
                rec: r,
                uncompressed_size,
                crc,
                compression,
                records: start..start + data.len(),
            });
            String::new()
        } else {
            data_record(&mut f, r.opcode)?
        };
        records.push((
            pos,
            Target {
                opcode: r.opcode,
                end: r.end,
                key,
            },
        ));
        if r.opcode == op::ATTACHMENT {
            // Where the crate reads it: right after the data (later fields may follow).
            let mut f = Fields::of(buf, &r, &name);
            f.take(16, "times")?;
            f.string("name")?;
            f.string("media_type")?;
            f.bytes64("data")?;
            let crc_at = f.at();
            let saved = f.u32("crc")?;
            let what = || format!("attachment at byte {pos}");
            scan.crc(what, saved, &buf[r.body..crc_at])
                .map_err(|calc| {
                    corrupt(
                        crc_at,
                        format!(
                            "Attachment crc 0x{saved:08x} does not match its bytes (0x{calc:08x})"
                        ),
                    )
                })?;
        }
        pos = r.end;
        if r.opcode == op::DATA_END {
            break r;
        }
    };
    let crc_at = data_end.body;
    let saved = u32::from_le_bytes(buf[crc_at..crc_at + 4].try_into().expect("4"));
    scan.crc(|| "data section".to_owned(), saved, &buf[..data_end.pos])
        .map_err(|calc| {
            corrupt(
                crc_at,
                format!(
                    "DataEnd data_section_crc 0x{saved:08x} does not match the data section \
                     (bytes 0 to {}): 0x{calc:08x}",
                    data_end.pos
                ),
            )
        })?;

    if !tail {
        return Err(damaged_tail(buf, data_end.end));
    }

    // The footer and the summary section it points at.
    let mut fields = Fields::new(
        &buf[footer + RECORD_HEAD..len - MAGIC.len()],
        footer + RECORD_HEAD,
        "Footer",
    );
    let summary_start = fields.u64("summary_start")?;
    let summary_offset_start = fields.u64("summary_offset_start")?;
    let summary_crc = fields.u32("summary_crc")?;
    let start_at = footer + RECORD_HEAD;
    if summary_start == 0 {
        return Err(corrupt(
            start_at,
            "Footer summary_start is 0: the file has no summary section (was it finished?)",
        ));
    }
    if summary_start != data_end.end as u64 {
        return Err(corrupt(
            start_at,
            format!(
                "Footer summary_start {summary_start} is not where the data section ends \
                 (byte {})",
                data_end.end
            ),
        ));
    }
    let summary_start = data_end.end;
    let summary_end = if summary_offset_start == 0 {
        footer
    } else if (summary_start as u64..=footer as u64).contains(&summary_offset_start) {
        summary_offset_start as usize
    } else {
        return Err(corrupt(
            start_at + 8,
            format!(
                "Footer summary_offset_start {summary_offset_start} is outside the summary \
                 (bytes {summary_start} to {footer})"
            ),
        ));
    };

    let mut summary = Vec::new();
    let mut pos = summary_start;
    while pos < summary_end {
        let r = record_at(
            buf,
            pos,
            summary_end,
            Limit::Section("in the summary section"),
        )?;
        let name = r.name();
        let allowed = match r.opcode {
            op::SCHEMA
            | op::CHANNEL
            | op::CHUNK_INDEX
            | op::ATTACHMENT_INDEX
            | op::STATISTICS
            | op::METADATA_INDEX => true,
            o => o != 0 && !known(o),
        };
        if !allowed {
            return Err(corrupt(
                pos,
                format!("a {name} record in the summary section"),
            ));
        }
        summary_record(&mut Fields::of(buf, &r, &name), r.opcode)?;
        summary.push(r);
        pos = r.end;
    }
    let mut offsets = Vec::new();
    while pos < footer {
        let r = record_at(
            buf,
            pos,
            footer,
            Limit::Section("in the summary offset section"),
        )?;
        if r.opcode != op::SUMMARY_OFFSET {
            return Err(corrupt(
                pos,
                format!("a {} record in the summary offset section", r.name()),
            ));
        }
        let mut f = Fields::of(buf, &r, "SummaryOffset");
        let group = f.u8("group_opcode")?;
        let at = f.at();
        let start = f.u64("group_start")?;
        let length = f.u64("group_length")?;
        // The group: a run of summary records, all of opcode `group`.
        let first = summary.iter().position(|s| s.pos as u64 == start);
        let exact = first.is_some_and(|i| {
            let mut end = start;
            for s in summary[i..].iter().take_while(|s| s.opcode == group) {
                end = s.end as u64;
                if end - start >= length {
                    break;
                }
            }
            end - start == length && length > 0
        });
        if !exact {
            return Err(corrupt(
                at,
                format!(
                    "SummaryOffset group {start}+{length} is not a run of {} records of the \
                     summary section (bytes {summary_start} to {summary_end})",
                    name(group)
                ),
            ));
        }
        offsets.push(r);
        pos = r.end;
    }
    let crc_end = footer + RECORD_HEAD + 16;
    scan.crc(
        || "summary".to_owned(),
        summary_crc,
        &buf[summary_start..crc_end],
    )
    .map_err(|calc| {
        corrupt(
            crc_end,
            format!(
                "Footer summary_crc 0x{summary_crc:08x} does not match the summary (bytes \
                     {summary_start} to {crc_end}): 0x{calc:08x}"
            ),
        )
    })?;

    // Every index entry points at the record it names.
    let target = |offset: u64| {
        records
            .binary_search_by_key(&offset, |(p, _)| *p as u64)
            .ok()
            .map(|i| &records[i].1)
    };
    for r in &summary {
        let name = r.name();
        let mut f = Fields::of(buf, r, &name);
        match r.opcode {
            op::METADATA_INDEX => {
                let offset = f.u64("offset")?;
                let length = f.u64("length")?;
                let name = f.string("name")?;
                let ok = target(offset).is_some_and(|t| {
                    t.opcode == op::METADATA && t.end as u64 - offset == length && t.key == name
                });
                if !ok {
                    return Err(corrupt(
                        r.body,
                        format!(
                            "MetadataIndex {name:?} (offset {offset}, length {length}) does not \
                             point at a Metadata record of that name and length"
                        ),
                    ));
                }
            }
            op::ATTACHMENT_INDEX => {
                let offset = f.u64("offset")?;
                let length = f.u64("length")?;
                let ok = target(offset)
                    .is_some_and(|t| t.opcode == op::ATTACHMENT && t.end as u64 - offset == length);
                if !ok {
                    return Err(corrupt(
                        r.body,
                        format!(
                            "AttachmentIndex (offset {offset}, length {length}) does not point at \
                             an Attachment record of that length"
                        ),
                    ));
                }
            }
            op::CHUNK_INDEX => {
                f.u64("message_start_time")?;
                f.u64("message_end_time")?;
                let offset = f.u64("chunk_start_offset")?;
                let length = f.u64("chunk_length")?;
                let chunk = chunks
                    .binary_search_by_key(&offset, |c| c.rec.pos as u64)
                    .ok()
                    .map(|i| &chunks[i]);
                let ok = chunk.is_some_and(|c| (c.rec.end - c.rec.pos) as u64 == length);
                if !ok {
                    return Err(corrupt(
                        r.body + 16,
                        format!(
                            "ChunkIndex (chunk_start_offset {offset}, chunk_length {length}) does \
                             not point at a Chunk record of that length"
                        ),
                    ));
                }
                let c = chunk.expect("checked");
                let map_at = f.at();
                let map = f.bytes32("message_index_offsets")?;
                for e in map.chunks_exact(10) {
                    let id = u16::from_le_bytes([e[0], e[1]]);
                    let at = u64::from_le_bytes(e[2..].try_into().expect("8"));
                    let ok = target(at)
                        .is_some_and(|t| t.opcode == op::MESSAGE_INDEX && t.key == id.to_string());
                    if !ok {
                        return Err(corrupt(
                            map_at,
                            format!(
                                "ChunkIndex message_index_offsets: channel {id} at {at} is not a \
                                 MessageIndex record of that channel"
                            ),
                        ));
                    }
                }
                f.u64("message_index_length")?;
                let compression = f.string("compression")?;
                let compressed = f.u64("compressed_size")?;
                let uncompressed = f.u64("uncompressed_size")?;
                if compression != c.compression
                    || compressed != c.records.len() as u64
                    || uncompressed != c.uncompressed_size
                {
                    return Err(corrupt(
                        r.body,
                        format!(
                            "ChunkIndex of the chunk at byte {offset} disagrees with it (compression \
                             {compression:?}, sizes {compressed}/{uncompressed}; the chunk: {:?}, \
                             {}/{})",
                            c.compression,
                            c.records.len(),
                            c.uncompressed_size
                        ),
                    ));
                }
            }
            _ => {}
        }
    }

    // The chunks' contents, last: the data-section CRC has vouched for the compressed bytes.
    for c in &chunks {
        check_chunk(buf, c, &mut scan)?;
    }
    Ok(scan)
}

/// Why a file whose data section is fine has no valid footer and end magic.
fn damaged_tail(buf: &[u8], mut pos: usize) -> Fault {
    let len = buf.len();
    loop {
        if pos == len {
            return truncated(
                pos,
                "the file ends inside its summary section, with no footer: it is truncated or \
                 unfinished (was its writer interrupted?)",
            );
        }
        let r = match record_at(buf, pos, len, Limit::Eof) {
            Ok(r) => r,
            Err(f) => return f,
        };
        if r.opcode == op::FOOTER {
            if r.end - r.body != FOOTER_BODY {
                return corrupt(
                    pos + 1,
                    format!("Footer length {} is not {FOOTER_BODY}", r.end - r.body),
                );
            }
            let rest = &buf[r.end..];
            let n = rest.len().min(MAGIC.len());
            return if rest[..n] != MAGIC[..n] {
                corrupt(r.end, "the footer is not followed by the MCAP magic")
            } else if n < MAGIC.len() {
                truncated(len, "the file ends inside its end magic: it is truncated")
            } else {
                corrupt(
                    r.end + MAGIC.len(),
                    format!("{} bytes after the end magic", rest.len() - MAGIC.len()),
                )
            };
        }
        pos = r.end;
    }
}

/// Decompresses one chunk (bounded), checks its CRC and walks the records inside it.
fn check_chunk(buf: &[u8], c: &ChunkInfo, scan: &mut Scan) -> Check {
    let at = c.rec.pos;
    let size_at = c.rec.body + 16;
    let compressed = &buf[c.records.clone()];
    let clen = compressed.len() as u64;
    let bound = match c.compression.as_str() {
        "" => clen,
        "zstd" => clen.saturating_mul(ZSTD_MAX_RATIO),
        "lz4" => clen.saturating_mul(LZ4_MAX_RATIO),
        other => {
            return Err(corrupt(
                c.rec.body + 28,
                format!("Chunk compression {other:?} is not supported (zstd, lz4 or none)"),
            ))
        }
    };
    let size = c.uncompressed_size;
    let bad_size = if c.compression.is_empty() {
        size != clen
    } else {
        size > bound
    };
    if bad_size {
        return Err(corrupt(
            size_at,
            format!(
                "Chunk uncompressed_size {size} is impossible for {clen} bytes of {:?} data",
                c.compression
            ),
        ));
    }
    let decompressed;
    let records: &[u8] = match c.compression.as_str() {
        "" => compressed,
        codec => {
            let size = usize::try_from(size).map_err(|_| {
                corrupt(
                    size_at,
                    format!("Chunk uncompressed_size {size} does not fit in memory"),
                )
            })?;
            decompressed = decompress(codec, compressed, size).map_err(|reason| {
                corrupt(
                    c.records.start,
                    format!("Chunk at byte {at}: {codec} data: {reason}"),
                )
            })?;
            &decompressed
        }
    };
    scan.crc(|| format!("chunk at byte {at}"), c.crc, records)
        .map_err(|calc| {
            corrupt(
                c.rec.body + 24,
                format!(
                    "Chunk uncompressed_crc 0x{:08x} does not match its {size} decompressed bytes \
                     (0x{calc:08x})",
                    c.crc
                ),
            )
        })?;
    // The records inside, offsets relative to the decompressed data (named as such).
    let mut pos = 0;
    while pos < records.len() {
        let left = records.len() - pos;
        let inner = |reason: String| {
            corrupt(
                at,
                format!("Chunk at byte {at}, decompressed byte {pos}: {reason}"),
            )
        };
        if left < RECORD_HEAD {
            return Err(inner(format!("{left} bytes left: too few for a record")));
        }
        let opcode = records[pos];
        let len = u64::from_le_bytes(records[pos + 1..pos + RECORD_HEAD].try_into().expect("8"));
        let room = (left - RECORD_HEAD) as u64;
        let what = name(opcode);
        if len > room {
            return Err(inner(format!(
                "{what} length {len} exceeds the {room} bytes left"
            )));
        }
        let allowed = matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE)
            || (opcode != 0 && !known(opcode));
        if !allowed {
            return Err(inner(format!("a {what} record inside a chunk")));
        }
        let body = &records[pos + RECORD_HEAD..pos + RECORD_HEAD + len as usize];
        let label = format!("{what} (chunk at byte {at}, decompressed byte {pos})");
        let mut fields = Fields::new(body, at, &label);
        fields.pinned = true;
        data_record(&mut fields, opcode)?;
        pos += RECORD_HEAD + len as usize;
    }
    Ok(())
}

/// Decompresses `data` into `out` (its buffer reused: one allocation for many chunks), which
/// must come to exactly `size` bytes (the caller bounds `size`). zstd writes into reserved,
/// untouched capacity and lz4 output grows as bytes come out, so a false `size` costs no
/// memory that is not filled.
pub(crate) fn decompress_into(
    codec: &str,
    data: &[u8],
    size: usize,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    out.clear();
    out.try_reserve(size)
        .map_err(|_| format!("cannot allocate {size} bytes to decompress it"))?;
    let n = match codec {
        // Into the Vec's capacity (its length set to what was written).
        "zstd" => zstd::bulk::Decompressor::new()
            .and_then(|mut d| d.decompress_to_buffer(data, out))
            .map_err(|e| format!("{e} (or more than its uncompressed_size {size})"))?,
        "lz4" => {
            let mut r = lz4::Decoder::new(data).map_err(|e| e.to_string())?;
            read_growing(&mut r, size, out)?;
            size
        }
        _ => unreachable!("checked by the caller"),
    };
    if n != size {
        return Err(format!(
            "decompresses to {n} bytes, not its uncompressed_size {size}"
        ));
    }
    Ok(())
}

/// Decompresses `data` (zstd or lz4), which must give exactly `size` bytes. The output grows
/// only as bytes come out, in fallible steps, so a false `size` costs nothing and a
/// decompression bomb fails with an error instead of aborting on an allocation failure.
pub(crate) fn decompress(codec: &str, data: &[u8], size: usize) -> Result<Vec<u8>, String> {
    let mut reader: Box<dyn Read> = match codec {
        "zstd" => {
            Box::new(zstd::stream::read::Decoder::with_buffer(data).map_err(|e| e.to_string())?)
        }
        "lz4" => Box::new(lz4::Decoder::new(data).map_err(|e| e.to_string())?),
        _ => unreachable!("checked by the caller"),
    };
    let mut out = Vec::new();
    read_growing(&mut reader, size, &mut out)?;
    Ok(out)
}

/// Reads exactly `size` bytes from `reader` onto the end of `out` (empty), growing it only as
/// bytes come out, in fallible steps; an error if the reader gives fewer or more.
fn read_growing(reader: &mut dyn Read, size: usize, out: &mut Vec<u8>) -> Result<(), String> {
    loop {
        let want = (size - out.len()).min(DECOMPRESS_STEP);
        if want == 0 {
            let mut probe = [0u8; 1];
            return match reader.read(&mut probe) {
                Ok(0) => Ok(()),
                Ok(_) => Err(format!(
                    "decompresses to more than its uncompressed_size {size}"
                )),
                Err(e) => Err(e.to_string()),
            };
        }
        out.try_reserve(want).map_err(|_| {
            format!(
                "cannot allocate {} bytes to decompress it",
                out.len() + want
            )
        })?;
        let start = out.len();
        out.resize(start + want, 0);
        let n = reader.read(&mut out[start..]).map_err(|e| e.to_string())?;
        out.truncate(start + n);
        if n == 0 {
            return Err(format!(
                "decompresses to {} bytes, not its uncompressed_size {size}",
                out.len()
            ));
        }
    }
}
