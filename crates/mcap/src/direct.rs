//! The file of a writer that copies chunks (a merge), written past the page cache where the
//! system allows it (Linux `O_DIRECT`): the bytes are gathered in aligned blocks, and a thread
//! of its own writes each full block straight to the disk while the writer fills the next.
//! A merge is then bounded by the disk, not by the kernel's allocation, zeroing and writeback
//! of a page-cache copy of every byte it writes, and leaves the page cache to its inputs.
//!
//! Where direct writes are refused (a file system without them, such as tmpfs, or a device
//! that needs a larger alignment), the same blocks are written through the page cache and
//! handed to the disk as they are written (`sync_file_range`), so that the final `fsync`
//! waits for the last block only. Either way the file's bytes are the same.

use std::fs::File;
use std::io;
use std::sync::mpsc::{Receiver, SyncSender};

/// Bytes of a block: a multiple of any direct-I/O alignment in use.
const BLOCK: usize = 4 << 20;
/// The alignment of direct writes' memory, offsets and lengths (every device's logical block
/// size divides it in practice; a larger one makes the first write fail, and the file is then
/// written buffered).
const ALIGN: usize = 4096;

/// An aligned block of [`BLOCK`] bytes (a plain buffer with room to start on an aligned
/// address: a `Vec`'s heap memory does not move with it).
struct Block {
    memory: Vec<u8>,
    start: usize,
}

impl Block {
    fn new() -> Self {
        let memory = vec![0u8; BLOCK + ALIGN];
        let start = memory.as_ptr().align_offset(ALIGN);
        Self { memory, start }
    }

    fn bytes(&self) -> &[u8] {
        &self.memory[self.start..self.start + BLOCK]
    }

    fn bytes_mut(&mut self) -> &mut [u8] {
        &mut self.memory[self.start..self.start + BLOCK]
    }
}

/// A block handed to the thread: written at `offset`, then sent back with the outcome.
type Job = (Block, u64);

struct Worker {
    jobs: SyncSender<Job>,
    done: Receiver<(Block, io::Result<()>)>,
    handle: std::thread::JoinHandle<()>,
    /// Blocks sent and not yet back.
    out: usize,
}

/// An append-only file written block by block (see the module docs).
pub(crate) struct DirectFile {
    file: File,
    block: Block,
    filled: usize,
    /// Where `block` starts in the file: every byte before it was handed on.
    flushed: u64,
    /// A block back from the thread, for the next one.
    spare: Option<Block>,
    worker: Option<Worker>,
    /// The first error, kept: every later call returns it.
    failed: Option<io::ErrorKind>,
    /// Direct writes are to be tried.
    try_direct: bool,
}

impl DirectFile {
    /// Takes over `file` (empty, open for writing), to be written from its start.
    pub(crate) fn new(file: File) -> Self {
        Self::with_direct(file, true)
    }

    /// [`DirectFile::new`]; `try_direct`: false writes through the page cache only.
    fn with_direct(file: File, try_direct: bool) -> Self {
        Self {
            try_direct,
            file,
            block: Block::new(),
            filled: 0,
            flushed: 0,
            spare: None,
            worker: None,
            failed: None,
        }
    }

    pub(crate) fn write_all(&mut self, mut buf: &[u8]) -> io::Result<()> {
        self.check()?;
        while !buf.is_empty() {
            let n = buf.len().min(BLOCK - self.filled);
            self.block.bytes_mut()[self.filled..self.filled + n].copy_from_slice(&buf[..n]);
            self.filled += n;
            buf = &buf[n..];
            if self.filled == BLOCK {
                self.hand_on()?;
            }
        }
        Ok(())
    }

    fn check(&self) -> io::Result<()> {
        match self.failed {
            Some(kind) => Err(io::Error::new(kind, "an earlier write to this file failed")),
            None => Ok(()),
        }
    }

    /// Sends the full block to the thread (started on the first) and takes a free one.
    fn hand_on(&mut self) -> io::Result<()> {
        if self.worker.is_none() {
            self.worker = Some(self.start()?);
        }
        let worker = self.worker.as_mut().expect("started");
        let next = match self.spare.take() {
            Some(b) => b,
            // The second block is made on first need; after that they take turns.
            None if worker.out == 0 => Block::new(),
            None => {
                let (b, result) = worker.done.recv().map_err(|_| gone())?;
                worker.out -= 1;
                if let Err(e) = result {
                    self.failed = Some(e.kind());
                    return Err(e);
                }
                b
            }
        };
        let full = std::mem::replace(&mut self.block, next);
        worker.jobs.send((full, self.flushed)).map_err(|_| gone())?;
        worker.out += 1;
        self.flushed += BLOCK as u64;
        self.filled = 0;
        Ok(())
    }

    fn start(&self) -> io::Result<Worker> {
        let file = self.file.try_clone()?;
        let try_direct = self.try_direct;
        let (jobs, todo) = std::sync::mpsc::sync_channel::<Job>(1);
        let (back, done) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("wsmap-write".into())
            .spawn(move || {
                let mut direct = try_direct && set_direct(&file, true);
                for (block, offset) in todo {
                    let result = write_block(&file, &mut direct, block.bytes(), offset);
                    if back.send((block, result)).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Worker {
            jobs,
            done,
            handle,
            out: 0,
        })
    }

    /// Writes what is left and waits for the thread: the file then holds every byte, written
    /// as plain (not direct) from here on.
    pub(crate) fn into_file(mut self) -> io::Result<File> {
        self.check()?;
        let mut direct = false;
        if let Some(Worker {
            jobs,
            done,
            handle,
            out,
        }) = self.worker.take()
        {
            drop(jobs);
            let mut first = Ok(());
            for _ in 0..out {
                match done.recv() {
                    Ok((_, Err(e))) if first.is_ok() => first = Err(e),
                    Ok(_) => {}
                    Err(_) => first = first.and(Err(gone())),
                }
            }
            handle.join().map_err(|_| gone())?;
            first?;
        }
        // The last, partial block: buffered (a direct write would have to pad it).
        set_direct(&self.file, false);
        write_block(
            &self.file,
            &mut direct,
            &self.block.bytes()[..self.filled],
            self.flushed,
        )?;
        Ok(self.file)
    }
}

fn gone() -> io::Error {
    io::Error::other("the writing thread stopped")
}

/// Writes `bytes` at `offset`: direct while `direct` holds; a direct write refused as
/// unaligned (`EINVAL`) turns the file to buffered writes and is made again.
fn write_block(file: &File, direct: &mut bool, bytes: &[u8], offset: u64) -> io::Result<()> {
    if *direct {
        match write_at(file, bytes, offset) {
            Err(e) if e.kind() == io::ErrorKind::InvalidInput => {
                *direct = false;
                set_direct(file, false);
            }
            other => return other,
        }
    }
    write_at(file, bytes, offset)?;
    if !*direct {
        writeback(file, offset, bytes.len() as u64);
    }
    Ok(())
}

#[cfg(unix)]
fn write_at(file: &File, bytes: &[u8], offset: u64) -> io::Result<()> {
    std::os::unix::fs::FileExt::write_all_at(file, bytes, offset)
}

#[cfg(not(unix))]
fn write_at(file: &File, bytes: &[u8], offset: u64) -> io::Result<()> {
    use std::io::{Seek, SeekFrom, Write};
    let mut f = file;
    f.seek(SeekFrom::Start(offset))?;
    f.write_all(bytes)
}

/// Turns `O_DIRECT` on or off for the file (both handles: they share it); whether it is on.
#[cfg(target_os = "linux")]
fn set_direct(file: &File, on: bool) -> bool {
    use std::os::fd::AsRawFd;
    let fd = file.as_raw_fd();
    // SAFETY: fcntl on an open descriptor, reading and setting its status flags only.
    unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags < 0 {
            return false;
        }
        let want = if on {
            flags | libc::O_DIRECT
        } else {
            flags & !libc::O_DIRECT
        };
        let set = libc::fcntl(fd, libc::F_SETFL, want) == 0;
        on && set
    }
}

#[cfg(not(target_os = "linux"))]
fn set_direct(_: &File, _: bool) -> bool {
    false
}

/// Asks the kernel to start writing a buffered block to the disk (advisory: the final
/// `fsync` reports any error). Nothing to do for a direct one.
#[cfg(target_os = "linux")]
fn writeback(file: &File, offset: u64, len: u64) {
    use std::os::fd::AsRawFd;
    let (Ok(offset), Ok(len)) = (i64::try_from(offset), i64::try_from(len)) else {
        return;
    };
    // SAFETY: the descriptor is open; the call reads no memory.
    unsafe {
        libc::sync_file_range(file.as_raw_fd(), offset, len, libc::SYNC_FILE_RANGE_WRITE);
    }
}

#[cfg(not(target_os = "linux"))]
fn writeback(_: &File, _: u64, _: u64) {}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bytes come out as they went in, across blocks, with pieces of every size, written
    /// direct (where the file system takes it) and buffered.
    #[test]
    fn writes_every_byte_in_order() {
        for direct in [true, false] {
            writes_in_order(direct);
        }
    }

    fn writes_in_order(direct: bool) {
        let dir =
            std::env::temp_dir().join(format!("wsmap-direct-{}-{direct}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.bin");
        let mut want = Vec::new();
        let mut f = DirectFile::with_direct(File::create(&path).unwrap(), direct);
        let mut x = 1u64;
        // Pieces that end inside, at and past block and alignment edges.
        let sizes = [
            0,
            1,
            ALIGN - 1,
            ALIGN + 1,
            BLOCK - 2 * ALIGN - 1,
            BLOCK / 2 + 3,
            BLOCK + BLOCK / 2,
            0,
            100_000,
            3,
            BLOCK,
            777,
        ];
        for n in sizes {
            let piece: Vec<u8> = (0..n)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            f.write_all(&piece).unwrap();
            want.extend_from_slice(&piece);
        }
        let file = f.into_file().unwrap();
        drop(file);
        let got = std::fs::read(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(got.len(), want.len());
        assert!(got == want, "the file differs from what was written");
    }
}
