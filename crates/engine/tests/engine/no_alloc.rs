//! The per-configuration hot loop does not allocate: the binary's counting global allocator
//! (`alloc_count`) sees no allocation while a warmed-up worker evaluates chunks, for serial,
//! parallel and grasp models, and while it records configurations it cannot evaluate.
//!
//! The count is per thread, so the pipeline tests running beside this one cannot disturb it. It
//! still sees the whole hot loop: a `Worker` runs its chunks on the calling thread (the pipeline
//! gives each thread its own worker) and faer runs sequentially (`Par::Seq`), so no part of a
//! chunk runs on another thread.

use crate::alloc_count::allocations;

use wsmap_analysis::{Analyzer, Settings, TaskSelection};
use wsmap_engine::{ChunkBuf, Evaluator, Worker};
use wsmap_mechanism::{load_mechanism, load_mechanism_str, ConfigError, Mechanism};
use wsmap_sampler::{Axis, ExplicitList, Sampler, UniformRandom};
use wsmap_svd::FaerSvd;
use wsmap_test_support::robot;

/// Every path of the hot loop: per configuration with axes, scalar measures (lockstep
/// kinematics with faer per matrix, for serial arms), and the batched kernel.
fn check(file: &str, task: &str, axes: Vec<(f64, f64)>) {
    check_with(file, task, axes.clone(), None, true);
    check_with(file, task, axes.clone(), None, false);
    let batch = wsmap_svd::BatchJacobi::new();
    check_with(file, task, axes, Some(&batch), false);
}

fn check_with(
    file: &str,
    task: &str,
    axes: Vec<(f64, f64)>,
    batch: Option<&wsmap_svd::BatchJacobi>,
    with_axes: bool,
) {
    let model = load_mechanism(robot(file)).unwrap().model;
    let m: &dyn Mechanism = &*model;
    let mut settings = Settings::new(TaskSelection::parse(task).unwrap());
    settings.axes = with_axes;
    settings.force_ellipsoid = false;
    let an = Analyzer::new(m, settings).unwrap();
    let cols = m.config_columns();
    let axes = cols
        .iter()
        .zip(axes)
        .map(|(c, (lo, hi))| Axis::new(c.name.clone(), lo, hi))
        .collect();
    let s = Sampler::Random(UniformRandom::new(axes, 100_000, 3).unwrap());
    let mut w = Worker::new(Evaluator::new(m, &an, &FaerSvd).with_kernel(batch));
    let mut buf = ChunkBuf::new(512, s.dim(), an.task_dim());
    w.run_chunk(&s, 0, 0, 512, &mut buf); // warm-up: faer sizes its thread-local caches once
    let before = allocations();
    for k in 1..6 {
        w.run_chunk(&s, k, k * 512, 512, &mut buf);
    }
    let after = allocations();
    assert_eq!(buf.errors, 0, "{file}: {:?}", buf.first_error);
    assert_eq!(
        after - before,
        0,
        "{file}: {} allocations in 2560 configurations",
        after - before
    );
}

#[test]
fn hot_loop_does_not_allocate() {
    // The counter sees allocations on this thread.
    let before = allocations();
    drop(std::hint::black_box(vec![1u8; 16]));
    assert!(allocations() > before);

    check("ur5.toml", "all", vec![(-3.0, 3.0); 6]);
    check("panda.toml", "trans", vec![(-1.0, 1.0); 7]);
    let pose = vec![
        (-0.05, 0.05),
        (-0.05, 0.05),
        (0.65, 0.75),
        (-0.1, 0.1),
        (-0.1, 0.1),
        (-0.3, 0.3),
    ];
    check("hexapod.toml", "all", pose.clone());
    check(
        "three_finger_grasp.toml",
        "all",
        (0..9)
            .map(|i| [(-0.2, 0.2), (0.6, 1.0), (-1.6, -1.2)][i % 3])
            .collect(),
    );
}

/// Chunks in which every other configuration is infeasible (a zero-length leg): recording the
/// error, counting it and keeping the first must not allocate either.
#[test]
fn invalid_configurations_do_not_allocate() {
    // Leg 1 joins (1, 0, 0) to platform point (0.3, 0, 0): at x = 0.7 it has zero length.
    let toml = "name = \"zero leg\"\n[parallel]\n\
        base_points = [[1,0,0],[0,1,0],[-1,0,0],[0,-1,0],[0.7,0.7,0],[-0.7,-0.7,0]]\n\
        platform_points = [[0.3,0,0],[0,0.3,0],[-0.3,0,0],[0,-0.3,0],[0.2,-0.2,0],[-0.2,0.2,0]]\n\
        leg_min = 0.5\nleg_max = 0.9\n";
    let model = load_mechanism_str(toml, "zero_leg.toml").unwrap().model;
    let m: &dyn Mechanism = &*model;
    let mut csv = String::from("x,y,z,roll,pitch,yaw\n");
    for i in 0..512 {
        let (x, z) = if i % 2 == 0 {
            (0.7, 0.0)
        } else {
            (0.01 * (i % 7) as f64, 0.1)
        };
        csv.push_str(&format!("{x},0,{z},0,0,0\n"));
    }
    let s = Sampler::List(ExplicitList::from_csv_str(&csv, "rows.csv", 6).unwrap());
    for axes in [true, false] {
        let mut settings = Settings::new(TaskSelection::parse("all").unwrap());
        settings.axes = axes;
        let an = Analyzer::new(m, settings).unwrap();
        let mut w = Worker::new(Evaluator::new(m, &an, &FaerSvd));
        let mut buf = ChunkBuf::new(256, s.dim(), an.task_dim());
        w.run_chunk(&s, 0, 0, 256, &mut buf);
        let before = allocations();
        w.run_chunk(&s, 1, 256, 256, &mut buf);
        let after = allocations();
        assert_eq!(buf.errors, 128);
        let (at, err) = buf.first_error.clone().expect("an error is recorded");
        assert_eq!(at, 256);
        assert_eq!(err, ConfigError::LegZeroLength { leg: 1 }.into());
        assert_eq!(after - before, 0, "{} allocations", after - before);
        assert_eq!(buf.flags[1] & wsmap_engine::chunk::flag::VALID, 1);
    }
}
