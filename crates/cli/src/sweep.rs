//! `wsmap sweep SWEEP.toml [-o OUT] [--shard K/N] [--threads N] [--quiet]`: design-space
//! exploration (docs/sweep.md).

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use clap::Args;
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
}

pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    let sweep = Sweep::load(&args.sweep).map_err(CliError::Sweep)?;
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
    let with_ext = |ext: &str| {
        let mut s = stem.clone().into_os_string();
        s.push(ext);
        PathBuf::from(s)
    };
    let (out, mcap) = (with_ext(".csv"), with_ext(".mcap"));
    if let Some(dir) = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.exists())
    {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: out.clone(),
            source,
        })?;
    }
    // Checked before hours of designs: the path must be writable.
    let mut file = Output::open(Some(&out))?;
    watch_signals();
    let opts = SweepOptions {
        threads: args.threads,
        shard,
    };
    let quiet = args.quiet;
    let rows = wsmap_sweep::run(&sweep, &opts, &STOP, &mut |done, total| {
        if !quiet && (done == total || done % 10 == 0) {
            errln!("wsmap: design {done}/{total}");
        }
    })
    .map_err(CliError::Sweep)?;
    let csv = wsmap_sweep::run::to_csv(&sweep, &rows);
    std::io::Write::write_all(file.writer(), csv.as_bytes()).map_err(|source| CliError::Write {
        path: out.clone(),
        source,
    })?;
    let complete = !STOP.load(Ordering::SeqCst);
    wsmap_sweep::output::write_mcap(&sweep, &rows, complete, &mcap, &opts, &STOP)
        .map_err(CliError::Sweep)?;
    file.commit()?;

    let front = wsmap_sweep::run::front(&sweep, &rows);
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
    for png in pictures(&sweep, &rows, &stem)? {
        outln!("wrote {}", png.display());
    }
    if STOP.load(Ordering::SeqCst) {
        return Err(CliError::Interrupted {
            path: out,
            signal: SIGNAL.load(Ordering::SeqCst),
        });
    }
    Ok(())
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
    let plot_err = |e: wsmap_plot::PlotError| CliError::Usage(e.to_string());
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
        .map_err(plot_err)?;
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
        .map_err(plot_err)?;
        out.push(path);
    }
    Ok(out)
}
