//! Task Jacobians of the serial arms in `data/robots` (UR5, Puma 560, planar 2R and 3R, Panda,
//! iiwa 14) near their singularities, for the SVD accuracy harness (`wsmap bench svd
//! --accuracy`).
//!
//! A singular configuration `q_s` per seeded attempt, then `J(q_s + δ·d)` for a unit direction
//! `d` and δ = 1e-2 … 1e-8 rad: σ_min/σ_max is proportional to δ (a simple singularity), which
//! grades the matrices towards it. Square task Jacobians: det J changes sign where a random
//! segment between configurations inside the joint limits crosses the singular set; the first
//! sign change of a 256-point scan is bisected to adjacent parameters and `d` is the segment's
//! direction. Redundant arms (their singular sets have codimension ≥ 2: a segment misses
//! them): Gauss–Newton on `Jᵀ(q)u = 0`, kept if inside the limits, and a random `d`. Nothing
//! here is specific to a robot.

use faer::linalg::solvers::Solve;
use faer::{Col, Mat};
use wsmap_analysis::TaskSelection;
use wsmap_mechanism::{load_mechanism_str, Mechanism};
use wsmap_svd::{backend_by_name, SvdWorkspace, Vectors};
use wsmap_svd_bench::harness::{Rng, Suite};

/// The arms (name in labels, name in `--help`, mechanism file), embedded so the harness runs
/// from any directory.
const ROBOTS: [(&str, &str, &str); 6] = [
    ("ur5", "UR5", include_str!("../../../data/robots/ur5.toml")),
    (
        "puma560",
        "Puma 560",
        include_str!("../../../data/robots/puma560.toml"),
    ),
    (
        "planar_2r",
        "planar 2R",
        include_str!("../../../data/robots/planar_2r.toml"),
    ),
    (
        "planar_3r",
        "planar 3R",
        include_str!("../../../data/robots/planar_3r.toml"),
    ),
    (
        "panda",
        "Panda",
        include_str!("../../../data/robots/panda.toml"),
    ),
    (
        "iiwa14",
        "iiwa 14",
        include_str!("../../../data/robots/iiwa14.toml"),
    ),
];

/// The arms' names as `wsmap bench svd --help` gives them (its test checks it lists them all).
#[cfg(test)]
pub fn arm_names() -> impl Iterator<Item = &'static str> {
    ROBOTS.iter().map(|r| r.1)
}

/// Joint-space distances from the crossing, in radians.
pub const DISTANCES: [f64; 4] = [1e-2, 1e-4, 1e-6, 1e-8];

/// The group label of `robot`'s matrices at distance `d` (one accuracy row each).
pub fn label(robot: &str, d: f64) -> String {
    format!("{robot}, {d:.0e} rad from a singularity")
}

/// `a⁻¹ b` through faer's partially pivoted LU; `None` if a pivot is exactly zero.
fn solve(a: &Mat<f64>, b: &[f64]) -> Option<Vec<f64>> {
    let lu = a.as_ref().partial_piv_lu();
    let pivots = lu.U().diagonal().column_vector();
    if pivots.iter().any(|&p| p == 0.0) {
        return None;
    }
    let x = lu.solve(Col::from_fn(b.len(), |i| b[i]));
    Some(x.iter().copied().collect())
}

/// A singular configuration of a redundant arm (more joints than task rows) near `q`:
/// Gauss–Newton with minimum-norm steps on `Jᵀ(q)u = 0`, `uᵀu = 1` in the unknowns `(q, u)`,
/// from `u` = the left singular vector of σ_min (inverse iteration on `J Jᵀ`); derivatives in
/// `q` by central differences. `None` if it does not converge.
fn singular_redundant(
    jacobian: &mut impl FnMut(&[f64]) -> Option<Mat<f64>>,
    mut q: Vec<f64>,
) -> Option<Vec<f64>> {
    let j = jacobian(&q)?;
    let (m, n) = (j.nrows(), j.ncols());
    let gram = Mat::from_fn(m, m, |x, y| (0..n).map(|c| j[(x, c)] * j[(y, c)]).sum());
    let mut u = vec![1.0; m];
    for _ in 0..8 {
        let x = solve(&gram, &u)?;
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        u = x.iter().map(|v| v / norm).collect();
    }
    const H: f64 = 1e-6;
    for _ in 0..40 {
        let j = jacobian(&q)?;
        // Residual: Jᵀu (n rows) and (uᵀu − 1)/2 (one row).
        let mut r: Vec<f64> = (0..n)
            .map(|c| (0..m).map(|i| j[(i, c)] * u[i]).sum())
            .collect();
        r.push(0.5 * (u.iter().map(|v| v * v).sum::<f64>() - 1.0));
        if r.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-14 {
            return Some(q);
        }
        // A = [∂(Jᵀu)/∂q  Jᵀ; 0  uᵀ], (n + 1) × (n + m).
        let cols = n + m;
        let mut a = vec![0.0; (n + 1) * cols];
        for k in 0..n {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[k] += H;
            qm[k] -= H;
            let (jp, jm) = (jacobian(&qp)?, jacobian(&qm)?);
            for c in 0..n {
                let d: f64 = (0..m).map(|i| (jp[(i, c)] - jm[(i, c)]) * u[i]).sum();
                a[c * cols + k] = d / (2.0 * H);
            }
        }
        for c in 0..n {
            for i in 0..m {
                a[c * cols + n + i] = j[(i, c)];
            }
        }
        for i in 0..m {
            a[n * cols + n + i] = u[i];
        }
        // Minimum-norm step: Δ = −Aᵀ (A Aᵀ)⁻¹ r.
        let rows = n + 1;
        let aat = Mat::from_fn(rows, rows, |x, y| {
            (0..cols).map(|c| a[x * cols + c] * a[y * cols + c]).sum()
        });
        let y = solve(&aat, &r)?;
        for c in 0..cols {
            let step: f64 = (0..rows).map(|x| a[x * cols + c] * y[x]).sum();
            if c < n {
                q[c] -= step;
            } else {
                u[c - n] -= step;
            }
        }
    }
    None
}

/// Adds, for each arm and each of [`DISTANCES`], `per_robot` task Jacobians (one per singular
/// configuration found), reproducible from `seed`.
pub fn push_robot_cases(suite: &mut Suite, per_robot: usize, seed: u64) -> Result<(), String> {
    for (k, (name, _, text)) in ROBOTS.iter().enumerate() {
        let loaded = load_mechanism_str(text, format!("data/robots/{name}.toml"))
            .map_err(|e| e.to_string())?;
        let model: &dyn Mechanism = &*loaded.model;
        // The file's task rows (as `wsmap run` uses them), unweighted.
        let task = TaskSelection::parse(loaded.task.as_deref().unwrap_or("all"))
            .map_err(|e| format!("{name}: {e}"))?;
        let mut data = model.new_data();
        let cols = model.config_columns();
        let (lower, upper): (Vec<f64>, Vec<f64>) = cols
            .iter()
            .map(|c| (c.lower.unwrap_or(-3.0), c.upper.unwrap_or(3.0)))
            .unzip();
        let inside = |q: &[f64]| (0..q.len()).all(|i| q[i] >= lower[i] && q[i] <= upper[i]);
        let square = task.rows.len() == cols.len();
        let mut jacobian = |q: &[f64]| -> Option<Mat<f64>> {
            model.compute(q, &mut data).ok()?;
            let jt = &data.jt;
            Some(Mat::from_fn(task.rows.len(), jt.ncols(), |i, j| {
                jt[(task.rows[i], j)]
            }))
        };
        let mut rng = Rng::new(seed ^ (0x9E37_79B9 * (k as u64 + 1)));
        let mut found: Vec<Vec<Mat<f64>>> = vec![Vec::new(); DISTANCES.len()];
        for _attempt in 0..200 {
            if found[0].len() >= per_robot {
                break;
            }
            let mut point = || -> Vec<f64> {
                (0..lower.len())
                    .map(|i| lower[i] + (upper[i] - lower[i]) * rng.uniform())
                    .collect()
            };
            let (q0, q1) = (point(), point());
            // The singular configuration and a unit direction to leave it along.
            let (qs, dir) = if square {
                match crossing(&mut jacobian, &q0, &q1) {
                    Some(qs) => (qs, unit(q0.iter().zip(&q1).map(|(a, b)| b - a).collect())),
                    None => continue,
                }
            } else {
                match singular_redundant(&mut jacobian, q0) {
                    Some(qs) if inside(&qs) => (qs, unit(q1.iter().map(|x| x - 0.5).collect())),
                    _ => continue,
                }
            };
            let mats: Option<Vec<Mat<f64>>> = DISTANCES
                .iter()
                .map(|&d| {
                    let q: Vec<f64> = qs.iter().zip(&dir).map(|(x, v)| x + d * v).collect();
                    jacobian(&q)
                })
                .collect();
            // Only simple singularities (σ_min growing linearly away from them; a rank drop
            // by two or a degenerate point grows like δ² and would mislabel the distances).
            if let Some(mats) = mats.filter(|m| linear(m)) {
                for (slot, j) in found.iter_mut().zip(mats) {
                    slot.push(j);
                }
            }
        }
        if found[0].len() < per_robot {
            return Err(format!(
                "{name}: found {} of {per_robot} singular configurations",
                found[0].len()
            ));
        }
        for (&d, mats) in DISTANCES.iter().zip(found) {
            for j in mats {
                suite.push_given(label(name, d), j);
            }
        }
    }
    Ok(())
}

/// Whether σ_min/σ_max of the matrices at [`DISTANCES`] (1e-2 apart) falls by 100 ± 20%
/// per step from 1e-4 on.
fn linear(mats: &[Mat<f64>]) -> bool {
    let svd = backend_by_name("jacobi").expect("built in");
    let ratio = |j: &Mat<f64>| -> Option<f64> {
        let (m, n) = j.shape();
        let mut ws = SvdWorkspace::new(svd.scratch_req(m, n, Vectors::None, Vectors::None));
        let mut s = vec![0.0; m.min(n)];
        svd.singular_values(j.as_ref(), &mut s, ws.stack()).ok()?;
        Some(s[s.len() - 1] / s[0])
    };
    let r: Option<Vec<f64>> = mats.iter().map(ratio).collect();
    r.is_some_and(|r| {
        r.windows(2)
            .skip(1)
            .all(|w| (80.0..=120.0).contains(&(w[0] / w[1])))
    })
}

/// `v / |v|`.
fn unit(v: Vec<f64>) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.into_iter().map(|x| x / n).collect()
}

/// Where the segment `q0 → q1` first crosses the singular set of a square Jacobian (a sign
/// change of det J on a 256-point scan, bisected to adjacent parameters).
fn crossing(
    jacobian: &mut impl FnMut(&[f64]) -> Option<Mat<f64>>,
    q0: &[f64],
    q1: &[f64],
) -> Option<Vec<f64>> {
    let at = |t: f64| -> Vec<f64> { q0.iter().zip(q1).map(|(a, b)| a + t * (b - a)).collect() };
    let mut sign = |t: f64| jacobian(&at(t)).map(|j| j.as_ref().determinant().signum());
    const SCAN: usize = 256;
    let mut prev = sign(0.0)?;
    let mut bracket = None;
    for i in 1..=SCAN {
        let t = i as f64 / SCAN as f64;
        let s = sign(t)?;
        if s != prev && s != 0.0 && prev != 0.0 {
            bracket = Some(((i - 1) as f64 / SCAN as f64, t, prev));
            break;
        }
        prev = s;
    }
    let (mut lo, mut hi, s_lo) = bracket?;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        match sign(mid)? {
            s if s == s_lo => lo = mid,
            _ => hi = mid,
        }
    }
    Some(at(hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrices_approach_the_singularity_in_proportion_to_the_distance() {
        const PER: usize = 3;
        let mut suite = Suite::new();
        push_robot_cases(&mut suite, PER, 7).unwrap();
        assert_eq!(suite.cases.len(), ROBOTS.len() * DISTANCES.len() * PER);
        // From the double-double references; cases go robot by robot, distance by distance,
        // crossing by crossing.
        let ratio = |k: usize| {
            let r = &suite.cases[k].reference;
            r[r.len() - 1].to_f64() / r[0].to_f64()
        };
        for (r, (robot, _, _)) in ROBOTS.iter().enumerate() {
            for (i, &d) in DISTANCES.iter().enumerate() {
                for c in 0..PER {
                    let k = (r * DISTANCES.len() + i) * PER + c;
                    assert_eq!(suite.cases[k].label, label(robot, d));
                    // σ_min ∝ δ: the same slope at every distance of one crossing.
                    let slope = ratio(k) / d;
                    let last = ratio((r * DISTANCES.len() + DISTANCES.len() - 1) * PER + c)
                        / DISTANCES[DISTANCES.len() - 1];
                    assert!(
                        (slope / last - 1.0).abs() < 0.1 && slope > 1e-4 && slope < 10.0,
                        "{robot} at {d:e}, crossing {c}: slope {slope:e} against {last:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn lu_solves_and_reports_exactly_singular_systems() {
        let a = Mat::<f64>::from_fn(3, 3, |i, j| {
            [[2.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 4.0]][i][j]
        });
        assert!((a.as_ref().determinant() - 18.0).abs() < 1e-12);
        // A row swap flips the sign (all the crossing scan looks at).
        let swap = Mat::<f64>::from_fn(2, 2, |i, j| if i != j { 1.0 } else { 0.0 });
        assert_eq!(swap.as_ref().determinant(), -1.0);
        let x = solve(&a, &[3.0, 5.0, 5.0]).unwrap();
        for (got, want) in x.iter().zip([1.0, 1.0, 1.0]) {
            assert!((got - want).abs() < 1e-14, "{x:?}");
        }
        let singular = Mat::<f64>::from_fn(2, 2, |i, _| i as f64 + 1.0);
        assert_eq!(solve(&singular, &[1.0, 2.0]), None);
    }
}
