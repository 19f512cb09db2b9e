//! [`SvdBackend`] for the preconditioned one-sided Jacobi kernel, one matrix per call.

use faer::{MatMut, MatRef};
use wsmap_simd::{Arch, Kernel, Lane};

use crate::jacobi_kernel::{self, Buffers, KernelError, Plan};
use crate::util::{check_outputs, empty_case};
use crate::{MemStack, StackReq, SvdBackend, SvdError, Vectors};

/// One-sided (Hestenes) Jacobi with QR preconditioning: row-sorted, column-pivoted Householder
/// QR of `A` (tall) or `Aᵀ` (wide or square), then Jacobi on the transposed triangular factor
/// with the Demmel–Veselić stopping test `|aᵢᵀaⱼ| ≤ q·ε·‖aᵢ‖‖aⱼ‖`, round-robin pair order and
/// branch-free rotations.
///
/// Singular values keep *relative* accuracy for matrices that are well conditioned up to a
/// row or a column scaling (robot Jacobians mixing metres and radians), which bidiagonalising
/// SVDs (faer, nalgebra, LAPACK) do not. Made for the engine's small shapes (`min(m, n) ≤ 6`,
/// up to ~12 columns), but correct for any size: work is `O(min(m,n)² · max(m,n))` per sweep,
/// so beyond a few dozen columns faer is the faster choice.
///
/// For `m ≤ n` (the usual `6 × n` Jacobian) U comes from normalised columns and costs almost
/// nothing extra; V (and U of a tall matrix) needs the rotations accumulated and the
/// Householder reflectors applied. Calls allocate nothing; all scratch comes from the stack.
///
/// The same kernel, lane for lane, runs in [`crate::BatchJacobi`], so a batch reproduces this
/// backend's results bitwise (up to the signs of zeros).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct JacobiSvd;

impl JacobiSvd {
    /// Value of [`SvdBackend::name`].
    pub const NAME: &'static str = "jacobi";
}

/// Kernel plan for an `m × n` input (`k = min(m, n) ≥ 1`) and the requested factors. The kernel
/// works on `B = A` when `m > n` and on `B = Aᵀ` otherwise, so U of a wide or square matrix is
/// the kernel's cheap right factor.
pub(crate) fn plan(m: usize, n: usize, u: Vectors, v: Vectors) -> (Plan, bool) {
    let tall = m > n;
    let (p, q) = if tall { (m, n) } else { (n, m) };
    let (lb_kind, rb_kind) = if tall { (u, v) } else { (v, u) };
    let lb_cols = match lb_kind {
        Vectors::None => 0,
        Vectors::Thin => q,
        Vectors::Full => p,
    };
    let plan = Plan {
        p,
        q,
        want_rb: rb_kind != Vectors::None,
        lb_cols,
        quadratic_stop: true,
    };
    (plan, tall)
}

fn req(plan: &Plan) -> StackReq {
    let pairs = if jacobi_kernel::static_schedule(plan.q).is_some() {
        0
    } else {
        plan.pair_count()
    };
    StackReq::new::<f64>(plan.arena_len()).and(StackReq::new::<[u32; 2]>(pairs))
}

/// The kernel on `f64`, entered through the CPU's dispatch: compiled with its features, the
/// kernel's fused multiply-adds become single instructions instead of a software routine
/// (nothing else is contracted), so results are bitwise those of any build and of the batch.
struct RunOne<'a, 'b> {
    plan: &'a Plan,
    pairs: &'a [[u32; 2]],
    buf: &'a mut Buffers<'b, f64>,
}

impl Kernel for RunOne<'_, '_> {
    type Output = Result<usize, KernelError>;
    #[inline(always)]
    fn run<V: Lane>(self) -> Self::Output {
        let (plan, pairs, buf) = (self.plan, self.pairs, self.buf);
        jacobi_kernel::with_dims!(plan.p, plan.q, |d| jacobi_kernel::run::<f64, _>(
            d, plan, pairs, buf
        ))
    }
}

fn run_dispatch(
    plan: &Plan,
    pairs: &[[u32; 2]],
    buf: &mut Buffers<'_, f64>,
) -> Result<usize, KernelError> {
    Arch::detect().dispatch(RunOne { plan, pairs, buf })
}

pub(crate) fn map_err(e: KernelError, m: usize, n: usize) -> SvdError {
    match e {
        KernelError::NonFinite => SvdError::NonFinite,
        KernelError::NoConvergence => SvdError::NoConvergence { m, n },
    }
}

impl SvdBackend for JacobiSvd {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn scratch_req(&self, m: usize, n: usize, u: Vectors, v: Vectors) -> StackReq {
        if m.min(n) == 0 {
            return StackReq::EMPTY;
        }
        req(&plan(m, n, u, v).0)
    }

    fn svd(
        &self,
        a: MatRef<'_, f64>,
        s: &mut [f64],
        u: Option<MatMut<'_, f64>>,
        v: Option<MatMut<'_, f64>>,
        stack: &mut MemStack,
    ) -> Result<(), SvdError> {
        let (m, n) = a.shape();
        let k = m.min(n);
        let (cu, cv) = check_outputs(m, n, s, u.as_ref(), v.as_ref())?;
        if k == 0 {
            empty_case(u, v);
            return Ok(());
        }
        let (plan, tall) = plan(m, n, cu, cv);
        if !stack.can_hold(req(&plan)) {
            return Err(SvdError::Shape(
                "stack smaller than scratch_req for these outputs",
            ));
        }
        let (mut arena, stack) = stack.make_with(plan.arena_len(), |_| 0.0f64);
        let pairs_len = if jacobi_kernel::static_schedule(plan.q).is_some() {
            0
        } else {
            plan.pair_count()
        };
        let (mut dyn_pairs, _) = stack.make_with(pairs_len, |_| [0u32; 2]);
        let pairs: &[[u32; 2]] = match jacobi_kernel::static_schedule(plan.q) {
            Some(p) => p,
            None => {
                jacobi_kernel::round_robin(plan.q, &mut dyn_pairs);
                &dyn_pairs
            }
        };
        let mut buf = Buffers::new(&plan, &mut arena);
        let p = plan.p;
        // b is column-major p × q: B = A (tall) or Aᵀ.
        for c in 0..plan.q {
            for r in 0..p {
                buf.b[c * p + r] = if tall { a[(r, c)] } else { a[(c, r)] };
            }
        }
        run_dispatch(&plan, pairs, &mut buf).map_err(|e| map_err(e, m, n))?;
        s[..k].copy_from_slice(buf.s);

        let q = plan.q;
        let c = plan.lb_cols;
        // rb = right factor of B (q × q), lb = left factor (p × c), both row-major.
        let write_rb = |mut f: MatMut<'_, f64>| {
            for i in 0..q {
                for j in 0..q {
                    f[(i, j)] = buf.rb[i * q + j];
                }
            }
        };
        let write_lb = |mut f: MatMut<'_, f64>| {
            for i in 0..p {
                for j in 0..c {
                    f[(i, j)] = buf.lb[i * c + j];
                }
            }
        };
        let (left, right) = if tall { (u, v) } else { (v, u) };
        if let Some(f) = right {
            write_rb(f);
        }
        if let Some(f) = left {
            write_lb(f);
        }
        Ok(())
    }
}
