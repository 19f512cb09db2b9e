//! Counter-based uniform random sampling.

use crate::{check_axis, Axis, SamplerError};

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mix with full avalanche.
#[inline]
pub(crate) const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Key of a seed, so that seeds 0, 1, 2, … give unrelated streams.
#[inline]
pub(crate) const fn seed_key(seed: u64) -> u64 {
    mix64(seed.wrapping_add(GOLDEN))
}

/// Value `j` of the SplitMix64 stream that starts at `state`.
#[inline]
pub(crate) const fn stream(state: u64, j: u64) -> u64 {
    mix64(state.wrapping_add(j.wrapping_add(1).wrapping_mul(GOLDEN)))
}

/// The top 53 bits of `h` as a uniform double in `[0, 1)`.
#[inline]
pub(crate) fn unit_f64(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Seeded uniform random configurations, counter-based.
///
/// Value `j` of configuration `i` is `lower_j + (upper_j − lower_j) · u`, with `u` in `[0, 1)`
/// taken from a hash of `(seed, i, j)`: row `i` starts a SplitMix64 stream at
/// `mix(key(seed) ⊕ mix(i))` and column `j` takes its `j`-th value. Any index is thus computed
/// directly, and fixing a column leaves the values of the other columns unchanged.
#[derive(Clone, Debug)]
pub struct UniformRandom {
    axes: Vec<Axis>,
    count: u64,
    seed: u64,
    key: u64,
}

impl UniformRandom {
    /// `count` configurations over `axes` from `seed`.
    ///
    /// Errors: no axes, non-finite bounds, `lower > upper`, `count == 0`.
    pub fn new(axes: Vec<Axis>, count: u64, seed: u64) -> Result<Self, SamplerError> {
        check_axes_and_count(&axes, count)?;
        Ok(UniformRandom {
            axes,
            count,
            seed,
            key: seed_key(seed),
        })
    }

    /// The axes, in column order.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Number of configuration columns.
    pub fn dim(&self) -> usize {
        self.axes.len()
    }

    /// Number of configurations.
    pub fn len(&self) -> u64 {
        self.count
    }

    /// Always false (`count >= 1`).
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    #[inline]
    pub(crate) fn fill_unchecked(&self, index: u64, out: &mut [f64]) {
        let row = mix64(self.key ^ mix64(index));
        for (j, (a, o)) in self.axes.iter().zip(out.iter_mut()).enumerate() {
            *o = if a.is_fixed() {
                a.lower
            } else {
                a.at(unit_f64(stream(row, j as u64)))
            };
        }
    }
}

/// Shared checks of the point-set kinds: at least one axis, valid bounds, `count >= 1`.
pub(crate) fn check_axes_and_count(axes: &[Axis], count: u64) -> Result<(), SamplerError> {
    if axes.is_empty() {
        return Err(SamplerError::invalid(
            "sampler.axes",
            "[]",
            "at least one configuration column is needed",
        ));
    }
    for (j, a) in axes.iter().enumerate() {
        check_axis(j, a)?;
    }
    if count == 0 {
        return Err(SamplerError::invalid(
            "sampler.count",
            0,
            "at least 1 configuration is needed",
        ));
    }
    Ok(())
}
