//! `wsmap eval` end to end: output contract, agreement with the library, bad input.

use std::path::Path;

use crate::common;
use common::{root, tmpdir, wsmap};

fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

#[test]
fn eval_ur5_example_follows_the_output_contract() {
    let out = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/ur5.toml",
        "--configs",
        "data/configs/ur5.csv",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (header, rows) = parse_csv(&String::from_utf8(out.stdout).unwrap());
    let expect = [
        "index",
        "case",
        "stable",
        "manipulable",
        "singular",
        "rank",
        "sigma_1",
        "sigma_2",
        "sigma_3",
        "sigma_4",
        "sigma_5",
        "sigma_6",
        "yoshikawa",
        "inv_condition",
        "sigma_min",
    ];
    for col in expect {
        assert!(header.iter().any(|h| h == col), "missing column {col}");
    }
    assert_eq!(rows.len(), 4);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len());
        assert_eq!(r[col("index")], i.to_string());
        // σ descending; floats parse back.
        let s: Vec<f64> = (1..=6)
            .map(|k| r[col(&format!("sigma_{k}"))].parse().unwrap())
            .collect();
        assert!(s.windows(2).all(|w| w[0] >= w[1]));
        let w: f64 = r[col("yoshikawa")].parse().unwrap();
        assert!((w - s.iter().product::<f64>()).abs() <= 1e-12 * w.abs().max(1e-300));
    }
    // Rows 1 and 2 are the wrist and elbow singularities.
    assert_eq!(rows[0][col("singular")], "0");
    assert_eq!(rows[1][col("singular")], "1");
    assert_eq!(rows[2][col("singular")], "1");
    assert_eq!(rows[3][col("singular")], "0");
    assert_eq!(rows[1][col("singularity")], "I");
}

#[test]
fn eval_matches_the_library_and_round_trips_floats() {
    use wsmap_analysis::{Analyzer, Settings, TaskSelection};
    let dir = tmpdir("lib");
    let cfg = dir.join("q.csv");
    std::fs::write(&cfg, "0.1,0.2,0.3,0.4,0.5,0.6\n-1,2,-0.5,1.5,-2,0.25\n").unwrap();
    let out = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/puma560.toml",
        "--configs",
        cfg.to_str().unwrap(),
        "--task",
        "trans",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (header, rows) = parse_csv(&String::from_utf8(out.stdout).unwrap());
    assert!(header.contains(&"sigma_3".to_string()) && !header.contains(&"sigma_4".to_string()));
    let model = wsmap_mechanism::load_mechanism(root().join("data/robots/puma560.toml"))
        .unwrap()
        .model;
    let an = Analyzer::new(
        &*model,
        Settings::new(TaskSelection::parse("trans").unwrap()),
    )
    .unwrap();
    let mut ws = an.workspace(&wsmap_svd::JacobiSvd);
    let mut data = model.new_data();
    for (r, q) in rows.iter().zip([
        [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        [-1.0, 2.0, -0.5, 1.5, -2.0, 0.25],
    ]) {
        model.compute(&q, &mut data).unwrap();
        let ev = an.evaluate(&data, &mut ws, &wsmap_svd::JacobiSvd).unwrap();
        for k in 0..3 {
            let i = header
                .iter()
                .position(|h| *h == format!("sigma_{}", k + 1))
                .unwrap();
            assert_eq!(
                r[i].parse::<f64>().unwrap(),
                ev.sigma[k],
                "shortest round-trip form must parse back exactly"
            );
        }
    }
}

#[test]
fn out_file_is_written_whole() {
    let dir = tmpdir("out");
    let out_path = dir.join("r.csv");
    let out = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/hexapod.toml",
        "--configs",
        "data/configs/hexapod.csv",
        "--out",
        out_path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty());
    let (header, rows) = parse_csv(&std::fs::read_to_string(&out_path).unwrap());
    assert_eq!(rows.len(), 3);
    let case = header.iter().position(|h| h == "case").unwrap();
    assert_eq!(
        rows[2][case], "3",
        "the hexapod turned 90° is Fichter's singularity"
    );
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));
}

/// Runs eval expecting failure; returns stderr.
fn fails(mechanism: &Path, configs: &Path, out: Option<&Path>) -> String {
    let mut args = vec![
        "eval",
        "--mechanism",
        mechanism.to_str().unwrap(),
        "--configs",
        configs.to_str().unwrap(),
    ];
    if let Some(o) = out {
        args.extend(["--out", o.to_str().unwrap()]);
    }
    let o = wsmap(&args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "expected failure, got success: {err}");
    assert_eq!(o.status.code(), Some(2), "bad input exits with 2: {err}");
    assert!(
        !err.contains("panicked"),
        "panic instead of an error: {err}"
    );
    err
}

#[test]
fn bad_mechanism_files_get_errors_naming_file_field_and_value() {
    let dir = tmpdir("badmech");
    let cfg = dir.join("q.csv");
    std::fs::write(&cfg, "0.1,0.2\n").unwrap();
    let good = std::fs::read_to_string(root().join("data/robots/planar_2r.toml")).unwrap();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "malformed.toml",
            "name = \"x\"\n[serial\n".into(),
            vec!["malformed.toml", "line 2"],
        ),
        (
            "unknown.toml",
            good.replace("a = 0.8", "a = 0.8\nlenght = 2.0"),
            vec!["unknown.toml", "lenght"],
        ),
        (
            "nan.toml",
            good.replace("velocity = 2.0", "velocity = nan"),
            vec!["nan.toml", "velocity", "NaN"],
        ),
        (
            "inverted.toml",
            good.replacen("lower = -3.141592653589793", "lower = 3.5", 1),
            vec!["inverted.toml", "serial.joints[0]", "lower", "3.5"],
        ),
        (
            "twotables.toml",
            format!("{good}\n[direct]\ncoordinates = [\"a\"]\nactive = [true]\ntask_rows = 1\n"),
            vec!["exactly one"],
        ),
    ];
    for (name, text, needles) in cases {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let err = fails(&p, &cfg, None);
        for n in needles {
            assert!(err.contains(n), "{name}: error should mention `{n}`: {err}");
        }
    }
    let err = fails(&dir.join("missing.toml"), &cfg, None);
    assert!(err.contains("missing.toml"));
}

#[test]
fn bad_config_rows_get_errors_naming_line_column_and_value_and_write_nothing() {
    let dir = tmpdir("badcsv");
    let mech = root().join("data/robots/planar_2r.toml");
    let out = dir.join("out.csv");
    let cases = [
        (
            "short.csv",
            "0.1,0.2\n# comment\n\n0.3\n",
            vec!["short.csv", "line 4", "expected 2 columns"],
        ),
        (
            "text.csv",
            "theta1,theta2\n0.1,abc\n",
            vec!["text.csv", "line 2", "theta2", "abc"],
        ),
        (
            "header.csv",
            "theta2,theta1\n0.1,0.2\n",
            vec!["header.csv", "line 1", "theta2"],
        ),
        ("nan.csv", "0.1,NaN\n", vec!["nan.csv", "line 1", "NaN"]),
    ];
    for (name, text, needles) in cases {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let err = fails(&mech, &p, Some(&out));
        for n in needles {
            assert!(err.contains(n), "{name}: error should mention `{n}`: {err}");
        }
        assert!(
            !out.exists(),
            "{name}: a failed run must not leave an output file"
        );
    }
    // A pose the model cannot evaluate (zero-length leg) names the line.
    let p = dir.join("pose.csv");
    let hex = wsmap_mechanism::load_mechanism(root().join("data/robots/hexapod.toml")).unwrap();
    let wsmap_mechanism::Model::Parallel(par) = &hex.model else {
        panic!()
    };
    let b = par.base_points()[0];
    let pp = par.platform_points()[0];
    // Platform translated so that platform point 0 sits on base point 0 (level platform).
    std::fs::write(
        &p,
        format!(
            "0,0,0.7,0,0,0\n{},{},{},0,0,0\n",
            b.x - pp.x,
            b.y - pp.y,
            b.z - pp.z
        ),
    )
    .unwrap();
    let err = fails(&root().join("data/robots/hexapod.toml"), &p, Some(&out));
    assert!(err.contains("pose.csv:2"), "{err}");
    assert!(!out.exists());
}

#[test]
fn unknown_task_and_backend_are_usage_errors() {
    let o = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/ur5.toml",
        "--configs",
        "data/configs/ur5.csv",
        "--task",
        "xyz",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("xyz"));
    let o = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/ur5.toml",
        "--configs",
        "data/configs/ur5.csv",
        "--svd",
        "nope",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope"));
}

#[test]
fn a_failing_configuration_prints_no_partial_output() {
    let dir = tmpdir("partial");
    let p = dir.join("pose.csv");
    // Second row: platform point 0 on base point 0 (zero-length leg).
    let hex = wsmap_mechanism::load_mechanism(root().join("data/robots/hexapod.toml")).unwrap();
    let wsmap_mechanism::Model::Parallel(par) = &hex.model else {
        panic!()
    };
    let (b, pp) = (par.base_points()[0], par.platform_points()[0]);
    std::fs::write(
        &p,
        format!(
            "0,0,0.7,0,0,0\n{},{},{},0,0,0\n",
            b.x - pp.x,
            b.y - pp.y,
            b.z - pp.z
        ),
    )
    .unwrap();
    let o = wsmap(&[
        "eval",
        "--mechanism",
        "data/robots/hexapod.toml",
        "--configs",
        p.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        o.stdout.is_empty(),
        "partial output: {}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn a_bad_task_in_the_mechanism_file_names_the_file_and_field() {
    let dir = tmpdir("filetask");
    let text = std::fs::read_to_string(root().join("data/robots/planar_2r.toml"))
        .unwrap()
        .replace("task = \"vx,vy\"", "task = \"vx,vq\"");
    let m = dir.join("m.toml");
    std::fs::write(&m, text).unwrap();
    let o = wsmap(&[
        "eval",
        "--mechanism",
        m.to_str().unwrap(),
        "--configs",
        "data/configs/ur5.csv",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("m.toml") && err.contains("task") && err.contains("vq"),
        "{err}"
    );
}
