//! `wsmap bench`: map-job throughput (1 and all threads, maps only and with `--raw`) and the
//! share of time outside the SVD; `wsmap bench svd`: the SVD backend comparison.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use wsmap_engine::bench::{svd_share, throughput};
use wsmap_engine::{Job, RunOptions};

use crate::CliError;

const BUILTIN_JOB: &str = include_str!("../../../data/jobs/ur5.toml");
const BUILTIN_MECHANISM: &str = include_str!("../../../data/robots/ur5.toml");

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub command: Option<BenchCommand>,
    #[command(flatten)]
    pub map: MapBenchArgs,
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Compare SVD backends: ns per matrix, matrices/s, accuracy.
    Svd(crate::bench_svd::SvdBenchArgs),
}

#[derive(Args, Debug)]
pub struct MapBenchArgs {
    /// Job to measure (default: the built-in UR5 map job).
    #[arg(long)]
    pub job: Option<PathBuf>,
    /// Configurations per run (default: the job's sampler size).
    #[arg(long)]
    pub count: Option<u64>,
    /// Thread counts to measure (default: 1 and all cores).
    #[arg(long, value_delimiter = ',')]
    pub threads: Vec<usize>,
    /// SVD backend (overrides the job's).
    #[arg(long)]
    pub svd: Option<String>,
}

pub fn run(args: &BenchArgs) -> Result<(), CliError> {
    match &args.command {
        Some(BenchCommand::Svd(a)) => crate::bench_svd::run(a),
        None => run_map(&args.map),
    }
}

fn run_map(args: &MapBenchArgs) -> Result<(), CliError> {
    // As for `wsmap run`: a command-line backend's error names the flag, not the job's field.
    if let Some(name) = &args.svd {
        wsmap_svd::resolve(name).map_err(|e| CliError::Usage(format!("--svd {name}: {e}")))?;
    }
    let (mut job, job_file, text, builtin) = match &args.job {
        Some(p) => {
            let (job, text) = Job::load(p)?;
            (job, p.clone(), text, false)
        }
        None => {
            let f = Path::new("data/jobs/ur5.toml");
            (
                Job::from_str(BUILTIN_JOB, f)?,
                f.to_path_buf(),
                BUILTIN_JOB.to_string(),
                true,
            )
        }
    };
    if let Some(n) = args.count {
        job.sampler.count = Some(n);
    }
    job.maps.slices.clear(); // the slices are a separate, fixed-size pass: not part of the rate
    let base = RunOptions {
        svd: args.svd.clone(),
        mechanism_text: builtin.then_some(BUILTIN_MECHANISM),
        ..RunOptions::default()
    };
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = if args.threads.is_empty() {
        vec![1, all]
    } else {
        args.threads.clone()
    };
    let scratch = std::env::temp_dir().join(format!("wsmap-bench-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).map_err(|source| CliError::Write {
        path: scratch.clone(),
        source,
    })?;
    let rows = throughput(&job, &job_file, &text, &base, &threads, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    let rows = rows?;
    let svd_name = args.svd.clone().unwrap_or_else(|| job.svd.clone());
    println!(
        "map job {} ({} configurations per run, SVD backend {svd_name})",
        job_file.display(),
        rows[0].configurations
    );
    println!(
        "{:>8} {:>6} {:>14} {:>10}",
        "threads", "raw", "configs/s", "seconds"
    );
    for r in &rows {
        println!(
            "{:>8} {:>6} {:>14.0} {:>10.3}",
            r.threads,
            r.raw,
            r.rate(),
            r.seconds
        );
    }
    match svd_share(&job, &job_file, &base, 20_000)? {
        Some(s) => println!(
            "per configuration on 1 thread: {:.0} ns total, {:.0} ns in the SVD: {:.1}% outside the SVD",
            s.total_ns,
            s.svd_ns,
            100.0 * s.outside_fraction()
        ),
        None => println!("share outside the SVD: measured for serial arms only"),
    }
    Ok(())
}
