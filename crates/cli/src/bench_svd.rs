//! `wsmap bench svd [--sizes 3x3,6x6,6x7,36x42] [--backends …] [--accuracy]`: ns per matrix on
//! 1 thread and on all threads, matrices/s, max relative error on random and graded matrices;
//! written as a table on stdout and as CSV and JSON files. `--accuracy` adds the full harness:
//! every matrix family at each size and robot Jacobians near their singularities.

use std::path::PathBuf;

use clap::Args;
use wsmap_svd_bench::harness::{self, Family, Suite};
use wsmap_svd_bench::{default_backends, BenchOptions};

use crate::CliError;

#[derive(Args, Debug)]
pub struct SvdBenchArgs {
    /// Matrix sizes, `MxN` separated by commas.
    #[arg(long, default_value = "3x3,6x6,6x7,36x42", value_delimiter = ',', value_parser = parse_size)]
    pub sizes: Vec<(usize, usize)>,
    /// Backends to compare, by name (default: every one compiled in): faer, jacobi, nalgebra,
    /// gram, lapack-dgesdd and lapack-dgesvd (only in a build with `--features
    /// wsmap-svd/lapack`), jacobi-batch (the batched Jacobi on this CPU's widest SIMD);
    /// also jacobi-batch-avx512, jacobi-batch-avx2, jacobi-batch-neon and jacobi-batch-portable
    /// (the batch forced onto one instruction set, not run by default; on a CPU without it the
    /// rows get a note).
    #[arg(long, value_delimiter = ',')]
    pub backends: Vec<String>,
    /// Also run the batch forced onto each of these instruction sets, side by side: avx512,
    /// avx2, neon, portable, or `all` (every one this CPU runs); adds the `jacobi-batch-<isa>`
    /// rows.
    #[arg(long, value_delimiter = ',')]
    pub isa: Vec<String>,
    /// Longer measurements (about 2 s per cell instead of 0.2 s).
    #[arg(long)]
    pub long: bool,
    /// Where to write the CSV and JSON reports (`<out>.csv`, `<out>.json`; with `--accuracy`
    /// also `<out>-accuracy.csv`, `<out>-accuracy.json`).
    #[arg(long, default_value = "wsmap-out/bench-svd")]
    pub out: PathBuf,
    /// Also run the accuracy harness: per backend, every matrix family at each size (random,
    /// graded, clustered, rank-deficient, row-, column- and two-sided-scaled) and the task
    /// Jacobians of the UR5, Puma 560, planar 2R, planar 3R, Panda and iiwa 14 arms at
    /// 1e-2 … 1e-8 rad from a singularity; max relative error of every σ and of σ_min
    /// against double-double references.
    #[arg(long)]
    pub accuracy: bool,
}

/// Matrices per generated family and size, and singular crossings per robot, in the harness.
const ACCURACY_CASES: usize = 8;
const ROBOT_CROSSINGS: usize = 4;

fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (m, n) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size `{s}`: expected MxN, e.g. 6x7"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<usize>()
            .ok()
            .filter(|&x| x > 0)
            .ok_or_else(|| format!("size `{s}`: `{v}` is not a positive integer"))
    };
    Ok((p(m)?, p(n)?))
}

pub fn run(args: &SvdBenchArgs) -> Result<(), CliError> {
    let mut names: Vec<&str> = if args.backends.is_empty() {
        default_backends()
    } else {
        args.backends.iter().map(String::as_str).collect()
    };
    if !args.isa.is_empty() {
        for arch in crate::bench::parse_isas(&args.isa)? {
            let i = wsmap_svd::Isa::ALL.iter().position(|&i| i == arch.isa());
            let name = wsmap_svd::BatchJacobi::ISA_NAMES[i.expect("every Isa has a name")];
            if !names.contains(&name) {
                names.push(name);
            }
        }
    }
    let opts = if args.long {
        BenchOptions::long()
    } else {
        BenchOptions::default()
    };
    let report = wsmap_svd_bench::run(&args.sizes, &names, &opts)
        .map_err(|e| CliError::Usage(format!("wsmap bench svd: {e}")))?;
    crate::output::stdout_text(&report.to_table())?;
    outln!("{}", crate::cpu_name());
    flop_rates(&report.rows)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let mut files = vec![
        (args.out.with_extension("csv"), report.to_csv()),
        (args.out.with_extension("json"), report.to_json()),
    ];
    if args.accuracy {
        let mut suite = Suite::generated(&args.sizes, &Family::GENERATED, ACCURACY_CASES, 1);
        crate::near_singular::push_robot_cases(&mut suite, ROBOT_CROSSINGS, 1)
            .map_err(|e| CliError::Usage(format!("wsmap bench svd --accuracy: {e}")))?;
        let rows = harness::evaluate(&suite, &names)
            .map_err(|e| CliError::Usage(format!("wsmap bench svd: {e}")))?;
        outln!("");
        crate::output::stdout_text(&harness::accuracy_table(&rows))?;
        outln!(
            "max relative error of every σ and of σ_min vs double-double references; \
             a zero reference σ is measured against σ_max"
        );
        let mut stem = args.out.file_name().unwrap_or_default().to_os_string();
        stem.push("-accuracy");
        let base = args.out.with_file_name(stem);
        files.push((base.with_extension("csv"), harness::accuracy_csv(&rows)));
        files.push((base.with_extension("json"), harness::accuracy_json(&rows)));
    }
    for (path, text) in files {
        std::fs::write(&path, text).map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
        errln!("wsmap: wrote {}", path.display());
    }
    Ok(())
}

/// For each batched row: the kernel's flops per matrix (counted on Gaussian inputs), the rate
/// they give at the row's time, and its fraction of the core's FMA peak measured now.
fn flop_rates(rows: &[wsmap_svd_bench::Row]) -> Result<(), CliError> {
    let mut peaks: Vec<(wsmap_svd::Isa, f64)> = Vec::new();
    for row in rows.iter().filter(|r| r.note.is_none()) {
        let Some(batch) = wsmap_svd::resolve(&row.backend)
            .ok()
            .and_then(|b| b.batch())
        else {
            continue;
        };
        let Ok(mut ws) = batch.workspace(row.m, row.n, false) else {
            continue;
        };
        let mut rng = harness::Rng::new(1);
        for l in 0..ws.lanes() {
            let _ = ws.set_lane(l, rng.gaussian(row.m, row.n).as_ref());
        }
        let Ok((f64_flops, f32_flops)) = ws.count_flops(ws.lanes()) else {
            continue;
        };
        let isa = batch.isa();
        let peak = match peaks.iter().find(|(i, _)| *i == isa) {
            Some(&(_, p)) => p,
            None => {
                let p = wsmap_svd::fma_peak(wsmap_svd::Arch::new(isa).expect("available"), 0.2);
                peaks.push((isa, p));
                p
            }
        };
        let per_matrix = f64_flops as f64 / ws.lanes() as f64;
        let rate = per_matrix / row.ns_1t * 1e9;
        let of_peak = if isa == wsmap_svd::Isa::Portable {
            // Baseline x86-64 has no FMA instruction: `mul_add` is a library routine there,
            // so that "peak" is no yardstick.
            "no FMA instructions on this path".to_string()
        } else {
            format!(
                "{:.1}% of this core's {} FMA peak ({:.1} GFLOP/s, measured now)",
                100.0 * rate / peak,
                isa.name(),
                peak * 1e-9
            )
        };
        outln!(
            "{} {}x{}: {:.0} f64 flops per matrix (counted; FMA = 2, and {:.0} in f32), \
             {:.2} GFLOP/s on 1 thread = {of_peak}",
            row.backend,
            row.m,
            row.n,
            per_matrix,
            f32_flops as f64 / ws.lanes() as f64,
            rate * 1e-9,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The help as `wsmap bench svd --help` prints it.
    fn help() -> String {
        let mut cmd = SvdBenchArgs::augment_args(clap::Command::new("svd"));
        cmd.render_long_help().to_string()
    }

    #[test]
    fn help_lists_every_arm_and_backend_it_runs() {
        // Words wrap: compare with whitespace collapsed.
        let help = help().split_whitespace().collect::<Vec<_>>().join(" ");
        for arm in crate::near_singular::arm_names() {
            assert!(help.contains(arm), "arm {arm} missing from\n{help}");
        }
        for family in Family::GENERATED {
            let word = family.name().split('-').next().unwrap();
            assert!(
                help.contains(word),
                "family {} missing from\n{help}",
                family.name()
            );
        }
        let mut names = wsmap_svd::names();
        names.extend(wsmap_svd::BatchJacobi::ISA_NAMES);
        names.extend(["lapack-dgesdd", "lapack-dgesvd"]);
        for name in names {
            assert!(help.contains(name), "backend {name} missing from\n{help}");
        }
    }
}
