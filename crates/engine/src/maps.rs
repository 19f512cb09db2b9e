//! Map aggregation, done by one consumer in configuration-index order so that floating sums
//! (and so every number written) are the same for any thread count.

use crate::chunk::{flag, ChunkBuf, EvalError};
use crate::exact::{BucketSum, ExactSum};
pub use crate::voxels::{Sample, VoxelStats, VoxelTable};
use wsmap_analysis::Measure;
use wsmap_simd::Arch;

/// Cartesian voxel map of the task-frame position.
#[derive(Clone, Debug)]
pub struct VoxelMap {
    pub resolution: f64,
    pub cells: VoxelTable,
    /// The current chunk's samples, reused.
    batch: Vec<Sample>,
    /// The current chunk's keys, reused.
    keys: Vec<[i64; 3]>,
    /// Instruction set of the key pass.
    arch: Arch,
}

impl VoxelMap {
    pub fn new(resolution: f64) -> Self {
        Self {
            resolution,
            cells: VoxelTable::new(),
            batch: Vec::new(),
            keys: Vec::new(),
            arch: Arch::detect(),
        }
    }

    pub fn key(&self, p: [f64; 3]) -> [i64; 3] {
        let mut k = [0; 3];
        keys_body(&p, self.resolution, &mut k);
        k
    }

    /// [`VoxelMap::key`] of every position, into `self.keys`.
    fn fill_keys(&mut self, positions: &[[f64; 3]]) {
        self.keys.clear();
        self.keys.resize(positions.len(), [0; 3]);
        let (res, out) = (self.resolution, self.keys.as_flattened_mut());
        let pos = positions.as_flattened();
        // One vector loop over the chunk (division, floor and conversion per lane); the
        // scalar floor's branch on the sign of the fraction mispredicts for half the keys.
        self.arch.vectorize(
            #[inline(always)]
            || keys_body(pos, res, out),
        )
    }

    /// Centre of a voxel.
    pub fn centre(&self, k: [i64; 3]) -> [f64; 3] {
        k.map(|i| (i as f64 + 0.5) * self.resolution)
    }

    /// Cells sorted by key (a deterministic output order).
    pub fn sorted(&self) -> Vec<([i64; 3], VoxelStats)> {
        let mut v: Vec<_> = self.cells.iter().collect();
        v.sort_unstable_by_key(|(k, _)| *k);
        v
    }

    /// Occupied volume, m³.
    pub fn volume(&self) -> f64 {
        self.cells.len() as f64 * self.resolution.powi(3)
    }
}

/// `⌊p / res⌋` for each value (`as` saturates and maps NaN to 0). Inlined into
/// [`VoxelMap::fill_keys`]' wide-vector entry points, `floor` is one instruction; on baseline
/// x86-64 it is a libm call, which only [`VoxelMap::key`] (one position) takes.
#[inline(always)]
fn keys_body(pos: &[f64], res: f64, out: &mut [i64]) {
    for (o, &x) in out.iter_mut().zip(pos) {
        *o = (x / res).floor() as i64;
    }
}

/// A configuration flagged singular or unstable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingularPoint {
    pub index: u64,
    pub position: [f64; 3],
    /// 1 = I, 2 = II, 3 = III.
    pub kind: u8,
}

/// A configuration whose ellipsoid is drawn (a decimated subset).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EllipsoidSample {
    pub index: u64,
    pub position: [f64; 3],
}

/// Whole-run indices. The sums are exact (order-independent): shards merge into the totals
/// of one run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Totals {
    pub evaluated: u64,
    pub invalid: u64,
    pub singular: u64,
    pub unstable: u64,
    pub type_i: u64,
    pub type_ii: u64,
    pub type_iii: u64,
    /// Valid, not singular, 1/κ below the job's `maps.near_singular`.
    pub near_singular: u64,
    pub finite_w: u64,
    pub sum_yoshikawa: ExactSum,
    pub max_yoshikawa: f64,
    pub sum_inv_condition: ExactSum,
}

impl Totals {
    /// The counts, in the order the shard state stores them.
    pub fn counts(&self) -> [u64; 9] {
        [
            self.evaluated,
            self.invalid,
            self.singular,
            self.unstable,
            self.type_i,
            self.type_ii,
            self.type_iii,
            self.near_singular,
            self.finite_w,
        ]
    }

    /// [`Self::counts`], to write.
    pub fn counts_mut(&mut self) -> [&mut u64; 9] {
        [
            &mut self.evaluated,
            &mut self.invalid,
            &mut self.singular,
            &mut self.unstable,
            &mut self.type_i,
            &mut self.type_ii,
            &mut self.type_iii,
            &mut self.near_singular,
            &mut self.finite_w,
        ]
    }

    /// Adds `other`'s configurations (a merge of two runs' totals).
    pub fn merge(&mut self, other: &Totals) {
        for (mine, theirs) in self.counts_mut().into_iter().zip(other.counts()) {
            *mine += theirs;
        }
        self.max_yoshikawa = self.max_yoshikawa.max(other.max_yoshikawa);
        self.sum_yoshikawa.add_sum(&other.sum_yoshikawa);
        self.sum_inv_condition.add_sum(&other.sum_inv_condition);
    }

    pub fn valid(&self) -> u64 {
        self.evaluated - self.invalid
    }
    pub fn mean_yoshikawa(&self) -> f64 {
        if self.finite_w == 0 {
            0.0
        } else {
            self.sum_yoshikawa.value() / self.finite_w as f64
        }
    }
    /// Global conditioning index over the sampled configurations: mean 1/κ (Gosselin &
    /// Angeles 1991, with the sampling measure in place of the workspace integral).
    pub fn gci(&self) -> f64 {
        if self.valid() == 0 {
            0.0
        } else {
            self.sum_inv_condition.value() / self.valid() as f64
        }
    }
}

/// Everything a run aggregates, fed chunk by chunk in order.
#[derive(Clone, Debug)]
pub struct Aggregate {
    pub voxels: Option<VoxelMap>,
    pub singular: Vec<SingularPoint>,
    pub max_singular: usize,
    /// Near-singular configurations (`kind` 0), the first `max_near` by index.
    pub near: Vec<SingularPoint>,
    pub max_near: usize,
    /// Bound on 1/κ of the near-singular class (0: off).
    pub near_threshold: f64,
    /// The fast fronts of the totals' exact sums, flushed at the end of every chunk.
    bucket_w: BucketSum,
    bucket_inv_k: BucketSum,
    pub ellipsoids: Vec<EllipsoidSample>,
    pub ellipsoid_stride: u64,
    pub max_ellipsoids: usize,
    pub totals: Totals,
    pub first_error: Option<(u64, EvalError)>,
}

impl Aggregate {
    pub fn new(
        voxel_resolution: Option<f64>,
        max_singular: usize,
        ellipsoid_stride: u64,
        max_ellipsoids: usize,
    ) -> Self {
        Self {
            voxels: voxel_resolution.map(VoxelMap::new),
            singular: Vec::new(),
            max_singular,
            near: Vec::new(),
            max_near: 0,
            near_threshold: 0.0,
            bucket_w: BucketSum::default(),
            bucket_inv_k: BucketSum::default(),
            ellipsoids: Vec::new(),
            ellipsoid_stride: ellipsoid_stride.max(1),
            max_ellipsoids,
            totals: Totals::default(),
            first_error: None,
        }
    }

    /// Empties the aggregate for another run with the same settings, keeping its memory (the
    /// voxel table above all: see [`VoxelTable::clear`]).
    pub fn reset(&mut self) {
        if let Some(v) = &mut self.voxels {
            v.cells.clear();
        }
        self.singular.clear();
        self.near.clear();
        // The buckets are empty: `add_chunk` flushes them at the end of every chunk.
        self.ellipsoids.clear();
        self.totals = Totals::default();
        self.first_error = None;
    }

    pub fn add_chunk(&mut self, c: &ChunkBuf) {
        let t = &mut self.totals;
        t.evaluated += c.count as u64;
        t.invalid += c.errors;
        if self.first_error.is_none() {
            self.first_error = c.first_error.clone();
        }
        // The next ellipsoid index (a multiple of the stride) at or after the chunk's start:
        // a comparison per configuration instead of a 64-bit division.
        let stride = self.ellipsoid_stride;
        let mut next_ellipsoid = c.start.div_ceil(stride).saturating_mul(stride);
        if let Some(v) = &mut self.voxels {
            v.fill_keys(&c.position[..c.count]);
        }
        for i in 0..c.count {
            let index = c.start + i as u64;
            let ellipsoid = index == next_ellipsoid;
            if ellipsoid {
                next_ellipsoid = index.saturating_add(stride);
            }
            let f = c.flags[i];
            if f & flag::VALID == 0 {
                continue;
            }
            let (w, inv_k) = (
                c.measure(i, Measure::Yoshikawa),
                c.measure(i, Measure::InvCondition),
            );
            let singular = f & flag::SINGULAR != 0;
            let unstable = f & flag::STABLE == 0;
            let near = !singular && inv_k < self.near_threshold;
            t.singular += singular as u64;
            t.near_singular += near as u64;
            t.unstable += unstable as u64;
            match c.singularity[i] {
                1 => t.type_i += 1,
                2 => t.type_ii += 1,
                3 => t.type_iii += 1,
                _ => {}
            }
            if w.is_finite() {
                t.finite_w += 1;
                self.bucket_w.add(w, &mut t.sum_yoshikawa);
                t.max_yoshikawa = t.max_yoshikawa.max(w);
            }
            self.bucket_inv_k.add(inv_k, &mut t.sum_inv_condition);
            let p = c.position[i];
            if let Some(v) = &mut self.voxels {
                v.batch.push(Sample {
                    key: v.keys[i],
                    w,
                    inv_k,
                    singular,
                    unstable,
                    near,
                });
            }
            if singular && self.singular.len() < self.max_singular {
                self.singular.push(SingularPoint {
                    index,
                    position: p,
                    kind: c.singularity[i],
                });
            }
            if near && self.near.len() < self.max_near {
                self.near.push(SingularPoint {
                    index,
                    position: p,
                    kind: 0,
                });
            }
            if ellipsoid && self.ellipsoids.len() < self.max_ellipsoids {
                self.ellipsoids.push(EllipsoidSample { index, position: p });
            }
        }
        self.bucket_w.flush(&mut self.totals.sum_yoshikawa);
        self.bucket_inv_k.flush(&mut self.totals.sum_inv_condition);
        if let Some(v) = &mut self.voxels {
            // In index order, like the loop above: the same sums as one sample at a time.
            v.cells.add_batch(&v.batch);
            v.batch.clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::VoxelMap;

    #[test]
    fn chunk_keys_match_one_at_a_time_keys() {
        let mut v = VoxelMap::new(0.05);
        let mut x = 0.377f64;
        let mut pos: Vec<[f64; 3]> = (0..1000)
            .map(|_| {
                x = (x * 3.7 + 0.31).fract();
                [(x - 0.5) * 3.0, (0.5 - x) * 1e-3, x * 1e21 - 5e20]
            })
            .collect();
        // Exact boundaries, their neighbours, non-finite and huge values.
        for t in [0.05, -0.05, 0.1, -0.15, 0.0, -0.0, 1e300, -1e300] {
            pos.push([t, t.next_up(), t.next_down()]);
        }
        pos.push([f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        v.fill_keys(&pos);
        for (p, k) in pos.iter().zip(&v.keys) {
            assert_eq!(*k, v.key(*p), "{p:?}");
        }
    }

    #[test]
    fn keys_at_unit_resolution_are_floors() {
        let mut x = 0.123f64;
        let mut cases = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            1e-300,
            -1e-300,
            4503599627370497.0,
            -4503599627370497.5,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for _ in 0..10_000 {
            x = (x * 3.7 + 0.31).fract();
            cases.push((x - 0.5) * 10f64.powf(20.0 * x));
        }
        // Through the chunk's vector loop and one position at a time.
        let mut v = VoxelMap::new(1.0);
        let pos: Vec<[f64; 3]> = cases.iter().map(|&t| [t, -t, t * 0.5]).collect();
        v.fill_keys(&pos);
        for (p, k) in pos.iter().zip(&v.keys) {
            let want = p.map(|t| t.floor() as i64);
            assert_eq!(*k, want, "{p:?}");
            assert_eq!(v.key(*p), want, "{p:?}");
        }
    }
}
