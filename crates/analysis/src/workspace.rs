//! Per-thread buffers of the analysis, sized once for a mechanism and task.

use faer::Mat;
use wsmap_svd::{SvdBackend, SvdWorkspace, Vectors};

use crate::{AnalysisError, Ellipsoid};

/// Every buffer [`crate::Analyzer::evaluate`] touches. Create once per thread.
pub struct Workspace {
    pub(crate) jsel: Mat<f64>,
    pub(crate) s_c: Vec<f64>,
    pub(crate) v_c: Mat<f64>,
    pub(crate) sa: Mat<f64>,
    pub(crate) s_a: Vec<f64>,
    pub(crate) v_a: Mat<f64>,
    pub(crate) js: Mat<f64>,
    pub(crate) t2: Mat<f64>,
    pub(crate) s_t2: Vec<f64>,
    pub(crate) u_t2: Mat<f64>,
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
        for k in 1..=w {
            shapes.push((na.max(m), k, Vectors::None, Vectors::Full));
            shapes.push((na, k, Vectors::None, Vectors::Full));
            shapes.push((k, k, Vectors::None, Vectors::Full));
            shapes.push((m, k, Vectors::Thin, Vectors::None));
            shapes.push((m, k, Vectors::None, Vectors::None));
        }
        Self {
            jsel: Mat::zeros(m, n),
            s_c: vec![0.0; n.max(c)],
            v_c: Mat::zeros(n, n),
            sa: Mat::zeros(na.max(m), w),
            s_a: vec![0.0; w],
            v_a: Mat::zeros(w, w),
            js: Mat::zeros(m, n),
            t2: Mat::zeros(m, n),
            s_t2: vec![0.0; m],
            u_t2: Mat::zeros(m, m),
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
