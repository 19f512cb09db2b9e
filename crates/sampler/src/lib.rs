//! Configuration samplers (work in progress).
