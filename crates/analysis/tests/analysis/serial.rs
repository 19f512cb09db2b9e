//! Serial arms: closed-form manipulability, known singularities, fast path = general path.

use crate::common::*;

use wsmap_analysis::{Case, Singularity};

#[test]
fn planar_2r_yoshikawa_is_l1_l2_abs_sin_theta2() {
    let r = load("planar_2r.toml");
    let (l1, l2) = (1.0, 0.8);
    for i in 0..41 {
        for j in 0..41 {
            let t1 = -3.0 + 6.0 * i as f64 / 40.0;
            let t2 = -3.1 + 6.2 * j as f64 / 40.0;
            let ev = eval(&*r.model, "vx,vy", &[t1, t2]);
            let w = l1 * l2 * t2.sin().abs();
            let got = ev.measures.yoshikawa;
            assert!(
                (got - w).abs() <= 1e-12 * w.max(1e-300) || (w < 1e-15 && got < 1e-15),
                "θ = ({t1}, {t2}): w = {got}, expected {w}"
            );
        }
    }
}

#[test]
fn planar_2r_is_singular_when_stretched() {
    let r = load("planar_2r.toml");
    let ev = eval(&*r.model, "vx,vy", &[0.3, 0.0]);
    assert!(ev.singular && ev.stable && !ev.manipulable);
    assert_eq!(ev.singularity, Some(Singularity::I));
    assert_eq!(ev.rank, 1);
}

fn assert_wrist_or_elbow_singular(file: &str, q: &[f64]) {
    let r = load(file);
    let ev = eval(&*r.model, "all", q);
    assert!(
        ev.singular,
        "{file} at {q:?} should be singular: σ = {:?}",
        ev.sigma()
    );
    assert_eq!(ev.case, Case::One);
    assert_eq!(ev.singularity, Some(Singularity::I));
    assert!(
        ev.measures.sigma_min <= 1e-13 * ev.measures.sigma_max,
        "{file}: σ_min = {} not at round-off (σ_max = {})",
        ev.measures.sigma_min,
        ev.measures.sigma_max
    );
}

#[test]
fn known_singularities_are_flagged() {
    let mut rng = Rng::new(7);
    for _ in 0..20 {
        let mut q: Vec<f64> = (0..6).map(|_| rng.range(-2.5, 2.5)).collect();
        // Puma 560 wrist: θ5 = 0 (axes 4 and 6 aligned).
        let mut p = q.clone();
        p[4] = 0.0;
        assert_wrist_or_elbow_singular("puma560.toml", &p);
        // UR5 wrist: θ5 = 0.
        q[4] = 0.0;
        assert_wrist_or_elbow_singular("ur5.toml", &q);
        // UR5 elbow: θ3 = 0 (arm stretched).
        let mut e: Vec<f64> = (0..6).map(|_| rng.range(-2.5, 2.5)).collect();
        e[2] = 0.0;
        assert_wrist_or_elbow_singular("ur5.toml", &e);
    }
}

#[test]
fn generic_configurations_are_not_singular() {
    let mut rng = Rng::new(11);
    for file in ["ur5.toml", "puma560.toml", "panda.toml", "iiwa14.toml"] {
        let r = load(file);
        let mut singular = 0;
        for _ in 0..200 {
            let q = random_q(&*r.model, &mut rng);
            let ev = eval(&*r.model, "all", &q);
            assert_eq!(ev.case, Case::One);
            assert!(ev.stable);
            singular += ev.singular as usize;
        }
        assert_eq!(
            singular, 0,
            "{file}: random configurations flagged singular"
        );
    }
}

#[test]
fn serial_fast_path_matches_general_path() {
    let mut rng = Rng::new(3);
    for file in [
        "ur5.toml",
        "panda.toml",
        "iiwa14.toml",
        "planar_3r.toml",
        "puma560.toml",
    ] {
        let r = load(file);
        for task in ["all", "trans", "rot", "planar"] {
            for _ in 0..20 {
                let q = random_q(&*r.model, &mut rng);
                let a = eval(&*r.model, task, &q);
                let b = eval_general(&*r.model, task, &q);
                assert_eq!(a.case, b.case);
                assert_eq!(a.rank, b.rank, "{file} {task} {q:?}");
                for (x, y) in a.sigma().iter().zip(b.sigma()) {
                    assert!(
                        (x - y).abs() <= 1e-10 * a.sigma[0],
                        "{file} {task}: {x} vs {y}"
                    );
                }
            }
        }
    }
}

#[test]
fn yoshikawa_equals_sqrt_det_jjt_for_a_redundant_arm() {
    // Independent formula: w = sqrt(det(J Jᵀ)), computed by Cholesky-free Gaussian elimination.
    let r = load("panda.toml");
    let mut rng = Rng::new(5);
    for _ in 0..50 {
        let q = random_q(&*r.model, &mut rng);
        let data = computed(&*r.model, &q);
        let j = &data.jt;
        let mut a = [[0.0f64; 6]; 6];
        for i in 0..6 {
            for k in 0..6 {
                a[i][k] = (0..7).map(|c| j[(i, c)] * j[(k, c)]).sum();
            }
        }
        let det = det6(a);
        let ev = eval(&*r.model, "all", &q);
        assert!(
            rel_close(ev.measures.yoshikawa, det.sqrt(), 1e-9),
            "{} vs {}",
            ev.measures.yoshikawa,
            det.sqrt()
        );
    }
}

#[allow(clippy::needless_range_loop)]
fn det6(mut a: [[f64; 6]; 6]) -> f64 {
    let mut det = 1.0;
    for c in 0..6 {
        let p = (c..6)
            .max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))
            .unwrap();
        if p != c {
            a.swap(p, c);
            det = -det;
        }
        det *= a[c][c];
        for r in c + 1..6 {
            let f = a[r][c] / a[c][c];
            for k in c..6 {
                a[r][k] -= f * a[c][k];
            }
        }
    }
    det
}

#[test]
fn batched_serial_interface_reproduces_evaluate() {
    use wsmap_analysis::{Analyzer, Settings, TaskSelection, Weighting};
    use wsmap_svd::{FaerSvd, SvdBackend, SvdWorkspace, Vectors};
    let r = load("panda.toml");
    let mut rng = Rng::new(17);
    for (task, weighted) in [("all", false), ("trans", true), ("vx,vy,wz", false)] {
        let mut s = Settings::new(TaskSelection::parse(task).unwrap());
        s.axes = false;
        s.force_ellipsoid = false;
        s.weighting = Weighting {
            velocity_limits: weighted,
            effort_limits: false,
        };
        let an = Analyzer::new(&*r.model, s).unwrap();
        assert!(an.serial_batchable());
        let (m, cols) = (an.task_dim(), an.serial_matrix_cols());
        let mut ws = an.workspace(&FaerSvd);
        let mut sw =
            SvdWorkspace::for_backend(&FaerSvd, &[(m, cols, Vectors::None, Vectors::None)]);
        for _ in 0..20 {
            let q = random_q(&*r.model, &mut rng);
            let data = computed(&*r.model, &q);
            let mut mat = faer::Mat::<f64>::zeros(m, cols);
            an.write_serial_matrix(&data, |i, j, v| mat[(i, j)] = v);
            let mut sigma = [0.0; 6];
            FaerSvd
                .singular_values(mat.as_ref(), &mut sigma[..m], sw.stack())
                .unwrap();
            // Random configurations are far from singular: the batched σ settle them.
            let a = an
                .serial_from_sigma(&sigma[..m], an.penalty(&data))
                .unwrap();
            let b = an.evaluate(&data, &mut ws, &FaerSvd).unwrap();
            assert_eq!(a, b, "{task}");
            assert_eq!(
                an.serial_summary(&sigma[..m], an.penalty(&data)),
                Some(b.summary())
            );
        }
    }
}

#[test]
fn lane_summaries_are_the_one_at_a_time_summaries() {
    // `serial_lanes` against `serial_summary` lane by lane: ranks at the singular tolerance,
    // zero and tiny σ, every partial batch width.
    use wsmap_analysis::{Analyzer, Settings, SummaryLanes, TaskSelection, MEASURE_LANES};
    let r = load("ur5.toml");
    let mut rng = Rng::new(29);
    for task in ["all", "trans"] {
        let mut s = Settings::new(TaskSelection::parse(task).unwrap());
        s.axes = false;
        s.force_ellipsoid = false;
        let an = Analyzer::new(&*r.model, s).unwrap();
        let m = an.task_dim();
        let tol = an.settings().tolerances.singular;
        for n in 1..=MEASURE_LANES {
            for round in 0..30 {
                let stride = MEASURE_LANES;
                let mut sig = vec![0.0; m * stride];
                let mut pen = vec![0.0; n];
                let mut cols = Vec::new();
                for l in 0..n {
                    let mut c: Vec<f64> =
                        (0..m).map(|_| 10f64.powf(rng.range(-3.0, 1.0))).collect();
                    match (round + l) % 5 {
                        0 => c[m - 1] = 0.0,
                        1 => c[m - 1] = c.iter().cloned().fold(0.0, f64::max) * tol * 0.5,
                        2 => c[m - 1] = c.iter().cloned().fold(0.0, f64::max) * tol * 2.0,
                        _ => {}
                    }
                    c.sort_by(|a, b| b.total_cmp(a));
                    pen[l] = rng.uniform();
                    for (i, v) in c.iter().enumerate() {
                        sig[i * stride + l] = *v;
                    }
                    cols.push(c);
                }
                for arch in wsmap_svd::Isa::available()
                    .into_iter()
                    .filter_map(wsmap_svd::Arch::new)
                {
                    let mut out = SummaryLanes::default();
                    let undecided = an.serial_lanes(arch, &sig, stride, &pen, &mut out);
                    assert_eq!(u32::from(undecided) >> n, 0, "only lanes below {n}");
                    for l in 0..n {
                        let one = an.serial_summary(&cols[l], pen[l]);
                        assert_eq!(undecided >> l & 1 == 1, one.is_none(), "{:?}", cols[l]);
                        if let Some(one) = one {
                            assert_eq!(
                                out.lane(l),
                                one,
                                "{arch:?} {task}, lane {l} of {n}: {:?}",
                                cols[l]
                            );
                        }
                        // Zero and sub-tolerance σ are left to the exact path.
                        let smin = cols[l][m - 1];
                        if smin <= cols[l][0] * tol {
                            assert!(one.is_none(), "{:?}", cols[l]);
                        }
                    }
                }
            }
        }
    }
}
