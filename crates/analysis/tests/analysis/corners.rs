//! Corner cases of the classification (issue 11), each against truth computed here without the
//! analysis: closed-form position and velocity analysis of linkages, the geometry of parallel
//! mechanisms' inverse Jacobians, exact structural zeros, and invariances.
//!
//! 1. planar four-bar at and near dead centre;
//! 2. the planar five-bar's structural zeros (vz, and the free rotations of a pinned point);
//! 3. approaching type-II (3-RPR, hexapod) and type-I (UR5, planar 2R) singularities: fast path
//!    and general path agree at every distance δ;
//! 4. J_T = 2 J_c: no task motion at all;
//! 5. no NaN from finite input (huge entries, huge tool offsets, huge joint limits);
//! 6. constraint rows scaled by 1e±11 describe the same mechanism.

use crate::common::*;

use faer::Mat;
use glam::{DMat3, DVec2, DVec3};
use wsmap_analysis::{
    joint_limit_penalty, joint_limit_penalty_lanes, Analyzer, Case, Evaluation, PenaltyForm,
    Settings, Singularity, TaskSelection, MEASURE_LANES,
};
use wsmap_mechanism::{
    load_mechanism, load_mechanism_str, Data, Form, Mechanism, Model, ParallelMechanism,
};
use wsmap_svd::Arch;
use wsmap_svd::{backend_by_name, backend_names, FaerSvd, SvdBackend};

// ---------------------------------------------------------------------------------------------
// Helpers

fn analyzer(model: &dyn Mechanism, task: &str) -> Analyzer {
    Analyzer::new(model, Settings::new(TaskSelection::parse(task).unwrap())).unwrap()
}

/// `(evaluate, evaluate_general)` of `data` with faer's SVD.
fn fast_and_general(model: &dyn Mechanism, task: &str, data: &Data) -> (Evaluation, Evaluation) {
    let an = analyzer(model, task);
    let mut ws = an.workspace(&FaerSvd);
    let fast = an.evaluate(data, &mut ws, &FaerSvd).unwrap();
    let general = an.evaluate_general(data, &mut ws, &FaerSvd).unwrap();
    (fast, general)
}

/// The classification: case, rank, singularity type, unbounded directions.
fn class(ev: &Evaluation) -> (Case, usize, Option<Singularity>, usize) {
    (ev.case, ev.rank, ev.singularity, ev.unbounded)
}

/// Every number of an evaluation, for NaN checks.
fn numbers(ev: &Evaluation) -> Vec<(String, f64)> {
    let m = ev.m;
    let mut out = Vec::new();
    for i in 0..m {
        out.push((format!("sigma[{i}]"), ev.sigma[i]));
        out.push((format!("force[{i}]"), ev.force[i]));
        for k in 0..m {
            out.push((format!("axes[{i}][{k}]"), ev.axes[i][k]));
            out.push((format!("force_axes[{i}][{k}]"), ev.force_axes[i][k]));
        }
    }
    let ms = &ev.measures;
    for (name, v) in [
        ("yoshikawa", ms.yoshikawa),
        ("condition", ms.condition),
        ("inv_condition", ms.inv_condition),
        ("sigma_min", ms.sigma_min),
        ("sigma_max", ms.sigma_max),
        ("isotropy", ms.isotropy),
        ("penalty", ms.penalty),
        ("penalized", ms.penalized),
    ] {
        out.push((name.to_string(), v));
    }
    out
}

fn assert_no_nan(ev: &Evaluation, what: &str) {
    for (name, v) in numbers(ev) {
        assert!(!v.is_nan(), "{what}: {name} is NaN (σ = {:?})", ev.sigma());
    }
}

/// Singular values, descending, by faer's own convenience API (not the analysis' path).
fn singular_values(m: &Mat<f64>) -> Vec<f64> {
    let mut s = m.singular_values().unwrap();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

fn cross2(u: DVec2, v: DVec2) -> f64 {
    u.x * v.y - u.y * v.x
}

fn e2(angle: f64) -> DVec2 {
    DVec2::new(angle.cos(), angle.sin())
}

/// Singular values (descending) of a 2 × 2 matrix from its squared Frobenius norm f and |det|:
/// σ₁σ₂ = |det|, σ₁² + σ₂² = f; σ₂ = |det|/σ₁ avoids the cancellation.
fn sv2_from(f: f64, det: f64) -> (f64, f64) {
    let s1 = ((f + (f * f - 4.0 * det * det).max(0.0).sqrt()) / 2.0).sqrt();
    (s1, if s1 > 0.0 { det / s1 } else { 0.0 })
}

/// Singular values (descending) of `[[a, b], [c, d]]` in closed form.
fn sv2(a: f64, b: f64, c: f64, d: f64) -> (f64, f64) {
    sv2_from(a * a + b * b + c * c + d * d, (a * d - b * c).abs())
}

fn closed(file: &str) -> wsmap_mechanism::ClosedMechanism {
    match load(file).model {
        Model::Closed(c) => c,
        _ => panic!("{file} is not a closed mechanism"),
    }
}

fn parallel(file: &str) -> ParallelMechanism {
    match load(file).model {
        Model::Parallel(p) => p,
        _ => panic!("{file} is not a parallel mechanism"),
    }
}

/// A `[direct]` mechanism with n coordinates `q0…`, the given active mask, m task rows and c
/// constraint rows.
fn direct(active: &[bool], m: usize, c: usize) -> wsmap_mechanism::Loaded {
    let names: Vec<String> = (0..active.len()).map(|i| format!("\"q{i}\"")).collect();
    let flags: Vec<String> = active.iter().map(|a| a.to_string()).collect();
    let text = format!(
        "name = \"corner case\"\nsource = \"test\"\n\n[direct]\ncoordinates = [{}]\nactive = [{}]\ntask_rows = {m}\nconstraint_rows = {c}\n",
        names.join(", "),
        flags.join(", ")
    );
    load_mechanism_str(&text, "corners-direct.toml").unwrap()
}

/// A fresh directory under the system temp dir for files written by one test.
fn temp_dir(name: &str) -> wsmap_test_support::ScratchDir {
    wsmap_test_support::ScratchDir::new(&format!("corners-{name}"))
}

fn read_robot(file: &str) -> String {
    std::fs::read_to_string(robot(file)).unwrap()
}

// ---------------------------------------------------------------------------------------------
// 1. Planar four-bar (data/robots/planar_four_bar.toml)

/// Ground g (A at the origin, D at (g, 0)), crank a, coupler b, follower c.
const FB: (f64, f64, f64, f64) = (1.0, 0.5, 0.8, 0.6);

/// Crank angle of the dead centre (coupler and follower in line, C between B and D):
/// |BD| = b + c, i.e. cos θ = (a² + g² − (b + c)²)/(2ag).
fn dead_centre_angle() -> f64 {
    let (g, a, b, c) = FB;
    ((a * a + g * g - (b + c) * (b + c)) / (2.0 * a * g)).acos()
}

/// The configuration row at the dead centre by closed-form position analysis: the triangle BCD
/// degenerates to the segment BD, so the coupler points from B to D and the follower from D
/// back to B.
fn dead_centre_row() -> [f64; 3] {
    let (g, a, _, _) = FB;
    let theta = dead_centre_angle();
    let b = a * e2(theta);
    let bd = DVec2::new(g, 0.0) - b;
    let phi = bd.y.atan2(bd.x);
    [theta, phi - theta, phi + std::f64::consts::PI]
}

/// Closed-form position analysis at crank angle θ: C is where the circles about B (radius b)
/// and about D (radius c) meet, on the side `branch` (±1) of the line BD.
fn four_bar_row(theta: f64, branch: f64) -> [f64; 3] {
    let (g, a, b, c) = FB;
    let pb = a * e2(theta);
    let pd = DVec2::new(g, 0.0);
    let l = (pd - pb).length();
    let u = (pd - pb) / l;
    // Foot of C on BD at distance x from B; b² − x² = (b − x)(b + x) with
    // b − x = (c² − (l − b)²)/(2l) = (c − l + b)(c + l − b)/(2l).
    let x = (b * b - c * c + l * l) / (2.0 * l);
    let b_minus_x = (b + c - l) * (c + l - b) / (2.0 * l);
    let h = (b_minus_x * (b + x)).max(0.0).sqrt();
    let pc = pb + x * u + branch * h * DVec2::new(-u.y, u.x);
    let phi = (pc - pb).y.atan2((pc - pb).x);
    let psi = (pc - pd).y.atan2((pc - pd).x);
    [theta, phi - theta, psi]
}

/// B, the pin as the input chain places it, and the pin as the output chain places it.
fn four_bar_points(q: &[f64; 3]) -> (DVec2, DVec2, DVec2) {
    let (g, a, b, c) = FB;
    let pb = a * e2(q[0]);
    let c1 = pb + b * e2(q[0] + q[1]);
    let c2 = DVec2::new(g, 0.0) + c * e2(q[2]);
    (pb, c1, c2)
}

/// The pin's velocity per unit crank rate (velocity analysis of the loop): v_C = ω₃ J(C − D)
/// and (v_C − v_B)·(C − B) = 0 with v_B = J B, so ω₃ = (J B·(C − B)) / (J(C − D)·(C − B)).
fn pin_velocity(q: &[f64; 3]) -> DVec2 {
    let (g, ..) = FB;
    let (pb, c1, c2) = four_bar_points(q);
    let cd = c2 - DVec2::new(g, 0.0);
    let w3 = cross2(pb, c1 - pb) / cross2(cd, c1 - pb);
    w3 * DVec2::new(-cd.y, cd.x)
}

#[test]
fn four_bar_truth_is_self_consistent() {
    // The position analysis closes the loop and the velocity analysis is its derivative
    // (central differences), so the truth used below is right.
    let theta_dc = dead_centre_angle();
    for delta in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
        for branch in [1.0, -1.0] {
            let theta = theta_dc - delta;
            let q = four_bar_row(theta, branch);
            let (_, c1, c2) = four_bar_points(&q);
            assert!(
                (c1 - c2).length() < 1e-12,
                "δ = {delta}: loop open by {}",
                (c1 - c2).length()
            );
            let h = 1e-4 * delta;
            let (_, cp, _) = four_bar_points(&four_bar_row(theta + h, branch));
            let (_, cm, _) = four_bar_points(&four_bar_row(theta - h, branch));
            let fd = (cp - cm) / (2.0 * h);
            let v = pin_velocity(&q);
            assert!(
                (fd - v).length() <= 1e-5 * v.length(),
                "δ = {delta}: finite difference {fd} vs velocity analysis {v}"
            );
        }
    }
    let q = dead_centre_row();
    let (_, c1, c2) = four_bar_points(&q);
    assert!((c1 - c2).length() < 1e-15);
}

#[test]
fn four_bar_at_dead_centre_is_type_three_and_stable_under_round_off() {
    let fb = closed("planar_four_bar.toml");
    let row = dead_centre_row();
    let theta = row[0];
    let step = |k: i64| f64::from_bits((theta.to_bits() as i64 + k) as u64);
    // The dead-centre row, and the same row with its crank column moved by a few ulps and by
    // ±1e-13 (configurations within round-off of the dead centre).
    let cranks = [
        theta,
        step(1),
        step(-1),
        step(2),
        step(-2),
        theta + 1e-13,
        theta - 1e-13,
    ];
    let (g, ..) = FB;
    let mut first: Option<Evaluation> = None;
    for crank in cranks {
        let q = [crank, row[1], row[2]];
        let data = computed(&fb, &q);
        let ev = eval(&fb, "vx,vy", &q);
        let what = format!(
            "crank {crank:e} (dead centre {theta:e}): σ = {:?}",
            ev.sigma()
        );
        assert_no_nan(&ev, &what);
        // Feasible motions: the linkage's one plus the three free rotations of the pin "body".
        assert_eq!(ev.feasible_dim, 4, "{what}");
        // With the crank locked the linkage still moves (coupler and follower turn together
        // about the aligned joints): four passive motions, one of which moves the pin.
        assert_eq!(ev.passive_motions, 4, "{what}");
        assert_eq!(ev.case, Case::Three, "{what}");
        assert_eq!(ev.unbounded, 1, "{what}");
        assert_eq!(ev.rank, 1, "{what}");
        assert!(!ev.stable && !ev.manipulable && ev.singular, "{what}");
        assert_eq!(ev.singularity, Some(Singularity::III), "{what}");
        assert_eq!(ev.sigma[0], f64::INFINITY, "{what}");
        // The pin moves only along the follower's tangent, which is the unbounded direction:
        // no bounded semi-axis is left (exactly zero).
        assert_eq!(ev.sigma[1], 0.0, "{what}");
        assert_eq!(ev.force[0], 0.0, "{what}");
        assert_eq!(ev.force[1], f64::INFINITY, "{what}");
        let (_, _, c2) = four_bar_points(&q);
        let along = (c2 - DVec2::new(g, 0.0)).normalize();
        let u = DVec2::new(ev.axes[0][0], ev.axes[0][1]);
        assert!(
            u.dot(along).abs() < 1e-9 && (u.length() - 1.0).abs() < 1e-12,
            "{what}: unbounded axis {u} not perpendicular to the follower {along}"
        );
        // The general path is the path here (a closed mechanism); check it anyway.
        let (fast, general) = fast_and_general(&fb, "vx,vy", &data);
        assert_eq!(class(&fast), class(&general), "{what}");
        match &first {
            None => first = Some(ev),
            Some(f) => {
                assert_eq!(class(&ev), class(f), "{what}");
                assert_eq!(ev.sigma(), f.sigma(), "{what}");
            }
        }
    }
}

#[test]
fn four_bar_near_dead_centre_gives_the_velocity_analysis() {
    let fb = closed("planar_four_bar.toml");
    let theta_dc = dead_centre_angle();
    let (g, ..) = FB;
    for delta in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
        for branch in [1.0, -1.0] {
            let q = four_bar_row(theta_dc - delta, branch);
            let ev = eval(&fb, "vx,vy", &q);
            let v = pin_velocity(&q);
            let what = format!(
                "δ = {delta}, branch {branch}: σ = {:?}, |v_C| = {}",
                ev.sigma(),
                v.length()
            );
            assert_no_nan(&ev, &what);
            // The crank drives the linkage; only the pin's free rotations are passive motions,
            // and they move no task coordinate.
            assert_eq!(ev.feasible_dim, 4, "{what}");
            assert_eq!(ev.passive_motions, 3, "{what}");
            assert_eq!(ev.case, Case::Two, "{what}");
            assert_eq!(ev.unbounded, 0, "{what}");
            // One input, a two-row task: a segment of half-length |v_C| along the follower's
            // tangent, and an exactly zero semi-axis along the follower.
            assert_eq!(ev.rank, 1, "{what}");
            assert_eq!(ev.singularity, Some(Singularity::I), "{what}");
            assert!(rel_close(ev.sigma[0], v.length(), 1e-8), "{what}");
            assert_eq!(ev.sigma[1], 0.0, "{what}");
            let (_, _, c2) = four_bar_points(&q);
            let along = (c2 - DVec2::new(g, 0.0)).normalize();
            let u = DVec2::new(ev.axes[0][0], ev.axes[0][1]);
            assert!(
                u.dot(along).abs() < 1e-9,
                "{what}: axis {u} vs follower {along}"
            );
            assert!(rel_close(ev.force[0], 1.0 / v.length(), 1e-8), "{what}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 2. Planar five-bar (data/robots/planar_five_bar.toml = docs/mechanism-format.md's example)

const FIVE_BAR_BASE: f64 = 0.2;
const FIVE_BAR_LINKS: (f64, f64) = (0.3, 0.4);

/// Inverse kinematics of both legs for tip point p (left knee negative, right knee positive,
/// the branches of the documented row), or None if a leg cannot reach (or nearly cannot:
/// |cos knee| ≥ 0.99, where the inverse kinematics loses accuracy).
fn five_bar_ik(p: DVec2) -> Option<[f64; 4]> {
    let (l1, l2) = FIVE_BAR_LINKS;
    let leg = |base: f64, sign: f64| -> Option<(f64, f64)> {
        let d = p - DVec2::new(base, 0.0);
        let ck = (d.length_squared() - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if ck.abs() >= 0.99 {
            return None;
        }
        let knee = sign * ck.acos();
        let hip = d.y.atan2(d.x) - (l2 * knee.sin()).atan2(l1 + l2 * knee.cos());
        Some((hip, knee))
    };
    let (hl, kl) = leg(-FIVE_BAR_BASE, -1.0)?;
    let (hr, kr) = leg(FIVE_BAR_BASE, 1.0)?;
    Some([hl, kl, hr, kr])
}

/// Hip, knee and tip of both legs: `[(H, K, C); 2]`.
fn five_bar_points(q: &[f64; 4]) -> [(DVec2, DVec2, DVec2); 2] {
    let (l1, l2) = FIVE_BAR_LINKS;
    let leg = |base: f64, hip: f64, knee: f64| {
        let h = DVec2::new(base, 0.0);
        let k = h + l1 * e2(hip);
        (h, k, k + l2 * e2(hip + knee))
    };
    [
        leg(-FIVE_BAR_BASE, q[0], q[1]),
        leg(FIVE_BAR_BASE, q[2], q[3]),
    ]
}

/// Closed-loop poses over the workspace: a grid of tip points both legs reach.
fn five_bar_poses() -> Vec<[f64; 4]> {
    let mut out = Vec::new();
    for i in 0..13 {
        for j in 0..10 {
            let p = DVec2::new(-0.3 + 0.05 * i as f64, 0.12 + 0.05 * j as f64);
            if let Some(q) = five_bar_ik(p) {
                let [(_, _, cl), (_, _, cr)] = five_bar_points(&q);
                assert!(
                    (cl - p).length() < 1e-14 && (cr - p).length() < 1e-14,
                    "IK at {p}: tips {cl}, {cr}"
                );
                out.push(q);
            }
        }
    }
    out
}

/// The hips-to-pin velocity map in closed form: for each leg, (v_C − v_K)·(C − K) = 0 and
/// v_K = ḣ J(K − H), so A v_C = diag(d) ḣ with rows A_i = (C − K_i)ᵀ and
/// d_i = J(K_i − H_i)·(C − K_i). Returns (M = A⁻¹ diag(d), sin of the angle between the distal
/// links, sines of the knees).
fn five_bar_map(q: &[f64; 4]) -> ([[f64; 2]; 2], f64, [f64; 2]) {
    let legs = five_bar_points(q);
    let r: Vec<DVec2> = legs.iter().map(|(_, k, c)| *c - *k).collect();
    let d: Vec<f64> = legs
        .iter()
        .map(|(h, k, c)| cross2(*k - *h, *c - *k))
        .collect();
    let det = cross2(r[0], r[1]);
    // A⁻¹ = [[r1y, −r0y], [−r1x, r0x]] / det.
    let m = [
        [r[1].y * d[0] / det, -r[0].y * d[1] / det],
        [-r[1].x * d[0] / det, r[0].x * d[1] / det],
    ];
    let l2 = FIVE_BAR_LINKS.1;
    (m, det / (l2 * l2), [q[1].sin(), q[3].sin()])
}

#[test]
fn five_bar_documented_row_is_the_inverse_kinematics() {
    let q = five_bar_ik(DVec2::new(0.0, 0.5)).unwrap();
    let doc = [
        2.012118805722224,
        -1.4033482475752073,
        1.1294738478675692,
        1.4033482475752073,
    ];
    for (a, b) in q.iter().zip(doc) {
        assert!((a - b).abs() < 1e-14, "{q:?} vs {doc:?}");
    }
    assert!(five_bar_poses().len() >= 60);
}

#[test]
fn five_bar_zero_semi_axis_is_along_vz_and_orthogonal_to_the_unbounded_ones() {
    let fb = closed("planar_five_bar.toml");
    // Task order vx, vy, wx, wy, wz, vz: slots 2, 3, 4 are the free rotations, slot 5 is vz.
    let task = "vx,vy,wx,wy,wz,vz";
    let mut checked = 0;
    for q in five_bar_poses() {
        let (m, sin_distal, sin_knees) = five_bar_map(&q);
        if sin_distal.abs() < 0.2 || sin_knees.iter().any(|s| s.abs() < 0.2) {
            continue; // away from the five-bar's own singularities
        }
        checked += 1;
        let ev = eval(&fb, task, &q);
        let what = format!("q = {q:?}: σ = {:?}", ev.sigma());
        assert_no_nan(&ev, &what);
        // The pin leaves the body's rotation free: three unbounded directions (wx, wy, wz),
        // two finite semi-axes in the plane, and nothing along vz.
        assert_eq!(ev.case, Case::Three, "{what}");
        assert_eq!(ev.unbounded, 3, "{what}");
        assert_eq!(ev.passive_motions, 3, "{what}");
        assert_eq!(ev.rank, 5, "{what}");
        assert_eq!(ev.singularity, Some(Singularity::III), "{what}");
        let (s1, s2) = sv2(m[0][0], m[0][1], m[1][0], m[1][1]);
        assert!(ev.sigma[..3].iter().all(|&s| s == f64::INFINITY), "{what}");
        assert!(rel_close(ev.sigma[3], s1, 1e-9), "{what}: expected {s1}");
        assert!(rel_close(ev.sigma[4], s2, 1e-9), "{what}: expected {s2}");
        assert_eq!(ev.sigma[5], 0.0, "{what}");
        let a = &ev.axes;
        let dot = |i: usize, j: usize| (0..6).map(|k| a[i][k] * a[j][k]).sum::<f64>();
        for i in 0..6 {
            assert!((dot(i, i) - 1.0).abs() < 1e-12, "{what}: axis {i} not unit");
        }
        for (i, axis) in a.iter().enumerate().take(3) {
            // The unbounded directions are rotations.
            for k in [0, 1, 5] {
                assert!(
                    axis[k].abs() < 1e-9,
                    "{what}: unbounded axis {i} = {axis:?}"
                );
            }
        }
        for i in 3..6 {
            for j in 0..3 {
                assert!(
                    dot(i, j).abs() < 1e-10,
                    "{what}: bounded axis {i} {:?} not orthogonal to unbounded axis {j} {:?}",
                    a[i],
                    a[j]
                );
            }
        }
        for (i, axis) in a.iter().enumerate().take(5).skip(3) {
            // The nonzero bounded semi-axes lie in the plane.
            for x in &axis[2..6] {
                assert!(x.abs() < 1e-9, "{what}: bounded axis {i} = {axis:?}");
            }
        }
        assert!(
            (a[5][5].abs() - 1.0).abs() < 1e-12,
            "{what}: the zero semi-axis is {:?}, not ±e_vz",
            a[5]
        );
        assert_eq!(ev.force[5], f64::INFINITY, "{what}");
        assert!(ev.force[..3].iter().all(|&f| f == 0.0), "{what}");
    }
    assert!(checked >= 30, "only {checked} regular poses");
}

#[test]
fn five_bar_vz_wz_is_rank_one_type_three() {
    let fb = closed("planar_five_bar.toml");
    for q in five_bar_poses() {
        let ev = eval(&fb, "vz,wz", &q);
        let what = format!("q = {q:?}: σ = {:?}, axes {:?}", ev.sigma(), &ev.axes[..2]);
        assert_no_nan(&ev, &what);
        // wz is free (unbounded); vz cannot move at all.
        assert_eq!(ev.case, Case::Three, "{what}");
        assert_eq!(ev.unbounded, 1, "{what}");
        assert_eq!(ev.rank, 1, "{what}");
        assert!(!ev.manipulable && !ev.stable, "{what}");
        assert_eq!(ev.singularity, Some(Singularity::III), "{what}");
        assert_eq!(ev.sigma[0], f64::INFINITY, "{what}");
        assert_eq!(ev.sigma[1], 0.0, "{what}");
        assert!((ev.axes[0][1].abs() - 1.0).abs() < 1e-12, "{what}");
        assert!((ev.axes[1][0].abs() - 1.0).abs() < 1e-12, "{what}");
    }
}

#[test]
fn five_bar_vz_alone_is_case_two_with_a_zero_semi_axis_everywhere() {
    let fb = closed("planar_five_bar.toml");
    let poses = five_bar_poses();
    assert!(poses.len() >= 60, "{} poses", poses.len());
    for q in poses {
        let data = computed(&fb, &q);
        let ev = eval(&fb, "vz", &q);
        let what = format!("q = {q:?}: {:?} σ = {:?}", ev.case, ev.sigma());
        assert_no_nan(&ev, &what);
        // The free rotations are passive motions that do not move vz; nothing moves vz.
        assert_eq!(ev.passive_motions, 3, "{what}");
        assert_eq!(ev.case, Case::Two, "{what}");
        assert_eq!(ev.unbounded, 0, "{what}");
        assert_eq!(ev.sigma[0], 0.0, "{what}");
        assert_eq!(ev.rank, 0, "{what}");
        assert!(ev.stable && !ev.manipulable, "{what}");
        assert_eq!(ev.singularity, Some(Singularity::I), "{what}");
        assert_eq!(ev.force[0], f64::INFINITY, "{what}");
        let (fast, general) = fast_and_general(&fb, "vz", &data);
        assert_eq!(class(&fast), class(&general), "{what}");
    }
}

// ---------------------------------------------------------------------------------------------
// 3. Approaching singularities: fast path vs general path at every distance

const DELTAS: [f64; 11] = [
    1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12,
];

/// The inverse Jacobian of a parallel mechanism from its geometry (rows [e_iᵀ, ((R p_i) ×
/// e_i)ᵀ]; planar: [e_x, e_y, (R p_i × e_i)_z]) at platform pose (t, R).
fn inverse_jacobian(p: &ParallelMechanism, t: DVec3, rot: DMat3) -> Mat<f64> {
    let planar = p.is_planar();
    let l = p.leg_count();
    let cols = if planar { 3 } else { 6 };
    let mut j = Mat::zeros(l, cols);
    for i in 0..l {
        let r = rot * p.platform_points()[i];
        let leg = t + r - p.base_points()[i];
        let e = leg / leg.length();
        let m = r.cross(e);
        if planar {
            j[(i, 0)] = e.x;
            j[(i, 1)] = e.y;
            j[(i, 2)] = m.z;
        } else {
            for k in 0..3 {
                j[(i, k)] = e[k];
                j[(i, 3 + k)] = m[k];
            }
        }
    }
    j
}

fn det3(j: &Mat<f64>) -> f64 {
    j[(0, 0)] * (j[(1, 1)] * j[(2, 2)] - j[(1, 2)] * j[(2, 1)])
        - j[(0, 1)] * (j[(1, 0)] * j[(2, 2)] - j[(1, 2)] * j[(2, 0)])
        + j[(0, 2)] * (j[(1, 0)] * j[(2, 1)] - j[(1, 1)] * j[(2, 0)])
}

/// One step of a sweep toward a type-II singularity: neither path reports type I, and where
/// the independent σ_min/σ_max of J_inv is clearly above or below the tolerance the answer is
/// regular (σ_max = 1/σ_min(J_inv)) or type II. Returns the fast path's evaluation and, if the
/// fast and general paths disagree on the classification, the disagreement (the callers
/// collect them over the sweep and fail with the whole list).
fn check_type_two_step(
    mech: &dyn Mechanism,
    task: &str,
    q: &[f64],
    jinv: &Mat<f64>,
    what: &str,
) -> (Evaluation, Option<String>) {
    let s = singular_values(jinv);
    let ratio = s[s.len() - 1] / s[0];
    let data = computed(mech, q);
    let (fast, general) = fast_and_general(mech, task, &data);
    let what = format!(
        "{what}: σ(J_inv) ratio {ratio:e}; fast {:?} σ = {:?}; general {:?} σ = {:?}",
        class(&fast),
        fast.sigma(),
        class(&general),
        general.sigma()
    );
    assert_no_nan(&fast, &what);
    assert_no_nan(&general, &what);
    let disagreement = (class(&fast) != class(&general)
        || fast.passive_motions != general.passive_motions)
        .then(|| what.clone());
    for ev in [&fast, &general] {
        // Near a type-II singularity one semi-axis grows without bound; none goes to zero.
        assert_ne!(ev.singularity, Some(Singularity::I), "{what}");
        assert!(ev.manipulable, "{what}");
        assert_eq!(ev.rank, ev.m, "{what}");
        if ratio > 1e-8 {
            assert_eq!(ev.case, Case::One, "{what}");
            assert_eq!(ev.singularity, None, "{what}");
            let expect = 1.0 / s[s.len() - 1];
            assert!(
                rel_close(ev.sigma[0], expect, 1e-9 + 1e-13 / ratio),
                "{what}: σ_max {} vs 1/σ_min(J_inv) = {expect}",
                ev.sigma[0]
            );
        }
        if ratio < 1e-12 {
            assert_eq!(ev.case, Case::Three, "{what}");
            assert_eq!(ev.unbounded, 1, "{what}");
            assert_eq!(ev.singularity, Some(Singularity::II), "{what}");
        }
    }
    (fast, disagreement)
}

fn assert_no_disagreement(list: &[String]) {
    assert!(
        list.is_empty(),
        "fast and general paths disagree at {} poses:\n{}",
        list.len(),
        list.join("\n")
    );
}

/// The yaw of the planar 3-RPR (centred) where det J_inv changes sign, by bisection to
/// adjacent floating-point numbers.
fn three_rpr_concurrent_yaw(p: &ParallelMechanism) -> f64 {
    let det = |yaw: f64| {
        det3(&inverse_jacobian(
            p,
            DVec3::ZERO,
            DMat3::from_rotation_z(yaw),
        ))
    };
    // Walk from the home pose (yaw 0) towards −π/2 until the sign changes.
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    let d0 = det(0.0);
    assert!(d0.abs() > 1e-3, "home pose is singular");
    for k in 1..=200 {
        let y = -(k as f64) * std::f64::consts::FRAC_PI_2 / 200.0;
        if det(y).signum() != d0.signum() {
            (lo, hi) = (y, -((k - 1) as f64) * std::f64::consts::FRAC_PI_2 / 200.0);
            break;
        }
    }
    assert!(lo < hi, "det J_inv keeps its sign on [−π/2, 0]");
    let dl = det(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if det(mid).signum() == dl.signum() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    if det(lo).abs() < det(hi).abs() {
        lo
    } else {
        hi
    }
}

#[test]
fn three_rpr_approaching_concurrent_legs() {
    let p = parallel("planar_3rpr.toml");
    let yaw0 = three_rpr_concurrent_yaw(&p);
    // Geometry check: base joints at 90°, 210°, 330° and platform joints at 150°, 270°, 30°,
    // so at yaw −60° every R p_i points at its base joint: the three legs meet at the origin.
    assert!(
        (yaw0 + std::f64::consts::FRAC_PI_3).abs() < 1e-12,
        "concurrent-legs yaw {yaw0}"
    );
    let jinv = |yaw: f64| inverse_jacobian(&p, DVec3::ZERO, DMat3::from_rotation_z(yaw));
    let mut disagreements = Vec::new();
    let (ev, d) = check_type_two_step(&p, "planar", &[0.0, 0.0, yaw0], &jinv(yaw0), "δ = 0");
    disagreements.extend(d);
    assert_eq!(ev.case, Case::Three, "δ = 0: σ = {:?}", ev.sigma());
    assert_eq!(ev.singularity, Some(Singularity::II));
    for side in [1.0, -1.0] {
        for delta in DELTAS {
            let yaw = yaw0 + side * delta;
            let what = format!("3-RPR yaw = concurrent {side:+} {delta:e}");
            let (_, d) = check_type_two_step(&p, "planar", &[0.0, 0.0, yaw], &jinv(yaw), &what);
            disagreements.extend(d);
        }
    }
    assert_no_disagreement(&disagreements);
}

#[test]
fn hexapod_approaching_fichter_singularity() {
    let hex = parallel("hexapod.toml");
    let z = hex.home().unwrap()[2];
    let mut disagreements = Vec::new();
    for (name, form) in [
        ("inverse", Form::Inverse),
        ("legs", Form::Legs { no_spin: true }),
    ] {
        let mech = hex.with_form(form);
        for yaw0 in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
            let jinv = |yaw: f64| {
                inverse_jacobian(&hex, DVec3::new(0.0, 0.0, z), DMat3::from_rotation_z(yaw))
            };
            let q0 = [0.0, 0.0, z, 0.0, 0.0, yaw0];
            let what = format!("hexapod ({name}) yaw = {yaw0}");
            let (ev, d) = check_type_two_step(&mech, "all", &q0, &jinv(yaw0), &what);
            disagreements.extend(d);
            assert_eq!(
                ev.case,
                Case::Three,
                "{name} yaw {yaw0}: σ = {:?}",
                ev.sigma()
            );
            assert_eq!(ev.singularity, Some(Singularity::II));
            for delta in DELTAS {
                // Toward the singularity from yaw 0's side.
                let yaw = yaw0 - yaw0.signum() * delta;
                let q = [0.0, 0.0, z, 0.0, 0.0, yaw];
                let what = format!("hexapod ({name}) yaw = {yaw0} ∓ {delta:e}");
                let (ev, d) = check_type_two_step(&mech, "all", &q, &jinv(yaw), &what);
                disagreements.extend(d);
                if delta == 1e-9 && name == "inverse" {
                    eprintln!(
                        "hexapod yaw {yaw0} − {delta:e}: {:?}, σ = {:?}, σ(J_inv) = {:?}",
                        class(&ev),
                        ev.sigma(),
                        singular_values(&jinv(yaw))
                    );
                }
            }
        }
    }
    assert_no_disagreement(&disagreements);
}

/// One step of a sweep toward a serial (type-I) singularity: the serial fast path and the
/// general path agree; type I exactly when the independent σ_min/σ_max of J is below the
/// singular tolerance (1e-9); otherwise σ_min is J's.
fn check_type_one_step(mech: &dyn Mechanism, task: &str, q: &[f64], s: &[f64], what: &str) -> f64 {
    let data = computed(mech, q);
    let (fast, general) = fast_and_general(mech, task, &data);
    let m = fast.m;
    let ratio = s[m - 1] / s[0];
    let what = format!(
        "{what}: σ ratio {ratio:e}; fast {:?} σ = {:?}; general {:?} σ = {:?}",
        class(&fast),
        fast.sigma(),
        class(&general),
        general.sigma()
    );
    assert_no_nan(&fast, &what);
    assert_no_nan(&general, &what);
    assert_eq!(class(&fast), class(&general), "{what}");
    for (x, y) in fast.sigma().iter().zip(general.sigma()) {
        assert!((x - y).abs() <= 1e-9 * s[0], "{what}");
    }
    for ev in [&fast, &general] {
        assert_eq!(ev.case, Case::One, "{what}");
        assert!(ev.stable, "{what}");
        assert_ne!(ev.singularity, Some(Singularity::II), "{what}");
        assert_ne!(ev.singularity, Some(Singularity::III), "{what}");
        if ratio > 1.01e-9 {
            assert_eq!(ev.singularity, None, "{what}");
            assert_eq!(ev.rank, m, "{what}");
            assert!(
                rel_close(ev.sigma[m - 1], s[m - 1], 1e-12 + 1e-14 / ratio),
                "{what}: σ_min {} vs {}",
                ev.sigma[m - 1],
                s[m - 1]
            );
        } else if ratio < 0.99e-9 {
            assert_eq!(ev.singularity, Some(Singularity::I), "{what}");
            assert_eq!(ev.rank, m - 1, "{what}");
            assert!(ev.sigma[m - 1] <= 1e-9 * ev.sigma[0], "{what}");
        }
    }
    fast.sigma[m - 1]
}

/// σ_min/δ is the same for every regular δ ≤ 1e-3 (to the sweep's linear order).
fn assert_proportional(mins: &[(f64, f64)], what: &str) {
    let regular: Vec<(f64, f64)> = mins.iter().copied().filter(|&(_, s)| s > 0.0).collect();
    let (d_ref, s_ref) = *regular.last().unwrap();
    for &(d, s) in &regular {
        if d <= 1e-3 {
            let (a, b) = (s / d, s_ref / d_ref);
            assert!(
                (a / b - 1.0).abs() < 1e-2,
                "{what}: σ_min/δ = {a} at δ = {d} vs {b} at δ = {d_ref}"
            );
        }
    }
}

#[test]
fn ur5_approaching_the_wrist_singularity() {
    let r = load("ur5.toml");
    let base = [0.4, -1.2, 1.5, -0.9, 0.0, 0.6];
    let mut mins = Vec::new();
    for delta in DELTAS.iter().copied().chain([0.0]) {
        let mut q = base;
        q[4] = delta;
        let data = computed(&*r.model, &q);
        let s = singular_values(&data.jt);
        let what = format!("UR5 θ5 = {delta:e}");
        let smin = check_type_one_step(&*r.model, "all", &q, &s, &what);
        if s[5] / s[0] > 1.01e-9 {
            mins.push((delta, smin));
        } else {
            mins.push((delta, 0.0));
        }
    }
    // Some δ of the sweep are regular, and θ5 = 0 is singular.
    assert!(mins.iter().filter(|m| m.1 > 0.0).count() >= 5, "{mins:?}");
    assert_eq!(mins.last().unwrap().1, 0.0);
    assert_proportional(&mins, "UR5");
}

#[test]
fn planar_2r_approaching_the_stretched_arm() {
    let r = load("planar_2r.toml");
    let (l1, l2) = (1.0, 0.8);
    let t1: f64 = 0.7;
    let mut mins = Vec::new();
    for delta in DELTAS.iter().copied().chain([0.0]) {
        let q = [t1, delta];
        // J = [[−l₁s₁ − l₂s₁₂, −l₂s₁₂], [l₁c₁ + l₂c₁₂, l₂c₁₂]]: ‖J‖_F² = l₁² + 2l₂² + 2l₁l₂ cos θ₂
        // and |det J| = l₁l₂|sin θ₂| (no cancellation near θ₂ = 0).
        let (smax, smin) = sv2_from(
            l1 * l1 + 2.0 * l2 * l2 + 2.0 * l1 * l2 * delta.cos(),
            l1 * l2 * delta.sin().abs(),
        );
        let what = format!("2R θ2 = {delta:e}");
        let got = check_type_one_step(&*r.model, "vx,vy", &q, &[smax, smin], &what);
        mins.push((delta, if smin / smax > 1.01e-9 { got } else { 0.0 }));
    }
    assert!(mins.iter().filter(|m| m.1 > 0.0).count() >= 7, "{mins:?}");
    assert_proportional(&mins, "2R");
}

// ---------------------------------------------------------------------------------------------
// 4. J_T = 2 J_c: the task never moves

#[test]
fn task_jacobian_proportional_to_the_constraints_gives_rank_zero() {
    // (active mask, J_c): every feasible motion has J_c q̇ = 0, so J_T q̇ = 2 J_c q̇ = 0.
    let cases: Vec<(Vec<bool>, Vec<Vec<f64>>)> = vec![
        (
            vec![true, false, false],
            vec![vec![1.0, 2.0, 3.0], vec![0.0, 1.0, -1.0]],
        ),
        (
            vec![true, true, false, false],
            vec![vec![0.3, -1.2, 2.0, 0.7], vec![1.1, 0.4, -0.5, 2.2]],
        ),
        (
            vec![false, true, true, false, true],
            vec![
                vec![0.9, -0.1, 0.4, 1.3, -0.8],
                vec![0.2, 0.5, -1.7, 0.6, 0.3],
            ],
        ),
    ];
    for (active, jc) in cases {
        let (n, c) = (active.len(), jc.len());
        for m in [1, c] {
            let loaded = direct(&active, m, c);
            let mut q = Vec::new();
            for row in jc.iter().take(m) {
                q.extend(row.iter().map(|x| 2.0 * x));
            }
            for row in &jc {
                q.extend(row.iter().copied());
            }
            let task = loaded.default_task().to_string();
            let data = computed(&*loaded.model, &q);
            let (fast, general) = fast_and_general(&*loaded.model, &task, &data);
            for ev in [&fast, &general] {
                let what = format!(
                    "n = {n}, m = {m}, active {active:?}: {:?} σ = {:?}",
                    ev.case,
                    ev.sigma()
                );
                assert_no_nan(ev, &what);
                assert_eq!(ev.feasible_dim, n - c, "{what}");
                assert_eq!(ev.unbounded, 0, "{what}");
                assert!(ev.stable, "{what}");
                assert_eq!(ev.rank, 0, "{what}");
                assert!(!ev.manipulable && ev.singular, "{what}");
                assert_eq!(ev.singularity, Some(Singularity::I), "{what}");
                for i in 0..m {
                    assert_eq!(ev.sigma[i], 0.0, "{what}");
                    assert_eq!(ev.force[i], f64::INFINITY, "{what}");
                }
                assert_eq!(ev.measures.yoshikawa, 0.0, "{what}");
                assert_eq!(ev.measures.inv_condition, 0.0, "{what}");
                assert_eq!(ev.measures.isotropy, 0.0, "{what}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 5. No NaN from finite input

#[test]
fn huge_diagonal_jacobian_gives_no_nan_on_any_backend() {
    let loaded = direct(&[true; 6], 6, 0);
    let diag = [1e300, 1e300, 1.0, 1.0, 1.0, 0.0];
    let mut q = vec![0.0; 36];
    for (i, d) in diag.iter().enumerate() {
        q[i * 6 + i] = *d;
    }
    let data = computed(&*loaded.model, &q);
    let an = analyzer(&*loaded.model, "all");
    assert!(!backend_names().is_empty());
    for &name in backend_names() {
        let backend: &dyn SvdBackend = backend_by_name(name).unwrap();
        let mut ws = an.workspace(backend);
        for (path, ev) in [
            ("fast", an.evaluate(&data, &mut ws, backend)),
            ("general", an.evaluate_general(&data, &mut ws, backend)),
        ] {
            let what = format!("{name} ({path})");
            let ev = ev.unwrap_or_else(|e| panic!("{what}: {e}"));
            let what = format!(
                "{what}: σ = {:?}, force = {:?}, {:?}",
                ev.sigma(),
                &ev.force,
                ev.measures
            );
            assert_no_nan(&ev, &what);
            // σ = |diag| sorted; relative to 1e300 the unit ones are below the singular
            // tolerance, so they are reported as 1 or as zero semi-axes; the rank is 2.
            assert!(rel_close(ev.sigma[0], 1e300, 1e-12), "{what}");
            assert!(rel_close(ev.sigma[1], 1e300, 1e-12), "{what}");
            for i in 2..5 {
                assert!(
                    ev.sigma[i] == 0.0 || rel_close(ev.sigma[i], 1.0, 1e-12),
                    "{what}"
                );
            }
            assert!(ev.sigma[5] <= 1e-300, "{what}");
            assert_eq!(ev.case, Case::One, "{what}");
            assert_eq!(ev.rank, 2, "{what}");
            assert_eq!(ev.singularity, Some(Singularity::I), "{what}");
            for i in 0..2 {
                // The large axes span e1, e2.
                assert!(ev.axes[i][2..].iter().all(|x| x.abs() < 1e-12), "{what}");
                assert!(rel_close(ev.force[i], 1e-300, 1e-12), "{what}");
            }
            assert_eq!(ev.force[5], f64::INFINITY, "{what}");
            let ms = &ev.measures;
            assert_eq!(ms.yoshikawa, 0.0, "{what}");
            assert_eq!(ms.inv_condition, 0.0, "{what}");
            assert_eq!(ms.condition, f64::INFINITY, "{what}");
            assert_eq!(ms.isotropy, 0.0, "{what}");
            assert_eq!(ms.sigma_min, 0.0, "{what}");
            assert_eq!(ms.penalty, 1.0, "{what}");
            assert_eq!(ms.penalized, 0.0, "{what}");
        }
    }
}

/// `configs` random configurations of a serial arm on every SVD backend (the general path
/// too, every tenth): Ok, no NaN anywhere, σ ≥ 0 (finite or ∞), σ_max = ‖J‖₂ within its bounds
/// from J's largest entry, penalty in [0, 1]. Fails with
/// the number of bad evaluations per backend and the first of each.
fn assert_serial_no_nan(model: &dyn Mechanism, configs: usize, seed: u64, what: &str) {
    let an = analyzer(model, "all");
    let mut report = Vec::new();
    for &name in backend_names() {
        let backend: &dyn SvdBackend = backend_by_name(name).unwrap();
        let mut rng = Rng::new(seed);
        let mut ws = an.workspace(backend);
        let mut data = model.new_data();
        let (mut bad, mut total, mut first) = (0, 0, None);
        for i in 0..configs {
            let q = random_q(model, &mut rng);
            model.compute(&q, &mut data).unwrap();
            let mut evs = vec![("fast", an.evaluate(&data, &mut ws, backend))];
            if i % 10 == 0 {
                evs.push(("general", an.evaluate_general(&data, &mut ws, backend)));
            }
            for (path, ev) in evs {
                total += 1;
                let problem = match ev {
                    Err(e) => Some(format!("error {e}")),
                    Ok(ev) => {
                        let nan: Vec<String> = numbers(&ev)
                            .into_iter()
                            .filter(|(_, v)| v.is_nan())
                            .map(|(n, _)| n)
                            .collect();
                        // ‖J‖₂ lies between J's largest |entry| and √(6·6) times it.
                        let big = (0..6)
                            .flat_map(|r| (0..6).map(move |c| (r, c)))
                            .map(|(r, c)| data.jt[(r, c)].abs())
                            .fold(0.0, f64::max);
                        let ok = nan.is_empty()
                            && ev.sigma().iter().all(|&s| s >= 0.0)
                            && ev.sigma[0] >= big * (1.0 - 1e-12)
                            && ev.sigma[0] <= 6.0 * big * (1.0 + 1e-12)
                            && (0.0..=1.0).contains(&ev.measures.penalty);
                        (!ok).then(|| {
                            format!(
                                "NaN in {nan:?}: σ = {:?} (‖J‖₂ ∈ [{big:e}, {:e}]), {:?}",
                                ev.sigma(),
                                6.0 * big,
                                ev.measures
                            )
                        })
                    }
                };
                if let Some(p) = problem {
                    bad += 1;
                    first.get_or_insert(format!("{path} at {q:?}: {p}"));
                }
            }
        }
        if let Some(first) = first {
            report.push(format!(
                "{name}: {bad} of {total} evaluations bad; first {first}"
            ));
        }
    }
    assert!(report.is_empty(), "{what}:\n{}", report.join("\n"));
}

#[test]
fn ur5_with_a_huge_tool_offset_gives_no_nan() {
    let text = read_robot("ur5.toml");
    let anchor = "[serial]\nconvention = \"dh\"\n";
    assert!(text.contains(anchor));
    let with_tool = |z: &str| {
        text.replacen(
            anchor,
            &format!("{anchor}tool = {{ xyz = [0.0, 0.0, {z}] }}\n"),
            1,
        )
    };
    // Beyond the loader's bound (docs/mechanism-format.md) the file is refused, naming the field.
    let e = load_mechanism_str(&with_tool("1e160"), "ur5_huge_tool.toml").unwrap_err();
    assert!(e.to_string().contains("`serial.tool.xyz`"), "{e}");
    let dir = temp_dir("tool");
    let path = dir.join("ur5_huge_tool.toml");
    std::fs::write(&path, with_tool("1e6")).unwrap();
    let loaded = load_mechanism(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    // The tool point really is 1e6 m out (the arm adds about 1 m).
    let data = computed(&*loaded.model, &[0.1, -1.0, 1.2, 0.3, 0.8, -0.4]);
    assert!(((data.task_pose.translation / 1e6).length() - 1.0).abs() < 1e-5);
    assert_serial_no_nan(&*loaded.model, 1000, 17, "UR5 with a 1e6 m tool");
}

#[test]
fn urdf_with_a_huge_tool_origin_gives_no_nan() {
    let urdf = std::fs::read_to_string(robot("ur5.urdf")).unwrap();
    let flange = "<parent link=\"wrist_3_link\"/><child link=\"tool0\"/>\n    <origin xyz=\"0 0 0.0823\" rpy=\"0 0 0\"/>";
    assert!(urdf.contains(flange));
    let with_tool = |z: &str| {
        urdf.replacen(
            flange,
            &format!("<parent link=\"wrist_3_link\"/><child link=\"tool0\"/>\n    <origin xyz=\"0 0 {z}\" rpy=\"0 0 0\"/>"),
            1,
        )
    };
    let dir = temp_dir("urdf");
    std::fs::write(dir.join("ur5_urdf.toml"), read_robot("ur5_urdf.toml")).unwrap();
    // Beyond the loader's bound the URDF is refused, naming the joint.
    std::fs::write(dir.join("ur5.urdf"), with_tool("1e150")).unwrap();
    let e = load_mechanism(dir.join("ur5_urdf.toml")).unwrap_err();
    assert!(e.to_string().contains("<origin xyz>"), "{e}");
    std::fs::write(dir.join("ur5.urdf"), with_tool("1e6")).unwrap();
    let loaded = load_mechanism(dir.join("ur5_urdf.toml")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let data = computed(&*loaded.model, &[0.1, -1.0, 1.2, 0.3, 0.8, -0.4]);
    assert!(((data.task_pose.translation / 1e6).length() - 1.0).abs() < 1e-5);
    assert_serial_no_nan(&*loaded.model, 1000, 19, "UR5 URDF with a 1e6 m tool");
}

#[test]
fn huge_joint_limits_give_a_finite_penalty() {
    let pi = std::f64::consts::PI;
    let text = read_robot("planar_2r.toml");
    let limits = "lower = -3.141592653589793\nupper = 3.141592653589793";
    assert_eq!(text.matches(limits).count(), 2);
    // Beyond the loader's bound (|x| ≤ 1e6, docs/mechanism-format.md) limits are refused.
    let refused = text.replacen(limits, "lower = -1.797e308\nupper = 1.797e308", 1);
    let e = load_mechanism_str(&refused, "planar_2r_huge_limits.toml").unwrap_err();
    assert!(e.to_string().contains("lower/upper"), "{e}");
    let big = 1e6;
    // θ1's limits, and x(1 − x) of θ1 with x = (θ − l)/(u − l), in a form that cannot overflow.
    type Factor = fn(f64) -> f64;
    let variants: [(String, Factor); 2] = [
        (
            format!("lower = -{big:e}\nupper = {big:e}"),
            // x = 1/2 + θ/(2L): x(1 − x) = (1/2 + t)(1/2 − t), t = θ/(2L).
            |t: f64| {
                let t = t / 1e6 / 2.0;
                (0.5 + t) * (0.5 - t)
            },
        ),
        (
            format!("lower = -3.141592653589793\nupper = {big:e}"),
            // x = (θ + π)/(U + π) ≈ 1e-6, 1 − x = (U − θ)/(U + π).
            |t: f64| {
                let (u, pi) = (1e6, std::f64::consts::PI);
                let x = (t + pi) / u / (1.0 + pi / u);
                x * ((1.0 - t / u) / (1.0 + pi / u))
            },
        ),
    ];
    for (k, (lim, x1)) in variants.iter().enumerate() {
        let text = text.replacen(limits, lim, 1);
        let loaded = load_mechanism_str(&text, "planar_2r_huge_limits.toml").unwrap();
        let model = &*loaded.model;
        assert_eq!(model.config_columns()[0].upper, Some(big));
        // Each form's per-joint factor f = c² x (1 − x) (docs/theory.md §4).
        for (form, c2) in [(PenaltyForm::Normalized, 4.0), (PenaltyForm::Tsai, 1.0)] {
            let mut settings = Settings::new(TaskSelection::parse("vx,vy").unwrap());
            settings.penalty = form;
            let an = Analyzer::new(model, settings).unwrap();
            let mut rng = Rng::new(23 + k as u64);
            let mut ws = an.workspace(&FaerSvd);
            let mut qs = Vec::new();
            for _ in 0..200 {
                let q = [rng.range(-3.0, 3.0), rng.range(-3.0, 3.0)];
                let data = computed(model, &q);
                let ev = an.evaluate(&data, &mut ws, &FaerSvd).unwrap();
                let what = format!("{form:?}, limits {lim:?} at {q:?}: {:?}", ev.measures);
                assert_no_nan(&ev, &what);
                let p = ev.measures.penalty;
                assert!((0.0..=1.0).contains(&p), "{what}");
                // P = 1 − exp(−k f1 f2), k = 100.
                let f1 = c2 * x1(q[0]);
                let f2 = c2 * (q[1] + pi) * (pi - q[1]) / (4.0 * pi * pi);
                let expect = -(-100.0 * f1 * f2).exp_m1();
                assert!(rel_close(p, expect, 1e-9), "{what}: expected {expect}");
                assert!(ev.measures.penalized.is_finite(), "{what}");
                let direct = joint_limit_penalty(
                    &data.joint_positions,
                    model.position_limits(),
                    100.0,
                    form,
                );
                assert!(direct.to_bits() == p.to_bits(), "{what}: {direct}");
                qs.push(q);
            }
            // The lane-wise penalty gives the same bits (structure of arrays: joint i of lane
            // l at i·stride + l).
            for chunk in qs.chunks(MEASURE_LANES) {
                let mut soa = vec![0.0; 2 * MEASURE_LANES];
                for (l, q) in chunk.iter().enumerate() {
                    soa[l] = q[0];
                    soa[MEASURE_LANES + l] = q[1];
                }
                let limits = model.position_limits();
                for arch in wsmap_svd::Isa::available()
                    .into_iter()
                    .filter_map(Arch::new)
                {
                    let mut out = vec![0.0f64; chunk.len()];
                    joint_limit_penalty_lanes(
                        arch,
                        &soa,
                        MEASURE_LANES,
                        limits,
                        100.0,
                        form,
                        &mut out,
                    );
                    for (l, q) in chunk.iter().enumerate() {
                        let one = joint_limit_penalty(q, limits, 100.0, form);
                        assert!(
                            out[l].to_bits() == one.to_bits(),
                            "{arch:?} {form:?}, limits {lim:?}, lane {l} at {q:?}: {} vs {one}",
                            out[l]
                        );
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 6. Constraint row scaling

#[test]
fn scaling_one_constraint_row_changes_nothing() {
    let hex = parallel("hexapod.toml");
    let rpr = parallel("planar_3rpr.toml");
    let five = closed("planar_five_bar.toml");
    let four = closed("planar_four_bar.toml");
    type Case6 = (&'static str, Box<dyn Mechanism>, &'static str, Vec<f64>);
    let cases: Vec<Case6> = vec![
        (
            "three fingers",
            Box::new(closed("three_finger_grasp.toml")),
            "all",
            vec![0.1, 0.7, -1.3, -0.1, 0.9, -1.5, 0.05, 0.8, -1.2],
        ),
        (
            "pinch",
            Box::new(closed("two_finger_pinch.toml")),
            "all",
            vec![0.05, 0.7, -1.3, -0.02, 0.9, -1.5],
        ),
        (
            "five-bar",
            Box::new(five.clone()),
            "vx,vy",
            five_bar_ik(DVec2::new(0.05, 0.45)).unwrap().to_vec(),
        ),
        (
            "five-bar all",
            Box::new(five),
            "all",
            five_bar_ik(DVec2::new(-0.1, 0.35)).unwrap().to_vec(),
        ),
        (
            "four-bar",
            Box::new(four),
            "vx,vy",
            four_bar_row(1.2, 1.0).to_vec(),
        ),
        (
            "hexapod legs",
            Box::new(hex.with_form(Form::Legs { no_spin: true })),
            "all",
            vec![0.02, -0.03, 0.72, 0.05, -0.04, 0.1],
        ),
        (
            "3-RPR",
            Box::new(rpr.clone()),
            "planar",
            vec![0.05, -0.02, 0.15],
        ),
    ];
    for (name, mech, task, q) in cases {
        let data = computed(&*mech, &q);
        let an = analyzer(&*mech, task);
        let mut ws = an.workspace(&FaerSvd);
        let base = an.evaluate_general(&data, &mut ws, &FaerSvd).unwrap();
        assert_no_nan(&base, name);
        for r in 0..data.jc.nrows() {
            for f in [1e-11, 1e11] {
                let mut scaled = data.clone();
                for j in 0..scaled.jc.ncols() {
                    scaled.jc[(r, j)] *= f;
                }
                let ev = an.evaluate_general(&scaled, &mut ws, &FaerSvd).unwrap();
                let what = format!(
                    "{name}: row {r} × {f:e}: {:?} σ = {:?}, unscaled {:?} σ = {:?}",
                    class(&ev),
                    ev.sigma(),
                    class(&base),
                    base.sigma()
                );
                assert_eq!(class(&ev), class(&base), "{what}");
                assert_eq!(ev.feasible_dim, base.feasible_dim, "{what}");
                assert_eq!(ev.passive_motions, base.passive_motions, "{what}");
                let smax = base.sigma()[base.unbounded..]
                    .iter()
                    .copied()
                    .fold(0.0, f64::max);
                for (x, y) in ev.sigma().iter().zip(base.sigma()) {
                    assert!(
                        x == y || rel_close(*x, *y, 1e-9) || (x.max(*y) <= 1e-13 * smax),
                        "{what}"
                    );
                }
            }
        }
    }
}
