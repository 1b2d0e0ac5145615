//! Updated-Lagrangian explicit FVPM for elasto-plastic solids (`docs/theory.md` §4).
//!
//! Semi-discrete equations, per particle i (seed eqs. 6 and 8):
//!
//! ```text
//! m_i dv_i/dt = Σ_j [½(σ_i C_i + σ_j C_j)·β_ij + f_ij^diss] + F_i^contact + m_i g          (S1)
//! L_i = G_i M_i⁻¹,  G_i = ½Σ_j (v_j − v_i)⊗β_ij,  M_i = ½Σ_j (x_j − x_i)⊗β_ij,  C_i = V_i M_i⁻ᵀ (S2)
//! ρ_i ← ρ_i exp(−Δt tr D_i),  p_i = K(ρ_i/ρ0 − 1)                                          (S3)
//! s_i ← Q s_i Qᵀ + 2GΔt D_i',  Q = (I − ½ΔtW)⁻¹(I + ½ΔtW)   (Hughes–Winget), radial return (S4)
//! f_ij^diss = ½|β_ij| [Z_p (Δv·n)n + Z_s (Δv − (Δv·n)n)],  n = β_ij/|β_ij|                   (S5)
//! ```
//!
//! * S2 is the renormalised gradient: exact for linear velocity fields on every particle
//!   whose M_i is well conditioned (C_i is blended toward I where its row-sum norm exceeds
//!   `max_correction`, on strongly one-sided stencils). On a free surface the one-sided
//!   renormalisation roughly doubles C_i in the normal direction.
//! * S1 is the force that is work-conjugate to S2: Σ_i v_i·f_i = −Σ_i V_i σ_i : L_i exactly,
//!   so the semi-discrete scheme conserves energy (the central flux σ̄·β with a corrected
//!   gradient does not: it gained 7.6 % energy in 10 periods of a vibrating bar). Where
//!   M_i = V_i I (regular lattice interiors) C_i = I and S1 is the central flux of seed
//!   eq. 8; with the exact closure Σ_j β_ij + B_i = 0 a uniform stress then gives zero net
//!   force inside and −σ·B_i at free surfaces. The antisymmetry β_ji = −β_ij makes Σ m v
//!   conserved to round-off. With `corrected_gradient = false`, C_i = I everywhere and
//!   L_i = G_i/V_i, which is energy-conjugate too.
//!   The price of S1 with C_i ≠ I at a surface: a uniform stress gives no net force only
//!   where C is uniform. On a *loaded* surface (σ·n ≠ 0: a platen, a held layer) the
//!   neighbours of a particle with C_i ≈ 2 receive ½σ(C_i − I)·β, about σ/(ρΔx) in
//!   acceleration (`benches/examples/patch.rs`), and the boundary layer ends up at about
//!   half the interior stress. Traction-free surfaces (σ·n = 0) are not affected. Platens
//!   and symmetry planes are therefore modelled by mirror images (S6), which make the
//!   particles next to them interior.
//! * S6, symmetry planes: ghost images of the particles within reach of each plane, with
//!   reflected position, velocity (about the plane's speed), stress and correction. The
//!   real particles then have the neighbourhood of the mirror-symmetric body, so a half
//!   model reproduces the full one (to round-off in `tests/solver.rs`). A moving plane is a
//!   frictionless platen; its power Σ_{i,g} (τ_i β_ig)·U_g (U_g the velocities of the
//!   planes image g is reflected across) enters the external work. Images are made across
//!   every plane within reach (both mirrors of a thin slab). A particle that reaches a plane
//!   is put on it and held there like one that started on it (S6′, `capture_at_planes`).
//! * S5 is an acoustic-Riemann (Rusanov-type) traction with impedances Z = α ρ̄ c, applied
//!   to the velocity jump Δv left after a linear (MUSCL) reconstruction from both sides,
//!   limited so that it never adds energy. It removes the zero-energy (checkerboard) modes
//!   of the central flux (theory §4.4) and vanishes for linear velocity fields.
//!
//! Time integration is kick–drift–kick leapfrog with one geometry evaluation per step
//! (theory §4.10); Δt = C · min_i ℓ_i/(c_p,i + |v_i|) with the finite-volume length
//! ℓ_i = 2V_i/Σ_j|β_ij| (Δx/3 for cubes that tile space, 0.386Δx for the h = 0.75Δx lattice).
//!
//! Everything is parallel with rayon as per-particle gathers, and scalar reductions are
//! summed in a fixed order, so results are bit-identical for any thread count.

use rayon::prelude::*;

use crate::geometry::cloud::Boxes;
use crate::geometry::neighbours::Neighbours;
use crate::geometry::{Geometry, SweepMemory};
use crate::physics::contact::{self, Tool};
use crate::physics::material::{Mat3, Material};
use crate::physics::solver::profile::{Phase, StepProfile};

mod books;
mod check;
pub mod distributed;
mod forces;
mod geometry_update;
mod math;
mod options;
mod particles;
mod planes;
pub mod profile;
pub mod state;
mod stretch;
mod timestep;
mod tool_contact;

pub use books::{Energies, Removed};
pub use check::SolverError;
pub use options::{ContactSurface, SolverOptions};
pub use particles::{Kind, Particles, VelocityBc};
pub use planes::SymmetryPlane;

use math::{det_sum, dot, IDENTITY};
use planes::Ghosts;

/// What a caller gives to start a simulation: one entry per particle.
#[derive(Debug, Clone, Default)]
pub struct Setup {
    pub x: Vec<[f64; 3]>,
    pub h: Vec<f64>,
    pub v: Vec<[f64; 3]>,
    pub material: Vec<u16>,
    pub kind: Vec<Kind>,
    pub materials: Vec<Material>,
    /// Velocity boundary conditions named by `Kind::Prescribed`.
    pub groups: Vec<VelocityBc>,
    pub tools: Vec<Tool>,
    /// Symmetry planes (mirror images, S6); every particle must lie on the body's side of
    /// each (or on the plane: it then shares its box with its image).
    pub planes: Vec<SymmetryPlane>,
    pub options: SolverOptions,
    /// Volume of each particle's material cell (m³), for the masses m_i = ρ0·cell_i (M1 in
    /// `docs/theory.md` §2): the part of the body the particle stands for, so that the
    /// masses add up to ρ0 times the body's geometric volume. A particle on a symmetry plane
    /// gives half its cell to its image (a quarter on two planes). Empty: m_i = ρ0V_i with
    /// the partition volumes, which include the boxes' overhang at free faces.
    pub cell_volume: Vec<f64>,
}

/// The solver: particle state, materials, tools, geometry buffers and books.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub particles: Particles,
    pub materials: Vec<Material>,
    pub groups: Vec<VelocityBc>,
    pub tools: Vec<Tool>,
    /// Symmetry planes (S6); their `velocity` may be changed between steps.
    pub planes: Vec<SymmetryPlane>,
    pub options: SolverOptions,
    /// Simulated time (s).
    pub time: f64,
    /// Completed steps.
    pub step: u64,
    /// The next time step (s).
    pub dt: f64,
    pub energies: Energies,
    pub removed: Removed,
    /// Force of the particles on each tool (N), at the last step.
    pub tool_forces: Vec<[f64; 3]>,
    /// Velocity gradients of the last step (1/s), row-major L_ab = ∂v_a/∂x_b.
    pub velocity_gradient: Vec<Mat3>,
    /// Gradient corrections C_i = V_i M_i⁻ᵀ (identity where uncorrected), S2.
    correction: Vec<Mat3>,
    accel: Vec<[f64; 3]>,
    contact_force: Vec<[f64; 3]>,
    /// Per particle, the penalty springs it is in or near contact with (at the last contact
    /// evaluation), for the time step (C3 in `docs/theory.md` §3).
    near_contact: Vec<contact::NearContact>,
    /// Σ_tools F ⊗ r per particle (N·m): the contact forces' moments about the centres, for
    /// their balanced application (C2).
    contact_moment: Vec<Mat3>,
    /// Per exposed particle, the half-extents d_a of its material cell along the axes (C1′),
    /// per step; zero for particles without exposed area.
    surface_offset: Vec<[f64; 3]>,
    boxes: Boxes,
    nb: Neighbours,
    geo: Geometry,
    /// G2: what the lagged sweep remembers of each row's last sweep (empty when
    /// `geometry_tolerance` is 0).
    sweep_memory: SweepMemory,
    /// The neighbour list before the last rebuild (its buffers are reused by the next).
    nb_old: Neighbours,
    /// Per CSR entry, the pair force of the last step (scratch, reused between steps).
    pair_flux: Vec<[f64; 3]>,
    /// Rows swept by the face sweeps, over all geometry updates (for reports).
    pub rows_swept: u64,
    /// β_pq per CSR entry, formed once per geometry update (exactly antisymmetric).
    beta: Vec<[f64; 3]>,
    /// Finite-volume length ℓ_i = 2V_i/(Σ_j|β_ij| + |B_i|) per particle, per geometry update.
    ell: Vec<f64>,
    x_build: Vec<[f64; 3]>,
    skin: f64,
    /// Cached per-material constants (K, G, c_p, c_s, ρ0).
    consts: Vec<MatConsts>,
    /// Geometry/neighbour rebuild counters (for reports).
    pub neighbour_builds: u64,
    had_neighbours: Vec<bool>,
    /// β changed since the last check for holes (set by every geometry update and by a
    /// restored state): the hole test in [`Self::check`] is needed only then.
    holes_unchecked: bool,
    /// The first step after which the energy books were non-zero (the balance check waits
    /// `ENERGY_CHECK_AFTER` steps from there).
    energies_live_since: Option<u64>,
    ghosts: Ghosts,
    /// Particles that start exactly on a symmetry plane, with the plane (S6). Such a
    /// particle coincides with its own image; its normal velocity is odd about the plane,
    /// so it is held at the plane's speed and its position on the plane: left free, the
    /// first round-off offset gives the particle–image pair a finite β (boxes that stop
    /// being identical) and pushes them through the plane (measured on the seed case).
    on_plane: Vec<(u32, u8)>,
    /// Half-widths at the last neighbour build (the skin test includes their growth).
    h_build: Vec<f64>,
    /// With `h_per_axis`: the per-axis half-widths at the last neighbour build.
    h_build3: Vec<[f64; 3]>,
    /// With `h_follows_stretch`: the initial half-widths h⁰ (empty otherwise).
    h0: Vec<f64>,
    /// The deformation gradients F (Ḟ = L F from the identity at t = 0) when
    /// [`Simulation::tracks_deformation`] (empty otherwise).
    deformation: Vec<Mat3>,
    /// With the carried contact cell (C1″): each particle's cell half-extents d⁰ along the
    /// axes at t = 0 (empty otherwise).
    cell_extent0: Vec<[f64; 3]>,
    /// Wall time per phase of the steps (read-only for the physics).
    profile: StepProfile,
    /// A distributed run's division of the work (`None` in one process).
    partition: Option<distributed::Partition>,
}

#[derive(Debug, Clone, Copy)]
struct MatConsts {
    bulk: f64,
    shear: f64,
    cp: f64,
    cs: f64,
    rho0: f64,
}

/// A fixed pseudo-random number in [−1, 1) from an integer (splitmix64 finaliser).
fn hash_unit(i: u64) -> f64 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

impl Simulation {
    /// Validate a setup, compute the initial geometry and masses (m_i = ρ0 V_i with the
    /// exact partition volumes) and the first time step.
    pub fn new(mut setup: Setup) -> Result<Self, SolverError> {
        setup.options.validate()?;
        setup.options = setup.options.effective();
        let n = setup.x.len();
        crate::geometry::cloud::validate(&setup.x, &setup.h)
            .map_err(|e| SolverError::BadSetup(e.to_string()))?;
        for (name, len) in [
            ("v", setup.v.len()),
            ("material", setup.material.len()),
            ("kind", setup.kind.len()),
        ] {
            if len != n {
                return Err(SolverError::BadSetup(format!(
                    "{name} has {len} entries for {n} particles"
                )));
            }
        }
        if setup.materials.is_empty() && n > 0 {
            return Err(SolverError::BadSetup("no material given".into()));
        }
        for (i, m) in setup.materials.iter().enumerate() {
            m.validate()
                .map_err(|source| SolverError::Material { index: i, source })?;
        }
        for (i, &m) in setup.material.iter().enumerate() {
            if m as usize >= setup.materials.len() {
                return Err(SolverError::BadSetup(format!(
                    "particle {i} names material {m}, but only {} are defined",
                    setup.materials.len()
                )));
            }
        }
        for (i, k) in setup.kind.iter().enumerate() {
            if let Kind::Prescribed(g) = k {
                if *g as usize >= setup.groups.len() {
                    return Err(SolverError::BadSetup(format!(
                        "particle {i} names velocity group {g}, but only {} are defined",
                        setup.groups.len()
                    )));
                }
            }
        }
        if !setup.cell_volume.is_empty() {
            if setup.cell_volume.len() != n {
                return Err(SolverError::BadSetup(format!(
                    "cell_volume has {} entries for {n} particles",
                    setup.cell_volume.len()
                )));
            }
            if let Some(i) = (0..n).find(|&i| {
                let c = setup.cell_volume[i];
                !(c.is_finite() && c > 0.0)
            }) {
                return Err(SolverError::BadSetup(format!(
                    "particle {i}: cell volume {} is not finite and > 0",
                    setup.cell_volume[i]
                )));
            }
        }
        for (i, v) in setup.v.iter().enumerate() {
            if v.iter().any(|c| !c.is_finite()) {
                return Err(SolverError::BadSetup(format!(
                    "particle {i}: initial velocity is not finite"
                )));
            }
        }
        let consts: Vec<MatConsts> = setup
            .materials
            .iter()
            .map(|m| MatConsts {
                bulk: m.elastic.bulk_modulus(),
                shear: m.elastic.shear_modulus(),
                cp: m.elastic.p_wave_speed(),
                cs: m.elastic.shear_wave_speed(),
                rho0: m.elastic.density,
            })
            .collect();
        let rho: Vec<f64> = setup
            .material
            .iter()
            .map(|&m| consts[m as usize].rho0)
            .collect();
        let mut v = setup.v.clone();
        for (i, k) in setup.kind.iter().enumerate() {
            match k {
                Kind::Fixed => v[i] = [0.0; 3],
                Kind::Prescribed(g) => setup.groups[*g as usize].apply(&mut v[i]),
                Kind::Free => {}
            }
        }
        let tie = setup.options.h_tiebreak;
        let h: Vec<f64> = setup
            .h
            .iter()
            .enumerate()
            .map(|(i, &h)| h * (1.0 + tie * hash_unit(i as u64)))
            .collect();
        let particles = Particles {
            x: setup.x.clone(),
            v,
            h,
            mass: vec![0.0; n],
            rho,
            pressure: vec![0.0; n],
            s: vec![[0.0; 6]; n],
            eps_p: vec![0.0; n],
            eps_dot_p: vec![0.0; n],
            damage: vec![0.0; n],
            temperature: setup
                .material
                .iter()
                .map(|&m| {
                    setup
                        .materials
                        .get(m as usize)
                        .map_or(0.0, |mm| mm.strength.t_room)
                })
                .collect(),
            material: setup.material.clone(),
            kind: setup.kind.clone(),
            active: vec![true; n],
            id: (0..n as u64).collect(),
        };
        let hmin = setup.h.iter().cloned().fold(f64::INFINITY, f64::min);
        let mut sim = Simulation {
            particles,
            materials: setup.materials,
            groups: setup.groups,
            tools: setup.tools,
            planes: setup.planes,
            options: setup.options,
            time: 0.0,
            step: 0,
            dt: 0.0,
            energies: Energies::default(),
            removed: Removed::default(),
            tool_forces: Vec::new(),
            velocity_gradient: vec![[[0.0; 3]; 3]; n],
            correction: vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]; n],
            accel: vec![[0.0; 3]; n],
            contact_force: vec![[0.0; 3]; n],
            near_contact: vec![contact::NearContact::default(); n],
            contact_moment: vec![[[0.0; 3]; 3]; n],
            surface_offset: vec![[0.0; 3]; n],
            boxes: Boxes::default(),
            nb: Neighbours::default(),
            geo: Geometry::default(),
            sweep_memory: SweepMemory::default(),
            nb_old: Neighbours::default(),
            rows_swept: 0,
            pair_flux: Vec::new(),
            beta: Vec::new(),
            ell: Vec::new(),
            x_build: Vec::new(),
            skin: if n > 0 {
                setup.options.skin_fraction * hmin
            } else {
                0.0
            },
            consts,
            neighbour_builds: 0,
            had_neighbours: Vec::new(),
            holes_unchecked: true,
            energies_live_since: None,
            ghosts: Ghosts::default(),
            on_plane: Vec::new(),
            h_build: Vec::new(),
            h_build3: Vec::new(),
            h0: Vec::new(),
            deformation: Vec::new(),
            cell_extent0: Vec::new(),
            profile: StepProfile::default(),
            partition: None,
        };
        if sim.options.h_follows_stretch {
            sim.h0.clone_from(&sim.particles.h);
        }
        if sim.tracks_deformation() {
            sim.deformation = vec![IDENTITY; n];
        }
        for t in &sim.tools {
            t.validate().map_err(SolverError::BadSetup)?;
        }
        for (k, pl) in sim.planes.iter().enumerate() {
            pl.validate()
                .map_err(|why| SolverError::BadSetup(format!("symmetry plane {k}: {why}")))?;
            for i in 0..n {
                if pl.distance(&sim.particles.x[i]) == 0.0 {
                    sim.on_plane.push((i as u32, k as u8));
                }
            }
            if let Some(i) = (0..n).find(|&i| pl.distance(&sim.particles.x[i]) < 0.0) {
                return Err(SolverError::BadSetup(format!(
                    "particle {i} at {:?} lies behind symmetry plane {k} (the body must be on its side; a particle on the plane is shared with its image)",
                    sim.particles.x[i]
                )));
            }
        }
        // sorted, for the capture's lookup (S6′)
        sim.on_plane.sort_unstable();
        sim.tool_forces = vec![[0.0; 3]; sim.tools.len()];
        sim.update_geometry(true)?;
        if setup.cell_volume.is_empty() || !sim.options.cell_mass {
            for i in 0..n {
                sim.particles.mass[i] = sim.particles.rho[i] * sim.geo.volume[i];
            }
        } else {
            // M1: m_i = ρ0·cell_i, halved per symmetry plane the particle lies on
            let mut share = vec![1.0; n];
            for &(i, _) in &sim.on_plane {
                share[i as usize] *= 0.5;
            }
            let p = &mut sim.particles;
            for (((m, rho), cell), f) in p
                .mass
                .iter_mut()
                .zip(&p.rho)
                .zip(&setup.cell_volume)
                .zip(&share)
            {
                *m = rho * cell * f;
            }
        }
        sim.had_neighbours = (0..n).map(|i| !sim.nb.row(i).is_empty()).collect();
        if sim.carries_cell() {
            sim.cell_extent0 = sim.stencil_half_extents();
        }
        sim.compute_velocity_gradient();
        let f = sim.forces();
        sim.set_accelerations(&f.0);
        sim.energies.kinetic = sim.kinetic_energy();
        sim.energies.elastic = sim.elastic_energy();
        sim.energies.initial = sim.energies.kinetic + sim.energies.elastic;
        sim.energies.update_scale();
        if sim.energies.scale > 0.0 {
            sim.energies_live_since = Some(0);
        }
        sim.dt = sim.stable_dt(sim.options.cfl);
        if let Some(dt) = sim.options.dt {
            let limit = sim.stable_dt(1.0);
            if dt > limit {
                return Err(SolverError::TimeStepTooLarge { dt, limit });
            }
            sim.dt = dt;
        }
        Ok(sim)
    }

    /// The neighbour list of the current geometry. With symmetry planes it also holds the
    /// ghost images (indices ≥ `particles.len()`).
    pub fn neighbours(&self) -> &Neighbours {
        &self.nb
    }

    /// The exact geometry (V, Γ, B) of the current configuration; entries beyond
    /// `particles.len()` belong to ghost images (symmetry planes).
    pub fn geometry(&self) -> &Geometry {
        &self.geo
    }

    /// Wall time per phase of the steps so far ([`profile`]); it starts at zero for a
    /// simulation restored from a checkpoint.
    pub fn profile(&self) -> &StepProfile {
        &self.profile
    }

    /// Start the profile afresh.
    pub fn reset_profile(&mut self) {
        self.profile.reset();
    }

    fn set_accelerations(&mut self, f: &[[f64; 3]]) {
        let p = &self.particles;
        let g = self.options.gravity;
        let groups = &self.groups;
        self.accel.par_iter_mut().enumerate().for_each(|(i, a)| {
            *a = if p.active[i] && p.kind[i] != Kind::Fixed && p.mass[i] > 0.0 {
                let mut acc = [
                    f[i][0] / p.mass[i] + g[0],
                    f[i][1] / p.mass[i] + g[1],
                    f[i][2] / p.mass[i] + g[2],
                ];
                if let Kind::Prescribed(k) = p.kind[i] {
                    let bc = &groups[k as usize];
                    for (c, &held) in acc.iter_mut().zip(&bc.mask) {
                        if held {
                            *c = 0.0;
                        }
                    }
                }
                acc
            } else {
                [0.0; 3]
            };
        });
        // the held normal component of particles on a symmetry plane (S6)
        for &(i, k) in &self.on_plane {
            self.accel[i as usize][self.planes[k as usize].axis] = 0.0;
        }
    }

    fn impose_kinematics(&mut self) {
        let groups = &self.groups;
        let p = &mut self.particles;
        p.v.par_iter_mut().zip(&p.kind).for_each(|(v, k)| match k {
            Kind::Fixed => *v = [0.0; 3],
            Kind::Prescribed(g) => groups[*g as usize].apply(v),
            Kind::Free => {}
        });
        for &(i, k) in &self.on_plane {
            let pl = &self.planes[k as usize];
            p.v[i as usize][pl.axis] = pl.velocity;
        }
    }

    fn half_kick(&mut self, dt: f64) {
        let acc = &self.accel;
        let p = &mut self.particles;
        p.v.par_iter_mut()
            .zip(&p.active)
            .zip(acc)
            .for_each(|((v, &act), a)| {
                if act {
                    for k in 0..3 {
                        v[k] += 0.5 * dt * a[k];
                    }
                }
            });
        self.impose_kinematics();
    }

    /// Advance one time step. On an instability the state is restored to the start of
    /// the step and the error names the step, the particle and the quantity.
    pub fn step(&mut self) -> Result<(), SolverError> {
        let active = self.particles.active.iter().filter(|&&a| a).count();
        self.profile.begin_step(active);
        self.profile.enter(Phase::Backup);
        let backup = (
            self.particles.clone(),
            self.accel.clone(),
            self.energies,
            self.removed,
            self.time,
            self.dt,
            self.tools.clone(),
            self.step,
            self.planes.clone(),
            self.deformation.clone(),
            self.energies_live_since,
            self.on_plane.clone(),
        );
        self.profile.exit();
        let result = self.try_step();
        // an error returns from inside a phase
        self.profile.unwind();
        let result = match result {
            Ok(()) => Ok(()),
            Err(e) => {
                (
                    self.particles,
                    self.accel,
                    self.energies,
                    self.removed,
                    self.time,
                    self.dt,
                    self.tools,
                    self.step,
                    self.planes,
                    self.deformation,
                    self.energies_live_since,
                    self.on_plane,
                ) = backup;
                // the geometry of the state before the step was built once already; if it
                // cannot be rebuilt now, the step's own error is still the one to report
                let _ = self.update_geometry(true);
                Err(e)
            }
        };
        self.profile.end_step();
        result
    }

    fn try_step(&mut self) -> Result<(), SolverError> {
        let dt = self.dt;
        let step = self.step + 1;
        self.profile.enter(Phase::Books);
        let held_work = self.held_velocity_change_work();
        self.profile.exit();
        // kick, drift
        self.half_kick(dt);
        {
            let p = &mut self.particles;
            p.x.par_iter_mut()
                .zip(&p.v)
                .zip(&p.active)
                .for_each(|((x, v), &act)| {
                    if act {
                        for a in 0..3 {
                            x[a] += dt * v[a];
                        }
                    }
                });
        }
        for t in self.tools.iter_mut() {
            t.advance(self.time, dt);
        }
        for pl in self.planes.iter_mut() {
            pl.position += dt * pl.velocity;
        }
        for &(i, k) in &self.on_plane {
            let pl = &self.planes[k as usize];
            self.particles.x[i as usize][pl.axis] = pl.position;
        }
        let capture_loss = self.capture_at_planes();
        if capture_loss.is_some() || step % u64::from(self.options.geometry_interval) == 0 {
            self.update_geometry(capture_loss.is_some())?;
        } else {
            self.profile.enter(Phase::Ghosts);
            self.sync_ghosts();
            self.profile.exit();
        }
        // strain rates at v^{n+1/2}, stress update
        self.profile.enter(Phase::Gradient);
        self.compute_velocity_gradient();
        self.profile.switch(Phase::Material);
        if self.tracks_deformation() {
            self.advance_deformation(dt);
        }
        if self.options.h_follows_stretch {
            self.follow_stretch();
        }
        let (wp, failed) = self.update_stress(dt);
        self.profile.exit();
        let failed = self.failed_over_ranks(failed);
        if !failed.is_empty() {
            // the deletion rebuilds the geometry, and the rows can change hands, before the
            // forces read L and C of this step: a distributed run's ranks first get the
            // whole state, L and C included
            self.exchange_full_state();
            self.delete(&failed);
            self.update_geometry(true)?;
        }
        // forces at x^{n+1}, kick
        self.profile.enter(Phase::Forces);
        let (f, diss_power, presc_power, contact_power) = self.forces();
        self.profile.switch(Phase::Books);
        let g = self.options.gravity;
        let gravity_power = det_sum(self.particles.len(), |i| {
            let p = &self.particles;
            if p.active[i] && p.kind[i] != Kind::Fixed {
                p.mass[i] * dot(g, p.v[i])
            } else {
                0.0
            }
        });
        self.profile.exit();
        self.set_accelerations(&f);
        self.half_kick(dt);
        // a distributed run: every rank gets the owners' end-of-step state
        self.profile.enter(Phase::Exchange);
        self.exchange_state();
        self.profile.exit();
        // keep the images the mirror of the particles' end-of-step state (S6)
        self.profile.enter(Phase::Ghosts);
        self.sync_ghosts();
        self.profile.exit();
        self.time += dt;
        self.step = step;
        // books (powers at the half step, work over dt)
        self.profile.enter(Phase::Books);
        self.energies.plastic_work += wp;
        self.energies.dissipated -= diss_power * dt;
        self.energies.dissipated += capture_loss.unwrap_or(0.0);
        self.energies.external_work +=
            (contact_power + presc_power + gravity_power) * dt + held_work;
        self.energies.kinetic = self.kinetic_energy();
        self.energies.elastic = self.elastic_energy();
        self.energies.update_scale();
        if self.energies_live_since.is_none() && self.energies.scale > 0.0 {
            self.energies_live_since = Some(step);
        }
        self.check(step)?;
        self.dt = match self.options.dt {
            Some(d) => d,
            // with no active particle left (all deleted) nothing limits the step: keep the
            // last one, so that a driver still reaches its end time
            None => match self.stable_dt(self.options.cfl) {
                d if d > 0.0 => d,
                _ => self.dt,
            },
        };
        self.profile.exit();
        Ok(())
    }

    /// Run until `time` is reached (the last step is shortened to land on it).
    pub fn run_until(&mut self, time: f64) -> Result<(), SolverError> {
        while self.time < time * (1.0 - 1e-12) {
            let remaining = time - self.time;
            if self.dt > remaining {
                self.dt = remaining;
            }
            self.step()?;
        }
        Ok(())
    }
}
