//! `wsmap run [JOB.toml] [-o OUT.mcap]`: the batch map job.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use wsmap_engine::{run_job, EngineError, Job, RunOptions};

use crate::output::{counted, program, shell_word};
use crate::shard::ShardArg;
use crate::CliError;

pub(crate) use wsmap_engine::builtin::{JOB as BUILTIN_JOB, MECHANISM as BUILTIN_MECHANISM};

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
    /// Evaluate only shard K of N (`K/N`, 0-based; gives exactly the full run's rows for it),
    /// or `auto`: K and N from a Slurm job array or a Kubernetes Indexed Job. Without `-o` the
    /// output name gets `.shard-K-of-N`.
    #[arg(long, value_parser = crate::shard::parse)]
    pub shard: Option<ShardArg>,
    /// The shard count for `--shard auto` under a Kubernetes Indexed Job (else `WSMAP_SHARDS`).
    #[arg(long)]
    pub shards: Option<u64>,
    /// Confirm a run larger than the sampler's limit.
    #[arg(long)]
    pub yes_large: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

pub(crate) static STOP: AtomicBool = AtomicBool::new(false);
/// The first stopping signal's number (0: none).
pub(crate) static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// SIGINT (Ctrl-C), SIGTERM (what Slurm and Kubernetes send at a time limit or preemption)
/// and SIGHUP stop claiming chunks; the run finishes a valid file marked incomplete and exits
/// with 128 + the signal's number. A second signal ends the process at once (its temporary
/// file is then left, and removed by the next run writing the same path on this host).
pub(crate) fn watch_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    std::thread::spawn(move || {
        for sig in signals.forever() {
            if STOP.swap(true, Ordering::SeqCst) {
                std::process::exit(128 + sig);
            }
            SIGNAL.store(sig, Ordering::SeqCst);
            let _ = writeln!(
                std::io::stderr(),
                "\nwsmap: {}: finishing the file (again to abort)",
                signal_name(sig)
            );
        }
    });
}

pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        signal_hook::consts::SIGINT => "interrupted (SIGINT)",
        signal_hook::consts::SIGTERM => "terminated (SIGTERM)",
        signal_hook::consts::SIGHUP => "hung up (SIGHUP)",
        _ => "stopped by a signal",
    }
}

pub fn run(args: &RunArgs) -> Result<(), CliError> {
    let (job, job_file, text, builtin) = match &args.job {
        Some(p) => {
            let (job, text) = Job::load(p)?;
            (job, p.clone(), text, false)
        }
        None => {
            let file = Path::new(wsmap_engine::builtin::JOB_FILE);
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
    let shard = match args.shard {
        Some(a) => Some(crate::shard::resolve(a, args.shards, &|k| {
            std::env::var(k).ok()
        })?),
        None => None,
    };
    // Shards written side by side: the job's output name with the shard in it.
    let output = match (&args.out, shard) {
        (Some(p), _) => Some(p.clone()),
        (None, Some(s)) => Some(crate::shard::shard_path(
            &wsmap_engine::run::default_output(&job, &job_file),
            s,
        )),
        (None, None) => None,
    };
    let opts = RunOptions {
        output,
        raw: args.raw,
        svd: args.svd.clone(),
        threads: args.threads,
        shard,
        yes_large: args.yes_large,
        mechanism_text: builtin.then_some(BUILTIN_MECHANISM),
        arch: None,
    };
    watch_signals();
    // A bad thread count is refused before the built-in example announces itself.
    wsmap_engine::run::resolve_threads(&job_file, opts.threads, job.threads)
        .map_err(CliError::Engine)?;
    if builtin && !args.quiet {
        errln!("wsmap: no job given: running the built-in example (UR5, 1,000,000 Sobol configurations)");
    }
    let mut progress = Progress::new(args.quiet);
    let report = run_job(&job, &job_file, &text, &opts, &STOP, &mut |done, total| {
        progress.update(done, total)
    })?;
    progress.finish();
    print_report(&report)?;
    if !report.complete {
        return Err(CliError::Interrupted {
            path: report.path,
            signal: SIGNAL.load(Ordering::SeqCst),
        });
    }
    Ok(())
}

fn print_report(r: &wsmap_engine::RunReport) -> Result<(), CliError> {
    // The file is written; a report that cannot be printed (stdout on a full disk) is still
    // an error (exit 1), and a closed pipe ends quietly (see main).
    let s = &r.summary;
    let get = |k: &str| s.get(k).map(String::as_str).unwrap_or("-");
    outln!(
        "wsmap: {} in {:.2} s ({:.0} configurations/s, {})",
        counted(r.evaluated, "configuration", "configurations"),
        r.seconds,
        r.rate(),
        counted(get("threads"), "thread", "threads")
    );
    outln!("  fraction singular   {}", get("fraction_singular"));
    outln!("  fraction unstable   {}", get("fraction_unstable"));
    if let Some(near) = s.get("fraction_near_singular") {
        outln!("  near-singular       {near} (1/κ below the job's maps.near_singular)");
    }
    outln!(
        "  singularity types   I: {}  II: {}  III: {}",
        get("type_i"),
        get("type_ii"),
        get("type_iii")
    );
    outln!(
        "  mean / max w        {} / {}",
        get("mean_yoshikawa"),
        get("max_yoshikawa")
    );
    outln!("  GCI (mean 1/κ)      {}", get("gci"));
    if let Some(v) = s.get("workspace_volume") {
        outln!(
            "  workspace volume    {v} m³ ({} voxels of {} m)",
            get("voxels"),
            get("voxel_resolution")
        );
    }
    if let Some(b) = s
        .get("peak_memory_bytes")
        .and_then(|b| b.parse::<f64>().ok())
    {
        outln!("  peak memory         {:.1} MiB", b / (1 << 20) as f64);
    }
    if let Some(e) = s.get("first_error") {
        outln!(
            "  skipped             {} (first: {e})",
            counted(get("invalid"), "configuration", "configurations")
        );
    }
    outln!(
        "wrote {}{}",
        r.path.display(),
        if r.complete { "" } else { " (incomplete)" }
    );
    // The commands as this program was invoked: `wsmap` need not be on PATH.
    let path = shell_word(&r.path.to_string_lossy());
    outln!(
        "  open it in Foxglove, `{} inspect {path}`, or `python3 scripts/read_wsmap.py {path}`",
        program()
    );
    Ok(())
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
            errln!(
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
