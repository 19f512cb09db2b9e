//! Shape checks and small helpers shared by the backends.

use faer::reborrow::ReborrowMut;
use faer::{MatMut, MatRef};

use crate::{SvdError, Vectors};

/// Classifies an output factor by its shape: `rows × k` (thin) or `rows × rows` (full). When
/// `k == rows` both readings coincide and every backend treats them alike.
pub(crate) fn classify(
    factor: Option<&MatMut<'_, f64>>,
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

/// Checks `s`, `u`, `v` against an `m × n` input; returns the kinds of `u` and `v`.
pub(crate) fn check_outputs(
    m: usize,
    n: usize,
    s: &[f64],
    u: Option<&MatMut<'_, f64>>,
    v: Option<&MatMut<'_, f64>>,
) -> Result<(Vectors, Vectors), SvdError> {
    let k = m.min(n);
    if s.len() < k {
        return Err(SvdError::Shape("s shorter than min(m, n)"));
    }
    let cu = classify(u, m, k, "u must be m×min(m,n) or m×m")?;
    let cv = classify(v, n, k, "v must be n×min(m,n) or n×n")?;
    Ok((cu, cv))
}

pub(crate) fn all_finite(a: MatRef<'_, f64>) -> bool {
    a.col_iter().all(|c| c.iter().all(|x| x.is_finite()))
}

/// Identity into a (possibly non-square) factor: the complete basis of an unconstrained space
/// (what a full factor of an `m × 0` or `0 × n` matrix is).
pub(crate) fn set_identity(mut f: MatMut<'_, f64>) {
    for j in 0..f.ncols() {
        for i in 0..f.nrows() {
            f[(i, j)] = if i == j { 1.0 } else { 0.0 };
        }
    }
}

/// The `k == 0` case shared by all backends: no singular values; full factors are identities.
pub(crate) fn empty_case(u: Option<MatMut<'_, f64>>, v: Option<MatMut<'_, f64>>) {
    if let Some(u) = u {
        set_identity(u);
    }
    if let Some(v) = v {
        set_identity(v);
    }
}

/// Completes the first `known` orthonormal columns of `q` (`rows × cols`) to an orthonormal set:
/// each missing column is the unit vector `e_i` with the longest residual after two passes of
/// Gram–Schmidt against the columns before it (at least `√((rows − j)/rows)` long, so the
/// normalisation is safe). Allocation-free; `O(rows² · cols²)`, meant for small factors.
pub(crate) fn complete_columns(mut q: MatMut<'_, f64>, known: usize) {
    let rows = q.nrows();
    for j in known..q.ncols() {
        let mut best = (f64::NEG_INFINITY, 0);
        for cand in 0..rows {
            // Residual norm² of e_cand after projection: 1 − Σ q[cand, i]², refined below.
            let n2 = 1.0 - (0..j).map(|i| q[(cand, i)] * q[(cand, i)]).sum::<f64>();
            if n2 > best.0 {
                best = (n2, cand);
            }
        }
        for i in 0..rows {
            q[(i, j)] = if i == best.1 { 1.0 } else { 0.0 };
        }
        for _ in 0..2 {
            for i in 0..j {
                let d: f64 = (0..rows).map(|r| q[(r, i)] * q[(r, j)]).sum();
                for r in 0..rows {
                    let x = q[(r, i)];
                    q[(r, j)] -= d * x;
                }
            }
        }
        let nrm = (0..rows).map(|r| q[(r, j)] * q[(r, j)]).sum::<f64>().sqrt();
        let mut col = q.rb_mut().col_mut(j);
        for r in 0..rows {
            col[r] /= nrm;
        }
    }
}
