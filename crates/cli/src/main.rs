//! `wsmap`: manipulability and singularity maps of robot mechanisms.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[macro_use]
mod output;
mod bench;
mod bench_svd;
mod error;
mod eval;
mod inspect;
mod merge;
mod near_singular;
mod plot;
mod run;
mod shard;
mod sweep;

pub use error::CliError;

#[derive(Parser)]
#[command(
    name = "wsmap",
    version,
    about = "Manipulability and singularity maps of general constrained mechanisms"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate the configurations listed in a CSV file and print one row of results per configuration.
    Eval(eval::EvalArgs),
    /// Run a map job (or, without a job file, the built-in UR5 example) and write an MCAP file.
    Run(run::RunArgs),
    /// Print an MCAP file's summary, channels, message counts and the job it came from.
    Inspect(inspect::InspectArgs),
    /// Merge the shard files of one job (`run --shard K/N`) into the file of one run.
    Merge(merge::MergeArgs),
    /// Sweep a mechanism's dimensions and rank the designs by whole-workspace quality.
    Sweep(sweep::SweepArgs),
    /// Draw PNG heatmaps of an MCAP file's slices and voxel-map projections.
    Plot(plot::PlotArgs),
    /// Measure map-job throughput (`wsmap bench`) or compare SVD backends (`wsmap bench svd`).
    Bench(bench::BenchArgs),
}

fn main() -> ExitCode {
    // Like other Unix tools, end quietly when the reader of stdout goes away (`wsmap inspect F |
    // head`); Rust ignores SIGPIPE, so the next print would panic instead.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => eval::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Inspect(args) => inspect::run(&args),
        Command::Merge(args) => merge::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Plot(args) => plot::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of standard output went away (SIGPIPE ignored by whoever started us):
        // end quietly, with the status a shell shows for SIGPIPE.
        Err(CliError::Stdout(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            ExitCode::from(141)
        }
        Err(e) => {
            errln!("wsmap: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// The CPU's model name (Linux `/proc/cpuinfo`), for reports: speed figures mean little without
/// it (this project's machines are AVX-512 Xeons and AVX2-only EPYCs alike).
pub(crate) fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| format!("{} CPU", std::env::consts::ARCH))
}
