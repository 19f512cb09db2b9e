//! Lane types for the Jacobi kernel: `f64` (one matrix) and fixed-width packs (one matrix per
//! lane, in lockstep).
//!
//! The kernel in `jacobi_kernel` is written once, generic over [`Lane`]. The scalar backend
//! instantiates it with `f64`; the batch with [`x86::Avx512x8`] / [`x86::Avx2x4`] (explicit
//! intrinsics) or, on any CPU, with the plain-array [`F64x4`]. All execute the same IEEE
//! operations in the same order (Rust never contracts `a * b + c` into an FMA on its own; the
//! kernel asks for fused ones explicitly with [`Lane::mul_add`], which every lane type computes
//! with one rounding), so every lane of a batch is bitwise identical to the scalar result for
//! that matrix. The SIMD entry points require FMA; without it (pre-2013 x86) `f64::mul_add`
//! falls back to a correctly rounded software routine: same bits, slower.
//!
//! The lane axis is the innermost, contiguous one. With plain arrays inside a
//! `#[target_feature]` function LLVM vectorised the kernel's short row loops instead (the
//! wrong axis, behind runtime alias checks; twice as slow), hence the intrinsic types.

use std::ops::{Add, Div, Mul, Sub};

/// Arithmetic the Jacobi kernel needs, lane-wise. Masks select per lane instead of branching.
pub(crate) trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// Per-lane boolean.
    type Mask: Copy;
    /// Number of matrices processed at once.
    const LANES: usize;

    fn splat(x: f64) -> Self;
    /// `self · b + c` with one rounding (fused multiply-add, in every lane type alike).
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `self · b − c` with one rounding.
    fn mul_sub(self, b: Self, c: Self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// Lane-wise maximum (operands are finite where it matters).
    fn max(self, o: Self) -> Self;
    /// `|self|` with the sign of `sign` (sign bit copied, so `-0.0` counts as negative).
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
    /// Loads `LANES` consecutive values.
    fn load(src: &[f64]) -> Self;
    /// Stores `LANES` consecutive values.
    fn store(self, dst: &mut [f64]);

    /// Lane 0 (the value itself for `f64`).
    fn lane0(self) -> f64;

    /// `2^-e` for `2^e ≤ self < 2^(e+1)` (exponent-field arithmetic; for a finite, normal,
    /// positive `self`, `self · pow2_recip()` lies in `[1, 2)`; `0` gives `2^1023`).
    fn pow2_recip(self) -> Self;

    /// Approximate Jacobi rotation for `τ`, `2γ` of moderate size (`|2γ|² ≥ 2^-100` where it
    /// matters), computed in `f32` (correctly rounded IEEE operations, so the same on every
    /// lane type): `(e/h, sign(τ)·2γ/h)` with `d = √(τ² + 4γ²)`, `e = d + |τ|`, `h = √(2de)`,
    /// converted back to `f64` (relative error a few `f32` ulps).
    fn rot_f32(tau: Self, g2: Self) -> (Self, Self);
}

/// Exponent bits of an `f64`.
const EXP_MASK: u64 = 0x7ff << 52;

/// Bits of `2^-e` from the bits of a value in `[2^e, 2^(e+1))`.
#[inline(always)]
fn pow2_recip_bits(bits: u64) -> u64 {
    (2046u64 << 52).wrapping_sub(bits & EXP_MASK)
}

/// [`Lane::rot_f32`] for one value: the reference operation sequence.
#[inline(always)]
fn rot_f32_scalar(tau: f64, g2: f64) -> (f64, f64) {
    let t = tau as f32;
    let g = g2 as f32;
    let d = (t * t + g * g).sqrt();
    let e = d + t.abs();
    let r = 1.0f32 / ((d + d) * e).sqrt();
    let sg = 1.0f32.copysign(t);
    ((e * r) as f64, (sg * g * r) as f64)
}

impl Lane for f64 {
    type Mask = bool;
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
    fn lane0(self) -> f64 {
        self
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
    fn pow2_recip(self) -> Self {
        f64::from_bits(pow2_recip_bits(self.to_bits()))
    }
    #[inline(always)]
    fn rot_f32(tau: Self, g2: Self) -> (Self, Self) {
        rot_f32_scalar(tau, g2)
    }
}

macro_rules! pack {
    ($name:ident, $mask:ident, $lanes:literal, $align:literal) => {
        #[doc = concat!($lanes, " f64 lanes, one matrix per lane.")]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #[repr(C, align($align))]
        pub(crate) struct $name(pub(crate) [f64; $lanes]);

        /// All-ones / all-zeros bit masks, so selects compile to and/andnot/or or blends.
        #[derive(Clone, Copy, Debug)]
        #[repr(C, align($align))]
        pub(crate) struct $mask([u64; $lanes]);

        impl $name {
            #[inline(always)]
            fn map2(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
                let mut r = [0.0; $lanes];
                for l in 0..$lanes {
                    r[l] = f(self.0[l], o.0[l]);
                }
                $name(r)
            }
            #[inline(always)]
            fn cmp(self, o: Self, f: impl Fn(f64, f64) -> bool) -> $mask {
                let mut r = [0u64; $lanes];
                for l in 0..$lanes {
                    r[l] = (f(self.0[l], o.0[l]) as u64).wrapping_neg();
                }
                $mask(r)
            }
        }

        impl Add for $name {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self.map2(o, |a, b| a + b)
            }
        }
        impl Sub for $name {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                self.map2(o, |a, b| a - b)
            }
        }
        impl Mul for $name {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                self.map2(o, |a, b| a * b)
            }
        }
        impl Div for $name {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                self.map2(o, |a, b| a / b)
            }
        }

        impl Lane for $name {
            type Mask = $mask;
            const LANES: usize = $lanes;

            #[inline(always)]
            fn splat(x: f64) -> Self {
                $name([x; $lanes])
            }
            #[inline(always)]
            fn mul_add(self, b: Self, c: Self) -> Self {
                let mut r = [0.0; $lanes];
                for l in 0..$lanes {
                    r[l] = f64::mul_add(self.0[l], b.0[l], c.0[l]);
                }
                $name(r)
            }
            #[inline(always)]
            fn mul_sub(self, b: Self, c: Self) -> Self {
                let mut r = [0.0; $lanes];
                for l in 0..$lanes {
                    r[l] = f64::mul_add(self.0[l], b.0[l], -c.0[l]);
                }
                $name(r)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                let mut r = self.0;
                for x in &mut r {
                    *x = x.sqrt();
                }
                $name(r)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                let mut r = self.0;
                for x in &mut r {
                    *x = f64::from_bits(x.to_bits() & !(1u64 << 63));
                }
                $name(r)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                self.map2(o, |a, b| if b > a { b } else { a })
            }
            #[inline(always)]
            fn copysign(self, sign: Self) -> Self {
                self.map2(sign, |a, s| {
                    f64::from_bits((a.to_bits() & !(1u64 << 63)) | (s.to_bits() & (1u64 << 63)))
                })
            }
            #[inline(always)]
            fn gt(self, o: Self) -> $mask {
                self.cmp(o, |a, b| a > b)
            }
            #[inline(always)]
            fn eq(self, o: Self) -> $mask {
                self.cmp(o, |a, b| a == b)
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                let mut r = [0.0; $lanes];
                for l in 0..$lanes {
                    r[l] =
                        f64::from_bits((a.0[l].to_bits() & m.0[l]) | (b.0[l].to_bits() & !m.0[l]));
                }
                $name(r)
            }
            #[inline(always)]
            fn mask_or(a: $mask, b: $mask) -> $mask {
                let mut r = a.0;
                for l in 0..$lanes {
                    r[l] |= b.0[l];
                }
                $mask(r)
            }
            #[inline(always)]
            fn mask_and(a: $mask, b: $mask) -> $mask {
                let mut r = a.0;
                for l in 0..$lanes {
                    r[l] &= b.0[l];
                }
                $mask(r)
            }
            #[inline(always)]
            fn mask_andnot(a: $mask, b: $mask) -> $mask {
                let mut r = a.0;
                for l in 0..$lanes {
                    r[l] &= !b.0[l];
                }
                $mask(r)
            }
            #[inline(always)]
            fn mask_none() -> $mask {
                $mask([0; $lanes])
            }
            #[inline(always)]
            fn any(m: $mask) -> bool {
                let mut acc = 0u64;
                for l in 0..$lanes {
                    acc |= m.0[l];
                }
                acc != 0
            }
            #[inline(always)]
            fn lane0(self) -> f64 {
                self.0[0]
            }
            #[inline(always)]
            fn load(src: &[f64]) -> Self {
                let mut r = [0.0; $lanes];
                r.copy_from_slice(&src[..$lanes]);
                $name(r)
            }
            #[inline(always)]
            fn store(self, dst: &mut [f64]) {
                dst[..$lanes].copy_from_slice(&self.0);
            }
            #[inline(always)]
            fn pow2_recip(self) -> Self {
                let mut r = self.0;
                for x in &mut r {
                    *x = f64::from_bits(pow2_recip_bits(x.to_bits()));
                }
                $name(r)
            }
            #[inline(always)]
            fn rot_f32(tau: Self, g2: Self) -> (Self, Self) {
                let (mut c, mut s) = ([0.0; $lanes], [0.0; $lanes]);
                for l in 0..$lanes {
                    (c[l], s[l]) = rot_f32_scalar(tau.0[l], g2.0[l]);
                }
                ($name(c), $name(s))
            }
        }
    };
}

pack!(F64x4, M64x4, 4, 32);
pack!(F64x8, M64x8, 8, 64);

/// Explicit-intrinsic packs for the `#[target_feature]` entry points of the batch kernel.
///
/// With plain arrays LLVM's loop vectoriser tried to vectorise the kernel's short row loops
/// (the wrong axis, behind runtime alias checks) instead of the lanes. It never vectorises
/// loops that already contain vector-typed operations, so with intrinsics every row loop stays
/// a loop of whole-lane instructions.
///
/// The methods are safe to call only where the CPU has the feature: these types are used
/// exclusively inside `batch::run_avx2` / `batch::run_avx512`, which the batch API enters after
/// run-time detection. Inlined there, the intrinsics are compiled for the caller's features.
#[cfg(target_arch = "x86_64")]
pub(crate) mod x86 {
    use super::Lane;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Sub};

    /// 4 lanes in one `ymm` register (AVX2).
    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub(crate) struct Avx2x4(__m256d);

    /// 8 lanes in one `zmm` register (AVX-512F).
    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub(crate) struct Avx512x8(__m512d);

    macro_rules! binop {
        ($ty:ident, $tr:ident, $f:ident, $intr:ident) => {
            impl $tr for $ty {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    // SAFETY: see the module documentation.
                    $ty(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    binop!(Avx2x4, Add, add, _mm256_add_pd);
    binop!(Avx2x4, Sub, sub, _mm256_sub_pd);
    binop!(Avx2x4, Mul, mul, _mm256_mul_pd);
    binop!(Avx2x4, Div, div, _mm256_div_pd);
    binop!(Avx512x8, Add, add, _mm512_add_pd);
    binop!(Avx512x8, Sub, sub, _mm512_sub_pd);
    binop!(Avx512x8, Mul, mul, _mm512_mul_pd);
    binop!(Avx512x8, Div, div, _mm512_div_pd);

    // SAFETY (all `unsafe` blocks below): see the module documentation; loads and stores are
    // bounds-checked by the slicing in front of them.
    impl Lane for Avx2x4 {
        type Mask = Avx2x4;
        const LANES: usize = 4;

        #[inline(always)]
        fn splat(x: f64) -> Self {
            Avx2x4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            Avx2x4(unsafe { _mm256_fmadd_pd(self.0, b.0, c.0) })
        }
        #[inline(always)]
        fn mul_sub(self, b: Self, c: Self) -> Self {
            Avx2x4(unsafe { _mm256_fmsub_pd(self.0, b.0, c.0) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx2x4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            Avx2x4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            // Picks `o` only where o > self, like the scalar version.
            Self::select(o.gt(self), o, self)
        }
        #[inline(always)]
        fn copysign(self, sign: Self) -> Self {
            unsafe {
                let m = _mm256_set1_pd(-0.0);
                Avx2x4(_mm256_or_pd(
                    _mm256_andnot_pd(m, self.0),
                    _mm256_and_pd(m, sign.0),
                ))
            }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Avx2x4(unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self {
            Avx2x4(unsafe { _mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn select(m: Self, a: Self, b: Self) -> Self {
            Avx2x4(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }
        #[inline(always)]
        fn mask_or(a: Self, b: Self) -> Self {
            Avx2x4(unsafe { _mm256_or_pd(a.0, b.0) })
        }
        #[inline(always)]
        fn mask_and(a: Self, b: Self) -> Self {
            Avx2x4(unsafe { _mm256_and_pd(a.0, b.0) })
        }
        #[inline(always)]
        fn mask_andnot(a: Self, b: Self) -> Self {
            // _mm256_andnot_pd(x, y) = !x & y.
            Avx2x4(unsafe { _mm256_andnot_pd(b.0, a.0) })
        }
        #[inline(always)]
        fn mask_none() -> Self {
            Avx2x4(unsafe { _mm256_setzero_pd() })
        }
        #[inline(always)]
        fn any(m: Self) -> bool {
            unsafe { _mm256_movemask_pd(m.0) != 0 }
        }
        #[inline(always)]
        fn lane0(self) -> f64 {
            unsafe { _mm256_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        fn load(src: &[f64]) -> Self {
            let src = &src[..4];
            Avx2x4(unsafe { _mm256_loadu_pd(src.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, dst: &mut [f64]) {
            let dst = &mut dst[..4];
            unsafe { _mm256_storeu_pd(dst.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn pow2_recip(self) -> Self {
            unsafe {
                let e = _mm256_and_si256(
                    _mm256_castpd_si256(self.0),
                    _mm256_set1_epi64x(super::EXP_MASK as i64),
                );
                let r = _mm256_sub_epi64(_mm256_set1_epi64x((2046u64 << 52) as i64), e);
                Avx2x4(_mm256_castsi256_pd(r))
            }
        }
        #[inline(always)]
        fn rot_f32(tau: Self, g2: Self) -> (Self, Self) {
            // The operations of `rot_f32_scalar`, in order, on 4 f32 lanes.
            unsafe {
                let t = _mm256_cvtpd_ps(tau.0);
                let g = _mm256_cvtpd_ps(g2.0);
                let sign = _mm_set1_ps(-0.0);
                let d = _mm_sqrt_ps(_mm_add_ps(_mm_mul_ps(t, t), _mm_mul_ps(g, g)));
                let e = _mm_add_ps(d, _mm_andnot_ps(sign, t));
                let r = _mm_div_ps(
                    _mm_set1_ps(1.0),
                    _mm_sqrt_ps(_mm_mul_ps(_mm_add_ps(d, d), e)),
                );
                let sg = _mm_or_ps(_mm_and_ps(sign, t), _mm_set1_ps(1.0));
                let c = _mm_mul_ps(e, r);
                let s = _mm_mul_ps(_mm_mul_ps(sg, g), r);
                (Avx2x4(_mm256_cvtps_pd(c)), Avx2x4(_mm256_cvtps_pd(s)))
            }
        }
    }

    impl Lane for Avx512x8 {
        type Mask = __mmask8;
        const LANES: usize = 8;

        #[inline(always)]
        fn splat(x: f64) -> Self {
            Avx512x8(unsafe { _mm512_set1_pd(x) })
        }
        #[inline(always)]
        fn mul_add(self, b: Self, c: Self) -> Self {
            Avx512x8(unsafe { _mm512_fmadd_pd(self.0, b.0, c.0) })
        }
        #[inline(always)]
        fn mul_sub(self, b: Self, c: Self) -> Self {
            Avx512x8(unsafe { _mm512_fmsub_pd(self.0, b.0, c.0) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx512x8(unsafe { _mm512_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            Avx512x8(unsafe { _mm512_abs_pd(self.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            Self::select(o.gt(self), o, self)
        }
        #[inline(always)]
        fn copysign(self, sign: Self) -> Self {
            unsafe {
                // avx512f has no floating-point and/or (that is avx512dq): use the integer ones.
                let m = _mm512_set1_epi64(i64::MIN);
                let a = _mm512_andnot_si512(m, _mm512_castpd_si512(self.0));
                let s = _mm512_and_si512(m, _mm512_castpd_si512(sign.0));
                Avx512x8(_mm512_castsi512_pd(_mm512_or_si512(a, s)))
            }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __mmask8 {
            unsafe { _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn select(m: __mmask8, a: Self, b: Self) -> Self {
            Avx512x8(unsafe { _mm512_mask_blend_pd(m, b.0, a.0) })
        }
        #[inline(always)]
        fn mask_or(a: __mmask8, b: __mmask8) -> __mmask8 {
            a | b
        }
        #[inline(always)]
        fn mask_and(a: __mmask8, b: __mmask8) -> __mmask8 {
            a & b
        }
        #[inline(always)]
        fn mask_andnot(a: __mmask8, b: __mmask8) -> __mmask8 {
            a & !b
        }
        #[inline(always)]
        fn mask_none() -> __mmask8 {
            0
        }
        #[inline(always)]
        fn any(m: __mmask8) -> bool {
            m != 0
        }
        #[inline(always)]
        fn lane0(self) -> f64 {
            unsafe { _mm512_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        fn load(src: &[f64]) -> Self {
            let src = &src[..8];
            Avx512x8(unsafe { _mm512_loadu_pd(src.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, dst: &mut [f64]) {
            let dst = &mut dst[..8];
            unsafe { _mm512_storeu_pd(dst.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn pow2_recip(self) -> Self {
            unsafe {
                let e = _mm512_and_si512(
                    _mm512_castpd_si512(self.0),
                    _mm512_set1_epi64(super::EXP_MASK as i64),
                );
                let r = _mm512_sub_epi64(_mm512_set1_epi64((2046u64 << 52) as i64), e);
                Avx512x8(_mm512_castsi512_pd(r))
            }
        }
        #[inline(always)]
        fn rot_f32(tau: Self, g2: Self) -> (Self, Self) {
            // The operations of `rot_f32_scalar`, in order, on 8 f32 lanes (AVX-512F implies
            // AVX, so the 256-bit single-precision instructions are available).
            unsafe {
                let t = _mm512_cvtpd_ps(tau.0);
                let g = _mm512_cvtpd_ps(g2.0);
                let sign = _mm256_set1_ps(-0.0);
                let d = _mm256_sqrt_ps(_mm256_add_ps(_mm256_mul_ps(t, t), _mm256_mul_ps(g, g)));
                let e = _mm256_add_ps(d, _mm256_andnot_ps(sign, t));
                let r = _mm256_div_ps(
                    _mm256_set1_ps(1.0),
                    _mm256_sqrt_ps(_mm256_mul_ps(_mm256_add_ps(d, d), e)),
                );
                let sg = _mm256_or_ps(_mm256_and_ps(sign, t), _mm256_set1_ps(1.0));
                let c = _mm256_mul_ps(e, r);
                let s = _mm256_mul_ps(_mm256_mul_ps(sg, g), r);
                (Avx512x8(_mm512_cvtps_pd(c)), Avx512x8(_mm512_cvtps_pd(s)))
            }
        }
    }
}
