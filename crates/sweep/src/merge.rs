//! Sweep shards back into one table: `wsmap merge OUT.shard-0-of-2.mcap OUT.shard-1-of-2.mcap
//! -o OUT.mcap`. Each shard's rows are read from its CSV beside the MCAP file (exact numbers),
//! checked to be the same sweep's (hash) and distinct shards; the rows are concatenated in
//! design order and the Pareto ranks recomputed over every design, so the merged table is the
//! unsharded sweep's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::run::Row;
use crate::spec::Sweep;
use crate::table::{self, KEY_DESIGN_RANGE, KEY_HASH, KEY_SHARD};
use crate::SweepError;

/// The merged table.
pub struct Merged {
    /// The sweep, loaded from the file the shards record (checked against their hash).
    pub sweep: Sweep,
    pub rows: Vec<Row>,
    /// Every shard present and complete.
    pub complete: bool,
    /// The shard count N.
    pub shards: u64,
    pub missing: Vec<u64>,
    pub incomplete: Vec<PathBuf>,
}

struct Shard {
    path: PathBuf,
    meta: BTreeMap<String, String>,
    k: u64,
    n: u64,
    complete: bool,
}

fn fail(file: &Path, message: String) -> SweepError {
    SweepError::Input {
        file: file.to_owned(),
        message,
    }
}

fn read_shard(path: &Path) -> Result<Shard, SweepError> {
    let meta = table::run_metadata(path).map_err(|e| fail(path, e))?;
    if meta.get("kind").map(String::as_str) != Some("sweep") {
        return Err(fail(
            path,
            "not a sweep's output (merge map shards and sweep shards separately)".into(),
        ));
    }
    let shard = meta.get(KEY_SHARD).ok_or_else(|| {
        fail(
            path,
            format!("not a shard of a sweep: no `{KEY_SHARD}` in its metadata (write shards with `wsmap sweep SWEEP --shard K/N`)"),
        )
    })?;
    let (k, n) = shard
        .split_once('/')
        .and_then(|(k, n)| Some((k.parse::<u64>().ok()?, n.parse::<u64>().ok()?)))
        .filter(|(k, n)| k < n)
        .ok_or_else(|| fail(path, format!("shard `{shard}` is not K/N")))?;
    let complete = meta.get(wsmap_mcap::KEY_COMPLETE).map(String::as_str) == Some("true");
    Ok(Shard {
        path: path.to_owned(),
        meta,
        k,
        n,
        complete,
    })
}

/// Merges sweep shard files (any order). `partial`: shards may be missing or interrupted (the
/// result is marked incomplete).
pub fn merge(inputs: &[PathBuf], partial: bool) -> Result<Merged, SweepError> {
    let mut shards = Vec::new();
    for p in inputs {
        shards.push(read_shard(p)?);
    }
    let first = &shards[0];
    let get = |s: &Shard, k: &str| s.meta.get(k).cloned().unwrap_or_default();
    for s in &shards[1..] {
        for (key, what) in [
            (
                "wsmap_version",
                "were written by different wsmap versions (",
            ),
            (KEY_HASH, "are shards of different sweeps (hashes"),
        ] {
            let (a, b) = (get(first, key), get(s, key));
            if a != b {
                return Err(fail(
                    &first.path,
                    format!(
                        "{} and {} {what} {a} and {b})",
                        first.path.display(),
                        s.path.display()
                    ),
                ));
            }
        }
        if s.n != first.n {
            return Err(fail(
                &first.path,
                format!(
                    "is shard {}/{}, {} is shard {}/{}: different shard counts",
                    first.k,
                    first.n,
                    s.path.display(),
                    s.k,
                    s.n
                ),
            ));
        }
    }
    let mut by_k: BTreeMap<u64, &Shard> = BTreeMap::new();
    for s in &shards {
        if let Some(o) = by_k.insert(s.k, s) {
            return Err(fail(
                &s.path,
                format!(
                    "shard {}/{} is given twice ({} and {})",
                    s.k,
                    s.n,
                    o.path.display(),
                    s.path.display()
                ),
            ));
        }
    }
    let n = first.n;
    let missing: Vec<u64> = (0..n).filter(|k| !by_k.contains_key(k)).collect();
    let incomplete: Vec<PathBuf> = shards
        .iter()
        .filter(|s| !s.complete)
        .map(|s| s.path.clone())
        .collect();
    if !partial {
        if !missing.is_empty() {
            let list: Vec<String> = missing.iter().map(|k| format!("{k}/{n}")).collect();
            let given: Vec<String> = shards
                .iter()
                .map(|s| s.path.display().to_string())
                .collect();
            return Err(fail(
                &first.path,
                format!(
                    "missing shards {} (given: {}); merge what there is with --partial",
                    list.join(", "),
                    given.join(", ")
                ),
            ));
        }
        if let Some(p) = incomplete.first() {
            return Err(fail(
                p,
                "an interrupted shard (complete = false): resume it (run the same command again) or merge with --partial".into(),
            ));
        }
    }

    // The sweep itself: its file, job and mechanism as the shards had them.
    let file = PathBuf::from(get(first, "sweep_file"));
    let sweep = Sweep::load(&file).map_err(|e| {
        fail(
            &first.path,
            format!("the merge needs the sweep file it records: {e}"),
        )
    })?;
    let hash = table::sweep_hash(&sweep)?;
    table::check_same_sweep(&sweep, &hash, &first.path, &first.meta)
        .map_err(|e| fail(&file, format!("changed since the shards were written: {e}")))?;
    if sweep.stages.len() > 1 {
        return Err(fail(
            &file,
            "a sweep with stages is never sharded (its stages rank every design)".into(),
        ));
    }

    let mut rows = Vec::new();
    for s in by_k.values() {
        let csv = table::csv_beside(&s.path);
        let text = std::fs::read_to_string(&csv).map_err(|e| {
            fail(
                &s.path,
                format!(
                    "cannot read its table {} (every sweep writes the CSV beside the MCAP): {e}",
                    csv.display()
                ),
            )
        })?;
        let shard_rows = table::parse_csv(&sweep, &text, &csv)?;
        let range = get(s, KEY_DESIGN_RANGE);
        let (lo, hi) = range
            .split_once("..")
            .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
            .ok_or_else(|| fail(&s.path, format!("a damaged `{KEY_DESIGN_RANGE}` {range:?}")))?;
        if let Some(r) = shard_rows.iter().find(|r| r.design < lo || r.design >= hi) {
            return Err(fail(
                &csv,
                format!(
                    "design {} is outside its shard's designs {lo}..{hi}",
                    r.design
                ),
            ));
        }
        let count = wsmap_mcap::inspect(&s.path)
            .ok()
            .and_then(|m| m.metadata(wsmap_mcap::METADATA_SUMMARY).cloned())
            .and_then(|m| m.get("rows").and_then(|r| r.parse::<usize>().ok()));
        if count != Some(shard_rows.len()) {
            return Err(fail(
                &csv,
                format!(
                    "{} rows, but {} records {}",
                    shard_rows.len(),
                    s.path.display(),
                    count.map_or("no row count".into(), |c| c.to_string())
                ),
            ));
        }
        table::check_rows(&sweep, &shard_rows, &csv)?;
        rows.extend(shard_rows);
    }
    crate::run::rank(&sweep, &mut rows);
    Ok(Merged {
        sweep,
        rows,
        complete: missing.is_empty() && incomplete.is_empty(),
        shards: n,
        missing,
        incomplete,
    })
}
