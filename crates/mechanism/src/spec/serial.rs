//! The `[serial]` table (a DH or modified-DH arm) and the pieces `[closed]` and `[urdf]` reuse:
//! placements, DH joint rows and joint limits.

use glam::{DAffine3, DVec3};
use serde::Deserialize;

use crate::chain::{Chain, ChainJoint, JointKind};
use crate::error::{Ctx, MechanismError};
use crate::model::serial::{JacobianFrame, SerialMechanism};
use crate::spatial::pose;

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
            ctx.rate(format!("{field}.velocity"), v)?;
        }
        if let Some(v) = self.effort {
            ctx.rate(format!("{field}.effort"), v)?;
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
        if let Some(name) = &self.name {
            ctx.name(format!("{field}.name"), name)?;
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
