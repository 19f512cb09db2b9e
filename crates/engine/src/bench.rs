//! `wsmap bench`: throughput of a map job, and the share of its time spent outside the SVD.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use faer::Mat;
use wsmap_mechanism::{Mechanism, Structure};
use wsmap_svd::{SvdWorkspace, Vectors};

use crate::chunk::{ChunkBuf, Worker};
use crate::job::Job;
use crate::run::{prepare, run_job, RunOptions};
use crate::EngineError;

/// One measured configuration of the map job.
#[derive(Clone, Debug)]
pub struct ThroughputRow {
    pub threads: usize,
    pub raw: bool,
    pub configurations: u64,
    pub seconds: f64,
}

impl ThroughputRow {
    pub fn rate(&self) -> f64 {
        self.configurations as f64 / self.seconds
    }
}

/// Run `job` end to end (MCAP written to `scratch_dir`, then removed) for each thread count,
/// maps only and with raw records.
pub fn throughput(
    job: &Job,
    job_file: &Path,
    job_text: &str,
    base: &RunOptions,
    threads: &[usize],
    scratch_dir: &Path,
) -> Result<Vec<ThroughputRow>, EngineError> {
    let stop = AtomicBool::new(false);
    let mut rows = Vec::new();
    for raw in [false, true] {
        for &t in threads {
            let out = scratch_dir.join(format!("bench-{t}-{raw}.mcap"));
            let opts = RunOptions {
                output: Some(out.clone()),
                raw,
                threads: Some(t),
                ..base.clone()
            };
            let r = run_job(job, job_file, job_text, &opts, &stop, &mut |_, _| {})?;
            let _ = std::fs::remove_file(&out);
            rows.push(ThroughputRow {
                threads: t,
                raw,
                configurations: r.evaluated,
                seconds: r.seconds,
            });
        }
    }
    Ok(rows)
}

/// Time split of the per-configuration work on one thread.
#[derive(Clone, Debug)]
pub struct SvdShare {
    pub configurations: usize,
    /// Whole evaluation (sampling, kinematics, analysis, measures) per configuration.
    pub total_ns: f64,
    /// The SVD calls alone on the same matrices.
    pub svd_ns: f64,
}

impl SvdShare {
    pub fn outside_fraction(&self) -> f64 {
        1.0 - self.svd_ns / self.total_ns
    }
}

/// Measure, on one thread, the time per configuration of the evaluation and of the SVD it
/// does, on the same `n` configurations. Serial arms only (their fast path does one SVD per
/// configuration, of `J_T` with the task rows): `None` for other structures.
pub fn svd_share(
    job: &Job,
    job_file: &Path,
    base: &RunOptions,
    n: usize,
) -> Result<Option<SvdShare>, EngineError> {
    let prep = prepare(job, job_file, base)?;
    let model: &dyn Mechanism = &*prep.loaded.model;
    if model.structure() != Structure::Serial || prep.analyzer.settings().weighting.velocity_limits
    {
        return Ok(None);
    }
    let n = n.min(prep.sampler.len() as usize).max(1);
    let m = prep.analyzer.task_dim();
    let dq = prep.sampler.dim();
    let mut worker = Worker::new(prep.evaluator());
    let mut buf = ChunkBuf::new(n, dq, m);
    worker.run_chunk(&prep.sampler, 0, 0, n, &mut buf); // warm-up

    // The same matrices: selected (weighted) task rows of J_T, padded to at least m columns.
    let task = &prep.analyzer.settings().task;
    let cols = buf.dim_q.max(m);
    let mut mats = Vec::with_capacity(n);
    let mut data = model.new_data();
    for i in 0..n {
        if model.compute(buf.q(i), &mut data).is_err() {
            continue;
        }
        let jt = &data.jt;
        mats.push(Mat::from_fn(m, cols, |r, c| {
            if c < jt.ncols() {
                task.weights[r] * jt[(task.rows[r], c)]
            } else {
                0.0
            }
        }));
    }
    let mut ws = SvdWorkspace::for_backend(prep.svd, &[(m, cols, Vectors::None, Vectors::None)]);
    let mut s = vec![0.0; m];
    let mut batch = if worker.is_batched() {
        prep.batch
            .as_ref()
            .and_then(|b| b.workspace(m, cols, false).ok())
    } else {
        None
    };
    // Alternate the two measurements and keep each one's best: the machine is shared.
    let (mut total, mut svd) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..5 {
        let t0 = Instant::now();
        worker.run_chunk(&prep.sampler, 0, 0, n, &mut buf);
        total = total.min(t0.elapsed().as_secs_f64());
        let t1 = Instant::now();
        match &mut batch {
            // The batched kernel on the same matrices, lanes filled as the worker fills them.
            Some(bw) => {
                let lanes = bw.lanes();
                for group in mats.chunks(lanes) {
                    let input = bw.input_mut();
                    for (l, a) in group.iter().enumerate() {
                        for r in 0..m {
                            for c in 0..cols {
                                input[(r * cols + c) * lanes + l] = a[(r, c)];
                            }
                        }
                    }
                    let _ = bw.run(group.len());
                }
            }
            None => {
                for a in &mats {
                    let _ = prep.svd.singular_values(a.as_ref(), &mut s, ws.stack());
                }
            }
        }
        svd = svd.min(t1.elapsed().as_secs_f64());
    }
    Ok(Some(SvdShare {
        configurations: n,
        total_ns: total * 1e9 / n as f64,
        svd_ns: svd * 1e9 / mats.len().max(1) as f64,
    }))
}
