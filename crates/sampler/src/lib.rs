//! Configuration samplers for wsmap: deterministic maps from an index to a configuration.
//!
//! A [`Sampler`] describes a finite, ordered set of `len()` configurations, each `dim()` values
//! long (one per configuration column of the mechanism, in the mechanism's column order).
//! Configuration `i` is computed from `i` alone, so any index range can be evaluated on its own
//! (shard `k` of `n`, see [`shard`]) and gives exactly the rows a full run gives for it, whatever
//! the thread count or chunking ([`chunks`]). [`Sampler::fill_chunk`] is bit-for-bit equal to
//! repeated [`Sampler::fill`]; neither allocates.
//!
//! Kinds (the `kind` of the job's `[sampler]` table, see [`SamplerSpec`]):
//!
//! * `grid` ([`Grid`]): full Cartesian grid, endpoints included, last axis fastest.
//! * `random` ([`UniformRandom`]): seeded uniform random, counter-based (a hash of seed, index
//!   and column).
//! * `sobol` ([`Sobol`]): Sobol' sequence (Joe–Kuo direction numbers), optionally Owen-scrambled.
//! * `halton` ([`Halton`]): Halton sequence, optionally with seeded random digit permutations.
//! * `list` ([`ExplicitList`]): rows read from a CSV file.
//!
//! An axis whose `lower == upper` is held constant at that value (this is how the `fixed`
//! table of the spec is implemented); the quasi-random kinds spend their dimensions on the free
//! axes only.

#![warn(missing_docs)]

mod error;
mod grid;
mod halton;
mod list;
mod random;
mod sobol;
mod sobol_table;
mod spec;

use std::ops::Range;

pub use error::SamplerError;
pub use grid::{count_for_step, Grid, GridAxis};
pub use halton::{Halton, HALTON_MAX_DIM};
pub use list::ExplicitList;
pub use random::UniformRandom;
pub use sobol::{Sobol, SOBOL_MAX_DIM, SOBOL_MAX_POINTS};
pub use spec::{AxisSpec, SamplerKind, SamplerSpec};

/// One configuration column to sample: its name and the closed range `[lower, upper]`.
///
/// `lower == upper` makes the column constant (a fixed axis). As *defaults* passed to
/// [`SamplerSpec::build`], non-finite limits (e.g. `-inf`/`inf` for a continuous joint) are
/// allowed and mean "no limit": the job must then give the bound in `sampler.axes`.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Column name (the mechanism's configuration column name).
    pub name: String,
    /// Lower end of the sampled range.
    pub lower: f64,
    /// Upper end of the sampled range.
    pub upper: f64,
}

impl Axis {
    /// An axis sampled over `[lower, upper]`.
    pub fn new(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        Axis {
            name: name.into(),
            lower,
            upper,
        }
    }

    /// An axis held constant at `value`.
    pub fn fixed(name: impl Into<String>, value: f64) -> Self {
        Axis::new(name, value, value)
    }

    /// Whether the axis is constant (`lower == upper`).
    pub fn is_fixed(&self) -> bool {
        self.lower == self.upper
    }

    /// Maps `u` in `[0, 1)` to the axis range; the result lies in `[lower, upper]`.
    #[inline]
    pub(crate) fn at(&self, u: f64) -> f64 {
        self.lower + (self.upper - self.lower) * u
    }
}

/// Largest magnitude of a sampled value (a length in m or an angle in rad): the bound of every
/// mechanism value (docs/mechanism-format.md), beyond which the kinematics could overflow.
pub const MAX_VALUE: f64 = 1e6;

/// Checks the bounds of a sampler axis: finite, within ±[`MAX_VALUE`], `lower <= upper`.
pub(crate) fn check_axis(j: usize, axis: &Axis) -> Result<(), SamplerError> {
    for (what, v) in [("lower", axis.lower), ("upper", axis.upper)] {
        if !(v.is_finite() && v.abs() <= MAX_VALUE) {
            return Err(SamplerError::invalid(
                format!("sampler.axes[{j}].{what}"),
                v,
                format!(
                    "the bound of column `{}` must be a finite number within ±1e6",
                    axis.name
                ),
            ));
        }
    }
    if axis.lower > axis.upper {
        return Err(SamplerError::invalid(
            format!("sampler.axes[{j}]"),
            format!("{{ lower = {:?}, upper = {:?} }}", axis.lower, axis.upper),
            format!("column `{}` needs lower < upper", axis.name),
        ));
    }
    Ok(())
}

/// Size limit applied when a sampler is built from a spec.
///
/// The job's `sampler.max_configurations`, when set, replaces `max`. `confirmed` (the engine's
/// `--yes-large`) lifts the limit altogether.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limit {
    /// Largest number of configurations accepted without confirmation.
    pub max: u64,
    /// The user confirmed a large run: no limit.
    pub confirmed: bool,
}

impl Limit {
    /// Default `max`: 100 million configurations.
    pub const DEFAULT_MAX: u64 = 100_000_000;

    /// Refuses `size > max` unless confirmed; `what` names the set in the message
    /// (e.g. `the grid 101 × 101 × 101`).
    pub fn check(&self, size: u64, what: &str) -> Result<(), SamplerError> {
        if self.confirmed || size <= self.max {
            Ok(())
        } else {
            Err(SamplerError::TooLarge {
                size,
                max: self.max,
                what: what.to_string(),
            })
        }
    }
}

impl Default for Limit {
    /// `max = Limit::DEFAULT_MAX`, not confirmed.
    fn default() -> Self {
        Limit {
            max: Self::DEFAULT_MAX,
            confirmed: false,
        }
    }
}

/// A configuration sampler: an ordered, finite set of configurations addressed by index.
///
/// Plain data, `Send + Sync`: share one by reference between threads.
#[derive(Clone, Debug)]
pub enum Sampler {
    /// Full Cartesian grid.
    Grid(Grid),
    /// Seeded uniform random.
    Random(UniformRandom),
    /// Sobol' sequence.
    Sobol(Sobol),
    /// Halton sequence.
    Halton(Halton),
    /// Explicit rows.
    List(ExplicitList),
}

impl Sampler {
    /// Number of values per configuration (configuration columns).
    pub fn dim(&self) -> usize {
        match self {
            Sampler::Grid(s) => s.dim(),
            Sampler::Random(s) => s.dim(),
            Sampler::Sobol(s) => s.dim(),
            Sampler::Halton(s) => s.dim(),
            Sampler::List(s) => s.dim(),
        }
    }

    /// Number of configurations.
    pub fn len(&self) -> u64 {
        match self {
            Sampler::Grid(s) => s.len(),
            Sampler::Random(s) => s.len(),
            Sampler::Sobol(s) => s.len(),
            Sampler::Halton(s) => s.len(),
            Sampler::List(s) => s.len(),
        }
    }

    /// The smallest and largest value of each column over the whole set (for bounds such as
    /// the voxel map's extent; a list is scanned once).
    pub fn ranges(&self) -> Vec<(f64, f64)> {
        let from = |axes: &[Axis]| axes.iter().map(|a| (a.lower, a.upper)).collect();
        match self {
            Sampler::Grid(s) => s
                .axes()
                .iter()
                .map(|a| (a.axis.lower, a.axis.upper))
                .collect(),
            Sampler::Random(s) => from(s.axes()),
            Sampler::Sobol(s) => from(s.axes()),
            Sampler::Halton(s) => from(s.axes()),
            Sampler::List(s) => s.ranges(),
        }
    }

    /// Whether there are no configurations (never true: every kind refuses an empty set).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes configuration `index` into `out`.
    ///
    /// # Panics
    /// If `index >= len()` or `out.len() != dim()`.
    #[inline]
    pub fn fill(&self, index: u64, out: &mut [f64]) {
        check_fill(index, 1, out.len(), self.len(), self.dim());
        match self {
            Sampler::Grid(s) => s.fill_unchecked(index, out),
            Sampler::Random(s) => s.fill_unchecked(index, out),
            Sampler::Sobol(s) => s.fill_unchecked(index, out),
            Sampler::Halton(s) => s.fill_unchecked(index, out),
            Sampler::List(s) => s.fill_unchecked(index, out),
        }
    }

    /// Writes configurations `start .. start + count` into `out`, row-major (`count × dim`);
    /// exactly what `count` calls of [`Sampler::fill`] would write.
    ///
    /// # Panics
    /// If `start + count > len()` or `out.len() != count * dim()`.
    pub fn fill_chunk(&self, start: u64, count: usize, out: &mut [f64]) {
        check_fill(start, count, out.len(), self.len(), self.dim());
        if count == 0 {
            return;
        }
        match self {
            Sampler::Sobol(s) => s.fill_chunk_unchecked(start, count, out),
            _ => {
                let dim = self.dim();
                for (r, row) in out.chunks_exact_mut(dim).enumerate() {
                    let index = start + r as u64;
                    match self {
                        Sampler::Grid(s) => s.fill_unchecked(index, row),
                        Sampler::Random(s) => s.fill_unchecked(index, row),
                        Sampler::Halton(s) => s.fill_unchecked(index, row),
                        Sampler::List(s) => s.fill_unchecked(index, row),
                        Sampler::Sobol(_) => unreachable!(),
                    }
                }
            }
        }
    }

    /// Short description for messages, e.g. `the grid 101 × 101 × 1`.
    pub fn describe(&self) -> String {
        match self {
            Sampler::Grid(s) => format!("the grid {}", s.counts_text()),
            Sampler::Random(s) => format!("kind = \"random\" with count = {}", s.len()),
            Sampler::Sobol(s) => format!("kind = \"sobol\" with count = {}", s.len()),
            Sampler::Halton(s) => format!("kind = \"halton\" with count = {}", s.len()),
            Sampler::List(s) => format!("the list {}", s.path()),
        }
    }
}

#[inline]
fn check_fill(start: u64, count: usize, out_len: usize, len: u64, dim: usize) {
    let end = start.checked_add(count as u64);
    assert!(
        end.is_some_and(|end| end <= len),
        "sampler: configurations {start}..{start}+{count} out of range (len {len})"
    );
    assert_eq!(
        out_len,
        count * dim,
        "sampler: output buffer holds {out_len} values, expected {count} × {dim}"
    );
}

/// Index range of shard `k` of `n` over `0..len`: contiguous, sizes differing by at most one,
/// and the `n` shards cover `0..len` exactly, in order.
///
/// # Panics
/// If `n == 0` or `k >= n`.
pub fn shard(len: u64, k: u64, n: u64) -> Range<u64> {
    assert!(n > 0 && k < n, "shard {k} of {n}: need 0 <= k < n");
    // u128 so that k * len cannot overflow.
    let at = |k: u64| ((k as u128 * len as u128) / n as u128) as u64;
    at(k)..at(k + 1)
}

/// Splits `range` into consecutive chunks of `chunk_size` indices (the last may be shorter).
///
/// # Panics
/// If `chunk_size == 0`.
pub fn chunks(range: Range<u64>, chunk_size: usize) -> Chunks {
    assert!(chunk_size > 0, "chunk size must be at least 1");
    Chunks {
        next: range.start,
        end: range.end.max(range.start),
        size: chunk_size as u64,
    }
}

/// Iterator returned by [`chunks`].
#[derive(Clone, Debug)]
pub struct Chunks {
    next: u64,
    end: u64,
    size: u64,
}

impl Iterator for Chunks {
    type Item = Range<u64>;

    fn next(&mut self) -> Option<Range<u64>> {
        if self.next >= self.end {
            return None;
        }
        let start = self.next;
        let stop = start.saturating_add(self.size).min(self.end);
        self.next = stop;
        Some(start..stop)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = (self.end - self.next).div_ceil(self.size);
        match usize::try_from(n) {
            Ok(n) => (n, Some(n)),
            Err(_) => (usize::MAX, None),
        }
    }
}
