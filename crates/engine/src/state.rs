//! What a shard of a job aggregated, written beside its maps so that `wsmap merge` rebuilds
//! the maps of the whole job exactly: counts, exact sums (see [`crate::exact`]), best values,
//! the first singular points and ellipsoid samples in index order, the slices.
//!
//! Encoding (`wsmap-shard-state-1`, little-endian), one record per MCAP message on
//! [`TOPIC_STATE`], each starting with a tag byte:
//! - `T` totals: nine `u64` counts (evaluated, invalid, singular, unstable, type I, II, III,
//!   near-singular, finite w), max w (`f64`), Σw and Σ1/κ (exact sums), the first error (`u8` 0/1, then
//!   index `u64`, UTF-8 length `u32` and text);
//! - `V` voxels: resolution (`f64`), count (`u32`), then per voxel the key (3 × `i64`), counts
//!   (count, singular, unstable, near-singular, finite: 5 × `u64`), best w and best 1/κ (`f64`), Σw (exact);
//!   the keys strictly increasing (lexicographic) over all `V` records, as the merge requires;
//! - `S` singular points: count (`u32`), then index (`u64`), position (3 × `f64`), type (`u8`);
//! - `N` near-singular points: as `S` (type 0);
//! - `E` ellipsoid samples: count (`u32`), then index (`u64`), position (3 × `f64`) and `u8`
//!   1 with the ellipsoid (axes 9 × `f64` row-major, semi-axes 3 × `f64`, colour 4 × `f64`)
//!   or 0 where none could be drawn;
//! - `L` one slice: frame (UTF-8 length `u32` and text), origin (3 × `f64`), orientation
//!   (4 × `f64`), cell size (2 × `f64`), counts (2 × `u32`), then per cell w (`f32`), 1/κ
//!   (`f32`), the singularity type (`u8`) and the unbounded flag (`u8`), each as one column.
//!
//! An exact sum is encoded by [`ExactSum::encode`].

use crate::exact::ExactSum;
use crate::maps::{EllipsoidSample, SingularPoint, Totals, VoxelStats};
use wsmap_mcap::Ellipsoid;

/// Topic of a shard's state.
pub const TOPIC_STATE: &str = "/wsmap/shard/state";
/// Schema name of the state channel.
pub const STATE_SCHEMA: &str = "wsmap.ShardState";
/// Message encoding of the state channel, with the format's version: a merge refuses a shard
/// written in another.
pub const STATE_ENCODING: &str = "wsmap-shard-state-1";
/// Voxels (or points) per state message.
const BATCH: usize = 1 << 16;

/// An evaluated slice: cells in row-major order (`counts[1]` rows of `counts[0]`).
#[derive(Clone, Debug, PartialEq)]
pub struct SliceMap {
    /// Its frame ("" = the writer's, the world).
    pub frame_id: String,
    /// Corner of cell (0, 0) in that frame, and the grid plane's orientation `[x, y, z, w]`.
    pub origin: [f64; 3],
    pub orientation: [f64; 4],
    pub cell_size: [f64; 2],
    pub counts: [usize; 2],
    pub yoshikawa: Vec<f32>,
    pub inv_condition: Vec<f32>,
    pub singularity_type: Vec<u8>,
    /// 1 where w = +∞ (written as NaN in `yoshikawa`).
    pub unbounded: Vec<u8>,
}

/// Everything a job's maps are made of, in a form that merges.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MapState {
    pub totals: Totals,
    /// The first configuration that could not be evaluated, and why.
    pub first_error: Option<(u64, String)>,
    /// `None` when the voxel map is off.
    pub voxel_resolution: Option<f64>,
    /// Sorted by key.
    pub voxels: Vec<([i64; 3], VoxelStats)>,
    /// The first singular points, in index order.
    pub singular: Vec<SingularPoint>,
    /// The first near-singular points, in index order.
    pub near_singular: Vec<SingularPoint>,
    /// The first ellipsoid samples in index order, each with its ellipsoid (`None`: none drawn).
    pub ellipsoids: Vec<(EllipsoidSample, Option<Ellipsoid>)>,
    pub slices: Vec<SliceMap>,
}

impl MapState {
    /// The global indices (see [`crate::run::summarize`]).
    pub fn summarize(
        &self,
        complete: bool,
        seconds: f64,
        threads: usize,
    ) -> std::collections::BTreeMap<String, String> {
        crate::run::summarize(
            &self.totals,
            self.voxel_resolution.map(|r| (self.voxels.len(), r)),
            self.first_error.as_ref().map(|(i, e)| (*i, e.as_str())),
            complete,
            seconds,
            threads,
        )
    }
}

struct Out(Vec<u8>);

impl Out {
    fn new(tag: u8) -> Self {
        Self(vec![tag])
    }
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }
}

/// A record being read; every read is checked.
struct In<'a> {
    bytes: &'a [u8],
    what: &'static str,
}

impl<'a> In<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let (head, rest) = self
            .bytes
            .split_at_checked(n)
            .ok_or_else(|| format!("state record `{}` is truncated", self.what))?;
        self.bytes = rest;
        Ok(head)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], String> {
        let mut v = [0.0; N];
        for x in &mut v {
            *x = self.f64()?;
        }
        Ok(v)
    }
    fn exact(&mut self) -> Result<ExactSum, String> {
        ExactSum::decode(&mut self.bytes)
            .ok_or_else(|| format!("state record `{}`: a damaged exact sum", self.what))
    }
    /// A count of items of at least `size` bytes each, checked against what is left (so a
    /// damaged count cannot ask for a huge allocation).
    fn count(&mut self, size: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        if n.saturating_mul(size) > self.bytes.len() {
            return Err(format!(
                "state record `{}` claims {n} items, more than it holds",
                self.what
            ));
        }
        Ok(n)
    }
    fn end(&self) -> Result<(), String> {
        if self.bytes.is_empty() {
            Ok(())
        } else {
            Err(format!(
                "state record `{}` has {} bytes too many",
                self.what,
                self.bytes.len()
            ))
        }
    }
}

impl MapState {
    /// The state as messages (records).
    pub fn encode(&self) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        let t = &self.totals;
        let mut r = Out::new(b'T');
        for v in t.counts() {
            r.u64(v);
        }
        r.f64(t.max_yoshikawa);
        t.sum_yoshikawa.encode(&mut r.0);
        t.sum_inv_condition.encode(&mut r.0);
        match &self.first_error {
            None => r.u8(0),
            Some((i, text)) => {
                r.u8(1);
                r.u64(*i);
                r.u32(text.len() as u32);
                r.0.extend_from_slice(text.as_bytes());
            }
        }
        out.push(r.0);
        if let Some(res) = self.voxel_resolution {
            // At least one record, so that an empty map is still a map.
            let mut parts: Vec<_> = self.voxels.chunks(BATCH).collect();
            if parts.is_empty() {
                parts.push(&[]);
            }
            for part in parts {
                let mut r = Out::new(b'V');
                r.f64(res);
                r.u32(part.len() as u32);
                for (k, s) in part {
                    for &c in k {
                        r.u64(c as u64);
                    }
                    for v in [s.count, s.singular, s.unstable, s.near_singular, s.finite] {
                        r.u64(v);
                    }
                    r.f64(s.best_yoshikawa);
                    r.f64(s.best_inv_condition);
                    s.sum_yoshikawa.encode(&mut r.0);
                }
                out.push(r.0);
            }
        }
        for (tag, points) in [(b'S', &self.singular), (b'N', &self.near_singular)] {
            for part in points.chunks(BATCH) {
                let mut r = Out::new(tag);
                r.u32(part.len() as u32);
                for p in part {
                    r.u64(p.index);
                    r.f64s(&p.position);
                    r.u8(p.kind);
                }
                out.push(r.0);
            }
        }
        for part in self.ellipsoids.chunks(BATCH) {
            let mut r = Out::new(b'E');
            r.u32(part.len() as u32);
            for (s, e) in part {
                r.u64(s.index);
                r.f64s(&s.position);
                match e {
                    None => r.u8(0),
                    Some(e) => {
                        r.u8(1);
                        r.f64s(e.axes.as_flattened());
                        r.f64s(&e.semi_axes);
                        r.f64s(&e.color);
                    }
                }
            }
            out.push(r.0);
        }
        for s in &self.slices {
            let mut r = Out::new(b'L');
            r.u32(s.frame_id.len() as u32);
            r.0.extend_from_slice(s.frame_id.as_bytes());
            r.f64s(&s.origin);
            r.f64s(&s.orientation);
            r.f64s(&s.cell_size);
            r.u32(s.counts[0] as u32);
            r.u32(s.counts[1] as u32);
            for v in &s.yoshikawa {
                r.0.extend_from_slice(&v.to_le_bytes());
            }
            for v in &s.inv_condition {
                r.0.extend_from_slice(&v.to_le_bytes());
            }
            r.0.extend_from_slice(&s.singularity_type);
            r.0.extend_from_slice(&s.unbounded);
            out.push(r.0);
        }
        out
    }

    /// Reads the records [`MapState::encode`] wrote, in order.
    pub fn decode<'a>(records: impl IntoIterator<Item = &'a [u8]>) -> Result<Self, String> {
        let mut d = StateDecoder::default();
        for bytes in records {
            d.record(bytes)?;
        }
        d.finish()
    }
}

/// [`MapState::decode`] one record at a time, so that a reader can decode each record where
/// it lies (a decompressed chunk) instead of copying it out first.
#[derive(Default)]
pub struct StateDecoder {
    state: MapState,
    saw_totals: bool,
}

impl StateDecoder {
    /// Reads the next record.
    pub fn record(&mut self, bytes: &[u8]) -> Result<(), String> {
        let state = &mut self.state;
        let (&tag, body) = bytes.split_first().ok_or("an empty state record")?;
        let what = match tag {
            b'T' => "totals",
            b'V' => "voxels",
            b'S' => "singular points",
            b'N' => "near-singular points",
            b'E' => "ellipsoids",
            b'L' => "slice",
            other => return Err(format!("unknown state record tag {other}")),
        };
        let mut r = In { bytes: body, what };
        match tag {
            b'T' => {
                let t = &mut state.totals;
                for v in t.counts_mut() {
                    *v = r.u64()?;
                }
                t.max_yoshikawa = r.f64()?;
                t.sum_yoshikawa = r.exact()?;
                t.sum_inv_condition = r.exact()?;
                state.first_error = match r.u8()? {
                    0 => None,
                    _ => {
                        let i = r.u64()?;
                        let n = r.u32()? as usize;
                        let text = String::from_utf8_lossy(r.take(n)?).into_owned();
                        Some((i, text))
                    }
                };
                self.saw_totals = true;
            }
            b'V' => {
                let res = r.f64()?;
                state.voxel_resolution = Some(res);
                let n = r.count(81)?;
                state.voxels.reserve(n);
                for _ in 0..n {
                    let key = [r.u64()? as i64, r.u64()? as i64, r.u64()? as i64];
                    let stats = VoxelStats {
                        count: r.u64()?,
                        singular: r.u64()?,
                        unstable: r.u64()?,
                        near_singular: r.u64()?,
                        finite: r.u64()?,
                        best_yoshikawa: r.f64()?,
                        best_inv_condition: r.f64()?,
                        sum_yoshikawa: r.exact()?,
                    };
                    // Sorted and distinct, as written: the merge folds shards' voxels as
                    // sorted lists, which a damaged order would corrupt silently.
                    if state.voxels.last().is_some_and(|(last, _)| *last >= key) {
                        return Err(format!("state record `voxels`: voxel {key:?} out of order"));
                    }
                    state.voxels.push((key, stats));
                }
            }
            b'S' | b'N' => {
                let n = r.count(33)?;
                let list = if tag == b'S' {
                    &mut state.singular
                } else {
                    &mut state.near_singular
                };
                for _ in 0..n {
                    list.push(SingularPoint {
                        index: r.u64()?,
                        position: r.f64s()?,
                        kind: r.u8()?,
                    });
                }
            }
            b'E' => {
                let n = r.count(33)?;
                for _ in 0..n {
                    let sample = EllipsoidSample {
                        index: r.u64()?,
                        position: r.f64s()?,
                    };
                    let e = match r.u8()? {
                        0 => None,
                        _ => {
                            let a: [f64; 9] = r.f64s()?;
                            Some(Ellipsoid {
                                position: sample.position,
                                axes: [[a[0], a[1], a[2]], [a[3], a[4], a[5]], [a[6], a[7], a[8]]],
                                semi_axes: r.f64s()?,
                                color: r.f64s()?,
                            })
                        }
                    };
                    state.ellipsoids.push((sample, e));
                }
            }
            _ => {
                let n = r.u32()? as usize;
                let frame_id = String::from_utf8_lossy(r.take(n)?).into_owned();
                let origin = r.f64s()?;
                let orientation = r.f64s()?;
                let cell_size = r.f64s()?;
                let counts = [r.u32()? as usize, r.u32()? as usize];
                let cells = counts[0].saturating_mul(counts[1]);
                if cells.saturating_mul(10) != r.bytes.len() {
                    return Err(format!(
                        "state record `slice`: {} bytes for {}×{} cells",
                        r.bytes.len(),
                        counts[0],
                        counts[1]
                    ));
                }
                let f32s = |b: &[u8]| -> Vec<f32> {
                    b.chunks_exact(4)
                        .map(|c| f32::from_le_bytes(c.try_into().expect("4")))
                        .collect()
                };
                let yoshikawa = f32s(r.take(4 * cells)?);
                let inv_condition = f32s(r.take(4 * cells)?);
                let singularity_type = r.take(cells)?.to_vec();
                let unbounded = r.take(cells)?.to_vec();
                state.slices.push(SliceMap {
                    frame_id,
                    origin,
                    orientation,
                    unbounded,
                    cell_size,
                    counts,
                    yoshikawa,
                    inv_condition,
                    singularity_type,
                });
            }
        }
        r.end()?;
        Ok(())
    }

    /// The state read, once every record was.
    pub fn finish(self) -> Result<MapState, String> {
        if !self.saw_totals {
            return Err("no totals record".to_owned());
        }
        Ok(self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let mut totals = Totals {
            evaluated: 10,
            invalid: 1,
            singular: 2,
            unstable: 3,
            type_i: 1,
            type_ii: 1,
            type_iii: 0,
            finite_w: 8,
            max_yoshikawa: 0.5,
            ..Totals::default()
        };
        totals.sum_yoshikawa.add(0.25);
        totals.sum_yoshikawa.add(1e-300);
        totals.sum_inv_condition.add(0.75);
        let mut stats = VoxelStats {
            count: 4,
            singular: 1,
            unstable: 0,
            finite: 4,
            best_yoshikawa: 0.5,
            best_inv_condition: 0.25,
            ..VoxelStats::default()
        };
        stats.sum_yoshikawa.add(1.5);
        let state = MapState {
            totals,
            first_error: Some((7, "a zero-length leg".into())),
            voxel_resolution: Some(0.05),
            voxels: vec![([-1, 2, i64::MIN], stats)],
            singular: vec![SingularPoint {
                index: 3,
                position: [1.0, 2.0, 3.0],
                kind: 2,
            }],
            near_singular: vec![SingularPoint {
                index: 4,
                position: [0.5, 0.25, 0.125],
                kind: 0,
            }],
            ellipsoids: vec![
                (
                    EllipsoidSample {
                        index: 0,
                        position: [0.1, 0.2, 0.3],
                    },
                    Some(Ellipsoid::new(
                        [0.1, 0.2, 0.3],
                        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                        [0.3, 0.2, 0.1],
                    )),
                ),
                (
                    EllipsoidSample {
                        index: 5,
                        position: [0.0; 3],
                    },
                    None,
                ),
            ],
            slices: vec![SliceMap {
                frame_id: "wsmap_slice_0".into(),
                origin: [-1.0, -2.0, 0.0],
                orientation: [0.0, 0.0, 0.0, 1.0],
                unbounded: vec![0, 1],
                cell_size: [0.5, 0.25],
                counts: [2, 1],
                yoshikawa: vec![0.5, f32::INFINITY],
                inv_condition: vec![0.25, f32::NAN],
                singularity_type: vec![0, 255],
            }],
        };
        let records = state.encode();
        let back = MapState::decode(records.iter().map(|r| &r[..])).expect("decodes");
        // NaN ≠ NaN: compare the slice's bits apart.
        assert_eq!(
            back.slices[0].inv_condition[1].to_bits(),
            f32::NAN.to_bits()
        );
        let (mut a, mut b) = (state.clone(), back.clone());
        a.slices.clear();
        b.slices.clear();
        assert_eq!(a, b);
        // Every truncation is an error, never a panic.
        for (i, r) in records.iter().enumerate() {
            for cut in 0..r.len() {
                let with_totals: Vec<&[u8]> = if i == 0 {
                    vec![&r[..cut]]
                } else {
                    vec![&records[0], &r[..cut]]
                };
                assert!(
                    MapState::decode(with_totals).is_err(),
                    "record {i} cut at {cut}"
                );
            }
        }
    }

    /// The merge folds voxel lists as sorted: a repeated or out-of-order key, within one
    /// record or across two, is refused, not merged into a wrong map.
    #[test]
    fn voxels_out_of_order_are_refused() {
        let voxel = |k: i64| ([k, 0, 0], VoxelStats::default());
        let with = |voxels: Vec<([i64; 3], VoxelStats)>| MapState {
            voxel_resolution: Some(0.1),
            voxels,
            ..MapState::default()
        };
        let sorted = with(vec![voxel(-3), voxel(1), voxel(2)]);
        assert_eq!(
            MapState::decode(sorted.encode().iter().map(|r| &r[..])).expect("sorted"),
            sorted
        );
        for bad in [
            vec![voxel(1), voxel(-3)],
            vec![voxel(1), voxel(1)],
            vec![voxel(-3), voxel(2), voxel(1)],
        ] {
            let e = MapState::decode(with(bad.clone()).encode().iter().map(|r| &r[..]))
                .expect_err("out of order");
            assert!(e.contains("out of order"), "{bad:?}: {e}");
        }
        // Across records: the second record's first voxel below the first's last.
        let records = [with(vec![voxel(5)]).encode(), with(vec![voxel(4)]).encode()];
        let e = MapState::decode([&records[0][0][..], &records[0][1], &records[1][1]])
            .expect_err("out of order across records");
        assert!(e.contains("out of order"), "{e}");
    }
}
