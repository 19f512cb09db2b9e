//! What the criterion benchmarks in `benches/` share: the robots of `data/robots` and the
//! short-run configuration.

use std::path::PathBuf;
use std::time::Duration;

use criterion::Criterion;
use wsmap_mechanism::{load_mechanism, Model};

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

/// Short runs: regression indicators, not publication numbers (`svd_compare --long` and
/// `wsmap bench` are for those).
pub fn short_config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
}
