//! `wsmap merge`: shards of a job merged equal one run of it, message for message and byte
//! for byte (map messages, raw records, the summary's indices), for the UR5, the hexapod pose
//! grid and the grasp; 64 shards; an interrupted shard with `--partial`; every refusal.

use std::path::{Path, PathBuf};

use crate::common::{
    job_from, messages, ok, robot_job, root, s, send, spawn, tmpdir, wait_for_temp, wsmap,
};
use wsmap_test_support::mcap_layout::{layout, reseal};

/// The messages that make up a job's output: all but a shard's own state.
fn map_messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    messages(path)
        .into_iter()
        .filter(|(t, _)| !t.starts_with("/wsmap/shard/"))
        .collect()
}

/// Each message's MCAP header (channel id, sequence, log time, publish time), in file order.
fn headers(path: &Path) -> Vec<(u16, u32, u64, u64)> {
    let buf = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.id, m.sequence, m.log_time, m.publish_time)
        })
        .collect()
}

/// The lines of `wsmap inspect`'s channel table (topic, schema, message count).
fn channel_lines(path: &Path) -> Vec<String> {
    let text = ok(&wsmap(&["inspect", s(path)]));
    let table = text.split("channels:").nth(1).expect("channels");
    table
        .lines()
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .map(str::to_owned)
        .collect()
}

/// From merge's output: raw record chunks copied verbatim and batches written again.
fn raw_counts(text: &str) -> (u64, u64) {
    let line = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("raw records"))
        .unwrap_or_else(|| panic!("no raw records line: {text}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    (words[0].parse().unwrap(), words[6].parse().unwrap())
}

/// The summary's lines from `wsmap inspect`, without the ones that time or place a run.
fn indices(path: &Path) -> Vec<String> {
    let text = ok(&wsmap(&["inspect", s(path)]));
    let summary = text.split("summary:").nth(1).expect("a summary").to_owned();
    summary
        .lines()
        .filter(|l| {
            let k = l.split_whitespace().next().unwrap_or("");
            !matches!(
                k,
                "seconds"
                    | "threads"
                    | "peak_memory_bytes"
                    | "configurations_per_second"
                    | "shards"
                    | "merge_seconds"
                    | "(the"
            )
        })
        .map(str::to_owned)
        .collect()
}

/// Runs `job` whole and as `n` shards, merges the shards, and checks the merge against the run:
/// every message (bytes and MCAP header) and the summary's indices. Returns the merged file
/// and merge's output.
fn merge_equals_run(dir: &Path, job: &Path, n: u64, extra: &[&str]) -> (PathBuf, String) {
    let full = dir.join("full.mcap");
    let mut args = vec!["run", s(job), "-o", s(&full), "--quiet"];
    args.extend_from_slice(extra);
    ok(&wsmap(&args));
    let mut shards = Vec::new();
    // In reverse order: the merge sorts its inputs.
    for k in (0..n).rev() {
        let out = dir.join(format!("part.shard-{k}-of-{n}.mcap"));
        let shard = format!("{k}/{n}");
        let mut args = vec!["run", s(job), "--shard", &shard, "-o", s(&out), "--quiet"];
        args.extend_from_slice(extra);
        ok(&wsmap(&args));
        shards.push(out);
    }
    let merged = dir.join("merged.mcap");
    let mut args = vec!["merge", "-o", s(&merged)];
    args.extend(shards.iter().map(|p| s(p)));
    let text = ok(&wsmap(&args));
    assert!(
        text.contains(&format!("merged {n} of {n} shards")),
        "{text}"
    );
    let (want, got) = (map_messages(&full), map_messages(&merged));
    assert!(!want.is_empty());
    assert_eq!(want.len(), got.len(), "message counts");
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        assert_eq!(w.0, g.0, "message {i}: topic");
        assert!(w.1 == g.1, "message {i} on {}: bytes differ", w.0);
    }
    // A merge writes no shard state: every message is the run's, header included.
    assert_eq!(headers(&full), headers(&merged));
    assert_eq!(indices(&full), indices(&merged));
    assert_eq!(channel_lines(&full), channel_lines(&merged));
    (merged, text)
}

#[test]
fn four_ur5_shards_with_raw_records_merge_into_one_run() {
    let dir = tmpdir("merge-ur5");
    // 10⁵ configurations: shard boundaries (25000, …) fall inside the 4096-row chunks: the
    // two parts of each of those 3 job chunks are joined and written again, the shards' other
    // raw records copied in their MCAP chunks as they are.
    let job = job_from(&dir, "ur5", &[("count = 1000000", "count = 100000")]);
    let (merged, text) = merge_equals_run(&dir, &job, 4, &["--raw"]);
    let (copied, written) = raw_counts(&text);
    assert_eq!(written, 3, "{text}");
    assert!(copied >= 4, "one or more MCAP chunks a shard: {text}");
    let topics: Vec<String> = map_messages(&merged).into_iter().map(|m| m.0).collect();
    assert_eq!(
        topics
            .iter()
            .filter(|t| *t == "/wsmap/configurations")
            .count(),
        25,
        "{topics:?}"
    );
    let text = ok(&wsmap(&["inspect", s(&merged)]));
    for want in ["complete       true", "configurations             100000"] {
        assert!(text.contains(want), "{want}: {text}");
    }
    // A flipped byte a third into shard 1, in its MCAP chunk of whole job chunks (copied, not
    // decompressed): the shard's data section CRC refuses it, naming the file.
    let shards: Vec<PathBuf> = (0..4)
        .map(|k| dir.join(format!("part.shard-{k}-of-4.mcap")))
        .collect();
    let mut bytes = std::fs::read(&shards[1]).unwrap();
    let at = bytes.len() / 3;
    bytes[at] ^= 0x5a;
    let bad = dir.join("flipped.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let inputs = [&shards[0], &bad, &shards[2], &shards[3]].map(PathBuf::as_path);
    refused(&dir, &inputs, &[], &[s(&bad), "CRC"]);
    // The same shard with its data section's CRC set to 0 (MCAP's "none"): nothing would
    // check the chunks it copies, so the merge refuses it.
    let mut bytes = std::fs::read(&shards[1]).unwrap();
    let summary_start = layout(&bytes).summary_start;
    assert_eq!(bytes[summary_start - 13], 0x0f, "the DataEnd record");
    bytes[summary_start - 4..summary_start].fill(0);
    let unchecked = dir.join("no-crc.mcap");
    std::fs::write(&unchecked, &bytes).unwrap();
    let inputs = [&shards[0], &unchecked, &shards[2], &shards[3]].map(PathBuf::as_path);
    refused(&dir, &inputs, &[], &[s(&unchecked), "no CRC"]);
    // The raw channel's id changed in the summary section only. Its CRC no longer matches:
    // the shard is read through its data section, and the merge is the run's.
    let mut bytes = std::fs::read(&shards[2]).unwrap();
    let raw_id = {
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let raw = summary
            .channels
            .values()
            .find(|c| c.topic == "/wsmap/configurations");
        raw.unwrap().id
    };
    let mut edited = false;
    for (op, body) in summary_records(&bytes) {
        let n = u32::from_le_bytes(bytes[body + 4..body + 8].try_into().unwrap()) as usize;
        if op == 0x04 && &bytes[body + 8..body + 8 + n] == b"/wsmap/configurations" {
            bytes[body..body + 2].copy_from_slice(&99u16.to_le_bytes());
            edited = true;
        }
    }
    assert!(edited, "the raw channel in the summary");
    let damaged = dir.join("summary-damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let inputs = [&shards[0], &shards[1], &damaged, &shards[3]];
    let merged_again = dir.join("merged-again.mcap");
    let mut args = vec!["merge", "-o", s(&merged_again)];
    args.extend(inputs.iter().map(|p| s(p)));
    ok(&wsmap(&args));
    assert!(map_messages(&merged) == map_messages(&merged_again));
    // The same edit with the summary's CRC made to match (a summary that lies): the raw records
    // would be looked for on the wrong channel and missed; the merge refuses the file.
    reseal_summary(&mut bytes);
    let lying = dir.join("summary-lying.mcap");
    std::fs::write(&lying, &bytes).unwrap();
    let inputs = [&shards[0], &shards[1], &lying, &shards[3]].map(PathBuf::as_path);
    refused(&dir, &inputs, &[], &[s(&lying), "disagree"]);
    // A chunk index that hides the chunks of maps and state (their entries list only the raw
    // channel), its CRC made to match: the state pass would miss them; refused.
    let mut bytes = std::fs::read(&shards[1]).unwrap();
    for (op, body) in summary_records(&bytes) {
        if op == 0x08 {
            let n = u32::from_le_bytes(bytes[body + 32..body + 36].try_into().unwrap()) as usize;
            for e in (body + 36..body + 36 + n).step_by(10) {
                bytes[e..e + 2].copy_from_slice(&raw_id.to_le_bytes());
            }
        }
    }
    reseal_summary(&mut bytes);
    let hiding = dir.join("index-lying.mcap");
    std::fs::write(&hiding, &bytes).unwrap();
    let inputs = [&shards[0], &hiding, &shards[2], &shards[3]].map(PathBuf::as_path);
    refused(&dir, &inputs, &[], &[s(&hiding)]);
    // A flipped byte in shard 0's last chunk (its maps and state): the state pass, run while
    // the raw records are copied, fails; its error names the file and nothing is written.
    let mut bytes = std::fs::read(&shards[0]).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let last = summary
        .chunk_indexes
        .iter()
        .max_by_key(|c| c.chunk_start_offset)
        .unwrap();
    bytes[(last.chunk_start_offset + last.chunk_length / 2) as usize] ^= 0x5a;
    let bad_state = dir.join("bad-state.mcap");
    std::fs::write(&bad_state, &bytes).unwrap();
    let inputs = [&bad_state, &shards[1], &shards[2], &shards[3]].map(PathBuf::as_path);
    refused(&dir, &inputs, &[], &[s(&bad_state)]);
}

#[test]
fn a_chunk_index_that_hides_part_of_a_state_is_refused() {
    let dir = tmpdir("merge-index-lie");
    // Fine voxels: a shard's state spans two MCAP chunks, the last one holding state only.
    let job = robot_job(
        dir.join("fine.toml"),
        "ur5",
        "[sampler]\nkind = \"sobol\"\ncount = 200000\n[maps]\nvoxel_resolution = 0.005\n",
    );
    let s0 = shard(&dir, &job, 0, 2, &["--raw"]);
    let s1 = shard(&dir, &job, 1, 2, &["--raw"]);
    let mut bytes = std::fs::read(&s1).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let id = |topic: &str| {
        summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .unwrap()
            .id
    };
    let (raw_id, state_id) = (id("/wsmap/configurations"), id("/wsmap/shard/state"));
    let holding = |c: &&mcap::records::ChunkIndex| c.message_index_offsets.contains_key(&state_id);
    assert!(summary.chunk_indexes.iter().filter(holding).count() >= 2);
    // The state-only chunk's entry made to list the raw channel, the summary CRC made to
    // match: a state pass trusting it would merge the state's first part only.
    let mut hidden = 0;
    for (op, body) in summary_records(&bytes) {
        let n = u32::from_le_bytes(bytes[body + 32..body + 36].try_into().unwrap()) as usize;
        if op == 0x08 && n == 10 && bytes[body + 36..body + 38] == state_id.to_le_bytes() {
            bytes[body + 36..body + 38].copy_from_slice(&raw_id.to_le_bytes());
            hidden += 1;
        }
    }
    assert_eq!(hidden, 1);
    reseal_summary(&mut bytes);
    let lying = dir.join("lying.mcap");
    std::fs::write(&lying, &bytes).unwrap();
    refused(
        &dir,
        &[&s0, &lying],
        &[],
        &[s(&lying), "chunk index disagrees with its data section"],
    );
}

/// (opcode, body offset) of each record of an MCAP file's summary section.
fn summary_records(bytes: &[u8]) -> Vec<(u8, usize)> {
    let l = layout(bytes);
    l.summary_records()
        .map(|r| (r.opcode, r.body_start()))
        .collect()
}

/// The summary CRC of a file whose summary (only) was edited, recomputed: a file that lies
/// consistently.
fn reseal_summary(bytes: &mut [u8]) {
    let l = layout(bytes);
    let data_crc = l.data_end.body_start();
    let before = bytes[data_crc..data_crc + 4].to_vec();
    reseal(bytes, &l, bytes.len());
    assert_eq!(
        bytes[data_crc..data_crc + 4],
        before,
        "the edit stays in the summary"
    );
}

#[test]
fn hexapod_pose_grid_shards_merge_into_one_run() {
    let dir = tmpdir("merge-hexapod");
    let job = job_from(
        &dir,
        "hexapod",
        &[
            (
                "count = 21 },\n  { lower = -0.1, upper = 0.1, count = 21 }",
                "count = 9 },\n  { lower = -0.1, upper = 0.1, count = 9 }",
            ),
            ("counts = [101, 181]", "counts = [31, 41]"),
        ],
    );
    merge_equals_run(&dir, &job, 4, &[]);
    // Shards without raw records are read whole: a digit changed in shard 2's summary
    // metadata (a well-formed record, only its bytes differ) is caught by the data section's
    // CRC, not merged.
    let shards: Vec<PathBuf> = (0..4)
        .map(|k| dir.join(format!("part.shard-{k}-of-4.mcap")))
        .collect();
    let mut bytes = std::fs::read(&shards[2]).unwrap();
    let key = b"\x07\x00\x00\x00seconds";
    let at = bytes
        .windows(key.len())
        .position(|w| w == key)
        .expect("the summary's seconds")
        + key.len()
        + 4;
    assert!(bytes[at].is_ascii_digit(), "{}", bytes[at] as char);
    bytes[at] = if bytes[at] == b'1' { b'2' } else { b'1' };
    let bad = dir.join("edited.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let inputs = [&shards[0], &shards[1], &bad, &shards[3]].map(PathBuf::as_path);
    refused(&dir, &inputs, &[], &[s(&bad), "CRC"]);
    // That record's length made ~1 GiB: an error that the file ends early, before anything
    // of that size is allocated (under a 768 MiB address-space limit).
    let mut bytes = std::fs::read(&shards[2]).unwrap();
    let name = b"\x0d\x00\x00\x00wsmap_summary";
    let at = bytes
        .windows(name.len())
        .position(|w| w == name)
        .expect("the summary metadata record")
        - 9;
    assert_eq!(bytes[at], 0x0c, "a Metadata record");
    bytes[at + 1..at + 9].copy_from_slice(&((1u64 << 30) - 7).to_le_bytes());
    let long = dir.join("long.mcap");
    std::fs::write(&long, &bytes).unwrap();
    let out = dir.join("long-merged.mcap");
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_wsmap"));
    cmd.args([
        "merge",
        "-o",
        s(&out),
        s(&shards[0]),
        s(&shards[1]),
        s(&long),
    ])
    .arg(&shards[3])
    .current_dir(root());
    crate::common::limit(&mut cmd, libc::RLIMIT_AS as i32, 768 << 20, false);
    let o = cmd.output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains(s(&long)) && e.contains("ends early"), "{e}");
    assert!(!out.exists());
}

#[test]
fn grasp_shards_merge_into_one_run() {
    let dir = tmpdir("merge-grasp");
    let job = job_from(&dir, "grasp", &[("count = 200000", "count = 40000")]);
    merge_equals_run(&dir, &job, 4, &[]);
}

#[test]
fn capped_singularities_and_ellipsoids_are_the_first_of_the_whole_job() {
    let dir = tmpdir("merge-caps");
    // A planar 2R grid over (θ1, θ2) with θ2 = −π, 0, π on it: 3 singular columns of 13. A cap
    // of 5 points and 7 ellipsoids: the merge keeps the whole job's first ones, not each
    // shard's (every shard has singular points of its own).
    let job = robot_job(
        dir.join("planar.toml"),
        "planar_2r",
        "[sampler]\nkind = \"grid\"\naxes = [\n\
         { lower = -3.141592653589793, upper = 3.141592653589793, count = 12 },\n\
         { lower = -3.141592653589793, upper = 3.141592653589793, count = 13 },\n]\n\
         [maps]\nvoxel_resolution = 0.1\nmax_singular_points = 5\nellipsoids = 7\n",
    );
    let (merged, _) = merge_equals_run(&dir, &job, 3, &[]);
    let text = ok(&wsmap(&["inspect", s(&merged)]));
    let singular: u64 = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("singular "))
        .and_then(|v| v.trim().parse().ok())
        .expect("a singular count");
    assert!(singular > 5 * 3, "every shard over the cap: {singular}");
}

#[test]
fn sixty_four_small_shards_merge_into_one_run() {
    let dir = tmpdir("merge-64");
    let job = job_from(
        &dir,
        "ur5",
        &[
            ("count = 1000000", "count = 6400"),
            ("counts = [181, 181]", "counts = [11, 11]"),
        ],
    );
    merge_equals_run(&dir, &job, 64, &["--threads", "1"]);
}

#[test]
fn sixty_four_raw_shards_smaller_than_a_chunk_merge_into_one_run() {
    let dir = tmpdir("merge-64-raw");
    // 100 rows a shard, 4096 a job chunk: nothing to copy, every job chunk joined from parts.
    let job = job_from(
        &dir,
        "ur5",
        &[
            ("count = 1000000", "count = 6400"),
            ("counts = [181, 181]", "counts = [11, 11]"),
        ],
    );
    let (_, text) = merge_equals_run(&dir, &job, 64, &["--raw", "--threads", "1"]);
    assert_eq!(raw_counts(&text), (0, 2), "{text}");
}

/// The UR5 job at 20000 configurations in job chunks of 300 (many to each MCAP chunk).
fn ur5_in_small_chunks(dir: &Path) -> PathBuf {
    job_from(
        dir,
        "ur5",
        &[
            ("count = 1000000", "count = 20000"),
            ("chunk_size = 4096", "chunk_size = 300"),
            ("counts = [181, 181]", "counts = [11, 11]"),
        ],
    )
}

#[test]
fn raw_shards_with_edges_inside_small_chunks_merge_into_one_run() {
    let dir = tmpdir("merge-raw-edges");
    // 7 shards of 20000 rows in job chunks of 300: every shard edge inside a job chunk (2857,
    // 5714, …), many job chunks to each MCAP chunk.
    let job = ur5_in_small_chunks(&dir);
    let (_, text) = merge_equals_run(&dir, &job, 7, &["--raw"]);
    let (copied, written) = raw_counts(&text);
    assert_eq!(written, 6, "{text}");
    assert!(copied >= 7, "{text}");
}

/// `shard` written again by the mcap crate's writer (its own chunks) without `raw_layout`: a
/// shard as wsmap wrote them before its raw records were laid out as the run's.
fn without_layout(shard: &Path, to: &Path) {
    let buf = std::fs::read(shard).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(to).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    for index in &summary.metadata_indexes {
        let mut record = mcap::read::metadata(&buf, index).unwrap();
        assert!(record.name != "wsmap" || record.metadata.remove("raw_layout").is_some());
        w.write_metadata(&record).unwrap();
    }
    w.finish().unwrap();
}

/// `shard` written again by the mcap crate's writer with a summary that lists no channels
/// (`channels` false) or indexes no metadata: both are valid MCAP.
fn with_thin_summary(shard: &Path, to: &Path, channels: bool) {
    let buf = std::fs::read(shard).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(to).unwrap());
    let mut w = mcap::WriteOptions::new()
        .repeat_channels(channels)
        .emit_metadata_indexes(!channels)
        .create(file)
        .unwrap();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    for index in &summary.metadata_indexes {
        w.write_metadata(&mcap::read::metadata(&buf, index).unwrap())
            .unwrap();
    }
    w.finish().unwrap();
}

/// The small-chunk UR5 job (see [`ur5_in_small_chunks`]) run whole with raw records and as
/// three shards, shards 0 and 2 written again by `rewrite(k, shard, to)`, then merged: checks
/// that the merge is the run and returns the merge's output.
fn merge_with_edges_rewritten(name: &str, rewrite: impl Fn(u64, &Path, &Path)) -> String {
    let dir = tmpdir(name);
    let job = ur5_in_small_chunks(&dir);
    let full = dir.join("full.mcap");
    ok(&wsmap(&[
        "run",
        s(&job),
        "-o",
        s(&full),
        "--raw",
        "--quiet",
    ]));
    let mut shards = Vec::new();
    for k in 0..3 {
        let out = shard(&dir, &job, k, 3, &["--raw"]);
        if k == 1 {
            shards.push(out);
            continue;
        }
        let again = dir.join(format!("again-{k}.mcap"));
        rewrite(k, &out, &again);
        shards.push(again);
    }
    let merged = dir.join("merged.mcap");
    let mut args = vec!["merge", "-o", s(&merged)];
    args.extend(shards.iter().map(|p| s(p)));
    let text = ok(&wsmap(&args));
    assert!(
        map_messages(&full) == map_messages(&merged),
        "messages differ"
    );
    assert_eq!(headers(&full), headers(&merged));
    assert_eq!(indices(&full), indices(&merged));
    text
}

#[test]
fn shards_whose_summary_lacks_channels_or_metadata_are_read_as_before() {
    merge_with_edges_rewritten("merge-thin-summary", |k, from, to| {
        with_thin_summary(from, to, k == 2)
    });
}

#[test]
fn raw_shards_of_another_layout_are_decoded_and_merge_into_one_run() {
    let text = merge_with_edges_rewritten("merge-raw-old-layout", |_, from, to| {
        without_layout(from, to)
    });
    // Shard 1's interior copied; shards 0 and 2 decoded, cut and written again.
    let (copied, written) = raw_counts(&text);
    assert!(copied >= 1, "{text}");
    assert!(written > 20000 / 300 / 3, "{text}");
}

/// A job of `count` UR5 configurations (`seed`), its shards' output prefix in `dir`.
fn small(dir: &Path, name: &str, count: u64) -> PathBuf {
    robot_job(
        dir.join(format!("{name}.toml")),
        "ur5",
        &format!("[sampler]\nkind = \"sobol\"\ncount = {count}\n[maps]\nvoxel_resolution = 0.1\n"),
    )
}

fn shard(dir: &Path, job: &Path, k: u64, n: u64, extra: &[&str]) -> PathBuf {
    let stem = job.file_stem().unwrap().to_string_lossy().into_owned();
    let out = dir.join(format!("{stem}.shard-{k}-of-{n}.mcap"));
    let sh = format!("{k}/{n}");
    let mut args = vec!["run", s(job), "--shard", &sh, "-o", s(&out), "--quiet"];
    args.extend_from_slice(extra);
    ok(&wsmap(&args));
    out
}

/// `wsmap merge ARGS` fails with exit 2, its message containing every one of `want`, and
/// leaves no output.
fn refused(dir: &Path, inputs: &[&Path], extra: &[&str], want: &[&str]) {
    let out = dir.join("refused.mcap");
    let mut args = vec!["merge", "-o", s(&out)];
    args.extend(inputs.iter().map(|p| s(p)));
    args.extend_from_slice(extra);
    let o = wsmap(&args);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    for w in want {
        assert!(e.contains(w), "{w:?} not in: {e}");
    }
    assert!(!e.contains("panicked"), "{e}");
    assert!(!out.exists(), "{e}");
}

#[test]
fn merges_that_do_not_belong_together_are_refused_naming_the_files() {
    let dir = tmpdir("merge-refusals");
    let a = small(&dir, "a", 4000);
    let b = small(&dir, "b", 4001);
    let a0 = shard(&dir, &a, 0, 4, &[]);
    let a1 = shard(&dir, &a, 1, 4, &[]);
    let a2 = shard(&dir, &a, 2, 4, &[]);
    let a3 = shard(&dir, &a, 3, 4, &[]);
    let b1 = shard(&dir, &b, 1, 4, &[]);
    refused(&dir, &[&a0, &b1], &[], &[s(&a0), s(&b1), "different jobs"]);
    // The same shard twice, as one file given twice and as a copy.
    refused(&dir, &[&a0, &a1, &a1], &[], &[s(&a1), "both shard 1/4"]);
    let copy = dir.join("copy.mcap");
    std::fs::copy(&a2, &copy).unwrap();
    refused(
        &dir,
        &[&a2, &copy],
        &[],
        &[s(&a2), s(&copy), "both shard 2/4"],
    );
    refused(
        &dir,
        &[&a0, &a1, &a3],
        &[],
        &["shard 2 of 4 missing", "--partial"],
    );
    // With raw records, copied while the states are read: the same refusals, and no output.
    let raw = dir.join("raw");
    std::fs::create_dir_all(&raw).unwrap();
    let r0 = shard(&raw, &a, 0, 4, &["--raw"]);
    let r1 = shard(&raw, &a, 1, 4, &["--raw"]);
    let r3 = shard(&raw, &a, 3, 4, &["--raw"]);
    let rb1 = shard(&raw, &b, 1, 4, &["--raw"]);
    refused(&dir, &[&r0, &r1, &r1], &[], &[s(&r1), "both shard 1/4"]);
    refused(
        &dir,
        &[&r0, &rb1],
        &[],
        &[s(&r0), s(&rb1), "different jobs"],
    );
    refused(
        &dir,
        &[&r0, &r1, &r3],
        &[],
        &["shard 2 of 4 missing", "--partial"],
    );
    refused(&dir, &[&r0, &a1], &[], &[s(&r0), s(&a1), "different jobs"]);
    // Another shard count, another SVD backend.
    let a0_of_2 = shard(&dir, &a, 0, 2, &[]);
    refused(&dir, &[&a0, &a0_of_2], &[], &["different shard counts"]);
    let faer = dir.join("faer");
    std::fs::create_dir_all(&faer).unwrap();
    let a1_faer = shard(&faer, &a, 1, 4, &["--svd", "faer"]);
    refused(
        &dir,
        &[&a0, &a1_faer],
        &[],
        &[s(&a1_faer), "different SVD backends"],
    );
    // A whole run is not a shard; a cut-off file and a missing one are named.
    let whole = dir.join("whole.mcap");
    ok(&wsmap(&["run", s(&a), "-o", s(&whole), "--quiet"]));
    refused(
        &dir,
        &[&whole],
        &[],
        &[s(&whole), "not a shard", "--shard K/N"],
    );
    let bytes = std::fs::read(&a3).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    refused(&dir, &[&a0, &a1, &a2, &cut], &[], &[s(&cut)]);
    refused(
        &dir,
        &[&a0, &dir.join("absent.mcap")],
        &[],
        &["absent.mcap"],
    );
    // The output may not be an input.
    let o = wsmap(&["merge", "-o", s(&a0), s(&a0), s(&a1), s(&a2), s(&a3)]);
    assert_eq!(o.status.code(), Some(2));

    // With --partial the missing shard is allowed and the result marked incomplete.
    let out = dir.join("partial.mcap");
    let text = ok(&wsmap(&[
        "merge",
        "--partial",
        "-o",
        s(&out),
        s(&a0),
        s(&a1),
        s(&a3),
    ]));
    assert!(text.contains("missing shards     2"), "{text}");
    let ins = ok(&wsmap(&["inspect", s(&out)]));
    assert!(ins.contains("complete       false"), "{ins}");
    assert!(ins.contains("configurations             3000"), "{ins}");
}

#[test]
fn an_interrupted_shard_merges_with_partial_and_is_named_without() {
    interrupted_shards_merge_with_partial(&tmpdir("merge-interrupted"), &[]);
}

#[test]
fn interrupted_raw_shards_merge_with_partial() {
    let dir = tmpdir("merge-interrupted-raw");
    let out = interrupted_shards_merge_with_partial(&dir, &["--raw"]);
    // The raw records of both partial shards, in index order, each once, a message never
    // across a job chunk's end (4096, the default chunk size).
    let layout = wsmap_mcap::ConfigurationLayout::new(6, 6, &wsmap_engine::MEASURES);
    let mut batch = wsmap_mcap::OwnedBatch::new(layout.measures.len());
    let mut index = Vec::new();
    for (t, data) in map_messages(&out) {
        if t == "/wsmap/configurations" {
            batch.decode_into(&data, &layout).unwrap();
            let (a, b) = (batch.index[0], *batch.index.last().unwrap());
            assert_eq!(a / 4096, b / 4096, "{a}..={b}");
            index.extend_from_slice(&batch.index);
        }
    }
    assert!(index.windows(2).all(|w| w[0] < w[1]));
    let text = ok(&wsmap(&["inspect", s(&out)]));
    let evaluated: usize = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("configurations "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap();
    assert_eq!(index.len(), evaluated);
}

/// Interrupts both shards of a long job (with `extra` options), checks that the merge refuses
/// them without `--partial` and merges them with it; returns the merged file.
fn interrupted_shards_merge_with_partial(dir: &Path, extra: &[&str]) -> PathBuf {
    let dir = dir.to_path_buf();
    // Shard 1 of 2 far too long to finish: interrupted with SIGTERM, as Slurm does at the
    // time limit.
    let job = small(&dir, "long", 40_000_000);
    let first = dir.join("long.shard-0-of-2.mcap");
    let second = dir.join("long.shard-1-of-2.mcap");
    let mut args = vec![
        "run",
        s(&job),
        "--shard",
        "1/2",
        "-o",
        s(&second),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let mut child = spawn(&args);
    wait_for_temp(&dir, &mut child);
    std::thread::sleep(std::time::Duration::from_millis(200));
    send(&child, libc::SIGTERM);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(143),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Shard 0 interrupted too (a second process, so both are partial files).
    let mut args = vec!["run", s(&job), "--shard", "0/2", "-o", s(&first), "--quiet"];
    args.extend_from_slice(extra);
    let mut child = spawn(&args);
    wait_for_temp(&dir, &mut child);
    std::thread::sleep(std::time::Duration::from_millis(200));
    send(&child, libc::SIGTERM);
    assert_eq!(child.wait_with_output().unwrap().status.code(), Some(143));

    // The configurations each partial shard evaluated, as `inspect` counts them.
    let count = |p: &Path| -> u64 {
        let t = ok(&wsmap(&["inspect", s(p)]));
        t.lines()
            .find_map(|l| l.trim().strip_prefix("configurations "))
            .and_then(|v| v.trim().parse().ok())
            .unwrap()
    };
    let after = format!("interrupted after {} of its 20000000", count(&first));
    refused(
        &dir,
        &[&first, &second],
        &[],
        &["is incomplete", &after, "--partial"],
    );
    let out = dir.join("long.mcap");
    let text = ok(&wsmap(&["merge", "--partial", s(&first), s(&second)]));
    assert!(text.contains("interrupted"), "{text}");
    let ins = ok(&wsmap(&["inspect", s(&out)]));
    assert!(ins.contains("complete       false"), "{ins}");
    assert_eq!(count(&out), count(&first) + count(&second));
    assert!(count(&out) > 0);
    out
}
