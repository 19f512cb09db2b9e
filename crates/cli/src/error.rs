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
    /// Standard output could not be written (full disk, I/O error): exit status 1.
    #[error("cannot write to standard output: {0}")]
    Stdout(std::io::Error),
    #[error(transparent)]
    Engine(wsmap_engine::EngineError),
    #[error(transparent)]
    Sweep(wsmap_sweep::SweepError),
    #[error(transparent)]
    Mcap(wsmap_mcap::Error),
    /// An input MCAP file that is missing, unreadable, damaged or unfinished (exit status 2;
    /// [`CliError::Mcap`] is for failures writing one).
    #[error(transparent)]
    McapInput(wsmap_mcap::Error),
    #[error(
        "{}: {} holds the configurations evaluated so far (marked incomplete)",
        crate::run::signal_name(*signal),
        path.display()
    )]
    Interrupted { path: PathBuf, signal: i32 },
}

impl CliError {
    /// 2 for bad input or usage, 1 for failures while running.
    pub fn exit_code(&self) -> u8 {
        use wsmap_engine::EngineError;
        // A path that can never be written (a directory, a device, a FIFO) is bad input; any
        // other failure to write, or to get threads, happens while running.
        let output = |e: &wsmap_mcap::Error| match e {
            wsmap_mcap::Error::InvalidPath { .. } => 2,
            _ => 1,
        };
        let engine = |e: &EngineError| match e {
            EngineError::Output(e) => output(e),
            EngineError::Resources(_) => 1,
            _ => 2,
        };
        match self {
            CliError::Write { .. } | CliError::Stdout(_) => 1,
            CliError::Mcap(e) => output(e),
            CliError::Engine(e) => engine(e),
            CliError::Sweep(wsmap_sweep::SweepError::Engine(e)) => engine(e),
            // 128 + the signal, as a shell reports a process it ended (SIGINT 130, SIGTERM 143).
            CliError::Interrupted { signal, .. } => match *signal {
                s @ 1..=127 => 128 + s as u8,
                _ => 130,
            },
            _ => 2,
        }
    }
}
