//! Parallel evaluation in chunks with an ordered consumer.
//!
//! Workers (the calling thread and a rayon pool of helpers, one [`Worker`] per thread, created
//! once) claim chunk numbers from an atomic counter and fill recycled [`ChunkBuf`]s; the
//! calling thread puts them back in order and hands each to `consume` between its own chunks.
//! A fixed pool of buffers bounds memory (and gives back-pressure): a worker claims a chunk
//! only after it holds a free buffer, so the chunk the consumer waits for is always being
//! computed and the pipeline cannot deadlock.

use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Mutex};

use wsmap_sampler::Sampler;

use crate::chunk::{ChunkBuf, Evaluator, Worker};

/// How a run is cut up.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Configuration indices to evaluate (a shard, or everything).
    pub range: Range<u64>,
    pub chunk_size: usize,
    pub threads: usize,
    /// Buffers in flight (≥ threads + 1).
    pub buffers: usize,
    /// Chunks are cut on the grid of multiples of `chunk_size` (global indices), not from
    /// `range.start`: a shard's chunks are then the run's (its edges excepted), which lets
    /// `wsmap merge` copy its raw records verbatim.
    pub on_grid: bool,
}

impl Plan {
    pub fn new(range: Range<u64>, chunk_size: usize, threads: usize) -> Self {
        let threads = threads.max(1);
        Self {
            range,
            chunk_size: chunk_size.max(1),
            threads,
            buffers: 4 * threads,
            on_grid: false,
        }
    }

    /// A plan whose chunks lie on the job's chunk grid (see [`Plan::on_grid`]).
    pub fn on_grid(range: Range<u64>, chunk_size: usize, threads: usize) -> Self {
        Self {
            on_grid: true,
            ..Self::new(range, chunk_size, threads)
        }
    }

    /// Where chunk 0 would start: `range.start`, or the grid line at or before it.
    fn origin(&self) -> u64 {
        if self.on_grid {
            self.range.start - self.range.start % self.chunk_size as u64
        } else {
            self.range.start
        }
    }

    pub fn chunks(&self) -> u64 {
        if self.range.is_empty() {
            return 0;
        }
        (self.range.end - self.origin()).div_ceil(self.chunk_size as u64)
    }

    fn chunk(&self, seq: u64) -> (u64, usize) {
        let cs = self.chunk_size as u64;
        let start = (self.origin() + seq * cs).max(self.range.start);
        let end = (self.origin() + (seq + 1) * cs).min(self.range.end);
        (start, (end - start) as usize)
    }
}

/// Outcome of [`run`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Chunks consumed, in order: the run covered `[range.start, range.start + covered)`.
    pub chunks: u64,
    pub covered: u64,
    /// False when stopped early (`stop` set) or by a consumer error.
    pub complete: bool,
}

/// Stack of each helper worker thread.
const WORKER_STACK: usize = 8 << 20;

/// The worker threads could not be started (e.g. a process or memory limit).
#[derive(Debug)]
pub struct ThreadsUnavailable {
    pub threads: usize,
    pub source: rayon::ThreadPoolBuildError,
}

impl From<ThreadsUnavailable> for crate::EngineError {
    fn from(e: ThreadsUnavailable) -> Self {
        crate::EngineError::Resources(format!(
            "cannot start {} worker threads: {} (ask for fewer with --threads)",
            e.threads, e.source
        ))
    }
}

/// A pool of `threads` worker threads with the main thread's 8 MiB stack, not a spawned
/// thread's 2 MiB: unoptimised (dev) builds of the 8-lane kernels need more than 2 MiB.
/// Untouched pages cost nothing.
pub(crate) fn worker_pool(threads: usize) -> Result<rayon::ThreadPool, ThreadsUnavailable> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("wsmap-worker-{}", i + 1))
        .stack_size(WORKER_STACK)
        .build()
        .map_err(|source| ThreadsUnavailable { threads, source })
}

/// Evaluate `plan.range` of `sampler`, calling `consume` for each chunk in index order.
/// Setting `stop` ends the run after the chunks already claimed; `consume`'s first error ends
/// it too and is returned.
pub fn run<E: From<ThreadsUnavailable>>(
    ev: Evaluator,
    sampler: &Sampler,
    plan: &Plan,
    stop: &AtomicBool,
    mut consume: impl FnMut(&ChunkBuf) -> Result<(), E>,
) -> Result<Progress, E> {
    let n_chunks = plan.chunks();
    let dim_q = sampler.dim();
    let m = ev.analyzer.task_dim();
    let (free_tx, free_rx) = mpsc::channel::<ChunkBuf>();
    for _ in 0..plan.buffers.max(plan.threads + 1) {
        free_tx
            .send(ChunkBuf::new(plan.chunk_size, dim_q, m))
            .expect("receiver alive");
    }
    let free_rx = Mutex::new(free_rx);
    let (done_tx, done_rx) = mpsc::channel::<ChunkBuf>();
    let next = AtomicU64::new(0);
    // The calling thread is one of the `threads` workers (and the consumer), so the run uses
    // exactly `threads` threads: a separate consumer thread had been a third runnable thread
    // on two cores, preempting the workers thousands of times per run.
    let helpers = plan.threads - 1;
    let pool = if helpers > 0 {
        Some(worker_pool(helpers).map_err(|e| ThreadsUnavailable {
            threads: plan.threads,
            ..e
        })?)
    } else {
        None
    };

    let mut progress = Progress {
        chunks: 0,
        covered: 0,
        complete: false,
    };
    let mut failure = None;
    std::thread::scope(|scope| {
        let (free_rx, next) = (&free_rx, &next);
        if let Some(pool) = pool {
            let done_tx_helpers = done_tx.clone();
            scope.spawn(move || {
                pool.scope(|ps| {
                    for _ in 0..helpers {
                        let done_tx = done_tx_helpers.clone();
                        ps.spawn(move |_| {
                            let mut worker = Worker::new(ev);
                            loop {
                                if stop.load(Ordering::Relaxed) {
                                    break;
                                }
                                let Ok(mut buf) = free_rx.lock().expect("no poisoned lock").recv()
                                else {
                                    break;
                                };
                                if !claim(next, plan, sampler, &mut worker, &mut buf) {
                                    break;
                                }
                                if done_tx.send(buf).is_err() {
                                    break;
                                }
                            }
                        });
                    }
                });
                drop(done_tx_helpers);
            });
        }
        drop(done_tx);

        let mut own = Worker::new(ev);
        let mut pending: BTreeMap<u64, ChunkBuf> = BTreeMap::new();
        let mut expected = 0u64;
        let mut claiming = true;
        loop {
            while let Ok(buf) = done_rx.try_recv() {
                pending.insert(buf.seq, buf);
            }
            while let Some(buf) = pending.remove(&expected) {
                if failure.is_none() {
                    match consume(&buf) {
                        Ok(()) => {
                            progress.chunks += 1;
                            progress.covered += buf.count as u64;
                        }
                        Err(e) => {
                            failure = Some(e);
                            stop.store(true, Ordering::Relaxed);
                        }
                    }
                }
                expected += 1;
                // The free channel outlives the helpers: a send can only fail after they stop.
                let _ = free_tx.send(buf);
            }
            if expected == n_chunks {
                break;
            }
            claiming &= !stop.load(Ordering::Relaxed);
            // Compute a chunk here when a buffer is free. `try_lock`: a helper waiting for a
            // buffer holds the lock, and only this thread can free one.
            if claiming {
                let free = free_rx.try_lock().ok().and_then(|rx| rx.try_recv().ok());
                if let Some(mut buf) = free {
                    if claim(next, plan, sampler, &mut own, &mut buf) {
                        pending.insert(buf.seq, buf);
                        continue;
                    }
                    claiming = false;
                    let _ = free_tx.send(buf);
                }
            }
            // Nothing to compute: wait for a helper's chunk. The chunk `expected` is always
            // claimed by a helper at this point (this thread's own are already pending), so
            // it arrives, or the helpers have stopped and the channel closes.
            match done_rx.recv() {
                Ok(buf) => {
                    pending.insert(buf.seq, buf);
                }
                Err(_) => break,
            }
        }
        drop(free_tx);
    });
    if let Some(e) = failure {
        return Err(e);
    }
    progress.complete = progress.chunks == n_chunks;
    Ok(progress)
}

/// Claims the next chunk number and computes that chunk into `buf`; false when every chunk
/// is claimed.
fn claim(
    next: &AtomicU64,
    plan: &Plan,
    sampler: &Sampler,
    worker: &mut Worker,
    buf: &mut ChunkBuf,
) -> bool {
    let seq = next.fetch_add(1, Ordering::Relaxed);
    if seq >= plan.chunks() {
        return false;
    }
    let (start, count) = plan.chunk(seq);
    worker.run_chunk(sampler, seq, start, count, buf);
    true
}
