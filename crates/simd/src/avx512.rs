//! The AVX-512 lane type, on `std::arch` (see the crate documentation for why not pulp's).
//!
//! The methods are sound to call only where the CPU has AVX-512 F + DQ and AVX2 + FMA: the
//! types are private and built only inside [`dispatch`], which `Arch` enters after run-time
//! detection. Inlined there, the intrinsics compile for the entry point's features.

#![cfg(target_arch = "x86_64")]
// SAFETY (every `unsafe` block in this file): see the module documentation; loads and stores
// are bounds-checked by the slicing in front of them.

use crate::lane::{view_as, Block, Lane, LaneF32, EXP_MASK};
use crate::Kernel;
use std::arch::x86_64::*;
use std::ops::{Add, Div, Mul, Sub};

/// Runs `kernel` with [`Avx512x8`] lanes, compiled for AVX-512.
///
/// # Safety
/// The CPU must have AVX-512 F and DQ and AVX2 + FMA.
#[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
pub(crate) unsafe fn dispatch<K: Kernel>(kernel: K) -> K::Output {
    kernel.run::<Avx512x8>()
}

/// 8 lanes in one `zmm` register.
#[derive(Clone, Copy, Debug)]
#[repr(transparent)]
pub(crate) struct Avx512x8(__m512d);

/// The same 8 lanes in single precision, in one `ymm` register.
#[derive(Clone, Copy, Debug)]
#[repr(transparent)]
pub(crate) struct Avx512F32(__m256);

macro_rules! binop {
    ($ty:ident, $tr:ident, $f:ident, $intr:ident) => {
        impl $tr for $ty {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                $ty(unsafe { $intr(self.0, o.0) })
            }
        }
    };
}
binop!(Avx512x8, Add, add, _mm512_add_pd);
binop!(Avx512x8, Sub, sub, _mm512_sub_pd);
binop!(Avx512x8, Mul, mul, _mm512_mul_pd);
binop!(Avx512x8, Div, div, _mm512_div_pd);
binop!(Avx512F32, Add, add, _mm256_add_ps);
binop!(Avx512F32, Sub, sub, _mm256_sub_ps);
binop!(Avx512F32, Mul, mul, _mm256_mul_ps);
binop!(Avx512F32, Div, div, _mm256_div_ps);

impl Lane for Avx512x8 {
    type Mask = __mmask8;
    type F32 = Avx512F32;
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
    fn lane0(self) -> f64 {
        unsafe { _mm512_cvtsd_f64(self.0) }
    }
    #[inline(always)]
    fn pow2_recip(self) -> Self {
        unsafe {
            let e = _mm512_and_si512(
                _mm512_castpd_si512(self.0),
                _mm512_set1_epi64(EXP_MASK as i64),
            );
            let r = _mm512_sub_epi64(_mm512_set1_epi64((2046u64 << 52) as i64), e);
            Avx512x8(_mm512_castsi512_pd(r))
        }
    }
    #[inline(always)]
    fn to_f32(self) -> Avx512F32 {
        Avx512F32(unsafe { _mm512_cvtpd_ps(self.0) })
    }
    #[inline(always)]
    fn from_f32(x: Avx512F32) -> Self {
        Avx512x8(unsafe { _mm512_cvtps_pd(x.0) })
    }
    #[inline(always)]
    fn view(blocks: &mut [Block]) -> &mut [Self] {
        unsafe { view_as(blocks) }
    }
}

impl LaneF32 for Avx512F32 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        Avx512F32(unsafe { _mm256_set1_ps(x) })
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Avx512F32(unsafe { _mm256_sqrt_ps(self.0) })
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Avx512F32(unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0) })
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        unsafe {
            let m = _mm256_set1_ps(-0.0);
            Avx512F32(_mm256_or_ps(
                _mm256_andnot_ps(m, self.0),
                _mm256_and_ps(m, sign.0),
            ))
        }
    }
}
