//! Serial kinematic chains: standard DH, modified DH and URDF, all lowered to one joint model
//! `T_i(q) = pre_i · motion(axis_i, q_i + offset_i) · post_i`.

use faer::MatMut;
use glam::{DAffine3, DMat3, DVec3};
use serde::Deserialize;

use crate::error::{Ctx, MechanismError};
use crate::spatial::pose;
use crate::{
    check_config, ConfigColumn, ConfigError, CoordKind, Coordinate, Data, Mechanism, PositionLimit,
    Structure, Unit,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// One joint of a chain, in the unified form.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainJoint {
    pub name: String,
    pub kind: JointKind,
    /// Fixed transform from the previous joint's output frame to this joint's frame.
    pub pre: DAffine3,
    /// Unit motion axis in this joint's frame.
    pub axis: DVec3,
    /// Fixed transform after the motion.
    pub post: DAffine3,
    /// Added to the configuration value (θ = q + offset, or d = q + offset).
    pub offset: f64,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub velocity: Option<f64>,
    pub effort: Option<f64>,
    pub active: bool,
}

/// A serial chain from its base frame to its tool frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    pub base: DAffine3,
    pub joints: Vec<ChainJoint>,
    pub tool: DAffine3,
}

impl Chain {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Forward kinematics: writes each joint's frame (after `pre`, in the world frame) into
    /// `frames[..dof]` and returns the tool pose.
    pub fn forward(&self, q: &[f64], frames: &mut [DAffine3]) -> DAffine3 {
        let mut t = self.base;
        for ((j, &qi), frame) in self.joints.iter().zip(q).zip(frames.iter_mut()) {
            let f = t * j.pre;
            *frame = f;
            let x = qi + j.offset;
            let motion = match j.kind {
                JointKind::Revolute => DAffine3::from_mat3(DMat3::from_axis_angle(j.axis, x)),
                JointKind::Prismatic => DAffine3::from_translation(j.axis * x),
            };
            t = f * motion * j.post;
        }
        t * self.tool
    }

    /// Tool pose only (allocation-free for chains up to 16 joints; longer chains allocate).
    pub fn tool_pose(&self, q: &[f64]) -> DAffine3 {
        let mut buf = [DAffine3::IDENTITY; 16];
        if self.dof() <= buf.len() {
            self.forward(q, &mut buf)
        } else {
            self.forward(q, &mut vec![DAffine3::IDENTITY; self.dof()])
        }
    }

    /// Geometric Jacobian of the point `point` (world frame) rigidly attached to the last link:
    /// rows `[v; ω]` in the world frame, written into `out` (6 × dof). `frames` from `forward`.
    pub fn jacobian(&self, frames: &[DAffine3], point: DVec3, mut out: MatMut<'_, f64>) {
        for (c, (j, f)) in self.joints.iter().zip(frames).enumerate() {
            let z = f.matrix3 * j.axis;
            let (v, w) = match j.kind {
                JointKind::Revolute => (z.cross(point - f.translation), z),
                JointKind::Prismatic => (z, DVec3::ZERO),
            };
            for (r, x) in [v.x, v.y, v.z, w.x, w.y, w.z].into_iter().enumerate() {
                out[(r, c)] = x;
            }
        }
    }
}

/// Placement `{ xyz = [..], rpy = [..] }` (metres, radians; R = Rz(yaw)Ry(pitch)Rx(roll)).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    #[serde(default)]
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl PoseSpec {
    pub fn build(&self, field: &str, ctx: &Ctx) -> Result<DAffine3, MechanismError> {
        for (k, v) in self.xyz.iter().chain(&self.rpy).enumerate() {
            let name = if k < 3 { "xyz" } else { "rpy" };
            ctx.finite(format!("{field}.{name}"), *v)?;
        }
        Ok(pose(self.xyz, self.rpy))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Convention {
    /// Standard (distal) DH: `Rz(θ) Tz(d) Tx(a) Rx(α)`.
    #[default]
    Dh,
    /// Modified (proximal, Craig) DH: `Rx(α) Tx(a) Rz(θ) Tz(d)` with α, a of the previous link.
    Mdh,
}

/// One DH joint row in a mechanism file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhJointSpec {
    pub name: Option<String>,
    #[serde(rename = "type", default = "revolute")]
    pub kind: JointKind,
    #[serde(default)]
    pub a: f64,
    #[serde(default)]
    pub d: f64,
    #[serde(default)]
    pub alpha: f64,
    /// Fixed joint angle of a prismatic joint (ignored for revolute: use `offset`).
    #[serde(default)]
    pub theta: f64,
    /// Added to the configuration value: θ = q + offset (revolute), d = d + q + offset (prismatic).
    #[serde(default)]
    pub offset: f64,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub velocity: Option<f64>,
    pub effort: Option<f64>,
    /// Actuated? Serial arms: must be true. Closed chains: passive joints set false.
    #[serde(default = "yes")]
    pub active: bool,
}

fn revolute() -> JointKind {
    JointKind::Revolute
}
fn yes() -> bool {
    true
}

/// Limits checked and shared by DH and URDF joints.
pub(crate) struct Limits {
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub velocity: Option<f64>,
    pub effort: Option<f64>,
}

impl Limits {
    pub(crate) fn check(self, field: &str, ctx: &Ctx) -> Result<Self, MechanismError> {
        match (self.lower, self.upper) {
            (Some(l), Some(u)) => {
                ctx.interval(format!("{field}.lower/upper"), l, u)?;
            }
            (Some(v), None) => {
                return Err(ctx.field(format!("{field}.upper"), v, "`lower` given without `upper`"))
            }
            (None, Some(v)) => {
                return Err(ctx.field(format!("{field}.lower"), v, "`upper` given without `lower`"))
            }
            (None, None) => {}
        }
        if let Some(v) = self.velocity {
            ctx.positive(format!("{field}.velocity"), v)?;
        }
        if let Some(v) = self.effort {
            ctx.positive(format!("{field}.effort"), v)?;
        }
        Ok(self)
    }
}

impl DhJointSpec {
    pub fn build(
        &self,
        convention: Convention,
        index: usize,
        field: &str,
        ctx: &Ctx,
    ) -> Result<ChainJoint, MechanismError> {
        for (k, v) in [
            ("a", self.a),
            ("d", self.d),
            ("alpha", self.alpha),
            ("theta", self.theta),
            ("offset", self.offset),
        ] {
            ctx.finite(format!("{field}.{k}"), v)?;
        }
        let lim = Limits {
            lower: self.lower,
            upper: self.upper,
            velocity: self.velocity,
            effort: self.effort,
        }
        .check(field, ctx)?;
        let tz = |d: f64| DAffine3::from_translation(DVec3::new(0.0, 0.0, d));
        let tx = DAffine3::from_translation(DVec3::new(self.a, 0.0, 0.0));
        let rx = DAffine3::from_rotation_x(self.alpha);
        let rz = DAffine3::from_rotation_z(self.theta);
        let (pre, post, offset) = match (convention, self.kind) {
            (Convention::Dh, JointKind::Revolute) => {
                (DAffine3::IDENTITY, tz(self.d) * tx * rx, self.offset)
            }
            (Convention::Dh, JointKind::Prismatic) => (rz, tx * rx, self.d + self.offset),
            (Convention::Mdh, JointKind::Revolute) => (rx * tx, tz(self.d), self.offset),
            (Convention::Mdh, JointKind::Prismatic) => {
                (rx * tx * rz, DAffine3::IDENTITY, self.d + self.offset)
            }
        };
        Ok(ChainJoint {
            name: self
                .name
                .clone()
                .unwrap_or_else(|| format!("q{}", index + 1)),
            kind: self.kind,
            pre,
            axis: DVec3::Z,
            post,
            offset,
            lower: lim.lower,
            upper: lim.upper,
            velocity: lim.velocity,
            effort: lim.effort,
            active: self.active,
        })
    }
}

/// `[serial]` table: a DH / modified-DH arm.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialSpec {
    #[serde(default)]
    pub convention: Convention,
    pub base: Option<PoseSpec>,
    pub tool: Option<PoseSpec>,
    /// Frame of the Jacobian rows: "base" (default) or "tool".
    #[serde(default)]
    pub jacobian_frame: JacobianFrame,
    pub joints: Vec<DhJointSpec>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JacobianFrame {
    #[default]
    Base,
    Tool,
}

/// Build a chain from DH rows (shared with closed chains).
pub(crate) fn dh_chain(
    convention: Convention,
    base: Option<&PoseSpec>,
    tool: Option<&PoseSpec>,
    joints: &[DhJointSpec],
    field: &str,
    ctx: &Ctx,
) -> Result<Chain, MechanismError> {
    if joints.is_empty() {
        return Err(ctx.field(
            format!("{field}.joints"),
            "[]",
            "a chain needs at least one joint",
        ));
    }
    let joints = joints
        .iter()
        .enumerate()
        .map(|(i, j)| j.build(convention, i, &format!("{field}.joints[{i}]"), ctx))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Chain {
        base: base
            .map(|b| b.build(&format!("{field}.base"), ctx))
            .transpose()?
            .unwrap_or(DAffine3::IDENTITY),
        joints,
        tool: tool
            .map(|t| t.build(&format!("{field}.tool"), ctx))
            .transpose()?
            .unwrap_or(DAffine3::IDENTITY),
    })
}

impl SerialSpec {
    pub fn build(&self, name: &str, ctx: &Ctx) -> Result<SerialMechanism, MechanismError> {
        let chain = dh_chain(
            self.convention,
            self.base.as_ref(),
            self.tool.as_ref(),
            &self.joints,
            "serial",
            ctx,
        )?;
        SerialMechanism::new(name, chain, self.jacobian_frame, "serial", ctx)
    }
}

/// A serial arm: every joint active, no constraints.
#[derive(Clone, Debug)]
pub struct SerialMechanism {
    name: String,
    chain: Chain,
    frame: JacobianFrame,
    coords: Vec<Coordinate>,
    columns: Vec<ConfigColumn>,
    limits: Vec<PositionLimit>,
    /// Joint indices with position limits (the penalty's inputs).
    limited: Vec<usize>,
}

impl SerialMechanism {
    pub fn new(
        name: &str,
        chain: Chain,
        frame: JacobianFrame,
        field: &str,
        ctx: &Ctx,
    ) -> Result<Self, MechanismError> {
        if let Some((i, j)) = chain.joints.iter().enumerate().find(|(_, j)| !j.active) {
            return Err(ctx.field(
                format!("{field}.joints[{i}].active"),
                j.active,
                "every joint of a serial arm is active; model passive joints as a closed chain",
            ));
        }
        let coords = chain_coordinates(&chain);
        let columns = chain_columns(&chain);
        let limited: Vec<usize> = (0..chain.dof())
            .filter(|&i| chain.joints[i].lower.is_some())
            .collect();
        let limits = limited
            .iter()
            .map(|&i| PositionLimit {
                lower: chain.joints[i].lower.unwrap(),
                upper: chain.joints[i].upper.unwrap(),
            })
            .collect();
        Ok(Self {
            name: name.to_string(),
            chain,
            frame,
            coords,
            columns,
            limits,
            limited,
        })
    }

    pub fn chain(&self) -> &Chain {
        &self.chain
    }
}

pub(crate) fn chain_coordinates(chain: &Chain) -> Vec<Coordinate> {
    chain
        .joints
        .iter()
        .map(|j| Coordinate {
            name: j.name.clone(),
            kind: match j.kind {
                JointKind::Revolute => CoordKind::Revolute,
                JointKind::Prismatic => CoordKind::Prismatic,
            },
            active: j.active,
            velocity_limit: j.velocity,
            effort_limit: j.effort,
        })
        .collect()
}

pub(crate) fn chain_columns(chain: &Chain) -> Vec<ConfigColumn> {
    chain
        .joints
        .iter()
        .map(|j| ConfigColumn {
            name: j.name.clone(),
            unit: match j.kind {
                JointKind::Revolute => Unit::Radian,
                JointKind::Prismatic => Unit::Metre,
            },
            lower: j.lower,
            upper: j.upper,
        })
        .collect()
}

/// Rotate the rows of a 6 × n Jacobian `[v; ω]` into a frame with rotation `r` (world ← frame).
pub(crate) fn rotate_rows(r: DMat3, mut jt: MatMut<'_, f64>) {
    let rt = r.transpose();
    for c in 0..jt.ncols() {
        let v = rt * DVec3::new(jt[(0, c)], jt[(1, c)], jt[(2, c)]);
        let w = rt * DVec3::new(jt[(3, c)], jt[(4, c)], jt[(5, c)]);
        for (k, x) in [v.x, v.y, v.z, w.x, w.y, w.z].into_iter().enumerate() {
            jt[(k, c)] = x;
        }
    }
}

impl Mechanism for SerialMechanism {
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
        0
    }
    fn structure(&self) -> Structure {
        Structure::Serial
    }
    fn position_limits(&self) -> &[PositionLimit] {
        &self.limits
    }
    fn new_data(&self) -> Data {
        Data::new(
            self.chain.dof(),
            0,
            0,
            0,
            self.limited.len(),
            self.chain.dof(),
        )
    }
    fn compute(&self, q: &[f64], data: &mut Data) -> Result<(), ConfigError> {
        check_config(q, &self.columns)?;
        let tool = self.chain.forward(q, &mut data.frames);
        data.task_pose = tool;
        self.chain
            .jacobian(&data.frames, tool.translation, data.jt.as_mut());
        if self.frame == JacobianFrame::Tool {
            rotate_rows(tool.matrix3, data.jt.as_mut());
        }
        for (dst, &i) in data.joint_positions.iter_mut().zip(&self.limited) {
            *dst = q[i];
        }
        Ok(())
    }
}
