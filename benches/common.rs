//! Shared set-up for the benchmarks: jittered lattices and graded clouds.
