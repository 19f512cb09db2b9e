//! The job's `[sampler]` table.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::clip;
use crate::{
    count_for_step, Axis, ExplicitList, Grid, GridAxis, Halton, Limit, Sampler, SamplerError,
    Sobol, UniformRandom, MAX_VALUE,
};

/// Which sampler a `[sampler]` table describes (its `kind` field).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// `kind = "grid"`: full Cartesian grid ([`Grid`]).
    Grid,
    /// `kind = "random"`: seeded uniform random ([`UniformRandom`]).
    Random,
    /// `kind = "sobol"`: Sobol' sequence, scrambled when `seed` is set ([`Sobol`]).
    Sobol,
    /// `kind = "halton"`: Halton sequence, scrambled when `seed` is set ([`Halton`]).
    Halton,
    /// `kind = "list"`: rows of a CSV file ([`ExplicitList`]).
    List,
}

impl fmt::Display for SamplerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SamplerKind::Grid => "grid",
            SamplerKind::Random => "random",
            SamplerKind::Sobol => "sobol",
            SamplerKind::Halton => "halton",
            SamplerKind::List => "list",
        })
    }
}

/// The `[sampler]` table of a job: which configurations to evaluate.
///
/// Configuration columns are the mechanism's, in its order; their names and default ranges
/// (the joint limits) are given to [`SamplerSpec::build`]. Unknown fields are rejected, and so
/// are fields that the chosen `kind` does not use.
///
/// | field | kinds | meaning |
/// |---|---|---|
/// | `kind` | all | `"grid"`, `"random"`, `"sobol"`, `"halton"` or `"list"` |
/// | `count` | grid | points per axis, for every axis without its own `count`/`step` |
/// | `count` | random, sobol, halton | total number of configurations (required) |
/// | `step` | grid | largest spacing, for every axis without its own `count`/`step` |
/// | `seed` | random | seed of the stream (default 0) |
/// | `seed` | sobol, halton | scrambling seed; omitted: the standard unscrambled sequence |
/// | `axes` | grid, random, sobol, halton | one [`AxisSpec`] per column, in column order |
/// | `fixed` | grid, random, sobol, halton | `{ column-name = value }`: columns held constant |
/// | `file` | list | CSV file of configurations (required) |
/// | `max_configurations` | all | size limit for this job (replaces the engine's default) |
///
/// A set larger than the limit (100 million by default) is refused up front; the message gives
/// its size and says to set `max_configurations = N` or pass `--yes-large`.
///
/// Grid — 2-D joint-space slice of a 6-joint arm, the other joints held fixed:
///
/// ```toml
/// [sampler]
/// kind = "grid"
/// count = 201                # points per gridded axis (both joint limits included)
/// fixed = { q3 = 0.0, q4 = 1.5708, q5 = 0.0, q6 = 0.0 }
/// ```
///
/// Grid with per-axis settings (one entry per column; `{}` keeps the defaults):
///
/// ```toml
/// [sampler]
/// kind = "grid"
/// axes = [
///   { name = "q1", lower = -3.1416, upper = 3.1416, step = 0.05 },
///   { count = 64 },
///   { value = 0.25 },          # fixed column
/// ]
/// ```
///
/// Random, Sobol', Halton:
///
/// ```toml
/// [sampler]
/// kind = "sobol"             # or "random", "halton"
/// count = 1048576            # prefer 2^k for Sobol'
/// seed = 7                   # Owen scrambling; omit for the plain sequence
/// axes = [{}, { lower = -1.0, upper = 1.0 }, {}]
/// ```
///
/// Explicit list:
///
/// ```toml
/// [sampler]
/// kind = "list"
/// file = "configs.csv"       # same format as `wsmap eval` CONFIGS.csv
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamplerSpec {
    /// Sampler kind.
    pub kind: SamplerKind,
    /// Grid: points per axis for axes without their own `count`/`step` (at least 1).
    /// Random, Sobol', Halton: total number of configurations (at least 1; Sobol' at most
    /// 2^32).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u64>,
    /// Grid only: largest spacing between points for axes without their own `count`/`step`
    /// (see [`AxisSpec::step`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
    /// Random: stream seed (default 0). Sobol', Halton: scrambling seed; without it the
    /// standard unscrambled sequence is used. Not used by grid and list.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Per-column settings, exactly one entry per configuration column, in column order.
    /// Omitted: every column uses its defaults.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<Vec<AxisSpec>>,
    /// Columns held constant, by name: `fixed = { q3 = 0.0 }` is the same as
    /// `value = 0.0` in that column's `axes` entry. Values need not lie within the joint
    /// limits.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fixed: BTreeMap<String, f64>,
    /// List only: the CSV file (see [`ExplicitList`]); a relative path is taken relative to
    /// the job file once the engine calls [`SamplerSpec::resolve_paths`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Largest number of configurations this job may produce; replaces the engine's default
    /// limit. Set it to the size that an error message reports to confirm a large run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_configurations: Option<u64>,
}

/// One entry of `sampler.axes`: the settings of one configuration column.
///
/// All fields are optional; `{}` keeps the column's defaults (its joint limits).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Column name; if given it must match the mechanism's column at this position (a guard
    /// against entries in the wrong order).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Lower end of the range (default: the column's lower joint limit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    /// Upper end of the range (default: the column's upper joint limit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
    /// Grid only: number of points on this axis, both ends included (at least 1; 1 gives the
    /// midpoint of the range).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u64>,
    /// Grid only: largest spacing between points. The count is
    /// `ceil((upper − lower) / step) + 1` (1e-9 relative tolerance, so a range that the step
    /// divides evenly, like 0.1 over `[0, 1]`, gets exactly 11 points), and the points are
    /// spread evenly with both ends included, so the spacing is `step` or a little less.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
    /// Hold the column constant at this value (no other field may be set then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
}

/// A column after applying the spec to its defaults.
struct Column {
    axis: Axis,
    count: Option<u64>,
    step: Option<f64>,
}

impl SamplerSpec {
    /// A spec of `kind` with every optional field unset.
    pub fn new(kind: SamplerKind) -> Self {
        SamplerSpec {
            kind,
            count: None,
            step: None,
            seed: None,
            axes: None,
            fixed: BTreeMap::new(),
            file: None,
            max_configurations: None,
        }
    }

    /// Makes a relative `file` relative to `base_dir` (the directory of the job file).
    pub fn resolve_paths(&mut self, base_dir: &Path) {
        if let Some(file) = &self.file {
            if file.is_relative() {
                self.file = Some(base_dir.join(file));
            }
        }
    }

    /// Validates the spec against the mechanism's columns and builds the sampler.
    ///
    /// `defaults` has one [`Axis`] per configuration column: its name and joint limits
    /// (non-finite limits mean "none" and must then be given in `sampler.axes`). `limit` is
    /// the engine's size limit, replaced by `max_configurations` when the job sets it. A
    /// `list` reads its file here.
    pub fn build(&self, defaults: &[Axis], limit: Limit) -> Result<Sampler, SamplerError> {
        self.check_fields_for_kind()?;
        if defaults.is_empty() {
            return Err(SamplerError::invalid(
                "sampler",
                "0 columns",
                "the mechanism has no configuration columns to sample",
            ));
        }
        let limit = match self.max_configurations {
            Some(0) => {
                return Err(SamplerError::invalid(
                    "sampler.max_configurations",
                    0,
                    "must be at least 1",
                ))
            }
            Some(max) => Limit { max, ..limit },
            None => limit,
        };
        let sampler = match self.kind {
            SamplerKind::List => self.build_list(defaults)?,
            SamplerKind::Grid => Sampler::Grid(Grid::new(self.grid_axes(defaults)?)?),
            kind => {
                let axes = self
                    .columns(defaults)?
                    .into_iter()
                    .map(|c| c.axis)
                    .collect();
                // Checked present by `check_fields_for_kind`.
                let count = self.count.unwrap_or(0);
                match kind {
                    SamplerKind::Random => {
                        Sampler::Random(UniformRandom::new(axes, count, self.seed.unwrap_or(0))?)
                    }
                    SamplerKind::Sobol => Sampler::Sobol(Sobol::new(axes, count, self.seed)?),
                    _ => Sampler::Halton(Halton::new(axes, count, self.seed)?),
                }
            }
        };
        limit.check(sampler.len(), &sampler.describe())?;
        Ok(sampler)
    }

    /// Rejects fields the kind does not use and requires those it needs.
    fn check_fields_for_kind(&self) -> Result<(), SamplerError> {
        let kind = self.kind;
        let unused = |field: &str, value: String, why: &str| {
            Err(SamplerError::invalid(
                format!("sampler.{field}"),
                value,
                format!("not used by kind = \"{kind}\"{why}"),
            ))
        };
        match kind {
            SamplerKind::List => {
                let why = " (the configurations are the rows of sampler.file)";
                if let Some(v) = self.count {
                    return unused("count", v.to_string(), why);
                }
                if let Some(v) = self.step {
                    return unused("step", format!("{v:?}"), why);
                }
                if let Some(v) = self.seed {
                    return unused("seed", v.to_string(), why);
                }
                if let Some(v) = &self.axes {
                    return unused("axes", format!("[{} entries]", v.len()), why);
                }
                if let Some((name, v)) = self.fixed.iter().next() {
                    return unused(&format!("fixed.{}", clip(name)), format!("{v:?}"), why);
                }
                if self.file.is_none() {
                    return Err(SamplerError::missing(
                        "sampler.file",
                        "kind = \"list\" needs the CSV file of configurations",
                    ));
                }
            }
            SamplerKind::Grid => {
                if let Some(v) = self.seed {
                    return unused("seed", v.to_string(), " (a grid is not random)");
                }
                if let Some(v) = &self.file {
                    return unused("file", format!("{:?}", v.display().to_string()), "");
                }
                if self.count.is_some() && self.step.is_some() {
                    return Err(SamplerError::invalid(
                        "sampler.step",
                        self.step.unwrap_or_default(),
                        "give either sampler.count or sampler.step, not both",
                    ));
                }
                if self.count == Some(0) {
                    return Err(SamplerError::invalid(
                        "sampler.count",
                        0,
                        "a grid axis needs at least 1 point",
                    ));
                }
                if let Some(step) = self.step {
                    if !(step > 0.0 && step.is_finite()) {
                        return Err(SamplerError::invalid(
                            "sampler.step",
                            step,
                            "must be a positive number",
                        ));
                    }
                }
            }
            SamplerKind::Random | SamplerKind::Sobol | SamplerKind::Halton => {
                let why = " (the total number of points is sampler.count)";
                if let Some(v) = self.step {
                    return unused("step", format!("{v:?}"), why);
                }
                if let Some(v) = &self.file {
                    return unused("file", format!("{:?}", v.display().to_string()), "");
                }
                for (j, a) in self.axes.iter().flatten().enumerate() {
                    if let Some(v) = a.count {
                        return unused(&format!("axes[{j}].count"), v.to_string(), why);
                    }
                    if let Some(v) = a.step {
                        return unused(&format!("axes[{j}].step"), format!("{v:?}"), why);
                    }
                }
                if self.count.is_none() {
                    return Err(SamplerError::missing(
                        "sampler.count",
                        format!("kind = \"{kind}\" needs the total number of configurations"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Applies `axes` and `fixed` to the defaults, checking every value.
    fn columns(&self, defaults: &[Axis]) -> Result<Vec<Column>, SamplerError> {
        let dim = defaults.len();
        let names = || {
            let names: Vec<&str> = defaults.iter().map(|a| a.name.as_str()).collect();
            clip(&names.join(", "))
        };
        if let Some(axes) = &self.axes {
            if axes.len() != dim {
                return Err(SamplerError::invalid(
                    "sampler.axes",
                    format!("[{} entries]", axes.len()),
                    format!(
                        "the mechanism has {dim} configuration columns ({}); give one entry per column, in order (`{{}}` keeps a column's defaults)",
                        names()
                    ),
                ));
            }
        }
        let mut fixed_by_name: Vec<Option<(f64, String)>> = vec![None; dim];
        for (name, &value) in &self.fixed {
            let field = format!("sampler.fixed.{}", clip(name));
            let Some(j) = defaults.iter().position(|a| a.name == *name) else {
                return Err(SamplerError::invalid(
                    field,
                    value,
                    format!(
                        "no configuration column is named `{}`; the columns are {}",
                        clip(name),
                        names()
                    ),
                ));
            };
            fixed_by_name[j] = Some((value, field));
        }
        let empty = AxisSpec::default();
        let mut columns = Vec::with_capacity(dim);
        for (j, (d, by_name)) in defaults.iter().zip(fixed_by_name).enumerate() {
            let e = self.axes.as_ref().map_or(&empty, |a| &a[j]);
            let field = |key: &str| format!("sampler.axes[{j}].{key}");
            if let Some(name) = &e.name {
                if *name != d.name {
                    return Err(SamplerError::invalid(
                        field("name"),
                        format!("{name:?}"),
                        format!(
                            "configuration column {j} is `{}`; sampler.axes follows the column order ({})",
                            d.name,
                            names()
                        ),
                    ));
                }
            }
            let fixed = match (e.value, by_name) {
                (Some(_), Some((v, f))) => {
                    return Err(SamplerError::invalid(
                        f,
                        v,
                        format!(
                            "column `{}` is also fixed by {}; keep one",
                            d.name,
                            field("value")
                        ),
                    ))
                }
                (Some(v), None) => Some((v, field("value"))),
                (None, by_name) => by_name,
            };
            if let Some((v, f)) = fixed {
                if !(v.is_finite() && v.abs() <= MAX_VALUE) {
                    return Err(SamplerError::invalid(
                        f,
                        v,
                        "must be a finite number within ±1e6",
                    ));
                }
                let set = [
                    ("lower", e.lower),
                    ("upper", e.upper),
                    ("count", e.count.map(|c| c as f64)),
                    ("step", e.step),
                ];
                if let Some((key, x)) = set.iter().find_map(|&(k, x)| x.map(|x| (k, x))) {
                    return Err(SamplerError::invalid(
                        field(key),
                        x,
                        format!("column `{}` is fixed at {v:?} by {f}; remove {key}", d.name),
                    ));
                }
                columns.push(Column {
                    axis: Axis::fixed(d.name.clone(), v),
                    count: Some(1),
                    step: None,
                });
                continue;
            }
            let bound =
                |key: &str, given: Option<f64>, default: f64| match given {
                    Some(v) if !(v.is_finite() && v.abs() <= MAX_VALUE) => Err(
                        SamplerError::invalid(field(key), v, "must be a finite number within ±1e6"),
                    ),
                    Some(v) => Ok(v),
                    None if !default.is_finite() => Err(SamplerError::invalid(
                        field(key),
                        default,
                        format!(
                            "column `{}` has no finite {key} joint limit; set {}",
                            d.name,
                            field(key)
                        ),
                    )),
                    None => Ok(default),
                };
            let lower = bound("lower", e.lower, d.lower)?;
            let upper = bound("upper", e.upper, d.upper)?;
            if lower >= upper {
                let origin = match (e.lower, e.upper) {
                    (Some(_), Some(_)) => "",
                    (Some(_), None) => " (upper from the joint limits)",
                    (None, Some(_)) => " (lower from the joint limits)",
                    (None, None) => " (the joint limits)",
                };
                return Err(SamplerError::invalid(
                    format!("sampler.axes[{j}]"),
                    format!("{{ lower = {lower:?}, upper = {upper:?} }}"),
                    format!(
                        "column `{}` needs lower < upper{origin}; to hold it constant use `value = …` or sampler.fixed",
                        d.name
                    ),
                ));
            }
            if e.count == Some(0) {
                return Err(SamplerError::invalid(
                    field("count"),
                    0,
                    "a grid axis needs at least 1 point",
                ));
            }
            if let Some(step) = e.step {
                if !(step > 0.0 && step.is_finite()) {
                    return Err(SamplerError::invalid(
                        field("step"),
                        step,
                        "must be a positive number",
                    ));
                }
                if e.count.is_some() {
                    return Err(SamplerError::invalid(
                        field("step"),
                        step,
                        format!(
                            "give either {} or {}, not both",
                            field("count"),
                            field("step")
                        ),
                    ));
                }
            }
            columns.push(Column {
                axis: Axis::new(d.name.clone(), lower, upper),
                count: e.count,
                step: e.step,
            });
        }
        Ok(columns)
    }

    fn grid_axes(&self, defaults: &[Axis]) -> Result<Vec<GridAxis>, SamplerError> {
        let columns = self.columns(defaults)?;
        let mut axes = Vec::with_capacity(columns.len());
        for (j, c) in columns.into_iter().enumerate() {
            let (count, step, field) = match (c.count, c.step) {
                (Some(n), _) => (Some(n), None, format!("sampler.axes[{j}].count")),
                (None, Some(s)) => (None, Some(s), format!("sampler.axes[{j}].step")),
                (None, None) => (self.count, self.step, "sampler.step".to_string()),
            };
            let count = match (count, step) {
                (Some(n), _) => n,
                (None, Some(step)) => {
                    count_for_step(c.axis.lower, c.axis.upper, step).ok_or_else(|| {
                        SamplerError::Overflow {
                            field,
                            detail: format!(
                                "axis `{}` with step {step:?} over [{:?}, {:?}]",
                                c.axis.name, c.axis.lower, c.axis.upper
                            ),
                        }
                    })?
                }
                (None, None) => {
                    return Err(SamplerError::missing(
                        format!("sampler.axes[{j}].count"),
                        format!(
                            "kind = \"grid\" needs the number of points of column `{}`: set sampler.axes[{j}].count or .step, or sampler.count or sampler.step for all axes",
                            c.axis.name
                        ),
                    ))
                }
            };
            axes.push(GridAxis::new(c.axis, count));
        }
        Ok(axes)
    }

    fn build_list(&self, defaults: &[Axis]) -> Result<Sampler, SamplerError> {
        let file = self.file.as_ref().ok_or_else(|| {
            SamplerError::missing("sampler.file", "kind = \"list\" needs a CSV file")
        })?;
        let list = ExplicitList::from_file(file, defaults.len())?;
        if let Some(header) = list.header() {
            for (c, (h, d)) in header.iter().zip(defaults).enumerate() {
                if *h != d.name {
                    return Err(SamplerError::Csv {
                        path: list.path().to_string(),
                        line: list.header_line(),
                        column: c + 1,
                        value: clip(h),
                        reason: format!(
                            "the header names this column `{}` but the mechanism's column {} is `{}`; fix the header's order or remove it",
                            clip(h),
                            c + 1,
                            d.name
                        ),
                    });
                }
            }
        }
        Ok(Sampler::List(list))
    }
}
