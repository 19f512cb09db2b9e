//! The output file, written at most [`PIECE`] bytes a call. Linux's page cache gives a buffered
//! write folios as large as the write (ext4 with large folios); a multi-MiB write then asks for
//! 2 MiB blocks of fresh memory, and on a virtual machine that hands free memory back to its
//! host (free page reporting) such blocks are slow to get (most likely faulted back in from the
//! host page by page: inferred). Measured on an AMD EPYC VM: `dd` of 152 MB in 4 MiB writes
//! spent up to 89% of its samples initialising pages (over 60% in four tries of five), in
//! 1 MiB writes after an idle pause 88–91%, in 128 KiB writes none. The merge's own 1 MiB
//! writes showed it in one perf run of eight, and a merge of raw shards after an idle pause
//! took twice as long with multi-MiB writes as with 1 MiB ones. Smaller folios cost more per
//! byte: 1 MiB pieces were the merge's cheapest (CPU 0.86× of 128 KiB pieces, 0.92× of 256 KiB
//! ones).

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};

/// The most bytes one `write` call hands the kernel.
pub(crate) const PIECE: usize = 1 << 20;

/// A file whose writes are cut into pieces of at most [`PIECE`] bytes.
pub(crate) struct PieceFile(pub(crate) File);

impl Write for PieceFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(&buf[..buf.len().min(PIECE)])
    }

    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

impl Seek for PieceFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.0.seek(pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One call hands on at most a piece, and every byte arrives, in order, whatever the size
    /// of the writes.
    #[test]
    fn cut_writes_keep_every_byte() {
        let path = std::env::temp_dir().join(format!("wsmap-pieces-{}", std::process::id()));
        let mut want = vec![7u8; 3 * PIECE];
        let mut f = PieceFile(File::create(&path).unwrap());
        // A file takes a 3 MiB write whole; the wrapper only its first piece.
        assert_eq!(f.write(&want).unwrap(), PIECE);
        want.truncate(PIECE);
        for (i, n) in [0, 1, PIECE - 1, PIECE, PIECE + 1, 3 * PIECE + 7, 5]
            .into_iter()
            .enumerate()
        {
            let piece: Vec<u8> = (0..n).map(|j| (i * 131 + j * 7 + j / 251) as u8).collect();
            f.write_all(&piece).unwrap();
            want.extend_from_slice(&piece);
        }
        drop(f);
        let got = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(
            got == want,
            "{} bytes written, {} read back",
            want.len(),
            got.len()
        );
    }
}
