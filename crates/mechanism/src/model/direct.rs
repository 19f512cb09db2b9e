//! Direct input: J_T, J_c and the active mask supplied by the caller, for mechanisms wsmap does
//! not model. A configuration row lists the entries of J_T (m × n, row-major) followed by those
//! of J_c (c × n, row-major); J_T's m rows fill the first m task rows.

use crate::{
    check_config, ConfigColumn, ConfigError, Coordinate, Data, Mechanism, PositionLimit, Structure,
    Unit,
};

/// A mechanism given by its Jacobians: each configuration row lists their entries.
#[derive(Clone, Debug)]
pub struct DirectMechanism {
    name: String,
    task: Option<String>,
    m: usize,
    c: usize,
    coords: Vec<Coordinate>,
    columns: Vec<ConfigColumn>,
}

impl DirectMechanism {
    /// The model of `coords` whose configurations list `task_rows` rows of J_T (the task rows
    /// vx.. in order, also its default task) and then `constraint_rows` rows of J_c.
    pub(crate) fn new(
        name: &str,
        coords: Vec<Coordinate>,
        task_rows: usize,
        constraint_rows: usize,
    ) -> Self {
        let n = coords.len();
        let mut columns = Vec::new();
        for (mat, rows) in [("jt", task_rows), ("jc", constraint_rows)] {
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
        let task = Some(["vx", "vy", "vz", "wx", "wy", "wz"][..task_rows].join(","));
        Self {
            name: name.to_string(),
            task,
            m: task_rows,
            c: constraint_rows,
            coords,
            columns,
        }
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
