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
    let sweep_text = std::fs::read_to_string(&args.sweep).unwrap_or_default();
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
    wsmap_sweep::output::write_mcap(&sweep, &sweep_text, &rows, complete, &mcap, &opts, &STOP)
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
    if STOP.load(Ordering::SeqCst) {
        return Err(CliError::Interrupted {
            path: out,
            signal: SIGNAL.load(Ordering::SeqCst),
        });
    }
    Ok(())
}
