//! `--shard K/N | auto`: which part of a job (or sweep) this process evaluates. `auto` takes K
//! and N from the scheduler: a Slurm job array (`SLURM_ARRAY_TASK_ID` with
//! `SLURM_ARRAY_TASK_COUNT`, or the array's `_MIN`/`_MAX`/`_STEP`) or a Kubernetes Indexed Job
//! (`JOB_COMPLETION_INDEX` with `--shards N` or `WSMAP_SHARDS`).

use crate::CliError;

/// A parsed `--shard` value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardArg {
    /// `K/N`, 0-based.
    Fixed(u64, u64),
    /// From the environment.
    Auto,
}

/// Parses `K/N` (digits only, 0 ≤ K < N) or `auto`.
pub fn parse(s: &str) -> Result<ShardArg, String> {
    if s == "auto" {
        return Ok(ShardArg::Auto);
    }
    parse_fixed(s)
        .map(|(k, n)| ShardArg::Fixed(k, n))
        .map_err(|e| format!("{e} (or `auto`: from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX)"))
}

/// `K/N`: digits only, 0 ≤ K < N.
fn parse_fixed(s: &str) -> Result<(u64, u64), String> {
    let (k, n) = s.split_once('/').ok_or("expected K/N, e.g. 0/4")?;
    // Digits only: `u64::from_str` would take a sign, and a space is a quoting mistake.
    let number = |t: &str, what: &str| -> Result<u64, String> {
        let shown = wsmap_mechanism::error::clip(t);
        if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!(
                "shard {what} `{shown}` is not a number (digits only)"
            ));
        }
        t.parse()
            .map_err(|_| format!("shard {what} `{shown}` is too large"))
    };
    let (k, n) = (number(k, "index")?, number(n, "count")?);
    if n == 0 || k >= n {
        return Err(format!("need 0 ≤ K < N, got {k}/{n}"));
    }
    Ok((k, n))
}

/// K and N for `arg`, reading the environment through `var` for `auto`.
pub fn resolve(
    arg: ShardArg,
    shards: Option<u64>,
    var: &dyn Fn(&str) -> Option<String>,
) -> Result<(u64, u64), CliError> {
    let usage = |m: String| CliError::Usage(format!("--shard auto: {m}"));
    let (k, n) = match arg {
        ShardArg::Fixed(k, n) => return Ok((k, n)),
        ShardArg::Auto => {
            let num = |name: &str| -> Result<Option<u64>, CliError> {
                match var(name) {
                    None => Ok(None),
                    Some(v) => v
                        .trim()
                        .parse::<u64>()
                        .map(Some)
                        .map_err(|_| usage(format!("{name}={v:?} is not a number"))),
                }
            };
            if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
                let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
                let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
                let count = match (num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MAX")?) {
                    (Some(c), _) => c,
                    (None, Some(max)) if max >= min => (max - min) / step + 1,
                    _ => {
                        return Err(usage(
                            "SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_COUNT nor SLURM_ARRAY_TASK_MAX".into(),
                        ))
                    }
                };
                if id < min || (id - min) % step != 0 {
                    return Err(usage(format!(
                        "SLURM_ARRAY_TASK_ID={id} is not in the array {min}..(step {step})"
                    )));
                }
                ((id - min) / step, count)
            } else if let Some(index) = num("JOB_COMPLETION_INDEX")? {
                let n = match shards {
                    Some(n) => n,
                    None => num("WSMAP_SHARDS")?.ok_or_else(|| {
                        usage("JOB_COMPLETION_INDEX is set: give the shard count with --shards N or WSMAP_SHARDS (the Job's completions)".into())
                    })?,
                };
                (index, n)
            } else {
                return Err(usage(
                    "no scheduler shard in the environment: SLURM_ARRAY_TASK_ID (a Slurm job array) or JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is not set".into(),
                ));
            }
        }
    };
    if n == 0 || k >= n {
        return Err(usage(format!(
            "the environment gives shard {k} of {n}: need 0 ≤ K < N"
        )));
    }
    Ok((k, n))
}

/// `dir/ur5.mcap` → `dir/ur5.shard-3-of-8.mcap`: shards of one job written side by side.
pub fn shard_path(path: &std::path::Path, (k, n): (u64, u64)) -> std::path::PathBuf {
    let stem = path
        .file_stem()
        .map_or("wsmap".into(), |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(e) => format!("{stem}.shard-{k}-of-{n}.{}", e.to_string_lossy()),
        None => format!("{stem}.shard-{k}-of-{n}"),
    };
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn slurm_arrays_give_k_of_n() {
        let auto = |p: &[(&str, &str)]| resolve(ShardArg::Auto, None, &env(p));
        let r = auto(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        assert_eq!(r.unwrap(), (3, 8));
        // --array=1-4: ids 1..4, the first is shard 0.
        let r = auto(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
        ]);
        assert_eq!(r.unwrap(), (3, 4));
        // --array=0-12:4: ids 0, 4, 8, 12.
        let r = auto(&[
            ("SLURM_ARRAY_TASK_ID", "8"),
            ("SLURM_ARRAY_TASK_MAX", "12"),
            ("SLURM_ARRAY_TASK_STEP", "4"),
        ]);
        assert_eq!(r.unwrap(), (2, 4));
        let e = auto(&[("SLURM_ARRAY_TASK_ID", "2")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_COUNT"), "{e}");
        let e = auto(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID=\"x\""), "{e}");
        let e = auto(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("shard 5 of 4"), "{e}");
    }

    #[test]
    fn indexed_jobs_need_a_count() {
        let r = resolve(
            ShardArg::Auto,
            Some(6),
            &env(&[("JOB_COMPLETION_INDEX", "5")]),
        );
        assert_eq!(r.unwrap(), (5, 6));
        let r = resolve(
            ShardArg::Auto,
            None,
            &env(&[("JOB_COMPLETION_INDEX", "1"), ("WSMAP_SHARDS", "2")]),
        );
        assert_eq!(r.unwrap(), (1, 2));
        let e = resolve(ShardArg::Auto, None, &env(&[("JOB_COMPLETION_INDEX", "1")]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--shards N or WSMAP_SHARDS"), "{e}");
        let e = resolve(ShardArg::Auto, None, &env(&[]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("SLURM_ARRAY_TASK_ID") && e.contains("JOB_COMPLETION_INDEX"),
            "{e}"
        );
        assert_eq!(
            resolve(ShardArg::Fixed(1, 3), None, &env(&[])).unwrap(),
            (1, 3)
        );
    }

    #[test]
    fn parse_and_names() {
        assert_eq!(parse("auto"), Ok(ShardArg::Auto));
        assert_eq!(parse("2/5"), Ok(ShardArg::Fixed(2, 5)));
        assert!(parse("auto2").is_err() && parse("5/5").is_err());
        assert_eq!(
            shard_path(std::path::Path::new("wsmap-out/ur5.mcap"), (3, 8)),
            std::path::PathBuf::from("wsmap-out/ur5.shard-3-of-8.mcap")
        );
    }
}
