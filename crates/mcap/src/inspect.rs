//! Reading back a file's summary section: for tests and `wsmap inspect`.

use std::collections::BTreeMap;
use std::path::Path;

use crate::check::Fault;
use crate::error::{Error, Result};
use crate::writer::{KEY_COMPLETE, METADATA_RUN};

/// File-level statistics from the MCAP `Statistics` record.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Statistics {
    /// Messages in the file.
    pub message_count: u64,
    /// Schemas in the file.
    pub schema_count: u16,
    /// Channels in the file.
    pub channel_count: u32,
    /// Attachments in the file.
    pub attachment_count: u32,
    /// Metadata records in the file.
    pub metadata_count: u32,
    /// Chunks in the file.
    pub chunk_count: u32,
    /// Earliest message log time (ns).
    pub message_start_time: u64,
    /// Latest message log time (ns).
    pub message_end_time: u64,
}

/// What [`inspect`] found in a file.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    /// `(topic, schema name, message count)` per channel, in channel-id (creation) order.
    pub channels: Vec<(String, String, u64)>,
    /// `(name, key → value)` per metadata record, in file order.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// The file's statistics.
    pub statistics: Statistics,
    /// Distinct chunk compressions, sorted (`""` = uncompressed, `"zstd"`, `"lz4"`).
    pub compressions: Vec<String>,
    /// CRCs computed and found to match (data section, summary, chunks, attachments).
    pub verified_crcs: usize,
    /// CRCs the file records as 0, "not computed" in the MCAP spec, so they could not be
    /// verified: e.g. `"data section"`, `"chunk at byte 1234"`. Files written by
    /// [`MapWriter`](crate::MapWriter) have none.
    pub unverified_crcs: Vec<String>,
}

impl Summary {
    /// The first metadata record called `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find_map(|(n, m)| (n == name).then_some(m))
    }

    /// The `complete` flag of the `wsmap` metadata record (`None` if absent or malformed).
    pub fn complete(&self) -> Option<bool> {
        self.metadata(METADATA_RUN)?.get(KEY_COMPLETE)?.parse().ok()
    }

    /// `(schema name, message count)` of `topic`.
    pub fn channel(&self, topic: &str) -> Option<(&str, u64)> {
        self.channels
            .iter()
            .find_map(|(t, s, n)| (t == topic).then_some((s.as_str(), *n)))
    }
}

/// Reads the summary section (channels, statistics, metadata) of the MCAP file at `path`.
///
/// The file is read into memory and checked whole before anything in it is parsed: the magic
/// at both ends, every record's length against the bytes left, every field of the records the
/// summary is read from, the footer and section boundaries, every index entry against the
/// record it points at, every CRC (data section, summary, each chunk after decompressing it,
/// attachments), and the records inside each chunk. A CRC of 0 ("not computed", per the MCAP
/// spec) is accepted and listed in [`Summary::unverified_crcs`].
///
/// Fails with [`Error::Read`] if the file can't be read, [`Error::Truncated`] if it ends early
/// (an unfinished file, as an interrupted writer leaves, or a cut-off copy), [`Error::Corrupt`]
/// (naming the byte, record and field) if it is damaged or not MCAP, and [`Error::Invalid`] if
/// it is well-formed but has no summary the mcap crate accepts. Never panics; memory stays
/// within the file's size plus one decompressed chunk.
pub fn inspect(path: impl AsRef<Path>) -> Result<Summary> {
    let path = path.as_ref();
    let buf = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_owned(),
        source,
    })?;
    inspect_bytes(path, &buf)
}

/// [`inspect`] of a file already in memory: `buf` holds its bytes, `path` names it in errors.
pub fn inspect_bytes(path: impl AsRef<Path>, buf: &[u8]) -> Result<Summary> {
    let path = path.as_ref();
    let invalid = |reason: String| Error::Invalid {
        path: path.to_owned(),
        reason,
    };
    let scan = crate::check::scan(buf).map_err(|fault| match fault {
        Fault::Corrupt { offset, reason } => Error::Corrupt {
            path: path.to_owned(),
            offset,
            reason,
        },
        Fault::Truncated { offset, reason } => Error::Truncated {
            path: path.to_owned(),
            offset,
            reason,
        },
    })?;
    // The scan has checked everything below reads: the crate's length-trusting parsers see only
    // records whose every length fits.
    let summary = mcap::Summary::read(buf)
        .map_err(|e| invalid(e.to_string()))?
        .ok_or_else(|| invalid("no summary section (was the file finished?)".to_owned()))?;
    let stats = summary.stats.clone().unwrap_or_default();

    let mut ids: Vec<u16> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let channels = ids
        .into_iter()
        .map(|id| {
            let c = &summary.channels[&id];
            let schema = c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let count = stats.channel_message_counts.get(&id).copied().unwrap_or(0);
            (c.topic.clone(), schema, count)
        })
        .collect();

    let mut metadata = Vec::with_capacity(summary.metadata_indexes.len());
    for index in &summary.metadata_indexes {
        let m = mcap::read::metadata(buf, index).map_err(|e| invalid(e.to_string()))?;
        metadata.push((m.name, m.metadata));
    }

    let mut compressions: Vec<String> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.clone())
        .collect();
    compressions.sort_unstable();
    compressions.dedup();

    Ok(Summary {
        channels,
        metadata,
        statistics: Statistics {
            message_count: stats.message_count,
            schema_count: stats.schema_count,
            channel_count: stats.channel_count,
            attachment_count: stats.attachment_count,
            metadata_count: stats.metadata_count,
            chunk_count: stats.chunk_count,
            message_start_time: stats.message_start_time,
            message_end_time: stats.message_end_time,
        },
        compressions,
        verified_crcs: scan.verified,
        unverified_crcs: scan.unverified,
    })
}
