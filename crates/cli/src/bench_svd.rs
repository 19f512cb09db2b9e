//! `wsmap bench svd [--sizes 3x3,6x6,6x7,36x42] [--backends …]`: ns per matrix on 1 thread and
//! on all threads, matrices/s, max relative error on random and graded matrices; written as
//! a table on stdout and as CSV and JSON files.

use std::path::PathBuf;

use clap::Args;
use wsmap_svd::bench::{known_names, BenchOptions};

use crate::CliError;

#[derive(Args, Debug)]
pub struct SvdBenchArgs {
    /// Matrix sizes, `MxN` separated by commas.
    #[arg(long, default_value = "3x3,6x6,6x7,36x42", value_delimiter = ',', value_parser = parse_size)]
    pub sizes: Vec<(usize, usize)>,
    /// Backends to compare (default: all compiled in).
    #[arg(long, value_delimiter = ',')]
    pub backends: Vec<String>,
    /// Longer measurements (about 2 s per cell instead of 0.2 s).
    #[arg(long)]
    pub long: bool,
    /// Where to write the CSV and JSON reports (`<out>.csv`, `<out>.json`).
    #[arg(long, default_value = "wsmap-out/bench-svd")]
    pub out: PathBuf,
}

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
    let names: Vec<&str> = if args.backends.is_empty() {
        known_names()
    } else {
        args.backends.iter().map(String::as_str).collect()
    };
    let opts = if args.long {
        BenchOptions::long()
    } else {
        BenchOptions::default()
    };
    let report = wsmap_svd::bench::run(&args.sizes, &names, &opts)
        .map_err(|e| CliError::Usage(format!("wsmap bench svd: {e}")))?;
    print!("{}", report.to_table());
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    for (ext, text) in [("csv", report.to_csv()), ("json", report.to_json())] {
        let path = args.out.with_extension(ext);
        std::fs::write(&path, text).map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
        eprintln!("wsmap: wrote {}", path.display());
    }
    Ok(())
}
