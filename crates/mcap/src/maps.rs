//! Foxglove-native map messages: `foxglove.PointCloud`, `foxglove.Grid`, `foxglove.SceneUpdate`.
//!
//! These build the `foxglove::messages` prost types; the writer encodes them with
//! [`foxglove::Encode`], which also supplies the schema (name `foxglove.<Type>`, encoding
//! `protobuf`, data = the Foxglove `FileDescriptorSet`).

use foxglove::bytes::Bytes;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{
    Color, Grid, PackedElementField, PointCloud, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Timestamp, Vector2, Vector3,
};

/// The values of one named scalar field, one per point (or grid cell).
#[derive(Clone, Copy, Debug)]
pub enum FieldValues<'a> {
    /// Stored as `FLOAT32`.
    F32(&'a [f32]),
    /// Stored as `FLOAT64`.
    F64(&'a [f64]),
    /// Stored as `UINT8` (e.g. a singularity type or a class id).
    U8(&'a [u8]),
    /// Stored as `UINT32` (e.g. a count).
    U32(&'a [u32]),
}

impl FieldValues<'_> {
    fn len(&self) -> usize {
        match self {
            Self::F32(v) => v.len(),
            Self::F64(v) => v.len(),
            Self::U8(v) => v.len(),
            Self::U32(v) => v.len(),
        }
    }

    fn numeric_type(&self) -> NumericType {
        match self {
            Self::F32(_) => NumericType::Float32,
            Self::F64(_) => NumericType::Float64,
            Self::U8(_) => NumericType::Uint8,
            Self::U32(_) => NumericType::Uint32,
        }
    }

    fn size(&self) -> usize {
        match self {
            Self::U8(_) => 1,
            Self::F32(_) | Self::U32(_) => 4,
            Self::F64(_) => 8,
        }
    }

    /// Writes value `i` (little-endian, as Foxglove requires) at `out[..size]`.
    fn put(&self, i: usize, out: &mut [u8]) {
        match self {
            Self::F32(v) => out[..4].copy_from_slice(&v[i].to_le_bytes()),
            Self::F64(v) => out[..8].copy_from_slice(&v[i].to_le_bytes()),
            Self::U8(v) => out[0] = v[i],
            Self::U32(v) => out[..4].copy_from_slice(&v[i].to_le_bytes()),
        }
    }
}

/// A named scalar field of a point cloud or grid (e.g. `yoshikawa`, `fraction_singular`).
#[derive(Clone, Copy, Debug)]
pub struct ScalarField<'a> {
    /// Field name as shown in Foxglove's colour-by menu.
    pub name: &'a str,
    /// One value per point / cell.
    pub values: FieldValues<'a>,
}

impl<'a> ScalarField<'a> {
    /// A `FLOAT32` field.
    pub fn f32(name: &'a str, values: &'a [f32]) -> Self {
        Self {
            name,
            values: FieldValues::F32(values),
        }
    }

    /// A `FLOAT64` field.
    pub fn f64(name: &'a str, values: &'a [f64]) -> Self {
        Self {
            name,
            values: FieldValues::F64(values),
        }
    }

    /// A `UINT8` field.
    pub fn u8(name: &'a str, values: &'a [u8]) -> Self {
        Self {
            name,
            values: FieldValues::U8(values),
        }
    }

    /// A `UINT32` field.
    pub fn u32(name: &'a str, values: &'a [u32]) -> Self {
        Self {
            name,
            values: FieldValues::U32(values),
        }
    }
}

/// A point cloud: positions plus any number of named scalar fields, one value per point.
///
/// Packed as Foxglove's `PointCloud`: `x`, `y`, `z` as `FLOAT32` at offsets 0, 4, 8, then the
/// fields in order, each aligned to its own size; `point_stride` is rounded up to the largest
/// field size. Positions are in the writer's frame (`WriterOptions::frame_id`).
#[derive(Clone, Copy, Debug)]
pub struct PointCloudData<'a> {
    /// Point positions.
    pub positions: &'a [[f32; 3]],
    /// Extra per-point fields; each must have `positions.len()` values.
    pub fields: &'a [ScalarField<'a>],
}

/// A 2-D grid slice (Foxglove `Grid`): `row_count × column_count` cells, row-major
/// (cell `(row, col)` is value `row * column_count + col`; columns run along the grid's local
/// x axis, rows along its local y axis).
#[derive(Clone, Copy, Debug)]
pub struct GridData<'a> {
    /// Position of the corner of cell (0, 0) in the writer's frame.
    pub origin: [f64; 3],
    /// Orientation of the grid plane as a unit quaternion `[x, y, z, w]`; identity puts the
    /// grid in the x-y plane.
    pub orientation: [f64; 4],
    /// Cell size along local x and y.
    pub cell_size: [f64; 2],
    /// Number of columns (cells per row).
    pub column_count: u32,
    /// Number of rows.
    pub row_count: u32,
    /// Per-cell fields; each must have `row_count * column_count` values.
    pub fields: &'a [ScalarField<'a>],
}

/// One velocity/manipulability ellipsoid, drawn as a Foxglove `SpherePrimitive`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoid {
    /// Centre (e.g. the tool point).
    pub position: [f64; 3],
    /// Row-major 3×3 matrix whose **columns** are the unit principal axes (the SVD's `U`).
    /// A reflection (det = −1, which an SVD may return) is fixed by flipping the third axis,
    /// which leaves the ellipsoid unchanged.
    pub axes: [[f64; 3]; 3],
    /// Semi-axis lengths along the columns of `axes` (the singular values); the sphere's
    /// `size` is twice these (Foxglove sizes are diameters).
    pub semi_axes: [f64; 3],
    /// RGBA colour, each in 0..=1.
    pub color: [f64; 4],
}

impl Ellipsoid {
    /// Default colour: translucent blue.
    pub const DEFAULT_COLOR: [f64; 4] = [0.2, 0.4, 1.0, 0.5];

    /// An ellipsoid with [`Self::DEFAULT_COLOR`].
    pub fn new(position: [f64; 3], axes: [[f64; 3]; 3], semi_axes: [f64; 3]) -> Self {
        Self {
            position,
            axes,
            semi_axes,
            color: Self::DEFAULT_COLOR,
        }
    }
}

/// `v` rotated by the unit quaternion `q` (`[x, y, z, w]`); the conjugate `[-x, -y, -z, w]`
/// rotates back.
pub fn rotate_vector(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    // v' = v + 2w (u × v) + 2 u × (u × v)
    let u = [q[0], q[1], q[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [0, 1, 2].map(|i| v[i] + q[3] * t[i] + ut[i])
}

/// Converts a rotation matrix (row-major, columns = rotated x, y, z axes) to a unit quaternion
/// `[x, y, z, w]` with `w >= 0`. A reflection is first turned into a rotation by negating the
/// third column.
pub fn rotation_to_quaternion(m: [[f64; 3]; 3]) -> [f64; 4] {
    let mut m = m;
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if det < 0.0 {
        for row in &mut m {
            row[2] = -row[2];
        }
    }
    // Shepperd's method: branch on the largest diagonal term for numerical stability.
    let trace = m[0][0] + m[1][1] + m[2][2];
    let (x, y, z, w) = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        (
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
            0.25 * s,
        )
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        (
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[2][1] - m[1][2]) / s,
        )
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        (
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
            (m[0][2] - m[2][0]) / s,
        )
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        (
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
            (m[1][0] - m[0][1]) / s,
        )
    };
    let norm = (x * x + y * y + z * z + w * w).sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        // Degenerate input (zeros, NaN): fall back to identity rather than emit NaNs.
        return [0.0, 0.0, 0.0, 1.0];
    }
    // q and -q are the same rotation; pick w >= 0 so output is canonical.
    let sign = if w < 0.0 { -1.0 / norm } else { 1.0 / norm };
    [x * sign, y * sign, z * sign, w * sign]
}

/// A packed element layout: fields, their byte offsets and the element stride.
struct Packing<'a> {
    stride: usize,
    fields: Vec<PackedElementField>,
    columns: Vec<(usize, FieldValues<'a>)>,
}

/// Lays out `columns` (name, values) with natural alignment; checks every column has `n`
/// values and that names are unique.
fn pack_layout<'a>(
    columns: impl IntoIterator<Item = (&'a str, FieldValues<'a>)>,
    n: usize,
) -> Result<Packing<'a>, String> {
    let mut offset = 0usize;
    let mut align = 1usize;
    let mut fields: Vec<PackedElementField> = Vec::new();
    let mut placed = Vec::new();
    for (name, values) in columns {
        if name.is_empty() {
            return Err("a field has an empty name".to_owned());
        }
        if fields.iter().any(|f| f.name == name) {
            return Err(format!("field name {name:?} appears twice"));
        }
        if values.len() != n {
            return Err(format!(
                "field {name:?} has {} values, expected {n}",
                values.len()
            ));
        }
        let size = values.size();
        offset = offset.next_multiple_of(size);
        align = align.max(size);
        fields.push(PackedElementField {
            name: name.to_owned(),
            offset: offset as u32,
            r#type: values.numeric_type() as i32,
        });
        placed.push((offset, values));
        offset += size;
    }
    Ok(Packing {
        stride: offset.next_multiple_of(align),
        fields,
        columns: placed,
    })
}

impl Packing<'_> {
    /// Packs `n` elements, `stride` bytes apart; padding bytes are zero (deterministic output).
    fn pack(&self, n: usize) -> Vec<u8> {
        let mut data = vec![0u8; n * self.stride];
        for (offset, values) in &self.columns {
            for (i, element) in data.chunks_exact_mut(self.stride).enumerate() {
                values.put(i, &mut element[*offset..]);
            }
        }
        data
    }
}

fn identity_pose(position: [f64; 3], orientation: [f64; 4]) -> Pose {
    Pose {
        position: Some(Vector3 {
            x: position[0],
            y: position[1],
            z: position[2],
        }),
        orientation: Some(Quaternion {
            x: orientation[0],
            y: orientation[1],
            z: orientation[2],
            w: orientation[3],
        }),
    }
}

/// Deterministic message timestamp: the log time (ns since the epoch) as a Foxglove time.
pub(crate) fn timestamp(log_time_ns: u64) -> Timestamp {
    Timestamp::new(
        (log_time_ns / 1_000_000_000) as u32,
        (log_time_ns % 1_000_000_000) as u32,
    )
}

/// Builds a Foxglove `PointCloud` (x, y, z as FLOAT32, then the fields).
pub(crate) fn point_cloud(
    cloud: &PointCloudData<'_>,
    frame_id: &str,
    log_time_ns: u64,
) -> Result<PointCloud, String> {
    let n = cloud.positions.len();
    let xyz: [Vec<f32>; 3] =
        std::array::from_fn(|axis| cloud.positions.iter().map(|p| p[axis]).collect());
    for f in cloud.fields {
        if matches!(f.name, "x" | "y" | "z") {
            return Err(format!("field name {:?} is reserved for positions", f.name));
        }
    }
    let columns = [("x", 0), ("y", 1), ("z", 2)]
        .into_iter()
        .map(|(name, axis)| (name, FieldValues::F32(&xyz[axis])))
        .chain(cloud.fields.iter().map(|f| (f.name, f.values)));
    let packing = pack_layout(columns, n)?;
    Ok(PointCloud {
        timestamp: Some(timestamp(log_time_ns)),
        frame_id: frame_id.to_owned(),
        pose: Some(identity_pose([0.0; 3], [0.0, 0.0, 0.0, 1.0])),
        point_stride: packing.stride as u32,
        data: Bytes::from(packing.pack(n)),
        fields: packing.fields,
    })
}

/// Builds a Foxglove `Grid`.
pub(crate) fn grid(grid: &GridData<'_>, frame_id: &str, log_time_ns: u64) -> Result<Grid, String> {
    if grid.column_count == 0 || grid.row_count == 0 {
        return Err("a grid needs at least one row and one column".to_owned());
    }
    if grid.fields.is_empty() {
        return Err("a grid needs at least one field".to_owned());
    }
    let n = grid.column_count as usize * grid.row_count as usize;
    let packing = pack_layout(grid.fields.iter().map(|f| (f.name, f.values)), n)?;
    let row_stride = packing.stride * grid.column_count as usize;
    let row_stride = u32::try_from(row_stride).map_err(|_| "grid row is over 4 GiB".to_owned())?;
    Ok(Grid {
        timestamp: Some(timestamp(log_time_ns)),
        frame_id: frame_id.to_owned(),
        pose: Some(identity_pose(grid.origin, grid.orientation)),
        column_count: grid.column_count,
        cell_size: Some(Vector2 {
            x: grid.cell_size[0],
            y: grid.cell_size[1],
        }),
        row_stride,
        cell_stride: packing.stride as u32,
        data: Bytes::from(packing.pack(n)),
        fields: packing.fields,
    })
}

/// Builds a `SceneUpdate` with one entity `entity_id` holding one sphere per ellipsoid.
pub(crate) fn ellipsoids(
    entity_id: &str,
    ellipsoids: &[Ellipsoid],
    frame_id: &str,
    log_time_ns: u64,
) -> SceneUpdate {
    let spheres = ellipsoids
        .iter()
        .map(|e| SpherePrimitive {
            pose: Some(identity_pose(e.position, rotation_to_quaternion(e.axes))),
            size: Some(Vector3 {
                x: 2.0 * e.semi_axes[0].abs(),
                y: 2.0 * e.semi_axes[1].abs(),
                z: 2.0 * e.semi_axes[2].abs(),
            }),
            color: Some(Color {
                r: e.color[0],
                g: e.color[1],
                b: e.color[2],
                a: e.color[3],
            }),
        })
        .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(log_time_ns)),
            frame_id: frame_id.to_owned(),
            id: entity_id.to_owned(),
            // Lifetime unset = keep until replaced; the map is static.
            frame_locked: true,
            spheres,
            ..Default::default()
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::rotate_vector as rotate;

    #[test]
    fn quaternion_maps_unit_axes_to_columns() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mats = [
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            // 90° about z
            [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            // 180° about x (trace < 0 branch)
            [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
            // 180° about y and about z
            [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
            [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
            // 45° about x
            [[1.0, 0.0, 0.0], [0.0, s, -s], [0.0, s, s]],
        ];
        for m in mats {
            let q = rotation_to_quaternion(m);
            assert!(q[3] >= 0.0);
            for col in 0..3 {
                let mut e = [0.0; 3];
                e[col] = 1.0;
                let r = rotate(q, e);
                for row in 0..3 {
                    assert!((r[row] - m[row][col]).abs() < 1e-12, "{m:?} col {col}");
                }
            }
        }
    }

    #[test]
    fn reflection_is_made_proper() {
        // det = -1: x, y kept, z flipped back.
        let m = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        assert_eq!(rotation_to_quaternion(m), [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn f64_fields_are_aligned() {
        let a = [1.0f64, 2.0];
        let b = [3u8, 4];
        let fields = [
            ("x", FieldValues::F32(&[0.0, 0.0])),
            ("y", FieldValues::F32(&[0.0, 0.0])),
            ("z", FieldValues::F32(&[0.0, 0.0])),
            ("a", FieldValues::F64(&a)),
            ("b", FieldValues::U8(&b)),
        ];
        let p = pack_layout(fields, 2).unwrap();
        let offsets: Vec<u32> = p.fields.iter().map(|f| f.offset).collect();
        assert_eq!(offsets, [0, 4, 8, 16, 24]);
        assert_eq!(p.stride, 32);
        let data = p.pack(2);
        assert_eq!(&data[32 + 16..32 + 24], &2.0f64.to_le_bytes());
        assert_eq!(data[32 + 24], 4);
    }
}
