//! The one error type of this crate.

use std::io;
use std::path::PathBuf;

/// Everything that can go wrong while writing or inspecting a wsmap MCAP file.
///
/// Every variant that touches the file system names the path involved, so the engine can
/// print the error as-is (e.g. "failed writing output out.mcap (via
/// out.mcap.host-123-0.wsmap-tmp): No space left on device (os error 28)").
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The output path has no file name component (e.g. `/` or `dir/..`) or names something
    /// other than a regular file (a directory, a device, a FIFO).
    #[error("invalid output path {}: {reason}", path.display())]
    InvalidPath {
        /// The path as given.
        path: PathBuf,
        /// What is wrong with it.
        reason: &'static str,
    },

    /// The temporary output file could not be created (missing or read-only directory, ...).
    #[error(
        "cannot create output {} (temporary file {}): {source}",
        path.display(),
        temp.display()
    )]
    Create {
        /// The final output path.
        path: PathBuf,
        /// The temporary file that was being created.
        temp: PathBuf,
        /// The underlying I/O error.
        source: io::Error,
    },

    /// Writing to the temporary file failed (full disk, I/O error, ...). The temporary file
    /// has been (or, on drop, will be) removed; nothing appears at the final path.
    #[error(
        "failed writing output {} (via {}): {source}",
        path.display(),
        temp.display()
    )]
    Write {
        /// The final output path.
        path: PathBuf,
        /// The temporary file being written.
        temp: PathBuf,
        /// The underlying I/O error.
        source: io::Error,
    },

    /// The mcap crate rejected an operation for a reason other than I/O.
    #[error("MCAP error writing {}: {source}", path.display())]
    Mcap {
        /// The final output path.
        path: PathBuf,
        /// The error reported by the mcap crate.
        source: mcap::McapError,
    },

    /// An earlier write failed; the writer refuses further work so the first error is not
    /// buried under follow-up failures.
    #[error("MCAP output {} is unusable after an earlier error: {first}", path.display())]
    Poisoned {
        /// The final output path.
        path: PathBuf,
        /// The message of the first error.
        first: String,
    },

    /// Renaming the finished temporary file to its final name failed.
    #[error("cannot rename {} to {}: {source}", temp.display(), path.display())]
    Rename {
        /// The final output path.
        path: PathBuf,
        /// The finished temporary file.
        temp: PathBuf,
        /// The underlying I/O error.
        source: io::Error,
    },

    /// A topic was added twice, or a channel handle was used with the wrong writer.
    #[error("channel error for topic {topic:?}: {reason}")]
    Channel {
        /// The topic concerned.
        topic: String,
        /// What is wrong.
        reason: String,
    },

    /// Data handed to a `write_*` method is inconsistent (slice lengths, names, ...).
    /// Nothing was written.
    #[error("invalid data for topic {topic:?}: {reason}")]
    InvalidData {
        /// The topic the data was meant for.
        topic: String,
        /// What is wrong.
        reason: String,
    },

    /// The file could not be read by [`inspect`](crate::inspect).
    #[error("cannot read MCAP file {}: {source}", path.display())]
    Read {
        /// The file being read.
        path: PathBuf,
        /// The underlying I/O error.
        source: io::Error,
    },

    /// The file is not a valid MCAP file, or its summary section is missing or corrupt.
    #[error("invalid MCAP file {}: {reason}", path.display())]
    Invalid {
        /// The file being read.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },

    /// The file is damaged, or not an MCAP file: a record, field or CRC at byte `offset` is
    /// wrong (found by [`inspect`](crate::inspect)'s checks before anything is parsed).
    #[error("{}: byte {offset}: {reason}", path.display())]
    Corrupt {
        /// The file being read.
        path: PathBuf,
        /// Where in the file the fault is.
        offset: u64,
        /// What is wrong, naming the record and field.
        reason: String,
    },

    /// The file ends early: it is unfinished (its writer was interrupted before writing the
    /// summary and footer) or was cut off.
    #[error("{}: byte {offset}: {reason}", path.display())]
    Truncated {
        /// The file being read.
        path: PathBuf,
        /// Where the file ends, or the record it ends inside.
        offset: u64,
        /// What is missing.
        reason: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
