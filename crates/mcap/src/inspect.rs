//! Reading back a file's summary section: for tests and `wsmap inspect`.

use std::collections::BTreeMap;
use std::path::Path;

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
/// The file is read into memory; only the summary and the metadata records are parsed.
/// Fails with [`Error::Read`] if it can't be read and [`Error::Invalid`] if it isn't a
/// finished MCAP file.
pub fn inspect(path: impl AsRef<Path>) -> Result<Summary> {
    let path = path.as_ref();
    let buf = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_owned(),
        source,
    })?;
    let invalid = |reason: String| Error::Invalid {
        path: path.to_owned(),
        reason,
    };
    let summary = mcap::Summary::read(&buf)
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
        let m = mcap::read::metadata(&buf, index).map_err(|e| invalid(e.to_string()))?;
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
    })
}
