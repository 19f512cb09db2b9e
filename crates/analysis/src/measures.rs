//! Scalar measures of one velocity ellipsoid.

use wsmap_mechanism::PositionLimit;

/// Measures from σ_1 ≥ … ≥ σ_m (`inf` first for unbounded directions).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measures {
    /// Yoshikawa's w = Π σ_i (∞ when unbounded).
    pub yoshikawa: f64,
    /// κ = σ_1/σ_m.
    pub condition: f64,
    /// 1/κ (0 at singular and unstable configurations).
    pub inv_condition: f64,
    pub sigma_min: f64,
    pub sigma_max: f64,
    /// Geometric mean over arithmetic mean of the σ_i: 1 iff isotropic, 0 when degenerate.
    pub isotropy: f64,
    /// Joint-limit penalty P ∈ [0, 1] (1 without limits).
    pub penalty: f64,
    /// P · w.
    pub penalized: f64,
}

impl Measures {
    pub fn from_sigma(s: &[f64], penalty: f64) -> Self {
        let m = s.len();
        if m == 0 {
            return Self {
                penalty,
                ..Self::default()
            };
        }
        let (smax, smin) = (s[0], s[m - 1]);
        let unbounded = smax.is_infinite();
        let yoshikawa = if unbounded {
            f64::INFINITY
        } else {
            s.iter().product()
        };
        let inv_condition = if unbounded || smax == 0.0 {
            0.0
        } else {
            smin / smax
        };
        let condition = if inv_condition == 0.0 {
            f64::INFINITY
        } else {
            smax / smin
        };
        let isotropy = if unbounded || smin == 0.0 {
            0.0
        } else {
            let mean = s.iter().sum::<f64>() / m as f64;
            // Π (σ_i/mean) ∈ (0, 1] cannot overflow; its m-th root by sqrt/cbrt is ~10× cheaper
            // than m logarithms. Only a product that underflows takes the logarithms.
            let inv = 1.0 / mean;
            let p: f64 = s.iter().map(|&x| x * inv).product();
            let root = match m {
                _ if p < f64::MIN_POSITIVE => None,
                1 => Some(p),
                2 => Some(p.sqrt()),
                3 => Some(cbrt_normal(p)),
                4 => Some(p.sqrt().sqrt()),
                6 => Some(cbrt_normal(p.sqrt())),
                _ => None,
            };
            root.unwrap_or_else(|| (s.iter().map(|x| (x * inv).ln()).sum::<f64>() / m as f64).exp())
                .min(1.0)
        };
        let penalized = if penalty == 0.0 {
            0.0
        } else {
            penalty * yoshikawa
        };
        Self {
            yoshikawa,
            condition,
            inv_condition,
            sigma_min: smin,
            sigma_max: smax,
            isotropy,
            penalty,
            penalized,
        }
    }
}

/// Cube root of `x ∈ [f64::MIN_POSITIVE, 1e300]` (the measures call it on (0, 1]): a first guess from the exponent bits (÷ 3), two
/// Halley steps (cubic convergence: a few percent → 1e-5 → 1e-15) and a Newton step that
/// settles the last bits; within 2 ulp of the correctly rounded root (tested). The software
/// `cbrt` std links here cost more than the whole rest of the measures.
#[inline]
pub(crate) fn cbrt_normal(x: f64) -> f64 {
    debug_assert!(x.is_normal() && x > 0.0 && x <= 1e300);
    let mut y = f64::from_bits(x.to_bits() / 3 + 0x2A9F_7893_782D_A1CE);
    for _ in 0..2 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    let y2 = y * y;
    y - (y * y2 - x) / (3.0 * y2)
}

/// Tsai's joint-limit penalty `P = 1 − exp(−k Π_i (q_i − l_i)(u_i − q_i)/(u_i − l_i)²)`, the
/// factor robotics toolkits use for reachability maps: 1 far from the limits, 0 at (and beyond)
/// any limit.
pub fn joint_limit_penalty(q: &[f64], limits: &[PositionLimit], k: f64) -> f64 {
    if limits.is_empty() {
        return 1.0;
    }
    let mut prod = 1.0;
    for (&x, l) in q.iter().zip(limits) {
        let f = (x - l.lower) * (l.upper - x) / ((l.upper - l.lower) * (l.upper - l.lower));
        if f <= 0.0 {
            return 0.0;
        }
        prod *= f;
    }
    1.0 - (-k * prod).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Geometric over arithmetic mean through logarithms (the definition, computed apart).
    fn isotropy_by_logs(s: &[f64]) -> f64 {
        let m = s.len() as f64;
        let mean = s.iter().sum::<f64>() / m;
        (s.iter().map(|x| x.ln()).sum::<f64>() / m).exp() / mean
    }

    #[test]
    fn isotropy_matches_the_definition_for_every_dimension() {
        let mut x = 0.5f64;
        for m in 1..=7 {
            for _ in 0..50 {
                let mut s: Vec<f64> = (0..m)
                    .map(|_| {
                        x = (x * 3.7 + 0.31).fract();
                        10f64.powf(4.0 * x - 2.0)
                    })
                    .collect();
                s.sort_by(|a, b| b.total_cmp(a));
                let got = Measures::from_sigma(&s, 1.0).isotropy;
                let want = isotropy_by_logs(&s).min(1.0);
                assert!(
                    (got - want).abs() <= 1e-13 * want,
                    "m = {m}, {s:?}: {got} vs {want}"
                );
            }
        }
        assert_eq!(Measures::from_sigma(&[2.0; 6], 1.0).isotropy, 1.0);
    }

    #[test]
    fn cube_root_is_within_two_ulp_of_libm() {
        let ulp = |x: f64| f64::from_bits(x.to_bits() + 1) - x;
        let mut worst = 0.0f64;
        let mut x = 0.37f64;
        let mut check = |v: f64| {
            let (got, want) = (cbrt_normal(v), v.cbrt());
            let err = (got - want).abs() / ulp(want);
            worst = worst.max(err);
            assert!(
                err <= 2.0,
                "cbrt({v:e}) = {got:e}, libm {want:e}: {err} ulp"
            );
        };
        for v in [f64::MIN_POSITIVE, 1.0, 8.0, 0.125, 27.0, 1e-300, 1e300] {
            check(v);
        }
        for _ in 0..200_000 {
            x = (x * 3.7 + 0.31).fract();
            check(10f64.powf(607.0 * x - 307.0));
            check(x);
        }
        // Exact cubes come out exact (isotropy of an isotropic ellipsoid is exactly 1).
        for k in 1..=100 {
            let c = (k as f64) * (k as f64) * (k as f64);
            assert_eq!(cbrt_normal(c), k as f64, "{k}³");
        }
        assert!(worst <= 2.0);
    }

    #[test]
    fn isotropy_survives_a_product_that_underflows() {
        // Π σ_i/mean ≈ 1e-300·(1e-40)^5: below f64's range, so the logarithm route is taken.
        let s = [1.0, 1e-40, 1e-40, 1e-40, 1e-40, 1e-300];
        let got = Measures::from_sigma(&s, 1.0).isotropy;
        let want = isotropy_by_logs(&s);
        assert!(
            want > 0.0 && (got - want).abs() <= 1e-13 * want,
            "{got} vs {want}"
        );
    }
}
