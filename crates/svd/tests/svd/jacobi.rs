//! FaerSvd singular values against a second, unrelated algorithm: one-sided (Hestenes) Jacobi,
//! which orthogonalises columns by plane rotations and reads σ off the column norms.

use crate::common;

use common::{random_spectrum, with_spectrum, MatRng, Rng, SIZES};
use faer::Mat;
use proptest::prelude::*;
use wsmap_svd::{svd_owned, FaerSvd, Vectors};

/// Singular values, descending. Works on the orientation with fewer columns so that exactly
/// `min(m, n)` column norms come out.
fn jacobi_singular_values(a: &Mat<f64>) -> Vec<f64> {
    let (m, n) = a.shape();
    let (rows, cols) = if m >= n { (m, n) } else { (n, m) };
    // Column-major copy of A (or Aᵀ): cols[j] is column j.
    let mut c: Vec<Vec<f64>> = (0..cols)
        .map(|j| {
            (0..rows)
                .map(|i| if m >= n { a[(i, j)] } else { a[(j, i)] })
                .collect()
        })
        .collect();
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    for _sweep in 0..100 {
        let mut rotated = false;
        for p in 0..cols {
            for q in p + 1..cols {
                let alpha = dot(&c[p], &c[p]);
                let beta = dot(&c[q], &c[q]);
                let gamma = dot(&c[p], &c[q]);
                if gamma == 0.0 || gamma.abs() <= 1e-15 * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                // Rotation that zeroes the (p, q) entry of the Gram matrix.
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let cs = 1.0 / (1.0 + t * t).sqrt();
                let sn = cs * t;
                let (lo, hi) = c.split_at_mut(q);
                for (x, y) in lo[p].iter_mut().zip(hi[0].iter_mut()) {
                    let (xp, yq) = (*x, *y);
                    *x = cs * xp - sn * yq;
                    *y = sn * xp + cs * yq;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let mut s: Vec<f64> = c.iter().map(|col| dot(col, col).sqrt()).collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

fn compare(a: &Mat<f64>) -> Result<(), TestCaseError> {
    let want = jacobi_singular_values(a);
    let got = svd_owned(&FaerSvd, a.as_ref(), Vectors::None).unwrap().s;
    prop_assert_eq!(got.len(), want.len());
    let scale = want.first().copied().unwrap_or(0.0);
    for i in 0..got.len() {
        prop_assert!(
            (got[i] - want[i]).abs() <= 1e-12 * scale,
            "σ{}: faer {} vs jacobi {} (σmax {})",
            i,
            got[i],
            want[i],
            scale
        );
    }
    Ok(())
}

/// `m × n` matrices with a mix of zeros (sparsity, rank deficiency) and O(1)–O(100) entries.
fn matrix(max: usize) -> impl Strategy<Value = Mat<f64>> {
    (1..=max, 1..=max).prop_flat_map(|(m, n)| {
        let entry = prop_oneof![1 => Just(0.0), 4 => -1.0..1.0f64, 1 => -100.0..100.0f64];
        proptest::collection::vec(entry, m * n)
            .prop_map(move |v| Mat::from_fn(m, n, |i, j| v[i + m * j]))
    })
}

#[test]
fn jacobi_reference_is_itself_correct() {
    // Guard the reference: it must recover a prescribed spectrum, or the comparison is moot.
    let mut rng = Rng::new(11);
    for &(m, n) in &[(1, 1), (3, 3), (6, 7), (7, 6), (3, 12)] {
        let truth = random_spectrum(&mut rng, m.min(n));
        let a = with_spectrum(&mut rng, m, n, &truth);
        let s = jacobi_singular_values(&a);
        for i in 0..truth.len() {
            assert!((s[i] - truth[i]).abs() <= 1e-12 * truth[0], "{m}x{n} σ{i}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn faer_matches_jacobi(a in matrix(10)) {
        compare(&a)?;
    }

    #[test]
    fn faer_matches_jacobi_duplicated_column(a in matrix(8), src in 0usize..8, dst in 0usize..8) {
        // Copy one column over another: rank-deficient whenever src != dst.
        let mut a = a;
        let n = a.ncols();
        let (src, dst) = (src % n, dst % n);
        for i in 0..a.nrows() {
            a[(i, dst)] = a[(i, src)];
        }
        compare(&a)?;
    }
}

#[test]
fn faer_matches_jacobi_engine_sizes() {
    let mut rng = Rng::new(12);
    for &(m, n) in SIZES {
        compare(&rng.gaussian_mat(m, n)).unwrap();
    }
}
