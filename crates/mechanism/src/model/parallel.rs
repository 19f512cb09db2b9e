//! Pose-configured parallel mechanisms with extensible legs (Gough–Stewart hexapods, planar
//! 3-RPR and any other "L legs between two rigid bodies" design).
//!
//! # Geometry and configuration
//!
//! Leg `i` (1-based in names, 0-based in code) joins the base point `b_i` (base frame) to the
//! platform point `p_i` (platform frame). For the platform pose `(t, R)` the leg vector is
//!
//! ```text
//! d_i e_i = t + R p_i − b_i,        d_i = |t + R p_i − b_i| > 0,   |e_i| = 1.
//! ```
//!
//! A configuration row is the platform pose: `x, y, z, roll, pitch, yaw` (m, rad;
//! `R = Rz(yaw) Ry(pitch) Rx(roll)`, see [`crate::spatial`]) for spatial mechanisms, and
//! `x, y, yaw` for planar ones (the platform moves in the base x-y plane; all points have
//! z = 0). The task frame is the platform frame; the task twist is `V_T = [v; ω]`, the
//! velocity of the platform frame origin and the platform angular velocity, both in the base
//! frame (planar: `[vx, vy, ωz]`, rows 0, 1, 5 of the six-row twist).
//!
//! [`Data::joint_positions`] receives the `L` leg lengths `d_i`; [`Mechanism::position_limits`]
//! returns `[leg_min, leg_max]` per leg when the file gives them. Legs outside their limits still
//! evaluate (the analysis penalises them); a zero-length leg is [`ConfigError::LegZeroLength`].
//!
//! # Form `inverse` (the classic inverse Jacobian)
//!
//! Differentiating `d_i² = |t + R p_i − b_i|²` with `ṫ = v`, `Ṙ p_i = ω × R p_i`:
//!
//! ```text
//! ḋ_i = e_iᵀ (v + ω × R p_i) = e_iᵀ v + ((R p_i) × e_i)ᵀ ω
//! ```
//!
//! so `ḋ = J_inv V_T` with rows `[e_iᵀ, ((R p_i) × e_i)ᵀ]` (planar: `[e_x, e_y, (R p_i × e_i)_z]`).
//! [`Structure::Inverse`] hands `J_inv` (L × t, t = 6 or 3) to the analysis' fast path. For the
//! general path the coordinates are the `L` leg rates (active, prismatic) followed by the `t`
//! platform twist components (passive, quasi-velocities), with
//!
//! ```text
//! J_T = [0 | E]            (6 × (L+t); E puts twist component k into row twist_rows[k])
//! J_c = [I_L | −J_inv]     (L × (L+t): the leg rates are those the platform twist demands)
//! ```
//!
//! # Form `legs` (the seed chapter's 42-coordinate form)
//!
//! Per leg the coordinates are the leg rate `ḋ_i` (active), the leg angular velocity `w_i`
//! (3, passive) and the platform-relative angular velocity `W_i` at the top joint (3, passive),
//! ordered as all `ḋ_i`, then `w_1..w_L`, then `W_1..W_L` (n = 7L = 42 for six legs). The top
//! node of leg `i` moves with the platform and with the leg:
//!
//! ```text
//! ω = w_i + W_i,      v + ω × (R p_i) = ḋ_i e_i + w_i × (d_i e_i)
//! ```
//!
//! i.e. `J_i q̇ = A_i V_T` with `A_i = [[I, −[R p_i]×], [0, I]]`, invertible with
//! `A_i⁻¹ = [[I, [R p_i]×], [0, I]]`. Stacking the legs gives `J q̇ = A V_T` (6L rows, rank 6).
//! Each `G_i = A_i⁻¹ J_i` is "the platform twist leg i implies"; on its leg's columns
//!
//! ```text
//! G_i = [ e_i   [R p_i − d_i e_i]×   [R p_i]× ]     (ḋ_i | w_i | W_i)
//!       [ 0     I                    I        ]
//! ```
//!
//! (note `R p_i − d_i e_i = b_i − t`: the leg turns about its base joint).
//!
//! * **Task Jacobian.** Any left inverse `A^L` of `A` gives `V_T = A^L J q̇` on the feasible set
//!   (where `J q̇ ∈ R(A)`). We use the symmetric one `A^L = (1/L) [A_1⁻¹ … A_L⁻¹]`, so
//!   `J_T = (1/L) Σ_i G_i` (the average of the legs' opinions); `A^L A = I` holds exactly.
//! * **Constraints.** `J q̇ ∈ R(A)` ⇔ all legs imply the same twist ⇔ `G_i q̇ = G_1 q̇` for
//!   i = 2..L: the 6(L−1) rows `G_i − G_1` (an annihilator of `A` applied to `J`). They are
//!   independent (each block has the identity in its own `W_i` columns), so rank J_c = 6(L−1)
//!   (30 for a hexapod) and `N(J_c)` = platform twists (6) ⊕ leg spins (L), the spin of leg i
//!   being `w_i = e_i`, `W_i = −e_i`: passive motion without task motion (case 2).
//! * **No spin** (`no_spin = true`, the default): the legs cannot turn about their own axes,
//!   `e_iᵀ w_i = 0`, L more rows (rank 36 for a hexapod); the spins are gone (case 1).
//!
//! Planar `legs`: per leg `ḋ_i`, `w_i`, `W_i` (scalar rates about z), n = 3L, the same
//! construction in `(vx, vy, ωz)`: `G_i` columns `[e_x, e_y, 0]`, `[(b_i − t)_y, −(b_i − t)_x, 1]`,
//! `[(R p_i)_y, −(R p_i)_x, 1]`, constraints `G_i − G_1` (3(L−1) rows); `no_spin` does not
//! apply (a planar leg has no spin freedom).
//!
//! The `[parallel]` table that builds these models, and its semi-regular hexapod generator,
//! are [`crate::spec::ParallelSpec`].

use glam::{DAffine3, DMat3, DVec3};

use crate::spatial::{rpy, skew};
use crate::{
    check_config, ConfigColumn, ConfigError, CoordKind, Coordinate, Data, Mechanism, PositionLimit,
    Structure, Unit,
};

/// Task-twist rows of a spatial mechanism: `[vx, vy, vz, wx, wy, wz]`.
const SPATIAL_ROWS: [usize; 6] = [0, 1, 2, 3, 4, 5];
/// Task-twist rows of a planar mechanism: `[vx, vy, wz]`.
const PLANAR_ROWS: [usize; 3] = [0, 1, 5];

/// Relative tolerance (times the geometry's size) for degenerate geometry and zero-length legs.
pub(crate) const GEOMETRY_RTOL: f64 = 1e-9;

/// How a [`ParallelMechanism`] lays out its generalized velocity coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// `L` leg rates then the platform twist components; `J_c = [I | −J_inv]`.
    Inverse,
    /// Per leg `ḋ_i`, `w_i`, `W_i` (7 coordinates spatial, 3 planar). `no_spin` adds the
    /// `e_iᵀ w_i = 0` rows (spatial only; ignored for planar mechanisms).
    Legs { no_spin: bool },
}

/// A pose-configured parallel mechanism with `L` extensible legs.
#[derive(Clone, Debug)]
pub struct ParallelMechanism {
    name: String,
    planar: bool,
    form: Form,
    base: Vec<DVec3>,
    platform: Vec<DVec3>,
    home: Option<Vec<f64>>,
    leg_range: Option<(f64, f64)>,
    leg_velocity: Option<f64>,
    leg_force: Option<f64>,
    coords: Vec<Coordinate>,
    columns: Vec<ConfigColumn>,
    limits: Vec<PositionLimit>,
    /// Legs shorter than this are treated as zero-length.
    length_tol: f64,
}

impl ParallelMechanism {
    /// The mechanism with leg i from `base[i]` (base frame) to `platform[i]` (platform frame),
    /// as the `[parallel]` table validated them; no home pose yet.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        name: &str,
        planar: bool,
        form: Form,
        base: Vec<DVec3>,
        platform: Vec<DVec3>,
        leg_range: Option<(f64, f64)>,
        leg_velocity: Option<f64>,
        leg_force: Option<f64>,
    ) -> Self {
        let scale = base
            .iter()
            .chain(&platform)
            .map(|p| p.length())
            .fold(0.0, f64::max);
        let mut mech = ParallelMechanism {
            name: name.to_string(),
            planar,
            form,
            base,
            platform,
            home: None,
            leg_range,
            leg_velocity,
            leg_force,
            coords: Vec::new(),
            columns: Vec::new(),
            limits: Vec::new(),
            length_tol: GEOMETRY_RTOL * scale.max(f64::MIN_POSITIVE),
        };
        mech.layout();
        mech
    }

    /// Sets the home pose, a configuration row that [`Self::check_legs`] accepted.
    pub(crate) fn set_home(&mut self, home: Vec<f64>) {
        self.home = Some(home);
    }

    /// The first leg that cannot be evaluated at the pose `q` (a configuration row, not
    /// checked), if any.
    pub(crate) fn check_legs(&self, q: &[f64]) -> Result<(), ConfigError> {
        let (rot, t) = self.pose_of(q);
        for i in 0..self.leg_count() {
            self.leg(i, rot, t)?;
        }
        Ok(())
    }

    /// The same geometry and limits with another coordinate layout.
    pub fn with_form(&self, form: Form) -> ParallelMechanism {
        let mut m = self.clone();
        m.form = form;
        m.layout();
        m
    }

    /// The coordinate layout in use.
    pub fn form(&self) -> Form {
        self.form
    }

    /// Whether the platform moves in the base x-y plane.
    pub fn is_planar(&self) -> bool {
        self.planar
    }

    /// Number of legs L.
    pub fn leg_count(&self) -> usize {
        self.base.len()
    }

    /// Base points b_i (base frame), in leg order.
    pub fn base_points(&self) -> &[DVec3] {
        &self.base
    }

    /// Platform points p_i (platform frame), in leg order.
    pub fn platform_points(&self) -> &[DVec3] {
        &self.platform
    }

    /// The home pose from the file (configuration-column order), if given.
    pub fn home(&self) -> Option<&[f64]> {
        self.home.as_deref()
    }

    /// `(leg_min, leg_max)`, if given.
    pub fn leg_limits(&self) -> Option<(f64, f64)> {
        self.leg_range
    }

    /// Task-twist rows (indices into `[vx, vy, vz, wx, wy, wz]`) the mechanism controls.
    pub fn twist_rows(&self) -> &'static [usize] {
        if self.planar {
            &PLANAR_ROWS
        } else {
            &SPATIAL_ROWS
        }
    }

    /// Platform rotation and translation for a configuration row (not checked).
    fn pose_of(&self, q: &[f64]) -> (DMat3, DVec3) {
        if self.planar {
            (DMat3::from_rotation_z(q[2]), DVec3::new(q[0], q[1], 0.0))
        } else {
            (rpy(q[3], q[4], q[5]), DVec3::new(q[0], q[1], q[2]))
        }
    }

    /// `(R p_i, d_i, e_i)` for leg `i`, or why the leg cannot be evaluated.
    fn leg(&self, i: usize, rot: DMat3, t: DVec3) -> Result<(DVec3, f64, DVec3), ConfigError> {
        let r = rot * self.platform[i];
        let v = t + r - self.base[i];
        let d = v.length();
        if !d.is_finite() {
            return Err(ConfigError::LegNotFinite {
                leg: i + 1,
                length: d,
            });
        }
        if d <= self.length_tol {
            return Err(ConfigError::LegZeroLength { leg: i + 1 });
        }
        Ok((r, d, v / d))
    }

    /// Coordinates, configuration columns and position limits for the current form.
    fn layout(&mut self) {
        let l = self.leg_count();
        let mut coords: Vec<Coordinate> = (1..=l)
            .map(|i| Coordinate {
                name: format!("leg{i}"),
                kind: CoordKind::Prismatic,
                active: true,
                velocity_limit: self.leg_velocity,
                effort_limit: self.leg_force,
            })
            .collect();
        let passive = |name: String| Coordinate {
            name,
            kind: CoordKind::Twist,
            active: false,
            velocity_limit: None,
            effort_limit: None,
        };
        let axes: &[&str] = if self.planar {
            &["z"]
        } else {
            &["x", "y", "z"]
        };
        match self.form {
            Form::Inverse => {
                let names: &[&str] = if self.planar {
                    &["vx", "vy", "wz"]
                } else {
                    &["vx", "vy", "vz", "wx", "wy", "wz"]
                };
                coords.extend(names.iter().map(|n| passive(n.to_string())));
            }
            Form::Legs { .. } => {
                for i in 1..=l {
                    coords.extend(axes.iter().map(|a| passive(format!("leg{i}.w{a}"))));
                }
                for i in 1..=l {
                    coords.extend(axes.iter().map(|a| passive(format!("leg{i}.rel_w{a}"))));
                }
            }
        }
        let col = |name: &str, unit| ConfigColumn {
            name: name.to_string(),
            unit,
            lower: None,
            upper: None,
        };
        self.columns = if self.planar {
            vec![
                col("x", Unit::Metre),
                col("y", Unit::Metre),
                col("yaw", Unit::Radian),
            ]
        } else {
            vec![
                col("x", Unit::Metre),
                col("y", Unit::Metre),
                col("z", Unit::Metre),
                col("roll", Unit::Radian),
                col("pitch", Unit::Radian),
                col("yaw", Unit::Radian),
            ]
        };
        self.limits = match self.leg_range {
            Some((lower, upper)) => vec![PositionLimit { lower, upper }; l],
            None => Vec::new(),
        };
        self.coords = coords;
    }

    /// Whether the `e_iᵀ w_i = 0` rows are present.
    fn has_no_spin_rows(&self) -> bool {
        matches!(self.form, Form::Legs { no_spin: true }) && !self.planar
    }
}

/// Local elimination of leg `i`'s passive coordinates. Its six equations
/// `ḋ_i e_i + w_i × d_i e_i = v + ω × R p_i`, `w_i + W_i = ω` give, for a platform twist V:
/// `W_i = ω − w_i`; the component of the node velocity along e_i is `ḋ_i` (w_i × e_i ⟂ e_i), so
/// `ḋ_i = e_iᵀ v + (R p_i × e_i)ᵀ ω`; the perpendicular part fixes `w_i⊥ = e_i × v_node / d_i`;
/// and `e_iᵀ w_i` (the spin) is free unless `no_spin`. So the feasible motions are
/// `(J_inv V, spins)` and the active rates depend on V through row i of J_inv only: the
/// analysis' reduced map, exactly what the dense null space of J_c gives (tests check it).
fn fill_eliminated(data: &mut Data, i: usize, r: DVec3, e: DVec3, planar: bool) {
    let m = r.cross(e);
    if planar {
        data.jinv[(i, 0)] = e.x;
        data.jinv[(i, 1)] = e.y;
        data.jinv[(i, 2)] = m.z;
    } else {
        for k in 0..3 {
            data.jinv[(i, k)] = e[k];
            data.jinv[(i, 3 + k)] = m[k];
        }
    }
}

impl Mechanism for ParallelMechanism {
    fn name(&self) -> &str {
        &self.name
    }

    fn coordinates(&self) -> &[Coordinate] {
        &self.coords
    }

    fn config_columns(&self) -> &[ConfigColumn] {
        &self.columns
    }

    fn constraint_rows(&self) -> usize {
        let l = self.leg_count();
        match self.form {
            Form::Inverse => l,
            Form::Legs { .. } => {
                let t = self.twist_rows().len();
                t * (l - 1) + if self.has_no_spin_rows() { l } else { 0 }
            }
        }
    }

    fn structure(&self) -> Structure {
        match self.form {
            Form::Inverse => Structure::Inverse {
                twist_rows: self.twist_rows().to_vec(),
            },
            // Each leg's passive coordinates eliminate locally (see `fill_eliminated`): the
            // analysis may use the reduced L × t active map plus the leg spins.
            Form::Legs { .. } => Structure::Eliminated {
                twist_rows: self.twist_rows().to_vec(),
                passive_motions: if self.has_no_spin_rows() || self.planar {
                    0
                } else {
                    self.leg_count()
                },
            },
        }
    }

    fn position_limits(&self) -> &[PositionLimit] {
        &self.limits
    }

    fn default_task(&self) -> Option<&str> {
        self.planar.then_some("planar")
    }

    fn home(&self) -> Option<&[f64]> {
        ParallelMechanism::home(self)
    }

    fn new_data(&self) -> Data {
        let l = self.leg_count();
        let t = self.twist_rows().len();
        Data::new(self.coords.len(), self.constraint_rows(), l, t, l, 0)
    }

    fn compute(&self, q: &[f64], data: &mut Data) -> Result<(), ConfigError> {
        check_config(q, &self.columns)?;
        let (rot, t) = self.pose_of(q);
        data.task_pose = DAffine3::from_mat3_translation(rot, t);
        let l = self.leg_count();
        let rows = self.twist_rows();
        let tw = rows.len();
        data.jt.as_mut().fill(0.0);
        data.jc.as_mut().fill(0.0);
        match self.form {
            Form::Inverse => {
                for i in 0..l {
                    let (r, d, e) = self.leg(i, rot, t)?;
                    data.joint_positions[i] = d;
                    fill_eliminated(data, i, r, e, self.planar);
                    data.jc[(i, i)] = 1.0;
                    for k in 0..tw {
                        data.jc[(i, l + k)] = -data.jinv[(i, k)];
                    }
                }
                for (k, &row) in rows.iter().enumerate() {
                    data.jt[(row, l + k)] = 1.0;
                }
            }
            Form::Legs { .. } => {
                let inv_l = 1.0 / l as f64;
                // g[row][col]: G_i = A_i⁻¹ J_i on leg i's columns, rows in twist order.
                let mut g = [[0.0f64; 7]; 6];
                let mut cols = [0usize; 7];
                for i in 0..l {
                    let (r, d, e) = self.leg(i, rot, t)?;
                    data.joint_positions[i] = d;
                    let s = r - d * e; // = b_i − t
                    let kc = if self.planar {
                        cols[..3].copy_from_slice(&[i, l + i, 2 * l + i]);
                        g[0][..3].copy_from_slice(&[e.x, s.y, r.y]);
                        g[1][..3].copy_from_slice(&[e.y, -s.x, -r.x]);
                        g[2][..3].copy_from_slice(&[0.0, 1.0, 1.0]);
                        3
                    } else {
                        cols[0] = i;
                        for k in 0..3 {
                            cols[1 + k] = l + 3 * i + k;
                            cols[4 + k] = 4 * l + 3 * i + k;
                        }
                        let (ks, kr) = (skew(s), skew(r));
                        for a in 0..3 {
                            g[a][0] = e[a];
                            g[3 + a][0] = 0.0;
                            for b in 0..3 {
                                // glam matrices are column-major: col(b)[a] is entry (a, b).
                                g[a][1 + b] = ks.col(b)[a];
                                g[a][4 + b] = kr.col(b)[a];
                                let id = if a == b { 1.0 } else { 0.0 };
                                g[3 + a][1 + b] = id;
                                g[3 + a][4 + b] = id;
                            }
                        }
                        7
                    };
                    // J_T = (1/L) Σ G_i; constraint blocks G_k − G_1, k = 2..L (0-based
                    // block k − 1): leg 1 writes −G_1 into every block.
                    for (a, (&row, ga)) in rows.iter().zip(&g).enumerate() {
                        for (&c, &v) in cols[..kc].iter().zip(&ga[..kc]) {
                            data.jt[(row, c)] = v * inv_l;
                            if i == 0 {
                                for blk in 0..l - 1 {
                                    data.jc[(blk * tw + a, c)] = -v;
                                }
                            } else {
                                data.jc[((i - 1) * tw + a, c)] = v;
                            }
                        }
                    }
                    fill_eliminated(data, i, r, e, self.planar);
                    if self.has_no_spin_rows() {
                        let row = tw * (l - 1) + i;
                        for k in 0..3 {
                            data.jc[(row, cols[1 + k])] = e[k];
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
