//! The sweep file (TOML, unknown fields rejected): see docs/sweep.md.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::path::{self, Step};
use crate::SweepError;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    job: JobRef,
    mechanism: Option<PathBuf>,
    #[serde(default)]
    parameters: Vec<ParameterFile>,
    designs: DesignsFile,
    #[serde(default)]
    maximize: Vec<String>,
    #[serde(default)]
    minimize: Vec<String>,
    #[serde(default)]
    constraints: Vec<String>,
    #[serde(default)]
    stages: Vec<StageFile>,
    #[serde(default)]
    keep_maps: usize,
    plot: Option<PlotFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlotFile {
    heatmap: Option<HeatmapFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeatmapFile {
    x: String,
    y: String,
    index: Option<String>,
}

/// `OUT-heatmap.png`: `index` over parameters `x` and `y` (indices into the parameters).
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    pub x: usize,
    pub y: usize,
    pub index: String,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum JobRef {
    Path(PathBuf),
    Inline(toml::Table),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParameterFile {
    name: String,
    /// None: a variable only (for other parameters' `expr`), set nowhere in the mechanism.
    path: Option<String>,
    range: Option<[f64; 2]>,
    count: Option<u64>,
    step: Option<f64>,
    values: Option<Vec<f64>>,
    expr: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignsFile {
    kind: String,
    count: Option<u64>,
    seed: Option<u64>,
    file: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StageFile {
    configurations: u64,
    keep: Option<f64>,
}

/// Where a swept parameter's values come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// `range = [lo, hi]` with `count` points (grid) or any point in it (sobol, halton, random).
    Range { lo: f64, hi: f64, count: u64 },
    /// `values = […]`.
    Values(Vec<f64>),
    /// A function of the swept parameters (`expr`).
    Derived(String),
    /// A column of the design list (`kind = "list"`).
    Column,
}

/// One parameter: a named number at a path of the mechanism file.
#[derive(Clone, Debug)]
pub struct Parameter {
    pub name: String,
    /// Empty (with no steps) for a variable that only other parameters' `expr` use.
    pub path: String,
    pub steps: Vec<Step>,
    /// Where in the base mechanism's URDF the number goes (`urdf.joints.…` paths).
    pub urdf: Option<crate::urdf::Target>,
    pub source: Source,
}

/// How designs are drawn from the swept parameters.
#[derive(Clone, Debug, PartialEq)]
pub enum DesignKind {
    Grid,
    Sobol { count: u64, seed: Option<u64> },
    Halton { count: u64, seed: Option<u64> },
    Random { count: u64, seed: u64 },
    List(PathBuf),
}

/// Objectives, all as "maximise": a minimised index is negated.
#[derive(Clone, Debug, PartialEq)]
pub struct Objective {
    pub index: String,
    pub maximize: bool,
}

/// `index <= value`, `index >= value` (also `<`, `>`).
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    pub index: String,
    pub op: Op,
    pub bound: f64,
    pub text: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    Le,
    Lt,
    Ge,
    Gt,
}

impl Constraint {
    pub fn holds(&self, x: f64) -> bool {
        match self.op {
            Op::Le => x <= self.bound,
            Op::Lt => x < self.bound,
            Op::Ge => x >= self.bound,
            Op::Gt => x > self.bound,
        }
    }
}

/// A stage of coarse-to-fine evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// Configurations of the job's sequence evaluated per design (a prefix: `[0, n)`).
    pub configurations: u64,
    /// Fraction of the stage's designs passed to the next stage.
    pub keep: f64,
}

/// A parsed, checked sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    pub file: PathBuf,
    /// The sweep file's text (kept in the MCAP metadata).
    pub text: String,
    /// The job's text and the file it is read from (or the sweep file for an inline job).
    pub job_text: String,
    pub job_file: PathBuf,
    /// The job, parsed and checked once.
    pub job: wsmap_engine::Job,
    /// The base mechanism file (the job's `mechanism` unless the sweep names one).
    pub mechanism: PathBuf,
    pub parameters: Vec<Parameter>,
    pub designs: DesignKind,
    pub objectives: Vec<Objective>,
    pub constraints: Vec<Constraint>,
    /// Empty: one stage over the job's whole sampler.
    pub stages: Vec<Stage>,
    /// Maps of this many of the final stage's best designs go into the MCAP file.
    pub keep_maps: usize,
    /// The heatmap picture (`[plot] heatmap`; default: the first objective over the first two
    /// parameters; none with one parameter).
    pub heatmap: Option<Heatmap>,
}

/// Indices a sweep can rank by: those of a map run's summary and the measure statistics.
pub fn index_names() -> Vec<String> {
    let mut v: Vec<String> = [
        "gci",
        "workspace_volume",
        "voxels",
        "fraction_singular",
        "fraction_unstable",
        "mean_yoshikawa",
        "max_yoshikawa",
        "invalid",
        "singular",
        "unstable",
        "type_i",
        "type_ii",
        "type_iii",
        "configurations",
    ]
    .map(String::from)
    .into();
    for m in wsmap_analysis::Measure::ALL {
        for stat in ["mean", "min", "max"] {
            v.push(format!("{stat}_{}", m.name()));
        }
    }
    v.sort();
    v.dedup();
    v
}

impl Sweep {
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::Input {
            file: path.to_owned(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_str(&text, path)
    }

    pub fn from_str(text: &str, path: &Path) -> Result<Self, SweepError> {
        let bad = |message: String| SweepError::Input {
            file: path.to_owned(),
            message,
        };
        let f: SweepFile = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let (job_text, job_file) = match f.job {
            JobRef::Path(p) => {
                let p = dir.join(p);
                let t = std::fs::read_to_string(&p)
                    .map_err(|e| bad(format!("field `job`: cannot read {}: {e}", p.display())))?;
                (t, p)
            }
            JobRef::Inline(t) => (
                toml::to_string(&t).map_err(|e| bad(format!("field `job`: {e}")))?,
                path.to_owned(),
            ),
        };
        let job = wsmap_engine::Job::from_str(&job_text, &job_file).map_err(SweepError::Engine)?;
        let mechanism = f.mechanism.map_or(job.mechanism.clone(), |m| dir.join(m));

        let list = f.designs.kind == "list";
        let mut parameters = Vec::new();
        for (i, p) in f.parameters.into_iter().enumerate() {
            let at = |field: &str| format!("field `parameters[{i}].{field}` ({:?})", p.name);
            let valid_name = !p.name.is_empty()
                && p.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_')
                && !p.name.starts_with(|c: char| c.is_ascii_digit());
            if !valid_name {
                return Err(bad(format!(
                    "{}: {:?} is not a name (letters, digits, `_`)",
                    at("name"),
                    p.name
                )));
            }
            if parameters.iter().any(|q: &Parameter| q.name == p.name) {
                return Err(bad(format!("{}: {:?} appears twice", at("name"), p.name)));
            }
            let steps = match &p.path {
                Some(path) => path::parse(path).map_err(|e| bad(format!("{}: {e}", at("path"))))?,
                None => Vec::new(),
            };
            let urdf = match &p.path {
                Some(path) if crate::urdf::is_urdf(&steps) => Some(
                    crate::urdf::target(path, &steps)
                        .map_err(|e| bad(format!("{}: {e}", at("path"))))?,
                ),
                _ => None,
            };
            let source = match (&p.range, &p.values, &p.expr) {
                (_, _, Some(e)) if p.range.is_none() && p.values.is_none() => {
                    Source::Derived(e.clone())
                }
                (Some([lo, hi]), None, None) => {
                    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                        return Err(bad(format!(
                            "{}: [{lo:?}, {hi:?}] is not an interval (finite, lo ≤ hi)",
                            at("range")
                        )));
                    }
                    let count = match (p.count, p.step) {
                        (Some(c), None) if c >= 1 && (c == 1 || lo < hi) => c,
                        (None, Some(s)) if s > 0.0 && s.is_finite() => {
                            (((hi - lo) / s + 1e-9).floor() as u64).saturating_add(1)
                        }
                        (None, None) if !matches!(f.designs.kind.as_str(), "grid") => 0,
                        _ => {
                            return Err(bad(format!(
                                "{}: [{lo:?}, {hi:?}] needs `count` (≥ 1; 1 only for a point range) or a positive `step` (got count = {}, step = {})",
                                at("range"),
                                p.count.map_or("none".into(), |c| c.to_string()),
                                p.step.map_or("none".into(), |s| format!("{s:?}")),
                            )))
                        }
                    };
                    Source::Range {
                        lo: *lo,
                        hi: *hi,
                        count,
                    }
                }
                (None, Some(v), None) => {
                    if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
                        return Err(bad(format!(
                            "{}: need one or more finite numbers (got {v:?})",
                            at("values")
                        )));
                    }
                    Source::Values(v.clone())
                }
                (None, None, None) if list => Source::Column,
                _ => {
                    return Err(bad(format!(
                        "field `parameters[{i}]` ({:?}): give exactly one of `range`, `values` or `expr`",
                        p.name
                    )))
                }
            };
            parameters.push(Parameter {
                name: p.name,
                path: p.path.unwrap_or_default(),
                steps,
                urdf,
                source,
            });
        }
        if parameters.is_empty() {
            return Err(bad("no `[[parameters]]`: nothing to sweep".into()));
        }
        // Derived parameters may use the swept ones (and earlier derived ones).
        for (i, p) in parameters.iter().enumerate() {
            if let Source::Derived(e) = &p.source {
                let tree = evalexpr::build_operator_tree::<evalexpr::DefaultNumericTypes>(e)
                    .map_err(|err| {
                        bad(format!(
                            "field `parameters[{i}].expr` ({:?}): {e:?}: {err}",
                            p.name
                        ))
                    })?;
                for var in tree.iter_read_variable_identifiers() {
                    let known = parameters[..i].iter().any(|q| q.name == var)
                        || parameters[i + 1..]
                            .iter()
                            .any(|q| q.name == var && !matches!(q.source, Source::Derived(_)));
                    if !known {
                        return Err(bad(format!(
                            "field `parameters[{i}].expr` ({:?}): {e:?} uses `{var}`, which is not a swept parameter (or a derived one before it)",
                            p.name
                        )));
                    }
                }
            }
        }

        let d = &f.designs;
        let need_count = || {
            d.count.filter(|&c| c >= 1).ok_or_else(|| {
                bad(format!(
                    "field `designs.count`: kind {:?} needs a count ≥ 1",
                    d.kind
                ))
            })
        };
        let designs = match d.kind.as_str() {
            "grid" => DesignKind::Grid,
            "sobol" => DesignKind::Sobol {
                count: need_count()?,
                seed: d.seed,
            },
            "halton" => DesignKind::Halton {
                count: need_count()?,
                seed: d.seed,
            },
            "random" => DesignKind::Random {
                count: need_count()?,
                seed: d.seed.unwrap_or(0),
            },
            "list" => DesignKind::List(dir.join(d.file.clone().ok_or_else(|| {
                bad("field `designs.file`: kind \"list\" needs a CSV file of designs".into())
            })?)),
            other => {
                return Err(bad(format!(
                "field `designs.kind`: must be grid, sobol, halton, random or list (got {other:?})"
            )))
            }
        };
        if !matches!(designs, DesignKind::Grid | DesignKind::List(_)) {
            for (i, p) in parameters.iter().enumerate() {
                if matches!(p.source, Source::Range { .. } | Source::Values(_)) {
                    continue;
                }
                if !matches!(p.source, Source::Derived(_)) {
                    return Err(bad(format!("field `parameters[{i}]`: needs a `range`")));
                }
            }
        }
        if !list && parameters.iter().any(|p| p.source == Source::Column) {
            return Err(bad("a parameter without `range`, `values` or `expr`".into()));
        }

        let known = index_names();
        let check = |field: &str, name: &str| {
            if known.iter().any(|k| k == name) {
                Ok(())
            } else {
                Err(bad(format!(
                    "field `{field}`: unknown index {name:?} (indices: {})",
                    known.join(", ")
                )))
            }
        };
        let mut objectives = Vec::new();
        for n in &f.maximize {
            check("maximize", n)?;
            objectives.push(Objective {
                index: n.clone(),
                maximize: true,
            });
        }
        for n in &f.minimize {
            check("minimize", n)?;
            objectives.push(Objective {
                index: n.clone(),
                maximize: false,
            });
        }
        if objectives.is_empty() {
            return Err(bad(
                "no objectives: give `maximize = [...]` and/or `minimize = [...]`".into(),
            ));
        }
        let mut constraints = Vec::new();
        for (i, c) in f.constraints.iter().enumerate() {
            let parsed = parse_constraint(c).ok_or_else(|| {
                bad(format!(
                    "field `constraints[{i}]`: {c:?} is not `INDEX <= NUMBER` (or <, >=, >)"
                ))
            })?;
            check(&format!("constraints[{i}]"), &parsed.index)?;
            constraints.push(parsed);
        }
        let mut stages = Vec::new();
        for (i, s) in f.stages.iter().enumerate() {
            let last = i + 1 == f.stages.len();
            let keep = match (s.keep, last) {
                (Some(k), false) if k > 0.0 && k <= 1.0 => k,
                (None, true) => 1.0,
                (Some(_), true) => {
                    return Err(bad(format!(
                        "field `stages[{i}].keep`: the last stage keeps its designs; drop `keep`"
                    )))
                }
                _ => {
                    return Err(bad(format!(
                        "field `stages[{i}].keep`: a fraction in (0, 1] (every stage but the last has one)"
                    )))
                }
            };
            if s.configurations == 0
                || stages
                    .last()
                    .is_some_and(|p: &Stage| p.configurations >= s.configurations)
            {
                return Err(bad(format!(
                    "field `stages[{i}].configurations`: ≥ 1 and more than the stage before (got {})",
                    s.configurations
                )));
            }
            stages.push(Stage {
                configurations: s.configurations,
                keep,
            });
        }
        let param = |field: &str, name: &str| {
            parameters
                .iter()
                .position(|p| p.name == name)
                .ok_or_else(|| {
                    let names: Vec<&str> = parameters.iter().map(|p| p.name.as_str()).collect();
                    bad(format!(
                        "field `plot.heatmap.{field}`: {name:?} is not a parameter (parameters: {})",
                        names.join(", ")
                    ))
                })
        };
        let heatmap = match f.plot.and_then(|p| p.heatmap) {
            Some(h) => {
                let (x, y) = (param("x", &h.x)?, param("y", &h.y)?);
                if x == y {
                    return Err(bad(format!(
                        "field `plot.heatmap`: x and y are both {:?}",
                        h.x
                    )));
                }
                let index = h.index.unwrap_or_else(|| objectives[0].index.clone());
                check("plot.heatmap.index", &index)?;
                Some(Heatmap { x, y, index })
            }
            None if parameters.len() >= 2 => Some(Heatmap {
                x: 0,
                y: 1,
                index: objectives[0].index.clone(),
            }),
            None => None,
        };
        Ok(Sweep {
            file: path.to_owned(),
            text: text.to_owned(),
            job_text,
            job_file,
            job,
            mechanism,
            parameters,
            designs,
            objectives,
            constraints,
            stages,
            keep_maps: f.keep_maps,
            heatmap,
        })
    }
}

fn parse_constraint(c: &str) -> Option<Constraint> {
    for (tok, op) in [("<=", Op::Le), (">=", Op::Ge), ("<", Op::Lt), (">", Op::Gt)] {
        if let Some((a, b)) = c.split_once(tok) {
            let bound: f64 = b.trim().parse().ok().filter(|x: &f64| !x.is_nan())?;
            return Some(Constraint {
                index: a.trim().to_owned(),
                op,
                bound,
                text: c.trim().to_owned(),
            });
        }
    }
    None
}
