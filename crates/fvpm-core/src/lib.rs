//! # fvpm-core
//!
//! The Finite Volume Particle Method (FVPM) with box (top-hat) kernels, for elasto-plastic
//! solids. All physics and geometry of fvpm live here; the CLI (`fvpm-cli`) and the Python
//! module (`fvpm-py`) are thin front ends over this public API.
//!
//! Units: SI throughout (m, kg, s, Pa, N), `f64`.
//!
//! # Layout
//!
//! The modules sit in layer folders, and a layer imports only from the layers before it:
//!
//! ```text
//! geometry < physics < io < scene < post < run
//! ```
//!
//! No two modules import each other, at any depth (siblings such as `scene::case` and
//! `scene::general` included): `scripts/layers.py` checks both the order and that.
//!
//! - [`geometry`]: exact particle volumes V_i, interaction vectors Γ_ij, β_ij and the
//!   free-surface vectors B_i, by one sweep per box face (`docs/theory.md`);
//!   [`geometry::cloud`]: the particles' axis-aligned boxes and their input checks;
//!   [`geometry::neighbours`]: all pairs of overlapping (or touching) boxes, as a symmetric
//!   CSR list; [`geometry::error`]: bad geometric input.
//! - [`physics`]: [`physics::material`] (equation of state, Johnson–Cook flow stress,
//!   radial return, damage), [`physics::contact`] (rigid tools) and [`physics::solver`], the
//!   explicit updated-Lagrangian scheme, a file per part of the step (`mod.rs` the set-up
//!   and the step, `options`, `particles`, `planes` (symmetry planes, ghosts, capture),
//!   `geometry_update`, `forces` (gradient, forces, stress update), `tool_contact`,
//!   `stretch`, `timestep`, `books`, `check`, `math`); [`solver::state`] captures and
//!   restores its complete dynamic state, [`solver::profile`] times the step per phase.
//! - [`io`]: atomic writes; `io::h5` (private): HDF5 plumbing; [`io::snapshot`]: HDF5
//!   snapshots with their XDMF sidecar. Plain data in, files out: no run, no scene.
//! - [`scene`]: the hull specimen and the lattices (`scene/mod.rs`); [`scene::case`]: strict
//!   TOML, the loader and overrides, and the scratch recipe's schema ([`case::Case`]);
//!   [`scene::error`]: the error of a bad case file or override;
//!   [`scene::general`]: the general scene (bodies, held regions, tools, planes) and the
//!   set-up it describes; [`scene::recipe`]: which kind a file holds
//!   ([`recipe::load_any`]), and the scratch recipe lowered into a general scene;
//!   [`scene::taylor`]: the Taylor impact benchmark (bar on a rigid frictionless wall) and
//!   the measure of a bar's length and foot radius.
//! - [`post`]: post-processing on a run's particles (the residual topography, the grooves
//!   of sphere tools sliding on a flat body, an impact's crater).
//! - [`run`]: the one driver of every case ([`run::Run`]: `step_toward`, probes), its
//!   output schedule and files ([`run::outputs`]), summary and checkpoints,
//!   [`run::dynamics`] (tools moved by the forces on them), [`run::tools`] (a tool's
//!   position, the whole body's force in a half model);
//!   [`run::converge`]: convergence studies (`fvpm converge`): the levels of a case, the
//!   observed order, the Richardson estimate and Roache's GCI band of its loads.
//!   `run::plot` (cargo feature `plots`, on by default): the PNG pictures of a run's
//!   results, drawn at its end or redrawn from its files (`fvpm plot`).
//!
//! The short paths (`fvpm_core::solver`, `fvpm_core::case`, …) are re-exported below; the
//! front ends, tests and benches use them.

pub mod geometry;
pub mod io;
pub mod physics;
pub mod post;
pub mod run;
pub mod scene;

pub use geometry::{cloud, error, neighbours};
pub use io::snapshot;
pub use physics::solver::{distributed, profile};
pub use physics::{contact, material, solver};
pub use run::converge;
#[cfg(feature = "plots")]
pub use run::plot;
pub use scene::{case, general, recipe, taylor};

pub use cloud::Boxes;
pub use error::GeometryError;
pub use geometry::{box_geometry, Geometry, PairGeometry};
pub use material::{Material, MaterialError};
pub use neighbours::Neighbours;
