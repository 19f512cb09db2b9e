//! Backend names (`--svd NAME`, `--backends`) resolved in one place: per-matrix backends of the
//! registry, the batched Jacobi, and names compiled out behind a feature.

use std::fmt;

use crate::batch::BatchJacobi;
use crate::{backend_by_name, backend_names, JacobiSvd, SvdBackend};
use wsmap_simd::Isa;

/// Names of backends this build lacks, with the wsmap-svd feature that adds them, so that
/// asking for one says how to get it instead of "unknown".
#[cfg(not(feature = "lapack"))]
const FEATURE_GATED: &[(&str, &str)] = &[("lapack-dgesdd", "lapack"), ("lapack-dgesvd", "lapack")];
#[cfg(feature = "lapack")]
const FEATURE_GATED: &[(&str, &str)] = &[];

/// A resolved backend name.
#[derive(Clone, Copy)]
pub enum Backend {
    /// One matrix per call, through the [`SvdBackend`] trait.
    PerMatrix(&'static dyn SvdBackend),
    /// Lanes of same-shape matrices per call ([`BatchJacobi::NAME`] or one of
    /// [`BatchJacobi::ISA_NAMES`]).
    Batched(BatchJacobi),
}

impl Backend {
    /// The per-matrix backend: itself, or for the batch the scalar [`JacobiSvd`] (the same
    /// algorithm with the same results), for the paths the batch does not cover (one matrix
    /// at a time, shapes beyond [`BatchJacobi::MAX_ROWS`] × [`BatchJacobi::MAX_COLS`]).
    pub fn per_matrix(&self) -> &'static dyn SvdBackend {
        static JACOBI: JacobiSvd = JacobiSvd;
        match self {
            Backend::PerMatrix(b) => *b,
            Backend::Batched(_) => &JACOBI,
        }
    }

    /// The batched kernel, if this is one.
    pub fn batch(&self) -> Option<BatchJacobi> {
        match self {
            Backend::PerMatrix(_) => None,
            Backend::Batched(b) => Some(*b),
        }
    }
}

impl fmt::Debug for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Backend::PerMatrix(b) => f.debug_tuple("PerMatrix").field(&b.name()).finish(),
            Backend::Batched(b) => f.debug_tuple("Batched").field(b).finish(),
        }
    }
}

/// Why [`resolve`] rejected a name. Every message names the alternatives.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum UnknownBackend {
    /// A backend this build leaves out (e.g. `lapack-dgesdd` without the `lapack` feature).
    #[error(
        "SVD backend `{name}` is not in this build: it needs wsmap-svd's `{feature}` feature \
         (e.g. `cargo build --release -p wsmap-cli --features wsmap-svd/{feature}`)"
    )]
    NeedsFeature {
        /// The name asked for.
        name: String,
        /// The wsmap-svd feature that compiles it in.
        feature: &'static str,
    },
    /// A batch variant forced onto an instruction set this CPU lacks.
    #[error(
        "SVD backend `{name}`: this CPU lacks the {} instructions it is forced onto \
         (available: {})",
        .isa.name(),
        Available
    )]
    MissingIsa {
        /// The name asked for.
        name: String,
        /// The instruction set it names.
        isa: Isa,
    },
    /// No backend of that name in any build.
    #[error("unknown SVD backend `{name}` (available: {})", Available)]
    Unknown {
        /// The name asked for.
        name: String,
    },
}

/// The list of names in error messages, with what the batch names mean (no other text
/// explains them at the point of failure).
struct Available;

impl fmt::Display for Available {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}; {} (batched Jacobi, several matrices per call on the CPU's widest SIMD)",
            backend_names().join(", "),
            BatchJacobi::NAME
        )?;
        let isas: Vec<&str> = isa_names().collect();
        if !isas.is_empty() {
            write!(
                f,
                "; {} (the batch forced onto one instruction set, for comparisons)",
                isas.join(", ")
            )?;
        }
        Ok(())
    }
}

/// The batch variants this CPU runs.
fn isa_names() -> impl Iterator<Item = &'static str> {
    Isa::ALL
        .into_iter()
        .zip(BatchJacobi::ISA_NAMES)
        .filter(|(isa, _)| isa.is_available())
        .map(|(_, n)| n)
}

/// The backend called `name`: the one place that decides between the registry
/// ([`backend_by_name`]) and the batched Jacobi.
pub fn resolve(name: &str) -> Result<Backend, UnknownBackend> {
    if let Some(b) = backend_by_name(name) {
        return Ok(Backend::PerMatrix(b));
    }
    if name == BatchJacobi::NAME {
        return Ok(Backend::Batched(BatchJacobi::new()));
    }
    if let Some(i) = BatchJacobi::ISA_NAMES.iter().position(|&n| n == name) {
        let isa = Isa::ALL[i];
        return BatchJacobi::with_isa(isa)
            .map(Backend::Batched)
            .ok_or_else(|| UnknownBackend::MissingIsa {
                name: name.to_string(),
                isa,
            });
    }
    let name = name.to_string();
    Err(match FEATURE_GATED.iter().find(|(n, _)| *n == name) {
        Some(&(_, feature)) => UnknownBackend::NeedsFeature { name, feature },
        None => UnknownBackend::Unknown { name },
    })
}

/// Every name [`resolve`] accepts in this build on this CPU: [`backend_names`], then
/// [`BatchJacobi::NAME`], then the [`BatchJacobi::ISA_NAMES`] this CPU supports.
pub fn names() -> Vec<&'static str> {
    let mut v = backend_names().to_vec();
    v.push(BatchJacobi::NAME);
    v.extend(isa_names());
    v
}
