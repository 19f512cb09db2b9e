//! Mechanism models for wsmap.
//!
//! A model ([`Mechanism`]) is immutable and `Send + Sync`, shared by all threads; each thread
//! owns a [`Data`] workspace (Pinocchio's Model/Data split) that [`Mechanism::compute`] fills for
//! one configuration without allocating:
//!
//! * `jt` — the unconstrained task Jacobian J_T, 6 × n, rows `[v; ω]` of the task frame (twist
//!   at the task point, in the base/world frame);
//! * `jc` — the constraint Jacobian J_c, c × n (c = 0 for serial arms);
//! * the active/passive split is static: [`Mechanism::coordinates`].
//!
//! Models configured by a task pose (parallel mechanisms) may also fill `jinv`, the classic
//! inverse Jacobian from task twist to active rates, which the analysis uses as a fast path.
//!
//! # Layout
//!
//! * this file — the contract every model meets ([`Mechanism`], [`BatchKinematics`]) and the
//!   vocabulary it is written in ([`Data`], [`Coordinate`], [`ConfigError`], …);
//! * [`spec`] — the file formats: one file per model table, parsed, validated and built into a
//!   model; [`load_mechanism`] reads a file;
//! * `model/` — the models, one file per family ([`SerialMechanism`], [`ClosedMechanism`],
//!   [`ParallelMechanism`], [`DirectMechanism`]) and [`Model`], any of them;
//! * [`chain`] — serial-chain kinematics, shared by serial arms, closed chains and batches;
//! * [`batch`] — the lockstep (SIMD) kernels behind [`BatchKinematics`]; [`sincos`] — the
//!   vectorised sin/cos they and [`chain`] use;
//! * [`spatial`] — rigid-body helpers; [`error`] — errors that name the file and field.
//!
//! Dependencies run one way: `spec → model → batch → chain → sincos`, all on this file's
//! vocabulary, which itself needs only [`BatchData`] from `batch`.

pub mod batch;
pub mod chain;
pub mod error;
mod model;
pub mod sincos;
pub mod spatial;
pub mod spec;

pub use batch::{BatchData, BATCH_LANES};
pub use error::MechanismError;
pub use model::{
    Attachment, ChainView, ClosedMechanism, DirectMechanism, Form, JacobianFrame, Model,
    ParallelMechanism, SerialMechanism,
};
pub use spec::{load_mechanism, load_mechanism_str, Loaded};

use faer::Mat;
use glam::DAffine3;

/// What a generalized velocity coordinate measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoordKind {
    /// Joint angle rate, rad/s.
    Revolute,
    /// Joint displacement rate, m/s.
    Prismatic,
    /// A component of a body twist or relative angular velocity (quasi-velocity).
    Twist,
}

/// One generalized velocity coordinate q̇_i.
#[derive(Clone, Debug, PartialEq)]
pub struct Coordinate {
    pub name: String,
    pub kind: CoordKind,
    pub active: bool,
    /// Maximum |q̇_i| (rad/s or m/s); used to weight the velocity ellipsoid.
    pub velocity_limit: Option<f64>,
    /// Maximum |τ_i| (N·m or N); used to weight the force ellipsoid.
    pub effort_limit: Option<f64>,
}

/// Unit of one configuration column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    Radian,
    Metre,
}

/// One column of a configuration (what a CONFIGS.csv row lists, in order).
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigColumn {
    pub name: String,
    pub unit: Unit,
    /// Position limits, if any (used by the joint-limit penalty and by samplers).
    pub lower: Option<f64>,
    pub upper: Option<f64>,
}

/// How the analysis may treat a model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Structure {
    /// No constraints, all coordinates active: M = J_T (fast path, no null space).
    Serial,
    /// Pose-configured parallel mechanism. `jinv` (n_a × t) maps the task twist components
    /// `twist_rows` (indices into `[vx, vy, vz, wx, wy, wz]`) to the active rates. `jt`/`jc`
    /// are filled as well, so the general path gives the same answer.
    Inverse { twist_rows: Vec<usize> },
    /// Constrained mechanism whose passive coordinates eliminate chain by chain (the Stewart
    /// platform's 42-coordinate form): `jinv` (n_a × t) is the reduced map from the task twist
    /// components `twist_rows` to the active rates, and `passive_motions` passive motions
    /// move no task coordinate (leg spins). `jt`/`jc` are filled too, for the general path.
    Eliminated {
        twist_rows: Vec<usize>,
        passive_motions: usize,
    },
    /// General constrained mechanism: use `jt`, `jc` and the active mask.
    Constrained,
}

/// Per-thread workspace: every buffer a model needs for one configuration.
#[derive(Clone, Debug)]
pub struct Data {
    /// Task Jacobian, 6 × n.
    pub jt: Mat<f64>,
    /// Constraint Jacobian, c × n.
    pub jc: Mat<f64>,
    /// Inverse Jacobian, n_a × t (for [`Structure::Inverse`] and [`Structure::Eliminated`];
    /// otherwise 0 × 0).
    pub jinv: Mat<f64>,
    /// Pose of the task frame in the base/world frame.
    pub task_pose: DAffine3,
    /// Joint positions of the configuration columns that have limits (for the penalty), in
    /// `config_columns` order; for pose-configured models these are the leg lengths.
    pub joint_positions: Vec<f64>,
    /// Model-specific scratch (joint frames etc.), sized by the model.
    pub frames: Vec<DAffine3>,
    /// Model-specific matrix scratch (e.g. one chain's Jacobian), sized by the model.
    pub scratch: Mat<f64>,
}

impl Data {
    pub fn new(
        n: usize,
        c: usize,
        n_active_inverse: usize,
        t_inverse: usize,
        n_pos: usize,
        n_frames: usize,
    ) -> Self {
        Self {
            jt: Mat::zeros(6, n),
            jc: Mat::zeros(c, n),
            jinv: Mat::zeros(n_active_inverse, t_inverse),
            task_pose: DAffine3::IDENTITY,
            joint_positions: vec![0.0; n_pos],
            frames: vec![DAffine3::IDENTITY; n_frames],
            scratch: Mat::zeros(0, 0),
        }
    }
}

/// Limits for the joint-limit penalty: one entry per [`Data::joint_positions`] element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionLimit {
    pub lower: f64,
    pub upper: f64,
}

/// A mechanism model. Immutable; `compute` writes only into `data`.
pub trait Mechanism: Send + Sync {
    fn name(&self) -> &str;
    /// The n generalized velocity coordinates, in column order of `jt`/`jc`.
    fn coordinates(&self) -> &[Coordinate];
    /// What one configuration row lists.
    fn config_columns(&self) -> &[ConfigColumn];
    /// Number of constraint rows c.
    fn constraint_rows(&self) -> usize;
    fn structure(&self) -> Structure;
    /// Position limits matching `Data::joint_positions` (empty if none).
    fn position_limits(&self) -> &[PositionLimit];
    /// Task rows the file asks for when the user gives none (None: all six).
    fn default_task(&self) -> Option<&str> {
        None
    }
    /// A reference configuration (e.g. a parallel mechanism's home pose), used where a column
    /// without limits needs a default value.
    fn home(&self) -> Option<&[f64]> {
        None
    }
    /// A workspace sized for this model.
    fn new_data(&self) -> Data;
    /// Fill `data` for configuration `q` (`config_columns().len()` values). Must not allocate.
    fn compute(&self, q: &[f64], data: &mut Data) -> Result<(), ConfigError>;
    /// The lockstep batch path, for models that have one (serial arms): per lane the same
    /// bits as `compute`, several configurations per vector instruction.
    fn batch_kinematics(&self) -> Option<&dyn BatchKinematics> {
        None
    }
}

/// Models that can evaluate configurations in lockstep batches.
pub trait BatchKinematics: Send + Sync {
    /// The validity check `Mechanism::compute` performs (same errors), without computing.
    fn check(&self, q: &[f64]) -> Result<(), ConfigError>;
    /// Whether every configuration of `qs` (rows of `dim` values, back to back) passes
    /// [`BatchKinematics::check`]: one pass over a whole chunk instead of a call per row.
    fn check_all(&self, qs: &[f64], dim: usize) -> bool {
        dim > 0 && qs.chunks(dim).all(|q| self.check(q).is_ok())
    }
    fn new_batch_data(&self) -> BatchData;
    /// Evaluate `qs.len() ≤ BATCH_LANES` configurations that passed `check`, on `arch` (every
    /// instruction set gives the same bits); lane l ← `qs[l]`. Lanes ≥ qs.len() hold
    /// unspecified (finite) values. Must not allocate.
    fn compute_batch(&self, arch: wsmap_simd::Arch, qs: &[&[f64]], out: &mut BatchData);
}

/// A configuration the model cannot evaluate (e.g. a pose whose legs have zero length).
///
/// Plain data (`Copy`, no heap): the batch engine meets these in its hot loop and must not
/// allocate there. `Display` names a column by its 1-based position;
/// [`ConfigError::named`] names it as the model does.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("expected {expected} configuration values, got {got}")]
    Arity { expected: usize, got: usize },
    /// `column` is the 0-based index into [`Mechanism::config_columns`].
    #[error("configuration value {} = {value} is not finite", column + 1)]
    NonFinite { column: usize, value: f64 },
    /// Beyond the bound of every value a user gives ([`error::MAX_MAGNITUDE`]); models
    /// themselves take any finite value (a direct Jacobian of 1e300 is a test of scaling).
    #[error("configuration value {} = {value:?} is outside [-1e6, 1e6]", column + 1)]
    OutOfRange { column: usize, value: f64 },
    /// Leg `leg` (1-based) of a parallel mechanism has a non-finite length.
    #[error("leg {leg} length is not finite ({length})")]
    LegNotFinite { leg: usize, length: f64 },
    /// Platform point `leg` (1-based) meets base point `leg`.
    #[error("leg {leg} has zero length: platform point {leg} meets base point {leg}")]
    LegZeroLength { leg: usize },
    /// A contact without `normal` whose point coincides with the task point.
    #[error(
        "contact point of chain at [{}, {}, {}] coincides with the task point: give `normal`",
        point[0], point[1], point[2]
    )]
    ContactAtTaskPoint { point: [f64; 3] },
}

impl ConfigError {
    /// The message with a non-finite value's column named as in `columns` (the model's
    /// [`Mechanism::config_columns`]); formatting allocates, so callers do it off the hot path.
    pub fn named(&self, columns: &[ConfigColumn]) -> String {
        match *self {
            Self::NonFinite { column, value } if column < columns.len() => format!(
                "configuration value {} = {value} is not finite",
                columns[column].name
            ),
            Self::OutOfRange { column, value } if column < columns.len() => format!(
                "configuration value {} = {value:?} is outside [-1e6, 1e6]",
                columns[column].name
            ),
            _ => self.to_string(),
        }
    }
}

/// Shared check used by every model's `compute`.
pub(crate) fn check_config(q: &[f64], cols: &[ConfigColumn]) -> Result<(), ConfigError> {
    if q.len() != cols.len() {
        return Err(ConfigError::Arity {
            expected: cols.len(),
            got: q.len(),
        });
    }
    for (column, &value) in q.iter().enumerate() {
        if !value.is_finite() {
            return Err(ConfigError::NonFinite { column, value });
        }
    }
    Ok(())
}
