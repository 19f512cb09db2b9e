//! `wsmap merge SHARD.mcap… [-o OUT.mcap] [--partial]`: the shard files of one job back into
//! the file of one run (see `wsmap_engine::merge`).

use std::path::{Path, PathBuf};

use clap::Args;

use crate::output::{program, shell_word};
use crate::CliError;

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard files of one job (`wsmap run JOB --shard K/N`), in any order.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output MCAP file (default: the first input's name without `.shard-K-of-N`, beside it).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Merge what there is: shards may be missing or interrupted; the result is marked
    /// complete = false.
    #[arg(long)]
    pub partial: bool,
    /// Print only errors.
    #[arg(short, long)]
    pub quiet: bool,
}

/// `dir/ur5.shard-3-of-8.mcap` → `dir/ur5.mcap`; other names gain `.merged`.
pub(crate) fn default_output(first: &Path) -> PathBuf {
    let name = first
        .file_name()
        .map_or("wsmap.mcap".into(), |n| n.to_string_lossy().into_owned());
    let stem = name.strip_suffix(".mcap").unwrap_or(&name);
    let merged = match stem.rfind(".shard-") {
        Some(i) => format!("{}.mcap", &stem[..i]),
        None => format!("{stem}.merged.mcap"),
    };
    first.with_file_name(merged)
}

pub fn run(args: &MergeArgs) -> Result<(), CliError> {
    // Sweep shards (`wsmap sweep --shard`) merge as tables.
    if wsmap_sweep::table::is_sweep_output(&args.inputs[0]) {
        return crate::sweep::merge(&args.inputs, args.out.as_deref(), args.partial, args.quiet);
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_output(&args.inputs[0]));
    if let Some(input) = args.inputs.iter().find(|p| same_file(p, &out)) {
        return Err(CliError::Usage(format!(
            "the output {} is one of the inputs ({}): give another -o",
            out.display(),
            input.display()
        )));
    }
    let report =
        wsmap_engine::merge::merge(&args.inputs, &out, args.partial).map_err(CliError::Engine)?;
    if args.quiet {
        return Ok(());
    }
    outln!(
        "merged {} of {} shards: {} configurations",
        args.inputs.len(),
        report.shards,
        report.configurations
    );
    for k in [
        "gci",
        "mean_yoshikawa",
        "fraction_singular",
        "voxels",
        "workspace_volume",
    ] {
        if let Some(v) = report.summary.get(k) {
            outln!("  {k:<18} {v}");
        }
    }
    if report.raw_chunks_copied + report.raw_batches_written > 0 {
        outln!(
            "  raw records        {} chunks copied as they are, {} batches written",
            report.raw_chunks_copied,
            report.raw_batches_written
        );
    }
    if !report.complete {
        if !report.missing.is_empty() {
            let list: Vec<String> = report.missing.iter().map(|k| k.to_string()).collect();
            outln!("  missing shards     {}", list.join(", "));
        }
        for p in &report.incomplete {
            outln!("  interrupted        {}", p.display());
        }
        outln!("  (marked incomplete: complete = false)");
    }
    outln!("wrote {}", report.path.display());
    outln!(
        "  `{} inspect {}` shows it",
        program(),
        shell_word(&report.path.to_string_lossy())
    );
    Ok(())
}

/// Whether `a` and `b` name the same existing file.
pub(crate) fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::default_output;
    use std::path::Path;

    #[test]
    fn default_names_drop_the_shard() {
        assert_eq!(
            default_output(Path::new("out/ur5.shard-3-of-8.mcap")),
            Path::new("out/ur5.mcap")
        );
        assert_eq!(
            default_output(Path::new("a.mcap")),
            Path::new("a.merged.mcap")
        );
    }
}
