//! The inverse-Jacobian fast path (docs/theory.md §6): pose-configured parallel mechanisms whose
//! task is their twist, `ḋ = J_inv V`, unweighted.

use faer::MatRef;
use wsmap_svd::SvdBackend;

use crate::scale::{self, ldexp};
use crate::{AnalysisError, Analyzer, Case, Ellipsoid, Workspace};

impl Analyzer {
    /// The general path's answer for coordinates `[ḋ; V]`, `J_c = [I, −J_inv]`, `J_T = [0, I]`
    /// from one SVD `J_inv = U Σ Vᵀ`: the orthonormal basis of N(J_c) is
    /// `S = [J_inv; I] G`, `G = (I + J_invᵀ J_inv)^(-1/2) = V (I + Σ²)^(-1/2) Vᵀ`, so
    /// σ(S_a) = σ_i/√(1 + σ_i²) (decided against 1), T_2 and the bounded part are `V_i/√(1 + σ_i²)`
    /// (decided against τ = ‖J_T‖ = 1), and the semi-axes are 1/σ_i along V_i. `spins` passive
    /// motions that move no task coordinate (eliminated leg spins) make case 2. Returns
    /// `false` (nothing written) in the one corner it does not cover — a passive direction
    /// that moves the task by less than the tolerance — where the caller takes the general path.
    pub(crate) fn inverse(
        &self,
        jinv: MatRef<'_, f64>,
        spins: usize,
        ws: &mut Workspace,
        backend: &dyn SvdBackend,
        out: &mut Ellipsoid,
    ) -> Result<bool, AnalysisError> {
        let t = self.task_dim();
        let tol = self.settings.tolerances;
        let mut x = ws.sa.as_mut().submatrix_mut(0, 0, t, t);
        x.copy_from(jinv.submatrix(0, 0, t, t));
        let e = scale::range_exponent(scale::max_abs(x.as_ref()));
        scale::scale_down(x.as_mut(), e);
        backend.svd(
            ws.sa.as_ref().submatrix(0, 0, t, t),
            &mut ws.s_a[..t],
            None,
            Some(ws.v_a.as_mut().submatrix_mut(0, 0, t, t)),
            ws.stack.stack(),
        )?;
        let sigma = |i: usize| ldexp(ws.s_a[i], e);
        // σ/√(1 + σ²) and 1/√(1 + σ²), without overflow for huge σ.
        let active = |x: f64| {
            if x.is_infinite() {
                1.0
            } else {
                x / x.hypot(1.0)
            }
        };
        let task = |x: f64| 1.0 / x.hypot(1.0);
        let r = (0..t)
            .take_while(|&i| active(sigma(i)) > tol.active)
            .count();
        if (r..t).any(|i| task(sigma(i)) <= tol.unstable) {
            return Ok(false);
        }
        // With eliminated leg coordinates the general path's orthonormal basis also spans the
        // legs' angular velocities, so its σ(S_a) differs from σ/√(1 + σ²) by a bounded
        // factor of the geometry: within 10⁴ of the tolerance, let the general path decide.
        if self.eliminated {
            let near = |x: f64| x > tol.active * 1e-4 && x <= tol.active * 1e4;
            if (0..t).any(|i| near(active(sigma(i)))) {
                return Ok(false);
            }
        }
        let d = t - r;
        // Zero semi-axes: the largest σ_i (the task barely moves per unit leg rate).
        let z = (0..r)
            .take_while(|&i| task(sigma(i)) <= tol.singular)
            .count();
        let rb = r - z;
        out.case = match (d, spins) {
            (0, 0) => Case::One,
            (0, _) => Case::Two,
            _ => Case::Three,
        };
        out.unbounded = d;
        out.rank = d + rb;
        out.passive_motions = d + spins;
        out.feasible_dim = t + spins;
        let v = ws.v_a.as_ref();
        let mut put = |slot: usize, value: f64, col: usize| {
            out.sigma[slot] = value;
            for k in 0..t {
                out.axes[slot][k] = v[(k, col)];
            }
        };
        // Unbounded directions: N(J_inv).
        for i in 0..d {
            put(i, f64::INFINITY, r + i);
        }
        // Finite axes: 1/σ_i, ascending in σ_i.
        for j in 0..rb {
            let src = r - 1 - j;
            put(d + j, ldexp(1.0 / ws.s_a[src], -e), src);
        }
        for j in 0..z {
            put(d + rb + j, 0.0, j);
        }
        Ok(true)
    }
}
