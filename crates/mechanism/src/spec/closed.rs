//! The `[closed]` table: serial chains in DH rows (as `[serial]`), each attached to the task
//! body, and the task point.

use glam::DVec3;
use serde::Deserialize;

use super::serial::{dh_chain, Convention, DhJointSpec, PoseSpec};
use crate::error::{Ctx, MechanismError, MAX_MAGNITUDE};
use crate::model::closed::{Attachment, ClosedMechanism};

/// Reference point of the body twist (the task point).
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum TaskPoint {
    /// `"centroid"`: the centroid of the attachment points.
    Named(String),
    /// A fixed world point.
    Point([f64; 3]),
}

/// One `[[closed.chains]]` entry.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    pub name: Option<String>,
    #[serde(default)]
    pub convention: Convention,
    pub base: Option<PoseSpec>,
    /// From the last joint frame to the attachment point (e.g. the fingertip).
    pub tool: Option<PoseSpec>,
    pub joints: Vec<DhJointSpec>,
    pub attachment: Attachment,
    /// Contact normal (world frame) for point contacts; default: from the contact point toward
    /// the task point.
    pub normal: Option<[f64; 3]>,
}

/// `[closed]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedSpec {
    #[serde(default = "centroid")]
    pub task_point: TaskPoint,
    pub chains: Vec<ChainSpec>,
}

fn centroid() -> TaskPoint {
    TaskPoint::Named("centroid".into())
}

impl ClosedSpec {
    pub fn build(&self, name: &str, ctx: &Ctx) -> Result<ClosedMechanism, MechanismError> {
        if self.chains.is_empty() {
            return Err(ctx.field("closed.chains", "[]", "needs at least one chain"));
        }
        let task_point = match &self.task_point {
            TaskPoint::Named(s) if s == "centroid" => None,
            TaskPoint::Named(s) => {
                return Err(ctx.field(
                    "closed.task_point",
                    s,
                    "must be \"centroid\" or a point [x, y, z]",
                ))
            }
            TaskPoint::Point(p) => {
                for v in p {
                    ctx.finite("closed.task_point", *v)?;
                }
                Some(DVec3::from_array(*p))
            }
        };
        let mut chains = Vec::new();
        for (i, c) in self.chains.iter().enumerate() {
            let field = format!("closed.chains[{i}]");
            let mut chain = dh_chain(
                c.convention,
                c.base.as_ref(),
                c.tool.as_ref(),
                &c.joints,
                &field,
                ctx,
            )?;
            if let Some(name) = &c.name {
                ctx.name(format!("{field}.name"), name)?;
            }
            let cname = c.name.clone().unwrap_or_else(|| format!("chain{}", i + 1));
            for j in &mut chain.joints {
                j.name = format!("{cname}.{}", j.name);
            }
            let normal = match c.normal {
                Some(n) => {
                    let v = DVec3::from_array(n);
                    if !n.iter().all(|x| x.is_finite() && x.abs() <= MAX_MAGNITUDE)
                        || v.length() < 1e-12
                    {
                        return Err(ctx.field(
                            format!("{field}.normal"),
                            n,
                            "must be a finite non-zero vector",
                        ));
                    }
                    Some(v.normalize())
                }
                None => None,
            };
            chains.push((chain, c.attachment, normal));
        }
        if chains
            .iter()
            .all(|(chain, ..)| chain.joints.iter().all(|j| !j.active))
        {
            return Err(ctx.field(
                "closed.chains",
                "all joints passive",
                "at least one joint must be active",
            ));
        }
        Ok(ClosedMechanism::new(name, task_point, chains))
    }
}
