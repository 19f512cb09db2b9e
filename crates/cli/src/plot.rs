//! `wsmap plot FILE.mcap`: PNG heatmaps of a map file's slices (`foxglove.Grid` on
//! `/wsmap/map/slice/<i>`) and projections of its voxel map (`/wsmap/map/voxels`) onto the
//! xy, xz and yz planes, drawn by `wsmap_plot::heatmap`.

mod read;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use wsmap_plot::{Cell, Mark, Raster};

use crate::CliError;
use read::{Cloud, GridMsg, MapFile};

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// An MCAP file written by `wsmap run`.
    pub file: PathBuf,
    /// Topics to draw, comma-separated or repeated: slices (`/wsmap/map/slice/<i>`) and the
    /// voxel map (`/wsmap/map/voxels`). Default: every slice and the voxel map.
    #[arg(long, value_delimiter = ',')]
    pub topic: Vec<String>,
    /// Field to colour by. Default: `yoshikawa` for slices, `best_yoshikawa` for voxels.
    #[arg(long)]
    pub field: Option<String>,
    /// Voxel projections to draw, comma-separated. Default: xy,xz,yz.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub plane: Vec<Plane>,
    /// How a voxel projection combines the voxels along the third axis.
    #[arg(long, value_enum, default_value_t = Reduce::Max)]
    pub reduce: Reduce,
    /// The picture to write, when the options select exactly one.
    #[arg(
        short = 'o',
        long = "out",
        value_name = "OUT.png",
        conflicts_with = "out_dir"
    )]
    pub out: Option<PathBuf>,
    /// Directory for the pictures (created if missing). Default: the directory of FILE.
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Plane {
    Xy,
    Xz,
    Yz,
}

impl Plane {
    /// The two axes drawn (0 = x, 1 = y, 2 = z) and the name.
    fn axes(self) -> (usize, usize, &'static str) {
        match self {
            Plane::Xy => (0, 1, "xy"),
            Plane::Xz => (0, 2, "xz"),
            Plane::Yz => (1, 2, "yz"),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Reduce {
    Max,
    Mean,
}

impl Reduce {
    fn name(self) -> &'static str {
        match self {
            Reduce::Max => "max",
            Reduce::Mean => "mean",
        }
    }
}

/// Default colour field of a slice and of the voxel map.
const SLICE_FIELD: &str = "yoshikawa";
const VOXEL_FIELD: &str = "best_yoshikawa";
/// Most cells along either axis of a projection; finer maps are drawn with coarser cells
/// (a whole number of voxels each): the picture has about 600 pixels across.
const MAX_PROJECTION_CELLS: i64 = 1200;

/// One picture to draw.
enum Job<'a> {
    Slice {
        topic: &'a str,
        index: Option<usize>,
        grid: &'a GridMsg,
    },
    Voxels {
        topic: &'a str,
        plane: Plane,
        cloud: &'a Cloud,
    },
}

/// A topic's decoded message.
enum Data {
    Grid(GridMsg),
    Cloud(Cloud),
}

impl Data {
    fn field_names(&self) -> Vec<String> {
        match self {
            Data::Grid(g) => g.field_names(),
            Data::Cloud(c) => c.field_names(),
        }
    }
}

pub fn run(args: &PlotArgs) -> Result<(), CliError> {
    let file = &args.file;
    let map = MapFile::open(file)?;
    let input = |message: String| CliError::Input {
        file: file.clone(),
        message,
    };
    let plottable = map.plottable();
    let list = |v: &[&str]| {
        if v.is_empty() {
            "none".to_owned()
        } else {
            v.join(", ")
        }
    };
    let mut topics: Vec<&str> = if args.topic.is_empty() {
        if plottable.is_empty() {
            return Err(input(format!(
                "no slice or voxel map to plot (topics: {})",
                list(&map.topics())
            )));
        }
        plottable.clone()
    } else {
        let mut v = Vec::new();
        for t in &args.topic {
            match plottable.iter().find(|p| **p == t.as_str()) {
                Some(p) if !v.contains(p) => v.push(*p),
                Some(_) => {}
                None => {
                    let what = match map.schema(t) {
                        Some(schema) => {
                            format!("topic {t:?} ({schema}) is not a slice or voxel map")
                        }
                        None => format!("no topic {t:?}"),
                    };
                    return Err(input(format!(
                        "{what} (plottable topics: {})",
                        list(&plottable)
                    )));
                }
            }
        }
        v
    };
    let planes = if args.plane.is_empty() {
        vec![Plane::Xy, Plane::Xz, Plane::Yz]
    } else {
        let mut p = args.plane.clone();
        p.dedup();
        p
    };
    let mut data = Vec::new();
    for t in &topics {
        data.push(if map.is_grid(t) {
            Data::Grid(map.grid(t)?)
        } else {
            Data::Cloud(map.cloud(t)?)
        });
    }
    // A field asked for without topics: the topics that have it.
    if let (Some(f), true) = (&args.field, args.topic.is_empty()) {
        if !data.iter().any(|d| d.field_names().contains(f)) {
            let fields: Vec<String> = topics
                .iter()
                .zip(&data)
                .map(|(t, d)| format!("{t}: {}", d.field_names().join(", ")))
                .collect();
            return Err(input(format!(
                "no field {f:?} in any slice or voxel map (fields of {})",
                fields.join("; ")
            )));
        }
        let keep: Vec<bool> = data.iter().map(|d| d.field_names().contains(f)).collect();
        let mut k = keep.iter();
        topics.retain(|_| *k.next().unwrap_or(&false));
        let mut k = keep.iter();
        data.retain(|_| *k.next().unwrap_or(&false));
    }
    let mut jobs = Vec::new();
    for (t, d) in topics.iter().zip(&data) {
        match d {
            Data::Grid(grid) => jobs.push(Job::Slice {
                topic: t,
                index: read::slice_index(t),
                grid,
            }),
            Data::Cloud(cloud) => jobs.extend(planes.iter().map(|&plane| Job::Voxels {
                topic: t,
                plane,
                cloud,
            })),
        }
    }
    if let (Some(out), true) = (&args.out, jobs.len() != 1) {
        return Err(CliError::Usage(format!(
            "-o {} names one picture, but {} would be drawn (topics {}); give --out-dir DIR, or \
             choose one with --topic and --plane",
            out.display(),
            jobs.len(),
            topics.join(", ")
        )));
    }
    let dir = match (&args.out_dir, file.parent()) {
        (Some(d), _) => d.clone(),
        (None, Some(p)) => p.to_path_buf(),
        (None, None) => PathBuf::new(),
    };
    if let Some(d) = &args.out_dir {
        std::fs::create_dir_all(d).map_err(|source| CliError::Write {
            path: d.clone(),
            source,
        })?;
    }
    let stem = file
        .file_stem()
        .map_or("wsmap".into(), |s| s.to_string_lossy().into_owned());
    let names = Names::new(&map);
    let source = format!("wsmap plot {}", file.display());
    for job in &jobs {
        let (path, drawn) = match *job {
            Job::Slice { topic, index, grid } => {
                let field = pick_field(args.field.as_deref(), SLICE_FIELD, &grid.field_names())
                    .map_err(|m| input(format!("topic {topic}: {m}")))?;
                let name = format!(
                    "{stem}-slice{}-{field}.png",
                    index.map_or_else(|| sanitize(topic), |i| i.to_string())
                );
                let path = args.out.clone().unwrap_or_else(|| dir.join(name));
                let notes = notes(&source, topic, &field, None);
                let drawn = slice(&path, grid, &field, &names, topic, index, &notes)
                    .map_err(|m| input(format!("topic {topic}: {m}")))?;
                (path, drawn)
            }
            Job::Voxels {
                topic,
                plane,
                cloud,
            } => {
                let field = pick_field(args.field.as_deref(), VOXEL_FIELD, &cloud.field_names())
                    .map_err(|m| input(format!("topic {topic}: {m}")))?;
                let name = format!(
                    "{stem}-voxels-{}-{field}-{}.png",
                    plane.axes().2,
                    args.reduce.name()
                );
                let path = args.out.clone().unwrap_or_else(|| dir.join(name));
                let notes = notes(&source, topic, &field, Some(args.reduce));
                let res = map.voxel_resolution();
                let drawn = projection(
                    &path,
                    cloud,
                    &field,
                    plane,
                    args.reduce,
                    res,
                    &names,
                    &notes,
                )
                .map_err(|m| input(format!("topic {topic}: {m}")))?;
                (path, drawn)
            }
        };
        drawn.map_err(|e| plot_error(&path, e))?;
        outln!("{}", path.display());
    }
    Ok(())
}

/// The PNG's `tEXt` notes: what it shows and where from.
fn notes(
    source: &str,
    topic: &str,
    field: &str,
    reduce: Option<Reduce>,
) -> Vec<(&'static str, String)> {
    let mut v = vec![
        ("Software", format!("wsmap {}", env!("CARGO_PKG_VERSION"))),
        ("Source", source.to_owned()),
        ("wsmap:topic", topic.to_owned()),
        ("wsmap:field", field.to_owned()),
    ];
    if let Some(r) = reduce {
        v.push(("wsmap:reduce", r.name().to_owned()));
    }
    v
}

pub(crate) fn plot_error(path: &Path, e: wsmap_plot::PlotError) -> CliError {
    match e {
        wsmap_plot::PlotError::Output(e) => CliError::Mcap(e),
        e @ wsmap_plot::PlotError::Draw { .. } => CliError::Write {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        },
    }
}

/// A topic turned into a file-name part: leading and trailing slashes dropped, the others `-`,
/// spaces `_` (topic `wsmap/map/slice/0` gives `wsmap-map-slice-0`).
fn sanitize(topic: &str) -> String {
    topic
        .trim_matches('/')
        .chars()
        .map(|c| match c {
            '/' => '-',
            c if c.is_ascii_alphanumeric() || "-_.".contains(c) => c,
            _ => '_',
        })
        .collect()
}

/// The field to draw: the one asked for (which must exist), else the default, else the first.
fn pick_field(asked: Option<&str>, default: &str, names: &[String]) -> Result<String, String> {
    let list = || names.join(", ");
    match asked {
        Some(f) if names.iter().any(|n| n == f) => Ok(f.to_owned()),
        Some(f) => Err(format!("no field {f:?} (fields: {})", list())),
        None => names
            .iter()
            .find(|n| *n == default)
            .or_else(|| names.first())
            .cloned()
            .ok_or_else(|| "it has no fields".to_owned()),
    }
}

/// What the file says about the slices' columns: names from the job text in the `wsmap`
/// metadata record, units from the mechanism where it can be found.
struct Names {
    /// Per slice: the two column labels, e.g. `shoulder_lift (rad)`.
    slices: Vec<[String; 2]>,
    mechanism: Option<String>,
}

impl Names {
    fn new(map: &MapFile) -> Self {
        let mechanism = map.run_metadata("mechanism").map(str::to_owned);
        let Some(text) = map.run_metadata("job") else {
            return Self {
                slices: Vec::new(),
                mechanism,
            };
        };
        // Relative paths stay relative (the job file's own place is not recorded).
        let Ok(job) = wsmap_engine::Job::from_str(text, Path::new("job.toml")) else {
            return Self {
                slices: Vec::new(),
                mechanism,
            };
        };
        let units = units(map, text, &job, mechanism.as_deref());
        let slices = job
            .maps
            .slices
            .iter()
            .map(|s| {
                s.columns.clone().map(|c| match units.get(&c) {
                    Some(u) => format!("{c} ({u})"),
                    None => c,
                })
            })
            .collect();
        Self { slices, mechanism }
    }
}

/// Units of the mechanism's columns (`rad` or `m`), when its file can be had: the built-in
/// example's, or the job's `mechanism` path as an absolute path, from the working directory,
/// beside FILE or from `data/jobs` (the shipped jobs, run from the repository root) — and only
/// if its name is the one the file records.
fn units(
    map: &MapFile,
    job_text: &str,
    job: &wsmap_engine::Job,
    recorded: Option<&str>,
) -> BTreeMap<String, &'static str> {
    use wsmap_mechanism::{load_mechanism, load_mechanism_str, Unit};
    let loaded = if job_text == crate::run::BUILTIN_JOB {
        load_mechanism_str(crate::run::BUILTIN_MECHANISM, "data/robots/ur5.toml").ok()
    } else {
        let m = &job.mechanism;
        let mut candidates = vec![m.clone()];
        if m.is_relative() {
            if let Some(dir) = map.path.parent() {
                candidates.push(dir.join(m));
            }
            // The shipped jobs' directory, from the repository root.
            candidates.push(Path::new("data/jobs").join(m));
        }
        candidates
            .into_iter()
            .filter(|p| p.is_file())
            .find_map(|p| load_mechanism(&p).ok())
    };
    let Some(loaded) = loaded.filter(|l| recorded.is_none_or(|r| r == l.name)) else {
        return BTreeMap::new();
    };
    loaded
        .model
        .config_columns()
        .iter()
        .map(|c| {
            let u = match c.unit {
                Unit::Radian => "rad",
                Unit::Metre => "m",
            };
            (c.name.clone(), u)
        })
        .collect()
}

/// Draws slice `grid`'s `field`.
fn slice(
    path: &Path,
    grid: &GridMsg,
    field: &str,
    names: &Names,
    topic: &str,
    index: Option<usize>,
    notes: &[(&'static str, String)],
) -> Result<Result<PathBuf, wsmap_plot::PlotError>, String> {
    let values = grid.field(field)?;
    let kind = grid.field("singularity_type").ok();
    // Unbounded cells are NaN with `unbounded` = 1 (files before that field hold +inf).
    let unbounded = grid.field("unbounded").ok();
    let cells: Vec<Cell> = values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let v = match &unbounded {
                Some(u) if u[i] == 1.0 => f64::INFINITY,
                _ => v,
            };
            classify(v, kind.as_ref().map(|k| k[i]))
        })
        .collect();
    let labels = index
        .and_then(|i| names.slices.get(i))
        .cloned()
        .unwrap_or_else(|| ["grid x".to_owned(), "grid y".to_owned()]);
    let title = match &names.mechanism {
        Some(m) => format!("{m}: {topic}, {field}"),
        None => format!("{topic}: {field}"),
    };
    let (x, y) = grid.extent();
    let notes: Vec<(&str, String)> = notes.iter().map(|(k, v)| (*k, v.clone())).collect();
    Ok(wsmap_plot::heatmap(
        path,
        &Raster {
            title: &title,
            x_label: &labels[0],
            y_label: &labels[1],
            value_label: field,
            x_range: x,
            y_range: y,
            columns: grid.columns,
            rows: grid.rows,
            cells: &cells,
            equal_aspect: false,
            notes: &notes,
        },
    ))
}

/// A slice cell's class: not evaluable (type 255 or no value), singular (I, III), unbounded
/// (+inf), unstable (II), else its value.
fn classify(v: f64, kind: Option<f64>) -> Cell {
    match kind {
        _ if v.is_nan() => Cell::Mark(Mark::NotEvaluable),
        Some(255.0) => Cell::Mark(Mark::NotEvaluable),
        Some(1.0) => Cell::Mark(Mark::Singular),
        Some(3.0) => Cell::Mark(Mark::SingularUnstable),
        _ if v == f64::INFINITY => Cell::Mark(Mark::Unbounded),
        Some(2.0) => Cell::Mark(Mark::Unstable),
        _ if !v.is_finite() => Cell::Mark(Mark::NotEvaluable),
        _ => Cell::Value(v),
    }
}

/// Draws the projection of `cloud`'s `field` onto `plane`, one cell per voxel column.
#[allow(clippy::too_many_arguments)]
fn projection(
    path: &Path,
    cloud: &Cloud,
    field: &str,
    plane: Plane,
    reduce: Reduce,
    resolution: Option<f64>,
    names: &Names,
    notes: &[(&'static str, String)],
) -> Result<Result<PathBuf, wsmap_plot::PlotError>, String> {
    let (a, b, plane_name) = plane.axes();
    let values = cloud.field(field)?;
    let pa = cloud.field(["x", "y", "z"][a])?;
    let pb = cloud.field(["x", "y", "z"][b])?;
    if values.is_empty() {
        return Err("the voxel map has no voxels".to_owned());
    }
    let res = match resolution.filter(|r| r.is_finite() && *r > 0.0) {
        Some(r) => r,
        None => read::spacing(&pa, &pb).ok_or("cannot tell the voxel size")?,
    };
    let key = |p: f64| (p / res).floor();
    let fin = |v: &Vec<f64>| v.iter().all(|p| p.is_finite() && (p / res).abs() < 1e15);
    if !fin(&pa) || !fin(&pb) {
        return Err("a voxel position is not finite".to_owned());
    }
    let lo = |v: &[f64]| v.iter().map(|&p| key(p)).fold(f64::INFINITY, f64::min) as i64;
    let hi = |v: &[f64]| v.iter().map(|&p| key(p)).fold(f64::NEG_INFINITY, f64::max) as i64;
    let (a0, a1, b0, b1) = (lo(&pa), hi(&pa), lo(&pb), hi(&pb));
    // Voxels per cell: 1, unless the map is too fine for the picture.
    let span = (a1 - a0 + 1).max(b1 - b0 + 1);
    let per = (span + MAX_PROJECTION_CELLS - 1) / MAX_PROJECTION_CELLS;
    let cell = res * per as f64;
    let (c0, r0) = (a0.div_euclid(per), b0.div_euclid(per));
    let columns = (a1.div_euclid(per) - c0 + 1) as usize;
    let rows = (b1.div_euclid(per) - r0 + 1) as usize;
    // (max or sum, finite count, +inf seen, any voxel)
    let mut acc = vec![(f64::NEG_INFINITY, 0u64, false, false); columns * rows];
    for i in 0..values.len() {
        let c = (key(pa[i]) as i64).div_euclid(per) - c0;
        let r = (key(pb[i]) as i64).div_euclid(per) - r0;
        let e = &mut acc[r as usize * columns + c as usize];
        e.3 = true;
        let v = values[i];
        if v == f64::INFINITY {
            e.2 = true;
        } else if v.is_finite() {
            e.0 = match (reduce, e.1) {
                (Reduce::Max, _) => e.0.max(v),
                (Reduce::Mean, 0) => v,
                (Reduce::Mean, _) => e.0 + v,
            };
            e.1 += 1;
        }
    }
    let cells: Vec<Cell> = acc
        .iter()
        .map(|&(v, n, inf, any)| match (any, inf, n, reduce) {
            (false, ..) => Cell::Mark(Mark::Empty),
            (_, true, ..) => Cell::Mark(Mark::Unbounded),
            (_, _, 0, _) => Cell::Mark(Mark::NotEvaluable),
            (.., Reduce::Max) => Cell::Value(v),
            (.., Reduce::Mean) => Cell::Value(v / n as f64),
        })
        .collect();
    let axis = ["x (m)", "y (m)", "z (m)"];
    let third = ["x", "y", "z"][3 - a - b];
    let size = if cell >= 0.01 {
        format!("{} cm", (cell * 1e4).round() / 1e2)
    } else {
        format!("{} mm", (cell * 1e6).round() / 1e3)
    };
    let what = format!(
        "{field} ({} along {third}), {plane_name}, {size} cells",
        reduce.name()
    );
    let title = match &names.mechanism {
        Some(m) => format!("{m}: voxel map, {what}"),
        None => format!("voxel map: {what}"),
    };
    let value_label = format!("{} {field}", reduce.name());
    let notes: Vec<(&str, String)> = notes.iter().map(|(k, v)| (*k, v.clone())).collect();
    Ok(wsmap_plot::heatmap(
        path,
        &Raster {
            title: &title,
            x_label: axis[a],
            y_label: axis[b],
            value_label: &value_label,
            x_range: (c0 as f64 * cell, (c0 + columns as i64) as f64 * cell),
            y_range: (r0 as f64 * cell, (r0 + rows as i64) as f64 * cell),
            columns,
            rows,
            cells: &cells,
            equal_aspect: true,
            notes: &notes,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slice_cells_are_classified_by_type_then_value() {
        assert_eq!(classify(0.5, Some(0.0)), Cell::Value(0.5));
        assert_eq!(classify(0.0, Some(1.0)), Cell::Mark(Mark::Singular));
        assert_eq!(classify(0.0, Some(2.0)), Cell::Mark(Mark::Unstable));
        assert_eq!(
            classify(f64::INFINITY, Some(2.0)),
            Cell::Mark(Mark::Unbounded)
        );
        assert_eq!(classify(0.0, Some(3.0)), Cell::Mark(Mark::SingularUnstable));
        assert_eq!(
            classify(f64::NAN, Some(255.0)),
            Cell::Mark(Mark::NotEvaluable)
        );
        assert_eq!(classify(f64::NAN, None), Cell::Mark(Mark::NotEvaluable));
        assert_eq!(classify(1.0, Some(255.0)), Cell::Mark(Mark::NotEvaluable));
        assert_eq!(classify(f64::INFINITY, None), Cell::Mark(Mark::Unbounded));
        assert_eq!(
            classify(f64::NEG_INFINITY, None),
            Cell::Mark(Mark::NotEvaluable)
        );
    }

    #[test]
    fn fields_default_and_must_exist() {
        let names = ["count".to_owned(), "best_yoshikawa".to_owned()];
        assert_eq!(
            pick_field(None, "best_yoshikawa", &names).unwrap(),
            "best_yoshikawa"
        );
        assert_eq!(pick_field(None, "yoshikawa", &names).unwrap(), "count");
        assert_eq!(
            pick_field(Some("nope"), "x", &names).unwrap_err(),
            "no field \"nope\" (fields: count, best_yoshikawa)"
        );
        assert_eq!(sanitize("/a/b c"), "a-b_c");
    }
}
