//! The general constrained path (docs/theory.md §2 and §5): every rank is decided against a
//! scale that does not come from the matrix being tested.

use faer::MatRef;
use wsmap_svd::SvdBackend;

use crate::scale::{self, ldexp};
use crate::{gemm, identity_axes, AnalysisError, Analyzer, Case, Ellipsoid, Workspace};

impl Analyzer {
    /// The general constrained path. `basis`: use this basis of N(J_c) instead of the SVD's.
    /// `ws.jsel` holds J_T,sel divided by `2^ws.task_exp`.
    pub(crate) fn general(
        &self,
        jc: MatRef<'_, f64>,
        basis: Option<MatRef<'_, f64>>,
        ws: &mut Workspace,
        w: &[f64],
        backend: &dyn SvdBackend,
        out: &mut Ellipsoid,
    ) -> Result<(), AnalysisError> {
        let (m, n, c, na) = (self.task_dim(), self.n, self.c, self.active.len());
        let tol = self.settings.tolerances;
        // τ = ‖J_T,sel‖₂: the task speed of the fastest unit motion, the scale of every task
        // rank (T_2 and the bounded part are J_T,sel times orthonormal columns).
        let tau = if m == 0 {
            0.0
        } else {
            let p = m.min(n);
            backend.singular_values(ws.jsel.as_ref(), &mut ws.s_tau[..p], ws.stack.stack())?;
            ws.s_tau[0]
        };
        // 1. S: n × k orthonormal basis of N(J_c), in v_c columns [r_c, n) (or the caller's).
        let (k, s_off) = match basis {
            Some(b) => {
                ws.v_c
                    .as_mut()
                    .submatrix_mut(0, 0, n, b.ncols())
                    .copy_from(b);
                (b.ncols(), 0)
            }
            None if c == 0 => {
                let mut v = ws.v_c.as_mut();
                v.fill(0.0);
                for i in 0..n {
                    v[(i, i)] = 1.0;
                }
                (n, 0)
            }
            None => {
                // Rows equilibrated by powers of two: each has unit scale, so the rank is
                // decided against 1 whatever units or factors the equations were written in.
                scale::equilibrate_rows(jc, ws.jc.as_mut());
                let p = c.min(n);
                backend.svd(
                    ws.jc.as_ref(),
                    &mut ws.s_c[..p],
                    None,
                    Some(ws.v_c.as_mut()),
                    ws.stack.stack(),
                )?;
                let rc = ws.s_c[..p]
                    .iter()
                    .take_while(|&&x| x > tol.constraint)
                    .count();
                (n - rc, rc)
            }
        };
        out.feasible_dim = k;
        if k == 0 {
            // Locked mechanism: no feasible motion at all.
            out.case = Case::One;
            out.sigma[..m].fill(0.0);
            out.rank = 0;
            identity_axes(m, &mut out.axes);
            return Ok(());
        }
        let s = ws.v_c.as_ref().submatrix(0, s_off, n, k);
        // 2. S_a' = W S_a (na × k), SVD with full V_a (k × k). S has orthonormal columns, so
        //    σ(S_a') ≤ max w: the rank is decided against max w (an S_a' of round-off has
        //    rank 0: actives locked by the constraints).
        let wmax = w.iter().fold(0.0f64, |a, &b| a.max(b));
        let ew = scale::range_exponent(wmax);
        for (i, (&a, &wi)) in self.active.iter().zip(w).enumerate() {
            let wi = ldexp(wi, -ew);
            for j in 0..k {
                ws.sa[(i, j)] = wi * s[(a, j)];
            }
        }
        let pa = na.min(k);
        backend.svd(
            ws.sa.as_ref().submatrix(0, 0, na, k),
            &mut ws.s_a[..pa],
            None,
            Some(ws.v_a.as_mut().submatrix_mut(0, 0, k, k)),
            ws.stack.stack(),
        )?;
        let active_floor = tol.active * ldexp(wmax, -ew);
        let ra = ws.s_a[..pa]
            .iter()
            .take_while(|&&x| x > active_floor)
            .count();
        // 3. JS = J_T,sel S (m × k); T_2 = JS V_2; unbounded directions against τ.
        gemm(
            ws.js.as_mut().submatrix_mut(0, 0, m, k),
            ws.jsel.as_ref(),
            s,
        );
        let v_a = ws.v_a.as_ref().submatrix(0, 0, k, k);
        let d2 = k - ra;
        out.passive_motions = d2;
        let mut d = 0;
        if d2 > 0 && m > 0 {
            gemm(
                ws.t2.as_mut().submatrix_mut(0, 0, m, d2),
                ws.js.as_ref().submatrix(0, 0, m, k),
                v_a.subcols(ra, d2),
            );
            let p = m.min(d2);
            backend.svd(
                ws.t2.as_ref().submatrix(0, 0, m, d2),
                &mut ws.s_t2[..p],
                Some(ws.u_t2.as_mut()),
                None,
                ws.stack.stack(),
            )?;
            d = ws.s_t2[..p]
                .iter()
                .take_while(|&&x| x > tol.unstable * tau)
                .count();
        }
        out.case = if d2 == 0 {
            Case::One
        } else if d == 0 {
            Case::Two
        } else {
            Case::Three
        };
        out.unbounded = d;
        // 4. The bounded part, in an orthonormal basis Q of R(U_2)^⊥ (so that every bounded
        //    axis is orthogonal to every unbounded one): B = Qᵀ N, N = JS V_1 (task velocities
        //    of unit feasible motions that move the actives), rank against τ.
        let mb = m - d;
        gemm(
            ws.nn.as_mut().submatrix_mut(0, 0, m, ra),
            ws.js.as_ref().submatrix(0, 0, m, k),
            v_a.subcols(0, ra),
        );
        // Q: the last m − d left singular vectors of T_2, or I.
        if d > 0 {
            ws.q.as_mut()
                .submatrix_mut(0, 0, m, mb)
                .copy_from(ws.u_t2.as_ref().subcols(d, mb));
        } else {
            let mut q = ws.q.as_mut();
            q.fill(0.0);
            for i in 0..m {
                q[(i, i)] = 1.0;
            }
        }
        {
            let (q, nn) = (ws.q.as_ref(), ws.nn.as_ref());
            let mut b = ws.bb.as_mut();
            for j in 0..ra {
                for i in 0..mb {
                    let mut acc = 0.0;
                    for p in 0..m {
                        acc += q[(p, i)] * nn[(p, j)];
                    }
                    b[(i, j)] = acc;
                }
            }
        }
        let pb = mb.min(ra);
        let rb = if pb == 0 {
            0
        } else {
            backend.singular_values(
                ws.bb.as_ref().submatrix(0, 0, mb, ra),
                &mut ws.s_b[..pb],
                ws.stack.stack(),
            )?;
            ws.s_b[..pb]
                .iter()
                .take_while(|&&x| x > tol.singular * tau)
                .count()
        };
        out.rank = d + rb;
        // Unbounded directions.
        for q in 0..d {
            out.sigma[q] = f64::INFINITY;
            for i in 0..m {
                out.axes[q][i] = ws.u_t2[(i, q)];
            }
        }
        // The basis P (m × mb) of the bounded part whose first rb columns span the
        // nondegenerate subspace: Q itself when nothing is degenerate, else Q U_B.
        if rb < mb && pb > 0 {
            backend.svd(
                ws.bb.as_ref().submatrix(0, 0, mb, ra),
                &mut ws.s_b[..pb],
                Some(ws.u_b.as_mut().submatrix_mut(0, 0, mb, mb)),
                None,
                ws.stack.stack(),
            )?;
            let (q, ub) = (ws.q.as_ref(), ws.u_b.as_ref());
            let mut p = ws.p.as_mut();
            for j in 0..mb {
                for i in 0..m {
                    let mut acc = 0.0;
                    for r in 0..mb {
                        acc += q[(i, r)] * ub[(r, j)];
                    }
                    p[(i, j)] = acc;
                }
            }
        } else {
            ws.p.as_mut()
                .submatrix_mut(0, 0, m, mb)
                .copy_from(ws.q.as_ref().submatrix(0, 0, m, mb));
        }
        // Zero semi-axes along the degenerate directions.
        for j in rb..mb {
            out.sigma[d + j] = 0.0;
            for i in 0..m {
                out.axes[d + j][i] = ws.p[(i, j)];
            }
        }
        if rb == 0 {
            return Ok(());
        }
        // C = P_rbᵀ M = P_rbᵀ N Σ_1⁻¹ (rb × ra, padded to at least rb columns): its singular
        // values are the nonzero semi-axes, its left vectors (in the basis P) the axes.
        let cols = ra.max(rb);
        {
            let (p, nn) = (ws.p.as_ref(), ws.nn.as_ref());
            let mut cc = ws.cc.as_mut().submatrix_mut(0, 0, rb, cols);
            cc.fill(0.0);
            for j in 0..ra {
                let inv = 1.0 / ws.s_a[j];
                for i in 0..rb {
                    let mut acc = 0.0;
                    for r in 0..m {
                        acc += p[(r, i)] * nn[(r, j)];
                    }
                    cc[(i, j)] = acc * inv;
                }
            }
        }
        let u = self
            .settings
            .axes
            .then(|| ws.u_c.as_mut().submatrix_mut(0, 0, rb, rb));
        backend.svd(
            ws.cc.as_ref().submatrix(0, 0, rb, cols),
            &mut ws.s_cc[..rb],
            u,
            None,
            ws.stack.stack(),
        )?;
        // σ(M) = 2^(task_exp − ew) σ(C): J_T,sel and W were divided by those powers of two.
        let e = ws.task_exp - ew;
        for j in 0..rb {
            out.sigma[d + j] = ldexp(ws.s_cc[j], e);
            if self.settings.axes {
                for i in 0..m {
                    let mut acc = 0.0;
                    for r in 0..rb {
                        acc += ws.p[(i, r)] * ws.u_c[(r, j)];
                    }
                    out.axes[d + j][i] = acc;
                }
            }
        }
        Ok(())
    }
}
