//! The Jacobi backends (scalar and batched), gram, nalgebra's static shapes and LAPACK must
//! not touch the heap once workspaces and outputs exist, counted by the binary's per-thread
//! counting allocator (`alloc_count`).

use crate::alloc_count::allocations as allocs;
use crate::common;

use common::{MatRng, Rng};
use faer::Mat;
use wsmap_svd::{
    BatchJacobi, GramSvd, Isa, JacobiSvd, NalgebraSvd, SvdBackend, SvdWorkspace, Vectors,
};

struct Case {
    a: Mat<f64>,
    s: Vec<f64>,
    u: Option<Mat<f64>>,
    v: Option<Mat<f64>>,
}

/// A scratch-sizing shape: rows, columns, U and V requested.
type Shape = (usize, usize, Vectors, Vectors);

fn cases(rng: &mut Rng, shapes: &[(usize, usize)]) -> (Vec<Case>, Vec<Shape>) {
    let kinds = [Vectors::None, Vectors::Thin, Vectors::Full];
    let mut cases = Vec::new();
    let mut sizing = Vec::new();
    for &(m, n) in shapes {
        let k = m.min(n);
        for &cu in &kinds {
            for &cv in &kinds {
                let cols = |kind, full| match kind {
                    Vectors::None => None,
                    Vectors::Thin => Some(k),
                    Vectors::Full => Some(full),
                };
                let mut a = rng.gaussian_mat(m, n);
                if m > 1 && n > 1 {
                    // Rank-deficient half the time: exercises the basis completion.
                    if (cases.len() & 1) == 1 {
                        for i in 0..m {
                            a[(i, 1)] = a[(i, 0)];
                        }
                    }
                }
                cases.push(Case {
                    a,
                    s: vec![0.0; k],
                    u: cols(cu, m).map(|c| Mat::zeros(m, c)),
                    v: cols(cv, n).map(|c| Mat::zeros(n, c)),
                });
                sizing.push((m, n, cu, cv));
            }
        }
    }
    (cases, sizing)
}

fn assert_no_alloc(b: &dyn SvdBackend, shapes: &[(usize, usize)], warm_up: bool) {
    let mut rng = Rng::new(41);
    let (mut cases, sizing) = cases(&mut rng, shapes);
    let mut ws = SvdWorkspace::for_backend(b, &sizing);
    let call = |c: &mut Case, ws: &mut SvdWorkspace| {
        b.svd(
            c.a.as_ref(),
            &mut c.s,
            c.u.as_mut().map(|u| u.as_mut()),
            c.v.as_mut().map(|v| v.as_mut()),
            ws.stack(),
        )
        .unwrap()
    };
    if warm_up {
        for c in &mut cases {
            call(c, &mut ws);
        }
    }
    for c in &mut cases {
        let before = allocs();
        call(c, &mut ws);
        let n = allocs() - before;
        assert_eq!(
            n,
            0,
            "{}: {}x{} allocated {n} times",
            b.name(),
            c.a.nrows(),
            c.a.ncols()
        );
        let before = allocs();
        b.singular_values(c.a.as_ref(), &mut c.s, ws.stack())
            .unwrap();
        assert_eq!(allocs() - before, 0, "{} singular_values", b.name());
    }
}

#[test]
fn counter_works() {
    let before = allocs();
    std::hint::black_box(vec![1u8; 16]);
    assert_eq!(allocs() - before, 1);
}

const SHAPES: &[(usize, usize)] = &[
    (1, 1),
    (3, 3),
    (6, 6),
    (6, 7),
    (7, 6),
    (3, 12),
    (12, 3),
    (6, 12),
    (36, 42),
    (42, 36),
    (0, 5),
];

#[test]
fn jacobi_does_not_allocate() {
    // No warm-up: not even the first call may allocate (no lazily built state).
    assert_no_alloc(&JacobiSvd, SHAPES, false);
}

#[test]
fn gram_does_not_allocate() {
    assert_no_alloc(&GramSvd, SHAPES, false);
}

#[test]
fn nalgebra_static_shapes_do_not_allocate() {
    let statics: Vec<(usize, usize)> = (1..=7).flat_map(|n| [(3, n), (6, n)]).collect();
    assert!(statics
        .iter()
        .all(|&(m, n)| NalgebraSvd::is_static_shape(m, n)));
    assert_no_alloc(&NalgebraSvd, &statics, false);
}

#[cfg(feature = "lapack")]
#[test]
fn lapack_does_not_allocate_after_warm_up() {
    // OpenBLAS initialises itself (threads, buffers) on first use: warm up first.
    for b in [&wsmap_svd::LapackSvd::GESDD, &wsmap_svd::LapackSvd::GESVD] {
        assert_no_alloc(b, SHAPES, true);
    }
}

#[test]
fn batch_does_not_allocate() {
    let mut rng = Rng::new(42);
    for isa in Isa::ALL {
        let Some(bj) = BatchJacobi::with_isa(isa) else {
            continue;
        };
        for &(m, n) in &[(1, 1), (3, 3), (6, 6), (6, 7), (6, 12), (6, 3), (5, 2)] {
            for want_u in [false, true] {
                let mut ws = bj.workspace(m, n, want_u).unwrap();
                let mats: Vec<Mat<f64>> = (0..ws.lanes()).map(|_| rng.gaussian_mat(m, n)).collect();
                let mut s = vec![0.0; m.min(n)];
                let mut u = Mat::<f64>::zeros(m, m);
                let before = allocs();
                for count in [ws.lanes(), 1] {
                    for (l, a) in mats.iter().take(count).enumerate() {
                        ws.set_lane(l, a.as_ref()).unwrap();
                    }
                    ws.run(count).unwrap();
                    for l in 0..count {
                        ws.lane_singular_values(l, &mut s);
                        if want_u {
                            ws.lane_u(l, u.as_mut()).unwrap();
                        }
                    }
                }
                let n_alloc = allocs() - before;
                assert_eq!(
                    n_alloc, 0,
                    "{isa:?} {m}x{n} u={want_u}: {n_alloc} allocations"
                );
            }
        }
    }
}
