//! Randomized check of `Analyzer::evaluate` against an independent dense implementation of the
//! theory (`docs/theory.md`) with the classification semantics of version 2 (issue 11:
//! equilibrated J_c rows, active rank against `tol · max w`, task ranks against
//! `tol · ‖J_T,sel‖₂`, zero semi-axes exactly 0, bounded axes orthogonal to unbounded ones).
//!
//! * `oracle/dense.rs`: the oracle (faer `Mat` decompositions only; K1/K2 from the
//!   eigenvectors of S_a'ᵀ S_a', the chapter's `M' = J_T S K1 [(S_a' K1)ᵀ(S_a' K1)]^{-1/2}`).
//! * `oracle/generate.rs`: seeded random `[direct]` mechanisms with integer J_T, J_c whose
//!   ranks are computed exactly; the oracle's decisions must equal them, and every decision
//!   must lie ≥ 1e3× from its threshold (else the mechanism is redrawn).
//!
//! Every SVD backend of `wsmap_svd::backend_names()` is run except `gram` (eigenvalues of the
//! Gram matrix: by design no correct digits below √ε·σ_max, so it cannot make 1e-10 rank
//! decisions); the backends in `UPSTREAM_BROKEN` are reported but not asserted.
//!
//! `WSMAP_ORACLE_VERBOSE=1` prints every disagreement, `WSMAP_ORACLE_DUMP=i` everything about
//! mechanism `i` (its file, both oracle passes, the evaluation).

mod dense;
mod generate;

use std::collections::BTreeMap;

use crate::common::Rng;
use dense::{oracle, Ellipsoid, Problem};
use faer::Mat;
use generate::{generate, Exact, Mech, PLANS};
use wsmap_analysis::{
    Analyzer, Case, Evaluation, Settings, Singularity, TaskSelection, Weighting, MAX_TASK,
};
use wsmap_mechanism::{load_mechanism_str, Mechanism};
use wsmap_svd::{backend_by_name, backend_names, GramSvd, SvdBackend};

/// Mechanisms generated (after redraws).
const MECHANISMS: usize = 2000;
/// Backends checked and reported but not asserted: their SVD is wrong on exactly
/// rank-deficient inputs independently of wsmap (nalgebra 0.35 returns nonzero singular values
/// off by up to ~1e-2 relative once singular vectors are requested; open upstream issue
/// dimforge/nalgebra#1172), and these mechanisms are rank-deficient by construction.
const UPSTREAM_BROKEN: &[&str] = &["nalgebra"];
/// Every rank decision at least this many decades from its threshold.
const MARGIN_DECADES: f64 = 3.0;
/// Finite semi-axes: relative agreement.
const SIGMA_REL: f64 = 1e-9;
/// Consecutive finite σ closer than this (relative to the largest finite σ) form one cluster,
/// compared as a subspace.
const CLUSTER_REL: f64 = 1e-6;
/// Projector agreement of axes (per cluster; max |entry| difference).
const AXIS_TOL: f64 = 1e-8;

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs())
}

/// Semi-axes agree: ∞ and 0 exactly, finite values to `SIGMA_REL`.
fn semi_axis_ok(expect: f64, got: f64) -> bool {
    if expect.is_infinite() || expect == 0.0 {
        got == expect
    } else {
        got.is_finite() && rel_close(expect, got, SIGMA_REL)
    }
}

/// Index ranges of the oracle's semi-axes compared as subspaces: the unbounded ones, clusters
/// of (nearly) equal finite nonzero σ, the zero ones.
fn groups(sigma: &[f64]) -> Vec<(usize, usize)> {
    let m = sigma.len();
    let d = sigma.iter().take_while(|s| s.is_infinite()).count();
    let fin_end = d + sigma[d..].iter().take_while(|&&s| s > 0.0).count();
    let mut out = Vec::new();
    if d > 0 {
        out.push((0, d));
    }
    if fin_end > d {
        let top = sigma[d];
        let mut lo = d;
        for i in d + 1..fin_end {
            if sigma[i - 1] - sigma[i] > CLUSTER_REL * top {
                out.push((lo, i));
                lo = i;
            }
        }
        out.push((lo, fin_end));
    }
    if fin_end < m {
        out.push((fin_end, m));
    }
    out
}

/// max |P_expect − P_got| over the projectors onto the axes `lo..hi`.
fn projector_gap(
    expect: &Mat<f64>,
    got: &[[f64; MAX_TASK]; MAX_TASK],
    m: usize,
    lo: usize,
    hi: usize,
) -> f64 {
    let mut worst = 0.0f64;
    for r in 0..m {
        for c in 0..m {
            let (mut pe, mut pg) = (0.0, 0.0);
            for i in lo..hi {
                pe += expect[(r, i)] * expect[(c, i)];
                pg += got[i][r] * got[i][c];
            }
            worst = worst.max((pe - pg).abs());
        }
    }
    worst
}

fn case_of(c: u8) -> Case {
    match c {
        1 => Case::One,
        2 => Case::Two,
        _ => Case::Three,
    }
}

fn singularity_of(e: &Ellipsoid) -> Option<Singularity> {
    match (e.stable(), e.manipulable()) {
        (true, true) => None,
        (true, false) => Some(Singularity::I),
        (false, true) => Some(Singularity::II),
        (false, false) => Some(Singularity::III),
    }
}

fn type_label(s: Option<Singularity>) -> &'static str {
    s.map_or("-", |s| s.label())
}

/// How `ev` differs from the oracle.
#[derive(Default)]
struct Diff {
    /// (field, detail) of every disagreement.
    fields: Vec<(&'static str, String)>,
    /// Case, rank, flags and dimensions all agree.
    classification_ok: bool,
    /// Where they do: largest relative difference of finite nonzero σ (velocity and force
    /// passes), and largest projector gap of the unbounded, finite and zero axis groups.
    sigma_rel: f64,
    gap_unbounded: f64,
    gap_finite: f64,
    gap_zero: f64,
}

/// Compare one pass: semi-axes `got` (σ, or force semi-axes when `force`) and their axes.
fn compare_pass(
    diff: &mut Diff,
    e: &Ellipsoid,
    got: &[f64],
    got_axes: &[[f64; MAX_TASK]; MAX_TASK],
    force: bool,
) {
    let m = e.m;
    let expect = if force { e.force() } else { e.sigma.clone() };
    let (field, axes_field) = if force {
        ("force", "force_axes")
    } else {
        ("sigma", "axes")
    };
    let ok = (0..m).all(|i| semi_axis_ok(expect[i], got[i]));
    if !ok {
        diff.fields
            .push((field, format!("{:?}, expected {expect:?}", &got[..m])));
    }
    if !diff.classification_ok {
        return;
    }
    for i in 0..m {
        let (a, b) = (expect[i], got[i]);
        if a.is_finite() && a > 0.0 {
            diff.sigma_rel = diff.sigma_rel.max((a - b).abs() / a);
        }
    }
    for (lo, hi) in groups(&e.sigma) {
        let gap = projector_gap(&e.axes, got_axes, m, lo, hi);
        let slot = if e.sigma[lo].is_infinite() {
            &mut diff.gap_unbounded
        } else if e.sigma[lo] == 0.0 {
            &mut diff.gap_zero
        } else {
            &mut diff.gap_finite
        };
        *slot = slot.max(gap);
        if gap > AXIS_TOL {
            diff.fields.push((
                axes_field,
                format!(
                    "axes {lo}..{hi} (σ {:?}): projector gap {gap:.1e}",
                    &e.sigma[lo..hi]
                ),
            ));
        }
    }
}

/// Every disagreement of `ev` with the oracle's velocity pass `v` and force pass `f`.
fn compare(ev: &Evaluation, v: &Ellipsoid, f: &Ellipsoid) -> Diff {
    let m = v.m;
    let mut diff = Diff::default();
    if ev.m != m {
        diff.fields.push(("m", format!("m {} vs {m}", ev.m)));
        return diff;
    }
    let mut check = |field: &'static str, ok: bool, detail: String| {
        if !ok {
            diff.fields.push((field, detail));
        }
    };
    let case = case_of(v.case);
    check(
        "case",
        ev.case == case,
        format!("{:?}, expected {case:?}", ev.case),
    );
    check(
        "rank",
        ev.rank == v.rank(),
        format!("{}, expected {}", ev.rank, v.rank()),
    );
    check(
        "stable",
        ev.stable == v.stable(),
        format!("{}, expected {}", ev.stable, v.stable()),
    );
    check(
        "manipulable",
        ev.manipulable == v.manipulable(),
        format!("{}, expected {}", ev.manipulable, v.manipulable()),
    );
    let singular = !(v.stable() && v.manipulable());
    check(
        "singular",
        ev.singular == singular,
        format!("{}, expected {singular}", ev.singular),
    );
    let ty = singularity_of(v);
    check(
        "singularity",
        ev.singularity == ty,
        format!("{:?}, expected {ty:?}", ev.singularity),
    );
    check(
        "unbounded",
        ev.unbounded == v.unbounded,
        format!("{}, expected {}", ev.unbounded, v.unbounded),
    );
    check(
        "passive_motions",
        ev.passive_motions == v.passive_motions,
        format!("{}, expected {}", ev.passive_motions, v.passive_motions),
    );
    check(
        "feasible_dim",
        ev.feasible_dim == v.feasible_dim,
        format!("{}, expected {}", ev.feasible_dim, v.feasible_dim),
    );
    diff.classification_ok = diff.fields.is_empty();
    compare_pass(&mut diff, v, &ev.sigma, &ev.axes, false);
    compare_pass(&mut diff, f, &ev.force, &ev.force_axes, true);
    diff
}

/// The oracle's decisions equal the exact ranks.
fn oracle_matches_exact(e: &Ellipsoid, ex: &Exact) -> bool {
    e.feasible_dim == ex.k
        && e.passive_motions == ex.passive_motions
        && e.unbounded == ex.unbounded
        && e.finite == ex.finite
        && e.case == ex.case
}

/// Axes of an oracle pass in `Evaluation` layout (`axes[i]` = column i).
fn axes_rows(e: &Ellipsoid) -> [[f64; MAX_TASK]; MAX_TASK] {
    let mut out = [[0.0; MAX_TASK]; MAX_TASK];
    for (i, row) in out.iter_mut().enumerate().take(e.m) {
        for (r, x) in row.iter_mut().enumerate().take(e.m) {
            *x = e.axes[(r, i)];
        }
    }
    out
}

/// Two oracle passes of the same mechanism agree (same decisions, σ to 1e-11, axes to 1e-10).
fn oracle_self_consistent(a: &Ellipsoid, b: &Ellipsoid) -> Result<(), String> {
    let dims = |e: &Ellipsoid| {
        (
            e.feasible_dim,
            e.passive_motions,
            e.unbounded,
            e.finite,
            e.case,
        )
    };
    if dims(a) != dims(b) {
        return Err(format!("decisions {:?} vs {:?}", dims(a), dims(b)));
    }
    for (x, y) in a.sigma.iter().zip(&b.sigma) {
        let ok = if x.is_infinite() || *x == 0.0 {
            x == y
        } else {
            rel_close(*x, *y, 1e-11)
        };
        if !ok {
            return Err(format!("σ {:?} vs {:?}", a.sigma, b.sigma));
        }
    }
    let b_axes = axes_rows(b);
    for (lo, hi) in groups(&a.sigma) {
        let gap = projector_gap(&a.axes, &b_axes, a.m, lo, hi);
        if gap > 1e-10 {
            return Err(format!("axes {lo}..{hi}: projector gap {gap:.1e}"));
        }
    }
    Ok(())
}

struct Checked {
    mech: Mech,
    tags: Vec<&'static str>,
    vel: Ellipsoid,
    force: Ellipsoid,
}

/// Draw a mechanism of plan `PLANS[i % 10]` whose every decision is far from its threshold.
fn draw(rng: &mut Rng, i: usize, redraws: &mut BTreeMap<String, usize>) -> Checked {
    for _ in 0..1000 {
        let mech = generate(rng, PLANS[i % PLANS.len()]);
        let ex = mech.exact();
        let vel = oracle(&mech.problem(mech.velocity_w()));
        let force = oracle(&mech.problem(mech.force_w()));
        let worst = if vel.margin.decades <= force.margin.decades {
            vel.margin
        } else {
            force.margin
        };
        if worst.decades < MARGIN_DECADES {
            *redraws
                .entry(format!("margin at {}", worst.at))
                .or_default() += 1;
            continue;
        }
        assert!(
            oracle_matches_exact(&vel, &ex) && oracle_matches_exact(&force, &ex),
            "oracle disagrees with exact ranks (margin {:.1} decades at {}):\n{ex:?}\nvelocity \
             pass {vel:?}\nforce pass {force:?}\n{mech:?}",
            worst.decades,
            worst.at
        );
        if mech.scale.iter().any(|&s| s != 1.0) {
            // The oracle itself is invariant under the row scales of J_c.
            let mut twin = mech.clone();
            twin.scale.fill(1.0);
            for (a, w) in [(&vel, twin.velocity_w()), (&force, twin.force_w())] {
                let b = oracle(&twin.problem(w));
                if let Err(e) = oracle_self_consistent(a, &b) {
                    panic!("oracle changes with the row scales of J_c: {e}\n{mech:?}");
                }
            }
        }
        let tags = mech.tags(&ex);
        return Checked {
            mech,
            tags,
            vel,
            force,
        };
    }
    panic!(
        "no mechanism of plan {:?} far from the thresholds",
        PLANS[i % PLANS.len()]
    );
}

#[test]
fn evaluate_matches_the_dense_oracle_on_random_direct_mechanisms() {
    faer::set_global_parallelism(faer::Par::Seq);
    let names: Vec<&str> = backend_names()
        .iter()
        .copied()
        .filter(|&n| n != GramSvd::NAME)
        .collect();
    assert!(
        names.contains(&"jacobi") && names.contains(&"faer"),
        "{names:?}"
    );
    let backends: Vec<&dyn SvdBackend> =
        names.iter().map(|n| backend_by_name(n).unwrap()).collect();

    let mut rng = Rng::new(0x04AC_1E5E_ED11);
    let mut redraws: BTreeMap<String, usize> = BTreeMap::new();
    // Per category: (mechanisms, mechanisms with a failure on some backend).
    let mut per_tag: BTreeMap<&'static str, (usize, usize)> = BTreeMap::new();
    let mut per_class: BTreeMap<(u8, &'static str), (usize, usize)> = BTreeMap::new();
    // Per field: evaluations failing per backend, first example.
    type FieldStats = (BTreeMap<&'static str, usize>, Option<String>);
    let mut per_field: BTreeMap<&'static str, FieldStats> = BTreeMap::new();
    // Per (backend, J_c scaled), where the classification agrees: (σ error, unbounded, finite,
    // zero axis gaps).
    let mut numerics: BTreeMap<(&'static str, bool), (f64, f64, f64, f64)> = BTreeMap::new();
    // WSMAP_ORACLE_VERBOSE=1: every failure; WSMAP_ORACLE_DUMP=i: everything about mechanism i.
    let verbose = std::env::var_os("WSMAP_ORACLE_VERBOSE").is_some();
    let dump: Option<usize> = std::env::var("WSMAP_ORACLE_DUMP")
        .ok()
        .and_then(|v| v.parse().ok());
    let mut failing = 0;
    for i in 0..MECHANISMS {
        let Checked {
            mech,
            tags,
            vel,
            force,
        } = draw(&mut rng, i, &mut redraws);
        let loaded = load_mechanism_str(&mech.toml(), "oracle.toml")
            .unwrap_or_else(|e| panic!("{e}\n{}", mech.toml()));
        let model: &dyn Mechanism = &*loaded.model;
        let mut task = TaskSelection::parse(&mech.task_spec()).unwrap();
        if let Some(l) = mech.length {
            task = task.with_characteristic_length(l).unwrap();
        }
        let mut settings = Settings::new(task);
        settings.weighting = Weighting {
            velocity_limits: mech.weight_velocity,
            effort_limits: mech.weight_effort,
        };
        let an = Analyzer::new(model, settings).unwrap();
        let mut data = model.new_data();
        model.compute(&mech.config(), &mut data).unwrap();
        let class = format!(
            "case {}, type {}",
            vel.case,
            type_label(singularity_of(&vel))
        );
        let scaled = mech.scale.iter().any(|&s| s != 1.0);
        let mut bad = false;
        for (name, backend) in names.iter().zip(&backends) {
            let asserted = !UPSTREAM_BROKEN.contains(name);
            let mut ws = an.workspace(*backend);
            let diff = match an.evaluate(&data, &mut ws, *backend) {
                Ok(ev) => {
                    if dump == Some(i) {
                        println!(
                            "#{i} on {name}: {mech:?}\n  toml:\n{}  oracle velocity pass: \
                             {vel:?}\n  oracle force pass: {force:?}\n  evaluate: {ev:?}",
                            mech.toml()
                        );
                    }
                    compare(&ev, &vel, &force)
                }
                Err(e) => Diff {
                    fields: vec![("error", e.to_string())],
                    ..Diff::default()
                },
            };
            if diff.classification_ok {
                let n = numerics.entry((name, scaled)).or_default();
                n.0 = n.0.max(diff.sigma_rel);
                n.1 = n.1.max(diff.gap_unbounded);
                n.2 = n.2.max(diff.gap_finite);
                n.3 = n.3.max(diff.gap_zero);
            }
            for (field, detail) in diff.fields {
                bad |= asserted;
                if verbose {
                    println!(
                        "  #{i} {name}/{field}: {detail}  [{class}; {}]",
                        tags.join("; ")
                    );
                }
                let entry = per_field.entry(field).or_default();
                *entry.0.entry(name).or_default() += 1;
                entry.1.get_or_insert_with(|| {
                    format!(
                        "#{i} {:?} on {name} [{}]: {detail}\n        {mech:?}",
                        mech.plan,
                        tags.join("; ")
                    )
                });
            }
        }
        failing += bad as usize;
        for &t in &tags {
            let e = per_tag.entry(t).or_default();
            e.0 += 1;
            e.1 += bad as usize;
        }
        let e = per_class
            .entry((vel.case, type_label(singularity_of(&vel))))
            .or_default();
        e.0 += 1;
        e.1 += bad as usize;
    }

    println!(
        "oracle: {MECHANISMS} [direct] mechanisms x backends {names:?}; redrawn (a decision < \
         {MARGIN_DECADES} decades from its threshold): {redraws:?}"
    );
    println!(
        "  failing = on some backend other than {UPSTREAM_BROKEN:?} (those are reported, not \
         asserted)"
    );
    println!("  mechanisms per case / type       checked  failing");
    for ((case, ty), (n, f)) in &per_class {
        println!("    case {case}, type {ty:<4} {n:>20} {f:>8}");
    }
    println!("  mechanisms per category          checked  failing");
    for (t, (n, f)) in &per_tag {
        println!("    {t:<44}{n:>5} {f:>8}");
    }
    println!(
        "  where the classification agrees: max rel. error of finite nonzero σ, max projector \
         gap of the unbounded / finite / zero axes"
    );
    for ((name, scaled), (s, gu, gf, gz)) in &numerics {
        let rows = if *scaled { "J_c scaled" } else { "unscaled" };
        println!("    {name:<9} {rows:<11} {s:.1e}   {gu:.1e} / {gf:.1e} / {gz:.1e}");
    }
    for (field, (counts, example)) in &per_field {
        println!(
            "  FAIL {field}: {counts:?} (backend: evaluations); first: {}",
            example.as_deref().unwrap_or("")
        );
    }

    // Every category is exercised.
    let expected_tags = [
        "serial fast path (c = 0, all active)",
        "no constraints, passive coordinates",
        "J_c rank-deficient",
        "J_c duplicated rows",
        "J_c zero rows",
        "J_c all rows zero",
        "locked actives (some)",
        "locked actives (all, S_a = 0)",
        "locked task (J_T,sel ≠ 0, J_T,sel S = 0)",
        "J_T = 2 J_c",
        "no feasible motion (k = 0)",
        "J_c rows scaled (factors 1e-5..1e5)",
        "J_c row scales spread > 1e6",
        "weighting none",
        "weighting velocity",
        "weighting effort",
        "weighting velocity + effort",
        "task: subset of the rows",
        "task: a zero row selected",
        "task: characteristic length",
    ];
    for t in expected_tags {
        assert!(
            per_tag.get(t).is_some_and(|e| e.0 > 0),
            "category `{t}` never generated"
        );
    }
    for (case, ty) in [
        (1, "-"),
        (1, "I"),
        (2, "-"),
        (2, "I"),
        (3, "II"),
        (3, "III"),
    ] {
        assert!(
            per_class.get(&(case, ty)).is_some_and(|e| e.0 > 0),
            "case {case}, type {ty} never generated"
        );
    }
    let redrawn: usize = redraws.values().sum();
    assert!(redrawn * 5 < MECHANISMS, "too many redraws: {redraws:?}");
    assert!(
        failing == 0,
        "{failing} of {MECHANISMS} mechanisms disagree with the oracle (summary above)"
    );
}

// -------------------------------------------------------------------------------------------
// The oracle against closed forms.

fn mat(rows: &[&[f64]], n: usize) -> Mat<f64> {
    Mat::from_fn(rows.len(), n, |i, j| rows[i][j])
}

fn problem(jt: &[&[f64]], jc: &[&[f64]], n: usize, active: &[usize], w: &[f64]) -> Problem {
    Problem {
        jt: mat(jt, n),
        jc: mat(jc, n),
        active: active.to_vec(),
        w: w.to_vec(),
    }
}

fn assert_axis(e: &Ellipsoid, i: usize, u: &[f64]) {
    let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
    let dot: f64 = (0..e.m).map(|r| e.axes[(r, i)] * u[r] / norm).sum();
    assert!(
        (dot.abs() - 1.0).abs() < 1e-12,
        "axis {i} {:?} vs {u:?}",
        e.axes.col(i)
    );
}

#[test]
fn oracle_planar_2r_is_the_golden_ratio() {
    // l1 = l2 = 1, θ1 = 0, θ2 = 90°: J = [[-1, -1], [1, 0]], J Jᵀ = [[2, -1], [-1, 1]],
    // σ² = (3 ± √5)/2, i.e. σ = φ and 1/φ.
    let e = oracle(&problem(
        &[&[-1.0, -1.0], &[1.0, 0.0]],
        &[],
        2,
        &[0, 1],
        &[1.0, 1.0],
    ));
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    assert_eq!(
        (e.case, e.feasible_dim, e.passive_motions, e.rank()),
        (1, 2, 0, 2)
    );
    assert!(rel_close(e.sigma[0], phi, 1e-14) && rel_close(e.sigma[1], 1.0 / phi, 1e-14));
    // Major axis: eigenvector of J Jᵀ for λ = φ²: (1, 1 − φ²)... (2 − λ) x = y.
    assert_axis(&e, 0, &[1.0, 2.0 - phi * phi]);
    assert_axis(&e, 1, &[1.0, 2.0 - 1.0 / (phi * phi)]);
    // Velocity limits (2, 1): M = J diag(2, 1) = [[-2, -1], [2, 0]], M Mᵀ = [[5, -4], [-4, 4]],
    // σ² = (9 ± √65)/2.
    let e = oracle(&problem(
        &[&[-1.0, -1.0], &[1.0, 0.0]],
        &[],
        2,
        &[0, 1],
        &[0.5, 1.0],
    ));
    let r65 = 65f64.sqrt();
    assert!(rel_close(e.sigma[0], ((9.0 + r65) / 2.0).sqrt(), 1e-14));
    assert!(rel_close(e.sigma[1], ((9.0 - r65) / 2.0).sqrt(), 1e-14));
    assert_eq!(e.force()[1], 1.0 / e.sigma[1]);
    // Stretched (θ2 = 0): J = [[0, 0], [2, 1]]: rank 1, σ = √5 along y, exactly 0 along x.
    let e = oracle(&problem(
        &[&[0.0, 0.0], &[2.0, 1.0]],
        &[],
        2,
        &[0, 1],
        &[1.0, 1.0],
    ));
    assert_eq!((e.case, e.rank(), e.manipulable()), (1, 1, false));
    assert!(rel_close(e.sigma[0], 5f64.sqrt(), 1e-14));
    assert_eq!(e.sigma[1], 0.0);
    assert_eq!(e.force()[1], f64::INFINITY);
    assert_axis(&e, 1, &[1.0, 0.0]);
}

#[test]
fn oracle_case_three_pinch_has_the_known_unbounded_direction() {
    // Active a, passive p, no constraints: J_T = [[1, 1], [0, 2]]. Locking a leaves p free:
    // T_2 = (1, 2)ᵀ, unbounded along (1, 2)/√5; bounded cross-section P⊥ (1, 0)ᵀ = (4, −2)/5,
    // semi-axis 2/√5 along (2, −1)/√5.
    let e = oracle(&problem(&[&[1.0, 1.0], &[0.0, 2.0]], &[], 2, &[0], &[1.0]));
    assert_eq!(
        (e.case, e.unbounded, e.passive_motions, e.rank()),
        (3, 1, 1, 2)
    );
    assert!(e.manipulable() && !e.stable());
    assert_eq!(e.sigma[0], f64::INFINITY);
    assert!(rel_close(e.sigma[1], 2.0 / 5f64.sqrt(), 1e-14));
    assert_axis(&e, 0, &[1.0, 2.0]);
    assert_axis(&e, 1, &[2.0, -1.0]);
    assert_eq!(e.force()[0], 0.0);
    // The same with a constraint p1 = p2 on two passive coordinates, scaled by 1e5 and 1e-5:
    // J_T = [[1, 0, 0], [0, 1, 1]]: locking a leaves p1 = p2 free, vy = 2 p1: unbounded along y,
    // σ = 1 along x.
    for s in [1e5, 1e-5] {
        let e = oracle(&problem(
            &[&[1.0, 0.0, 0.0], &[0.0, 1.0, 1.0]],
            &[&[0.0, s, -s]],
            3,
            &[0],
            &[1.0],
        ));
        assert_eq!(
            (e.case, e.unbounded, e.feasible_dim, e.rank()),
            (3, 1, 2, 2)
        );
        assert_axis(&e, 0, &[0.0, 1.0]);
        assert!(rel_close(e.sigma[1], 1.0, 1e-14));
        assert_axis(&e, 1, &[1.0, 0.0]);
        // vy = p1 − p2 instead: the free motion moves no task row: case 2, degenerate (type I).
        let e = oracle(&problem(
            &[&[1.0, 0.0, 0.0], &[0.0, 1.0, -1.0]],
            &[&[0.0, s, -s]],
            3,
            &[0],
            &[1.0],
        ));
        assert_eq!(
            (e.case, e.unbounded, e.passive_motions, e.rank()),
            (2, 0, 1, 1)
        );
        assert!(rel_close(e.sigma[0], 1.0, 1e-14));
        assert_eq!(e.sigma[1], 0.0);
        assert_axis(&e, 1, &[0.0, 1.0]);
    }
}

#[test]
fn oracle_constrained_closed_forms() {
    // Two actives tied by q1 = q2, task v = q1 + 2 q2: S = (1, 1)/√2, S_a' = diag(w) S,
    // M = 3/√(w1² + w2²); case 1 (no passive motion).
    for w in [[1.0, 1.0], [0.5, 2.0]] {
        let e = oracle(&problem(&[&[1.0, 2.0]], &[&[1e-5, -1e-5]], 2, &[0, 1], &w));
        assert_eq!(
            (e.case, e.feasible_dim, e.passive_motions, e.rank()),
            (1, 1, 0, 1)
        );
        assert!(rel_close(
            e.sigma[0],
            3.0 / (w[0] * w[0] + w[1] * w[1]).sqrt(),
            1e-14
        ));
    }
    // The active locked by J_c = [1, 0] (S_a = 0): every feasible motion is passive, and it
    // moves the task: case 3, σ = [∞] (type II); with J_T = [1, 0] it moves nothing (the task
    // is locked): case 2, σ = [0].
    let e = oracle(&problem(&[&[1.0, 1.0]], &[&[1e5, 0.0]], 2, &[0], &[3.0]));
    assert_eq!(
        (e.case, e.unbounded, e.passive_motions, e.rank()),
        (3, 1, 1, 1)
    );
    assert!(e.manipulable() && e.sigma == [f64::INFINITY]);
    let e = oracle(&problem(&[&[1.0, 0.0]], &[&[1e5, 0.0]], 2, &[0], &[3.0]));
    assert_eq!(
        (e.case, e.unbounded, e.passive_motions, e.rank()),
        (2, 0, 1, 0)
    );
    assert!(e.sigma == [0.0] && e.force() == [f64::INFINITY]);
    // J_T = 2 J_c: no task motion at all.
    let e = oracle(&problem(
        &[&[2.0, -4.0, 6.0]],
        &[&[1.0, -2.0, 3.0]],
        3,
        &[0, 1],
        &[1.0, 1.0],
    ));
    assert_eq!((e.case, e.feasible_dim, e.rank()), (1, 2, 0));
    assert_eq!(e.sigma, [0.0]);
    // No feasible motion (k = 0): case 1, σ = 0.
    let e = oracle(&problem(
        &[&[1.0, 1.0]],
        &[&[1.0, 0.0], &[0.0, 1.0]],
        2,
        &[0],
        &[1.0],
    ));
    assert_eq!((e.case, e.feasible_dim, e.rank()), (1, 0, 0));
}

#[test]
fn oracle_two_finger_pinch_spins_about_the_contact_line() {
    use wsmap_mechanism::Model;
    let loaded = crate::common::load("two_finger_pinch.toml");
    let Model::Closed(grasp) = &loaded.model else {
        panic!("not a closed mechanism")
    };
    let q = [0.05, 0.7, -1.3, -0.02, 0.9, -1.5];
    let data = crate::common::computed(grasp, &q);
    let coords = grasp.coordinates();
    let active: Vec<usize> = (0..coords.len()).filter(|&i| coords[i].active).collect();
    let e = oracle(&Problem {
        jt: data.jt.clone(),
        jc: data.jc.clone(),
        w: vec![1.0; active.len()],
        active,
    });
    assert_eq!((e.case, e.unbounded), (3, 1));
    let tips: Vec<_> = grasp
        .chains()
        .map(|v| v.chain.tool_pose(&q[v.cols.clone()]).translation)
        .collect();
    let line = (tips[1] - tips[0]).normalize();
    let u: Vec<f64> = (0..6).map(|r| e.axes[(r, 0)]).collect();
    assert!(
        u[..3].iter().all(|x| x.abs() < 1e-9),
        "translation in {u:?}"
    );
    let along = u[3] * line.x + u[4] * line.y + u[5] * line.z;
    assert!((along.abs() - 1.0).abs() < 1e-9, "{u:?} vs {line}");
}

#[test]
fn exact_rank_of_integer_matrices() {
    use generate::rank_exact;
    assert_eq!(
        rank_exact(&vec![vec![1, 2, 3], vec![2, 4, 6], vec![0, 0, 0]]),
        1
    );
    assert_eq!(rank_exact(&vec![vec![1, 2], vec![3, 4]]), 2);
    // Entries far beyond one prime: (p + 1) and 1 are equal mod p, not over ℚ.
    let p = 1_000_000_007i64;
    assert_eq!(rank_exact(&vec![vec![p + 1, 1], vec![1, 1]]), 2);
    assert_eq!(rank_exact(&vec![vec![0, 0]]), 0);
}
