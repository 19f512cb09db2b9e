//! `wsmap bench svd --accuracy`: the harness report shows which backends keep relative accuracy
//! near a singularity.

use crate::common;

use common::{tmpdir, wsmap};

/// `(backend, matrices) → (max_ratio, σ_min rel err)` from the accuracy CSV.
fn accuracy_rows(csv: &str) -> Vec<(String, String, f64, f64)> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (b, g, hi, e) = (
        col("backend"),
        col("matrices"),
        col("max_ratio"),
        col("sigma_min_rel_err"),
    );
    lines
        .map(|l| {
            // The only quoted fields are the group label (commas inside) and the error.
            let mut fields = Vec::new();
            let mut cur = String::new();
            let mut quoted = false;
            for ch in l.chars() {
                match ch {
                    '"' => quoted = !quoted,
                    ',' if !quoted => fields.push(std::mem::take(&mut cur)),
                    c => cur.push(c),
                }
            }
            fields.push(cur);
            (
                fields[b].clone(),
                fields[g].clone(),
                fields[hi].parse().unwrap(),
                fields[e].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn accuracy_report_separates_the_backends_near_a_singularity() {
    let dir = tmpdir("bench-svd");
    let out = dir.join("b");
    let o = wsmap(&[
        "bench",
        "svd",
        "--sizes",
        "6x6",
        "--backends",
        "jacobi-batch,jacobi,gram",
        "--accuracy",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("ur5, 1e-6 rad from a singularity"),
        "{stdout}"
    );
    for f in ["b.csv", "b.json", "b-accuracy.csv", "b-accuracy.json"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let rows = accuracy_rows(&std::fs::read_to_string(dir.join("b-accuracy.csv")).unwrap());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("b-accuracy.json")).unwrap())
            .unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), rows.len());
    let robot = |r: &(String, String, f64, f64)| r.1.contains("from a singularity");
    // 3 backends × 6 arms (UR5, Puma 560, planar 2R, 3R, Panda, iiwa) × 4 distances.
    assert_eq!(rows.iter().filter(|r| robot(r)).count(), 3 * 6 * 4);
    for (backend, group, max_ratio, err) in &rows {
        // Robot Jacobians within a decade or two of σ_min/σ_max = 1e-6 (the point):
        // Jacobi is within 1e-8 there, the Gram route is not.
        if group.contains("from a singularity") && *max_ratio <= 1e-4 && *max_ratio >= 1e-7 {
            if backend == "gram" {
                assert!(*err > 1e-8, "{backend} {group}: {err:e}");
            } else {
                assert!(*err <= 1e-8, "{backend} {group}: {err:e}");
            }
        }
        // Units mixed by rows or columns: one-sided Jacobi keeps relative accuracy.
        if backend != "gram" && (group == "row-scaled" || group == "col-scaled") {
            assert!(*err < 1e-12, "{backend} {group}: {err:e}");
        }
    }
}
