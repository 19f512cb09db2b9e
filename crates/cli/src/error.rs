//! Errors a user can act on: each names the file, the field or line, and the value.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Mechanism(#[from] wsmap_mechanism::MechanismError),
    #[error("{file}: {message}")]
    Input { file: PathBuf, message: String },
    #[error("{0}")]
    Analysis(#[from] wsmap_analysis::AnalysisError),
    #[error("{file}:{line}: configuration cannot be evaluated: {message}")]
    Config {
        file: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Engine(wsmap_engine::EngineError),
    #[error(transparent)]
    Mcap(wsmap_mcap::Error),
    /// An input MCAP file that is missing, unreadable, damaged or unfinished (exit status 2;
    /// [`CliError::Mcap`] is for failures writing one).
    #[error(transparent)]
    McapInput(wsmap_mcap::Error),
    #[error("interrupted: {0} holds the configurations evaluated so far (marked incomplete)")]
    Interrupted(PathBuf),
}

impl CliError {
    /// 2 for bad input or usage, 1 for failures while running.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Write { .. } | CliError::Mcap(_) => 1,
            CliError::Engine(wsmap_engine::EngineError::Output(_)) => 1,
            CliError::Interrupted(_) => 130,
            _ => 2,
        }
    }
}
