//! Evaluating designs: each design's mechanism is the base file with its parameters set, run
//! in process through the batch engine on a prefix of the job's configuration sequence.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use wsmap_analysis::Measure;
use wsmap_engine::chunk::flag;
use wsmap_engine::maps::Aggregate;
use wsmap_engine::run::{prepare_loaded, summarize};
use wsmap_engine::{pipeline, ChunkBuf, EngineError, Plan, RunOptions};

use crate::designs::Designs;
use crate::pareto;
use crate::spec::Sweep;
use crate::{path, SweepError};

/// One design evaluated in one stage.
#[derive(Clone, Debug)]
pub struct Row {
    pub design: u64,
    pub stage: usize,
    /// Parameter values, in the sweep's order.
    pub values: Vec<f64>,
    /// Global indices (see [`crate::spec::index_names`]); empty for an invalid design.
    pub indices: BTreeMap<String, f64>,
    /// Why the design could not be evaluated (it does not build, a derived value is undefined).
    pub invalid: Option<String>,
    pub feasible: bool,
    /// Pareto rank among the stage's feasible valid designs (`None` otherwise).
    pub rank: Option<usize>,
}

/// Designs one process evaluates at most (each row, ≈ 40 indices, stays in memory until the
/// table is written).
pub const MAX_DESIGNS: u64 = 1_000_000;

/// Options from the command line.
#[derive(Clone, Debug, Default)]
pub struct SweepOptions {
    pub threads: Option<usize>,
    /// Evaluate only designs `[K·len/N, (K+1)·len/N)` (single-stage sweeps).
    pub shard: Option<(u64, u64)>,
    /// Rows of an earlier, interrupted run of the same sweep (see
    /// [`crate::table::previous_rows`]): their designs are taken as they are, not evaluated
    /// again. Ranks and survivors are recomputed, so the table is the uninterrupted one's.
    pub resume: Vec<Row>,
}

/// The base mechanism, parsed once.
struct Base {
    doc: toml::Value,
    /// The base mechanism's URDF, parsed, when parameters set numbers inside it.
    urdf: Option<urdf_rs::Robot>,
}

fn load_base(sweep: &Sweep) -> Result<Base, SweepError> {
    let text = std::fs::read_to_string(&sweep.mechanism).map_err(|e| SweepError::Input {
        file: sweep.file.clone(),
        message: format!(
            "field `mechanism`: cannot read {}: {e}",
            sweep.mechanism.display()
        ),
    })?;
    let doc: toml::Value = toml::from_str(&text).map_err(|e| SweepError::Input {
        file: sweep.mechanism.clone(),
        message: e.to_string(),
    })?;
    let targets: Vec<_> = sweep
        .parameters
        .iter()
        .filter_map(|p| p.urdf.as_ref().map(|t| (p, t)))
        .collect();
    let urdf = match targets.first() {
        None => None,
        Some((first, _)) => {
            let bad = |name: &str, message: String| SweepError::Input {
                file: sweep.file.clone(),
                message: format!("parameter {name:?}: {message}"),
            };
            let (robot, _) = crate::urdf::load(&doc, &sweep.mechanism)
                .map_err(|e| bad(&first.name, format!("`{}`: {e}", first.path)))?;
            for (p, t) in &targets {
                crate::urdf::check(&robot, &p.path, t).map_err(|e| bad(&p.name, e))?;
            }
            Some(robot)
        }
    };
    Ok(Base { doc, urdf })
}

/// Where a sweep is, after each design.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Stage (0-based) and the number of stages.
    pub stage: usize,
    pub stages: usize,
    /// Designs done in this stage, of `total`.
    pub done: u64,
    pub total: u64,
    /// Configurations per design in this stage (`None`: the job's whole sampler).
    pub configurations: Option<u64>,
    /// Whether this design was taken from the earlier run's table (resume), not evaluated.
    pub resumed: bool,
}

/// Runs the sweep: every stage, every design kept so far. `on_design` after each.
pub fn run(
    sweep: &Sweep,
    opts: &SweepOptions,
    stop: &AtomicBool,
    on_design: &mut dyn FnMut(Progress),
) -> Result<Vec<Row>, SweepError> {
    run_checkpointed(sweep, opts, stop, on_design, None)
}

/// When and where [`run_checkpointed`] saves the rows done so far.
pub struct Checkpoint<'a> {
    /// At most this often.
    pub every: std::time::Duration,
    /// Writes the table of `rows` (every design done so far, in table order). An error ends
    /// the sweep with it.
    pub save: &'a mut dyn FnMut(&[Row]) -> Result<(), SweepError>,
}

/// [`run`], handing the rows done so far to `checkpoint` as it goes, so that a sweep killed
/// outright resumes from its last checkpoint ([`SweepOptions::resume`]).
pub fn run_checkpointed(
    sweep: &Sweep,
    opts: &SweepOptions,
    stop: &AtomicBool,
    on_design: &mut dyn FnMut(Progress),
    mut checkpoint: Option<Checkpoint>,
) -> Result<Vec<Row>, SweepError> {
    let mut last_save = std::time::Instant::now();
    let designs = Designs::new(sweep)?;
    let all = 0..designs.len();
    let range = match opts.shard {
        Some((k, n)) if sweep.stages.len() > 1 => {
            return Err(SweepError::Input {
                file: sweep.file.clone(),
                message: format!(
                    "--shard {k}/{n}: a sweep with stages ranks every design between stages; run it unsharded (or with one stage)"
                ),
            })
        }
        Some((k, n)) => wsmap_sampler::shard(all.end, k, n),
        None => all,
    };
    if range.end - range.start > MAX_DESIGNS {
        return Err(SweepError::Input {
            file: sweep.file.clone(),
            message: format!(
                "[designs] gives {} designs{}; at most {MAX_DESIGNS} per process (their rows are held in memory): split it with --shard",
                range.end - range.start,
                if opts.shard.is_some() { " in this shard" } else { "" }
            ),
        });
    }
    // Fails on a bad thread count before the first design.
    let ctx = Context::new(sweep, opts)?;

    let stages: Vec<(Option<u64>, f64)> = if sweep.stages.is_empty() {
        vec![(None, 1.0)]
    } else {
        sweep
            .stages
            .iter()
            .map(|s| (Some(s.configurations), s.keep))
            .collect()
    };
    let mut rows = Vec::new();
    let mut alive: Vec<u64> = range.collect();
    for (stage, &(configs, keep)) in stages.iter().enumerate() {
        let total = alive.len() as u64;
        let done_before: BTreeMap<u64, &Row> = opts
            .resume
            .iter()
            .filter(|r| r.stage == stage)
            .map(|r| (r.design, r))
            .collect();
        let todo: Vec<u64> = alive
            .iter()
            .copied()
            .filter(|d| !done_before.contains_key(d))
            .collect();
        // Progress in the stage's design order: a design taken from the earlier run is
        // reported when the designs before it are done. The rows reported so far are what a
        // checkpoint saves.
        let mut reported = 0;
        let saving = checkpoint.is_some();
        let mut fresh: BTreeMap<u64, Row> = BTreeMap::new();
        let mut partial: Vec<Row> = Vec::new();
        let mut failed = None;
        let mut report =
            |upto: usize, fresh: &BTreeMap<u64, Row>, on_design: &mut dyn FnMut(Progress)| {
                while reported < upto {
                    let d = alive[reported];
                    if saving {
                        partial.extend(
                            done_before
                                .get(&d)
                                .map(|r| (*r).clone())
                                .or_else(|| fresh.get(&d).cloned()),
                        );
                    }
                    on_design(Progress {
                        stage,
                        stages: stages.len(),
                        done: reported as u64 + 1,
                        total,
                        configurations: configs,
                        resumed: done_before.contains_key(&d),
                    });
                    reported += 1;
                }
                if let Some(c) = checkpoint
                    .as_mut()
                    .filter(|c| last_save.elapsed() >= c.every)
                {
                    let so_far: Vec<Row> = rows.iter().chain(&partial).cloned().collect();
                    if let Err(e) = (c.save)(&so_far) {
                        // The sweep cannot be saved: end it (the last checkpoint stays).
                        failed.get_or_insert(e);
                        stop.store(true, Ordering::Relaxed);
                    }
                    last_save = std::time::Instant::now();
                }
            };
        // Position in `alive` of each design to evaluate.
        let at: Vec<usize> = (0..alive.len())
            .filter(|&i| !done_before.contains_key(&alive[i]))
            .collect();
        let evaluated =
            ctx.evaluate_many(&designs, &todo, stage, configs, stop, &mut |k, row| {
                fresh.insert(todo[k], row.clone());
                report(at[k] + 1, &fresh, on_design)
            })?;
        if evaluated.iter().all(Option::is_some) {
            report(alive.len(), &fresh, on_design);
        } else {
            // Stopped: the designs before the first one not done were reported.
            let first = evaluated.iter().position(Option::is_none).unwrap_or(0);
            report(at[first], &fresh, on_design);
        }
        if let Some(e) = failed {
            return Err(e);
        }
        // A design cut short by a stop (or not started) is left out, not recorded on a
        // shorter prefix; every design done (evaluated now or before) is kept.
        let mut evaluated = evaluated.into_iter();
        let mut stage_rows = Vec::with_capacity(alive.len());
        for d in &alive {
            match done_before.get(d) {
                Some(r) => stage_rows.push(Row {
                    rank: None,
                    ..(*r).clone()
                }),
                None => stage_rows.extend(evaluated.next().flatten()),
            }
        }
        rank(sweep, &mut stage_rows);
        let last = stage + 1 == stages.len();
        if !last {
            alive = survivors(sweep, &stage_rows, keep);
        }
        rows.extend(stage_rows);
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok(rows)
}

/// Several designs are evaluated at once, one per thread and each on one thread, when a
/// design has fewer than `threads × chunk_size × DESIGNS_AT_ONCE_BELOW` configurations and
/// there are at least as many designs as threads: a short design split over the threads spends
/// much of its time starting and joining them and waiting on its last, uneven chunks. The rows
/// are the same either way (a design's chunks and the order they are aggregated in do not
/// depend on the threads). Measured (UR5, 2 threads, AVX-512 EPYC): side by side is 18% faster
/// at 10⁴ configurations a design, 6% at 10⁵ (12 chunks a thread), even at 3·10⁵.
pub const DESIGNS_AT_ONCE_BELOW: u64 = 16;

/// Stack of a design's thread (as the engine's workers: unoptimised builds need more than 2 MiB).
const DESIGN_STACK: usize = 8 << 20;

/// What every design's evaluation shares: the sweep, its base mechanism, the engine options.
pub(crate) struct Context<'a> {
    sweep: &'a Sweep,
    base: Base,
    opts: RunOptions,
    /// The same, one thread per design (several designs at once).
    opts1: RunOptions,
    /// The sweep's threads, resolved.
    threads: usize,
}

impl<'a> Context<'a> {
    pub(crate) fn new(sweep: &'a Sweep, opts: &SweepOptions) -> Result<Self, SweepError> {
        let base = load_base(sweep)?;
        let threads =
            wsmap_engine::run::resolve_threads(&sweep.job_file, opts.threads, sweep.job.threads)
                .map_err(SweepError::Engine)?;
        let opts = RunOptions {
            threads: opts.threads,
            yes_large: true,
            ..RunOptions::default()
        };
        Ok(Self {
            sweep,
            base,
            opts1: RunOptions {
                threads: Some(1),
                ..opts.clone()
            },
            opts,
            threads,
        })
    }

    /// How many of `designs` designs to evaluate at once at `configs` configurations per
    /// design (see [`DESIGNS_AT_ONCE_BELOW`]).
    pub(crate) fn designs_at_once(&self, configs: Option<u64>, designs: usize) -> usize {
        let job = &self.sweep.job;
        let per_design = match configs.or(job.sampler.count) {
            Some(c) => c,
            None => return 1,
        };
        let below = (self.threads as u64)
            .saturating_mul(job.chunk_size.max(1) as u64)
            .saturating_mul(DESIGNS_AT_ONCE_BELOW);
        if self.threads > 1 && per_design < below && designs >= self.threads {
            self.threads
        } else {
            1
        }
    }

    /// Evaluates the designs `todo`, in order, on `configs` configurations each — several at
    /// once when they are short (see [`Self::designs_at_once`]). Returns each design's row,
    /// or `None` for one a stop cut short or left unstarted; `done(k, row)` is called, in
    /// order, after `todo[k]` for every `k` before the first `None`. On an error the designs in
    /// flight finish and the error of the first design (in `todo`'s order) that failed is
    /// returned.
    pub(crate) fn evaluate_many(
        &self,
        designs: &Designs,
        todo: &[u64],
        stage: usize,
        configs: Option<u64>,
        stop: &AtomicBool,
        done: &mut dyn FnMut(usize, &Row),
    ) -> Result<Vec<Option<Row>>, SweepError> {
        let workers = self.designs_at_once(configs, todo.len());
        let mut out: Vec<Option<Row>> = Vec::with_capacity(todo.len());
        if workers <= 1 {
            let mut lane = DesignLane::new(&self.opts);
            for (k, &d) in todo.iter().enumerate() {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                match self.evaluate_with(designs, d, stage, configs, stop, &mut lane)? {
                    Some(row) => {
                        done(k, &row);
                        out.push(Some(row));
                    }
                    None => break,
                }
            }
            out.resize_with(todo.len(), || None);
            return Ok(out);
        }
        type Outcome = Result<Option<Row>, SweepError>;
        let next = AtomicUsize::new(0);
        let halt = AtomicBool::new(false);
        let mut results: Vec<Option<Outcome>> = (0..todo.len()).map(|_| None).collect();
        let mut spawn_error = None;
        std::thread::scope(|scope| {
            let (tx, rx) = mpsc::channel::<(usize, Outcome)>();
            for w in 0..workers {
                let tx = tx.clone();
                let (next, halt) = (&next, &halt);
                let work = move || {
                    let mut lane = DesignLane::new(&self.opts1);
                    loop {
                        if stop.load(Ordering::Relaxed) || halt.load(Ordering::Relaxed) {
                            break;
                        }
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&d) = todo.get(k) else { break };
                        let r = self.evaluate_with(designs, d, stage, configs, stop, &mut lane);
                        if r.is_err() {
                            halt.store(true, Ordering::Relaxed);
                        }
                        if tx.send((k, r)).is_err() {
                            break;
                        }
                    }
                };
                let spawned = std::thread::Builder::new()
                    .name(format!("wsmap-design-{}", w + 1))
                    .stack_size(DESIGN_STACK)
                    .spawn_scoped(scope, work);
                if let Err(e) = spawned {
                    halt.store(true, Ordering::Relaxed);
                    spawn_error = Some(SweepError::Engine(EngineError::Threads(format!(
                        "cannot start {workers} threads for the designs: {e}"
                    ))));
                    break;
                }
            }
            drop(tx);
            // The calling thread only reports, in order, as the designs come in.
            let mut reported = 0;
            for (k, r) in rx {
                results[k] = Some(r);
                while let Some(Some(Ok(Some(row)))) = results.get(reported) {
                    done(reported, row);
                    reported += 1;
                }
            }
        });
        if let Some(e) = spawn_error {
            return Err(e);
        }
        for r in results {
            match r {
                Some(Err(e)) => return Err(e),
                Some(Ok(row)) => out.push(row),
                None => out.push(None),
            }
        }
        Ok(out)
    }

    pub(crate) fn evaluate(
        &self,
        designs: &Designs,
        d: u64,
        stage: usize,
        configs: Option<u64>,
        stop: &AtomicBool,
    ) -> Result<Option<Row>, SweepError> {
        self.evaluate_with(
            designs,
            d,
            stage,
            configs,
            stop,
            &mut DesignLane::new(&self.opts),
        )
    }

    fn evaluate_with(
        &self,
        designs: &Designs,
        d: u64,
        stage: usize,
        configs: Option<u64>,
        stop: &AtomicBool,
        lane: &mut DesignLane,
    ) -> Result<Option<Row>, SweepError> {
        let opts = lane.opts;
        let (sweep, job) = (self.sweep, &self.sweep.job);
        let invalid = |values: Vec<f64>, why: String| Row {
            design: d,
            stage,
            values,
            indices: BTreeMap::new(),
            invalid: Some(why),
            feasible: false,
            rank: None,
        };
        let values = match designs.design(d, &sweep.parameters) {
            Ok(v) => v,
            Err(why) => return Ok(Some(invalid(vec![f64::NAN; sweep.parameters.len()], why))),
        };
        let prep = match self.build_with(&values, opts)? {
            Ok(p) => p,
            Err(why) => return Ok(Some(invalid(values, why))),
        };
        let len = prep.sampler.len();
        let range: Range<u64> = 0..configs.map_or(len, |c| c.min(len));
        let resolution = (job.maps.voxel_resolution > 0.0).then_some(job.maps.voxel_resolution);
        // One thread's designs one after another reuse an aggregate: its voxel table would
        // otherwise be allocated and grown from empty for every design (4 doublings a design
        // at 10⁴ UR5 configurations). Its sums are exact, so reuse cannot change a number.
        let agg = match &mut lane.agg {
            Some(a) => {
                a.reset();
                a
            }
            none => none.insert(Aggregate::new(resolution, 0, u64::MAX, 0)),
        };
        let mut stats = MeasureStats::default();
        let plan = Plan::new(range, job.chunk_size, prep.threads);
        let progress = pipeline::run(
            prep.evaluator(),
            &prep.sampler,
            &plan,
            stop,
            |c: &ChunkBuf| {
                agg.add_chunk(c);
                stats.add(c);
                Ok::<(), EngineError>(())
            },
        )
        .map_err(SweepError::Engine)?;
        if !progress.complete {
            return Ok(None);
        }
        let model = &*prep.loaded.model;
        let error = agg
            .first_error
            .as_ref()
            .map(|(i, e)| (*i, e.describe(model)));
        let summary = summarize(
            &agg.totals,
            agg.voxels.as_ref().map(|v| (v.cells.len(), v.resolution)),
            error.as_ref().map(|(i, e)| (*i, e.as_str())),
            progress.complete,
            0.0,
            prep.threads,
        );
        let mut indices = BTreeMap::new();
        for name in crate::spec::index_names() {
            if let Some(v) = summary.get(&name).and_then(|v| v.parse::<f64>().ok()) {
                indices.insert(name, v);
            }
        }
        if resolution.is_none() {
            indices.insert("workspace_volume".into(), f64::NAN);
            indices.insert("voxels".into(), f64::NAN);
        }
        stats.write(&mut indices);
        let feasible = sweep
            .constraints
            .iter()
            .all(|c| indices.get(&c.index).is_some_and(|&x| c.holds(x)));
        Ok(Some(Row {
            design: d,
            stage,
            values,
            indices,
            invalid: None,
            feasible,
            rank: None,
        }))
    }

    /// The engine's resolved job for a design's parameter values, or why the design is invalid.
    pub(crate) fn build(
        &self,
        values: &[f64],
    ) -> Result<Result<wsmap_engine::run::Prepared, String>, SweepError> {
        self.build_with(values, &self.opts)
    }

    fn build_with(
        &self,
        values: &[f64],
        opts: &RunOptions,
    ) -> Result<Result<wsmap_engine::run::Prepared, String>, SweepError> {
        let sweep = self.sweep;
        let mut doc = self.base.doc.clone();
        let mut robot = self.base.urdf.clone();
        for (p, &v) in sweep.parameters.iter().zip(values) {
            if p.steps.is_empty() {
                continue;
            }
            if let (Some(t), Some(r)) = (&p.urdf, robot.as_mut()) {
                crate::urdf::set(r, t, v);
                continue;
            }
            // A path that does not fit the base file is the sweep's error, not the design's.
            path::set(&mut doc, &p.path, &p.steps, v).map_err(|e| SweepError::Input {
                file: sweep.file.clone(),
                message: format!("parameter {:?}: {e}", p.name),
            })?;
        }
        if let Some(r) = &robot {
            crate::urdf::inline(&mut doc, r).map_err(|e| SweepError::Input {
                file: sweep.mechanism.clone(),
                message: e,
            })?;
        }
        let text = toml::to_string(&doc).expect("a parsed TOML document serialises");
        let loaded = match wsmap_mechanism::load_mechanism_str(&text, &sweep.mechanism) {
            Ok(l) => l,
            Err(e) => return Ok(Err(one_line(&e.to_string()))),
        };
        match prepare_loaded(&sweep.job, &sweep.job_file, opts, loaded) {
            Ok(p) => Ok(Ok(p)),
            // The design's mechanism does not fit the job (e.g. its task): the design is invalid.
            Err(e @ (EngineError::Analysis { .. } | EngineError::Mechanism(_))) => {
                Ok(Err(one_line(&e.to_string())))
            }
            Err(e) => Err(SweepError::Engine(e)),
        }
    }
}

/// Writes the maps (voxels, singularities, ellipsoids, slices) of the final stage's best
/// `k` designs — in the order stages pass designs on — to `writer`, under
/// `/wsmap/sweep/design/<i>/…`, each evaluated on the final stage's prefix. Returns the designs.
pub fn write_best_maps(
    sweep: &Sweep,
    rows: &[Row],
    k: usize,
    opts: &SweepOptions,
    writer: &mut wsmap_mcap::MapWriter,
    stop: &AtomicBool,
) -> Result<Vec<u64>, SweepError> {
    let last = rows.iter().map(|r| r.stage).max().unwrap_or(0);
    let final_rows: Vec<Row> = rows.iter().filter(|r| r.stage == last).cloned().collect();
    let best = survivors_ordered(sweep, &final_rows);
    let ctx = Context::new(sweep, opts)?;
    let configs = sweep.stages.last().map(|s| s.configurations);
    let mut done = Vec::new();
    for r in best.into_iter().take(k) {
        let Ok(mut prep) = ctx.build(&r.values)? else {
            continue;
        };
        let len = prep.sampler.len();
        prep.range = 0..configs.map_or(len, |c| c.min(len));
        let prefix = format!("/wsmap/sweep/design/{}", r.design);
        wsmap_engine::run::write_maps(
            writer,
            &prefix,
            wsmap_engine::run::MapJob {
                job: &sweep.job,
                job_file: &sweep.job_file,
                prep: &prep,
                raw: false,
                shard_state: false,
            },
            stop,
            &mut |_, _| {},
        )
        .map_err(SweepError::Engine)?;
        done.push(r.design);
    }
    Ok(done)
}

/// What one thread keeps from design to design: the engine's options for its designs and the
/// aggregate it reuses.
struct DesignLane<'o> {
    opts: &'o RunOptions,
    agg: Option<Aggregate>,
}

impl<'o> DesignLane<'o> {
    fn new(opts: &'o RunOptions) -> Self {
        Self { opts, agg: None }
    }
}

/// Mean, min and max of every measure over the valid configurations.
#[derive(Default)]
struct MeasureStats {
    n: u64,
    sum: [f64; Measure::COUNT],
    min: [f64; Measure::COUNT],
    max: [f64; Measure::COUNT],
}

impl MeasureStats {
    fn add(&mut self, c: &ChunkBuf) {
        for i in 0..c.count {
            if c.flags[i] & flag::VALID == 0 {
                continue;
            }
            if self.n == 0 {
                self.min = [f64::INFINITY; Measure::COUNT];
                self.max = [f64::NEG_INFINITY; Measure::COUNT];
            }
            self.n += 1;
            for (k, m) in Measure::ALL.into_iter().enumerate() {
                let x = c.measure(i, m);
                self.sum[k] += x;
                self.min[k] = self.min[k].min(x);
                self.max[k] = self.max[k].max(x);
            }
        }
    }

    fn write(&self, out: &mut BTreeMap<String, f64>) {
        for (k, m) in Measure::ALL.into_iter().enumerate() {
            let (mean, min, max) = if self.n == 0 {
                (f64::NAN, f64::NAN, f64::NAN)
            } else {
                (self.sum[k] / self.n as f64, self.min[k], self.max[k])
            };
            out.insert(format!("mean_{}", m.name()), mean);
            out.insert(format!("min_{}", m.name()), min);
            out.insert(format!("max_{}", m.name()), max);
        }
    }
}

fn one_line(s: &str) -> String {
    let line = s.lines().next().unwrap_or("").trim();
    let mut out: String = line.chars().take(300).collect();
    if line.chars().count() > 300 {
        out.push('…');
    }
    out
}

/// The objective vector of a row (all maximised).
fn objectives(sweep: &Sweep, r: &Row) -> Vec<f64> {
    sweep
        .objectives
        .iter()
        .map(|o| {
            let x = r.indices.get(&o.index).copied().unwrap_or(f64::NAN);
            if o.maximize {
                x
            } else {
                -x
            }
        })
        .collect()
}

/// Pareto ranks among the stage's valid feasible designs.
pub(crate) fn rank(sweep: &Sweep, rows: &mut [Row]) {
    let idx: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].invalid.is_none() && rows[i].feasible)
        .collect();
    let pts: Vec<Vec<f64>> = idx.iter().map(|&i| objectives(sweep, &rows[i])).collect();
    for (&i, r) in idx.iter().zip(pareto::ranks(&pts)) {
        rows[i].rank = Some(r);
    }
}

/// The designs a stage passes on: the best `keep` fraction (at least one) of its valid ones,
/// feasible first, then by Pareto rank, then by the first objective (larger is better), then by
/// design index.
fn survivors(sweep: &Sweep, rows: &[Row], keep: f64) -> Vec<u64> {
    let valid = survivors_ordered(sweep, rows);
    let n = ((valid.len() as f64 * keep).ceil() as usize).clamp(1.min(valid.len()), valid.len());
    let mut kept: Vec<u64> = valid[..n].iter().map(|r| r.design).collect();
    kept.sort_unstable();
    kept
}

/// The valid designs of a stage, best first (see [`survivors`]).
fn survivors_ordered<'a>(sweep: &Sweep, rows: &'a [Row]) -> Vec<&'a Row> {
    let mut valid: Vec<&Row> = rows.iter().filter(|r| r.invalid.is_none()).collect();
    let first = |r: &Row| {
        let x = objectives(sweep, r)[0];
        if x.is_nan() {
            f64::NEG_INFINITY
        } else {
            x
        }
    };
    valid.sort_by(|a, b| {
        (!a.feasible, a.rank.unwrap_or(usize::MAX))
            .cmp(&(!b.feasible, b.rank.unwrap_or(usize::MAX)))
            .then(first(b).total_cmp(&first(a)))
            .then(a.design.cmp(&b.design))
    });
    valid
}

/// The table as CSV: one row per design and stage.
pub fn to_csv(sweep: &Sweep, rows: &[Row]) -> String {
    let names = crate::spec::index_names();
    let mut out = String::from("design,stage");
    for p in &sweep.parameters {
        out.push(',');
        out.push_str(&p.name);
    }
    for n in &names {
        out.push(',');
        out.push_str(n);
    }
    // `invalid_reason`: the indices already have an `invalid` column (the count).
    out.push_str(",pareto_rank,feasible,invalid_reason\n");
    for r in rows {
        out.push_str(&format!("{},{}", r.design, r.stage));
        for v in &r.values {
            out.push_str(&format!(",{v:?}"));
        }
        for n in &names {
            match r.indices.get(n) {
                Some(v) => out.push_str(&format!(",{v:?}")),
                None => out.push(','),
            }
        }
        let rank = r.rank.map_or(String::new(), |k| k.to_string());
        let why = r.invalid.as_deref().map_or(String::new(), csv_field);
        out.push_str(&format!(",{rank},{},{why}\n", r.feasible));
    }
    out
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// The final stage's Pareto front, sorted by the first objective (best first).
pub fn front<'a>(sweep: &Sweep, rows: &'a [Row]) -> Vec<&'a Row> {
    let last = rows.iter().map(|r| r.stage).max().unwrap_or(0);
    let mut f: Vec<&Row> = rows
        .iter()
        .filter(|r| r.stage == last && r.rank == Some(0))
        .collect();
    f.sort_by(|a, b| {
        objectives(sweep, b)[0]
            .total_cmp(&objectives(sweep, a)[0])
            .then(a.design.cmp(&b.design))
    });
    f
}

/// Default table path: `wsmap-out/<sweep file stem>.csv` (and `.mcap` beside it).
pub fn default_output(sweep_file: &Path) -> std::path::PathBuf {
    let stem = sweep_file
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    Path::new("wsmap-out").join(format!("{stem}.csv"))
}
