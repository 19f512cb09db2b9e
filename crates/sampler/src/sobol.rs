//! Sobol' sequence with optional hash-based Owen scrambling.

use crate::random::{check_axes_and_count, mix64, seed_key};
use crate::sobol_table::{direction_numbers, JOE_KUO};
use crate::{Axis, SamplerError};

/// Largest number of free (non-fixed) columns a [`Sobol`] sampler supports: the dimensions of
/// the embedded Joe–Kuo table.
pub const SOBOL_MAX_DIM: usize = JOE_KUO.len() + 1;

/// Largest `count` of a [`Sobol`] sampler: the points are 32-bit.
pub const SOBOL_MAX_POINTS: u64 = 1 << 32;

/// Laine–Karras style nested permutation of the bits of `x`, with Burley's (2020) constants:
/// every step only lets lower bits change higher ones, so after the bit reversal in
/// [`owen_scramble`] each digit is flipped by a hash of the digits above it.
#[inline]
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Hash-based Owen (nested uniform) scrambling of a 32-bit fraction:
/// B. Burley, "Practical Hash-based Owen Scrambling", JCGT 9(4), 2020.
/// Preserves the (t, m, s)-net structure of the sequence, so the stratification of the first
/// 2^k points holds for scrambled points too.
#[inline]
fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

#[derive(Clone, Debug)]
struct Dim {
    /// Configuration column this Sobol' dimension feeds.
    column: usize,
    v: [u32; 32],
    seed: u32,
}

/// Sobol' low-discrepancy sequence over the free axes (Joe–Kuo `new-joe-kuo-6.21201` direction
/// numbers), optionally Owen-scrambled.
///
/// Point `i` uses the Gray-code order of Antonov–Saleev (as the Joe–Kuo generator and most
/// libraries do): the 32-bit value of dimension `d` is the XOR of the direction numbers
/// `V_{d,k}` over the set bits `k` of `i ⊕ (i >> 1)`, computed directly from `i`. The `d`-th
/// free axis (skipping fixed ones, in column order) uses dimension `d`. The value maps to the
/// axis as `lower + (upper − lower) · x / 2^32`.
///
/// `seed = None` gives the standard, unscrambled sequence (starting at the origin: the first
/// point is all `lower`). `Some(seed)` applies nested uniform scrambling to each dimension with
/// its own hash of the seed.
#[derive(Clone, Debug)]
pub struct Sobol {
    axes: Vec<Axis>,
    count: u64,
    seed: Option<u64>,
    dims: Vec<Dim>,
}

impl Sobol {
    /// The first `count` points of the sequence over `axes`.
    ///
    /// Errors: no axes, non-finite bounds, `lower > upper`, `count == 0`,
    /// `count > SOBOL_MAX_POINTS`, more than [`SOBOL_MAX_DIM`] free axes.
    pub fn new(axes: Vec<Axis>, count: u64, seed: Option<u64>) -> Result<Self, SamplerError> {
        check_axes_and_count(&axes, count)?;
        if count > SOBOL_MAX_POINTS {
            return Err(SamplerError::invalid(
                "sampler.count",
                count,
                format!("kind = \"sobol\" supports at most 2^32 = {SOBOL_MAX_POINTS} points; use kind = \"random\" or \"halton\" for more"),
            ));
        }
        let free: Vec<usize> = (0..axes.len()).filter(|&j| !axes[j].is_fixed()).collect();
        if free.len() > SOBOL_MAX_DIM {
            return Err(SamplerError::invalid(
                "sampler.axes",
                format!("{} free columns", free.len()),
                format!("kind = \"sobol\" supports at most {SOBOL_MAX_DIM} free columns (the embedded Joe–Kuo table); fix some with `fixed` or use kind = \"halton\" or \"random\""),
            ));
        }
        let key = seed.map(seed_key);
        let dims = free
            .iter()
            .enumerate()
            .map(|(d, &column)| Dim {
                column,
                v: direction_numbers(d),
                seed: key.map_or(0, |k| mix64(k ^ mix64(d as u64 + 1)) as u32),
            })
            .collect();
        Ok(Sobol {
            axes,
            count,
            seed,
            dims,
        })
    }

    /// The axes, in column order.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// The scrambling seed (`None`: unscrambled).
    pub fn seed(&self) -> Option<u64> {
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

    /// Writes the constant columns, then `x(d)` (the raw 32-bit value) mapped for each free
    /// dimension.
    #[inline]
    fn write(&self, out: &mut [f64], x: impl Fn(usize, &Dim) -> u32) {
        for (a, o) in self.axes.iter().zip(out.iter_mut()) {
            if a.is_fixed() {
                *o = a.lower;
            }
        }
        let scrambled = self.seed.is_some();
        for (d, dim) in self.dims.iter().enumerate() {
            let mut bits = x(d, dim);
            if scrambled {
                bits = owen_scramble(bits, dim.seed);
            }
            let u = bits as f64 * (1.0 / 4_294_967_296.0);
            out[dim.column] = self.axes[dim.column].at(u);
        }
    }

    #[inline]
    pub(crate) fn fill_unchecked(&self, index: u64, out: &mut [f64]) {
        let gray = (index ^ (index >> 1)) as u32;
        self.write(out, |_, dim| direct(&dim.v, gray));
    }

    /// Gray-code recursion: point `i + 1` differs from point `i` by one direction number, so a
    /// chunk costs one XOR per value after its first row. XOR is exact, so the rows equal
    /// [`Sobol::fill_unchecked`] bit for bit.
    pub(crate) fn fill_chunk_unchecked(&self, start: u64, count: usize, out: &mut [f64]) {
        let dim = self.dim();
        let gray = (start ^ (start >> 1)) as u32;
        let mut state = [0u32; SOBOL_MAX_DIM];
        for (s, d) in state.iter_mut().zip(&self.dims) {
            *s = direct(&d.v, gray);
        }
        for (r, row) in out.chunks_exact_mut(dim).take(count).enumerate() {
            if r > 0 {
                let k = (start + r as u64).trailing_zeros() as usize;
                for (s, d) in state.iter_mut().zip(&self.dims) {
                    *s ^= d.v[k];
                }
            }
            self.write(row, |d, _| state[d]);
        }
    }
}

/// XOR of the direction numbers over the set bits of `gray`.
#[inline]
fn direct(v: &[u32; 32], mut gray: u32) -> u32 {
    let mut x = 0;
    while gray != 0 {
        x ^= v[gray.trailing_zeros() as usize];
        gray &= gray - 1;
    }
    x
}
