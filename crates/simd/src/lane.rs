//! The lane traits and their one-lane instances (`f64`, `f32`): the reference operation
//! sequences every vector lane type reproduces bit for bit.

use std::ops::{Add, Div, Mul, Sub};

/// Lane-wise `f64` arithmetic. Masks select per lane instead of branching.
pub trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// Per-lane boolean.
    type Mask: Copy;
    /// The same lanes in single precision.
    type F32: LaneF32;
    /// Number of lanes.
    const LANES: usize;

    fn splat(x: f64) -> Self;
    /// `self · b + c` with one rounding.
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `self · b − c` with one rounding.
    fn mul_sub(self, b: Self, c: Self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// `o` where `o > self`, else `self` (so a NaN `o` gives `self`).
    fn max(self, o: Self) -> Self;
    /// `|self|` with the sign bit of `sign` (so `-0.0` counts as negative).
    fn copysign(self, sign: Self) -> Self;
    fn gt(self, o: Self) -> Self::Mask;
    fn eq(self, o: Self) -> Self::Mask;
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    fn mask_or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn mask_and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `a & !b`.
    fn mask_andnot(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn mask_none() -> Self::Mask;
    fn any(m: Self::Mask) -> bool;
    /// Loads `LANES` consecutive values (panics if `src` is shorter).
    fn load(src: &[f64]) -> Self;
    /// Stores `LANES` consecutive values (panics if `dst` is shorter).
    fn store(self, dst: &mut [f64]);
    /// Lane 0.
    fn lane0(self) -> f64;
    /// `2^-e` for `2^e ≤ self < 2^(e+1)` (exponent-field arithmetic; for a finite, normal,
    /// positive `self`, `self · pow2_recip()` lies in `[1, 2)`; `0` gives `2^1023`).
    fn pow2_recip(self) -> Self;
    /// Rounds every lane to `f32` (to nearest).
    fn to_f32(self) -> Self::F32;
    /// Widens every lane from `f32` (exact).
    fn from_f32(x: Self::F32) -> Self;
    /// `blocks` as values of this type (`8 / LANES` per block): storage for kernels that keep
    /// lane vectors in memory allocated outside the dispatch.
    fn view(blocks: &mut [Block]) -> &mut [Self];
}

/// 8 `f64`, aligned for every lane type: storage that [`Lane::view`] reinterprets.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
pub struct Block(pub [f64; 8]);

/// Lane-wise `f32` arithmetic, for the parts of a kernel that need only single precision.
pub trait LaneF32:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    fn splat(x: f32) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// `|self|` with the sign bit of `sign`.
    fn copysign(self, sign: Self) -> Self;
}

/// Exponent bits of an `f64`.
pub(crate) const EXP_MASK: u64 = 0x7ff << 52;

/// Bits of `2^-e` from the bits of a value in `[2^e, 2^(e+1))`.
#[inline(always)]
pub(crate) fn pow2_recip_bits(bits: u64) -> u64 {
    (2046u64 << 52).wrapping_sub(bits & EXP_MASK)
}

impl Lane for f64 {
    type Mask = bool;
    type F32 = f32;
    const LANES: usize = 1;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn mul_add(self, b: Self, c: Self) -> Self {
        f64::mul_add(self, b, c)
    }
    #[inline(always)]
    fn mul_sub(self, b: Self, c: Self) -> Self {
        f64::mul_add(self, b, -c)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        if o > self {
            o
        } else {
            self
        }
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        f64::copysign(self, sign)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn mask_or(a: bool, b: bool) -> bool {
        a | b
    }
    #[inline(always)]
    fn mask_and(a: bool, b: bool) -> bool {
        a & b
    }
    #[inline(always)]
    fn mask_andnot(a: bool, b: bool) -> bool {
        a & !b
    }
    #[inline(always)]
    fn mask_none() -> bool {
        false
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn load(src: &[f64]) -> Self {
        src[0]
    }
    #[inline(always)]
    fn store(self, dst: &mut [f64]) {
        dst[0] = self;
    }
    #[inline(always)]
    fn lane0(self) -> f64 {
        self
    }
    #[inline(always)]
    fn pow2_recip(self) -> Self {
        f64::from_bits(pow2_recip_bits(self.to_bits()))
    }
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline(always)]
    fn from_f32(x: f32) -> Self {
        x as f64
    }
    #[inline(always)]
    fn view(blocks: &mut [Block]) -> &mut [Self] {
        // SAFETY: `Block` is `repr(C)` around `[f64; 8]`: 64 bytes, no padding.
        unsafe {
            std::slice::from_raw_parts_mut(blocks.as_mut_ptr().cast::<f64>(), blocks.len() * 8)
        }
    }
}

/// [`Lane::view`] for a 64-byte, at most 64-aligned lane type whose every bit pattern is valid.
///
/// # Safety
/// `T` must be 64 bytes of plain floating-point data (any bits valid), alignment ≤ 64.
#[inline(always)]
pub(crate) unsafe fn view_as<T>(blocks: &mut [Block]) -> &mut [T] {
    const { assert!(size_of::<T>() == 64 && align_of::<T>() <= 64) };
    // SAFETY: the caller's contract, with size and alignment checked above.
    unsafe { std::slice::from_raw_parts_mut(blocks.as_mut_ptr().cast::<T>(), blocks.len()) }
}

impl LaneF32 for f32 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32::abs(self)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        f32::copysign(self, sign)
    }
}
