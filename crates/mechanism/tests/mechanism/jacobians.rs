//! Jacobians of every robot in `data/robots` against central finite differences of forward
//! kinematics, and the URDF path against the DH path.

use glam::{DAffine3, DVec3};
use wsmap_mechanism::spatial::rotation_log;
use wsmap_mechanism::{load_mechanism, Attachment, Mechanism, Model, Structure};
use wsmap_test_support::{robot, Rng};

fn robots() -> Vec<(String, Model)> {
    let mut out = Vec::new();
    for p in wsmap_test_support::robots() {
        let loaded = load_mechanism(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        out.push((
            p.file_name().unwrap().to_string_lossy().into_owned(),
            loaded.model,
        ));
    }
    assert!(
        out.len() >= 10,
        "expected the shipped robots, found {}",
        out.len()
    );
    out
}

fn random_q(model: &dyn Mechanism, rng: &mut Rng) -> Vec<f64> {
    model
        .config_columns()
        .iter()
        .map(|c| match (c.lower, c.upper) {
            (Some(l), Some(u)) => rng.range(l, u),
            _ => rng.range(-3.0, 3.0),
        })
        .collect()
}

/// Twist `[v; ω]` of the pose change from `a` to `b` over `2h` (central difference).
fn fd_twist(minus: DAffine3, plus: DAffine3, h: f64) -> [f64; 6] {
    let v = (plus.translation - minus.translation) / (2.0 * h);
    let w = rotation_log(plus.matrix3 * minus.matrix3.transpose()) / (2.0 * h);
    [v.x, v.y, v.z, w.x, w.y, w.z]
}

#[test]
fn serial_jacobians_match_finite_differences() {
    let mut rng = Rng::new(0x1234_5678_9abc_def1);
    let h = 1e-6;
    let mut checked = 0;
    for (name, model) in robots() {
        let Model::Serial(arm) = &model else { continue };
        let mut data = arm.new_data();
        for _ in 0..25 {
            let q = random_q(arm, &mut rng);
            arm.compute(&q, &mut data).unwrap();
            for j in 0..q.len() {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[j] += h;
                qm[j] -= h;
                let fd = fd_twist(arm.chain().tool_pose(&qm), arm.chain().tool_pose(&qp), h);
                for (r, fd_r) in fd.iter().enumerate() {
                    let got = data.jt[(r, j)];
                    assert!(
                        (got - fd_r).abs() < 1e-7,
                        "{name}: J[{r},{j}] = {got}, finite difference {fd_r} at {q:?}"
                    );
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 25 * 7, "too few serial robots checked");
}

#[test]
fn closed_chain_constraints_vanish_on_rigid_body_motion() {
    // For each chain alone: move its joints at a random rate, measure its tip twist by finite
    // differences of its FK, and move the body rigidly with the tip. Every attachment type
    // must accept that motion (its rows of J_c vanish). A pure body rotation about the contact
    // point must satisfy point-contact rows but not rigid ones.
    let mut rng = Rng::new(0x0bad_cafe_f00d_1234);
    let h = 1e-6;
    let mut checked = 0;
    for (name, model) in robots() {
        let Model::Closed(mech) = &model else {
            continue;
        };
        let n = mech.coordinates().len();
        let body = n - 6;
        let mut data = mech.new_data();
        for _ in 0..10 {
            let q = random_q(mech, &mut rng);
            mech.compute(&q, &mut data).unwrap();
            let o = data.task_pose.translation;
            for r in 0..6 {
                for c in 0..n {
                    assert_eq!(
                        data.jt[(r, c)],
                        if c == body + r { 1.0 } else { 0.0 },
                        "{name}: J_T[{r},{c}]"
                    );
                }
            }
            for view in mech.chains() {
                let mut qdot = vec![0.0; n];
                let (mut qp, mut qm) =
                    (q[view.cols.clone()].to_vec(), q[view.cols.clone()].to_vec());
                for (k, c) in view.cols.clone().enumerate() {
                    qdot[c] = rng.range(-1.0, 1.0);
                    qp[k] += h * qdot[c];
                    qm[k] -= h * qdot[c];
                }
                let tip = view.chain.tool_pose(&q[view.cols.clone()]);
                let t = fd_twist(
                    view.chain.tool_pose(&qm),
                    view.chain.tool_pose(&qp),
                    1.0 * h,
                );
                let (v, w) = (DVec3::new(t[0], t[1], t[2]), DVec3::new(t[3], t[4], t[5]));
                let vo = v + w.cross(o - tip.translation);
                for (k, x) in [vo.x, vo.y, vo.z, w.x, w.y, w.z].into_iter().enumerate() {
                    qdot[body + k] = x;
                }
                for r in view.rows.clone() {
                    let res: f64 = (0..n).map(|c| data.jc[(r, c)] * qdot[c]).sum();
                    assert!(
                        res.abs() < 1e-7,
                        "{name}: rigid follower violates J_c row {r}: {res}"
                    );
                }
                // Pure rotation about the contact point, joints still.
                let w2 = DVec3::new(0.3, -0.5, 0.8);
                let v2 = w2.cross(o - tip.translation);
                let mut qd2 = vec![0.0; n];
                for (k, x) in [v2.x, v2.y, v2.z, w2.x, w2.y, w2.z].into_iter().enumerate() {
                    qd2[body + k] = x;
                }
                let res: Vec<f64> = view
                    .rows
                    .clone()
                    .map(|r| (0..n).map(|c| data.jc[(r, c)] * qd2[c]).sum())
                    .collect();
                let lin_ok = res.iter().take(3.min(res.len())).all(|x| x.abs() < 1e-12);
                match view.attachment {
                    Attachment::Rigid => assert!(
                        res.iter().any(|x| x.abs() > 1e-3),
                        "{name}: rigid rows ignore rotation"
                    ),
                    _ => assert!(
                        lin_ok,
                        "{name}: point contact rows resist rotation about the contact: {res:?}"
                    ),
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 50, "too few chains checked: {checked}");
}

#[test]
fn inverse_jacobians_match_finite_differences_of_leg_lengths() {
    let mut rng = Rng::new(0x5eed_5eed_5eed_5eed);
    let h = 1e-6;
    let mut checked = 0;
    for (name, model) in robots() {
        let Structure::Inverse { twist_rows } = model.structure() else {
            continue;
        };
        let Model::Parallel(par) = &model else {
            continue;
        };
        let home: Vec<f64> = par
            .home()
            .map(|h| h.to_vec())
            .unwrap_or_else(|| vec![0.0; model.config_columns().len()]);
        let mut data = model.new_data();
        let (mut dp, mut dm) = (model.new_data(), model.new_data());
        for _ in 0..20 {
            // Small random pose around home (keeps legs sensible).
            let q: Vec<f64> = home.iter().map(|x| x + rng.range(-0.05, 0.05)).collect();
            model.compute(&q, &mut data).unwrap();
            let pose = data.task_pose;
            let tw: Vec<f64> = (0..twist_rows.len())
                .map(|_| rng.range(-1.0, 1.0))
                .collect();
            let mut full = [0.0; 6];
            for (k, &r) in twist_rows.iter().enumerate() {
                full[r] = tw[k];
            }
            let (v, w) = (
                DVec3::new(full[0], full[1], full[2]),
                DVec3::new(full[3], full[4], full[5]),
            );
            let moved = |s: f64| {
                let r =
                    glam::DMat3::from_axis_angle(w.normalize(), s * h * w.length()) * pose.matrix3;
                let t = pose.translation + s * h * v;
                pose_to_q(&q, r, t)
            };
            model.compute(&moved(1.0), &mut dp).unwrap();
            model.compute(&moved(-1.0), &mut dm).unwrap();
            for i in 0..data.jinv.nrows() {
                let fd = (dp.joint_positions[i] - dm.joint_positions[i]) / (2.0 * h);
                let got: f64 = (0..tw.len()).map(|k| data.jinv[(i, k)] * tw[k]).sum();
                assert!(
                    (got - fd).abs() < 1e-7,
                    "{name}: leg {i} rate {got}, finite difference {fd}"
                );
            }
            checked += 1;
        }
    }
    assert!(
        checked >= 40,
        "expected hexapod and 3-RPR data files: {checked}"
    );
}

/// Configuration row (x, y, z, roll, pitch, yaw) or planar (x, y, yaw) of pose (r, t).
fn pose_to_q(like: &[f64], r: glam::DMat3, t: DVec3) -> Vec<f64> {
    // R = Rz(yaw) Ry(pitch) Rx(roll).
    let pitch = (-r.x_axis.z).asin();
    let roll = r.y_axis.z.atan2(r.z_axis.z);
    let yaw = r.x_axis.y.atan2(r.x_axis.x);
    if like.len() == 3 {
        vec![t.x, t.y, yaw]
    } else {
        vec![t.x, t.y, t.z, roll, pitch, yaw]
    }
}

#[test]
fn urdf_and_dh_ur5_agree() {
    let dh = load_mechanism(robot("ur5.toml")).unwrap().model;
    let urdf = load_mechanism(robot("ur5_urdf.toml")).unwrap().model;
    assert_eq!(dh.config_columns().len(), urdf.config_columns().len());
    let mut rng = Rng::new(99);
    let (mut a, mut b) = (dh.new_data(), urdf.new_data());
    for _ in 0..50 {
        let q = random_q(&*dh, &mut rng);
        dh.compute(&q, &mut a).unwrap();
        urdf.compute(&q, &mut b).unwrap();
        assert!((a.task_pose.translation - b.task_pose.translation).length() < 1e-12);
        assert!(a.task_pose.matrix3.abs_diff_eq(b.task_pose.matrix3, 1e-12));
        for r in 0..6 {
            for c in 0..6 {
                assert!((a.jt[(r, c)] - b.jt[(r, c)]).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn tool_frame_jacobian_is_the_rotated_base_frame_jacobian() {
    let text = std::fs::read_to_string(robot("ur5.toml")).unwrap();
    let tool = text.replace(
        "convention = \"dh\"",
        "convention = \"dh\"\njacobian_frame = \"tool\"",
    );
    let base = wsmap_mechanism::load_mechanism_str(&text, "ur5.toml")
        .unwrap()
        .model;
    let tool = wsmap_mechanism::load_mechanism_str(&tool, "ur5.toml")
        .unwrap()
        .model;
    let q = [0.3, -1.1, 1.4, -0.2, 0.9, 0.4];
    let (mut a, mut b) = (base.new_data(), tool.new_data());
    base.compute(&q, &mut a).unwrap();
    tool.compute(&q, &mut b).unwrap();
    let rt = a.task_pose.matrix3.transpose();
    for c in 0..6 {
        let v = rt * DVec3::new(a.jt[(0, c)], a.jt[(1, c)], a.jt[(2, c)]);
        let w = rt * DVec3::new(a.jt[(3, c)], a.jt[(4, c)], a.jt[(5, c)]);
        for (r, x) in [v.x, v.y, v.z, w.x, w.y, w.z].into_iter().enumerate() {
            assert!((b.jt[(r, c)] - x).abs() < 1e-14);
        }
    }
}

#[test]
fn an_inline_urdf_is_the_urdf_file() {
    let urdf = std::fs::read_to_string(robot("ur5.urdf")).unwrap();
    let file = load_mechanism(robot("ur5_urdf.toml")).unwrap().model;
    let inline = format!(
        "name = \"inline\"\n[urdf]\nxml = {urdf:?}\nbase_link = \"world\"\ntip_link = \"tool0\"\n"
    );
    let inline = wsmap_mechanism::load_mechanism_str(&inline, "inline.toml")
        .unwrap()
        .model;
    assert_eq!(inline.config_columns(), file.config_columns());
    let q = [0.3, -1.1, 1.4, -0.2, 0.9, 0.4];
    let (mut a, mut b) = (file.new_data(), inline.new_data());
    file.compute(&q, &mut a).unwrap();
    inline.compute(&q, &mut b).unwrap();
    assert_eq!(a.jt, b.jt);
    // Exactly one of `file` and `xml`; the URDF's errors then name the mechanism file.
    for (body, needles) in [
        (
            "file = \"ur5.urdf\"\nxml = \"<robot/>\"",
            vec!["urdf.file | urdf.xml", "exactly one"],
        ),
        ("", vec!["urdf.file | urdf.xml"]),
        (
            "xml = \"<robot name='x'><joint/></robot>\"",
            vec!["inline.toml: URDF"],
        ),
    ] {
        let text = format!("name = \"x\"\n[urdf]\n{body}\ntip_link = \"tool0\"\n");
        let e = wsmap_mechanism::load_mechanism_str(&text, "inline.toml")
            .map(|_| ())
            .unwrap_err()
            .to_string();
        for n in needles {
            assert!(e.contains(n), "{n}: {e}");
        }
    }
}
