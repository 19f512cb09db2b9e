//! SVD kernels for wsmap.
//!
//! Every backend implements [`SvdBackend`]: a stateless (`Sync`) object whose calls take a
//! caller-provided [`MemStack`] sized by [`SvdBackend::scratch_req`], so the caller decides when
//! memory is allocated (faer's `StackReq` style). The per-configuration hot loop owns one
//! [`SvdWorkspace`] per thread and never allocates.
//!
//! # Backend names
//!
//! [`resolve`] turns a name (`--svd NAME`, a job's `svd` field, `wsmap bench svd --backends`)
//! into a [`Backend`]; [`names`] lists every name it accepts in this build on this CPU.
//!
//! | name | what |
//! |---|---|
//! | `faer` | faer's SVD |
//! | `jacobi` | one-sided Jacobi, preconditioned by QR ([`JacobiSvd`]) |
//! | `nalgebra` | nalgebra's SVD |
//! | `gram` | eigenvalues of the Gram matrix (fast, loses small σ) |
//! | `lapack-dgesdd`, `lapack-dgesvd` | LAPACK through system OpenBLAS; only with the `lapack` feature (`--features wsmap-svd/lapack`) |
//! | `jacobi-batch` | the batched Jacobi ([`BatchJacobi`]): 4 or 8 matrices per call on the CPU's widest SIMD, `jacobi`'s results |
//! | `jacobi-batch-avx512`, `jacobi-batch-avx2`, `jacobi-batch-portable` | `jacobi-batch` forced onto one instruction set (AVX-512F; AVX2 with FMA; no SIMD intrinsics), to compare them on one machine |

pub use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::{Mat, MatMut, MatRef};

mod faer_backend;
pub use faer_backend::FaerSvd;

mod workspace;
pub use workspace::SvdWorkspace;

mod util;

mod jacobi;
mod jacobi_kernel;
pub use jacobi::JacobiSvd;

mod batch;
pub use batch::{BatchJacobi, BatchWorkspace};
pub use wsmap_simd::{fma_peak, Arch, Isa};

mod nalgebra_backend;
pub use nalgebra_backend::NalgebraSvd;

mod gram;
pub use gram::GramSvd;

#[cfg(feature = "lapack")]
mod lapack_backend;
#[cfg(feature = "lapack")]
pub use lapack_backend::{LapackDriver, LapackSvd};

mod resolve;
pub use resolve::{names, resolve, Backend, UnknownBackend};

/// Names accepted by [`backend_by_name`], in a stable order (the default comparison order).
#[cfg(not(feature = "lapack"))]
const BACKEND_NAMES: &[&str] = &[
    FaerSvd::NAME,
    JacobiSvd::NAME,
    NalgebraSvd::NAME,
    GramSvd::NAME,
];
#[cfg(feature = "lapack")]
const BACKEND_NAMES: &[&str] = &[
    FaerSvd::NAME,
    JacobiSvd::NAME,
    NalgebraSvd::NAME,
    GramSvd::NAME,
    "lapack-dgesdd",
    "lapack-dgesvd",
];

/// Names of every [`SvdBackend`] compiled into this build (`lapack-dgesdd` and `lapack-dgesvd`
/// only with the `lapack` feature). The batched Jacobi is not an `SvdBackend` (it decomposes
/// several matrices per call): [`names`] lists its names too.
pub fn backend_names() -> &'static [&'static str] {
    BACKEND_NAMES
}

/// The per-matrix backend called `name`, or `None` if unknown or not compiled in. [`resolve`]
/// also takes the batch names and says why a name is rejected.
pub fn backend_by_name(name: &str) -> Option<&'static dyn SvdBackend> {
    static FAER: FaerSvd = FaerSvd;
    static JACOBI: JacobiSvd = JacobiSvd;
    static NALGEBRA: NalgebraSvd = NalgebraSvd;
    static GRAM: GramSvd = GramSvd;
    match name {
        FaerSvd::NAME => Some(&FAER),
        JacobiSvd::NAME => Some(&JACOBI),
        NalgebraSvd::NAME => Some(&NALGEBRA),
        GramSvd::NAME => Some(&GRAM),
        #[cfg(feature = "lapack")]
        "lapack-dgesdd" => Some(&LapackSvd::GESDD),
        #[cfg(feature = "lapack")]
        "lapack-dgesvd" => Some(&LapackSvd::GESVD),
        _ => None,
    }
}

/// Which singular vectors a call computes, for sizing scratch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Vectors {
    /// No vectors.
    None,
    /// The first `min(m, n)` vectors.
    Thin,
    /// A complete orthonormal basis (`m × m` for U, `n × n` for V).
    Full,
}

#[derive(Clone, Copy, Debug, thiserror::Error, PartialEq)]
pub enum SvdError {
    #[error("SVD did not converge for a {m}x{n} matrix")]
    NoConvergence { m: usize, n: usize },
    #[error("matrix has a non-finite entry")]
    NonFinite,
    #[error("output shape mismatch: {0}")]
    Shape(&'static str),
}

/// A dense SVD kernel.
///
/// `svd` writes the singular values of the `m × n` matrix `a` into `s[..min(m, n)]`, descending
/// and non-negative. If `u` is given it must be `m × min(m, n)` (thin) or `m × m` (full); if `v` is
/// given it must be `n × min(m, n)` or `n × n`. Then `a = U diag(s) Vᵀ` (with zero padding when
/// full), and columns of U and V are orthonormal.
pub trait SvdBackend: Send + Sync {
    /// Short name used on the command line (`--svd NAME`) and in metadata.
    fn name(&self) -> &'static str;

    /// Scratch needed by [`SvdBackend::svd`] for an `m × n` input and the requested vectors.
    fn scratch_req(&self, m: usize, n: usize, u: Vectors, v: Vectors) -> StackReq;

    fn svd(
        &self,
        a: MatRef<'_, f64>,
        s: &mut [f64],
        u: Option<MatMut<'_, f64>>,
        v: Option<MatMut<'_, f64>>,
        stack: &mut MemStack,
    ) -> Result<(), SvdError>;

    /// Singular values only (cheaper than a full decomposition).
    fn singular_values(
        &self,
        a: MatRef<'_, f64>,
        s: &mut [f64],
        stack: &mut MemStack,
    ) -> Result<(), SvdError> {
        self.svd(a, s, None, None, stack)
    }
}

/// Result of [`svd_owned`].
#[derive(Clone, Debug)]
pub struct SvdOwned {
    /// `min(m, n)` singular values, descending.
    pub s: Vec<f64>,
    /// `m × min(m, n)` (thin) or `m × m` (full); `None` for [`Vectors::None`].
    pub u: Option<Mat<f64>>,
    /// `n × min(m, n)` (thin) or `n × n` (full); `None` for [`Vectors::None`].
    pub v: Option<Mat<f64>>,
}

/// Allocating convenience wrapper around [`SvdBackend::svd`] for tests and cold paths; the same
/// `vectors` kind is computed for both U and V. Hot loops should use a [`SvdWorkspace`] and
/// preallocated outputs instead.
pub fn svd_owned(
    backend: &dyn SvdBackend,
    a: MatRef<'_, f64>,
    vectors: Vectors,
) -> Result<SvdOwned, SvdError> {
    let (m, n) = a.shape();
    let k = m.min(n);
    let (ucols, vcols) = match vectors {
        Vectors::None => (0, 0),
        Vectors::Thin => (k, k),
        Vectors::Full => (m, n),
    };
    let mut s = vec![0.0; k];
    let mut u = (vectors != Vectors::None).then(|| Mat::zeros(m, ucols));
    let mut v = (vectors != Vectors::None).then(|| Mat::zeros(n, vcols));
    let mut ws = SvdWorkspace::new(backend.scratch_req(m, n, vectors, vectors));
    backend.svd(
        a,
        &mut s,
        u.as_mut().map(|u| u.as_mut()),
        v.as_mut().map(|v| v.as_mut()),
        ws.stack(),
    )?;
    Ok(SvdOwned { s, u, v })
}
