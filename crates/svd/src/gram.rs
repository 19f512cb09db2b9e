//! [`SvdBackend`] through the eigenvalues of the Gram matrix: the fast, inaccurate reference.

use faer::{MatMut, MatRef};

use crate::util::{all_finite, check_outputs, complete_columns, empty_case};
use crate::{MemStack, StackReq, SvdBackend, SvdError, Vectors};

/// `σ = √max(λ, 0)` for the eigenvalues λ of `G = A Aᵀ` (`m ≤ n`) or `G = AᵀA` (`m > n`),
/// the smaller side, by a cyclic two-sided Jacobi eigensolver.
///
/// This is what a quick manipulability code does (`√det(J Jᵀ)` and friends). Forming `G`
/// squares the condition number: singular values below ≈ `√ε · σ_max` (≈ 1.5e-8 σ_max) carry
/// no correct digits, which is exactly the region near a singularity. It is here to show that
/// loss next to the accurate backends, not for production use.
///
/// Vectors: the eigenvectors give the factor on the Gram side; the other side is `Aᵀ u / σ`
/// (resp. `A v / σ`), re-orthogonalised, with columns of (numerically) zero σ replaced by a
/// completion, so the factors are orthonormal but `A ≈ U Σ Vᵀ` only to ≈ `√ε · σ_max` for
/// ill-conditioned inputs. Allocation-free.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GramSvd;

impl GramSvd {
    /// Value of [`SvdBackend::name`].
    pub const NAME: &'static str = "gram";
}

const MAX_SWEEPS: usize = 50;

/// Cyclic Jacobi on the symmetric `k × k` matrix `g` (column-major, both triangles kept);
/// accumulates eigenvectors into `e` if given. Eigenvalues end up on the diagonal.
fn sym_jacobi(g: &mut [f64], mut e: Option<&mut [f64]>, k: usize) -> bool {
    if let Some(e) = e.as_deref_mut() {
        for j in 0..k {
            for i in 0..k {
                e[j * k + i] = if i == j { 1.0 } else { 0.0 };
            }
        }
    }
    let eps2 = f64::EPSILON * f64::EPSILON;
    for _ in 0..MAX_SWEEPS {
        let mut rotated = false;
        for p in 0..k {
            for q in p + 1..k {
                let gpq = g[q * k + p];
                let (gpp, gqq) = (g[p * k + p], g[q * k + q]);
                // Relative threshold: stop once the entry is negligible next to its diagonal.
                if gpq == 0.0 || gpq * gpq <= eps2 * (gpp * gqq).abs() {
                    continue;
                }
                rotated = true;
                let theta = (gqq - gpp) / (2.0 * gpq);
                // t = tan φ, the smaller root of t² + 2θt − 1 = 0; 1/(2θ) once θ² would
                // overflow.
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // G ← Jᵀ G J in the (p, q) plane: diagonal in closed form, the two rows and
                // columns in one pass (kept symmetric).
                g[p * k + p] = gpp - t * gpq;
                g[q * k + q] = gqq + t * gpq;
                g[q * k + p] = 0.0;
                g[p * k + q] = 0.0;
                for r in 0..k {
                    if r == p || r == q {
                        continue;
                    }
                    let (x, y) = (g[p * k + r], g[q * k + r]);
                    let (nx, ny) = (c * x - s * y, s * x + c * y);
                    g[p * k + r] = nx;
                    g[r * k + p] = nx;
                    g[q * k + r] = ny;
                    g[r * k + q] = ny;
                }
                if let Some(e) = e.as_deref_mut() {
                    for r in 0..k {
                        let (x, y) = (e[p * k + r], e[q * k + r]);
                        e[p * k + r] = c * x - s * y;
                        e[q * k + r] = s * x + c * y;
                    }
                }
            }
        }
        if !rotated {
            return true;
        }
    }
    false
}

fn req(k: usize) -> StackReq {
    StackReq::new::<f64>(2 * k * k + k).and(StackReq::new::<usize>(k))
}

impl SvdBackend for GramSvd {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn scratch_req(&self, m: usize, n: usize, _u: Vectors, _v: Vectors) -> StackReq {
        req(m.min(n))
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
        check_outputs(m, n, s, u.as_ref(), v.as_ref())?;
        if k == 0 {
            empty_case(u, v);
            return Ok(());
        }
        if !all_finite(a) {
            return Err(SvdError::NonFinite);
        }
        if !stack.can_hold(req(k)) {
            return Err(SvdError::Shape(
                "stack smaller than scratch_req for these outputs",
            ));
        }
        // Work on the orientation whose Gram matrix is k × k: B = A (m ≤ n) or Aᵀ.
        let wide = m <= n;
        let b = if wide { a } else { a.transpose() };
        let len = b.ncols();
        let (gram_side, other_side) = if wide { (u, v) } else { (v, u) };

        let (mut buf, stack) = stack.make_with(2 * k * k + k, |_| 0.0f64);
        let (mut order, _) = stack.make_with(k, |i| i);
        let (g, rest) = buf.split_at_mut(k * k);
        let (e, lam) = rest.split_at_mut(k * k);
        for j in 0..k {
            for i in j..k {
                let mut acc = 0.0;
                for l in 0..len {
                    acc += b[(i, l)] * b[(j, l)];
                }
                g[j * k + i] = acc;
                g[i * k + j] = acc;
            }
        }
        let want_vectors = gram_side.is_some() || other_side.is_some();
        if !sym_jacobi(g, want_vectors.then_some(&mut *e), k) {
            return Err(SvdError::NoConvergence { m, n });
        }
        for i in 0..k {
            lam[i] = g[i * k + i];
        }
        order.sort_unstable_by(|&x, &y| lam[y].total_cmp(&lam[x]));
        for (i, &o) in order.iter().enumerate() {
            s[i] = lam[o].max(0.0).sqrt();
        }

        if let Some(mut f) = gram_side {
            for (j, &o) in order.iter().enumerate() {
                for i in 0..k {
                    f[(i, j)] = e[o * k + i];
                }
            }
            complete_columns(f, k);
        }
        if let Some(mut f) = other_side {
            // f_j = Bᵀ e_j / σ_j, re-orthogonalised against f_0..f_{j−1}. A column that
            // vanishes (σ at rounding level) ends the computed part; the rest is completed.
            let tiny = s[0] * (len as f64) * f64::EPSILON;
            let mut known = 0;
            for (j, &o) in order.iter().enumerate() {
                if s[j] <= tiny {
                    break;
                }
                for r in 0..len {
                    let mut acc = 0.0;
                    for i in 0..k {
                        acc += b[(i, r)] * e[o * k + i];
                    }
                    f[(r, j)] = acc / s[j];
                }
                for _ in 0..2 {
                    for i in 0..j {
                        let d: f64 = (0..len).map(|r| f[(r, i)] * f[(r, j)]).sum();
                        for r in 0..len {
                            let x = f[(r, i)];
                            f[(r, j)] -= d * x;
                        }
                    }
                }
                let nrm = (0..len).map(|r| f[(r, j)] * f[(r, j)]).sum::<f64>().sqrt();
                if nrm < 0.5 {
                    break;
                }
                for r in 0..len {
                    f[(r, j)] /= nrm;
                }
                known = j + 1;
            }
            complete_columns(f, known);
        }
        Ok(())
    }
}
