//! Direct input: J_T, J_c and the active mask supplied by the caller, for mechanisms wsmap does
//! not model. A configuration row lists the entries of J_T (m × n, row-major) followed by those
//! of J_c (c × n, row-major); J_T's m rows fill the first m task rows.

use serde::Deserialize;

use crate::error::{Ctx, MechanismError};
use crate::{
    check_config, ConfigColumn, ConfigError, CoordKind, Coordinate, Data, Mechanism, PositionLimit,
    Structure, Unit,
};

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

#[derive(Clone, Debug)]
pub struct DirectMechanism {
    name: String,
    task: Option<String>,
    m: usize,
    c: usize,
    coords: Vec<Coordinate>,
    columns: Vec<ConfigColumn>,
}

impl DirectSpec {
    pub fn build(&self, name: &str, ctx: &Ctx) -> Result<DirectMechanism, MechanismError> {
        let n = self.coordinates.len();
        if n == 0 {
            return Err(ctx.field("direct.coordinates", "[]", "needs at least one coordinate"));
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
                        .map(|(i, &x)| ctx.positive(format!("{field}[{i}]"), x).map(Some))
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
        let mut columns = Vec::new();
        for (mat, rows) in [("jt", self.task_rows), ("jc", self.constraint_rows)] {
            for r in 0..rows {
                for c in 0..n {
                    columns.push(ConfigColumn {
                        name: format!("{mat}_{r}_{c}"),
                        unit: Unit::Metre,
                        lower: None,
                        upper: None,
                    });
                }
            }
        }
        let task = Some(["vx", "vy", "vz", "wx", "wy", "wz"][..self.task_rows].join(","));
        Ok(DirectMechanism {
            name: name.to_string(),
            task,
            m: self.task_rows,
            c: self.constraint_rows,
            coords,
            columns,
        })
    }
}

impl Mechanism for DirectMechanism {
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
        self.c
    }
    fn structure(&self) -> Structure {
        if self.c == 0 && self.coords.iter().all(|c| c.active) {
            Structure::Serial
        } else {
            Structure::Constrained
        }
    }
    fn position_limits(&self) -> &[PositionLimit] {
        &[]
    }
    fn default_task(&self) -> Option<&str> {
        self.task.as_deref()
    }
    fn new_data(&self) -> Data {
        Data::new(self.coords.len(), self.c, 0, 0, 0, 0)
    }
    fn compute(&self, q: &[f64], data: &mut Data) -> Result<(), ConfigError> {
        check_config(q, &self.columns)?;
        let n = self.coords.len();
        data.jt.fill(0.0);
        for r in 0..self.m {
            for c in 0..n {
                data.jt[(r, c)] = q[r * n + c];
            }
        }
        let off = self.m * n;
        for r in 0..self.c {
            for c in 0..n {
                data.jc[(r, c)] = q[off + r * n + c];
            }
        }
        Ok(())
    }
}
