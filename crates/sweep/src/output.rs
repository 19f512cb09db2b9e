//! The sweep table in an MCAP file: one JSON message per design and stage on
//! `/wsmap/sweep/designs` (schema `wsmap.SweepDesign`), the sweep file in the run metadata and
//! the ranking settings in `wsmap_sweep` metadata.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};
use wsmap_mcap::{MapWriter, RunInfo, WriterOptions};

use std::sync::atomic::AtomicBool;

use crate::run::{Row, SweepOptions};
use crate::spec::Sweep;
use crate::table;
use crate::SweepError;

/// Topic of the design table.
pub const TOPIC_DESIGNS: &str = "/wsmap/sweep/designs";

/// JSON Schema of one row.
pub const DESIGN_SCHEMA: &str = r#"{
  "title": "wsmap.SweepDesign",
  "type": "object",
  "properties": {
    "design": {"type": "integer", "description": "design index (depends only on the sweep file)"},
    "stage": {"type": "integer"},
    "parameters": {"type": "object", "additionalProperties": {"type": ["number", "null"]}},
    "indices": {"type": "object", "additionalProperties": {"type": ["number", "null"]}, "description": "null where undefined (NaN) or infinite"},
    "pareto_rank": {"type": ["integer", "null"]},
    "feasible": {"type": "boolean"},
    "invalid": {"type": ["string", "null"], "description": "why the design could not be evaluated"}
  },
  "required": ["design", "stage", "parameters", "indices", "feasible"]
}"#;

fn num(x: f64) -> Value {
    // JSON has no NaN or infinity.
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// One row as a JSON object.
pub fn row_json(sweep: &Sweep, r: &Row) -> Value {
    let params: Map<String, Value> = sweep
        .parameters
        .iter()
        .zip(&r.values)
        .map(|(p, &v)| (p.name.clone(), num(v)))
        .collect();
    let indices: Map<String, Value> = r
        .indices
        .iter()
        .map(|(k, &v)| (k.clone(), num(v)))
        .collect();
    json!({
        "design": r.design,
        "stage": r.stage,
        "parameters": params,
        "indices": indices,
        "pareto_rank": r.rank,
        "feasible": r.feasible,
        "invalid": r.invalid,
    })
}

/// Writes `rows` to `path` (temporary file and rename, like every wsmap output).
pub fn write_mcap(
    sweep: &Sweep,
    rows: &[Row],
    complete: bool,
    path: &Path,
    opts: &SweepOptions,
    stop: &AtomicBool,
) -> Result<PathBuf, SweepError> {
    let mcap = |e| SweepError::Engine(wsmap_engine::EngineError::Output(e));
    let mut run = RunInfo::now(sweep.text.clone(), "");
    run.extra.insert("kind".into(), "sweep".into());
    run.extra
        .insert("sweep_file".into(), sweep.file.display().to_string());
    run.extra
        .insert("job_file".into(), sweep.job_file.display().to_string());
    run.extra.insert("job_text".into(), sweep.job_text.clone());
    run.extra
        .insert("mechanism".into(), sweep.mechanism.display().to_string());
    // What resume and merge check: the sweep's identity, and which designs these rows are.
    run.extra
        .insert(table::KEY_HASH.into(), table::sweep_hash(sweep)?);
    let len = crate::designs::Designs::new(sweep)?.len();
    run.extra.insert(table::KEY_DESIGNS.into(), len.to_string());
    if let Some((k, n)) = opts.shard {
        let r = wsmap_sampler::shard(len, k, n);
        run.extra
            .insert(table::KEY_SHARD.into(), format!("{k}/{n}"));
        run.extra.insert(
            table::KEY_DESIGN_RANGE.into(),
            format!("{}..{}", r.start, r.end),
        );
    }
    let mut w = MapWriter::create(
        path,
        WriterOptions {
            run,
            ..WriterOptions::default()
        },
    )
    .map_err(mcap)?;
    let ch = w
        .add_json_channel(TOPIC_DESIGNS, "wsmap.SweepDesign", DESIGN_SCHEMA)
        .map_err(mcap)?;
    for r in rows {
        w.write_json(ch, &row_json(sweep, r).to_string())
            .map_err(mcap)?;
    }
    let mapped = if sweep.keep_maps > 0 && complete {
        crate::run::write_best_maps(sweep, rows, sweep.keep_maps, opts, &mut w, stop)?
    } else {
        Vec::new()
    };
    let mut meta = BTreeMap::new();
    let names = |f: &dyn Fn(&crate::spec::Objective) -> bool| {
        sweep
            .objectives
            .iter()
            .filter(|o| f(o))
            .map(|o| o.index.clone())
            .collect::<Vec<_>>()
            .join(",")
    };
    meta.insert("maximize".into(), names(&|o| o.maximize));
    meta.insert("minimize".into(), names(&|o| !o.maximize));
    meta.insert(
        "constraints".into(),
        sweep
            .constraints
            .iter()
            .map(|c| c.text.clone())
            .collect::<Vec<_>>()
            .join(";"),
    );
    meta.insert(
        "parameters".into(),
        sweep
            .parameters
            .iter()
            .map(|p| format!("{}={}", p.name, p.path))
            .collect::<Vec<_>>()
            .join(","),
    );
    meta.insert("rows".into(), rows.len().to_string());
    let front: Vec<String> = crate::run::front(sweep, rows)
        .iter()
        .map(|r| r.design.to_string())
        .collect();
    meta.insert("pareto_front".into(), front.join(","));
    let mapped: Vec<String> = mapped.iter().map(|d| d.to_string()).collect();
    meta.insert("maps".into(), mapped.join(","));
    w.set_summary(meta);
    w.finish(complete).map_err(mcap)
}
