//! Where the tools meet the particles: the contact surfaces (the box face C1, the
//! stencil's cell C1′, the carried material cell C1″) and the contact forces and moments.

use rayon::prelude::*;

use super::math::{dot, mat_vec, IDENTITY};
use super::{ContactSurface, Simulation};
use crate::geometry::neighbours::Neighbours;
use crate::physics::contact;
use crate::physics::exact_sum::ExactSum;
use crate::physics::material::Mat3;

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
/// d_a = M_aa / A_a,   M_aa = ½Σ_j g_ja (x_j − x_i)_a β_ij,a,   A_a = Σ_j g_ja w_ja |β_ij,a|,
/// w_ja = min(1, (x_j − x_i)_a² / (0.09 |x_j − x_i|²)),   g_ja = max(0, 1 − |x_j − x_i|_a / 2h)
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
/// axis without flux area gets h (the box half-width), and d_a ≤ h. The weight g fades out
/// the pairs whose boxes barely overlap along a: at h = Δx the second shell, 2Δx away,
/// overlaps by the tie-break's sliver yet carries a whole face of β, and counted in full it
/// put a lattice's cells at up to 0.74Δx instead of 0.5Δx. On a lattice with h < Δx every
/// pair with g > 0 along a has |x_j − x_i|_a = Δx, so d_a = Δx/2 exactly, as before (at
/// h = Δx to the tie-break's 2ε).
pub(super) fn cell_half_extents(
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
            let g = (1.0 - dx[a].abs() / (2.0 * h)).max(0.0);
            moment[a] += g * 0.5 * dx[a] * beta[e][a];
            if d2 > 0.0 {
                let w = (dx[a] * dx[a] / (0.09 * d2)).min(1.0);
                area[a] += g * w * beta[e][a].abs();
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

impl Simulation {
    /// Whether the contact uses the carried material cells (C1″): tools and
    /// `contact_surface = material`.
    pub(super) fn carries_cell(&self) -> bool {
        !self.tools.is_empty() && self.options.contact_surface == ContactSurface::Material
    }

    /// The stencil's cell half-extents (C1′, [`cell_half_extents`]) of every active particle.
    pub(super) fn stencil_half_extents(&self) -> Vec<[f64; 3]> {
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

    /// Contact forces of the tools on the particles (C1, C1′) and their moments about the
    /// particle centres (for C2); the force of the particles on each tool.
    pub(super) fn contact(&mut self) {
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
        // the longest arm of C1″: the particle's box half-width as built, h⁰ (a fixed
        // length, also where the boxes follow the stretch, H1–H1‴)
        let h0 = &self.h0;
        let arm_bound = |i: usize| if h0.is_empty() { p.h[i] } else { h0[i] };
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
            // the particle's box half-width as built, h⁰, is shortened to it (a cell
            // stretched beyond the box would reach for the tool outside the particle's
            // volume, and its C2 moment grows with the arm: the seed case blew up at
            // 0.36 mm of slide with α = 4 without this; with a zero arm instead, at 0.4 mm
            // with α = 2). The bound is h⁰ and not the current h_i: where the boxes follow
            // the stretch (H1–H1‴) h_i changes with the box rule while the cell stands
            // still, and a clipped arm that moves with it puts work into the spring that
            // C2 does not book (session 20: the H1‴ books closed to 2.4 % with the bound
            // h_i and to 0.24 % with h⁰, `docs/theory.md` §3 C1″)
            ContactSurface::Material => {
                let o = cell_support_point(&deformation[i], &cell0[i], n);
                let len = dot(o, o).sqrt();
                let bound = arm_bound(i);
                let o = if len > bound {
                    let f = bound / len;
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
                        .min(arm_bound(i))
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
        let part = self.partition.as_ref();
        let sums = contact::tool_forces(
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
            part.map(|q| q.rows()),
            &|i| part.is_none_or(|q| q.owns(i)),
        );
        self.tool_forces = match part {
            None => sums.iter().map(|s| s.map(|c| c.value())).collect(),
            // merged over the ranks: the owned particles' exact sums (distributed.rs)
            Some(q) => {
                let mut words: Vec<i64> =
                    sums.iter().flatten().flat_map(|c| c.to_words()).collect();
                q.comm.sum_i64(&mut words);
                words
                    .chunks(3 * ExactSum::WORDS)
                    .map(|t| {
                        std::array::from_fn(|a| {
                            ExactSum::from_words(&t[a * ExactSum::WORDS..(a + 1) * ExactSum::WORDS])
                                .expect("words of one sum")
                                .value()
                        })
                    })
                    .collect()
            }
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::contact::{Motion, Sphere, Tool};
    use crate::physics::material::Material;
    use crate::physics::solver::math::invert3;
    use crate::physics::solver::{Kind, Setup, SolverOptions};

    /// A lattice block of nx × ny × nz particles at spacing dx, its top layer at z = 0.
    fn top_lattice(nx: usize, ny: usize, nz: usize, dx: f64) -> Vec<[f64; 3]> {
        let mut x = Vec::new();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    x.push([i as f64 * dx, j as f64 * dx, -(k as f64) * dx]);
                }
            }
        }
        x
    }

    /// Free seed-copper particles at `x` with half-width h under a fixed sphere.
    fn under_a_sphere(x: Vec<[f64; 3]>, h: f64, radius: f64, centre: [f64; 3]) -> Setup {
        let n = x.len();
        Setup {
            h: vec![h; n],
            v: vec![[0.0; 3]; n],
            material: vec![0; n],
            kind: vec![Kind::Free; n],
            materials: vec![Material::copper_seed()],
            x,
            tools: vec![Tool::Sphere(Sphere {
                radius,
                centre,
                velocity: [0.0; 3],
                motion: Motion::Fixed,
                stiffness: contact::DEFAULT_STIFFNESS,
                damping: 0.1,
                friction: 0.0,
            })],
            ..Default::default()
        }
    }

    /// C1″'s cells measured at t = 0 on a free lattice block are the lattice cells,
    /// half-extents Δx/2 along every axis, for every particle (interior, faces, edges,
    /// corners), whatever h/Δx up to 1. At h = Δx the boxes of the second shell (2Δx apart)
    /// overlap by the tie-break's sliver, and their pairs carry a full face of β: counted
    /// like the first shell, they put cells at up to 0.74Δx instead of 0.5Δx (the top
    /// layer's at 0.69Δx), and the seed's scratch began 5 µm deep in the tool and stopped
    /// at step 52.
    #[test]
    fn the_carried_cells_of_a_lattice_are_its_cells_for_any_box_size() {
        let dx = 1e-4;
        let x = top_lattice(5, 4, 4, dx);
        for k in [0.6, 0.75, 0.9, 1.0] {
            let setup = under_a_sphere(x.clone(), k * dx, dx, [0.0, 0.0, 10.0 * dx]);
            let sim = Simulation::new(setup).unwrap();
            assert!(sim.carries_cell());
            let worst = sim
                .cell_extent0
                .iter()
                .flatten()
                .map(|&d| (d / (0.5 * dx) - 1.0).abs())
                .fold(0.0, f64::max);
            // pairs that overlap by the tie-break's sliver only (h = Δx) keep a weight of
            // up to 2ε (ε the default tie-break, 10⁻² since session 20: 2ε = 2e-2)
            let bound = 2.0 * SolverOptions::default().h_tiebreak + 1e-3;
            assert!(
                worst < bound,
                "h = {k}Δx: a cell half-extent errs by {:.3e} of Δx/2",
                worst
            );
        }
    }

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
    /// C1″'s arm bound is the box half-width as built, h⁰: where the boxes follow the
    /// stretch (H1–H1‴) the box rule moves h_i while the particle and its cell stand still,
    /// and a bound that moved with it would change the penetration, and so the spring's
    /// energy, by work that C2 does not book (session 20: the H1‴ books of the 0.6 mm loop
    /// closed to 2.4 % with the bound h_i, to 0.24 % with h⁰). A top particle's cell is
    /// stretched 3× along z, so its arm (1.5Δx) is cut to h⁰ = 0.75Δx; the sphere's surface
    /// lies 0.7Δx above the centre, a penetration of 0.05Δx whatever h_i the boxes take.
    #[test]
    fn the_arm_bound_of_a_carried_cell_does_not_follow_the_box_rule() {
        let dx = 1e-4;
        let top = 4; // (1, 1, 0): the middle of the top face
        let radius = dx;
        let setup = Setup {
            options: SolverOptions {
                h_follows_stretch: true,
                h_per_axis: true,
                ..Default::default()
            },
            ..under_a_sphere(
                top_lattice(3, 3, 3, dx),
                0.75 * dx,
                radius,
                [dx, dx, radius + 0.7 * dx],
            )
        };
        let mut sim = Simulation::new(setup).unwrap();
        sim.deformation[top] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 3.0]];
        let mut pushes = Vec::new();
        for scale in [1.0, 2.0, 3.0] {
            sim.particles.h[top] = scale * 0.75 * dx;
            sim.contact();
            pushes.push(-sim.contact_force[top][2]);
        }
        assert!(pushes[0] > 0.0, "the tool must press on the top particle");
        // the penalty k δ with δ = 0.05Δx, k = α ρ0 c_p² ℓ (C1), ℓ = (m/ρ0)^(1/3)
        let c = &sim.consts[0];
        let k = sim.near_contact[top].alpha
            * c.rho0
            * c.cp
            * c.cp
            * (sim.particles.mass[top] / c.rho0).cbrt();
        let elastic = k * 0.05 * dx;
        assert!(
            (pushes[0] / elastic - 1.0).abs() < 0.15,
            "push {:.4e} N against k δ = {elastic:.4e} N",
            pushes[0]
        );
        for (s, f) in pushes.iter().enumerate().skip(1) {
            assert_eq!(*f, pushes[0], "box scaled by {}: the push moved", s + 1);
        }
    }
}
