//! `table::evaluate` (behind `wsmap eval` and Python's `evaluate`) against the reference:
//! `Mechanism::compute` and `Analyzer::evaluate` one configuration at a time, column by column
//! and bit for bit, on the lane-batch path (UR5) and the general one (the hexapod, and the
//! UR5 with principal axes), for one and two threads; rows out of range are refused.

use wsmap_analysis::{Analyzer, Settings, TaskSelection};
use wsmap_engine::table;
use wsmap_engine::Evaluator;
use wsmap_mechanism::{load_mechanism, Mechanism};
use wsmap_test_support::{robot, Rng};

/// Rows around the mechanism's home (parallel) or over ±3 rad, with exact zeros (the UR5's
/// elbow and wrist singularities) in some.
fn rows(model: &dyn Mechanism, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    let dq = model.config_columns().len();
    let mut q = Vec::with_capacity(n * dq);
    for i in 0..n {
        for j in 0..dq {
            let v = match model.home() {
                Some(h) => h[j] + 0.02 * rng.signed(),
                None if i % 7 == j => 0.0,
                None => 3.0 * rng.signed(),
            };
            q.push(v);
        }
    }
    q
}

fn check(file: &str, axes: bool, n: usize) {
    let model = load_mechanism(robot(file)).unwrap().model;
    let model: &dyn Mechanism = &*model;
    let mut settings = Settings::new(TaskSelection::parse("all").unwrap());
    settings.axes = axes;
    let an = Analyzer::new(model, settings).unwrap();
    let backend = wsmap_svd::resolve("jacobi-batch").unwrap();
    let kernel = backend.batch();
    let ev = Evaluator::new(model, &an, backend.per_matrix()).with_kernel(kernel.as_ref());
    let dq = model.config_columns().len();
    let q = rows(model, n, 0x5eed);
    let t = table::evaluate(ev, &q, dq, 2).unwrap();
    assert_eq!(
        t,
        table::evaluate(ev, &q, dq, 1).unwrap(),
        "{file}: threads"
    );
    assert_eq!(t.rows, n);
    assert!(t.first_error.is_none());
    let (mut data, mut ws) = (model.new_data(), an.workspace(backend.per_matrix()));
    let mut singular = 0;
    for i in 0..n {
        model.compute(&q[i * dq..(i + 1) * dq], &mut data).unwrap();
        let e = an.evaluate(&data, &mut ws, backend.per_matrix()).unwrap();
        let r = t.row(i).unwrap();
        let m = e.m;
        let same = |a: &[f64], b: &[f64]| {
            a.iter()
                .map(|x| x.to_bits())
                .eq(b.iter().map(|x| x.to_bits()))
        };
        assert!(
            same(r.sigma, e.sigma()),
            "{file} row {i}: σ {:?} vs {:?}",
            r.sigma,
            e.sigma()
        );
        assert!(same(r.force, &e.force[..m]), "{file} row {i}: force");
        assert!(
            same(&r.measures, &e.measures.values()),
            "{file} row {i}: measures"
        );
        assert_eq!(r.case, e.case as u8);
        assert_eq!(
            (r.stable, r.manipulable, r.singular),
            (e.stable, e.manipulable, e.singular)
        );
        assert_eq!(r.singularity, e.singularity.map_or(0, |s| s as u8 + 1));
        assert_eq!(r.rank as usize, e.rank);
        let counts = (r.unbounded, r.passive_motions, r.feasible_dim);
        assert_eq!(
            counts,
            (
                e.unbounded as u32,
                e.passive_motions as u32,
                e.feasible_dim as u32
            )
        );
        if axes {
            let want: Vec<f64> = e.axes[..m].iter().flat_map(|a| a[..m].to_vec()).collect();
            assert!(same(r.axes.unwrap(), &want), "{file} row {i}: axes");
        } else {
            assert!(r.axes.is_none());
        }
        singular += r.singular as usize;
    }
    if model.home().is_none() {
        assert!(singular >= n / 7, "{file}: {singular} singular rows");
    }
}

#[test]
fn lane_batches_equal_one_configuration_at_a_time() {
    check("ur5.toml", false, 3001);
}

#[test]
fn principal_axes_and_parallel_mechanisms_equal_the_reference() {
    check("ur5.toml", true, 500);
    check("hexapod.toml", false, 1500);
    check("three_finger_grasp.toml", false, 700);
}

#[test]
fn rows_out_of_range_are_invalid_and_the_rest_unchanged() {
    let model = load_mechanism(robot("ur5.toml")).unwrap().model;
    let model: &dyn Mechanism = &*model;
    let mut settings = Settings::new(TaskSelection::parse("all").unwrap());
    settings.axes = false;
    let an = Analyzer::new(model, settings).unwrap();
    let backend = wsmap_svd::resolve("jacobi-batch").unwrap();
    let kernel = backend.batch();
    let ev = Evaluator::new(model, &an, backend.per_matrix()).with_kernel(kernel.as_ref());
    let q = rows(model, 2500, 3);
    let good = table::evaluate(ev, &q, 6, 2).unwrap();
    let mut bad = q.clone();
    bad[1500 * 6 + 2] = -2e6; // the second chunk
    bad[1501 * 6 + 5] = f64::NAN;
    bad[2400 * 6] = 1e300;
    let t = table::evaluate(ev, &bad, 6, 2).unwrap();
    assert_eq!(t.errors, 3);
    let (row, e) = t.first_error.as_ref().unwrap();
    assert_eq!(*row, 1500);
    assert_eq!(
        e.describe(model),
        "configuration value elbow = -2000000.0 is outside [-1e6, 1e6]"
    );
    for i in 0..2500 {
        if [1500, 1501, 2400].contains(&i) {
            assert!(!t.valid[i] && t.sigma[i * 6].is_nan() && t.case[i] == 0);
            continue;
        }
        let (a, b) = (good.row(i).unwrap(), t.row(i).unwrap());
        assert_eq!(a.sigma, b.sigma, "row {i}");
        assert_eq!(
            a.measures.map(f64::to_bits),
            b.measures.map(f64::to_bits),
            "row {i}"
        );
    }
}
