//! [`MapWriter`]: temp-file-and-rename MCAP output with wsmap's channels.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use foxglove::messages::{Grid, PointCloud, SceneUpdate};
use foxglove::Encode;
use mcap::records::{MessageHeader, Metadata};
use mcap::McapError;

use crate::atomic::AtomicOutput;
use crate::configurations::{ConfigurationBatch, ConfigurationLayout, CONFIGURATION_BATCH_SCHEMA};
use crate::error::{Error, Result};
use crate::maps::{self, Ellipsoid, GridData, PointCloudData, ScalarField};
use crate::splice::{Sink, Spliced};

/// Name of the metadata record describing the run (job, version, host, `complete`, ...).
pub const METADATA_RUN: &str = "wsmap";
/// Name of the metadata record holding the engine's summary (global indices as strings).
pub const METADATA_SUMMARY: &str = "wsmap_summary";
/// Key of the `wsmap` metadata record that says whether the run finished: `"true"`/`"false"`.
pub const KEY_COMPLETE: &str = "complete";
/// Value of the `format` key of the `wsmap` metadata record.
pub const FORMAT: &str = "wsmap-mcap/1";
/// How message log times are assigned, as recorded under the `log_time` metadata key.
pub const LOG_TIME_CONVENTION: &str =
    "message log_time = publish_time = 0-based message ordinal in the file, in ns since the \
     Unix epoch (deterministic; not wall-clock); a shard with raw records numbers them as the \
     whole run does (job chunk j's message has log_time j) and its later messages from there";

/// Default topic of the per-configuration batches.
pub const TOPIC_CONFIGURATIONS: &str = "/wsmap/configurations";
/// Default topic of the voxel map point cloud.
pub const TOPIC_VOXELS: &str = "/wsmap/map/voxels";
/// Default topic of 2-D map slices (grids).
pub const TOPIC_SLICE: &str = "/wsmap/map/slice";
/// Default topic of the singular/unstable configurations' tool points.
pub const TOPIC_SINGULARITIES: &str = "/wsmap/singularities";
/// Default topic of the ellipsoid scene.
pub const TOPIC_ELLIPSOIDS: &str = "/wsmap/ellipsoids";
/// Topic of the near-singularity point cloud (ill-conditioned, not singular).
pub const TOPIC_NEAR_SINGULARITIES: &str = "/wsmap/near_singularities";

/// Chunk compression.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Compression {
    /// Zstandard (the default): best ratio, fast enough.
    #[default]
    Zstd,
    /// LZ4: faster, larger files.
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl Compression {
    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Self::Zstd => Some(mcap::Compression::Zstd),
            Self::Lz4 => Some(mcap::Compression::Lz4),
            Self::None => None,
        }
    }
}

impl std::str::FromStr for Compression {
    type Err = String;

    /// Parses `zstd`, `lz4` or `none` (case-insensitive), e.g. from a job file or CLI flag.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" | "" => Ok(Self::None),
            other => Err(format!(
                "unknown MCAP compression {other:?} (expected zstd, lz4 or none)"
            )),
        }
    }
}

/// Facts about the run, written to the `wsmap` metadata record by [`MapWriter::finish`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunInfo {
    /// The job file's text, verbatim.
    pub job: String,
    /// wsmap version (defaults to this crate's version, which is the workspace version).
    pub wsmap_version: String,
    /// SVD backend name (e.g. `faer`, `nalgebra`, `lapack`).
    pub svd_backend: String,
    /// Host name of the machine that ran the job.
    pub host: String,
    /// Start of the run; `None` leaves the `start_time` keys empty.
    pub start_time: Option<SystemTime>,
    /// Further key/value pairs (the fixed keys above win on a clash).
    pub extra: BTreeMap<String, String>,
}

impl Default for RunInfo {
    fn default() -> Self {
        Self {
            job: String::new(),
            wsmap_version: env!("CARGO_PKG_VERSION").to_owned(),
            svd_backend: String::new(),
            host: String::new(),
            start_time: None,
            extra: BTreeMap::new(),
        }
    }
}

impl RunInfo {
    /// Run info for `job` starting now on this host.
    pub fn now(job: impl Into<String>, svd_backend: impl Into<String>) -> Self {
        Self {
            job: job.into(),
            svd_backend: svd_backend.into(),
            host: host_name(),
            start_time: Some(SystemTime::now()),
            ..Self::default()
        }
    }

    fn to_metadata(&self, complete: bool) -> BTreeMap<String, String> {
        let mut m = self.extra.clone();
        let start_ns = self.start_time.map(|t| {
            t.duration_since(UNIX_EPOCH)
                .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        });
        let fixed = [
            ("format", FORMAT.to_owned()),
            ("job", self.job.clone()),
            ("wsmap_version", self.wsmap_version.clone()),
            ("svd_backend", self.svd_backend.clone()),
            ("host", self.host.clone()),
            (
                "start_time",
                start_ns.map(format_rfc3339).unwrap_or_default(),
            ),
            (
                "start_time_unix_ns",
                start_ns.map(|n| n.to_string()).unwrap_or_default(),
            ),
            ("log_time", LOG_TIME_CONVENTION.to_owned()),
            (KEY_COMPLETE, complete.to_string()),
        ];
        for (k, v) in fixed {
            m.insert(k.to_owned(), v);
        }
        m
    }
}

/// This machine's host name, or `"unknown"`.
pub fn host_name() -> String {
    let from_file = |p: &str| fs::read_to_string(p).ok().map(|s| s.trim().to_owned());
    from_file("/proc/sys/kernel/hostname")
        .or_else(|| from_file("/etc/hostname"))
        .or_else(|| std::env::var("HOSTNAME").ok())
        .or_else(|| std::env::var("COMPUTERNAME").ok())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".to_owned())
}

/// Formats ns since the Unix epoch as RFC 3339 UTC, e.g. `2026-05-01T12:00:00.000000000Z`.
pub fn format_rfc3339(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let nanos = unix_ns % 1_000_000_000;
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Civil-from-days (H. Hinnant), restricted to dates after 1970.
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + u64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{nanos:09}Z",
        rem / 3_600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Options of [`MapWriter::create`].
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Chunk compression (default zstd).
    pub compression: Compression,
    /// Compression level; 0 = the codec's default.
    pub compression_level: u32,
    /// Target uncompressed chunk size in bytes (default 4 MiB). A message larger than this
    /// (a big configuration batch) gets a chunk of its own.
    pub chunk_size: u64,
    /// zstd worker threads; 0 compresses on the calling thread. The output is the same for
    /// every value ≥ 1 (zstd's multi-threaded mode does not depend on the worker count; the
    /// tests check 1, 2 and 4) but may differ from 0, so keep it ≥ 1 for reproducible files.
    /// mcap's own default is the number of physical CPUs; ours is 1 (one helper thread).
    pub compression_threads: u32,
    /// Frame id of all Foxglove messages (e.g. the robot's base frame).
    pub frame_id: String,
    /// Allow [`MapWriter::copy_chunk`] (a merge's raw records). The mcap writer then builds
    /// each chunk in memory instead of seeking back to its header, and the summary section is
    /// written by this crate; the messages are the same.
    pub copy_chunks: bool,
    /// Run facts for the `wsmap` metadata record.
    pub run: RunInfo,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            compression_level: 0,
            chunk_size: 4 * 1024 * 1024,
            compression_threads: 1,
            frame_id: "world".to_owned(),
            copy_chunks: false,
            run: RunInfo::default(),
        }
    }
}

/// Handle of a per-configuration channel (from [`MapWriter::add_configuration_channel`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConfigurationChannel(Handle);
/// Handle of a `foxglove.PointCloud` channel (from [`MapWriter::add_point_cloud_channel`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PointCloudChannel(Handle);
/// Handle of a `foxglove.Grid` channel (from [`MapWriter::add_grid_channel`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridChannel(Handle);
/// Handle of a `foxglove.SceneUpdate` channel (from [`MapWriter::add_scene_channel`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneChannel(Handle);
/// Handle of a JSON channel (from [`MapWriter::add_json_channel`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JsonChannel(Handle);

/// Handle of a channel of opaque binary messages (see [`MapWriter::add_binary_channel`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BinaryChannel(Handle);

/// Index into the writer's channel table plus the writer's identity, so a handle used with
/// another writer is an error instead of silently writing to the wrong channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Handle {
    writer: u64,
    slot: usize,
}

static NEXT_WRITER_ID: AtomicU64 = AtomicU64::new(1);

struct ChannelState {
    id: u16,
    topic: String,
    /// Messages written so far on this channel (the next MCAP `sequence`).
    sequence: u32,
    /// Present for per-configuration channels.
    layout: Option<ConfigurationLayout>,
}

/// What [`MapWriter::copy_chunk`] copied: its chunks' index entries (offsets in this file) and
/// messages per channel, which the mcap writer's summary lacks.
#[derive(Default)]
struct Copied {
    spliced: Option<std::sync::Arc<std::sync::Mutex<Spliced>>>,
    chunks: Vec<mcap::records::ChunkIndex>,
    counts: BTreeMap<u16, u64>,
}

/// Writes one wsmap MCAP file.
///
/// Output goes to a uniquely named temporary file beside `path` (see [`AtomicOutput`]: same
/// directory, so the final rename is atomic; created exclusively, so concurrent runs writing
/// one path do not share it) and is renamed to `path` only by a successful
/// [`finish`](Self::finish). If the writer is dropped without `finish` (a panic unwinding, an
/// early `?` return), the temporary file is removed and nothing appears at `path`.
///
/// Messages get deterministic times: the `n`-th message written (0-based, all channels
/// together) has `log_time = publish_time = n` ns and the same value as its Foxglove
/// `timestamp`; its MCAP `sequence` is its 0-based ordinal on its channel
/// ([`skip_messages`](Self::skip_messages) and [`copy_chunk`](Self::copy_chunk) count as
/// messages written: a shard numbers its raw records as the run does). The same job
/// therefore gives byte-identical files except for the metadata (start time, host).
pub struct MapWriter {
    path: PathBuf,
    temp: PathBuf,
    /// The temporary file's owner: removes it on drop unless persisted.
    output: Option<AtomicOutput>,
    writer_id: u64,
    /// `None` once finished or handed back for cleanup.
    mcap: Option<mcap::Writer<Sink>>,
    channels: Vec<ChannelState>,
    next_log_time: u64,
    frame_id: String,
    run: RunInfo,
    summary: Option<BTreeMap<String, String>>,
    /// Further metadata records (name, map), written before the summary.
    metadata: Vec<(String, BTreeMap<String, String>)>,
    /// The first error, after which every call fails fast.
    poisoned: Option<String>,
    copied: Copied,
    /// With `copy_chunks`, once finished: where the data section ends, its CRC and the mcap
    /// writer's summary.
    data_end: Option<(u64, u32, mcap::Summary)>,
}

impl std::fmt::Debug for MapWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapWriter")
            .field("path", &self.path)
            .field("temp", &self.temp)
            .field("channels", &self.channels.len())
            .field("messages", &self.next_log_time)
            .field("poisoned", &self.poisoned)
            .finish_non_exhaustive()
    }
}

impl MapWriter {
    /// Starts writing `path` (via a temporary file beside it, e.g.
    /// `out.mcap.<host>-<pid>-0.wsmap-tmp`).
    ///
    /// Fails with [`Error::Create`] if the temporary file cannot be created (missing or
    /// read-only directory), or [`Error::InvalidPath`] if `path` has no file name or names
    /// something other than a regular file (a directory, a device, a FIFO): checked now rather
    /// than at the rename after hours of computing.
    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let path = path.as_ref().to_owned();
        let (output, file) = AtomicOutput::create(&path)?;
        let temp = output.temp().to_owned();
        let mcap_options = mcap::WriteOptions::new()
            .compression(options.compression.to_mcap())
            .compression_level(options.compression_level)
            .compression_threads(options.compression_threads)
            .chunk_size(Some(options.chunk_size.max(1)))
            .disable_seeking(options.copy_chunks)
            .library(format!("wsmap-mcap {}", env!("CARGO_PKG_VERSION")));
        let mut this = Self {
            path,
            temp,
            output: Some(output),
            writer_id: NEXT_WRITER_ID.fetch_add(1, Ordering::Relaxed),
            mcap: None,
            channels: Vec::new(),
            next_log_time: 0,
            frame_id: options.frame_id,
            run: options.run,
            summary: None,
            metadata: Vec::new(),
            poisoned: None,
            copied: Copied::default(),
            data_end: None,
        };
        // 8 MiB buffer: batches are written in large pieces; fewer syscalls.
        let file = BufWriter::with_capacity(8 << 20, crate::pieces::PieceFile(file));
        let sink = if options.copy_chunks {
            let shared = std::sync::Arc::new(std::sync::Mutex::new(Spliced::new(file)));
            this.copied.spliced = Some(shared.clone());
            Sink::Shared(shared)
        } else {
            Sink::Plain(file)
        };
        match mcap_options.create(sink) {
            Ok(w) => this.mcap = Some(w),
            // `this` drops here and removes the temp file.
            Err(e) => return Err(this.fail(e)),
        }
        Ok(this)
    }

    /// The final output path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary file being written.
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    /// Number of messages written so far (all channels), plus those skipped
    /// ([`skip_messages`](Self::skip_messages)): the next message's log time.
    pub fn message_count(&self) -> u64 {
        self.next_log_time
    }

    /// Numbers the next messages as if `n` messages had been written on `channel` first: its
    /// next `sequence` and the file's next log time move on by `n`. A shard numbers its raw
    /// records as the whole run does (its first job chunk's index first).
    pub fn skip_messages(&mut self, channel: ConfigurationChannel, n: u64) -> Result<()> {
        let slot = self.slot(channel.0)?;
        self.channels[slot].sequence = self.channels[slot].sequence.wrapping_add(n as u32);
        self.next_log_time += n;
        Ok(())
    }

    /// The MCAP channel id of `channel`.
    pub fn channel_id(&self, channel: ConfigurationChannel) -> Result<u16> {
        let slot = self.slot(channel.0)?;
        Ok(self.channels[slot].id)
    }

    /// Ends the current chunk: the next record starts a new one. A shard's raw records that
    /// are not whole chunks of the job get chunks of their own, so that a merge copies the
    /// others verbatim.
    pub fn end_chunk(&mut self) -> Result<()> {
        self.check_usable()?;
        let w = self.mcap.as_mut().expect("present until finished");
        w.flush().map_err(|e| self.fail(e))
    }

    /// Copies a chunk of another wsmap file verbatim: `chunk` is its chunk record (opcode and
    /// length included), `indexes` the message index records after it. Every message in it
    /// must be on `channel` (one channel id in both files) and numbered as this writer numbers
    /// its messages: they count as written (sequence and log time move on by their number).
    /// Needs [`WriterOptions::copy_chunks`]. The data stay compressed, and the chunk's CRC
    /// (over its uncompressed records) holds as it is.
    pub fn copy_chunk(
        &mut self,
        channel: ConfigurationChannel,
        chunk: &[u8],
        indexes: &[u8],
    ) -> Result<()> {
        self.copy_chunk_hashed(channel, chunk, crc32fast::hash(chunk), indexes)
    }

    /// [`MapWriter::copy_chunk`] with `chunk_crc`, the CRC-32 of `chunk`'s bytes, given by a
    /// caller that computed it as it read them (the file's data section CRC is then not
    /// computed over them a second time). A wrong value makes that CRC wrong.
    pub fn copy_chunk_hashed(
        &mut self,
        channel: ConfigurationChannel,
        chunk: &[u8],
        chunk_crc: u32,
        indexes: &[u8],
    ) -> Result<()> {
        let slot = self.slot(channel.0)?;
        let topic = self.channels[slot].topic.clone();
        let id = self.channels[slot].id;
        let Some(shared) = self.copied.spliced.clone() else {
            return Err(Error::Channel {
                topic,
                reason: "this writer was not made to copy chunks (WriterOptions::copy_chunks)"
                    .to_owned(),
            });
        };
        let parsed =
            crate::splice::parse_chunk(chunk, indexes).map_err(|reason| Error::InvalidData {
                topic: topic.clone(),
                reason,
            })?;
        if parsed.counts.keys().any(|&c| c != id) || parsed.counts.is_empty() {
            return Err(Error::InvalidData {
                topic,
                reason: format!("a copied chunk with messages on channels other than {id}"),
            });
        }
        self.end_chunk()?;
        let written = {
            let mut s = shared.lock().unwrap_or_else(|e| e.into_inner());
            let at = s.position();
            s.write_hashed(chunk, chunk_crc)
                .and_then(|()| s.write_all(indexes))
                .map(|()| at)
        };
        let at = written.map_err(|e| self.write_error(e))?;
        let mut index = parsed.index;
        index.chunk_start_offset = at;
        for o in index.message_index_offsets.values_mut() {
            *o += at;
        }
        self.copied.chunks.push(index);
        let n: u64 = parsed.counts.values().sum();
        *self.copied.counts.entry(id).or_insert(0) += n;
        self.channels[slot].sequence = self.channels[slot].sequence.wrapping_add(n as u32);
        self.next_log_time += n;
        Ok(())
    }

    /// Sets the `wsmap_summary` metadata record written by [`finish`](Self::finish)
    /// (the engine's global indices, as strings). Replaces any earlier summary.
    pub fn set_summary(&mut self, summary: BTreeMap<String, String>) {
        self.summary = Some(summary);
    }

    /// Adds a metadata record `name` written by [`finish`](Self::finish) (e.g. the run
    /// records of the shards a merge read). The names [`METADATA_RUN`] and
    /// [`METADATA_SUMMARY`] are the writer's own.
    pub fn add_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) {
        self.metadata.push((name.to_owned(), metadata));
    }

    /// Adds a per-configuration channel (schema `wsmap.ConfigurationBatch`, encoding
    /// `protobuf`, schema data = a `FileDescriptorSet` built from `layout`).
    ///
    /// The channel metadata repeats the layout: `dim_q`, `dim_sigma`, `measures`
    /// (comma-separated).
    pub fn add_configuration_channel(
        &mut self,
        topic: &str,
        layout: ConfigurationLayout,
    ) -> Result<ConfigurationChannel> {
        layout.validate().map_err(|reason| Error::Channel {
            topic: topic.to_owned(),
            reason,
        })?;
        let schema = layout.file_descriptor_set();
        let metadata = BTreeMap::from([
            ("dim_q".to_owned(), layout.dim_q.to_string()),
            ("dim_sigma".to_owned(), layout.dim_sigma.to_string()),
            ("measures".to_owned(), layout.measures.join(",")),
        ]);
        let handle = self.add_channel(
            topic,
            CONFIGURATION_BATCH_SCHEMA,
            ("protobuf", "protobuf"),
            &schema,
            &metadata,
            Some(layout),
        )?;
        Ok(ConfigurationChannel(handle))
    }

    /// Adds a `foxglove.PointCloud` channel (voxel maps, singularity points).
    pub fn add_point_cloud_channel(&mut self, topic: &str) -> Result<PointCloudChannel> {
        self.add_foxglove_channel::<PointCloud>(topic)
            .map(PointCloudChannel)
    }

    /// Adds a `foxglove.Grid` channel (2-D map slices).
    pub fn add_grid_channel(&mut self, topic: &str) -> Result<GridChannel> {
        self.add_foxglove_channel::<Grid>(topic).map(GridChannel)
    }

    /// Adds a channel of JSON messages described by a JSON Schema (`schema_name`, e.g.
    /// `wsmap.SweepDesign`): tables whose rows are records, readable by Foxglove as they are.
    pub fn add_json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        json_schema: &str,
    ) -> Result<JsonChannel> {
        self.add_channel(
            topic,
            schema_name,
            ("jsonschema", "json"),
            json_schema.as_bytes(),
            &BTreeMap::new(),
            None,
        )
        .map(JsonChannel)
    }

    /// Writes one JSON message (a serialised object) on a JSON channel.
    pub fn write_json(&mut self, channel: JsonChannel, json: &str) -> Result<()> {
        let slot = self.slot(channel.0)?;
        self.write_message(slot, json.as_bytes())
    }

    /// Adds a channel of messages in wsmap's own binary encoding `encoding` (no schema data:
    /// the format is documented, not self-describing), e.g. a shard's merge state.
    pub fn add_binary_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        encoding: &str,
    ) -> Result<BinaryChannel> {
        self.add_channel(
            topic,
            schema_name,
            ("", encoding),
            &[],
            &BTreeMap::new(),
            None,
        )
        .map(BinaryChannel)
    }

    /// Writes one message on a binary channel.
    pub fn write_binary(&mut self, channel: BinaryChannel, data: &[u8]) -> Result<()> {
        let slot = self.slot(channel.0)?;
        self.write_message(slot, data)
    }

    /// Adds a `foxglove.SceneUpdate` channel (ellipsoids).
    pub fn add_scene_channel(&mut self, topic: &str) -> Result<SceneChannel> {
        self.add_foxglove_channel::<SceneUpdate>(topic)
            .map(SceneChannel)
    }

    /// Writes one batch of configurations as one message.
    ///
    /// Fails with [`Error::InvalidData`] (writing nothing) if the slice lengths don't match the
    /// channel's layout.
    pub fn write_configurations(
        &mut self,
        channel: ConfigurationChannel,
        batch: &ConfigurationBatch<'_>,
    ) -> Result<()> {
        let slot = self.slot(channel.0)?;
        let state = &self.channels[slot];
        let layout = state.layout.as_ref().ok_or_else(|| Error::Channel {
            topic: state.topic.clone(),
            reason: "not a per-configuration channel".to_owned(),
        })?;
        batch
            .validate(layout)
            .map_err(|reason| Error::InvalidData {
                topic: state.topic.clone(),
                reason,
            })?;
        let data = batch.encode(layout);
        self.write_message(slot, &data)
    }

    /// Writes a point cloud (x, y, z as `FLOAT32` plus the given fields) as one message.
    pub fn write_point_cloud(
        &mut self,
        channel: PointCloudChannel,
        cloud: &PointCloudData<'_>,
    ) -> Result<()> {
        let slot = self.slot(channel.0)?;
        let msg = maps::point_cloud(cloud, &self.frame_id, self.next_log_time)
            .map_err(|reason| self.invalid(slot, reason))?;
        self.write_foxglove(slot, &msg)
    }

    /// Writes singular/unstable configurations' tool points as a point cloud whose first
    /// extra field is `type` (`UINT8`: 1 = type I, 2 = type II, 3 = type III), followed by
    /// `fields`.
    pub fn write_singularities(
        &mut self,
        channel: PointCloudChannel,
        positions: &[[f32; 3]],
        types: &[u8],
        fields: &[ScalarField<'_>],
    ) -> Result<()> {
        let mut all = Vec::with_capacity(fields.len() + 1);
        all.push(ScalarField::u8("type", types));
        all.extend_from_slice(fields);
        self.write_point_cloud(
            channel,
            &PointCloudData {
                positions,
                fields: &all,
            },
        )
    }

    /// Writes a 2-D grid slice as one message, in the writer's frame.
    pub fn write_grid(&mut self, channel: GridChannel, grid: &GridData<'_>) -> Result<()> {
        let frame = self.frame_id.clone();
        self.write_grid_in_frame(channel, grid, &frame)
    }

    /// Writes a 2-D grid slice as one message in frame `frame_id` (a grid over joint
    /// coordinates lives in a frame of its own, not in the world).
    pub fn write_grid_in_frame(
        &mut self,
        channel: GridChannel,
        grid: &GridData<'_>,
        frame_id: &str,
    ) -> Result<()> {
        let slot = self.slot(channel.0)?;
        let msg = maps::grid(grid, frame_id, self.next_log_time)
            .map_err(|reason| self.invalid(slot, reason))?;
        self.write_foxglove(slot, &msg)
    }

    /// Writes ellipsoids as one `SceneUpdate` holding a single `SceneEntity` with id
    /// `entity_id` and one `SpherePrimitive` per ellipsoid. A later update with the same id
    /// replaces it in Foxglove.
    pub fn write_ellipsoids(
        &mut self,
        channel: SceneChannel,
        entity_id: &str,
        ellipsoids: &[Ellipsoid],
    ) -> Result<()> {
        let slot = self.slot(channel.0)?;
        let msg = maps::ellipsoids(entity_id, ellipsoids, &self.frame_id, self.next_log_time);
        self.write_foxglove(slot, &msg)
    }

    /// Writes the `wsmap_summary` (if set) and `wsmap` metadata records (with
    /// `complete = "true"` or `"false"`), finishes the MCAP (summary section, indexes,
    /// statistics), syncs it to disk and renames it to the final path, which is returned.
    ///
    /// An interrupted run calls `finish(false)`: the result is a valid, readable file marked
    /// incomplete. On error the temporary file is removed and nothing appears at the final
    /// path.
    pub fn finish(mut self, complete: bool) -> Result<PathBuf> {
        self.check_usable()?;
        let mut w = self.mcap.take().expect("present until finished");
        let result = self.finish_inner(&mut w, complete);
        match result {
            Ok(()) => {}
            Err(e) => {
                // Close the file without writing more, then Drop removes the temp file.
                drop(w.into_inner());
                return Err(self.fail(e));
            }
        }
        let file = match w.into_inner() {
            Sink::Plain(f) => f.into_inner().map(|p| p.0).map_err(|e| e.into_error()),
            Sink::Shared(handle) => {
                drop(handle);
                self.rewrite_tail()
            }
        };
        let file = file.map_err(|e| self.write_error(e))?;
        // Durable before the rename makes it visible under the final name.
        let output = self.output.take().expect("present until finished");
        output.persist(file)?;
        Ok(self.path.clone())
    }

    /// A writer that copied chunks: replaces the DataEnd record and summary section the mcap
    /// writer wrote (without the copied chunks, their messages and bytes) with complete ones.
    fn rewrite_tail(&mut self) -> io::Result<File> {
        use std::io::{Seek, SeekFrom, Write};
        let shared = self
            .copied
            .spliced
            .take()
            .expect("a writer that copies chunks");
        let spliced = std::sync::Arc::into_inner(shared)
            .expect("the mcap writer's handle is gone")
            .into_inner()
            .unwrap_or_else(|e| e.into_inner());
        let (data_end, data_crc, summary) = self.data_end.take().expect("set by finish_inner");
        // In pieces, as every write of the file (see `pieces.rs`).
        let mut file = crate::pieces::PieceFile(spliced.into_file()?);
        let tail = crate::splice::tail(
            data_end,
            data_crc,
            &summary,
            &self.copied.chunks,
            &self.copied.counts,
        );
        file.seek(SeekFrom::Start(data_end))?;
        file.write_all(&tail)?;
        let file = file.0;
        file.set_len(data_end + tail.len() as u64)?;
        Ok(file)
    }

    fn finish_inner(
        &mut self,
        w: &mut mcap::Writer<Sink>,
        complete: bool,
    ) -> std::result::Result<(), McapError> {
        for (name, metadata) in std::mem::take(&mut self.metadata) {
            w.write_metadata(&Metadata { name, metadata })?;
        }
        if let Some(summary) = self.summary.take() {
            w.write_metadata(&Metadata {
                name: METADATA_SUMMARY.to_owned(),
                metadata: summary,
            })?;
        }
        w.write_metadata(&Metadata {
            name: METADATA_RUN.to_owned(),
            metadata: self.run.to_metadata(complete),
        })?;
        if let Some(shared) = &self.copied.spliced {
            // Where the data section ends and its CRC, before the mcap writer's own DataEnd.
            w.flush()?;
            let s = shared.lock().unwrap_or_else(|e| e.into_inner());
            let end = (s.position(), s.crc());
            drop(s);
            let summary = w.finish()?;
            self.data_end = Some((end.0, end.1, summary));
        } else {
            w.finish()?;
        }
        Ok(())
    }

    fn add_foxglove_channel<T: Encode>(&mut self, topic: &str) -> Result<Handle> {
        let schema = T::get_schema().ok_or_else(|| Error::Channel {
            topic: topic.to_owned(),
            reason: "foxglove type has no schema".to_owned(),
        })?;
        self.add_channel(
            topic,
            &schema.name,
            (&schema.encoding, &schema.encoding),
            &schema.data,
            &BTreeMap::new(),
            None,
        )
    }

    fn add_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        (schema_encoding, encoding): (&str, &str),
        schema_data: &[u8],
        metadata: &BTreeMap<String, String>,
        layout: Option<ConfigurationLayout>,
    ) -> Result<Handle> {
        self.check_usable()?;
        if self.channels.iter().any(|c| c.topic == topic) {
            return Err(Error::Channel {
                topic: topic.to_owned(),
                reason: "topic already added".to_owned(),
            });
        }
        let w = self.mcap.as_mut().expect("present until finished");
        let added = w
            .add_schema(schema_name, schema_encoding, schema_data)
            .and_then(|schema_id| w.add_channel(schema_id, topic, encoding, metadata));
        let id = added.map_err(|e| self.fail(e))?;
        self.channels.push(ChannelState {
            id,
            topic: topic.to_owned(),
            sequence: 0,
            layout,
        });
        Ok(Handle {
            writer: self.writer_id,
            slot: self.channels.len() - 1,
        })
    }

    fn slot(&self, handle: Handle) -> Result<usize> {
        self.check_usable()?;
        if handle.writer != self.writer_id || handle.slot >= self.channels.len() {
            return Err(Error::Channel {
                topic: String::new(),
                reason: "channel handle belongs to another MapWriter".to_owned(),
            });
        }
        Ok(handle.slot)
    }

    fn invalid(&self, slot: usize, reason: String) -> Error {
        Error::InvalidData {
            topic: self.channels[slot].topic.clone(),
            reason,
        }
    }

    fn write_foxglove<T: Encode>(&mut self, slot: usize, msg: &T) -> Result<()> {
        let mut data = Vec::with_capacity(msg.encoded_len().unwrap_or(0));
        // Encoding into a Vec cannot run out of space; map the error anyway, never panic.
        msg.encode(&mut data)
            .map_err(|e| self.invalid(slot, e.to_string()))?;
        self.write_message(slot, &data)
    }

    fn write_message(&mut self, slot: usize, data: &[u8]) -> Result<()> {
        let state = &self.channels[slot];
        let header = MessageHeader {
            channel_id: state.id,
            sequence: state.sequence,
            log_time: self.next_log_time,
            publish_time: self.next_log_time,
        };
        let w = self.mcap.as_mut().expect("present until finished");
        w.write_to_known_channel(&header, data)
            .map_err(|e| self.fail(e))?;
        self.channels[slot].sequence = self.channels[slot].sequence.wrapping_add(1);
        self.next_log_time += 1;
        Ok(())
    }

    fn check_usable(&self) -> Result<()> {
        match &self.poisoned {
            Some(first) => Err(Error::Poisoned {
                path: self.path.clone(),
                first: first.clone(),
            }),
            None => Ok(()),
        }
    }

    fn write_error(&mut self, source: io::Error) -> Error {
        let e = Error::Write {
            path: self.path.clone(),
            temp: self.temp.clone(),
            source,
        };
        self.poisoned = Some(e.to_string());
        e
    }

    /// Converts an mcap error (naming our paths) and poisons the writer.
    fn fail(&mut self, e: McapError) -> Error {
        match e {
            // McapError::Io's message omits the cause; unwrap it so "No space left on
            // device" reaches the user.
            McapError::Io(source) => self.write_error(source),
            other => {
                let e = Error::Mcap {
                    path: self.path.clone(),
                    source: other,
                };
                self.poisoned = Some(e.to_string());
                e
            }
        }
    }
}

impl Drop for MapWriter {
    fn drop(&mut self) {
        if let Some(w) = self.mcap.take() {
            // into_inner() skips the summary that mcap's own Drop would write.
            drop(w.into_inner());
        }
        // Then `output` drops and removes the temporary file (unless persisted).
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_matches_known_dates() {
        assert_eq!(format_rfc3339(0), "1970-01-01T00:00:00.000000000Z");
        assert_eq!(
            format_rfc3339(951_782_400_000_000_000),
            "2000-02-29T00:00:00.000000000Z"
        );
        assert_eq!(
            format_rfc3339(1_700_000_000_123_456_789),
            "2023-11-14T22:13:20.123456789Z"
        );
    }

    #[test]
    fn compression_parses() {
        assert_eq!("ZSTD".parse::<Compression>(), Ok(Compression::Zstd));
        assert_eq!("lz4".parse::<Compression>(), Ok(Compression::Lz4));
        assert_eq!("none".parse::<Compression>(), Ok(Compression::None));
        assert!("gzip".parse::<Compression>().is_err());
    }
}
