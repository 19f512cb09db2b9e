//! wsmap-sweep end to end on the planar 2R arm, whose manipulability has a closed form:
//! w = l1·l2·|sin θ2| (Yoshikawa 1985), so every design's mean w over the same configuration
//! sequence is l1·l2 times one design-independent constant.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use wsmap_sweep::{run, Sweep, SweepOptions};
use wsmap_test_support::ScratchDir;

fn dir(name: &str) -> ScratchDir {
    ScratchDir::new(&format!("sweep-test-{name}"))
}

fn mech() -> String {
    format!("{:?}", wsmap_test_support::robot("planar_2r.toml"))
}

fn sweep(dir: &Path, body: &str) -> Sweep {
    let file = dir.join("sweep.toml");
    let text = format!(
        "job = {{ mechanism = {}, svd = \"jacobi\", sampler = {{ kind = \"sobol\", count = 4096, seed = 2 }}, maps = {{ voxel_resolution = 0.1 }} }}\n{body}",
        mech()
    );
    std::fs::write(&file, &text).unwrap();
    Sweep::load(&file).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn go(s: &Sweep, opts: &SweepOptions) -> Vec<wsmap_sweep::Row> {
    run(s, opts, &AtomicBool::new(false), &mut |_| {}).unwrap()
}

#[test]
fn mean_manipulability_scales_with_the_link_product_and_the_front_is_the_square_split() {
    let d = dir("closed-form");
    let s = sweep(
        &d,
        "maximize = [\"mean_yoshikawa\"]\n\
         [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.3, 1.5]\ncount = 13\n\
         [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nexpr = \"1.8 - l1\"\n\
         [designs]\nkind = \"grid\"\n",
    );
    let rows = go(&s, &SweepOptions::default());
    assert_eq!(rows.len(), 13);
    let ratio: Vec<f64> = rows
        .iter()
        .map(|r| {
            let (l1, l2) = (r.values[0], r.values[1]);
            assert!((l1 + l2 - 1.8).abs() < 1e-12, "derived parameter");
            r.indices["mean_yoshikawa"] / (l1 * l2)
        })
        .collect();
    for x in &ratio {
        assert!((x / ratio[0] - 1.0).abs() < 1e-9, "{ratio:?}");
    }
    // Over uniform θ2, mean |sin θ2| = 2/π; 4096 Sobol' points get within a percent.
    assert!(
        (ratio[0] - 2.0 / std::f64::consts::PI).abs() < 0.01,
        "{}",
        ratio[0]
    );
    // l1·l2 at a fixed sum is largest at l1 = l2 = 0.9: the front is that one design.
    let front = wsmap_sweep::run::front(&s, &rows);
    assert_eq!(front.len(), 1);
    assert!(
        (front[0].values[0] - 0.9).abs() < 1e-12,
        "{:?}",
        front[0].values
    );
}

#[test]
fn shards_cover_the_designs_exactly_and_give_the_same_numbers() {
    let d = dir("shards");
    let body = "maximize = [\"gci\"]\nminimize = [\"max_condition\"]\n\
         [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.5, 1.5]\n\
         [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nvalues = [0.4, 0.8, 1.2]\n\
         [designs]\nkind = \"sobol\"\ncount = 10\nseed = 4\n";
    let s = sweep(&d, body);
    let full = go(&s, &SweepOptions::default());
    let mut joined = Vec::new();
    for k in 0..3 {
        joined.extend(go(
            &s,
            &SweepOptions {
                shard: Some((k, 3)),
                threads: Some(1),
                ..SweepOptions::default()
            },
        ));
    }
    assert_eq!(full.len(), 10);
    assert_eq!(joined.len(), 10);
    for (a, b) in full.iter().zip(&joined) {
        assert_eq!(a.design, b.design);
        assert_eq!(a.values, b.values);
        for (k, v) in &a.indices {
            assert_eq!(v.to_bits(), b.indices[k].to_bits(), "{k}");
        }
        assert!([0.4, 0.8, 1.2].contains(&a.values[1]));
    }
}

#[test]
fn a_design_that_does_not_build_is_recorded_and_the_sweep_goes_on() {
    let d = dir("invalid");
    let s = sweep(
        &d,
        "maximize = [\"gci\"]\n\
         [[parameters]]\nname = \"v\"\npath = \"serial.joints[0].velocity\"\nvalues = [2.0, 0.0, 3.0]\n\
         [designs]\nkind = \"grid\"\n",
    );
    let rows = go(&s, &SweepOptions::default());
    assert_eq!(rows.len(), 3);
    let why = rows[1].invalid.as_deref().expect("velocity 0 is refused");
    assert!(why.contains("velocity"), "{why}");
    assert!(rows[0].invalid.is_none() && rows[2].invalid.is_none());
    assert_eq!(rows[1].rank, None);
    let csv = wsmap_sweep::run::to_csv(&s, &rows);
    assert_eq!(csv.lines().count(), 4);
    assert!(csv.lines().nth(2).unwrap().contains("velocity"));
}

#[test]
fn stages_keep_the_best_fraction_and_extend_the_same_sequence() {
    let d = dir("stages");
    let s = sweep(
        &d,
        "maximize = [\"mean_yoshikawa\"]\nconstraints = [\"fraction_singular <= 0.5\"]\n\
         stages = [{ configurations = 256, keep = 0.25 }, { configurations = 2048 }]\n\
         [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.2, 1.6]\ncount = 8\n\
         [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nexpr = \"1.8 - l1\"\n\
         [designs]\nkind = \"grid\"\n",
    );
    let rows = go(&s, &SweepOptions::default());
    let first: Vec<_> = rows.iter().filter(|r| r.stage == 0).collect();
    let second: Vec<_> = rows.iter().filter(|r| r.stage == 1).collect();
    assert_eq!(first.len(), 8);
    assert_eq!(second.len(), 2, "ceil(8 · 0.25)");
    assert!(second.iter().all(|r| r.indices["configurations"] == 2048.0));
    // The two designs nearest the square split (l1 = 0.8, 1.0) have the largest l1·l2.
    let kept: Vec<f64> = second.iter().map(|r| r.values[0]).collect();
    assert_eq!(kept.len(), 2);
    for l1 in kept {
        assert!((l1 - 0.8).abs() < 1e-9 || (l1 - 1.0).abs() < 1e-9, "{l1}");
    }
}

#[test]
fn bad_sweep_files_name_the_field() {
    let d = dir("bad");
    let p = "[[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.5, 1.5]\ncount = 3\n[designs]\nkind = \"grid\"\n";
    for (body, needle) in [
        (format!("maximize = [\"nope\"]\n{p}"), "unknown index \"nope\""),
        (p.to_string(), "no objectives"),
        (
            format!("maximize = [\"gci\"]\nconstraints = [\"gci ~ 3\"]\n{p}"),
            "constraints[0]",
        ),
        (
            "maximize = [\"gci\"]\n[[parameters]]\nname = \"x\"\npath = \"serial.joints[0].a\"\nexpr = \"y + 1\"\n[designs]\nkind = \"grid\"\n".into(),
            "uses `y`",
        ),
        (
            format!("maximize = [\"gci\"]\nstages = [{{ configurations = 100 }}, {{ configurations = 50 }}]\n{p}"),
            "stages[0].keep",
        ),
        (format!("maximize = [\"gci\"]\n{}", p.replace("grid", "lattice")), "designs.kind"),
    ] {
        let file = d.join("bad.toml");
        std::fs::write(
            &file,
            format!(
                "job = {{ mechanism = {}, sampler = {{ kind = \"sobol\", count = 64 }} }}\n{body}",
                mech()
            ),
        )
        .unwrap();
        let e = Sweep::load(&file).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(needle), "{needle}: {e}");
    }
    // Too many designs for one process: an error naming the count, not an allocation failure.
    let two = format!(
        "{}[[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nrange = [0.5, 1.5]\ncount = 100000\n[designs]\nkind = \"grid\"\n",
        p.replace("count = 3", "count = 100000").replace("[designs]\nkind = \"grid\"\n", "")
    );
    let e = run_error(&d, "big.toml", &two);
    assert!(
        e.contains("10000000000 designs") && e.contains("--shard"),
        "{e}"
    );
    // A path that does not fit the base file stops the sweep with the parameter named.
    let e = run_error(&d, "path.toml", &p.replace("joints[0]", "joints[7]"));
    assert!(
        e.contains("parameter \"l1\"") && e.contains("no [7]"),
        "{e}"
    );
}

/// The error of running a sweep (over a 64-configuration job) whose file ends in `body`.
fn run_error(d: &Path, name: &str, body: &str) -> String {
    let file = d.join(name);
    std::fs::write(
        &file,
        format!(
            "job = {{ mechanism = {}, sampler = {{ kind = \"sobol\", count = 64 }} }}\nmaximize = [\"gci\"]\n{body}",
            mech()
        ),
    )
    .unwrap();
    let s = Sweep::load(&file).unwrap();
    run(
        &s,
        &SweepOptions::default(),
        &AtomicBool::new(false),
        &mut |_| {},
    )
    .unwrap_err()
    .to_string()
}

/// The objective vectors of `rows` (all maximised), and whether `a` dominates `b` — the
/// definition, written out here independently of the crate's sorting.
fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x >= y) && a.iter().zip(b).any(|(x, y)| x > y)
}

#[test]
fn a_front_known_by_construction_rays_of_equal_shape() {
    // Designs on three rays l2 = r·l1 at scales l1 = 1/4, 1/2, 1 (powers of two, so every
    // Jacobian of a ray is the same one scaled exactly): along a ray the GCI (scale-free) is
    // bitwise the same and mean w (∝ l1·l2) grows by 4 per step, so each ray's largest design
    // dominates its smaller ones, which are never on the front and rank lower the smaller.
    let d = dir("known-front");
    let s = sweep(
        &d,
        "maximize = [\"mean_yoshikawa\", \"gci\"]\n\
         [[parameters]]\nname = \"r\"\nvalues = [0.5, 0.7071067811865476, 1.0]\n\
         [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nvalues = [0.25, 0.5, 1.0]\n\
         [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nexpr = \"r * l1\"\n\
         [designs]\nkind = \"grid\"\n",
    );
    let rows = go(&s, &SweepOptions::default());
    assert_eq!(rows.len(), 9);
    for ray in rows.chunks(3) {
        let (r, small, mid, top) = (ray[0].values[0], &ray[0], &ray[1], &ray[2]);
        assert!(ray.iter().all(|x| x.values[0] == r));
        assert_eq!(
            [small.values[1], mid.values[1], top.values[1]],
            [0.25, 0.5, 1.0]
        );
        for x in ray {
            assert_eq!(
                x.indices["gci"].to_bits(),
                top.indices["gci"].to_bits(),
                "GCI is scale-free: r = {r}"
            );
            let w = x.indices["mean_yoshikawa"] / (x.values[1] * x.values[2]);
            let w0 = rows[0].indices["mean_yoshikawa"] / (rows[0].values[1] * rows[0].values[2]);
            assert!((w / w0 - 1.0).abs() < 1e-9);
        }
        let rank = |x: &wsmap_sweep::Row| x.rank.unwrap();
        assert!(rank(small) > rank(mid) && rank(mid) > rank(top), "{ray:?}");
    }
    // The front: exactly the non-dominated designs, which are among the rays' largest.
    let obj = |x: &wsmap_sweep::Row| vec![x.indices["mean_yoshikawa"], x.indices["gci"]];
    let truth: Vec<u64> = rows
        .iter()
        .filter(|a| !rows.iter().any(|b| dominates(&obj(b), &obj(a))))
        .map(|a| a.design)
        .collect();
    assert!(!truth.is_empty());
    assert!(rows
        .iter()
        .filter(|x| truth.contains(&x.design))
        .all(|x| x.values[1] == 1.0));
    let mut front: Vec<u64> = wsmap_sweep::run::front(&s, &rows)
        .iter()
        .map(|x| x.design)
        .collect();
    front.sort_unstable();
    assert_eq!(front, truth);
    for x in &rows {
        assert_eq!(x.rank == Some(0), truth.contains(&x.design), "{x:?}");
    }
}

#[test]
fn successive_halving_keeps_the_designs_a_full_evaluation_ranks_best() {
    // At a fixed sum l1 + l2 = 1.8 every design's mean w is l1·l2 times the same mean |sin θ2|
    // of the shared configuration prefix, so even 64 configurations rank the designs as the
    // full 4096 do: the clear winner is the square split, and the kept fifth is the full
    // evaluation's best fifth.
    let d = dir("halving");
    let params = "[[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.2, 1.6]\ncount = 15\n\
         [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nexpr = \"1.8 - l1\"\n\
         [designs]\nkind = \"grid\"\n";
    let full = go(
        &sweep(&d, &format!("maximize = [\"mean_yoshikawa\"]\n{params}")),
        &SweepOptions::default(),
    );
    let staged_sweep = sweep(
        &d,
        &format!(
            "maximize = [\"mean_yoshikawa\"]\nstages = [{{ configurations = 64, keep = 0.2 }}, {{ configurations = 4096 }}]\n{params}"
        ),
    );
    let staged = go(&staged_sweep, &SweepOptions::default());
    let mut by_full: Vec<&wsmap_sweep::Row> = full.iter().collect();
    by_full.sort_by(|a, b| b.indices["mean_yoshikawa"].total_cmp(&a.indices["mean_yoshikawa"]));
    let mut best3: Vec<u64> = by_full[..3].iter().map(|r| r.design).collect();
    best3.sort_unstable();
    let kept: Vec<u64> = staged
        .iter()
        .filter(|r| r.stage == 1)
        .map(|r| r.design)
        .collect();
    assert_eq!(kept, best3, "ceil(15 · 0.2) = 3 kept");
    assert!((by_full[0].values[0] - 0.9).abs() < 1e-9);
    let front = wsmap_sweep::run::front(&staged_sweep, &staged);
    assert_eq!(front.len(), 1);
    assert_eq!(front[0].design, by_full[0].design);
    // The final stage evaluated the full prefix: the same numbers as the full evaluation.
    for r in staged.iter().filter(|r| r.stage == 1) {
        let f = full.iter().find(|f| f.design == r.design).unwrap();
        assert_eq!(
            r.indices["mean_yoshikawa"].to_bits(),
            f.indices["mean_yoshikawa"].to_bits()
        );
    }
}

/// Runs `s` on `threads` stopping (as SIGINT does) once `after` designs of stage `stage` are
/// done. On several threads short designs run side by side: those in flight at the stop are
/// finished and kept too.
fn interrupted(
    s: &Sweep,
    stage: usize,
    after: u64,
    threads: Option<usize>,
) -> Vec<wsmap_sweep::Row> {
    let stop = AtomicBool::new(false);
    let opts = SweepOptions {
        threads,
        ..SweepOptions::default()
    };
    run(s, &opts, &stop, &mut |p| {
        if p.stage == stage && p.done == after {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    })
    .unwrap()
}

#[test]
fn an_interrupted_sweep_resumed_gives_the_uninterrupted_table_byte_for_byte() {
    let d = dir("resume");
    let s = sweep(
        &d,
        "maximize = [\"gci\", \"mean_yoshikawa\"]\nconstraints = [\"fraction_singular <= 0.5\"]\n\
         stages = [{ configurations = 512, keep = 0.5 }, { configurations = 4096 }]\n\
         [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.3, 1.5]\ncount = 4\n\
         [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nvalues = [0.4, 0.8, 1.2]\n\
         [designs]\nkind = \"grid\"\n",
    );
    let full = go(&s, &SweepOptions::default());
    let want = wsmap_sweep::run::to_csv(&s, &full);
    assert_eq!(full.len(), 12 + 6);
    // Stopped in the first stage, in the second, and resumed twice over.
    for (stage, after, threads) in [
        (0, 5, 1),
        (1, 2, 1),
        (0, 12, 1),
        (0, 5, 2),
        (1, 2, 2),
        (0, 3, 3),
    ] {
        let part = interrupted(&s, stage, after, Some(threads));
        // On one thread the stop lands where asked; designs side by side may all finish
        // before the flag is seen (tiny designs), and resuming such a table must still agree.
        if threads == 1 {
            assert!(part.len() < full.len(), "{stage} {after}");
        } else {
            assert!(part.len() <= full.len(), "{stage} {after} {threads}");
        }
        let text = wsmap_sweep::run::to_csv(&s, &part);
        let csv = d.join("part.csv");
        let resume = wsmap_sweep::table::parse_csv(&s, &text, &csv).unwrap();
        let mut evaluated = 0;
        let rows = run(
            &s,
            &SweepOptions {
                resume,
                ..SweepOptions::default()
            },
            &AtomicBool::new(false),
            &mut |p| evaluated += u64::from(!p.resumed),
        )
        .unwrap();
        assert_eq!(
            evaluated as usize,
            full.len() - part.len(),
            "{stage} {after} {threads}"
        );
        assert_eq!(
            wsmap_sweep::run::to_csv(&s, &rows),
            want,
            "{stage} {after} {threads}"
        );
        let json = |rows: &[wsmap_sweep::Row]| -> Vec<String> {
            rows.iter()
                .map(|r| wsmap_sweep::output::row_json(&s, r).to_string())
                .collect()
        };
        assert_eq!(json(&rows), json(&full));
    }
}

#[test]
fn resume_refuses_another_sweeps_table_and_reads_its_own() {
    let d = dir("resume-check");
    let body = "maximize = [\"gci\"]\n\
         [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.5, 1.5]\ncount = 3\n\
         [designs]\nkind = \"grid\"\n";
    let s = sweep(&d, body);
    let rows = interrupted(&s, 0, 2, Some(1));
    assert_eq!(rows.len(), 2);
    let (csv, mcap) = (d.join("out.csv"), d.join("out.mcap"));
    std::fs::write(&csv, wsmap_sweep::run::to_csv(&s, &rows)).unwrap();
    wsmap_sweep::output::write_mcap(
        &s,
        &rows,
        false,
        &mcap,
        &SweepOptions::default(),
        &AtomicBool::new(false),
    )
    .unwrap();
    let back = wsmap_sweep::table::previous_rows(&s, &csv, &mcap, None).unwrap();
    assert_eq!(back.len(), 2);
    // Read back exactly, but for the ranks (recomputed when the sweep goes on).
    let unranked: Vec<wsmap_sweep::Row> = rows
        .iter()
        .map(|r| wsmap_sweep::Row {
            rank: None,
            ..r.clone()
        })
        .collect();
    assert_eq!(
        wsmap_sweep::run::to_csv(&s, &back),
        wsmap_sweep::run::to_csv(&s, &unranked)
    );
    // Another shard's table, and a changed sweep file: refused, naming the files.
    let e = wsmap_sweep::table::previous_rows(&s, &csv, &mcap, Some((0, 2)))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sweep.toml") && e.contains("out.mcap") && e.contains("shard 0/2"),
        "{e}"
    );
    let changed = sweep(&d, &body.replace("count = 3", "count = 4"));
    let e = wsmap_sweep::table::previous_rows(&changed, &csv, &mcap, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sweep.toml") && e.contains("out.mcap") && e.contains("another sweep"),
        "{e}"
    );
    // A table without its MCAP file cannot be checked.
    std::fs::remove_file(&mcap).unwrap();
    let e = wsmap_sweep::table::previous_rows(&s, &csv, &mcap, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("out.mcap") && e.contains("--fresh"), "{e}");
}

#[test]
fn bad_parameters_name_the_file_the_parameter_and_the_value() {
    let d = dir("bad-params");
    let head = format!(
        "job = {{ mechanism = {}, sampler = {{ kind = \"sobol\", count = 64 }} }}\nmaximize = [\"gci\"]\n",
        mech()
    );
    let grid = "[designs]\nkind = \"grid\"\n";
    for (param, needles) in [
        (
            "name = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [1.5, 0.5]\ncount = 3\n",
            vec!["\"l1\"", "range", "[1.5, 0.5]"],
        ),
        (
            "name = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.5, 1.5]\ncount = 0\n",
            vec!["\"l1\"", "count = 0"],
        ),
        (
            "name = \"l1\"\npath = \"serial.joints[0].a\"\nvalues = []\n",
            vec!["\"l1\"", "values", "[]"],
        ),
        (
            "name = \"l2\"\npath = \"serial.joints[1].a\"\nexpr = \"2 * l9\"\n",
            vec!["\"l2\"", "\"2 * l9\"", "`l9`"],
        ),
        (
            "name = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.5, 1.5]\ncount = 3\n[plot]\nheatmap = { x = \"l1\", y = \"nope\" }\n",
            vec!["plot.heatmap.y", "\"nope\""],
        ),
    ] {
        let file = d.join("bad.toml");
        let (param, plot) = param.split_once("[plot]").map_or((param, ""), |(a, b)| (a, b));
        let plot = if plot.is_empty() { String::new() } else { format!("[plot]{plot}") };
        std::fs::write(&file, format!("{head}[[parameters]]\n{param}{grid}{plot}")).unwrap();
        let e = Sweep::load(&file).unwrap_err().to_string();
        assert!(e.contains("bad.toml"), "{e}");
        for n in needles {
            assert!(e.contains(n), "{n}: {e}");
        }
    }
    // Paths checked against the base file when the first design is built.
    for (path, needles) in [
        (
            "serial.joints[0].name",
            vec!["\"l1\"", "serial.joints[0].name", "string", "theta1"],
        ),
        ("serial.bogus.a", vec!["\"l1\"", "serial.bogus.a", "bogus"]),
    ] {
        let e = run_error(
            &d,
            "path.toml",
            &format!("[[parameters]]\nname = \"l1\"\npath = \"{path}\"\nrange = [0.5, 1.5]\ncount = 3\n{grid}"),
        );
        assert!(e.contains("path.toml"), "{e}");
        for n in needles {
            assert!(e.contains(n), "{n}: {e}");
        }
    }
}

/// The UR5's upper-arm/forearm split swept as numbers inside its URDF (the x offsets of the
/// elbow and wrist_1 origins) gives the table of the same split swept in its DH table (a2, a3):
/// ur5.urdf is written from ur5.toml's DH table, and both give the same kinematics bit for bit.
#[test]
fn numbers_inside_a_urdf_sweep_like_the_dh_table_they_came_from() {
    let d = dir("urdf");
    let body = |mechanism: &str, a2: &str, a3: &str| {
        format!(
            "job = {{ mechanism = {mechanism:?}, svd = \"jacobi-batch\", sampler = {{ kind = \"sobol\", count = 3000, seed = 3 }}, maps = {{ voxel_resolution = 0.1 }} }}\n\
             maximize = [\"gci\", \"workspace_volume\"]\n\
             [[parameters]]\nname = \"a2\"\npath = \"{a2}\"\nrange = [-0.55, -0.30]\ncount = 6\n\
             [[parameters]]\nname = \"a3\"\npath = \"{a3}\"\nexpr = \"-0.81725 - a2\"\n\
             [[parameters]]\nname = \"tool\"\npath = \"{tool}\"\nvalues = [0.0823, 0.2]\n\
             [designs]\nkind = \"grid\"\n",
            tool = if a2.starts_with("urdf") {
                "urdf.joints.flange.origin.xyz[2]"
            } else {
                "serial.joints[5].d"
            }
        )
    };
    let robot = |f: &str| wsmap_test_support::robot(f).display().to_string();
    let table = |name: &str, text: String| {
        let file = d.join(name);
        std::fs::write(&file, text).unwrap();
        let s = Sweep::load(&file).unwrap();
        wsmap_sweep::run::to_csv(&s, &go(&s, &SweepOptions::default()))
    };
    let dh = table(
        "dh.toml",
        body(
            &robot("ur5.toml"),
            "serial.joints[1].a",
            "serial.joints[2].a",
        ),
    );
    let urdf = table(
        "urdf.toml",
        body(
            &robot("ur5_urdf.toml"),
            "urdf.joints.elbow.origin.xyz[0]",
            "urdf.joints.wrist_1.origin.xyz[0]",
        ),
    );
    assert_eq!(dh.lines().count(), 13, "{dh}");
    assert_eq!(urdf, dh);
    // The designs differ (the sweep changed the URDF it read).
    let gci: Vec<&str> = dh
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(8).unwrap())
        .collect();
    assert!(gci.windows(2).any(|w| w[0] != w[1]), "{gci:?}");

    // Paths into the URDF that do not fit it name the sweep file, the parameter and the path.
    for (path, needles) in [
        (
            "urdf.joints.knee.origin.xyz[0]",
            vec!["\"a2\"", "no joint `knee`", "shoulder_pan"],
        ),
        (
            "urdf.joints.elbow.origin.xyz[3]",
            vec!["\"a2\"", "origin.xyz[i]", "limit.effort"],
        ),
        (
            "urdf.joints.elbow.mass",
            vec!["\"a2\"", "urdf.joints.elbow.mass"],
        ),
    ] {
        let file = d.join("bad.toml");
        let text = body(
            &robot("ur5_urdf.toml"),
            path,
            "urdf.joints.wrist_1.origin.xyz[0]",
        );
        std::fs::write(&file, text).unwrap();
        let e = match Sweep::load(&file) {
            Err(e) => e.to_string(),
            Ok(s) => run(
                &s,
                &SweepOptions::default(),
                &AtomicBool::new(false),
                &mut |_| {},
            )
            .unwrap_err()
            .to_string(),
        };
        assert!(e.contains("bad.toml"), "{e}");
        for n in needles {
            assert!(e.contains(n), "{n}: {e}");
        }
    }
    // A URDF path on a mechanism without `[urdf]`.
    let file = d.join("dh-urdf.toml");
    let text = body(
        &robot("ur5.toml"),
        "urdf.joints.elbow.origin.xyz[0]",
        "serial.joints[2].a",
    );
    std::fs::write(&file, text).unwrap();
    let s = Sweep::load(&file).unwrap();
    let e = run(
        &s,
        &SweepOptions::default(),
        &AtomicBool::new(false),
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no `[urdf]` table"), "{e}");
}
