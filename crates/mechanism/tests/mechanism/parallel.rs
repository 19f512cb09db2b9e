//! Parallel mechanisms: inverse Jacobian against finite differences, the per-leg (42-coordinate)
//! form against platform kinematics written out here, Fichter's singularity, validation.
//!
//! Independent truth only: leg lengths, node velocities, ranks and determinants are computed
//! in this file from the points and the pose (glam + small dense routines written here).

use std::f64::consts::FRAC_PI_2;

use crate::alloc_count::allocations;

use glam::{DMat3, DVec3};
use wsmap_mechanism::error::{Ctx, MechanismError};
use wsmap_mechanism::spec::ParallelSpec;
use wsmap_mechanism::{
    ConfigError, CoordKind, Form, Mechanism, ParallelMechanism, Structure, Unit,
};
use wsmap_test_support::{robot, Rng};

// ---------------------------------------------------------------------------------------------
// Random draws (wsmap-test-support's SplitMix64 `Rng`).

/// Uniform in the cube [-r, r)³.
fn vec3(rng: &mut Rng, r: f64) -> DVec3 {
    DVec3::new(rng.range(-r, r), rng.range(-r, r), rng.range(-r, r))
}

// ---------------------------------------------------------------------------------------------
// Geometry written out independently.

/// R = Rz(yaw) Ry(pitch) Rx(roll), from explicit matrices.
fn rot_rpy(roll: f64, pitch: f64, yaw: f64) -> DMat3 {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    // Columns.
    let rx = DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, cr, sr),
        DVec3::new(0.0, -sr, cr),
    );
    let ry = DMat3::from_cols(
        DVec3::new(cp, 0.0, -sp),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(sp, 0.0, cp),
    );
    let rz = DMat3::from_cols(
        DVec3::new(cy, sy, 0.0),
        DVec3::new(-sy, cy, 0.0),
        DVec3::new(0.0, 0.0, 1.0),
    );
    rz * ry * rx
}

/// Rodrigues: exp([w]×).
fn exp_so3(w: DVec3) -> DMat3 {
    let th = w.length();
    if th == 0.0 {
        return DMat3::IDENTITY;
    }
    let k = w / th;
    let kx = DMat3::from_cols(
        DVec3::new(0.0, k.z, -k.y),
        DVec3::new(-k.z, 0.0, k.x),
        DVec3::new(k.y, -k.x, 0.0),
    );
    DMat3::IDENTITY + kx * th.sin() + kx * kx * (1.0 - th.cos())
}

/// Platform pose (R, t) of a configuration row.
fn pose(planar: bool, q: &[f64]) -> (DMat3, DVec3) {
    if planar {
        (rot_rpy(0.0, 0.0, q[2]), DVec3::new(q[0], q[1], 0.0))
    } else {
        (rot_rpy(q[3], q[4], q[5]), DVec3::new(q[0], q[1], q[2]))
    }
}

fn leg_lengths(base: &[DVec3], plat: &[DVec3], rot: DMat3, t: DVec3) -> Vec<f64> {
    base.iter()
        .zip(plat)
        .map(|(b, p)| (t + rot * *p - *b).length())
        .collect()
}

fn points_toml(pts: &[DVec3], planar: bool) -> String {
    let items: Vec<String> = pts
        .iter()
        .map(|p| {
            if planar {
                format!("[{:.17e}, {:.17e}]", p.x, p.y)
            } else {
                format!("[{:.17e}, {:.17e}, {:.17e}]", p.x, p.y, p.z)
            }
        })
        .collect();
    format!("[{}]", items.join(", "))
}

/// Random geometry: base points around radius `rb` at z ≈ 0, platform points around `rp`.
fn random_geometry(rng: &mut Rng, legs: usize, planar: bool) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut base = Vec::new();
    let mut plat = Vec::new();
    for i in 0..legs {
        let a = std::f64::consts::TAU * (i as f64 + rng.range(-0.3, 0.3)) / legs as f64;
        let rb = rng.range(0.6, 1.2);
        let rp = rng.range(0.2, 0.5);
        let b = rng.range(-0.4, 0.4);
        let (zb, zp) = if planar {
            (0.0, 0.0)
        } else {
            (rng.range(-0.05, 0.05), rng.range(-0.05, 0.05))
        };
        base.push(DVec3::new(rb * a.cos(), rb * a.sin(), zb));
        plat.push(DVec3::new(rp * (a + b).cos(), rp * (a + b).sin(), zp));
    }
    (base, plat)
}

fn build(src: &str) -> Result<ParallelMechanism, MechanismError> {
    let spec: ParallelSpec = toml::from_str(src).expect("spec parses");
    spec.build("test", &Ctx::new("test"))
}

fn build_points(base: &[DVec3], plat: &[DVec3], planar: bool) -> ParallelMechanism {
    let src = format!(
        "planar = {planar}\nbase_points = {}\nplatform_points = {}\n",
        points_toml(base, planar),
        points_toml(plat, planar)
    );
    build(&src).expect("valid geometry")
}

fn random_pose(rng: &mut Rng, planar: bool) -> Vec<f64> {
    if planar {
        vec![
            rng.range(-0.2, 0.2),
            rng.range(-0.2, 0.2),
            rng.range(-0.6, 0.6),
        ]
    } else {
        vec![
            rng.range(-0.15, 0.15),
            rng.range(-0.15, 0.15),
            rng.range(0.6, 1.0),
            rng.range(-0.4, 0.4),
            rng.range(-0.4, 0.4),
            rng.range(-0.8, 0.8),
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// Dense helpers written here (row-major Vec<Vec<f64>>).

fn to_rows(m: &faer::Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn mat_vec(m: &[Vec<f64>], x: &[f64]) -> Vec<f64> {
    m.iter()
        .map(|r| r.iter().zip(x).map(|(a, b)| a * b).sum())
        .collect()
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// Reduced row echelon form with partial (column-wise) pivoting; returns (rank, pivot columns,
/// reduced matrix). Entries below `tol · max|a|` count as zero.
fn rref(mut a: Vec<Vec<f64>>, rtol: f64) -> (usize, Vec<usize>, Vec<Vec<f64>>) {
    let rows = a.len();
    let cols = if rows == 0 { 0 } else { a[0].len() };
    let scale = a.iter().map(|r| max_abs(r)).fold(0.0, f64::max).max(1e-300);
    let tol = rtol * scale;
    let mut pivots = Vec::new();
    let mut r = 0;
    for c in 0..cols {
        if r == rows {
            break;
        }
        let (p, best) = (r..rows)
            .map(|i| (i, a[i][c].abs()))
            .fold((r, -1.0), |acc, x| if x.1 > acc.1 { x } else { acc });
        if best <= tol {
            for row in a.iter_mut().skip(r) {
                row[c] = 0.0;
            }
            continue;
        }
        a.swap(r, p);
        let piv = a[r][c];
        for v in a[r].iter_mut() {
            *v /= piv;
        }
        let pivot_row = a[r].clone();
        for (i, row) in a.iter_mut().enumerate() {
            if i != r && row[c] != 0.0 {
                let f = row[c];
                for (v, pv) in row.iter_mut().zip(&pivot_row) {
                    *v -= f * pv;
                }
            }
        }
        pivots.push(c);
        r += 1;
    }
    (r, pivots, a)
}

fn rank(a: &[Vec<f64>]) -> usize {
    rref(a.to_vec(), 1e-10).0
}

/// Basis of the null space of `a` (from its RREF).
fn null_space(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let cols = a[0].len();
    let (rk, pivots, r) = rref(a.to_vec(), 1e-10);
    let free: Vec<usize> = (0..cols).filter(|c| !pivots.contains(c)).collect();
    free.iter()
        .map(|&f| {
            let mut z = vec![0.0; cols];
            z[f] = 1.0;
            for (k, &pc) in pivots.iter().enumerate().take(rk) {
                z[pc] = -r[k][f];
            }
            z
        })
        .collect()
}

/// Determinant by LU with partial pivoting.
fn det(mut a: Vec<Vec<f64>>) -> f64 {
    let n = a.len();
    let mut d = 1.0;
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        if a[p][c] == 0.0 {
            return 0.0;
        }
        if p != c {
            a.swap(p, c);
            d = -d;
        }
        d *= a[c][c];
        let (top, bottom) = a.split_at_mut(c + 1);
        let pivot = &top[c];
        for row in bottom {
            let f = row[c] / pivot[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
        }
    }
    d
}

// ---------------------------------------------------------------------------------------------
// Inverse Jacobian vs finite differences.

/// Central differences of the leg lengths along each twist component.
fn fd_jinv(m: &ParallelMechanism, q: &[f64], h: f64) -> Vec<Vec<f64>> {
    let planar = m.is_planar();
    let (rot, t) = pose(planar, q);
    let comps: Vec<(DVec3, DVec3)> = if planar {
        vec![
            (DVec3::X, DVec3::ZERO),
            (DVec3::Y, DVec3::ZERO),
            (DVec3::ZERO, DVec3::Z),
        ]
    } else {
        let mut v = Vec::new();
        for k in 0..3 {
            v.push((DVec3::AXES[k], DVec3::ZERO));
        }
        for k in 0..3 {
            v.push((DVec3::ZERO, DVec3::AXES[k]));
        }
        v
    };
    let l = m.leg_count();
    let mut j = vec![vec![0.0; comps.len()]; l];
    for (k, (dv, dw)) in comps.iter().enumerate() {
        let plus = leg_lengths(
            m.base_points(),
            m.platform_points(),
            exp_so3(*dw * h) * rot,
            t + *dv * h,
        );
        let minus = leg_lengths(
            m.base_points(),
            m.platform_points(),
            exp_so3(*dw * -h) * rot,
            t - *dv * h,
        );
        for i in 0..l {
            j[i][k] = (plus[i] - minus[i]) / (2.0 * h);
        }
    }
    j
}

fn check_jinv_fd(planar: bool, legs: usize, seed: u64) {
    let mut rng = Rng::new(seed);
    for _ in 0..20 {
        let (base, plat) = random_geometry(&mut rng, legs, planar);
        let m = build_points(&base, &plat, planar);
        let mut data = m.new_data();
        for _ in 0..10 {
            let q = random_pose(&mut rng, planar);
            m.compute(&q, &mut data).expect("feasible pose");
            let jinv = to_rows(&data.jinv);
            let fd = fd_jinv(&m, &q, 1e-5);
            let scale = jinv.iter().map(|r| max_abs(r)).fold(1.0, f64::max);
            for i in 0..legs {
                for k in 0..jinv[i].len() {
                    let err = (jinv[i][k] - fd[i][k]).abs() / scale;
                    assert!(
                        err < 1e-7,
                        "J_inv[{i}][{k}] = {} vs FD {}",
                        jinv[i][k],
                        fd[i][k]
                    );
                }
            }
            // Leg lengths and task pose.
            let (rot, t) = pose(planar, &q);
            let d = leg_lengths(&base, &plat, rot, t);
            assert_eq!(data.joint_positions.len(), legs);
            for (got, want) in data.joint_positions.iter().zip(&d) {
                assert!((got - want).abs() < 1e-12 * (1.0 + want));
            }
            assert!((data.task_pose.translation - t).length() < 1e-14);
            let dm = data.task_pose.matrix3 - rot;
            assert!(dm.x_axis.length() + dm.y_axis.length() + dm.z_axis.length() < 1e-13);
        }
    }
}

#[test]
fn jinv_matches_finite_differences_spatial() {
    check_jinv_fd(false, 6, 1);
    check_jinv_fd(false, 8, 2);
}

#[test]
fn jinv_matches_finite_differences_planar() {
    check_jinv_fd(true, 3, 3);
    check_jinv_fd(true, 4, 4);
}

/// The inverse form's general path: q̇ = [J_inv V; V] is feasible and maps to V.
#[test]
fn inverse_form_general_path() {
    let mut rng = Rng::new(5);
    for planar in [false, true] {
        let legs = if planar { 3 } else { 6 };
        let (base, plat) = random_geometry(&mut rng, legs, planar);
        let m = build_points(&base, &plat, planar);
        let rows = m.twist_rows().to_vec();
        assert_eq!(
            m.structure(),
            Structure::Inverse {
                twist_rows: rows.clone()
            }
        );
        let mut data = m.new_data();
        let q = random_pose(&mut rng, planar);
        m.compute(&q, &mut data).unwrap();
        let v: Vec<f64> = (0..rows.len()).map(|_| rng.range(-1.0, 1.0)).collect();
        let jinv = to_rows(&data.jinv);
        let mut qd = mat_vec(&jinv, &v);
        qd.extend_from_slice(&v);
        assert!(max_abs(&mat_vec(&to_rows(&data.jc), &qd)) < 1e-13);
        let vt = mat_vec(&to_rows(&data.jt), &qd);
        let mut want = [0.0; 6];
        for (k, &r) in rows.iter().enumerate() {
            want[r] = v[k];
        }
        for r in 0..6 {
            assert!((vt[r] - want[r]).abs() < 1e-14);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The per-leg form.

/// Feasible q̇ for platform twist (v, ω), written out from the leg kinematics.
fn legs_qdot(
    base: &[DVec3],
    plat: &[DVec3],
    q: &[f64],
    planar: bool,
    v: DVec3,
    w: DVec3,
) -> Vec<f64> {
    let (rot, t) = pose(planar, q);
    let l = base.len();
    let per = if planar { 3 } else { 7 };
    let mut qd = vec![0.0; per * l];
    for i in 0..l {
        let r = rot * plat[i];
        let leg = t + r - base[i];
        let d = leg.length();
        let e = leg / d;
        let node = v + w.cross(r);
        let dd = e.dot(node);
        let wl = e.cross(node) / d;
        let wr = w - wl;
        qd[i] = dd;
        if planar {
            qd[l + i] = wl.z;
            qd[2 * l + i] = wr.z;
        } else {
            for k in 0..3 {
                qd[l + 3 * i + k] = wl[k];
                qd[4 * l + 3 * i + k] = wr[k];
            }
        }
    }
    qd
}

fn spin_vector(m: &ParallelMechanism, data_q: &[f64], leg: usize) -> Vec<f64> {
    let (rot, t) = pose(false, data_q);
    let l = m.leg_count();
    let e = (t + rot * m.platform_points()[leg] - m.base_points()[leg]).normalize();
    let mut s = vec![0.0; 7 * l];
    for k in 0..3 {
        s[l + 3 * leg + k] = e[k];
        s[4 * l + 3 * leg + k] = -e[k];
    }
    s
}

fn check_legs_form(planar: bool, legs: usize, seed: u64) {
    let mut rng = Rng::new(seed);
    for _ in 0..10 {
        let (base, plat) = random_geometry(&mut rng, legs, planar);
        let inv = build_points(&base, &plat, planar);
        for no_spin in [false, true] {
            let m = inv.with_form(Form::Legs { no_spin });
            let spins = if no_spin || planar { 0 } else { legs };
            assert_eq!(
                m.structure(),
                Structure::Eliminated {
                    twist_rows: inv.twist_rows().to_vec(),
                    passive_motions: spins
                }
            );
            let per = if planar { 3 } else { 7 };
            let n = per * legs;
            assert_eq!(m.coordinates().len(), n);
            let spin_rows = if no_spin && !planar { legs } else { 0 };
            let t = if planar { 3 } else { 6 };
            assert_eq!(m.constraint_rows(), t * (legs - 1) + spin_rows);
            let mut data = m.new_data();
            let mut idata = inv.new_data();
            for _ in 0..5 {
                let q = random_pose(&mut rng, planar);
                m.compute(&q, &mut data).unwrap();
                inv.compute(&q, &mut idata).unwrap();
                let jc = to_rows(&data.jc);
                let jt = to_rows(&data.jt);
                assert_eq!(jc.len(), m.constraint_rows());
                assert_eq!(jt.len(), 6);
                let mut v = vec3(&mut rng, 1.0);
                let mut w = vec3(&mut rng, 1.0);
                if planar {
                    v.z = 0.0;
                    w.x = 0.0;
                    w.y = 0.0;
                }
                let qd = legs_qdot(&base, &plat, &q, planar, v, w);
                let res = mat_vec(&jc, &qd);
                assert!(max_abs(&res) < 1e-12, "J_c q̇ = {res:?}");
                let vt = mat_vec(&jt, &qd);
                let want = [v.x, v.y, v.z, w.x, w.y, w.z];
                for r in 0..6 {
                    assert!(
                        (vt[r] - want[r]).abs() < 1e-12,
                        "J_T q̇ = {vt:?}, want {want:?}"
                    );
                }
                // Rank and null space: every feasible motion's leg rates are J_inv of its twist.
                let rk = rank(&jc);
                let expect_rank = if planar {
                    3 * (legs - 1)
                } else {
                    6 * (legs - 1) + spin_rows
                };
                assert_eq!(rk, expect_rank);
                let ns = null_space(&jc);
                assert_eq!(ns.len(), n - expect_rank);
                let jinv = to_rows(&idata.jinv);
                let rows = m.twist_rows();
                for z in &ns {
                    assert!(max_abs(&mat_vec(&jc, z)) < 1e-9 * (1.0 + max_abs(z)));
                    let vt = mat_vec(&jt, z);
                    let vt_sel: Vec<f64> = rows.iter().map(|&r| vt[r]).collect();
                    let dd = mat_vec(&jinv, &vt_sel);
                    for i in 0..legs {
                        assert!((dd[i] - z[i]).abs() < 1e-9 * (1.0 + max_abs(z)));
                    }
                }
                if !planar {
                    for leg in 0..legs {
                        let s = spin_vector(&m, &q, leg);
                        let cs = max_abs(&mat_vec(&jc, &s));
                        assert!(max_abs(&mat_vec(&jt, &s)) < 1e-12);
                        if no_spin {
                            assert!(cs > 0.5, "no-spin rows must reject the spin of leg {leg}");
                        } else {
                            assert!(cs < 1e-12, "leg spin must be feasible: {cs}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn legs_form_spatial_hexapod() {
    check_legs_form(false, 6, 11);
}

#[test]
fn legs_form_spatial_redundant() {
    check_legs_form(false, 8, 12);
}

#[test]
fn legs_form_planar() {
    check_legs_form(true, 3, 13);
    check_legs_form(true, 5, 14);
}

#[test]
fn legs_form_coordinates_and_spec() {
    let src = "form = \"legs\"\nsemi_regular = { base_radius = 0.5, platform_radius = 0.3, \
               base_spread_deg = 20.0, platform_spread_deg = 20.0 }\nleg_velocity = 0.2\n\
               leg_force = 1500.0\n";
    let m = build(src).unwrap();
    assert_eq!(m.form(), Form::Legs { no_spin: true });
    let c = m.coordinates();
    assert_eq!(c.len(), 42);
    for (i, coord) in c.iter().enumerate() {
        assert_eq!(coord.active, i < 6, "{}", coord.name);
        if i < 6 {
            assert_eq!(coord.kind, CoordKind::Prismatic);
            assert_eq!(coord.velocity_limit, Some(0.2));
            assert_eq!(coord.effort_limit, Some(1500.0));
        } else {
            assert_eq!(coord.kind, CoordKind::Twist);
        }
    }
    assert_eq!(m.constraint_rows(), 36);
    let m2 = build(&format!("no_spin = false\n{src}")).unwrap();
    assert_eq!(m2.constraint_rows(), 30);
    let inv = m.with_form(Form::Inverse);
    assert_eq!(inv.coordinates().len(), 12);
    assert_eq!(inv.constraint_rows(), 6);
    assert!(inv.coordinates()[6..]
        .iter()
        .all(|c| !c.active && c.kind == CoordKind::Twist));
}

// ---------------------------------------------------------------------------------------------
// Fichter's singularity of the semi-regular hexapod.

fn semi_regular(rb: f64, rp: f64, sb: f64, sp: f64) -> ParallelMechanism {
    build(&format!(
        "semi_regular = {{ base_radius = {rb}, platform_radius = {rp}, base_spread_deg = {sb}, \
         platform_spread_deg = {sp} }}"
    ))
    .unwrap()
}

/// |det J_inv| / Π row norms, J_inv written out here from the points.
fn relative_det(m: &ParallelMechanism, q: &[f64]) -> f64 {
    let (rot, t) = pose(false, q);
    let rows: Vec<Vec<f64>> = m
        .base_points()
        .iter()
        .zip(m.platform_points())
        .map(|(b, p)| {
            let r = rot * *p;
            let e = (t + r - *b).normalize();
            let c = r.cross(e);
            vec![e.x, e.y, e.z, c.x, c.y, c.z]
        })
        .collect();
    let norms: f64 = rows
        .iter()
        .map(|r| r.iter().map(|v| v * v).sum::<f64>().sqrt())
        .product();
    det(rows) / norms
}

#[test]
fn fichter_singularity() {
    let mut checked = 0;
    for (rb, rp) in [(0.5, 0.3), (1.0, 0.4), (0.8, 0.8), (0.3, 0.6)] {
        for (sb, sp) in [
            (20.0, 20.0),
            (10.0, 30.0),
            (40.0, 15.0),
            (0.0, 0.0),
            (60.0, 20.0),
            (5.0, 50.0),
        ] {
            let m = semi_regular(rb, rp, sb, sp);
            let mut data = m.new_data();
            for z in [0.2, 0.5, 0.8, 1.2] {
                for yaw in [FRAC_PI_2, -FRAC_PI_2] {
                    let q = [0.0, 0.0, z, 0.0, 0.0, yaw];
                    let d = relative_det(&m, &q);
                    assert!(
                        d.abs() < 1e-12,
                        "rb {rb} rp {rp} spreads {sb}/{sp} z {z} yaw {yaw}: {d}"
                    );
                    // The model's own J_inv agrees.
                    m.compute(&q, &mut data).unwrap();
                    let dm = det(to_rows(&data.jinv));
                    let norms: f64 = to_rows(&data.jinv)
                        .iter()
                        .map(|r| r.iter().map(|v| v * v).sum::<f64>().sqrt())
                        .product();
                    assert!((dm / norms).abs() < 1e-12);
                }
                let q0 = [0.0, 0.0, z, 0.0, 0.0, 0.0];
                let d0 = relative_det(&m, &q0);
                assert!(
                    d0.abs() > 1e-3,
                    "rb {rb} rp {rp} spreads {sb}/{sp} z {z} yaw 0: {d0}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 96);
}

/// The generator's joints: pairs at 120°k ± β_b/2 and 120°k + 60° ± β_p/2; every base joint
/// goes to the nearest platform joint of a neighbouring pair, and at yaw 0 all legs are equal.
#[test]
fn semi_regular_layout() {
    let (sb, sp) = (24.0f64, 16.0f64);
    let m = semi_regular(0.5, 0.3, sb, sp);
    let ang = |p: DVec3| p.y.atan2(p.x).to_degrees().rem_euclid(360.0);
    let near = |a: f64, b: f64| ((a - b + 540.0).rem_euclid(360.0) - 180.0).abs() < 1e-9;
    let mut base_seen = Vec::new();
    for (b, p) in m.base_points().iter().zip(m.platform_points()) {
        assert!((b.length() - 0.5).abs() < 1e-12 && b.z == 0.0);
        assert!((p.length() - 0.3).abs() < 1e-12 && p.z == 0.0);
        let (ab, ap) = (ang(*b), ang(*p));
        // Base joint k±, nearest pair centre direction.
        let k = ((ab / 120.0).round() as i64).rem_euclid(3) as f64;
        let side = if near(ab, 120.0 * k + sb / 2.0) {
            1.0
        } else {
            -1.0
        };
        assert!(near(ab, 120.0 * k + side * sb / 2.0));
        // Neighbouring platform pair on that side, its nearest joint.
        assert!(
            near(ap, 120.0 * k + side * (60.0 - sp / 2.0)),
            "base {ab} -> platform {ap}"
        );
        base_seen.push(ab);
    }
    base_seen.sort_by(f64::total_cmp);
    base_seen.dedup_by(|a, b| near(*a, *b));
    assert_eq!(base_seen.len(), 6);
    let d = leg_lengths(
        m.base_points(),
        m.platform_points(),
        rot_rpy(0.0, 0.0, 0.0),
        DVec3::new(0.0, 0.0, 0.7),
    );
    assert!(d.iter().all(|x| (x - d[0]).abs() < 1e-12));
}

// ---------------------------------------------------------------------------------------------
// Compute behaviour.

#[test]
fn compute_does_not_allocate() {
    // The counter sees allocations on this thread.
    let before = allocations();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before);
    drop(probe);
    let mut rng = Rng::new(21);
    for planar in [false, true] {
        let legs = if planar { 3 } else { 6 };
        let (base, plat) = random_geometry(&mut rng, legs, planar);
        let inv = build_points(&base, &plat, planar);
        let forms = [
            inv.clone(),
            inv.with_form(Form::Legs { no_spin: true }),
            inv.with_form(Form::Legs { no_spin: false }),
        ];
        for m in &forms {
            let mut data = m.new_data();
            let q = random_pose(&mut rng, planar);
            m.compute(&q, &mut data).unwrap();
            let before = allocations();
            for _ in 0..10 {
                m.compute(&q, &mut data).unwrap();
            }
            assert_eq!(allocations(), before, "compute allocated ({:?})", m.form());
        }
    }
}

#[test]
fn zero_length_leg_is_infeasible_and_limits_do_not_block() {
    // Leg 1 joins (1, 0, 0) to platform point (0.3, 0, 0): at x = 0.7, z = 0 it has zero length.
    let src = "base_points = [[1,0,0],[0,1,0],[-1,0,0],[0,-1,0],[0.7,0.7,0],[-0.7,-0.7,0]]\n\
               platform_points = [[0.3,0,0],[0,0.3,0],[-0.3,0,0],[0,-0.3,0],[0.2,-0.2,0],[-0.2,0.2,0]]\n\
               leg_min = 0.5\nleg_max = 0.9\n";
    let m = build(src).unwrap();
    assert_eq!(m.position_limits().len(), 6);
    assert!(m
        .position_limits()
        .iter()
        .all(|p| p.lower == 0.5 && p.upper == 0.9));
    for m in [m.clone(), m.with_form(Form::Legs { no_spin: true })] {
        let mut data = m.new_data();
        let err = m
            .compute(&[0.7, 0.0, 0.0, 0.0, 0.0, 0.0], &mut data)
            .unwrap_err();
        assert_eq!(err, ConfigError::LegZeroLength { leg: 1 });
        let msg = err.to_string();
        assert!(
            msg.contains("leg 1") && msg.contains("zero length"),
            "{msg}"
        );
        // Far outside the leg limits: still evaluates.
        m.compute(&[0.0, 0.0, 3.0, 0.1, 0.0, 0.0], &mut data)
            .unwrap();
        assert!(data.joint_positions.iter().all(|d| *d > 2.0));
        assert!(matches!(
            m.compute(&[0.0; 5], &mut data),
            Err(ConfigError::Arity {
                expected: 6,
                got: 5
            })
        ));
        let err = m
            .compute(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0], &mut data)
            .unwrap_err();
        assert!(
            matches!(err, ConfigError::NonFinite { column: 2, .. }),
            "{err:?}"
        );
        assert_eq!(
            err.named(m.config_columns()),
            "configuration value z = NaN is not finite"
        );
    }
}

#[test]
fn columns_and_defaults() {
    let m = semi_regular(0.5, 0.3, 20.0, 20.0);
    let names: Vec<&str> = m.config_columns().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z", "roll", "pitch", "yaw"]);
    let units: Vec<Unit> = m.config_columns().iter().map(|c| c.unit).collect();
    assert_eq!(
        units,
        [
            Unit::Metre,
            Unit::Metre,
            Unit::Metre,
            Unit::Radian,
            Unit::Radian,
            Unit::Radian
        ]
    );
    assert_eq!(m.default_task(), None);
    assert!(m.position_limits().is_empty());
    assert_eq!(m.name(), "test");
    let p = build(
        "planar = true\nbase_points = [[1,0],[-0.5,0.866],[-0.5,-0.866]]\n\
         platform_points = [[0.3,0,0],[-0.15,0.26,0],[-0.15,-0.26,0]]\nhome = [0.0, 0.0, 0.1]\n",
    )
    .unwrap();
    let names: Vec<&str> = p.config_columns().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "yaw"]);
    assert_eq!(p.default_task(), Some("planar"));
    assert_eq!(p.home(), Some(&[0.0, 0.0, 0.1][..]));
    assert_eq!(
        p.structure(),
        Structure::Inverse {
            twist_rows: vec![0, 1, 5]
        }
    );
    let mut data = p.new_data();
    assert_eq!((data.jinv.nrows(), data.jinv.ncols()), (3, 3));
    p.compute(&[0.0, 0.0, 0.1], &mut data).unwrap();
}

// ---------------------------------------------------------------------------------------------
// Validation.

const HEX_B: &str = "[[1,0,0],[0,1,0],[-1,0,0],[0,-1,0],[0.7,0.7,0],[-0.7,-0.7,0]]";
const HEX_P: &str = "[[0.3,0,0],[0,0.3,0],[-0.3,0,0],[0,-0.3,0],[0.2,-0.2,0],[-0.2,0.2,0]]";

fn field_of(src: &str) -> String {
    match build(src) {
        Err(MechanismError::Field { field, .. }) => field,
        Err(e) => panic!("expected a field error, got {e}"),
        Ok(_) => panic!("expected an error for:\n{src}"),
    }
}

#[test]
fn bad_specs_name_the_field() {
    let hex = format!("base_points = {HEX_B}\nplatform_points = {HEX_P}\n");
    let sr = "semi_regular = { base_radius = 0.5, platform_radius = 0.3, base_spread_deg = 20.0, \
              platform_spread_deg = 20.0 }\n";
    let cases: Vec<(String, &str)> = vec![
        (format!("{hex}leg_min = -1.0\nleg_max = 1.0"), "parallel.leg_min"),
        (format!("{hex}leg_min = 1.0\nleg_max = 0.5"), "parallel.leg_min"),
        (format!("{hex}leg_min = 0.5\nleg_max = inf"), "parallel.leg_max"),
        (format!("{hex}leg_min = 0.5"), "parallel.leg_max"),
        (format!("{hex}leg_max = 0.5"), "parallel.leg_min"),
        (format!("{hex}leg_velocity = 0.0"), "parallel.leg_velocity"),
        (format!("{hex}leg_force = nan"), "parallel.leg_force"),
        (format!("{hex}home = [0, 0, 0.5]"), "parallel.home"),
        (format!("{hex}home = [0, 0, nan, 0, 0, 0]"), "parallel.home[2]"),
        (format!("{hex}home = [0.7, 0, 0, 0, 0, 0]"), "parallel.home"),
        (format!("base_points = {HEX_B}\nplatform_points = [[0,0,0],[1,0,0],[0,1,0]]"), "parallel.platform_points"),
        ("base_points = [[1,0,0],[0,1,0],[-1,0,0],[0,-1,0],[0.7,0.7,0]]\nplatform_points = [[0.3,0,0],[0,0.3,0],[-0.3,0,0],[0,-0.3,0],[0.2,-0.2,0]]".into(), "parallel.base_points"),
        (format!("base_points = [[0,0,0],[1,0,0],[2,0,0],[3,0,0],[4,0,0],[5,0,0]]\nplatform_points = {HEX_P}"), "parallel.base_points"),
        (format!("base_points = {HEX_B}\nplatform_points = [[0,0,0],[0,0,1],[0,0,2],[0,0,3],[0,0,4],[0,0,5]]"), "parallel.platform_points"),
        (format!("base_points = {HEX_B}\nplatform_points = [[0.3,0,0],[0,0.3],[-0.3,0,0],[0,-0.3,0],[0.2,-0.2,0],[-0.2,0.2,0]]"), "parallel.platform_points[1]"),
        (format!("base_points = [[1,0,0],[0,1,0],[-1,0,inf],[0,-1,0],[0.7,0.7,0],[-0.7,-0.7,0]]\nplatform_points = {HEX_P}"), "parallel.base_points[2][2]"),
        ("base_points = [[1,0,0],[1,0,0],[-1,0,0],[0,-1,0],[0.7,0.7,0],[-0.7,-0.7,0]]\nplatform_points = [[0.3,0,0],[0.3,0,0],[-0.3,0,0],[0,-0.3,0],[0.2,-0.2,0],[-0.2,0.2,0]]".into(), "parallel.platform_points"),
        (format!("base_points = {HEX_B}"), "parallel.platform_points"),
        (format!("platform_points = {HEX_P}"), "parallel.base_points"),
        (String::new(), "parallel"),
        (format!("{hex}{sr}"), "parallel.semi_regular"),
        (format!("planar = true\n{sr}"), "parallel.semi_regular"),
        ("semi_regular = { base_radius = -0.5, platform_radius = 0.3, base_spread_deg = 20.0, platform_spread_deg = 20.0 }".into(), "parallel.semi_regular.base_radius"),
        ("semi_regular = { base_radius = 0.5, platform_radius = 0.0, base_spread_deg = 20.0, platform_spread_deg = 20.0 }".into(), "parallel.semi_regular.platform_radius"),
        ("semi_regular = { base_radius = 0.5, platform_radius = 0.3, base_spread_deg = 20.0, platform_spread_deg = 130.0 }".into(), "parallel.semi_regular.platform_spread_deg"),
        ("semi_regular = { base_radius = 0.5, platform_radius = 0.3, base_spread_deg = -1.0, platform_spread_deg = 20.0 }".into(), "parallel.semi_regular.base_spread_deg"),
        // Planar.
        ("planar = true\nbase_points = [[1,0,0],[0,1,0.5],[-1,0,0]]\nplatform_points = [[0.3,0],[0,0.3],[-0.3,0]]".into(), "parallel.base_points[1]"),
        ("planar = true\nbase_points = [[1,0],[0,1]]\nplatform_points = [[0.3,0],[0,0.3]]".into(), "parallel.base_points"),
        ("planar = true\nbase_points = [[1,0],[0,1],[-1,0]]\nplatform_points = [[0.3,0],[0.3,0],[0.3,0]]".into(), "parallel.platform_points"),
        ("planar = true\nbase_points = [[1,0],[0,1],[-1,0]]\nplatform_points = [[0.3],[0,0.3],[-0.3,0]]".into(), "parallel.platform_points[0]"),
        ("planar = true\nbase_points = [[1,0],[0,1],[-1,0]]\nplatform_points = [[0.3,0],[0,0.3],[-0.3,0]]\nhome = [0,0,0,0,0,0]".into(), "parallel.home"),
    ];
    for (src, want) in &cases {
        assert_eq!(&field_of(src), want, "for spec:\n{src}");
    }
    // Valid: collinear base points are allowed for planar mechanisms.
    build("planar = true\nbase_points = [[1,0],[0,0],[-1,0]]\nplatform_points = [[0.3,0],[0,0.3],[-0.3,0]]").unwrap();
    // Unknown fields and bad form names are parse errors.
    assert!(toml::from_str::<ParallelSpec>(&format!("{hex}legs = 6")).is_err());
    assert!(toml::from_str::<ParallelSpec>(&format!("{hex}form = \"serial\"")).is_err());
    assert!(toml::from_str::<ParallelSpec>(sr).is_ok());
    assert!(toml::from_str::<ParallelSpec>(
        "semi_regular = { base_radius = 0.5, platform_radius = 0.3, base_spread_deg = 20.0, platform_spread_deg = 20.0, height = 1.0 }"
    )
    .is_err());
    // The error message carries the field and the value.
    let err = build(&format!("{hex}leg_min = -1.0\nleg_max = 1.0"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("parallel.leg_min") && err.contains("-1"),
        "{err}"
    );
}

// ---------------------------------------------------------------------------------------------
// The data files.

fn data_file(name: &str) -> (toml::Table, ParallelMechanism) {
    let path = robot(name);
    let text = std::fs::read_to_string(&path).expect("data file exists");
    let table: toml::Table = toml::from_str(&text).expect("data file parses");
    assert!(
        table.get("name").and_then(|v| v.as_str()).is_some(),
        "{name}: name"
    );
    assert!(
        table.get("source").and_then(|v| v.as_str()).is_some(),
        "{name}: source"
    );
    let spec: ParallelSpec = table["parallel"]
        .clone()
        .try_into()
        .expect("[parallel] parses");
    let m = spec
        .build(name, &Ctx::new(&path))
        .expect("data file builds");
    (table, m)
}

#[test]
fn data_files_build_with_home_inside_limits() {
    for (file, planar, legs, home_leg) in [
        ("hexapod.toml", false, 6, 0.7747),
        ("planar_3rpr.toml", true, 3, 0.8888),
    ] {
        let (_, m) = data_file(file);
        assert_eq!(m.is_planar(), planar);
        assert_eq!(m.leg_count(), legs);
        assert_eq!(m.form(), Form::Inverse);
        let home = m.home().expect("home given").to_vec();
        let (lo, hi) = m.leg_limits().expect("leg limits given");
        assert!(m.coordinates()[0].velocity_limit.is_some());
        assert!(m.coordinates()[0].effort_limit.is_some());
        let mut data = m.new_data();
        m.compute(&home, &mut data).unwrap();
        for d in &data.joint_positions {
            assert!(
                *d > lo && *d < hi,
                "{file}: home leg {d} outside [{lo}, {hi}]"
            );
            assert!((d - home_leg).abs() < 1e-4, "{file}: home leg {d}");
        }
        // Well away from singularities at home.
        let jinv = to_rows(&data.jinv);
        let norms: f64 = jinv
            .iter()
            .map(|r| r.iter().map(|v| v * v).sum::<f64>().sqrt())
            .product();
        let rel = (det(jinv) / norms).abs();
        assert!(rel > 0.05, "{file}: relative det at home {rel}");
        // Both forms from the one file.
        let legs_form = m.with_form(Form::Legs { no_spin: true });
        assert_eq!(legs_form.coordinates().len(), if planar { 9 } else { 42 });
        legs_form.compute(&home, &mut legs_form.new_data()).unwrap();
    }
    // The hexapod's home height turned ±90° is Fichter's singularity.
    let (_, hex) = data_file("hexapod.toml");
    let mut q = hex.home().unwrap().to_vec();
    q[5] = FRAC_PI_2;
    assert!(relative_det(&hex, &q).abs() < 1e-12);
}
