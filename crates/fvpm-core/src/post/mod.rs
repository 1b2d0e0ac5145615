//! Post-processing that reads a run's particles.

pub mod topography;
