//! The `[urdf]` table: a serial arm read from a URDF file (via `urdf-rs`), the joints from
//! `base_link` to `tip_link` with fixed joints folded into the next joint's `pre` transform (or
//! the tool).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{DAffine3, DVec3};
use serde::Deserialize;

use super::serial::{Limits, PoseSpec};
use crate::chain::{Chain, ChainJoint, JointKind};
use crate::error::{clip, Ctx, MechanismError, MAX_MAGNITUDE, MAX_NAME};
use crate::model::serial::{JacobianFrame, SerialMechanism};
use crate::spatial::pose;

/// `message` with each line cut by [`clip`] (urdf-rs quotes the XML it could not read).
fn clip_lines(message: &str) -> String {
    message.lines().map(clip).collect::<Vec<_>>().join("\n")
}

/// `[urdf]` table: a serial arm read from a URDF file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UrdfSpec {
    /// Path of the URDF file, relative to the mechanism file.
    pub file: Option<String>,
    /// The URDF itself, instead of `file` (what a sweep of the URDF's numbers builds).
    pub xml: Option<String>,
    /// First link of the chain (default: the tree's root).
    pub base_link: Option<String>,
    /// Link whose frame is the tool (before `tool`).
    pub tip_link: String,
    pub base: Option<PoseSpec>,
    pub tool: Option<PoseSpec>,
    #[serde(default)]
    pub jacobian_frame: JacobianFrame,
}

impl UrdfSpec {
    pub fn build(&self, name: &str, ctx: &Ctx) -> Result<SerialMechanism, MechanismError> {
        let dir = ctx.file.parent().map(Path::to_path_buf).unwrap_or_default();
        let (path, text) = match (&self.file, &self.xml) {
            (Some(file), None) => {
                let path: PathBuf = dir.join(file);
                // The mechanism file's field is what to fix.
                let text = crate::error::read_text(&path).map_err(|e| {
                    ctx.field(
                        "urdf.file",
                        file,
                        format!("cannot read {}: {e}", clip(&path.display().to_string())),
                    )
                })?;
                (path, text)
            }
            // Inline: errors in the URDF are the mechanism file's.
            (None, Some(xml)) => (ctx.file.clone(), xml.clone()),
            (file, xml) => {
                return Err(ctx.field(
                    "urdf.file | urdf.xml",
                    format!(
                        "file = {file:?}, xml = {}",
                        if xml.is_some() { "…" } else { "None" }
                    ),
                    "give exactly one: the URDF's path or its text",
                ))
            }
        };
        let err = |message: String| MechanismError::Urdf {
            file: path.clone(),
            message,
        };
        // Values read from the URDF are reported against it.
        let urdf_ctx = Ctx::new(&path);
        let robot =
            urdf_rs::read_from_string(&text).map_err(|e| err(clip_lines(&e.to_string())))?;
        let by_child: HashMap<&str, &urdf_rs::Joint> = robot
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j))
            .collect();
        if !robot.links.iter().any(|l| l.name == self.tip_link) {
            return Err(ctx.field(
                "urdf.tip_link",
                &self.tip_link,
                format!("no such link in {}", path.display()),
            ));
        }
        // Walk tip → base, then reverse.
        let mut path_joints = Vec::new();
        let mut link = self.tip_link.as_str();
        loop {
            if Some(link) == self.base_link.as_deref() {
                break;
            }
            match by_child.get(link) {
                // A path longer than the joint list has gone round a loop of joints.
                Some(j) if path_joints.len() >= robot.joints.len() => {
                    return Err(err(format!(
                        "joint `{}`: the joints above tip_link form a loop",
                        clip(&j.name)
                    )));
                }
                Some(j) => {
                    path_joints.push(*j);
                    link = j.parent.link.as_str();
                }
                None if self.base_link.is_none() => break,
                None => {
                    return Err(ctx.field(
                        "urdf.base_link",
                        self.base_link.as_deref().unwrap_or_default(),
                        format!("is not an ancestor of tip_link `{}`", clip(&self.tip_link)),
                    ))
                }
            }
        }
        path_joints.reverse();

        let mut pending = DAffine3::IDENTITY;
        let mut joints = Vec::new();
        for j in path_joints {
            let field = format!("joint `{}`", clip(&j.name));
            if j.name.chars().count() > MAX_NAME || j.name.chars().any(char::is_control) {
                return Err(err(format!(
                    "{field}: a joint name may have at most {MAX_NAME} characters and no control characters"
                )));
            }
            for (what, v) in [("xyz", j.origin.xyz.0), ("rpy", j.origin.rpy.0)] {
                if !v.iter().all(|x| x.is_finite() && x.abs() <= MAX_MAGNITUDE) {
                    return Err(err(format!(
                        "{field}: <origin {what}> {v:?} must be finite numbers with |x| ≤ 1e6"
                    )));
                }
            }
            let origin = pose(j.origin.xyz.0, j.origin.rpy.0);
            if j.mimic.is_some() {
                return Err(err(format!("{field}: mimic joints are not supported")));
            }
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending *= origin;
                    continue;
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(err(format!(
                        "{field}: joint type {other:?} is not supported in a serial chain"
                    )))
                }
            };
            let axis = DVec3::from_array(j.axis.xyz.0);
            if !j
                .axis
                .xyz
                .0
                .iter()
                .all(|x| x.is_finite() && x.abs() <= MAX_MAGNITUDE)
                || axis.length() < 1e-12
            {
                return Err(err(format!(
                    "{field}: axis {:?} is not a usable direction",
                    j.axis.xyz.0
                )));
            }
            let l = &j.limit;
            for (what, v) in [
                ("lower", l.lower),
                ("upper", l.upper),
                ("velocity", l.velocity),
                ("effort", l.effort),
            ] {
                if !v.is_finite() {
                    return Err(err(format!(
                        "{field}: <limit {what}> {v:?} must be a finite number"
                    )));
                }
            }
            let has_pos = j.joint_type != urdf_rs::JointType::Continuous && l.lower != l.upper;
            if j.joint_type != urdf_rs::JointType::Continuous && l.lower > l.upper {
                return Err(err(format!(
                    "{field}: limit lower {:?} is above upper {:?}",
                    l.lower, l.upper
                )));
            }
            // URDF writes 0 for "not given".
            let pos_or = |v: f64| (v > 0.0).then_some(v);
            let lim = Limits {
                lower: has_pos.then_some(l.lower),
                upper: has_pos.then_some(l.upper),
                velocity: pos_or(l.velocity),
                effort: pos_or(l.effort),
            }
            .check(&field, &urdf_ctx)?;
            joints.push(ChainJoint {
                name: j.name.clone(),
                kind,
                pre: pending * origin,
                axis: axis.normalize(),
                post: DAffine3::IDENTITY,
                offset: 0.0,
                lower: lim.lower,
                upper: lim.upper,
                velocity: lim.velocity,
                effort: lim.effort,
                active: true,
            });
            pending = DAffine3::IDENTITY;
        }
        if joints.is_empty() {
            return Err(ctx.field(
                "urdf.tip_link",
                &self.tip_link,
                format!(
                    "the chain to this link in {} has no moving joint",
                    clip(&path.display().to_string())
                ),
            ));
        }
        let tool = match &self.tool {
            Some(t) => pending * t.build("urdf.tool", ctx)?,
            None => pending,
        };
        let base = self
            .base
            .as_ref()
            .map(|b| b.build("urdf.base", ctx))
            .transpose()?
            .unwrap_or(DAffine3::IDENTITY);
        SerialMechanism::new(
            name,
            Chain { base, joints, tool },
            self.jacobian_frame,
            "urdf",
            ctx,
        )
    }
}
