//! SVD kernel timings at the shapes wsmap sees: 3×3 / 6×6 task Jacobians, 6×7 redundant arms,
//! 36×42 stacked closed-chain constraint Jacobians. Everything is preallocated, as in the engine
//! hot loop, so the numbers are the kernel alone.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::Mat;
use wsmap_benches::short_config;
use wsmap_svd::{FaerSvd, SvdBackend, SvdWorkspace, Vectors};
use wsmap_svd_bench::harness::Rng;

const SIZES: &[(usize, usize)] = &[(3, 3), (6, 6), (6, 7), (36, 42)];

/// Deterministic dense input in [-1, 1) (the harness's SplitMix64), generic enough to be full
/// rank.
fn input(m: usize, n: usize) -> Mat<f64> {
    let mut rng = Rng::new(0x5EED_u64 ^ ((m as u64) << 32 | n as u64));
    Mat::from_fn(m, n, |_, _| 2.0 * rng.uniform() - 1.0)
}

fn bench_svd(c: &mut Criterion) {
    let b = FaerSvd;
    let mut group = c.benchmark_group("faer");
    for &(m, n) in SIZES {
        let a = input(m, n);
        let k = m.min(n);
        let mut s = vec![0.0; k];
        let mut u = Mat::<f64>::zeros(m, k);
        let mut v = Mat::<f64>::zeros(n, k);
        let mut ws = SvdWorkspace::for_backend(
            &b,
            &[
                (m, n, Vectors::None, Vectors::None),
                (m, n, Vectors::Thin, Vectors::Thin),
            ],
        );
        let id = format!("{m}x{n}");
        group.bench_function(BenchmarkId::new("singular_values", &id), |bench| {
            bench.iter(|| {
                b.singular_values(black_box(a.as_ref()), &mut s, ws.stack())
                    .unwrap()
            })
        });
        group.bench_function(BenchmarkId::new("thin_svd", &id), |bench| {
            bench.iter(|| {
                b.svd(
                    black_box(a.as_ref()),
                    &mut s,
                    Some(u.as_mut()),
                    Some(v.as_mut()),
                    ws.stack(),
                )
                .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = short_config();
    targets = bench_svd
}
criterion_main!(benches);
