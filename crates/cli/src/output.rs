//! Output files written under a temporary name and renamed on success, so an interrupted or
//! failed run leaves the previous file or none, never half a file.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use wsmap_mcap::AtomicOutput;

use crate::CliError;

/// `println!` for reports on standard output: a failed write (a full disk behind `>`) ends the
/// command with [`CliError::Stdout`] instead of a panic. Use in functions returning
/// `Result<_, CliError>`.
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::output::stdout_line(format_args!($($t)*))?
    };
}

/// `eprintln!` that never panics: with standard error closed or full there is nowhere left to
/// report to.
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// One line on standard output.
pub fn stdout_line(line: std::fmt::Arguments<'_>) -> Result<(), CliError> {
    let mut out = io::stdout().lock();
    writeln!(out, "{line}").map_err(CliError::Stdout)
}

/// Text on standard output, as it is (no newline added).
pub fn stdout_text(text: &str) -> Result<(), CliError> {
    let mut out = io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(CliError::Stdout)
}

/// Where results go: a file (atomically replaced) or standard output.
pub enum Output {
    File(AtomicFile),
    Stdout(io::BufWriter<io::Stdout>),
}

impl Output {
    pub fn open(path: Option<&Path>) -> Result<Self, CliError> {
        Ok(match path {
            Some(p) => Output::File(AtomicFile::create(p)?),
            None => Output::Stdout(BufWriter::new(io::stdout())),
        })
    }

    pub fn writer(&mut self) -> &mut dyn Write {
        match self {
            Output::File(f) => &mut f.out,
            Output::Stdout(s) => s,
        }
    }

    /// Flush and, for a file, move it into place.
    pub fn commit(self) -> Result<(), CliError> {
        match self {
            Output::File(f) => f.commit(),
            Output::Stdout(mut s) => s.flush().map_err(|source| CliError::Write {
                path: "<stdout>".into(),
                source,
            }),
        }
    }

    pub fn path(&self) -> PathBuf {
        match self {
            Output::File(f) => f.path.clone(),
            Output::Stdout(_) => "<stdout>".into(),
        }
    }
}

/// A file written through [`wsmap_mcap::AtomicOutput`]: a unique temporary file beside the
/// destination, renamed onto it by [`commit`](Self::commit), removed if dropped before.
pub struct AtomicFile {
    path: PathBuf,
    out: BufWriter<File>,
    guard: AtomicOutput,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<Self, CliError> {
        let (guard, file) = AtomicOutput::create(path).map_err(CliError::Mcap)?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            guard,
        })
    }

    pub fn commit(self) -> Result<(), CliError> {
        let path = self.path;
        let file = self.out.into_inner().map_err(|e| CliError::Write {
            path: path.clone(),
            source: e.into_error(),
        })?;
        self.guard.persist(file).map_err(CliError::Mcap)?;
        Ok(())
    }
}

/// Shortest round-trip form of a float (`inf`, `NaN`, `1e-17`, `0.25`).
pub fn fmt_f64(x: f64) -> String {
    format!("{x:?}")
}

/// The program as it was invoked (`argv[0]` as given: `wsmap` when installed on PATH,
/// `target/release/wsmap` or an absolute path otherwise), for hints that print a command to
/// run next: `wsmap` itself need not be on PATH.
pub fn program() -> String {
    match std::env::args_os().next() {
        Some(a) if !a.is_empty() => shell_word(&a.to_string_lossy()),
        _ => "wsmap".into(),
    }
}

/// `s` as one POSIX shell word: unchanged when it has only characters no shell treats
/// specially, single-quoted otherwise.
pub fn shell_word(s: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "/._-+:=,@%".contains(c);
    if !s.is_empty() && s.chars().all(plain) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// `n` with its noun, singular for exactly one: `1 thread`, `2 threads`, `0 configurations`.
pub fn counted(n: impl std::fmt::Display, one: &str, many: &str) -> String {
    let text = n.to_string();
    let noun = if text == "1" { one } else { many };
    format!("{text} {noun}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_words_are_quoted_only_when_needed() {
        assert_eq!(shell_word("target/release/wsmap"), "target/release/wsmap");
        assert_eq!(shell_word("wsmap-out/ur5.mcap"), "wsmap-out/ur5.mcap");
        assert_eq!(shell_word("my runs/a.mcap"), "'my runs/a.mcap'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
    }

    #[test]
    fn one_is_singular() {
        assert_eq!(counted(1, "thread", "threads"), "1 thread");
        assert_eq!(counted("1", "thread", "threads"), "1 thread");
        assert_eq!(counted(2, "thread", "threads"), "2 threads");
        assert_eq!(
            counted(0u64, "configuration", "configurations"),
            "0 configurations"
        );
    }
}
