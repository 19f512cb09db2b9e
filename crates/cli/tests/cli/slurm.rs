//! Slurm job arrays on a real one-node Slurm (`scripts/slurm/local-cluster.sh`, docs/cluster.md):
//! `scripts/slurm/submit.sh` runs a 10⁶-configuration UR5 job as an array of 4 shards and a merge
//! job after it, and the merged file's messages equal a single-machine run's, byte for byte.
//!
//! Needs root and Debian's `slurm-wlm` and `munge`. Where they are missing or the cluster cannot
//! start, the test prints `skipped: …` and passes, unless `WSMAP_REQUIRE_SLURM=1` (set by
//! `.ci/run` once it has installed them), which makes that a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use crate::common::{messages, root, tmpdir, wsmap};

const SHARDS: usize = 4;
/// For the array and the merge job together; they take a few seconds.
const TIMEOUT: Duration = Duration::from_secs(120);

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A line on standard error that the test harness does not capture (`eprintln!` it would), so
/// that a skip and the timings show in `cargo test`'s output.
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Says why the test does not run; a failure under `WSMAP_REQUIRE_SLURM=1`.
fn skip(why: &str) {
    if std::env::var_os("WSMAP_REQUIRE_SLURM").is_some_and(|v| v == "1") {
        panic!("WSMAP_REQUIRE_SLURM=1, but {why}");
    }
    say(&format!(
        "slurm: skipped: {why} (WSMAP_REQUIRE_SLURM=1 makes this a failure)"
    ));
}

/// PATH with the system directories the Slurm daemons live in (`/usr/sbin`).
fn search_path() -> String {
    let mut path = std::env::var("PATH").unwrap_or_default();
    for d in ["/usr/local/sbin", "/usr/sbin", "/sbin"] {
        if !std::env::split_paths(&path).any(|p| p == Path::new(d)) {
            path.push(':');
            path.push_str(d);
        }
    }
    path
}

fn on_path(path: &str, name: &str) -> bool {
    std::env::split_paths(path).any(|d| d.join(name).is_file())
}

/// A one-node cluster living in `dir`; dropping it stops the daemons it started (and only those),
/// when the test fails too.
struct Cluster {
    dir: PathBuf,
    path: String,
}

impl Cluster {
    fn script() -> PathBuf {
        root().join("scripts/slurm/local-cluster.sh")
    }

    /// A Slurm client command (or script) talking to this cluster.
    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.current_dir(&self.dir)
            .env("PATH", &self.path)
            .env("SLURM_CONF", self.dir.join("slurm.conf"));
        c
    }

    /// `scontrol show job -o ID`: one line per job (per task of an array).
    fn job(&self, id: &str) -> String {
        let o = self
            .command("scontrol")
            .args(["show", "job", "-o", id])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// The jobs, Slurm's own logs and the jobs' output, for a failure message.
    fn diagnostics(&self, jobs: &[&str]) -> String {
        let mut out = String::new();
        for id in jobs {
            out += &format!("----- scontrol show job {id}\n{}", self.job(id));
        }
        let mut files: Vec<PathBuf> = std::fs::read_dir(self.dir.join("out/slurm"))
            .map(|d| d.map(|e| e.unwrap().path()).collect())
            .unwrap_or_default();
        files.sort();
        for f in ["slurmctld.log", "slurmd.log", "munge/munged.log"] {
            files.push(self.dir.join(f));
        }
        for f in files {
            let t = std::fs::read_to_string(&f).unwrap_or_default();
            let tail: Vec<&str> = t.lines().rev().take(40).collect();
            out += &format!("----- {} (last 40 lines)\n", f.display());
            for l in tail.iter().rev() {
                out += l;
                out += "\n";
            }
        }
        out
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        match self
            .command(Self::script())
            .arg("stop")
            .arg(&self.dir)
            .output()
        {
            Ok(o) if o.status.success() => {}
            Ok(o) => eprintln!("local-cluster.sh stop failed: {}", text(&o)),
            Err(e) => eprintln!("local-cluster.sh stop: {e}"),
        }
    }
}

/// `JobState=…` of each line of `scontrol show job -o`.
fn states(show: &str) -> Vec<String> {
    show.lines()
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|f| f.strip_prefix("JobState="))
        })
        .map(str::to_string)
        .collect()
}

/// `FIELD=…` of each line of `scontrol show job -o`.
fn fields<'a>(show: &'a str, field: &str) -> Vec<&'a str> {
    let key = format!("{field}=");
    show.lines()
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|f| f.strip_prefix(key.as_str()))
        })
        .collect()
}

#[test]
fn array_shards_merged_after_the_array_equal_one_run() {
    let t0 = Instant::now();
    let path = search_path();
    for tool in [
        "munged",
        "slurmctld",
        "slurmd",
        "sbatch",
        "scontrol",
        "sinfo",
    ] {
        if !on_path(&path, tool) {
            return skip(&format!(
                "Slurm is not installed: no `{tool}` on PATH (apt-get install slurm-wlm munge)"
            ));
        }
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return skip("a local Slurm cluster needs root (slurmd runs the jobs)");
    }

    let dir = tmpdir("slurm");
    let cluster = Cluster {
        dir: dir.to_path_buf(),
        path,
    };
    let o = cluster
        .command(Cluster::script())
        .arg("start")
        .arg(&dir)
        .output()
        .unwrap();
    if !o.status.success() {
        return skip(&format!(
            "the local Slurm cluster did not start:\n{}",
            text(&o)
        ));
    }
    let up = t0.elapsed();

    // data/jobs/ur5.toml (10⁶ Sobol configurations, the voxel, singularity and slice maps) with
    // its mechanism found from here.
    let job = dir.join("ur5.toml");
    let builtin = std::fs::read_to_string(root().join("data/jobs/ur5.toml")).unwrap();
    let mech = "mechanism = \"../robots/ur5.toml\"";
    assert!(builtin.contains(mech) && builtin.contains("count = 1000000"));
    let mech_abs = format!("mechanism = {:?}", s(&root().join("data/robots/ur5.toml")));
    std::fs::write(&job, builtin.replace(mech, &mech_abs)).unwrap();

    let merged = dir.join("out/ur5.mcap");
    let o = cluster
        .command(root().join("scripts/slurm/submit.sh"))
        .args(["--wsmap", env!("CARGO_BIN_EXE_wsmap"), "--cpus", "1"])
        .args([s(&job), &SHARDS.to_string(), s(&merged)])
        .output()
        .unwrap();
    assert!(o.status.success(), "submit.sh failed: {}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let id = |key: &str| -> String {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key} in submit.sh's output: {}", text(&o)))
            .to_string()
    };
    let (array, merge) = (id("array_job="), id("merge_job="));
    let submitted = t0.elapsed();

    // The same job on one machine, while Slurm runs it.
    let single = dir.join("single.mcap");
    let solo = std::thread::spawn({
        let (job, single) = (job.clone(), single.clone());
        move || {
            wsmap(&[
                "run",
                s(&job),
                "-o",
                s(&single),
                "--threads",
                "2",
                "--quiet",
            ])
        }
    });

    let deadline = Instant::now() + TIMEOUT;
    let merge_state = loop {
        let state = states(&cluster.job(&merge)).pop().unwrap_or_default();
        match state.as_str() {
            "PENDING" | "CONFIGURING" | "RUNNING" | "COMPLETING" | "SUSPENDED" | "" => {}
            _ => break state,
        }
        if Instant::now() > deadline {
            break format!("{state} after {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let finished = t0.elapsed();
    say(&format!(
        "slurm: cluster up in {:.1} s, the array and the merge job submitted at {:.1} s, the merge job {merge_state} at {:.1} s",
        up.as_secs_f64(),
        submitted.as_secs_f64(),
        finished.as_secs_f64()
    ));
    let array_show = cluster.job(&array);
    let merge_show = cluster.job(&merge);
    let why = || cluster.diagnostics(&[&array, &merge]);
    let tasks = states(&array_show);
    assert!(
        tasks.len() == SHARDS && tasks.iter().all(|t| t == "COMPLETED"),
        "array job {array}: tasks {tasks:?}, want {SHARDS} COMPLETED\n{}",
        why()
    );
    // The merge job started once every task had ended (ISO times compare as text).
    let ends = fields(&array_show, "EndTime");
    let start = fields(&merge_show, "StartTime").pop().unwrap_or_default();
    assert!(
        ends.iter().all(|e| *e <= start),
        "merge job started at {start}, before the array's tasks ended ({ends:?})\n{}",
        why()
    );
    // One shard per task under the names wsmap gives shards, each a quarter of the rows.
    for k in 0..SHARDS {
        let shard = dir.join(format!("out/ur5.shard-{k}-of-{SHARDS}.mcap"));
        let o = wsmap(&["inspect", s(&shard)]);
        assert!(o.status.success(), "{}\n{}", text(&o), why());
        let t = text(&o);
        assert!(
            t.contains("configurations             250000"),
            "{}: {t}",
            shard.display()
        );
    }
    let log = std::fs::read_to_string(dir.join(format!("out/slurm/ur5-merge-{merge}.out")))
        .unwrap_or_default();
    assert!(
        log.contains(&format!("{SHARDS} of {SHARDS} shards")),
        "the merge job did not find the {SHARDS} shards: {log}\n{}",
        why()
    );
    assert!(
        merge_state == "COMPLETED",
        "merge job {merge}: {merge_state} ({log})\n{}",
        why()
    );

    let o = solo.join().unwrap();
    assert!(o.status.success(), "single run: {}", text(&o));
    let (want, got) = (messages(&single), messages(&merged));
    assert!(want.len() >= 4, "{} messages", want.len());
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        assert!(
            w == g,
            "message {i}: the merged file has {} ({} bytes), the single run {} ({} bytes)",
            g.0,
            g.1.len(),
            w.0,
            w.1.len()
        );
    }
    assert_eq!(got.len(), want.len(), "message count: merged vs single run");
    say(&format!(
        "slurm: the merged file equals the single run ({} messages), at {:.1} s",
        got.len(),
        t0.elapsed().as_secs_f64()
    ));
}
