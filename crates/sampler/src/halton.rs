//! Halton sequence with optional seeded random digit permutations.

use crate::random::{check_axes_and_count, mix64, seed_key, stream};
use crate::{Axis, SamplerError};

/// Largest number of free (non-fixed) columns a [`Halton`] sampler supports (bases up to the
/// 64th prime, 311). Halton points degrade in high dimensions long before that.
pub const HALTON_MAX_DIM: usize = 64;

/// The largest double below 1.
const ONE_MINUS_EPS: f64 = 1.0 - f64::EPSILON / 2.0;

#[derive(Clone, Debug)]
struct Dim {
    column: usize,
    base: u64,
    /// Digits used: the largest `n` with `base^n <= 2^53`, so that both the digit integer and
    /// `base^n` are exact doubles and their quotient is correctly rounded.
    digits: usize,
    /// `pow[n] = base^n`, `n = 0 ..= digits`.
    pow: Vec<u64>,
    /// `perm[p · base + digit]`: permuted digit at position `p`; empty when unscrambled.
    perm: Vec<u16>,
    /// `tail[n]`: integer value of the permuted zero digits at positions `n .. digits`, which is
    /// what the digits above an index's highest digit contribute.
    tail: Vec<u64>,
}

/// Halton low-discrepancy sequence over the free axes: the `d`-th free axis (in column order)
/// uses the radical inverse in the `d`-th prime (2, 3, 5, 7, …), computed directly from the
/// index.
///
/// `seed = None` gives the standard sequence, starting at index 0 with the origin (all
/// `lower`). `Some(seed)` applies random digit permutation scrambling: digit position `p` of
/// dimension `d` is mapped through its own random permutation of `0 .. base`, drawn from the
/// seed; the (infinitely many) leading zero digits of an index are permuted as well, so the
/// values are uniform at full precision. Both variants keep the stratification of the first
/// `base^k` points into the `base^k` intervals of width `base^-k`.
///
/// Radical inverses use the `n` lowest base-`b` digits of the index, with `b^n` the largest
/// power not above 2^53; `count` may not exceed the smallest such `b^n` of the free dimensions
/// (at least 2^53 / 311 ≈ 2.9·10^13), so that no point repeats.
#[derive(Clone, Debug)]
pub struct Halton {
    axes: Vec<Axis>,
    count: u64,
    seed: Option<u64>,
    dims: Vec<Dim>,
}

impl Halton {
    /// The first `count` points of the sequence over `axes`.
    ///
    /// Errors: no axes, non-finite bounds, `lower > upper`, `count == 0`, more than
    /// [`HALTON_MAX_DIM`] free axes.
    pub fn new(axes: Vec<Axis>, count: u64, seed: Option<u64>) -> Result<Self, SamplerError> {
        check_axes_and_count(&axes, count)?;
        let free: Vec<usize> = (0..axes.len()).filter(|&j| !axes[j].is_fixed()).collect();
        if free.len() > HALTON_MAX_DIM {
            return Err(SamplerError::invalid(
                "sampler.axes",
                format!("{} free columns", free.len()),
                format!("kind = \"halton\" supports at most {HALTON_MAX_DIM} free columns; fix some with `fixed` or use kind = \"random\""),
            ));
        }
        let key = seed.map(seed_key);
        let primes = first_primes(free.len());
        let dims: Vec<Dim> = free
            .iter()
            .zip(primes)
            .enumerate()
            .map(|(d, (&column, base))| Dim::new(column, base, key.map(|k| (k, d))))
            .collect();
        if let Some(dim) = dims.iter().find(|d| count > d.pow[d.digits]) {
            return Err(SamplerError::invalid(
                "sampler.count",
                count,
                format!(
                    "kind = \"halton\" repeats after {} points in base {}; use kind = \"random\"",
                    dim.pow[dim.digits], dim.base
                ),
            ));
        }
        Ok(Halton {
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

    #[inline]
    pub(crate) fn fill_unchecked(&self, index: u64, out: &mut [f64]) {
        for (a, o) in self.axes.iter().zip(out.iter_mut()) {
            if a.is_fixed() {
                *o = a.lower;
            }
        }
        for dim in &self.dims {
            out[dim.column] = self.axes[dim.column].at(dim.radical_inverse(index));
        }
    }
}

impl Dim {
    fn new(column: usize, base: u64, scramble: Option<(u64, usize)>) -> Self {
        let mut pow = vec![1u64];
        while pow[pow.len() - 1] * base <= 1 << 53 {
            pow.push(pow[pow.len() - 1] * base);
        }
        let digits = pow.len() - 1;
        let b = base as usize;
        let mut perm = Vec::new();
        if let Some((key, d)) = scramble {
            perm.reserve(digits * b);
            for p in 0..digits {
                let state = mix64(key ^ mix64(((d as u64) << 32 | p as u64) + 1));
                let start = perm.len();
                perm.extend(0..base as u16);
                // Fisher–Yates with a counter-based stream; the multiply-shift bias (< 2^-55)
                // is irrelevant here.
                for t in (1..b).rev() {
                    let r = ((stream(state, t as u64) as u128 * (t as u128 + 1)) >> 64) as usize;
                    perm.swap(start + t, start + r);
                }
            }
        }
        let mut tail = vec![0u64; digits + 1];
        if !perm.is_empty() {
            for n in (0..digits).rev() {
                tail[n] = tail[n + 1] + perm[n * b] as u64 * pow[digits - 1 - n];
            }
        }
        Dim {
            column,
            base,
            digits,
            pow,
            perm,
            tail,
        }
    }

    /// (Scrambled) radical inverse of `index` in `[0, 1)`.
    #[inline]
    fn radical_inverse(&self, mut index: u64) -> f64 {
        let b = self.base;
        let mut rev = 0u64;
        let mut n = 0;
        while index != 0 && n < self.digits {
            let next = index / b;
            let mut digit = index - next * b;
            if !self.perm.is_empty() {
                digit = self.perm[n * b as usize + digit as usize] as u64;
            }
            rev = rev * b + digit;
            index = next;
            n += 1;
        }
        // Digits above the index's highest one are zeros: shift them in at once.
        let full = rev * self.pow[self.digits - n] + self.tail[n];
        (full as f64 / self.pow[self.digits] as f64).min(ONE_MINUS_EPS)
    }
}

/// The first `n` primes.
fn first_primes(n: usize) -> Vec<u64> {
    let mut primes: Vec<u64> = Vec::with_capacity(n);
    let mut c = 2u64;
    while primes.len() < n {
        if primes
            .iter()
            .take_while(|&&p| p * p <= c)
            .all(|&p| !c.is_multiple_of(p))
        {
            primes.push(c);
        }
        c += 1;
    }
    primes
}
