//! [`SvdBackend`] on nalgebra's SVD (Householder bidiagonalisation + implicit-shift QR).

use faer::reborrow::ReborrowMut;
use faer::{MatMut, MatRef};
use nalgebra::{DMatrix, SMatrix, SVD};

use crate::util::{all_finite, check_outputs, complete_columns, empty_case};
use crate::{MemStack, StackReq, SvdBackend, SvdError, Vectors};

/// nalgebra's SVD with stack-allocated `SMatrix` storage for the engine's common shapes and a
/// `DMatrix` fallback for everything else.
///
/// Static shapes (no heap allocation): `3 × n` and `6 × n` for `1 ≤ n ≤ 7` (this covers 3×3,
/// 6×6 and 6×7). Any other shape goes through `DMatrix`, which **allocates** on every call
/// (nalgebra has no scratch-buffer API); use [`crate::FaerSvd`] or [`crate::JacobiSvd`] where
/// that matters. nalgebra computes thin factors only; full ones are completed here by
/// Gram–Schmidt against unit vectors (the completion spans the null space, as the trait asks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NalgebraSvd;

impl NalgebraSvd {
    /// Value of [`SvdBackend::name`].
    pub const NAME: &'static str = "nalgebra";

    /// Whether `m × n` uses a stack-allocated `SMatrix` (no heap allocation).
    pub fn is_static_shape(m: usize, n: usize) -> bool {
        (m == 3 || m == 6) && (1..=7).contains(&n)
    }
}

/// nalgebra's convergence threshold (its default) and an iteration cap so a pathological input
/// returns an error instead of spinning.
const EPS: f64 = 5.0 * f64::EPSILON;
const MAX_ITER: usize = 10_000;

/// Copies nalgebra's sorted results into the caller's outputs. `u_in` is `m × k`, `vt_in` is
/// `k × n`, both column-major.
fn emit(
    k: usize,
    s_in: &[f64],
    u_in: Option<&[f64]>,
    vt_in: Option<&[f64]>,
    s: &mut [f64],
    u: Option<MatMut<'_, f64>>,
    v: Option<MatMut<'_, f64>>,
) {
    s[..k].copy_from_slice(&s_in[..k]);
    if let (Some(src), Some(mut u)) = (u_in, u) {
        let m = u.nrows();
        let src = MatRef::from_column_major_slice(src, m, k);
        u.rb_mut().get_mut(.., ..k).copy_from(src);
        complete_columns(u, k);
    }
    if let (Some(src), Some(mut v)) = (vt_in, v) {
        let n = v.nrows();
        let src = MatRef::from_column_major_slice(src, k, n).transpose();
        v.rb_mut().get_mut(.., ..k).copy_from(src);
        complete_columns(v, k);
    }
}

macro_rules! dispatch {
    ($a:ident, $s:ident, $u:ident, $v:ident; $( ($m:literal, $n:literal) ),* ) => {
        match $a.shape() {
            $(
                ($m, $n) => {
                    let mat = SMatrix::<f64, $m, $n>::from_fn(|i, j| $a[(i, j)]);
                    let r = SVD::try_new(mat, $u.is_some(), $v.is_some(), EPS, MAX_ITER)
                        .ok_or(SvdError::NoConvergence { m: $m, n: $n })?;
                    emit(
                        $m.min($n),
                        r.singular_values.as_slice(),
                        r.u.as_ref().map(|x| x.as_slice()),
                        r.v_t.as_ref().map(|x| x.as_slice()),
                        $s, $u, $v,
                    );
                }
            )*
            (m, n) => {
                let mat = DMatrix::<f64>::from_fn(m, n, |i, j| $a[(i, j)]);
                let r = SVD::try_new(mat, $u.is_some(), $v.is_some(), EPS, MAX_ITER)
                    .ok_or(SvdError::NoConvergence { m, n })?;
                emit(
                    m.min(n),
                    r.singular_values.as_slice(),
                    r.u.as_ref().map(|x| x.as_slice()),
                    r.v_t.as_ref().map(|x| x.as_slice()),
                    $s, $u, $v,
                );
            }
        }
    };
}

impl SvdBackend for NalgebraSvd {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    /// nalgebra needs no caller scratch (static shapes live on the call stack, dynamic ones
    /// allocate internally).
    fn scratch_req(&self, _m: usize, _n: usize, _u: Vectors, _v: Vectors) -> StackReq {
        StackReq::EMPTY
    }

    fn svd(
        &self,
        a: MatRef<'_, f64>,
        s: &mut [f64],
        u: Option<MatMut<'_, f64>>,
        v: Option<MatMut<'_, f64>>,
        _stack: &mut MemStack,
    ) -> Result<(), SvdError> {
        let (m, n) = a.shape();
        check_outputs(m, n, s, u.as_ref(), v.as_ref())?;
        if m.min(n) == 0 {
            empty_case(u, v);
            return Ok(());
        }
        if !all_finite(a) {
            return Err(SvdError::NonFinite);
        }
        dispatch!(a, s, u, v;
            (3, 1), (3, 2), (3, 3), (3, 4), (3, 5), (3, 6), (3, 7),
            (6, 1), (6, 2), (6, 3), (6, 4), (6, 5), (6, 6), (6, 7));
        Ok(())
    }
}
