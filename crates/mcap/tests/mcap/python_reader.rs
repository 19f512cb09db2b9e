//! Runs `scripts/read_wsmap.py` on a written file, when python3 has mcap, protobuf and numpy.

use crate::common;

use std::process::Command;

use common::*;
use serde_json::Value;
use wsmap_mcap::*;
use wsmap_test_support::repo_root;

/// True when `python3 -c "import mcap, google.protobuf, numpy"` works.
fn python_ready() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap, google.protobuf, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn run_script(args: &[&str]) -> String {
    let script = repo_root().join("scripts/read_wsmap.py");
    let out = Command::new("python3")
        .arg(&script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "read_wsmap.py failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn u64s(v: &Value) -> Vec<u64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect()
}

#[test]
fn python_reader_matches_what_was_written() {
    if !python_ready() {
        println!("skip: python3 with mcap, protobuf and numpy is not importable");
        return;
    }
    let dir = test_dir("python_reader_matches_what_was_written");
    for (c, name) in [
        (Compression::Zstd, "zstd"),
        (Compression::Lz4, "lz4"),
        (Compression::None, "none"),
    ] {
        let path = write_sample(&dir.join(format!("{name}.mcap")), options(c), false);
        let json: Value =
            serde_json::from_str(&run_script(&[path.to_str().unwrap(), "--json", "--full"]))
                .unwrap();

        // Metadata.
        let run = &json["metadata"]["wsmap"];
        assert_eq!(run["complete"], "false");
        assert_eq!(run["job"], run_info().job);
        assert_eq!(json["metadata"]["wsmap_summary"]["configurations"], "340");
        let topics: Vec<(&str, u64)> = json["channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| (c["topic"].as_str().unwrap(), c["count"].as_u64().unwrap()))
            .collect();
        assert_eq!(topics[0], (TOPIC_CONFIGURATIONS, 3));
        assert_eq!(topics.len(), 5);

        // Per-configuration arrays, concatenated over batches, bit-exact.
        let all = batches();
        let cfg = &json["configurations"];
        let n: usize = all.iter().map(|b| b.index.len()).sum();
        assert_eq!(cfg["count"].as_u64().unwrap() as usize, n);
        assert_eq!(cfg["dim_q"], DIM_Q as u64);
        assert_eq!(cfg["dim_sigma"], DIM_SIGMA as u64);
        assert_eq!(cfg["measures"], serde_json::json!(MEASURES));
        let arrays = &cfg["arrays"];
        let cat = |f: &dyn Fn(&Columns) -> Vec<f64>| -> Vec<u64> {
            all.iter().flat_map(f).map(f64::to_bits).collect()
        };
        let got_index = u64s(&arrays["index"]);
        let want_index: Vec<u64> = all.iter().flat_map(|b| b.index.clone()).collect();
        assert_eq!(got_index, want_index);
        let rows = |v: &Value, dim: usize| -> Vec<u64> {
            let rows = v.as_array().unwrap();
            assert_eq!(rows.len(), n);
            rows.iter()
                .flat_map(|r| {
                    let r = f64s(r);
                    assert_eq!(r.len(), dim);
                    r
                })
                .map(f64::to_bits)
                .collect()
        };
        assert_eq!(rows(&arrays["q"], DIM_Q), cat(&|b| b.q.clone()), "{name}");
        assert_eq!(rows(&arrays["sigma"], DIM_SIGMA), cat(&|b| b.sigma.clone()));
        for (m, measure) in MEASURES.iter().enumerate() {
            let got: Vec<u64> = f64s(&arrays[measure])
                .into_iter()
                .map(f64::to_bits)
                .collect();
            assert_eq!(got, cat(&|b| b.measures[m].clone()), "{measure}");
        }
        let want_flags: Vec<u64> = all
            .iter()
            .flat_map(|b| b.flags.iter().map(|&x| x as u64))
            .collect();
        assert_eq!(u64s(&arrays["flags"]), want_flags);
        let want_case: Vec<u64> = all
            .iter()
            .flat_map(|b| b.case.iter().map(|&x| x as u64))
            .collect();
        assert_eq!(u64s(&arrays["case"]), want_case);

        // Summary statistics computed in Python agree.
        let sum: f64 = all.iter().flat_map(|b| b.measures[0].iter()).sum();
        let got = cfg["stats"]["yoshikawa"]["sum"].as_f64().unwrap();
        assert!((got - sum).abs() <= 1e-9 * sum.abs(), "{got} vs {sum}");

        // Voxel point cloud: x, y, z and the named fields.
        let v = voxels();
        let vox = &json["voxels"];
        assert_eq!(vox["count"], v.positions.len() as u64);
        assert_eq!(
            vox["fields"],
            serde_json::json!(["x", "y", "z", "yoshikawa", "best_yoshikawa", "count"])
        );
        let varr = &vox["arrays"];
        for (axis, a) in ["x", "y", "z"].iter().enumerate() {
            let got: Vec<f32> = f64s(&varr[a]).into_iter().map(|x| x as f32).collect();
            let want: Vec<f32> = v.positions.iter().map(|p| p[axis]).collect();
            assert_eq!(got, want, "{a}");
        }
        let got: Vec<f32> = f64s(&varr["yoshikawa"])
            .into_iter()
            .map(|x| x as f32)
            .collect();
        assert_eq!(got, v.yoshikawa);
        let got: Vec<u64> = f64s(&varr["best_yoshikawa"])
            .into_iter()
            .map(f64::to_bits)
            .collect();
        let want: Vec<u64> = v.best_yoshikawa.iter().map(|x| x.to_bits()).collect();
        assert_eq!(got, want);
        let want: Vec<u64> = v.count.iter().map(|&c| c as u64).collect();
        assert_eq!(u64s(&varr["count"]), want);

        assert_eq!(
            json["singularities"]["arrays"]["type"],
            serde_json::json!([1, 2, 3])
        );
    }

    // Plain text summary.
    let path = write_sample(&dir.join("text.mcap"), options(Compression::Zstd), true);
    let text = run_script(&[path.to_str().unwrap()]);
    assert!(text.contains("complete=true"), "{text}");
    assert!(
        text.contains("configurations: 340  dim_q=3  dim_sigma=2"),
        "{text}"
    );
    assert!(text.contains("voxels: 50 points"), "{text}");
    assert!(text.contains(TOPIC_ELLIPSOIDS), "{text}");
}
