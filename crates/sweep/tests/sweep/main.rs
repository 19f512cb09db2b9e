//! wsmap-sweep end to end on the planar 2R arm, whose manipulability has a closed form:
//! w = l1·l2·|sin θ2| (Yoshikawa 1985), so every design's mean w over the same configuration
//! sequence is l1·l2 times one design-independent constant.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use wsmap_sweep::{run, Sweep, SweepOptions};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wsmap-sweep-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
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
