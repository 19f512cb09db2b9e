//! MCAP writer (work in progress).
