//! The integration tests of wsmap-mcap, one module per topic, linked into one test binary: one
//! link and one instantiation of the generic code instead of one per file. Add new tests as
//! modules here (`tests/mcap/NAME.rs` and a `mod` line), not as `tests/*.rs`, which cargo
//! builds into a binary of its own.

mod common;

mod corrupt;
mod python_reader;
mod roundtrip;
mod splice;
mod stream;
mod temp_rename;
