//! Per-thread buffers of the analysis, sized once for a mechanism and task.

use faer::Mat;
use wsmap_svd::{SvdBackend, SvdWorkspace, Vectors};

use crate::{AnalysisError, Ellipsoid};

/// Every buffer [`crate::Analyzer::evaluate`] touches. Create once per thread.
pub struct Workspace {
    /// J_T,sel divided by `2^task_exp`.
    pub(crate) jsel: Mat<f64>,
    pub(crate) task_exp: i32,
    pub(crate) s_tau: Vec<f64>,
    /// J_c with its rows equilibrated.
    pub(crate) jc: Mat<f64>,
    pub(crate) s_c: Vec<f64>,
    pub(crate) v_c: Mat<f64>,
    pub(crate) sa: Mat<f64>,
    pub(crate) s_a: Vec<f64>,
    pub(crate) v_a: Mat<f64>,
    pub(crate) js: Mat<f64>,
    pub(crate) t2: Mat<f64>,
    pub(crate) s_t2: Vec<f64>,
    pub(crate) u_t2: Mat<f64>,
    /// N = J_T S V_1, Q (basis of R(U_2)^⊥), B = Qᵀ N, its U, P = Q U_B, C = P_rᵀ M.
    pub(crate) nn: Mat<f64>,
    pub(crate) q: Mat<f64>,
    pub(crate) bb: Mat<f64>,
    pub(crate) s_b: Vec<f64>,
    pub(crate) u_b: Mat<f64>,
    pub(crate) p: Mat<f64>,
    pub(crate) cc: Mat<f64>,
    pub(crate) s_cc: Vec<f64>,
    pub(crate) u_c: Mat<f64>,
    pub(crate) mm: Mat<f64>,
    pub(crate) s_m: Vec<f64>,
    pub(crate) u_m: Mat<f64>,
    pub(crate) stack: SvdWorkspace,
}

impl Workspace {
    pub(crate) fn new(m: usize, n: usize, c: usize, na: usize, backend: &dyn SvdBackend) -> Self {
        let w = n.max(m);
        let mut shapes = Vec::new();
        if c > 0 {
            shapes.push((c, n, Vectors::None, Vectors::Full));
        }
        shapes.push((m, n, Vectors::None, Vectors::None));
        for k in 1..=w.max(na) {
            shapes.push((na.max(m), k, Vectors::None, Vectors::Full));
            shapes.push((na, k, Vectors::None, Vectors::Full));
            shapes.push((k, k, Vectors::None, Vectors::Full));
            for r in 1..=m {
                // T_2, B, C and M: every row count up to m.
                shapes.push((r, k, Vectors::Full, Vectors::None));
                shapes.push((r, k, Vectors::Thin, Vectors::None));
                shapes.push((r, k, Vectors::None, Vectors::None));
            }
        }
        Self {
            jsel: Mat::zeros(m, n),
            task_exp: 0,
            s_tau: vec![0.0; m.max(1)],
            jc: Mat::zeros(c, n),
            s_c: vec![0.0; n.max(c)],
            v_c: Mat::zeros(n, n),
            sa: Mat::zeros(na.max(m), w),
            s_a: vec![0.0; w],
            v_a: Mat::zeros(w, w),
            js: Mat::zeros(m, n),
            t2: Mat::zeros(m, n),
            s_t2: vec![0.0; m],
            u_t2: Mat::zeros(m, m),
            nn: Mat::zeros(m, w),
            q: Mat::zeros(m, m),
            bb: Mat::zeros(m, w),
            s_b: vec![0.0; m],
            u_b: Mat::zeros(m, m),
            p: Mat::zeros(m, m),
            cc: Mat::zeros(m, w.max(m)),
            s_cc: vec![0.0; m],
            u_c: Mat::zeros(m, m),
            mm: Mat::zeros(m, w.max(na)),
            s_m: vec![0.0; m],
            u_m: Mat::zeros(m, m),
            stack: SvdWorkspace::for_backend(backend, &shapes),
        }
    }

    /// SVD of `mm[..m, ..cols]` (cols ≥ m) into `out`'s finite axes, starting at slot `d`.
    pub(crate) fn ellipsoid_of_m(
        &mut self,
        m: usize,
        cols: usize,
        d: usize,
        axes: bool,
        backend: &dyn SvdBackend,
        out: &mut Ellipsoid,
    ) -> Result<(), AnalysisError> {
        let u = if axes { Some(self.u_m.as_mut()) } else { None };
        backend.svd(
            self.mm.as_ref().submatrix(0, 0, m, cols),
            &mut self.s_m[..m],
            u,
            None,
            self.stack.stack(),
        )?;
        for j in 0..m - d {
            out.sigma[d + j] = self.s_m[j];
            if axes {
                for i in 0..m {
                    out.axes[d + j][i] = self.u_m[(i, j)];
                }
            }
        }
        Ok(())
    }
}
