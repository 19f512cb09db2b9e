//! The integration tests of wsmap-svd-bench, one module per topic, linked into one test binary.
//! Add new tests as modules here (`tests/svd-bench/NAME.rs` and a `mod` line), not as
//! `tests/*.rs`, which cargo builds into a binary of its own.

mod bench_harness;
mod reference;
