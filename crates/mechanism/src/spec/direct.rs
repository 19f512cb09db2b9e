//! The `[direct]` table: the coordinates, their active mask and limits, and how many J_T and
//! J_c rows each configuration row lists.

use serde::Deserialize;

use crate::error::{Ctx, MechanismError};
use crate::model::direct::DirectMechanism;
use crate::{CoordKind, Coordinate};

/// `[direct]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectSpec {
    /// Names of the n coordinates (columns of J_T and J_c).
    pub coordinates: Vec<String>,
    /// Which coordinates are actuated (same length as `coordinates`).
    pub active: Vec<bool>,
    /// Rows of J_T given per configuration (1..=6); they are task rows vx.. in order.
    pub task_rows: usize,
    /// Rows of J_c given per configuration (0 for an unconstrained mechanism).
    #[serde(default)]
    pub constraint_rows: usize,
    /// Optional velocity limits of the coordinates (active ones are used).
    pub velocity: Option<Vec<f64>>,
    /// Optional effort limits of the coordinates (active ones are used).
    pub effort: Option<Vec<f64>>,
}

/// Most coordinates, and most constraint rows, of a `[direct]` table.
const MAX_DIM: usize = 1024;

impl DirectSpec {
    pub fn build(&self, name: &str, ctx: &Ctx) -> Result<DirectMechanism, MechanismError> {
        let n = self.coordinates.len();
        if n == 0 {
            return Err(ctx.field("direct.coordinates", "[]", "needs at least one coordinate"));
        }
        // Bounded so that a typo cannot ask for a matrix the size of the address space.
        if n > MAX_DIM {
            return Err(ctx.field("direct.coordinates", n, "at most 1024 coordinates"));
        }
        if self.constraint_rows > MAX_DIM {
            return Err(ctx.field(
                "direct.constraint_rows",
                self.constraint_rows,
                "must be between 0 and 1024",
            ));
        }
        for (i, name) in self.coordinates.iter().enumerate() {
            ctx.name(format!("direct.coordinates[{i}]"), name)?;
        }
        if self.active.len() != n {
            return Err(ctx.field(
                "direct.active",
                self.active.len(),
                format!("must list {n} flags, one per coordinate"),
            ));
        }
        if !self.active.iter().any(|&a| a) {
            return Err(ctx.field(
                "direct.active",
                &self.active,
                "at least one coordinate must be active",
            ));
        }
        if !(1..=6).contains(&self.task_rows) {
            return Err(ctx.field(
                "direct.task_rows",
                self.task_rows,
                "must be between 1 and 6",
            ));
        }
        let limits =
            |field: &str, v: &Option<Vec<f64>>| -> Result<Vec<Option<f64>>, MechanismError> {
                match v {
                    None => Ok(vec![None; n]),
                    Some(v) if v.len() != n => {
                        Err(ctx.field(field, v.len(), format!("must list {n} values")))
                    }
                    Some(v) => v
                        .iter()
                        .enumerate()
                        .map(|(i, &x)| ctx.rate(format!("{field}[{i}]"), x).map(Some))
                        .collect(),
                }
            };
        let vel = limits("direct.velocity", &self.velocity)?;
        let eff = limits("direct.effort", &self.effort)?;
        let coords = (0..n)
            .map(|i| Coordinate {
                name: self.coordinates[i].clone(),
                kind: CoordKind::Twist,
                active: self.active[i],
                velocity_limit: vel[i],
                effort_limit: eff[i],
            })
            .collect();
        Ok(DirectMechanism::new(
            name,
            coords,
            self.task_rows,
            self.constraint_rows,
        ))
    }
}
