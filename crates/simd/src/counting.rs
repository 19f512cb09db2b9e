//! A lane type that counts floating-point operations: 8 plain lanes, like the portable path,
//! with a per-thread tally of the `f64` flops its vector operations stand for (a fused
//! multiply-add counts 2 per lane, add, subtract, multiply, divide and square root 1; selects,
//! masks, loads and stores 0; the `f32` side is tallied apart). Run a kernel on it once to
//! learn its exact work per call, masked-off lanes included, as the vector paths execute it.

use crate::lane::{view_as, Block, Lane, LaneF32, EXP_MASK};
use std::cell::Cell;
use std::ops::{Add, Div, Mul, Sub};

thread_local! {
    static F64_FLOPS: Cell<u64> = const { Cell::new(0) };
    static F32_FLOPS: Cell<u64> = const { Cell::new(0) };
}

fn tally(c: &'static std::thread::LocalKey<Cell<u64>>, per_lane: u64) {
    c.with(|c| c.set(c.get() + 8 * per_lane));
}

/// 8 `f64` lanes that tally their flops on this thread ([`Counting::take`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Counting([f64; 8]);

/// [`Counting`]'s single-precision side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CountingF32([f32; 8]);

impl Counting {
    /// `(f64 flops, f32 flops)` tallied on this thread since the last call, and resets them.
    pub fn take() -> (u64, u64) {
        (
            F64_FLOPS.with(|c| c.replace(0)),
            F32_FLOPS.with(|c| c.replace(0)),
        )
    }
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Counting(std::array::from_fn(|l| f(self.0[l], o.0[l])))
    }
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Counting(std::array::from_fn(|l| f(self.0[l])))
    }
}

macro_rules! op {
    ($ty:ident, $tr:ident, $f:ident, $op:tt, $counter:ident) => {
        impl $tr for $ty {
            type Output = Self;
            fn $f(self, o: Self) -> Self {
                tally(&$counter, 1);
                $ty(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
op!(Counting, Add, add, +, F64_FLOPS);
op!(Counting, Sub, sub, -, F64_FLOPS);
op!(Counting, Mul, mul, *, F64_FLOPS);
op!(Counting, Div, div, /, F64_FLOPS);
op!(CountingF32, Add, add, +, F32_FLOPS);
op!(CountingF32, Sub, sub, -, F32_FLOPS);
op!(CountingF32, Mul, mul, *, F32_FLOPS);
op!(CountingF32, Div, div, /, F32_FLOPS);

impl Lane for Counting {
    type Mask = [bool; 8];
    type F32 = CountingF32;
    const LANES: usize = 8;

    fn splat(x: f64) -> Self {
        Counting([x; 8])
    }
    fn mul_add(self, b: Self, c: Self) -> Self {
        tally(&F64_FLOPS, 2);
        Counting(std::array::from_fn(|l| self.0[l].mul_add(b.0[l], c.0[l])))
    }
    fn mul_sub(self, b: Self, c: Self) -> Self {
        tally(&F64_FLOPS, 2);
        Counting(std::array::from_fn(|l| self.0[l].mul_add(b.0[l], -c.0[l])))
    }
    fn sqrt(self) -> Self {
        tally(&F64_FLOPS, 1);
        self.map(f64::sqrt)
    }
    fn abs(self) -> Self {
        self.map(f64::abs)
    }
    fn max(self, o: Self) -> Self {
        self.zip(o, |a, b| if b > a { b } else { a })
    }
    fn copysign(self, sign: Self) -> Self {
        self.zip(sign, f64::copysign)
    }
    fn gt(self, o: Self) -> [bool; 8] {
        std::array::from_fn(|l| self.0[l] > o.0[l])
    }
    fn eq(self, o: Self) -> [bool; 8] {
        std::array::from_fn(|l| self.0[l] == o.0[l])
    }
    fn select(m: [bool; 8], a: Self, b: Self) -> Self {
        Counting(std::array::from_fn(|l| if m[l] { a.0[l] } else { b.0[l] }))
    }
    fn mask_or(a: [bool; 8], b: [bool; 8]) -> [bool; 8] {
        std::array::from_fn(|l| a[l] | b[l])
    }
    fn mask_and(a: [bool; 8], b: [bool; 8]) -> [bool; 8] {
        std::array::from_fn(|l| a[l] & b[l])
    }
    fn mask_andnot(a: [bool; 8], b: [bool; 8]) -> [bool; 8] {
        std::array::from_fn(|l| a[l] & !b[l])
    }
    fn mask_none() -> [bool; 8] {
        [false; 8]
    }
    fn any(m: [bool; 8]) -> bool {
        m.contains(&true)
    }
    fn load(src: &[f64]) -> Self {
        Counting(src[..8].try_into().unwrap())
    }
    fn store(self, dst: &mut [f64]) {
        dst[..8].copy_from_slice(&self.0);
    }
    fn lane0(self) -> f64 {
        self.0[0]
    }
    fn pow2_recip(self) -> Self {
        self.map(|x| f64::from_bits((2046u64 << 52).wrapping_sub(x.to_bits() & EXP_MASK)))
    }
    fn to_f32(self) -> CountingF32 {
        CountingF32(std::array::from_fn(|l| self.0[l] as f32))
    }
    fn from_f32(x: CountingF32) -> Self {
        Counting(std::array::from_fn(|l| x.0[l] as f64))
    }
    fn view(blocks: &mut [Block]) -> &mut [Self] {
        // SAFETY: 8 f64 (`repr(C)`): 64 bytes, any bits valid.
        unsafe { view_as(blocks) }
    }
}

impl LaneF32 for CountingF32 {
    fn splat(x: f32) -> Self {
        CountingF32([x; 8])
    }
    fn sqrt(self) -> Self {
        tally(&F32_FLOPS, 1);
        CountingF32(self.0.map(f32::sqrt))
    }
    fn abs(self) -> Self {
        CountingF32(self.0.map(f32::abs))
    }
    fn copysign(self, sign: Self) -> Self {
        CountingF32(std::array::from_fn(|l| self.0[l].copysign(sign.0[l])))
    }
}
