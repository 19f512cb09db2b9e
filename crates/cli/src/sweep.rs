//! `wsmap sweep SWEEP.toml [-o OUT] [--shard K/N] [--threads N] [--quiet]`: design-space
//! exploration (docs/sweep.md).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use wsmap_sweep::{Sweep, SweepOptions};

use crate::output::{fmt_f64, Output};
use crate::run::{watch_signals, SIGNAL, STOP};
use crate::CliError;

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Sweep file (TOML; see docs/sweep.md).
    pub sweep: PathBuf,
    /// Output stem: writes OUT.csv and OUT.mcap (default: wsmap-out/<sweep>); a `.csv` or
    /// `.mcap` extension given is replaced.
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
    /// Evaluate only designs `[K·len/N, (K+1)·len/N)` (single-stage sweeps), or `auto` (from
    /// a Slurm job array or a Kubernetes Indexed Job, as `wsmap run`).
    #[arg(long, value_parser = crate::shard::parse)]
    pub shard: Option<crate::shard::ShardArg>,
    /// The shard count for `--shard auto` under a Kubernetes Indexed Job (else `WSMAP_SHARDS`).
    #[arg(long)]
    pub shards: Option<u64>,
    /// Worker threads per design (0: all cores; overrides the job's `threads`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
    /// Start over: ignore (and replace) an earlier run's OUT.csv/OUT.mcap instead of resuming
    /// from it.
    #[arg(long)]
    pub fresh: bool,
    /// Save the table of the designs done so far every SECONDS (complete = false), so that a
    /// sweep killed outright resumes from there; 0: only at the end.
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
    pub checkpoint: f64,
    /// Measure instead of sweeping (nothing written): designs × configurations per second at
    /// 10,000 configurations per design over the first designs, the cost of building one
    /// design's model, and a map job's rate over as many configurations, in the same run.
    #[arg(long)]
    pub bench: bool,
    /// With --bench: designs to evaluate.
    #[arg(long, default_value_t = 50, requires = "bench")]
    pub bench_designs: u64,
    /// With --bench: configurations per design.
    #[arg(long, default_value_t = 10_000, requires = "bench")]
    pub bench_configurations: u64,
}

pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    keep_freed_memory();
    let sweep = Sweep::load(&args.sweep).map_err(CliError::Sweep)?;
    if args.bench {
        return bench(args, &sweep);
    }
    let shard = match args.shard {
        Some(a) => Some(crate::shard::resolve(a, args.shards, &|k| {
            std::env::var(k).ok()
        })?),
        None => None,
    };
    let stem = match &args.out {
        Some(p) if p.extension().is_some_and(|e| e == "csv" || e == "mcap") => p.with_extension(""),
        Some(p) => p.clone(),
        None => {
            let csv = wsmap_sweep::run::default_output(&args.sweep);
            match shard {
                Some(s) => crate::shard::shard_path(&csv, s).with_extension(""),
                None => csv.with_extension(""),
            }
        }
    };
    let (out, mcap) = (with_ext(&stem, ".csv"), with_ext(&stem, ".mcap"));
    if let Some(dir) = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.exists())
    {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: out.clone(),
            source,
        })?;
    }
    // An earlier run of the same sweep into the same output: its designs are not evaluated
    // again (a changed sweep is refused).
    let resume = if args.fresh {
        Vec::new()
    } else {
        wsmap_sweep::table::previous_rows(&sweep, &out, &mcap, shard).map_err(CliError::Sweep)?
    };
    // Checked before hours of designs: the path must be writable.
    let file = Output::open(Some(&out))?;
    watch_signals();
    let resumed = resume.len();
    let opts = SweepOptions {
        threads: args.threads,
        shard,
        resume,
    };
    if resumed > 0 && !args.quiet {
        errln!(
            "wsmap: resuming {}: {resumed} design evaluations done before are kept",
            out.display()
        );
    }
    if !(args.checkpoint.is_finite() && args.checkpoint >= 0.0) {
        return Err(CliError::Usage(format!(
            "--checkpoint {}: give the seconds between saves (0: only at the end)",
            args.checkpoint
        )));
    }
    let save_opts = SweepOptions {
        resume: Vec::new(),
        ..opts.clone()
    };
    let mut save = |rows: &[wsmap_sweep::Row]| save_table(&sweep, rows, &stem, &save_opts);
    let checkpoint = (args.checkpoint > 0.0).then(|| wsmap_sweep::Checkpoint {
        every: std::time::Duration::from_secs_f64(args.checkpoint),
        save: &mut save,
    });
    let mut progress = Progress::new(args.quiet);
    let rows = wsmap_sweep::run_checkpointed(
        &sweep,
        &opts,
        &STOP,
        &mut |p| progress.update(p),
        checkpoint,
    )
    .map_err(CliError::Sweep)?;
    progress.finish();
    let complete = !STOP.load(Ordering::SeqCst);
    let opts = SweepOptions {
        resume: Vec::new(),
        ..opts
    };
    write_outputs(&sweep, &rows, complete, &stem, file, &opts, true)?;
    if STOP.load(Ordering::SeqCst) {
        return Err(CliError::Interrupted {
            path: out,
            signal: SIGNAL.load(Ordering::SeqCst),
        });
    }
    Ok(())
}

/// A checkpoint: the table of the designs done so far, as `OUT.csv` and then `OUT.mcap`
/// (complete = false, no maps), each written whole and renamed into place. Rows only ever
/// grow, in table order, so a kill between the two leaves a CSV whose first rows are the ones
/// the MCAP counts: resume takes those.
fn save_table(
    sweep: &Sweep,
    rows: &[wsmap_sweep::Row],
    stem: &Path,
    opts: &SweepOptions,
) -> Result<(), wsmap_sweep::SweepError> {
    let (out, mcap) = (with_ext(stem, ".csv"), with_ext(stem, ".mcap"));
    let fail = |e: String| wsmap_sweep::SweepError::Input {
        file: out.clone(),
        message: format!("cannot save the sweep's checkpoint: {e}"),
    };
    let mut file = Output::open(Some(&out)).map_err(|e| fail(e.to_string()))?;
    let csv = wsmap_sweep::run::to_csv(sweep, rows);
    std::io::Write::write_all(file.writer(), csv.as_bytes()).map_err(|e| fail(e.to_string()))?;
    file.commit().map_err(|e| fail(e.to_string()))?;
    wsmap_sweep::output::write_mcap(sweep, rows, false, &mcap, opts, &STOP)?;
    Ok(())
}

/// Keeps memory that a design frees for the next design instead of handing it back to the
/// system: each design's engine allocates its chunk buffers, maps and workspaces afresh, and
/// glibc's default trimming returned them every time, about 100 page faults a design (22,000
/// to 31,000 for 200 designs of 10⁴ configurations on one thread). What
/// `MALLOC_TOP_PAD_=64 MiB MALLOC_TRIM_THRESHOLD_=128 MiB` would set, set in process; glibc only.
pub(crate) fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes glibc's thresholds (called before the sweep's threads).
    unsafe {
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 128 << 20);
    }
}

/// `wsmap sweep SWEEP --bench`: `wsmap bench sweep SWEEP` on the given threads.
fn bench(args: &SweepArgs, sweep: &Sweep) -> Result<(), CliError> {
    crate::bench::sweep_bench(
        sweep,
        &[args.threads],
        args.bench_designs,
        args.bench_configurations,
    )
}

fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.to_path_buf().into_os_string();
    s.push(ext);
    PathBuf::from(s)
}

/// `wsmap merge` of sweep shards (recognised by the first input's metadata): the tables
/// concatenated in design order, ranked over every design, written as the unsharded sweep
/// writes them (`OUT.csv`, `OUT.mcap`, the pictures).
pub fn merge(
    inputs: &[PathBuf],
    out: Option<&Path>,
    partial: bool,
    quiet: bool,
) -> Result<(), CliError> {
    let merged = wsmap_sweep::merge::merge(inputs, partial).map_err(CliError::Sweep)?;
    let out = out.map_or_else(
        || crate::merge::default_output(&inputs[0]),
        Path::to_path_buf,
    );
    let stem = if out.extension().is_some_and(|e| e == "csv" || e == "mcap") {
        out.with_extension("")
    } else {
        out
    };
    let csv = with_ext(&stem, ".csv");
    if let Some(input) = inputs.iter().find(|p| {
        [&csv, &with_ext(&stem, ".mcap")].iter().any(|o| {
            crate::merge::same_file(p, o)
                || crate::merge::same_file(&wsmap_sweep::table::csv_beside(p), o)
        })
    }) {
        return Err(CliError::Usage(format!(
            "the output {} is one of the inputs or their tables ({}): give another -o",
            stem.display(),
            input.display()
        )));
    }
    let file = Output::open(Some(&csv))?;
    write_outputs(
        &merged.sweep,
        &merged.rows,
        merged.complete,
        &stem,
        file,
        &SweepOptions::default(),
        !quiet,
    )?;
    if quiet {
        return Ok(());
    }
    outln!(
        "merged {} of {} sweep shards: {} designs",
        inputs.len(),
        merged.shards,
        merged.rows.len()
    );
    if !merged.complete {
        if !merged.missing.is_empty() {
            let list: Vec<String> = merged.missing.iter().map(|k| k.to_string()).collect();
            outln!("  missing shards     {}", list.join(", "));
        }
        for p in &merged.incomplete {
            outln!("  interrupted        {}", p.display());
        }
        outln!("  (marked incomplete: complete = false)");
    }
    Ok(())
}

/// Writes `OUT.csv` (into `file`, opened on it), `OUT.mcap` and the pictures, and prints the
/// final stage's Pareto front.
fn write_outputs(
    sweep: &Sweep,
    rows: &[wsmap_sweep::Row],
    complete: bool,
    stem: &Path,
    mut file: Output,
    opts: &SweepOptions,
    print: bool,
) -> Result<(), CliError> {
    let (out, mcap) = (with_ext(stem, ".csv"), with_ext(stem, ".mcap"));
    let csv = wsmap_sweep::run::to_csv(sweep, rows);
    std::io::Write::write_all(file.writer(), csv.as_bytes()).map_err(|source| CliError::Write {
        path: out.clone(),
        source,
    })?;
    // The CSV first: a kill between the two leaves a CSV with at least the rows the MCAP
    // counts, which resume reads (see `save_table`).
    file.commit()?;
    wsmap_sweep::output::write_mcap(sweep, rows, complete, &mcap, opts, &STOP)
        .map_err(CliError::Sweep)?;
    let pngs = pictures(sweep, rows, stem)?;
    if !print {
        return Ok(());
    }
    let front = wsmap_sweep::run::front(sweep, rows);
    let names: Vec<&str> = sweep.parameters.iter().map(|p| p.name.as_str()).collect();
    let objs: Vec<&str> = sweep.objectives.iter().map(|o| o.index.as_str()).collect();
    let invalid = rows.iter().filter(|r| r.invalid.is_some()).count();
    outln!(
        "wsmap: {} design evaluations ({invalid} invalid); Pareto front of the last stage ({} designs):",
        rows.len(),
        front.len()
    );
    let mut header = format!("  {:>8}", "design");
    for n in names.iter().chain(&objs) {
        header.push_str(&format!(" {n:>16}"));
    }
    outln!("{header}");
    for r in &front {
        let mut line = format!("  {:>8}", r.design);
        for v in &r.values {
            line.push_str(&format!(" {:>16}", fmt_f64(*v)));
        }
        for o in &objs {
            let v = r.indices.get(*o).copied().unwrap_or(f64::NAN);
            line.push_str(&format!(" {:>16}", fmt_f64(v)));
        }
        outln!("{line}");
    }
    outln!("wrote {} and {}", out.display(), mcap.display());
    for png in pngs {
        outln!("wrote {}", png.display());
    }
    Ok(())
}

/// Designs done on a progress bar (terminal) or plain lines every 2 s (otherwise), with the
/// stage and its configurations per design; nothing with `--quiet`. As `wsmap run`.
struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    last: Instant,
    stage: Option<usize>,
}

impl Progress {
    fn new(quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = (!quiet && tty).then(|| {
            let b = ProgressBar::new(0);
            b.set_style(
                ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} designs  ETA {eta}")
                    .expect("valid template"),
            );
            b
        });
        Self {
            bar,
            plain: !quiet && !tty,
            last: Instant::now(),
            stage: None,
        }
    }

    fn update(&mut self, p: wsmap_sweep::Progress) {
        let configs = p
            .configurations
            .map_or("all configurations".to_owned(), |c| {
                format!("{c} configurations")
            });
        let label = format!("stage {}/{} ({configs} each)", p.stage + 1, p.stages);
        let new_stage = self.stage != Some(p.stage);
        self.stage = Some(p.stage);
        if let Some(b) = &self.bar {
            if new_stage {
                b.set_length(p.total);
                b.set_message(label);
                b.reset_eta();
            }
            b.set_position(p.done);
            if p.resumed {
                // Designs taken from the earlier run take no time: not in the ETA.
                b.reset_eta();
            }
        } else if self.plain
            && (new_stage || p.done == p.total || self.last.elapsed() >= Duration::from_secs(2))
        {
            self.last = Instant::now();
            errln!("wsmap: {label}: design {}/{}", p.done, p.total);
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// `OUT-designs.png` (two swept parameters, coloured by the first objective at the first
/// stage, the final front ringed) and `OUT-pareto.png` (the first two objectives of the final
/// stage, coloured by Pareto rank, the front ringed), where there are two of each.
fn pictures(
    sweep: &Sweep,
    rows: &[wsmap_sweep::Row],
    stem: &std::path::Path,
) -> Result<Vec<PathBuf>, CliError> {
    use wsmap_plot::{scatter, Point, Scatter};
    let mut out = Vec::new();
    let front: std::collections::BTreeSet<u64> = wsmap_sweep::run::front(sweep, rows)
        .iter()
        .map(|r| r.design)
        .collect();
    let name = |suffix: &str| {
        let mut s = stem.as_os_str().to_owned();
        s.push(suffix);
        PathBuf::from(s)
    };
    let obj0 = &sweep.objectives[0].index;
    if sweep.parameters.len() >= 2 {
        let pts: Vec<Point> = rows
            .iter()
            .filter(|r| r.stage == 0)
            .map(|r| Point {
                x: r.values[0],
                y: r.values[1],
                value: r.indices.get(obj0).copied(),
                highlight: front.contains(&r.design),
            })
            .collect();
        let path = name("-designs.png");
        let title = format!("{obj0} of each design (first stage)");
        scatter(
            &path,
            &Scatter {
                title: &title,
                x_label: &sweep.parameters[0].name,
                y_label: &sweep.parameters[1].name,
                value_label: obj0,
                highlight_label: "Pareto front (final stage)",
                points: &pts,
            },
        )
        .map_err(|e| crate::plot::plot_error(&path, e))?;
        out.push(path);
    }
    if sweep.objectives.len() >= 2 {
        let last = rows.iter().map(|r| r.stage).max().unwrap_or(0);
        let obj1 = &sweep.objectives[1].index;
        let pts: Vec<Point> = rows
            .iter()
            .filter(|r| r.stage == last && r.invalid.is_none())
            .map(|r| Point {
                x: r.indices.get(obj0).copied().unwrap_or(f64::NAN),
                y: r.indices.get(obj1).copied().unwrap_or(f64::NAN),
                value: r.rank.map(|k| k as f64),
                highlight: r.rank == Some(0),
            })
            .collect();
        let path = name("-pareto.png");
        scatter(
            &path,
            &Scatter {
                title: "objectives of the final stage (hollow: infeasible)",
                x_label: obj0,
                y_label: obj1,
                value_label: "Pareto rank",
                highlight_label: "front (rank 0)",
                points: &pts,
            },
        )
        .map_err(|e| crate::plot::plot_error(&path, e))?;
        out.push(path);
    }
    if let Some(h) = &sweep.heatmap {
        let path = name("-heatmap.png");
        if heatmap(sweep, rows, h, &path).map_err(|e| crate::plot::plot_error(&path, e))? {
            out.push(path);
        }
    }
    Ok(out)
}

/// The cells of one heatmap axis: for a grid, cells as wide as the smallest gap between its
/// values (at most 400), so that no two values share one and evenly spaced values have one
/// each, at its centre; otherwise `bins` equal bins over the values' range. Returns the outer
/// edges, the cell count and each value's cell.
fn axis_cells(values: &[f64], grid: bool, bins: usize) -> ((f64, f64), usize, Vec<usize>) {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo >= hi {
        let pad = if lo != 0.0 { lo.abs() * 0.05 } else { 0.5 };
        return ((lo - pad, lo + pad), 1, vec![0; values.len()]);
    }
    let mut distinct: Vec<f64> = values.to_vec();
    distinct.sort_by(f64::total_cmp);
    // Values a rounding apart (a derived parameter) are one grid point.
    let tol = (hi - lo) * 1e-9;
    distinct.dedup_by(|a, b| (*a - *b).abs() <= tol);
    if grid && distinct.len() <= 400 {
        // Cells one smallest gap wide: evenly spaced values get one cell each, at its centre;
        // unevenly spaced ones (a `values` list) still never share a cell.
        let gap = distinct
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        let k = (hi - lo) / gap;
        let m = if (k - k.round()).abs() < 1e-6 {
            k.round()
        } else {
            k.ceil()
        };
        let n = (m as usize + 1).min(400);
        let step = (hi - lo) / (n - 1) as f64;
        let cells = values
            .iter()
            .map(|v| (((v - lo) / step).round() as usize).min(n - 1))
            .collect();
        ((lo - step / 2.0, hi + step / 2.0), n, cells)
    } else {
        let cells = values
            .iter()
            .map(|v| (((v - lo) / (hi - lo) * bins as f64) as usize).min(bins - 1))
            .collect();
        ((lo, hi), bins, cells)
    }
}

/// `OUT-heatmap.png`: `h.index` of every design of the first stage (where every design is
/// evaluated) over parameters `h.x` and `h.y`; a cell several designs fall in (more than two
/// swept parameters, or binned sequence designs) shows the best of them (the larger, or the
/// smaller for a minimised objective). False where no design has both values.
fn heatmap(
    sweep: &Sweep,
    rows: &[wsmap_sweep::Row],
    h: &wsmap_sweep::spec::Heatmap,
    path: &Path,
) -> Result<bool, wsmap_plot::PlotError> {
    use wsmap_plot::{Cell, Mark, Raster};
    let first: Vec<&wsmap_sweep::Row> = rows
        .iter()
        .filter(|r| r.stage == 0 && r.values[h.x].is_finite() && r.values[h.y].is_finite())
        .collect();
    if first.is_empty() {
        return Ok(false);
    }
    let grid = sweep.designs == wsmap_sweep::spec::DesignKind::Grid;
    let bins = ((first.len() as f64).sqrt().ceil() as usize).clamp(1, 60);
    let xs: Vec<f64> = first.iter().map(|r| r.values[h.x]).collect();
    let ys: Vec<f64> = first.iter().map(|r| r.values[h.y]).collect();
    let (x_range, columns, cx) = axis_cells(&xs, grid, bins);
    let (y_range, nrows, cy) = axis_cells(&ys, grid, bins);
    let minimize = sweep
        .objectives
        .iter()
        .any(|o| o.index == h.index && !o.maximize);
    let mut cells = vec![Cell::Mark(Mark::Empty); columns * nrows];
    for (k, r) in first.iter().enumerate() {
        let at = cy[k] * columns + cx[k];
        let v = match (&r.invalid, r.indices.get(&h.index)) {
            (None, Some(&v)) => Cell::Value(v),
            _ => Cell::Mark(Mark::NotEvaluable),
        };
        let better = match (cells[at], v) {
            (Cell::Mark(_), _) => true,
            (Cell::Value(_), Cell::Mark(_)) => false,
            (Cell::Value(_), Cell::Value(b)) if b.is_nan() => false,
            (Cell::Value(a), Cell::Value(b)) => a.is_nan() || if minimize { b < a } else { b > a },
        };
        if better {
            cells[at] = v;
        }
    }
    let (xl, yl) = (&sweep.parameters[h.x].name, &sweep.parameters[h.y].name);
    let title = format!("{} over {xl} and {yl} (first stage)", h.index);
    let notes = [("wsmap:sweep", sweep.file.display().to_string())];
    wsmap_plot::heatmap(
        path,
        &Raster {
            title: &title,
            x_label: xl,
            y_label: yl,
            value_label: &h.index,
            x_range,
            y_range,
            columns,
            rows: nrows,
            cells: &cells,
            equal_aspect: false,
            notes: &notes,
        },
    )?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::axis_cells;

    #[test]
    fn grid_axes_give_every_value_its_own_cell() {
        // Evenly spaced (as a derived parameter computes them): one cell each, centred.
        let v: Vec<f64> = (0..13).map(|i| 1.8 - (0.3 + 0.1 * i as f64)).collect();
        let ((lo, hi), n, cells) = axis_cells(&v, true, 4);
        assert_eq!(n, 13);
        assert!(
            (lo - 0.25).abs() < 1e-12 && (hi - 1.55).abs() < 1e-12,
            "{lo} {hi}"
        );
        let mut sorted = cells.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 13);
        // Unevenly spaced values never share a cell, and sit where their value is.
        let v = [1.0, 2.0, 10.0, 2.0];
        let ((lo, hi), n, cells) = axis_cells(&v, true, 4);
        assert_eq!((n, cells.clone()), (10, vec![0, 1, 9, 1]));
        for (x, c) in v.iter().zip(&cells) {
            let w = (hi - lo) / n as f64;
            assert!(*x >= lo + w * *c as f64 && *x < lo + w * (*c + 1) as f64);
        }
        // One value: one cell around it.
        let (_, n, _) = axis_cells(&[0.5, 0.5], true, 4);
        assert_eq!(n, 1);
    }
}
