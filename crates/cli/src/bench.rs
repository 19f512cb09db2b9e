//! `wsmap bench`: map-job throughput (1 and all threads, maps only and with `--raw`) and the
//! share of time outside the SVD; `wsmap bench svd`: the SVD backend comparison; `wsmap bench
//! sweep`: a sweep's designs × configurations per second beside the map job's rate.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use wsmap_engine::bench::{svd_share, throughput};
use wsmap_engine::{Job, RunOptions};
use wsmap_svd::{Arch, Isa};

use crate::CliError;

use crate::run::{BUILTIN_JOB, BUILTIN_MECHANISM};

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
    /// Compare SVD backends: ns per matrix, matrices/s, accuracy; for the batched kernel also
    /// its flop rate and fraction of the core's FMA peak (measured in the same run).
    Svd(crate::bench_svd::SvdBenchArgs),
    /// A sweep's throughput: designs × configurations per second at a fixed number of
    /// configurations per design, beside the rate of a map job over as many configurations
    /// (the sweep's job on its base mechanism) on the same threads in the same run, and the
    /// cost of building one design's model.
    Sweep(SweepBenchArgs),
}

/// The sweep `wsmap bench sweep` measures when none is given.
const DEFAULT_SWEEP: &str = "data/sweeps/ur5_links.toml";

#[derive(Args, Debug)]
pub struct SweepBenchArgs {
    /// Sweep file (default: data/sweeps/ur5_links.toml, from the repository's root).
    pub sweep: Option<PathBuf>,
    /// Designs to evaluate (the sweep's first; all if it has fewer).
    #[arg(long, default_value_t = 50)]
    pub designs: u64,
    /// Configurations per design.
    #[arg(long, default_value_t = 10_000)]
    pub configurations: u64,
    /// Thread counts to measure (default: 1 and all cores; 0: all cores).
    #[arg(long, value_delimiter = ',')]
    pub threads: Vec<usize>,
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
    /// Instruction sets of the lane passes (kinematics, batched SVD, measures) to measure side
    /// by side: avx512, avx2, neon, portable, or `all` (every one this CPU runs). Default: the
    /// CPU's widest.
    #[arg(long, value_delimiter = ',')]
    pub isa: Vec<String>,
}

/// The `--isa` list as instruction sets this CPU runs.
pub(crate) fn parse_isas(names: &[String]) -> Result<Vec<Arch>, CliError> {
    if names.is_empty() {
        return Ok(vec![Arch::detect()]);
    }
    let available = || {
        Isa::available()
            .iter()
            .map(|i| i.name())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = Vec::new();
    for name in names {
        if name == "all" {
            out.extend(Isa::available().into_iter().filter_map(Arch::new));
            continue;
        }
        let isa = Isa::from_name(name).ok_or_else(|| {
            CliError::Usage(format!(
                "--isa {name}: unknown instruction set (known: avx512, avx2, neon, portable, all; \
                 this CPU runs {})",
                available()
            ))
        })?;
        let arch = Arch::new(isa).ok_or_else(|| {
            CliError::Usage(format!(
                "--isa {name}: this CPU lacks it (it runs {})",
                available()
            ))
        })?;
        out.push(arch);
    }
    out.dedup();
    Ok(out)
}

pub fn run(args: &BenchArgs) -> Result<(), CliError> {
    match &args.command {
        Some(BenchCommand::Svd(a)) => crate::bench_svd::run(a),
        Some(BenchCommand::Sweep(a)) => run_sweep(a),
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
            let f = Path::new(wsmap_engine::builtin::JOB_FILE);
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
    let arches = parse_isas(&args.isa)?;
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
    let mut rows = Vec::new();
    for &arch in &arches {
        let opts = RunOptions {
            arch: Some(arch),
            ..base.clone()
        };
        match throughput(&job, &job_file, &text, &opts, &threads, &scratch) {
            Ok(r) => rows.extend(r.into_iter().map(|r| (arch, r))),
            Err(e) => {
                let _ = std::fs::remove_dir_all(&scratch);
                return Err(e.into());
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    let svd_name = args.svd.clone().unwrap_or_else(|| job.svd.clone());
    outln!(
        "map job {} ({} configurations per run, SVD backend {svd_name}; {})",
        job_file.display(),
        rows[0].1.configurations,
        crate::cpu_name()
    );
    outln!(
        "{:>9} {:>8} {:>6} {:>14} {:>10}",
        "isa",
        "threads",
        "raw",
        "configs/s",
        "seconds"
    );
    for (arch, r) in &rows {
        outln!(
            "{:>9} {:>8} {:>6} {:>14.0} {:>10.3}",
            arch.isa().name(),
            r.threads,
            r.raw,
            r.rate(),
            r.seconds
        );
    }
    for &arch in &arches {
        let opts = RunOptions {
            arch: Some(arch),
            ..base.clone()
        };
        match svd_share(&job, &job_file, &opts, 20_000)? {
            Some(s) => outln!(
                "{}: per configuration on 1 thread: {:.0} ns total, {:.0} ns in the SVD: {:.1}% outside the SVD",
                arch.isa().name(),
                s.total_ns,
                s.svd_ns,
                100.0 * s.outside_fraction()
            ),
            None => outln!("share outside the SVD: measured for serial arms only"),
        }
    }
    Ok(())
}

fn run_sweep(args: &SweepBenchArgs) -> Result<(), CliError> {
    let file = args
        .sweep
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SWEEP));
    if args.sweep.is_none() && !file.exists() {
        return Err(CliError::Usage(format!(
            "bench sweep: no sweep file given and {DEFAULT_SWEEP} is not here: give one, or run from the repository's root"
        )));
    }
    let sweep = wsmap_sweep::Sweep::load(&file).map_err(CliError::Sweep)?;
    let threads: Vec<Option<usize>> = if args.threads.is_empty() {
        vec![Some(1), Some(0)]
    } else {
        args.threads.iter().copied().map(Some).collect()
    };
    sweep_bench(&sweep, &threads, args.designs, args.configurations)
}

/// Measures `sweep` on each thread count (`None`: the job's) and prints, for each, the sweep's
/// rate, the map job's over as many configurations and the model-building cost per design
/// (`wsmap bench sweep` and `wsmap sweep --bench`).
pub(crate) fn sweep_bench(
    sweep: &wsmap_sweep::Sweep,
    threads: &[Option<usize>],
    designs: u64,
    configurations: u64,
) -> Result<(), CliError> {
    crate::sweep::keep_freed_memory();
    let mut results = Vec::new();
    for &t in threads {
        let n = wsmap_engine::run::resolve_threads(&sweep.job_file, t, sweep.job.threads)
            .map_err(CliError::Engine)?;
        let opts = wsmap_sweep::SweepOptions {
            threads: t,
            ..wsmap_sweep::SweepOptions::default()
        };
        let b =
            wsmap_sweep::bench::bench(sweep, &opts, configurations, designs, &std::env::temp_dir())
                .map_err(CliError::Sweep)?;
        results.push((n, b));
    }
    let counts: Vec<String> = results.iter().map(|(n, _)| n.to_string()).collect();
    let b0 = &results[0].1;
    outln!(
        "sweep {} ({} designs × {} configurations, {} {}; {})",
        sweep.file.display(),
        b0.designs,
        b0.configurations_per_design,
        counts.join(" and "),
        if counts.len() == 1 && results[0].0 == 1 {
            "thread"
        } else {
            "threads"
        },
        crate::cpu_name()
    );
    for (n, b) in &results {
        if results.len() > 1 {
            outln!("{}:", crate::output::counted(*n, "thread", "threads"));
        }
        outln!(
            "  sweep      {:>12.0} designs × configurations/s  ({:.3} s, {:.2} ms per design; {:.2}× the map job's rate)",
            b.sweep_rate(),
            b.sweep_seconds,
            1e3 * b.sweep_seconds / b.designs as f64,
            b.sweep_rate() / b.map_rate().max(1e-12)
        );
        outln!(
            "  map job    {:>12.0} configurations/s            ({:.3} s for {} configurations, MCAP written)",
            b.map_rate(),
            b.map_seconds,
            b.map_configurations
        );
        outln!(
            "  model      {:>12.3} ms to build one design ({:.1}% of a design's time)",
            1e3 * b.build_seconds_per_design(),
            100.0 * b.build_seconds / b.sweep_seconds.max(1e-12)
        );
    }
    Ok(())
}

#[cfg(test)]
mod isa_tests {
    use super::*;

    #[test]
    fn isa_lists_resolve_to_paths_this_cpu_runs_or_say_why_not() {
        assert_eq!(parse_isas(&[]).unwrap(), vec![Arch::detect()]);
        let all = parse_isas(&["all".to_string()]).unwrap();
        assert_eq!(all.len(), Isa::available().len());
        assert!(all.contains(&Arch::portable()));
        let twice = parse_isas(&["portable".into(), "portable".into()]).unwrap();
        assert_eq!(twice, vec![Arch::portable()]);
        let e = parse_isas(&["sse9".to_string()]).unwrap_err().to_string();
        assert!(e.contains("--isa sse9") && e.contains("unknown"), "{e}");
        for isa in Isa::ALL.into_iter().filter(|i| !i.is_available()) {
            let e = parse_isas(&[isa.name().to_string()])
                .unwrap_err()
                .to_string();
            assert!(e.contains("lacks"), "{e}");
        }
    }
}
