//! Side-by-side SVD backend comparison through `wsmap_svd_bench` (the runner behind
//! `wsmap bench svd`), as a plain binary:
//!
//! ```text
//! cargo bench -p wsmap-benches --bench svd_compare -- [--sizes 6x6,6x7] [--backends a,b]
//!     [--threads N] [--long] [--vectors] [--csv | --json] [--accuracy]
//! ```
//!
//! Defaults: sizes 3x3, 6x6, 6x7, 6x12; every backend plus `jacobi-batch`; 0.2 s per cell.
//! `--accuracy` also prints the full harness table (all matrix families).

use wsmap_svd::Vectors;
use wsmap_svd_bench::harness::{self, Family, Suite};
use wsmap_svd_bench::{self as bench, BenchOptions};

fn parse_sizes(s: &str) -> Vec<(usize, usize)> {
    s.split(',')
        .map(|t| {
            let (m, n) = t.split_once('x').expect("size like 6x7");
            (m.parse().expect("rows"), n.parse().expect("cols"))
        })
        .collect()
}

fn main() {
    let mut sizes = vec![(3, 3), (6, 6), (6, 7), (6, 12)];
    let mut backends: Vec<String> = bench::default_backends()
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut opts = BenchOptions::default();
    let mut format = "table";
    let mut accuracy = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--sizes" => sizes = parse_sizes(&args.next().expect("--sizes LIST")),
            "--backends" => {
                backends = args
                    .next()
                    .expect("--backends LIST")
                    .split(',')
                    .map(str::to_string)
                    .collect()
            }
            "--threads" => opts.threads = args.next().expect("N").parse().expect("N"),
            "--long" => {
                let t = opts.threads;
                opts = BenchOptions {
                    threads: t,
                    ..BenchOptions::long()
                }
            }
            "--vectors" => opts.vectors = Vectors::Thin,
            "--csv" => format = "csv",
            "--json" => format = "json",
            "--accuracy" => accuracy = true,
            // cargo bench passes --bench; ignore harness flags.
            _ => {}
        }
    }
    let names: Vec<&str> = backends.iter().map(String::as_str).collect();
    let report = bench::run(&sizes, &names, &opts).unwrap_or_else(|e| panic!("{e}"));
    match format {
        "csv" => print!("{}", report.to_csv()),
        "json" => println!("{}", report.to_json()),
        _ => print!("{}", report.to_table()),
    }
    if accuracy {
        let suite = Suite::generated(&sizes, &Family::GENERATED, 8, 1);
        let rows = harness::evaluate(&suite, &names).expect("known backends");
        print!("{}", harness::accuracy_table(&rows));
    }
}
