//! The physics of a step (layer `physics`, above `geometry`): the material model, the rigid
//! tools and the explicit solver split by the step's parts.
//!
//! - [`material`]: equation of state, Johnson–Cook flow stress, radial return, damage.
//! - [`contact`]: rigid tools (sphere, plane) and their penalty contact.
//! - [`exact_sum`]: exact, order-independent sums (for sums that must not depend on how
//!   the particles are split among threads or processes).
//! - [`solver`]: the explicit updated-Lagrangian scheme, a file per part of the step, with
//!   [`solver::state`] (its complete dynamic state) and [`solver::profile`] (the wall time
//!   of the step per phase).

pub mod contact;
pub mod exact_sum;
pub mod material;
pub mod solver;
