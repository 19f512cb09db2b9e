//! What the criterion benchmarks in `benches/` share: the robots of `data/robots` and the
//! short-run configuration.

use std::path::PathBuf;
use std::time::Duration;

use criterion::Criterion;
use wsmap_mechanism::{load_mechanism, Mechanism, Model};

/// A mechanism from `data/robots/`.
pub fn robot(file: &str) -> Model {
    load_mechanism(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../data/robots")
            .join(file),
    )
    .unwrap()
    .model
}

/// `n` configurations inside the joint limits (xorshift, fixed seed), flattened row by row.
pub fn configuration_pool(m: &dyn Mechanism, n: usize) -> Vec<f64> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let cols = m.config_columns();
    (0..n * cols.len())
        .map(|k| {
            let c = &cols[k % cols.len()];
            c.lower.unwrap() + (c.upper.unwrap() - c.lower.unwrap()) * u()
        })
        .collect()
}

/// Short runs: regression indicators, not publication numbers (`svd_compare --long` and
/// `wsmap bench` are for those).
pub fn short_config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
}
