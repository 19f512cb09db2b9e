//! Map aggregation, done by one consumer in configuration-index order so that floating sums
//! (and so every number written) are the same for any thread count.

use rustc_hash::FxHashMap;

use crate::chunk::{flag, ChunkBuf};

/// Statistics of one voxel of the task-position map.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VoxelStats {
    pub count: u64,
    pub singular: u64,
    pub unstable: u64,
    /// Over configurations with finite w.
    pub finite: u64,
    pub sum_yoshikawa: f64,
    pub best_yoshikawa: f64,
    pub best_inv_condition: f64,
}

impl VoxelStats {
    pub fn mean_yoshikawa(&self) -> f64 {
        if self.finite == 0 {
            0.0
        } else {
            self.sum_yoshikawa / self.finite as f64
        }
    }
    pub fn fraction_singular(&self) -> f64 {
        self.singular as f64 / self.count as f64
    }
}

/// Cartesian voxel map of the task-frame position.
#[derive(Clone, Debug)]
pub struct VoxelMap {
    pub resolution: f64,
    /// Fx hashing: the consumer does one lookup per configuration on a single thread, and
    /// SipHash's DoS resistance buys nothing for keys we compute ourselves.
    pub cells: FxHashMap<[i64; 3], VoxelStats>,
}

impl VoxelMap {
    pub fn new(resolution: f64) -> Self {
        Self {
            resolution,
            cells: FxHashMap::default(),
        }
    }

    pub fn key(&self, p: [f64; 3]) -> [i64; 3] {
        p.map(|x| (x / self.resolution).floor() as i64)
    }

    /// Centre of a voxel.
    pub fn centre(&self, k: [i64; 3]) -> [f64; 3] {
        k.map(|i| (i as f64 + 0.5) * self.resolution)
    }

    /// Cells sorted by key (a deterministic output order).
    pub fn sorted(&self) -> Vec<([i64; 3], VoxelStats)> {
        let mut v: Vec<_> = self.cells.iter().map(|(k, s)| (*k, *s)).collect();
        v.sort_unstable_by_key(|(k, _)| *k);
        v
    }

    /// Occupied volume, m³.
    pub fn volume(&self) -> f64 {
        self.cells.len() as f64 * self.resolution.powi(3)
    }

    fn add(&mut self, p: [f64; 3], w: f64, inv_k: f64, singular: bool, unstable: bool) {
        let key = self.key(p);
        let c = self.cells.entry(key).or_default();
        c.count += 1;
        c.singular += singular as u64;
        c.unstable += unstable as u64;
        if w.is_finite() {
            c.finite += 1;
            c.sum_yoshikawa += w;
            c.best_yoshikawa = c.best_yoshikawa.max(w);
        }
        c.best_inv_condition = c.best_inv_condition.max(inv_k);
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

/// Whole-run indices.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Totals {
    pub evaluated: u64,
    pub invalid: u64,
    pub singular: u64,
    pub unstable: u64,
    pub type_i: u64,
    pub type_ii: u64,
    pub type_iii: u64,
    pub finite_w: u64,
    pub sum_yoshikawa: f64,
    pub max_yoshikawa: f64,
    pub sum_inv_condition: f64,
}

impl Totals {
    pub fn valid(&self) -> u64 {
        self.evaluated - self.invalid
    }
    pub fn mean_yoshikawa(&self) -> f64 {
        if self.finite_w == 0 {
            0.0
        } else {
            self.sum_yoshikawa / self.finite_w as f64
        }
    }
    /// Global conditioning index over the sampled configurations: mean 1/κ (Gosselin &
    /// Angeles 1991, with the sampling measure in place of the workspace integral).
    pub fn gci(&self) -> f64 {
        if self.valid() == 0 {
            0.0
        } else {
            self.sum_inv_condition / self.valid() as f64
        }
    }
}

/// Everything a run aggregates, fed chunk by chunk in order.
#[derive(Clone, Debug)]
pub struct Aggregate {
    pub voxels: Option<VoxelMap>,
    pub singular: Vec<SingularPoint>,
    pub max_singular: usize,
    pub ellipsoids: Vec<EllipsoidSample>,
    pub ellipsoid_stride: u64,
    pub max_ellipsoids: usize,
    pub totals: Totals,
    pub first_error: Option<(u64, String)>,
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
            ellipsoids: Vec::new(),
            ellipsoid_stride: ellipsoid_stride.max(1),
            max_ellipsoids,
            totals: Totals::default(),
            first_error: None,
        }
    }

    pub fn add_chunk(&mut self, c: &ChunkBuf) {
        use crate::chunk::MEASURES as M;
        let (iw, ik) = (0, 1);
        debug_assert_eq!((M[iw], M[ik]), ("yoshikawa", "inv_condition"));
        let t = &mut self.totals;
        t.evaluated += c.count as u64;
        t.invalid += c.errors;
        if self.first_error.is_none() {
            self.first_error = c.first_error.clone();
        }
        for i in 0..c.count {
            let f = c.flags[i];
            if f & flag::VALID == 0 {
                continue;
            }
            let (w, inv_k) = (c.measure(i, iw), c.measure(i, ik));
            let singular = f & flag::SINGULAR != 0;
            let unstable = f & flag::STABLE == 0;
            t.singular += singular as u64;
            t.unstable += unstable as u64;
            match c.singularity[i] {
                1 => t.type_i += 1,
                2 => t.type_ii += 1,
                3 => t.type_iii += 1,
                _ => {}
            }
            if w.is_finite() {
                t.finite_w += 1;
                t.sum_yoshikawa += w;
                t.max_yoshikawa = t.max_yoshikawa.max(w);
            }
            t.sum_inv_condition += inv_k;
            let p = c.position[i];
            if let Some(v) = &mut self.voxels {
                v.add(p, w, inv_k, singular, unstable);
            }
            let index = c.start + i as u64;
            if singular && self.singular.len() < self.max_singular {
                self.singular.push(SingularPoint {
                    index,
                    position: p,
                    kind: c.singularity[i],
                });
            }
            if index.is_multiple_of(self.ellipsoid_stride)
                && self.ellipsoids.len() < self.max_ellipsoids
            {
                self.ellipsoids.push(EllipsoidSample { index, position: p });
            }
        }
    }
}
