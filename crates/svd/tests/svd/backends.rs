//! Every registered backend against independently constructed truth: prescribed spectra
//! (random orthogonal factors around a chosen Σ), reconstruction, orthonormality and the
//! null-space property of full factors, checked with hand-written arithmetic.

use crate::common;

use common::*;
use faer::Mat;
use wsmap_svd::{
    backend_by_name, backend_names, svd_owned, MemBuffer, MemStack, SvdBackend, SvdError,
    SvdWorkspace, Vectors,
};

/// Shapes: engine shapes, both orientations, 1-row/1-column edge cases, and sizes beyond the
/// batch (the scalar Jacobi's general path, nalgebra's dynamic path).
const SHAPES: &[(usize, usize)] = &[
    (1, 1),
    (1, 5),
    (5, 1),
    (2, 2),
    (3, 3),
    (3, 6),
    (6, 3),
    (6, 6),
    (6, 7),
    (7, 6),
    (6, 12),
    (12, 6),
    (5, 9),
    (36, 42),
    (42, 36),
];

fn backends() -> Vec<&'static dyn SvdBackend> {
    backend_names()
        .iter()
        .map(|n| backend_by_name(n).unwrap())
        .collect()
}

/// Reconstruction error tolerance relative to ‖A‖ for a decomposition of a matrix with
/// condition number ≤ 100. The Gram backend recovers the non-Gram factor as Aᵀu/σ, which
/// loses ≈ κ² ε.
fn rec_tol(b: &dyn SvdBackend) -> f64 {
    if b.name() == "gram" {
        1e-10
    } else {
        1e-12
    }
}

fn check_decomposition(b: &dyn SvdBackend, a: &Mat<f64>, vectors: Vectors) -> Vec<f64> {
    let (m, n) = a.shape();
    let k = m.min(n);
    let name = b.name();
    let r = svd_owned(b, a.as_ref(), vectors).unwrap();
    assert_eq!(r.s.len(), k);
    assert_descending_nonneg(&r.s);
    if vectors == Vectors::None {
        assert!(r.u.is_none() && r.v.is_none());
        return r.s;
    }
    let (u, v) = (r.u.as_ref().unwrap(), r.v.as_ref().unwrap());
    let (ucols, vcols) = if vectors == Vectors::Full {
        (m, n)
    } else {
        (k, k)
    };
    assert_eq!(u.shape(), (m, ucols));
    assert_eq!(v.shape(), (n, vcols));
    let norm_a = frob(a.as_ref());
    let tol = rec_tol(b);
    let err = frob(sub(a.as_ref(), compose(u.as_ref(), &r.s, v.as_ref()).as_ref()).as_ref());
    assert!(
        err <= tol * norm_a.max(f64::MIN_POSITIVE),
        "{name} {m}x{n} {vectors:?}: ‖A−UΣVᵀ‖ = {err:e}, ‖A‖ = {norm_a:e}"
    );
    let (eu, ev) = (
        orthonormality_error(u.as_ref()),
        orthonormality_error(v.as_ref()),
    );
    assert!(
        eu <= 1e-12 && ev <= 1e-12,
        "{name} {m}x{n} {vectors:?}: UᵀU err {eu:e}, VᵀV err {ev:e}"
    );
    // Columns beyond min(m, n) of a full factor span the null space of A (resp. Aᵀ).
    for j in k..vcols {
        let r = apply_col_norm(a.as_ref(), v.as_ref(), j);
        assert!(r <= tol * norm_a, "{name} {m}x{n}: ‖A v_{j}‖ = {r:e}");
    }
    for j in k..ucols {
        let r = apply_col_norm(a.transpose(), u.as_ref(), j);
        assert!(r <= tol * norm_a, "{name} {m}x{n}: ‖Aᵀ u_{j}‖ = {r:e}");
    }
    r.s
}

#[test]
fn registry_lists_every_backend_once() {
    let names = backend_names();
    for want in ["faer", "jacobi", "nalgebra", "gram"] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    #[cfg(feature = "lapack")]
    for want in ["lapack-dgesdd", "lapack-dgesvd"] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    for (i, n) in names.iter().enumerate() {
        assert_eq!(backend_by_name(n).unwrap().name(), *n);
        assert!(!names[i + 1..].contains(n), "{n} listed twice");
    }
    assert!(backend_by_name("no-such-backend").is_none());
    // The batch has its own API, not the per-matrix trait.
    assert!(backend_by_name("jacobi-batch").is_none());
}

#[test]
fn resolve_takes_every_name_and_explains_the_rest() {
    use wsmap_svd::{names, resolve, Backend, BatchJacobi, UnknownBackend};
    let all = names();
    for (i, n) in all.iter().enumerate() {
        assert!(!all[i + 1..].contains(n), "{n} listed twice");
        match resolve(n).unwrap() {
            Backend::PerMatrix(b) => assert_eq!(b.name(), *n),
            // The batch falls back to the scalar Jacobi, which it matches bitwise.
            b @ Backend::Batched(_) => assert_eq!(b.per_matrix().name(), "jacobi"),
        }
    }
    assert!(backend_names().iter().all(|n| all.contains(n)));
    assert!(all.contains(&BatchJacobi::NAME) && all.contains(&"jacobi-batch-portable"));
    for (isa, n) in wsmap_svd::Isa::ALL.into_iter().zip(BatchJacobi::ISA_NAMES) {
        if !isa.is_available() {
            assert!(!all.contains(&n));
            let e = resolve(n).unwrap_err();
            assert!(matches!(e, UnknownBackend::MissingIsa { .. }), "{e}");
            assert!(e.to_string().contains(isa.name()), "{e}");
        }
    }
    let e = resolve("svd-by-hand").unwrap_err();
    let msg = e.to_string();
    for n in &all {
        assert!(msg.contains(n), "{n} missing from: {msg}");
    }
    // The batch variants' names say what they are where they are listed.
    assert!(msg.contains("instruction set"), "{msg}");
    #[cfg(not(feature = "lapack"))]
    for n in ["lapack-dgesdd", "lapack-dgesvd"] {
        let e = resolve(n).unwrap_err();
        assert_eq!(
            e,
            UnknownBackend::NeedsFeature {
                name: n.into(),
                feature: "lapack"
            }
        );
        assert!(e.to_string().contains("--features wsmap-svd/lapack"), "{e}");
    }
}

#[test]
fn prescribed_spectrum_all_vectors() {
    let mut rng = Rng::new(101);
    for b in backends() {
        for &(m, n) in SHAPES {
            let truth = random_spectrum(&mut rng, m.min(n));
            let a = with_spectrum(&mut rng, m, n, &truth);
            for vectors in [Vectors::None, Vectors::Thin, Vectors::Full] {
                let s = check_decomposition(b, &a, vectors);
                for (i, (&got, &want)) in s.iter().zip(&truth).enumerate() {
                    assert!(
                        (got - want).abs() <= 1e-12 * truth[0],
                        "{} {m}x{n} {vectors:?} σ{i}: {got} vs {want}",
                        b.name()
                    );
                }
            }
        }
    }
}

#[test]
fn graded_spectrum_to_backward_error() {
    // σ from 1 down to 1e-12: every backward-stable method recovers each σ to ≈ ε·σ_max
    // absolutely (the rounding of A to f64 alone moves them that much). Gram is not backward
    // stable in this sense: its small σ are off by ≈ √ε·σ_max, checked separately.
    let mut rng = Rng::new(102);
    for b in backends() {
        for &(m, n) in &[(3, 3), (6, 6), (6, 7), (7, 6), (6, 12), (36, 42)] {
            let k = m.min(n);
            let truth: Vec<f64> = (0..k)
                .map(|i| 10f64.powf(-12.0 * i as f64 / (k - 1) as f64))
                .collect();
            let a = with_spectrum(&mut rng, m, n, &truth);
            let s = svd_owned(b, a.as_ref(), Vectors::None).unwrap().s;
            let tol = if b.name() == "gram" { 1e-6 } else { 1e-13 };
            for (i, (&got, &want)) in s.iter().zip(&truth).enumerate() {
                assert!(
                    (got - want).abs() <= tol,
                    "{} {m}x{n} σ{i}: {got:e} vs {want:e}",
                    b.name()
                );
            }
        }
    }
}

#[test]
fn clustered_and_repeated_values() {
    let mut rng = Rng::new(103);
    for b in backends() {
        for &(m, n) in &[(6usize, 6usize), (6, 7), (7, 6), (3, 12)] {
            let k = m.min(n);
            // Exactly repeated σ = 2 (multiplicity ⌈k/2⌉), then a tight cluster near 1e-3.
            let truth: Vec<f64> = (0..k)
                .map(|i| {
                    if i < k.div_ceil(2) {
                        2.0
                    } else {
                        1e-3 * (1.0 - 1e-9 * i as f64)
                    }
                })
                .collect();
            let a = with_spectrum(&mut rng, m, n, &truth);
            let s = check_decomposition(b, &a, Vectors::Thin);
            for (i, (&got, &want)) in s.iter().zip(&truth).enumerate() {
                assert!(
                    (got - want).abs() <= 1e-12 * 2.0,
                    "{} {m}x{n} σ{i}: {got} vs {want}",
                    b.name()
                );
            }
        }
    }
}

#[test]
fn exact_rank_deficiency() {
    // Duplicated columns / rows and zero rows: σ_min is exactly 0, vectors must still be
    // complete orthonormal bases.
    let mut rng = Rng::new(104);
    for b in backends() {
        for &(m, n) in &[(3, 3), (6, 6), (6, 7), (7, 6), (6, 12)] {
            let mut a = rng.gaussian_mat(m, n);
            for i in 0..m {
                a[(i, n - 1)] = a[(i, 0)];
            }
            if m >= 2 {
                for j in 0..n {
                    a[(m - 1, j)] = 0.0;
                }
            }
            for vectors in [Vectors::None, Vectors::Full] {
                let s = check_decomposition(b, &a, vectors);
                // Either constraint alone drops the rank by one for these shapes.
                let smin = s[m.min(n) - 1];
                assert!(smin <= 1e-13 * s[0], "{} {m}x{n}: σ = {s:?}", b.name());
            }
        }
    }
}

#[test]
fn zero_matrix_and_diagonal() {
    for b in backends() {
        for &(m, n) in &[(1, 1), (3, 3), (6, 7), (7, 6)] {
            let z = Mat::<f64>::zeros(m, n);
            let s = check_decomposition(b, &z, Vectors::Full);
            assert!(s.iter().all(|&x| x == 0.0), "{}: {s:?}", b.name());
            // Diagonal with mixed signs and magnitudes: σ are the sorted |d|.
            let d = [3.0, -1e-5, 0.5, -7.0, 2e-9, 1.0];
            let a = Mat::from_fn(m, n, |i, j| if i == j { d[i] } else { 0.0 });
            let s = check_decomposition(b, &a, Vectors::Thin);
            let mut want: Vec<f64> = d[..m.min(n)].iter().map(|x| x.abs()).collect();
            want.sort_by(|x, y| y.total_cmp(x));
            for (got, want) in s.iter().zip(&want) {
                assert!(
                    (got - want).abs() <= 1e-15 * want.max(1e-300),
                    "{}: {s:?} vs {want:?}",
                    b.name()
                );
            }
        }
    }
}

#[test]
fn empty_shapes_give_identity_bases() {
    for b in backends() {
        for &(m, n) in &[(0, 6), (6, 0), (0, 0)] {
            let a = Mat::<f64>::zeros(m, n);
            let r = svd_owned(b, a.as_ref(), Vectors::Full).unwrap();
            assert!(r.s.is_empty());
            assert_eq!(r.u.unwrap(), Mat::<f64>::identity(m, m), "{}", b.name());
            assert_eq!(r.v.unwrap(), Mat::<f64>::identity(n, n), "{}", b.name());
        }
    }
}

#[test]
fn rejects_bad_inputs() {
    for b in backends() {
        let name = b.name();
        let (m, n) = (6, 7);
        let mut ws = SvdWorkspace::new(b.scratch_req(m, n, Vectors::Full, Vectors::Full));
        let mut a = Mat::from_fn(m, n, |i, j| (i + 2 * j) as f64);
        let mut s = vec![0.0; 6];
        a[(2, 3)] = f64::NAN;
        assert_eq!(
            b.singular_values(a.as_ref(), &mut s, ws.stack()),
            Err(SvdError::NonFinite),
            "{name}"
        );
        a[(2, 3)] = f64::INFINITY;
        assert_eq!(
            b.singular_values(a.as_ref(), &mut s, ws.stack()),
            Err(SvdError::NonFinite),
            "{name}"
        );
        a[(2, 3)] = 1.0;
        let mut short = vec![0.0; 5];
        assert!(matches!(
            b.singular_values(a.as_ref(), &mut short, ws.stack()),
            Err(SvdError::Shape(_))
        ));
        let mut bad_u = Mat::<f64>::zeros(6, 5);
        assert!(matches!(
            b.svd(a.as_ref(), &mut s, Some(bad_u.as_mut()), None, ws.stack()),
            Err(SvdError::Shape(_))
        ));
        let mut bad_v = Mat::<f64>::zeros(6, 6);
        assert!(matches!(
            b.svd(a.as_ref(), &mut s, None, Some(bad_v.as_mut()), ws.stack()),
            Err(SvdError::Shape(_))
        ));
        // A stack sized for nothing must be an error, not a panic, wherever scratch is used.
        if b.scratch_req(m, n, Vectors::Full, Vectors::Full)
            .size_bytes()
            > 0
        {
            let mut tiny = MemBuffer::new(wsmap_svd::StackReq::EMPTY);
            let mut u = Mat::<f64>::zeros(6, 6);
            let mut v = Mat::<f64>::zeros(7, 7);
            assert!(
                matches!(
                    b.svd(
                        a.as_ref(),
                        &mut s,
                        Some(u.as_mut()),
                        Some(v.as_mut()),
                        MemStack::new(&mut tiny)
                    ),
                    Err(SvdError::Shape(_))
                ),
                "{name}"
            );
        }
    }
}

#[test]
fn workspace_reuse_with_stale_outputs() {
    // Outputs and scratch from an earlier, different call must not leak into the next one.
    let mut rng = Rng::new(105);
    for b in backends() {
        let shapes = [(6, 7), (7, 6), (6, 6)];
        let sizing: Vec<_> = shapes
            .iter()
            .map(|&(m, n)| (m, n, Vectors::Full, Vectors::Full))
            .collect();
        let mut ws = SvdWorkspace::for_backend(b, &sizing);
        for _ in 0..3 {
            for &(m, n) in &shapes {
                let a = rng.gaussian_mat(m, n);
                let mut s = vec![f64::NAN; m.min(n)];
                let mut u = Mat::from_fn(m, m, |_, _| rng.normal());
                let mut v = Mat::from_fn(n, n, |_, _| rng.normal());
                b.svd(
                    a.as_ref(),
                    &mut s,
                    Some(u.as_mut()),
                    Some(v.as_mut()),
                    ws.stack(),
                )
                .unwrap();
                let rec = compose(u.as_ref(), &s, v.as_ref());
                let err = frob(sub(a.as_ref(), rec.as_ref()).as_ref());
                assert!(err <= rec_tol(b) * frob(a.as_ref()), "{} {m}x{n}", b.name());
                assert!(orthonormality_error(v.as_ref()) <= 1e-12, "{}", b.name());
            }
        }
    }
}
