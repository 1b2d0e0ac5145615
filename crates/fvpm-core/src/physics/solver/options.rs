//! The solver's numerical options ([`SolverOptions`]), where a particle meets a tool
//! ([`ContactSurface`]), and the check of their ranges.

use serde::{Deserialize, Serialize};

use super::SolverError;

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
    /// κ_p: the κ of a pair of which either particle flows plastically (ε̇_p > 0), S5′
    /// (`docs/theory.md` §2); the elastic pairs keep κ. κ_p = κ = 1 is the single
    /// threshold (the default before session 20); κ_p = 0 removes an odd-even shear mode of
    /// plastic flow (`docs/validation.md`, "An odd-even shear mode"). Default 0, with κ_q = 1.
    pub smooth_threshold_plastic: f64,
    /// κ_q: a plastic pair's threshold also admits κ_q times the change of the gradients
    /// across the pair, |½(L_j − L_i)(x_j − x_i)| (S5″, `docs/theory.md` §2): a smooth
    /// field's residual is a small fraction of it, an odd-even mode's is not. 0: off.
    /// Default 1 (with κ_p = 0: S5″).
    pub smooth_threshold_curvature: f64,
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
    /// solution; a 1e-3 tie-break removes it (`docs/solver-study.md` §1a and "Notes moved
    /// from the code"). Default 1e-2: boxes that follow the stretch move faces that the
    /// tie-break keeps apart by more than 1e-3 in homogeneous flow, and each crossing makes
    /// Γ jump (the loaded platen's force then rings by 1.7 %; `docs/validation.md`,
    /// sessions 16–17). 0 keeps h as given.
    pub h_tiebreak: f64,
    /// Recompute V, Γ, B every k steps (1: every step). In between, the lagged geometry
    /// is used as it is: every identity still holds exactly for the lagged boxes, so
    /// momentum stays conserved; the cost is an O(strain increment) error in the areas
    /// (`docs/validation.md` measures it). Deletions always trigger a recompute.
    pub geometry_interval: u32,
    /// G2, the lagged sweep (`docs/theory.md` §2.6): at a geometry update, sweep again only
    /// the particles whose boxes and neighbours' boxes have moved relative to each other by
    /// more than this fraction of the particle's half-width since its last sweep, and the
    /// particles that flowed plastically or carried a contact force in the last step; the
    /// others keep that sweep's Γ, B and volume moments (an O(tolerance) relative error,
    /// which does not accumulate). 0: every particle is swept at every update.
    pub geometry_tolerance: f64,
    /// Let each box half-width follow the material stretch: h_i = h_i⁰·λ_max(F_i), with F_i
    /// the particle's deformation gradient since the start (Ḟ = L F, midpoint rule) and
    /// λ_max its largest principal stretch (H1 in `docs/theory.md` §2). Fixed-size boxes stop
    /// overlapping once the spacing in some direction exceeds 2h (a lateral stretch of 2 at
    /// h = 0.75Δx): the Taylor bar's foot then opens holes. On by default (session 20);
    /// `false` gives fixed boxes, and then `h_per_axis`, `h_keeps_cell_volume`,
    /// `h_reduced_lattice` and `h_max_stretch` are inert.
    pub h_follows_stretch: bool,
    /// With `h_follows_stretch`: give each box its own half-width per axis,
    /// h_ia = h_i⁰·√((F_i F_iᵀ)_aa), the half-extent along axis a of the particle's material
    /// neighbourhood (H1′ in `docs/theory.md` §2), instead of the cube h_i⁰·λ_max(F_i). A
    /// cube grown to the largest stretch spans many layers in the compressed directions, which
    /// holds the Taylor foot back (`docs/solver-study.md`, "Notes moved from the code"); axis
    /// half-widths follow a uniaxial stretch of 10 exactly. The scalar `h_i` then reports the
    /// largest of the three (it sets the reach of the symmetry-plane images and the
    /// contact's surface point). On by default.
    pub h_per_axis: bool,
    /// With `h_per_axis`: scale the three half-widths by (det F/Π_a ℓ_a)^(1/3), so the box
    /// keeps the cell's volume ratio under shear (H1″, `docs/theory.md` §2). On by default.
    pub h_keeps_cell_volume: bool,
    /// With `h_per_axis`: take the axis half-widths from the reduced basis of the deformed
    /// lattice, F U with U unimodular, instead of from F (H1‴, `docs/theory.md` §2). A
    /// lattice sheared by a whole number of spacings is the lattice it was, and its boxes
    /// stay the cubes they were; F's rows grow without bound under shear. On by default.
    pub h_reduced_lattice: bool,
    /// With `h_per_axis`: no axis half-width leaves [h⁰/s, s h⁰] (0: no bound). F keeps the
    /// whole history of the flow, and past a stretch of a few the particles near i are no
    /// longer the affine image of its first neighbours: at ε_p ≈ 4 under the seed's tool
    /// F gave an axis 5.7 h⁰ and the run blew up (`docs/validation.md`, session 18; again
    /// at 1.8 mm of slide with C1″'s arm bound at h⁰, session 20); 3 lets it finish and
    /// leaves the Taylor foot (a lateral stretch of about 2.2) alone. Default 3. A
    /// homogeneous stretch beyond 3 (the tension of
    /// `cases/validation/tension_homogeneous.toml`, to 10) is affine, F keeps describing
    /// the neighbours, and it needs 0.
    pub h_max_stretch: f64,
    /// Let the force S1 act on the material volume W_i = m_i/ρ_i instead of the partition
    /// volume V_i: C_i = W_i M_i⁻ᵀ (S2′, `docs/theory.md` §2), with L_i unchanged. Then
    /// Σ_i v_i·f_i = −Σ_i W_i σ_i : L_i, the same volume the EOS and the energy books use.
    /// With fixed box sizes V_i drifts from W_i under large strain (the boxes overhang free
    /// surfaces by a fixed h − Δx/2; holes open under stretch), and the books then drift
    /// with the plastic work. On by default: with the masses of the material cells
    /// ([`Setup::cell_volume`]) it is the consistent closure of a body whose mass, volume
    /// and surface are its physical ones (M1 in `docs/theory.md` §2).
    ///
    /// [`Setup::cell_volume`]: super::Setup::cell_volume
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
    ///
    /// [`Setup::cell_volume`]: super::Setup::cell_volume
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
            smooth_threshold_plastic: 0.0,
            smooth_threshold_curvature: 1.0,
            corrected_gradient: true,
            max_correction: 4.0,
            skin_fraction: 0.3,
            max_speed_factor: 1.0,
            energy_error_limit: 0.25,
            gravity: [0.0; 3],
            damage_deletion: true,
            geometry_interval: 1,
            geometry_tolerance: 0.0,
            h_tiebreak: 1e-2,
            h_follows_stretch: true,
            h_per_axis: true,
            h_keeps_cell_volume: true,
            h_reduced_lattice: true,
            h_max_stretch: 3.0,
            material_volume: true,
            contact_surface: ContactSurface::Material,
            balanced_contact: true,
            cell_mass: true,
        }
    }
}

impl SolverOptions {
    /// The options as the solver applies them: `h_per_axis` only with `h_follows_stretch`,
    /// `h_keeps_cell_volume`, `h_reduced_lattice` and `h_max_stretch` only with
    /// `h_per_axis` (each refines the one before it), so that `h_follows_stretch = false`
    /// alone gives fixed boxes.
    pub fn effective(mut self) -> Self {
        self.h_per_axis &= self.h_follows_stretch;
        self.h_keeps_cell_volume &= self.h_per_axis;
        self.h_reduced_lattice &= self.h_per_axis;
        if !self.h_per_axis {
            self.h_max_stretch = 0.0;
        }
        self
    }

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
        let kp = self.smooth_threshold_plastic;
        if !(kp.is_finite() && kp >= 0.0) {
            return bad("smooth_threshold_plastic", kp, "must be finite and >= 0");
        }
        let kq = self.smooth_threshold_curvature;
        if !(kq.is_finite() && kq >= 0.0) {
            return bad("smooth_threshold_curvature", kq, "must be finite and >= 0");
        }
        if !(self.max_correction.is_finite() && self.max_correction >= 1.0) {
            return bad("max_correction", self.max_correction, "must be >= 1");
        }
        if !(self.h_tiebreak.is_finite() && (0.0..0.1).contains(&self.h_tiebreak)) {
            return bad("h_tiebreak", self.h_tiebreak, "must be in [0, 0.1)");
        }
        if !(self.geometry_tolerance.is_finite() && (0.0..0.1).contains(&self.geometry_tolerance)) {
            return bad(
                "geometry_tolerance",
                self.geometry_tolerance,
                "must be in [0, 0.1)",
            );
        }
        if self.geometry_interval == 0 {
            return bad("geometry_interval", 0.0, "must be at least 1");
        }
        if !(self.h_max_stretch.is_finite()
            && (self.h_max_stretch == 0.0 || self.h_max_stretch >= 1.0))
        {
            return bad(
                "h_max_stretch",
                self.h_max_stretch,
                "must be 0 (no bound) or at least 1",
            );
        }
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return bad("gravity", f64::NAN, "components must be finite");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stretch_bound_below_one_is_named() {
        // h_max_stretch: 0 (no bound) and any s ≥ 1 pass; s < 1 would make the interval
        // [h⁰/s, s h⁰] empty, and a NaN is no bound at all
        for ok in [0.0, 1.0, 3.0] {
            let o = SolverOptions {
                h_max_stretch: ok,
                ..Default::default()
            };
            assert!(o.validate().is_ok(), "{ok}");
        }
        for bad in [0.5, -1.0, f64::NAN, f64::INFINITY] {
            let o = SolverOptions {
                h_max_stretch: bad,
                ..Default::default()
            };
            match o.validate() {
                Err(SolverError::BadOption { key, .. }) => assert_eq!(key, "h_max_stretch"),
                other => panic!("{bad}: {other:?}"),
            }
        }
    }
}
