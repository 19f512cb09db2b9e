//! `wsmap run [JOB.toml] [-o OUT.mcap]`: the batch map job.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use wsmap_engine::{run_job, EngineError, Job, RunOptions};

use crate::output::{counted, program, shell_word};
use crate::CliError;

/// The built-in example: `data/jobs/ur5.toml` with the UR5 model, compiled in.
const BUILTIN_JOB: &str = include_str!("../../../data/jobs/ur5.toml");
const BUILTIN_MECHANISM: &str = include_str!("../../../data/robots/ur5.toml");

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Job file (TOML; see docs/jobs.md). Without one, runs the built-in UR5 example.
    pub job: Option<PathBuf>,
    /// Output MCAP file (default: the job's `output.path`, else wsmap-out/<job>.mcap).
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
    /// Also write every configuration's record (columnar batches).
    #[arg(long)]
    pub raw: bool,
    /// SVD backend (overrides the job's `svd`).
    #[arg(long)]
    pub svd: Option<String>,
    /// Worker threads (0: all cores; overrides the job's `threads`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Evaluate only shard K of N (`K/N`, 0-based); gives exactly the full run's rows for it.
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(u64, u64)>,
    /// Confirm a run larger than the sampler's limit.
    #[arg(long)]
    pub yes_large: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

fn parse_shard(s: &str) -> Result<(u64, u64), String> {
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

static STOP: AtomicBool = AtomicBool::new(false);

pub fn run(args: &RunArgs) -> Result<(), CliError> {
    let (job, job_file, text, builtin) = match &args.job {
        Some(p) => {
            let (job, text) = Job::load(p)?;
            (job, p.clone(), text, false)
        }
        None => {
            let file = Path::new("data/jobs/ur5.toml");
            (
                Job::from_str(BUILTIN_JOB, file)?,
                file.to_path_buf(),
                BUILTIN_JOB.to_string(),
                true,
            )
        }
    };
    // A backend named on the command line is checked here, so that the error names the flag
    // (the engine's own check reports the job file's `svd` field).
    if let Some(name) = &args.svd {
        wsmap_svd::resolve(name).map_err(|e| CliError::Usage(format!("--svd {name}: {e}")))?;
    }
    let opts = RunOptions {
        output: args.out.clone(),
        raw: args.raw,
        svd: args.svd.clone(),
        threads: args.threads,
        shard: args.shard,
        yes_large: args.yes_large,
        mechanism_text: builtin.then_some(BUILTIN_MECHANISM),
        arch: None,
    };
    // Ctrl-C: stop claiming chunks and finish a valid file marked incomplete.
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nwsmap: interrupted: finishing the file (Ctrl-C again to abort)");
    });
    if builtin && !args.quiet {
        eprintln!("wsmap: no job given: running the built-in example (UR5, 1,000,000 Sobol configurations)");
    }
    let mut progress = Progress::new(args.quiet);
    let report = run_job(&job, &job_file, &text, &opts, &STOP, &mut |done, total| {
        progress.update(done, total)
    })?;
    progress.finish();
    print_report(&report);
    if !report.complete {
        return Err(CliError::Interrupted(report.path));
    }
    Ok(())
}

fn print_report(r: &wsmap_engine::RunReport) {
    // A closed stdout (e.g. `| head`) must not turn into a panic: ignore write errors.
    let mut out = std::io::stdout().lock();
    let s = &r.summary;
    let get = |k: &str| s.get(k).map(String::as_str).unwrap_or("-");
    let _ = writeln!(
        out,
        "wsmap: {} in {:.2} s ({:.0} configurations/s, {})",
        counted(r.evaluated, "configuration", "configurations"),
        r.seconds,
        r.rate(),
        counted(get("threads"), "thread", "threads")
    );
    let _ = writeln!(out, "  fraction singular   {}", get("fraction_singular"));
    let _ = writeln!(out, "  fraction unstable   {}", get("fraction_unstable"));
    let _ = writeln!(
        out,
        "  singularity types   I: {}  II: {}  III: {}",
        get("type_i"),
        get("type_ii"),
        get("type_iii")
    );
    let _ = writeln!(
        out,
        "  mean / max w        {} / {}",
        get("mean_yoshikawa"),
        get("max_yoshikawa")
    );
    let _ = writeln!(out, "  GCI (mean 1/κ)      {}", get("gci"));
    if let Some(v) = s.get("workspace_volume") {
        let _ = writeln!(
            out,
            "  workspace volume    {v} m³ ({} voxels of {} m)",
            get("voxels"),
            get("voxel_resolution")
        );
    }
    if let Some(b) = s
        .get("peak_memory_bytes")
        .and_then(|b| b.parse::<f64>().ok())
    {
        let _ = writeln!(out, "  peak memory         {:.1} MiB", b / (1 << 20) as f64);
    }
    if let Some(e) = s.get("first_error") {
        let _ = writeln!(
            out,
            "  skipped             {} (first: {e})",
            counted(get("invalid"), "configuration", "configurations")
        );
    }
    let _ = writeln!(
        out,
        "wrote {}{}",
        r.path.display(),
        if r.complete { "" } else { " (incomplete)" }
    );
    // The commands as this program was invoked: `wsmap` need not be on PATH.
    let path = shell_word(&r.path.to_string_lossy());
    let _ = writeln!(
        out,
        "  open it in Foxglove, `{} inspect {path}`, or `python3 scripts/read_wsmap.py {path}`",
        program()
    );
}

/// A progress bar on a terminal, plain lines otherwise.
struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    last: Instant,
    started: Instant,
}

impl Progress {
    fn new(quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = (!quiet && tty).then(|| {
            let b = ProgressBar::new(0);
            b.set_style(
                ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} configurations  {per_sec}  ETA {eta}",
                )
                .expect("valid template"),
            );
            b
        });
        Self {
            bar,
            plain: !quiet && !tty,
            last: Instant::now(),
            started: Instant::now(),
        }
    }

    fn update(&mut self, done: u64, total: u64) {
        if let Some(b) = &self.bar {
            b.set_length(total);
            b.set_position(done);
        } else if self.plain && (self.last.elapsed() >= Duration::from_secs(2) || done == total) {
            self.last = Instant::now();
            let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            eprintln!(
                "wsmap: {done}/{total} configurations ({:.0}%, {rate:.0}/s)",
                100.0 * done as f64 / total.max(1) as f64
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl From<EngineError> for CliError {
    fn from(e: EngineError) -> Self {
        CliError::Engine(e)
    }
}
