//! `import wsmap`: the extension module `wsmap._wsmap` (mechanisms, `evaluate`, `run`);
//! `python/wsmap/__init__.py` adds the pure-Python parts (`Mechanism.from_dh`, `read`).
//!
//! Every number comes from the engine's own functions: `Mechanism.evaluate` is
//! [`wsmap_engine::table::evaluate`], the function behind `wsmap eval`, and `run` is
//! [`wsmap_engine::run_job`], behind `wsmap run`. The GIL is released while they work.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use wsmap_analysis::{Analyzer, Measure, PenaltyForm, Settings, TaskSelection, Weighting};
use wsmap_engine::{EngineError, Evaluator, Job, RunOptions};
use wsmap_mechanism::error::MAX_MAGNITUDE;
use wsmap_mechanism::{Loaded, MechanismError, Unit};

/// The SVD backend when none is named: the map engine's (one-sided Jacobi, batched).
const DEFAULT_SVD: &str = "jacobi-batch";

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(message(e))
}

/// An error's message as the command line prints it (which ends the line itself).
fn message(e: impl std::fmt::Display) -> String {
    e.to_string().trim_end().to_string()
}

/// A mechanism error as Python sees it: unreadable files are `OSError`s, the rest
/// `ValueError`s; the message is the command line's.
fn mechanism_error(e: MechanismError) -> PyErr {
    match e {
        MechanismError::Io { .. } => PyOSError::new_err(message(e)),
        e => value_error(e),
    }
}

fn engine_error(e: EngineError) -> PyErr {
    match e {
        EngineError::Mechanism(e) => mechanism_error(e),
        EngineError::Output(_) => PyOSError::new_err(message(e)),
        EngineError::Resources(_) => PyRuntimeError::new_err(message(e)),
        e => value_error(e),
    }
}

/// A mechanism model: immutable, shared by every thread that evaluates it.
#[pyclass(module = "wsmap", name = "Mechanism", frozen, subclass)]
pub struct Mechanism {
    loaded: Loaded,
    /// Where it came from (names it in messages).
    path: PathBuf,
}

#[pymethods]
impl Mechanism {
    /// Load a mechanism file (TOML; docs/mechanism-format.md).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let loaded = wsmap_mechanism::load_mechanism(&path).map_err(mechanism_error)?;
        Ok(Self { loaded, path })
    }

    /// A mechanism from the text of a mechanism file; `path` names it in messages and anchors
    /// relative paths (a URDF file) — by default the current directory.
    #[staticmethod]
    #[pyo3(signature = (text, path = None))]
    fn from_toml(text: &str, path: Option<PathBuf>) -> PyResult<Self> {
        let path = path.unwrap_or_else(|| PathBuf::from("<toml>"));
        let loaded = wsmap_mechanism::load_mechanism_str(text, &path).map_err(mechanism_error)?;
        Ok(Self { loaded, path })
    }

    /// The mechanism's name (the file's `name`).
    #[getter]
    fn name(&self) -> &str {
        &self.loaded.name
    }

    /// Where the parameters come from (the file's `source`), if it says.
    #[getter]
    fn source(&self) -> Option<&str> {
        self.loaded.source.as_deref()
    }

    /// The configuration columns, in the order `evaluate`'s rows list them.
    #[getter]
    fn columns(&self) -> Vec<String> {
        let model = &*self.loaded.model;
        model
            .config_columns()
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }

    /// Unit of each column: "rad" or "m".
    #[getter]
    fn units(&self) -> Vec<&'static str> {
        let model = &*self.loaded.model;
        model
            .config_columns()
            .iter()
            .map(|c| match c.unit {
                Unit::Radian => "rad",
                Unit::Metre => "m",
            })
            .collect()
    }

    /// Position limits, (n, 2): lower and upper per column, NaN where a column has none.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let model = &*self.loaded.model;
        let cols = model.config_columns();
        let mut v = Vec::with_capacity(2 * cols.len());
        for c in cols {
            v.push(c.lower.unwrap_or(f64::NAN));
            v.push(c.upper.unwrap_or(f64::NAN));
        }
        Ok(PyArray1::from_vec(py, v)
            .reshape([cols.len(), 2])?
            .into_any())
    }

    /// The reference configuration (a parallel mechanism's home pose), or None.
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        let model = &*self.loaded.model;
        model.home().map(|h| PyArray1::from_slice(py, h))
    }

    /// The task rows used when `evaluate` is given none (the file's `task`, else the
    /// model's, else "all").
    #[getter]
    fn default_task(&self) -> &str {
        self.loaded.default_task()
    }

    fn __repr__(&self) -> String {
        format!(
            "<wsmap.Mechanism {:?}: {} columns, from {}>",
            self.loaded.name,
            self.loaded.model.config_columns().len(),
            self.path.display()
        )
    }

    /// Evaluate configurations `q` ((N, n) or (n,), in `columns` order) and return
    /// `wsmap eval`'s columns as numpy arrays (see the type stubs for the keys).
    #[pyo3(signature = (
        q, task = None, weight = "none", length = None, svd = None, axes = false, threads = 0,
        errors = "raise", penalty = "normalized"
    ))]
    #[allow(clippy::too_many_arguments)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        task: Option<&str>,
        weight: &str,
        length: Option<f64>,
        svd: Option<&str>,
        axes: bool,
        threads: usize,
        errors: &str,
        penalty: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let model = &*self.loaded.model;
        let dq = model.config_columns().len();
        let flag = match errors {
            "raise" => false,
            "flag" => true,
            other => {
                return Err(value_error(format!(
                    "errors = {other:?}: must be \"raise\" or \"flag\""
                )))
            }
        };
        let settings = self.settings(task, weight, length, penalty, axes)?;
        let analyzer = Analyzer::new(model, settings).map_err(value_error)?;
        let name = svd.unwrap_or(DEFAULT_SVD);
        let backend =
            wsmap_svd::resolve(name).map_err(|e| value_error(format!("svd {name:?}: {e}")))?;
        wsmap_engine::run::resolve_threads(Path::new("<evaluate>"), Some(threads), 0).map_err(
            |_| {
                value_error(format!(
                    "threads = {threads}: at most {} ({} per core); 0 uses every core",
                    wsmap_engine::run::MAX_THREADS_PER_CORE * wsmap_engine::run::available_cores(),
                    wsmap_engine::run::MAX_THREADS_PER_CORE
                ))
            },
        )?;

        // Rows as one contiguous float64 block (a copy only where `q` is not one already).
        let np = py.import("numpy")?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("dtype", np.getattr("float64")?)?;
        let arr = np.call_method("ascontiguousarray", (q,), Some(&kwargs))?;
        let arr = arr.cast_into::<numpy::PyUntypedArray>().map_err(|_| {
            value_error("q: expected an array of configurations (N, n) or one configuration (n,)")
        })?;
        let shape = arr.shape().to_vec();
        let rows = match shape.as_slice() {
            [n] if *n == dq => 1,
            [r, n] if *n == dq => *r,
            _ => {
                return Err(value_error(format!(
                    "q has shape {shape:?}; {} has {dq} columns ({}): give (N, {dq}) or ({dq},)",
                    self.loaded.name,
                    self.columns().join(", ")
                )))
            }
        };
        let arr = arr.into_any();
        let values = arr.cast::<numpy::PyArrayDyn<f64>>()?.readonly();
        let q = values.as_slice().map_err(value_error)?;
        debug_assert_eq!(q.len(), rows * dq);

        let kernel = backend.batch();
        let ev =
            Evaluator::new(model, &analyzer, backend.per_matrix()).with_kernel(kernel.as_ref());
        let table = py
            .detach(|| wsmap_engine::table::evaluate(ev, q, dq, threads))
            .map_err(engine_error)?;
        if let (false, Some((row, e))) = (flag, &table.first_error) {
            return Err(value_error(format!("row {row}: {}", e.describe(model))));
        }
        columns_dict(py, table)
    }
}

impl Mechanism {
    /// The analysis settings of one `evaluate` call, checked as `wsmap eval` checks its flags.
    fn settings(
        &self,
        task: Option<&str>,
        weight: &str,
        length: Option<f64>,
        penalty: &str,
        axes: bool,
    ) -> PyResult<Settings> {
        let rows = task.unwrap_or(self.loaded.default_task());
        let mut task = TaskSelection::parse(rows).map_err(value_error)?;
        if let Some(l) = length {
            if !(l.is_finite() && l > 0.0 && l <= MAX_MAGNITUDE) {
                return Err(value_error(format!(
                    "length = {l:?}: the characteristic length must be a finite number of metres > 0 and ≤ 1e6"
                )));
            }
            task = task.with_characteristic_length(l).map_err(value_error)?;
        }
        let mut settings = Settings::new(task);
        settings.weighting = Weighting::parse(weight).ok_or_else(|| {
            value_error(format!(
                "weight = {weight:?}: must be \"none\", \"velocity\", \"effort\" or \"both\""
            ))
        })?;
        settings.penalty = PenaltyForm::parse(penalty).ok_or_else(|| {
            value_error(format!(
                "penalty = {penalty:?}: must be \"normalized\" or \"tsai\""
            ))
        })?;
        settings.axes = axes;
        Ok(settings)
    }
}

/// The table as `{column: array}`, each array taking over its column's memory (no copy).
fn columns_dict(py: Python<'_>, t: wsmap_engine::table::Table) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let (rows, m) = (t.rows, t.m);
    let index: Vec<i64> = (0..rows as i64).collect();
    d.set_item("index", PyArray1::from_vec(py, index))?;
    d.set_item("valid", PyArray1::from_vec(py, t.valid))?;
    d.set_item("case", PyArray1::from_vec(py, t.case))?;
    d.set_item("stable", PyArray1::from_vec(py, t.stable))?;
    d.set_item("manipulable", PyArray1::from_vec(py, t.manipulable))?;
    d.set_item("singular", PyArray1::from_vec(py, t.singular))?;
    d.set_item("singularity", PyArray1::from_vec(py, t.singularity))?;
    d.set_item("rank", PyArray1::from_vec(py, t.rank))?;
    d.set_item("sigma", PyArray1::from_vec(py, t.sigma).reshape([rows, m])?)?;
    for (name, col) in Measure::NAMES.iter().zip(t.measures) {
        d.set_item(*name, PyArray1::from_vec(py, col))?;
    }
    d.set_item("force", PyArray1::from_vec(py, t.force).reshape([rows, m])?)?;
    d.set_item("unbounded", PyArray1::from_vec(py, t.unbounded))?;
    d.set_item("passive_motions", PyArray1::from_vec(py, t.passive_motions))?;
    d.set_item("feasible_dim", PyArray1::from_vec(py, t.feasible_dim))?;
    if let Some(axes) = t.axes {
        d.set_item("axes", PyArray1::from_vec(py, axes).reshape([rows, m, m])?)?;
    }
    Ok(d)
}

/// A job's TOML text from a dict (str, int, float, bool, lists and dicts of them).
fn toml_of(v: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    let bad = || {
        value_error(format!(
            "job field `{at}`: {} is not a TOML value (str, int, float, bool, list or dict)",
            v.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))
    };
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract().map_err(|_| bad())?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::map::Map::new();
        for (k, x) in d.iter() {
            let k: String = k.extract().map_err(|_| bad())?;
            let here = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            t.insert(k, toml_of(&x, &here)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            a.push(toml_of(&x?, &format!("{at}[{i}]"))?);
        }
        return Ok(toml::Value::Array(a));
    }
    // A path (pathlib) as its string.
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(toml::Value::String(p.to_string_lossy().into_owned()));
    }
    Err(bad())
}

/// A job dict's deserialisation error, naming the field (`sampler.kind`) from the line of the
/// generated TOML text that it points at.
fn dict_field_error(text: &str, e: &toml::de::Error) -> String {
    let field = e.span().and_then(|span| {
        let start = span.start.min(text.len());
        let lines: Vec<&str> = text[..start].split('\n').collect();
        let here = text[start..].split('\n').next().unwrap_or("");
        let line = format!("{}{here}", lines.last().copied().unwrap_or(""));
        let key = line.split_once(" = ").map(|(k, _)| k.trim().to_string());
        let table = lines.iter().rev().find_map(|l| {
            l.trim()
                .strip_prefix('[')
                .map(|t| t.trim_matches(|c| c == '[' || c == ']').to_string())
        });
        match (table, key) {
            (Some(t), Some(k)) => Some(format!("{t}.{k}")),
            (None, Some(k)) => Some(k),
            (Some(t), None) => Some(t),
            (None, None) => None,
        }
    });
    match field {
        Some(f) => format!("job field `{f}`: {}", e.message()),
        None => format!("job: {}", e.message()),
    }
}

/// The job file's path (or `<job>` for a dict) and its text.
fn job_text(job: &Bound<'_, PyAny>) -> PyResult<(PathBuf, String)> {
    if let Ok(d) = job.cast::<PyDict>() {
        let value = toml_of(d.as_any(), "")?;
        let text = toml::to_string(&value).map_err(value_error)?;
        // The text is ours, not the user's: a parse error names the dict's field instead of
        // quoting a line of it.
        if let Err(e) = toml::from_str::<Job>(&text) {
            return Err(value_error(dict_field_error(&text, &e)));
        }
        // Relative paths in the dict are relative to the current directory.
        return Ok((PathBuf::from("<job>"), text));
    }
    let path: PathBuf = job
        .extract()
        .map_err(|_| value_error("job: give a job file's path or the job as a dict"))?;
    let text = std::fs::read_to_string(&path)
        .map_err(|e| PyOSError::new_err(format!("{}: cannot read: {e}", path.display())))?;
    Ok((path, text))
}

/// A summary value as Python sees it: numbers as numbers, true/false as booleans.
fn typed<'py>(py: Python<'py>, s: &str) -> PyResult<Bound<'py, PyAny>> {
    Ok(match s {
        "true" => PyBool::new(py, true).to_owned().into_any(),
        "false" => PyBool::new(py, false).to_owned().into_any(),
        _ => {
            if let Ok(i) = s.parse::<i64>() {
                i.into_pyobject(py)?.into_any()
            } else if let Ok(f) = s.parse::<f64>() {
                f.into_pyobject(py)?.into_any()
            } else {
                s.into_pyobject(py)?.into_any()
            }
        }
    })
}

/// Run a map job (a job file's path, or the job as a dict; none: the built-in UR5 example
/// of `wsmap run`) and return its summary. See the type stubs.
#[pyfunction]
#[pyo3(signature = (job = None, output = None, shard = None, threads = None, raw = false, svd = None))]
fn run<'py>(
    py: Python<'py>,
    job: Option<&Bound<'py, PyAny>>,
    output: Option<PathBuf>,
    shard: Option<(u64, u64)>,
    threads: Option<usize>,
    raw: bool,
    svd: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    // No job: the built-in example, as `wsmap run` without one (its model compiled in).
    let builtin = job.is_none();
    let (job_file, text) = match job {
        None => (
            PathBuf::from(wsmap_engine::builtin::JOB_FILE),
            wsmap_engine::builtin::JOB.to_string(),
        ),
        Some(job) => job_text(job)?,
    };
    let parsed = Job::from_str(&text, &job_file).map_err(engine_error)?;
    if let Some(name) = &svd {
        wsmap_svd::resolve(name).map_err(|e| value_error(format!("svd {name:?}: {e}")))?;
    }
    let opts = RunOptions {
        output,
        raw,
        svd,
        threads,
        shard,
        mechanism_text: builtin.then_some(wsmap_engine::builtin::MECHANISM),
        ..RunOptions::default()
    };
    let stop = AtomicBool::new(false);
    let mut interrupted = None;
    // The job runs on its own thread while this one, holding the GIL only for a moment every
    // 50 ms, watches for Ctrl-C: then the run stops claiming work and finishes a valid file
    // marked incomplete, and the KeyboardInterrupt is raised.
    let report = std::thread::scope(|s| {
        let worker = s.spawn(|| {
            wsmap_engine::run_job(&parsed, &job_file, &text, &opts, &stop, &mut |_, _| {})
        });
        while !worker.is_finished() {
            py.detach(|| std::thread::sleep(Duration::from_millis(50)));
            if let Err(e) = py.check_signals() {
                stop.store(true, Ordering::SeqCst);
                interrupted.get_or_insert(e);
            }
        }
        worker
            .join()
            .map_err(|_| PyRuntimeError::new_err("the map job panicked"))
    })?;
    let report = report.map_err(engine_error)?;
    if let Some(e) = interrupted {
        return Err(e);
    }
    let d = PyDict::new(py);
    let summary: BTreeMap<_, _> = report.summary;
    for (k, v) in &summary {
        d.set_item(k, typed(py, v)?)?;
    }
    d.set_item("path", report.path.to_string_lossy().into_owned())?;
    d.set_item("seconds", report.seconds)?;
    d.set_item("evaluated", report.evaluated)?;
    if !report.complete {
        return Err(PyKeyboardInterrupt::new_err(format!(
            "the run stopped early: {} is marked incomplete",
            report.path.display()
        )));
    }
    Ok(d)
}

/// The names of the measure columns, in `wsmap eval`'s order.
#[pyfunction]
fn measure_names() -> Vec<&'static str> {
    Measure::NAMES.to_vec()
}

/// The SVD backends this build offers on this CPU.
#[pyfunction]
fn svd_backends() -> Vec<&'static str> {
    wsmap_svd::names()
}

#[pymodule]
fn _wsmap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Mechanism>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(measure_names, m)?)?;
    m.add_function(wrap_pyfunction!(svd_backends, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_SVD", DEFAULT_SVD)?;
    Ok(())
}
