//! Engine errors: each names the file and field (or the output path) and the value.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The job file is malformed or a field is out of range.
    #[error("{file}: {message}")]
    Job { file: PathBuf, message: String },
    #[error(transparent)]
    Mechanism(#[from] wsmap_mechanism::MechanismError),
    /// The sampler does not fit the mechanism or the set is too large.
    #[error("{file}: [sampler]: {source}")]
    Sampler {
        file: PathBuf,
        #[source]
        source: wsmap_sampler::SamplerError,
    },
    #[error("{file}: {source}")]
    Analysis {
        file: PathBuf,
        #[source]
        source: wsmap_analysis::AnalysisError,
    },
    #[error(transparent)]
    Output(#[from] wsmap_mcap::Error),
    /// An input MCAP file that cannot be read, is damaged or unfinished (a merge's input).
    #[error(transparent)]
    Input(wsmap_mcap::Error),
    /// Inputs of a merge that do not belong together, or lack what a merge needs; the
    /// message names the files.
    #[error("{0}")]
    Merge(String),
    /// A thread count out of bounds.
    #[error("{0}")]
    Threads(String),
    /// The worker threads could not be started (a process or memory limit): exit status 1.
    #[error("{0}")]
    Resources(String),
}
