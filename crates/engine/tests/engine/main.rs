//! The integration tests of wsmap-engine, one module per topic, linked into one test binary: one
//! link and one instantiation of the generic code instead of one per file. Add new tests as
//! modules here (`tests/engine/NAME.rs` and a `mod` line), not as `tests/*.rs`, which cargo
//! builds into a binary of its own.
//!
//! `alloc_count` (wsmap-test-support) installs the binary's global allocator, which counts allocations per thread
//! for the no-allocation checks; tests running concurrently on other threads do not disturb it.

mod alloc_count {
    pub use wsmap_test_support::allocations;
}

mod job;
mod no_alloc;
mod pipeline;
mod table;
