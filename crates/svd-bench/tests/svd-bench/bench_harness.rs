//! The benchmark runner and the accuracy harness: structure and formats (timings themselves are
//! not asserted).

use std::time::Duration;

use faer::Mat;
use wsmap_svd::{BatchJacobi, UnknownBackend};
use wsmap_svd_bench::harness::{self, case_error, DoubleDouble, Family, Suite};
use wsmap_svd_bench::{self as bench, BenchError, BenchOptions};

fn quick() -> BenchOptions {
    BenchOptions {
        cell_time: Duration::from_millis(6),
        slices: 2,
        threads: 2,
        pool: 4,
        accuracy_cases: 1,
        ..BenchOptions::default()
    }
}

#[test]
fn report_has_every_cell_in_every_format() {
    let sizes = [(3, 3), (6, 7), (7, 13)];
    let names = bench::default_backends();
    let report = bench::run(&sizes, &names, &quick()).unwrap();
    assert_eq!(report.rows.len(), sizes.len() * names.len());
    assert_eq!(report.threads, 2);
    for r in &report.rows {
        let batch_too_big = r.backend == BatchJacobi::NAME && (r.m, r.n) == (7, 13);
        if batch_too_big {
            assert!(r.note.is_some() && r.ns_1t.is_nan(), "{r:?}");
        } else {
            assert!(r.note.is_none(), "{r:?}");
            assert!(
                r.ns_1t > 0.0 && r.ns_nt > 0.0 && r.per_s_1t() > 0.0,
                "{r:?}"
            );
            assert!(r.err_random.unwrap() < 1e-12, "{r:?}");
            assert!(r.err_graded.is_some(), "{r:?}");
        }
    }
    let table = report.to_table();
    for n in &names {
        assert!(table.contains(n), "{n} missing from\n{table}");
    }
    let csv = report.to_csv();
    assert_eq!(csv.lines().count(), 1 + report.rows.len());
    let cols = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().all(|l| l.split(',').count() >= cols));
    let json: serde_json::Value = serde_json::from_str(&report.to_json()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), report.rows.len());
    assert_eq!(json["threads"], 2);
    assert!(json["rows"][0]["ns_per_matrix_1t"].as_f64().unwrap() > 0.0);
}

#[test]
fn batch_isa_variants_and_unknown_names() {
    let r = bench::run(&[(6, 6)], &["jacobi-batch-portable"], &quick()).unwrap();
    assert!(r.rows[0].note.is_none() && r.rows[0].ns_1t > 0.0);
    let unknown = UnknownBackend::Unknown {
        name: "svd-by-hand".into(),
    };
    assert_eq!(
        bench::run(&[(6, 6)], &["svd-by-hand"], &quick()),
        Err(BenchError::UnknownBackend(unknown.clone()))
    );
    assert_eq!(
        harness::evaluate(&Suite::new(), &["svd-by-hand"]).unwrap_err(),
        unknown
    );
}

#[test]
fn harness_families_and_given_matrices() {
    let mut suite = Suite::generated(&[(6, 7)], &Family::GENERATED, 2, 3);
    assert_eq!(suite.cases.len(), Family::GENERATED.len() * 2);
    // The CLI hook: a caller's matrix (here a Jacobian-like matrix near a singularity).
    let j = Mat::from_fn(6, 7, |i, c| {
        let base = ((i * 7 + c) % 5) as f64 - 2.0;
        if c == 6 {
            0.0
        } else {
            base * if i < 3 { 1.0 } else { 1e-3 }
        }
    });
    suite.push_given("robot near singularity", j);
    let rows = harness::evaluate(&suite, &["jacobi", "gram", BatchJacobi::NAME]).unwrap();
    assert_eq!(rows.len(), 3 * (Family::GENERATED.len() + 1));
    for r in &rows {
        assert_eq!(r.failures, 0, "{r:?}");
        assert!(r.cases > 0);
        if r.backend != "gram" && r.family != Family::Graded && r.family != Family::Clustered {
            // Jacobi keeps relative accuracy on everything but spectra whose small values
            // are already blurred by rounding A to f64.
            assert!(r.max_rel < 1e-12, "{r:?}");
        }
    }
    let table = harness::accuracy_table(&rows);
    assert!(table.contains("robot near singularity") && table.contains("row-scaled"));
}

#[test]
fn error_measure() {
    let dd = DoubleDouble::from_f64;
    let e = case_error(&[2.0, 1.0 + 1e-10], &[dd(2.0), dd(1.0)]);
    assert!((e.max_rel - 1e-10).abs() < 1e-15 && (e.min_rel - 1e-10).abs() < 1e-15);
    // A reference zero (rank deficiency) is measured against σ_max.
    let e = case_error(&[4.0, 4e-16], &[dd(4.0), dd(0.0)]);
    assert!((e.min_rel - 1e-16).abs() < 1e-20, "{e:?}");
}
