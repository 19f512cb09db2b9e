//! Messages for bad input (issue 13): each names the flag, file, line or field and the value,
//! quotes at most a few hundred characters of input, and prints numbers in shortest form.

use crate::common::{tmpdir, wsmap};

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn length_flag_errors_name_the_flag() {
    for (value, shown) in [
        ("NaN", "--length NaN"),
        ("1e300", "--length 1e300"),
        ("-1", "--length -1.0"),
    ] {
        let flag = format!("--length={value}");
        let o = wsmap(&[
            "eval",
            "--mechanism",
            "data/robots/planar_2r.toml",
            "--configs",
            "data/configs/ur5.csv",
            &flag,
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(e.contains(shown) && !e.contains("task `"), "{e}");
    }
}

#[test]
fn shard_takes_digits_only() {
    for bad in [" 1/2", "+1/2", "1/ 2", "1/+2", "1 /2", "-0/2"] {
        let flag = format!("--shard={bad}");
        let o = wsmap(&[
            "run",
            "data/jobs/ur5.toml",
            &flag,
            "-o",
            "/nonexistent/x.mcap",
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {e}");
        assert!(e.contains("digits only"), "{bad:?}: {e}");
    }
}

#[test]
fn csv_errors_give_utf8_positions_and_clip_long_lines() {
    let dir = tmpdir("messages-csv");
    let csv = dir.join("c.csv");
    std::fs::write(&csv, b"theta1,theta2\n0.5,\xff1.0\n").unwrap();
    let args = |csv: &str| {
        let m = "data/robots/planar_2r.toml";
        ["eval", "--mechanism", m, "--configs", csv].map(String::from)
    };
    let run = |csv: &std::path::Path| {
        let a = args(csv.to_str().unwrap());
        wsmap(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = run(&csv);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("c.csv: cannot read: invalid UTF-8 at line 2, column 5"),
        "{e}"
    );

    // A 3 MB cell is quoted in part, with its size.
    let long = "9".repeat(3_000_000);
    std::fs::write(&csv, format!("theta1,theta2\n0.5,x{long}\n")).unwrap();
    let o = run(&csv);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        e.len() < 1000 && e.contains("3000001 bytes in all") && e.contains("line 2: column 2"),
        "{}",
        &e[..e.len().min(1000)]
    );
    // Out of the documented range: refused at the row, in shortest form.
    std::fs::write(&csv, "0.5,1e300\n").unwrap();
    let e = stderr(&run(&csv));
    assert!(
        e.contains("line 1: column 2 (`theta2`): 1e300 is outside [-1e6, 1e6]"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_voxel_resolution_that_collapses_the_map_is_refused() {
    let dir = tmpdir("messages-voxels");
    let job = dir.join("j.toml");
    let mech = crate::common::root().join("data/robots/planar_2r.toml");
    std::fs::write(
        &job,
        format!(
            "mechanism = \"{}\"\n[sampler]\nkind = \"sobol\"\ncount = 16\n[maps]\nvoxel_resolution = 1e-19\n",
            mech.display()
        ),
    )
    .unwrap();
    let out = dir.join("out.mcap");
    let o = wsmap(&[
        "run",
        job.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("j.toml: field `maps.voxel_resolution`") && e.contains("(got 1e-19)"),
        "{e}"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
