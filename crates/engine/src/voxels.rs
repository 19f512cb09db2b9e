//! The voxel map's table: voxel key → statistics, built for the consumer's one lookup per
//! configuration.
//!
//! A map job touches tens of thousands of voxels in random order (the samples are spread over
//! the whole workspace), so a general hash map spends its time waiting for cache misses: it
//! was 15% of a one-thread UR5 run. Here keys that fit 21 bits per axis are packed into one
//! `u64` and kept in an open-addressing table (linear probing, Fibonacci hashing) of
//! cache-line slots, and [`VoxelTable::add_batch`] prefetches the slot of a configuration a few
//! places ahead, so the misses overlap. A slot holds what nearly every sample updates (32-bit
//! counts, the best values as `f32`, which is what the map stores, and the cheap tier of the
//! exact sum of w, see [`crate::exact`]). The rest — unstable and non-finite counts, the high
//! part of a count past `u32::MAX`, what a sum's window cannot hold — lives in a side map
//! touched only by the samples that need it. Keys outside the packed range (a tiny resolution
//! over a huge workspace) go to a plain hash map: correct, only slower.
//!
//! Sums are exact, so a voxel's statistics are the same whatever the order of its samples:
//! shards of a job merge into the map of one run.

use crate::exact::{BigSum, ExactSum, Window};
use rustc_hash::FxHashMap;

/// Statistics of one voxel of the task-position map.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VoxelStats {
    pub count: u64,
    pub singular: u64,
    pub unstable: u64,
    /// Near-singular samples (see `MapsSpec::near_singular`).
    pub near_singular: u64,
    /// Over configurations with finite w.
    pub finite: u64,
    pub sum_yoshikawa: ExactSum,
    /// Best values rounded to `f32` (the map's precision): the maximum of the rounded values
    /// is the rounded maximum.
    pub best_yoshikawa: f64,
    pub best_inv_condition: f64,
}

impl VoxelStats {
    pub fn mean_yoshikawa(&self) -> f64 {
        if self.finite == 0 {
            0.0
        } else {
            self.sum_yoshikawa.value() / self.finite as f64
        }
    }
    pub fn fraction_singular(&self) -> f64 {
        self.singular as f64 / self.count as f64
    }

    /// Adds `other`'s samples (a merge of two maps' voxels).
    pub fn merge(&mut self, other: &VoxelStats) {
        self.count += other.count;
        self.singular += other.singular;
        self.unstable += other.unstable;
        self.near_singular += other.near_singular;
        self.finite += other.finite;
        self.sum_yoshikawa.add_sum(&other.sum_yoshikawa);
        self.best_yoshikawa = self.best_yoshikawa.max(other.best_yoshikawa);
        self.best_inv_condition = self.best_inv_condition.max(other.best_inv_condition);
    }

    #[inline(always)]
    fn add(&mut self, s: &Sample) {
        self.count += 1;
        self.singular += s.singular as u64;
        self.unstable += s.unstable as u64;
        self.near_singular += s.near as u64;
        if s.w.is_finite() {
            self.finite += 1;
            self.sum_yoshikawa.add(s.w);
            self.best_yoshikawa = self.best_yoshikawa.max(s.w as f32 as f64);
        }
        self.best_inv_condition = self.best_inv_condition.max(s.inv_k as f32 as f64);
    }
}

/// One configuration's contribution to its voxel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub key: [i64; 3],
    pub w: f64,
    pub inv_k: f64,
    pub singular: bool,
    pub unstable: bool,
    /// Near-singular (valid, not singular, 1/κ below the job's bound).
    pub near: bool,
}

/// Bits per axis of a packed key.
const AXIS_BITS: u32 = 21;
const AXIS_OFFSET: i64 = 1 << (AXIS_BITS - 1);
/// Marks an empty slot; packed keys are below 2^63.
const EMPTY: u64 = u64::MAX;
/// Configurations between a prefetch and its use: enough to cover a memory access with the
/// per-configuration work of the loop.
const PREFETCH_AHEAD: usize = 32;
/// Samples per growth check in [`VoxelTable::add_batch`].
const GROW_STEP: usize = 512;
/// A slot's 32-bit counts carry into the side map at this value (small in tests, so that the
/// carry is exercised).
#[cfg(not(test))]
const COUNT_LIMIT: u32 = u32::MAX;
#[cfg(test)]
const COUNT_LIMIT: u32 = 5;

/// `key` in one word, if every coordinate lies in `[−2^20, 2^20)`.
#[inline(always)]
fn pack(key: [i64; 3]) -> Option<u64> {
    let mut packed = 0u64;
    for k in key {
        let biased = k.wrapping_add(AXIS_OFFSET);
        if !(0..1 << AXIS_BITS).contains(&biased) {
            return None;
        }
        packed = packed << AXIS_BITS | biased as u64;
    }
    Some(packed)
}

fn unpack(packed: u64) -> [i64; 3] {
    let mask = (1u64 << AXIS_BITS) - 1;
    [2, 1, 0].map(|shift| ((packed >> (shift * AXIS_BITS)) & mask) as i64 - AXIS_OFFSET)
}

/// A cache line: the packed key and the statistics every sample updates.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Slot {
    key: u64,
    count: u32,
    singular: u32,
    best_yoshikawa: f32,
    best_inv_condition: f32,
    /// Near-singular samples (carried into `Rare::near` like the other counts).
    near: u32,
    /// The cheap tier of the exact sum of w; what does not fit spills into `Rare::spill`.
    sum_yoshikawa: Window,
}

const EMPTY_SLOT: Slot = Slot {
    key: EMPTY,
    count: 0,
    singular: 0,
    sum_yoshikawa: Window::ZERO,
    near: 0,
    best_yoshikawa: 0.0,
    best_inv_condition: 0.0,
};

/// What a few samples update: kept out of the slots.
#[derive(Clone, Debug, Default)]
struct Rare {
    unstable: u64,
    nonfinite: u64,
    /// Carried out of the slot's 32-bit counts.
    count: u64,
    singular: u64,
    near: u64,
    /// What the slot's sum window could not hold.
    spill: Option<Box<BigSum>>,
}

/// Voxel key → [`VoxelStats`].
#[derive(Clone, Debug)]
pub struct VoxelTable {
    /// Power-of-two length, at most half full.
    slots: Vec<Slot>,
    /// `64 − log2(slots.len())`: Fibonacci hashing keeps the top bits.
    shift: u32,
    len: usize,
    /// The slots' unstable and non-finite counts and count carries, by packed key.
    rare: FxHashMap<u64, Rare>,
    /// Keys that do not pack.
    overflow: FxHashMap<[i64; 3], VoxelStats>,
    /// Slot index of each sample of the current batch (`None`: overflow), reused.
    home: Vec<Option<usize>>,
}

impl Default for VoxelTable {
    fn default() -> Self {
        Self::new()
    }
}

/// Slot of `slots` holding `packed`, or the empty slot where it belongs.
#[inline(always)]
fn probe(slots: &[Slot], packed: u64, mut i: usize) -> usize {
    let mask = slots.len() - 1;
    loop {
        let k = slots[i].key;
        if k == packed || k == EMPTY {
            return i;
        }
        i = (i + 1) & mask;
    }
}

impl VoxelTable {
    pub fn new() -> Self {
        Self::with_slots(1024)
    }

    fn with_slots(n: usize) -> Self {
        debug_assert!(n.is_power_of_two());
        Self {
            slots: vec![EMPTY_SLOT; n],
            shift: 64 - n.trailing_zeros(),
            len: 0,
            rare: FxHashMap::default(),
            overflow: FxHashMap::default(),
            home: Vec::new(),
        }
    }

    /// Empties the table for another run, keeping its slots (a sweep's designs are alike in
    /// size: the next one then neither allocates nor grows). A table more than four times
    /// larger than its contents needed is given back for a smaller one.
    pub fn clear(&mut self) {
        let needed = (2 * self.len()).next_power_of_two().max(1024);
        if self.slots.len() > 4 * needed {
            *self = Self::with_slots(needed);
            return;
        }
        self.slots.fill(EMPTY_SLOT);
        self.len = 0;
        self.rare.clear();
        self.overflow.clear();
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.len + self.overflow.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    #[inline(always)]
    fn hash(&self, packed: u64) -> usize {
        (packed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize
    }

    fn grow(&mut self) {
        let mut bigger = Self::with_slots(self.slots.len() * 2);
        for s in self.slots.iter().filter(|s| s.key != EMPTY) {
            let i = probe(&bigger.slots, s.key, bigger.hash(s.key));
            bigger.slots[i] = *s;
        }
        self.slots = bigger.slots;
        self.shift = bigger.shift;
    }

    /// A slot's full statistics.
    fn stats(&self, s: &Slot) -> VoxelStats {
        let none = Rare::default();
        let r = self.rare.get(&s.key).unwrap_or(&none);
        let count = r.count + s.count as u64;
        VoxelStats {
            count,
            singular: r.singular + s.singular as u64,
            unstable: r.unstable,
            near_singular: r.near + s.near as u64,
            finite: count - r.nonfinite,
            sum_yoshikawa: ExactSum::from_parts(s.sum_yoshikawa, r.spill.as_deref()),
            best_yoshikawa: s.best_yoshikawa as f64,
            best_inv_condition: s.best_inv_condition as f64,
        }
    }

    /// Stats of `key`'s voxel, if any sample fell in it.
    pub fn get(&self, key: [i64; 3]) -> Option<VoxelStats> {
        match pack(key) {
            Some(p) => {
                let s = &self.slots[probe(&self.slots, p, self.hash(p))];
                (s.key == p).then(|| self.stats(s))
            }
            None => self.overflow.get(&key).cloned(),
        }
    }

    /// Add one sample.
    pub fn add(&mut self, s: &Sample) {
        self.add_batch(std::slice::from_ref(s));
    }

    /// Add `samples` in order (the same result as adding them one by one), overlapping the
    /// memory accesses of consecutive samples.
    pub fn add_batch(&mut self, samples: &[Sample]) {
        for part in samples.chunks(GROW_STEP) {
            self.add_part(part);
        }
    }

    fn add_part(&mut self, samples: &[Sample]) {
        // Worst case every sample is a new voxel: grow first so slots stay put below. (Per
        // part, not per batch: reserving for a whole 4096-sample chunk would double the table
        // past what the voxels need, out of cache.)
        while 2 * (self.len + samples.len()) > self.slots.len() {
            self.grow();
        }
        let mut home = std::mem::take(&mut self.home);
        home.clear();
        home.extend(samples.iter().map(|s| pack(s.key).map(|p| self.hash(p))));
        let slots = &mut self.slots[..];
        for h in home.iter().take(PREFETCH_AHEAD).flatten() {
            prefetch(&slots[*h]);
        }
        for (i, s) in samples.iter().enumerate() {
            if let Some(Some(h)) = home.get(i + PREFETCH_AHEAD) {
                prefetch(&slots[*h]);
            }
            match (pack(s.key), home[i]) {
                (Some(p), Some(h)) => {
                    let j = probe(slots, p, h);
                    let slot = &mut slots[j];
                    if slot.key == EMPTY {
                        slot.key = p;
                        self.len += 1;
                    }
                    let finite = s.w.is_finite();
                    let full = slot.count == COUNT_LIMIT
                        || slot.singular == COUNT_LIMIT
                        || slot.near == COUNT_LIMIT;
                    if s.unstable || !finite || full {
                        let r = self.rare.entry(p).or_default();
                        r.unstable += s.unstable as u64;
                        r.nonfinite += !finite as u64;
                        if slot.count == COUNT_LIMIT {
                            r.count += COUNT_LIMIT as u64;
                            slot.count = 0;
                        }
                        if slot.singular == COUNT_LIMIT {
                            r.singular += COUNT_LIMIT as u64;
                            slot.singular = 0;
                        }
                        if slot.near == COUNT_LIMIT {
                            r.near += COUNT_LIMIT as u64;
                            slot.near = 0;
                        }
                    }
                    slot.count += 1;
                    slot.singular += s.singular as u32;
                    slot.near += s.near as u32;
                    if finite {
                        if !slot.sum_yoshikawa.try_add(s.w) {
                            let r = self.rare.entry(p).or_default();
                            let big = r.spill.get_or_insert_with(Box::default);
                            slot.sum_yoshikawa.add_spilling(s.w, big);
                        }
                        slot.best_yoshikawa = slot.best_yoshikawa.max(s.w as f32);
                    }
                    slot.best_inv_condition = slot.best_inv_condition.max(s.inv_k as f32);
                }
                _ => self.overflow.entry(s.key).or_default().add(s),
            }
        }
        self.home = home;
    }

    /// Every voxel with its stats, in no particular order.
    pub fn iter(&self) -> impl Iterator<Item = ([i64; 3], VoxelStats)> + '_ {
        self.slots
            .iter()
            .filter(|s| s.key != EMPTY)
            .map(|s| (unpack(s.key), self.stats(s)))
            .chain(self.overflow.iter().map(|(k, v)| (*k, v.clone())))
    }
}

#[inline(always)]
fn prefetch(slot: &Slot) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint; the address is a valid reference.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((slot as *const Slot).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = slot;
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashMap;

    #[test]
    fn pack_round_trips_at_the_range_ends() {
        let lo = -AXIS_OFFSET;
        let hi = AXIS_OFFSET - 1;
        for key in [
            [0, 0, 0],
            [lo, hi, 0],
            [hi, lo, -1],
            [lo, lo, lo],
            [hi, hi, hi],
        ] {
            assert_eq!(unpack(pack(key).unwrap()), key);
            assert_ne!(pack(key), Some(EMPTY));
        }
        for key in [
            [hi + 1, 0, 0],
            [0, lo - 1, 0],
            [0, 0, i64::MIN],
            [i64::MAX, 0, 0],
        ] {
            assert_eq!(pack(key), None, "{key:?}");
        }
    }

    fn sample() -> impl Strategy<Value = Sample> {
        // Mostly a small cube (collisions, growth), sometimes far out (overflow keys).
        let coord = prop_oneof![
            8 => -6i64..6,
            1 => any::<i64>(),
            1 => (AXIS_OFFSET - 2)..(AXIS_OFFSET + 2),
        ];
        let w = prop_oneof![4 => 0.0..1.0f64, 1 => Just(f64::INFINITY), 1 => Just(f64::NAN)];
        (
            [coord.clone(), coord.clone(), coord],
            w,
            0.0..1.0f64,
            any::<bool>(),
            any::<bool>(),
            any::<bool>(),
        )
            .prop_map(|(key, w, inv_k, singular, unstable, near)| Sample {
                key,
                w,
                inv_k,
                singular,
                unstable,
                near,
            })
    }

    proptest! {
        // A std HashMap fed the same samples in the same order is the reference: identical
        // bits in every field, whatever the batching.
        #[test]
        fn matches_a_hash_map(
            samples in proptest::collection::vec(sample(), 0..3000),
            batch in 1usize..700,
        ) {
            let mut reference: HashMap<[i64; 3], VoxelStats> = HashMap::new();
            for s in &samples {
                reference.entry(s.key).or_default().add(s);
            }
            let mut t = VoxelTable::new();
            for b in samples.chunks(batch) {
                t.add_batch(b);
            }
            prop_assert_eq!(t.len(), reference.len());
            let mut got: Vec<_> = t.iter().collect();
            got.sort_by_key(|(k, _)| *k);
            let mut want: Vec<_> = reference.into_iter().collect();
            want.sort_by_key(|(k, _)| *k);
            prop_assert_eq!(got.len(), want.len());
            for ((gk, gs), (wk, ws)) in got.iter().zip(&want) {
                prop_assert_eq!(gk, wk);
                prop_assert_eq!(gs.count, ws.count);
                prop_assert_eq!(gs.singular, ws.singular);
                prop_assert_eq!(gs.unstable, ws.unstable);
                prop_assert_eq!(gs.near_singular, ws.near_singular);
                prop_assert_eq!(gs.finite, ws.finite);
                prop_assert_eq!(gs.sum_yoshikawa.value().to_bits(), ws.sum_yoshikawa.value().to_bits());
                prop_assert_eq!(gs.best_yoshikawa.to_bits(), ws.best_yoshikawa.to_bits());
                prop_assert_eq!(gs.best_inv_condition.to_bits(), ws.best_inv_condition.to_bits());
                prop_assert_eq!(t.get(*gk).map(|s| s.mean_yoshikawa().to_bits()), Some(gs.mean_yoshikawa().to_bits()));
            }
            prop_assert_eq!(t.get([7, 7, 7]), None);
        }
    }
}
