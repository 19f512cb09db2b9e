//! `SvdBackend::svd` must not touch the heap once workspace and outputs exist, counted by the
//! binary's per-thread counting allocator (`alloc_count`).

use crate::alloc_count::allocations as allocs;
use crate::common;

use common::{MatRng, Rng, SIZES};
use faer::Mat;
use wsmap_svd::{FaerSvd, SvdBackend, SvdWorkspace, Vectors};

struct Case {
    a: Mat<f64>,
    s: Vec<f64>,
    u: Option<Mat<f64>>,
    v: Option<Mat<f64>>,
}

#[test]
fn svd_calls_do_not_allocate() {
    // Sanity check of the counter itself, so that "0 allocations" below means something.
    let before = allocs();
    std::hint::black_box(vec![1u8; 16]);
    assert_eq!(allocs() - before, 1);

    let b = FaerSvd;
    let mut rng = Rng::new(21);
    let kinds = [Vectors::None, Vectors::Thin, Vectors::Full];
    let mut cases = Vec::new();
    let mut shapes = Vec::new();
    for &(m, n) in SIZES.iter().chain(&[(0, 6), (6, 0)]) {
        let k = m.min(n);
        for (cu, cv) in kinds
            .iter()
            .flat_map(|&u| kinds.iter().map(move |&v| (u, v)))
        {
            let cols = |kind, full| match kind {
                Vectors::None => None,
                Vectors::Thin => Some(k),
                Vectors::Full => Some(full),
            };
            cases.push(Case {
                a: rng.gaussian_mat(m, n),
                s: vec![0.0; k],
                u: cols(cu, m).map(|c| Mat::zeros(m, c)),
                v: cols(cv, n).map(|c| Mat::zeros(n, c)),
            });
            shapes.push((m, n, cu, cv));
        }
    }
    let mut ws = SvdWorkspace::for_backend(&b, &shapes);

    // One warm-up pass per thread. faer's larger matmuls go through private-gemm-x86, which on
    // its first use lazily detects the cache sizes (process-wide) and allocates a per-thread
    // packing buffer (~2× L3). That is one-time per thread, not per call; measured here as
    // ~490 allocations on the first 36×42 call and none afterwards.
    for c in &mut cases {
        b.svd(
            c.a.as_ref(),
            &mut c.s,
            c.u.as_mut().map(|u| u.as_mut()),
            c.v.as_mut().map(|v| v.as_mut()),
            ws.stack(),
        )
        .unwrap();
    }

    for round in 0..3 {
        for c in &mut cases {
            let before = allocs();
            let r = b.svd(
                c.a.as_ref(),
                &mut c.s,
                c.u.as_mut().map(|u| u.as_mut()),
                c.v.as_mut().map(|v| v.as_mut()),
                ws.stack(),
            );
            let n_alloc = allocs() - before;
            r.unwrap();
            assert_eq!(
                n_alloc,
                0,
                "round {round}: {}x{} allocated {n_alloc} times",
                c.a.nrows(),
                c.a.ncols()
            );
        }
        // singular_values goes through the same path.
        for c in &mut cases {
            let before = allocs();
            b.singular_values(c.a.as_ref(), &mut c.s, ws.stack())
                .unwrap();
            assert_eq!(allocs() - before, 0);
        }
    }
}
