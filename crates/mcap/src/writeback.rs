//! Early writeback: a file's bytes handed to the disk while the file is still being written
//! (Linux's `sync_file_range(SYNC_FILE_RANGE_WRITE)`, on a thread of its own), so that the
//! `fsync` that ends the file waits for its last steps only: the disk works while the writer
//! copies and computes. Elsewhere it does nothing, and the `fsync` writes the whole file.

use std::fs::File;

/// Bytes between two writeback requests.
const STEP: u64 = 8 << 20;

/// Requests the writeback of a file, [`STEP`] by [`STEP`], as [`Writeback::written`] says
/// its bytes are in the file. Advisory: its errors are ignored (the final `fsync` reports
/// any), and dropping it waits for the requests made.
pub(crate) struct Writeback {
    /// A second handle on the file (`None`: it could not be made; nothing is requested).
    file: Option<File>,
    /// Where the bytes not yet requested start.
    requested: u64,
    thread: Option<Thread>,
}

struct Thread {
    ends: std::sync::mpsc::Sender<(u64, u64)>,
    handle: std::thread::JoinHandle<()>,
}

impl Writeback {
    pub(crate) fn new(file: &File) -> Self {
        Self {
            file: cfg!(target_os = "linux")
                .then(|| file.try_clone().ok())
                .flatten(),
            requested: 0,
            thread: None,
        }
    }

    /// The file's bytes up to `end` are written (not held in a buffer).
    pub(crate) fn written(&mut self, end: u64) {
        if end < self.requested + STEP {
            return;
        }
        let range = (self.requested, end);
        self.requested = end;
        if self.thread.is_none() {
            let Some(file) = self.file.take() else {
                return;
            };
            let (ends, requests) = std::sync::mpsc::channel();
            let spawned = std::thread::Builder::new()
                .name("wsmap-writeback".into())
                .spawn(move || {
                    for (start, end) in requests {
                        request(&file, start, end);
                    }
                });
            match spawned {
                Ok(handle) => self.thread = Some(Thread { ends, handle }),
                Err(_) => return,
            }
        }
        if let Some(t) = &self.thread {
            // The thread ends only when this sender is dropped.
            let _ = t.ends.send(range);
        }
    }
}

impl Drop for Writeback {
    fn drop(&mut self) {
        if let Some(Thread { ends, handle }) = self.thread.take() {
            drop(ends);
            let _ = handle.join();
        }
    }
}

#[cfg(target_os = "linux")]
fn request(file: &File, start: u64, end: u64) {
    use std::os::fd::AsRawFd;
    let (Ok(offset), Ok(len)) = (i64::try_from(start), i64::try_from(end - start)) else {
        return;
    };
    // SAFETY: the descriptor is open (the thread owns `file`); the call reads no memory.
    unsafe {
        libc::sync_file_range(file.as_raw_fd(), offset, len, libc::SYNC_FILE_RANGE_WRITE);
    }
}

#[cfg(not(target_os = "linux"))]
fn request(_: &File, _: u64, _: u64) {}
