//! Sample data and a writer used by several test files.
#![allow(dead_code)] // not every helper is used by the current tests

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, UNIX_EPOCH};

use wsmap_mcap::*;

/// A fresh, empty directory for one test under cargo's per-target temp dir.
pub fn test_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("wsmap-mcap-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub const MEASURES: [&str; 3] = ["yoshikawa", "inv_condition", "sigma_min"];
pub const DIM_Q: usize = 3;
pub const DIM_SIGMA: usize = 2;

/// Column data for `n` configurations starting at global index `start`, with awkward values
/// (negative zero, subnormals, huge numbers) to prove bit-exact round trips.
#[derive(Clone, Debug, PartialEq)]
pub struct Columns {
    pub index: Vec<u64>,
    pub q: Vec<f64>,
    pub sigma: Vec<f64>,
    pub measures: Vec<Vec<f64>>,
    pub flags: Vec<u32>,
    pub case: Vec<u32>,
    pub singularity_type: Vec<u32>,
}

impl Columns {
    pub fn new(start: u64, n: usize) -> Self {
        let index: Vec<u64> = (0..n as u64).map(|i| start + i * 7).collect();
        let special = [-0.0, 5e-324, 1.7976931348623157e308, -1.25, 0.1];
        let q = (0..n * DIM_Q)
            .map(|k| {
                if k < special.len() {
                    special[k]
                } else {
                    (k as f64 * 0.37).sin()
                }
            })
            .collect();
        let sigma = (0..n * DIM_SIGMA).map(|k| 1.0 / (k as f64 + 1.0)).collect();
        let measures = (0..MEASURES.len())
            .map(|m| {
                (0..n)
                    .map(|i| (i as f64 + 1.0) * (m as f64 + 0.5) / 3.0)
                    .collect()
            })
            .collect();
        Self {
            index,
            q,
            sigma,
            measures,
            flags: (0..n as u32).map(|i| i % 4).collect(),
            case: (0..n as u32).map(|i| 1000 + i).collect(),
            singularity_type: (0..n as u32).map(|i| i % 4).collect(),
        }
    }

    pub fn write(&self, w: &mut MapWriter, ch: ConfigurationChannel) -> Result<()> {
        let measures: Vec<&[f64]> = self.measures.iter().map(Vec::as_slice).collect();
        w.write_configurations(
            ch,
            &ConfigurationBatch {
                index: &self.index,
                q: &self.q,
                sigma: &self.sigma,
                measures: &measures,
                flags: &self.flags,
                case: &self.case,
                singularity_type: &self.singularity_type,
            },
        )
    }
}

/// The voxel cloud written by [`write_sample`].
pub struct Voxels {
    pub positions: Vec<[f32; 3]>,
    pub yoshikawa: Vec<f32>,
    pub best_yoshikawa: Vec<f64>,
    pub count: Vec<u32>,
}

pub fn voxels() -> Voxels {
    let positions: Vec<[f32; 3]> = (0..50)
        .map(|i| {
            let f = i as f32;
            [f * 0.1, -f * 0.25, f.sqrt()]
        })
        .collect();
    Voxels {
        yoshikawa: (0..50).map(|i| i as f32 / 7.0).collect(),
        best_yoshikawa: (0..50).map(|i| (i as f64).cos()).collect(),
        count: (0..50).map(|i| i * 3).collect(),
        positions,
    }
}

pub fn run_info() -> RunInfo {
    RunInfo {
        job: "[job]\nname = \"test\"\nsamples = 10\n".to_owned(),
        wsmap_version: "9.9.9".to_owned(),
        svd_backend: "faer".to_owned(),
        host: "testhost".to_owned(),
        start_time: Some(UNIX_EPOCH + Duration::from_nanos(1_700_000_000_123_456_789)),
        extra: BTreeMap::from([("seed".to_owned(), "42".to_owned())]),
    }
}

pub fn options(compression: Compression) -> WriterOptions {
    WriterOptions {
        compression,
        // Small chunks so the file has several of them.
        chunk_size: 4096,
        run: run_info(),
        ..WriterOptions::default()
    }
}

/// Batches written by [`write_sample`]: sizes chosen to include an empty batch.
pub fn batches() -> Vec<Columns> {
    vec![
        Columns::new(0, 40),
        Columns::new(1000, 0),
        Columns::new(5000, 300),
    ]
}

pub fn summary_map() -> BTreeMap<String, String> {
    BTreeMap::from([
        ("global_yoshikawa_mean".to_owned(), "0.123".to_owned()),
        ("configurations".to_owned(), "340".to_owned()),
    ])
}

/// Writes a file with every channel kind and returns its path (after `finish(complete)`).
pub fn write_sample(path: &Path, options: WriterOptions, complete: bool) -> PathBuf {
    let mut w = MapWriter::create(path, options).unwrap();
    let layout = ConfigurationLayout::new(DIM_Q as u32, DIM_SIGMA as u32, &MEASURES);
    let cfg = w
        .add_configuration_channel(TOPIC_CONFIGURATIONS, layout)
        .unwrap();
    let vox_ch = w.add_point_cloud_channel(TOPIC_VOXELS).unwrap();
    let sing_ch = w.add_point_cloud_channel(TOPIC_SINGULARITIES).unwrap();
    let grid_ch = w.add_grid_channel(TOPIC_SLICE).unwrap();
    let scene_ch = w.add_scene_channel(TOPIC_ELLIPSOIDS).unwrap();

    for b in batches() {
        b.write(&mut w, cfg).unwrap();
    }
    let v = voxels();
    w.write_point_cloud(
        vox_ch,
        &PointCloudData {
            positions: &v.positions,
            fields: &[
                ScalarField::f32("yoshikawa", &v.yoshikawa),
                ScalarField::f64("best_yoshikawa", &v.best_yoshikawa),
                ScalarField::u32("count", &v.count),
            ],
        },
    )
    .unwrap();
    w.write_singularities(
        sing_ch,
        &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]],
        &[1, 2, 3],
        &[ScalarField::f32("sigma_min", &[0.0, 1e-9, 2e-9])],
    )
    .unwrap();
    let cells: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
    let frac: Vec<f64> = (0..12).map(|i| i as f64 / 12.0).collect();
    w.write_grid(
        grid_ch,
        &GridData {
            origin: [-1.0, -2.0, 0.5],
            orientation: [0.0, 0.0, 0.0, 1.0],
            cell_size: [0.1, 0.2],
            column_count: 4,
            row_count: 3,
            fields: &[
                ScalarField::f32("best_yoshikawa", &cells),
                ScalarField::f64("fraction_singular", &frac),
            ],
        },
    )
    .unwrap();
    w.write_ellipsoids(scene_ch, "ellipsoids", &ellipsoids())
        .unwrap();
    w.set_summary(summary_map());
    w.finish(complete).unwrap()
}

pub fn ellipsoids() -> Vec<Ellipsoid> {
    // 90° about z: local x -> world y.
    let rz = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    vec![
        Ellipsoid::new([0.5, 0.0, 1.0], rz, [0.3, 0.2, 0.1]),
        Ellipsoid {
            color: [1.0, 0.0, 0.0, 1.0],
            ..Ellipsoid::new([0.0, 0.5, 1.0], id, [0.05, 0.0, 0.4])
        },
    ]
}
