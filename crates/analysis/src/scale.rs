//! Exact power-of-two scaling, so that finite input never overflows or underflows inside an
//! SVD (the kernels square entries) and constraint rows are compared on one scale.

use faer::{MatMut, MatRef};

/// Matrices whose largest |entry| lies in `[2^-SAFE, 2^SAFE]` are decomposed as they are
/// (squares and sums of squares of 42 × 42 entries stay normal); others are scaled first.
const SAFE: i32 = 400;

/// The exponent e with `x · 2^-e ∈ [1, 2)`, for finite `x > 0`.
pub(crate) fn exponent(x: f64) -> i32 {
    debug_assert!(x.is_finite() && x > 0.0);
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    if biased == 0 {
        // Subnormal: the leading bit of the mantissa sets the exponent.
        let mant = bits & ((1u64 << 52) - 1);
        -1022 - (mant.leading_zeros() as i32 - 11)
    } else {
        biased - 1023
    }
}

/// `x · 2^e`, rounded once (overflow gives ±inf, underflow gradual), for any integer e.
pub(crate) fn ldexp(mut x: f64, mut e: i32) -> f64 {
    // 2^±1000 are normal; a product of a normal x with them is exact unless it leaves the
    // range, and at most the last step rounds.
    while e > 1000 {
        x *= f64::from_bits(((1000 + 1023) as u64) << 52);
        e -= 1000;
    }
    while e < -1000 {
        x *= f64::from_bits(((-1000 + 1023) as u64) << 52);
        e += 1000;
    }
    x * f64::from_bits(((e + 1023) as u64) << 52)
}

/// Largest |entry| (NaN if any entry is NaN).
pub(crate) fn max_abs(a: MatRef<'_, f64>) -> f64 {
    let mut m = 0.0f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let x = a[(i, j)].abs();
            if x > m || x.is_nan() {
                m = x;
            }
        }
    }
    m
}

/// The exponent to divide a matrix with largest entry `max_abs` by before an SVD: 0 when it
/// is already in the safe range (or zero, or not finite: the backend reports that), else the
/// exponent that brings its largest entry into `[1, 2)`.
pub(crate) fn range_exponent(max_abs: f64) -> i32 {
    if !(max_abs.is_finite() && max_abs > 0.0) {
        return 0;
    }
    let e = exponent(max_abs);
    if (-SAFE..=SAFE).contains(&e) {
        0
    } else {
        e
    }
}

/// Multiply every entry of `a` by `2^-e` (exact unless entries become subnormal).
pub(crate) fn scale_down(mut a: MatMut<'_, f64>, e: i32) {
    if e == 0 {
        return;
    }
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            a[(i, j)] = ldexp(a[(i, j)], -e);
        }
    }
}

/// Copy `src` into `dst` with every nonzero row multiplied by the power of two that brings its
/// largest |entry| into `[1, 2)` (row equilibration: N(J_c) does not depend on how each
/// constraint equation is scaled, and exact scaling changes nothing else).
pub(crate) fn equilibrate_rows(src: MatRef<'_, f64>, mut dst: MatMut<'_, f64>) {
    for i in 0..src.nrows() {
        let row = src.subrows(i, 1);
        let m = max_abs(row);
        let e = if m.is_finite() && m > 0.0 {
            exponent(m)
        } else {
            0
        };
        for j in 0..src.ncols() {
            dst[(i, j)] = ldexp(src[(i, j)], -e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponents_and_scaling_are_exact() {
        for x in [
            1.0,
            1.5,
            2.0,
            3.0,
            1e-300,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
        ] {
            let e = exponent(x);
            let y = ldexp(x, -e);
            assert!((1.0..2.0).contains(&y), "{x:e}: e = {e}, {y}");
            assert_eq!(ldexp(y, e), x, "{x:e}");
        }
        assert_eq!(ldexp(1.0, 2000), f64::INFINITY);
        assert_eq!(ldexp(1.0, -1074), 5e-324);
        assert_eq!(ldexp(1.0, -1100), 0.0);
        assert_eq!(range_exponent(1.0), 0);
        assert_eq!(range_exponent(0.0), 0);
        assert_eq!(range_exponent(1e300), exponent(1e300));
        assert_eq!(range_exponent(1e-300), exponent(1e-300));
    }
}
