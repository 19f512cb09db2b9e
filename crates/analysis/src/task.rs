//! Task selection and weighting: which rows of the six-row task twist `[vx vy vz wx wy wz]`
//! the ellipsoid lives in, and a weight per row (a characteristic length on rotation rows makes
//! them commensurable with translation rows).

use crate::AnalysisError;

pub const ROW_NAMES: [&str; 6] = ["vx", "vy", "vz", "wx", "wy", "wz"];

#[derive(Clone, Debug, PartialEq)]
pub struct TaskSelection {
    /// Selected rows of the 6-row twist, in order (no repeats).
    pub rows: Vec<usize>,
    /// Weight of each selected row (same length as `rows`).
    pub weights: Vec<f64>,
}

impl TaskSelection {
    /// Parse `all`, `trans`, `rot`, `planar` (vx, vy, wz) or a comma list of row names / indices
    /// (e.g. `vx,vy` or `0,1,5`).
    pub fn parse(spec: &str) -> Result<Self, AnalysisError> {
        let rows: Vec<usize> = match spec.trim() {
            "all" => (0..6).collect(),
            "trans" | "translation" => vec![0, 1, 2],
            "rot" | "rotation" => vec![3, 4, 5],
            "planar" => vec![0, 1, 5],
            list => {
                let mut rows = Vec::new();
                for item in list.split(',').map(str::trim) {
                    let r = ROW_NAMES
                        .iter()
                        .position(|&n| n == item)
                        .or_else(|| item.parse::<usize>().ok().filter(|&i| i < 6))
                        .ok_or_else(|| AnalysisError::Task {
                            value: spec.to_string(),
                            message: format!(
                                "unknown task row `{item}`: use all, trans, rot, planar, or a comma list of vx,vy,vz,wx,wy,wz (or 0-5)"
                            ),
                        })?;
                    if rows.contains(&r) {
                        return Err(AnalysisError::Task {
                            value: spec.to_string(),
                            message: format!("row `{item}` repeated"),
                        });
                    }
                    rows.push(r);
                }
                rows
            }
        };
        let weights = vec![1.0; rows.len()];
        Ok(Self { rows, weights })
    }

    /// Multiply the rotation rows by a characteristic length `l` (metres), so that all rows are
    /// velocities (m/s).
    pub fn with_characteristic_length(mut self, l: f64) -> Result<Self, AnalysisError> {
        if !(l.is_finite() && l > 0.0) {
            return Err(AnalysisError::Task {
                value: l.to_string(),
                message: "characteristic length must be finite and > 0".into(),
            });
        }
        for (r, w) in self.rows.iter().zip(&mut self.weights) {
            if *r >= 3 {
                *w *= l;
            }
        }
        Ok(self)
    }

    pub fn dim(&self) -> usize {
        self.rows.len()
    }

    /// Names of the selected rows (for output headers).
    pub fn names(&self) -> Vec<&'static str> {
        self.rows.iter().map(|&r| ROW_NAMES[r]).collect()
    }

    pub(crate) fn unweighted(&self) -> bool {
        self.weights.iter().all(|&w| w == 1.0)
    }
}
