//! wsmap's batch engine: evaluate millions of configurations in parallel, aggregate maps and
//! global indices, write MCAP.
//!
//! Stages (REACH's seams): sampling (`wsmap-sampler`) → kinematics (`wsmap-mechanism`) →
//! analysis (`wsmap-analysis`) → aggregation ([`maps`]) → output (`wsmap-mcap`). The job file
//! ([`job`]) wires them; [`pipeline`] runs them with one worker per thread; [`run`] does a
//! whole job.

pub mod bench;
pub mod chunk;
mod error;
pub mod exact;
pub mod job;
pub mod maps;
pub mod merge;
pub mod pipeline;
pub mod run;
pub mod state;
pub mod table;
mod voxels;

pub use chunk::{ChunkBuf, EvalError, Evaluator, Worker, MEASURES};
pub use error::EngineError;
pub use job::Job;
pub use pipeline::{Plan, Progress};
pub use run::{run_job, RunOptions, RunReport};
