//! The job file (TOML, unknown fields rejected): which mechanism, which configurations, which
//! task and maps, where the output goes. Relative paths are relative to the job file, except
//! `output.path`, which (like `-o`) is relative to the working directory.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use wsmap_analysis::{PenaltyForm, TaskSelection, Tolerances};
use wsmap_mechanism::error::{clip, read_text, toml_message, MAX_MAGNITUDE, MAX_NAME};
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

impl TaskSpec {
    /// The fields checked when the job is loaded, so that the messages name them.
    fn check(&self, bad: &dyn Fn(&str, String, &str) -> EngineError) -> Result<(), EngineError> {
        if let Some(rows) = &self.rows {
            if let Err(e) = TaskSelection::parse(rows) {
                let why = match e {
                    wsmap_analysis::AnalysisError::Task { message, .. } => message,
                    e => e.to_string(),
                };
                return Err(bad("task.rows", format!("{:?}", clip(rows)), &clip(&why)));
            }
        }
        if let Some(l) = self.length {
            if !(l.is_finite() && l > 0.0 && l <= MAX_MAGNITUDE) {
                return Err(bad(
                    "task.length",
                    format!("{l:?}"),
                    "the characteristic length must be a finite number of metres > 0 and ≤ 1e6",
                ));
            }
        }
        if let Some(w) = &self.weight {
            if !["none", "velocity", "effort", "both"].contains(&w.as_str()) {
                return Err(bad(
                    "task.weight",
                    format!("{:?}", clip(w)),
                    "must be none, velocity, effort or both",
                ));
            }
        }
        if let Some(p) = &self.penalty {
            if PenaltyForm::parse(p).is_none() {
                return Err(bad(
                    "task.penalty",
                    format!("{:?}", clip(p)),
                    "must be normalized or tsai",
                ));
            }
        }
        Ok(())
    }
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
    /// Near-singular: a valid configuration, not singular, whose 1/κ is below this (κ above
    /// its inverse); 0 turns the class off. Counted per voxel and drawn as its own map.
    #[serde(default = "default_near_singular")]
    pub near_singular: f64,
    /// At most this many points in the near-singularity map (the first ones by index).
    #[serde(default = "default_max_singular")]
    pub max_near_singular_points: usize,
    /// Ellipsoids drawn for a decimated subset of this many configurations (0: none).
    #[serde(default = "default_ellipsoids")]
    pub ellipsoids: usize,
    /// Factor on the drawn ellipsoids' semi-axes (m per unit of the task rates). Default:
    /// chosen so that the largest drawn semi-axis is [`AUTO_ELLIPSOID_FRACTION`] of the
    /// workspace's diagonal.
    #[serde(default)]
    pub ellipsoid_scale: Option<f64>,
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
            near_singular: default_near_singular(),
            max_near_singular_points: default_max_singular(),
            ellipsoids: default_ellipsoids(),
            ellipsoid_scale: None,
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
/// κ > 1000: ill-conditioned by the usual rule of thumb; on the UR5 example about 3% of the
/// sampled configurations, lying along the singular surfaces.
fn default_near_singular() -> f64 {
    1e-3
}
/// The largest drawn ellipsoid's semi-axis as a fraction of the workspace's diagonal, by
/// default (`maps.ellipsoid_scale` unset).
pub const AUTO_ELLIPSOID_FRACTION: f64 = 0.05;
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

/// Finest `maps.voxel_resolution` (m): far below any robot's repeatability, and coarse enough
/// that a voxel key of any reachable position is exact.
pub const MIN_VOXEL_RESOLUTION: f64 = 1e-6;
/// Most voxels a map may ask for (each takes a 32-byte slot of a table at most half full):
/// 16 777 216 voxels, 1 GiB.
pub const MAX_VOXELS: u64 = 1 << 24;
/// Longest path in a job file, in bytes (beyond any file system's limit).
const MAX_PATH: usize = 1024;

impl Job {
    /// Parse a job's text; `path` names it in errors and anchors relative paths.
    pub fn from_str(text: &str, path: &Path) -> Result<Self, EngineError> {
        let mut job: Job = toml::from_str(text).map_err(|e| EngineError::Job {
            file: path.to_path_buf(),
            message: toml_message(text, &e),
        })?;
        // Checked before the paths are joined to the job's directory: the message quotes them.
        let long_path = [
            ("mechanism", Some(&job.mechanism)),
            ("sampler.file", job.sampler.file.as_ref()),
            ("output.path", job.output.path.as_ref()),
        ]
        .into_iter()
        .find_map(|(f, p)| p.filter(|p| p.as_os_str().len() > MAX_PATH).map(|p| (f, p)));
        if let Some((field, p)) = long_path {
            return Err(EngineError::Job {
                file: path.to_path_buf(),
                message: format!(
                    "field `{field}`: a path may have at most {MAX_PATH} bytes (got {:?}, {} bytes)",
                    clip(&p.to_string_lossy()),
                    p.as_os_str().len()
                ),
            });
        }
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
        if !(r == 0.0 || (MIN_VOXEL_RESOLUTION..=MAX_MAGNITUDE).contains(&r)) {
            return Err(bad(
                "maps.voxel_resolution",
                format!("{r:?}"),
                "must be 0 (no map) or a number of metres between 1e-6 and 1e6",
            ));
        }
        if !["zstd", "lz4", "none"].contains(&job.output.compression.as_str()) {
            return Err(bad(
                "output.compression",
                format!("{:?}", clip(&job.output.compression)),
                "must be zstd, lz4 or none",
            ));
        }
        if job.svd.chars().count() > MAX_NAME {
            return Err(bad(
                "svd",
                format!("{:?}", clip(&job.svd)),
                "is not a backend name (`wsmap bench svd` lists them)",
            ));
        }
        job.task.check(&bad)?;
        for (name, value) in [
            ("constraint", job.tolerances.constraint),
            ("active", job.tolerances.active),
            ("unstable", job.tolerances.unstable),
            ("singular", job.tolerances.singular),
        ] {
            if let Some(v) = value.filter(|v| !(*v > 0.0 && *v < 1.0)) {
                return Err(bad(
                    &format!("tolerances.{name}"),
                    format!("{v:?}"),
                    "must be a number in (0, 1)",
                ));
            }
        }
        if let Some(v) = job
            .maps
            .ellipsoid_scale
            .filter(|v| !(*v > 0.0 && *v <= 1e6))
        {
            return Err(bad(
                "maps.ellipsoid_scale",
                format!("{v:?}"),
                "must be a number in (0, 1e6] (or left out: automatic)",
            ));
        }
        let t = job.maps.near_singular;
        if !(0.0..1.0).contains(&t) {
            return Err(bad(
                "maps.near_singular",
                format!("{t:?}"),
                "must be a number in [0, 1) (a bound on 1/κ; 0 turns the class off)",
            ));
        }
        for (i, s) in job.maps.slices.iter().enumerate() {
            let names = s.columns.iter().chain(s.fixed.keys());
            if let Some(name) = names.into_iter().find(|n| n.chars().count() > MAX_NAME) {
                return Err(bad(
                    &format!("maps.slices[{i}]"),
                    format!("{:?}", clip(name)),
                    "is not a column name (at most 200 characters)",
                ));
            }
            if s.columns[0] == s.columns[1] {
                return Err(bad(
                    &format!("maps.slices[{i}].columns"),
                    format!("{:?}", s.columns),
                    "needs two different columns",
                ));
            }
            let bounded = |v: f64| v.is_finite() && v.abs() <= MAX_MAGNITUDE;
            if let Some(r) = s.ranges {
                if !r
                    .iter()
                    .all(|[lo, hi]| bounded(*lo) && bounded(*hi) && lo < hi)
                {
                    return Err(bad(
                        &format!("maps.slices[{i}].ranges"),
                        format!("{r:?}"),
                        "each must be [lo, hi] with lo < hi, finite, within ±1e6",
                    ));
                }
            }
            if let Some((name, v)) = s.fixed.iter().find(|(_, v)| !bounded(**v)) {
                return Err(bad(
                    &format!("maps.slices[{i}].fixed.{name}"),
                    format!("{v:?}"),
                    "must be a finite number within ±1e6",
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

    /// Refuses a voxel map that could take more than [`MAX_VOXELS`] voxels: at most one per
    /// configuration, and at most the voxels of the cube that bounds the task positions the
    /// `sampler`'s ranges can reach.
    pub fn check_voxels(
        &self,
        file: &Path,
        model: &wsmap_mechanism::Model,
        sampler: &wsmap_sampler::Sampler,
        configurations: u64,
    ) -> Result<(), EngineError> {
        let res = self.maps.voxel_resolution;
        if res == 0.0 {
            return Ok(());
        }
        let reach = model.position_bound(&sampler.ranges());
        // A span of 2·reach meets at most ⌊2·reach/res⌋ + 2 cells per axis.
        let per_axis = (2.0 * reach / res).floor() + 2.0;
        let asks = (per_axis.powi(3)).min(configurations as f64);
        if asks <= MAX_VOXELS as f64 {
            return Ok(());
        }
        let coarsest = 2.0 * reach / ((MAX_VOXELS as f64).cbrt() - 2.0);
        Err(EngineError::Job {
            file: file.to_path_buf(),
            message: format!(
                "field `maps.voxel_resolution`: the map asks for up to {asks:.0} voxels at {res:?} m \
                 ({configurations} configurations; task positions within {reach:.3e} m of the origin), \
                 more than the limit of {MAX_VOXELS}: choose at least {:.2e} m, or 0 to turn the map off",
                coarsest * (1.0 + 1e-9)
            ),
        })
    }

    pub fn load(path: &Path) -> Result<(Self, String), EngineError> {
        let text = read_text(path).map_err(|e| EngineError::Job {
            file: path.to_path_buf(),
            message: format!("cannot read: {e}"),
        })?;
        Ok((Self::from_str(&text, path)?, text))
    }
}
