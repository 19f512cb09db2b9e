//! Test helpers shared by the integration-test binaries. Verification arithmetic is written out
//! by hand (no faer kernels) so that it is independent of the code under test.
#![allow(dead_code)] // not every helper is used by the current tests

use faer::{Mat, MatRef};

pub use wsmap_test_support::Rng;

/// Random matrices from [`Rng`].
pub trait MatRng {
    /// `m × n` matrix of independent standard normals.
    fn gaussian_mat(&mut self, m: usize, n: usize) -> Mat<f64>;
    /// Random orthogonal `n × n` matrix as a product of `n` Householder reflections
    /// `I − 2wwᵀ/(wᵀw)` of Gaussian vectors `w`.
    fn orthogonal(&mut self, n: usize) -> Mat<f64>;
}

impl MatRng for Rng {
    fn gaussian_mat(&mut self, m: usize, n: usize) -> Mat<f64> {
        Mat::from_fn(m, n, |_, _| self.normal())
    }

    fn orthogonal(&mut self, n: usize) -> Mat<f64> {
        let mut q = Mat::<f64>::identity(n, n);
        for _ in 0..n {
            let w: Vec<f64> = (0..n).map(|_| self.normal()).collect();
            let ww: f64 = w.iter().map(|x| x * x).sum();
            // q ← q·H: each row r becomes r − 2 (r·w)/(w·w) wᵀ.
            for i in 0..n {
                let dot: f64 = (0..n).map(|j| q[(i, j)] * w[j]).sum();
                let f = 2.0 * dot / ww;
                for j in 0..n {
                    q[(i, j)] -= f * w[j];
                }
            }
        }
        q
    }
}

/// `U[:, :k] diag(s) V[:, :k]ᵀ` for `k = s.len()`.
pub fn compose(u: MatRef<'_, f64>, s: &[f64], v: MatRef<'_, f64>) -> Mat<f64> {
    let (m, n) = (u.nrows(), v.nrows());
    Mat::from_fn(m, n, |i, j| {
        (0..s.len()).map(|l| u[(i, l)] * s[l] * v[(j, l)]).sum()
    })
}

/// Matrix with prescribed singular values: random orthogonal factors around `s`.
pub fn with_spectrum(rng: &mut Rng, m: usize, n: usize, s: &[f64]) -> Mat<f64> {
    assert_eq!(s.len(), m.min(n));
    let u = rng.orthogonal(m);
    let v = rng.orthogonal(n);
    compose(u.as_ref(), s, v.as_ref())
}

/// Random descending spectrum in [0.1, 10].
pub fn random_spectrum(rng: &mut Rng, k: usize) -> Vec<f64> {
    let mut s: Vec<f64> = (0..k).map(|_| 0.1 + 9.9 * rng.uniform()).collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

pub fn frob(a: MatRef<'_, f64>) -> f64 {
    let mut acc = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            acc += a[(i, j)] * a[(i, j)];
        }
    }
    acc.sqrt()
}

pub fn sub(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    assert_eq!(a.shape(), b.shape());
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] - b[(i, j)])
}

/// `max |QᵀQ − I|` over all entries.
pub fn orthonormality_error(q: MatRef<'_, f64>) -> f64 {
    let c = q.ncols();
    let mut worst: f64 = 0.0;
    for a in 0..c {
        for b in 0..c {
            let dot: f64 = (0..q.nrows()).map(|i| q[(i, a)] * q[(i, b)]).sum();
            let target = if a == b { 1.0 } else { 0.0 };
            worst = worst.max((dot - target).abs());
        }
    }
    worst
}

/// `‖A x‖₂` for column `j` of `x`.
pub fn apply_col_norm(a: MatRef<'_, f64>, x: MatRef<'_, f64>, j: usize) -> f64 {
    (0..a.nrows())
        .map(|i| {
            (0..a.ncols())
                .map(|l| a[(i, l)] * x[(l, j)])
                .sum::<f64>()
                .powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

pub fn assert_descending_nonneg(s: &[f64]) {
    assert!(
        s.iter().all(|&x| x >= 0.0),
        "negative singular value in {s:?}"
    );
    assert!(s.windows(2).all(|w| w[0] >= w[1]), "not descending: {s:?}");
}

/// The shapes the engine uses plus edge cases (1×1) and the two faer code paths that the
/// engine shapes miss: QR pre-reduction (aspect ratio > 11/6) and divide-and-conquer (≥ 128).
pub const SIZES: &[(usize, usize)] = &[
    (1, 1),
    (3, 3),
    (6, 6),
    (6, 7),
    (7, 6),
    (3, 6),
    (36, 42),
    (42, 36),
    (12, 3),
    (3, 12),
    (140, 130),
];

/// The tests' generator and the accuracy harness's (`relative_accuracy`) are one stream.
#[test]
fn rng_is_the_harness_stream() {
    for seed in [0, 7, u64::MAX] {
        let (mut a, mut b) = (Rng::new(seed), wsmap_svd_bench::harness::Rng::new(seed));
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }
}
