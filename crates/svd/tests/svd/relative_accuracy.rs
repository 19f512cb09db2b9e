//! Relative accuracy near singularities: matrices that are well conditioned up to a row or a
//! column scaling (a Jacobian mixing metres and radians, revolute and prismatic joints), with
//! singular values spanning ten decades. Truth: the double-double reference of the f64 matrix
//! as stored.
//!
//! One-sided Jacobi (preconditioned by row-sorted, column-pivoted QR) keeps every singular
//! value to a few ulps relative; the Gram-matrix method squares the condition number and loses
//! the small ones entirely. That contrast is the point of these tests.

use faer::Mat;
use wsmap_svd::{svd_owned, BatchJacobi, GramSvd, JacobiSvd, SvdBackend, Vectors};
use wsmap_svd_bench::harness::{
    case_error, reference_singular_values, with_spectrum, CaseError, Rng,
};

/// `B` with singular values in [1, 10]: "well conditioned" (κ ≤ 10) before scaling.
fn well_conditioned(rng: &mut Rng, m: usize, n: usize) -> Mat<f64> {
    let k = m.min(n);
    let s: Vec<f64> = (0..k).map(|i| 10.0 - 9.0 * i as f64 / k as f64).collect();
    with_spectrum(rng, m, n, &s)
}

/// Scales 1 … 10^-decades in random order.
fn scales(rng: &mut Rng, len: usize, decades: f64) -> Vec<f64> {
    let p = rng.permutation(len);
    (0..len)
        .map(|i| 10f64.powf(-decades * p[i] as f64 / (len - 1).max(1) as f64))
        .collect()
}

fn row_scaled(rng: &mut Rng, m: usize, n: usize) -> Mat<f64> {
    let b = well_conditioned(rng, m, n);
    let d = scales(rng, m, 10.0);
    Mat::from_fn(m, n, |i, j| d[i] * b[(i, j)])
}

fn col_scaled(rng: &mut Rng, m: usize, n: usize) -> Mat<f64> {
    let b = well_conditioned(rng, m, n);
    let d = scales(rng, n, 10.0);
    Mat::from_fn(m, n, |i, j| b[(i, j)] * d[j])
}

fn error_of(b: &dyn SvdBackend, a: &Mat<f64>) -> CaseError {
    let s = svd_owned(b, a.as_ref(), Vectors::None).unwrap().s;
    case_error(&s, &reference_singular_values(a.as_ref()))
}

const SHAPES: &[(usize, usize)] = &[(3, 3), (6, 6), (6, 7), (7, 6), (6, 12), (12, 6), (3, 7)];

#[test]
fn jacobi_is_relatively_accurate_on_scaled_matrices() {
    let mut rng = Rng::new(7);
    for &(m, n) in SHAPES {
        for _ in 0..20 {
            for (kind, a) in [
                ("row-scaled", row_scaled(&mut rng, m, n)),
                ("col-scaled", col_scaled(&mut rng, m, n)),
            ] {
                let r = reference_singular_values(a.as_ref());
                // The matrices really are near-singular (σ_min ≈ 1e-10 σ_max) when the scaled
                // side is the short one; scaling the long side is milder but still
                // ill conditioned for most draws.
                let k = r.len();
                let strong = (kind == "row-scaled") == (m <= n);
                if k > 1 && strong {
                    assert!(r[k - 1].to_f64() < 1e-6 * r[0].to_f64(), "{kind} {m}x{n}");
                }
                let e = error_of(&JacobiSvd, &a);
                assert!(
                    e.min_rel <= 1e-12 && e.max_rel <= 1e-12,
                    "jacobi {kind} {m}x{n}: σ_min rel err {:e}, max {:e}",
                    e.min_rel,
                    e.max_rel
                );
            }
        }
    }
}

#[test]
fn batched_jacobi_is_relatively_accurate_too() {
    let mut rng = Rng::new(8);
    for &(m, n) in &[(6, 6), (6, 7), (3, 7), (6, 12)] {
        let bj = BatchJacobi::new();
        let mut ws = bj.workspace(m, n, false).unwrap();
        let mats: Vec<Mat<f64>> = (0..ws.lanes())
            .map(|l| {
                if l % 2 == 0 {
                    row_scaled(&mut rng, m, n)
                } else {
                    col_scaled(&mut rng, m, n)
                }
            })
            .collect();
        for (l, a) in mats.iter().enumerate() {
            ws.set_lane(l, a.as_ref()).unwrap();
        }
        ws.run(mats.len()).unwrap();
        for (l, a) in mats.iter().enumerate() {
            let mut s = vec![0.0; m.min(n)];
            ws.lane_singular_values(l, &mut s);
            let e = case_error(&s, &reference_singular_values(a.as_ref()));
            assert!(
                e.max_rel <= 1e-12,
                "batch {m}x{n} lane {l}: {:e}",
                e.max_rel
            );
        }
    }
}

#[test]
fn gram_loses_small_singular_values() {
    // J Jᵀ of a column-scaled wide J (and JᵀJ of a row-scaled tall one) mixes magnitudes
    // across ten decades in every entry: σ below ≈ √ε σ_max come out with no correct digits,
    // while Jacobi on the same matrices stays at rounding level.
    let mut rng = Rng::new(9);
    for &(m, n) in &[(3, 3), (6, 6), (6, 7)] {
        let mut worst_gram: f64 = 0.0;
        let mut worst_jacobi: f64 = 0.0;
        for _ in 0..10 {
            let wide = col_scaled(&mut rng, m, n);
            let tall = row_scaled(&mut rng, n, m);
            for a in [&wide, &tall] {
                worst_gram = worst_gram.max(error_of(&GramSvd, a).min_rel);
                worst_jacobi = worst_jacobi.max(error_of(&JacobiSvd, a).min_rel);
            }
        }
        assert!(
            worst_gram > 1e-3,
            "{m}x{n}: gram unexpectedly accurate ({worst_gram:e})"
        );
        assert!(worst_jacobi <= 1e-12, "{m}x{n}: jacobi {worst_jacobi:e}");
    }
}

#[test]
fn gram_loses_graded_spectra() {
    // The same on U·diag(1 … 1e-12)·Vᵀ: every f64 method is limited to ≈ ε σ_max/σ_min ≈ 1e-4
    // relative on σ_min here (the rounding of A), but gram has no correct digit at all.
    let mut rng = Rng::new(10);
    for &(m, n) in &[(6, 6), (6, 7)] {
        let k = m.min(n);
        let s: Vec<f64> = (0..k)
            .map(|i| 10f64.powf(-12.0 * i as f64 / (k - 1) as f64))
            .collect();
        let a = with_spectrum(&mut rng, m, n, &s);
        let g = error_of(&GramSvd, &a).min_rel;
        let j = error_of(&JacobiSvd, &a).min_rel;
        // (σ_min below √ε σ_max comes out as 0 or as rounding noise ≈ 1e-8: error ≥ 1.)
        assert!(g >= 0.5, "{m}x{n}: gram σ_min rel err {g:e}");
        assert!(j < 1e-2, "{m}x{n}: jacobi σ_min rel err {j:e}");
    }
}
