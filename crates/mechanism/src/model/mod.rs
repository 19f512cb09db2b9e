//! The runtime models, one file per family, and [`Model`], any of them. Each is immutable and
//! implements [`Mechanism`]; the file tables that build them are in [`crate::spec`].

pub(crate) mod closed;
pub(crate) mod direct;
pub(crate) mod parallel;
pub(crate) mod serial;

use std::ops::Deref;

pub use closed::{Attachment, ChainView, ClosedMechanism};
pub use direct::DirectMechanism;
pub use parallel::{Form, ParallelMechanism};
pub use serial::{JacobianFrame, SerialMechanism};

use crate::Mechanism;

/// Any model wsmap builds from a file.
#[derive(Debug, Clone)]
pub enum Model {
    Serial(SerialMechanism),
    Closed(ClosedMechanism),
    Parallel(ParallelMechanism),
    Direct(DirectMechanism),
}

impl Deref for Model {
    type Target = dyn Mechanism;
    fn deref(&self) -> &Self::Target {
        match self {
            Model::Serial(m) => m,
            Model::Closed(m) => m,
            Model::Parallel(m) => m,
            Model::Direct(m) => m,
        }
    }
}
