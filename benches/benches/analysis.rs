//! The analysis paths side by side: the Stewart platform's 42-coordinate form through the dense
//! null-space path vs the per-leg elimination; UR5 serial fast path vs general path; one
//! whole UR5 map chunk (sampling + kinematics + analysis) per configuration.

use criterion::{criterion_group, criterion_main, Criterion};
use wsmap_analysis::{Analyzer, Settings, TaskSelection};
use wsmap_benches::robot;
use wsmap_engine::{ChunkBuf, Evaluator, Worker};
use wsmap_mechanism::{Form, Mechanism, Model};
use wsmap_sampler::{Axis, Sampler, Sobol};
use wsmap_svd::FaerSvd;

fn paths(c: &mut Criterion) {
    let Model::Parallel(hex) = robot("hexapod.toml") else {
        panic!()
    };
    let legs = hex.with_form(Form::Legs { no_spin: true });
    let ur5 = robot("ur5.toml");
    let cases: Vec<(&str, &dyn Mechanism, Vec<f64>)> = vec![
        (
            "stewart42",
            &legs,
            vec![0.02, -0.01, 0.72, 0.05, -0.03, 0.1],
        ),
        ("ur5", &*ur5, vec![0.3, -1.1, 1.4, -0.2, 0.9, 0.4]),
    ];
    let mut g = c.benchmark_group("analysis");
    g.sample_size(20)
        .measurement_time(std::time::Duration::from_secs(2));
    for (name, m, q) in cases {
        let an = Analyzer::new(m, Settings::new(TaskSelection::parse("all").unwrap())).unwrap();
        let mut data = m.new_data();
        m.compute(&q, &mut data).unwrap();
        let mut ws = an.workspace(&FaerSvd);
        g.bench_function(format!("{name}/dense"), |b| {
            b.iter(|| an.evaluate_general(&data, &mut ws, &FaerSvd).unwrap())
        });
        g.bench_function(format!("{name}/fast"), |b| {
            b.iter(|| an.evaluate(&data, &mut ws, &FaerSvd).unwrap())
        });
        // End to end per configuration: the model's kinematics (for the 42-coordinate form this
        // includes the per-leg elimination) plus each path.
        g.bench_function(format!("{name}/kinematics+dense"), |b| {
            b.iter(|| {
                m.compute(&q, &mut data).unwrap();
                an.evaluate_general(&data, &mut ws, &FaerSvd).unwrap()
            })
        });
        g.bench_function(format!("{name}/kinematics+fast"), |b| {
            b.iter(|| {
                m.compute(&q, &mut data).unwrap();
                an.evaluate(&data, &mut ws, &FaerSvd).unwrap()
            })
        });
    }
    g.finish();
}

fn map_chunk(c: &mut Criterion) {
    let ur5 = robot("ur5.toml");
    let mut s = Settings::new(TaskSelection::parse("all").unwrap());
    s.axes = false;
    let an = Analyzer::new(&*ur5, s).unwrap();
    let axes = ur5
        .config_columns()
        .iter()
        .map(|c| Axis::new(c.name.clone(), -3.1, 3.1))
        .collect();
    let sampler = Sampler::Sobol(Sobol::new(axes, 1 << 20, Some(1)).unwrap());
    let mut w = Worker::new(Evaluator::new(&*ur5, &an, &FaerSvd));
    let mut buf = ChunkBuf::new(1024, 6, 6);
    let mut g = c.benchmark_group("map");
    g.sample_size(10)
        .measurement_time(std::time::Duration::from_secs(3));
    g.throughput(criterion::Throughput::Elements(1024));
    g.bench_function("ur5_chunk_1024", |b| {
        b.iter(|| w.run_chunk(&sampler, 0, 0, 1024, &mut buf))
    });
    g.finish();
}

criterion_group!(benches, paths, map_chunk);
criterion_main!(benches);
