//! Reading a map file for `wsmap plot`: its channels, the last message of a topic, and the
//! named fields of a `foxglove.Grid` or `foxglove.PointCloud` as `f64` columns.
//!
//! (A reader helper that would sit well in `crates/mcap`; kept here beside its one user.)

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use foxglove::messages::{Grid, PackedElementField, PointCloud};
use foxglove::Decode;

use crate::CliError;

const GRID: &str = "foxglove.Grid";
const POINT_CLOUD: &str = "foxglove.PointCloud";
/// Most cells or points decoded from one message (a damaged stride must not ask for more).
const MAX_ELEMENTS: usize = 1 << 26;

/// A checked map file in memory.
pub struct MapFile {
    pub path: PathBuf,
    buf: Vec<u8>,
    info: wsmap_mcap::Summary,
    summary: mcap::Summary,
    /// Channel id, topic, schema name; sorted by topic.
    channels: Vec<(u16, String, String)>,
}

impl MapFile {
    /// Reads and checks `path` (as `wsmap inspect` does: a missing, damaged or unfinished file
    /// is an error naming it).
    pub fn open(path: &Path) -> Result<Self, CliError> {
        let buf = std::fs::read(path).map_err(|source| {
            CliError::McapInput(wsmap_mcap::Error::Read {
                path: path.to_owned(),
                source,
            })
        })?;
        let info = wsmap_mcap::inspect_bytes(path, &buf).map_err(CliError::McapInput)?;
        let summary = mcap::Summary::read(&buf)
            .ok()
            .flatten()
            .ok_or_else(|| CliError::Input {
                file: path.to_owned(),
                message: "the file has no summary section to find its channels in".into(),
            })?;
        let mut channels: Vec<(u16, String, String)> = summary
            .channels
            .iter()
            .map(|(id, c)| {
                let schema = c.schema.as_ref().map_or("", |s| s.name.as_str());
                (*id, c.topic.clone(), schema.to_owned())
            })
            .collect();
        channels.sort_by_key(|a| topic_order(&a.1));
        Ok(Self {
            path: path.to_owned(),
            buf,
            info,
            summary,
            channels,
        })
    }

    /// Every topic of the file.
    pub fn topics(&self) -> Vec<&str> {
        self.channels.iter().map(|c| c.1.as_str()).collect()
    }

    /// The schema name of `topic`, if the file has it.
    pub fn schema(&self, topic: &str) -> Option<&str> {
        self.channels
            .iter()
            .find(|c| c.1 == topic)
            .map(|c| c.2.as_str())
    }

    pub fn is_grid(&self, topic: &str) -> bool {
        self.schema(topic) == Some(GRID)
    }

    /// The topics `wsmap plot` draws: grids (slices), then voxel maps (point clouds on a
    /// topic ending in `map/voxels`), slices in index order.
    pub fn plottable(&self) -> Vec<&str> {
        let grids = self.channels.iter().filter(|c| c.2 == GRID);
        let voxels = self
            .channels
            .iter()
            .filter(|c| c.2 == POINT_CLOUD && c.1.ends_with("map/voxels"));
        grids.chain(voxels).map(|c| c.1.as_str()).collect()
    }

    /// A value of the `wsmap` metadata record.
    pub fn run_metadata(&self, key: &str) -> Option<&str> {
        self.info
            .metadata(wsmap_mcap::METADATA_RUN)
            .and_then(|m| m.get(key))
            .map(String::as_str)
    }

    /// The voxel edge (m): the summary's `voxel_resolution`, else the job's
    /// `maps.voxel_resolution`.
    pub fn voxel_resolution(&self) -> Option<f64> {
        let summary = self
            .info
            .metadata(wsmap_mcap::METADATA_SUMMARY)
            .and_then(|m| m.get("voxel_resolution"))
            .and_then(|v| v.parse().ok());
        summary.or_else(|| {
            let job = wsmap_engine::Job::from_str(self.run_metadata("job")?, Path::new("job.toml"));
            job.ok().map(|j| j.maps.voxel_resolution)
        })
    }

    fn error(&self, message: String) -> CliError {
        CliError::Input {
            file: self.path.clone(),
            message,
        }
    }

    /// The last message on `topic`.
    fn last_message(&self, topic: &str) -> Result<Vec<u8>, CliError> {
        let bad = |e: mcap::McapError| self.error(format!("topic {topic}: cannot read: {e}"));
        let ids: Vec<u16> = self
            .channels
            .iter()
            .filter(|c| c.1 == topic)
            .map(|c| c.0)
            .collect();
        let mut last: Option<(u64, Vec<u8>)> = None;
        let mut keep = |m: mcap::Message<'_>| {
            if ids.contains(&m.channel.id) && last.as_ref().is_none_or(|l| m.log_time >= l.0) {
                last = Some((m.log_time, m.data.into_owned()));
            }
        };
        if self.summary.chunk_indexes.is_empty() {
            for m in mcap::MessageStream::new(&self.buf).map_err(bad)? {
                keep(m.map_err(bad)?);
            }
        } else {
            // Only the chunks holding the topic: not the raw configurations' chunks.
            for index in &self.summary.chunk_indexes {
                if !ids
                    .iter()
                    .any(|id| index.message_index_offsets.contains_key(id))
                {
                    continue;
                }
                for m in self.summary.stream_chunk(&self.buf, index).map_err(bad)? {
                    keep(m.map_err(bad)?);
                }
            }
        }
        last.map(|l| l.1)
            .ok_or_else(|| self.error(format!("topic {topic} has no message")))
    }

    pub fn grid(&self, topic: &str) -> Result<GridMsg, CliError> {
        let data = self.last_message(topic)?;
        let g = Grid::decode(&data[..])
            .map_err(|e| self.error(format!("topic {topic}: not a foxglove.Grid: {e}")))?;
        GridMsg::new(g).map_err(|m| self.error(format!("topic {topic}: {m}")))
    }

    pub fn cloud(&self, topic: &str) -> Result<Cloud, CliError> {
        let data = self.last_message(topic)?;
        let c = PointCloud::decode(&data[..])
            .map_err(|e| self.error(format!("topic {topic}: not a foxglove.PointCloud: {e}")))?;
        Cloud::new(c).map_err(|m| self.error(format!("topic {topic}: {m}")))
    }
}

/// Sort key of a topic: slice indices numerically (`slice/2` before `slice/10`).
fn topic_order(topic: &str) -> (String, Option<usize>) {
    match slice_index(topic) {
        Some(i) => {
            let base = topic.rsplit_once('/').map_or("", |p| p.0);
            (base.to_owned(), Some(i))
        }
        None => (topic.to_owned(), None),
    }
}

/// `i` of a topic ending in `slice/<i>`.
pub fn slice_index(topic: &str) -> Option<usize> {
    let (base, i) = topic.rsplit_once('/')?;
    if !base.ends_with("slice") || i.is_empty() || !i.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    i.parse().ok()
}

/// Byte size of a Foxglove `NumericType`.
fn size_of(numeric_type: i32) -> Option<usize> {
    match numeric_type {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5..=7 => Some(4),
        8 => Some(8),
        _ => None,
    }
}

fn read_value(numeric_type: i32, b: &[u8]) -> f64 {
    let arr = |n: usize| -> [u8; 8] {
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(&b[..n]);
        a
    };
    match numeric_type {
        1 => b[0] as f64,
        2 => b[0] as i8 as f64,
        3 => u16::from_le_bytes([b[0], b[1]]) as f64,
        4 => i16::from_le_bytes([b[0], b[1]]) as f64,
        5 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        6 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        7 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        _ => f64::from_le_bytes(arr(8)),
    }
}

/// Packed elements: `count` of them, element `i` at `start(i)`, fields at their offsets.
struct Packed {
    data: Vec<u8>,
    fields: Vec<PackedElementField>,
    /// Byte offset of each element.
    starts: Vec<usize>,
}

impl Packed {
    /// Checks that every field of every element lies inside the data.
    fn new(
        data: Vec<u8>,
        fields: Vec<PackedElementField>,
        starts: Vec<usize>,
        stride: usize,
    ) -> Result<Self, String> {
        let mut seen = BTreeMap::new();
        for f in &fields {
            let size = size_of(f.r#type).ok_or_else(|| {
                format!("field {:?} has unknown numeric type {}", f.name, f.r#type)
            })?;
            if f.offset as usize + size > stride {
                return Err(format!(
                    "field {:?} (offset {}, {size} bytes) does not fit the {stride}-byte stride",
                    f.name, f.offset
                ));
            }
            if seen.insert(f.name.clone(), ()).is_some() {
                return Err(format!("field {:?} appears twice", f.name));
            }
        }
        if let Some(&last) = starts.last() {
            if last + stride > data.len() {
                return Err(format!(
                    "{} bytes of data are too few for its {} elements",
                    data.len(),
                    starts.len()
                ));
            }
        }
        Ok(Self {
            data,
            fields,
            starts,
        })
    }

    fn names(&self) -> Vec<String> {
        self.fields.iter().map(|f| f.name.clone()).collect()
    }

    fn field(&self, name: &str) -> Result<Vec<f64>, String> {
        let f =
            self.fields.iter().find(|f| f.name == name).ok_or_else(|| {
                format!("no field {name:?} (fields: {})", self.names().join(", "))
            })?;
        let o = f.offset as usize;
        Ok(self
            .starts
            .iter()
            .map(|&s| read_value(f.r#type, &self.data[s + o..]))
            .collect())
    }
}

/// A decoded slice grid.
pub struct GridMsg {
    pub columns: usize,
    pub rows: usize,
    origin: [f64; 2],
    cell: [f64; 2],
    packed: Packed,
}

impl GridMsg {
    fn new(g: Grid) -> Result<Self, String> {
        let columns = g.column_count as usize;
        let (cell_stride, row_stride) = (g.cell_stride as usize, g.row_stride as usize);
        if columns == 0 || cell_stride == 0 || row_stride == 0 {
            return Err(format!(
                "an empty grid (column_count {columns}, cell_stride {cell_stride}, row_stride \
                 {row_stride})"
            ));
        }
        let rows = g.data.len() / row_stride;
        if rows == 0 {
            return Err("the grid has no rows".into());
        }
        if columns.saturating_mul(rows) > MAX_ELEMENTS {
            return Err(format!("{columns} × {rows} cells are too many"));
        }
        if (columns - 1) * cell_stride + cell_stride > row_stride {
            return Err(format!(
                "{columns} cells of {cell_stride} bytes do not fit a {row_stride}-byte row"
            ));
        }
        let cell = g
            .cell_size
            .map(|c| [c.x, c.y])
            .filter(|c| c.iter().all(|v| v.is_finite() && *v > 0.0))
            .ok_or("the cell size is missing, not finite or not positive")?;
        // The corner in the grid's own plane: its position rotated back by its orientation (a
        // slice over x and z of a pose sits in the world turned onto that plane).
        let origin = g.pose.map_or([0.0, 0.0], |pose| {
            let p = pose.position.map_or([0.0; 3], |p| [p.x, p.y, p.z]);
            let q = pose
                .orientation
                .map_or([0.0, 0.0, 0.0, 1.0], |q| [q.x, q.y, q.z, q.w]);
            let local = wsmap_mcap::rotate_vector([-q[0], -q[1], -q[2], q[3]], p);
            [local[0], local[1]]
        });
        if !origin.iter().all(|v| v.is_finite()) {
            return Err("the grid's origin is not finite".into());
        }
        let starts = (0..rows)
            .flat_map(|r| (0..columns).map(move |c| r * row_stride + c * cell_stride))
            .collect();
        let packed = Packed::new(g.data.to_vec(), g.fields, starts, cell_stride)?;
        Ok(Self {
            columns,
            rows,
            origin,
            cell,
            packed,
        })
    }

    pub fn field_names(&self) -> Vec<String> {
        self.packed.names()
    }

    /// Row-major values (row 0 first, along the grid's local y).
    pub fn field(&self, name: &str) -> Result<Vec<f64>, String> {
        self.packed.field(name)
    }

    /// The outer edges along local x and y.
    pub fn extent(&self) -> ((f64, f64), (f64, f64)) {
        let [x, y] = self.origin;
        (
            (x, x + self.columns as f64 * self.cell[0]),
            (y, y + self.rows as f64 * self.cell[1]),
        )
    }
}

/// A decoded point cloud.
pub struct Cloud {
    packed: Packed,
}

impl Cloud {
    fn new(c: PointCloud) -> Result<Self, String> {
        let stride = c.point_stride as usize;
        if stride == 0 {
            return Err("point_stride is 0".into());
        }
        let n = c.data.len() / stride;
        if n > MAX_ELEMENTS {
            return Err(format!("{n} points are too many"));
        }
        let packed = Packed::new(
            c.data.to_vec(),
            c.fields,
            (0..n).map(|i| i * stride).collect(),
            stride,
        )?;
        Ok(Self { packed })
    }

    /// The fields besides the positions.
    pub fn field_names(&self) -> Vec<String> {
        let mut v = self.packed.names();
        v.retain(|n| !matches!(n.as_str(), "x" | "y" | "z"));
        v
    }

    pub fn field(&self, name: &str) -> Result<Vec<f64>, String> {
        self.packed.field(name)
    }
}

/// The smallest positive spacing between distinct coordinates, a voxel size when the file
/// records none.
pub fn spacing(a: &[f64], b: &[f64]) -> Option<f64> {
    let mut best = f64::INFINITY;
    for v in [a, b] {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        s.sort_by(f64::total_cmp);
        for w in s.windows(2) {
            let d = w[1] - w[0];
            if d > 1e-9 * w[1].abs().max(1.0) {
                best = best.min(d);
            }
        }
    }
    best.is_finite().then_some(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slice_indices_and_order() {
        assert_eq!(slice_index("/wsmap/map/slice/12"), Some(12));
        assert_eq!(slice_index("/p/map/slice/0"), Some(0));
        assert_eq!(slice_index("/wsmap/map/slice"), None);
        assert_eq!(slice_index("/wsmap/map/slice/x"), None);
        let mut t = [
            "/wsmap/map/slice/10",
            "/wsmap/map/slice/2",
            "/wsmap/map/voxels",
        ];
        t.sort_by_key(|t| topic_order(t));
        assert_eq!(
            t,
            [
                "/wsmap/map/slice/2",
                "/wsmap/map/slice/10",
                "/wsmap/map/voxels"
            ]
        );
        let d = spacing(&[0.025, 0.075, 0.125], &[0.025]).unwrap();
        assert!((d - 0.05).abs() < 1e-12, "{d}");
        assert_eq!(spacing(&[1.0], &[2.0]), None);
    }
}

#[cfg(test)]
mod rotation_tests {
    fn rotate_back(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        wsmap_mcap::rotate_vector([-q[0], -q[1], -q[2], q[3]], v)
    }

    #[test]
    fn a_grid_turned_onto_the_xz_plane_has_its_corner_back_in_its_own_plane() {
        // Local x along world x, local y along world z: the rotation's columns are x, z, −y.
        let m = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]];
        let q = wsmap_mcap::rotation_to_quaternion(m);
        let local = rotate_back(q, [0.25, 0.7, -0.5]);
        assert!(
            (local[0] - 0.25).abs() < 1e-12 && (local[1] + 0.5).abs() < 1e-12,
            "{local:?}"
        );
        assert_eq!(
            rotate_back([0.0, 0.0, 0.0, 1.0], [1.0, 2.0, 3.0]),
            [1.0, 2.0, 3.0]
        );
    }
}
