//! The complete dynamic state of a [`Simulation`], for checkpoints: everything a step reads
//! that a fresh `Simulation::new` of the same setup would not reproduce.
//!
//! A step reads, besides the particles, time, dt, books and tools:
//! * the accelerations of the previous step (the first half kick of velocity Verlet),
//! * the neighbour list, built from the positions at the last rebuild (`x_build`, which also
//!   decides the next rebuild), and the geometry cached at the last geometry update (V, B,
//!   exposed areas, β per entry, ℓ per particle) — with `geometry_interval > 1` these belong
//!   to older positions than the current ones, so they are stored, not recomputed,
//! * `had_neighbours` (the hole check) and the last velocity gradients and corrections,
//! * the symmetry planes (positions move with their speeds) and which images (S6) the
//!   last rebuild made: the neighbour list and the cached geometry have rows for the
//!   images too (indices ≥ the particle count), so the per-image arrays are re-derived
//!   from the particles and this list on restore.
//!
//! What the setup determines (materials, options, groups, per-material constants, the
//! Verlet skin) is not stored: [`Simulation::restore_state`] is applied to a simulation
//! freshly built from the same case, and checks that the sizes agree.

use super::{Energies, Particles, Removed, Simulation, SolverError, SymmetryPlane};
use crate::geometry::neighbours::Neighbours;
use crate::physics::contact::Tool;
use crate::physics::material::Mat3;

/// A snapshot of everything [`Simulation::step`] carries from one step to the next.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverState {
    pub particles: Particles,
    pub tools: Vec<Tool>,
    pub time: f64,
    pub step: u64,
    pub dt: f64,
    pub energies: Energies,
    pub removed: Removed,
    pub tool_forces: Vec<[f64; 3]>,
    pub velocity_gradient: Vec<Mat3>,
    pub correction: Vec<Mat3>,
    pub accel: Vec<[f64; 3]>,
    pub contact_force: Vec<[f64; 3]>,
    pub neighbours: Neighbours,
    /// Cached geometry of the last geometry update: V_i, B_i, exposed areas a_i.
    pub volume: Vec<f64>,
    pub boundary: Vec<[f64; 3]>,
    pub exposed_area: Vec<f64>,
    /// Γ and volume moments per CSR entry of the last geometry update.
    pub gamma: Vec<[f64; 3]>,
    pub moment: Vec<f64>,
    /// β per CSR entry and ℓ per particle of the last geometry update.
    pub beta: Vec<[f64; 3]>,
    pub ell: Vec<f64>,
    /// The own-face terms of 3V_i per row of the last sweep of each row.
    pub own: Vec<f64>,
    /// G2, the lagged sweep's memory (empty with `geometry_tolerance` = 0): per entry the
    /// boxes' offsets at its row's last sweep, per row its box widths and whether it is
    /// valid; and the rows swept so far.
    pub sweep_rel: Vec<[f64; 6]>,
    pub sweep_width: Vec<[f64; 3]>,
    pub sweep_valid: Vec<bool>,
    pub rows_swept: u64,
    /// Positions at the last neighbour-list rebuild.
    pub x_build: Vec<[f64; 3]>,
    pub had_neighbours: Vec<bool>,
    pub neighbour_builds: u64,
    pub planes: Vec<SymmetryPlane>,
    /// Source particle and reflected plane per axis (`u8::MAX`: none) of each image.
    pub ghost_src: Vec<u32>,
    pub ghost_plane: Vec<[u8; 3]>,
    /// Half-widths at the last rebuild (particles and images), and with
    /// `h_follows_stretch` the initial half-widths and deformation gradients (else empty).
    pub h_build: Vec<f64>,
    /// With `h_per_axis`, the per-axis half-widths at the last rebuild (else empty).
    pub h_build_axes: Vec<[f64; 3]>,
    /// Particles held on a symmetry plane, with the plane (those that started on it and
    /// those captured since, S6′).
    pub on_plane: Vec<(u32, u8)>,
    pub h0: Vec<f64>,
    /// The deformation gradients, with `h_follows_stretch` or the carried contact cells.
    pub deformation: Vec<Mat3>,
    /// With the carried contact cells (C1″), their half-extents at t = 0 (else empty).
    pub cell_extent0: Vec<[f64; 3]>,
    /// The step from which the energy books were non-zero (the balance check's start).
    pub energies_live_since: Option<u64>,
}

/// The same state borrowed from the simulation (what a checkpoint writer reads, without
/// the copy that [`Simulation::capture_state`] makes).
#[derive(Debug, Clone, Copy)]
pub struct StateRef<'a> {
    pub particles: &'a Particles,
    pub tools: &'a [Tool],
    pub time: f64,
    pub step: u64,
    pub dt: f64,
    pub energies: Energies,
    pub removed: Removed,
    pub tool_forces: &'a [[f64; 3]],
    pub velocity_gradient: &'a [Mat3],
    pub correction: &'a [Mat3],
    pub accel: &'a [[f64; 3]],
    pub contact_force: &'a [[f64; 3]],
    pub neighbours: &'a Neighbours,
    pub volume: &'a [f64],
    pub boundary: &'a [[f64; 3]],
    pub exposed_area: &'a [f64],
    pub gamma: &'a [[f64; 3]],
    pub moment: &'a [f64],
    pub beta: &'a [[f64; 3]],
    pub ell: &'a [f64],
    pub own: &'a [f64],
    pub sweep_rel: &'a [[f64; 6]],
    pub sweep_width: &'a [[f64; 3]],
    pub sweep_valid: &'a [bool],
    pub rows_swept: u64,
    pub x_build: &'a [[f64; 3]],
    pub had_neighbours: &'a [bool],
    pub neighbour_builds: u64,
    pub planes: &'a [SymmetryPlane],
    pub ghost_src: &'a [u32],
    pub ghost_plane: &'a [[u8; 3]],
    pub h_build: &'a [f64],
    pub h_build_axes: &'a [[f64; 3]],
    pub on_plane: &'a [(u32, u8)],
    pub h0: &'a [f64],
    pub deformation: &'a [Mat3],
    pub cell_extent0: &'a [[f64; 3]],
    pub energies_live_since: Option<u64>,
}

impl StateRef<'_> {
    /// An owned copy.
    pub fn to_owned(&self) -> SolverState {
        SolverState {
            particles: self.particles.clone(),
            tools: self.tools.to_vec(),
            time: self.time,
            step: self.step,
            dt: self.dt,
            energies: self.energies,
            removed: self.removed,
            tool_forces: self.tool_forces.to_vec(),
            velocity_gradient: self.velocity_gradient.to_vec(),
            correction: self.correction.to_vec(),
            accel: self.accel.to_vec(),
            contact_force: self.contact_force.to_vec(),
            neighbours: self.neighbours.clone(),
            volume: self.volume.to_vec(),
            boundary: self.boundary.to_vec(),
            exposed_area: self.exposed_area.to_vec(),
            gamma: self.gamma.to_vec(),
            moment: self.moment.to_vec(),
            beta: self.beta.to_vec(),
            ell: self.ell.to_vec(),
            own: self.own.to_vec(),
            sweep_rel: self.sweep_rel.to_vec(),
            sweep_width: self.sweep_width.to_vec(),
            sweep_valid: self.sweep_valid.to_vec(),
            rows_swept: self.rows_swept,
            x_build: self.x_build.to_vec(),
            had_neighbours: self.had_neighbours.to_vec(),
            neighbour_builds: self.neighbour_builds,
            planes: self.planes.to_vec(),
            ghost_src: self.ghost_src.to_vec(),
            ghost_plane: self.ghost_plane.to_vec(),
            h_build: self.h_build.to_vec(),
            h_build_axes: self.h_build_axes.to_vec(),
            on_plane: self.on_plane.to_vec(),
            h0: self.h0.to_vec(),
            deformation: self.deformation.to_vec(),
            cell_extent0: self.cell_extent0.to_vec(),
            energies_live_since: self.energies_live_since,
        }
    }
}

impl Simulation {
    /// Borrow the dynamic state (see the module documentation).
    pub fn state_ref(&self) -> StateRef<'_> {
        StateRef {
            particles: &self.particles,
            tools: &self.tools,
            time: self.time,
            step: self.step,
            dt: self.dt,
            energies: self.energies,
            removed: self.removed,
            tool_forces: &self.tool_forces,
            velocity_gradient: &self.velocity_gradient,
            correction: &self.correction,
            accel: &self.accel,
            contact_force: &self.contact_force,
            neighbours: &self.nb,
            volume: &self.geo.volume,
            boundary: &self.geo.boundary,
            exposed_area: &self.geo.exposed_area,
            gamma: &self.geo.gamma,
            moment: &self.geo.moment,
            beta: &self.beta,
            ell: &self.ell,
            own: &self.geo.own,
            sweep_rel: &self.sweep_memory.rel,
            sweep_width: &self.sweep_memory.width,
            sweep_valid: &self.sweep_memory.valid,
            rows_swept: self.rows_swept,
            x_build: &self.x_build,
            had_neighbours: &self.had_neighbours,
            neighbour_builds: self.neighbour_builds,
            planes: &self.planes,
            ghost_src: &self.ghosts.src,
            ghost_plane: &self.ghosts.plane,
            h_build: &self.h_build,
            h_build_axes: &self.h_build3,
            on_plane: &self.on_plane,
            h0: &self.h0,
            deformation: &self.deformation,
            cell_extent0: &self.cell_extent0,
            energies_live_since: self.energies_live_since,
        }
    }

    /// Capture the dynamic state (see the module documentation) as an owned copy.
    pub fn capture_state(&self) -> SolverState {
        self.state_ref().to_owned()
    }

    /// Put a captured state back into a simulation built from the same setup; the next
    /// step then continues bit for bit as the captured one would have. Sizes that do not
    /// match this simulation (another case, a corrupt checkpoint) are an error and leave
    /// the simulation unchanged.
    pub fn restore_state(&mut self, s: SolverState) -> Result<(), SolverError> {
        let n = self.particles.len();
        let p = &s.particles;
        let per_particle = [
            ("positions", p.x.len()),
            ("velocities", p.v.len()),
            ("half-widths", p.h.len()),
            ("masses", p.mass.len()),
            ("densities", p.rho.len()),
            ("pressures", p.pressure.len()),
            ("deviators", p.s.len()),
            ("plastic strains", p.eps_p.len()),
            ("plastic strain rates", p.eps_dot_p.len()),
            ("damage", p.damage.len()),
            ("temperatures", p.temperature.len()),
            ("materials", p.material.len()),
            ("kinds", p.kind.len()),
            ("active flags", p.active.len()),
            ("ids", p.id.len()),
            ("velocity gradients", s.velocity_gradient.len()),
            ("corrections", s.correction.len()),
            ("accelerations", s.accel.len()),
            ("contact forces", s.contact_force.len()),
            ("lengths", s.ell.len()),
            ("neighbour flags", s.had_neighbours.len()),
        ];
        for (what, len) in per_particle {
            if len != n {
                return Err(SolverError::BadSetup(format!(
                    "state has {len} {what} for {n} particles"
                )));
            }
        }
        // rows of the particles and their images (S6)
        let ng = s.ghost_src.len();
        let ext = n + ng;
        for (what, len) in [
            ("image planes", s.ghost_plane.len() + n),
            ("volumes", s.volume.len()),
            ("boundary vectors", s.boundary.len()),
            ("exposed areas", s.exposed_area.len()),
            ("own-face terms", s.own.len()),
            ("build positions", s.x_build.len()),
            ("build half-widths", s.h_build.len()),
            ("neighbour rows", s.neighbours.len()),
        ] {
            if len != ext {
                return Err(SolverError::BadSetup(format!(
                    "state has {len} {what} for {n} particles and {ng} images"
                )));
            }
        }
        let axes = if self.options.h_per_axis { ext } else { 0 };
        if s.h_build_axes.len() != axes {
            return Err(SolverError::BadSetup(format!(
                "state has {} per-axis build half-widths, the setup {axes}",
                s.h_build_axes.len()
            )));
        }
        let stretch = if self.options.h_follows_stretch { n } else { 0 };
        let tracked = if self.tracks_deformation() { n } else { 0 };
        let cells = if self.carries_cell() { n } else { 0 };
        if s.h0.len() != stretch || s.deformation.len() != tracked || s.cell_extent0.len() != cells
        {
            return Err(SolverError::BadSetup(format!(
                "state has {} initial half-widths, {} deformation gradients and {} contact cells, the setup {stretch}, {tracked} and {cells}",
                s.h0.len(),
                s.deformation.len(),
                s.cell_extent0.len()
            )));
        }
        if s.planes.len() != self.planes.len() {
            return Err(SolverError::BadSetup(format!(
                "state has {} symmetry planes, the setup {}",
                s.planes.len(),
                self.planes.len()
            )));
        }
        if s.ghost_src.iter().any(|&k| k as usize >= n)
            || s.ghost_plane
                .iter()
                .flatten()
                .any(|&k| k != super::planes::NO_PLANE && k as usize >= s.planes.len())
        {
            return Err(SolverError::BadSetup(
                "state: an image names a particle or plane that does not exist".into(),
            ));
        }
        let m = s.neighbours.index.len();
        let lagged = self.options.geometry_tolerance > 0.0;
        let (sm, sn) = if lagged { (m, ext) } else { (0, 0) };
        if s.sweep_rel.len() != sm || s.sweep_width.len() != sn || s.sweep_valid.len() != sn {
            return Err(SolverError::BadSetup(format!(
                "state has {} sweep offsets, {} sweep widths and {} sweep flags, the setup {sm}, {sn} and {sn}",
                s.sweep_rel.len(),
                s.sweep_width.len(),
                s.sweep_valid.len()
            )));
        }
        for (what, len) in [
            ("reverse entries", s.neighbours.rev.len()),
            ("Γ entries", s.gamma.len()),
            ("moments", s.moment.len()),
            ("β entries", s.beta.len()),
        ] {
            if len != m {
                return Err(SolverError::BadSetup(format!(
                    "state has {len} {what} for {m} neighbour entries"
                )));
            }
        }
        s.neighbours
            .check_invariants()
            .map_err(|e| SolverError::BadSetup(format!("state neighbour list: {e}")))?;
        if s.tools.len() != self.tools.len() || s.tool_forces.len() != self.tools.len() {
            return Err(SolverError::BadSetup(format!(
                "state has {} tools and {} tool forces, the setup {} tools",
                s.tools.len(),
                s.tool_forces.len(),
                self.tools.len()
            )));
        }
        for (k, (t, mine)) in s.tools.iter().zip(&self.tools).enumerate() {
            t.validate().map_err(SolverError::BadSetup)?;
            if std::mem::discriminant(t) != std::mem::discriminant(mine) {
                return Err(SolverError::BadSetup(format!(
                    "state: tool {k} is not of the setup's shape"
                )));
            }
        }
        if let Some(&(i, k)) = s
            .on_plane
            .iter()
            .find(|&&(i, k)| i as usize >= n || k as usize >= s.planes.len())
        {
            return Err(SolverError::BadSetup(format!(
                "state holds particle {i} on plane {k}, the setup has {n} particles and {} planes",
                s.planes.len()
            )));
        }

        let nmat = self.materials.len();
        if let Some(i) = p.material.iter().position(|&k| k as usize >= nmat) {
            return Err(SolverError::BadSetup(format!(
                "state: particle {i} names material {}, only {nmat} defined",
                p.material[i]
            )));
        }
        let ngroups = self.groups.len();
        if let Some(i) = p
            .kind
            .iter()
            .position(|k| matches!(k, super::Kind::Prescribed(g) if *g as usize >= ngroups))
        {
            return Err(SolverError::BadSetup(format!(
                "state: particle {i} names a velocity group that is not defined"
            )));
        }
        self.particles = s.particles;
        self.tools = s.tools;
        self.time = s.time;
        self.step = s.step;
        self.dt = s.dt;
        self.energies = s.energies;
        self.removed = s.removed;
        self.tool_forces = s.tool_forces;
        self.velocity_gradient = s.velocity_gradient;
        self.correction = s.correction;
        self.accel = s.accel;
        self.contact_force = s.contact_force;
        self.nb = s.neighbours;
        self.geo.volume = s.volume;
        self.geo.boundary = s.boundary;
        self.geo.exposed_area = s.exposed_area;
        self.geo.gamma = s.gamma;
        self.geo.moment = s.moment;
        self.geo.own = s.own;
        self.sweep_memory.rel = s.sweep_rel;
        self.sweep_memory.width = s.sweep_width;
        self.sweep_memory.valid = s.sweep_valid;
        self.rows_swept = s.rows_swept;
        self.beta = s.beta;
        self.ell = s.ell;
        self.x_build = s.x_build;
        self.had_neighbours = s.had_neighbours;
        self.holes_unchecked = true;
        self.neighbour_builds = s.neighbour_builds;
        self.planes = s.planes;
        self.ghosts.src = s.ghost_src;
        self.ghosts.plane = s.ghost_plane;
        self.h_build = s.h_build;
        self.h_build3 = s.h_build_axes;
        self.on_plane = s.on_plane;
        self.on_plane.sort_unstable();
        self.h0 = s.h0;
        self.deformation = s.deformation;
        self.cell_extent0 = s.cell_extent0;
        self.energies_live_since = s.energies_live_since;
        self.sync_ghosts();
        // the boxes are recomputed from the positions at the start of every geometry update
        self.refresh_boxes();
        Ok(())
    }
}
