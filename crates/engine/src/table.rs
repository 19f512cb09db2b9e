//! Given configurations evaluated into `wsmap eval`'s columns: the CLI's `eval` and Python's
//! `Mechanism.evaluate` call this one function, so they give the same bits. Rows are cut into
//! chunks that the map engine's workers evaluate in parallel (lane batches on the serial fast
//! path, the general path where a configuration needs it); every row's numbers depend on that
//! row alone, so the table is the same for any thread count.

use rayon::prelude::*;
use wsmap_analysis::{Evaluation, Measure, Summary, SummaryLanes};
use wsmap_mechanism::error::MAX_MAGNITUDE;
use wsmap_mechanism::ConfigError;

use crate::chunk::{singularity_code, EvalError, Evaluator, Sink, Worker};
use crate::pipeline::worker_pool;
use crate::EngineError;

/// Rows per parallel task: large enough to amortise a task, small enough to balance two
/// cores on a few thousand rows.
const CHUNK: usize = 1024;

/// `wsmap eval`'s columns for `rows` configurations (docs/cli.md). Rows that cannot be
/// evaluated have `valid` false, case 0, no flags and NaN values.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub rows: usize,
    /// Task dimension.
    pub m: usize,
    pub valid: Vec<bool>,
    pub case: Vec<u8>,
    pub stable: Vec<bool>,
    pub manipulable: Vec<bool>,
    pub singular: Vec<bool>,
    /// 0 none, 1 type I, 2 type II, 3 type III.
    pub singularity: Vec<u8>,
    pub rank: Vec<u8>,
    /// σ_1 ≥ … ≥ σ_m of row i at `sigma[i·m..(i + 1)·m]`.
    pub sigma: Vec<f64>,
    /// One column per [`Measure`], in [`Measure::ALL`] order.
    pub measures: Vec<Vec<f64>>,
    /// Force semi-axes, laid out as `sigma`.
    pub force: Vec<f64>,
    pub unbounded: Vec<u32>,
    pub passive_motions: Vec<u32>,
    pub feasible_dim: Vec<u32>,
    /// Principal axes when asked for: component r of axis k of row i at `(i·m + k)·m + r`.
    pub axes: Option<Vec<f64>>,
    /// The first row that could not be evaluated, and why.
    pub first_error: Option<(usize, EvalError)>,
    pub errors: usize,
}

impl Table {
    fn new(rows: usize, m: usize, axes: bool) -> Self {
        Self {
            rows,
            m,
            valid: column(rows),
            case: column(rows),
            stable: column(rows),
            manipulable: column(rows),
            singular: column(rows),
            singularity: column(rows),
            rank: column(rows),
            sigma: column(rows * m),
            measures: (0..Measure::COUNT).map(|_| column(rows)).collect(),
            force: column(rows * m),
            unbounded: column(rows),
            passive_motions: column(rows),
            feasible_dim: column(rows),
            axes: axes.then(|| column(rows * m * m)),
            first_error: None,
            errors: 0,
        }
    }

    /// Row `i` as one [`Evaluation`]'s fields, for writers that go row by row (the CSV):
    /// `None` where the row could not be evaluated.
    pub fn row(&self, i: usize) -> Option<Row<'_>> {
        self.valid[i].then(|| {
            let m = self.m;
            Row {
                case: self.case[i],
                stable: self.stable[i],
                manipulable: self.manipulable[i],
                singular: self.singular[i],
                singularity: self.singularity[i],
                rank: self.rank[i],
                sigma: &self.sigma[i * m..(i + 1) * m],
                measures: std::array::from_fn(|k| self.measures[k][i]),
                force: &self.force[i * m..(i + 1) * m],
                unbounded: self.unbounded[i],
                passive_motions: self.passive_motions[i],
                feasible_dim: self.feasible_dim[i],
                axes: self.axes.as_ref().map(|a| &a[i * m * m..(i + 1) * m * m]),
            }
        })
    }
}

/// A zeroed column of `len` values (untouched pages: the allocator's zeroed memory). A large
/// one is advised onto transparent huge pages: every page of a table is written once, by the
/// workers, and with 4-KiB pages the faults alone took a third of `evaluate`'s time on 10⁶ UR5
/// rows (48 thousand faults; 1 thousand with 2-MiB pages).
fn column<T: Clone + Default>(len: usize) -> Vec<T> {
    let v = vec![T::default(); len];
    advise_huge_pages(&v);
    v
}

#[cfg(target_os = "linux")]
fn advise_huge_pages<T>(v: &[T]) {
    const HUGE: usize = 2 << 20;
    let (start, bytes) = (v.as_ptr() as usize, std::mem::size_of_val(v));
    let (first, end) = (start.next_multiple_of(HUGE), (start + bytes) / HUGE * HUGE);
    if end > first {
        // SAFETY: advice on whole pages inside `v`'s own allocation; it changes how they are
        // backed, never their contents. A kernel without transparent huge pages refuses it,
        // which changes nothing.
        unsafe {
            libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages<T>(_: &[T]) {}

/// One row of a [`Table`].
#[derive(Clone, Copy, Debug)]
pub struct Row<'a> {
    pub case: u8,
    pub stable: bool,
    pub manipulable: bool,
    pub singular: bool,
    pub singularity: u8,
    pub rank: u8,
    pub sigma: &'a [f64],
    pub measures: [f64; Measure::COUNT],
    pub force: &'a [f64],
    pub unbounded: u32,
    pub passive_motions: u32,
    pub feasible_dim: u32,
    pub axes: Option<&'a [f64]>,
}

/// Evaluate `q` (rows of `dq` values, back to back) on `threads` threads (0: one per core).
/// The principal axes are filled when `ev`'s analysis computes them
/// ([`wsmap_analysis::Settings::axes`]). Rows that cannot be evaluated are marked in the table
/// ([`Table::first_error`]); the caller decides whether that is an error.
pub fn evaluate(ev: Evaluator, q: &[f64], dq: usize, threads: usize) -> Result<Table, EngineError> {
    debug_assert!(dq == 0 || q.len().is_multiple_of(dq), "whole rows");
    let rows = q.len().checked_div(dq).unwrap_or(0);
    let m = ev.analyzer.task_dim();
    let n = ev.model.coordinates().len() as u32;
    let mut table = Table::new(rows, m, ev.analyzer.settings().axes);
    let mut parts = parts(&mut table, n);
    let run = |parts: &mut [Part]| {
        parts
            .par_iter_mut()
            .for_each_init(|| Worker::new(ev), |w, p| evaluate_part(w, q, dq, p))
    };
    if parts.len() <= 1 || threads == 1 {
        // One chunk (a call from an optimisation loop) or one thread: no pool to start.
        let mut w = Worker::new(ev);
        for p in &mut parts {
            evaluate_part(&mut w, q, dq, p);
        }
    } else {
        let threads = if threads == 0 {
            crate::run::available_cores()
        } else {
            threads
        };
        // No more threads than parts to give them.
        worker_pool(threads.min(parts.len()))?.install(|| run(&mut parts));
    }
    // The first error by row, whichever thread met it.
    let (first, errors) = parts.into_iter().fold((None, 0), |(first, n), p| {
        let first = match (first, p.first_error) {
            (None, e) => e,
            (f, _) => f,
        };
        (first, n + p.errors)
    });
    table.first_error = first;
    table.errors = errors;
    Ok(table)
}

/// The rows of `p`, except values beyond ±[`MAX_MAGNITUDE`] (the bound of every value a user
/// gives, as `wsmap eval` checks its CSV): such rows are invalid, the runs of rows between
/// them evaluated as usual.
fn evaluate_part(w: &mut Worker, q: &[f64], dq: usize, p: &mut Part) {
    let rows = &q[p.start * dq..(p.start + p.len) * dq];
    // Non-finite values are the model's to refuse (`ConfigError::NonFinite`).
    let beyond = |x: &f64| x.is_finite() && x.abs() > MAX_MAGNITUDE;
    if dq == 0 || !rows.iter().any(beyond) {
        w.evaluate(rows, dq, p.len, p);
        return;
    }
    let mut from = 0;
    for i in 0..=p.len {
        let bad = (i < p.len)
            .then(|| rows[i * dq..(i + 1) * dq].iter().position(beyond))
            .flatten();
        if i == p.len || bad.is_some() {
            if i > from {
                let run = &rows[from * dq..i * dq];
                w.evaluate(run, dq, i - from, &mut Shifted { part: p, by: from });
            }
            if let Some(column) = bad {
                let value = rows[i * dq + column];
                p.invalid(i, ConfigError::OutOfRange { column, value }.into());
            }
            from = i + 1;
        }
    }
}

/// A [`Part`] seen from row `by`: a run of its rows evaluated on its own.
struct Shifted<'p, 'a> {
    part: &'p mut Part<'a>,
    by: usize,
}

impl Sink for Shifted<'_, '_> {
    fn lanes(
        &mut self,
        slots: &[usize],
        s: &[f64],
        stride: usize,
        sums: &SummaryLanes,
        poses: &[glam::DAffine3],
    ) {
        let mut at = [0usize; wsmap_mechanism::BATCH_LANES];
        for (a, &i) in at.iter_mut().zip(slots) {
            *a = i + self.by;
        }
        self.part.lanes(&at[..slots.len()], s, stride, sums, poses);
    }

    fn one(&mut self, i: usize, ev: &Evaluation, position: [f64; 3]) {
        self.part.one(i + self.by, ev, position);
    }

    fn invalid(&mut self, i: usize, err: EvalError) {
        self.part.invalid(i + self.by, err);
    }
}

/// The rows `start..start + len` of a [`Table`]'s columns, for one worker.
struct Part<'a> {
    start: usize,
    len: usize,
    m: usize,
    /// Coordinates of the mechanism: dim N(J_c) of a serial arm.
    n: u32,
    valid: &'a mut [bool],
    case: &'a mut [u8],
    stable: &'a mut [bool],
    manipulable: &'a mut [bool],
    singular: &'a mut [bool],
    singularity: &'a mut [u8],
    rank: &'a mut [u8],
    sigma: &'a mut [f64],
    measures: Vec<&'a mut [f64]>,
    force: &'a mut [f64],
    unbounded: &'a mut [u32],
    passive_motions: &'a mut [u32],
    feasible_dim: &'a mut [u32],
    axes: Option<&'a mut [f64]>,
    first_error: Option<(usize, EvalError)>,
    errors: usize,
}

/// Every column has a chunk for each chunk of `valid`.
const SAME: &str = "columns cut alike";

/// The table cut into parts of [`CHUNK`] rows.
fn parts(t: &mut Table, n: u32) -> Vec<Part<'_>> {
    let (m, c) = (t.m, CHUNK);
    let mut case = t.case.chunks_mut(c);
    let mut stable = t.stable.chunks_mut(c);
    let mut manipulable = t.manipulable.chunks_mut(c);
    let mut singular = t.singular.chunks_mut(c);
    let mut singularity = t.singularity.chunks_mut(c);
    let mut rank = t.rank.chunks_mut(c);
    let mut sigma = t.sigma.chunks_mut(c * m.max(1));
    let mut measures: Vec<_> = t.measures.iter_mut().map(|v| v.chunks_mut(c)).collect();
    let mut force = t.force.chunks_mut(c * m.max(1));
    let mut unbounded = t.unbounded.chunks_mut(c);
    let mut passive_motions = t.passive_motions.chunks_mut(c);
    let mut feasible_dim = t.feasible_dim.chunks_mut(c);
    let mut axes = t.axes.as_mut().map(|a| a.chunks_mut(c * (m * m).max(1)));
    let mut out = Vec::new();
    let mut start = 0;
    for valid in t.valid.chunks_mut(c) {
        let len = valid.len();
        out.push(Part {
            start,
            len,
            m,
            n,
            valid,
            case: case.next().expect(SAME),
            stable: stable.next().expect(SAME),
            manipulable: manipulable.next().expect(SAME),
            singular: singular.next().expect(SAME),
            singularity: singularity.next().expect(SAME),
            rank: rank.next().expect(SAME),
            sigma: sigma.next().unwrap_or(&mut []),
            measures: measures.iter_mut().map(|c| c.next().expect(SAME)).collect(),
            force: force.next().unwrap_or(&mut []),
            unbounded: unbounded.next().expect(SAME),
            passive_motions: passive_motions.next().expect(SAME),
            feasible_dim: feasible_dim.next().expect(SAME),
            axes: axes.as_mut().and_then(|a| a.next()),
            first_error: None,
            errors: 0,
        });
        start += len;
    }
    out
}

impl Part<'_> {
    /// Row `i`'s flags, singularity type, rank and measures.
    fn summary(&mut self, i: usize, s: &Summary) {
        self.valid[i] = true;
        self.case[i] = s.case as u8;
        self.stable[i] = s.stable;
        self.manipulable[i] = s.manipulable;
        self.singular[i] = s.singular;
        self.singularity[i] = singularity_code(s.singularity);
        self.rank[i] = s.rank as u8;
        for (k, x) in s.measures.values().into_iter().enumerate() {
            self.measures[k][i] = x;
        }
    }
}

impl Sink for Part<'_> {
    fn lanes(
        &mut self,
        slots: &[usize],
        s: &[f64],
        stride: usize,
        sums: &SummaryLanes,
        _poses: &[glam::DAffine3],
    ) {
        let m = self.m;
        for (lane, &i) in slots.iter().enumerate() {
            self.summary(i, &sums.lane(lane));
            for r in 0..m {
                let x = s[r * stride + lane];
                self.sigma[i * m + r] = x;
                // What `Analyzer::evaluate` gives: force semi-axis 1/σ along the same axis.
                self.force[i * m + r] = 1.0 / x;
            }
            // A serial arm: every coordinate active and feasible, no passive motion.
            self.unbounded[i] = 0;
            self.passive_motions[i] = 0;
            self.feasible_dim[i] = self.n;
        }
    }

    fn one(&mut self, i: usize, ev: &Evaluation, _position: [f64; 3]) {
        let m = self.m;
        self.summary(i, &ev.summary());
        self.sigma[i * m..(i + 1) * m].copy_from_slice(ev.sigma());
        self.force[i * m..(i + 1) * m].copy_from_slice(&ev.force[..m]);
        self.unbounded[i] = ev.unbounded as u32;
        self.passive_motions[i] = ev.passive_motions as u32;
        self.feasible_dim[i] = ev.feasible_dim as u32;
        if let Some(axes) = self.axes.as_mut() {
            for (k, a) in ev.axes[..m].iter().enumerate() {
                axes[(i * m + k) * m..(i * m + k + 1) * m].copy_from_slice(&a[..m]);
            }
        }
    }

    fn invalid(&mut self, i: usize, err: EvalError) {
        let m = self.m;
        self.valid[i] = false;
        self.case[i] = 0;
        self.stable[i] = false;
        self.manipulable[i] = false;
        self.singular[i] = false;
        self.singularity[i] = 0;
        self.rank[i] = 0;
        self.sigma[i * m..(i + 1) * m].fill(f64::NAN);
        self.force[i * m..(i + 1) * m].fill(f64::NAN);
        for c in &mut self.measures {
            c[i] = f64::NAN;
        }
        self.unbounded[i] = 0;
        self.passive_motions[i] = 0;
        self.feasible_dim[i] = 0;
        if let Some(axes) = self.axes.as_mut() {
            axes[i * m * m..(i + 1) * m * m].fill(f64::NAN);
        }
        self.errors += 1;
        if self.first_error.is_none() {
            self.first_error = Some((self.start + i, err));
        }
    }
}
