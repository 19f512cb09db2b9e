//! Every SVD backend side by side on the engine's task-Jacobian shapes (6×6, 6×7), plus the
//! batched Jacobi through its batch API. Singular values only and with U (the ellipsoid axes).
//! Inputs are a pool of distinct Gaussian matrices, outputs preallocated, as in the engine.
//!
//! `cargo bench -p wsmap-benches --bench svd_backends` (add `--features wsmap-svd/lapack` for
//! the LAPACK rows). Throughput is per matrix, so the batch compares directly.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use faer::Mat;
use wsmap_benches::short_config;
use wsmap_svd::{backend_by_name, backend_names, BatchJacobi, SvdWorkspace, Vectors};
use wsmap_svd_bench::harness::Rng;

const SHAPES: &[(usize, usize)] = &[(6, 6), (6, 7)];
const POOL: usize = 64;

fn pool(m: usize, n: usize) -> Vec<Mat<f64>> {
    let mut rng = Rng::new(0x5EED ^ ((m as u64) << 8 | n as u64));
    (0..POOL).map(|_| rng.gaussian(m, n)).collect()
}

fn bench_backends(c: &mut Criterion) {
    for &(m, n) in SHAPES {
        let k = m.min(n);
        let mats = pool(m, n);
        let mut group = c.benchmark_group(format!("svd_backends/{m}x{n}"));
        group.throughput(Throughput::Elements(1));
        for &name in backend_names() {
            let b = backend_by_name(name).unwrap();
            let mut ws = SvdWorkspace::for_backend(
                b,
                &[
                    (m, n, Vectors::None, Vectors::None),
                    (m, n, Vectors::Thin, Vectors::None),
                ],
            );
            let mut s = vec![0.0; k];
            let mut u = Mat::<f64>::zeros(m, k);
            let mut i = 0;
            group.bench_function(BenchmarkId::new("singular_values", name), |bench| {
                bench.iter(|| {
                    i = (i + 1) % POOL;
                    b.singular_values(black_box(mats[i].as_ref()), &mut s, ws.stack())
                        .unwrap()
                })
            });
            group.bench_function(BenchmarkId::new("values_and_u", name), |bench| {
                bench.iter(|| {
                    i = (i + 1) % POOL;
                    b.svd(
                        black_box(mats[i].as_ref()),
                        &mut s,
                        Some(u.as_mut()),
                        None,
                        ws.stack(),
                    )
                    .unwrap()
                })
            });
        }
        // The batch: fill every lane, run, read every lane back, per iteration.
        for want_u in [false, true] {
            let bj = BatchJacobi::new();
            let mut ws = bj.workspace(m, n, want_u).unwrap();
            let lanes = ws.lanes();
            group.throughput(Throughput::Elements(lanes as u64));
            let mut s = vec![0.0; k];
            let mut i = 0;
            let what = if want_u {
                "values_and_u"
            } else {
                "singular_values"
            };
            let id = format!("{}-{}", BatchJacobi::NAME, bj.isa().name());
            group.bench_function(BenchmarkId::new(what, id), |bench| {
                bench.iter(|| {
                    for l in 0..lanes {
                        i = (i + 1) % POOL;
                        ws.set_lane(l, black_box(mats[i].as_ref())).unwrap();
                    }
                    ws.run(lanes).unwrap();
                    for l in 0..lanes {
                        ws.lane_singular_values(l, &mut s);
                        black_box(&s);
                    }
                })
            });
        }
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = short_config();
    targets = bench_backends
}
criterion_main!(benches);
