//! `wsmap merge`: the shard files of one job back into the file of one run.
//!
//! Each shard (`wsmap run --shard K/N`) writes, beside its maps, what it aggregated
//! ([`crate::state`]): counts, exact sums, best values, its first singular points and
//! ellipsoid samples. Merging adds the counts and sums, takes the maxima, concatenates the
//! lists in index order within their caps and writes the maps with the code a run writes them
//! with — so the merged map messages are those of one run, byte for byte. Raw records are
//! streamed from the shards in index order and cut at the run's chunk boundaries, while the
//! states are read on other threads. Memory holds the merged state and a few chunks of records.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use wsmap_mcap::stream::{read_metadata, ChunkReader, Item, Record};
use wsmap_mcap::{
    Compression, ConfigurationLayout, MapWriter, OwnedBatch, RunInfo, WriterOptions, METADATA_RUN,
    METADATA_SUMMARY, TOPIC_CONFIGURATIONS,
};

use crate::job::Job;
use crate::maps::VoxelStats;
use crate::run::{write_map_messages, KEY_RAW_LAYOUT, RAW_LAYOUT_JOB_CHUNKS};
use crate::state::{MapState, StateDecoder, STATE_ENCODING, TOPIC_STATE};
use crate::EngineError;

/// What [`merge`] did.
#[derive(Clone, Debug)]
pub struct MergeReport {
    pub path: PathBuf,
    /// Every shard present and complete.
    pub complete: bool,
    /// The job's shard count.
    pub shards: u64,
    /// Shards not given (with `partial`).
    pub missing: Vec<u64>,
    /// Inputs that were interrupted (with `partial`).
    pub incomplete: Vec<PathBuf>,
    pub configurations: u64,
    pub summary: BTreeMap<String, String>,
    /// Raw record chunks copied from the shards as they are (compressed), and raw record
    /// batches decoded and written again (the shards' edges, where two shards' parts of one
    /// job chunk are joined).
    pub raw_chunks_copied: u64,
    pub raw_batches_written: u64,
}

/// One input, read.
struct Shard {
    path: PathBuf,
    run: BTreeMap<String, String>,
    summary: BTreeMap<String, String>,
    state: MapState,
    k: u64,
    n: u64,
    range: std::ops::Range<u64>,
    complete: bool,
    /// The raw records' layout and channel id, when the shard has them.
    raw: Option<ConfigurationLayout>,
    raw_id: Option<u16>,
    /// Its raw records are laid out as the run's ([`RAW_LAYOUT_JOB_CHUNKS`]).
    aligned: bool,
    /// Where its state lies, from its summary's chunk index (see [`read_shard_at`]): the
    /// chunks to read (offset and length). `None`: its data section is walked instead.
    chunks: Option<Vec<(u64, u64)>>,
}

/// Reads the shards `inputs` on up to `threads` threads (each read decompresses a file's
/// chunks of state and maps) and hands each to `take` on this thread as it is read, so that
/// only a few shards' states are in memory at once. The error of the first input (in input
/// order) that fails is returned. An error sets `cancel`; once it is set (by this or by the
/// raw copy) no further input is started, and [`stopped`] is returned if nothing failed here.
fn read_shards(
    inputs: usize,
    threads: usize,
    cancel: &AtomicBool,
    read: impl Fn(usize, &mut ReadBuffers) -> Result<Shard, EngineError> + Sync,
    mut take: impl FnMut(usize, Shard),
) -> Result<(), EngineError> {
    let threads = threads.min(inputs).max(1);
    let failed = |e: EngineError| {
        cancel.store(true, Ordering::Relaxed);
        e
    };
    if threads == 1 {
        let mut bufs = ReadBuffers::default();
        for i in 0..inputs {
            if cancel.load(Ordering::Relaxed) {
                return Err(stopped());
            }
            take(i, read(i, &mut bufs).map_err(failed)?);
        }
        return Ok(());
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut first_error: Option<(usize, EngineError)> = None;
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, Result<Shard, EngineError>)>(1);
        for _ in 0..threads {
            let (tx, next, read) = (tx.clone(), &next, &read);
            scope.spawn(move || {
                let mut bufs = ReadBuffers::default();
                // Inputs are taken in order, so every input before a failed one is still
                // read to its end: the first error in input order is found as without
                // stopping.
                while !cancel.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= inputs {
                        break;
                    }
                    let r = read(i, &mut bufs).map_err(failed);
                    if tx.send((i, r)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (i, r) in rx {
            match r {
                Ok(s) => take(i, s),
                Err(e) if first_error.as_ref().is_none_or(|(j, _)| i < *j) => {
                    first_error = Some((i, e))
                }
                Err(_) => {}
            }
        }
    });
    match first_error {
        Some((_, e)) => Err(e),
        None if cancel.load(Ordering::Relaxed) && next.into_inner() < inputs => Err(stopped()),
        None => Ok(()),
    }
}

/// What a pass of [`merge`] returns when it stopped because the other one failed; the other's
/// error is the one reported.
fn stopped() -> EngineError {
    merge_error(STOPPED.to_owned())
}

const STOPPED: &str = "the merge was stopped";

fn is_stopped(e: &EngineError) -> bool {
    matches!(e, EngineError::Merge(m) if m == STOPPED)
}

/// A read error of an input file: bad input (exit 2), not a failure to write.
fn as_input(e: EngineError) -> EngineError {
    match e {
        EngineError::Output(e) => EngineError::Input(e),
        e => e,
    }
}

fn merge_error(message: String) -> EngineError {
    EngineError::Merge(message)
}

fn parse_range(s: &str) -> Option<std::ops::Range<u64>> {
    let (a, b) = s.split_once("..")?;
    Some(a.parse().ok()?..b.parse().ok()?)
}

fn layout_of(metadata: &BTreeMap<String, String>) -> Option<ConfigurationLayout> {
    let num = |k: &str| metadata.get(k)?.parse::<u32>().ok();
    let measures: Vec<&str> = metadata.get("measures")?.split(',').collect();
    Some(ConfigurationLayout::new(
        num("dim_q")?,
        num("dim_sigma")?,
        &measures,
    ))
}

/// Reads an input's metadata and state (the raw records are read later, in order). The
/// chunks of only raw records of a shard laid out as the run's are not read.
fn read_shard(path: &Path, bufs: &mut ReadBuffers) -> Result<Shard, EngineError> {
    // The layout, through the summary's index (an unreadable summary: a whole read, which
    // says what is wrong).
    let aligned = read_metadata(path, METADATA_RUN)
        .ok()
        .flatten()
        .is_some_and(|m| m.get(KEY_RAW_LAYOUT).map(String::as_str) == Some(RAW_LAYOUT_JOB_CHUNKS));
    read_shard_with(path, !aligned, bufs)
}

/// A reader's buffers, kept from one input to the next.
#[derive(Default)]
struct ReadBuffers {
    reader: ChunkReader,
    /// A decompressed chunk.
    records: Vec<u8>,
}

/// [`read_shard`]; `whole`: every chunk decompressed.
fn read_shard_with(path: &Path, whole: bool, bufs: &mut ReadBuffers) -> Result<Shard, EngineError> {
    let mut records = ShardRecords::new(path);
    // Read in the chunk filter while the record callback sets it.
    let raw_id = std::cell::Cell::new(None);
    // Known only at the end (metadata follow the chunks): whether any chunk was skipped.
    let mut skipped = false;
    // Only raw records, from the chunk's first byte: nothing else in it (a shard ends the
    // chunk after its channel records and after its raw records). Not read: only shards with
    // raw records are aligned, and the merge reads those records later, checking the data
    // section's CRC then. Any other read checks it here.
    let wanted = |messages: &[(u16, u64)], first_offset: Option<u64>| {
        let only_raw = raw_id.get().is_some()
            && first_offset == Some(0)
            && messages.iter().all(|&(ch, _)| Some(ch) == raw_id.get());
        skipped |= only_raw;
        !only_raw
    };
    let decompressed = &mut bufs.records;
    let on_item = |item: Item<'_>| -> Result<(), EngineError> {
        let r = match item {
            Item::Record(r) => records.record(r),
            Item::Chunk(c) => c.records(path, decompressed, |r| records.record(r)),
        };
        raw_id.set(records.raw_id);
        r
    };
    if whole {
        bufs.reader.read(path, on_item)
    } else {
        bufs.reader.read_wanted(path, wanted, on_item)
    }
    .map_err(as_input)?;
    let aligned = records
        .run
        .as_ref()
        .and_then(|r| r.get(KEY_RAW_LAYOUT))
        .map(String::as_str)
        == Some(RAW_LAYOUT_JOB_CHUNKS);
    if skipped && !aligned && records.run.is_some() {
        // The summary said otherwise; another layout may have put channel records behind raw
        // records: read it all.
        return read_shard_with(path, true, bufs);
    }
    records.finish()
}

/// The state of a shard known from its summary (`head`), its raw records laid out as the
/// run's: only its chunks at `chunks` are read (those the summary's chunk index lists with
/// messages other than raw records, or with none), straight from where they lie, not by
/// walking the data section; the raw copy reads the whole file and checks its CRC.
fn read_shard_at(
    head: &Shard,
    chunks: &[(u64, u64)],
    bufs: &mut ReadBuffers,
) -> Result<Shard, EngineError> {
    let path = head.path.as_path();
    let mut records = ShardRecords::new(path);
    // The metadata records lie outside chunks: the head read them through the summary.
    records.run = Some(head.run.clone());
    records.summary = head.summary.clone();
    let decompressed = &mut bufs.records;
    bufs.reader
        .read_chunks_at(path, chunks, |c| {
            c.records(path, decompressed, |r| records.record(r))
        })
        .map_err(as_input)?;
    records.finish()
}

/// What a read of a shard's data section collects besides its raw records: its channels,
/// its state (each record decoded where it lies, in the decompressed chunk) and its run and
/// summary metadata.
struct ShardRecords<'p> {
    path: &'p Path,
    topics: BTreeMap<u16, String>,
    state: StateDecoder,
    state_records: usize,
    run: Option<BTreeMap<String, String>>,
    summary: BTreeMap<String, String>,
    raw: Option<ConfigurationLayout>,
    raw_id: Option<u16>,
}

impl<'p> ShardRecords<'p> {
    fn new(path: &'p Path) -> Self {
        Self {
            path,
            topics: BTreeMap::new(),
            state: StateDecoder::default(),
            state_records: 0,
            run: None,
            summary: BTreeMap::new(),
            raw: None,
            raw_id: None,
        }
    }

    /// Takes a channel, a state message or a metadata record (other messages are ignored).
    fn record(&mut self, r: Record<'_>) -> Result<(), EngineError> {
        let shown = self.path.display();
        match r {
            Record::Channel {
                id,
                topic,
                message_encoding,
                metadata,
            } => {
                if topic == TOPIC_STATE && message_encoding != STATE_ENCODING {
                    return Err(state_format_error(self.path, message_encoding));
                }
                if topic == TOPIC_CONFIGURATIONS {
                    self.raw = Some(layout_of(&metadata).ok_or_else(|| {
                        merge_error(format!(
                            "{shown}: channel {topic} has no usable layout in its metadata"
                        ))
                    })?);
                    self.raw_id = Some(id);
                }
                self.topics.insert(id, topic.to_owned());
            }
            Record::Message { channel_id, data } => {
                if self.topics.get(&channel_id).map(String::as_str) == Some(TOPIC_STATE) {
                    self.state_records += 1;
                    self.state
                        .record(data)
                        .map_err(|e| merge_error(format!("{shown}: {e}")))?;
                }
            }
            Record::Metadata { name, metadata } => {
                if name == METADATA_RUN {
                    self.run = Some(metadata);
                } else if name == METADATA_SUMMARY {
                    self.summary = metadata;
                }
            }
        }
        Ok(())
    }

    /// The shard read, its state included.
    fn finish(self) -> Result<Shard, EngineError> {
        let mut shard = Shard::new(self.path, self.run, self.summary, self.raw, self.raw_id)?;
        if self.state_records == 0 {
            return Err(merge_error(format!(
                "{}: shard {}/{} has no merge state (channel {TOPIC_STATE})",
                self.path.display(),
                shard.k,
                shard.n
            )));
        }
        shard.state = self
            .state
            .finish()
            .map_err(|e| merge_error(format!("{}: {e}", self.path.display())))?;
        Ok(shard)
    }
}

impl Shard {
    /// A shard without its state, from its run metadata (`None`: not a map file), its
    /// summary metadata and its raw channel.
    fn new(
        path: &Path,
        run: Option<BTreeMap<String, String>>,
        summary: BTreeMap<String, String>,
        raw: Option<ConfigurationLayout>,
        raw_id: Option<u16>,
    ) -> Result<Shard, EngineError> {
        let shown = path.display();
        let run = run.ok_or_else(|| {
            merge_error(format!(
                "{shown}: not a wsmap map file (no `{METADATA_RUN}` metadata)"
            ))
        })?;
        let field = |k: &str| -> Result<&String, EngineError> {
            run.get(k).ok_or_else(|| {
                merge_error(format!(
                    "{shown}: not a shard of a job: no `{k}` in its `{METADATA_RUN}` metadata \
                     (write shards with `wsmap run JOB --shard K/N`)"
                ))
            })
        };
        let shard = field("shard")?;
        let (k, n) = shard
            .split_once('/')
            .and_then(|(k, n)| Some((k.parse::<u64>().ok()?, n.parse::<u64>().ok()?)))
            .filter(|(k, n)| k < n)
            .ok_or_else(|| merge_error(format!("{shown}: shard `{shard}` is not K/N")))?;
        let range = parse_range(field("range")?)
            .ok_or_else(|| merge_error(format!("{shown}: a damaged `range` in its metadata")))?;
        field("job_hash")?;
        field("configurations_in_job")?;
        let complete = run.get(wsmap_mcap::KEY_COMPLETE).map(String::as_str) == Some("true");
        let aligned = run.get(KEY_RAW_LAYOUT).map(String::as_str) == Some(RAW_LAYOUT_JOB_CHUNKS);
        Ok(Shard {
            path: path.to_owned(),
            run,
            summary,
            state: MapState::default(),
            k,
            n,
            range,
            complete,
            raw,
            raw_id,
            aligned,
            chunks: None,
        })
    }

    /// What the state pass must find again in the data section (see [`read_head`]).
    fn same_head(&self, other: &Shard) -> bool {
        self.run == other.run
            && self.summary == other.summary
            && self.raw == other.raw
            && self.raw_id == other.raw_id
    }
}

/// A shard as its summary section describes it, its state not read: the run and summary
/// metadata and the raw channel, through the summary's index (no chunk read). That is what
/// the checks and the raw copy need, so the states can be read while the raw records are
/// copied. `None` when the file has no summary section, it cannot be read, or it lacks the
/// run record or the channels: the shard is then read first, as [`read_shard`] reads it
/// (which says what is wrong).
fn read_head(path: &Path) -> Result<Option<Shard>, EngineError> {
    let shown = path.display();
    let Ok(Some(mut found)) =
        wsmap_mcap::stream::read_summary(path, &[METADATA_RUN, METADATA_SUMMARY])
    else {
        return Ok(None);
    };
    let mut raw = None;
    let mut raw_id = None;
    for c in &found.channels {
        if c.topic == TOPIC_STATE && c.message_encoding != STATE_ENCODING {
            return Err(state_format_error(path, &c.message_encoding));
        }
        if c.topic == TOPIC_CONFIGURATIONS {
            raw = Some(layout_of(&c.metadata).ok_or_else(|| {
                merge_error(format!(
                    "{shown}: channel {} has no usable layout in its metadata",
                    c.topic
                ))
            })?);
            raw_id = Some(c.id);
        }
    }
    // A summary without the run record or without channels (MCAP allows both): the shard
    // is read as it was before summaries were used.
    let Some(run) = found.metadata.remove(METADATA_RUN) else {
        return Ok(None);
    };
    if found.channels.is_empty() {
        return Ok(None);
    }
    let summary = found.metadata.remove(METADATA_SUMMARY).unwrap_or_default();
    let mut head = Shard::new(path, Some(run), summary, raw, raw_id)?;
    // A raw shard laid out as the run's: its raw record chunks hold nothing else, and the
    // raw copy reads the whole file (checking its CRC and this list against the data
    // section's own message indexes), so its state is read from the other chunks alone. The
    // list must be chunks in file order, apart, inside the data section, else the data
    // section is walked, as it is for any other shard.
    if head.aligned && raw_id.is_some() {
        let chunks: Vec<(u64, u64)> = found
            .chunks
            .iter()
            .filter(|c| c.channels.is_empty() || c.channels.iter().any(|&ch| Some(ch) != raw_id))
            .map(|c| (c.offset, c.length))
            .collect();
        let inside = chunks
            .iter()
            .all(|&(o, l)| o >= 8 && o.checked_add(l).is_some_and(|e| e <= found.summary_start));
        if !found.chunks.is_empty()
            && inside
            && chunks.windows(2).all(|w| w[0].0 + w[0].1 <= w[1].0)
        {
            head.chunks = Some(chunks);
        }
    }
    Ok(Some(head))
}

fn state_format_error(path: &Path, encoding: &str) -> EngineError {
    merge_error(format!(
        "{}: its merge state is in format {encoding:?}; this wsmap reads {STATE_ENCODING:?} \
         (write the shard again with this wsmap)",
        path.display()
    ))
}

/// Checks that `shards` are distinct shards of one job, written alike.
fn check(shards: &[Shard], partial: bool) -> Result<(Vec<u64>, Vec<PathBuf>), EngineError> {
    let first = &shards[0];
    for s in &shards[1..] {
        for (key, what) in [
            // The specific causes first: either one changes the job hash too.
            (
                "wsmap_version",
                "were written by different wsmap versions (",
            ),
            ("svd_backend", "used different SVD backends ("),
            ("job_hash", "are shards of different jobs (job hashes"),
        ] {
            let get = |s: &Shard| s.run.get(key).cloned().unwrap_or_default();
            let (a, b) = (get(first), get(s));
            if a != b {
                return Err(merge_error(format!(
                    "{} and {} {what} {a} and {b})",
                    first.path.display(),
                    s.path.display()
                )));
            }
        }
        if s.n != first.n {
            return Err(merge_error(format!(
                "{} is shard {}/{}, {} is shard {}/{}: different shard counts",
                first.path.display(),
                first.k,
                first.n,
                s.path.display(),
                s.k,
                s.n
            )));
        }
        if s.raw.is_some() != first.raw.is_some() {
            return Err(merge_error(format!(
                "{} and {}: one has raw records, the other not",
                first.path.display(),
                s.path.display()
            )));
        }
    }
    let mut seen: BTreeMap<u64, &Path> = BTreeMap::new();
    for s in shards {
        if let Some(other) = seen.insert(s.k, &s.path) {
            return Err(merge_error(format!(
                "{} and {} are both shard {}/{}",
                other.display(),
                s.path.display(),
                s.k,
                s.n
            )));
        }
        let len: u64 = s.run["configurations_in_job"].parse().unwrap_or(0);
        if s.range != wsmap_sampler::shard(len, s.k, s.n) {
            return Err(merge_error(format!(
                "{}: range {}..{} is not shard {}/{} of {len} configurations",
                s.path.display(),
                s.range.start,
                s.range.end,
                s.k,
                s.n
            )));
        }
    }
    let missing: Vec<u64> = (0..first.n).filter(|k| !seen.contains_key(k)).collect();
    let incomplete: Vec<PathBuf> = shards
        .iter()
        .filter(|s| !s.complete)
        .map(|s| s.path.clone())
        .collect();
    if !partial {
        if !missing.is_empty() {
            let list: Vec<String> = missing.iter().map(|k| k.to_string()).collect();
            return Err(merge_error(format!(
                "shard{} {} of {} missing (give every shard, or --partial to merge what there is)",
                if missing.len() == 1 { "" } else { "s" },
                list.join(", "),
                first.n
            )));
        }
        if let Some(s) = shards.iter().find(|s| !s.complete) {
            // From its summary record: a head's state is not read yet.
            let evaluated = s
                .summary
                .get("configurations")
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(s.state.totals.evaluated);
            return Err(merge_error(format!(
                "{} is incomplete: shard {}/{} was interrupted after {} of its {} configurations \
                 (run it again, or --partial to merge what there is)",
                s.path.display(),
                s.k,
                s.n,
                evaluated,
                s.range.end - s.range.start
            )));
        }
    }
    Ok((missing, incomplete))
}

/// Folds a shard's voxels (sorted by key, as [`StateDecoder`] checked) into `into` (sorted),
/// keeping it sorted: one pass over both lists, `spare` the buffer the result is built in.
fn fold_voxels(
    into: &mut Vec<([i64; 3], VoxelStats)>,
    spare: &mut Vec<([i64; 3], VoxelStats)>,
    shard: Vec<([i64; 3], VoxelStats)>,
) {
    if into.is_empty() {
        *into = shard;
        return;
    }
    spare.clear();
    spare.reserve(into.len() + shard.len());
    let mut mine = into.drain(..).peekable();
    let mut theirs = shard.into_iter().peekable();
    loop {
        let next = match (mine.peek(), theirs.peek()) {
            (Some(a), Some(b)) if a.0 == b.0 => {
                let (k, mut v) = mine.next().expect("peeked");
                v.merge(&theirs.next().expect("peeked").1);
                (k, v)
            }
            (Some(a), Some(b)) if a.0 < b.0 => mine.next().expect("peeked"),
            (Some(_), Some(_)) | (None, Some(_)) => theirs.next().expect("peeked"),
            (Some(_), None) => mine.next().expect("peeked"),
            (None, None) => break,
        };
        spare.push(next);
    }
    drop(mine);
    std::mem::swap(into, spare);
}

/// The states of `shards` (in index order) as one.
/// `voxels`: the shards' voxels, already merged as they were read (see [`merge`]).
fn combine(shards: &[Shard], voxels: Vec<([i64; 3], VoxelStats)>, job: &Job) -> MapState {
    let mut out = MapState {
        voxel_resolution: shards[0].state.voxel_resolution,
        ..MapState::default()
    };
    for s in shards {
        out.totals.merge(&s.state.totals);
        if out.first_error.is_none() {
            out.first_error = s.state.first_error.clone();
        }
        out.singular.extend_from_slice(&s.state.singular);
        out.near_singular.extend_from_slice(&s.state.near_singular);
        out.ellipsoids.extend_from_slice(&s.state.ellipsoids);
    }
    out.singular.truncate(job.maps.max_singular_points);
    out.near_singular
        .truncate(job.maps.max_near_singular_points);
    out.ellipsoids.truncate(job.maps.ellipsoids);
    out.voxels = voxels;
    // Every shard evaluates the slices whole (before its maps): take a complete shard's, else
    // cell by cell the first evaluated one.
    out.slices = match shards.iter().find(|s| s.complete) {
        Some(s) => s.state.slices.clone(),
        None => {
            let mut slices = shards[0].state.slices.clone();
            for s in &shards[1..] {
                for (mine, theirs) in slices.iter_mut().zip(&s.state.slices) {
                    for c in 0..mine
                        .singularity_type
                        .len()
                        .min(theirs.singularity_type.len())
                    {
                        if mine.yoshikawa[c].is_nan() && !theirs.yoshikawa[c].is_nan() {
                            mine.yoshikawa[c] = theirs.yoshikawa[c];
                            mine.inv_condition[c] = theirs.inv_condition[c];
                            mine.singularity_type[c] = theirs.singularity_type[c];
                        }
                    }
                }
                if s.state.slices.len() > slices.len() {
                    slices.extend_from_slice(&s.state.slices[slices.len()..]);
                }
            }
            slices
        }
    };
    out
}

/// What the reader half of [`copy_raw`] hands the writer half, in the file's order.
enum Piece {
    /// A batch of rows, at most one job chunk: written as one message.
    Batch(OwnedBatch),
    /// A shard's chunk record and its message index records, copied as they are; its first
    /// message is job chunk `first`'s.
    Chunk {
        record: Vec<u8>,
        /// The CRC-32 of `record`, as the reader computed it.
        crc: Option<u32>,
        indexes: Vec<u8>,
        first: u64,
    },
}

/// How many raw chunks and batches [`copy_raw`] wrote.
#[derive(Clone, Copy, Default)]
struct RawCounts {
    chunks_copied: u64,
    batches_written: u64,
}

/// Streams the shards' raw records into `writer` in index order, one message per job chunk
/// (multiples of `chunk_size`; a gap of a missing shard cuts one too), as a run writes them.
/// A shard laid out as the run ([`RAW_LAYOUT_JOB_CHUNKS`]) has its interior job chunks in
/// MCAP chunks of their own: those are copied compressed, as they are; the rest (a shard's
/// edges: the two parts of a job chunk that two shards share) is decoded, joined and written
/// again. A reader thread reads and decodes while this one writes; a few pieces in flight keep
/// the memory flat.
fn copy_raw(
    writer: &mut MapWriter,
    shards: &[Shard],
    layout: &ConfigurationLayout,
    chunk_size: u64,
    len: u64,
    cancel: &AtomicBool,
) -> Result<RawCounts, EngineError> {
    let ch = writer.add_configuration_channel(TOPIC_CONFIGURATIONS, layout.clone())?;
    let out_id = writer.channel_id(ch)?;
    let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<Piece>(2);
    let (empty_tx, empty_rx) = std::sync::mpsc::channel::<Piece>();
    for _ in 0..3 {
        empty_tx
            .send(Piece::Batch(OwnedBatch::new(layout.measures.len())))
            .expect("receiver alive");
        empty_tx
            .send(Piece::Chunk {
                record: Vec::new(),
                crc: None,
                indexes: Vec::new(),
                first: 0,
            })
            .expect("receiver alive");
    }
    let grid = Grid { chunk_size, len };
    let mut counts = RawCounts::default();
    std::thread::scope(|scope| {
        let reader = scope
            .spawn(move || read_raw(shards, layout, grid, out_id, cancel, &empty_rx, &full_tx));
        let written = (|| -> Result<(), EngineError> {
            for mut piece in full_rx {
                match &mut piece {
                    Piece::Batch(b) => {
                        let j = b.index[0] / chunk_size;
                        let behind = j.saturating_sub(writer.message_count());
                        writer.skip_messages(ch, behind)?;
                        // The view's measure slices borrow the batch: a small Vec for each.
                        let mut cols = Vec::new();
                        writer.write_configurations(ch, &b.view(&mut cols))?;
                        b.clear();
                        counts.batches_written += 1;
                    }
                    Piece::Chunk {
                        record,
                        crc,
                        indexes,
                        first,
                    } => {
                        let behind = first.saturating_sub(writer.message_count());
                        writer.skip_messages(ch, behind)?;
                        // A copy keeps its messages' numbers: they must be the next ones.
                        if writer.message_count() != *first {
                            return Err(merge_error(format!(
                                "raw records out of order: job chunk {first} after {} messages",
                                writer.message_count()
                            )));
                        }
                        match *crc {
                            Some(crc) => writer.copy_chunk_hashed(ch, record, crc, indexes)?,
                            None => writer.copy_chunk(ch, record, indexes)?,
                        }
                        counts.chunks_copied += 1;
                    }
                }
                // The reader may have finished: then nobody needs the buffer back.
                let _ = empty_tx.send(piece);
            }
            Ok(())
        })();
        // On a write error the channels close (dropped here) and the reader stops.
        drop(empty_tx);
        let read = reader.join().expect("the raw-record reader panicked");
        written.and(read)
    })?;
    Ok(counts)
}

/// The job's chunk grid: `chunk_size` rows a chunk, `len` rows in all.
#[derive(Clone, Copy)]
struct Grid {
    chunk_size: u64,
    len: u64,
}

impl Grid {
    /// Job chunk `j` lies within `range`.
    fn inside(&self, j: u64, range: &std::ops::Range<u64>) -> bool {
        let start = j.saturating_mul(self.chunk_size);
        let end = start.saturating_add(self.chunk_size).min(self.len);
        start >= range.start && end <= range.end && start < end
    }
}

/// The reader half of [`copy_raw`]: the shards' raw records as pieces, sent on `full` in
/// buffers taken from `empty`.
fn read_raw(
    shards: &[Shard],
    layout: &ConfigurationLayout,
    grid: Grid,
    out_id: u16,
    cancel: &AtomicBool,
    empty: &std::sync::mpsc::Receiver<Piece>,
    full: &std::sync::mpsc::SyncSender<Piece>,
) -> Result<(), EngineError> {
    let chunk_size = grid.chunk_size;
    // Only when the writer has stopped (its error is the one reported).
    let gone = || merge_error("the merged file's writer stopped".to_owned());
    // Only when the state pass failed (its error is the one reported).
    let cancelled = || -> Result<(), EngineError> {
        match cancel.load(Ordering::Relaxed) {
            true => Err(stopped()),
            false => Ok(()),
        }
    };
    // A free buffer of `Piece`'s kind `chunk`.
    let mut spare: Vec<Piece> = Vec::new();
    let mut take = |chunk: bool| -> Result<Piece, EngineError> {
        loop {
            if let Some(i) = spare
                .iter()
                .position(|p| matches!(p, Piece::Chunk { .. }) == chunk)
            {
                return Ok(spare.swap_remove(i));
            }
            spare.push(empty.recv().map_err(|_| gone())?);
        }
    };
    let mut pending = match take(false)? {
        Piece::Batch(b) => b,
        Piece::Chunk { .. } => unreachable!("asked for a batch"),
    };
    let mut batch = OwnedBatch::new(layout.measures.len());
    // The log time the writer gives the next message (as `copy_raw` numbers them): a chunk is
    // copied only where its messages' own numbers are those.
    let mut next = 0u64;
    let flush = |pending: &mut OwnedBatch,
                 next: &mut u64,
                 take: &mut dyn FnMut(bool) -> Result<Piece, EngineError>|
     -> Result<(), EngineError> {
        if !pending.is_empty() {
            *next = (*next).max(pending.index[0] / chunk_size) + 1;
            let fresh = match take(false)? {
                Piece::Batch(b) => b,
                Piece::Chunk { .. } => unreachable!("asked for a batch"),
            };
            full.send(Piece::Batch(std::mem::replace(pending, fresh)))
                .map_err(|_| gone())?;
        }
        Ok(())
    };
    let mut buf = Vec::new();
    let mut reader = ChunkReader::default();
    for s in shards {
        let shown = s.path.display().to_string();
        let raw_id = s.raw_id;
        let copyable = s.aligned && raw_id == Some(out_id);
        // Copied chunks are checked only by the data section's CRC.
        let mut copied_any = false;
        // The chunks the state pass reads of this shard, as the data section lists them.
        let mut not_raw: Vec<(u64, u64)> = Vec::new();
        // Rows of a decoded raw message, cut where job chunks end (or at gaps).
        let mut cut = |data: &[u8],
                       pending: &mut OwnedBatch,
                       next: &mut u64,
                       take: &mut dyn FnMut(bool) -> Result<Piece, EngineError>|
         -> Result<(), EngineError> {
            batch
                .decode_into(data, layout)
                .map_err(|e| merge_error(format!("{shown}: a raw record batch: {e}")))?;
            let mut row = 0;
            while row < batch.len() {
                if let Some(&last) = pending.index.last() {
                    if batch.index[row] != last + 1 {
                        flush(pending, next, take)?;
                    }
                }
                let start = batch.index[row];
                let room = (chunk_size - start % chunk_size) as usize;
                let mut end = row + 1;
                while end < batch.len()
                    && end - row < room
                    && batch.index[end] == batch.index[end - 1] + 1
                {
                    end += 1;
                }
                pending.extend_rows(&batch, row..end, layout);
                if (pending.index.last().expect("rows") + 1).is_multiple_of(chunk_size) {
                    flush(pending, next, take)?;
                }
                row = end;
            }
            Ok(())
        };
        reader
            .read(&s.path, |item| -> Result<(), EngineError> {
                cancelled()?;
                match item {
                    Item::Record(Record::Message { channel_id, data })
                        if Some(channel_id) == raw_id =>
                    {
                        cut(data, &mut pending, &mut next, &mut take)
                    }
                    Item::Record(_) => Ok(()),
                    Item::Chunk(c) => {
                        if c.messages.is_empty()
                            || c.messages.iter().any(|&(id, _)| Some(id) != raw_id)
                        {
                            not_raw.push((c.offset, c.record.len() as u64));
                        }
                        let first = c.messages.first().map(|m| m.1);
                        let whole = copyable
                            && c.first_offset == Some(0)
                            && c.messages.iter().enumerate().all(|(i, &(id, j))| {
                                Some(id) == raw_id
                                    && Some(j) == first.map(|f| f + i as u64)
                                    && grid.inside(j, &s.range)
                            });
                        if whole {
                            let first = first.expect("messages");
                            flush(&mut pending, &mut next, &mut take)?;
                            if next <= first {
                                let Piece::Chunk {
                                    mut record,
                                    mut indexes,
                                    ..
                                } = take(true)?
                                else {
                                    unreachable!("asked for a chunk")
                                };
                                // Handed on, not copied: the reader reads on into the spare.
                                std::mem::swap(&mut record, c.record);
                                indexes.clear();
                                indexes.extend_from_slice(c.indexes);
                                next = first + c.messages.len() as u64;
                                copied_any = true;
                                let crc = c.crc;
                                return full
                                    .send(Piece::Chunk {
                                        record,
                                        crc,
                                        indexes,
                                        first,
                                    })
                                    .map_err(|_| gone());
                            }
                        }
                        if !c.messages.iter().any(|&(id, _)| Some(id) == raw_id) {
                            // No raw records (maps, state): not decompressed.
                            return Ok(());
                        }
                        c.records(&s.path, &mut buf, |r| match r {
                            Record::Message { channel_id, data } if Some(channel_id) == raw_id => {
                                cut(data, &mut pending, &mut next, &mut take)
                            }
                            _ => Ok(()),
                        })
                    }
                }
            })
            .map_err(as_input)?;
        if s.chunks.as_ref().is_some_and(|c| *c != not_raw) {
            return Err(merge_error(format!(
                "{shown}: its summary's chunk index disagrees with its data section (a damaged \
                 or edited file)"
            )));
        }
        if copied_any && reader.data_crc() == Some(0) {
            return Err(merge_error(format!(
                "{shown}: its data section has no CRC, so its raw record chunks cannot be \
                 checked as they are copied (write the shard again with wsmap)"
            )));
        }
    }
    flush(&mut pending, &mut next, &mut take)
}

/// Merges the shard files `inputs` of one job into `output`. Without `partial`, refuses
/// missing or interrupted shards; with it, merges what there is and marks the result
/// incomplete.
pub fn merge(inputs: &[PathBuf], output: &Path, partial: bool) -> Result<MergeReport, EngineError> {
    let started = Instant::now();
    if inputs.is_empty() {
        return Err(merge_error("no input files".to_owned()));
    }
    // The shards as their summaries describe them (one read whole here where that fails):
    // enough to check them and to copy their raw records while their states are read.
    // Each shard's voxels are folded in as it is read (the sums are exact, so in any order):
    // memory holds one shard's cells and the merged map, not every shard's.
    let mut voxels: Vec<([i64; 3], VoxelStats)> = Vec::new();
    let mut spare = Vec::new();
    let mut shards: Vec<Shard> = Vec::with_capacity(inputs.len());
    // The inputs whose state is still to be read, by their place in `shards`.
    let mut to_read: Vec<(usize, PathBuf)> = Vec::new();
    let mut bufs = ReadBuffers::default();
    for p in inputs {
        match read_head(p)? {
            Some(head) => {
                to_read.push((shards.len(), p.clone()));
                shards.push(head);
            }
            None => {
                let mut s = read_shard(p, &mut bufs)?;
                fold_voxels(&mut voxels, &mut spare, std::mem::take(&mut s.state.voxels));
                shards.push(s);
            }
        }
    }
    drop(bufs);
    // Input order, as if read one after another (the checks' messages name files in it).
    let (missing, incomplete) = check(&shards, partial)?;
    // Then by shard, and the inputs to read by their places in that order.
    let mut order: Vec<usize> = (0..shards.len()).collect();
    order.sort_by_key(|&i| shards[i].k);
    let mut place = vec![0; shards.len()];
    for (at, &i) in order.iter().enumerate() {
        place[i] = at;
    }
    let mut sorted: Vec<Option<Shard>> = shards.into_iter().map(Some).collect();
    let mut shards: Vec<Shard> = order
        .iter()
        .map(|&i| sorted[i].take().expect("each once"))
        .collect();
    for (i, _) in &mut to_read {
        *i = place[*i];
    }
    let first = &shards[0];
    let job_text = first.run.get("job").cloned().unwrap_or_default();
    let job = Job::from_str(&job_text, &first.path)?;
    let complete = missing.is_empty() && incomplete.is_empty();

    let compression: Compression = job.output.compression.parse().map_err(|m| {
        merge_error(format!(
            "{}: the job's output.compression: {m}",
            first.path.display()
        ))
    })?;
    let get = |k: &str| first.run.get(k).cloned().unwrap_or_default();
    let mut run = RunInfo::now(job_text, get("svd_backend"));
    run.wsmap_version = get("wsmap_version");
    const OWN: [&str; 9] = [
        "format",
        "job",
        "wsmap_version",
        "svd_backend",
        "host",
        "start_time",
        "start_time_unix_ns",
        "log_time",
        wsmap_mcap::KEY_COMPLETE,
    ];
    for (k, v) in &first.run {
        if !OWN.contains(&k.as_str()) && !["shard", "range", KEY_RAW_LAYOUT].contains(&k.as_str()) {
            run.extra.insert(k.clone(), v.clone());
        }
    }
    let len: u64 = first.run["configurations_in_job"].parse().unwrap_or(0);
    run.extra.insert("range".into(), format!("0..{len}"));
    run.extra.insert(
        "merged_shards".into(),
        shards
            .iter()
            .map(|s| format!("{}/{}", s.k, s.n))
            .collect::<Vec<_>>()
            .join(","),
    );
    let mut writer = MapWriter::create(
        output,
        WriterOptions {
            compression,
            run,
            copy_chunks: true,
            ..WriterOptions::default()
        },
    )?;
    // The states are read while this thread copies the raw records (the copy is bound by
    // writing, the state pass by decompression): on one core fewer when there is a copy.
    let cancel = AtomicBool::new(false);
    let cores = crate::run::available_cores();
    let threads = if first.raw.is_some() {
        cores.saturating_sub(1)
    } else {
        cores
    };
    let (states, raw_counts) = std::thread::scope(|scope| {
        let states = scope.spawn(|| {
            let mut read: Vec<Option<Shard>> = (0..to_read.len()).map(|_| None).collect();
            let read_one = |j: usize, bufs: &mut ReadBuffers| {
                let (at, path) = &to_read[j];
                let head = &shards[*at];
                match &head.chunks {
                    Some(chunks) => read_shard_at(head, chunks, bufs),
                    // Its layout is known from the head: no second read of its summary.
                    None => read_shard_with(path, !head.aligned, bufs),
                }
            };
            read_shards(to_read.len(), threads, &cancel, read_one, |j, mut s| {
                fold_voxels(&mut voxels, &mut spare, std::mem::take(&mut s.state.voxels));
                read[j] = Some(s);
            })
            .map(|()| read)
        });
        let raw = match &shards[0].raw {
            Some(layout) => copy_raw(
                &mut writer,
                &shards,
                layout,
                job.chunk_size.max(1) as u64,
                len,
                &cancel,
            ),
            None => Ok(RawCounts::default()),
        };
        if raw.is_err() {
            cancel.store(true, Ordering::Relaxed);
        }
        (states.join().expect("the state reader panicked"), raw)
    });
    // A state error first (the raw copy stops for it); else a raw error, for which the state
    // pass may have stopped.
    let states = match states {
        Err(e) if is_stopped(&e) => None,
        Err(e) => return Err(e),
        Ok(states) => Some(states),
    };
    let raw_counts = raw_counts?;
    let states = states.ok_or_else(stopped)?;
    for ((at, path), read) in to_read.iter().zip(states) {
        let read = read.ok_or_else(stopped)?;
        if !read.same_head(&shards[*at]) {
            return Err(merge_error(format!(
                "{}: its summary section and its data section disagree (run metadata, \
                 summary or raw record channel): a damaged or edited file",
                path.display()
            )));
        }
        shards[*at].state = read.state;
    }
    let state = combine(&shards, voxels, &job);
    let first = &shards[0];
    let ellipsoid_scale = write_map_messages(&mut writer, "", &job, &state)?;

    // Seconds and rate over the shards' evaluation (the sum of their processes' times).
    let seconds: f64 = shards
        .iter()
        .filter_map(|s| s.summary.get("seconds")?.parse::<f64>().ok())
        .sum();
    let threads = first
        .summary
        .get("threads")
        .and_then(|t| t.parse().ok())
        .unwrap_or(0);
    let mut summary = state.summarize(complete, seconds, threads);
    if let Some(s) = ellipsoid_scale {
        summary.insert("ellipsoid_scale".into(), format!("{s:?}"));
    }
    summary.insert("shards".into(), first.n.to_string());
    summary.insert(
        "merge_seconds".into(),
        format!("{:.3}", started.elapsed().as_secs_f64()),
    );
    // Each input's run and summary, under names unique to its shard.
    for s in &shards {
        writer.add_metadata(&format!("wsmap_shard_{}_of_{}", s.k, s.n), s.run.clone());
        writer.add_metadata(
            &format!("wsmap_shard_{}_of_{}_summary", s.k, s.n),
            s.summary.clone(),
        );
    }
    writer.set_summary(summary.clone());
    let path = writer.finish(complete)?;
    Ok(MergeReport {
        path,
        complete,
        shards: first.n,
        missing,
        incomplete,
        configurations: state.totals.evaluated,
        summary,
        raw_chunks_copied: raw_counts.chunks_copied,
        raw_batches_written: raw_counts.batches_written,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sorted lists folded in one pass give what adding voxel by voxel gives.
    #[test]
    fn fold_voxels_merges_sorted_lists() {
        let mut a = VoxelStats {
            count: 2,
            ..VoxelStats::default()
        };
        a.sum_yoshikawa.add(0.5);
        let mut b = a.clone();
        b.count = 3;
        b.sum_yoshikawa.add(0.25);
        let mut both = a.clone();
        both.merge(&b);
        let (mut into, mut spare) = (Vec::new(), Vec::new());
        fold_voxels(
            &mut into,
            &mut spare,
            vec![([0, 0, 1], a.clone()), ([0, 0, 3], a.clone())],
        );
        fold_voxels(
            &mut into,
            &mut spare,
            vec![
                ([0, 0, 0], b.clone()),
                ([0, 0, 3], b.clone()),
                ([0, 0, 4], b.clone()),
            ],
        );
        fold_voxels(&mut into, &mut spare, Vec::new());
        assert_eq!(
            into,
            vec![
                ([0, 0, 0], b.clone()),
                ([0, 0, 1], a),
                ([0, 0, 3], both),
                ([0, 0, 4], b)
            ]
        );
    }
}
