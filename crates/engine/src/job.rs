//! The job file (TOML, unknown fields rejected): which mechanism, which configurations, which
//! task and maps, where the output goes. Relative paths are relative to the job file, except
//! `output.path`, which (like `-o`) is relative to the working directory.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use wsmap_analysis::Tolerances;
use wsmap_sampler::SamplerSpec;

use crate::EngineError;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// Mechanism file (see docs/mechanism-format.md).
    pub mechanism: PathBuf,
    /// Which configurations to evaluate.
    pub sampler: SamplerSpec,
    #[serde(default)]
    pub task: TaskSpec,
    #[serde(default)]
    pub maps: MapsSpec,
    #[serde(default)]
    pub output: OutputSpec,
    /// SVD backend name (`wsmap bench svd` lists them).
    #[serde(default = "default_svd")]
    pub svd: String,
    /// Worker threads; 0 = all cores.
    #[serde(default)]
    pub threads: usize,
    /// Configurations per chunk (a unit of work and of the raw MCAP output).
    #[serde(default = "default_chunk")]
    pub chunk_size: usize,
    #[serde(default)]
    pub tolerances: ToleranceSpec,
}

/// The default backend, chosen from `wsmap bench svd` (docs/jobs.md): the lockstep Jacobi is
/// the fastest per matrix and keeps relative accuracy; paths it does not cover use the scalar
/// Jacobi.
fn default_svd() -> String {
    "jacobi-batch".into()
}
fn default_chunk() -> usize {
    4096
}

/// `[task]`: the task rows and weights of the ellipsoids.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// `all`, `trans`, `rot`, `planar` or a list like `vx,vy,wz`; default: the mechanism's.
    pub rows: Option<String>,
    /// Characteristic length (m) multiplying the rotation rows.
    pub length: Option<f64>,
    /// Joint-limit weighting: `none` (default), `velocity`, `effort` or `both`.
    pub weight: Option<String>,
    /// Joint-limit penalty: `normalized` (default) or `tsai` (docs/theory.md §4).
    pub penalty: Option<String>,
}

/// `[maps]`: what to aggregate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapsSpec {
    /// Edge of the cubic voxels of the task-position map (m); 0 turns the map off.
    #[serde(default = "default_resolution")]
    pub voxel_resolution: f64,
    /// Write the singularity map (configurations flagged singular or unstable).
    #[serde(default = "yes")]
    pub singularities: bool,
    /// At most this many points in the singularity map (the first ones by index).
    #[serde(default = "default_max_singular")]
    pub max_singular_points: usize,
    /// Ellipsoids drawn for a decimated subset of this many configurations (0: none).
    #[serde(default = "default_ellipsoids")]
    pub ellipsoids: usize,
    /// 2-D slices over two configuration columns, the others fixed.
    #[serde(default)]
    pub slices: Vec<SliceSpec>,
}

impl Default for MapsSpec {
    fn default() -> Self {
        Self {
            voxel_resolution: default_resolution(),
            singularities: true,
            max_singular_points: default_max_singular(),
            ellipsoids: default_ellipsoids(),
            slices: Vec::new(),
        }
    }
}

fn default_resolution() -> f64 {
    0.05
}
fn yes() -> bool {
    true
}
fn default_max_singular() -> usize {
    100_000
}
fn default_ellipsoids() -> usize {
    200
}

/// `[[maps.slices]]`: a grid over two columns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SliceSpec {
    /// The two configuration columns spanning the slice.
    pub columns: [String; 2],
    /// Cells along each of the two columns.
    #[serde(default = "default_slice_count")]
    pub counts: [u64; 2],
    /// Ranges of the two columns; default: their limits.
    pub ranges: Option<[[f64; 2]; 2]>,
    /// Values of the other columns; default: the middle of their limits, else the
    /// mechanism's home pose, else 0.
    #[serde(default)]
    pub fixed: BTreeMap<String, f64>,
}

fn default_slice_count() -> [u64; 2] {
    [101, 101]
}

/// `[output]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// The MCAP file (relative to the working directory); `-o` overrides it.
    pub path: Option<PathBuf>,
    /// Also write every configuration's record (columnar batches, one message per chunk).
    #[serde(default)]
    pub raw: bool,
    /// `zstd` (default), `lz4` or `none`.
    #[serde(default = "default_compression")]
    pub compression: String,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            path: None,
            raw: false,
            compression: default_compression(),
        }
    }
}

fn default_compression() -> String {
    "zstd".into()
}

/// `[tolerances]` (docs/theory.md §5); omitted fields keep their defaults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToleranceSpec {
    pub constraint: Option<f64>,
    pub active: Option<f64>,
    pub unstable: Option<f64>,
    pub singular: Option<f64>,
}

impl ToleranceSpec {
    pub fn resolve(&self) -> Tolerances {
        let d = Tolerances::default();
        Tolerances {
            constraint: self.constraint.unwrap_or(d.constraint),
            active: self.active.unwrap_or(d.active),
            unstable: self.unstable.unwrap_or(d.unstable),
            singular: self.singular.unwrap_or(d.singular),
        }
    }
}

impl Job {
    /// Parse a job's text; `path` names it in errors and anchors relative paths.
    pub fn from_str(text: &str, path: &Path) -> Result<Self, EngineError> {
        let mut job: Job = toml::from_str(text).map_err(|e| EngineError::Job {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        if job.mechanism.is_relative() {
            job.mechanism = dir.join(&job.mechanism);
        }
        job.sampler.resolve_paths(dir);
        let bad = |field: &str, value: String, why: &str| EngineError::Job {
            file: path.to_path_buf(),
            message: format!("field `{field}`: {why} (got {value})"),
        };
        if job.chunk_size == 0 || job.chunk_size > 1 << 20 {
            return Err(bad(
                "chunk_size",
                job.chunk_size.to_string(),
                "must be between 1 and 1048576",
            ));
        }
        let r = job.maps.voxel_resolution;
        if !(r.is_finite() && r >= 0.0) {
            return Err(bad(
                "maps.voxel_resolution",
                r.to_string(),
                "must be a finite number ≥ 0 (0 turns it off)",
            ));
        }
        if !["zstd", "lz4", "none"].contains(&job.output.compression.as_str()) {
            return Err(bad(
                "output.compression",
                job.output.compression.clone(),
                "must be zstd, lz4 or none",
            ));
        }
        for (i, s) in job.maps.slices.iter().enumerate() {
            if s.columns[0] == s.columns[1] {
                return Err(bad(
                    &format!("maps.slices[{i}].columns"),
                    format!("{:?}", s.columns),
                    "needs two different columns",
                ));
            }
            if s.counts.iter().any(|c| !(2..=10_000).contains(c)) {
                return Err(bad(
                    &format!("maps.slices[{i}].counts"),
                    format!("{:?}", s.counts),
                    "each must be between 2 and 10000",
                ));
            }
        }
        Ok(job)
    }

    pub fn load(path: &Path) -> Result<(Self, String), EngineError> {
        let text = std::fs::read_to_string(path).map_err(|e| EngineError::Job {
            file: path.to_path_buf(),
            message: format!("cannot read: {e}"),
        })?;
        Ok((Self::from_str(&text, path)?, text))
    }
}
