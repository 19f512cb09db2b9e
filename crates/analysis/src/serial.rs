//! The serial fast path (docs/theory.md §6): no constraints, every coordinate active, so S = I
//! and the velocity ellipsoid is the image of M = J_T,sel W_v⁻¹.

use wsmap_svd::SvdBackend;

use crate::scale::{self, ldexp};
use crate::{AnalysisError, Analyzer, Case, Ellipsoid, Workspace};

impl Analyzer {
    /// M = J_T,sel W⁻¹ (padded with zero columns to at least m). A semi-axis is zero where
    /// J_T,sel itself loses rank: σ_i(J_T,sel) ≤ tol · σ_1(J_T,sel) (the general path's test
    /// with S = I, independent of the weights); unweighted, M = J_T,sel and one SVD decides.
    pub(crate) fn serial(
        &self,
        ws: &mut Workspace,
        w: &[f64],
        backend: &dyn SvdBackend,
        out: &mut Ellipsoid,
    ) -> Result<(), AnalysisError> {
        let m = self.task_dim();
        let cols = self.n.max(m);
        let mut mm = ws.mm.as_mut().submatrix_mut(0, 0, m, cols);
        mm.fill(0.0);
        for (j, &wj) in w.iter().enumerate() {
            let a = self.active[j];
            for i in 0..m {
                mm[(i, j)] = ws.jsel[(i, a)] / wj;
            }
        }
        // Weights can take M out of the range J_T,sel was brought into.
        let em = scale::range_exponent(scale::max_abs(mm.as_ref()));
        scale::scale_down(mm.as_mut(), em);
        ws.ellipsoid_of_m(m, cols, 0, self.settings.axes, backend, out)?;
        let tol = self.settings.tolerances.singular;
        let rank = if w.iter().all(|&x| x == 1.0) {
            count_above(&out.sigma[..m], tol)
        } else {
            let p = m.min(self.n);
            backend.singular_values(ws.jsel.as_ref(), &mut ws.s_tau[..p], ws.stack.stack())?;
            count_above(&ws.s_tau[..p], tol)
        };
        let e = ws.task_exp + em;
        for (i, s) in out.sigma[..m].iter_mut().enumerate() {
            *s = if i < rank { ldexp(*s, e) } else { 0.0 };
        }
        out.rank = rank;
        out.case = Case::One;
        out.feasible_dim = self.n;
        Ok(())
    }

    /// Whether singular values `sigma` of the serial matrix M (descending, from a batched
    /// kernel, unscaled) settle the classification without the per-configuration path: M in
    /// the range where no prescaling is needed, and every semi-axis certainly above the
    /// singular tolerance. With weights W, σ_i(J_T,sel)/σ_1(J_T,sel) ≥ (σ_i(M)/σ_1(M)) ·
    /// (min w / max w), hence the wider band. Then the configuration is manipulable, rank m,
    /// and the semi-axes are `sigma` as they are.
    pub fn serial_decided(&self, sigma: &[f64]) -> bool {
        match sigma {
            [] => true,
            [s1, .., sm] | [s1 @ sm] => in_range(*s1) && *sm > self.serial_band * *s1,
        }
    }
}

/// Descending `s`: how many exceed `tol · s[0]`.
fn count_above(s: &[f64], tol: f64) -> usize {
    match s.first() {
        Some(&s0) => s.iter().take_while(|&&x| x > tol * s0).count(),
        None => 0,
    }
}

/// σ_1 of a matrix that needs no prescaling (`scale::range_exponent` 0 for every entry).
#[inline(always)]
pub(crate) fn in_range(s1: f64) -> bool {
    // Entries are ≥ σ_1/√(6·42) and ≤ σ_1: inside [2^-400, 2^400] when σ_1 is 2^±390.
    (f64::from_bits((1023 - 390) << 52)..=f64::from_bits((1023 + 390) << 52)).contains(&s1)
}
