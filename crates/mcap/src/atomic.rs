//! [`AtomicOutput`]: a file written under a unique temporary name beside its destination and
//! renamed onto it only when finished, so readers see the previous file or the whole new one.

use std::fs::{self, File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// Suffix of every temporary file: `rm -- *.wsmap-tmp` removes what a killed run left.
pub const TEMP_SUFFIX: &str = ".wsmap-tmp";

static NEXT_TEMP: AtomicU64 = AtomicU64::new(0);

/// A destination path and its temporary file, `<file name>.<host>-<pid>-<n>.wsmap-tmp` in the
/// same directory (so the rename is atomic), created exclusively: concurrent writers of one
/// path each write their own file, and the last to finish wins with a whole file.
///
/// Dropped without [`persist`](Self::persist) (an error, a panic unwinding), it removes the
/// temporary file. A run killed outright (SIGKILL, power loss) leaves it behind; the next
/// writer of the same path on the same host removes those whose process is gone (Linux).
#[derive(Debug)]
pub struct AtomicOutput {
    path: PathBuf,
    temp: PathBuf,
    persisted: bool,
}

impl AtomicOutput {
    /// Checks `path` and creates its temporary file.
    ///
    /// Refuses ([`Error::InvalidPath`]) a path without a file name and an existing target that
    /// is not a regular file (a directory, a character or block device, a FIFO, a socket):
    /// replacing a device or a FIFO by a regular file is never what was meant. A symbolic link
    /// to a regular file is followed: the file it points to is replaced.
    pub fn create(path: &Path) -> Result<(Self, File)> {
        let invalid = |reason: &'static str| Error::InvalidPath {
            path: path.to_owned(),
            reason,
        };
        let name = path
            .file_name()
            .ok_or_else(|| invalid("it has no file name"))?;
        let mut target = path.to_owned();
        if let Ok(meta) = fs::symlink_metadata(path) {
            let meta = if meta.file_type().is_symlink() {
                let real =
                    fs::metadata(path).map_err(|_| invalid("it is a symbolic link to nothing"))?;
                target = fs::canonicalize(path)
                    .map_err(|_| invalid("its symbolic link cannot be resolved"))?;
                real
            } else {
                meta
            };
            if !meta.is_file() {
                return Err(invalid(kind_of(&meta.file_type())));
            }
        }
        // A symbolic link's target is what gets replaced: its name anchors the temporary.
        let name = target.file_name().unwrap_or(name);
        let prefix = format!("{}.{}-", name.to_string_lossy(), host_tag());
        remove_stale(&target, &prefix);
        let pid = std::process::id();
        // A stale name from a recycled pid (or a clock-free restart) is skipped, never reused.
        for _ in 0..64 {
            let n = NEXT_TEMP.fetch_add(1, Ordering::Relaxed);
            let temp = target.with_file_name(format!("{prefix}{pid}-{n}{TEMP_SUFFIX}"));
            match OpenOptions::new().write(true).create_new(true).open(&temp) {
                Ok(file) => {
                    let out = Self {
                        path: target,
                        temp,
                        persisted: false,
                    };
                    return Ok((out, file));
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(source) => {
                    return Err(Error::Create {
                        path: path.to_owned(),
                        temp,
                        source,
                    })
                }
            }
        }
        Err(Error::Create {
            path: path.to_owned(),
            temp: target.with_file_name(format!("{prefix}{pid}-*{TEMP_SUFFIX}")),
            source: io::Error::new(io::ErrorKind::AlreadyExists, "no free temporary name"),
        })
    }

    /// The destination (a symbolic link's target).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary file being written.
    pub fn temp(&self) -> &Path {
        &self.temp
    }

    /// Makes `file` (the one [`create`](Self::create) returned, fully written) durable and
    /// moves it into place: fsync of the file, rename, fsync of the directory, so that after a
    /// crash the destination holds the old file or the whole new one.
    pub fn persist(mut self, file: File) -> Result<PathBuf> {
        let write = |source| Error::Write {
            path: self.path.clone(),
            temp: self.temp.clone(),
            source,
        };
        file.sync_all().map_err(write)?;
        drop(file);
        fs::rename(&self.temp, &self.path).map_err(|source| Error::Rename {
            path: self.path.clone(),
            temp: self.temp.clone(),
            source,
        })?;
        self.persisted = true;
        sync_dir(&self.path).map_err(|source| Error::Write {
            path: self.path.clone(),
            temp: self.temp.clone(),
            source,
        })?;
        Ok(self.path.clone())
    }
}

impl Drop for AtomicOutput {
    fn drop(&mut self) {
        if !self.persisted {
            // Best effort: Drop cannot report errors, and a missing file is fine.
            let _ = fs::remove_file(&self.temp);
        }
    }
}

fn kind_of(t: &fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() {
            return "it is a character device (wsmap writes regular files only)";
        }
        if t.is_block_device() {
            return "it is a block device (wsmap writes regular files only)";
        }
        if t.is_fifo() {
            return "it is a FIFO (wsmap writes regular files only)";
        }
        if t.is_socket() {
            return "it is a socket (wsmap writes regular files only)";
        }
    }
    if t.is_dir() {
        "it is a directory"
    } else {
        "it is not a regular file (wsmap writes regular files only)"
    }
}

/// The host name reduced to characters safe in a file name.
fn host_tag() -> String {
    let h: String = crate::writer::host_name()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if h.is_empty() {
        "host".into()
    } else {
        h
    }
}

/// Removes `<prefix><pid>-<n>.wsmap-tmp` files beside `target` whose process no longer runs
/// (Linux `/proc`; elsewhere nothing is removed). Only this host's are considered: on a shared
/// file system another host's pid says nothing here.
fn remove_stale(target: &Path, prefix: &str) {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return;
    }
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(rest) = name
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(|n| n.strip_suffix(TEMP_SUFFIX))
        else {
            continue;
        };
        let Some((pid, n)) = rest.split_once('-') else {
            continue;
        };
        let (Ok(pid), Ok(_)) = (pid.parse::<u32>(), n.parse::<u64>()) else {
            continue;
        };
        if pid != std::process::id() && !proc.join(pid.to_string()).exists() {
            let _ = fs::remove_file(entry.path());
        }
    }
}

/// fsync of the directory holding `path`, so the rename itself survives a crash. File systems
/// that cannot sync a directory (EINVAL) have nothing to make durable that way.
fn sync_dir(path: &Path) -> io::Result<()> {
    #[cfg(unix)]
    {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        match File::open(dir).and_then(|d| d.sync_all()) {
            Err(e) if e.kind() == io::ErrorKind::InvalidInput => Ok(()),
            r => r,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        Ok(())
    }
}
