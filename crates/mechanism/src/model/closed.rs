//! Closed chains and grasps: several serial chains (legs, fingers, arms) attached to one task
//! body through attachment models. Coordinates: every chain joint (active or passive, in chain
//! order), then the body twist `[v; ω]` at the task point (6 passive quasi-velocities).
//!
//! Attachment i at world point p_i constrains the relative twist of the chain tip and the body
//! at p_i: `H_i (J_i q̇_i − G_iᵀ V) = 0`, `G_iᵀ V = [v + ω × (p_i − o); ω]`, where H_i selects
//! the rows the attachment transmits.

use faer::MatMut;
use glam::{DAffine3, DVec3};
use serde::Deserialize;

use crate::chain::{Chain, LoweredChain};
use crate::model::serial::{chain_columns, chain_coordinates};
use crate::{
    check_config, ConfigColumn, ConfigError, CoordKind, Coordinate, Data, Mechanism, PositionLimit,
    Structure,
};

/// How a chain's tip is attached to the task body.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Attachment {
    /// Welded: all 6 relative twist components are zero (cooperating arms, rigid grasp).
    Rigid,
    /// Spherical joint: the 3 translational rows.
    Spherical,
    /// Frictionless point contact: the normal translational row.
    FrictionlessPoint,
    /// Point contact with friction: the 3 translational rows.
    FrictionalPoint,
    /// Soft finger: the 3 translational rows and the rotation about the normal.
    SoftFinger,
}

impl Attachment {
    pub fn rows(self) -> usize {
        match self {
            Attachment::Rigid => 6,
            Attachment::Spherical | Attachment::FrictionalPoint => 3,
            Attachment::FrictionlessPoint => 1,
            Attachment::SoftFinger => 4,
        }
    }
    fn needs_normal(self) -> bool {
        matches!(self, Attachment::FrictionlessPoint | Attachment::SoftFinger)
    }
}

#[derive(Clone, Debug)]
struct Attached {
    chain: Chain,
    /// `chain` lowered for `compute`.
    lowered: LoweredChain,
    attachment: Attachment,
    normal: Option<DVec3>,
    /// First coordinate column of this chain and first constraint row.
    col: usize,
    row: usize,
}

/// A closed-chain mechanism or grasp.
#[derive(Clone, Debug)]
pub struct ClosedMechanism {
    name: String,
    chains: Vec<Attached>,
    task_point: Option<DVec3>,
    n_joints: usize,
    rows: usize,
    coords: Vec<Coordinate>,
    columns: Vec<ConfigColumn>,
    limits: Vec<PositionLimit>,
    limited: Vec<usize>,
    max_dof: usize,
}

impl ClosedMechanism {
    /// The mechanism of `chains`, each with its attachment and, for point contacts, its unit
    /// normal if the file gives one (joint names already carry their chain's). The body twist
    /// is taken at `task_point`, `None` meaning the centroid of the chain tips.
    pub(crate) fn new(
        name: &str,
        task_point: Option<DVec3>,
        chains: Vec<(Chain, Attachment, Option<DVec3>)>,
    ) -> Self {
        let mut attached = Vec::new();
        let (mut col, mut row) = (0, 0);
        let mut coords = Vec::new();
        let mut columns = Vec::new();
        for (chain, attachment, normal) in chains {
            coords.extend(chain_coordinates(&chain));
            columns.extend(chain_columns(&chain));
            let dof = chain.dof();
            attached.push(Attached {
                lowered: LoweredChain::new(&chain),
                chain,
                attachment,
                normal,
                col,
                row,
            });
            col += dof;
            row += attachment.rows();
        }
        for name in ["vx", "vy", "vz", "wx", "wy", "wz"] {
            coords.push(Coordinate {
                name: format!("body.{name}"),
                kind: CoordKind::Twist,
                active: false,
                velocity_limit: None,
                effort_limit: None,
            });
        }
        let limited: Vec<usize> = (0..columns.len())
            .filter(|&i| columns[i].lower.is_some())
            .collect();
        let limits = limited
            .iter()
            .map(|&i| PositionLimit {
                lower: columns[i].lower.unwrap(),
                upper: columns[i].upper.unwrap(),
            })
            .collect();
        let max_dof = attached.iter().map(|c| c.chain.dof()).max().unwrap_or(0);
        Self {
            name: name.to_string(),
            chains: attached,
            task_point,
            n_joints: col,
            rows: row,
            coords,
            columns,
            limits,
            limited,
            max_dof,
        }
    }
}

/// Writes constraint row `r`: `linᵀ (v_tip − v − ω × lever) + angᵀ (ω_tip − ω)`, where
/// `[v_tip; ω_tip] = jac · q̇_chain` and `[v; ω]` is the body twist at the task point.
#[allow(clippy::too_many_arguments)]
fn write_row(
    mut jc: MatMut<'_, f64>,
    r: usize,
    col: usize,
    dof: usize,
    body: usize,
    lin: DVec3,
    ang: DVec3,
    jac: &faer::Mat<f64>,
    lever: DVec3,
) {
    for c in 0..dof {
        let v = DVec3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]);
        let w = DVec3::new(jac[(3, c)], jac[(4, c)], jac[(5, c)]);
        jc[(r, col + c)] = lin.dot(v) + ang.dot(w);
    }
    // Body twist part: −(linᵀ v + linᵀ(ω × lever) + angᵀ ω) = −linᵀ v − (lever × lin)ᵀ ω − angᵀ ω.
    let lw = lever.cross(lin);
    let body_coeff = [
        -lin.x,
        -lin.y,
        -lin.z,
        -lw.x - ang.x,
        -lw.y - ang.y,
        -lw.z - ang.z,
    ];
    for (k, x) in body_coeff.into_iter().enumerate() {
        jc[(r, body + k)] = x;
    }
}

/// One chain of a closed mechanism as the model sees it.
#[derive(Clone, Debug)]
pub struct ChainView<'a> {
    pub chain: &'a Chain,
    pub attachment: Attachment,
    /// Its joint columns in `jt`/`jc` (and in a configuration row).
    pub cols: std::ops::Range<usize>,
    /// Its constraint rows in `jc`.
    pub rows: std::ops::Range<usize>,
}

impl ClosedMechanism {
    /// A bound on the task point's distance from the origin ([`crate::Model::position_bound`]):
    /// the fixed point, or the farthest chain tip (the centroid lies within that).
    pub(crate) fn position_bound(&self, ranges: &[(f64, f64)]) -> f64 {
        match self.task_point {
            Some(p) => p.length(),
            None => self
                .chains
                .iter()
                .map(|a| {
                    a.chain
                        .reach(ranges.get(a.col..a.col + a.chain.dof()).unwrap_or(&[]))
                })
                .fold(0.0, f64::max),
        }
    }

    pub fn chains(&self) -> impl Iterator<Item = ChainView<'_>> + '_ {
        self.chains.iter().map(|a| ChainView {
            chain: &a.chain,
            attachment: a.attachment,
            cols: a.col..a.col + a.chain.dof(),
            rows: a.row..a.row + a.attachment.rows(),
        })
    }
}

impl Mechanism for ClosedMechanism {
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
        self.rows
    }
    fn structure(&self) -> Structure {
        Structure::Constrained
    }
    fn position_limits(&self) -> &[PositionLimit] {
        &self.limits
    }
    fn new_data(&self) -> Data {
        // frames: every chain's joint frames (by coordinate column), then one tip pose per chain.
        let mut d = Data::new(
            self.n_joints + 6,
            self.rows,
            0,
            0,
            self.limited.len(),
            self.n_joints + self.chains.len(),
        );
        d.scratch = faer::Mat::zeros(6, self.max_dof);
        d
    }
    fn compute(&self, q: &[f64], data: &mut Data) -> Result<(), ConfigError> {
        check_config(q, &self.columns)?;
        let nc = self.chains.len();
        let (frames, tips) = data.frames.split_at_mut(self.n_joints);
        // Tip poses first: the task point may be their centroid.
        for (a, tip) in self.chains.iter().zip(tips.iter_mut()) {
            let cols = a.col..a.col + a.chain.dof();
            *tip = a.lowered.forward(&q[cols.clone()], &mut frames[cols]);
        }
        let o = self
            .task_point
            .unwrap_or_else(|| tips[..nc].iter().map(|t| t.translation).sum::<DVec3>() / nc as f64);
        data.task_pose = DAffine3::from_translation(o);

        let body = self.n_joints;
        data.jt.fill(0.0);
        for k in 0..6 {
            data.jt[(k, body + k)] = 1.0;
        }
        data.jc.fill(0.0);
        for (a, tip) in self.chains.iter().zip(tips.iter()) {
            let dof = a.chain.dof();
            let p = tip.translation;
            a.lowered.jacobian(
                &frames[a.col..a.col + dof],
                p,
                data.scratch.as_mut().subcols_mut(0, dof),
            );
            let lever = p - o;
            let normal = match a.normal {
                Some(n) => n,
                None if a.attachment.needs_normal() => {
                    let d = o - p;
                    if d.length() < 1e-12 {
                        return Err(ConfigError::ContactAtTaskPoint {
                            point: p.to_array(),
                        });
                    }
                    d.normalize()
                }
                None => DVec3::Z,
            };
            let z = DVec3::ZERO;
            let rows: &[(DVec3, DVec3)] = match a.attachment {
                Attachment::Rigid => &[
                    (DVec3::X, z),
                    (DVec3::Y, z),
                    (DVec3::Z, z),
                    (z, DVec3::X),
                    (z, DVec3::Y),
                    (z, DVec3::Z),
                ],
                Attachment::Spherical | Attachment::FrictionalPoint => {
                    &[(DVec3::X, z), (DVec3::Y, z), (DVec3::Z, z)]
                }
                Attachment::FrictionlessPoint => &[(normal, z)],
                Attachment::SoftFinger => {
                    &[(DVec3::X, z), (DVec3::Y, z), (DVec3::Z, z), (z, normal)]
                }
            };
            for (k, &(lin, ang)) in rows.iter().enumerate() {
                write_row(
                    data.jc.as_mut(),
                    a.row + k,
                    a.col,
                    dof,
                    body,
                    lin,
                    ang,
                    &data.scratch,
                    lever,
                );
            }
        }
        for (dst, &i) in data.joint_positions.iter_mut().zip(&self.limited) {
            *dst = q[i];
        }
        Ok(())
    }
}
