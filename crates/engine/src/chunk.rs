//! Evaluation of one chunk of configurations into a reusable structure-of-arrays buffer.
//! This is the hot loop: it must not allocate (see tests/engine/no_alloc.rs).

use wsmap_analysis::{
    AnalysisError, Analyzer, Evaluation, LaneBatch, Measure, Summary, SummaryLanes, Workspace,
    MEASURE_LANES,
};
use wsmap_mechanism::{BatchData, BatchKinematics, ConfigError, Data, Mechanism, BATCH_LANES};
use wsmap_sampler::Sampler;
use wsmap_simd::Arch;
use wsmap_svd::{BatchJacobi, SvdBackend};

/// Names of the per-configuration scalar measures stored in a chunk, in storage order
/// (the registry [`Measure`]).
pub const MEASURES: [&str; Measure::COUNT] = Measure::NAMES;

/// Bits of [`ChunkBuf::flags`].
pub mod flag {
    pub const VALID: u8 = 1;
    pub const STABLE: u8 = 2;
    pub const MANIPULABLE: u8 = 4;
    pub const SINGULAR: u8 = 8;
}

/// Why a configuration could not be evaluated. Recorded without allocating (the hot loop
/// must not); [`EvalError::describe`] formats it with the model's column names.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
}

impl EvalError {
    /// The message, naming configuration columns as `model` does.
    pub fn describe(&self, model: &dyn Mechanism) -> String {
        match self {
            Self::Config(e) => e.named(model.config_columns()),
            Self::Analysis(e) => e.to_string(),
        }
    }
}

/// Results of one chunk (sized once for `cap` configurations, reused).
#[derive(Clone, Debug)]
pub struct ChunkBuf {
    pub seq: u64,
    pub start: u64,
    pub count: usize,
    pub dim_q: usize,
    pub m: usize,
    pub q: Vec<f64>,
    pub sigma: Vec<f64>,
    /// Measure-major: measure k of configuration i at `k * capacity + i`.
    pub measures: Vec<f64>,
    pub case: Vec<u8>,
    pub flags: Vec<u8>,
    /// 0 none, 1 I, 2 II, 3 III.
    pub singularity: Vec<u8>,
    /// Task-frame position (tool point, platform or object origin).
    pub position: Vec<[f64; 3]>,
    /// First configuration error in the chunk, if any: (index, why).
    pub first_error: Option<(u64, EvalError)>,
    pub errors: u64,
}

impl ChunkBuf {
    pub fn new(cap: usize, dim_q: usize, m: usize) -> Self {
        Self {
            seq: 0,
            start: 0,
            count: 0,
            dim_q,
            m,
            q: vec![0.0; cap * dim_q],
            sigma: vec![0.0; cap * m],
            measures: vec![0.0; cap * MEASURES.len()],
            case: vec![0; cap],
            flags: vec![0; cap],
            singularity: vec![0; cap],
            position: vec![[0.0; 3]; cap],
            first_error: None,
            errors: 0,
        }
    }

    pub fn capacity(&self) -> usize {
        self.case.len()
    }

    pub fn q(&self, i: usize) -> &[f64] {
        &self.q[i * self.dim_q..(i + 1) * self.dim_q]
    }
    pub fn sigma(&self, i: usize) -> &[f64] {
        &self.sigma[i * self.m..(i + 1) * self.m]
    }
    /// Measure `m` of configuration `i`.
    pub fn measure(&self, i: usize, m: Measure) -> f64 {
        self.measures[m as usize * self.capacity() + i]
    }

    /// Measure `m` of the chunk's configurations.
    pub fn measure_column(&self, m: Measure) -> &[f64] {
        let (cap, k) = (self.capacity(), m as usize);
        &self.measures[k * cap..k * cap + self.count]
    }
}

/// What evaluates configurations: the model, its analysis and the SVD backends, shared by every
/// worker (references only, so `Copy` and `Sync`).
#[derive(Clone, Copy)]
pub struct Evaluator<'a> {
    pub model: &'a dyn Mechanism,
    pub analyzer: &'a Analyzer,
    /// Per-matrix SVD backend: the general path, and the serial fast path without `kernel`.
    pub svd: &'a dyn SvdBackend,
    /// Lockstep SVD kernel for the serial fast path (singular values across configurations).
    pub kernel: Option<&'a BatchJacobi>,
    /// Instruction set of the lane passes (kinematics, measures).
    pub arch: Arch,
}

impl<'a> Evaluator<'a> {
    pub fn new(model: &'a dyn Mechanism, analyzer: &'a Analyzer, svd: &'a dyn SvdBackend) -> Self {
        Self {
            model,
            analyzer,
            svd,
            kernel: None,
            arch: Arch::detect(),
        }
    }

    /// The same with the lane passes on `arch`.
    pub fn with_arch(self, arch: Arch) -> Self {
        Self { arch, ..self }
    }

    /// The same with a lockstep SVD kernel for the serial fast path.
    pub fn with_kernel(self, kernel: Option<&'a BatchJacobi>) -> Self {
        Self { kernel, ..self }
    }

    /// Configuration `q` alone, through the general path, into row `i` of `sink`.
    fn evaluate_one<S: Sink>(
        &self,
        data: &mut Data,
        ws: &mut Workspace,
        q: &[f64],
        i: usize,
        sink: &mut S,
    ) {
        let r = self
            .model
            .compute(q, data)
            .map_err(EvalError::from)
            .and_then(|()| Ok(self.analyzer.evaluate(data, ws, self.svd)?));
        match r {
            Ok(ev) => sink.one(i, &ev, data.task_pose.translation.to_array()),
            Err(e) => sink.invalid(i, e),
        }
    }
}

/// Where a worker puts its results, row by row (a chunk of a map run, or a table of `wsmap
/// eval`'s columns). Row numbers count from the first row handed to [`Worker::evaluate`].
pub(crate) trait Sink {
    /// Rows `slots` (ascending), settled by one lane batch: lane `l` is row `slots[l]`, with
    /// `σ_r` at `s[r·stride + l]`, its summary in `sums` and its task pose `poses[l]`.
    fn lanes(
        &mut self,
        slots: &[usize],
        s: &[f64],
        stride: usize,
        sums: &SummaryLanes,
        poses: &[glam::DAffine3],
    );
    /// Row `i`, evaluated on its own.
    fn one(&mut self, i: usize, ev: &Evaluation, position: [f64; 3]);
    /// Row `i` cannot be evaluated.
    fn invalid(&mut self, i: usize, err: EvalError);
}

/// One worker's state: model data and analysis workspace, created once per thread.
pub struct Worker<'a> {
    ev: Evaluator<'a>,
    data: Data,
    ws: Workspace,
    /// The serial fast path, where the analysis allows it.
    lockstep: Option<Lockstep<'a>>,
}

/// The serial fast path's state: configurations go through the kinematics in lane batches
/// (the model's lockstep kinematics, or its `compute` lane by lane) and the analysis
/// evaluates each batch in one call.
struct Lockstep<'a> {
    kin: Option<&'a dyn BatchKinematics>,
    bd: BatchData,
    lanes: LaneBatch,
}

impl<'a> Worker<'a> {
    pub fn new(ev: Evaluator<'a>) -> Self {
        let lockstep = ev.analyzer.lane_batch(ev.kernel, ev.arch).map(|lanes| {
            let kin = ev.model.batch_kinematics();
            let bd = match kin {
                Some(k) => k.new_batch_data(),
                None => {
                    let d = ev.model.new_data();
                    BatchData::new(d.jt.ncols(), d.joint_positions.len())
                }
            };
            Lockstep { kin, bd, lanes }
        });
        Self {
            ev,
            data: ev.model.new_data(),
            ws: ev.analyzer.workspace(ev.svd),
            lockstep,
        }
    }

    /// The reference path: every configuration through `Mechanism::compute` and
    /// `Analyzer::evaluate`, one at a time (no lane batches).
    pub fn per_configuration(ev: Evaluator<'a>) -> Self {
        Self {
            lockstep: None,
            ..Self::new(ev)
        }
    }

    /// Whether chunks take their singular values from a lockstep kernel.
    pub fn is_batched(&self) -> bool {
        self.lockstep.as_ref().is_some_and(|l| l.lanes.is_batched())
    }

    /// Evaluate configurations `[start, start + count)` of `sampler` into `buf`.
    pub fn run_chunk(
        &mut self,
        sampler: &Sampler,
        seq: u64,
        start: u64,
        count: usize,
        buf: &mut ChunkBuf,
    ) {
        debug_assert!(count <= buf.capacity());
        buf.seq = seq;
        buf.start = start;
        buf.count = count;
        buf.first_error = None;
        buf.errors = 0;
        let dq = buf.dim_q;
        sampler.fill_chunk(start, count, &mut buf.q[..count * dq]);
        // The rows are read while the results go into the same buffer: take them out (no
        // allocation: an empty Vec takes their place) and put them back.
        let q = std::mem::take(&mut buf.q);
        self.evaluate(&q[..count * dq], dq, count, buf);
        buf.q = q;
    }

    /// Evaluate the `count` rows of `q` (`dq` values each, back to back) into `sink`.
    pub(crate) fn evaluate<S: Sink>(&mut self, q: &[f64], dq: usize, count: usize, sink: &mut S) {
        if self.lockstep.is_some() {
            self.run_lockstep(q, dq, count, sink);
            return;
        }
        for i in 0..count {
            let row = &q[i * dq..(i + 1) * dq];
            self.ev
                .evaluate_one(&mut self.data, &mut self.ws, row, i, sink);
        }
    }

    /// The serial fast path: groups of [`BATCH_LANES`] valid configurations through the
    /// kinematics into one [`BatchData`], evaluated by the analysis in one call; lanes it does
    /// not settle (near a singularity) go through the general path.
    fn run_lockstep<S: Sink>(&mut self, q: &[f64], dq: usize, count: usize, sink: &mut S) {
        let Some(ls) = self.lockstep.as_mut() else {
            unreachable!("run_lockstep needs the lockstep state")
        };
        let ev = self.ev;
        let mut slot = [0usize; BATCH_LANES];
        // Usually every configuration is valid; then one pass checks the whole chunk.
        let all_valid = ls.kin.is_some_and(|k| k.check_all(&q[..count * dq], dq));
        let mut i = 0;
        while i < count {
            // Gather up to BATCH_LANES valid configurations.
            let mut filled = 0;
            while filled < BATCH_LANES && i < count {
                let row = &q[i * dq..(i + 1) * dq];
                let valid = match ls.kin {
                    _ if all_valid => Ok(()),
                    Some(k) => k.check(row),
                    // No lockstep kinematics: `compute` one lane at a time into the batch.
                    None => ev
                        .model
                        .compute(row, &mut self.data)
                        .map(|()| scatter_lane(&self.data, filled, &mut ls.bd)),
                };
                match valid {
                    Ok(()) => {
                        slot[filled] = i;
                        filled += 1;
                    }
                    Err(e) => sink.invalid(i, e.into()),
                }
                i += 1;
            }
            if filled == 0 {
                continue;
            }
            if let Some(k) = ls.kin {
                let mut qs: [&[f64]; BATCH_LANES] = [&[]; BATCH_LANES];
                for (r, &s) in qs.iter_mut().zip(&slot[..filled]) {
                    *r = &q[s * dq..(s + 1) * dq];
                }
                k.compute_batch(ev.arch, &qs[..filled], &mut ls.bd);
            }
            let undecided = ev.analyzer.evaluate_lanes(
                &ls.bd.jt,
                &ls.bd.joint_positions,
                filled,
                &mut ls.lanes,
                &mut self.ws,
                ev.svd,
            );
            let (s, stride) = ls.lanes.sigma();
            let slots = &slot[..filled];
            sink.lanes(
                slots,
                s,
                stride,
                &ls.lanes.summary,
                &ls.bd.task_pose[..filled],
            );
            // The exact path decides these lanes and overwrites what was stored for them.
            let mut rest = undecided;
            while rest != 0 {
                let lane = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                let at = slots[lane];
                let row = &q[at * dq..(at + 1) * dq];
                ev.evaluate_one(&mut self.data, &mut self.ws, row, at, sink);
            }
        }
    }
}

impl Sink for ChunkBuf {
    fn lanes(
        &mut self,
        slots: &[usize],
        s: &[f64],
        stride: usize,
        sums: &SummaryLanes,
        poses: &[glam::DAffine3],
    ) {
        let n = slots.len();
        if slots[n - 1] - slots[0] == n - 1 {
            // Consecutive slots (every configuration valid): whole-array copies into the
            // chunk's columns.
            store_lanes(self, slots[0], s, stride, sums, poses);
            return;
        }
        let mut sigma = [0.0; 6];
        let m = self.m;
        for (lane, (&at, pose)) in slots.iter().zip(poses).enumerate() {
            for (r, x) in sigma[..m].iter_mut().enumerate() {
                *x = s[r * stride + lane];
            }
            let position = pose.translation.to_array();
            store(self, at, &sigma[..m], &sums.lane(lane), position);
        }
    }

    fn one(&mut self, i: usize, ev: &Evaluation, position: [f64; 3]) {
        store(self, i, ev.sigma(), &ev.summary(), position);
    }

    fn invalid(&mut self, i: usize, err: EvalError) {
        invalid(self, i, err);
    }
}

/// Lane `lane` of `bd` from one configuration's `data` (for models without lockstep
/// kinematics): the same values, in [`BatchData`]'s structure-of-arrays layout.
fn scatter_lane(data: &Data, lane: usize, bd: &mut BatchData) {
    let n = data.jt.ncols();
    for r in 0..data.jt.nrows() {
        for c in 0..n {
            bd.jt[(r * n + c) * BATCH_LANES + lane] = data.jt[(r, c)];
        }
    }
    for (k, &p) in data.joint_positions.iter().enumerate() {
        bd.joint_positions[k * BATCH_LANES + lane] = p;
    }
    bd.task_pose[lane] = data.task_pose;
}

/// Mark configuration `i` as not evaluable; keep the first error.
fn invalid(buf: &mut ChunkBuf, i: usize, err: EvalError) {
    buf.flags[i] = 0;
    buf.case[i] = 0;
    buf.singularity[i] = 0;
    buf.sigma[i * buf.m..(i + 1) * buf.m].fill(f64::NAN);
    let cap = buf.capacity();
    for k in 0..Measure::COUNT {
        buf.measures[k * cap + i] = f64::NAN;
    }
    buf.position[i] = [f64::NAN; 3];
    buf.errors += 1;
    if buf.first_error.is_none() {
        buf.first_error = Some((buf.start + i as u64, err));
    }
}

/// [`store`] for `n = poses.len()` consecutive configurations from `i0`, lane by lane from
/// structure-of-arrays singular values (`σ_r` of lane `l` at `s[r·stride + l]`).
fn store_lanes(
    buf: &mut ChunkBuf,
    i0: usize,
    s: &[f64],
    stride: usize,
    sums: &SummaryLanes,
    poses: &[glam::DAffine3],
) {
    let (m, n, cap) = (buf.m, poses.len(), buf.capacity());
    debug_assert!(n <= MEASURE_LANES && i0 + n <= cap);
    let dst = &mut buf.sigma[i0 * m..(i0 + n) * m];
    if (m, n, stride) == (6, MEASURE_LANES, MEASURE_LANES) {
        // The common full batch of 6 × n Jacobians: a fixed-size transpose (no bounds checks,
        // unrolled).
        transpose_6x8(
            s[..48].try_into().expect("48 values"),
            dst.try_into().expect("48"),
        );
    } else {
        for (l, out) in dst.chunks_exact_mut(m).enumerate() {
            for (r, o) in out.iter_mut().enumerate() {
                *o = s[r * stride + l];
            }
        }
    }
    for (k, m) in Measure::ALL.into_iter().enumerate() {
        let col = sums.measures.column(m);
        let dst = &mut buf.measures[k * cap + i0..k * cap + i0 + n];
        if n == MEASURE_LANES {
            // The common full batch: a fixed-size copy, not a memmove call.
            dst[..MEASURE_LANES].copy_from_slice(col);
        } else {
            dst.copy_from_slice(&col[..n]);
        }
    }
    for (l, pose) in poses.iter().enumerate() {
        let manipulable = sums.manipulable[l];
        let i = i0 + l;
        buf.case[i] = wsmap_analysis::Case::One as u8;
        // A serial arm: case 1, stable, singular (type I) exactly where not manipulable.
        buf.flags[i] = flag_bits(true, manipulable, !manipulable);
        buf.singularity[i] =
            singularity_code((!manipulable).then_some(wsmap_analysis::Singularity::I));
        buf.position[i] = pose.translation.to_array();
    }
}

/// `dst[l·6 + r] = src[r·8 + l]`.
#[inline(always)]
fn transpose_6x8(src: &[f64; 48], dst: &mut [f64; 48]) {
    for l in 0..8 {
        for r in 0..6 {
            dst[l * 6 + r] = src[r * 8 + l];
        }
    }
}

fn store(buf: &mut ChunkBuf, i: usize, sigma: &[f64], ev: &Summary, position: [f64; 3]) {
    let m = buf.m;
    buf.sigma[i * m..(i + 1) * m].copy_from_slice(sigma);
    let cap = buf.capacity();
    for (k, v) in ev.measures.values().into_iter().enumerate() {
        buf.measures[k * cap + i] = v;
    }
    buf.case[i] = ev.case as u8;
    buf.flags[i] = flag_bits(ev.stable, ev.manipulable, ev.singular);
    buf.singularity[i] = singularity_code(ev.singularity);
    buf.position[i] = position;
}

/// [`ChunkBuf::flags`] of a valid configuration.
#[inline(always)]
fn flag_bits(stable: bool, manipulable: bool, singular: bool) -> u8 {
    flag::VALID
        | if stable { flag::STABLE } else { 0 }
        | if manipulable { flag::MANIPULABLE } else { 0 }
        | if singular { flag::SINGULAR } else { 0 }
}

/// [`ChunkBuf::singularity`]: 0 none, 1 I, 2 II, 3 III.
#[inline(always)]
pub(crate) fn singularity_code(s: Option<wsmap_analysis::Singularity>) -> u8 {
    s.map_or(0, |s| s as u8 + 1)
}
