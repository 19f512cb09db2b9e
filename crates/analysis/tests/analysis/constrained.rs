//! General constrained mechanisms: Gough–Stewart in both forms, grasps, duality, invariance.

use crate::common::*;

use faer::Mat;
use wsmap_analysis::{Analyzer, Case, Settings, Singularity, TaskSelection};
use wsmap_mechanism::{Form, Mechanism, Model, ParallelMechanism};
use wsmap_svd::FaerSvd;

fn hexapod() -> ParallelMechanism {
    match load("hexapod.toml").model {
        Model::Parallel(p) => p,
        _ => panic!("hexapod.toml is not a parallel mechanism"),
    }
}

fn random_pose(rng: &mut Rng, home: &[f64]) -> Vec<f64> {
    home.iter()
        .enumerate()
        .map(|(i, x)| {
            x + if i < 3 {
                rng.range(-0.08, 0.08)
            } else {
                rng.range(-0.2, 0.2)
            }
        })
        .collect()
}

/// Singular values of a matrix by faer's convenient API (independent of wsmap-svd's path).
fn singular_values(m: &Mat<f64>) -> Vec<f64> {
    let mut s = m.singular_values().unwrap();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

#[test]
fn stewart_forty_two_coordinate_form_matches_the_inverse_jacobian() {
    let hex = hexapod();
    let free = hex.with_form(Form::Legs { no_spin: false });
    let nospin = hex.with_form(Form::Legs { no_spin: true });
    assert_eq!(free.coordinates().len(), 42);
    let inv = hex.with_form(Form::Inverse);
    let home = hex.home().unwrap().to_vec();
    let mut rng = Rng::new(42);
    for _ in 0..30 {
        let q = random_pose(&mut rng, &home);
        let data = computed(&inv, &q);
        // Independent truth: σ(M) = 1/σ(J_inv), in descending order.
        let s_inv = singular_values(&data.jinv);
        let expect: Vec<f64> = s_inv.iter().rev().map(|s| 1.0 / s).collect();
        // The dense null-space path on the 42 coordinates (independent of the per-leg
        // elimination the fast path uses), then the fast paths.
        let a = eval_general(&free, "all", &q);
        let b = eval_general(&nospin, "all", &q);
        let c = eval(&inv, "all", &q);
        let d = eval_general(&inv, "all", &q);
        let a_fast = eval(&free, "all", &q);
        let b_fast = eval(&nospin, "all", &q);
        assert_eq!(
            (a_fast.case, a_fast.passive_motions),
            (a.case, a.passive_motions)
        );
        assert_eq!(
            (b_fast.case, b_fast.passive_motions),
            (b.case, b.passive_motions)
        );
        assert_eq!(
            a.case,
            Case::Two,
            "legs may spin: passive motion without task motion"
        );
        assert_eq!(a.passive_motions, 6);
        assert_eq!(
            b.case,
            Case::One,
            "no-spin legs: locking the actives locks the platform"
        );
        assert_eq!(c.case, Case::One);
        assert_eq!(d.case, Case::One);
        for ev in [&a, &b, &c, &d, &a_fast, &b_fast] {
            assert!(ev.stable && ev.manipulable && !ev.singular);
            for (x, y) in ev.sigma().iter().zip(&expect) {
                assert!(rel_close(*x, *y, 1e-9), "σ {x} vs 1/σ(J_inv) {y} at {q:?}");
            }
        }
    }
}

#[test]
fn fichter_singularity_at_ninety_degrees() {
    let hex = hexapod();
    let home = hex.home().unwrap().to_vec();
    for form in [
        Form::Inverse,
        Form::Legs { no_spin: true },
        Form::Legs { no_spin: false },
    ] {
        let m = hex.with_form(form);
        for z in [0.45, 0.7, 0.9] {
            for yaw in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
                let q = [0.0, 0.0, z, 0.0, 0.0, yaw];
                let dense = eval_general(&m, "all", &q);
                assert_eq!(
                    dense.case,
                    Case::Three,
                    "{form:?} z={z} yaw={yaw} (dense path)"
                );
                assert_eq!(dense.singularity, Some(Singularity::II));
                let ev = eval(&m, "all", &q);
                assert_eq!(
                    (ev.unbounded, ev.passive_motions),
                    (dense.unbounded, dense.passive_motions)
                );
                assert_eq!(ev.case, Case::Three, "{form:?} z={z} yaw={yaw}");
                assert!(!ev.stable && ev.singular);
                assert_eq!(
                    ev.singularity,
                    Some(Singularity::II),
                    "{form:?} z={z}: σ = {:?}",
                    ev.sigma()
                );
                assert!(ev.unbounded >= 1);
                assert_eq!(ev.measures.inv_condition, 0.0);
            }
            let mut q = home.clone();
            q[2] = z;
            let ev = eval(&m, "all", &q);
            assert!(ev.stable && !ev.singular, "{form:?} at yaw 0, z = {z}");
            assert!(ev.measures.inv_condition > 1e-3);
        }
    }
}

fn closed(file: &str) -> wsmap_mechanism::ClosedMechanism {
    match load(file).model {
        Model::Closed(c) => c,
        _ => panic!("{file} is not a closed mechanism"),
    }
}

#[test]
fn two_finger_pinch_spins_about_the_contact_line() {
    let grasp = closed("two_finger_pinch.toml");
    let mut rng = Rng::new(8);
    for trial in 0..20 {
        let q: Vec<f64> = if trial == 0 {
            vec![0.0, 0.8, -1.4, 0.0, 0.8, -1.4]
        } else {
            (0..6)
                .map(|i| [0.0, 0.8, -1.4][i % 3] + rng.range(-0.2, 0.2))
                .collect()
        };
        let ev = eval(&grasp, "all", &q);
        assert_eq!(
            ev.case,
            Case::Three,
            "pinch with frictional point contacts is unstable"
        );
        assert!(!ev.stable);
        assert_eq!(ev.unbounded, 1);
        let tips: Vec<_> = grasp
            .chains()
            .map(|v| v.chain.tool_pose(&q[v.cols.clone()]).translation)
            .collect();
        let line = (tips[1] - tips[0]).normalize();
        // Task point = midpoint, on the line: the spin is a pure rotation about it.
        let u = ev.axes[0];
        let rot = glam::DVec3::new(u[3], u[4], u[5]);
        let lin = glam::DVec3::new(u[0], u[1], u[2]);
        assert!(
            lin.length() < 1e-9,
            "unbounded direction has translation {lin}"
        );
        assert!(
            (rot.dot(line).abs() - 1.0).abs() < 1e-9,
            "unbounded rotation {rot} not along contact line {line}"
        );
        assert_eq!(
            ev.force[0], 0.0,
            "no load can be carried about the spin axis"
        );
    }
}

#[test]
fn three_fingers_grasp_stably() {
    let grasp = closed("three_finger_grasp.toml");
    let mut rng = Rng::new(9);
    for _ in 0..50 {
        let q: Vec<f64> = (0..9)
            .map(|i| [0.0, 0.8, -1.4][i % 3] + rng.range(-0.3, 0.3))
            .collect();
        let ev = eval(&grasp, "all", &q);
        assert_eq!(ev.case, Case::One);
        assert!(
            ev.stable && ev.manipulable && !ev.singular,
            "σ = {:?}",
            ev.sigma()
        );
    }
}

/// Basis of N(j) by faer's own SVD (columns past the numerical rank of the full V).
fn null_basis(j: &Mat<f64>) -> Mat<f64> {
    let n = j.ncols();
    if j.nrows() == 0 {
        return Mat::identity(n, n);
    }
    let svd = j.svd().unwrap();
    let s = svd.S().column_vector();
    let smax = (0..s.nrows()).map(|i| s[i]).fold(0.0, f64::max);
    let r = (0..s.nrows()).filter(|&i| s[i] > 1e-10 * smax).count();
    svd.V().subcols(r, n - r).to_owned()
}

fn pinv(a: &Mat<f64>) -> Mat<f64> {
    let svd = a.thin_svd().unwrap();
    let s = svd.S().column_vector();
    let smax = (0..s.nrows()).map(|i| s[i]).fold(0.0, f64::max);
    let sinv = Mat::from_fn(s.nrows(), s.nrows(), |i, k| {
        if i == k && s[i] > 1e-10 * smax {
            1.0 / s[i]
        } else {
            0.0
        }
    });
    svd.V() * sinv * svd.U().transpose()
}

/// The mechanisms used for the duality and invariance checks, with a configuration each.
fn constrained_cases(rng: &mut Rng) -> Vec<(String, Box<dyn Mechanism>, Vec<f64>)> {
    let hex = hexapod();
    let home = hex.home().unwrap().to_vec();
    let mut out: Vec<(String, Box<dyn Mechanism>, Vec<f64>)> = Vec::new();
    for _ in 0..5 {
        let q = random_pose(rng, &home);
        out.push((
            "hexapod legs".into(),
            Box::new(hex.with_form(Form::Legs { no_spin: false })),
            q.clone(),
        ));
        out.push((
            "hexapod legs no-spin".into(),
            Box::new(hex.with_form(Form::Legs { no_spin: true })),
            q,
        ));
        let g: Vec<f64> = (0..9)
            .map(|i| [0.0, 0.8, -1.4][i % 3] + rng.range(-0.3, 0.3))
            .collect();
        out.push((
            "three fingers".into(),
            Box::new(closed("three_finger_grasp.toml")),
            g,
        ));
    }
    out
}

#[test]
fn force_ellipsoid_is_the_dual_of_the_velocity_ellipsoid() {
    let mut rng = Rng::new(21);
    for (name, mech, q) in constrained_cases(&mut rng) {
        let ev = eval(&*mech, "all", &q);
        assert!(ev.case != Case::Three);
        let data = computed(&*mech, &q);
        // Independent force model: minimum active torque balancing wrench u, from virtual work
        // S_aᵀ τ = (J_T S)ᵀ u with S a basis of N(J_c).
        let s = null_basis(&data.jc);
        let active: Vec<usize> = (0..mech.coordinates().len())
            .filter(|&i| mech.coordinates()[i].active)
            .collect();
        let sa = Mat::from_fn(active.len(), s.ncols(), |i, j| s[(active[i], j)]);
        let js = &data.jt * &s;
        let sat_pinv = pinv(&sa.transpose().to_owned());
        let min_torque = |u: &[f64]| -> f64 {
            let uu = Mat::from_fn(6, 1, |i, _| u[i]);
            let rhs = js.transpose() * &uu;
            let tau = &sat_pinv * &rhs;
            let resid = (sa.transpose() * &tau - &rhs).norm_l2();
            assert!(
                resid < 1e-8 * rhs.norm_l2().max(1.0),
                "{name}: wrench {u:?} cannot be balanced"
            );
            tau.norm_l2()
        };
        for i in 0..6 {
            let t = min_torque(&ev.axes[i][..6]);
            // Force semi-axis along u_i is 1/σ_i: unit torque balances a wrench of that size.
            assert!(
                rel_close(1.0 / t, ev.force[i], 1e-8),
                "{name}: force axis {i}: 1/|τ| = {} vs {}",
                1.0 / t,
                ev.force[i]
            );
            assert!(rel_close(ev.force[i], 1.0 / ev.sigma[i], 1e-12));
        }
        for _ in 0..5 {
            let u: Vec<f64> = (0..6).map(|_| rng.normal()).collect();
            let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            let un: Vec<f64> = u.iter().map(|x| x / norm).collect();
            assert!(
                rel_close(ev.force_ratio(&un), 1.0 / min_torque(&un), 1e-8),
                "{name}: force ratio"
            );
        }
    }
}

fn random_orthogonal(k: usize, rng: &mut Rng) -> Mat<f64> {
    // Gram–Schmidt (twice) on a Gaussian matrix.
    let mut q = Mat::from_fn(k, k, |_, _| rng.normal());
    for j in 0..k {
        for _ in 0..2 {
            for p in 0..j {
                let d: f64 = (0..k).map(|i| q[(i, p)] * q[(i, j)]).sum();
                for i in 0..k {
                    q[(i, j)] -= d * q[(i, p)];
                }
            }
        }
        let n: f64 = (0..k).map(|i| q[(i, j)] * q[(i, j)]).sum::<f64>().sqrt();
        for i in 0..k {
            q[(i, j)] /= n;
        }
    }
    q
}

#[test]
fn result_is_invariant_under_a_change_of_null_space_basis() {
    let mut rng = Rng::new(33);
    let mut cases = constrained_cases(&mut rng);
    // Include unstable configurations: invariance must hold for the unbounded directions too.
    let pinch = closed("two_finger_pinch.toml");
    cases.push((
        "pinch".into(),
        Box::new(pinch),
        vec![0.05, 0.7, -1.3, -0.02, 0.9, -1.5],
    ));
    let hex = hexapod();
    cases.push((
        "fichter".into(),
        Box::new(hex.with_form(Form::Legs { no_spin: true })),
        vec![0.0, 0.0, 0.7, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
    ));
    for (name, mech, q) in cases {
        let an =
            Analyzer::new(&*mech, Settings::new(TaskSelection::parse("all").unwrap())).unwrap();
        let data = computed(&*mech, &q);
        let mut ws = an.workspace(&FaerSvd);
        let base = an.evaluate(&data, &mut ws, &FaerSvd).unwrap();
        let s = null_basis(&data.jc);
        let k = s.ncols();
        let q1 = random_orthogonal(k, &mut rng);
        let q2 = random_orthogonal(k, &mut rng);
        let diag = Mat::from_fn(k, k, |i, j| if i == j { rng.range(0.5, 2.0) } else { 0.0 });
        for (label, change) in [
            ("orthogonal", q1.clone()),
            ("invertible", &q1 * &diag * &q2),
        ] {
            let s2 = &s * &change;
            let ev = an
                .evaluate_with_basis(&data, s2.as_ref(), &mut ws, &FaerSvd)
                .unwrap();
            assert_eq!(ev.case, base.case, "{name} ({label})");
            assert_eq!(ev.unbounded, base.unbounded, "{name} ({label})");
            assert_eq!(ev.rank, base.rank, "{name} ({label})");
            for i in 0..6 {
                let (a, b) = (ev.sigma[i], base.sigma[i]);
                assert!(
                    a == b || rel_close(a, b, 1e-9),
                    "{name} ({label}): σ_{i} {a} vs {b}"
                );
            }
            // Same ellipsoid: the unbounded subspace (projector) and the bounded part
            // Σ σ_i² u_i u_iᵀ agree (axes themselves are not unique where σ's coincide).
            let shape = |e: &wsmap_analysis::Evaluation| {
                let mut p = [[0.0; 6]; 6];
                let mut f = [[0.0; 6]; 6];
                for i in 0..6 {
                    for r in 0..6 {
                        for c in 0..6 {
                            let uu = e.axes[i][r] * e.axes[i][c];
                            if i < e.unbounded {
                                p[r][c] += uu;
                            } else {
                                f[r][c] += e.sigma[i] * e.sigma[i] * uu;
                            }
                        }
                    }
                }
                (p, f)
            };
            let ((p1, f1), (p2, f2)) = (shape(&ev), shape(&base));
            let scale = base.sigma[base.unbounded].powi(2);
            for r in 0..6 {
                for c in 0..6 {
                    assert!(
                        (p1[r][c] - p2[r][c]).abs() < 1e-8,
                        "{name} ({label}): unbounded subspace moved"
                    );
                    assert!(
                        (f1[r][c] - f2[r][c]).abs() < 1e-8 * scale,
                        "{name} ({label}): ellipsoid moved"
                    );
                }
            }
        }
    }
}

#[test]
fn inverse_fast_path_matches_general_path_on_the_planar_3rpr() {
    let r = load("planar_3rpr.toml");
    let Model::Parallel(p) = &r.model else {
        panic!()
    };
    let home = p.home().map(|h| h.to_vec()).unwrap_or(vec![0.0, 0.0, 0.0]);
    let mut rng = Rng::new(77);
    for _ in 0..30 {
        let q: Vec<f64> = home.iter().map(|x| x + rng.range(-0.1, 0.1)).collect();
        let a = eval(&*r.model, "planar", &q);
        let b = eval_general(&*r.model, "planar", &q);
        let legs = p.with_form(Form::Legs { no_spin: false });
        let c = eval(&legs, "planar", &q);
        for ev in [&b, &c] {
            assert_eq!(a.case, ev.case);
            for (x, y) in a.sigma().iter().zip(ev.sigma()) {
                assert!(rel_close(*x, *y, 1e-9), "{x} vs {y}");
            }
        }
    }
}

#[test]
fn values_only_mode_gives_the_same_singular_values() {
    let mut rng = Rng::new(5);
    let hex = hexapod();
    let home = hex.home().unwrap().to_vec();
    let legs = hex.with_form(Form::Legs { no_spin: true });
    let ur5 = load("ur5.toml");
    let pinch = closed("two_finger_pinch.toml");
    let cases: Vec<(&dyn Mechanism, Vec<f64>)> = vec![
        (&legs, random_pose(&mut rng, &home)),
        (&*ur5.model, random_q(&*ur5.model, &mut rng)),
        (&pinch, vec![0.05, 0.7, -1.3, -0.02, 0.9, -1.5]),
    ];
    for (mech, q) in cases {
        let mut settings = Settings::new(TaskSelection::parse("all").unwrap());
        let full = Analyzer::new(mech, settings.clone()).unwrap();
        settings.axes = false;
        let lean = Analyzer::new(mech, settings).unwrap();
        let data = computed(mech, &q);
        let a = full
            .evaluate(&data, &mut full.workspace(&FaerSvd), &FaerSvd)
            .unwrap();
        let b = lean
            .evaluate(&data, &mut lean.workspace(&FaerSvd), &FaerSvd)
            .unwrap();
        assert_eq!(a.case, b.case);
        assert_eq!(a.rank, b.rank);
        for (x, y) in a.sigma().iter().zip(b.sigma()) {
            assert!(x == y || rel_close(*x, *y, 1e-12), "{x} vs {y}");
        }
        assert_eq!(
            a.measures.yoshikawa.is_finite(),
            b.measures.yoshikawa.is_finite()
        );
    }
}
