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

/// The built-in example that `wsmap run`, `wsmap bench` and Python's `wsmap.run()` take when
/// given no job: `data/jobs/ur5.toml` with its UR5 model, compiled in.
pub mod builtin {
    /// The job's text (its `mechanism` is `../robots/ur5.toml`).
    pub const JOB: &str = include_str!("../../../data/jobs/ur5.toml");
    /// The mechanism file's text, used in place of reading the job's `mechanism`.
    pub const MECHANISM: &str = include_str!("../../../data/robots/ur5.toml");
    /// The job file's path as the example names it (relative to the repository's root).
    pub const JOB_FILE: &str = "data/jobs/ur5.toml";
}

pub use chunk::{ChunkBuf, EvalError, Evaluator, Worker, MEASURES};
pub use error::EngineError;
pub use job::Job;
pub use pipeline::{Plan, Progress};
pub use run::{run_job, RunOptions, RunReport};
