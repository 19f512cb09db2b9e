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

impl Model {
    /// A bound on the distance of the task position (`Data::task_pose`'s translation) from
    /// the world origin, for configurations whose column `i` lies in `ranges[i]`.
    pub fn position_bound(&self, ranges: &[(f64, f64)]) -> f64 {
        let big = |&(lo, hi): &(f64, f64)| f64::abs(lo).max(hi.abs());
        match self {
            Model::Serial(m) => m.chain().reach(ranges),
            Model::Closed(m) => m.position_bound(ranges),
            // The pose's translation is the first columns (x, y[, z]).
            Model::Parallel(m) => {
                let t = if m.is_planar() { 2 } else { 3 };
                ranges
                    .iter()
                    .take(t)
                    .map(|r| big(r).powi(2))
                    .sum::<f64>()
                    .sqrt()
            }
            // The task pose stays at the origin.
            Model::Direct(_) => 0.0,
        }
    }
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
