//! Task Jacobians of the serial arms in `data/robots` whose task Jacobian is square (UR5,
//! Puma 560, planar 2R and 3R), near their singularities, for the SVD accuracy harness
//! (`wsmap bench svd --accuracy`).
//!
//! A square task Jacobian's determinant changes sign where a path in joint space crosses the
//! singular set. Along seeded random segments between configurations inside the joint limits,
//! the first sign change of a 256-point scan is bisected down to adjacent parameters; at
//! joint-space distance δ past the crossing σ_min/σ_max is proportional to δ (a simple
//! crossing), so δ = 1e-2 … 1e-8 grades the matrices towards the singularity. Nothing here is
//! specific to a robot: any arm with as many joints as task rows works. (The 7-joint arms'
//! singular sets have codimension 2 or more: a segment does not cross them.)

use faer::Mat;
use wsmap_analysis::TaskSelection;
use wsmap_mechanism::{load_mechanism_str, Mechanism};
use wsmap_svd::harness::{Rng, Suite};

/// The arms (name, mechanism file), embedded so the harness runs from any directory.
const ROBOTS: [(&str, &str); 4] = [
    ("ur5", include_str!("../../../data/robots/ur5.toml")),
    ("puma560", include_str!("../../../data/robots/puma560.toml")),
    (
        "planar_2r",
        include_str!("../../../data/robots/planar_2r.toml"),
    ),
    (
        "planar_3r",
        include_str!("../../../data/robots/planar_3r.toml"),
    ),
];

/// Joint-space distances from the crossing, in radians.
pub const DISTANCES: [f64; 4] = [1e-2, 1e-4, 1e-6, 1e-8];

/// The group label of `robot`'s matrices at distance `d` (one accuracy row each).
pub fn label(robot: &str, d: f64) -> String {
    format!("{robot}, {d:.0e} rad from a singularity")
}

/// Determinant of a square matrix by Gaussian elimination with partial pivoting (only its sign
/// matters here).
fn det(a: &Mat<f64>) -> f64 {
    let n = a.nrows();
    let mut m: Vec<f64> = (0..n * n).map(|k| a[(k / n, k % n)]).collect();
    let mut d = 1.0;
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| m[i * n + k].abs().total_cmp(&m[j * n + k].abs()))
            .expect("k < n");
        if m[p * n + k] == 0.0 {
            return 0.0;
        }
        if p != k {
            for c in 0..n {
                m.swap(k * n + c, p * n + c);
            }
            d = -d;
        }
        d *= m[k * n + k];
        for r in k + 1..n {
            let f = m[r * n + k] / m[k * n + k];
            for c in k..n {
                m[r * n + c] -= f * m[k * n + c];
            }
        }
    }
    d
}

/// Adds, for each arm and each of [`DISTANCES`], `per_robot` task Jacobians (one per crossing
/// found), reproducible from `seed`.
pub fn push_robot_cases(suite: &mut Suite, per_robot: usize, seed: u64) -> Result<(), String> {
    for (k, (name, text)) in ROBOTS.iter().enumerate() {
        let loaded = load_mechanism_str(text, format!("data/robots/{name}.toml"))
            .map_err(|e| e.to_string())?;
        let model: &dyn Mechanism = &*loaded.model;
        // The file's task rows (as `wsmap run` uses them), unweighted.
        let task = TaskSelection::parse(loaded.task.as_deref().unwrap_or("all"))
            .map_err(|e| format!("{name}: {e}"))?;
        let mut data = model.new_data();
        let cols = model.config_columns();
        if task.rows.len() != cols.len() {
            return Err(format!("{name}: the task Jacobian is not square"));
        }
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
                cols.iter()
                    .map(|c| {
                        let (lo, hi) = (c.lower.unwrap_or(-3.0), c.upper.unwrap_or(3.0));
                        lo + (hi - lo) * rng.uniform()
                    })
                    .collect()
            };
            let (q0, q1) = (point(), point());
            let len = q0
                .iter()
                .zip(&q1)
                .map(|(a, b)| (b - a) * (b - a))
                .sum::<f64>()
                .sqrt();
            let at =
                |t: f64| -> Vec<f64> { q0.iter().zip(&q1).map(|(a, b)| a + t * (b - a)).collect() };
            let mut sign = |t: f64| jacobian(&at(t)).map(|j| det(&j).signum());
            const SCAN: usize = 256;
            let Some(mut prev) = sign(0.0) else { continue };
            let mut bracket = None;
            for i in 1..=SCAN {
                let t = i as f64 / SCAN as f64;
                let Some(s) = sign(t) else { break };
                if s != prev && s != 0.0 && prev != 0.0 {
                    bracket = Some(((i - 1) as f64 / SCAN as f64, t, prev));
                    break;
                }
                prev = s;
            }
            let Some((mut lo, mut hi, s_lo)) = bracket else {
                continue;
            };
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                match sign(mid) {
                    Some(s) if s == s_lo => lo = mid,
                    Some(_) => hi = mid,
                    None => break,
                }
            }
            let mats: Option<Vec<Mat<f64>>> = DISTANCES
                .iter()
                .map(|&d| jacobian(&at(hi + d / len)))
                .collect();
            if let Some(mats) = mats {
                for (slot, j) in found.iter_mut().zip(mats) {
                    slot.push(j);
                }
            }
        }
        if found[0].len() < per_robot {
            return Err(format!(
                "{name}: found {} of {per_robot} singular crossings",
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
        for (r, (robot, _)) in ROBOTS.iter().enumerate() {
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
    fn determinant_by_elimination() {
        let a = Mat::from_fn(3, 3, |i, j| {
            [[2.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 4.0]][i][j]
        });
        assert!((det(&a) - 18.0).abs() < 1e-12);
        let swap = Mat::from_fn(2, 2, |i, j| if i != j { 1.0 } else { 0.0 });
        assert_eq!(det(&swap), -1.0);
    }
}
