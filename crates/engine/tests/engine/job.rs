//! Job-file validation at load: each bad field is named with its value in shortest form, and a
//! voxel map too large for memory is refused with the number of voxels it asks for.

use std::path::Path;

use wsmap_engine::run::prepare;
use wsmap_engine::{Job, RunOptions};
use wsmap_test_support::robots_dir;

fn job(body: &str) -> String {
    let mech = robots_dir().join("ur5.toml");
    format!(
        "mechanism = \"{}\"\n{body}\n[sampler]\nkind = \"sobol\"\ncount = 64\n",
        mech.display()
    )
}

fn err(text: &str) -> String {
    let path = Path::new("jobs/j.toml");
    match Job::from_str(text, path).and_then(|j| prepare(&j, path, &RunOptions::default())) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => {
            let e = e.to_string();
            assert!(e.starts_with("jobs/j.toml: "), "{e}");
            e
        }
    }
}

#[test]
fn voxel_resolution_is_bounded() {
    // 1e-19 used to be accepted and collapse the map into 8 voxels.
    for r in ["1e-19", "1e-300", "-0.1", "nan", "inf", "1e7"] {
        let e = err(&job(&format!("[maps]\nvoxel_resolution = {r}")));
        assert!(
            e.contains("field `maps.voxel_resolution`: must be 0"),
            "{e}"
        );
    }
    let e = err(&job("[maps]\nvoxel_resolution = 1e-300"));
    assert!(e.contains("(got 1e-300)"), "{e}");
    assert!(Job::from_str(&job("[maps]\nvoxel_resolution = 0"), Path::new("j.toml")).is_ok());
}

#[test]
fn a_voxel_map_too_large_for_memory_is_refused_with_its_size() {
    // 64 configurations: at most 64 voxels, whatever the resolution.
    let path = Path::new("j.toml");
    let j = Job::from_str(&job("[maps]\nvoxel_resolution = 1e-6"), path).unwrap();
    prepare(&j, path, &RunOptions::default()).unwrap();
    let big = job("[maps]\nvoxel_resolution = 1e-6").replace("count = 64", "count = 20000000");
    let e = err(&big);
    assert!(
        e.contains("field `maps.voxel_resolution`: the map asks for up to 20000000 voxels"),
        "{e}"
    );
    assert!(e.contains("more than the limit of 16777216"), "{e}");
    // At the default resolution the UR5's reach bounds the map far below the limit.
    let j = Job::from_str(&big.replace("1e-6", "0.05"), path).unwrap();
    prepare(&j, path, &RunOptions::default()).unwrap();
}

#[test]
fn task_tolerance_and_slice_fields_are_checked_at_load() {
    let cases = [
        ("[task]\nlength = nan", "field `task.length`"),
        ("[task]\nlength = 0.0", "field `task.length`"),
        ("[task]\nrows = \"vq\"", "field `task.rows`"),
        ("[task]\nweight = \"speed\"", "field `task.weight`"),
        ("[task]\npenalty = \"x\"", "field `task.penalty`"),
        (
            "[tolerances]\nsingular = 1e300",
            "field `tolerances.singular`: must be a number in (0, 1) (got 1e300)",
        ),
        (
            "[[maps.slices]]\ncolumns = [\"elbow\", \"wrist_1\"]\nranges = [[0, 1], [0, inf]]",
            "field `maps.slices[0].ranges`",
        ),
        (
            "[[maps.slices]]\ncolumns = [\"elbow\", \"wrist_1\"]\nfixed = { wrist_2 = 1e300 }",
            "field `maps.slices[0].fixed.wrist_2`",
        ),
    ];
    for (body, want) in cases {
        let e = err(&job(body));
        assert!(e.contains(want), "{body}: {e}");
    }
}

#[test]
fn long_lines_are_clipped() {
    let long = "w".repeat(3_000_000);
    for body in [
        format!("[task]\nweight = \"{long}\""),
        format!("[task]\nrows = \"{long}\""),
        format!("svd = \"{long}\""),
        format!("{long} = 1"),
        format!("[output]\ncompression = \"{long}\""),
    ] {
        let e = err(&job(&body));
        assert!(e.len() < 1000, "{} bytes: {}", e.len(), &e[..400]);
    }
    let e = err(&job(&format!(
        "[[maps.slices]]\ncolumns = [\"{long}\", \"b\"]"
    )));
    assert!(
        e.len() < 1000 && e.contains("maps.slices[0]"),
        "{}",
        &e[..400]
    );
}
