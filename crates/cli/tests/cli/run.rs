//! `wsmap run` and `wsmap inspect` end to end: MCAP output read back by an independent reader
//! (Python's `mcap` + `protobuf`) and checked against `wsmap eval`; bad jobs; interruption.

use std::path::Path;
use std::process::{Command, Stdio};

use crate::common;
use common::{robot_job, root, tmpdir, wsmap};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Deterministic UR5 configurations, including the wrist singularity.
fn ur5_configs(n: usize) -> String {
    let mut out = String::from("shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3\n");
    for i in 0..n {
        let q: Vec<f64> = (0..6)
            .map(|j| ((i * 6 + j) as f64 * 0.7548776662).fract() * 6.0 - 3.0)
            .collect();
        let wrist = if i % 10 == 3 { 0.0 } else { q[4] };
        out.push_str(&format!(
            "{},{},{},{},{},{}\n",
            q[0], q[1], q[2], q[3], wrist, q[5]
        ));
    }
    out
}

fn python_has_reader() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap, google.protobuf, numpy"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn python_reader_sees_exactly_what_eval_computes() {
    if !python_has_reader() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install the Python mcap reader (.ci/run does)"
        );
        eprintln!("skipped: python3 with mcap, protobuf and numpy is not installed");
        return;
    }
    let dir = tmpdir("python");
    let csv = dir.join("q.csv");
    std::fs::write(&csv, ur5_configs(60)).unwrap();
    let job = robot_job(
        dir.join("job.toml"),
        "ur5",
        "svd = \"jacobi\"\nchunk_size = 16\n[sampler]\nkind = \"list\"\nfile = \"q.csv\"\n[output]\nraw = true\n",
    );
    let mcap = dir.join("out.mcap");
    let o = wsmap(&["run", s(&job), "-o", s(&mcap), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let e = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/ur5.toml",
        "--configs",
        s(&csv),
    ]);
    assert!(e.status.success());
    let text = String::from_utf8(e.stdout).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();

    let py = Command::new("python3")
        .args([
            s(&root().join("scripts/read_wsmap.py")),
            s(&mcap),
            "--json",
            "--full",
        ])
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    // Numbers are JSON numbers, booleans booleans; the raw metadata stays verbatim.
    assert_eq!(v["summary"]["configurations"], 60);
    assert_eq!(v["summary"]["complete"], true);
    assert!(v["summary"]["gci"].is_f64(), "{}", v["summary"]);
    assert_eq!(v["run"]["threads"].as_u64(), Some(available_threads()));
    assert_eq!(v["metadata"]["wsmap_summary"]["configurations"], "60");
    let arrays = &v["configurations"]["arrays"];
    assert_eq!(v["configurations"]["count"], 60);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(arrays["index"][i], i as u64);
        for k in 0..6 {
            let eval_sigma: f64 = r[col(&format!("sigma_{}", k + 1))].parse().unwrap();
            assert_eq!(
                arrays["sigma"][i][k].as_f64().unwrap(),
                eval_sigma,
                "row {i} σ_{}",
                k + 1
            );
        }
        for m in ["yoshikawa", "inv_condition", "sigma_min"] {
            let want: f64 = r[col(m)].parse().unwrap();
            assert_eq!(arrays[m][i].as_f64().unwrap(), want, "row {i} {m}");
        }
        let singular = r[col("singular")] == "1";
        // Non-finite values are the strings "inf", "-inf", "nan" (JSON has no infinities).
        if r[col("condition")] == "inf" {
            assert_eq!(arrays["condition"][i], "inf", "row {i} condition");
        } else {
            let want: f64 = r[col("condition")].parse().unwrap();
            assert_eq!(arrays["condition"][i].as_f64(), Some(want), "row {i}");
        }
        let flags = arrays["flags"][i].as_u64().unwrap();
        assert_eq!(flags & 8 != 0, singular, "row {i} singular flag");
        assert_eq!(
            arrays["case"][i].as_u64().unwrap().to_string(),
            r[col("case")]
        );
    }
    assert!(
        rows.iter().filter(|r| r[col("singular")] == "1").count() >= 6,
        "the wrist singularities are in the set"
    );

    let ins = wsmap(&["inspect", s(&mcap)]);
    let out = String::from_utf8_lossy(&ins.stdout);
    assert!(ins.status.success());
    for needle in [
        "/wsmap/configurations",
        "/wsmap/map/voxels",
        "complete",
        "fraction_singular",
    ] {
        assert!(out.contains(needle), "inspect output lacks {needle}: {out}");
    }
}

fn available_threads() -> u64 {
    std::thread::available_parallelism().map_or(1, |n| n.get() as u64)
}

#[test]
fn hints_name_the_command_as_invoked_and_count_in_the_singular() {
    let dir = tmpdir("hints");
    let job = robot_job(
        dir.join("job.toml"),
        "ur5",
        "[sampler]\nkind = \"sobol\"\ncount = 1\n",
    );
    let mcap = dir.join("one.mcap");
    let o = wsmap(&["run", s(&job), "-o", s(&mcap), "--threads", "1", "--quiet"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("wsmap: 1 configuration in ") && out.contains(", 1 thread)"),
        "{out}"
    );
    // `wsmap` need not be on PATH: the hint is the binary as it was started.
    let bin = env!("CARGO_BIN_EXE_wsmap");
    assert!(
        out.contains(&format!("`{bin} inspect {}`", s(&mcap))),
        "{out}"
    );
    let ins = wsmap(&["inspect", s(&mcap)]);
    let text = String::from_utf8_lossy(&ins.stdout);
    assert!(
        text.contains(&format!("`{bin} inspect {} --job`", s(&mcap))),
        "{text}"
    );
}

#[test]
fn an_unknown_command_line_backend_is_reported_as_the_flag() {
    // `wsmap bench` takes the flag too (and must fail before timing anything).
    let o = wsmap(&["bench", "--svd", "magic", "--count", "10"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--svd magic: unknown SVD backend"), "{err}");
    let o = wsmap(&["run", "data/jobs/grasp.toml", "--svd", "magic", "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--svd magic: unknown SVD backend"), "{err}");
    assert!(err.contains("jacobi-batch"), "lists the backends: {err}");
    assert!(
        !err.contains("field `svd`"),
        "not the job file's field: {err}"
    );
    // A backend behind a feature says which (unless this build has it).
    let o = wsmap(&[
        "run",
        "data/jobs/grasp.toml",
        "--svd",
        "lapack-dgesdd",
        "-o",
        s(&tmpdir("lapack").join("out.mcap")),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success()
            || err.contains("--svd lapack-dgesdd: ") && err.contains("wsmap-svd/lapack"),
        "{err}"
    );
}

#[test]
fn one_and_two_threads_write_the_same_maps() {
    let dir = tmpdir("threads");
    let job = robot_job(
        dir.join("job.toml"),
        "hexapod",
        "chunk_size = 100\n[sampler]\nkind = \"sobol\"\ncount = 3000\nseed = 2\naxes = [{lower = -0.1, upper = 0.1}, {lower = -0.1, upper = 0.1}, {lower = 0.6, upper = 0.8}, {lower = -0.2, upper = 0.2}, {lower = -0.2, upper = 0.2}, {lower = -2.0, upper = 2.0}]\n[maps]\nellipsoids = 10\n[[maps.slices]]\ncolumns = [\"x\", \"yaw\"]\ncounts = [11, 13]\nranges = [[-0.1, 0.1], [-2.0, 2.0]]\n[output]\nraw = true\n",
    );
    let (a, b) = (dir.join("a.mcap"), dir.join("b.mcap"));
    for (out, t) in [(&a, "1"), (&b, "2")] {
        let o = wsmap(&["run", s(&job), "-o", s(out), "--threads", t, "--quiet"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // Every message (all channels) is byte-identical; only run metadata (time, threads) differs.
    let (ma, mb) = (common::messages(&a), common::messages(&b));
    assert!(ma.len() >= 5);
    assert_eq!(ma, mb);
}

#[test]
fn bad_jobs_name_the_field_and_leave_no_output() {
    let dir = tmpdir("badjobs");
    let mech = format!(
        "mechanism = {:?}\n",
        s(&root().join("data/robots/ur5.toml"))
    );
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("unknown.toml", format!("{mech}colour = 1\n[sampler]\nkind = \"sobol\"\ncount = 10\n"), vec!["colour"]),
        ("kind.toml", format!("{mech}[sampler]\nkind = \"latin\"\ncount = 10\n"), vec!["latin"]),
        (
            "axes.toml",
            format!("{mech}[sampler]\nkind = \"random\"\ncount = 10\naxes = [{{}}, {{}}]\n"),
            vec!["axes", "6"],
        ),
        (
            "range.toml",
            format!("{mech}[sampler]\nkind = \"grid\"\naxes = [{{lower = 1.0, upper = -1.0, count = 3}}, {{}}, {{}}, {{}}, {{}}, {{}}]\n"),
            vec!["sampler.axes[0]", "1"],
        ),
        ("huge.toml", format!("{mech}[sampler]\nkind = \"grid\"\ncount = 100\n"), vec!["1000000000000", "--yes-large"]),
        ("svd.toml", format!("{mech}svd = \"magic\"\n[sampler]\nkind = \"sobol\"\ncount = 10\n"), vec!["svd", "magic"]),
        (
            "slice.toml",
            format!("{mech}[sampler]\nkind = \"sobol\"\ncount = 10\n[[maps.slices]]\ncolumns = [\"elbow\", \"knee\"]\n"),
            vec!["maps.slices[0]", "knee"],
        ),
        ("nomech.toml", "mechanism = \"nowhere.toml\"\n[sampler]\nkind = \"sobol\"\ncount = 10\n".into(), vec!["nomech.toml", "field `mechanism`", "nowhere.toml"]),
    ];
    for (name, text, needles) in cases {
        let job = dir.join(name);
        std::fs::write(&job, text).unwrap();
        let out = dir.join(format!("{name}.mcap"));
        let o = wsmap(&["run", s(&job), "-o", s(&out), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{name}: should fail");
        assert_eq!(o.status.code(), Some(2), "{name}: bad input exits 2: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        for n in needles {
            assert!(err.contains(n), "{name}: error should mention `{n}`: {err}");
        }
        assert!(!out.exists(), "{name}: nothing may be written");
        assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp")));
    }
}

#[test]
fn unwritable_output_is_a_clear_error() {
    let o = wsmap(&[
        "run",
        "data/jobs/grasp.toml",
        "-o",
        "/proc/wsmap/out.mcap",
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("/proc/wsmap"), "{err}");
    assert!(!err.contains("panicked"));
}
