//! Mechanism files (TOML, SI units, radians): exactly one model table among `[serial]`,
//! `[urdf]`, `[closed]`, `[parallel]`, `[direct]`, plus a name and a citation.
//!
//! One file per table: its serde structs mirror the file format (unknown keys rejected) and its
//! `build` validates the values, naming the offending field, and builds the model.

mod closed;
mod direct;
mod parallel;
mod serial;
mod urdf;

use std::path::Path;

use serde::Deserialize;

pub use closed::{ChainSpec, ClosedSpec, TaskPoint};
pub use direct::DirectSpec;
pub use parallel::{semi_regular_points, FormName, ParallelSpec, SemiRegular};
pub use serial::{Convention, DhJointSpec, PoseSpec, SerialSpec};
pub use urdf::UrdfSpec;

use crate::error::{Ctx, MechanismError};
use crate::model::Model;

/// A whole mechanism file as parsed, before its model table is validated.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MechanismFile {
    pub name: String,
    /// Where the parameters come from.
    pub source: Option<String>,
    pub description: Option<String>,
    /// Task selection used when the command line gives none (e.g. "planar", "vx,vy").
    pub task: Option<String>,
    pub serial: Option<SerialSpec>,
    pub urdf: Option<UrdfSpec>,
    pub closed: Option<ClosedSpec>,
    pub parallel: Option<ParallelSpec>,
    pub direct: Option<DirectSpec>,
}

/// A loaded mechanism file.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub name: String,
    pub source: Option<String>,
    /// The file's task selection, if any.
    pub task: Option<String>,
    pub model: Model,
}

impl Loaded {
    /// Task selection to use when the user gives none: the file's, then the model's, then "all".
    pub fn default_task(&self) -> &str {
        self.task
            .as_deref()
            .or(self.model.default_task())
            .unwrap_or("all")
    }
}

/// Read and validate a mechanism file.
pub fn load_mechanism(path: impl AsRef<Path>) -> Result<Loaded, MechanismError> {
    let path = path.as_ref();
    let text = crate::error::read_text(path).map_err(|source| MechanismError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    load_mechanism_str(&text, path)
}

/// Parse a mechanism file's text; `path` names it in errors and anchors relative paths.
pub fn load_mechanism_str(text: &str, path: impl AsRef<Path>) -> Result<Loaded, MechanismError> {
    let ctx = Ctx::new(path.as_ref());
    let file: MechanismFile = toml::from_str(text).map_err(|e| MechanismError::Parse {
        file: ctx.file.clone(),
        message: crate::error::toml_message(text, &e),
    })?;
    ctx.name("name", &file.name)?;
    let present: Vec<&str> = [
        ("serial", file.serial.is_some()),
        ("urdf", file.urdf.is_some()),
        ("closed", file.closed.is_some()),
        ("parallel", file.parallel.is_some()),
        ("direct", file.direct.is_some()),
    ]
    .into_iter()
    .filter_map(|(k, p)| p.then_some(k))
    .collect();
    if present.len() != 1 {
        return Err(ctx.field(
            "[serial] | [urdf] | [closed] | [parallel] | [direct]",
            present,
            "a mechanism file needs exactly one model table",
        ));
    }
    let name = file.name.as_str();
    let model = if let Some(s) = &file.serial {
        Model::Serial(s.build(name, &ctx)?)
    } else if let Some(s) = &file.urdf {
        Model::Serial(s.build(name, &ctx)?)
    } else if let Some(s) = &file.closed {
        Model::Closed(s.build(name, &ctx)?)
    } else if let Some(s) = &file.parallel {
        Model::Parallel(s.build(name, &ctx)?)
    } else {
        Model::Direct(
            file.direct
                .as_ref()
                .expect("one table present")
                .build(name, &ctx)?,
        )
    };
    Ok(Loaded {
        name: file.name,
        source: file.source,
        task: file.task,
        model,
    })
}
