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
//! - [`solver`]: the explicit updated-Lagrangian scheme; [`solver::state`] captures and
//!   restores its complete dynamic state.
//! - [`contact`], [`scene`], [`scratch`]: rigid tools, the hull specimen, the scratch driver.
//! - [`case`]: strict TOML cases, of either kind ([`case::load_any`]);
//!   [`general`]: the general scene vocabulary (bodies, held regions, tools, planes) and
//!   the set-up it describes; [`general_run`]: its driver and outputs.
//! - [`io`]: CSV/JSON/PNG results and atomic writes; `h5` (private): HDF5 plumbing;
//!   [`snapshot`]: HDF5 snapshots with their XDMF sidecar; [`checkpoint`]: checkpoint files;
//!   [`output`]: the output schedule of a run (snapshots, checkpoints, final results).
//! - [`taylor`]: the Taylor impact benchmark (copper bar on a rigid frictionless wall).

pub mod case;
pub mod checkpoint;
pub mod cloud;
pub mod contact;
pub mod error;
pub mod general;
pub mod general_run;
pub mod geometry;
pub(crate) mod h5;
pub mod io;
pub mod material;
pub mod neighbours;
pub mod output;
pub mod scene;
pub mod scratch;
pub mod snapshot;
pub mod solver;
pub mod taylor;

pub use cloud::{Boxes, Cloud};
pub use error::GeometryError;
pub use geometry::{box_geometry, Geometry, PairGeometry};
pub use material::{Material, MaterialError};
pub use neighbours::Neighbours;
