//! Benchmarks for wsmap live in `benches/`; this library is intentionally empty so the package
//! builds as a normal workspace member.
