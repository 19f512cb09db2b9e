//! Test-only helpers shared by wsmap's integration tests:
//!
//! - [`allocations`]: a global allocator that counts the allocations of the calling thread, for
//!   the no-allocation checks. Linking this crate into a test binary (a dev-dependency and one
//!   `use` of anything from it) installs it; it forwards to the system allocator, so binaries
//!   that only use the other helpers are unaffected apart from one thread-local increment per
//!   allocation. Not for benchmarks or shipped binaries.
//! - [`Rng`]: the seeded pseudo-random generator of the tests (SplitMix64).
//! - [`repo_root`], [`data`], [`robots_dir`], [`robot`], [`robots`]: paths into the
//!   repository's `data/` tree, independent of the crate the test belongs to.
//! - [`ScratchDir`]: a test's temporary directory, removed unless the test fails.
//! - [`mcap_layout`]: a good MCAP file's records and CRCs, for tests that edit files.

mod alloc;
pub mod mcap_layout;
mod paths;
mod rng;
mod scratch;

pub use alloc::allocations;
pub use paths::{data, repo_root, robot, robots, robots_dir};
pub use rng::Rng;
pub use scratch::ScratchDir;
