//! A sweep's identity and its written table read back: the hash that resume and merge check,
//! and `OUT.csv` parsed into rows (the CSV, not the MCAP's JSON, because it keeps NaN and
//! infinities apart; numbers are in shortest round-trip form, so a row read back is the row).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::designs::Designs;
use crate::run::Row;
use crate::spec::{DesignKind, Sweep};
use crate::SweepError;

/// wsmap's version, as the output records it.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Metadata keys (in the `wsmap` record) of a sweep's output.
pub const KEY_HASH: &str = "sweep_hash";
pub const KEY_SHARD: &str = "shard";
pub const KEY_DESIGN_RANGE: &str = "design_range";
pub const KEY_DESIGNS: &str = "designs";

/// A sweep's identity: FNV-1a (64 bits) over wsmap's version, the sweep file's text, the job's
/// text, the base mechanism file's text, (for `kind = "list"`) the design list's text and (where
/// parameters set numbers inside it) the base mechanism's URDF — everything that decides the
/// table's numbers. A URDF that no parameter touches is not read into it.
pub fn sweep_hash(sweep: &Sweep) -> Result<String, SweepError> {
    let read = |p: &Path, field: &str| {
        std::fs::read_to_string(p).map_err(|e| SweepError::Input {
            file: sweep.file.clone(),
            message: format!("field `{field}`: cannot read {}: {e}", p.display()),
        })
    };
    let mechanism = read(&sweep.mechanism, "mechanism")?;
    let list = match &sweep.designs {
        DesignKind::List(p) => read(p, "designs.file")?,
        _ => String::new(),
    };
    let urdf = match sweep.parameters.iter().find(|p| p.urdf.is_some()) {
        Some(p) => {
            let doc: toml::Value = toml::from_str(&mechanism).map_err(|e| SweepError::Input {
                file: sweep.mechanism.clone(),
                message: e.to_string(),
            })?;
            crate::urdf::load(&doc, &sweep.mechanism)
                .map_err(|e| SweepError::Input {
                    file: sweep.file.clone(),
                    message: format!("parameter {:?}: `{}`: {e}", p.name, p.path),
                })?
                .1
        }
        None => String::new(),
    };
    let mut parts = vec![VERSION, &sweep.text, &sweep.job_text, &mechanism, &list];
    // Only where it matters: the hashes of other sweeps stay as they were.
    if !urdf.is_empty() {
        parts.push(&urdf);
    }
    Ok(wsmap_engine::run::fingerprint(&parts))
}

/// The fields of one CSV line (RFC 4180 quoting, as [`crate::run::to_csv`] writes it).
fn fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cur.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') if cur.is_empty() => quoted = true,
            (false, ',') => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// The rows of a table `to_csv` wrote for `sweep` (ranks are left out: they are recomputed).
pub fn parse_csv(sweep: &Sweep, text: &str, file: &Path) -> Result<Vec<Row>, SweepError> {
    let bad = |line: usize, message: String| SweepError::Input {
        file: file.to_owned(),
        message: format!("line {line}: {message}"),
    };
    let expected = crate::run::to_csv(sweep, &[]);
    let expected = expected.trim_end();
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    if header != expected {
        return Err(bad(
            1,
            format!(
                "the header is not that of {}'s table: not this sweep's output",
                sweep.file.display()
            ),
        ));
    }
    let names = crate::spec::index_names();
    let np = sweep.parameters.len();
    let want = 2 + np + names.len() + 3;
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let n = i + 2;
        let f = fields(line);
        if f.len() != want {
            return Err(bad(n, format!("{} fields, expected {want}", f.len())));
        }
        let int = |s: &str, what: &str| {
            s.parse::<u64>()
                .map_err(|_| bad(n, format!("{what} {s:?} is not a whole number")))
        };
        let num = |s: &str, what: &str| {
            s.parse::<f64>()
                .map_err(|_| bad(n, format!("{what} {s:?} is not a number")))
        };
        let design = int(&f[0], "design")?;
        let stage = int(&f[1], "stage")? as usize;
        let mut values = Vec::with_capacity(np);
        for (p, s) in sweep.parameters.iter().zip(&f[2..2 + np]) {
            values.push(num(s, &p.name)?);
        }
        let mut indices = BTreeMap::new();
        for (name, s) in names.iter().zip(&f[2 + np..2 + np + names.len()]) {
            if !s.is_empty() {
                indices.insert(name.clone(), num(s, name)?);
            }
        }
        let tail = &f[2 + np + names.len()..];
        let feasible = match tail[1].as_str() {
            "true" => true,
            "false" => false,
            s => return Err(bad(n, format!("feasible {s:?} is not true or false"))),
        };
        let invalid = (!tail[2].is_empty()).then(|| tail[2].clone());
        rows.push(Row {
            design,
            stage,
            values,
            indices,
            invalid,
            feasible,
            rank: None,
        });
    }
    Ok(rows)
}

/// The `wsmap` metadata record of an MCAP file, and whether it is marked complete.
pub fn run_metadata(path: &Path) -> Result<BTreeMap<String, String>, String> {
    let summary = wsmap_mcap::inspect(path).map_err(|e| e.to_string())?;
    summary
        .metadata(wsmap_mcap::METADATA_RUN)
        .cloned()
        .ok_or_else(|| {
            format!(
                "{}: no `{}` metadata: not a wsmap file",
                path.display(),
                wsmap_mcap::METADATA_RUN
            )
        })
}

/// Whether `path` is a sweep's MCAP output (its `wsmap` metadata says `kind = sweep`).
pub fn is_sweep_output(path: &Path) -> bool {
    // Through the summary's index: a map shard of gigabytes is not read to find out.
    wsmap_mcap::stream::read_metadata(path, wsmap_mcap::METADATA_RUN)
        .is_ok_and(|m| m.as_ref().and_then(|m| m.get("kind")).map(String::as_str) == Some("sweep"))
}

/// `OUT.csv` beside `OUT.mcap`.
pub fn csv_beside(mcap: &Path) -> PathBuf {
    mcap.with_extension("csv")
}

/// Checks that the metadata `meta` of `mcap` records the sweep `sweep` (version, hash).
pub fn check_same_sweep(
    sweep: &Sweep,
    hash: &str,
    mcap: &Path,
    meta: &BTreeMap<String, String>,
) -> Result<(), String> {
    if meta.get("kind").map(String::as_str) != Some("sweep") {
        return Err(format!("{} is not a sweep's output", mcap.display()));
    }
    let version = meta.get("wsmap_version").map_or("", String::as_str);
    if version != VERSION {
        return Err(format!(
            "{} was written by wsmap {version}, this is {VERSION}",
            mcap.display()
        ));
    }
    let theirs = meta.get(KEY_HASH).map_or("", String::as_str);
    if theirs != hash {
        return Err(format!(
            "{} is the table of another sweep (hash {theirs}; {} with its job and mechanism now hashes {hash})",
            mcap.display(),
            sweep.file.display()
        ));
    }
    Ok(())
}

/// Checks that `rows` (read from `csv`) are designs of `sweep` with the values it gives them.
pub fn check_rows(sweep: &Sweep, rows: &[Row], csv: &Path) -> Result<(), SweepError> {
    let designs = Designs::new(sweep)?;
    for r in rows {
        let bad = |m: String| SweepError::Input {
            file: csv.to_owned(),
            message: format!("design {}: {m}", r.design),
        };
        if r.design >= designs.len() {
            return Err(bad(format!("past the sweep's {} designs", designs.len())));
        }
        if r.stage >= sweep.stages.len().max(1) {
            return Err(bad(format!("stage {} is past the sweep's stages", r.stage)));
        }
        if let Ok(v) = designs.design(r.design, &sweep.parameters) {
            if v.iter()
                .zip(&r.values)
                .any(|(a, b)| a.to_bits() != b.to_bits())
            {
                return Err(bad(format!(
                    "parameter values {:?}, the sweep gives {v:?}",
                    r.values
                )));
            }
        }
    }
    Ok(())
}

/// The rows of an earlier run of `sweep` into `csv`/`mcap`, to resume from: none where neither
/// file exists; an error where they are another sweep's (or another shard's), or damaged.
pub fn previous_rows(
    sweep: &Sweep,
    csv: &Path,
    mcap: &Path,
    shard: Option<(u64, u64)>,
) -> Result<Vec<Row>, SweepError> {
    let fail = |message: String| SweepError::Input {
        file: sweep.file.clone(),
        message,
    };
    match (csv.exists(), mcap.exists()) {
        (false, false) => return Ok(Vec::new()),
        (true, false) => {
            return Err(fail(format!(
                "cannot resume into {}: {} is missing, so it cannot be checked to be this sweep's table (remove it, give another -o, or --fresh)",
                csv.display(),
                mcap.display()
            )))
        }
        _ => {}
    }
    let hint = " (remove it, give another -o, or --fresh to start over)";
    let meta = run_metadata(mcap).map_err(|e| fail(format!("cannot resume: {e}{hint}")))?;
    let hash = sweep_hash(sweep)?;
    check_same_sweep(sweep, &hash, mcap, &meta)
        .map_err(|e| fail(format!("cannot resume: {e}{hint}")))?;
    let theirs = meta.get(KEY_SHARD).cloned().unwrap_or_default();
    let ours = shard.map_or(String::new(), |(k, n)| format!("{k}/{n}"));
    if theirs != ours {
        let show = |s: &str| {
            if s.is_empty() {
                "unsharded".to_owned()
            } else {
                format!("shard {s}")
            }
        };
        return Err(fail(format!(
            "cannot resume: {} is {}, this run is {}{hint}",
            mcap.display(),
            show(&theirs),
            show(&ours)
        )));
    }
    let text = std::fs::read_to_string(csv).map_err(|e| {
        fail(format!(
            "cannot resume: cannot read {}: {e}{hint}",
            csv.display()
        ))
    })?;
    let mut rows = parse_csv(sweep, &text, csv)?;
    let count = wsmap_mcap::inspect(mcap)
        .ok()
        .and_then(|s| s.metadata(wsmap_mcap::METADATA_SUMMARY).cloned())
        .and_then(|m| m.get("rows").and_then(|r| r.parse::<usize>().ok()));
    // The CSV is written before the MCAP, and rows only grow: a run killed between the two
    // leaves more CSV rows than the MCAP counts, and the first of them are the ones it counts.
    if let Some(c) = count.filter(|&c| c < rows.len()) {
        rows.truncate(c);
    }
    if count != Some(rows.len()) {
        return Err(fail(format!(
            "cannot resume: {} has {} rows, {} records {}{hint}",
            csv.display(),
            rows.len(),
            mcap.display(),
            count.map_or("no row count".to_owned(), |c| c.to_string())
        )));
    }
    check_rows(sweep, &rows, csv)?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::fields;

    #[test]
    fn csv_fields_unquote() {
        assert_eq!(fields("a,,\"b,\"\"c\"\"\""), vec!["a", "", "b,\"c\""]);
        assert_eq!(fields(""), vec![""]);
    }
}
