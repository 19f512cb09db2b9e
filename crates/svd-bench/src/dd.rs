//! Double-double arithmetic (≈ 106-bit significand, unevaluated sum `hi + lo`) and the
//! extended-precision one-sided Jacobi that produces reference singular values.
//!
//! The algorithms are the classic error-free transformations (Dekker, Knuth; the QD library
//! of Hida, Li & Bailey): `two_sum`, `two_prod` through a fused multiply-add.

use std::cmp::Ordering;
use std::ops::{Add, Div, Mul, Neg, Sub};

use faer::MatRef;

/// An unevaluated sum `hi + lo` with `|lo| ≤ ulp(hi)/2`: about 32 significant decimal digits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DoubleDouble {
    /// Leading part (the value rounded to f64).
    pub hi: f64,
    /// Trailing part.
    pub lo: f64,
}

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

#[inline]
fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

impl DoubleDouble {
    /// Zero.
    pub const ZERO: Self = Self { hi: 0.0, lo: 0.0 };
    /// One.
    pub const ONE: Self = Self { hi: 1.0, lo: 0.0 };
    /// Unit roundoff of the format, 2⁻¹⁰⁴ (≈ 4.9e-32).
    pub const EPSILON: f64 = 4.930380657631324e-32;

    /// The exact value `x`.
    pub const fn from_f64(x: f64) -> Self {
        Self { hi: x, lo: 0.0 }
    }

    /// Nearest f64.
    pub fn to_f64(self) -> f64 {
        self.hi + self.lo
    }

    /// `|self|`.
    pub fn abs(self) -> Self {
        if self.hi < 0.0 || (self.hi == 0.0 && self.lo < 0.0) {
            -self
        } else {
            self
        }
    }

    /// Square root (one Newton step from the f64 root), correct to ≈ 1e-32 relative.
    pub fn sqrt(self) -> Self {
        if self.hi <= 0.0 {
            return Self::ZERO;
        }
        let a = self.hi.sqrt();
        let (p, e) = two_prod(a, a);
        let r = self - Self { hi: p, lo: e };
        let (hi, lo) = quick_two_sum(a, r.hi / (2.0 * a));
        Self { hi, lo }
    }

    /// Total order on the represented values (inputs are finite).
    pub fn cmp_value(&self, o: &Self) -> Ordering {
        self.hi
            .total_cmp(&o.hi)
            .then_with(|| self.lo.total_cmp(&o.lo))
    }
}

impl From<f64> for DoubleDouble {
    fn from(x: f64) -> Self {
        Self::from_f64(x)
    }
}

impl Neg for DoubleDouble {
    type Output = Self;
    fn neg(self) -> Self {
        Self {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl Add for DoubleDouble {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        // The accurate ("IEEE-style") addition: both parts summed error-free.
        let (s, e) = two_sum(self.hi, o.hi);
        let (t, f) = two_sum(self.lo, o.lo);
        let (s, e) = quick_two_sum(s, e + t);
        let (hi, lo) = quick_two_sum(s, e + f);
        Self { hi, lo }
    }
}

impl Sub for DoubleDouble {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        self + (-o)
    }
}

impl Mul for DoubleDouble {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        let (p, e) = two_prod(self.hi, o.hi);
        let e = e + (self.hi * o.lo + self.lo * o.hi);
        let (hi, lo) = quick_two_sum(p, e);
        Self { hi, lo }
    }
}

impl Div for DoubleDouble {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        // Long division: three f64 quotient digits.
        let q1 = self.hi / o.hi;
        let r = self - o * Self::from_f64(q1);
        let q2 = r.hi / o.hi;
        let r = r - o * Self::from_f64(q2);
        let q3 = r.hi / o.hi;
        let (hi, lo) = quick_two_sum(q1, q2);
        Self { hi, lo } + Self::from_f64(q3)
    }
}

/// Sweep limit of the reference Jacobi (it converges quadratically; this is a safety net).
const MAX_SWEEPS: usize = 100;

/// Singular values of the f64 matrix `a`, exactly as given, in double-double, descending.
///
/// One-sided Jacobi on the orientation with fewer columns, cyclic order, Demmel–Veselić
/// stopping test with tolerance `q · 2⁻¹⁰⁰`. Its error is ≈ 1e-31 · σ_max absolute in general
/// (so ≈ 1e-31 · κ relative) and ≈ 1e-31 relative for diagonal and column-scaled inputs; far
/// below any f64 backend's error, so it serves as the truth for the accuracy harness. The
/// input is scaled by a power of two (exact); entries more than ~1e150 below the largest one
/// underflow when squared and count as zero. `O(q² p)` per sweep in software arithmetic:
/// milliseconds for 36 × 42.
pub fn reference_singular_values(a: MatRef<'_, f64>) -> Vec<DoubleDouble> {
    let (m, n) = a.shape();
    let (p, q) = if m >= n { (m, n) } else { (n, m) };
    if q == 0 {
        return Vec::new();
    }
    // Exact power-of-two scaling to max |a| ≈ 1, so that squares neither overflow nor
    // underflow for entries within ~1e±150 of the largest one.
    let maxabs = a
        .col_iter()
        .flat_map(|c| c.iter().map(|x| x.abs()).collect::<Vec<_>>())
        .fold(0.0f64, f64::max);
    let e = if maxabs > 0.0 {
        maxabs.log2().floor().clamp(-1000.0, 1000.0) as i32
    } else {
        0
    };
    let scale = 2f64.powi(-e);
    // Column j of B (= A or Aᵀ) at w[j*p..].
    let mut w: Vec<DoubleDouble> = (0..q)
        .flat_map(|j| {
            (0..p).map(move |i| {
                DoubleDouble::from_f64(scale * if m >= n { a[(i, j)] } else { a[(j, i)] })
            })
        })
        .collect();
    let tol = q as f64 * 2f64.powi(-100);
    let dot = |x: &[DoubleDouble], y: &[DoubleDouble]| {
        x.iter()
            .zip(y)
            .fold(DoubleDouble::ZERO, |acc, (&a, &b)| acc + a * b)
    };
    for _ in 0..MAX_SWEEPS {
        let mut rotated = false;
        for i in 0..q {
            for j in i + 1..q {
                let (lo, hi) = w.split_at_mut(j * p);
                let wi = &mut lo[i * p..i * p + p];
                let wj = &mut hi[..p];
                let alpha = dot(wi, wi);
                let beta = dot(wj, wj);
                let gamma = dot(wi, wj);
                // |γ| > tol·√(αβ), compared on the f64 leading parts (enough for a threshold).
                if gamma.hi == 0.0 || gamma.hi.abs() <= tol * (alpha.hi * beta.hi).sqrt() {
                    continue;
                }
                rotated = true;
                // Same rotation formula as the f64 kernel, in double-double.
                let tau = beta - alpha;
                let g2 = gamma + gamma;
                let d = (tau * tau + g2 * g2).sqrt();
                let e = d + tau.abs();
                let h = ((d + d) * e).sqrt();
                let c = e / h;
                let s = if tau.hi < 0.0 { -g2 / h } else { g2 / h };
                for (x, y) in wi.iter_mut().zip(wj.iter_mut()) {
                    let (xv, yv) = (*x, *y);
                    *x = c * xv - s * yv;
                    *y = s * xv + c * yv;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let unscale = DoubleDouble::from_f64(2f64.powi(e));
    let mut s: Vec<DoubleDouble> = (0..q)
        .map(|j| dot(&w[j * p..j * p + p], &w[j * p..j * p + p]).sqrt() * unscale)
        .collect();
    s.sort_by(|a, b| b.cmp_value(a));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic_beats_f64() {
        let third = DoubleDouble::ONE / DoubleDouble::from_f64(3.0);
        let back = third * DoubleDouble::from_f64(3.0) - DoubleDouble::ONE;
        assert!(back.to_f64().abs() < 1e-31, "{back:?}");
        let r2 = DoubleDouble::from_f64(2.0).sqrt();
        let err = r2 * r2 - DoubleDouble::from_f64(2.0);
        assert!(err.to_f64().abs() < 1e-31, "{err:?}");
        // 1 + 2⁻⁷⁰ is not representable in f64 but is in double-double.
        let tiny = DoubleDouble::from_f64(2f64.powi(-70));
        let x = DoubleDouble::ONE + tiny - DoubleDouble::ONE;
        assert_eq!(x.to_f64(), 2f64.powi(-70));
    }
}
