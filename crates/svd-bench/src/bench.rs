//! SVD backend comparison (`wsmap bench svd`): time per matrix on one thread and on all
//! threads, throughput, and accuracy on random and graded matrices from the [`harness`].
//!
//! Each thread owns its workspace and its own pool of distinct input matrices (so neither
//! caches nor branch predictors see one matrix over and over). A cell's time is split into
//! short slices and the fastest slice counts: on a shared machine, interference only ever adds
//! time.
//!
//! [`harness`]: crate::harness

use std::sync::Barrier;
use std::time::{Duration, Instant};

use faer::Mat;
use wsmap_svd::{
    resolve, Backend, BatchJacobi, BatchWorkspace, SvdBackend, SvdError, SvdWorkspace,
    UnknownBackend, Vectors,
};

use crate::align;
use crate::harness::{self, Family, Rng, Suite};

/// What to measure and for how long.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Time spent per (backend, size) cell and thread setting. Default 0.2 s: quick, ±5–10 %
    /// on an idle machine; raise it for publication numbers.
    pub cell_time: Duration,
    /// Slices per measurement; the fastest one is reported.
    pub slices: usize,
    /// Threads for the parallel measurement; 0 = all available cores.
    pub threads: usize,
    /// Distinct matrices per thread.
    pub pool: usize,
    /// Left singular vectors to compute along (`Vectors::None`: singular values only). U only,
    /// never V: the ellipsoid axes are what the engine needs, and it keeps the per-matrix
    /// backends comparable with the batch (which computes σ and optionally U).
    pub vectors: Vectors,
    /// Harness matrices per family (random, graded) and size for the error columns; 0 skips
    /// the accuracy columns.
    pub accuracy_cases: usize,
    /// Seed for inputs and harness matrices.
    pub seed: u64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            cell_time: Duration::from_millis(200),
            slices: 10,
            threads: 0,
            pool: 64,
            vectors: Vectors::None,
            accuracy_cases: 8,
            seed: 0x5EED,
        }
    }
}

impl BenchOptions {
    /// Default options with a longer time per cell (`wsmap bench svd --long`).
    pub fn long() -> Self {
        Self {
            cell_time: Duration::from_secs(2),
            slices: 20,
            ..Self::default()
        }
    }
}

/// Errors of [`run`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BenchError {
    /// A name [`resolve`] rejects, except a batch variant for an instruction set this CPU
    /// lacks: that one gets rows with a note, so one list of names runs on every machine.
    #[error(transparent)]
    UnknownBackend(UnknownBackend),
}

/// The default comparison: every per-matrix backend of this build
/// ([`wsmap_svd::backend_names`]) and [`BatchJacobi::NAME`] (the CPU's widest instruction
/// set). [`run`] also takes [`BatchJacobi::ISA_NAMES`].
pub fn default_backends() -> Vec<&'static str> {
    let mut v = wsmap_svd::backend_names().to_vec();
    v.push(BatchJacobi::NAME);
    v
}

/// [`resolve`] for a name [`run`] or [`harness::evaluate`] has accepted: `Err` (a per-row
/// note) only for a batch variant this CPU cannot run.
pub(crate) fn resolve_checked(name: &str) -> Result<Backend, UnknownBackend> {
    match resolve(name) {
        Err(e @ UnknownBackend::MissingIsa { .. }) => Err(e),
        r => Ok(r.expect("names are checked up front")),
    }
}

/// Rejects the names [`resolve_checked`] may not see.
pub(crate) fn check_names(names: &[&str]) -> Result<(), UnknownBackend> {
    for &name in names {
        match resolve(name) {
            Ok(_) | Err(UnknownBackend::MissingIsa { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// One (backend, size) cell.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Backend name.
    pub backend: String,
    /// Rows.
    pub m: usize,
    /// Columns.
    pub n: usize,
    /// Nanoseconds per matrix, one thread.
    pub ns_1t: f64,
    /// Threads of the parallel measurement.
    pub threads: usize,
    /// Nanoseconds per matrix on `threads` threads (wall time / matrices, all threads).
    pub ns_nt: f64,
    /// Max relative error over all σ of the random harness matrices.
    pub err_random: Option<f64>,
    /// Max relative error over all σ of the graded harness matrices (1 … 1e-12).
    pub err_graded: Option<f64>,
    /// Why the cell has no numbers (unsupported shape, backend error).
    pub note: Option<String>,
}

impl Row {
    /// Matrices per second, one thread.
    pub fn per_s_1t(&self) -> f64 {
        1e9 / self.ns_1t
    }

    /// Matrices per second on all threads.
    pub fn per_s_nt(&self) -> f64 {
        1e9 / self.ns_nt
    }
}

/// Result of [`run`].
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// One row per backend and size, sizes outermost.
    pub rows: Vec<Row>,
    /// Options used (`threads` resolved).
    pub threads: usize,
    /// Time per cell.
    pub cell_time: Duration,
    /// Left singular vectors computed along.
    pub vectors: Vectors,
    /// Instruction set of the batched rows.
    pub batch_isa: &'static str,
}

/// A timed decomposition: each thread builds one from scratch.
trait Kernel {
    /// Decomposes `count` matrices starting at pool index `start`; returns how many it did.
    fn step(&mut self, start: usize) -> Result<usize, SvdError>;
}

struct Single<'a> {
    b: &'a dyn SvdBackend,
    pool: Vec<Mat<f64>>,
    ws: SvdWorkspace,
    s: Vec<f64>,
    u: Option<Mat<f64>>,
}

impl Kernel for Single<'_> {
    fn step(&mut self, start: usize) -> Result<usize, SvdError> {
        let a = &self.pool[start % self.pool.len()];
        self.b.svd(
            a.as_ref(),
            &mut self.s,
            self.u.as_mut().map(|u| u.as_mut()),
            None,
            self.ws.stack(),
        )?;
        std::hint::black_box(&self.s);
        Ok(1)
    }
}

struct Batched {
    pool: Vec<Mat<f64>>,
    ws: BatchWorkspace,
    s: Vec<f64>,
}

impl Kernel for Batched {
    fn step(&mut self, start: usize) -> Result<usize, SvdError> {
        // The engine's pattern: fill every lane, run, read every lane back.
        let lanes = self.ws.lanes();
        for l in 0..lanes {
            let a = &self.pool[(start + l) % self.pool.len()];
            self.ws.set_lane(l, a.as_ref())?;
        }
        self.ws.run(lanes)?;
        for l in 0..lanes {
            self.ws.lane_singular_values(l, &mut self.s);
            std::hint::black_box(&self.s);
        }
        Ok(lanes)
    }
}

fn make_kernel(
    backend: Backend,
    m: usize,
    n: usize,
    opts: &BenchOptions,
    seed: u64,
) -> Result<Box<dyn Kernel>, SvdError> {
    let mut rng = Rng::new(seed);
    let pool: Vec<Mat<f64>> = (0..opts.pool.max(1)).map(|_| rng.gaussian(m, n)).collect();
    let k = m.min(n);
    let b = match backend {
        Backend::Batched(bj) => {
            let ws = bj.workspace(m, n, opts.vectors != Vectors::None)?;
            return Ok(Box::new(Batched {
                pool,
                ws,
                s: vec![0.0; k],
            }));
        }
        Backend::PerMatrix(b) => b,
    };
    let uc = match opts.vectors {
        Vectors::None => 0,
        Vectors::Thin => k,
        Vectors::Full => m,
    };
    let mut kern = Single {
        b,
        pool,
        ws: SvdWorkspace::new(b.scratch_req(m, n, opts.vectors, Vectors::None)),
        s: vec![0.0; k],
        u: (opts.vectors != Vectors::None).then(|| Mat::zeros(m, uc)),
    };
    // Warm-up: first-use costs (faer's per-thread GEMM buffers, OpenBLAS start-up).
    for i in 0..4 {
        kern.step(i)?;
    }
    Ok(Box::new(kern))
}

/// Runs `kernel` for about `dur`, in slices; returns the best ns per matrix.
fn time_kernel(kernel: &mut dyn Kernel, dur: Duration, slices: usize) -> Result<f64, SvdError> {
    let slice = dur / slices.max(1) as u32;
    let mut best = f64::INFINITY;
    let mut idx = 0;
    for _ in 0..slices.max(1) {
        let t = Instant::now();
        let mut done = 0usize;
        loop {
            // Check the clock every few matrices only (Instant::now is ~20 ns).
            for _ in 0..8 {
                done += kernel.step(idx)?;
                idx += 1;
            }
            let el = t.elapsed();
            if el >= slice {
                best = best.min(el.as_nanos() as f64 / done as f64);
                break;
            }
        }
    }
    Ok(best)
}

/// Parallel throughput: `threads` threads, each with its own kernel, started together.
/// Returns wall-clock ns per matrix over all threads (the best slice).
fn time_parallel(
    backend: Backend,
    m: usize,
    n: usize,
    opts: &BenchOptions,
    threads: usize,
) -> Result<f64, SvdError> {
    let slices = opts.slices.max(1);
    let slice = opts.cell_time / 2 / slices as u32;
    let start = Barrier::new(threads);
    let results: Vec<Result<Vec<(Duration, usize)>, SvdError>> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let start = &start;
                sc.spawn(move || {
                    let seed = opts.seed ^ ((t as u64 + 1) << 20);
                    let mut kernel = make_kernel(backend, m, n, opts, seed);
                    let mut out = Vec::with_capacity(slices);
                    let mut idx = 0;
                    // Every thread reaches every barrier, also after an error, so that none
                    // waits forever.
                    for _ in 0..slices {
                        start.wait();
                        let Ok(k) = kernel.as_mut() else { continue };
                        let t0 = Instant::now();
                        let mut done = 0usize;
                        'slice: loop {
                            for _ in 0..8 {
                                match k.step(idx) {
                                    Ok(c) => done += c,
                                    Err(e) => {
                                        kernel = Err(e);
                                        break 'slice;
                                    }
                                }
                                idx += 1;
                            }
                            let el = t0.elapsed();
                            if el >= slice {
                                out.push((el, done));
                                break;
                            }
                        }
                    }
                    kernel.map(|_| out)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let per_thread: Vec<Vec<(Duration, usize)>> = results.into_iter().collect::<Result<_, _>>()?;
    let mut best = f64::INFINITY;
    for s in 0..slices {
        let wall = per_thread.iter().map(|v| v[s].0).max().unwrap();
        let done: usize = per_thread.iter().map(|v| v[s].1).sum();
        best = best.min(wall.as_nanos() as f64 / done as f64);
    }
    Ok(best)
}

/// Benchmarks `backends` (names [`resolve`] takes, e.g. [`default_backends`]) at `sizes`.
/// Cells a backend cannot run (the batch beyond 6 × 12, or on an instruction set this CPU
/// lacks) get a `note` instead of numbers.
pub fn run(
    sizes: &[(usize, usize)],
    backends: &[&str],
    opts: &BenchOptions,
) -> Result<Report, BenchError> {
    check_names(backends).map_err(BenchError::UnknownBackend)?;
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    };
    let mut rows = Vec::new();
    for &(m, n) in sizes {
        let suite = (opts.accuracy_cases > 0).then(|| {
            Suite::generated(
                &[(m, n)],
                &[Family::Random, Family::Graded],
                opts.accuracy_cases,
                opts.seed,
            )
        });
        let accuracy = match &suite {
            Some(suite) => harness::evaluate(suite, backends).expect("names are checked"),
            None => Vec::new(),
        };
        for &name in backends {
            let err_of = |fam: Family| {
                accuracy
                    .iter()
                    .find(|r| r.backend == name && r.family == fam && r.cases > 0)
                    .map(|r| r.max_rel)
            };
            let mut row = Row {
                backend: name.to_string(),
                m,
                n,
                ns_1t: f64::NAN,
                threads,
                ns_nt: f64::NAN,
                err_random: err_of(Family::Random),
                err_graded: err_of(Family::Graded),
                note: None,
            };
            // Only batch variants are ever `Err` here.
            let backend = resolve_checked(name);
            let is_batch = !matches!(backend, Ok(Backend::PerMatrix(_)));
            if is_batch && (m > BatchJacobi::MAX_ROWS || n > BatchJacobi::MAX_COLS) {
                row.note = Some("batch takes m ≤ 6, n ≤ 12".to_string());
                rows.push(row);
                continue;
            }
            let backend = match backend {
                Ok(b) => b,
                Err(e) => {
                    row.note = Some(e.to_string());
                    rows.push(row);
                    continue;
                }
            };
            let single = make_kernel(backend, m, n, opts, opts.seed)
                .and_then(|mut k| time_kernel(&mut *k, opts.cell_time / 2, opts.slices));
            match single.and_then(|ns| Ok((ns, time_parallel(backend, m, n, opts, threads)?))) {
                Ok((ns1, nsn)) => {
                    row.ns_1t = ns1;
                    row.ns_nt = nsn;
                }
                Err(e) => row.note = Some(e.to_string()),
            }
            rows.push(row);
        }
    }
    Ok(Report {
        rows,
        threads,
        cell_time: opts.cell_time,
        vectors: opts.vectors,
        batch_isa: BatchJacobi::new().isa().name(),
    })
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "-".to_string(), |e| format!("{e:.1e}"))
}

fn fmt_num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".to_string()
    }
}

impl Report {
    /// Aligned text table, one line per cell.
    pub fn to_table(&self) -> String {
        let nt = format!("ns/matrix ({}T)", self.threads);
        let mt = format!("matrices/s ({}T)", self.threads);
        let header = [
            "backend",
            "size",
            "ns/matrix (1T)",
            "matrices/s (1T)",
            nt.as_str(),
            mt.as_str(),
            "max rel err random",
            "max rel err graded",
            "note",
        ];
        let body: Vec<Vec<String>> = self
            .rows
            .iter()
            .map(|r| {
                vec![
                    r.backend.clone(),
                    format!("{}x{}", r.m, r.n),
                    fmt_num(r.ns_1t, 0),
                    fmt_num(r.per_s_1t(), 0),
                    fmt_num(r.ns_nt, 0),
                    fmt_num(r.per_s_nt(), 0),
                    fmt_opt(r.err_random),
                    fmt_opt(r.err_graded),
                    r.note.clone().unwrap_or_default(),
                ]
            })
            .collect();
        let mut s = align(&header, &body);
        let what = match self.vectors {
            Vectors::None => "singular values only",
            Vectors::Thin => "singular values and thin U",
            Vectors::Full => "singular values and full U",
        };
        s.push_str(&format!(
            "{what}; {} ms per cell; batch ISA {}; errors vs double-double references\n",
            self.cell_time.as_millis(),
            self.batch_isa
        ));
        s
    }

    /// CSV with a header line; empty fields for missing values.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "backend,m,n,ns_per_matrix_1t,matrices_per_s_1t,threads,ns_per_matrix_nt,\
             matrices_per_s_nt,max_rel_err_random,max_rel_err_graded,note\n",
        );
        let num = |x: f64| {
            if x.is_finite() {
                format!("{x}")
            } else {
                String::new()
            }
        };
        for r in &self.rows {
            let note = r.note.as_deref().unwrap_or("").replace('"', "\"\"");
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
                r.backend,
                r.m,
                r.n,
                num(r.ns_1t),
                num(r.per_s_1t()),
                r.threads,
                num(r.ns_nt),
                num(r.per_s_nt()),
                r.err_random.map_or(String::new(), num),
                r.err_graded.map_or(String::new(), num),
                note
            ));
        }
        s
    }

    /// JSON: `{"threads", "cell_time_s", "vectors", "batch_isa", "rows": [...]}`; missing
    /// numbers are `null`.
    pub fn to_json(&self) -> String {
        use serde_json::{json, Value};
        let num = |x: f64| {
            if x.is_finite() {
                json!(x)
            } else {
                Value::Null
            }
        };
        let rows: Vec<Value> = self
            .rows
            .iter()
            .map(|r| {
                json!({
                    "backend": r.backend,
                    "m": r.m,
                    "n": r.n,
                    "ns_per_matrix_1t": num(r.ns_1t),
                    "matrices_per_s_1t": num(r.per_s_1t()),
                    "threads": r.threads,
                    "ns_per_matrix_nt": num(r.ns_nt),
                    "matrices_per_s_nt": num(r.per_s_nt()),
                    "max_rel_err_random": r.err_random,
                    "max_rel_err_graded": r.err_graded,
                    "note": r.note,
                })
            })
            .collect();
        let doc = json!({
            "threads": self.threads,
            "cell_time_s": self.cell_time.as_secs_f64(),
            "vectors": format!("{:?}", self.vectors),
            "batch_isa": self.batch_isa,
            "rows": rows,
        });
        serde_json::to_string_pretty(&doc).expect("JSON values are always serialisable")
    }
}
