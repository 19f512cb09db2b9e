//! Deterministic mutation fuzzing of every input `wsmap` reads: the mechanism files and the
//! URDF in data/robots, configuration CSVs, the job files in data/jobs.
//!
//! Each case mutates a shipped file (byte flips, truncation, duplicated or deleted lines,
//! numbers replaced by NaN, infinities, huge, tiny, negative or zero values, wrong types,
//! 300 kB lines, unknown fields, invalid UTF-8; one to three of them) and checks the outcome:
//! no panic, no signal, exit status 0, 1 or 2 (docs/cli.md), on failure a message that names
//! the mutated file with no line longer than [`MAX_LINE`], and nothing at the output path (nor
//! a stray temporary file). Most cases go through the library calls the commands make (load
//! and evaluate a mechanism, load and prepare a job), a few thousand through the built binary
//! under a 4 GiB address-space limit.
//!
//! Reproducible: case `i` of a kind depends only on the seed and `i`. `WSMAP_FUZZ_SEED` picks
//! another seed; a failure prints its case and leaves its inputs in the scratch directory.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::Instant;

use wsmap_analysis::{Analyzer, Settings, TaskSelection};
use wsmap_engine::{Job, RunOptions};
use wsmap_mechanism::{load_mechanism, load_mechanism_str, Mechanism};
use wsmap_test_support::Rng;

use crate::common::{limit, root, tmpdir, ADDRESS_SPACE};

/// Longest stderr line accepted: a message with its file names, never a whole input line.
const MAX_LINE: usize = 1024;
/// Largest job run through the binary (configurations plus slice cells): keeps a case fast.
const MAX_RUN: u64 = 4096;
/// Cases per input kind through the library, and through the binary.
const LIB_CASES: usize = 2000;
const BIN_CASES: usize = 500;

fn seed() -> u64 {
    std::env::var("WSMAP_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5EED_F022)
}

/// The values a number may be replaced by.
const NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e-300",
    "-1e-300",
    "5e-324",
    "0",
    "-0.0",
    "-1",
    "-1e6",
    "1e6",
    "1000001",
    "1e19",
    "1e-19",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775809",
    "4294967297",
    "0x10",
    "1_0",
    "1e",
    ".",
    "-",
];
/// The values a TOML value may be replaced by (wrong types).
const VALUES: &[&str] = &[
    "\"text\"",
    "true",
    "[1, 2]",
    "[]",
    "{}",
    "{ a = 1 }",
    "1979-05-27",
    "[[1, 2], [3]]",
    "'",
    "\"\"",
];

/// A mutant of `base`: one to three operators.
fn mutate(rng: &mut Rng, base: &[u8], toml: bool) -> Vec<u8> {
    let mut t = base.to_vec();
    // Mostly one operator, so that many mutants still parse and reach the value checks.
    for _ in 0..[1, 1, 2, 3][rng.below(4) as usize] {
        t = mutate_once(rng, &t, toml);
    }
    t
}

fn lines(t: &[u8]) -> Vec<&[u8]> {
    t.split_inclusive(|&b| b == b'\n').collect()
}

/// Byte ranges of the number-like tokens of `t`.
fn numbers(t: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < t.len() {
        let starts = t[i].is_ascii_digit()
            || (matches!(t[i], b'-' | b'+' | b'.')
                && t.get(i + 1).is_some_and(|b| b.is_ascii_digit()));
        let inside_word = i > 0 && (t[i - 1].is_ascii_alphanumeric() || t[i - 1] == b'_');
        if starts && !inside_word {
            let s = i;
            i += 1;
            while i < t.len() && (t[i].is_ascii_digit() || b".eE-+_".contains(&t[i])) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn splice(t: &[u8], s: usize, e: usize, with: &[u8]) -> Vec<u8> {
    [&t[..s], with, &t[e..]].concat()
}

fn mutate_once(rng: &mut Rng, t: &[u8], toml: bool) -> Vec<u8> {
    let pos = |rng: &mut Rng| rng.below(t.len() as u64 + 1) as usize;
    let ls = lines(t);
    let line_at = |rng: &mut Rng| rng.below(ls.len().max(1) as u64) as usize;
    match rng.below(14) {
        // Byte flips.
        0 if !t.is_empty() => {
            let mut t = t.to_vec();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(t.len() as u64) as usize;
                t[i] ^= 1 << rng.below(8);
            }
            t
        }
        // Truncation.
        1 => t[..pos(rng)].to_vec(),
        // A line duplicated.
        2 if !ls.is_empty() => {
            let i = line_at(rng);
            let mut v = ls.clone();
            v.insert(i, ls[i]);
            v.concat()
        }
        // A line deleted (a missing field).
        3 if !ls.is_empty() => {
            let i = line_at(rng);
            let mut v = ls.clone();
            v.remove(i);
            v.concat()
        }
        // A number replaced.
        4 | 5 | 11 | 12 | 13 => {
            let n = numbers(t);
            if n.is_empty() {
                return t.to_vec();
            }
            let (s, e) = n[rng.below(n.len() as u64) as usize];
            let with = NUMBERS[rng.below(NUMBERS.len() as u64) as usize];
            splice(t, s, e, with.as_bytes())
        }
        // A value of the wrong type.
        6 => {
            let n = numbers(t);
            if n.is_empty() {
                return t.to_vec();
            }
            let (s, e) = n[rng.below(n.len() as u64) as usize];
            let with = if toml {
                VALUES[rng.below(VALUES.len() as u64) as usize]
            } else {
                "abc"
            };
            splice(t, s, e, with.as_bytes())
        }
        // A 300 kB line: of letters, of digits, or as a string value or a comment.
        7 => {
            let fill = [b'a', b'7', b','][rng.below(3) as usize];
            let long = vec![fill; 300_000];
            let i = pos(rng);
            let with = match rng.below(3) {
                0 => [b"\n".as_slice(), &long, b"\n"].concat(),
                1 if toml => [b"\nname = \"".as_slice(), &long, b"\"\n"].concat(),
                _ => long,
            };
            splice(t, i, i, &with)
        }
        // An unknown field (TOML) or element attribute (XML), or an extra cell (CSV).
        8 => {
            let i = pos(rng);
            let with: &[u8] = match rng.below(3) {
                0 => b"\nbogus_field = 1\n",
                1 => b"\n[bogus]\nx = 2\n",
                _ => b" wrong=\"1\" ,1,",
            };
            splice(t, i, i, with)
        }
        // Invalid UTF-8.
        9 => {
            let i = pos(rng);
            splice(t, i, i, &[0xff, 0xfe, 0xc3])
        }
        // Numbers everywhere replaced by one value (e.g. every length NaN).
        _ => {
            let with = NUMBERS[rng.below(NUMBERS.len() as u64) as usize].as_bytes();
            let n = numbers(t);
            let mut out = t.to_vec();
            for &(s, e) in n.iter().rev() {
                if rng.below(3) == 0 {
                    out = splice(&out, s, e, with);
                }
            }
            out
        }
    }
}

/// A configuration of `model` that its limits, or home pose, allow (0.3 elsewhere).
fn config_row(model: &dyn Mechanism) -> Vec<f64> {
    if let Some(h) = model.home() {
        return h.to_vec();
    }
    model
        .config_columns()
        .iter()
        .map(|c| match (c.lower, c.upper) {
            (Some(l), Some(u)) => 0.4 * l + 0.6 * u,
            _ => 0.3,
        })
        .collect()
}

fn csv_for(model: &dyn Mechanism) -> String {
    let names: Vec<&str> = model
        .config_columns()
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    let row: Vec<String> = config_row(model).iter().map(|v| format!("{v:?}")).collect();
    let shifted: Vec<String> = config_row(model)
        .iter()
        .map(|v| format!("{:?}", v + 0.01))
        .collect();
    format!(
        "# comment\n{}\n{}\n\n{}\n",
        names.join(","),
        row.join(","),
        shifted.join(",")
    )
}

/// The mechanism files of data/robots.
fn mechanisms() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("data/robots"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

/// The job files of data/jobs, with their mechanism's path made absolute and their sets made
/// small enough to run: counts divided down, grid axes at 3 points, slices at 3 × 3.
fn jobs() -> Vec<(String, String)> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("data/jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v.into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let mech = root().join("data/robots");
            let text = text
                .replace("\"../robots/", &format!("\"{}/", mech.display()))
                .lines()
                .filter(|l| !l.starts_with("path = "))
                .map(|l| {
                    if l.starts_with("count = ") {
                        "count = 50".to_string()
                    } else if l.starts_with("counts = ") {
                        "counts = [3, 3]".to_string()
                    } else {
                        let mut l = l.to_string();
                        for n in ["21", "11", "13"] {
                            l = l.replace(&format!("count = {n} "), "count = 2 ");
                        }
                        l
                    }
                })
                .collect::<Vec<_>>()
                .join("\n");
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, text)
        })
        .collect()
}

/// What went wrong in one case (empty: nothing).
type Findings = Mutex<Vec<String>>;

fn report(findings: &Findings, what: String) {
    findings.lock().unwrap().push(what);
}

/// The checks on a message: it names `names[..]` (one of them) and has no long line.
fn check_message(msg: &str, names: &[&str]) -> Result<(), String> {
    if let Some(l) = msg.lines().find(|l| l.len() > MAX_LINE) {
        return Err(format!("a {}-byte line: {}…", l.len(), clip(l)));
    }
    if !names.iter().any(|n| msg.contains(n)) {
        return Err(format!("does not name {names:?}: {}", clip(msg)));
    }
    Ok(())
}

fn clip(s: &str) -> String {
    s.chars().take(300).collect()
}

/// Run the binary in `dir` under the address-space limit.
fn wsmap_limited(args: &[&str], dir: &Path) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wsmap"));
    cmd.args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null());
    #[cfg(unix)]
    limit(&mut cmd, libc::RLIMIT_AS as i32, ADDRESS_SPACE, false);
    cmd.output().expect("run wsmap")
}

/// The checks on one run of the binary: `input` is the mutated file's name, `out` the output
/// path. A run that fails keeps its directory for the report.
fn check_run(o: &Output, inputs: &[&str], out: &Path) -> Result<(), String> {
    let stderr = String::from_utf8_lossy(&o.stderr);
    if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
        return Err(format!("panic: {}", clip(&stderr)));
    }
    // What a model that slipped through validation gives on a valid configuration row.
    if ["non-finite entry", "did not converge"]
        .iter()
        .any(|s| stderr.contains(s))
    {
        return Err(format!(
            "an invalid model reached the analysis: {}",
            clip(&stderr)
        ));
    }
    let code = match o.status.code() {
        Some(c @ (0..=2)) => c,
        Some(c) => return Err(format!("exit status {c}: {}", clip(&stderr))),
        None => {
            return Err(format!(
                "killed by a signal ({:?}): {}",
                o.status,
                clip(&stderr)
            ))
        }
    };
    if let Some(l) = stderr.lines().find(|l| l.len() > MAX_LINE) {
        return Err(format!("a {}-byte stderr line: {}…", l.len(), clip(l)));
    }
    let dir = out.parent().unwrap();
    let stray: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    if !stray.is_empty() {
        return Err(format!("left {stray:?}"));
    }
    if code == 0 {
        if !out.exists() {
            return Err("exit status 0 without an output file".into());
        }
        return Ok(());
    }
    if out.exists() {
        return Err(format!("exit status {code} but {} exists", out.display()));
    }
    let out_name = out.file_name().unwrap().to_string_lossy().into_owned();
    let mut names = inputs.to_vec();
    if code == 1 {
        names.push(&out_name);
    }
    if !names.iter().any(|n| stderr.contains(n)) {
        return Err(format!(
            "exit status {code}: the message does not name {names:?}: {}",
            clip(&stderr)
        ));
    }
    Ok(())
}

/// Run `cases` cases on two threads; `case(i, findings)` does one.
fn parallel(cases: usize, case: impl Fn(usize, &Findings) + Sync) -> Vec<String> {
    let findings = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for t in 0..2 {
            let (case, findings) = (&case, &findings);
            s.spawn(move || {
                for i in (t..cases).step_by(2) {
                    case(i, findings);
                }
            });
        }
    });
    let mut v = findings.into_inner().unwrap();
    v.sort();
    v
}

/// Load `text` as a mechanism file at `path` and evaluate `csv_row` (if it fits): what
/// `wsmap eval` does before reading its CSV.
fn load_and_evaluate(text: &str, path: &Path, row: &[f64]) -> Result<(), String> {
    let loaded = match load_mechanism_str(text, path) {
        Ok(l) => l,
        Err(e) => return check_message(&e.to_string(), &[&path.display().to_string()]),
    };
    evaluate(&loaded, row);
    Ok(())
}

fn evaluate(loaded: &wsmap_mechanism::Loaded, row: &[f64]) {
    let model: &dyn Mechanism = &*loaded.model;
    let Ok(task) = TaskSelection::parse(loaded.default_task()) else {
        return;
    };
    let Ok(analyzer) = Analyzer::new(model, Settings::new(task)) else {
        return;
    };
    let mut data = model.new_data();
    let svd = wsmap_svd::resolve("jacobi").unwrap().per_matrix();
    let mut ws = analyzer.workspace(svd);
    let mut q = config_row(model);
    for (v, r) in q.iter_mut().zip(row) {
        *v = *r;
    }
    if model.compute(&q, &mut data).is_ok() {
        let _ = analyzer.evaluate(&data, &mut ws, svd);
    }
}

fn panic_text(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default()
}

/// Save a failing case's input for the report.
fn keep(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn mutated_inputs_give_clear_errors() {
    let started = Instant::now();
    let seed = seed();
    let scratch = tmpdir("fuzz");
    let kept = scratch.join("failures");
    std::fs::create_dir_all(&kept).unwrap();
    let mechs: Vec<(PathBuf, String)> = mechanisms()
        .into_iter()
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect();
    let urdf = std::fs::read(root().join("data/robots/ur5.urdf")).unwrap();
    let jobs = jobs();
    let mut all = Vec::new();

    // 1. Mechanism files through the library: load, then evaluate one configuration.
    let t = Instant::now();
    all.extend(parallel(LIB_CASES * 3, |i, f| {
        let mut rng = Rng::new(seed ^ (1 << 56) ^ i as u64);
        let (path, text) = &mechs[i % mechs.len()];
        let m = mutate(&mut rng, text.as_bytes(), true);
        let Ok(text) = String::from_utf8(m.clone()) else {
            return; // The binary's cases cover invalid UTF-8 (read_text).
        };
        // Relative URDF paths resolve against the original's directory.
        let path = path.with_file_name("mutant.toml");
        let r = catch_unwind(AssertUnwindSafe(|| load_and_evaluate(&text, &path, &[])));
        let what = match r {
            Ok(Ok(())) => return,
            Ok(Err(e)) => e,
            Err(p) => format!("panic: {}", panic_text(p)),
        };
        let k = keep(&kept, &format!("mechanism-{i}.toml"), &m);
        report(f, format!("mechanism case {i} ({}): {what}", k.display()));
    }));
    let lib_mech = t.elapsed();

    // 2. The URDF through the library.
    let t = Instant::now();
    let urdf_dir = scratch.join("urdf-lib");
    std::fs::create_dir_all(&urdf_dir).unwrap();
    all.extend(parallel(LIB_CASES, |i, f| {
        let mut rng = Rng::new(seed ^ (2 << 56) ^ i as u64);
        let m = mutate(&mut rng, &urdf, false);
        let name = format!("r{i}.urdf");
        let p = urdf_dir.join(&name);
        std::fs::write(&p, &m).unwrap();
        let toml =
            format!("name = \"ur5 urdf\"\n[urdf]\nfile = \"{name}\"\ntip_link = \"tool0\"\n");
        let mp = urdf_dir.join(format!("m{i}.toml"));
        std::fs::write(&mp, toml).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| match load_mechanism(&mp) {
            Ok(l) => {
                evaluate(&l, &[]);
                Ok(())
            }
            Err(e) => check_message(&e.to_string(), &[&name]),
        }));
        let _ = std::fs::remove_file(&mp);
        let what = match r {
            Ok(Ok(())) => {
                let _ = std::fs::remove_file(&p);
                return;
            }
            Ok(Err(e)) => e,
            Err(p) => format!("panic: {}", panic_text(p)),
        };
        let k = keep(&kept, &name, &m);
        report(f, format!("URDF case {i} ({}): {what}", k.display()));
    }));
    let lib_urdf = t.elapsed();

    // 3. Job files through the library: parse and prepare (mechanism, analysis, sampler).
    let t = Instant::now();
    let job_dir = scratch.join("job-lib");
    std::fs::create_dir_all(&job_dir).unwrap();
    all.extend(parallel(LIB_CASES, |i, f| {
        let mut rng = Rng::new(seed ^ (3 << 56) ^ i as u64);
        let (name, text) = &jobs[i % jobs.len()];
        let m = mutate(&mut rng, text.as_bytes(), true);
        let Ok(text) = String::from_utf8(m.clone()) else {
            return;
        };
        let path = job_dir.join(format!("j{i}-{name}"));
        let shown = path.file_name().unwrap().to_string_lossy().into_owned();
        let r = catch_unwind(AssertUnwindSafe(|| {
            let opts = RunOptions {
                threads: Some(1),
                ..RunOptions::default()
            };
            match Job::from_str(&text, &path)
                .and_then(|j| wsmap_engine::run::prepare(&j, &path, &opts).map(|_| ()))
            {
                Ok(()) => Ok(()),
                // A mechanism file's own error names it; the job's name the job.
                Err(e) => check_message(&e.to_string(), &[&shown, "data/robots/"]),
            }
        }));
        let what = match r {
            Ok(Ok(())) => return,
            Ok(Err(e)) => e,
            Err(p) => format!("panic: {}", panic_text(p)),
        };
        let k = keep(&kept, &format!("job-{i}-{name}"), &m);
        report(f, format!("job case {i} ({}): {what}", k.display()));
    }));
    let lib_jobs = t.elapsed();

    // 4. Through the binary: mechanism files and CSVs with `wsmap eval`, the URDF, jobs with
    // `wsmap run`.
    let t = Instant::now();
    let bin_dir = scratch.join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    let csvs: Vec<String> = mechs
        .iter()
        .map(|(p, _)| csv_for(&*load_mechanism(p).unwrap().model))
        .collect();
    let outcomes = Mutex::new(std::collections::BTreeMap::new());
    let runs = parallel(BIN_CASES * 4, |i, f| {
        let mut rng = Rng::new(seed ^ (4 << 56) ^ i as u64);
        let dir = bin_dir.join(format!("c{i}"));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("out.csv");
        let k = i / 4;
        // The mutated file first, then the other files the command reads.
        let (input, o, kind): (&[&str], _, _) = match i % 4 {
            // A mechanism file (its URDF, if any, beside it).
            0 => {
                let (p, text) = &mechs[k % mechs.len()];
                let m = mutate(&mut rng, text.as_bytes(), true);
                std::fs::write(dir.join("m.toml"), &m).unwrap();
                std::fs::write(dir.join("ur5.urdf"), &urdf).unwrap();
                std::fs::write(dir.join("c.csv"), &csvs[k % mechs.len()]).unwrap();
                let _ = p;
                let args = ["eval", "--mechanism", "m.toml", "--configs", "c.csv"];
                let o = wsmap_limited(&[&args[..], &["--out", "out.csv"]].concat(), &dir);
                (&["m.toml", "c.csv", ".urdf"], o, "mechanism")
            }
            // A configuration CSV.
            1 => {
                let (p, _) = &mechs[k % mechs.len()];
                let m = mutate(&mut rng, csvs[k % mechs.len()].as_bytes(), false);
                std::fs::write(dir.join("c.csv"), &m).unwrap();
                let mech = p.display().to_string();
                let args = ["eval", "--mechanism", &mech, "--configs", "c.csv"];
                let o = wsmap_limited(&[&args[..], &["--out", "out.csv"]].concat(), &dir);
                (&["c.csv"], o, "CSV")
            }
            // The URDF.
            2 => {
                let m = mutate(&mut rng, &urdf, false);
                std::fs::write(dir.join("r.urdf"), &m).unwrap();
                std::fs::write(
                    dir.join("m.toml"),
                    "name = \"ur5 urdf\"\n[urdf]\nfile = \"r.urdf\"\ntip_link = \"tool0\"\n",
                )
                .unwrap();
                std::fs::write(dir.join("c.csv"), "0.1,0.2,0.3,0.4,0.5,0.6\n").unwrap();
                let args = ["eval", "--mechanism", "m.toml", "--configs", "c.csv"];
                let o = wsmap_limited(&[&args[..], &["--out", "out.csv"]].concat(), &dir);
                (&["r.urdf", "c.csv"], o, "URDF")
            }
            // A job, run only if small (the library cases above cover the others).
            _ => {
                let (_, text) = &jobs[k % jobs.len()];
                let m = mutate(&mut rng, text.as_bytes(), true);
                std::fs::write(dir.join("j.toml"), &m).unwrap();
                if !small_job(&dir.join("j.toml")) {
                    let _ = std::fs::remove_dir_all(&dir);
                    return;
                }
                let args = [
                    "run",
                    "j.toml",
                    "-o",
                    "out.mcap",
                    "--threads",
                    "1",
                    "--quiet",
                ];
                let o = wsmap_limited(&args, &dir);
                (&["j.toml", "data/robots/"], o, "job")
            }
        };
        let out = if kind == "job" {
            dir.join("out.mcap")
        } else {
            out
        };
        *outcomes
            .lock()
            .unwrap()
            .entry((kind, o.status.code()))
            .or_insert(0) += 1;
        match check_run(&o, input, &out) {
            Ok(()) => {
                let _ = std::fs::remove_dir_all(&dir);
            }
            Err(e) => report(f, format!("{kind} case {i} ({}): {e}", dir.display())),
        }
    });
    all.extend(runs);
    let bin = t.elapsed();

    eprintln!(
        "fuzz: {} mechanism, {LIB_CASES} URDF, {LIB_CASES} job cases through the library in \
         {:.1} / {:.1} / {:.1} s; {} through the binary in {:.1} s; {:.1} s in all",
        LIB_CASES * 3,
        lib_mech.as_secs_f64(),
        lib_urdf.as_secs_f64(),
        lib_jobs.as_secs_f64(),
        BIN_CASES * 4,
        bin.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    eprintln!(
        "fuzz: binary runs by input and exit status: {:?}",
        outcomes.into_inner().unwrap()
    );
    if all.is_empty() {
        let _ = std::fs::remove_dir_all(&scratch);
    } else {
        std::fs::write(scratch.join("findings.txt"), all.join("\n")).unwrap();
    }
    assert!(
        all.is_empty(),
        "{} findings (seed {seed}), the first:\n{}",
        all.len(),
        all.iter().take(20).cloned().collect::<Vec<_>>().join("\n")
    );
}

/// Whether the job at `path` parses and prepares to at most [`MAX_RUN`] evaluations (its
/// sampler and its slices); others are covered through the library.
fn small_job(path: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else {
        return true; // Invalid UTF-8: fails at once.
    };
    let Ok(job) = Job::from_str(&text, path) else {
        return true;
    };
    let opts = RunOptions {
        threads: Some(1),
        ..RunOptions::default()
    };
    let Ok(prep) = wsmap_engine::run::prepare(&job, path, &opts) else {
        return true;
    };
    let slices: u64 = job
        .maps
        .slices
        .iter()
        .map(|s| s.counts[0] * s.counts[1])
        .sum();
    prep.sampler.len() + slices <= MAX_RUN
}
