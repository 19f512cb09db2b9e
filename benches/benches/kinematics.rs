//! Serial-arm kinematics per configuration: `Mechanism::compute` (forward kinematics plus the
//! 6 × n geometric Jacobian, as the map job calls it) for UR5 and Panda over a pool of random
//! configurations, next to the lockstep `BatchKinematics::compute_batch` of 8 (the detected
//! instruction set, and each one forced), the generic `Chain::forward` + `Chain::jacobian`
//! path and the bare libm `sin_cos` calls every configuration needs (the floor). Throughput is
//! per configuration throughout.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::DAffine3;
use wsmap_benches::{configuration_pool, robot};
use wsmap_mechanism::{Mechanism, Model, BATCH_LANES};
use wsmap_svd::{Arch, Isa};

const POOL: usize = 1024;

fn pool(m: &dyn Mechanism) -> Vec<f64> {
    configuration_pool(m, POOL)
}

fn kinematics(c: &mut Criterion) {
    let mut g = c.benchmark_group("kinematics");
    g.sample_size(30)
        .measurement_time(std::time::Duration::from_secs(2))
        .throughput(Throughput::Elements(POOL as u64));
    for (name, file) in [("ur5", "ur5.toml"), ("panda", "panda.toml")] {
        let Model::Serial(arm) = robot(file) else {
            panic!("{file} is not a serial arm")
        };
        let n = arm.config_columns().len();
        let qs = pool(&arm);
        let mut data = arm.new_data();
        g.bench_function(format!("{name}/compute"), |b| {
            b.iter(|| {
                for q in qs.chunks_exact(n) {
                    arm.compute(black_box(q), &mut data).unwrap();
                    black_box(&data.jt);
                }
            })
        });
        let bk = arm.batch_kinematics().unwrap();
        let mut batch = bk.new_batch_data();
        // The batches as the engine would form them: slices into the configuration pool.
        let batches: Vec<Vec<&[f64]>> = qs
            .chunks_exact(n * BATCH_LANES)
            .map(|b| b.chunks_exact(n).collect())
            .collect();
        g.bench_function(format!("{name}/compute_batch8"), |b| {
            b.iter(|| {
                for qs in &batches {
                    bk.compute_batch(Arch::detect(), black_box(qs), &mut batch);
                    black_box(&batch.jt);
                }
            })
        });
        for arch in Isa::available().into_iter().filter_map(Arch::new) {
            g.bench_function(format!("{name}/compute_batch8_{}", arch.isa()), |b| {
                b.iter(|| {
                    for qs in &batches {
                        arm.compute_batch_with(arch, black_box(qs), &mut batch);
                        black_box(&batch.jt);
                    }
                })
            });
        }
        let chain = arm.chain();
        let mut frames = vec![DAffine3::IDENTITY; n];
        let mut jt = faer::Mat::<f64>::zeros(6, n);
        g.bench_function(format!("{name}/chain_generic"), |b| {
            b.iter(|| {
                for q in qs.chunks_exact(n) {
                    let tool = chain.forward(black_box(q), &mut frames);
                    chain.jacobian(&frames, tool.translation, jt.as_mut());
                    black_box(&jt);
                }
            })
        });
        g.bench_function(format!("{name}/sincos_only"), |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for &x in &qs {
                    let (s, c) = black_box(x).sin_cos();
                    acc += s + c;
                }
                acc
            })
        });
    }
    g.finish();
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
