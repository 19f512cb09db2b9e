//! Serial kinematic chains: standard DH, modified DH and URDF, all lowered to one joint model
//! `T_i(q) = pre_i · motion(axis_i, q_i + offset_i) · post_i`.
//! Models evaluate chains through [`LoweredChain`], the same kinematics with every joint on z.

use faer::MatMut;
use glam::{DAffine3, DMat3, DVec3};
use serde::Deserialize;

use crate::batch::{self, BatchData, BatchKinematics, Isa};
use crate::error::{Ctx, MechanismError};
use crate::sincos;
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

/// A [`Chain`] lowered once for evaluation: each joint's axis is rotated onto +z and the fixed
/// transforms between consecutive joints are folded into one, so a joint costs one sin and cos
/// (vectorised across joints), a z rotation (or translation) and one fixed affine product.
/// Same kinematics as
/// [`Chain::forward`] up to round-off (the fixed products are associated differently).
#[derive(Clone, Debug, PartialEq)]
pub struct LoweredChain {
    /// `base · pre_0 · A_0`: world pose of joint 0's z-aligned frame.
    first: DAffine3,
    joints: Vec<LoweredJoint>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LoweredJoint {
    pub(crate) prismatic: bool,
    pub(crate) offset: f64,
    /// `A_iᵀ · post_i · pre_{i+1} · A_{i+1}` (the last joint: `A_iᵀ · post_i · tool`), where
    /// `A_i` is a rotation taking +z to `axis_i` (the identity for z axes: DH joints).
    pub(crate) next: DAffine3,
    /// `next` is a rotation about x and a translation in the xz plane, exactly (zeros and
    /// ones), as between (modified) DH joints: `step` skips the products by 0 and 1.
    pub(crate) dh: bool,
}

/// A rotation whose z column is the unit vector `axis` (exactly the identity for +z).
fn z_to_axis(axis: DVec3) -> DMat3 {
    let z = axis.normalize();
    let (x, y) = z.any_orthonormal_pair();
    // Pixar's basis is right-handed: x × y = z.
    DMat3::from_cols(x, y, z)
}

impl LoweredChain {
    pub fn new(chain: &Chain) -> Self {
        let a: Vec<DAffine3> = chain
            .joints
            .iter()
            .map(|j| DAffine3::from_mat3(z_to_axis(j.axis)))
            .collect();
        let n = chain.joints.len();
        let first = match chain.joints.first() {
            Some(j) => chain.base * j.pre * a[0],
            None => chain.base * chain.tool,
        };
        let joints = (0..n)
            .map(|i| {
                let j = &chain.joints[i];
                let after = match chain.joints.get(i + 1) {
                    Some(k) => k.pre * a[i + 1],
                    None => chain.tool,
                };
                let next = a[i].inverse() * j.post * after;
                let m = &next.matrix3;
                LoweredJoint {
                    prismatic: j.kind == JointKind::Prismatic,
                    offset: j.offset,
                    next,
                    dh: m.x_axis == DVec3::X
                        && m.y_axis.x == 0.0
                        && m.z_axis.x == 0.0
                        && next.translation.y == 0.0,
                }
            })
            .collect();
        Self { first, joints }
    }

    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    pub(crate) fn first(&self) -> &DAffine3 {
        &self.first
    }

    pub(crate) fn joints(&self) -> &[LoweredJoint] {
        &self.joints
    }

    /// Forward kinematics: writes each joint's z-aligned frame (world pose; motion axis = z
    /// column, a point on it = translation) into `frames[..dof]`, returns the tool pose.
    #[inline]
    pub fn forward(&self, q: &[f64], frames: &mut [DAffine3]) -> DAffine3 {
        let mut f = self.first;
        for ((js, qs), fs) in self
            .joints
            .chunks(CHUNK)
            .zip(q.chunks(CHUNK))
            .zip(frames.chunks_mut(CHUNK))
        {
            let m = motions(js, qs);
            for ((j, &m), frame) in js.iter().zip(&m).zip(fs) {
                *frame = f;
                f = j.step(&f, m);
            }
        }
        f
    }

    /// Tool pose only.
    pub fn tool_pose(&self, q: &[f64]) -> DAffine3 {
        let mut f = self.first;
        for (js, qs) in self.joints.chunks(CHUNK).zip(q.chunks(CHUNK)) {
            let m = motions(js, qs);
            for (j, &m) in js.iter().zip(&m) {
                f = j.step(&f, m);
            }
        }
        f
    }

    /// Geometric Jacobian of `point` (world frame) on the last link, rows `[v; ω]`, into `out`
    /// (6 × dof), from the frames of [`LoweredChain::forward`].
    pub fn jacobian(&self, frames: &[DAffine3], point: DVec3, mut out: MatMut<'_, f64>) {
        for (c, (j, f)) in self.joints.iter().zip(frames).enumerate() {
            let col = jacobian_column(j.prismatic, f.matrix3.z_axis, f.translation, point);
            for (r, x) in col.into_iter().enumerate() {
                out[(r, c)] = x;
            }
        }
    }

    /// Forward kinematics and the Jacobian of the tool point in one pass, without frames:
    /// the joint axes and origins are staged in `out` (6 × dof) and then turned into columns.
    /// Returns the tool pose. Same values as `forward` + `jacobian` at the tool point.
    /// Allocation-free when `out` is column-major (a `Mat`'s view); otherwise it allocates.
    pub fn forward_jacobian(&self, q: &[f64], mut out: MatMut<'_, f64>) -> DAffine3 {
        assert!(out.nrows() == 6 && out.ncols() == self.dof() && q.len() == self.dof());
        let Some(mut out) = out.as_mut().try_as_col_major_mut() else {
            let mut frames = vec![DAffine3::IDENTITY; self.dof()];
            let tool = self.forward(q, &mut frames);
            self.jacobian(&frames, tool.translation, out);
            return tool;
        };
        let mut f = self.first;
        for (k, (js, qs)) in self.joints.chunks(CHUNK).zip(q.chunks(CHUNK)).enumerate() {
            let m = motions(js, qs);
            for (i, (j, &m)) in js.iter().zip(&m).enumerate() {
                let (z, o) = (f.matrix3.z_axis, f.translation);
                out.as_mut()
                    .col_mut(k * CHUNK + i)
                    .as_slice_mut()
                    .copy_from_slice(&[o.x, o.y, o.z, z.x, z.y, z.z]);
                f = j.step(&f, m);
            }
        }
        let p = f.translation;
        for (c, j) in self.joints.iter().enumerate() {
            let col = out.as_mut().col_mut(c).as_slice_mut();
            let o = DVec3::new(col[0], col[1], col[2]);
            let z = DVec3::new(col[3], col[4], col[5]);
            col.copy_from_slice(&jacobian_column(j.prismatic, z, o, p));
        }
        f
    }
}

/// Column `[v; ω]` of a joint with world axis `z` through `o`, at the point `p`.
#[inline(always)]
fn jacobian_column(prismatic: bool, z: DVec3, o: DVec3, p: DVec3) -> [f64; 6] {
    if prismatic {
        [z.x, z.y, z.z, 0.0, 0.0, 0.0]
    } else {
        let v = z.cross(p - o);
        [v.x, v.y, v.z, z.x, z.y, z.z]
    }
}

/// Joints whose sines and cosines are computed together (vectorised across the joints).
const CHUNK: usize = 8;

/// `(sin x, cos x)` of each revolute joint, `(x, 0)` of each prismatic one (x = q + offset),
/// for up to [`CHUNK`] joints.
#[inline(always)]
fn motions(js: &[LoweredJoint], qs: &[f64]) -> [(f64, f64); CHUNK] {
    let mut x = [0.0; CHUNK];
    for ((x, j), &qi) in x.iter_mut().zip(js).zip(qs) {
        *x = qi + j.offset;
    }
    let (s, c) = sincos::sin_cos(&x);
    let mut m = [(0.0, 0.0); CHUNK];
    for (i, (m, j)) in m.iter_mut().zip(js).enumerate() {
        *m = if j.prismatic {
            (x[i], 0.0)
        } else {
            (s[i], c[i])
        };
    }
    m
}

impl LoweredJoint {
    /// `f · Rz(x) · next` (or `f · Tz(x) · next`), from `motion`: the next joint's frame.
    #[inline(always)]
    fn step(&self, f: &DAffine3, (s, c): (f64, f64)) -> DAffine3 {
        let m = &f.matrix3;
        let (gx, gy, gt) = if self.prismatic {
            (m.x_axis, m.y_axis, f.translation + m.z_axis * s)
        } else {
            (
                m.x_axis * c + m.y_axis * s,
                m.y_axis * c - m.x_axis * s,
                f.translation,
            )
        };
        let gz = m.z_axis;
        let n = &self.next;
        if self.dh {
            // The general product below with n's zeros and ones dropped: the same values.
            let (ny, nz, nt) = (n.matrix3.y_axis, n.matrix3.z_axis, n.translation);
            DAffine3 {
                matrix3: DMat3::from_cols(gx, gy * ny.y + gz * ny.z, gy * nz.y + gz * nz.z),
                translation: gx * nt.x + gz * nt.z + gt,
            }
        } else {
            DAffine3 {
                matrix3: DMat3::from_cols(gx, gy, gz),
                translation: gt,
            } * *n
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
    /// `chain` lowered for `compute` (boxed: keeps `Model`'s variants of similar size).
    lowered: Box<LoweredChain>,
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
            lowered: Box::new(LoweredChain::new(&chain)),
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

    /// The chain as `compute` evaluates it.
    pub fn lowered(&self) -> &LoweredChain {
        &self.lowered
    }

    /// [`BatchKinematics::compute_batch`] with a chosen kernel (which the CPU must run): every
    /// [`Isa`] gives the same bits.
    #[doc(hidden)]
    pub fn compute_batch_with(&self, isa: Isa, qs: &[&[f64]], out: &mut BatchData) {
        batch::serial_batch(
            isa,
            &self.lowered,
            self.frame == JacobianFrame::Tool,
            &self.limited,
            qs,
            out,
        );
    }
}

impl BatchKinematics for SerialMechanism {
    fn check(&self, q: &[f64]) -> Result<(), ConfigError> {
        check_config(q, &self.columns)
    }
    fn check_all(&self, qs: &[f64], dim: usize) -> bool {
        // `check_config` is arity plus finiteness; the finiteness of a whole chunk vectorises.
        dim == self.columns.len()
            && qs.len().is_multiple_of(dim)
            && qs.iter().all(|x| x.is_finite())
    }
    fn new_batch_data(&self) -> BatchData {
        BatchData::new(self.chain.dof(), self.limited.len())
    }
    fn compute_batch(&self, qs: &[&[f64]], out: &mut BatchData) {
        self.compute_batch_with(Isa::detect(), qs, out);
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
        // No frames: `compute` stages the joint axes in `jt`.
        Data::new(self.chain.dof(), 0, 0, 0, self.limited.len(), 0)
    }
    fn batch_kinematics(&self) -> Option<&dyn BatchKinematics> {
        Some(self)
    }
    fn compute(&self, q: &[f64], data: &mut Data) -> Result<(), ConfigError> {
        check_config(q, &self.columns)?;
        let tool = self.lowered.forward_jacobian(q, data.jt.as_mut());
        data.task_pose = tool;
        if self.frame == JacobianFrame::Tool {
            rotate_rows(tool.matrix3, data.jt.as_mut());
        }
        for (dst, &i) in data.joint_positions.iter_mut().zip(&self.limited) {
            *dst = q[i];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            2.0 * ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 1.0
        }
        fn pose(&mut self) -> DAffine3 {
            pose(
                [self.next(), self.next(), self.next()],
                [3.0 * self.next(), 3.0 * self.next(), 3.0 * self.next()],
            )
        }
    }

    fn random_chain(rng: &mut Rng, n: usize) -> Chain {
        let axes = [
            DVec3::Z,
            DVec3::NEG_Z,
            DVec3::X,
            DVec3::NEG_X,
            DVec3::Y,
            DVec3::NEG_Y,
        ];
        let joints = (0..n)
            .map(|i| ChainJoint {
                name: format!("j{i}"),
                kind: if rng.next() > 0.4 {
                    JointKind::Revolute
                } else {
                    JointKind::Prismatic
                },
                pre: rng.pose(),
                axis: if i < axes.len() {
                    axes[i]
                } else {
                    DVec3::new(rng.next(), rng.next(), rng.next()).normalize()
                },
                post: rng.pose(),
                offset: rng.next(),
                lower: None,
                upper: None,
                velocity: None,
                effort: None,
                active: true,
            })
            .collect();
        Chain {
            base: rng.pose(),
            joints,
            tool: rng.pose(),
        }
    }

    #[test]
    fn z_to_axis_is_a_rotation() {
        let mut rng = Rng(7);
        for k in 0..200 {
            let axis = match k {
                0 => DVec3::Z,
                1 => DVec3::NEG_Z,
                _ => DVec3::new(rng.next(), rng.next(), rng.next()).normalize(),
            };
            let a = z_to_axis(axis);
            assert!((a * a.transpose()).abs_diff_eq(DMat3::IDENTITY, 1e-15));
            assert!((a.determinant() - 1.0).abs() < 1e-15);
            assert!((a.z_axis - axis).length() < 1e-15);
        }
        assert_eq!(z_to_axis(DVec3::Z), DMat3::IDENTITY);
    }

    #[test]
    fn lowered_chain_matches_the_joint_model() {
        let mut rng = Rng(0x5eed_1234_abcd_0042);
        for n in 1..10 {
            let chain = random_chain(&mut rng, n);
            let low = LoweredChain::new(&chain);
            let mut frames = vec![DAffine3::IDENTITY; n];
            let mut lframes = vec![DAffine3::IDENTITY; n];
            let (mut j, mut lj, mut fused) = (
                faer::Mat::<f64>::zeros(6, n),
                faer::Mat::<f64>::zeros(6, n),
                faer::Mat::<f64>::zeros(6, n),
            );
            let mut strided = faer::Mat::<f64>::zeros(n, 6);
            for _ in 0..20 {
                let q: Vec<f64> = (0..n).map(|_| 3.0 * rng.next()).collect();
                let tool = chain.forward(&q, &mut frames);
                let ltool = low.forward(&q, &mut lframes);
                assert!(tool.matrix3.abs_diff_eq(ltool.matrix3, 1e-13));
                assert!((tool.translation - ltool.translation).length() < 1e-13);
                for ((f, lf), cj) in frames.iter().zip(&lframes).zip(&chain.joints) {
                    assert!((f.matrix3 * cj.axis - lf.matrix3.z_axis).length() < 1e-13);
                    assert!((f.translation - lf.translation).length() < 1e-13);
                }
                chain.jacobian(&frames, tool.translation, j.as_mut());
                low.jacobian(&lframes, ltool.translation, lj.as_mut());
                for c in 0..n {
                    for r in 0..6 {
                        assert!((j[(r, c)] - lj[(r, c)]).abs() < 1e-12, "J[{r},{c}]");
                    }
                }
                // The fused pass and the strided fallback give the same bits.
                assert_eq!(low.forward_jacobian(&q, fused.as_mut()), ltool);
                assert_eq!(low.tool_pose(&q), ltool);
                assert_eq!(fused, lj);
                low.forward_jacobian(&q, strided.as_mut().transpose_mut());
                assert_eq!(strided.transpose().to_owned(), lj);
            }
        }
    }

    #[test]
    fn dh_links_match_the_general_product() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/robots");
        let mut rng = Rng(99);
        for file in ["ur5.toml", "panda.toml", "puma560.toml"] {
            let crate::Model::Serial(arm) = crate::load_mechanism(dir.join(file)).unwrap().model
            else {
                panic!("{file}")
            };
            let fast = arm.lowered();
            assert!(fast.joints.iter().any(|j| j.dh), "{file}");
            let mut general = fast.clone();
            for j in &mut general.joints {
                j.dh = false;
            }
            for _ in 0..50 {
                let q: Vec<f64> = (0..fast.dof()).map(|_| 3.0 * rng.next()).collect();
                assert_eq!(fast.tool_pose(&q), general.tool_pose(&q), "{file}");
            }
        }
    }
}
