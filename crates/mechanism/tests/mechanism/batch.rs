//! The lockstep batch path against `Mechanism::compute`: the same bits per lane (Jacobian,
//! task pose, joint positions) for the robots of `data/robots`, random DH / modified-DH chains
//! (prismatic joints, offsets, base and tool) and random chains with arbitrary joint axes, in
//! both Jacobian frames, for every batch size and every instruction set this CPU runs; and no
//! allocation.

use crate::alloc_count::allocations;

use glam::{DAffine3, DVec3};
use wsmap_mechanism::chain::{Chain, ChainJoint, JointKind};
use wsmap_mechanism::error::Ctx;
use wsmap_mechanism::spatial::pose;
use wsmap_mechanism::spec::{Convention, DhJointSpec, PoseSpec, SerialSpec};
use wsmap_mechanism::{
    load_mechanism, BatchData, JacobianFrame, Mechanism, Model, SerialMechanism, BATCH_LANES,
};
use wsmap_simd::{Arch, Isa};
use wsmap_test_support::{robot as robot_path, robots, Rng};

/// The draws of these tests: `next` uniform in [-1, 1), random poses.
trait Draws {
    fn next(&mut self) -> f64;
    fn pose(&mut self) -> DAffine3;
    fn pose_spec(&mut self) -> Option<PoseSpec>;
}
impl Draws for Rng {
    fn next(&mut self) -> f64 {
        self.signed()
    }
    fn pose(&mut self) -> DAffine3 {
        pose(
            [self.next(), self.next(), self.next()],
            [3.0 * self.next(), 3.0 * self.next(), 3.0 * self.next()],
        )
    }
    fn pose_spec(&mut self) -> Option<PoseSpec> {
        (self.next() > -0.5).then(|| PoseSpec {
            xyz: [self.next(), self.next(), self.next()],
            rpy: [3.0 * self.next(), 3.0 * self.next(), 3.0 * self.next()],
        })
    }
}

fn frame(rng: &mut Rng) -> JacobianFrame {
    if rng.next() > 0.0 {
        JacobianFrame::Tool
    } else {
        JacobianFrame::Base
    }
}

fn isas() -> Vec<Arch> {
    Isa::available().into_iter().filter_map(Arch::new).collect()
}

fn robot(file: &str) -> SerialMechanism {
    match load_mechanism(robot_path(file)).unwrap().model {
        Model::Serial(arm) => arm,
        _ => panic!("{file} is not a serial arm"),
    }
}

/// A DH or modified-DH arm: random lengths, twists (some exactly ±π/2 or 0, as real tables
/// have), offsets, prismatic joints, limits on some joints, base and tool.
fn random_dh(rng: &mut Rng, n: usize) -> SerialMechanism {
    let twist = |rng: &mut Rng| match (rng.next() * 4.0) as i32 {
        -4..=-2 => std::f64::consts::FRAC_PI_2,
        -1 => -std::f64::consts::FRAC_PI_2,
        0 => 0.0,
        _ => 3.0 * rng.next(),
    };
    let joints = (0..n)
        .map(|_| {
            let prismatic = rng.next() > 0.5;
            let limited = rng.next() > 0.0;
            DhJointSpec {
                name: None,
                kind: if prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                },
                a: if rng.next() > 0.0 { rng.next() } else { 0.0 },
                d: if rng.next() > 0.0 { rng.next() } else { 0.0 },
                alpha: twist(rng),
                theta: if prismatic { 3.0 * rng.next() } else { 0.0 },
                offset: if rng.next() > 0.0 { rng.next() } else { 0.0 },
                lower: limited.then_some(-3.0),
                upper: limited.then_some(3.0),
                velocity: None,
                effort: None,
                active: true,
            }
        })
        .collect();
    let spec = SerialSpec {
        convention: if rng.next() > 0.0 {
            Convention::Dh
        } else {
            Convention::Mdh
        },
        base: rng.pose_spec(),
        tool: rng.pose_spec(),
        jacobian_frame: frame(rng),
        joints,
    };
    spec.build("random dh", &Ctx::new("test")).unwrap()
}

/// Arbitrary fixed transforms and joint axes (±x, ±y, ±z and random directions), as URDF
/// chains have: exercises the general (non-DH) step.
fn random_general(rng: &mut Rng, n: usize) -> SerialMechanism {
    let axes = [
        DVec3::Z,
        DVec3::NEG_Z,
        DVec3::X,
        DVec3::NEG_X,
        DVec3::Y,
        DVec3::NEG_Y,
    ];
    let joints = (0..n)
        .map(|i| {
            let limited = rng.next() > 0.0;
            ChainJoint {
                name: format!("j{i}"),
                kind: if rng.next() > 0.4 {
                    JointKind::Revolute
                } else {
                    JointKind::Prismatic
                },
                pre: rng.pose(),
                axis: if rng.next() > -0.3 {
                    axes[i % axes.len()]
                } else {
                    DVec3::new(rng.next(), rng.next(), rng.next()).normalize()
                },
                post: rng.pose(),
                offset: rng.next(),
                lower: limited.then_some(-2.0),
                upper: limited.then_some(2.0),
                velocity: None,
                effort: None,
                active: true,
            }
        })
        .collect();
    let chain = Chain {
        base: rng.pose(),
        joints,
        tool: rng.pose(),
    };
    SerialMechanism::new("random", chain, frame(rng), "serial", &Ctx::new("test")).unwrap()
}

/// Configurations: mostly joint-range values, sometimes large angles (the libm fallback of
/// the lane-wise sin/cos) and exact zeros.
fn configs(rng: &mut Rng, n: usize, count: usize) -> Vec<Vec<f64>> {
    (0..count)
        .map(|_| {
            (0..n)
                .map(|_| match (rng.next() * 20.0) as i32 {
                    19 => 2.0e5 * rng.next(),
                    -19 => 0.0,
                    _ => 4.0 * rng.next(),
                })
                .collect()
        })
        .collect()
}

fn bits(p: &DAffine3) -> [u64; 12] {
    p.to_cols_array().map(f64::to_bits)
}

/// Every batch size and instruction set against `compute`, lane by lane, bit for bit.
fn assert_same_bits(arm: &SerialMechanism, rng: &mut Rng, rounds: usize, label: &str) {
    let bk = arm.batch_kinematics().expect("serial arms batch");
    let n = arm.config_columns().len();
    let mut data = arm.new_data();
    let mut out = bk.new_batch_data();
    let npos = data.joint_positions.len();
    assert_eq!(out.jt.len(), 6 * n * BATCH_LANES, "{label}");
    assert_eq!(out.joint_positions.len(), npos * BATCH_LANES, "{label}");
    for _ in 0..rounds {
        let qs = configs(rng, n, BATCH_LANES);
        let want: Vec<(Vec<u64>, [u64; 12], Vec<u64>)> = qs
            .iter()
            .map(|q| {
                bk.check(q).unwrap();
                arm.compute(q, &mut data).unwrap();
                let jt = (0..6)
                    .flat_map(|r| (0..n).map(move |c| (r, c)))
                    .map(|(r, c)| data.jt[(r, c)].to_bits())
                    .collect();
                let pos = data.joint_positions.iter().map(|x| x.to_bits()).collect();
                (jt, bits(&data.task_pose), pos)
            })
            .collect();
        let refs: Vec<&[f64]> = qs.iter().map(|q| q.as_slice()).collect();
        for size in 1..=BATCH_LANES {
            for isa in isas().into_iter().map(Some).chain([None]) {
                // Poison the outputs so a lane or entry left unwritten shows.
                out.jt.fill(f64::NAN);
                out.joint_positions.fill(f64::NAN);
                out.task_pose = [DAffine3::from_cols_array(&[f64::NAN; 12]); BATCH_LANES];
                match isa {
                    Some(isa) => arm.compute_batch_with(isa, &refs[..size], &mut out),
                    None => bk.compute_batch(Arch::detect(), &refs[..size], &mut out),
                }
                let at = format!("{label}: batch of {size}, {isa:?}");
                for (l, (jt, pose, pos)) in want.iter().enumerate().take(size) {
                    for r in 0..6 {
                        for c in 0..n {
                            let got = out.jt[(r * n + c) * BATCH_LANES + l];
                            assert_eq!(
                                got.to_bits(),
                                jt[r * n + c],
                                "{at}: jt({r}, {c}) of lane {l}: {got} vs {}",
                                f64::from_bits(jt[r * n + c])
                            );
                        }
                    }
                    assert_eq!(bits(&out.task_pose[l]), *pose, "{at}: pose of lane {l}");
                    for (k, &p) in pos.iter().enumerate() {
                        let got = out.joint_positions[k * BATCH_LANES + l];
                        assert_eq!(got.to_bits(), p, "{at}: joint position {k} of lane {l}");
                    }
                }
                // The padding lanes stay finite (the SVD downstream runs on them too).
                assert!(out.jt.iter().all(|x| x.is_finite()), "{at}: padding");
                assert!(out.joint_positions.iter().all(|x| x.is_finite()), "{at}");
                assert!(out.task_pose.iter().all(|p| p.is_finite()), "{at}");
            }
        }
    }
}

#[test]
fn robots_match_compute_bit_for_bit() {
    let mut rng = Rng::new(0x0ba7_c4ed_5eed_0001);
    for file in [
        "ur5.toml",
        "panda.toml",
        "ur5_urdf.toml",
        "puma560.toml",
        "iiwa14.toml",
        "planar_2r.toml",
        "planar_3r.toml",
    ] {
        let arm = robot(file);
        assert_same_bits(&arm, &mut rng, 6, file);
        // Both Jacobian frames, through the same chain.
        for frame in [JacobianFrame::Base, JacobianFrame::Tool] {
            let ctx = Ctx::new(file);
            let arm = SerialMechanism::new(file, arm.chain().clone(), frame, "serial", &ctx);
            assert_same_bits(&arm.unwrap(), &mut rng, 6, &format!("{file} ({frame:?})"));
        }
    }
}

#[test]
fn random_dh_chains_match_compute_bit_for_bit() {
    let mut rng = Rng::new(0x5eed_d400_0000_0002);
    for k in 0..60 {
        let n = 1 + k % 10;
        let arm = random_dh(&mut rng, n);
        assert_same_bits(&arm, &mut rng, 2, &format!("random dh #{k} ({n} joints)"));
    }
}

#[test]
fn random_general_chains_match_compute_bit_for_bit() {
    let mut rng = Rng::new(0x5eed_0000_9e4e_0003);
    for k in 0..60 {
        let n = 1 + k % 10;
        let arm = random_general(&mut rng, n);
        assert_same_bits(
            &arm,
            &mut rng,
            2,
            &format!("random chain #{k} ({n} joints)"),
        );
    }
}

#[test]
fn check_gives_the_errors_of_compute() {
    let arm = robot("ur5.toml");
    let bk = arm.batch_kinematics().unwrap();
    let mut data = arm.new_data();
    for q in [
        vec![0.0; 5],
        vec![0.0; 7],
        vec![0.0, 0.1, f64::NAN, 0.0, 0.0, 0.0],
        vec![0.0, 0.1, 0.2, f64::INFINITY, 0.0, 0.0],
        vec![0.1; 6],
    ] {
        // Debug text: NaN values compare unequal.
        let (got, want) = (bk.check(&q), arm.compute(&q, &mut data));
        assert_eq!(format!("{got:?}"), format!("{want:?}"), "{q:?}");
    }
}

#[test]
fn only_serial_arms_batch() {
    for p in robots() {
        let m = load_mechanism(&p).unwrap().model;
        let serial = matches!(m, Model::Serial(_));
        assert_eq!(m.batch_kinematics().is_some(), serial, "{}", p.display());
    }
}

#[test]
fn compute_batch_does_not_allocate() {
    for file in ["ur5.toml", "panda.toml"] {
        let arm = robot(file);
        let bk = arm.batch_kinematics().unwrap();
        let mut out: BatchData = bk.new_batch_data();
        let mut rng = Rng::new(11);
        let qs = configs(&mut rng, arm.config_columns().len(), BATCH_LANES);
        let refs: Vec<&[f64]> = qs.iter().map(|q| q.as_slice()).collect();
        let isas = isas();
        let before = allocations();
        for size in 1..=BATCH_LANES {
            bk.compute_batch(Arch::detect(), &refs[..size], &mut out);
            for &isa in &isas {
                arm.compute_batch_with(isa, &refs[..size], &mut out);
            }
        }
        assert_eq!(allocations(), before, "{file}");
    }
}

#[test]
fn urdf_chain_with_non_z_axes_matches_compute_bit_for_bit() {
    // Revolute joints about x, y, −z and a skewed axis, and a prismatic joint, through the
    // URDF loader.
    let urdf = r#"<?xml version="1.0"?>
<robot name="skew">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="l5"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0.2"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.1 0.5"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.4 0 0" rpy="0 0.7 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-0.5" upper="0.5" effort="10" velocity="2"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0 0.1 0.2" rpy="1.2 0 -0.4"/><axis xyz="0 0 -1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j5" type="continuous"><parent link="l4"/><child link="l5"/>
    <origin xyz="0.05 0 0.1" rpy="0 0 0"/><axis xyz="0.48 -0.6 0.64"/></joint>
  <joint name="flange" type="fixed"><parent link="l5"/><child link="tip"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/></joint>
</robot>
"#;
    let dir = wsmap_test_support::ScratchDir::new("batch-urdf");
    std::fs::write(dir.join("skew.urdf"), urdf).unwrap();
    let mut rng = Rng::new(0x5eed_0000_0bdf_0004);
    for frame in ["base", "tool"] {
        let toml = format!(
            "name = \"skew\"\n[urdf]\nfile = \"skew.urdf\"\ntip_link = \"tip\"\n\
             jacobian_frame = \"{frame}\"\ntool = {{ xyz = [0.0, 0.0, 0.05] }}\n"
        );
        let loaded = wsmap_mechanism::load_mechanism_str(&toml, dir.join("skew.toml")).unwrap();
        let Model::Serial(arm) = loaded.model else {
            panic!("not serial")
        };
        assert_same_bits(&arm, &mut rng, 8, &format!("skew.urdf ({frame})"));
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn check_all_agrees_with_checking_each_row() {
    use wsmap_mechanism::BatchKinematics;
    let arm = robot("ur5.toml");
    let n = arm.config_columns().len();
    let mut rng = Rng::new(0x5eed_c4ec_0000_0041);
    for bad in [
        None,
        Some(f64::NAN),
        Some(f64::INFINITY),
        Some(f64::NEG_INFINITY),
    ] {
        let mut flat: Vec<f64> = configs(&mut rng, n, 37).concat();
        if let Some(v) = bad {
            let at = ((rng.next() + 1.0) * 0.5 * (flat.len() - 1) as f64) as usize;
            flat[at] = v;
        }
        let each = flat.chunks(n).all(|q| arm.check(q).is_ok());
        assert_eq!(arm.check_all(&flat, n), each, "{bad:?}");
        assert_eq!(each, bad.is_none());
    }
    // Rows of the wrong length never pass.
    let flat = vec![0.1; 4 * (n + 1)];
    assert!(!arm.check_all(&flat, n + 1));
    assert!(!arm.check_all(&flat[..3 * n + 1], n));
}
