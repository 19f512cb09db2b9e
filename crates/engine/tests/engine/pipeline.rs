//! The pipeline gives the same numbers for any thread count, chunk size or shard split.

use std::sync::atomic::AtomicBool;

use wsmap_analysis::{Analyzer, Measure, Settings, TaskSelection};
use wsmap_engine::chunk::flag;
use wsmap_engine::maps::Aggregate;
use wsmap_engine::{pipeline, ChunkBuf, Evaluator, Plan, Worker};
use wsmap_mechanism::{load_mechanism, Mechanism};
use wsmap_sampler::{Axis, Grid, GridAxis, Sampler, Sobol};
use wsmap_svd::FaerSvd;
use wsmap_test_support::{robot, Rng};

fn ur5() -> wsmap_mechanism::Model {
    load_mechanism(robot("ur5.toml")).unwrap().model
}

fn sobol(model: &dyn Mechanism, n: u64) -> Sampler {
    let axes = model
        .config_columns()
        .iter()
        .map(|c| Axis::new(c.name.clone(), -3.0, 3.0))
        .collect();
    Sampler::Sobol(Sobol::new(axes, n, Some(7)).unwrap())
}

/// The run's bits (index, σ, measures, flags of each configuration), its aggregate, and the
/// chunks it handed on (start, end).
fn run(
    model: &dyn Mechanism,
    sampler: &Sampler,
    plan: &Plan,
) -> (Vec<u64>, Aggregate, Vec<(u64, u64)>) {
    let an = Analyzer::new(model, Settings::new(TaskSelection::parse("all").unwrap())).unwrap();
    let stop = AtomicBool::new(false);
    let mut bits = Vec::new();
    let mut cuts = Vec::new();
    let mut agg = Aggregate::new(Some(0.1), 1000, 97, 50);
    let progress = pipeline::run(
        Evaluator::new(model, &an, &FaerSvd),
        sampler,
        plan,
        &stop,
        |c: &ChunkBuf| {
            cuts.push((c.start, c.start + c.count as u64));
            for i in 0..c.count {
                bits.push(c.start + i as u64);
                bits.extend(c.sigma(i).iter().map(|x| x.to_bits()));
                bits.extend(Measure::ALL.map(|m| c.measure(i, m).to_bits()));
                bits.push(c.flags[i] as u64);
            }
            agg.add_chunk(c);
            Ok::<(), wsmap_engine::EngineError>(())
        },
    )
    .unwrap();
    assert!(progress.complete);
    assert_eq!(progress.covered, plan.range.end - plan.range.start);
    (bits, agg, cuts)
}

#[test]
fn results_do_not_depend_on_threads_or_chunking() {
    let model = ur5();
    let n = 3000;
    let s = sobol(&*model, n);
    let (a, agg_a, _) = run(&*model, &s, &Plan::new(0..n, 256, 1));
    let (b, agg_b, _) = run(&*model, &s, &Plan::new(0..n, 100, 2));
    let (c, agg_c, _) = run(&*model, &s, &Plan::new(0..n, 7, 3));
    assert_eq!(a, b);
    assert_eq!(a, c);
    assert_eq!(agg_a.totals, agg_b.totals);
    assert_eq!(agg_a.totals, agg_c.totals);
    assert_eq!(
        agg_a.voxels.as_ref().unwrap().sorted(),
        agg_c.voxels.as_ref().unwrap().sorted()
    );
    assert_eq!(agg_a.singular, agg_c.singular);
    assert_eq!(agg_a.ellipsoids, agg_c.ellipsoids);
    // Every configuration is valid: the ellipsoids are at the first 50 multiples of 97.
    let at: Vec<u64> = agg_b.ellipsoids.iter().map(|e| e.index).collect();
    assert_eq!(at, (0..n).step_by(97).take(50).collect::<Vec<_>>());
    assert_eq!(agg_a.totals.evaluated, n);
}

#[test]
fn shards_reproduce_the_full_run() {
    let model = ur5();
    let n = 1000;
    let s = sobol(&*model, n);
    let (full, _, _) = run(&*model, &s, &Plan::new(0..n, 64, 2));
    let mut joined = Vec::new();
    for k in 0..3 {
        let r = wsmap_sampler::shard(n, k, 3);
        joined.extend(run(&*model, &s, &Plan::new(r, 50, 2)).0);
    }
    assert_eq!(full, joined);
}

#[test]
fn shards_on_the_job_chunk_grid_reproduce_the_full_run_in_its_chunks() {
    let model = ur5();
    let n = 1000;
    let s = sobol(&*model, n);
    let (full, _, _) = run(&*model, &s, &Plan::new(0..n, 64, 2));
    let (mut joined, mut cuts) = (Vec::new(), Vec::new());
    for k in 0..3 {
        let plan = Plan::on_grid(wsmap_sampler::shard(n, k, 3), 64, 2);
        let (bits, _, chunks) = run(&*model, &s, &plan);
        joined.extend(bits);
        cuts.extend(chunks);
    }
    assert_eq!(full, joined);
    // The run's chunks (multiples of 64), cut at the shard edges (inside chunks: 1000 / 3).
    let mut want = Vec::new();
    for k in 0..3 {
        let r = wsmap_sampler::shard(n, k, 3);
        assert!(k == 0 || !r.start.is_multiple_of(64), "{r:?}");
        let mut a = r.start;
        while a < r.end {
            let b = ((a / 64 + 1) * 64).min(r.end);
            want.push((a, b));
            a = b;
        }
    }
    assert_eq!(cuts, want);
    for w in cuts.windows(2) {
        assert_eq!(w[0].1, w[1].0, "contiguous");
    }
    for &(a, b) in &cuts {
        assert!(a / 64 == (b - 1) / 64, "{a}..{b} within one chunk");
    }
}

#[test]
fn stopping_early_gives_a_contiguous_prefix() {
    let model = ur5();
    let n = 5000;
    let s = sobol(&*model, n);
    let an = Analyzer::new(&*model, Settings::new(TaskSelection::parse("all").unwrap())).unwrap();
    let stop = AtomicBool::new(false);
    let mut seen = Vec::new();
    let progress = pipeline::run(
        Evaluator::new(&*model, &an, &FaerSvd),
        &s,
        &Plan::new(0..n, 100, 2),
        &stop,
        |c: &ChunkBuf| {
            seen.push(c.start);
            if seen.len() == 5 {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            Ok::<(), wsmap_engine::EngineError>(())
        },
    )
    .unwrap();
    assert!(!progress.complete);
    assert!(progress.chunks >= 5);
    assert_eq!(
        seen,
        (0..progress.chunks).map(|k| k * 100).collect::<Vec<_>>()
    );
}

#[test]
fn a_consumer_error_stops_the_run_and_is_returned() {
    let model = ur5();
    let s = sobol(&*model, 2000);
    let an = Analyzer::new(&*model, Settings::new(TaskSelection::parse("all").unwrap())).unwrap();
    let stop = AtomicBool::new(false);
    let mut calls = 0;
    let r = pipeline::run(
        Evaluator::new(&*model, &an, &FaerSvd),
        &s,
        &Plan::new(0..2000, 100, 2),
        &stop,
        |_c: &ChunkBuf| {
            calls += 1;
            if calls == 3 {
                Err(wsmap_engine::EngineError::Threads("disk full".into()))
            } else {
                Ok(())
            }
        },
    );
    assert!(matches!(r, Err(wsmap_engine::EngineError::Threads(m)) if m == "disk full"));
    assert_eq!(calls, 3);
}

#[test]
fn batched_kernel_matches_per_matrix_evaluation() {
    // Task rows "all" (6 × 6) and "trans" (3 × 6, a row selection).
    for (task, m) in [("all", 6), ("trans", 3)] {
        let model = ur5();
        let n = 2000;
        let s = sobol(&*model, n);
        let mut settings = Settings::new(TaskSelection::parse(task).unwrap());
        settings.axes = false;
        settings.force_ellipsoid = false;
        let an = Analyzer::new(&*model, settings).unwrap();
        let jacobi = wsmap_svd::backend_by_name("jacobi").unwrap();
        let faer = wsmap_svd::backend_by_name("faer").unwrap();
        let batch = wsmap_svd::BatchJacobi::new();
        // Reference workers (one configuration at a time through `evaluate`) against the
        // lockstep ones: kinematics in lockstep with the batched kernel, and with per-matrix
        // faer.
        let mut plain = Worker::per_configuration(Evaluator::new(&*model, &an, jacobi));
        let mut fast = Worker::new(Evaluator::new(&*model, &an, jacobi).with_kernel(Some(&batch)));
        let mut plain_faer = Worker::per_configuration(Evaluator::new(&*model, &an, faer));
        let mut lockstep_faer = Worker::new(Evaluator::new(&*model, &an, faer));
        assert!(fast.is_batched() && !lockstep_faer.is_batched());
        let (mut a, mut b) = (ChunkBuf::new(512, 6, m), ChunkBuf::new(512, 6, m));
        let (mut c, mut d) = (ChunkBuf::new(512, 6, m), ChunkBuf::new(512, 6, m));
        for k in 0..(n / 500) {
            // Counts that leave lanes partly filled, with and without a second group of 8
            // for a paired decomposition (499 = 31·16 + 3, 493 = 30·16 + 8 + 5, 488 = 30·16 + 8).
            let count = [499, 493, 488, 500][k as usize];
            plain.run_chunk(&s, k, k * 500, count, &mut a);
            fast.run_chunk(&s, k, k * 500, count, &mut b);
            plain_faer.run_chunk(&s, k, k * 500, count, &mut c);
            lockstep_faer.run_chunk(&s, k, k * 500, count, &mut d);
            for i in 0..count {
                // Same matrix into the same backend: the same bits.
                assert_eq!(c.flags[i], d.flags[i]);
                assert_eq!(c.position[i], d.position[i]);
                assert_eq!(c.sigma(i), d.sigma(i), "{task}: faer, configuration {i}");
                for m in Measure::ALL {
                    let (x, y) = (c.measure(i, m), d.measure(i, m));
                    assert!(
                        x.to_bits() == y.to_bits(),
                        "{task}: faer measure {m:?}: {x} vs {y}"
                    );
                }
                assert_eq!(a.flags[i], b.flags[i]);
                // Lockstep kinematics reproduce `compute` bit for bit.
                assert_eq!(a.position[i], b.position[i], "{task}: configuration {i}");
                for (x, y) in a.sigma(i).iter().zip(b.sigma(i)) {
                    assert!((x - y).abs() <= 1e-13 * a.sigma(i)[0], "{task}: {x} vs {y}");
                }
                for m in Measure::ALL {
                    let (x, y) = (a.measure(i, m), b.measure(i, m));
                    assert!(
                        x == y || (x - y).abs() <= 1e-11 * x.abs().max(y.abs()),
                        "{task}: measure {m:?}: {x} vs {y}"
                    );
                }
            }
        }
    }
}

#[test]
fn batched_kernel_classifies_singular_configurations_like_the_reference() {
    // A grid through elbow = 0 and wrist 2 = 0 (both UR5 singularities, exactly) and the
    // shoulder singularity's neighbourhood: the lockstep path's lane-wise classification
    // (rank, flags, singularity kind, case) against one configuration at a time.
    let model = ur5();
    let counts = [3, 5, 5, 3, 5, 2];
    let axes = model
        .config_columns()
        .iter()
        .zip(counts)
        .map(|(c, k)| GridAxis::new(Axis::new(c.name.clone(), -1.5, 1.5), k))
        .collect();
    let s = Sampler::Grid(Grid::new(axes).unwrap());
    let n = s.len() as usize;
    let mut settings = Settings::new(TaskSelection::parse("all").unwrap());
    settings.axes = false;
    settings.force_ellipsoid = false;
    let an = Analyzer::new(&*model, settings).unwrap();
    let jacobi = wsmap_svd::backend_by_name("jacobi").unwrap();
    let batch = wsmap_svd::BatchJacobi::new();
    let mut plain = Worker::per_configuration(Evaluator::new(&*model, &an, jacobi));
    let mut fast = Worker::new(Evaluator::new(&*model, &an, jacobi).with_kernel(Some(&batch)));
    let (mut a, mut b) = (ChunkBuf::new(n, 6, 6), ChunkBuf::new(n, 6, 6));
    plain.run_chunk(&s, 0, 0, n, &mut a);
    fast.run_chunk(&s, 0, 0, n, &mut b);
    let singular = (0..n).filter(|&i| a.flags[i] & flag::SINGULAR != 0).count();
    assert!(
        singular > n / 3 && singular < n,
        "{singular} of {n} singular"
    );
    for i in 0..n {
        assert_eq!(a.flags[i], b.flags[i], "configuration {i}: {:?}", a.q(i));
        assert_eq!(a.singularity[i], b.singularity[i], "configuration {i}");
        assert_eq!(a.case[i], b.case[i], "configuration {i}");
        assert_eq!(a.position[i], b.position[i], "configuration {i}");
        for k in Measure::ALL {
            let (x, y) = (a.measure(i, k), b.measure(i, k));
            assert!(
                x == y || (x - y).abs() <= 1e-11 * x.abs().max(y.abs()).max(1e-300),
                "configuration {i}, measure {k:?}: {x} vs {y}"
            );
        }
    }
}

/// A serial model without lockstep kinematics (`[direct]`: the configuration is J_T itself)
/// takes the lane-batch path through `compute` lane by lane: the same numbers as one
/// configuration at a time, including rank-deficient, zero and tiny Jacobians.
#[test]
fn lane_batches_without_lockstep_kinematics_match_per_configuration() {
    let toml = "name = \"3 x 4 Jacobian\"\n[direct]\n\
        coordinates = [\"a\", \"b\", \"c\", \"d\"]\nactive = [true, true, true, true]\n\
        task_rows = 3\n";
    let model = wsmap_mechanism::load_mechanism_str(toml, "direct.toml")
        .unwrap()
        .model;
    assert!(model.batch_kinematics().is_none());
    // Rows of 12 values (J_T row-major): generic, zero, with two equal rows (rank 2), scaled
    // to 1e-200, and with one tiny row (σ_min near the decision band).
    let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
    let mut next = || rng.signed();
    let mut csv = String::new();
    for i in 0..3000 {
        let mut j: Vec<f64> = (0..12).map(|_| next()).collect();
        match i % 10 {
            3 => j.fill(0.0),
            5 => j.copy_within(0..4, 4),
            7 => j.iter_mut().for_each(|x| *x *= 1e-200),
            9 => j[8..].iter_mut().for_each(|x| *x *= 1e-9),
            _ => {}
        }
        let row: Vec<String> = j.iter().map(|x| format!("{x:e}")).collect();
        csv.push_str(&row.join(","));
        csv.push('\n');
    }
    let s = Sampler::List(wsmap_sampler::ExplicitList::from_csv_str(&csv, "j.csv", 12).unwrap());
    let mut settings = Settings::new(TaskSelection::parse("vx,vy,vz").unwrap());
    settings.axes = false;
    settings.force_ellipsoid = false;
    let an = Analyzer::new(&*model, settings).unwrap();
    let faer = wsmap_svd::backend_by_name("faer").unwrap();
    let jacobi = wsmap_svd::backend_by_name("jacobi").unwrap();
    let batch = wsmap_svd::BatchJacobi::new();
    let dq = s.dim();
    let n = 997;
    for (svd, kernel) in [(faer, None), (jacobi, Some(&batch))] {
        let mut plain = Worker::per_configuration(Evaluator::new(&*model, &an, svd));
        let mut lanes = Worker::new(Evaluator::new(&*model, &an, svd).with_kernel(kernel));
        assert_eq!(lanes.is_batched(), kernel.is_some());
        let (mut a, mut b) = (ChunkBuf::new(n, dq, 3), ChunkBuf::new(n, dq, 3));
        for k in 0..3 {
            plain.run_chunk(&s, k, k * n as u64, n, &mut a);
            lanes.run_chunk(&s, k, k * n as u64, n, &mut b);
            let singular = (0..n).filter(|&i| a.flags[i] & flag::SINGULAR != 0).count();
            assert!(singular >= n / 5, "{singular} singular");
            for i in 0..n {
                assert_eq!(a.flags[i], b.flags[i], "configuration {i}");
                assert_eq!(a.singularity[i], b.singularity[i]);
                for (x, y) in a.sigma(i).iter().zip(b.sigma(i)) {
                    let same = if kernel.is_none() {
                        x.to_bits() == y.to_bits()
                    } else {
                        (x - y).abs() <= 1e-13 * a.sigma(i)[0]
                    };
                    assert!(same, "configuration {i}: σ {x} vs {y}");
                }
                for m in Measure::ALL {
                    let (x, y) = (a.measure(i, m), b.measure(i, m));
                    let same = if kernel.is_none() {
                        x.to_bits() == y.to_bits()
                    } else {
                        x == y || (x - y).abs() <= 1e-11 * x.abs().max(y.abs())
                    };
                    assert!(same, "configuration {i}, {m:?}: {x} vs {y}");
                }
            }
        }
    }
}
