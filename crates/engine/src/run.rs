//! A whole job: mechanism + sampler → pipeline → maps → MCAP.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use wsmap_analysis::{Analyzer, Measure, PenaltyForm, Settings, TaskSelection, Weighting};
use wsmap_mcap::{
    Compression, ConfigurationBatch, ConfigurationLayout, Ellipsoid, GridData, MapWriter,
    PointCloudData, RunInfo, ScalarField, WriterOptions,
};
use wsmap_mechanism::{load_mechanism, Loaded, Mechanism, MechanismError};
use wsmap_sampler::{Axis, Grid, GridAxis, Limit, Sampler};
use wsmap_simd::Arch;
use wsmap_svd::{BatchJacobi, SvdBackend};

use crate::chunk::{flag, ChunkBuf, Evaluator, MEASURES};
use crate::job::{Job, SliceSpec};
use crate::maps::{Aggregate, EllipsoidSample, Totals, VoxelStats};
use crate::pipeline::{self, Plan};
use crate::state::{MapState, SliceMap, STATE_ENCODING, STATE_SCHEMA, TOPIC_STATE};
use crate::EngineError;

/// Command-line overrides of a job.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output path (overrides `output.path`).
    pub output: Option<PathBuf>,
    /// Write per-configuration records (or the job's `output.raw`).
    pub raw: bool,
    /// SVD backend (overrides `svd`).
    pub svd: Option<String>,
    /// Threads (overrides `threads`; 0 = all cores).
    pub threads: Option<usize>,
    /// Evaluate shard k of n only.
    pub shard: Option<(u64, u64)>,
    /// Lift the sampler's size limit.
    pub yes_large: bool,
    /// Mechanism file text to use instead of reading `job.mechanism` (the built-in example).
    pub mechanism_text: Option<&'static str>,
    /// Instruction set of the lane passes (kinematics, the batched SVD, measures); default:
    /// the CPU's widest. Every one gives the same bits; forcing one is for measurements.
    pub arch: Option<Arch>,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunReport {
    pub path: PathBuf,
    pub complete: bool,
    pub evaluated: u64,
    pub seconds: f64,
    /// Global indices, as written to the MCAP summary metadata.
    pub summary: BTreeMap<String, String>,
}

impl RunReport {
    pub fn rate(&self) -> f64 {
        self.evaluated as f64 / self.seconds.max(1e-9)
    }
}

/// Everything a job resolves to before running.
pub struct Prepared {
    pub loaded: Loaded,
    pub analyzer: Analyzer,
    pub sampler: Sampler,
    pub svd: &'static dyn SvdBackend,
    pub batch: Option<BatchJacobi>,
    /// Instruction set of the lane passes.
    pub arch: Arch,
    pub svd_name: String,
    pub threads: usize,
    pub range: std::ops::Range<u64>,
}

impl Prepared {
    /// The job's model, analysis and SVD backends, as the workers take them.
    pub fn evaluator(&self) -> Evaluator<'_> {
        Evaluator::new(&*self.loaded.model, &self.analyzer, self.svd)
            .with_kernel(self.batch.as_ref())
            .with_arch(self.arch)
    }
}

fn parse_weight(job_file: &Path, w: Option<&str>) -> Result<Weighting, EngineError> {
    let name = w.unwrap_or("none");
    Weighting::parse(name).ok_or_else(|| EngineError::Job {
        file: job_file.to_path_buf(),
        message: format!(
            "field `task.weight`: must be none, velocity, effort or both (got {name:?})"
        ),
    })
}

/// Resolve a job: load its mechanism, build the analyzer and sampler.
pub fn prepare(job: &Job, job_file: &Path, opts: &RunOptions) -> Result<Prepared, EngineError> {
    let loaded = load_job_mechanism(job, job_file, opts)?;
    prepare_loaded(job, job_file, opts, loaded)
}

fn load_job_mechanism(
    job: &Job,
    job_file: &Path,
    opts: &RunOptions,
) -> Result<Loaded, EngineError> {
    Ok(match opts.mechanism_text {
        Some(text) => wsmap_mechanism::load_mechanism_str(text, &job.mechanism)?,
        // The mechanism file itself unreadable: the job's field is what to fix.
        None => load_mechanism(&job.mechanism).map_err(|e| match e {
            MechanismError::Io { file, source } if file == job.mechanism => EngineError::Job {
                file: job_file.to_path_buf(),
                message: format!(
                    "field `mechanism`: cannot read {}: {source}",
                    file.display()
                ),
            },
            e => e.into(),
        })?,
    })
}

/// [`prepare`] with the mechanism already loaded (a design of a sweep).
pub fn prepare_loaded(
    job: &Job,
    job_file: &Path,
    opts: &RunOptions,
    loaded: Loaded,
) -> Result<Prepared, EngineError> {
    let model: &dyn Mechanism = &*loaded.model;
    let analysis_err = |source| EngineError::Analysis {
        file: job_file.to_path_buf(),
        source,
    };
    let rows = job.task.rows.as_deref().unwrap_or(loaded.default_task());
    let mut task = TaskSelection::parse(rows).map_err(analysis_err)?;
    if let Some(l) = job.task.length {
        task = task.with_characteristic_length(l).map_err(analysis_err)?;
    }
    let mut settings = Settings::new(task);
    settings.weighting = parse_weight(job_file, job.task.weight.as_deref())?;
    if let Some(name) = job.task.penalty.as_deref() {
        settings.penalty = PenaltyForm::parse(name).ok_or_else(|| EngineError::Job {
            file: job_file.to_path_buf(),
            message: format!("field `task.penalty`: must be normalized or tsai (got {name:?})"),
        })?;
    }
    settings.tolerances = job.tolerances.resolve();
    // Maps need scalar measures only: skip the principal axes in the hot loop.
    settings.axes = false;
    settings.force_ellipsoid = false;
    let analyzer = Analyzer::new(model, settings).map_err(analysis_err)?;

    let svd_name = opts.svd.clone().unwrap_or_else(|| job.svd.clone());
    let backend = wsmap_svd::resolve(&svd_name).map_err(|e| EngineError::Job {
        file: job_file.to_path_buf(),
        message: format!("field `svd`: {e}"),
    })?;
    let (svd, batch) = (backend.per_matrix(), backend.batch());
    let arch = opts.arch.unwrap_or_else(Arch::detect);
    let batch = match opts.arch {
        Some(a) => batch.map(|_| BatchJacobi::with_arch(a)),
        None => batch,
    };

    let defaults = default_axes(model);
    let limit = if opts.yes_large {
        Limit {
            confirmed: true,
            ..Limit::default()
        }
    } else {
        Limit::default()
    };
    let sampler = job
        .sampler
        .build(&defaults, limit)
        .map_err(|source| EngineError::Sampler {
            file: job_file.to_path_buf(),
            source,
        })?;
    if sampler.dim() != model.config_columns().len() {
        return Err(EngineError::Job {
            file: job_file.to_path_buf(),
            message: format!(
                "[sampler] gives {} values per configuration; the mechanism has {} columns",
                sampler.dim(),
                model.config_columns().len()
            ),
        });
    }
    let threads = resolve_threads(job_file, opts.threads, job.threads)?;
    let len = sampler.len();
    let range = match opts.shard {
        Some((k, n)) => {
            if n == 0 || k >= n {
                return Err(EngineError::Job {
                    file: job_file.to_path_buf(),
                    message: format!("shard {k} of {n}: need 0 ≤ k < n"),
                });
            }
            wsmap_sampler::shard(len, k, n)
        }
        None => 0..len,
    };
    job.check_voxels(job_file, &loaded.model, &sampler, range.end - range.start)?;
    Ok(Prepared {
        loaded,
        analyzer,
        sampler,
        svd,
        batch,
        arch,
        svd_name,
        threads,
        range,
    })
}

/// More workers than this many per available core only cost memory (every worker holds
/// chunk buffers) and start-up time: a job asking for more is refused rather than left to fail
/// in the thread pool or the allocator.
pub const MAX_THREADS_PER_CORE: usize = 4;

/// The cores this process may run on (its CPU affinity, e.g. a Slurm or container allotment).
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The worker count a run uses: the command line's `--threads`, else the job's `threads`;
/// 0 means every available core; at most [`MAX_THREADS_PER_CORE`] × the available cores.
pub fn resolve_threads(
    job_file: &Path,
    flag: Option<usize>,
    field: usize,
) -> Result<usize, EngineError> {
    let cores = available_cores();
    let max = MAX_THREADS_PER_CORE * cores;
    let asked = flag.unwrap_or(field);
    if asked > max {
        let source = if flag.is_some() {
            format!("--threads {asked}")
        } else {
            format!("{}: field `threads` = {asked}", job_file.display())
        };
        return Err(EngineError::Threads(format!(
            "{source}: at most {max} worker threads ({MAX_THREADS_PER_CORE} per core; {} available to this process); 0 uses every core",
            counted_cores(cores)
        )));
    }
    Ok(if asked == 0 { cores } else { asked })
}

fn counted_cores(n: usize) -> String {
    if n == 1 {
        "1 core".into()
    } else {
        format!("{n} cores")
    }
}

/// The mechanism's columns as sampler defaults (its limits; ±∞ where it has none).
pub fn default_axes(model: &dyn Mechanism) -> Vec<Axis> {
    model
        .config_columns()
        .iter()
        .map(|c| {
            Axis::new(
                c.name.clone(),
                c.lower.unwrap_or(f64::NEG_INFINITY),
                c.upper.unwrap_or(f64::INFINITY),
            )
        })
        .collect()
}

/// Run a job to `path`, calling `on_progress(done, total)` after each chunk.
pub fn run_job(
    job: &Job,
    job_file: &Path,
    job_text: &str,
    opts: &RunOptions,
    stop: &AtomicBool,
    on_progress: &mut dyn FnMut(u64, u64),
) -> Result<RunReport, EngineError> {
    let started = Instant::now();
    let prep = prepare(job, job_file, opts)?;
    let path = opts
        .output
        .clone()
        .unwrap_or_else(|| default_output(job, job_file));
    let compression: Compression =
        job.output
            .compression
            .parse()
            .map_err(|message| EngineError::Job {
                file: job_file.to_path_buf(),
                message: format!("field `output.compression`: {message}"),
            })?;
    let mut run_info = RunInfo::now(job_text, prep.svd_name.clone());
    run_info
        .extra
        .insert("mechanism".into(), prep.loaded.name.clone());
    run_info
        .extra
        .insert("sampler".into(), prep.sampler.describe());
    run_info
        .extra
        .insert("threads".into(), prep.threads.to_string());
    // The penalty's form changes what `penalty`/`penalized` mean: record it beside the job.
    run_info.extra.insert(
        "penalty".into(),
        prep.analyzer.settings().penalty.name().into(),
    );
    run_info.extra.insert(
        "range".into(),
        format!("{}..{}", prep.range.start, prep.range.end),
    );
    run_info.extra.insert(
        "configurations_in_job".into(),
        prep.sampler.len().to_string(),
    );
    let raw = opts.raw || job.output.raw;
    run_info.extra.insert(
        "job_hash".into(),
        job_hash(job, job_file, job_text, opts, &prep, raw)?,
    );
    if let Some((k, n)) = opts.shard {
        run_info.extra.insert("shard".into(), format!("{k}/{n}"));
        if raw {
            // What lets a merge copy the raw records' chunks verbatim (see `write_maps`).
            run_info
                .extra
                .insert(KEY_RAW_LAYOUT.into(), RAW_LAYOUT_JOB_CHUNKS.into());
        }
    }
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.exists())
    {
        std::fs::create_dir_all(dir).map_err(|e| EngineError::Job {
            file: job_file.to_path_buf(),
            message: format!("cannot create the output directory {}: {e}", dir.display()),
        })?;
    }
    let mut writer = MapWriter::create(
        &path,
        WriterOptions {
            compression,
            run: run_info,
            ..WriterOptions::default()
        },
    )?;

    let maps = write_maps(
        &mut writer,
        "",
        MapJob {
            job,
            job_file,
            prep: &prep,
            raw,
            shard_state: opts.shard.is_some(),
        },
        stop,
        on_progress,
    )?;
    let progress = maps.progress;
    // The maps' rate, as before slices moved ahead of them.
    let eval_seconds = (maps.evaluated_at - started).as_secs_f64() - maps.slice_seconds;

    let mut summary = maps
        .state
        .summarize(progress.complete, eval_seconds, prep.threads);
    if let Some(s) = maps.ellipsoid_scale {
        summary.insert("ellipsoid_scale".into(), format!("{s:?}"));
    }
    writer.set_summary(summary.clone());
    let path = writer.finish(progress.complete)?;
    Ok(RunReport {
        path,
        complete: progress.complete,
        evaluated: maps.state.totals.evaluated,
        seconds: started.elapsed().as_secs_f64(),
        summary,
    })
}

/// Key of a shard's `wsmap` metadata saying how its raw records are cut and numbered.
pub const KEY_RAW_LAYOUT: &str = "raw_layout";
/// A shard's raw records are the run's: one message per chunk of the job's chunk grid (cut
/// at the shard's edges), the message of job chunk `j` with log time and sequence `j`, and
/// every message that is a whole job chunk in an MCAP chunk of only such messages.
pub const RAW_LAYOUT_JOB_CHUNKS: &str = "job-chunks";

/// The job whose maps [`write_maps`] evaluates and writes.
#[derive(Clone, Copy)]
pub struct MapJob<'a> {
    pub job: &'a Job,
    /// The job file (named in errors).
    pub job_file: &'a Path,
    pub prep: &'a Prepared,
    /// Also write every configuration's record.
    pub raw: bool,
    /// Also write what `wsmap merge` needs (see [`crate::state`]): a shard of a job.
    pub shard_state: bool,
}

/// What [`write_maps`] evaluated.
pub struct MapsOutcome {
    /// What the map messages were made of.
    pub state: MapState,
    /// The factor on the drawn ellipsoids' semi-axes, if any were drawn.
    pub ellipsoid_scale: Option<f64>,
    pub progress: pipeline::Progress,
    /// Time spent on the slices (evaluated before the maps).
    pub slice_seconds: f64,
    /// When the maps' evaluation ended (before writing them).
    pub evaluated_at: Instant,
}

/// `topic` under `prefix`: `/wsmap/map/voxels` → `PREFIX/map/voxels` (unchanged for "").
pub fn topic(prefix: &str, topic: &str) -> String {
    if prefix.is_empty() {
        topic.to_owned()
    } else {
        format!("{prefix}{}", topic.strip_prefix("/wsmap").unwrap_or(topic))
    }
}

/// Evaluates `prep.range` and writes a job's maps to `writer`: raw records (with `raw`) as
/// they come, then the voxels, singularities, ellipsoids and slices, on the standard topics
/// moved under `prefix` (see [`topic`]; "" for a map file). `on_progress(done, total)` after
/// each chunk.
pub fn write_maps(
    writer: &mut MapWriter,
    prefix: &str,
    maps: MapJob<'_>,
    stop: &AtomicBool,
    on_progress: &mut dyn FnMut(u64, u64),
) -> Result<MapsOutcome, EngineError> {
    let MapJob {
        job,
        job_file,
        prep,
        raw,
        shard_state,
    } = maps;
    let m = prep.analyzer.task_dim();
    let dim_q = prep.sampler.dim();
    let raw_channel = if raw {
        Some(writer.add_configuration_channel(
            &topic(prefix, wsmap_mcap::TOPIC_CONFIGURATIONS),
            ConfigurationLayout::new(dim_q as u32, m as u32, &MEASURES),
        )?)
    } else {
        None
    };
    let chunk = job.chunk_size.max(1) as u64;
    // A shard's raw records as the run writes them (RAW_LAYOUT_JOB_CHUNKS): numbered from
    // its first job chunk, and the schema and channel records in an MCAP chunk of their own.
    let shard_raw = raw_channel.filter(|_| shard_state);
    if let Some(ch) = shard_raw {
        writer.skip_messages(ch, prep.range.start / chunk)?;
        writer.end_chunk()?;
    }
    let job_len = prep.sampler.len();
    let resolution = (job.maps.voxel_resolution > 0.0).then_some(job.maps.voxel_resolution);
    let total = prep.range.end - prep.range.start;
    // A shard's stride is the whole job's: the shards draw the ellipsoids of one run.
    let over = if shard_state {
        prep.sampler.len()
    } else {
        total
    };
    let stride = if job.maps.ellipsoids == 0 {
        u64::MAX
    } else {
        (over / job.maps.ellipsoids as u64).max(1)
    };
    let mut agg = Aggregate::new(
        resolution,
        job.maps.max_singular_points,
        stride,
        job.maps.ellipsoids,
    );
    agg.near_threshold = job.maps.near_singular;
    agg.max_near = job.maps.max_near_singular_points;
    // Slices first (small grids, held until written in their place after the maps), so an
    // interrupted run still has the ones it evaluated.
    let slices_started = Instant::now();
    let mut slices = Vec::with_capacity(job.maps.slices.len());
    for (i, s) in job.maps.slices.iter().enumerate() {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
        slices.push(eval_slice(job_file, prep, s, i, stop)?);
    }
    let slice_seconds = slices_started.elapsed().as_secs_f64();
    let plan = Plan::on_grid(prep.range.clone(), job.chunk_size, prep.threads);

    // Reused conversion buffers for the raw batches.
    let (mut index, mut flags, mut case, mut kind) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut done = 0u64;
    let progress = pipeline::run(
        prep.evaluator(),
        &prep.sampler,
        &plan,
        stop,
        |c: &ChunkBuf| -> Result<(), EngineError> {
            agg.add_chunk(c);
            if let Some(ch) = raw_channel {
                index.clear();
                index.extend((0..c.count as u64).map(|i| c.start + i));
                flags.clear();
                flags.extend(c.flags[..c.count].iter().map(|&f| f as u32));
                case.clear();
                case.extend(c.case[..c.count].iter().map(|&x| x as u32));
                kind.clear();
                kind.extend(c.singularity[..c.count].iter().map(|&x| x as u32));
                let cols: Vec<&[f64]> = Measure::ALL.map(|m| c.measure_column(m)).into();
                // A shard's edge batch (part of a job chunk) in an MCAP chunk of its own.
                let part = shard_raw.is_some()
                    && (!c.start.is_multiple_of(chunk)
                        || (c.count as u64) < chunk && c.start + (c.count as u64) < job_len);
                if part {
                    writer.end_chunk()?;
                }
                writer.write_configurations(
                    ch,
                    &ConfigurationBatch {
                        index: &index,
                        q: &c.q[..c.count * dim_q],
                        sigma: &c.sigma[..c.count * m],
                        measures: &cols,
                        flags: &flags,
                        case: &case,
                        singularity_type: &kind,
                    },
                )?;
                if part {
                    writer.end_chunk()?;
                }
            }
            done += c.count as u64;
            on_progress(done, total);
            Ok(())
        },
    )?;
    let evaluated_at = Instant::now();
    if shard_raw.is_some() {
        // The map channels' records not in the last raw records' chunk.
        writer.end_chunk()?;
    }

    let ellipsoids = if agg.ellipsoids.is_empty() {
        Vec::new()
    } else {
        ellipsoids(&*prep.loaded.model, prep, &agg)?
    };
    let model: &dyn Mechanism = &*prep.loaded.model;
    // Moved, not copied: the aggregate's table is dropped once its cells are sorted out.
    let voxel_resolution = agg.voxels.as_ref().map(|v| v.resolution);
    let voxels = agg.voxels.take().map(|v| v.sorted()).unwrap_or_default();
    let state = MapState {
        first_error: agg
            .first_error
            .as_ref()
            .map(|(i, e)| (*i, e.describe(model))),
        totals: agg.totals,
        voxel_resolution,
        voxels,
        singular: agg.singular,
        near_singular: agg.near,
        ellipsoids,
        slices,
    };
    let ellipsoid_scale = write_map_messages(writer, prefix, job, &state)?;
    if shard_state {
        let ch =
            writer.add_binary_channel(&topic(prefix, TOPIC_STATE), STATE_SCHEMA, STATE_ENCODING)?;
        for record in state.encode() {
            writer.write_binary(ch, &record)?;
        }
    }

    Ok(MapsOutcome {
        state,
        ellipsoid_scale,
        progress,
        slice_seconds,
        evaluated_at,
    })
}

/// Writes a job's map messages from `state`: the voxels, singularities, ellipsoids and slices
/// (the same bytes from a run and from a merge of its shards).
///
/// Positions and configuration indices of listed points, as the point clouds store them.
fn point_columns(points: &[crate::maps::SingularPoint]) -> (Vec<[f32; 3]>, Vec<u32>) {
    let pos = points
        .iter()
        .map(|p| p.position.map(|x| x as f32))
        .collect();
    let idx = points
        .iter()
        .map(|p| p.index.min(u32::MAX as u64) as u32)
        .collect();
    (pos, idx)
}

/// Returns the factor applied to the ellipsoids (see [`ellipsoid_scale`]), if any were drawn.
pub fn write_map_messages(
    writer: &mut MapWriter,
    prefix: &str,
    job: &Job,
    state: &MapState,
) -> Result<Option<f64>, EngineError> {
    if let Some(res) = state.voxel_resolution {
        write_voxels(writer, prefix, res, &state.voxels)?;
    }
    if job.maps.singularities {
        let ch = writer.add_point_cloud_channel(&topic(prefix, wsmap_mcap::TOPIC_SINGULARITIES))?;
        let (pos, idx) = point_columns(&state.singular);
        let types: Vec<u8> = state.singular.iter().map(|p| p.kind).collect();
        writer.write_singularities(ch, &pos, &types, &[ScalarField::u32("index", &idx)])?;
    }
    if job.maps.singularities && job.maps.near_singular > 0.0 {
        let ch =
            writer.add_point_cloud_channel(&topic(prefix, wsmap_mcap::TOPIC_NEAR_SINGULARITIES))?;
        let (pos, idx) = point_columns(&state.near_singular);
        writer.write_point_cloud(
            ch,
            &PointCloudData {
                positions: &pos,
                fields: &[ScalarField::u32("index", &idx)],
            },
        )?;
    }
    let mut scale = None;
    if !state.ellipsoids.is_empty() {
        let s = ellipsoid_scale(job, state);
        let ells: Vec<Ellipsoid> = state
            .ellipsoids
            .iter()
            .filter_map(|(_, e)| *e)
            .map(|e| Ellipsoid {
                semi_axes: e.semi_axes.map(|a| a * s),
                ..e
            })
            .collect();
        let ch = writer.add_scene_channel(&topic(prefix, wsmap_mcap::TOPIC_ELLIPSOIDS))?;
        writer.write_ellipsoids(ch, "velocity_ellipsoids", &ells)?;
        scale = Some(s);
    }
    for (i, slice) in state.slices.iter().enumerate() {
        write_slice(writer, prefix, slice, i)?;
    }
    Ok(scale)
}

/// The factor on the drawn ellipsoids' semi-axes: the job's `maps.ellipsoid_scale`, else the
/// one that makes the largest semi-axis [`crate::job::AUTO_ELLIPSOID_FRACTION`] of the
/// workspace's diagonal (the voxel map's bounding box, else the ellipsoid centres'); 1 when
/// there is nothing to measure.
pub fn ellipsoid_scale(job: &Job, state: &MapState) -> f64 {
    if let Some(s) = job.maps.ellipsoid_scale {
        return s;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut extend = |p: [f64; 3]| {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    };
    match state.voxel_resolution {
        Some(res) if !state.voxels.is_empty() => {
            for (k, _) in &state.voxels {
                extend(k.map(|i| i as f64 * res));
                extend(k.map(|i| (i + 1) as f64 * res));
            }
        }
        _ => {
            for (s, e) in &state.ellipsoids {
                if e.is_some() {
                    extend(s.position);
                }
            }
        }
    }
    let diagonal = (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt();
    let largest = state
        .ellipsoids
        .iter()
        .filter_map(|(_, e)| e.as_ref())
        .flat_map(|e| e.semi_axes.map(f64::abs))
        .filter(|a| a.is_finite())
        .fold(0.0, f64::max);
    let s = crate::job::AUTO_ELLIPSOID_FRACTION * diagonal / largest;
    if s.is_finite() && s > 0.0 {
        s
    } else {
        1.0
    }
}

/// A job's identity, as `wsmap merge` checks it: FNV-1a (64 bits) over the job text, the
/// mechanism file's text, the SVD backend, the sampler's size and whether raw records are
/// written — everything that decides the numbers of a map but the shard. (Files the mechanism
/// file names, such as a URDF, are not read into it.)
fn job_hash(
    job: &Job,
    job_file: &Path,
    job_text: &str,
    opts: &RunOptions,
    prep: &Prepared,
    raw: bool,
) -> Result<String, EngineError> {
    let mechanism = match opts.mechanism_text {
        Some(text) => text.to_owned(),
        None => std::fs::read_to_string(&job.mechanism).map_err(|e| EngineError::Job {
            file: job_file.to_path_buf(),
            message: format!(
                "field `mechanism`: cannot read {}: {e}",
                job.mechanism.display()
            ),
        })?,
    };
    let len = prep.sampler.len().to_string();
    Ok(fingerprint(&[
        job_text,
        &mechanism,
        &prep.svd_name,
        &len,
        if raw { "raw" } else { "" },
    ]))
}

/// FNV-1a (64 bits, as 16 hex digits) over `parts`, each prefixed with its length so that
/// parts cannot run into each other: the identity of a job or sweep in its output's metadata.
pub fn fingerprint(parts: &[&str]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for b in (part.len() as u64)
            .to_le_bytes()
            .iter()
            .chain(part.as_bytes())
        {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// Where a job writes without `-o`: its `output.path`, else `wsmap-out/<job file stem>.mcap`.
pub fn default_output(job: &Job, job_file: &Path) -> PathBuf {
    job.output.path.clone().unwrap_or_else(|| {
        let stem = job_file
            .file_stem()
            .map_or("wsmap".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("wsmap-out").join(format!("{stem}.mcap"))
    })
}

/// The voxel map from its cells, sorted by key.
fn write_voxels(
    writer: &mut MapWriter,
    prefix: &str,
    resolution: f64,
    cells: &[([i64; 3], VoxelStats)],
) -> Result<(), EngineError> {
    let pos: Vec<[f32; 3]> = cells
        .iter()
        .map(|(k, _)| k.map(|i| ((i as f64 + 0.5) * resolution) as f32))
        .collect();
    let col = |f: &dyn Fn(&VoxelStats) -> f64| -> Vec<f32> {
        cells.iter().map(|(_, s)| f(s) as f32).collect()
    };
    let count: Vec<u32> = cells
        .iter()
        .map(|(_, s)| s.count.min(u32::MAX as u64) as u32)
        .collect();
    let best = col(&|s| s.best_yoshikawa);
    let mean = col(&|s| s.mean_yoshikawa());
    let invk = col(&|s| s.best_inv_condition);
    let sing = col(&|s| s.fraction_singular());
    let unst = col(&|s| s.unstable as f64 / s.count as f64);
    let near = col(&|s| s.near_singular as f64 / s.count as f64);
    let ch = writer.add_point_cloud_channel(&topic(prefix, wsmap_mcap::TOPIC_VOXELS))?;
    writer.write_point_cloud(
        ch,
        &PointCloudData {
            positions: &pos,
            fields: &[
                ScalarField::u32("count", &count),
                ScalarField::f32("best_yoshikawa", &best),
                ScalarField::f32("yoshikawa", &mean),
                ScalarField::f32("inv_condition", &invk),
                ScalarField::f32("fraction_singular", &sing),
                ScalarField::f32("fraction_unstable", &unst),
                ScalarField::f32("fraction_near_singular", &near),
            ],
        },
    )?;
    Ok(())
}

/// Translational velocity ellipsoids of the decimated subset (re-evaluated with axes), each
/// sample with its ellipsoid or `None` where none can be drawn.
fn ellipsoids(
    model: &dyn Mechanism,
    prep: &Prepared,
    agg: &Aggregate,
) -> Result<Vec<(EllipsoidSample, Option<Ellipsoid>)>, EngineError> {
    let settings = Settings {
        task: TaskSelection::parse("trans").expect("valid"),
        axes: true,
        ..prep.analyzer.settings().clone()
    };
    let Ok(an) = Analyzer::new(model, settings) else {
        return Ok(agg.ellipsoids.iter().map(|e| (*e, None)).collect());
    };
    let mut data = model.new_data();
    let mut ws = an.workspace(prep.svd);
    let mut q = vec![0.0; prep.sampler.dim()];
    let mut out = Vec::new();
    for e in &agg.ellipsoids {
        prep.sampler.fill(e.index, &mut q);
        let drawn = model
            .compute(&q, &mut data)
            .ok()
            .and_then(|()| an.evaluate(&data, &mut ws, prep.svd).ok())
            .filter(|ev| ev.unbounded == 0)
            .map(|ev| {
                let axes = [0, 1, 2].map(|i| [ev.axes[i][0], ev.axes[i][1], ev.axes[i][2]]);
                Ellipsoid::new(e.position, axes, [ev.sigma[0], ev.sigma[1], ev.sigma[2]])
            });
        out.push((*e, drawn));
    }
    Ok(out)
}

/// A 2-D slice: grid over two columns, the others fixed. Stopped early, the cells not reached
/// hold NaN and singularity type 255 (not evaluated, as for invalid configurations).
fn eval_slice(
    job_file: &Path,
    prep: &Prepared,
    s: &SliceSpec,
    i: usize,
    stop: &AtomicBool,
) -> Result<SliceMap, EngineError> {
    let model: &dyn Mechanism = &*prep.loaded.model;
    let cols = model.config_columns();
    let field = |f: &str, msg: String| EngineError::Job {
        file: job_file.to_path_buf(),
        message: format!("field `maps.slices[{i}].{f}`: {msg}"),
    };
    let pos = |name: &str| {
        cols.iter().position(|c| c.name == name).ok_or_else(|| {
            let names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
            field(
                "columns",
                format!("no column {name:?} (columns: {})", names.join(", ")),
            )
        })
    };
    let (a, b) = (pos(&s.columns[0])?, pos(&s.columns[1])?);
    for name in s.fixed.keys() {
        let k = pos(name)?;
        if k == a || k == b {
            return Err(field(
                "fixed",
                format!("{name:?} is one of the slice's columns"),
            ));
        }
    }
    let mut axes = Vec::new();
    for (k, c) in cols.iter().enumerate() {
        let range = |j: usize| -> Result<(f64, f64), EngineError> {
            match (s.ranges, c.lower, c.upper) {
                (Some(r), _, _) => Ok((r[j][0], r[j][1])),
                (None, Some(l), Some(u)) => Ok((l, u)),
                _ => Err(field(
                    "ranges",
                    format!("column {:?} has no limits: give `ranges`", c.name),
                )),
            }
        };
        let axis =
            if k == a || k == b {
                let j = if k == a { 0 } else { 1 };
                let (lo, hi) = range(j)?;
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(field(
                        "ranges",
                        format!("[{lo}, {hi}] for {:?} is not an interval", c.name),
                    ));
                }
                GridAxis::new(Axis::new(c.name.clone(), lo, hi), s.counts[j])
            } else {
                let v = s.fixed.get(&c.name).copied().unwrap_or(
                    match (c.lower, c.upper, model.home()) {
                        (Some(l), Some(u), _) => 0.5 * (l + u),
                        (_, _, Some(home)) => home[k],
                        _ => 0.0,
                    },
                );
                if !v.is_finite() {
                    return Err(field("fixed", format!("{:?} = {v} is not finite", c.name)));
                }
                GridAxis::new(Axis::fixed(c.name.clone(), v), 1)
            };
        axes.push(axis);
    }
    let grid = Grid::new(axes).map_err(|source| EngineError::Sampler {
        file: job_file.to_path_buf(),
        source,
    })?;
    let ga = grid.axes();
    // Each column's first grid value (a fixed column's only one).
    let lowers: Vec<f64> = ga.iter().map(|g| g.axis.lower).collect();
    let (na, nb) = (s.counts[0] as usize, s.counts[1] as usize);
    let (lo_a, hi_a, lo_b, hi_b) = (
        ga[a].axis.lower,
        ga[a].axis.upper,
        ga[b].axis.lower,
        ga[b].axis.upper,
    );
    let sampler = Sampler::Grid(grid);
    let n = sampler.len();
    let plan = Plan::new(0..n, 4096, prep.threads);
    let cells = na * nb;
    let (mut w, mut k, mut sing, mut unbounded) = (
        vec![f32::NAN; cells],
        vec![f32::NAN; cells],
        vec![255u8; cells],
        vec![0u8; cells],
    );
    pipeline::run(
        prep.evaluator(),
        &sampler,
        &plan,
        stop,
        |c: &ChunkBuf| -> Result<(), EngineError> {
            for j in 0..c.count {
                let idx = (c.start + j as u64) as usize;
                // Grid order: last column fastest.
                let (ia, ib) = if a < b {
                    (idx / nb, idx % nb)
                } else {
                    (idx % na, idx / na)
                };
                let cell = ib * na + ia;
                // w = +∞ (unbounded: an unstable pose) is NaN with `unbounded` = 1: no colour
                // map stretches over an infinity.
                let wj = c.measure(j, Measure::Yoshikawa);
                w[cell] = if wj == f64::INFINITY {
                    unbounded[cell] = 1;
                    f32::NAN
                } else {
                    wj as f32
                };
                k[cell] = c.measure(j, Measure::InvCondition) as f32;
                sing[cell] = if c.flags[j] & flag::VALID == 0 {
                    255
                } else {
                    c.singularity[j]
                };
            }
            Ok(())
        },
    )?;
    let (da, db) = (
        (hi_a - lo_a) / (na - 1) as f64,
        (hi_b - lo_b) / (nb - 1) as f64,
    );
    let corner = [lo_a - 0.5 * da, lo_b - 0.5 * db];
    // Two of a pose-configured mechanism's x, y, z: the slice is a plane in the world, at the
    // other coordinate's fixed value. Any other pair is joint space: a frame of its own.
    let posed = matches!(
        model.structure(),
        wsmap_mechanism::Structure::Inverse { .. } | wsmap_mechanism::Structure::Eliminated { .. }
    );
    let world_axis = |k: usize| {
        let c = &cols[k];
        (posed && c.unit == wsmap_mechanism::Unit::Metre)
            .then(|| ["x", "y", "z"].iter().position(|n| *n == c.name))
            .flatten()
    };
    let (frame_id, origin, orientation) = match (world_axis(a), world_axis(b)) {
        (Some(ea), Some(eb)) => {
            let third = 3 - ea - eb;
            let fixed = cols
                .iter()
                .position(|c| c.name == ["x", "y", "z"][third])
                .map_or(0.0, |k| lowers[k]);
            let mut origin = [0.0; 3];
            origin[ea] = corner[0];
            origin[eb] = corner[1];
            origin[third] = fixed;
            // Local x along column a, local y along column b, z = x × y.
            let unit = |e: usize| std::array::from_fn::<f64, 3, _>(|r| (r == e) as u8 as f64);
            let (x, y) = (unit(ea), unit(eb));
            let z = [
                x[1] * y[2] - x[2] * y[1],
                x[2] * y[0] - x[0] * y[2],
                x[0] * y[1] - x[1] * y[0],
            ];
            let m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
            (String::new(), origin, wsmap_mcap::rotation_to_quaternion(m))
        }
        _ => (
            format!("{SLICE_FRAME_PREFIX}{i}"),
            [corner[0], corner[1], 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ),
    };
    Ok(SliceMap {
        frame_id,
        origin,
        orientation,
        cell_size: [da, db],
        counts: [na, nb],
        yoshikawa: w,
        inv_condition: k,
        singularity_type: sing,
        unbounded,
    })
}

/// Frame of joint-space slice `i`: `wsmap_slice_<i>`, not connected to the world (a 3-D panel
/// shows it with that frame as its display frame).
pub const SLICE_FRAME_PREFIX: &str = "wsmap_slice_";

/// Slice `i` as a `foxglove.Grid`.
fn write_slice(
    writer: &mut MapWriter,
    prefix: &str,
    s: &SliceMap,
    i: usize,
) -> Result<(), EngineError> {
    let ch =
        writer.add_grid_channel(&format!("{}/{}", topic(prefix, wsmap_mcap::TOPIC_SLICE), i))?;
    let grid = GridData {
        origin: s.origin,
        orientation: s.orientation,
        cell_size: s.cell_size,
        column_count: s.counts[0] as u32,
        row_count: s.counts[1] as u32,
        fields: &[
            ScalarField::f32("yoshikawa", &s.yoshikawa),
            ScalarField::f32("inv_condition", &s.inv_condition),
            ScalarField::u8("singularity_type", &s.singularity_type),
            ScalarField::u8("unbounded", &s.unbounded),
        ],
    };
    if s.frame_id.is_empty() {
        writer.write_grid(ch, &grid)?;
    } else {
        writer.write_grid_in_frame(ch, &grid, &s.frame_id)?;
    }
    Ok(())
}

/// The global indices of a run, as written to the MCAP summary metadata.
pub fn summarize(
    t: &Totals,
    voxels: Option<(usize, f64)>,
    first_error: Option<(u64, &str)>,
    complete: bool,
    seconds: f64,
    threads: usize,
) -> BTreeMap<String, String> {
    let valid = t.valid().max(1) as f64;
    let mut s = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        s.insert(k.to_string(), v);
    };
    put("complete", complete.to_string());
    put("configurations", t.evaluated.to_string());
    put("invalid", t.invalid.to_string());
    put("singular", t.singular.to_string());
    put("unstable", t.unstable.to_string());
    put("type_i", t.type_i.to_string());
    put("type_ii", t.type_ii.to_string());
    put("type_iii", t.type_iii.to_string());
    put("near_singular", t.near_singular.to_string());
    put(
        "fraction_near_singular",
        format!("{:?}", t.near_singular as f64 / valid),
    );
    put(
        "fraction_singular",
        format!("{:?}", t.singular as f64 / valid),
    );
    put(
        "fraction_unstable",
        format!("{:?}", t.unstable as f64 / valid),
    );
    put("mean_yoshikawa", format!("{:?}", t.mean_yoshikawa()));
    put("max_yoshikawa", format!("{:?}", t.max_yoshikawa));
    put("gci", format!("{:?}", t.gci()));
    if let Some((n, res)) = voxels {
        put("voxels", n.to_string());
        put("voxel_resolution", format!("{res:?}"));
        put("workspace_volume", format!("{:?}", n as f64 * res.powi(3)));
    }
    put("seconds", format!("{seconds:.3}"));
    put("threads", threads.to_string());
    if let Some(b) = peak_memory_bytes() {
        put("peak_memory_bytes", b.to_string());
    }
    put(
        "configurations_per_second",
        format!("{:.0}", t.evaluated as f64 / seconds.max(1e-9)),
    );
    if let Some((i, e)) = first_error {
        put("first_error", format!("configuration {i}: {e}"));
    }
    s
}

/// The process's peak resident memory so far (Linux `VmHWM`; `None` elsewhere): the run's
/// memory must stay flat in the number of configurations, and this is how users check it.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
