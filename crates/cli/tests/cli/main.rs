//! The integration tests of wsmap-cli, one module per topic, linked into one test binary: one
//! link and one instantiation of the generic code instead of one per file. Add new tests as
//! modules here (`tests/cli/NAME.rs` and a `mod` line), not as `tests/*.rs`, which cargo
//! builds into a binary of its own.

mod common;

mod bench_svd;
mod eval;
mod faults;
mod fuzz;
mod inspect;
mod k8s;
mod merge;
mod messages;
mod plot;
mod run;
mod shard;
mod slurm;
mod sweep;
mod viewing;
