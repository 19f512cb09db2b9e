//! The batched Jacobi against the scalar Jacobi (lane by lane, every shape up to 6 × 12, every
//! instruction set this CPU has, partially filled batches) and against independent checks of
//! its U.

use crate::common;

use common::*;
use faer::Mat;
use wsmap_svd::{svd_owned, BatchJacobi, Isa, JacobiSvd, SvdError, Vectors};

fn isas() -> Vec<BatchJacobi> {
    let v: Vec<BatchJacobi> = Isa::ALL
        .into_iter()
        .filter_map(BatchJacobi::with_isa)
        .collect();
    assert!(v.iter().any(|b| b.isa() == Isa::Portable));
    v
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
}

/// Mixed inputs for one batch: Gaussian, graded, rank-deficient.
fn input(rng: &mut Rng, m: usize, n: usize, lane: usize) -> Mat<f64> {
    match lane % 3 {
        0 => rng.gaussian_mat(m, n),
        1 => {
            let k = m.min(n);
            let s: Vec<f64> = (0..k)
                .map(|i| 10f64.powf(-8.0 * i as f64 / k as f64))
                .collect();
            with_spectrum(rng, m, n, &s)
        }
        _ => {
            let mut a = rng.gaussian_mat(m, n);
            for i in 0..m {
                a[(i, n - 1)] = a[(i, 0)];
            }
            a
        }
    }
}

#[test]
fn lanes_match_scalar_jacobi_for_all_shapes() {
    let mut rng = Rng::new(31);
    for bj in isas() {
        let lanes = bj.lanes();
        for m in 1..=BatchJacobi::MAX_ROWS {
            for n in 1..=BatchJacobi::MAX_COLS {
                for want_u in [false, true] {
                    let mut ws = bj.workspace(m, n, want_u).unwrap();
                    assert_eq!(ws.lanes(), lanes);
                    // Full, partial and single-lane batches through one reused workspace.
                    for count in [lanes, lanes - 1, 1, lanes / 2] {
                        let mats: Vec<Mat<f64>> =
                            (0..count).map(|l| input(&mut rng, m, n, l)).collect();
                        for (l, a) in mats.iter().enumerate() {
                            ws.set_lane(l, a.as_ref()).unwrap();
                        }
                        ws.run(count).unwrap();
                        for (l, a) in mats.iter().enumerate() {
                            let r = svd_owned(&JacobiSvd, a.as_ref(), Vectors::Full).unwrap();
                            let mut s = vec![0.0; m.min(n)];
                            ws.lane_singular_values(l, &mut s);
                            for (i, (&x, &y)) in s.iter().zip(&r.s).enumerate() {
                                assert!(
                                    rel_close(x, y, 1e-14),
                                    "{:?} {m}x{n} lane {l}/{count} σ{i}: {x:e} vs {y:e}",
                                    bj.isa()
                                );
                            }
                            // Same kernel, same operations: in fact bitwise equal.
                            assert_eq!(s, r.s, "{:?} {m}x{n} lane {l}", bj.isa());
                            if want_u {
                                let mut u = Mat::zeros(m, m);
                                ws.lane_u(l, u.as_mut()).unwrap();
                                assert_eq!(&u, r.u.as_ref().unwrap(), "{:?} {m}x{n}", bj.isa());
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn batch_u_is_an_orthonormal_basis_of_left_singular_vectors() {
    // Independent of the scalar backend: UᵀU = I, ‖Aᵀ u_j‖ = σ_j, and for tall matrices the
    // trailing columns span the left null space.
    let mut rng = Rng::new(32);
    let bj = BatchJacobi::new();
    for &(m, n) in &[
        (3, 3),
        (6, 6),
        (6, 7),
        (3, 12),
        (6, 12),
        (6, 2),
        (5, 3),
        (1, 4),
    ] {
        let mut ws = bj.workspace(m, n, true).unwrap();
        let mats: Vec<Mat<f64>> = (0..ws.lanes()).map(|l| input(&mut rng, m, n, l)).collect();
        for (l, a) in mats.iter().enumerate() {
            ws.set_lane(l, a.as_ref()).unwrap();
        }
        ws.run(mats.len()).unwrap();
        for (l, a) in mats.iter().enumerate() {
            let mut u = Mat::zeros(m, m);
            ws.lane_u(l, u.as_mut()).unwrap();
            let mut s = vec![0.0; m.min(n)];
            ws.lane_singular_values(l, &mut s);
            assert_descending_nonneg(&s);
            assert!(
                orthonormality_error(u.as_ref()) <= 1e-13,
                "{m}x{n} lane {l}"
            );
            let norm_a = frob(a.as_ref());
            for j in 0..m {
                let got = apply_col_norm(a.transpose(), u.as_ref(), j);
                let want = s.get(j).copied().unwrap_or(0.0);
                assert!(
                    (got - want).abs() <= 1e-13 * norm_a,
                    "{m}x{n} lane {l}: ‖Aᵀu_{j}‖ = {got:e}, σ = {want:e}"
                );
            }
        }
    }
}

#[test]
fn soa_input_and_output_layout() {
    // Entry (i, j) of lane l at (i·n + j)·lanes + l, in and out.
    let bj = BatchJacobi::new();
    let (m, n) = (2, 3);
    let mut ws = bj.workspace(m, n, true).unwrap();
    let lanes = ws.lanes();
    for l in 0..lanes {
        // Lane l: diag(l + 1, 1/2) padded with zeros.
        let a = Mat::from_fn(m, n, |i, j| match (i, j) {
            (0, 0) => (l + 1) as f64,
            (1, 1) => 0.5,
            _ => 0.0,
        });
        for i in 0..m {
            for j in 0..n {
                ws.input_mut()[(i * n + j) * lanes + l] = a[(i, j)];
            }
        }
    }
    ws.run(lanes).unwrap();
    for l in 0..lanes {
        assert_eq!(ws.singular_values()[l], (l + 1) as f64);
        assert_eq!(ws.singular_values()[lanes + l], 0.5);
        // U = identity up to signs for a diagonal input.
        assert_eq!(ws.u()[l].abs(), 1.0);
        assert_eq!(ws.u()[(m + 1) * lanes + l].abs(), 1.0);
    }
}

#[test]
fn run_from_reads_an_outside_buffer_like_its_own_input() {
    let mut rng = Rng::new(0x0F0F);
    for bj in isas() {
        for (m, n) in [(6, 6), (3, 6), (6, 7)] {
            let mut ws = bj.workspace(m, n, false).unwrap();
            let lanes = ws.lanes();
            let outside: Vec<f64> = (0..m * n * lanes).map(|_| rng.normal()).collect();
            ws.input_mut().copy_from_slice(&outside);
            ws.run(lanes).unwrap();
            let own = ws.singular_values().to_vec();
            ws.input_mut().fill(0.0);
            ws.run_from(&outside).unwrap();
            assert_eq!(ws.singular_values(), &own[..], "{:?} {m}x{n}", bj.isa());
            assert!(
                ws.input_mut().iter().all(|&x| x == 0.0),
                "own input untouched"
            );
            assert!(matches!(
                ws.run_from(&outside[1..]),
                Err(SvdError::Shape(_))
            ));
        }
    }
}

#[test]
fn errors() {
    let bj = BatchJacobi::new();
    assert!(matches!(bj.workspace(7, 3, false), Err(SvdError::Shape(_))));
    assert!(matches!(
        bj.workspace(3, 13, false),
        Err(SvdError::Shape(_))
    ));
    assert!(matches!(bj.workspace(0, 3, false), Err(SvdError::Shape(_))));
    let mut ws = bj.workspace(3, 4, false).unwrap();
    let lanes = ws.lanes();
    assert!(matches!(ws.run(lanes + 1), Err(SvdError::Shape(_))));
    let a = Mat::<f64>::zeros(4, 3);
    assert!(matches!(
        ws.set_lane(0, a.as_ref()),
        Err(SvdError::Shape(_))
    ));
    let a = Mat::<f64>::zeros(3, 4);
    assert!(matches!(
        ws.set_lane(lanes, a.as_ref()),
        Err(SvdError::Shape(_))
    ));
    let mut u = Mat::<f64>::zeros(3, 3);
    assert!(matches!(ws.lane_u(0, u.as_mut()), Err(SvdError::Shape(_))));
    // A non-finite entry in a used lane is an error; in an unused lane it is ignored (unused
    // lanes are reset).
    let mut bad = Mat::from_fn(3, 4, |i, j| (i * 4 + j) as f64);
    bad[(1, 2)] = f64::NAN;
    ws.set_lane(1, bad.as_ref()).unwrap();
    assert_eq!(ws.run(2), Err(SvdError::NonFinite));
    assert!(ws.run(1).is_ok());
}

#[test]
fn names_and_detection() {
    assert_eq!(BatchJacobi::NAME, "jacobi-batch");
    let detected = BatchJacobi::new();
    assert!(detected.isa().is_available());
    assert_eq!(detected.lanes(), wsmap_svd::BatchJacobi::MAX_LANES);
    let batch = |name| wsmap_svd::resolve(name).ok().and_then(|b| b.batch());
    assert_eq!(batch("jacobi-batch"), Some(detected));
    assert_eq!(
        batch("jacobi-batch-portable").map(|b| b.isa()),
        Some(Isa::Portable)
    );
    assert_eq!(batch("jacobi"), None);
    for (isa, name) in Isa::ALL.into_iter().zip(BatchJacobi::ISA_NAMES) {
        assert_eq!(
            batch(name).map(|b| b.isa()),
            isa.is_available().then_some(isa)
        );
    }
}

#[test]
fn counted_runs_give_the_same_values_and_count_the_work() {
    let mut rng = Rng::new(3);
    let bj = BatchJacobi::new();
    let mut ws = bj.workspace(6, 7, false).unwrap();
    let lanes = ws.lanes();
    for l in 0..lanes {
        ws.set_lane(l, rng.gaussian_mat(6, 7).as_ref()).unwrap();
    }
    ws.run(lanes).unwrap();
    let s = ws.singular_values().to_vec();
    let (gaussian, f32_flops) = ws.count_flops(lanes).unwrap();
    assert_eq!(
        ws.singular_values(),
        &s[..],
        "same values on the counting lanes"
    );
    assert!(gaussian > 0 && f32_flops > 0);
    // A diagonal matrix needs no rotation at all: far less work than Gaussian ones.
    let d = Mat::from_fn(6, 7, |i, j| if i == j { 1.0 + i as f64 } else { 0.0 });
    for l in 0..lanes {
        ws.set_lane(l, d.as_ref()).unwrap();
    }
    let (diagonal, diagonal_f32) = ws.count_flops(lanes).unwrap();
    assert!(diagonal < gaussian / 2, "{diagonal} vs {gaussian}");
    assert_eq!(diagonal_f32, 0);
}
