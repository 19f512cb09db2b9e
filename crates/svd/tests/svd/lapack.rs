//! LAPACK backends (feature `lapack`): the generic checks in `backends.rs` cover them through
//! the registry; these cover what is specific to the drivers.
#![cfg(feature = "lapack")]

use crate::common;

use common::*;
use faer::Mat;
use wsmap_svd::{
    backend_by_name, LapackDriver, LapackSvd, SvdBackend, SvdError, SvdWorkspace, Vectors,
};

#[test]
fn registered_under_both_names() {
    assert_eq!(
        backend_by_name("lapack-dgesdd").unwrap().name(),
        "lapack-dgesdd"
    );
    assert_eq!(
        backend_by_name("lapack-dgesvd").unwrap().name(),
        "lapack-dgesvd"
    );
    assert_eq!(LapackSvd::GESDD.driver(), LapackDriver::Gesdd);
    assert_eq!(LapackSvd::GESVD.driver(), LapackDriver::Gesvd);
}

#[test]
fn one_factor_at_a_time() {
    // dgesvd computes U and Vᵀ independently, dgesdd both or neither: every combination must
    // fill exactly the requested factors, correctly.
    let mut rng = Rng::new(51);
    for b in [LapackSvd::GESDD, LapackSvd::GESVD] {
        for &(m, n) in &[(6, 7), (7, 6), (36, 42)] {
            let k = m.min(n);
            let truth = random_spectrum(&mut rng, k);
            let a = with_spectrum(&mut rng, m, n, &truth);
            for (cu, cv) in [
                (Vectors::Full, Vectors::None),
                (Vectors::None, Vectors::Thin),
                (Vectors::Thin, Vectors::Full),
            ] {
                let mut ws = SvdWorkspace::new(b.scratch_req(m, n, cu, cv));
                let cols = |kind, full| match kind {
                    Vectors::None => None,
                    Vectors::Thin => Some(k),
                    Vectors::Full => Some(full),
                };
                let mut s = vec![0.0; k];
                let mut u = cols(cu, m).map(|c| Mat::<f64>::zeros(m, c));
                let mut v = cols(cv, n).map(|c| Mat::<f64>::zeros(n, c));
                b.svd(
                    a.as_ref(),
                    &mut s,
                    u.as_mut().map(|x| x.as_mut()),
                    v.as_mut().map(|x| x.as_mut()),
                    ws.stack(),
                )
                .unwrap();
                for (g, w) in s.iter().zip(&truth) {
                    assert!((g - w).abs() <= 1e-12 * truth[0], "{} {m}x{n}", b.name());
                }
                // Each computed column is a singular vector: ‖Aᵀu_j‖ = σ_j, ‖A v_j‖ = σ_j (0
                // beyond min(m, n)).
                if let Some(u) = &u {
                    assert!(orthonormality_error(u.as_ref()) <= 1e-12);
                    for j in 0..u.ncols() {
                        let want = s.get(j).copied().unwrap_or(0.0);
                        let got = apply_col_norm(a.transpose(), u.as_ref(), j);
                        assert!((got - want).abs() <= 1e-12 * truth[0], "{} u{j}", b.name());
                    }
                }
                if let Some(v) = &v {
                    assert!(orthonormality_error(v.as_ref()) <= 1e-12);
                    for j in 0..v.ncols() {
                        let want = s.get(j).copied().unwrap_or(0.0);
                        let got = apply_col_norm(a.as_ref(), v.as_ref(), j);
                        assert!((got - want).abs() <= 1e-12 * truth[0], "{} v{j}", b.name());
                    }
                }
            }
        }
    }
}

#[test]
fn stack_sized_for_less_is_an_error() {
    let a = Mat::from_fn(36, 42, |i, j| ((i * 5 + j * 3) % 11) as f64);
    for b in [LapackSvd::GESDD, LapackSvd::GESVD] {
        let mut ws = SvdWorkspace::new(b.scratch_req(36, 42, Vectors::None, Vectors::None));
        let mut s = vec![0.0; 36];
        let mut u = Mat::<f64>::zeros(36, 36);
        let mut v = Mat::<f64>::zeros(42, 42);
        let r = b.svd(
            a.as_ref(),
            &mut s,
            Some(u.as_mut()),
            Some(v.as_mut()),
            ws.stack(),
        );
        assert!(matches!(r, Err(SvdError::Shape(_))), "{}: {r:?}", b.name());
    }
}
