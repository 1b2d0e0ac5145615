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
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::cloud::Boxes;
use crate::contact::{self, Tool};
use crate::geometry::{self, Geometry};
use crate::material::{
    self, hughes_winget_update, strain_rate_and_spin, Mat3, Material, MaterialError, Sym6,
};
use crate::neighbours::{self, Neighbours};
use crate::profile::{Phase, StepProfile};

pub mod state;

/// Numerical options of the solver. Defaults were chosen from the validation tests
/// (`docs/validation.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverOptions {
    /// Courant number C in (0, 1]: Δt = C·min ℓ_i/(c_p + |v_i|).
    pub cfl: f64,
    /// Fixed time step (s) instead of the CFL rule; rejected if above the CFL limit at C = 1.
    pub dt: Option<f64>,
    /// Normal (P-wave) impedance factor α_p of the Riemann dissipation, ≥ 0.
    pub alpha_p: f64,
    /// Tangential (shear-wave) impedance factor α_s of the Riemann dissipation, ≥ 0.
    pub alpha_s: f64,
    /// Reconstruct the velocity jump linearly before the dissipation (second order).
    pub muscl: bool,
    /// κ: with MUSCL, only the part of the reconstructed jump |Δv_rec| beyond κ times the
    /// jump explained by the gradients is dissipated (0: all of it).
    pub smooth_threshold: f64,
    /// Use the renormalised velocity gradient G M⁻¹ (exact for linear fields).
    pub corrected_gradient: bool,
    /// Largest ‖C_i‖∞ of the gradient correction C_i = V_i M_i⁻ᵀ; beyond it C_i is blended
    /// toward I (it scales the stable time step down by the same factor).
    pub max_correction: f64,
    /// Verlet skin of the neighbour list, as a fraction of the smallest half-width.
    pub skin_fraction: f64,
    /// Stop when a particle is faster than this multiple of its P-wave speed.
    pub max_speed_factor: f64,
    /// Stop when the relative energy-balance error exceeds this (0 disables).
    pub energy_error_limit: f64,
    /// Body force per unit mass (m/s²).
    pub gravity: [f64; 3],
    /// Delete particles whose Johnson–Cook damage reaches 1.
    pub damage_deletion: bool,
    /// Relative tie-break of the half-widths (h_i ← h_i(1 + ε u_i), u_i ∈ [−1, 1) a fixed hash
    /// of the particle index): exactly coincident faces (every lattice) flip order
    /// discontinuously as soon as particles move ("chatter"), which pumps energy into the
    /// solution (a vibrating bar gained 2.6 % in 10 periods at CFL 0.5, and ran away at CFL
    /// 1); a 1e-3 tie-break removes it (docs/solver-study.md). 0 keeps h as given.
    pub h_tiebreak: f64,
    /// Recompute V, Γ, B every k steps (1: every step). In between, the lagged geometry
    /// is used as it is: every identity still holds exactly for the lagged boxes, so
    /// momentum stays conserved; the cost is an O(strain increment) error in the areas
    /// (`docs/validation.md` measures it). Deletions always trigger a recompute.
    pub geometry_interval: u32,
    /// Let each box half-width follow the material stretch: h_i = h_i⁰·λ_max(F_i), with F_i
    /// the particle's deformation gradient since the start (Ḟ = L F, midpoint rule) and
    /// λ_max its largest principal stretch (H1 in `docs/theory.md` §2). Fixed-size boxes stop
    /// overlapping once the spacing in some direction exceeds 2h (a lateral stretch of 2 at
    /// h = 0.75Δx): the Taylor bar's foot then opens holes. Off by default.
    pub h_follows_stretch: bool,
    /// With `h_follows_stretch`: give each box its own half-width per axis,
    /// h_ia = h_i⁰·√((F_i F_iᵀ)_aa), the half-extent along axis a of the particle's material
    /// neighbourhood (H1′ in `docs/theory.md` §2), instead of the cube h_i⁰·λ_max(F_i). A
    /// cube grown to the largest stretch spans many layers in the compressed directions (the
    /// Taylor foot stalled at −30 % with it); axis half-widths follow a uniaxial stretch of
    /// 10 exactly. The scalar `h_i` then reports the largest of the three (it sets the reach
    /// of the symmetry-plane images and the contact's surface point). Off by default.
    pub h_per_axis: bool,
    /// Let the force S1 act on the material volume W_i = m_i/ρ_i instead of the partition
    /// volume V_i: C_i = W_i M_i⁻ᵀ (S2′, `docs/theory.md` §2), with L_i unchanged. Then
    /// Σ_i v_i·f_i = −Σ_i W_i σ_i : L_i, the same volume the EOS and the energy books use.
    /// With fixed box sizes V_i drifts from W_i under large strain (the boxes overhang free
    /// surfaces by a fixed h − Δx/2; holes open under stretch), and the books then drift
    /// with the plastic work. On by default: with the masses of the material cells
    /// ([`Setup::cell_volume`]) it is the consistent closure of a body whose mass, volume
    /// and surface are its physical ones (M1 in `docs/theory.md` §2).
    pub material_volume: bool,
    /// Where a particle meets a tool: at its box face, h_i from its centre (`box`), at the
    /// surface of its material cell carried by the particle's deformation (`material`, the
    /// default; C1″ in `docs/theory.md` §3), or at that cell's surface re-measured from the
    /// stencil every step (`stencil`, C1′). With the masses of the material cells the
    /// material surface is where the body ends.
    pub contact_surface: ContactSurface,
    /// Apply each contact force at its contact point x_i + r_i through the particle's
    /// velocity gradient (C2 in `docs/theory.md` §3): its power is F·(v_i + L_i r_i), which
    /// makes a uniform stress under a uniform contact traction an exact equilibrium
    /// (the surface layer's one-sided gradient correction otherwise leaves it at about half
    /// the interior stress). On by default.
    pub balanced_contact: bool,
    /// Masses from the material cells the scene builder gives ([`Setup::cell_volume`], M1)
    /// rather than from the partition volumes (m_i = ρ0V_i, which count the boxes' overhang
    /// beyond free faces as mass). On by default; without cells it has no effect.
    pub cell_mass: bool,
}

/// Where the contact surface of a particle lies ([`SolverOptions::contact_surface`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactSurface {
    /// The box face: h_i from the centre.
    Box,
    /// The material cell's surface, the ellipsoid F_i·diag(d⁰_i) carried by the particle's
    /// deformation gradient from its half-extents d⁰ at t = 0 (C1″): the contact point then
    /// moves with the point velocity v_i + L_i r_i, and the penalty is conservative.
    Material,
    /// The material cell's surface re-measured every step from the stencil, d_a = M_aa/A_a
    /// (C1′): it depends on the neighbours' positions, which the force does not carry.
    Stencil,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            cfl: 0.5,
            dt: None,
            alpha_p: 0.5,
            alpha_s: 0.5,
            muscl: true,
            smooth_threshold: 1.0,
            corrected_gradient: true,
            max_correction: 4.0,
            skin_fraction: 0.1,
            max_speed_factor: 1.0,
            energy_error_limit: 0.25,
            gravity: [0.0; 3],
            damage_deletion: true,
            geometry_interval: 1,
            h_tiebreak: 1e-3,
            h_follows_stretch: false,
            h_per_axis: false,
            material_volume: true,
            contact_surface: ContactSurface::Material,
            balanced_contact: true,
            cell_mass: true,
        }
    }
}

impl SolverOptions {
    /// Check the ranges; the error names the option.
    pub fn validate(&self) -> Result<(), SolverError> {
        let bad = |key: &'static str, value: f64, why: &'static str| {
            Err(SolverError::BadOption { key, value, why })
        };
        if !(self.cfl > 0.0 && self.cfl <= 1.0) {
            return bad("cfl", self.cfl, "must be in (0, 1]");
        }
        if let Some(dt) = self.dt {
            if !(dt.is_finite() && dt > 0.0) {
                return bad("dt", dt, "must be finite and > 0");
            }
        }
        for (k, v) in [("alpha_p", self.alpha_p), ("alpha_s", self.alpha_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, v, "must be finite and >= 0");
            }
        }
        if !(self.skin_fraction.is_finite() && self.skin_fraction >= 0.0) {
            return bad(
                "skin_fraction",
                self.skin_fraction,
                "must be finite and >= 0",
            );
        }
        if !(self.max_speed_factor.is_finite() && self.max_speed_factor > 0.0) {
            return bad("max_speed_factor", self.max_speed_factor, "must be > 0");
        }
        if !(self.energy_error_limit.is_finite() && self.energy_error_limit >= 0.0) {
            return bad(
                "energy_error_limit",
                self.energy_error_limit,
                "must be >= 0",
            );
        }
        if !(self.smooth_threshold.is_finite() && self.smooth_threshold >= 0.0) {
            return bad(
                "smooth_threshold",
                self.smooth_threshold,
                "must be finite and >= 0",
            );
        }
        if !(self.max_correction.is_finite() && self.max_correction >= 1.0) {
            return bad("max_correction", self.max_correction, "must be >= 1");
        }
        if !(self.h_tiebreak.is_finite() && (0.0..0.1).contains(&self.h_tiebreak)) {
            return bad("h_tiebreak", self.h_tiebreak, "must be in [0, 0.1)");
        }
        if self.geometry_interval == 0 {
            return bad("geometry_interval", 0.0, "must be at least 1");
        }
        if self.h_per_axis && !self.h_follows_stretch {
            return bad("h_per_axis", 1.0, "needs h_follows_stretch = true");
        }
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return bad("gravity", f64::NAN, "components must be finite");
        }
        Ok(())
    }
}

/// How a particle moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kind {
    /// Free: follows the momentum balance.
    Free,
    /// Fixed: zero velocity, never moves (takes part in the geometry and the fluxes).
    Fixed,
    /// Velocity components prescribed by boundary condition g ([`Simulation::groups`]);
    /// the other components follow the momentum balance.
    Prescribed(u16),
}

/// A velocity boundary condition: the components with `mask[a]` are held at
/// `velocity[a]` (a frictionless roller or symmetry plane holds one component at 0, a
/// platen moving at speed u holds one component at u).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VelocityBc {
    pub mask: [bool; 3],
    pub velocity: [f64; 3],
}

impl VelocityBc {
    /// All three components held.
    pub fn all(velocity: [f64; 3]) -> Self {
        VelocityBc {
            mask: [true; 3],
            velocity,
        }
    }
    /// One component held at `value`, the others free.
    pub fn component(axis: usize, value: f64) -> Self {
        let mut b = VelocityBc {
            mask: [false; 3],
            velocity: [0.0; 3],
        };
        b.mask[axis] = true;
        b.velocity[axis] = value;
        b
    }
    fn apply(&self, v: &mut [f64; 3]) {
        for ((c, &held), &value) in v.iter_mut().zip(&self.mask).zip(&self.velocity) {
            if held {
                *c = value;
            }
        }
    }
}

/// A symmetry plane normal to a coordinate axis (S6): the body is one half of a body that is
/// mirror-symmetric about the plane, or equivalently it presses against a frictionless,
/// impermeable rigid wall. The solver adds ghost images of the particles within reach of
/// the plane (x_a → 2p − x_a, v_a → 2u − v_a, σ and C reflected), so the particles next to
/// the plane see the same neighbourhood as in the full body: their volumes, Γ and B, the
/// fluxes and the gradients are those of the mirror-symmetric body. A moving plane (speed u
/// along its normal) is a frictionless platen; its work enters the external work.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SymmetryPlane {
    /// The normal's axis: 0, 1, 2 for x, y, z.
    pub axis: usize,
    /// Position of the plane along the axis (m).
    pub position: f64,
    /// `true` if the body lies at coordinates above `position`.
    pub body_above: bool,
    /// Speed of the plane along +axis (m/s); the caller may change it between steps.
    #[serde(default)]
    pub velocity: f64,
}

impl SymmetryPlane {
    /// Signed distance of a point from the plane (m), positive on the body's side.
    pub fn distance(&self, x: &[f64; 3]) -> f64 {
        let d = x[self.axis] - self.position;
        if self.body_above {
            d
        } else {
            -d
        }
    }

    fn validate(&self) -> Result<(), String> {
        if self.axis > 2 {
            return Err(format!("axis {} is not 0, 1 or 2", self.axis));
        }
        if !self.position.is_finite() || !self.velocity.is_finite() {
            return Err("position and velocity must be finite".into());
        }
        Ok(())
    }
}

/// C1″: the offset from a particle's centre to the point of its carried cell, the
/// ellipsoid x = S u (|u| ≤ 1, S = F diag(d⁰)), whose outward normal is −n:
/// o = −S Sᵀn / |Sᵀn|. Its support function along −n is |Sᵀn| = −n·o, and under Ḟ = LF it
/// changes at −n·L o: the penetration rate is −n·(v_i + L_i o − v_tool), the normal part of
/// the point velocity that C2 books, so the penalty ½kδ² is conservative (`docs/theory.md`
/// §3, C1″).
fn cell_support_point(f: &Mat3, d0: &[f64; 3], n: [f64; 3]) -> [f64; 3] {
    // Sᵀn = diag(d⁰) Fᵀ n
    let stn: [f64; 3] =
        std::array::from_fn(|b| d0[b] * (0..3).map(|a| f[a][b] * n[a]).sum::<f64>());
    let len = dot(stn, stn).sqrt();
    if len == 0.0 {
        return [0.0; 3];
    }
    // S (Sᵀn) = F diag(d⁰) Sᵀn
    std::array::from_fn(|a| -(0..3).map(|b| f[a][b] * d0[b] * stn[b]).sum::<f64>() / len)
}

/// The half-extents of particle i's material cell along the axes (C1′):
///
/// ```text
/// d_a = M_aa / A_a,   M_aa = ½Σ_j (x_j − x_i)_a β_ij,a,   A_a = Σ_j w_ja |β_ij,a|,
/// w_ja = min(1, (x_j − x_i)_a² / (0.09 |x_j − x_i|²))
/// ```
///
/// the stencil's moment along a over its flux area along a, which is half the spacing of
/// the layers along a for a one-sided stencil (a surface layer) as for a two-sided one,
/// whatever the strain (a layer compressed to λΔx gives λΔx/2). The ratio is used, not
/// (W_i − M_aa)/|B_i,a|: with the tie-broken coincident faces of a lattice, the exposed area
/// and the one-sided moment are both shared unevenly (±15 %) among a flat surface's
/// particles, but together. The weight w fades out the pairs whose offset lies within 17°
/// of the plane normal to a (side neighbours: their β_a comes from the tie-broken faces
/// and has no moment along a), smoothly, so that d_a does not jump when a pair tilts. An
/// axis without flux area gets h (the box half-width), and d_a ≤ h.
fn cell_half_extents(
    i: usize,
    x: &[[f64; 3]],
    h: f64,
    nb: &Neighbours,
    beta: &[[f64; 3]],
    xe: &[[f64; 3]],
    ae: &[bool],
) -> [f64; 3] {
    let mut moment = [0.0; 3];
    let mut area = [0.0; 3];
    for e in nb.row(i) {
        let j = nb.index[e] as usize;
        if !ae[j] {
            continue;
        }
        let dx = [xe[j][0] - x[i][0], xe[j][1] - x[i][1], xe[j][2] - x[i][2]];
        let d2 = dot(dx, dx);
        for a in 0..3 {
            moment[a] += 0.5 * dx[a] * beta[e][a];
            if d2 > 0.0 {
                let w = (dx[a] * dx[a] / (0.09 * d2)).min(1.0);
                area[a] += w * beta[e][a].abs();
            }
        }
    }
    std::array::from_fn(|a| {
        if area[a] > 0.0 {
            (moment[a] / area[a]).clamp(0.0, h)
        } else {
            h
        }
    })
}

/// The stable step of a particle in penalty contact (C3 in `docs/theory.md` §3), given its
/// CFL-1 step Δt₀, the contact spring's squared frequency ω_c² = k W (k the spring, W the
/// inverse effective mass of its contact point, [`Simulation::contact_stiffness_rate`])
/// and the spring's damping ratio ζ_c on that mass. Two limits: (i) Δt₀ = ℓ/c_p resolves
/// the interior's largest frequency at ωΔt₀ = 2; a surface particle has about half the
/// interior's material coupling, 2/Δt₀², and the spring adds ω_c² to its row
/// (Gershgorin), so ωΔt ≤ 2 needs Δt ≤ 2/√(2/Δt₀² + ω_c²); (ii) leapfrog with an explicit
/// damper is stable for ω_cΔt ≤ 2(√(1 + ζ_c²) − ζ_c).
fn contact_step(dt0: f64, kw: f64, zeta: f64) -> f64 {
    if kw.is_nan() || kw <= 0.0 {
        return f64::INFINITY;
    }
    let undamped = 2.0 / (2.0 / (dt0 * dt0) + kw).sqrt();
    let damped = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / kw.sqrt();
    undamped.min(damped)
}

/// H1′: per-axis half-widths h_a = h⁰·√((F Fᵀ)_aa), the length of row a of F times h⁰
/// (the half-extent along axis a of the image of the material cube's face normals; for a
/// stretch F = diag(λ) it is h⁰λ_a, for a rotation h⁰). A non-finite or zero result keeps
/// h⁰ on that axis.
fn axis_half_widths(h0: f64, f: &Mat3) -> [f64; 3] {
    std::array::from_fn(|a| {
        let s = (f[a][0] * f[a][0] + f[a][1] * f[a][1] + f[a][2] * f[a][2]).sqrt();
        if s.is_finite() && s > 0.0 {
            h0 * s
        } else {
            h0
        }
    })
}

/// No reflection across this axis (in [`Ghosts::plane`]).
const NO_PLANE: u8 = u8::MAX;

/// Ghost images of the particles near the symmetry planes, and the extended arrays
/// (real particles first, then ghosts) that the geometry and the neighbour loops read.
#[derive(Debug, Clone, Default)]
struct Ghosts {
    /// Source particle of each ghost.
    src: Vec<u32>,
    /// Per ghost and axis: the plane it is reflected across, or `NO_PLANE`.
    plane: Vec<[u8; 3]>,
    x: Vec<[f64; 3]>,
    v: Vec<[f64; 3]>,
    h: Vec<f64>,
    /// Per-axis half-widths (with `h_per_axis`; empty otherwise).
    h3: Vec<[f64; 3]>,
    active: Vec<bool>,
}

impl Ghosts {
    /// Append to the per-particle tensors `t` (one per real particle) those of the ghosts,
    /// R t R of each ghost's source (S6).
    fn extend_reflected(&self, n: usize, t: &mut Vec<Mat3>) {
        let ghosts: Vec<Mat3> = (n..self.x.len())
            .into_par_iter()
            .map(|j| self.reflect(j, n, &t[self.source(j, n)]))
            .collect();
        t.extend(ghosts);
    }

    /// Index of the real particle that extended index j stands for.
    #[inline]
    fn source(&self, j: usize, n: usize) -> usize {
        if j < n {
            j
        } else {
            self.src[j - n] as usize
        }
    }

    /// R A R for the reflection of extended index j (R = diag(±1)).
    #[inline]
    fn reflect(&self, j: usize, n: usize, a: &Mat3) -> Mat3 {
        if j < n {
            return *a;
        }
        let pl = &self.plane[j - n];
        let sg: [f64; 3] = std::array::from_fn(|k| if pl[k] == NO_PLANE { 1.0 } else { -1.0 });
        std::array::from_fn(|r| std::array::from_fn(|c| sg[r] * sg[c] * a[r][c]))
    }
}

/// Particle state as a structure of arrays (SI units). Deleted particles keep their slot
/// with `active = false`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    /// Positions (m).
    pub x: Vec<[f64; 3]>,
    /// Velocities (m/s).
    pub v: Vec<[f64; 3]>,
    /// Box half-widths (m).
    pub h: Vec<f64>,
    /// Masses (kg), constant.
    pub mass: Vec<f64>,
    /// Densities (kg/m³).
    pub rho: Vec<f64>,
    /// Pressures (Pa), positive in compression.
    pub pressure: Vec<f64>,
    /// Deviatoric stresses (Pa), components xx, yy, zz, xy, yz, zx.
    pub s: Vec<Sym6>,
    /// Equivalent plastic strains.
    pub eps_p: Vec<f64>,
    /// Plastic strain rates of the last step (1/s).
    pub eps_dot_p: Vec<f64>,
    /// Johnson–Cook damage D (failure at 1).
    pub damage: Vec<f64>,
    /// Temperatures (K): the material's `strength.t_room` at the start, raised by plastic
    /// work where the material has `heating` (T1), constant otherwise.
    pub temperature: Vec<f64>,
    /// Material index of each particle into [`Simulation::materials`].
    pub material: Vec<u16>,
    /// How each particle moves.
    pub kind: Vec<Kind>,
    /// `false` once deleted.
    pub active: Vec<bool>,
    /// Stable identifiers.
    pub id: Vec<u64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Cauchy stress σ = s − pI of particle i.
    pub fn stress(&self, i: usize) -> Sym6 {
        let (s, p) = (self.s[i], self.pressure[i]);
        [s[0] - p, s[1] - p, s[2] - p, s[3], s[4], s[5]]
    }
}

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

/// Energy books (J): every term since the start, so that
/// kinetic + elastic + plastic + dissipated + removed − external = initial.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Energies {
    pub kinetic: f64,
    pub elastic: f64,
    pub plastic_work: f64,
    pub dissipated: f64,
    pub external_work: f64,
    pub removed: f64,
    pub initial: f64,
    /// Largest energy scale seen so far (J): max of the initial energy, |external work|,
    /// kinetic + elastic and the energy dissipated plastically and numerically.
    pub scale: f64,
}

impl Energies {
    /// kinetic + elastic + plastic + dissipated + removed − external − initial.
    pub fn balance(&self) -> f64 {
        self.kinetic + self.elastic + self.plastic_work + self.dissipated + self.removed
            - self.external_work
            - self.initial
    }
    /// |balance| relative to the largest energy scale seen so far.
    pub fn relative_error(&self) -> f64 {
        if self.scale > 0.0 {
            self.balance().abs() / self.scale
        } else {
            0.0
        }
    }

    fn update_scale(&mut self) {
        self.scale = self
            .scale
            .max(self.initial.abs())
            .max(self.external_work.abs())
            .max(self.kinetic + self.elastic)
            .max(self.plastic_work + self.dissipated + self.removed);
    }
}

/// Mass, momentum and energy taken out of the simulation by deleted particles.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Removed {
    pub count: usize,
    pub mass: f64,
    pub momentum: [f64; 3],
    pub energy: f64,
}

/// A run that cannot go on, or a setup that cannot start. The state is left at the last
/// good step.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolverError {
    #[error("solver option `{key}` = {value}: {why}")]
    BadOption {
        key: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("setup: {0}")]
    BadSetup(String),
    #[error("material {index}: {source}")]
    Material {
        index: usize,
        #[source]
        source: MaterialError,
    },
    #[error("time step {dt:e} s exceeds the stability limit {limit:e} s (CFL number 1)")]
    TimeStepTooLarge { dt: f64, limit: f64 },
    #[error("numerical instability at step {step}: particle {particle} (id {id}) has a non-finite {quantity}")]
    NonFinite {
        step: u64,
        particle: usize,
        id: u64,
        quantity: &'static str,
    },
    #[error("numerical instability at step {step}: particle {particle} (id {id}) moves at {speed:.4e} m/s, above {limit:.4e} m/s ({factor} × its P-wave speed)")]
    TooFast {
        step: u64,
        particle: usize,
        id: u64,
        speed: f64,
        limit: f64,
        factor: f64,
    },
    #[error("numerical instability at step {step}: energy balance error {error:.3e} exceeds {limit:.3e}")]
    EnergyDrift { step: u64, error: f64, limit: f64 },
    #[error("numerical instability at step {step}: particle {particle} (id {id}) overlaps no other box any more (a hole)")]
    Isolated { step: u64, particle: usize, id: u64 },
    #[error("numerical instability at step {step}: particle {particle} (id {id}) crossed symmetry plane {plane}")]
    CrossedPlane {
        step: u64,
        particle: usize,
        id: u64,
        plane: usize,
    },
    #[error("neighbour search after step {step}: {source}")]
    Neighbours {
        step: u64,
        #[source]
        source: neighbours::NeighbourError,
    },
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

/// Deterministic sum: fixed chunks in parallel, combined in order.
fn det_sum<F: Fn(usize) -> f64 + Sync>(n: usize, f: F) -> f64 {
    const CHUNK: usize = 4096;
    let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut s = 0.0;
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                s += f(i);
            }
            s
        })
        .collect();
    parts.iter().sum()
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn mat_vec(m: &Mat3, b: [f64; 3]) -> [f64; 3] {
    [dot(m[0], b), dot(m[1], b), dot(m[2], b)]
}

const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

/// Largest eigenvalue of a symmetric 3×3 matrix, by the trigonometric solution of the
/// characteristic cubic (Smith 1961): λ = q + 2p cos(φ/3), with q = tr/3,
/// p² = ‖A − qI‖²_F/6 and cos φ = det((A − qI)/p)/2.
fn largest_eigenvalue_sym3(a: &Mat3) -> f64 {
    let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let d = [a[0][0] - q, a[1][1] - q, a[2][2] - q];
    let p2 = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + 2.0 * off) / 6.0;
    if p2 <= 0.0 {
        return q;
    }
    let pp = p2.sqrt();
    let b: Mat3 = std::array::from_fn(|r| {
        std::array::from_fn(|c| (a[r][c] - if r == c { q } else { 0.0 }) / pp)
    });
    let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    let phi = (0.5 * det).clamp(-1.0, 1.0).acos() / 3.0;
    q + 2.0 * pp * phi.cos()
}

/// Inverse of a 3×3 matrix and a reciprocal condition estimate (Frobenius norms).
fn invert3(m: &Mat3) -> Option<(Mat3, f64)> {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    if !(det.is_finite() && det != 0.0) {
        return None;
    }
    let id = 1.0 / det;
    let inv = [
        [
            c00 * id,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * id,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * id,
        ],
        [
            c01 * id,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * id,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * id,
        ],
        [
            c02 * id,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * id,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * id,
        ],
    ];
    let fro = |a: &Mat3| a.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    Some((inv, 1.0 / (fro(m) * fro(&inv))))
}

/// Steps the energy books must have been non-zero before the balance check starts (the
/// work of a contact force is booked from the next step's velocities, so the first steps
/// of a run that starts at rest, or of a tool that touches late, are all lag).
const ENERGY_CHECK_AFTER: u64 = 50;

/// Below this reciprocal condition number of M_i the gradient falls back to G_i/V_i.
const MIN_RCOND: f64 = 1e-3;

impl Simulation {
    /// Validate a setup, compute the initial geometry and masses (m_i = ρ0 V_i with the
    /// exact partition volumes) and the first time step.
    pub fn new(setup: Setup) -> Result<Self, SolverError> {
        setup.options.validate()?;
        let n = setup.x.len();
        crate::cloud::validate(&setup.x, &setup.h)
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
            energies_live_since: None,
            ghosts: Ghosts::default(),
            on_plane: Vec::new(),
            h_build: Vec::new(),
            h_build3: Vec::new(),
            h0: Vec::new(),
            deformation: Vec::new(),
            cell_extent0: Vec::new(),
            profile: StepProfile::default(),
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

    /// Wall time per phase of the steps so far ([`crate::profile`]); it starts at zero for
    /// a simulation restored from a checkpoint.
    pub fn profile(&self) -> &StepProfile {
        &self.profile
    }

    /// Start the profile afresh.
    pub fn reset_profile(&mut self) {
        self.profile.reset();
    }

    /// Total momentum of the active particles (kg m/s).
    pub fn momentum(&self) -> [f64; 3] {
        let p = &self.particles;
        let mut out = [0.0; 3];
        for (a, o) in out.iter_mut().enumerate() {
            *o = det_sum(p.len(), |i| {
                if p.active[i] {
                    p.mass[i] * p.v[i][a]
                } else {
                    0.0
                }
            });
        }
        out
    }

    /// Σ ½ m v² over the active particles (J).
    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.particles;
        det_sum(p.len(), |i| {
            if p.active[i] {
                0.5 * p.mass[i] * dot(p.v[i], p.v[i])
            } else {
                0.0
            }
        })
    }

    fn particle_elastic_energy(&self, i: usize) -> f64 {
        let p = &self.particles;
        let c = &self.consts[p.material[i] as usize];
        let vol = p.mass[i] / p.rho[i];
        let s = &p.s[i];
        let ss = material::double_contraction(s, s);
        vol * (ss / (4.0 * c.shear) + p.pressure[i] * p.pressure[i] / (2.0 * c.bulk))
    }

    /// Stored elastic energy Σ V (s:s/(4G) + p²/(2K)) over the active particles (J).
    pub fn elastic_energy(&self) -> f64 {
        let p = &self.particles;
        det_sum(p.len(), |i| {
            if p.active[i] {
                self.particle_elastic_energy(i)
            } else {
                0.0
            }
        })
    }

    /// Largest stable step at Courant number `cfl` for the current state.
    pub fn stable_dt(&self, cfl: f64) -> f64 {
        let per = self.particle_dt();
        let mut dt = per.iter().cloned().fold(f64::INFINITY, f64::min) * cfl;
        if !dt.is_finite() {
            dt = 0.0;
        }
        dt
    }

    /// The particle that limits the time step and its (ℓ, λ, |v|), for diagnostics.
    pub fn dt_limiter(&self) -> Option<(usize, f64, f64, f64)> {
        let per = self.particle_dt();
        let (i, _) = per.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
        let (ell, lam) = self.particle_length_and_stiffening(i);
        let v = dot(self.particles.v[i], self.particles.v[i]).sqrt();
        Some((i, ell, lam, v))
    }

    fn particle_length_and_stiffening(&self, i: usize) -> (f64, f64) {
        let lam = self.correction[i]
            .iter()
            .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
            .fold(1.0, f64::max);
        (self.ell[i], lam)
    }

    /// k_i W_i (1/s²) of a particle in contact, and the damping ratio on that mass: the penalty spring k = α ρ0 c_p² ℓ (C1,
    /// ℓ = (m_i/ρ0)^{1/3}) acting on the contact point's velocity v_i + L_i o_i (C2). With
    /// L_i o = Σ_j (v_j − v_i) w_j, w_j = ½ β_ij·(C_iᵀo)/V_i (S2), that velocity is
    /// (1 − Σw) v_i + Σ w_j v_j, whose inverse effective mass is
    /// W = (1 − Σw)²/m_i + Σ w_j²/m_j: the arm spreads the spring over the stencil, and a
    /// one-sided surface stencil (C ≈ 2) makes it stiffer than the bare k/m_i.
    fn contact_stiffness_rate(&self, i: usize) -> (f64, f64) {
        let p = &self.particles;
        let consts = &self.consts[p.material[i] as usize];
        let modulus = consts.rho0 * consts.cp * consts.cp;
        let near = &self.near_contact[i];
        let k = near.alpha * modulus * (p.mass[i] / consts.rho0).cbrt();
        let o = near.arm;
        let corr = &self.correction[i];
        // corr holds C_i scaled by (m_i/ρ_i)/V_i with material_volume; L_i uses C_i/V_i
        let vol = if self.options.material_volume {
            p.mass[i] / p.rho[i]
        } else {
            self.geo.volume[i]
        };
        if !(vol > 0.0 && p.mass[i] > 0.0) {
            return (0.0, 0.0);
        }
        let q: [f64; 3] = std::array::from_fn(|c| {
            (corr[0][c] * o[0] + corr[1][c] * o[1] + corr[2][c] * o[2]) / vol
        });
        let n = p.len();
        let (mut sum_w, mut sum_w2m) = (0.0, 0.0);
        for e in self.nb.row(i) {
            let j = self.nb.index[e] as usize;
            if !self.ghosts.active[j] {
                continue;
            }
            let w = 0.5 * dot(self.beta[e], q);
            let mj = p.mass[self.ghosts.source(j, n)];
            sum_w += w;
            if mj > 0.0 {
                sum_w2m += w * w / mj;
            }
        }
        let w = (1.0 - sum_w).powi(2) / p.mass[i] + sum_w2m;
        // the damper c = 2ζ√(k m_i) (C1) on the mass 1/W: ζ_c = ζ √(m_i W)
        (k * w, near.zeta * (p.mass[i] * w).sqrt())
    }

    /// Per-particle stable step at Courant number 1 (∞ for inactive particles).
    fn particle_dt(&self) -> Vec<f64> {
        let p = &self.particles;
        let n = p.len();
        (0..n)
            .into_par_iter()
            .map(|i| {
                if !p.active[i] {
                    return f64::INFINITY;
                }
                let ell = self.ell[i];
                let c = self.consts[p.material[i] as usize].cp;
                // ℓ_i = 2V_i/Σ|β|. No extra factor for the corrected gradient's C_i: the
                // scheme was measured stable to C ≈ 1 with free surfaces and C_i up to ~6
                // (docs/solver-study.md §2)
                let dt = ell / (c + dot(p.v[i], p.v[i]).sqrt());
                if self.near_contact[i].alpha > 0.0 {
                    let (kw, zeta) = self.contact_stiffness_rate(i);
                    dt.min(contact_step(dt, kw, zeta))
                } else {
                    dt
                }
            })
            .collect()
    }

    /// Ghost images (S6) of the active particles within reach of the symmetry planes:
    /// per particle and axis, every plane of that axis within 4 h_max + 2 skin (a slab
    /// between two parallel planes needs its images across both), and every combination
    /// over the axes (edges and corners get their double and triple images). Images of
    /// images across two parallel planes (translations by twice the slab's thickness) are
    /// not made: they reach a real box only when the slab is thinner than h.
    /// The reach: an image k' overlaps a real box when d_k < h_i + h_k ≤ 2 h_max, and the
    /// geometry row of such an image (its Γ_k'i, hence β_ik') needs σ on its faces, i.e.
    /// every image overlapping it, out to d < 4 h_max; with less the real–image fluxes are
    /// not the mirror of each other and the energy books drift (measured).
    fn make_ghosts(&mut self) {
        let p = &self.particles;
        let g = &mut self.ghosts;
        g.src.clear();
        g.plane.clear();
        if self.planes.is_empty() {
            return;
        }
        let hmax = p.h.iter().cloned().fold(0.0, f64::max);
        let reach = 4.0 * hmax + 2.0 * self.skin;
        // per axis: "no reflection" followed by the planes within reach
        let mut near: [Vec<u8>; 3] = Default::default();
        for i in 0..p.len() {
            if !p.active[i] {
                continue;
            }
            for (a, list) in near.iter_mut().enumerate() {
                list.clear();
                list.push(NO_PLANE);
                list.extend(
                    self.planes
                        .iter()
                        .enumerate()
                        .filter(|(_, pl)| pl.axis == a && pl.distance(&p.x[i]) < reach)
                        .map(|(k, _)| k as u8),
                );
            }
            for &kx in &near[0] {
                for &ky in &near[1] {
                    for &kz in &near[2] {
                        if [kx, ky, kz] != [NO_PLANE; 3] {
                            g.src.push(i as u32);
                            g.plane.push([kx, ky, kz]);
                        }
                    }
                }
            }
        }
    }

    /// Keep only the images that matter (S6): those whose box (with the skin) overlaps a
    /// real box, and those overlapping such an image, whose boxes enter σ on its faces and
    /// so its Γ with the real particles. [`Self::make_ghosts`] takes the generous reach
    /// 4 h_max, which on a graded specimen is set by the coarsest hull; this prunes it to
    /// the two-hop neighbourhood with one extra neighbour search per rebuild.
    fn prune_ghosts(&mut self) -> Result<(), SolverError> {
        let n = self.particles.len();
        self.refresh_boxes();
        let g = &self.ghosts;
        let mut nb = Neighbours::default();
        neighbours::NeighbourSearch::new()
            .build_into(
                &self.boxes.lo,
                &self.boxes.hi,
                &g.active,
                self.skin,
                &mut nb,
            )
            .map_err(|source| SolverError::Neighbours {
                step: self.step,
                source,
            })?;
        let m = g.src.len();
        let hop1: Vec<bool> = (0..m)
            .map(|k| nb.row(n + k).any(|e| (nb.index[e] as usize) < n))
            .collect();
        let keep: Vec<bool> = (0..m)
            .map(|k| {
                hop1[k]
                    || nb.row(n + k).any(|e| {
                        let j = nb.index[e] as usize;
                        j >= n && hop1[j - n]
                    })
            })
            .collect();
        let g = &mut self.ghosts;
        let kept: Vec<usize> = (0..m).filter(|&k| keep[k]).collect();
        g.src = kept.iter().map(|&k| g.src[k]).collect();
        g.plane = kept.iter().map(|&k| g.plane[k]).collect();
        self.sync_ghosts();
        Ok(())
    }

    /// Copy the real particles into the extended arrays and place their ghosts.
    fn sync_ghosts(&mut self) {
        let p = &self.particles;
        let n = p.len();
        let g = &mut self.ghosts;
        let m = n + g.src.len();
        g.x.resize(m, [0.0; 3]);
        g.v.resize(m, [0.0; 3]);
        g.h.resize(m, 0.0);
        g.active.resize(m, false);
        g.x[..n].copy_from_slice(&p.x);
        g.v[..n].copy_from_slice(&p.v);
        g.h[..n].copy_from_slice(&p.h);
        g.active[..n].copy_from_slice(&p.active);
        let planes = &self.planes;
        let (src, plane) = (&g.src, &g.plane);
        g.x[n..]
            .par_iter_mut()
            .zip(g.v[n..].par_iter_mut())
            .zip(g.h[n..].par_iter_mut().zip(g.active[n..].par_iter_mut()))
            .enumerate()
            .for_each(|(k, ((x, v), (h, act)))| {
                let s = src[k] as usize;
                *x = p.x[s];
                *v = p.v[s];
                *h = p.h[s];
                *act = p.active[s];
                for a in 0..3 {
                    if plane[k][a] != NO_PLANE {
                        let pl = &planes[plane[k][a] as usize];
                        x[a] = 2.0 * pl.position - x[a];
                        v[a] = 2.0 * pl.velocity - v[a];
                    }
                }
            });
        if self.options.h_per_axis {
            // H1′: the real particles' axis half-widths from F; a reflection keeps them
            g.h3.resize(m, [0.0; 3]);
            let (h0, f) = (&self.h0, &self.deformation);
            g.h3[..n]
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, h3)| *h3 = axis_half_widths(h0[i], &f[i]));
            let (head, tail) = g.h3.split_at_mut(n);
            tail.par_iter_mut()
                .zip(src.par_iter())
                .for_each(|(h3, &s)| *h3 = head[s as usize]);
        }
    }

    /// The boxes of the extended arrays: cubes of half-width h, or with `h_per_axis` the
    /// per-axis half-widths (H1′).
    fn refresh_boxes(&mut self) {
        let g = &self.ghosts;
        if self.options.h_per_axis {
            self.boxes.update_axes(&g.x, &g.h3);
        } else {
            self.boxes.update(&g.x, &g.h);
        }
    }

    fn update_geometry(&mut self, force_rebuild: bool) -> Result<(), SolverError> {
        self.profile.enter(Phase::Ghosts);
        self.sync_ghosts();
        self.profile.switch(Phase::Neighbours);
        let m = self.ghosts.x.len();
        let per_axis = self.options.h_per_axis;
        let rebuild = force_rebuild
            || self.x_build.len() != m
            || self.h_build.len() != m
            || (per_axis && self.h_build3.len() != m)
            || {
                let lim = 0.5 * self.skin;
                let g = &self.ghosts;
                let hb3 = &self.h_build3;
                g.x.par_iter()
                    .zip(&self.x_build)
                    .zip(&g.active)
                    .zip(g.h.par_iter().zip(&self.h_build))
                    .enumerate()
                    .any(|(j, (((x, xb), &act), (h, hb)))| {
                        // a box face moves by the centre's motion plus the half-width's change
                        act && (0..3).any(|a| {
                            let dh = if per_axis {
                                (g.h3[j][a] - hb3[j][a]).abs()
                            } else {
                                (h - hb).abs()
                            };
                            (x[a] - xb[a]).abs() + dh > lim
                        })
                    })
            };
        if rebuild {
            self.profile.switch(Phase::Ghosts);
            self.make_ghosts();
            self.sync_ghosts();
            if !self.ghosts.src.is_empty() {
                if let Err(e) = self.prune_ghosts() {
                    self.profile.exit();
                    return Err(e);
                }
            }
            self.profile.switch(Phase::Neighbours);
            self.refresh_boxes();
            let g = &self.ghosts;
            let built = neighbours::NeighbourSearch::new().build_into(
                &self.boxes.lo,
                &self.boxes.hi,
                &g.active,
                self.skin,
                &mut self.nb,
            );
            match built {
                Ok(()) => {}
                Err(source) => {
                    self.profile.exit();
                    return Err(SolverError::Neighbours {
                        step: self.step,
                        source,
                    });
                }
            }
            self.x_build.clone_from(&g.x);
            self.h_build.clone_from(&g.h);
            self.h_build3.clone_from(&g.h3);
            self.neighbour_builds += 1;
            self.profile.switch(Phase::Geometry);
        } else {
            self.profile.switch(Phase::Geometry);
            self.refresh_boxes();
        }
        let p = &self.particles;
        let g = &self.ghosts;
        geometry::compute_into(&mut self.geo, &self.boxes, &g.x, &g.active, &self.nb);
        let (nb, geo) = (&self.nb, &self.geo);
        self.beta.resize(nb.index.len(), [0.0; 3]);
        self.beta
            .par_iter_mut()
            .enumerate()
            .for_each(|(e, b)| *b = geo.beta(nb, e));
        let beta = &self.beta;
        self.ell.resize(p.len(), 0.0);
        self.ell.par_iter_mut().enumerate().for_each(|(i, l)| {
            let mut sb = dot(geo.boundary[i], geo.boundary[i]).sqrt();
            for e in nb.row(i) {
                sb += dot(beta[e], beta[e]).sqrt();
            }
            *l = if sb > 0.0 {
                2.0 * geo.volume[i] / sb
            } else {
                f64::INFINITY
            };
        });
        self.profile.exit();
        Ok(())
    }

    /// Whether the deformation gradients F_i are carried: for the boxes that follow the
    /// stretch (H1) or for the contact cells (C1″).
    fn tracks_deformation(&self) -> bool {
        self.options.h_follows_stretch || self.carries_cell()
    }

    /// Whether the contact uses the carried material cells (C1″): tools and
    /// `contact_surface = material`.
    fn carries_cell(&self) -> bool {
        !self.tools.is_empty() && self.options.contact_surface == ContactSurface::Material
    }

    /// The stencil's cell half-extents (C1′, [`cell_half_extents`]) of every active particle.
    fn stencil_half_extents(&self) -> Vec<[f64; 3]> {
        let p = &self.particles;
        let (xe, ae) = (&self.ghosts.x, &self.ghosts.active);
        (0..p.len())
            .into_par_iter()
            .map(|i| {
                if p.active[i] {
                    cell_half_extents(i, &p.x, p.h[i], &self.nb, &self.beta, xe, ae)
                } else {
                    [0.0; 3]
                }
            })
            .collect()
    }

    /// H1: F_i ← (I − ½ΔtL_i)⁻¹(I + ½ΔtL_i)F_i (midpoint rule for Ḟ = LF, second order, and
    /// det F follows the continuity equation S3 to second order). Fixed particles keep F = I.
    fn advance_deformation(&mut self, dt: f64) {
        let l = &self.velocity_gradient;
        let p = &self.particles;
        self.deformation
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, f)| {
                if !p.active[i] || p.kind[i] == Kind::Fixed {
                    return;
                }
                let li = &l[i];
                let half: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|b| 0.5 * dt * li[a][b]));
                let plus: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|b| IDENTITY[a][b] + half[a][b]));
                let minus: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|b| IDENTITY[a][b] - half[a][b]));
                // the midpoint step, or the explicit one if I − ½ΔtL is singular
                let step = match invert3(&minus) {
                    Some((inv, _)) => mat_mul(&inv, &plus),
                    None => std::array::from_fn(|a| {
                        std::array::from_fn(|b| IDENTITY[a][b] + 2.0 * half[a][b])
                    }),
                };
                *f = mat_mul(&step, f);
            });
    }

    /// H1: h_i = h_i⁰·λ_max(F_i) with λ_max² the largest eigenvalue of FᵀF (F from
    /// [`Self::advance_deformation`]). The new half-widths take effect at the next geometry
    /// update, so each step's forces and strain rates use one and the same geometry (S1–S2
    /// stay work-conjugate). Fixed particles keep their boxes.
    fn follow_stretch(&mut self) {
        let p = &mut self.particles;
        let h0 = &self.h0;
        let per_axis = self.options.h_per_axis;
        let (active, kind) = (&p.active, &p.kind);
        self.deformation
            .par_iter()
            .zip(p.h.par_iter_mut())
            .enumerate()
            .for_each(|(i, (f, h))| {
                if !active[i] || kind[i] == Kind::Fixed {
                    return;
                }
                let c: Mat3 = std::array::from_fn(|a| {
                    std::array::from_fn(|b| (0..3).map(|k| f[k][a] * f[k][b]).sum())
                });
                let stretch = if per_axis {
                    // H1′: the scalar reports the largest axis half-width
                    let s3 = axis_half_widths(1.0, f);
                    s3[0].max(s3[1]).max(s3[2])
                } else {
                    largest_eigenvalue_sym3(&c).max(0.0).sqrt()
                };
                if stretch.is_finite() && stretch > 0.0 {
                    *h = h0[i] * stretch;
                }
            });
    }

    /// L_i from the current velocities and geometry (S2).
    fn compute_velocity_gradient(&mut self) {
        let p = &self.particles;
        let nb = &self.nb;
        let geo = &self.geo;
        let beta = &self.beta;
        let corrected = self.options.corrected_gradient;
        let max_corr = self.options.max_correction;
        let (xe, ve, ae) = (&self.ghosts.x, &self.ghosts.v, &self.ghosts.active);
        let material_volume = self.options.material_volume;
        let h3 = &self.ghosts.h3;
        let per_axis = self.options.h_per_axis;
        // the re-measured cell half-extents are read only by the contact (C1′)
        let stencil_cell =
            !self.tools.is_empty() && self.options.contact_surface == ContactSurface::Stencil;
        self.velocity_gradient
            .par_iter_mut()
            .zip(self.correction.par_iter_mut())
            .zip(self.surface_offset.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((l, corr), off))| {
                *l = [[0.0; 3]; 3];
                *corr = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
                *off = [0.0; 3];
                if !p.active[i] {
                    return;
                }
                let mut g = [[0.0; 3]; 3];
                let mut m = [[0.0; 3]; 3];
                for e in nb.row(i) {
                    let j = nb.index[e] as usize;
                    if !ae[j] {
                        continue;
                    }
                    let b = beta[e];
                    for a in 0..3 {
                        let dv = 0.5 * (ve[j][a] - p.v[i][a]);
                        let dx = 0.5 * (xe[j][a] - p.x[i][a]);
                        for c in 0..3 {
                            g[a][c] += dv * b[c];
                            m[a][c] += dx * b[c];
                        }
                    }
                }
                let vol = geo.volume[i];
                if stencil_cell && geo.exposed_area[i] > 0.0 {
                    *off = cell_half_extents(i, &p.x, p.h[i], nb, beta, xe, ae);
                }
                let inv = if corrected {
                    invert3(&m)
                        .filter(|(_, rc)| *rc > MIN_RCOND)
                        .map(|(inv, _)| inv)
                } else {
                    None
                };
                // C_i = V_i M_i⁻ᵀ, blended toward I where its norm exceeds λ_max (one-sided
                // stencils): C' = I + θ(C − I) keeps ‖C'‖∞ ≤ λ_max. Any C_i keeps the scheme
                // energy-conjugate as long as L_i = G_i C_iᵀ/V_i and the force (S1) use the same.
                // With per-axis boxes the norm is taken of C̃ = H C H⁻¹, H = diag(h_ia): under
                // a stretch diag(λ) the lattice's C_ab scales by λ_b/λ_a and C̃ stays the
                // same, so the blending does not switch on with the boxes' aspect ratio (it
                // did at an aspect of ≈ 4 in the homogeneous-tension block and broke its
                // homogeneity). Blending C̃ and blending C are the same operation.
                if let Some(mi) = inv {
                    let mut c: Mat3 =
                        std::array::from_fn(|a| std::array::from_fn(|b| vol * mi[b][a]));
                    let ct: Mat3 = if per_axis {
                        let hh = h3[i];
                        std::array::from_fn(|a| std::array::from_fn(|b| c[a][b] * hh[a] / hh[b]))
                    } else {
                        c
                    };
                    let norm = ct
                        .iter()
                        .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
                        .fold(0.0, f64::max);
                    if norm > max_corr {
                        let dev = ct
                            .iter()
                            .enumerate()
                            .map(|(a, r)| {
                                r.iter()
                                    .enumerate()
                                    .map(|(b, v)| (v - if a == b { 1.0 } else { 0.0 }).abs())
                                    .sum::<f64>()
                            })
                            .fold(0.0, f64::max);
                        let theta = if dev > 0.0 {
                            ((max_corr - 1.0) / dev).min(1.0)
                        } else {
                            1.0
                        };
                        for (a, row) in c.iter_mut().enumerate() {
                            for (b, v) in row.iter_mut().enumerate() {
                                let id = if a == b { 1.0 } else { 0.0 };
                                *v = id + theta * (*v - id);
                            }
                        }
                    }
                    *corr = c;
                }
                // L = G Cᵀ / V (= G M⁻¹ when unblended, G/V when C = I)
                if vol > 0.0 {
                    for a in 0..3 {
                        for b in 0..3 {
                            l[a][b] = (g[a][0] * corr[b][0]
                                + g[a][1] * corr[b][1]
                                + g[a][2] * corr[b][2])
                                / vol;
                        }
                    }
                    // S2′: the force's C_i on the material volume m_i/ρ_i, L_i unchanged
                    if material_volume {
                        let w = p.mass[i] / p.rho[i] / vol;
                        for v in corr.iter_mut().flatten() {
                            *v *= w;
                        }
                    }
                }
            });
    }

    /// Internal + dissipative + contact forces (N) per particle, and the powers
    /// (dissipated, external work rate of prescribed-velocity particles).
    fn forces(&mut self) -> (Vec<[f64; 3]>, f64, f64, f64) {
        self.profile.enter(Phase::Contact);
        self.contact();
        self.profile.exit();
        let p = &self.particles;
        let nb = &self.nb;
        let geo = &self.geo;
        let beta = &self.beta;
        let l = &self.velocity_gradient;
        let opts = self.options;
        let consts = &self.consts;
        let corr = &self.correction;
        let n = p.len();
        let gh = &self.ghosts;
        let (xe, ve, ae) = (&gh.x, &gh.v, &gh.active);
        let planes = &self.planes;
        // τ_i = σ_i C_i (S1); a ghost carries R τ R of its source (S6)
        let mut tau: Vec<Mat3> = (0..n)
            .into_par_iter()
            .map(|i| {
                let s = p.stress(i);
                let sm = material::sym6_to_mat3(&s);
                let c = &corr[i];
                std::array::from_fn(|a| {
                    std::array::from_fn(|b| {
                        sm[a][0] * c[0][b] + sm[a][1] * c[1][b] + sm[a][2] * c[2][b]
                    })
                })
            })
            .collect();
        gh.extend_reflected(n, &mut tau);
        let tau = &tau;
        // C2: a contact force F at the offset r from the centre does the work
        // F·(v_i + L_i r) = F·v_i + P_i : G_i with P_i = (F ⊗ r) C_i/V_i (L_i = G_i C_iᵀ/V_i),
        // which is the flux of S1 with −P_i added to τ_i: the pair force ½(τ^c_i + τ^c_j)·β_ij,
        // τ^c = −P. Kept apart from τ for the books (it is the tools' work).
        let tau_c: Option<Vec<Mat3>> = if opts.balanced_contact && !self.tools.is_empty() {
            let moment = &self.contact_moment;
            let mut tc: Vec<Mat3> = (0..n)
                .into_par_iter()
                .map(|i| {
                    let q = &moment[i];
                    if !p.active[i] || q.iter().flatten().all(|&v| v == 0.0) {
                        return [[0.0; 3]; 3];
                    }
                    // the gradient's operator C_i/V_i: with S2′ the stored C_i carries W_i/V_i
                    let vol = if opts.material_volume {
                        p.mass[i] / p.rho[i]
                    } else {
                        geo.volume[i]
                    };
                    let c = &corr[i];
                    std::array::from_fn(|a| {
                        std::array::from_fn(|b| {
                            -(q[a][0] * c[0][b] + q[a][1] * c[1][b] + q[a][2] * c[2][b]) / vol
                        })
                    })
                })
                .collect();
            gh.extend_reflected(n, &mut tc);
            Some(tc)
        } else {
            None
        };
        let tau_c = tau_c.as_deref();
        let zero_mat = [[0.0; 3]; 3];
        let is_zero = |m: &Mat3| m.iter().flatten().all(|&v| v == 0.0);
        // per particle: (internal+diss+balanced-contact force, dissipative force, power of
        // moving planes, balanced-contact force)
        type PerParticle = ([f64; 3], [f64; 3], f64, [f64; 3]);
        let mut fint: Vec<PerParticle> = vec![([0.0; 3], [0.0; 3], 0.0, [0.0; 3]); n];
        fint.par_iter_mut().enumerate().for_each(|(i, out)| {
            if !p.active[i] {
                return;
            }
            let ti = &tau[i];
            let tci = tau_c.map_or(&zero_mat, |t| &t[i]);
            let ci = &consts[p.material[i] as usize];
            let mut f = [0.0; 3];
            let mut fd = [0.0; 3];
            let mut fc = [0.0; 3];
            let mut plane_power = 0.0;
            for e in nb.row(i) {
                let j = nb.index[e] as usize;
                if !ae[j] {
                    continue;
                }
                let sj = gh.source(j, n);
                let b = beta[e];
                let bn = dot(b, b).sqrt();
                if bn == 0.0 {
                    continue;
                }
                let tj = &tau[j];
                let tbar: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|c| 0.5 * (ti[a][c] + tj[a][c])));
                let t = mat_vec(&tbar, b);
                if let Some(tc) = tau_c {
                    let tcj = &tc[j];
                    if !(is_zero(tci) && is_zero(tcj)) {
                        let cbar: Mat3 = std::array::from_fn(|a| {
                            std::array::from_fn(|c| 0.5 * (tci[a][c] + tcj[a][c]))
                        });
                        let tcb = mat_vec(&cbar, b);
                        for a in 0..3 {
                            fc[a] += tcb[a];
                        }
                    }
                }
                // velocity jump at the interface (S5)
                let mut dv = [
                    ve[j][0] - p.v[i][0],
                    ve[j][1] - p.v[i][1],
                    ve[j][2] - p.v[i][2],
                ];
                if opts.muscl {
                    let dx = [
                        xe[j][0] - p.x[i][0],
                        xe[j][1] - p.x[i][1],
                        xe[j][2] - p.x[i][2],
                    ];
                    let ri = mat_vec(&l[i], dx);
                    let rj = mat_vec(&gh.reflect(j, n, &l[sj]), dx);
                    let rec = [
                        dv[0] - 0.5 * (ri[0] + rj[0]),
                        dv[1] - 0.5 * (ri[1] + rj[1]),
                        dv[2] - 0.5 * (ri[2] + rj[2]),
                    ];
                    // limiter: the reconstructed jump keeps the sense of the raw jump and
                    // is no larger, so the dissipation never adds energy
                    // and only the part of the residual jump beyond κ times the jump the
                    // gradients explain is dissipated, so smooth fields are left alone
                    let d2 = dot(dv, dv);
                    let rd = dot(rec, dv);
                    let pred = [
                        0.5 * (ri[0] + rj[0]),
                        0.5 * (ri[1] + rj[1]),
                        0.5 * (ri[2] + rj[2]),
                    ];
                    let phi = if d2 > 0.0 && rd > 0.0 {
                        let excess =
                            dot(rec, rec).sqrt() - opts.smooth_threshold * dot(pred, pred).sqrt();
                        (excess / d2.sqrt()).clamp(0.0, (rd / d2).min(1.0))
                    } else {
                        0.0
                    };
                    dv = [phi * dv[0], phi * dv[1], phi * dv[2]];
                }
                let cj = &consts[p.material[sj] as usize];
                let rbar = 0.5 * (p.rho[i] + p.rho[sj]);
                let zp = opts.alpha_p * rbar * 0.5 * (ci.cp + cj.cp);
                let zs = opts.alpha_s * rbar * 0.5 * (ci.cs + cj.cs);
                let nh = [b[0] / bn, b[1] / bn, b[2] / bn];
                let dvn = dot(dv, nh);
                for a in 0..3 {
                    let d = 0.5 * bn * (zp * dvn * nh[a] + zs * (dv[a] - dvn * nh[a]));
                    f[a] += t[a] + d;
                    fd[a] += d;
                }
                // work of a moving plane (S6): with v_g = R v_k + 2U_g for the image g of
                // k, the stress power of the real half is −Σ_i V_i σ_i:L_i + Σ_{i,g} (τ_i β_ig)·U_g,
                // U_g = Σ over the reflected axes of the planes' velocities
                if j >= n {
                    let tib = mat_vec(ti, b);
                    for (a, &k) in gh.plane[j - n].iter().enumerate() {
                        if k != NO_PLANE {
                            plane_power += tib[a] * planes[k as usize].velocity;
                        }
                    }
                }
            }
            for a in 0..3 {
                f[a] += fc[a];
            }
            *out = (f, fd, plane_power, fc);
        });
        let cf = &self.contact_force;
        let diss = det_sum(n, |i| dot(fint[i].1, p.v[i]));
        let plane_power = det_sum(n, |i| fint[i].2);
        let groups = &self.groups;
        let presc = det_sum(n, |i| {
            if let (true, Kind::Prescribed(k)) = (p.active[i], p.kind[i]) {
                // the agent holding the masked components supplies −(internal + contact)
                // force along them
                let bc = &groups[k as usize];
                (0..3)
                    .filter(|&c| bc.mask[c])
                    .map(|c| -(fint[i].0[c] + cf[i][c]) * p.v[i][c])
                    .sum()
            } else {
                0.0
            }
        });
        let total: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                [
                    fint[i].0[0] + cf[i][0],
                    fint[i].0[1] + cf[i][1],
                    fint[i].0[2] + cf[i][2],
                ]
            })
            .collect();
        // the tools' power on the particles: F·v_i, plus the balanced part (C2)
        let contact_power = det_sum(n, |i| {
            if p.active[i] {
                dot(cf[i], p.v[i]) + dot(fint[i].3, p.v[i])
            } else {
                0.0
            }
        });
        (total, diss, presc + plane_power, contact_power)
    }

    /// Contact forces of the tools on the particles (C1, C1′) and their moments about the
    /// particle centres (for C2); the force of the particles on each tool.
    fn contact(&mut self) {
        if self.tools.is_empty() {
            self.contact_force
                .par_iter_mut()
                .for_each(|f| *f = [0.0; 3]);
            self.contact_moment
                .par_iter_mut()
                .for_each(|m| *m = [[0.0; 3]; 3]);
            self.near_contact
                .par_iter_mut()
                .for_each(|c| *c = contact::NearContact::default());
            self.tool_forces.clear();
            return;
        }
        let n = self.particles.len();
        // tools given after the start (e.g. from Python): the cells are measured now
        if self.carries_cell() && self.cell_extent0.len() != n {
            self.cell_extent0 = self.stencil_half_extents();
            if self.deformation.len() != n {
                self.deformation = vec![IDENTITY; n];
            }
        }
        let p = &self.particles;
        let consts = &self.consts;
        let surface = self.options.contact_surface;
        let offsets = &self.surface_offset;
        let (cell0, deformation) = (&self.cell_extent0, &self.deformation);
        // the contact point's offset from the centre, given the unit normal n from the tool
        // through the centre
        let offset = |i: usize, n: [f64; 3]| match surface {
            // the box face, h_i back along n (C1)
            ContactSurface::Box => ([-p.h[i] * n[0], -p.h[i] * n[1], -p.h[i] * n[2]], p.h[i]),
            // the support of the stencil's cell of half-extents d_a along n (C1′)
            ContactSurface::Stencil => {
                let e = offsets[i];
                let d =
                    ((e[0] * n[0]).powi(2) + (e[1] * n[1]).powi(2) + (e[2] * n[2]).powi(2)).sqrt();
                ([-d * n[0], -d * n[1], -d * n[2]], d)
            }
            // C1″: the point of the carried cell S = F diag(d⁰) whose outward normal is −n,
            // o = −S Sᵀn/|Sᵀn|, and the support function |Sᵀn| = −n·o; an arm longer than
            // the particle's box half-width is shortened to it (a cell stretched beyond the
            // box would reach for the tool outside the particle's volume, and its C2
            // moment grows with the arm: the seed case blew up at 0.36 mm of slide with
            // α = 4 without this; with a zero arm instead, at 0.4 mm with α = 2)
            ContactSurface::Material => {
                let o = cell_support_point(&deformation[i], &cell0[i], n);
                let len = dot(o, o).sqrt();
                let o = if len > p.h[i] {
                    let f = p.h[i] / len;
                    [o[0] * f, o[1] * f, o[2] * f]
                } else {
                    o
                };
                (o, -dot(n, o))
            }
        };
        // a bound on |o| for the broad phase
        let reach: Vec<f64> = match surface {
            ContactSurface::Material => (0..p.len())
                .into_par_iter()
                .map(|i| {
                    let (f, e) = (&deformation[i], &cell0[i]);
                    (0..3)
                        .map(|a| (0..3).map(|b| (f[a][b] * e[b]).powi(2)).sum::<f64>())
                        .sum::<f64>()
                        .sqrt()
                        .min(p.h[i])
                })
                .collect(),
            _ => p.h.clone(),
        };
        let balanced = self.options.balanced_contact;
        let lgrad = &self.velocity_gradient;
        // the contact point's velocity v_i + L_i r (C2: the velocity the force's power is
        // taken with, so that the damping dissipates)
        let point_velocity = |i: usize, r: [f64; 3]| {
            if balanced {
                let lr = mat_vec(&lgrad[i], r);
                [p.v[i][0] + lr[0], p.v[i][1] + lr[1], p.v[i][2] + lr[2]]
            } else {
                p.v[i]
            }
        };
        self.tool_forces = contact::tool_forces(
            &self.tools,
            &p.x,
            &point_velocity,
            &reach,
            &offset,
            &p.mass,
            &p.active,
            // the cells of C1″ tile the body: a tool reaches a buried cell only through the
            // cells above it, so every particle is a candidate and none enters the contact
            // with a finite penetration when it becomes exposed (the box faces of C1 and
            // the stencil's cells of C1′ reach past the surface layer: exposed ones only)
            (surface != ContactSurface::Material).then_some(&self.geo.exposed_area[..]),
            &consts
                .iter()
                .map(|c| c.rho0 * c.cp * c.cp)
                .collect::<Vec<_>>(),
            &consts.iter().map(|c| c.rho0).collect::<Vec<_>>(),
            &p.material,
            &mut self.contact_force,
            &mut self.contact_moment,
            &mut self.near_contact,
        );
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

    /// S6′: particles that reach a symmetry plane in the drift (0 ≥ signed distance >
    /// −h_i/2) are put on it and join the on-plane set: position on the plane, normal
    /// velocity held at the plane's speed from then on (a material point on a mirror plane
    /// stays on it; a particle left to cross it met its own image). The normal kinetic
    /// energy relative to the plane, Σ ½m(v_n − u)², is returned to be booked as dissipated
    /// (the inelastic capture), `None` if nobody was captured. Farther crossings are left to
    /// the `CrossedPlane` check.
    fn capture_at_planes(&mut self) -> Option<f64> {
        if self.planes.is_empty() {
            return None;
        }
        let p = &self.particles;
        // `on_plane` is kept sorted: those already held sit at distance 0 every step
        let held = &self.on_plane;
        let caught: Vec<(u32, u8)> = (0..p.len())
            .into_par_iter()
            .flat_map_iter(|i| {
                self.planes.iter().enumerate().filter_map(move |(k, pl)| {
                    let d = pl.distance(&p.x[i]);
                    let c = (i as u32, k as u8);
                    (p.active[i]
                        && p.kind[i] != Kind::Fixed
                        && d <= 0.0
                        && d > -0.5 * p.h[i]
                        && held.binary_search(&c).is_err())
                    .then_some(c)
                })
            })
            .collect();
        if caught.is_empty() {
            return None;
        }
        let mut loss = 0.0;
        for &(i, k) in &caught {
            let pl = self.planes[k as usize];
            let p = &mut self.particles;
            let (i, a) = (i as usize, pl.axis);
            let dv = p.v[i][a] - pl.velocity;
            loss += 0.5 * p.mass[i] * dv * dv;
            p.x[i][a] = pl.position;
            p.v[i][a] = pl.velocity;
        }
        self.on_plane.extend(caught);
        self.on_plane.sort_unstable();
        Some(loss)
    }

    /// The work done by changing a held velocity between steps (J): a caller may change a
    /// group's values or a plane's speed between steps (a ramp, a constant true strain
    /// rate); imposing the new value changes the kinetic energy by Σ ½m(u² − v²) over the
    /// held components, which the boundary supplies. Zero when nothing changed (the held
    /// components already carry their values from the end of the previous step).
    fn held_velocity_change_work(&self) -> f64 {
        let p = &self.particles;
        let groups = &self.groups;
        let mut work = det_sum(p.len(), |i| {
            let held = |c: usize, u: f64| 0.5 * p.mass[i] * (u * u - p.v[i][c] * p.v[i][c]);
            match (p.active[i], p.kind[i]) {
                (true, Kind::Prescribed(k)) => {
                    let bc = &groups[k as usize];
                    (0..3)
                        .filter(|&c| bc.mask[c])
                        .map(|c| held(c, bc.velocity[c]))
                        .sum()
                }
                (true, Kind::Fixed) => (0..3).map(|c| held(c, 0.0)).sum(),
                _ => 0.0,
            }
        });
        for &(i, k) in &self.on_plane {
            let (i, pl) = (i as usize, &self.planes[k as usize]);
            if p.active[i] {
                let v = p.v[i][pl.axis];
                work += 0.5 * p.mass[i] * (pl.velocity * pl.velocity - v * v);
            }
        }
        work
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

    /// S3–S4 and damage: density, pressure, deviator, radial return. Returns the plastic
    /// work of the step (J) and the particles that fail.
    fn update_stress(&mut self, dt: f64) -> (f64, Vec<usize>) {
        let materials = &self.materials;
        let consts = &self.consts;
        let l = &self.velocity_gradient;
        let deletion = self.options.damage_deletion;
        let p = &mut self.particles;
        let n = p.len();
        let mut plastic = vec![0.0; n];
        let mut fails = vec![false; n];
        let mat = &p.material;
        let act = &p.active;
        let vgeo = &self.geo.volume;
        let material_volume = self.options.material_volume;
        let mass = &p.mass;
        p.rho
            .par_iter_mut()
            .zip(p.pressure.par_iter_mut())
            .zip(p.s.par_iter_mut())
            .zip(p.eps_p.par_iter_mut())
            .zip(p.eps_dot_p.par_iter_mut())
            .zip(p.damage.par_iter_mut().zip(p.temperature.par_iter_mut()))
            .zip(plastic.par_iter_mut().zip(fails.par_iter_mut()))
            .enumerate()
            .for_each(
                |(i, ((((((rho, pr), s), ep), edp), (dmg, temp)), (wp, fail)))| {
                    if !act[i] {
                        return;
                    }
                    let m = &materials[mat[i] as usize];
                    let c = &consts[mat[i] as usize];
                    let (d, _w) = strain_rate_and_spin(&l[i]);
                    let trd = d[0] + d[1] + d[2];
                    // S3: continuity and EOS
                    *rho *= (-dt * trd).exp();
                    *pr = c.bulk * (*rho / c.rho0 - 1.0);
                    // S4: objective elastic trial, then the return to the JC surface
                    let trial = hughes_winget_update(s, &l[i], dt, c.shear);
                    // at the start-of-step temperature (T_room, i.e. T* = 0, without heating)
                    let r = m.radial_return(&trial, *ep, dt, *temp);
                    *s = r.deviator;
                    *ep += r.delta_eps_p;
                    *edp = if dt > 0.0 { r.delta_eps_p / dt } else { 0.0 };
                    if r.delta_eps_p > 0.0 {
                        // the volume of the discrete stress power Σ_i V_i σ_i:L_i: S1–S2 are
                        // conjugate with the geometric V_i (with `material_volume`, S2′, with
                        // m_i/ρ_i); the two part where fixed boxes stretch, e.g. 1.3 % of the
                        // work at ε_p = 0.2 on a 6³ cube
                        let vol = if material_volume {
                            mass[i] / *rho
                        } else {
                            vgeo[i]
                        };
                        *wp = vol * r.yield_stress * r.delta_eps_p;
                        // (without a damage model nothing is evaluated: "damage off" is free)
                        if let Some(dd) = m.step_damage(*pr, s, r.delta_eps_p, *edp, *temp) {
                            *dmg += dd;
                        }
                        // T1: adiabatic heating by the plastic work of the step
                        if let Some(heat) = &m.heating {
                            *temp += heat.temperature_rise(r.yield_stress, r.delta_eps_p, *rho);
                        }
                    }
                    *fail = deletion && *dmg >= 1.0;
                },
            );
        let work = plastic.iter().sum();
        let failed = (0..n).filter(|&i| fails[i]).collect();
        (work, failed)
    }

    fn delete(&mut self, failed: &[usize]) {
        for &i in failed {
            let e_kin =
                0.5 * self.particles.mass[i] * dot(self.particles.v[i], self.particles.v[i]);
            let e_el = self.particle_elastic_energy(i);
            let p = &mut self.particles;
            p.active[i] = false;
            self.removed.count += 1;
            self.removed.mass += p.mass[i];
            for a in 0..3 {
                self.removed.momentum[a] += p.mass[i] * p.v[i][a];
            }
            self.removed.energy += e_kin + e_el;
            self.energies.removed += e_kin + e_el;
        }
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
        if !failed.is_empty() {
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

    fn check(&self, step: u64) -> Result<(), SolverError> {
        let p = &self.particles;
        let factor = self.options.max_speed_factor;
        // quantities in the order a blow-up spreads (a bad velocity moves its own particle
        // first, then poisons its neighbours' forces), so the error names the source
        type Probe<'a> = (&'static str, Box<dyn Fn(usize) -> bool + Sync + 'a>);
        let probes: [Probe; 6] = [
            (
                "position",
                Box::new(|i| p.x[i].iter().any(|c| !c.is_finite())),
            ),
            (
                "velocity",
                Box::new(|i| p.v[i].iter().any(|c| !c.is_finite())),
            ),
            (
                "deviatoric stress",
                Box::new(|i| p.s[i].iter().any(|c| !c.is_finite())),
            ),
            ("pressure", Box::new(|i| !p.pressure[i].is_finite())),
            ("density", Box::new(|i| !p.rho[i].is_finite())),
            ("plastic strain", Box::new(|i| !p.eps_p[i].is_finite())),
        ];
        for (quantity, bad) in &probes {
            if let Some(i) = (0..p.len())
                .into_par_iter()
                .find_first(|&i| p.active[i] && bad(i))
            {
                return Err(SolverError::NonFinite {
                    step,
                    particle: i,
                    id: p.id[i],
                    quantity,
                });
            }
        }
        let fast = (0..p.len()).into_par_iter().find_first(|&i| {
            p.active[i] && {
                let c = self.consts[p.material[i] as usize].cp;
                dot(p.v[i], p.v[i]).sqrt() > factor * c
            }
        });
        if let Some(i) = fast {
            let c = self.consts[p.material[i] as usize].cp;
            return Err(SolverError::TooFast {
                step,
                particle: i,
                id: p.id[i],
                speed: dot(p.v[i], p.v[i]).sqrt(),
                limit: factor * c,
                factor,
            });
        }
        let isolated = (0..p.len()).into_par_iter().find_first(|&i| {
            p.active[i]
                && self.had_neighbours[i]
                && !self
                    .nb
                    .row(i)
                    .any(|e| self.beta[e].iter().any(|&b| b != 0.0))
        });
        if let Some(i) = isolated {
            return Err(SolverError::Isolated {
                step,
                particle: i,
                id: p.id[i],
            });
        }
        for (k, pl) in self.planes.iter().enumerate() {
            let crossed = (0..p.len())
                .into_par_iter()
                .find_first(|&i| p.active[i] && pl.distance(&p.x[i]) < -1e-3 * p.h[i]);
            if let Some(i) = crossed {
                return Err(SolverError::CrossedPlane {
                    step,
                    particle: i,
                    id: p.id[i],
                    plane: k,
                });
            }
        }
        let lim = self.options.energy_error_limit;
        // the books need a few steps to mean anything when everything starts at rest
        let live = self
            .energies_live_since
            .is_some_and(|s| step > s + ENERGY_CHECK_AFTER);
        if lim > 0.0 && live {
            let err = self.energies.relative_error();
            if err > lim {
                return Err(SolverError::EnergyDrift {
                    step,
                    error: err,
                    limit: lim,
                });
            }
        }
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

#[cfg(test)]
mod stretch_tests {
    use super::*;

    #[test]
    fn largest_eigenvalue_of_symmetric_matrices() {
        // diagonal, repeated, and a rotated diag(4, 1, 0.25): R diag Rᵀ with R a rotation
        // about (1, 1, 1)/√3 by 0.7 rad (Rodrigues), checked against the known spectrum
        assert_eq!(largest_eigenvalue_sym3(&IDENTITY), 1.0);
        let d = [[0.25, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 1.0]];
        assert!((largest_eigenvalue_sym3(&d) - 4.0).abs() < 1e-14);
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let k = [1.0 / 3f64.sqrt(); 3];
        let kx: Mat3 = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
        let r: Mat3 = std::array::from_fn(|a| {
            std::array::from_fn(|b| IDENTITY[a][b] * c + s * kx[a][b] + (1.0 - c) * k[a] * k[b])
        });
        let lam = [[4.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.25]];
        let rt: Mat3 = std::array::from_fn(|a| std::array::from_fn(|b| r[b][a]));
        let m = mat_mul(&mat_mul(&r, &lam), &rt);
        assert!((largest_eigenvalue_sym3(&m) - 4.0).abs() < 1e-13);
    }

    #[test]
    fn h_follows_a_homogeneous_stretch() {
        // a 6³ lattice whose velocities are held at v_i = (0, 0, ε̇ z_i⁰): the motion is
        // z = z⁰(1 + ε̇t), so F = diag(1, 1, 1 + ε̇t) and h_i = h⁰(1 + ε̇t) exactly; the
        // interior particles' L is exact (patch test), and the midpoint rule is second
        // order: checked on h/h⁰ − 1 to 1e-3. Off: h stays as given.
        let dx = 1e-4;
        let m_side = 6;
        let mut x = Vec::new();
        for k in 0..m_side {
            for j in 0..m_side {
                for i in 0..m_side {
                    x.push([
                        (i as f64 + 0.5) * dx,
                        (j as f64 + 0.5) * dx,
                        (k as f64 + 0.5) * dx,
                    ]);
                }
            }
        }
        let n = x.len();
        let rate = 1e4;
        let mut m = Material::copper_seed();
        m.strength.a = 1e12;
        m.damage = None;
        let run = |on: bool| {
            let setup = Setup {
                h: vec![0.75 * dx; n],
                v: x.iter().map(|p| [0.0, 0.0, rate * p[2]]).collect(),
                material: vec![0; n],
                kind: (0..n).map(|i| Kind::Prescribed(i as u16)).collect(),
                groups: x
                    .iter()
                    .map(|p| VelocityBc::all([0.0, 0.0, rate * p[2]]))
                    .collect(),
                materials: vec![m],
                x: x.clone(),
                options: SolverOptions {
                    h_follows_stretch: on,
                    h_tiebreak: 0.0,
                    ..Default::default()
                },
                ..Default::default()
            };
            let mut sim = Simulation::new(setup).unwrap();
            for _ in 0..50 {
                sim.step().unwrap();
            }
            sim
        };
        let sim = run(true);
        let want = rate * sim.time;
        let mut checked = 0;
        for i in 0..n {
            if sim.geometry().exposed_area[i] > 0.0 {
                continue;
            }
            let got = sim.particles.h[i] / (0.75 * dx) - 1.0;
            assert!(
                (got - want).abs() <= 1e-3 * want,
                "particle {i}: h/h0 - 1 = {got:e}, want {want:e}"
            );
            checked += 1;
        }
        assert_eq!(checked, 64);
        let off = run(false);
        assert!(off.particles.h.iter().all(|&h| h == 0.75 * dx));
    }
}

#[cfg(test)]
mod contact_cell_tests {
    use super::*;

    /// C1″: the returned offset is the point of the ellipsoid S = F diag(d⁰) whose outward
    /// normal is −n, checked against the ellipsoid's own definition (|S⁻¹o| = 1, normal
    /// S⁻ᵀS⁻¹o ∥ −n), its support function |Sᵀn| = −n·o, and on a lattice cell (F = I)
    /// the half-extent along an axis.
    #[test]
    fn the_cell_support_point_lies_on_the_cell_and_faces_the_tool() {
        let d0 = [0.5, 0.3, 0.2];
        let o = cell_support_point(&IDENTITY, &d0, [0.0, 0.0, 1.0]);
        assert!(o[0].abs() < 1e-15 && o[1].abs() < 1e-15 && (o[2] + 0.2).abs() < 1e-15);
        let f: Mat3 = [[1.3, 0.4, -0.1], [0.05, 0.8, 0.3], [-0.2, 0.1, 1.1]];
        let s: Mat3 = std::array::from_fn(|a| std::array::from_fn(|b| f[a][b] * d0[b]));
        let (s_inv, _) = invert3(&s).unwrap();
        for n in [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.48, -0.6, 0.64]] {
            let o = cell_support_point(&f, &d0, n);
            let u = mat_vec(&s_inv, o);
            assert!((dot(u, u) - 1.0).abs() < 1e-12, "|S⁻¹o|² = {}", dot(u, u));
            // the outward normal at o, S⁻ᵀ u, is antiparallel to n
            let normal: [f64; 3] =
                std::array::from_fn(|b| (0..3).map(|a| s_inv[a][b] * u[a]).sum());
            let len = dot(normal, normal).sqrt();
            assert!((dot(normal, n) / len + 1.0).abs() < 1e-12);
            let stn: [f64; 3] = std::array::from_fn(|b| (0..3).map(|a| s[a][b] * n[a]).sum());
            assert!((-dot(n, o) - dot(stn, stn).sqrt()).abs() < 1e-14);
        }
    }

    /// The damped limit of C3 is the stability boundary of the scheme as the solver runs
    /// it: kick–drift–kick, the force (spring and damper) evaluated after the drift with
    /// the half-step velocity. A damped oscillator (ω = 1) stepped at 0.99 × the limit stays
    /// bounded, at 1.02 × it grows; and a particle in no contact keeps its CFL step.
    #[test]
    fn the_contact_step_is_the_damped_leapfrog_stability_limit() {
        let amplitude = |dt: f64, zeta: f64| {
            let (mut x, mut v) = (1.0_f64, 0.0_f64);
            let force = |x: f64, v: f64| -x - 2.0 * zeta * v;
            let mut a = force(x, v);
            let mut peak: f64 = 0.0;
            for _ in 0..20_000 {
                v += 0.5 * dt * a;
                x += dt * v;
                a = force(x, v);
                v += 0.5 * dt * a;
                peak = peak.max(x.abs());
            }
            peak
        };
        for zeta in [0.1, 0.5, 1.0] {
            // with Δt₀ large the Gershgorin bound reduces to 2/ω, above the damped one
            let limit = contact_step(1e9, 1.0, zeta);
            assert!((limit - 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta)).abs() < 1e-12);
            assert!(
                amplitude(0.99 * limit, zeta) <= 2.0,
                "ζ = {zeta}: unstable below"
            );
            assert!(
                amplitude(1.02 * limit, zeta) > 10.0,
                "ζ = {zeta}: stable above"
            );
        }
        // undamped: the surface row's Gershgorin bound 2/√(2/Δt₀² + ω²)
        assert!((contact_step(1.0, 2.0, 0.0) - 1.0).abs() < 1e-12);
        assert_eq!(contact_step(1.0, 0.0, 0.1), f64::INFINITY);
    }
}
