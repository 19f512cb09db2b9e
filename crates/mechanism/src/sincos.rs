//! sin and cos of several joint angles at once, element-wise so LLVM vectorises across them.
//!
//! libm's `sin_cos` is an opaque call per angle (≈ 17 ns each here: six of them were two
//! thirds of a UR5's forward kinematics) that also clobbers every vector register. This is the
//! fdlibm / musl algorithm without its branches: reduction by π/2 in three 33-bit parts
//! (Cody–Waite; exact products for |n| < 2^20) to a double-double, then the `__kernel_sin` / `__kernel_cos`
//! minimax polynomials on [−π/4, π/4] (< 1 ulp). Angles beyond [`REDUCED_MAX`] and non-finite
//! ones go to libm. No FMA, so results are the same on every x86-64 CPU.

use wsmap_simd::Arch;

/// Largest |x| reduced here (|n| = |x|·2/π stays far below 2^20); larger angles use libm.
pub const REDUCED_MAX: f64 = 1.0e5;

const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// π/2 in three parts of 33, 33 and 53 bits (fdlibm's `pio2_1`, `pio2_2`, `pio2_3`).
const PIO2_1: f64 = 1.570_796_326_734_125_6;
const PIO2_2: f64 = 6.077_100_506_303_966e-11;
const PIO2_3: f64 = 2.022_266_248_711_166_5e-21;
/// 1.5·2^52: adding and subtracting it rounds to the nearest integer (ties to even), and the
/// sum's low mantissa bits are that integer modulo 2^51.
const ROUND: f64 = 6_755_399_441_055_744.0;

const S1: f64 = -1.666_666_666_666_663_2e-1;
const S2: f64 = 8.333_333_333_322_49e-3;
const S3: f64 = -1.984_126_982_985_795e-4;
const S4: f64 = 2.755_731_370_707_006_8e-6;
const S5: f64 = -2.505_076_025_340_686_3e-8;
const S6: f64 = 1.589_690_995_211_55e-10;

// fdlibm's decimal spellings, kept digit for digit.
#[allow(clippy::excessive_precision)]
const C1: f64 = 4.166_666_666_666_660_2e-2;
const C2: f64 = -1.388_888_888_887_411e-3;
const C3: f64 = 2.480_158_728_947_673e-5;
const C4: f64 = -2.755_731_435_139_066_3e-7;
const C5: f64 = 2.087_572_321_298_175e-9;
const C6: f64 = -1.135_964_755_778_819_5e-11;

/// `(sin x_i, cos x_i)` for every lane, compiled for the CPU's widest vectors (the same IEEE
/// operations, so the same bits, on every instruction set).
#[inline]
pub fn sin_cos<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    sin_cos_on(Arch::detect(), x)
}

/// [`sin_cos`] on `arch`.
#[inline]
pub fn sin_cos_on<const N: usize>(arch: Arch, x: &[f64; N]) -> ([f64; N], [f64; N]) {
    arch.vectorize(
        #[inline(always)]
        || sin_cos_lanes(x),
    )
}

#[inline(always)]
pub(crate) fn sin_cos_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    let (mut s, mut c) = sin_cos_reduced_lanes(x);
    for i in 0..N {
        if needs_libm(x[i]) {
            (s[i], c[i]) = x[i].sin_cos();
        }
    }
    (s, c)
}

/// Whether [`sin_cos`] hands `x` to libm.
#[inline(always)]
pub(crate) fn needs_libm(x: f64) -> bool {
    x.is_nan() || x.abs() > REDUCED_MAX
}

/// [`sin_cos_lanes`] for lanes that all pass `!needs_libm` (other lanes get garbage): no
/// calls, so callers keep their vector registers across it.
#[inline(always)]
pub(crate) fn sin_cos_reduced_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    let mut quadrant = [0u64; N];
    for i in 0..N {
        // Lanes out of range compute garbage here (clamped to stay finite) and are redone below.
        let xi = x[i].clamp(-REDUCED_MAX, REDUCED_MAX);
        let shifted = xi * INV_PIO2 + ROUND;
        quadrant[i] = shifted.to_bits();
        let n = shifted - ROUND;
        // r + y = x − n·π/2 as a double-double: x − n·p1, n·p2 and n·p3 are exact, the
        // subtraction of n·p2 is made exact by TwoSum, and p3's tail (< 1e-26 here) is dropped.
        let t = xi - n * PIO2_1;
        let w = -(n * PIO2_2);
        let r0 = t + w;
        let bb = r0 - t;
        let e = (t - (r0 - bb)) + (w - bb);
        let tail = e - n * PIO2_3;
        let r = r0 + tail;
        let y = (r0 - r) + tail;
        // fdlibm's __kernel_sin(r, y) and __kernel_cos(r, y).
        let z = r * r;
        let v = z * r;
        let w2 = z * z;
        // Estrin rather than fdlibm's Horner: one short dependency chain per lane matters more
        // than the operation count here (a single vector is latency-bound).
        let ps = (S2 + z * S3) + w2 * ((S4 + z * S5) + w2 * S6);
        let sin_r = r - ((z * (0.5 * y - v * ps) - y) - v * S1);
        let pc = z * (C1 + z * (C2 + z * C3)) + w2 * w2 * (C4 + z * (C5 + z * C6));
        let hz = 0.5 * z;
        let one_minus = 1.0 - hz;
        let cos_r = one_minus + (((1.0 - one_minus) - hz) + (z * pc - r * y));
        // Quadrant k = n mod 4: sin x = (s, c, −s, −c)[k], cos x = (c, −s, −c, s)[k].
        let k = quadrant[i] & 3;
        let (a, b) = if k & 1 == 0 {
            (sin_r, cos_r)
        } else {
            (cos_r, sin_r)
        };
        s[i] = if k & 2 == 0 { a } else { -a };
        c[i] = if (k + 1) & 2 == 0 { b } else { -b };
    }
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Error against libm in units of the last place of libm's value, with an absolute floor
    /// of 2^-70 (rotation entries are compared with 1, so smaller differences are invisible).
    fn ulps(got: f64, want: f64) -> f64 {
        let d = (got - want).abs();
        if d <= 2f64.powi(-70) {
            return 0.0;
        }
        let ulp = f64::from_bits(want.abs().to_bits() + 1) - want.abs();
        d / ulp
    }

    fn check(xs: &[f64]) -> f64 {
        let mut worst = 0.0f64;
        for chunk in xs.chunks(8) {
            let mut lanes = [0.0; 8];
            lanes[..chunk.len()].copy_from_slice(chunk);
            let (s, c) = sin_cos(&lanes);
            for (i, &x) in chunk.iter().enumerate() {
                let (ws, wc) = x.sin_cos();
                if ws.is_nan() {
                    assert!(s[i].is_nan() && c[i].is_nan(), "{x}");
                    continue;
                }
                let e = ulps(s[i], ws).max(ulps(c[i], wc));
                assert!(
                    e <= 1.0,
                    "x = {x:e}: ({}, {}) vs libm ({ws}, {wc})",
                    s[i],
                    c[i]
                );
                worst = worst.max(e);
            }
        }
        worst
    }

    #[test]
    fn within_one_ulp_of_libm_over_joint_ranges() {
        // A dense sweep of ±4π (every joint angle plus offset) and a sparse one up to the
        // reduction limit.
        let dense: Vec<f64> = (-400_000..=400_000)
            .map(|k| k as f64 * (4.0 * std::f64::consts::PI / 400_000.0) + 1e-7 * (k % 7) as f64)
            .collect();
        check(&dense);
        let sparse: Vec<f64> = (0..200_000)
            .map(|k| (k as f64 * 0.618_033_988_749_894_9).fract() * 2.0 * REDUCED_MAX - REDUCED_MAX)
            .collect();
        check(&sparse);
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let xs: [f64; 8] = [0.3, -1.1, 1.4, -0.2, 0.9, 0.4, 7.5, -3.1];
        let base = sin_cos_lanes(&xs);
        for arch in wsmap_simd::Isa::available()
            .into_iter()
            .filter_map(Arch::new)
        {
            assert_eq!(sin_cos_on(arch, &xs), base, "{arch:?}");
        }
        assert_eq!(sin_cos(&xs), base);
    }

    #[test]
    fn multiples_of_half_pi_and_special_values() {
        let mut xs = vec![0.0, -0.0, 1e-300, -5e-324, 1e-8, REDUCED_MAX, -REDUCED_MAX];
        for k in (-64..=64).filter(|&k| k != 0) {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            // The nearest doubles to kπ/2, where the reduced argument is tiny.
            xs.extend([
                x,
                f64::from_bits(x.to_bits() + 1),
                f64::from_bits(x.to_bits() - 1),
            ]);
        }
        // Beyond the reduction range and non-finite: libm's own values.
        xs.extend([1e6, -3e9, 1e300, f64::INFINITY, f64::NEG_INFINITY, f64::NAN]);
        check(&xs);
        let (s, c) = sin_cos(&[0.0, -0.0]);
        assert_eq!((s, c), ([0.0; 2], [1.0; 2]));
    }
}
