//! The integration tests of wsmap-analysis, one module per topic, linked into one test binary
//! (one link and one instantiation of the generic code instead of one per file). Add new tests
//! as modules here (`tests/analysis/NAME.rs` and a `mod` line), not as `tests/*.rs`.
//!
//! - `serial`: serial arms against closed forms and the general path;
//! - `constrained`: Gough–Stewart in both forms, grasps, duality, basis invariance;
//! - `corners`: at and near singularities (dead centres, locked tasks, type II approaches,
//!   extreme scales) against closed forms and path agreement;
//! - `oracle`: ≥ 1000 random `[direct]` mechanisms against an independent dense
//!   implementation of docs/theory.md (exact integer ranks as the truth).

mod common;

mod constrained;
mod corners;
mod lane_independence;
mod oracle;
mod serial;
