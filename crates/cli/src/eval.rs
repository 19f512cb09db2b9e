//! `wsmap eval --mechanism FILE --configs CONFIGS.csv [--task …] [--out OUT.csv]`.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use wsmap_analysis::{Analyzer, Measure, Settings, TaskSelection, Weighting};
use wsmap_engine::table::Row;
use wsmap_engine::Evaluator;
use wsmap_mechanism::error::{clip, read_text, MAX_MAGNITUDE};
use wsmap_mechanism::{load_mechanism, Mechanism};

use crate::output::{fmt_f64, Output};
use crate::CliError;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Mechanism file (TOML; see docs/mechanism-format.md).
    #[arg(long)]
    pub mechanism: PathBuf,
    /// Configurations, one per row, in the mechanism's column order (radians, metres).
    #[arg(long)]
    pub configs: PathBuf,
    /// Task rows: all, trans, rot, planar, or a list like vx,vy,wz. Default: the mechanism
    /// file's `task`, else the model's (planar mechanisms: planar), else all.
    #[arg(long)]
    pub task: Option<String>,
    /// Write the results here (atomically) instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Characteristic length (m) multiplying the rotation rows, making all rows velocities.
    #[arg(long)]
    pub length: Option<f64>,
    /// Weight the ellipsoids by joint limits.
    #[arg(long, value_enum, default_value_t = WeightArg::None)]
    pub weight: WeightArg,
    /// SVD backend (default: the one-sided Jacobi, batched across configurations where it
    /// can be, accurate in relative terms near singularities, as for `wsmap run`).
    #[arg(long, default_value = "jacobi-batch")]
    pub svd: String,
    /// Joint-limit penalty: `normalized` (1 at the centre of every range) or `tsai`
    /// (Tsai's original product; docs/theory.md §4).
    #[arg(long, value_enum, default_value_t = PenaltyArg::Normalized)]
    pub penalty: PenaltyArg,
    /// Also print the principal axes (u{i}_{row} columns).
    #[arg(long)]
    pub axes: bool,
    /// Worker threads (0: all cores). The numbers do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum PenaltyArg {
    /// 1 − exp(−k Π 4x(1 − x)): 1 at the centre of every range.
    Normalized,
    /// Tsai's 1 − exp(−k Π x(1 − x)).
    Tsai,
}

impl PenaltyArg {
    pub fn form(self) -> wsmap_analysis::PenaltyForm {
        match self {
            PenaltyArg::Normalized => wsmap_analysis::PenaltyForm::Normalized,
            PenaltyArg::Tsai => wsmap_analysis::PenaltyForm::Tsai,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum WeightArg {
    /// Unit balls in joint velocity and torque.
    None,
    /// Velocity ellipsoid from velocity limits (force ellipsoid unweighted).
    Velocity,
    /// Force ellipsoid from effort limits (velocity ellipsoid unweighted).
    Effort,
    /// Both.
    Both,
}

impl WeightArg {
    pub fn weighting(self) -> Weighting {
        let (v, e) = match self {
            WeightArg::None => (false, false),
            WeightArg::Velocity => (true, false),
            WeightArg::Effort => (false, true),
            WeightArg::Both => (true, true),
        };
        Weighting {
            velocity_limits: v,
            effort_limits: e,
        }
    }
}

/// An SVD backend by name, as `--svd` gives it (a batched kernel serves the serial fast path;
/// configurations off it take its scalar counterpart, the same algorithm).
fn resolve_backend(name: &str) -> Result<wsmap_svd::Backend, CliError> {
    wsmap_svd::resolve(name).map_err(|e| CliError::Usage(format!("--svd {name}: {e}")))
}

/// Build the task selection from the flag, else the mechanism's default (the file's `task`,
/// else the model's).
pub fn task_selection(
    flag: Option<&str>,
    loaded: &wsmap_mechanism::Loaded,
    file: &Path,
    length: Option<f64>,
) -> Result<TaskSelection, CliError> {
    // The analysis' message quotes the task text: cut it to a readable length.
    let clipped = |e: wsmap_analysis::AnalysisError| match e {
        wsmap_analysis::AnalysisError::Task { value, message } => {
            format!("task `{}`: {}", clip(&value), clip(&message))
        }
        e => e.to_string(),
    };
    let task = match flag {
        Some(t) => {
            TaskSelection::parse(t).map_err(|e| CliError::Usage(format!("--{}", clipped(e))))?
        }
        None => TaskSelection::parse(loaded.default_task()).map_err(|e| CliError::Input {
            file: file.to_path_buf(),
            message: format!("field `{}`", clipped(e)),
        })?,
    };
    Ok(match length {
        Some(l) => {
            // Checked here so that the message names the flag, not the task.
            if !(l.is_finite() && l > 0.0 && l <= MAX_MAGNITUDE) {
                return Err(CliError::Usage(format!(
                    "--length {l:?}: the characteristic length must be a finite number of metres > 0 and ≤ 1e6"
                )));
            }
            task.with_characteristic_length(l)?
        }
        None => task,
    })
}

pub fn run(args: &EvalArgs) -> Result<(), CliError> {
    let loaded = load_mechanism(&args.mechanism)?;
    let model: &dyn Mechanism = &*loaded.model;
    let task = task_selection(args.task.as_deref(), &loaded, &args.mechanism, args.length)?;
    let mut settings = Settings::new(task);
    settings.weighting = args.weight.weighting();
    settings.penalty = args.penalty.form();
    // The axes only when printed: without them a serial arm takes the batch path.
    settings.axes = args.axes;
    let analyzer = Analyzer::new(model, settings)?;
    let svd = resolve_backend(&args.svd)?;
    let threads = wsmap_engine::run::resolve_threads(&args.configs, Some(args.threads), 0)
        .map_err(CliError::Engine)?;
    let csv = read_text(&args.configs).map_err(|e| CliError::Input {
        file: args.configs.clone(),
        message: format!("cannot read: {e}"),
    })?;
    let rows = read_configs(&csv, &args.configs, model)?;
    let q: Vec<f64> = rows.iter().flat_map(|(_, q)| q.iter().copied()).collect();

    // Evaluate everything first: a configuration that fails leaves no partial output.
    let kernel = svd.batch();
    let ev = Evaluator::new(model, &analyzer, svd.per_matrix()).with_kernel(kernel.as_ref());
    let table = wsmap_engine::table::evaluate(ev, &q, model.config_columns().len(), threads)
        .map_err(CliError::Engine)?;
    if let Some((row, e)) = &table.first_error {
        return Err(CliError::Config {
            file: args.configs.clone(),
            line: rows[*row].0,
            message: e.describe(model),
        });
    }
    let m = analyzer.task_dim();
    let names = analyzer.settings().task.names();
    let mut text = header(m, &names, args.axes);
    text.push('\n');
    for index in 0..table.rows {
        let row = table.row(index).expect("every row evaluated");
        format_row(&mut text, index, &row);
        text.push('\n');
    }
    let mut out = Output::open(args.out.as_deref())?;
    let path = out.path();
    out.writer()
        .write_all(text.as_bytes())
        .map_err(|source| CliError::Write { path, source })?;
    out.commit()?;
    if let Some(p) = &args.out {
        errln!(
            "wsmap: wrote {} to {}",
            crate::output::counted(rows.len(), "configuration", "configurations"),
            p.display()
        );
    }
    Ok(())
}

/// Output header; see docs/cli.md for the meaning of each column.
pub fn header(m: usize, rows: &[&str], axes: bool) -> String {
    let mut h = String::from("index,case,stable,manipulable,singular,singularity,rank");
    for i in 1..=m {
        h.push_str(&format!(",sigma_{i}"));
    }
    for name in Measure::NAMES {
        h.push(',');
        h.push_str(name);
    }
    for i in 1..=m {
        h.push_str(&format!(",force_{i}"));
    }
    h.push_str(",unbounded,passive_motions,feasible_dim");
    if axes {
        for i in 1..=m {
            for r in rows {
                h.push_str(&format!(",u{i}_{r}"));
            }
        }
    }
    h
}

pub fn format_row(out: &mut String, index: usize, r: &Row) {
    use std::fmt::Write as _;
    let b = |x: bool| if x { 1 } else { 0 };
    let kind = SINGULARITY_LABELS[r.singularity as usize];
    let _ = write!(
        out,
        "{index},{},{},{},{},{kind},{}",
        r.case,
        b(r.stable),
        b(r.manipulable),
        b(r.singular),
        r.rank
    );
    for s in r.sigma {
        let _ = write!(out, ",{}", fmt_f64(*s));
    }
    for x in r.measures {
        let _ = write!(out, ",{}", fmt_f64(x));
    }
    for f in r.force {
        let _ = write!(out, ",{}", fmt_f64(*f));
    }
    let _ = write!(
        out,
        ",{},{},{}",
        r.unbounded, r.passive_motions, r.feasible_dim
    );
    if let Some(axes) = r.axes {
        for x in axes {
            let _ = write!(out, ",{}", fmt_f64(*x));
        }
    }
}

/// The `singularity` column's labels by code (0 none, 1 I, 2 II, 3 III).
pub const SINGULARITY_LABELS: [&str; 4] = ["none", "I", "II", "III"];

/// Parse CONFIGS.csv: comma-separated numbers in the model's column order; an optional first
/// row of column names; blank lines and `#` lines skipped. Returns (line number, values).
pub fn read_configs(
    text: &str,
    file: &Path,
    model: &dyn Mechanism,
) -> Result<Vec<(usize, Vec<f64>)>, CliError> {
    let cols = model.config_columns();
    let err = |line: usize, message: String| CliError::Input {
        file: file.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let mut rows = Vec::new();
    let mut first = true;
    for (i, raw) in text.lines().enumerate() {
        let lineno = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != cols.len() {
            let names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
            return Err(err(
                lineno,
                format!(
                    "expected {} columns ({}), found {}",
                    cols.len(),
                    clip(&names.join(",")),
                    cells.len()
                ),
            ));
        }
        let is_header = first && cells.iter().any(|c| c.parse::<f64>().is_err());
        first = false;
        if is_header {
            for (k, (cell, col)) in cells.iter().zip(cols).enumerate() {
                if *cell != col.name {
                    return Err(err(
                        lineno,
                        format!("header column {} is `{}`, expected `{}` (the mechanism's column order)", k + 1, clip(cell), col.name),
                    ));
                }
            }
            continue;
        }
        let mut q = Vec::with_capacity(cells.len());
        for (k, cell) in cells.iter().enumerate() {
            let v: f64 = cell.parse().map_err(|_| {
                err(
                    lineno,
                    format!(
                        "column {} (`{}`): `{}` is not a number",
                        k + 1,
                        cols[k].name,
                        clip(cell)
                    ),
                )
            })?;
            if !v.is_finite() {
                return Err(err(
                    lineno,
                    format!(
                        "column {} (`{}`): `{}` is not finite",
                        k + 1,
                        cols[k].name,
                        clip(cell)
                    ),
                ));
            }
            // The bound of every mechanism value (docs/mechanism-format.md): beyond it the
            // kinematics could overflow.
            if v.abs() > MAX_MAGNITUDE {
                return Err(err(
                    lineno,
                    format!(
                        "column {} (`{}`): {v:?} is outside [-1e6, 1e6]",
                        k + 1,
                        cols[k].name
                    ),
                ));
            }
            q.push(v);
        }
        rows.push((lineno, q));
    }
    Ok(rows)
}
