//! FaerSvd against independently constructed truth.

use crate::common;

use common::*;
use faer::Mat;
use wsmap_svd::{
    svd_owned, FaerSvd, MemBuffer, MemStack, SvdBackend, SvdError, SvdWorkspace, Vectors,
};

const B: FaerSvd = FaerSvd;
const TOL: f64 = 1e-12;

/// Full set of checks for one matrix and one `Vectors` kind; returns the singular values.
fn check_decomposition(a: &Mat<f64>, vectors: Vectors) -> Vec<f64> {
    let (m, n) = a.shape();
    let k = m.min(n);
    let r = svd_owned(&B, a.as_ref(), vectors).unwrap();
    assert_eq!(r.s.len(), k);
    assert_descending_nonneg(&r.s);
    let norm_a = frob(a.as_ref());
    if let (Some(u), Some(v)) = (&r.u, &r.v) {
        let (ucols, vcols) = if vectors == Vectors::Full {
            (m, n)
        } else {
            (k, k)
        };
        assert_eq!(u.shape(), (m, ucols));
        assert_eq!(v.shape(), (n, vcols));
        let rec = compose(u.as_ref(), &r.s, v.as_ref());
        let err = frob(sub(a.as_ref(), rec.as_ref()).as_ref());
        assert!(
            err <= TOL * norm_a.max(f64::MIN_POSITIVE),
            "{m}x{n} {vectors:?}: ‖A−UΣVᵀ‖ = {err:e}, ‖A‖ = {norm_a:e}"
        );
        let eu = orthonormality_error(u.as_ref());
        let ev = orthonormality_error(v.as_ref());
        assert!(
            eu <= TOL && ev <= TOL,
            "{m}x{n} {vectors:?}: UᵀU err {eu:e}, VᵀV err {ev:e}"
        );
        // Columns beyond min(m, n) of a full factor span the null space of A (resp. Aᵀ).
        let at = a.transpose();
        for j in k..vcols {
            let r = apply_col_norm(a.as_ref(), v.as_ref(), j);
            assert!(r <= TOL * norm_a, "{m}x{n}: ‖A v_{j}‖ = {r:e}");
        }
        for j in k..ucols {
            let r = apply_col_norm(at, u.as_ref(), j);
            assert!(r <= TOL * norm_a, "{m}x{n}: ‖Aᵀ u_{j}‖ = {r:e}");
        }
    } else {
        assert!(r.u.is_none() && r.v.is_none());
    }
    r.s
}

#[test]
fn singular_values_match_prescribed_spectrum() {
    let mut rng = Rng::new(1);
    for &(m, n) in SIZES {
        let truth = random_spectrum(&mut rng, m.min(n));
        let a = with_spectrum(&mut rng, m, n, &truth);
        for vectors in [Vectors::None, Vectors::Thin, Vectors::Full] {
            let s = check_decomposition(&a, vectors);
            for (i, (&got, &want)) in s.iter().zip(&truth).enumerate() {
                assert!(
                    (got - want).abs() <= TOL * truth[0],
                    "{m}x{n} {vectors:?} σ{i}: {got} vs {want}"
                );
            }
        }
    }
}

#[test]
fn gaussian_matrices_reconstruct() {
    let mut rng = Rng::new(2);
    for &(m, n) in SIZES {
        let a = rng.gaussian_mat(m, n);
        let none = check_decomposition(&a, Vectors::None);
        let thin = check_decomposition(&a, Vectors::Thin);
        let full = check_decomposition(&a, Vectors::Full);
        let smax = none[0];
        for i in 0..none.len() {
            // Values-only is a different code path in faer (no rotations accumulated); it must
            // agree with the vector computations to rounding.
            assert!(
                (none[i] - thin[i]).abs() <= 1e-14 * smax,
                "{m}x{n} σ{i}: {} vs {}",
                none[i],
                thin[i]
            );
            assert!(
                (none[i] - full[i]).abs() <= 1e-14 * smax,
                "{m}x{n} σ{i}: {} vs {}",
                none[i],
                full[i]
            );
        }
    }
}

#[test]
fn singular_values_method_equals_full_call() {
    let mut rng = Rng::new(3);
    for &(m, n) in SIZES {
        let a = rng.gaussian_mat(m, n);
        let k = m.min(n);
        let mut ws = SvdWorkspace::for_backend(&B, &[(m, n, Vectors::None, Vectors::None)]);
        let mut s_only = vec![f64::NAN; k];
        B.singular_values(a.as_ref(), &mut s_only, ws.stack())
            .unwrap();
        let full = svd_owned(&B, a.as_ref(), Vectors::Full).unwrap();
        // Bitwise: with faer 0.24.4 the values-only path applies the same rotations to the
        // bidiagonal and only skips accumulating them, so the results are identical.
        assert_eq!(s_only, full.s, "{m}x{n}");
    }
}

#[test]
fn every_output_combination_fits_its_scratch_req() {
    // svd_owned uses one kind for both; here U and V differ, each with an exactly sized buffer.
    let mut rng = Rng::new(4);
    let kinds = [Vectors::None, Vectors::Thin, Vectors::Full];
    for &(m, n) in SIZES {
        let a = rng.gaussian_mat(m, n);
        let k = m.min(n);
        let want = svd_owned(&B, a.as_ref(), Vectors::None).unwrap().s;
        for cu in kinds {
            for cv in kinds {
                let cols = |kind, full| match kind {
                    Vectors::Full => full,
                    _ => k,
                };
                let mut u = Mat::<f64>::zeros(m, cols(cu, m));
                let mut v = Mat::<f64>::zeros(n, cols(cv, n));
                let mut s = vec![0.0; k];
                let mut buf = MemBuffer::new(B.scratch_req(m, n, cu, cv));
                B.svd(
                    a.as_ref(),
                    &mut s,
                    (cu != Vectors::None).then(|| u.as_mut()),
                    (cv != Vectors::None).then(|| v.as_mut()),
                    MemStack::new(&mut buf),
                )
                .unwrap();
                for i in 0..k {
                    assert!(
                        (s[i] - want[i]).abs() <= 1e-14 * want[0],
                        "{m}x{n} {cu:?}/{cv:?}"
                    );
                }
                if cu != Vectors::None {
                    assert!(orthonormality_error(u.as_ref()) <= TOL);
                }
                if cv != Vectors::None {
                    assert!(orthonormality_error(v.as_ref()) <= TOL);
                }
            }
        }
    }
}

#[test]
fn strided_input_and_output_views() {
    let mut rng = Rng::new(5);
    let a = rng.gaussian_mat(7, 6);
    let want = svd_owned(&B, a.as_ref(), Vectors::None).unwrap().s;
    // Aᵀ is a row-major view of the same data; its singular values are the same.
    let at = a.transpose();
    let (m, n) = at.shape();
    // Outputs as sub-views of larger matrices (non-trivial column stride).
    let mut ubig = Mat::<f64>::zeros(m + 3, m + 2);
    let mut vbig = Mat::<f64>::zeros(n + 1, n + 4);
    let mut s = vec![0.0; 6];
    let mut ws = SvdWorkspace::for_backend(&B, &[(m, n, Vectors::Full, Vectors::Full)]);
    B.svd(
        at,
        &mut s,
        Some(ubig.as_mut().submatrix_mut(1, 2, m, m)),
        Some(vbig.as_mut().submatrix_mut(1, 3, n, n)),
        ws.stack(),
    )
    .unwrap();
    for i in 0..6 {
        assert!((s[i] - want[i]).abs() <= 1e-14 * want[0]);
    }
    let u = ubig.as_ref().submatrix(1, 2, m, m);
    let v = vbig.as_ref().submatrix(1, 3, n, n);
    let rec = compose(u, &s, v);
    assert!(frob(sub(at, rec.as_ref()).as_ref()) <= TOL * frob(at));
    for j in m..n {
        assert!(apply_col_norm(at, v, j) <= TOL * frob(at));
    }
    // Nothing outside the views was touched.
    assert_eq!(ubig[(0, 0)], 0.0);
    assert_eq!(vbig[(n, n + 3)], 0.0);
}

#[test]
fn one_by_one_negative() {
    let a = Mat::from_fn(1, 1, |_, _| -3.0);
    let r = svd_owned(&B, a.as_ref(), Vectors::Full).unwrap();
    assert_eq!(r.s, vec![3.0]);
    let (u, v) = (r.u.unwrap(), r.v.unwrap());
    assert!((u[(0, 0)] * v[(0, 0)] + 1.0).abs() <= 1e-15);
}

#[test]
fn exact_zero_singular_values() {
    let mut rng = Rng::new(6);
    for &(m, n) in &[(6, 6), (6, 7), (7, 6), (36, 42), (42, 36)] {
        let k = m.min(n);
        // Rank 3: the trailing singular values are exactly zero by construction.
        let mut truth = vec![0.0; k];
        truth[..3].copy_from_slice(&[5.0, 2.0, 0.5]);
        let a = with_spectrum(&mut rng, m, n, &truth);
        let s = check_decomposition(&a, Vectors::Full);
        for i in 0..k {
            assert!(
                (s[i] - truth[i]).abs() <= TOL * 5.0,
                "{m}x{n} σ{i} = {:e}",
                s[i]
            );
        }
        // The right singular vectors of the zero singular values are null vectors too.
        let r = svd_owned(&B, a.as_ref(), Vectors::Full).unwrap();
        let v = r.v.unwrap();
        for j in 3..n {
            assert!(apply_col_norm(a.as_ref(), v.as_ref(), j) <= TOL * 5.0);
        }
    }
}

#[test]
fn duplicated_columns() {
    let mut rng = Rng::new(7);
    // 7×6 with column 4 = column 1 and column 5 = column 2: rank 4.
    let mut a = rng.gaussian_mat(7, 6);
    for i in 0..7 {
        a[(i, 4)] = a[(i, 1)];
        a[(i, 5)] = a[(i, 2)];
    }
    let s = check_decomposition(&a, Vectors::Full);
    assert!(s[3] > 1e-3, "rank should be 4: {s:?}");
    assert!(s[4] <= TOL * s[0] && s[5] <= TOL * s[0], "{s:?}");
    // The 2-dimensional null space is span{e1 − e4, e2 − e5}: the trailing V columns must have
    // no component orthogonal to it, i.e. x = (0, p, q, 0, −p, −q).
    let v = svd_owned(&B, a.as_ref(), Vectors::Full).unwrap().v.unwrap();
    for j in 4..6 {
        let x = v.col(j);
        assert!(x[0].abs() <= 1e-12 && x[3].abs() <= 1e-12);
        assert!((x[1] + x[4]).abs() <= 1e-12 && (x[2] + x[5]).abs() <= 1e-12);
    }
}

#[test]
fn zero_matrix() {
    for &(m, n) in &[(1, 1), (6, 7), (7, 6), (42, 36)] {
        let a = Mat::<f64>::zeros(m, n);
        for vectors in [Vectors::None, Vectors::Thin, Vectors::Full] {
            let s = check_decomposition(&a, vectors);
            assert!(s.iter().all(|&x| x == 0.0));
        }
    }
}

#[test]
fn empty_matrices() {
    let mut ws = SvdWorkspace::new(Default::default());
    for &(m, n) in &[(0, 0), (0, 5), (5, 0)] {
        // Poison the outputs so that "left untouched" cannot pass as identity.
        let mut u = Mat::from_fn(m, m, |_, _| 7.0);
        let mut v = Mat::from_fn(n, n, |_, _| 7.0);
        let mut s: [f64; 0] = [];
        B.svd(
            Mat::<f64>::zeros(m, n).as_ref(),
            &mut s,
            Some(u.as_mut()),
            Some(v.as_mut()),
            ws.stack(),
        )
        .unwrap();
        // Full bases of the whole space: the null space of a 0×n Jacobian is ℝⁿ.
        assert_eq!(u, Mat::<f64>::identity(m, m));
        assert_eq!(v, Mat::<f64>::identity(n, n));

        let r = svd_owned(&B, Mat::<f64>::zeros(m, n).as_ref(), Vectors::Thin).unwrap();
        assert!(r.s.is_empty());
        assert_eq!(r.u.unwrap().shape(), (m, 0));
        assert_eq!(r.v.unwrap().shape(), (n, 0));
        let r = svd_owned(&B, Mat::<f64>::zeros(m, n).as_ref(), Vectors::None).unwrap();
        assert!(r.s.is_empty() && r.u.is_none());
    }
}

#[test]
fn non_finite_input_is_rejected() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut a = Mat::<f64>::identity(6, 7);
        a[(5, 6)] = bad;
        for vectors in [Vectors::None, Vectors::Thin, Vectors::Full] {
            assert_eq!(
                svd_owned(&B, a.as_ref(), vectors).unwrap_err(),
                SvdError::NonFinite
            );
        }
    }
}

#[test]
fn wrong_shapes_are_rejected() {
    let a = Mat::<f64>::identity(6, 7);
    let mut ws = SvdWorkspace::for_backend(&B, &[(6, 7, Vectors::Full, Vectors::Full)]);
    let mut s = vec![0.0; 6];
    let shape_err = |r: Result<(), SvdError>| matches!(r, Err(SvdError::Shape(_)));

    // s too short.
    assert!(shape_err(B.svd(
        a.as_ref(),
        &mut s[..5],
        None,
        None,
        ws.stack()
    )));
    // U: right rows, neither min(m,n) nor m columns; wrong rows.
    let mut u = Mat::<f64>::zeros(6, 5);
    assert!(shape_err(B.svd(
        a.as_ref(),
        &mut s,
        Some(u.as_mut()),
        None,
        ws.stack()
    )));
    let mut u = Mat::<f64>::zeros(7, 6);
    assert!(shape_err(B.svd(
        a.as_ref(),
        &mut s,
        Some(u.as_mut()),
        None,
        ws.stack()
    )));
    // V: 7×5, 7×8, 6×6.
    for (r, c) in [(7, 5), (7, 8), (6, 6)] {
        let mut v = Mat::<f64>::zeros(r, c);
        assert!(
            shape_err(B.svd(a.as_ref(), &mut s, None, Some(v.as_mut()), ws.stack())),
            "v {r}x{c}"
        );
    }
    // Longer s is fine; only the first min(m, n) entries are written.
    let mut long = vec![-1.0; 8];
    B.svd(a.as_ref(), &mut long, None, None, ws.stack())
        .unwrap();
    assert_eq!(&long[..6], &[1.0; 6]);
    assert_eq!(&long[6..], &[-1.0; 2]);
}

#[test]
fn undersized_stack_is_an_error_not_a_panic() {
    let a = Mat::<f64>::identity(36, 42);
    // Sized for values only, then asked for full vectors.
    let mut ws = SvdWorkspace::for_backend(&B, &[(36, 42, Vectors::None, Vectors::None)]);
    let mut s = vec![0.0; 36];
    let mut v = Mat::<f64>::zeros(42, 42);
    let r = B.svd(a.as_ref(), &mut s, None, Some(v.as_mut()), ws.stack());
    assert!(matches!(r, Err(SvdError::Shape(_))), "{r:?}");
}

#[test]
fn workspace_covers_all_listed_shapes() {
    let shapes: Vec<_> = SIZES
        .iter()
        .map(|&(m, n)| (m, n, Vectors::Full, Vectors::Full))
        .collect();
    let mut ws = SvdWorkspace::for_backend(&B, &shapes);
    let mut rng = Rng::new(8);
    for &(m, n) in SIZES {
        let a = rng.gaussian_mat(m, n);
        let mut s = vec![0.0; m.min(n)];
        let mut u = Mat::<f64>::zeros(m, m);
        let mut v = Mat::<f64>::zeros(n, n);
        B.svd(
            a.as_ref(),
            &mut s,
            Some(u.as_mut()),
            Some(v.as_mut()),
            ws.stack(),
        )
        .unwrap();
        assert_descending_nonneg(&s);
    }
    assert_eq!(B.name(), "faer");
}

/// Outputs reused from an earlier call hold stale numbers; the result must not depend on them
/// (regression: a full V of a wide matrix came back wrong from a non-zero output buffer).
#[test]
fn stale_output_buffers_do_not_leak_into_the_result() {
    for (m, n) in [(6, 12), (12, 6), (3, 7), (6, 6), (30, 42)] {
        let a = faer::Mat::from_fn(m, n, |i, j| {
            ((i * 7 + j * 3) as f64).sin() + if i == j { 1.0 } else { 0.0 }
        });
        let k = m.min(n);
        let mut s = vec![0.0; k];
        let mut u = faer::Mat::<f64>::from_fn(m, m, |i, j| (i + 2 * j) as f64);
        let mut v = faer::Mat::<f64>::from_fn(n, n, |i, j| (3 * i + j) as f64);
        let mut ws = wsmap_svd::SvdWorkspace::for_backend(
            &wsmap_svd::FaerSvd,
            &[(m, n, wsmap_svd::Vectors::Full, wsmap_svd::Vectors::Full)],
        );
        use wsmap_svd::SvdBackend;
        wsmap_svd::FaerSvd
            .svd(
                a.as_ref(),
                &mut s,
                Some(u.as_mut()),
                Some(v.as_mut()),
                ws.stack(),
            )
            .unwrap();
        let eye_u = faer::Mat::<f64>::identity(m, m);
        let eye_v = faer::Mat::<f64>::identity(n, n);
        assert!(
            (u.transpose() * &u - eye_u).norm_l2() < 1e-12,
            "{m}x{n}: U not orthogonal"
        );
        assert!(
            (v.transpose() * &v - eye_v).norm_l2() < 1e-12,
            "{m}x{n}: V not orthogonal"
        );
        let us = faer::Mat::from_fn(m, n, |i, j| if j < k { u[(i, j)] * s[j] } else { 0.0 });
        assert!(
            (us * v.transpose() - &a).norm_l2() < 1e-12 * a.norm_l2(),
            "{m}x{n}: bad reconstruction"
        );
    }
}
