//! Design-space exploration: sweep a mechanism's dimensions (link lengths, offsets, radii) and
//! compare the whole-workspace quality of every design, in process on the batch engine.
//!
//! Stages: the sweep file ([`spec`]) → the design sequence ([`designs`]: design `i` depends
//! only on `i`) → per design, the base mechanism file with its parameters set ([`path`], and
//! [`urdf`] for numbers inside its URDF),
//! evaluated on a prefix of the job's configuration sequence ([`run`]) → Pareto ranks
//! ([`pareto`]) → a table. See docs/sweep.md.

pub mod bench;
pub mod designs;
pub mod merge;
pub mod output;
pub mod pareto;
pub mod path;
pub mod run;
pub mod spec;
pub mod table;
pub mod urdf;

use std::path::PathBuf;

pub use run::{run, run_checkpointed, Checkpoint, Progress, Row, SweepOptions};
pub use spec::Sweep;

/// Sweep errors: each names the file and field (or the parameter) and the value.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{file}: {message}", file = file.display())]
    Input { file: PathBuf, message: String },
    #[error("{file}: [designs]: {source}", file = file.display())]
    Sampler {
        file: PathBuf,
        #[source]
        source: wsmap_sampler::SamplerError,
    },
    #[error(transparent)]
    Engine(wsmap_engine::EngineError),
}
