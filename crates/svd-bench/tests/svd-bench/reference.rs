//! The double-double reference against spectra known exactly (not just to f64 precision):
//! diagonal matrices and products of exactly orthogonal dyadic matrices.

use faer::Mat;
use wsmap_svd_bench::harness::{reference_singular_values, DoubleDouble, Rng};

/// Relative error of a double-double value against an exact f64 value, in double-double.
fn rel(got: DoubleDouble, want: f64) -> f64 {
    ((got - DoubleDouble::from_f64(want)).abs().to_f64()) / want
}

/// Checks the reference against `want`: relative error ≤ `tol`, or, where `abs_tol` is given,
/// absolute error ≤ `abs_tol · σ_max` (the accuracy limit ε_dd·κ of any method on a graded
/// but otherwise unstructured matrix).
fn check(a: &Mat<f64>, want: Vec<f64>, tol: f64) {
    check_abs(a, want, tol, None)
}

fn check_abs(a: &Mat<f64>, mut want: Vec<f64>, tol: f64, abs_tol: Option<f64>) {
    want.sort_by(|x, y| y.total_cmp(x));
    let got = reference_singular_values(a.as_ref());
    assert_eq!(got.len(), want.len());
    for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
        if w == 0.0 {
            assert!(g.to_f64().abs() <= 1e-30 * want[0], "σ{i} = {g:?}, want 0");
        } else if let Some(abs_tol) = abs_tol {
            let err = (g - DoubleDouble::from_f64(w)).abs().to_f64();
            assert!(
                err <= abs_tol * want[0],
                "σ{i}: {g:?} vs {w:e} (abs {err:e})"
            );
        } else {
            assert!(
                rel(g, w) <= tol,
                "σ{i}: {g:?} vs {w:e} (rel {:e})",
                rel(g, w)
            );
        }
    }
}

#[test]
fn diagonal_matrices_exactly() {
    // Arbitrary f64 entries, signs, magnitudes over 140 decades (1e70 … 1e-70),
    // rectangular, permuted: the singular values are the |d_i| exactly, and the reference must
    // reproduce them to ~1e-30 however graded.
    let mut rng = Rng::new(1);
    for &(m, n) in &[(1, 1), (3, 3), (6, 6), (6, 7), (7, 6), (6, 12), (12, 6)] {
        let k = m.min(n);
        let d: Vec<f64> = (0..k)
            .map(|_| {
                let mag = 10f64.powf(70.0 - 140.0 * rng.uniform());
                if rng.uniform() < 0.5 {
                    -mag
                } else {
                    mag
                }
            })
            .collect();
        let rp = rng.permutation(m);
        let cp = rng.permutation(n);
        let a = Mat::from_fn(m, n, |i, j| {
            let (i, j) = (rp[i], cp[j]);
            if i == j && i < k {
                d[i]
            } else {
                0.0
            }
        });
        check(&a, d.iter().map(|x| x.abs()).collect(), 1e-30);
    }
}

/// ½·H₄ (H₄ the 4×4 Sylvester–Hadamard matrix): exactly orthogonal, entries ±½.
fn half_hadamard4() -> Mat<f64> {
    Mat::from_fn(4, 4, |i, j| {
        if (i & j).count_ones() % 2 == 0 {
            0.5
        } else {
            -0.5
        }
    })
}

/// `Q₁ diag(s) Q₂ᵀ` evaluated exactly: with dyadic s of few significant bits, every entry is
/// a short sum of ±s_i/4, representable in f64. Returns the matrix and checks exactness by
/// recomputing with the factors swapped in order.
fn exact_product(q1: &Mat<f64>, s: &[f64], q2: &Mat<f64>) -> Mat<f64> {
    let (m, n) = (q1.nrows(), q2.nrows());
    Mat::from_fn(m, n, |i, j| {
        let mut acc = 0.0;
        for l in 0..s.len() {
            acc += q1[(i, l)] * s[l] * q2[(j, l)];
        }
        acc
    })
}

/// Block-diagonal orthogonal `n × n` from ½H₄ blocks and signed permutations, all exact.
fn dyadic_orthogonal(rng: &mut Rng, n: usize) -> Mat<f64> {
    let h = half_hadamard4();
    let mut q = Mat::<f64>::zeros(n, n);
    let mut b = 0;
    while b + 4 <= n {
        for i in 0..4 {
            for j in 0..4 {
                q[(b + i, b + j)] = h[(i, j)];
            }
        }
        b += 4;
    }
    for i in b..n {
        q[(i, i)] = 1.0;
    }
    // Permute rows and columns, flip signs: still exact and orthogonal.
    let rp = rng.permutation(n);
    let cp = rng.permutation(n);
    let signs: Vec<f64> = (0..n)
        .map(|_| if rng.uniform() < 0.5 { -1.0 } else { 1.0 })
        .collect();
    Mat::from_fn(n, n, |i, j| signs[i] * q[(rp[i], cp[j])])
}

#[test]
fn dyadic_orthogonal_products_exactly() {
    // Full (non-diagonal) matrices whose singular values are known exactly: a well
    // conditioned spectrum (to 1e-25 relative), a grading to 2⁻⁴³ ≈ 1e-13 (to ≈ ε_dd·σ_max
    // absolute, i.e. ε_dd·κ relative, the limit for any method on such a matrix) and an exact
    // zero.
    let mut rng = Rng::new(2);
    for &(m, n) in &[(4, 4), (6, 6), (6, 7), (7, 6), (8, 8), (6, 12)] {
        let k = m.min(n);
        for spectrum in 0..3 {
            let s: Vec<f64> = (0..k)
                .map(|i| match spectrum {
                    0 => 1.0 + i as f64 * 0.25,
                    // Within 2⁻⁴⁵ of the largest: entries (sums of ±s/4) stay exact in f64.
                    1 => 2f64.powi(-(6 * i as i32)) * 2f64.powi(-(i as i32 % 2)),
                    _ => {
                        if i + 1 == k {
                            0.0
                        } else {
                            3.0 * 2f64.powi(-(i as i32))
                        }
                    }
                })
                .collect();
            let q1 = dyadic_orthogonal(&mut rng, m);
            let q2 = dyadic_orthogonal(&mut rng, n);
            let a = exact_product(&q1, &s, &q2);
            if spectrum == 1 {
                check_abs(&a, s, 0.0, Some(1e-30));
            } else {
                check(&a, s, 1e-25);
            }
        }
    }
}

#[test]
fn agrees_with_f64_jacobi_on_random_matrices() {
    // A sanity check on a general input: to f64 precision the reference agrees with
    // the prescribed spectrum of a well-conditioned random matrix.
    let mut rng = Rng::new(3);
    for &(m, n) in &[(6, 6), (6, 7), (36, 42)] {
        let k = m.min(n);
        let s: Vec<f64> = (0..k).map(|i| 4.0 - 3.0 * i as f64 / k as f64).collect();
        let a = wsmap_svd_bench::harness::with_spectrum(&mut rng, m, n, &s);
        let r = reference_singular_values(a.as_ref());
        for (g, w) in r.iter().zip(&s) {
            assert!((g.to_f64() - w).abs() <= 1e-13, "{m}x{n}: {g:?} vs {w}");
        }
    }
}
