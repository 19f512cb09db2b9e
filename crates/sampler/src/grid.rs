//! Full Cartesian grid.

use crate::{check_axis, Axis, SamplerError};

/// One grid axis: the range and the number of points on it.
///
/// The points are `lower + (upper − lower) · k / (count − 1)` for `k = 0 .. count`, both ends
/// included (the last point is exactly `upper`). `count = 1` gives the single midpoint
/// `(lower + upper) / 2`, which for a fixed axis (`lower == upper`) is the fixed value.
#[derive(Clone, Debug, PartialEq)]
pub struct GridAxis {
    /// The axis range.
    pub axis: Axis,
    /// Number of points on the axis, at least 1.
    pub count: u64,
}

impl GridAxis {
    /// `count` evenly spaced points over `axis`, both ends included.
    pub fn new(axis: Axis, count: u64) -> Self {
        GridAxis { axis, count }
    }

    /// Point `k` (`k < count`) of the axis.
    #[inline]
    pub fn value(&self, k: u64) -> f64 {
        let Axis { lower, upper, .. } = self.axis;
        if self.count == 1 {
            0.5 * lower + 0.5 * upper
        } else if k + 1 == self.count {
            // Exactly the upper limit, whatever the rounding of the interpolation.
            upper
        } else {
            lower + (upper - lower) * (k as f64 / (self.count - 1) as f64)
        }
    }
}

/// Number of grid points for a `step` over `[lower, upper]`: `ceil((upper − lower) / step) + 1`,
/// so that the points, spread evenly with both ends included, are at most `step` apart.
///
/// A relative tolerance of 1e-9 absorbs rounding, so a range that `step` divides evenly gets
/// exactly `range / step + 1` points (e.g. `step = 0.1` over `[0, 1]` gives 11) and the spacing
/// is then `step` itself. A range of zero width gives 1. `None` if `step` is not a positive
/// finite number, the bounds are not finite with `lower <= upper`, or the count does not fit a
/// `u64`.
pub fn count_for_step(lower: f64, upper: f64, step: f64) -> Option<u64> {
    if !(step > 0.0 && step.is_finite() && lower.is_finite() && upper.is_finite()) {
        return None;
    }
    if lower > upper {
        return None;
    }
    if lower == upper {
        return Some(1);
    }
    let ratio = (upper - lower) / step;
    // 2^64 (what u64::MAX rounds to) does not fit, and neither does an infinite ratio.
    if ratio >= u64::MAX as f64 {
        return None;
    }
    let intervals = (ratio - 1e-9 * ratio.max(1.0)).ceil().max(1.0);
    if intervals >= u64::MAX as f64 {
        return None;
    }
    (intervals as u64).checked_add(1)
}

/// Full Cartesian grid over its axes.
///
/// Index order is row-major with the **last axis fastest**: index
/// `i = ((k₀ · c₁ + k₁) · c₂ + k₂) …` where `k_j` is the point on axis `j` and `c_j` its count.
/// `len()` is the product of the counts.
#[derive(Clone, Debug)]
pub struct Grid {
    axes: Vec<GridAxis>,
    len: u64,
}

impl Grid {
    /// A grid over `axes` (one per configuration column).
    ///
    /// Errors: no axes, non-finite bounds, `lower > upper`, `count == 0`, a fixed axis
    /// (`lower == upper`) with `count > 1`, or a product of counts that overflows `u64`.
    pub fn new(axes: Vec<GridAxis>) -> Result<Self, SamplerError> {
        if axes.is_empty() {
            return Err(SamplerError::invalid(
                "sampler.axes",
                "[]",
                "a grid needs at least one axis",
            ));
        }
        let mut len: Option<u64> = Some(1);
        for (j, a) in axes.iter().enumerate() {
            check_axis(j, &a.axis)?;
            if a.count == 0 {
                return Err(SamplerError::invalid(
                    format!("sampler.axes[{j}].count"),
                    0,
                    "a grid axis needs at least 1 point",
                ));
            }
            if a.axis.is_fixed() && a.count > 1 {
                return Err(SamplerError::invalid(
                    format!("sampler.axes[{j}].count"),
                    a.count,
                    format!(
                        "column `{}` is fixed at {:?} (lower == upper), so its count must be 1",
                        a.axis.name, a.axis.lower
                    ),
                ));
            }
            len = len.and_then(|n| n.checked_mul(a.count));
        }
        let grid = Grid { axes, len: 0 };
        match len {
            Some(len) => Ok(Grid { len, ..grid }),
            None => Err(SamplerError::Overflow {
                field: "sampler.axes".into(),
                detail: grid.counts_text(),
            }),
        }
    }

    /// The axes, in column order.
    pub fn axes(&self) -> &[GridAxis] {
        &self.axes
    }

    /// Number of configuration columns.
    pub fn dim(&self) -> usize {
        self.axes.len()
    }

    /// Number of configurations (product of the counts).
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Always false (every axis has at least one point).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The counts as `c₀ × c₁ × …`.
    pub(crate) fn counts_text(&self) -> String {
        let counts: Vec<String> = self.axes.iter().map(|a| a.count.to_string()).collect();
        counts.join(" × ")
    }

    #[inline]
    pub(crate) fn fill_unchecked(&self, index: u64, out: &mut [f64]) {
        let mut rest = index;
        for (a, o) in self.axes.iter().zip(out.iter_mut()).rev() {
            *o = a.value(rest % a.count);
            rest /= a.count;
        }
    }
}
