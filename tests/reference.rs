//! Independent reference computations for the tests (brute force, no shared code with fvpm-core).
