//! # fvpm-core
//!
//! The Finite Volume Particle Method (FVPM) with box (top-hat) kernels, for elasto-plastic
//! solids. All physics and geometry of fvpm live here; the CLI (`fvpm-cli`) and the Python
//! module (`fvpm-py`) are thin front ends over this public API.
//!
//! Units: SI throughout (m, kg, s, Pa, N), `f64`.
//!
//! Modules, one job each:
//! - [`cloud`]: the particle cloud as a structure of arrays, and its axis-aligned boxes.
//! - [`neighbours`]: all pairs of overlapping (or touching) boxes, as a symmetric CSR list.
//! - [`geometry`]: exact particle volumes V_i, interaction vectors Γ_ij, β_ij and the
//!   free-surface vectors B_i, by one sweep per box face (`docs/theory.md`).
//! - [`material`]: equation of state, Johnson–Cook flow stress, radial return, damage.
//! - [`taylor`]: the Taylor impact benchmark (copper bar on a rigid frictionless wall).

pub mod case;
pub mod cloud;
pub mod contact;
pub mod error;
pub mod geometry;
pub mod io;
pub mod material;
pub mod neighbours;
pub mod scene;
pub mod scratch;
pub mod solver;
pub mod taylor;

pub use cloud::{Boxes, Cloud};
pub use error::GeometryError;
pub use geometry::{box_geometry, Geometry, PairGeometry};
pub use material::{Material, MaterialError};
pub use neighbours::Neighbours;
