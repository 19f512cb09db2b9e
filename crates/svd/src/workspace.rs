//! Per-thread scratch memory for [`SvdBackend`] calls.

use crate::{MemBuffer, MemStack, StackReq, SvdBackend, Vectors};

/// Owns the scratch buffer for one thread's SVD calls. Allocate once (outside the hot loop)
/// with a requirement covering every shape it will see, then pass [`SvdWorkspace::stack`] to
/// each call.
pub struct SvdWorkspace {
    buf: MemBuffer,
    req: StackReq,
}

impl SvdWorkspace {
    /// Allocates a buffer satisfying `req` (size and alignment).
    pub fn new(req: StackReq) -> Self {
        Self {
            buf: MemBuffer::new(req),
            req,
        }
    }

    /// Sized for the largest of `shapes`, each `(m, n, u, v)` as passed to
    /// [`SvdBackend::scratch_req`]. Calls are sequential, so the requirements overlap
    /// (`any_of`) rather than add up.
    pub fn for_backend(
        backend: &dyn SvdBackend,
        shapes: &[(usize, usize, Vectors, Vectors)],
    ) -> Self {
        let req = shapes.iter().fold(StackReq::EMPTY, |acc, &(m, n, u, v)| {
            acc.or(backend.scratch_req(m, n, u, v))
        });
        Self::new(req)
    }

    /// The requirement this workspace was sized for.
    pub fn req(&self) -> StackReq {
        self.req
    }

    /// The scratch stack to hand to [`SvdBackend::svd`].
    pub fn stack(&mut self) -> &mut MemStack {
        MemStack::new(&mut self.buf)
    }
}

impl std::fmt::Debug for SvdWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SvdWorkspace")
            .field("req", &self.req)
            .finish()
    }
}
