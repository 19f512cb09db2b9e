//! Evaluation of one chunk of configurations into a reusable structure-of-arrays buffer.
//! This is the hot loop: it must not allocate (see tests/engine/no_alloc.rs).

use wsmap_analysis::{
    AnalysisError, Analyzer, Measure, Summary, SummaryLanes, Workspace, MEASURE_LANES,
};
use wsmap_mechanism::{BatchData, BatchKinematics, ConfigError, Data, Mechanism, BATCH_LANES};
use wsmap_sampler::Sampler;
use wsmap_svd::{BatchJacobi, BatchWorkspace, SvdBackend};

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

/// Most joints with position limits the lockstep path takes (larger arms go one at a time).
const LOCKSTEP_MAX_LIMITS: usize = 64;

/// One worker's state: model data and analysis workspace, created once per thread.
pub struct Worker<'a> {
    pub model: &'a dyn Mechanism,
    pub analyzer: &'a Analyzer,
    pub svd: &'a dyn SvdBackend,
    pub data: Data,
    pub ws: Workspace,
    /// Lockstep SIMD singular values for serial arms (a chunk's matrices share one shape).
    batch: Option<Batch>,
    /// Lockstep kinematics for the serial fast path, where the model has them.
    kin: Option<(&'a dyn BatchKinematics, BatchData)>,
}

struct Batch {
    ws: BatchWorkspace,
    penalty: [f64; BatchJacobi::MAX_LANES],
    position: [[f64; 3]; BatchJacobi::MAX_LANES],
    /// Chunk slot of each filled lane.
    slot: [usize; BatchJacobi::MAX_LANES],
}

impl<'a> Worker<'a> {
    pub fn new(model: &'a dyn Mechanism, analyzer: &'a Analyzer, svd: &'a dyn SvdBackend) -> Self {
        Self::with_batch(model, analyzer, svd, None)
    }

    /// A worker that, where the analysis allows it (serial arms, scalar measures), computes the
    /// singular values with `batch` across configurations instead of one matrix at a time.
    pub fn with_batch(
        model: &'a dyn Mechanism,
        analyzer: &'a Analyzer,
        svd: &'a dyn SvdBackend,
        batch: Option<&BatchJacobi>,
    ) -> Self {
        let batch = batch.filter(|_| analyzer.serial_batchable()).and_then(|b| {
            let ws = b
                .workspace(analyzer.task_dim(), analyzer.serial_matrix_cols(), false)
                .ok()?;
            Some(Batch {
                ws,
                penalty: [0.0; BatchJacobi::MAX_LANES],
                position: [[0.0; 3]; BatchJacobi::MAX_LANES],
                slot: [0; BatchJacobi::MAX_LANES],
            })
        });
        let kin = model
            .batch_kinematics()
            .filter(|_| analyzer.serial_batchable())
            .map(|k| (k, k.new_batch_data()))
            // The lockstep loop gathers a lane's limited joints on the stack.
            .filter(|(_, bd)| bd.joint_positions.len() <= BATCH_LANES * LOCKSTEP_MAX_LIMITS);
        Self {
            model,
            analyzer,
            svd,
            data: model.new_data(),
            ws: analyzer.workspace(svd),
            batch,
            kin,
        }
    }

    /// The reference path: every configuration through `Mechanism::compute` and
    /// `Analyzer::evaluate`, one at a time (no lockstep kinematics, no batched kernel).
    pub fn per_configuration(
        model: &'a dyn Mechanism,
        analyzer: &'a Analyzer,
        svd: &'a dyn SvdBackend,
    ) -> Self {
        Self {
            kin: None,
            ..Self::new(model, analyzer, svd)
        }
    }

    /// Whether chunks go through the batched kernel.
    pub fn is_batched(&self) -> bool {
        self.batch.is_some()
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
        if self.kin.is_some() {
            self.run_lockstep(start, count, buf);
            return;
        }
        if self.batch.is_some() {
            self.run_batched(start, count, buf);
            return;
        }
        for i in 0..count {
            let q = &buf.q[i * dq..(i + 1) * dq];
            let result = match self.model.compute(q, &mut self.data) {
                Ok(()) => self
                    .analyzer
                    .evaluate(&self.data, &mut self.ws, self.svd)
                    .map_err(EvalError::from),
                Err(e) => Err(EvalError::from(e)),
            };
            match result {
                Ok(ev) => store(
                    buf,
                    i,
                    ev.sigma(),
                    &ev.summary(),
                    self.data.task_pose.translation.to_array(),
                ),
                Err(e) => invalid(buf, i, start, e),
            }
        }
    }

    /// The serial fast path with lockstep kinematics: groups of [`BATCH_LANES`] valid
    /// configurations go through the model's batch kinematics, their matrices M = J_T W_v
    /// straight into the SVD kernel's lanes (or, without a batched kernel, one by one into the
    /// backend).
    fn run_lockstep(&mut self, start: u64, count: usize, buf: &mut ChunkBuf) {
        let Some((kin, bd)) = self.kin.as_mut() else {
            unreachable!("run_lockstep needs batch kinematics")
        };
        let kin: &dyn BatchKinematics = *kin;
        let m = self.analyzer.task_dim();
        let dq = buf.dim_q;
        let n_pos = bd.joint_positions.len() / BATCH_LANES;
        let mut slot = [0usize; BATCH_LANES];
        let mut sigma = [0.0; 6];
        let mut penalty = [0.0; BatchJacobi::MAX_LANES];
        let mut sums = SummaryLanes::default();
        let mut pos = [0.0; LOCKSTEP_MAX_LIMITS];
        let jt_in_place = self.analyzer.serial_matrix_is_jt()
            && bd.jt.len() == m * BATCH_LANES * self.analyzer.serial_matrix_cols();
        // Usually every configuration is valid; then one pass checks the whole chunk.
        let all_valid = kin.check_all(&buf.q[..count * dq], dq);
        let mut i = 0;
        while i < count {
            // Gather up to BATCH_LANES valid configurations.
            let mut filled = 0;
            while filled < BATCH_LANES && i < count {
                let valid = if all_valid {
                    Ok(())
                } else {
                    kin.check(&buf.q[i * dq..(i + 1) * dq])
                };
                match valid {
                    Ok(()) => {
                        slot[filled] = i;
                        filled += 1;
                    }
                    Err(e) => invalid(buf, i, start, e.into()),
                }
                i += 1;
            }
            if filled == 0 {
                continue;
            }
            let mut qs: [&[f64]; BATCH_LANES] = [&[]; BATCH_LANES];
            for (q, &s) in qs.iter_mut().zip(&slot[..filled]) {
                *q = &buf.q[s * dq..(s + 1) * dq];
            }
            kin.compute_batch(&qs[..filled], bd);
            let Some(b) = self.batch.as_mut() else {
                for (kl, &at) in slot[..filled].iter().enumerate() {
                    for (k, p) in pos[..n_pos].iter_mut().enumerate() {
                        *p = bd.joint_positions[k * BATCH_LANES + kl];
                    }
                    let r = self.analyzer.serial_sigma_lane(
                        &bd.jt,
                        BATCH_LANES,
                        kl,
                        &mut self.ws,
                        self.svd,
                        &mut sigma[..m],
                    );
                    if r.is_err() {
                        let parts = (self.model, self.analyzer, self.svd);
                        evaluate_one(parts, &mut self.data, &mut self.ws, at, start, buf);
                        continue;
                    }
                    let penalty = self.analyzer.penalty_at(&pos[..n_pos]);
                    let Some(sum) = self.analyzer.serial_summary(&sigma[..m], penalty) else {
                        // Near a singularity (or out of range): the exact path decides.
                        let parts = (self.model, self.analyzer, self.svd);
                        evaluate_one(parts, &mut self.data, &mut self.ws, at, start, buf);
                        continue;
                    };
                    let position = bd.task_pose[kl].translation.to_array();
                    store(buf, at, &sigma[..m], &sum, position);
                }
                continue;
            };
            // The SVD kernel may be narrower than the kinematics (AVX2: 4 lanes).
            let svd_lanes = b.ws.lanes();
            let mut first = 0;
            while first < filled {
                let n = svd_lanes.min(filled - first);
                // A full batch whose M is J_T in the kernel's own layout: decomposed in place.
                let ran = if n == BATCH_LANES && svd_lanes == BATCH_LANES && jt_in_place {
                    b.ws.run_from(&bd.jt)
                } else {
                    self.analyzer.write_serial_matrix_lanes(
                        &bd.jt,
                        BATCH_LANES,
                        first,
                        n,
                        b.ws.input_mut(),
                        svd_lanes,
                    );
                    b.ws.run(n)
                };
                if ran.is_ok() {
                    self.analyzer.penalty_lanes(
                        &bd.joint_positions[first..],
                        BATCH_LANES,
                        n_pos,
                        &mut penalty[..n],
                    );
                    let s = b.ws.singular_values();
                    let undecided =
                        self.analyzer
                            .serial_lanes(s, svd_lanes, &penalty[..n], &mut sums);
                    let poses = &bd.task_pose[first..first + n];
                    let slots = &slot[first..first + n];
                    if slots[n - 1] - slots[0] == n - 1 {
                        // Consecutive slots (every configuration valid): whole-array copies
                        // into the chunk's columns.
                        store_lanes(buf, slots[0], s, svd_lanes, &sums, poses);
                    } else {
                        for (lane, (&at, pose)) in slots.iter().zip(poses).enumerate() {
                            b.ws.lane_singular_values(lane, &mut sigma[..m]);
                            let position = pose.translation.to_array();
                            store(buf, at, &sigma[..m], &sums.lane(lane), position);
                        }
                    }
                    // Lanes near a singularity (or out of range): the exact path decides
                    // and overwrites what was stored for them.
                    let mut rest = undecided;
                    while rest != 0 {
                        let lane = rest.trailing_zeros() as usize;
                        rest &= rest - 1;
                        let parts = (self.model, self.analyzer, self.svd);
                        evaluate_one(parts, &mut self.data, &mut self.ws, slots[lane], start, buf);
                    }
                } else {
                    // A lane that will not converge (or a non-finite Jacobian): one matrix at
                    // a time, so the others still count.
                    for &s in &slot[first..first + n] {
                        let parts = (self.model, self.analyzer, self.svd);
                        evaluate_one(parts, &mut self.data, &mut self.ws, s, start, buf);
                    }
                }
                first += n;
            }
        }
    }

    /// The serial fast path with singular values from the lockstep kernel: lanes are filled
    /// with M = J_T W_v of consecutive configurations, then decomposed together.
    fn run_batched(&mut self, start: u64, count: usize, buf: &mut ChunkBuf) {
        let b = self.batch.as_mut().expect("batched worker");
        let lanes = b.ws.lanes();
        let (m, cols) = b.ws.shape();
        let dq = buf.dim_q;
        let mut i = 0;
        let mut sigma = [0.0; 6];
        while i < count {
            let mut filled = 0;
            while filled < lanes && i < count {
                let q = &buf.q[i * dq..(i + 1) * dq];
                match self.model.compute(q, &mut self.data) {
                    Ok(()) => {
                        let input = b.ws.input_mut();
                        self.analyzer.write_serial_matrix(&self.data, |r, c, v| {
                            input[(r * cols + c) * lanes + filled] = v
                        });
                        b.penalty[filled] = self.analyzer.penalty(&self.data);
                        b.position[filled] = self.data.task_pose.translation.to_array();
                        b.slot[filled] = i;
                        filled += 1;
                    }
                    Err(e) => invalid(buf, i, start, e.into()),
                }
                i += 1;
            }
            if filled == 0 {
                continue;
            }
            if b.ws.run(filled).is_ok() {
                for lane in 0..filled {
                    b.ws.lane_singular_values(lane, &mut sigma[..m]);
                    match self.analyzer.serial_summary(&sigma[..m], b.penalty[lane]) {
                        Some(sum) => store(buf, b.slot[lane], &sigma[..m], &sum, b.position[lane]),
                        None => {
                            let parts = (self.model, self.analyzer, self.svd);
                            let at = b.slot[lane];
                            evaluate_one(parts, &mut self.data, &mut self.ws, at, start, buf);
                        }
                    }
                }
                continue;
            }
            // A lane that will not converge (or a non-finite Jacobian): evaluate these
            // configurations one matrix at a time so the others still count.
            for lane in 0..filled {
                let parts = (self.model, self.analyzer, self.svd);
                evaluate_one(
                    parts,
                    &mut self.data,
                    &mut self.ws,
                    b.slot[lane],
                    start,
                    buf,
                );
            }
        }
    }
}

/// Evaluate configuration `i` of the chunk alone, through the general path.
fn evaluate_one(
    (model, analyzer, svd): (&dyn Mechanism, &Analyzer, &dyn SvdBackend),
    data: &mut Data,
    ws: &mut Workspace,
    i: usize,
    start: u64,
    buf: &mut ChunkBuf,
) {
    let dq = buf.dim_q;
    let q = &buf.q[i * dq..(i + 1) * dq];
    let r = model
        .compute(q, data)
        .map_err(EvalError::from)
        .and_then(|()| analyzer.evaluate(data, ws, svd).map_err(EvalError::from));
    match r {
        Ok(ev) => store(
            buf,
            i,
            ev.sigma(),
            &ev.summary(),
            data.task_pose.translation.to_array(),
        ),
        Err(e) => invalid(buf, i, start, e),
    }
}

/// Mark configuration `i` as not evaluable; keep the first error.
fn invalid(buf: &mut ChunkBuf, i: usize, start: u64, err: EvalError) {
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
        buf.first_error = Some((start + i as u64, err));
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
fn singularity_code(s: Option<wsmap_analysis::Singularity>) -> u8 {
    s.map_or(0, |s| s as u8 + 1)
}
