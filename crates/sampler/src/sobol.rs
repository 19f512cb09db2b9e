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
    ///
    /// Column by column in blocks of rows: the recursion is a serial XOR chain per column, and
    /// the scrambling and scaling that follow are independent per value, so they run as one
    /// vector loop over the block (see [`to_axis`]).
    pub(crate) fn fill_chunk_unchecked(&self, start: u64, count: usize, out: &mut [f64]) {
        const BLOCK: usize = 256;
        let dim = self.dim();
        for row in out.chunks_exact_mut(dim).take(count) {
            for (a, o) in self.axes.iter().zip(row.iter_mut()) {
                if a.is_fixed() {
                    *o = a.lower;
                }
            }
        }
        let gray = (start ^ (start >> 1)) as u32;
        let mut state = [0u32; SOBOL_MAX_DIM];
        for (s, d) in state.iter_mut().zip(&self.dims) {
            *s = direct(&d.v, gray);
        }
        let (mut k, mut bits, mut value) = ([0u8; BLOCK], [0u32; BLOCK], [0f64; BLOCK]);
        let mut done = 0;
        while done < count {
            let n = BLOCK.min(count - done);
            for (r, k) in k[..n].iter_mut().enumerate() {
                // Row 0 of the chunk is the direct value; 32 selects a zero direction.
                let g = done + r;
                *k = if g == 0 {
                    32
                } else {
                    (start + g as u64).trailing_zeros() as u8
                };
            }
            for (s, d) in state.iter_mut().zip(&self.dims) {
                let mut x = *s;
                for (b, &k) in bits[..n].iter_mut().zip(&k[..n]) {
                    x ^= d.v.get(k as usize).copied().unwrap_or(0);
                    *b = x;
                }
                *s = x;
                let seed = self.seed.is_some().then_some(d.seed);
                to_axis_dispatch(&bits[..n], seed, &self.axes[d.column], &mut value[..n]);
                let rows = out[done * dim..].chunks_exact_mut(dim);
                for (row, &x) in rows.zip(&value[..n]) {
                    row[d.column] = x;
                }
            }
            done += n;
        }
    }
}

/// `bits → [0, 1)`, Owen-scrambled with `seed` if given, mapped onto `axis` ([`Axis::at`]'s
/// operations): what [`Sobol::write`] does per value. Plain loops over contiguous values;
/// compiled for AVX-512 (GFNI bit reversal) or AVX2 by [`to_axis_dispatch`].
#[inline(always)]
fn to_axis(bits: &[u32], seed: Option<u32>, axis: &Axis, out: &mut [f64]) {
    let (lower, span) = (axis.lower, axis.upper - axis.lower);
    match seed {
        Some(seed) => {
            for (o, &b) in out.iter_mut().zip(bits) {
                *o = lower + span * (owen_scramble(b, seed) as f64 * (1.0 / 4_294_967_296.0));
            }
        }
        None => {
            for (o, &b) in out.iter_mut().zip(bits) {
                *o = lower + span * (b as f64 * (1.0 / 4_294_967_296.0));
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,gfni")]
fn to_axis_avx512(bits: &[u32], seed: Option<u32>, axis: &Axis, out: &mut [f64]) {
    to_axis(bits, seed, axis, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn to_axis_avx2(bits: &[u32], seed: Option<u32>, axis: &Axis, out: &mut [f64]) {
    to_axis(bits, seed, axis, out)
}

/// Integer operations and exact conversions: every variant gives the same bits.
fn to_axis_dispatch(bits: &[u32], seed: Option<u32>, axis: &Axis, out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static LEVEL: OnceLock<u8> = OnceLock::new();
        let level = *LEVEL.get_or_init(|| {
            if is_x86_feature_detected!("avx512f")
                && is_x86_feature_detected!("avx512bw")
                && is_x86_feature_detected!("avx512vl")
                && is_x86_feature_detected!("gfni")
            {
                2
            } else if is_x86_feature_detected!("avx2") {
                1
            } else {
                0
            }
        });
        match level {
            // SAFETY: the CPU has the features (detected above).
            2 => return unsafe { to_axis_avx512(bits, seed, axis, out) },
            1 => return unsafe { to_axis_avx2(bits, seed, axis, out) },
            _ => {}
        }
    }
    to_axis(bits, seed, axis, out)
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
