//! Damaged files: `inspect` rejects every change that a CRC or the file's structure covers,
//! names the file (and the byte) when it does, and never panics or aborts.
//!
//! A seeded generator (`wsmap_test_support::Rng`) mutates real files written by [`MapWriter`]
//! (zstd, lz4 and uncompressed chunks): every single byte flipped, multi-byte flips, truncation
//! at and around every record boundary, length and offset fields set to 0, the bytes left ± 1,
//! `u32::MAX`, `2⁶³` and `2⁶⁴−1`, records swapped, ranges zeroed, CRCs zeroed. Each mutation
//! is tried as is (then a CRC or a structural check must catch it: accepted count 0) and,
//! where it matters, "resealed" with the data-section and summary CRCs recomputed (so the
//! structural checks behind the CRCs are reached: anything but a panic is fine there, since a
//! resealed change to a message's bytes is a valid file with other content).

use crate::common::*;

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;

use wsmap_mcap::*;
pub(crate) use wsmap_test_support::mcap_layout::{layout, reseal, Layout, Rec};
use wsmap_test_support::Rng;

const NAME: &str = "damaged.mcap";
const CHUNK: u8 = 0x06;

/// The positions of the 4-byte CRC fields of `l`'s file: data section, summary, each chunk.
fn crc_fields(l: &Layout) -> Vec<(&'static str, usize)> {
    let mut v = vec![
        ("data section", l.data_end.pos + 9),
        ("summary", l.footer.pos + 9 + 16),
    ];
    for r in l.records.iter().filter(|r| r.opcode == CHUNK) {
        v.push(("chunk", r.pos + 9 + 24));
    }
    v
}

#[derive(Debug)]
enum Outcome {
    Accepted(Box<Summary>),
    Rejected(Error),
    Panicked(String),
}

thread_local! {
    /// Set while this file's test runs `inspect`: its panics are recorded, not printed.
    static PANIC: RefCell<Option<Option<String>>> = const { RefCell::new(None) };
}

fn quiet_panics() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let default = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            let caught = PANIC.with(|p| {
                let mut p = p.borrow_mut();
                match p.as_mut() {
                    Some(slot) => {
                        *slot = Some(format!("{info}"));
                        true
                    }
                    None => false,
                }
            });
            if !caught {
                default(info);
            }
        }));
    });
}

fn run(buf: &[u8]) -> Outcome {
    PANIC.with(|p| *p.borrow_mut() = Some(None));
    let r = panic::catch_unwind(AssertUnwindSafe(|| inspect_bytes(NAME, buf)));
    let msg = PANIC.with(|p| p.borrow_mut().take()).flatten();
    match r {
        Ok(Ok(s)) => Outcome::Accepted(Box::new(s)),
        Ok(Err(e)) => Outcome::Rejected(e),
        Err(_) => Outcome::Panicked(msg.unwrap_or_default()),
    }
}

/// One mutated file.
struct Case {
    class: &'static str,
    bytes: Vec<u8>,
    /// Resealed: the CRCs were recomputed, so acceptance is allowed.
    sealed: bool,
    /// The mutation provably leaves the file meaning the same (a CRC zeroed: "not recorded").
    same_meaning: bool,
}

#[derive(Default, Debug)]
struct Tally {
    tried: usize,
    accepted: usize,
    sealed_accepted: usize,
    panicked: usize,
}

/// Special values for a length or offset field at `pos` of a file of `len` bytes.
fn specials(pos: usize, len: usize) -> Vec<u64> {
    let left = (len - pos.min(len)) as u64;
    vec![
        0,
        1,
        left.saturating_sub(1),
        left,
        left + 1,
        len as u64,
        u32::MAX as u64,
        1 << 63,
        u64::MAX - 8,
        u64::MAX,
    ]
}

/// Generates the mutations of `good` and hands each to `check` (one file in memory at a time).
fn cases(good: &[u8], l: &Layout, rng: &mut Rng, check: &mut dyn FnMut(Case)) {
    let len = good.len();
    let crcs = crc_fields(l);
    let mut push = |class, bytes: Vec<u8>, sealed, same_meaning| {
        check(Case {
            class,
            bytes,
            sealed,
            same_meaning,
        })
    };
    // A CRC field whose new value is 0 now says "not recorded": the data is unchanged.
    let zeroed_crc = |b: &[u8], at: &[usize]| {
        at.iter().all(|&p| {
            crcs.iter()
                .any(|&(_, c)| (c..c + 4).contains(&p) && b[c..c + 4] == [0; 4])
        })
    };

    // Every byte flipped (by a random non-zero mask).
    for p in 0..len {
        let mut b = good.to_vec();
        b[p] ^= 1 + rng.below(255) as u8;
        let same = zeroed_crc(&b, &[p]);
        push("flip", b, false, same);
    }
    // 2..=8 bytes flipped at once, as is and resealed.
    for i in 0..1500 {
        let mut b = good.to_vec();
        let mut at = Vec::new();
        for _ in 0..2 + rng.below(7) {
            let p = rng.below(len as u64) as usize;
            b[p] ^= 1 + rng.below(255) as u8;
            at.push(p);
        }
        if b == good {
            continue;
        }
        let same = zeroed_crc(&b, &at);
        if i % 3 == 0 {
            reseal(&mut b, l, len);
            push("flips (resealed)", b, true, same);
        } else {
            push("flips", b, false, same);
        }
    }
    // Truncated at, before and after every record boundary, and at random points.
    let mut cuts: Vec<usize> = vec![0, 1, 7, 8, 9];
    for r in &l.records {
        for d in [0isize, 1, -1, 9, 10] {
            cuts.push((r.pos as isize + d) as usize);
        }
        cuts.push(r.end() - 1);
    }
    cuts.extend([len - 8, len - 7, len - 1]);
    for _ in 0..300 {
        cuts.push(rng.below(len as u64) as usize);
    }
    cuts.sort_unstable();
    cuts.dedup();
    for c in cuts.into_iter().filter(|&c| c < len) {
        push("truncate", good[..c].to_vec(), false, false);
    }
    // Bytes appended after the end magic.
    for extra in [&b"\0"[..], b"\x89MCAP0\r\n", &[0xAB; 37]] {
        let mut b = good.to_vec();
        b.extend_from_slice(extra);
        push("append", b, false, false);
    }
    // Record lengths, and any 4- or 8-byte field near the start of a record body (string and
    // map lengths, offsets, sizes), set to special values; as is and resealed.
    let mut fields: Vec<(usize, usize)> = l.records.iter().map(|r| (r.pos + 1, 8)).collect();
    for _ in 0..2500 {
        let r = l.records[rng.below(l.records.len() as u64) as usize];
        let off = rng.below(r.body.clamp(1, 64) as u64) as usize;
        fields.push((r.pos + 9 + off, if rng.below(2) == 0 { 4 } else { 8 }));
    }
    for (i, &(pos, width)) in fields.iter().enumerate() {
        if pos + width > len {
            continue;
        }
        let vals = specials(pos, len);
        let v = if i < l.records.len() {
            vals.clone()
        } else {
            vec![vals[rng.below(vals.len() as u64) as usize]]
        };
        for v in v {
            let mut b = good.to_vec();
            if width == 8 {
                b[pos..pos + 8].copy_from_slice(&v.to_le_bytes());
            } else {
                b[pos..pos + 4].copy_from_slice(&(v as u32).to_le_bytes());
            }
            if b == good {
                continue;
            }
            let at: Vec<usize> = (pos..pos + width).filter(|&p| b[p] != good[p]).collect();
            let same = zeroed_crc(&b, &at);
            push("field", b.clone(), false, same);
            reseal(&mut b, l, len);
            push("field (resealed)", b, true, same);
        }
    }
    // Two records of the same section swapped (their bytes exchanged in place).
    let data: Vec<Rec> = l
        .records
        .iter()
        .copied()
        .filter(|r| r.pos > 8 && r.pos < l.data_end.pos)
        .collect();
    let summary: Vec<Rec> = l
        .records
        .iter()
        .copied()
        .filter(|r| r.pos >= l.summary_start && r.pos < l.footer.pos)
        .collect();
    for i in 0..600 {
        let set = if i % 2 == 0 { &data } else { &summary };
        let a = set[rng.below(set.len() as u64) as usize];
        let c = set[rng.below(set.len() as u64) as usize];
        let (a, c) = if a.pos < c.pos { (a, c) } else { (c, a) };
        if a.pos == c.pos {
            continue;
        }
        let mut b = good[..a.pos].to_vec();
        b.extend_from_slice(&good[c.pos..c.end()]);
        b.extend_from_slice(&good[a.end()..c.pos]);
        b.extend_from_slice(&good[a.pos..a.end()]);
        b.extend_from_slice(&good[c.end()..]);
        if b == good {
            continue;
        }
        if i % 4 < 2 {
            push("swap", b, false, false);
        } else {
            reseal(&mut b, l, len);
            push("swap (resealed)", b, true, false);
        }
    }
    // Random ranges zeroed.
    for _ in 0..500 {
        let p = rng.below(len as u64) as usize;
        let n = (1 + rng.below(64) as usize).min(len - p);
        let mut b = good.to_vec();
        b[p..p + n].fill(0);
        if b == good {
            continue;
        }
        let at: Vec<usize> = (p..p + n).filter(|&q| good[q] != 0).collect();
        let same = zeroed_crc(&b, &at);
        push("zero range", b, false, same);
    }
    // Each CRC zeroed alone ("not recorded": same meaning), and all of them together.
    for &(_, c) in &crcs {
        let mut b = good.to_vec();
        b[c..c + 4].fill(0);
        push("zero crc", b, false, true);
    }
    let mut b = good.to_vec();
    for &(_, c) in &crcs {
        b[c..c + 4].fill(0);
    }
    push("zero crc", b, false, true);
}

/// Mutates sample files of each compression and checks every outcome; returns per-class
/// tallies.
fn survey(seed: u64) -> BTreeMap<(&'static str, &'static str), Tally> {
    quiet_panics();
    let dir = test_dir(&format!("corrupt_{seed}"));
    let mut rng = Rng::new(seed);
    let mut tallies = BTreeMap::new();
    let mut failures = Vec::new();
    for (cname, c) in [
        ("zstd", Compression::Zstd),
        ("lz4", Compression::Lz4),
        ("none", Compression::None),
    ] {
        let path = write_sample(&dir.join(format!("{cname}.mcap")), options(c), true);
        let good = std::fs::read(&path).unwrap();
        let want = inspect_bytes(NAME, &good).unwrap();
        let l = layout(&good);
        cases(&good, &l, &mut rng, &mut |case| {
            let t: &mut Tally = tallies.entry((cname, case.class)).or_default();
            t.tried += 1;
            match run(&case.bytes) {
                Outcome::Panicked(m) => {
                    t.panicked += 1;
                    failures.push(format!("{cname} {}: panic: {m}", case.class));
                }
                Outcome::Rejected(e) => {
                    let msg = e.to_string();
                    if !msg.contains(NAME) || msg.contains('\n') {
                        failures.push(format!("{cname} {}: message {msg:?}", case.class));
                    }
                }
                Outcome::Accepted(s) => {
                    if case.sealed {
                        t.sealed_accepted += 1;
                    } else {
                        t.accepted += 1;
                        if !case.same_meaning {
                            failures.push(format!("{cname} {}: accepted", case.class));
                        } else if s.channels != want.channels || s.metadata != want.metadata {
                            failures.push(format!(
                                "{cname} {}: accepted with other content",
                                case.class
                            ));
                        }
                    }
                }
            }
        });
    }
    let mut total = Tally::default();
    for ((c, class), t) in &tallies {
        eprintln!(
            "{c:>5} {class:<18} tried {:>6}  accepted {:>5}  resealed accepted {:>5}  \
             panicked {}",
            t.tried, t.accepted, t.sealed_accepted, t.panicked
        );
        total.tried += t.tried;
        total.accepted += t.accepted;
        total.sealed_accepted += t.sealed_accepted;
        total.panicked += t.panicked;
    }
    eprintln!("total: {total:?}");
    let n = failures.len();
    failures.sort_by_key(|f| !f.contains("panic"));
    failures.truncate(20);
    assert!(n == 0, "{n} failures, the first:\n{}", failures.join("\n"));
    tallies
}

#[test]
fn inspect_survives_corruption() {
    survey(0x13);
}

/// The sample file (zstd) and its layout.
fn sample(name: &str) -> (Vec<u8>, Layout) {
    let dir = test_dir(name);
    let path = write_sample(&dir.join("run.mcap"), options(Compression::Zstd), true);
    let good = std::fs::read(path).unwrap();
    let l = layout(&good);
    (good, l)
}

#[test]
fn every_crc_is_verified() {
    let (good, l) = sample("every_crc_is_verified");
    let s = inspect_bytes(NAME, &good).unwrap();
    let chunks = l.records.iter().filter(|r| r.opcode == CHUNK).count();
    assert!(chunks > 1, "the sample has several chunks");
    assert_eq!(s.verified_crcs, 2 + chunks);
    assert!(s.unverified_crcs.is_empty(), "{:?}", s.unverified_crcs);
}

#[test]
fn crcs_of_zero_are_accepted_and_listed() {
    let (good, l) = sample("crcs_of_zero_are_accepted_and_listed");
    let want = inspect_bytes(NAME, &good).unwrap();
    let mut b = good.clone();
    for (_, c) in crc_fields(&l) {
        b[c..c + 4].fill(0);
    }
    let s = inspect_bytes(NAME, &b).unwrap();
    assert_eq!((s.channels, s.metadata), (want.channels, want.metadata));
    assert_eq!(s.verified_crcs, 0);
    let chunk = l.records.iter().find(|r| r.opcode == CHUNK).unwrap();
    for what in [
        "data section".to_owned(),
        "summary".to_owned(),
        format!("chunk at byte {}", chunk.pos),
    ] {
        assert!(s.unverified_crcs.contains(&what), "{:?}", s.unverified_crcs);
    }
}

#[test]
fn a_wrong_crc_is_named() {
    let (good, l) = sample("a_wrong_crc_is_named");
    let mut b = good.clone();
    // A letter of the Header's library string: only the data-section CRC covers it.
    let profile = u32::from_le_bytes(good[17..21].try_into().unwrap()) as usize;
    b[17 + 4 + profile + 4] ^= 1;
    let e = inspect_bytes(NAME, &b).unwrap_err();
    let at = l.data_end.pos as u64 + 9;
    assert!(
        matches!(e, Error::Corrupt { offset, .. } if offset == at),
        "{e:?}"
    );
    assert!(e.to_string().contains("data_section_crc"), "{e}");

    let mut b = good.clone();
    // The first letter of a summary Channel's topic: only the summary CRC covers it.
    let channel = l
        .records
        .iter()
        .find(|r| r.opcode == 0x04 && r.pos > l.summary_start)
        .unwrap();
    b[channel.pos + 9 + 8] ^= 1;
    let e = inspect_bytes(NAME, &b).unwrap_err();
    assert!(e.to_string().contains("summary_crc"), "{e}");
}

/// Issue 13's crash: a MetadataIndex length of 2⁶⁴−1 made `mcap::read::metadata` panic (its
/// `offset + length` wraps below `offset`). With the summary CRC recomputed (or zeroed) only
/// the structural check stands between the crate and the bad length.
#[test]
fn metadata_index_length_max_is_an_error_not_a_panic() {
    let (good, l) = sample("metadata_index_length_max");
    let index = *l
        .records
        .iter()
        .find(|r| r.opcode == 0x0D && r.pos > l.summary_start)
        .unwrap();
    let mut b = good.clone();
    b[index.pos + 17..index.pos + 25].copy_from_slice(&u64::MAX.to_le_bytes());
    reseal(&mut b, &l, good.len());
    let e = inspect_bytes(NAME, &b).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, Error::Corrupt { offset, .. } if offset == index.pos as u64 + 9),
        "{e:?}"
    );
    assert!(
        msg.starts_with(&format!("{NAME}: byte {}: MetadataIndex", index.pos + 9)),
        "{msg}"
    );
    assert!(msg.contains("18446744073709551615"), "{msg}");
}

/// The upstream faults the scan guards against, pinned: when one of these stops panicking, a
/// newer mcap crate has fixed it (the guard stays: it also gives the byte and field).
#[test]
fn upstream_mcap_faults_still_need_the_guard() {
    quiet_panics();
    let catch = |f: &dyn Fn()| {
        PANIC.with(|p| *p.borrow_mut() = Some(None));
        let r = panic::catch_unwind(AssertUnwindSafe(f));
        PANIC.with(|p| p.borrow_mut().take());
        r.is_err()
    };
    // mcap::read::metadata: offset + length wraps (or overflows), then slices backwards.
    let (good, _) = sample("upstream_mcap_faults");
    let index = mcap::records::MetadataIndex {
        offset: 100,
        length: u64::MAX,
        name: "wsmap".to_owned(),
    };
    assert!(catch(&|| drop(mcap::read::metadata(&good, &index))));
    // parse_record of an Attachment whose content ends right after its header (no room for
    // the crc): slices body[32..28].
    let mut body = vec![0u8; 16];
    body.extend_from_slice(&0u32.to_le_bytes()); // name ""
    body.extend_from_slice(&0u32.to_le_bytes()); // media_type ""
    body.extend_from_slice(&0u64.to_le_bytes()); // data: 0 bytes, then no crc
    assert!(catch(&|| drop(mcap::parse_record(
        mcap::records::op::ATTACHMENT,
        &body
    ))));
}

/// A file whose writer was interrupted: records written, no DataEnd, summary or footer.
#[test]
fn an_unfinished_file_says_so() {
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
    let ch = w.add_channel(0, "/t", "raw", &BTreeMap::new()).unwrap();
    for i in 0..100u32 {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i,
            log_time: i.into(),
            publish_time: i.into(),
        };
        w.write_to_known_channel(&header, &[7; 100]).unwrap();
    }
    w.flush().unwrap(); // the chunk and its message indexes are out, nothing more
    let bytes = w.into_inner().into_inner();
    let e = inspect_bytes(NAME, &bytes).unwrap_err();
    assert!(matches!(e, Error::Truncated { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("unfinished") && msg.contains("interrupted"),
        "{msg}"
    );

    // Cut inside a record.
    let e = inspect_bytes(NAME, &bytes[..bytes.len() - 5]).unwrap_err();
    assert!(matches!(e, Error::Truncated { .. }), "{e:?}");
    assert!(e.to_string().contains("truncated"), "{e}");
}
