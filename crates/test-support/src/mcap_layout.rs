//! Where the top-level records of a good MCAP file lie, by a walk that trusts its lengths, and
//! its CRCs recomputed after an edit: for tests that damage or edit files on purpose (so that a
//! change reaches the checks behind the CRCs).

/// Opcodes the walk looks for.
pub const DATA_END: u8 = 0x0F;
/// The Footer record's opcode.
pub const FOOTER: u8 = 0x02;

/// A top-level record: `pos` of its opcode, `body` bytes after its 9-byte head.
#[derive(Clone, Copy, Debug)]
pub struct Rec {
    pub pos: usize,
    pub opcode: u8,
    pub body: usize,
}

impl Rec {
    /// Where its body starts.
    pub fn body_start(&self) -> usize {
        self.pos + 9
    }

    /// Where the next record starts.
    pub fn end(&self) -> usize {
        self.pos + 9 + self.body
    }
}

/// A good file's records, its DataEnd and Footer, and where its summary section starts.
pub struct Layout {
    pub records: Vec<Rec>,
    pub data_end: Rec,
    pub footer: Rec,
    pub summary_start: usize,
}

impl Layout {
    /// The summary section's records (the Footer not among them).
    pub fn summary_records(&self) -> impl Iterator<Item = &Rec> {
        self.records
            .iter()
            .filter(|r| r.pos >= self.summary_start && r.pos < self.footer.pos)
    }
}

fn u64_at(buf: &[u8], pos: usize) -> u64 {
    u64::from_le_bytes(buf[pos..pos + 8].try_into().unwrap())
}

/// The layout of a good file (panics on one whose records do not end at its end magic).
pub fn layout(buf: &[u8]) -> Layout {
    let mut records = Vec::new();
    let mut pos = 8;
    while pos < buf.len() - 8 {
        let body = u64_at(buf, pos + 1) as usize;
        records.push(Rec {
            pos,
            opcode: buf[pos],
            body,
        });
        pos += 9 + body;
    }
    assert_eq!(
        pos,
        buf.len() - 8,
        "the good file's records end at the end magic"
    );
    let find = |op| *records.iter().find(|r| r.opcode == op).unwrap();
    let data_end = find(DATA_END);
    let footer = find(FOOTER);
    let summary_start = u64_at(buf, footer.pos + 9) as usize;
    assert_eq!(summary_start, data_end.end());
    Layout {
        records,
        data_end,
        footer,
        summary_start,
    }
}

/// Recomputes the data-section and summary CRCs at the positions of `l` (a layout of the file
/// before its edit), when the file still has its length `len`.
pub fn reseal(buf: &mut [u8], l: &Layout, len: usize) {
    if buf.len() != len {
        return;
    }
    let d = l.data_end.pos;
    let crc = crc32fast::hash(&buf[..d]);
    buf[d + 9..d + 13].copy_from_slice(&crc.to_le_bytes());
    let f = l.footer.pos + 9 + 16;
    let crc = crc32fast::hash(&buf[l.summary_start..f]);
    buf[f..f + 4].copy_from_slice(&crc.to_le_bytes());
}
