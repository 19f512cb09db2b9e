//! wsmap's batch engine: evaluate millions of configurations in parallel, aggregate maps and
//! global indices, write MCAP.
//!
//! Stages (REACH's seams): sampling (`wsmap-sampler`) → kinematics (`wsmap-mechanism`) →
//! analysis (`wsmap-analysis`) → aggregation ([`maps`]) → output (`wsmap-mcap`). The job file
//! ([`job`]) wires them; [`pipeline`] runs them with one worker per thread.

pub mod chunk;
pub mod maps;
pub mod pipeline;

pub use chunk::{ChunkBuf, Worker, MEASURES};
pub use pipeline::{Plan, Progress};
