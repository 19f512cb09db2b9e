//! The pulp-backed lane types: 8 `f64` lanes in `K` registers of a pulp instruction set.
//!
//! One definition (the `pack!` macro) for every instruction set; only the f64 ↔ f32
//! conversions and the "any lane set" test are written per set. The types are private to this
//! crate and built only inside [`crate::Arch::dispatch`], which is what makes summoning the
//! pulp token in every operation sound.

#![allow(clippy::needless_range_loop)]

use crate::lane::{view_as, Block, Lane, LaneF32, EXP_MASK};
use pulp::Simd;
use std::ops::{Add, Div, Mul, Sub};

const SIGN: u64 = 1 << 63;

macro_rules! pack {
    (
        $(#[$doc:meta])*
        $name:ident, $mask:ident, $f32:ident, $simd:ty, k = $k:literal, w = $w:literal,
        kf = $kf:literal,
        token = $token:expr,
        to_f32 = |$ts:ident, $tx:ident| $to:block,
        from_f32 = |$fs:ident, $fx:ident| $from:block,
        any = |$as:ident, $am:ident| $any:block $(,)?
    ) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug)]
        pub(crate) struct $name([<$simd as Simd>::f64s; $k]);

        #[derive(Clone, Copy, Debug)]
        pub(crate) struct $mask([<$simd as Simd>::m64s; $k]);

        /// Single-precision counterpart: the same 8 lanes in `kf` registers.
        #[derive(Clone, Copy, Debug)]
        pub(crate) struct $f32([<$simd as Simd>::f32s; $kf]);

        impl $name {
            #[inline(always)]
            #[allow(unused_unsafe)]
            fn token() -> $simd {
                // SAFETY: values of this type exist only inside `Arch::dispatch` for this
                // instruction set, which `Arch` guarantees the CPU has.
                unsafe { $token }
            }
            #[inline(always)]
            fn zip(
                self,
                o: Self,
                f: impl Fn(
                    $simd,
                    <$simd as Simd>::f64s,
                    <$simd as Simd>::f64s,
                ) -> <$simd as Simd>::f64s,
            ) -> Self {
                let s = Self::token();
                let mut r = self.0;
                for k in 0..$k {
                    r[k] = f(s, self.0[k], o.0[k]);
                }
                $name(r)
            }
            #[inline(always)]
            fn map(
                self,
                f: impl Fn($simd, <$simd as Simd>::f64s) -> <$simd as Simd>::f64s,
            ) -> Self {
                let s = Self::token();
                let mut r = self.0;
                for k in 0..$k {
                    r[k] = f(s, self.0[k]);
                }
                $name(r)
            }
            #[inline(always)]
            fn cmp(
                self,
                o: Self,
                f: impl Fn(
                    $simd,
                    <$simd as Simd>::f64s,
                    <$simd as Simd>::f64s,
                ) -> <$simd as Simd>::m64s,
            ) -> $mask {
                let s = Self::token();
                let mut r = [s.greater_than_f64s(self.0[0], self.0[0]); $k];
                for k in 0..$k {
                    r[k] = f(s, self.0[k], o.0[k]);
                }
                $mask(r)
            }
            #[inline(always)]
            fn mask_zip(
                a: $mask,
                b: $mask,
                f: impl Fn(
                    $simd,
                    <$simd as Simd>::m64s,
                    <$simd as Simd>::m64s,
                ) -> <$simd as Simd>::m64s,
            ) -> $mask {
                let s = Self::token();
                let mut r = a.0;
                for k in 0..$k {
                    r[k] = f(s, a.0[k], b.0[k]);
                }
                $mask(r)
            }
        }

        impl Add for $name {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.add_f64s(a, b))
            }
        }
        impl Sub for $name {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.sub_f64s(a, b))
            }
        }
        impl Mul for $name {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.mul_f64s(a, b))
            }
        }
        impl Div for $name {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.div_f64s(a, b))
            }
        }

        impl Lane for $name {
            type Mask = $mask;
            type F32 = $f32;
            const LANES: usize = 8;

            #[inline(always)]
            fn splat(x: f64) -> Self {
                $name([Self::token().splat_f64s(x); $k])
            }
            #[inline(always)]
            fn mul_add(self, b: Self, c: Self) -> Self {
                let s = Self::token();
                let mut r = self.0;
                for k in 0..$k {
                    r[k] = s.mul_add_f64s(self.0[k], b.0[k], c.0[k]);
                }
                $name(r)
            }
            #[inline(always)]
            fn mul_sub(self, b: Self, c: Self) -> Self {
                // a·b + (−c) is a·b − c exactly, then one rounding.
                let s = Self::token();
                let mut r = self.0;
                for k in 0..$k {
                    r[k] = s.mul_add_f64s(self.0[k], b.0[k], s.neg_f64s(c.0[k]));
                }
                $name(r)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                self.map(|s, a| s.sqrt_f64s(a))
            }
            #[inline(always)]
            fn abs(self) -> Self {
                self.map(|s, a| {
                    s.transmute_f64s_u64s(s.and_u64s(s.transmute_u64s_f64s(a), s.splat_u64s(!SIGN)))
                })
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                Self::select(o.gt(self), o, self)
            }
            #[inline(always)]
            fn copysign(self, sign: Self) -> Self {
                self.zip(sign, |s, a, g| {
                    let a = s.and_u64s(s.transmute_u64s_f64s(a), s.splat_u64s(!SIGN));
                    let g = s.and_u64s(s.transmute_u64s_f64s(g), s.splat_u64s(SIGN));
                    s.transmute_f64s_u64s(s.or_u64s(a, g))
                })
            }
            #[inline(always)]
            fn gt(self, o: Self) -> $mask {
                self.cmp(o, |s, a, b| s.greater_than_f64s(a, b))
            }
            #[inline(always)]
            fn eq(self, o: Self) -> $mask {
                self.cmp(o, |s, a, b| s.equal_f64s(a, b))
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                let s = Self::token();
                let mut r = a.0;
                for k in 0..$k {
                    r[k] = s.select_f64s(m.0[k], a.0[k], b.0[k]);
                }
                $name(r)
            }
            #[inline(always)]
            fn mask_or(a: $mask, b: $mask) -> $mask {
                Self::mask_zip(a, b, |s, x, y| s.or_m64s(x, y))
            }
            #[inline(always)]
            fn mask_and(a: $mask, b: $mask) -> $mask {
                Self::mask_zip(a, b, |s, x, y| s.and_m64s(x, y))
            }
            #[inline(always)]
            fn mask_andnot(a: $mask, b: $mask) -> $mask {
                // No closure here: LLVM left this one out of line, compiled without the
                // instruction set's features (every intrinsic in it a call).
                let s = Self::token();
                let mut r = a.0;
                for k in 0..$k {
                    r[k] = s.and_m64s(a.0[k], s.not_m64s(b.0[k]));
                }
                $mask(r)
            }
            #[inline(always)]
            fn mask_none() -> $mask {
                let s = Self::token();
                let z = s.splat_f64s(0.0);
                $mask([s.greater_than_f64s(z, z); $k])
            }
            #[inline(always)]
            fn any(m: $mask) -> bool {
                let $as = Self::token();
                let mut $am = m.0[0];
                for k in 1..$k {
                    $am = $as.or_m64s($am, m.0[k]);
                }
                $any
            }
            #[inline(always)]
            fn load(src: &[f64]) -> Self {
                let src = &src[..8];
                let s = Self::token();
                let mut r = [s.splat_f64s(0.0); $k];
                for k in 0..$k {
                    let a: [f64; $w] = src[k * $w..k * $w + $w].try_into().unwrap();
                    r[k] = pulp::cast(a);
                }
                $name(r)
            }
            #[inline(always)]
            fn store(self, dst: &mut [f64]) {
                let dst = &mut dst[..8];
                for k in 0..$k {
                    let a: [f64; $w] = pulp::cast(self.0[k]);
                    dst[k * $w..k * $w + $w].copy_from_slice(&a);
                }
            }
            #[inline(always)]
            fn lane0(self) -> f64 {
                let a: [f64; $w] = pulp::cast(self.0[0]);
                a[0]
            }
            #[inline(always)]
            fn pow2_recip(self) -> Self {
                self.map(|s, a| {
                    let e = s.and_u64s(s.transmute_u64s_f64s(a), s.splat_u64s(EXP_MASK));
                    s.transmute_f64s_u64s(s.sub_u64s(s.splat_u64s(2046u64 << 52), e))
                })
            }
            #[inline(always)]
            fn to_f32(self) -> $f32 {
                let $ts = Self::token();
                let $tx = self.0;
                $f32($to)
            }
            #[inline(always)]
            fn from_f32(x: $f32) -> Self {
                let $fs = Self::token();
                let $fx = x.0;
                $name($from)
            }
            #[inline(always)]
            fn view(blocks: &mut [Block]) -> &mut [Self] {
                // SAFETY: 8 f64 in registers of plain floats: 64 bytes, any bits valid.
                unsafe { view_as(blocks) }
            }
        }

        impl $f32 {
            #[inline(always)]
            fn zip(
                self,
                o: Self,
                f: impl Fn(
                    $simd,
                    <$simd as Simd>::f32s,
                    <$simd as Simd>::f32s,
                ) -> <$simd as Simd>::f32s,
            ) -> Self {
                let s = $name::token();
                let mut r = self.0;
                for k in 0..$kf {
                    r[k] = f(s, self.0[k], o.0[k]);
                }
                $f32(r)
            }
        }
        impl Add for $f32 {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.add_f32s(a, b))
            }
        }
        impl Sub for $f32 {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.sub_f32s(a, b))
            }
        }
        impl Mul for $f32 {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.mul_f32s(a, b))
            }
        }
        impl Div for $f32 {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                self.zip(o, |s, a, b| s.div_f32s(a, b))
            }
        }
        impl LaneF32 for $f32 {
            #[inline(always)]
            fn splat(x: f32) -> Self {
                $f32([$name::token().splat_f32s(x); $kf])
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                let s = $name::token();
                let mut r = self.0;
                for k in 0..$kf {
                    r[k] = s.sqrt_f32s(self.0[k]);
                }
                $f32(r)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                let s = $name::token();
                let mut r = self.0;
                for k in 0..$kf {
                    let b = s.and_u32s(s.transmute_u32s_f32s(self.0[k]), s.splat_u32s(!(1 << 31)));
                    r[k] = s.transmute_f32s_u32s(b);
                }
                $f32(r)
            }
            #[inline(always)]
            fn copysign(self, sign: Self) -> Self {
                self.zip(sign, |s, a, g| {
                    let a = s.and_u32s(s.transmute_u32s_f32s(a), s.splat_u32s(!(1 << 31)));
                    let g = s.and_u32s(s.transmute_u32s_f32s(g), s.splat_u32s(1 << 31));
                    s.transmute_f32s_u32s(s.or_u32s(a, g))
                })
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
pack!(
    /// 8 lanes in two `ymm` registers (AVX2 + FMA).
    Avx2x8, Avx2Mask, Avx2F32, pulp::x86::V3, k = 2, w = 4, kf = 1,
    token = pulp::x86::V3::new_unchecked(),
    to_f32 = |s, x| {
        let lo: std::arch::x86_64::__m256d = pulp::cast(x[0]);
        let hi: std::arch::x86_64::__m256d = pulp::cast(x[1]);
        let lo = s.avx._mm256_cvtpd_ps(lo);
        let hi = s.avx._mm256_cvtpd_ps(hi);
        [pulp::cast(s.avx._mm256_set_m128(hi, lo))]
    },
    from_f32 = |s, x| {
        let f: std::arch::x86_64::__m256 = pulp::cast(x[0]);
        let lo = s.avx._mm256_cvtps_pd(s.avx._mm256_castps256_ps128(f));
        let hi = s.avx._mm256_cvtps_pd(s.avx._mm256_extractf128_ps::<1>(f));
        [pulp::cast(lo), pulp::cast(hi)]
    },
    any = |s, m| { s.avx._mm256_movemask_pd(pulp::cast(m)) != 0 },
);

#[cfg(target_arch = "aarch64")]
pack!(
    /// 8 lanes in four `q` registers (aarch64 Advanced SIMD).
    Neon8, NeonMask, NeonF32, pulp::aarch64::Neon, k = 4, w = 2, kf = 2,
    token = pulp::aarch64::Neon::new_unchecked(),
    to_f32 = |s, x| {
        let mut r = [s.splat_f32s(0.0); 2];
        for (j, r) in r.iter_mut().enumerate() {
            let lo = s.neon.vcvt_f32_f64(pulp::cast(x[2 * j]));
            *r = pulp::cast(s.neon.vcvt_high_f32_f64(lo, pulp::cast(x[2 * j + 1])));
        }
        r
    },
    from_f32 = |s, x| {
        let mut r = [s.splat_f64s(0.0); 4];
        for j in 0..2 {
            let f: std::arch::aarch64::float32x4_t = pulp::cast(x[j]);
            r[2 * j] = pulp::cast(s.neon.vcvt_f64_f32(s.neon.vget_low_f32(f)));
            r[2 * j + 1] = pulp::cast(s.neon.vcvt_high_f64_f32(f));
        }
        r
    },
    any = |s, m| {
        let m: [u64; 2] = pulp::cast(m);
        (m[0] | m[1]) != 0
    },
);

pack!(
    /// 8 lanes as plain values (any CPU).
    Portable8, PortableMask, PortableF32, pulp::Scalar, k = 8, w = 1, kf = 8,
    token = pulp::Scalar::new(),
    to_f32 = |_s, x| {
        let mut r = [0.0f32; 8];
        for k in 0..8 {
            r[k] = x[k] as f32;
        }
        r
    },
    from_f32 = |_s, x| {
        let mut r = [0.0f64; 8];
        for k in 0..8 {
            r[k] = x[k] as f64;
        }
        r
    },
    any = |_s, m| { m },
);
