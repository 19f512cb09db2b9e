//! The constrained-manipulability framework (see `docs/theory.md`).
//!
//! For one configuration of a mechanism with task Jacobian J_T (m × n, after task selection),
//! constraint Jacobian J_c (c × n) and active rows `a`:
//!
//! 1. `S` = basis of N(J_c) from the SVD of J_c (identity when c = 0);
//! 2. `S_a' = W S_a` (W: joint-limit weights) = `U_a Σ_a V_aᵀ`, `V_a = [V_1 V_2]`;
//! 3. case 1 if `V_2` is empty, case 3 if `J_T S V_2 ≠ 0`, else case 2;
//! 4. the velocity ellipsoid is the image of the unit ball under `M = J_T S V_1 Σ_1⁻¹`, plus the
//!    unbounded directions `R(J_T S V_2)` in case 3 (a cylinder; its bounded cross-section is
//!    the image of `P⊥ M`, P⊥ the projector onto `R(J_T S V_2)^⊥`);
//! 5. the force ellipsoid is its polar: semi-axes `1/σ_i` along the same axes (zero along the
//!    unbounded directions: the degenerate slice of case 3).
//!
//! [`Analyzer`] is immutable and shared by threads; [`Workspace`] holds every buffer, so
//! [`Analyzer::evaluate`] does not allocate.

mod general;
mod inverse;
mod lanes;
mod measures;
mod scale;
mod serial;
mod task;
mod workspace;

pub use lanes::LaneBatch;
pub use measures::{
    joint_limit_penalty, joint_limit_penalty_lanes, Measure, MeasureLanes, Measures, PenaltyForm,
    MEASURE_LANES,
};
pub use task::{TaskSelection, ROW_NAMES};
pub use workspace::Workspace;

use faer::{MatMut, MatRef};
use wsmap_mechanism::{Data, Mechanism, Structure};
use wsmap_simd::Arch;
use wsmap_svd::{SvdBackend, SvdError};

/// Largest task dimension.
pub const MAX_TASK: usize = 6;

#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum AnalysisError {
    #[error("task `{value}`: {message}")]
    Task { value: String, message: String },
    #[error("weighting: {0}")]
    Weighting(String),
    #[error("tolerance `{name}` = {value}: must be finite and in (0, 1)")]
    Tolerance { name: &'static str, value: f64 },
    #[error(transparent)]
    Svd(#[from] SvdError),
}

/// Relative tolerances of the rank decisions, each against the scale named. Documented in
/// `docs/theory.md` §5.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// rank J_c = #{σ_i(J_c) > constraint · σ_1(J_c)}.
    pub constraint: f64,
    /// rank S_a' = #{σ_i(S_a') > active · σ_1(S_a')}.
    pub active: f64,
    /// case 3 iff σ_1(J_T S V_2) > unstable · ‖J_T S‖_F.
    pub unstable: f64,
    /// a finite semi-axis counts as zero (degenerate ellipsoid) if σ_i ≤ singular · σ_max.
    pub singular: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            constraint: 1e-10,
            active: 1e-10,
            unstable: 1e-9,
            singular: 1e-9,
        }
    }
}

impl Tolerances {
    fn check(&self) -> Result<(), AnalysisError> {
        for (name, value) in [
            ("constraint", self.constraint),
            ("active", self.active),
            ("unstable", self.unstable),
            ("singular", self.singular),
        ] {
            if !(value.is_finite() && value > 0.0 && value < 1.0) {
                return Err(AnalysisError::Tolerance { name, value });
            }
        }
        Ok(())
    }
}

/// Which joint limits weight the ellipsoids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Weighting {
    /// Velocity ellipsoid from the ball ‖W_v⁻¹ q̇_a‖ ≤ 1, W_v = diag(velocity limits).
    pub velocity_limits: bool,
    /// Force ellipsoid from the ball ‖W_f⁻¹ τ_a‖ ≤ 1, W_f = diag(effort limits).
    pub effort_limits: bool,
}

impl Weighting {
    /// The weighting called `name` (`none`, `velocity`, `effort`, `both`), as jobs and
    /// Python name it.
    pub fn parse(name: &str) -> Option<Self> {
        let (velocity_limits, effort_limits) = match name {
            "none" => (false, false),
            "velocity" => (true, false),
            "effort" => (false, true),
            "both" => (true, true),
            _ => return None,
        };
        Some(Self {
            velocity_limits,
            effort_limits,
        })
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub task: TaskSelection,
    pub tolerances: Tolerances,
    pub weighting: Weighting,
    /// Steepness k of the joint-limit penalty `1 − exp(−k Π f_i)`.
    pub penalty_k: f64,
    /// The penalty's per-joint factor f_i (docs/theory.md §4).
    pub penalty: PenaltyForm,
    /// Compute the principal axes. Off, `axes`/`force_axes` stay zero and the final SVD
    /// computes singular values only (cheaper: what maps of scalar measures need).
    pub axes: bool,
    /// Compute a separately weighted force ellipsoid when the weighting asks for one. Off,
    /// `force`/`force_axes` are the polar of the velocity ellipsoid (maps of velocity measures
    /// skip the second pass).
    pub force_ellipsoid: bool,
}

impl Settings {
    pub fn new(task: TaskSelection) -> Self {
        Self {
            task,
            tolerances: Tolerances::default(),
            weighting: Weighting::default(),
            penalty_k: 100.0,
            penalty: PenaltyForm::Normalized,
            axes: true,
            force_ellipsoid: true,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Case {
    /// N(S_a) = {0}: locking the actives locks the mechanism.
    One = 1,
    /// Passive motion exists but moves no task coordinate.
    Two = 2,
    /// Task motion with the actives locked: unstable.
    Three = 3,
}

/// Gosselin–Angeles singularity type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Singularity {
    /// Degenerate velocity ellipsoid (loss of task freedom), stable.
    I,
    /// Unstable (case 3), non-degenerate.
    II,
    /// Both.
    III,
}

impl Singularity {
    pub fn label(self) -> &'static str {
        match self {
            Singularity::I => "I",
            Singularity::II => "II",
            Singularity::III => "III",
        }
    }
}

/// Everything wsmap knows about one configuration. Fixed size: no allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// Task dimension m (entries past m are unused).
    pub m: usize,
    pub case: Case,
    /// Velocity semi-axes σ_1 ≥ … ≥ σ_m (`inf` along unbounded directions, first).
    pub sigma: [f64; MAX_TASK],
    /// Principal directions: `axes[i][..m]` is the unit task vector of semi-axis i.
    pub axes: [[f64; MAX_TASK]; MAX_TASK],
    /// Force semi-axes: `force[i]` along `force_axes[i]`. Without separate effort weighting
    /// these are `1/σ_i` along `axes[i]` (zero along unbounded directions).
    pub force: [f64; MAX_TASK],
    pub force_axes: [[f64; MAX_TASK]; MAX_TASK],
    /// Number of unbounded velocity directions (case 3).
    pub unbounded: usize,
    /// dim N(S_a): independent passive motions (zero in case 1).
    pub passive_motions: usize,
    /// dim N(J_c): feasible motions.
    pub feasible_dim: usize,
    /// Task rank: unbounded directions plus finite semi-axes above the singular tolerance.
    pub rank: usize,
    pub stable: bool,
    pub manipulable: bool,
    pub singular: bool,
    pub singularity: Option<Singularity>,
    pub measures: Measures,
}

/// The scalar outcome of one configuration: flags, singularity type and measures (what maps
/// need; [`Evaluation`] adds the semi-axes and principal directions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    pub case: Case,
    pub rank: usize,
    pub stable: bool,
    pub manipulable: bool,
    pub singular: bool,
    pub singularity: Option<Singularity>,
    pub measures: Measures,
}

/// The [`Summary`] of up to [`MEASURE_LANES`] serial-arm configurations (case 1, stable),
/// field by field: [`Analyzer::serial_lanes`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SummaryLanes {
    pub measures: MeasureLanes,
    pub manipulable: [bool; MEASURE_LANES],
    pub rank: [u8; MEASURE_LANES],
}

impl SummaryLanes {
    /// Lane `l` as one [`Summary`].
    pub fn lane(&self, l: usize) -> Summary {
        let manipulable = self.manipulable[l];
        Summary {
            case: Case::One,
            rank: self.rank[l] as usize,
            stable: true,
            manipulable,
            singular: !manipulable,
            singularity: (!manipulable).then_some(Singularity::I),
            measures: self.measures.lane(l),
        }
    }
}

impl Evaluation {
    /// The scalar outcome.
    pub fn summary(&self) -> Summary {
        Summary {
            case: self.case,
            rank: self.rank,
            stable: self.stable,
            manipulable: self.manipulable,
            singular: self.singular,
            singularity: self.singularity,
            measures: self.measures,
        }
    }

    pub fn sigma(&self) -> &[f64] {
        &self.sigma[..self.m]
    }

    /// Velocity transmission ratio along the task direction `u` (normalised here):
    /// `1/sqrt(uᵀ (M Mᵀ)⁻¹ u)`, the ellipsoid's radius along u.
    pub fn velocity_ratio(&self, u: &[f64]) -> f64 {
        let (s, axes) = (&self.sigma, &self.axes);
        let norm2: f64 = u.iter().map(|x| x * x).sum();
        let q: f64 = (0..self.m)
            .map(|i| {
                let c: f64 = u.iter().zip(&axes[i]).map(|(a, b)| a * b).sum();
                if c == 0.0 {
                    0.0
                } else {
                    c * c / (s[i] * s[i])
                }
            })
            .sum();
        (norm2 / q).sqrt()
    }

    /// Force transmission ratio along `u`: the force ellipsoid's radius along u.
    pub fn force_ratio(&self, u: &[f64]) -> f64 {
        let norm2: f64 = u.iter().map(|x| x * x).sum();
        let q: f64 = (0..self.m)
            .map(|i| {
                let c: f64 = u.iter().zip(&self.force_axes[i]).map(|(a, b)| a * b).sum();
                let f = self.force[i];
                if c == 0.0 {
                    0.0
                } else {
                    c * c / (f * f)
                }
            })
            .sum();
        (norm2 / q).sqrt()
    }
}

/// Shared, immutable analysis set-up for one mechanism and one task.
#[derive(Clone, Debug)]
pub struct Analyzer {
    settings: Settings,
    structure: Structure,
    n: usize,
    c: usize,
    active: Vec<usize>,
    /// Row multipliers of S_a for the velocity ellipsoid (1/q̇_max or 1).
    vel_w: Vec<f64>,
    /// Row multipliers of S_a for the force ellipsoid (τ_max), when effort weighting is on.
    force_w: Option<Vec<f64>>,
    limits: Vec<wsmap_mechanism::PositionLimit>,
    /// Whether the inverse-Jacobian fast path applies to this task.
    inverse_fast: bool,
    /// A parallel mechanism in its leg-coordinate form, fast path by elimination.
    eliminated: bool,
    /// Serial matrix M is J_T's selected rows as they are (no weights, every coordinate active).
    unit_serial: bool,
    /// Batched serial σ decide a configuration when σ_m > serial_band · σ_1
    /// ([`Analyzer::serial_decided`]).
    serial_band: f64,
}

impl Analyzer {
    pub fn new(model: &dyn Mechanism, settings: Settings) -> Result<Self, AnalysisError> {
        settings.tolerances.check()?;
        if !(settings.penalty_k.is_finite() && settings.penalty_k > 0.0) {
            return Err(AnalysisError::Weighting(format!(
                "penalty steepness k = {} must be > 0",
                settings.penalty_k
            )));
        }
        let coords = model.coordinates();
        let active: Vec<usize> = (0..coords.len()).filter(|&i| coords[i].active).collect();
        let limit = |which: &str,
                     f: &dyn Fn(&wsmap_mechanism::Coordinate) -> Option<f64>|
         -> Result<Vec<f64>, AnalysisError> {
            active
                .iter()
                .map(|&i| {
                    f(&coords[i]).ok_or_else(|| {
                        AnalysisError::Weighting(format!(
                            "{which} weighting needs the {which} limit of every active coordinate; `{}` has none",
                            coords[i].name
                        ))
                    })
                })
                .collect()
        };
        let vel_w = if settings.weighting.velocity_limits {
            limit("velocity", &|c| c.velocity_limit)?
                .into_iter()
                .map(|v| 1.0 / v)
                .collect()
        } else {
            vec![1.0; active.len()]
        };
        let force_w = if !settings.force_ellipsoid {
            None
        } else if settings.weighting.effort_limits {
            Some(limit("effort", &|c| c.effort_limit)?)
        } else if settings.weighting.velocity_limits {
            // The force ellipsoid is unweighted while the velocity one is: compute it apart.
            Some(vec![1.0; active.len()])
        } else {
            None
        };
        let structure = model.structure();
        let inverse_fast = match &structure {
            Structure::Inverse { twist_rows } | Structure::Eliminated { twist_rows, .. } => {
                *twist_rows == settings.task.rows
                    && settings.task.unweighted()
                    && active.len() == twist_rows.len()
            }
            _ => false,
        };
        let unit_serial = settings.task.unweighted()
            && vel_w.iter().all(|&w| w == 1.0)
            && active.iter().copied().eq(0..coords.len());
        let (wmin, wmax) = vel_w
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &w| (a.min(w), b.max(w)));
        let serial_band = if vel_w.iter().all(|&w| w == 1.0) {
            settings.tolerances.singular
        } else {
            settings.tolerances.singular * (wmax / wmin)
        };
        let eliminated = matches!(structure, Structure::Eliminated { .. });
        Ok(Self {
            eliminated,
            unit_serial,
            serial_band,
            structure,
            n: coords.len(),
            c: model.constraint_rows(),
            active,
            vel_w,
            force_w,
            limits: model.position_limits().to_vec(),
            inverse_fast,
            settings,
        })
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    pub fn task_dim(&self) -> usize {
        self.settings.task.dim()
    }

    /// A workspace for this analyzer and backend (allocates; create once per thread).
    pub fn workspace(&self, backend: &dyn SvdBackend) -> Workspace {
        Workspace::new(self.task_dim(), self.n, self.c, self.active.len(), backend)
    }

    /// Evaluate one configuration (fast paths where the structure allows).
    pub fn evaluate(
        &self,
        data: &Data,
        ws: &mut Workspace,
        backend: &dyn SvdBackend,
    ) -> Result<Evaluation, AnalysisError> {
        self.evaluate_impl(data, ws, backend, true)
    }

    /// Evaluate through the general constrained path only (same numbers; for checks).
    pub fn evaluate_general(
        &self,
        data: &Data,
        ws: &mut Workspace,
        backend: &dyn SvdBackend,
    ) -> Result<Evaluation, AnalysisError> {
        self.evaluate_impl(data, ws, backend, false)
    }

    fn evaluate_impl(
        &self,
        data: &Data,
        ws: &mut Workspace,
        backend: &dyn SvdBackend,
        fast: bool,
    ) -> Result<Evaluation, AnalysisError> {
        self.select_task(data.jt.as_ref(), ws);
        let m = self.task_dim();
        let mut ev = Evaluation::empty(m);
        let path =
            |ws: &mut Workspace, w: &[f64], out: &mut Ellipsoid| -> Result<(), AnalysisError> {
                // The inverse-Jacobian path covers unweighted passes (weights would not
                // commute with its G = (I + J_invᵀ J_inv)^(-1/2)).
                let unit = w.iter().all(|&x| x == 1.0);
                let spins = match (&self.structure, fast) {
                    (Structure::Serial, true) => return self.serial(ws, w, backend, out),
                    (Structure::Inverse { .. }, true) if self.inverse_fast && unit => Some(0),
                    (
                        Structure::Eliminated {
                            passive_motions, ..
                        },
                        true,
                    ) if self.inverse_fast && unit => Some(*passive_motions),
                    _ => None,
                };
                if let Some(spins) = spins {
                    if self.inverse(data.jinv.as_ref(), spins, ws, backend, out)? {
                        return Ok(());
                    }
                }
                self.general(data.jc.as_ref(), None, ws, w, backend, out)
            };
        let mut vel = Ellipsoid::new(m);
        path(ws, &self.vel_w, &mut vel)?;
        self.finish(&vel, self.penalty(data), &mut ev);
        if let Some(fw) = &self.force_w {
            let mut f = Ellipsoid::new(m);
            path(ws, fw, &mut f)?;
            for i in 0..m {
                ev.force[i] = 1.0 / f.sigma[i];
                ev.force_axes[i] = f.axes[i];
            }
        }
        Ok(ev)
    }

    /// Evaluate the general path with a caller-given basis `s` (n × k) of N(J_c) instead of the
    /// one from the SVD (for basis-invariance checks).
    pub fn evaluate_with_basis(
        &self,
        data: &Data,
        s: MatRef<'_, f64>,
        ws: &mut Workspace,
        backend: &dyn SvdBackend,
    ) -> Result<Evaluation, AnalysisError> {
        self.select_task(data.jt.as_ref(), ws);
        let m = self.task_dim();
        let mut ev = Evaluation::empty(m);
        let mut vel = Ellipsoid::new(m);
        self.general(
            data.jc.as_ref(),
            Some(s),
            ws,
            &self.vel_w,
            backend,
            &mut vel,
        )?;
        self.finish(&vel, self.penalty(data), &mut ev);
        if let Some(fw) = &self.force_w {
            let mut f = Ellipsoid::new(m);
            self.general(data.jc.as_ref(), Some(s), ws, fw, backend, &mut f)?;
            for i in 0..m {
                ev.force[i] = 1.0 / f.sigma[i];
                ev.force_axes[i] = f.axes[i];
            }
        }
        Ok(ev)
    }

    /// J_T,sel into `ws.jsel`, divided by `2^ws.task_exp` when its entries are out of the
    /// range the SVDs take as they are.
    fn select_task(&self, jt: MatRef<'_, f64>, ws: &mut Workspace) {
        let task = &self.settings.task;
        let mut out = ws.jsel.as_mut();
        for (i, (&r, &w)) in task.rows.iter().zip(&task.weights).enumerate() {
            for j in 0..self.n {
                out[(i, j)] = w * jt[(r, j)];
            }
        }
        ws.task_exp = scale::range_exponent(scale::max_abs(ws.jsel.as_ref()));
        scale::scale_down(ws.jsel.as_mut(), ws.task_exp);
    }

    /// Measures and flags from the velocity ellipsoid; force = polar.
    fn finish(&self, e: &Ellipsoid, penalty: f64, ev: &mut Evaluation) {
        let m = ev.m;
        ev.case = e.case;
        ev.unbounded = e.unbounded;
        ev.passive_motions = e.passive_motions;
        ev.feasible_dim = e.feasible_dim;
        ev.sigma = e.sigma;
        ev.axes = e.axes;
        for i in 0..m {
            ev.force[i] = 1.0 / e.sigma[i];
        }
        ev.force_axes = e.axes;
        let c = self.classify(e.case, e.rank, &e.sigma[..m], penalty);
        ev.rank = c.rank;
        ev.stable = c.stable;
        ev.manipulable = c.manipulable;
        ev.singular = c.singular;
        ev.singularity = c.singularity;
        ev.measures = c.measures;
    }

    /// Flags, singularity type and measures from a path's case, rank and semi-axes.
    fn classify(&self, case: Case, rank: usize, sigma: &[f64], penalty: f64) -> Summary {
        let m = sigma.len();
        let stable = case != Case::Three;
        let manipulable = rank == m;
        Summary {
            case,
            rank,
            stable,
            manipulable,
            singular: !(stable && manipulable),
            singularity: match (stable, manipulable) {
                (true, true) => None,
                (true, false) => Some(Singularity::I),
                (false, true) => Some(Singularity::II),
                (false, false) => Some(Singularity::III),
            },
            measures: Measures::from_sigma(sigma, penalty),
        }
    }

    /// Joint-limit penalty of the configuration in `data`.
    pub fn penalty(&self, data: &Data) -> f64 {
        joint_limit_penalty(
            &data.joint_positions,
            &self.limits,
            self.settings.penalty_k,
            self.settings.penalty,
        )
    }

    /// Whether the serial fast path may take its singular values from a batched kernel: a
    /// serial arm, no principal axes wanted, no separate force ellipsoid.
    pub fn serial_batchable(&self) -> bool {
        self.structure == Structure::Serial && !self.settings.axes && self.force_w.is_none()
    }

    /// Whether the serial fast path's matrix M is J_T itself (all six rows in order, no
    /// weights, no padding): then [`Self::write_serial_matrix_lanes`] is a plain copy of a
    /// structure-of-arrays J_T, and a batch kernel may read J_T in place.
    pub fn serial_matrix_is_jt(&self) -> bool {
        self.unit_serial
            && self.settings.task.rows.iter().copied().eq(0..6)
            && self.serial_matrix_cols() == self.n
    }

    /// Columns of the serial fast path's matrix M = J_T W_v (padded to at least m).
    pub fn serial_matrix_cols(&self) -> usize {
        self.n.max(self.task_dim())
    }

    /// Write the serial fast path's matrix M (m × `serial_matrix_cols`, padding zero) entry by
    /// entry through `put(row, col, value)`.
    pub fn write_serial_matrix(&self, data: &Data, mut put: impl FnMut(usize, usize, f64)) {
        let task = &self.settings.task;
        let cols = self.serial_matrix_cols();
        if self.unit_serial {
            // No weights and all coordinates active: M is J_T's selected rows (w·x/1 = x, so
            // this is the general formula's result, without its 36 divisions).
            let jt = data.jt.as_ref();
            for (i, &r) in task.rows.iter().enumerate() {
                for j in 0..cols {
                    put(i, j, if j < self.n { jt[(r, j)] } else { 0.0 });
                }
            }
            return;
        }
        for (i, (&r, &wt)) in task.rows.iter().zip(&task.weights).enumerate() {
            for j in 0..cols {
                let v = match self.active.get(j) {
                    Some(&a) if j < self.vel_w.len() => wt * data.jt[(r, a)] / self.vel_w[j],
                    _ => 0.0,
                };
                put(i, j, v);
            }
        }
    }

    /// [`Self::write_serial_matrix`] for lockstep batches, in structure-of-arrays form: entry
    /// `(r, c)` of J_T for lane `l` is read at `jt[(r·n + c)·jt_lanes + l]`, and entry `(i, j)`
    /// of M for lane `l − first` is written at `out[(i·cols + j)·out_lanes + l − first]`, for
    /// lanes `first..first + count`. The same arithmetic per entry, so the same bits.
    #[allow(clippy::too_many_arguments)]
    pub fn write_serial_matrix_lanes(
        &self,
        jt: &[f64],
        jt_lanes: usize,
        first: usize,
        count: usize,
        out: &mut [f64],
        out_lanes: usize,
    ) {
        let cols = self.serial_matrix_cols();
        debug_assert!(count <= out_lanes && first + count <= jt_lanes);
        for i in 0..self.task_dim() {
            for j in 0..cols {
                let dst = &mut out[(i * cols + j) * out_lanes..][..count];
                self.write_entry_lane(jt, jt_lanes, first, i, j, dst);
            }
        }
    }

    /// Singular values (descending, `task_dim()` of them) of the serial fast path's matrix M
    /// for lane `lane` of a structure-of-arrays J_T (as [`Self::write_serial_matrix_lanes`]
    /// reads it), computed with `backend` on the same matrix `evaluate` gives it: the σ of
    /// [`Self::evaluate`] for serial arms, from lockstep kinematics.
    pub fn serial_sigma_lane(
        &self,
        jt: &[f64],
        jt_lanes: usize,
        lane: usize,
        ws: &mut Workspace,
        backend: &dyn SvdBackend,
        sigma: &mut [f64],
    ) -> Result<(), AnalysisError> {
        let (m, cols) = (self.task_dim(), self.serial_matrix_cols());
        let mut mm = ws.mm.as_mut().submatrix_mut(0, 0, m, cols);
        let mut one = [0.0];
        for i in 0..m {
            for j in 0..cols {
                // One entry at a time through the batch writer: the same arithmetic.
                self.write_entry_lane(jt, jt_lanes, lane, i, j, &mut one);
                mm[(i, j)] = one[0];
            }
        }
        backend.singular_values(
            ws.mm.as_ref().submatrix(0, 0, m, cols),
            &mut sigma[..m],
            ws.stack.stack(),
        )?;
        Ok(())
    }

    /// Entry `(i, j)` of M for lanes `first..first + out.len()` of a structure-of-arrays J_T.
    #[inline(always)]
    fn write_entry_lane(
        &self,
        jt: &[f64],
        jt_lanes: usize,
        first: usize,
        i: usize,
        j: usize,
        out: &mut [f64],
    ) {
        let task = &self.settings.task;
        let (r, wt) = (task.rows[i], task.weights[i]);
        let count = out.len();
        match self.active.get(j) {
            Some(&a) if j < self.vel_w.len() => {
                let src = &jt[(r * self.n + a) * jt_lanes + first..][..count];
                if self.unit_serial {
                    // Short runtime-length copies become memmove calls; the full batch of 8
                    // is the common case.
                    if count == MEASURE_LANES {
                        out[..MEASURE_LANES].copy_from_slice(&src[..MEASURE_LANES]);
                    } else {
                        for (d, &x) in out.iter_mut().zip(src) {
                            *d = x;
                        }
                    }
                } else {
                    let wj = self.vel_w[j];
                    for (d, &x) in out.iter_mut().zip(src) {
                        *d = wt * x / wj;
                    }
                }
            }
            _ => out.fill(0.0),
        }
    }

    /// Joint-limit penalty for the limited joint positions `positions` (as in
    /// [`Data::joint_positions`]).
    pub fn penalty_at(&self, positions: &[f64]) -> f64 {
        joint_limit_penalty(
            positions,
            &self.limits,
            self.settings.penalty_k,
            self.settings.penalty,
        )
    }

    /// [`Self::penalty_at`] for up to [`MEASURE_LANES`] configurations whose `joints` limited
    /// positions are stored structure-of-arrays (joint `i` of lane `l` at
    /// `positions[i·stride + l]`): lanes `0..out.len()`, the same bits.
    pub fn penalty_lanes(
        &self,
        arch: Arch,
        positions: &[f64],
        stride: usize,
        joints: usize,
        out: &mut [f64],
    ) {
        let limits = &self.limits[..joints.min(self.limits.len())];
        joint_limit_penalty_lanes(
            arch,
            positions,
            stride,
            limits,
            self.settings.penalty_k,
            self.settings.penalty,
            out,
        );
    }

    /// The evaluation of a serial arm from the singular values of its matrix M (descending,
    /// `task_dim()` of them, from a batched kernel) and its joint-limit penalty: what
    /// `evaluate` gives, or `None` where the singular values do not settle it
    /// ([`Self::serial_decided`]: near a singularity, or out of range) and the configuration
    /// must be evaluated on its own.
    pub fn serial_from_sigma(&self, sigma: &[f64], penalty: f64) -> Option<Evaluation> {
        let m = self.task_dim();
        if !self.serial_decided(&sigma[..m]) {
            return None;
        }
        let mut e = Ellipsoid::new(m);
        e.sigma[..m].copy_from_slice(&sigma[..m]);
        e.case = Case::One;
        e.rank = m;
        e.feasible_dim = self.n;
        let mut ev = Evaluation::empty(m);
        self.finish(&e, penalty, &mut ev);
        Some(ev)
    }

    /// [`Self::serial_summary`] for up to [`MEASURE_LANES`] configurations from
    /// structure-of-arrays singular values (`σ_i` of lane `l` at `s[i·stride + l]`): lanes
    /// `0..penalty.len()` of `out`, the same values (measures vectorised across lanes).
    /// Returns the lanes (bit l) that the singular values do not settle: their contents in
    /// `out` are unspecified, and the caller evaluates them one at a time.
    pub fn serial_lanes(
        &self,
        arch: Arch,
        s: &[f64],
        stride: usize,
        penalty: &[f64],
        out: &mut SummaryLanes,
    ) -> u8 {
        let m = self.task_dim();
        let n = penalty.len();
        Measures::from_sigma_lanes(arch, s, stride, m, n, penalty, &mut out.measures);
        let undecided = measures::undecided_lanes(arch, s, stride, m, n, self.serial_band);
        out.rank[..n].fill(m as u8);
        out.manipulable[..n].fill(true);
        undecided
    }

    /// The scalar part of [`Self::serial_from_sigma`] without building the axes: what the map
    /// engine stores per configuration (a few dozen bytes instead of a kilobyte to fill).
    pub fn serial_summary(&self, sigma: &[f64], penalty: f64) -> Option<Summary> {
        let m = self.task_dim();
        self.serial_decided(&sigma[..m])
            .then(|| self.classify(Case::One, m, &sigma[..m], penalty))
    }
}

/// One ellipsoid (velocity-type) as computed by a path.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Ellipsoid {
    pub case: Case,
    pub sigma: [f64; MAX_TASK],
    pub axes: [[f64; MAX_TASK]; MAX_TASK],
    pub unbounded: usize,
    /// Unbounded directions plus nonzero finite semi-axes.
    pub rank: usize,
    pub passive_motions: usize,
    pub feasible_dim: usize,
}

impl Ellipsoid {
    fn new(_m: usize) -> Self {
        Self {
            case: Case::One,
            sigma: [0.0; MAX_TASK],
            axes: [[0.0; MAX_TASK]; MAX_TASK],
            unbounded: 0,
            rank: 0,
            passive_motions: 0,
            feasible_dim: 0,
        }
    }
}

impl Evaluation {
    fn empty(m: usize) -> Self {
        Self {
            m,
            case: Case::One,
            sigma: [0.0; MAX_TASK],
            axes: [[0.0; MAX_TASK]; MAX_TASK],
            force: [0.0; MAX_TASK],
            force_axes: [[0.0; MAX_TASK]; MAX_TASK],
            unbounded: 0,
            passive_motions: 0,
            feasible_dim: 0,
            rank: 0,
            stable: true,
            manipulable: false,
            singular: true,
            singularity: None,
            measures: Measures::default(),
        }
    }
}

fn identity_axes(m: usize, axes: &mut [[f64; MAX_TASK]; MAX_TASK]) {
    for (i, a) in axes.iter_mut().enumerate().take(m) {
        *a = [0.0; MAX_TASK];
        a[i] = 1.0;
    }
}

/// dst = a · b (small dense product; plain loops: the sizes here are tiny and faer's general
/// machinery costs more than the arithmetic).
fn gemm(mut dst: MatMut<'_, f64>, a: MatRef<'_, f64>, b: MatRef<'_, f64>) {
    let (m, k, n) = (dst.nrows(), b.nrows(), dst.ncols());
    for j in 0..n {
        for i in 0..m {
            let mut acc = 0.0;
            for p in 0..k {
                acc += a[(i, p)] * b[(p, j)];
            }
            dst[(i, j)] = acc;
        }
    }
}
