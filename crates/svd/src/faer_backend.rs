//! [`SvdBackend`] on top of faer's allocation-free `linalg::svd` API.

use faer::diag::DiagMut;
use faer::linalg::svd::{self as fsvd, ComputeSvdVectors};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{MatMut, MatRef, Par};

use crate::{MemStack, StackReq, SvdBackend, SvdError, Vectors};

/// faer's bidiagonalisation + QR / divide-and-conquer SVD, always run sequentially (`Par::Seq`):
/// wsmap parallelises over configurations with rayon, so nested parallelism would only add
/// contention.
///
/// Calls allocate nothing, with one caveat outside our control: the first call on a thread that
/// reaches faer's large-matmul kernel (private-gemm-x86; e.g. 36×42, not ≤ 12×12) lazily
/// detects cache sizes and allocates that thread's packing buffer (a ~2×L3 virtual
/// reservation). Warm each worker thread up once before timing or allocation-counting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaerSvd;

impl FaerSvd {
    /// Value of [`SvdBackend::name`].
    pub const NAME: &'static str = "faer";
}

fn compute(v: Vectors) -> ComputeSvdVectors {
    match v {
        Vectors::None => ComputeSvdVectors::No,
        Vectors::Thin => ComputeSvdVectors::Thin,
        Vectors::Full => ComputeSvdVectors::Full,
    }
}

/// Classify an output factor by its shape: `rows × k` (thin) or `rows × rows` (full). When
/// `k == rows` both readings coincide and faer needs the same scratch for either, so the choice
/// is immaterial.
fn classify(
    factor: Option<MatRef<'_, f64>>,
    rows: usize,
    k: usize,
    what: &'static str,
) -> Result<Vectors, SvdError> {
    match factor {
        None => Ok(Vectors::None),
        Some(f) if f.nrows() != rows => Err(SvdError::Shape(what)),
        Some(f) if f.ncols() == k => Ok(Vectors::Thin),
        Some(f) if f.ncols() == rows => Ok(Vectors::Full),
        Some(_) => Err(SvdError::Shape(what)),
    }
}

fn all_finite(a: MatRef<'_, f64>) -> bool {
    a.col_iter().all(|c| c.iter().all(|x| x.is_finite()))
}

/// Identity into a (possibly non-square) factor: the complete basis of a space with no
/// constraints.
fn set_identity(mut f: MatMut<'_, f64>) {
    f.fill(0.0);
    f.diagonal_mut().fill(1.0);
}

/// Enforce the trait's contract (non-negative, descending) in place. faer's QR sweep and
/// divide-and-conquer already return this, so normally this is a read-only pass; it stays as a
/// guard against backend changes. Column swaps need no scratch.
fn normalise(s: &mut [f64], mut u: Option<MatMut<'_, f64>>, mut v: Option<MatMut<'_, f64>>) {
    let k = s.len();
    for (j, sj) in s.iter_mut().enumerate() {
        if *sj < 0.0 {
            *sj = -*sj;
            // Flipping one factor's column keeps A = U Σ Vᵀ.
            if let Some(v) = v.as_mut() {
                v.rb_mut().col_mut(j).iter_mut().for_each(|x| *x = -*x);
            }
        }
    }
    if s.windows(2).all(|w| w[0] >= w[1]) {
        return;
    }
    // Selection sort: k is tiny (≤ min(m, n)), and each swap moves whole columns.
    for j in 0..k {
        let mut best = j;
        for i in j + 1..k {
            if s[i] > s[best] {
                best = i;
            }
        }
        if best != j {
            s.swap(j, best);
            if let Some(u) = u.as_mut() {
                faer::perm::swap_cols_idx(u.rb_mut(), j, best);
            }
            if let Some(v) = v.as_mut() {
                faer::perm::swap_cols_idx(v.rb_mut(), j, best);
            }
        }
    }
}

impl SvdBackend for FaerSvd {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn scratch_req(&self, m: usize, n: usize, u: Vectors, v: Vectors) -> StackReq {
        // Normalisation needs no scratch, so this is exactly faer's requirement (EMPTY when
        // m or n is zero).
        fsvd::svd_scratch::<f64>(m, n, compute(u), compute(v), Par::Seq, Default::default())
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
        if s.len() < k {
            return Err(SvdError::Shape("s shorter than min(m, n)"));
        }
        let cu = classify(
            u.as_ref().map(|f| f.rb()),
            m,
            k,
            "u must be m×min(m,n) or m×m",
        )?;
        let cv = classify(
            v.as_ref().map(|f| f.rb()),
            n,
            k,
            "v must be n×min(m,n) or n×n",
        )?;
        if !all_finite(a) {
            return Err(SvdError::NonFinite);
        }
        let s = &mut s[..k];

        if k == 0 {
            // No singular values; the full factor of the non-empty side is a complete basis
            // (e.g. the null space of a 0×n constraint Jacobian is all of ℝⁿ). Thin factors
            // have zero columns, so identity is a no-op there.
            if let Some(u) = u {
                set_identity(u);
            }
            if let Some(v) = v {
                set_identity(v);
            }
            return Ok(());
        }

        // faer panics (deep inside) on a short stack; report it as a caller error instead.
        if !stack.can_hold(self.scratch_req(m, n, cu, cv)) {
            return Err(SvdError::Shape(
                "stack smaller than scratch_req for these outputs",
            ));
        }

        // faer's Householder back-transformation assumes zeroed outputs (a full V of a wide
        // matrix came back wrong when reused with stale contents), so clear them first.
        let mut u = u;
        let mut v = v;
        if let Some(u) = u.as_mut() {
            u.fill(0.0);
        }
        if let Some(v) = v.as_mut() {
            v.fill(0.0);
        }
        fsvd::svd(
            a,
            DiagMut::from_slice_mut(s),
            u.as_mut().map(|f| f.rb_mut()),
            v.as_mut().map(|f| f.rb_mut()),
            Par::Seq,
            stack,
            Default::default(),
        )
        .map_err(|_| SvdError::NoConvergence { m, n })?;

        normalise(s, u, v);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    // faer already returns sorted non-negative values, so exercise the guard directly.
    #[test]
    fn normalise_sorts_and_fixes_signs_keeping_the_product() {
        let mut s = [1.0, -3.0, 2.0];
        let u = Mat::from_fn(4, 3, |i, j| (i * 3 + j) as f64 + 1.0);
        let v = Mat::from_fn(3, 3, |i, j| ((i + 2 * j) % 5) as f64 - 1.5);
        let product = |u: &Mat<f64>, s: &[f64], v: &Mat<f64>| {
            Mat::from_fn(4, 3, |i, j| {
                (0..3).map(|l| u[(i, l)] * s[l] * v[(j, l)]).sum::<f64>()
            })
        };
        let before = product(&u, &s, &v);
        let (mut u2, mut v2) = (u.clone(), v.clone());
        normalise(&mut s, Some(u2.as_mut()), Some(v2.as_mut()));
        assert_eq!(s, [3.0, 2.0, 1.0]);
        assert_eq!(product(&u2, &s, &v2), before);
        assert_eq!(u2.col(0), u.col(1));
        assert_eq!(v2.col(0), -v.col(1));
    }
}
