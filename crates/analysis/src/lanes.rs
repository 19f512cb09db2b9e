//! The serial fast path over lane batches: the task Jacobians of up to [`BATCH_LANES`]
//! configurations in structure-of-arrays form (as [`wsmap_mechanism::BatchData`] holds them)
//! in, one summary per lane out. The one call the map engine makes per batch; which SVD runs
//! (a lockstep kernel across lanes or a per-matrix backend lane by lane) is this file's
//! business.

use wsmap_mechanism::BATCH_LANES;
use wsmap_simd::Arch;
use wsmap_svd::{BatchJacobi, BatchWorkspace, SvdBackend};

use crate::{Analyzer, SummaryLanes, Workspace, MAX_TASK, MEASURE_LANES};

const L: usize = BATCH_LANES;
// One width everywhere: kinematics, the batched SVD (every instruction set) and the measures.
const _: () = assert!(BATCH_LANES == MEASURE_LANES && BatchJacobi::MAX_LANES == L);

/// Per-worker state of [`Analyzer::evaluate_lanes`] (every buffer allocated once, by
/// [`Analyzer::lane_batch`]), and the results of the last batch.
pub struct LaneBatch {
    kernel: Option<BatchWorkspace>,
    /// Whether the kernel reads J_T in place (M = J_T).
    in_place: bool,
    /// Instruction set of the measure and classification passes.
    arch: Arch,
    penalty: [f64; L],
    /// σ_r of lane l at `sigma[r·L + l]`, from the per-matrix backend (without a kernel).
    sigma: [f64; MAX_TASK * L],
    /// The last batch's summaries (lanes it did not settle hold unspecified values).
    pub summary: SummaryLanes,
}

impl LaneBatch {
    /// The last batch's singular values, descending per lane: `(s, stride)` with σ_r of lane l
    /// at `s[r·stride + l]`.
    pub fn sigma(&self) -> (&[f64], usize) {
        batch_sigma(&self.kernel, &self.sigma)
    }

    /// Whether the singular values come from a lockstep kernel.
    pub fn is_batched(&self) -> bool {
        self.kernel.is_some()
    }
}

impl Analyzer {
    /// State for [`Self::evaluate_lanes`], or `None` where the serial fast path does not apply
    /// (not a serial arm, principal axes wanted, a separate force ellipsoid). With `kernel`, the
    /// singular values come from it across lanes (unless it cannot take this shape); otherwise
    /// from the per-matrix backend given to each call. The measure passes run on `arch`.
    pub fn lane_batch(&self, kernel: Option<&BatchJacobi>, arch: Arch) -> Option<LaneBatch> {
        if !self.serial_batchable() {
            return None;
        }
        let (m, cols) = (self.task_dim(), self.serial_matrix_cols());
        let kernel = kernel.and_then(|k| k.workspace(m, cols, false).ok());
        Some(LaneBatch {
            kernel,
            in_place: self.serial_matrix_is_jt(),
            arch,
            penalty: [0.0; L],
            sigma: [0.0; MAX_TASK * L],
            summary: SummaryLanes::default(),
        })
    }

    /// Evaluates lanes `0..n` of a batch: `jt` is J_T (6 × n_cols per lane, entry `(r, c)` of
    /// lane l at `jt[(r·n_cols + c)·L + l]`), `positions` the limited joint positions (joint k
    /// of lane l at `positions[k·L + l]`). Results in `lb` ([`LaneBatch::sigma`],
    /// [`LaneBatch::summary`]): what [`Self::evaluate`] gives for each lane, except in the lanes
    /// returned (bit l), which the singular values do not settle (near a singularity, out of
    /// range, or an SVD that failed): the caller evaluates those one at a time.
    pub fn evaluate_lanes(
        &self,
        jt: &[f64],
        positions: &[f64],
        n: usize,
        lb: &mut LaneBatch,
        ws: &mut Workspace,
        svd: &dyn SvdBackend,
    ) -> u8 {
        debug_assert!(n <= L && n > 0);
        let m = self.task_dim();
        let mut failed = 0u8;
        if let Some(k) = lb.kernel.as_mut() {
            let ran = if n == L && lb.in_place {
                k.run_from(jt)
            } else {
                self.write_serial_matrix_lanes(jt, L, 0, n, k.input_mut(), L);
                k.run(n)
            };
            if ran.is_err() {
                // A lane that will not converge (or a non-finite Jacobian).
                failed = lane_mask(n);
            }
        } else {
            let mut sigma = [0.0; MAX_TASK];
            for l in 0..n {
                if self
                    .serial_sigma_lane(jt, L, l, ws, svd, &mut sigma[..m])
                    .is_err()
                {
                    failed |= 1 << l;
                    continue;
                }
                for (r, &s) in sigma[..m].iter().enumerate() {
                    lb.sigma[r * L + l] = s;
                }
            }
        }
        let joints = positions.len() / L;
        self.penalty_lanes(lb.arch, positions, L, joints, &mut lb.penalty[..n]);
        let (s, stride) = batch_sigma(&lb.kernel, &lb.sigma);
        self.serial_lanes(lb.arch, s, stride, &lb.penalty[..n], &mut lb.summary) | failed
    }
}

/// [`LaneBatch::sigma`] from its fields (so that `evaluate_lanes` can write the summary beside).
fn batch_sigma<'a>(kernel: &'a Option<BatchWorkspace>, own: &'a [f64]) -> (&'a [f64], usize) {
    match kernel {
        Some(k) => (k.singular_values(), L),
        None => (own, L),
    }
}

/// Bits `0..count`.
fn lane_mask(count: usize) -> u8 {
    ((1u16 << count) - 1) as u8
}
