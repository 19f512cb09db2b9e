//! `wsmap sweep SWEEP --bench`: the sweep's throughput — designs × configurations per second at
//! a fixed prefix per design — beside the rate of a map job over the same number of
//! configurations (the sweep's job on its base mechanism, written to a scratch file) in the
//! same process, and the cost of building one design's model (mechanism text with the
//! parameters set → parsed, checked model → the engine's prepared job).

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use crate::designs::Designs;
use crate::run::{Context, SweepOptions};
use crate::spec::Sweep;
use crate::SweepError;

/// Runs of each measurement (the median is reported).
pub const REPEATS: usize = 5;

/// What [`bench`] measured.
#[derive(Clone, Debug)]
pub struct SweepBench {
    pub designs: u64,
    pub configurations_per_design: u64,
    /// The whole sweep loop: build, evaluate, aggregate every design.
    pub sweep_seconds: f64,
    /// Building the designs' models alone (the same designs, built again).
    pub build_seconds: f64,
    /// The map job over `designs × configurations_per_design` configurations of the base
    /// mechanism, end to end (`wsmap run`'s work, MCAP written).
    pub map_configurations: u64,
    pub map_seconds: f64,
}

impl SweepBench {
    /// Designs × configurations per second.
    pub fn sweep_rate(&self) -> f64 {
        (self.designs * self.configurations_per_design) as f64 / self.sweep_seconds.max(1e-12)
    }
    pub fn map_rate(&self) -> f64 {
        self.map_configurations as f64 / self.map_seconds.max(1e-12)
    }
    pub fn build_seconds_per_design(&self) -> f64 {
        self.build_seconds / self.designs.max(1) as f64
    }
}

/// Evaluates the first `designs` designs of `sweep` (or all, if fewer) on `configurations`
/// configurations each, then times their model building alone, then runs the map job over as
/// many configurations (its MCAP file in `scratch`, removed).
pub fn bench(
    sweep: &Sweep,
    opts: &SweepOptions,
    configurations: u64,
    designs: u64,
    scratch: &Path,
) -> Result<SweepBench, SweepError> {
    let stop = AtomicBool::new(false);
    let all = Designs::new(sweep)?;
    let n = designs.min(all.len()).max(1);
    let ctx = Context::new(sweep, opts)?;
    let todo: Vec<u64> = (0..n).collect();
    // Warm-up: one design (page faults, thread start-up, first-use tables).
    ctx.evaluate(&all, 0, 0, Some(configurations.min(1000)), &stop)?;
    // Each measurement REPEATS times, the median kept (the machine may be shared), the three
    // taken in turn so that a drift of the machine's speed touches all alike.
    let mut sweep_s = Vec::new();
    let mut build_s = Vec::new();
    let mut map_s = Vec::new();
    let mut evaluated = 0;
    let mut map_configurations = 0;
    let mut job = sweep.job.clone();
    job.maps.slices.clear();
    let out = scratch.join(format!("wsmap-sweep-bench-{}.mcap", std::process::id()));
    let run = wsmap_engine::RunOptions {
        output: Some(out.clone()),
        threads: opts.threads,
        yes_large: true,
        ..wsmap_engine::RunOptions::default()
    };
    for _ in 0..REPEATS {
        let t0 = Instant::now();
        // As `wsmap sweep` evaluates a stage (several short designs at once).
        let rows =
            ctx.evaluate_many(&all, &todo, 0, Some(configurations), &stop, &mut |_, _| {})?;
        sweep_s.push(t0.elapsed().as_secs_f64());
        for r in rows.iter().flatten() {
            let c = r.indices.get("configurations").copied().unwrap_or(0.0);
            evaluated = evaluated.max(c as u64);
        }
        let t1 = Instant::now();
        for d in 0..n {
            if let Ok(values) = all.design(d, &sweep.parameters) {
                let _ = std::hint::black_box(ctx.build(&values)?);
            }
        }
        build_s.push(t1.elapsed().as_secs_f64());
        job.sampler.count = Some(n * evaluated.max(1));
        let r = wsmap_engine::run_job(
            &job,
            &sweep.job_file,
            &sweep.job_text,
            &run,
            &stop,
            &mut |_, _| {},
        );
        let _ = std::fs::remove_file(&out);
        let r = r.map_err(SweepError::Engine)?;
        map_configurations = r.evaluated;
        map_s.push(r.seconds);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (sweep_seconds, build_seconds, map_seconds) =
        (median(sweep_s), median(build_s), median(map_s));
    Ok(SweepBench {
        designs: n,
        configurations_per_design: evaluated,
        sweep_seconds,
        build_seconds,
        map_configurations,
        map_seconds,
    })
}
