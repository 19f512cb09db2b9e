//! The integration tests of wsmap-svd, one module per topic, linked into one test binary: one
//! link and one instantiation of the generic code instead of one per file. Add new tests as
//! modules here (`tests/svd/NAME.rs` and a `mod` line), not as `tests/*.rs`, which cargo
//! builds into a binary of its own.
//!
//! `alloc_count` (wsmap-test-support) installs the binary's global allocator, which counts allocations per thread
//! for the no-allocation checks; tests running concurrently on other threads do not disturb it.

mod alloc_count {
    pub use wsmap_test_support::allocations;
}
mod common;

mod backends;
mod batch_jacobi;
mod faer_svd;
mod jacobi;
mod lapack;
mod no_alloc;
mod no_alloc_backends;
mod relative_accuracy;
