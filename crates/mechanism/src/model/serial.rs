//! Serial arms: one [`Chain`] with every joint active and no constraints, from `[serial]`
//! (DH, modified DH) or `[urdf]` files. The only model with a lockstep batch path.

use faer::MatMut;
use glam::{DMat3, DVec3};
use serde::Deserialize;

use crate::batch::{self, BatchData};
use crate::chain::{Chain, JointKind, LoweredChain};
use crate::error::{Ctx, MechanismError};
use crate::{
    check_config, BatchKinematics, ConfigColumn, ConfigError, CoordKind, Coordinate, Data,
    Mechanism, PositionLimit, Structure, Unit,
};
use wsmap_simd::Arch;

/// Frame of a serial arm's Jacobian rows (a file's `jacobian_frame`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JacobianFrame {
    #[default]
    Base,
    Tool,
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

    /// [`BatchKinematics::compute_batch`] on a chosen instruction set: every one gives the
    /// same bits.
    pub fn compute_batch_with(&self, arch: Arch, qs: &[&[f64]], out: &mut BatchData) {
        batch::serial_batch(
            arch,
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
    fn compute_batch(&self, arch: Arch, qs: &[&[f64]], out: &mut BatchData) {
        self.compute_batch_with(arch, qs, out);
    }
}

/// A chain's joints as coordinates, in joint order (closed chains list theirs the same way).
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

/// A chain's joints as configuration columns, in joint order.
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
