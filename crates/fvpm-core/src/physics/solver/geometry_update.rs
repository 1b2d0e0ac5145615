//! The geometry update of a step: the Verlet-skin test, the neighbour rebuild with the
//! ghost images, and V, Γ, B, β per entry and ℓ per particle.

use rayon::prelude::*;

use super::math::dot;
use super::{Simulation, SolverError};
use crate::geometry;
use crate::geometry::neighbours;
use crate::physics::solver::profile::Phase;

impl Simulation {
    /// The boxes of the extended arrays: cubes of half-width h, or with `h_per_axis` the
    /// per-axis half-widths (H1′).
    pub(super) fn refresh_boxes(&mut self) {
        let g = &self.ghosts;
        if self.options.h_per_axis {
            self.boxes.update_axes(&g.x, &g.h3);
        } else {
            self.boxes.update(&g.x, &g.h);
        }
    }

    pub(super) fn update_geometry(&mut self, force_rebuild: bool) -> Result<(), SolverError> {
        self.holes_unchecked = true;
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
            // the old list is kept for the lagged sweep's carry-over (G2); its buffers
            // take the new list
            std::mem::swap(&mut self.nb, &mut self.nb_old);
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
            // a distributed run divides the rows afresh (a function of the replicated
            // state, the same on every rank)
            let old_rows = self
                .partition
                .as_mut()
                .map(|part| std::mem::take(&mut part.all_rows));
            self.repartition();
            if let (Some(old_rows), true, false) = (
                old_rows,
                self.options.geometry_tolerance > 0.0,
                force_rebuild,
            ) {
                // the rows the lagged sweep carries across the rebuild that change hands
                // bring their numbers (distributed.rs)
                self.profile.switch(Phase::Exchange);
                self.bring_carried_rows(&old_rows);
            }
            self.profile.switch(Phase::Geometry);
            if self.options.geometry_tolerance > 0.0 {
                if force_rebuild {
                    // deletions, captures and restarts change which boxes are active
                    self.sweep_memory.invalidate();
                }
                self.sweep_memory
                    .carry_over(&mut self.geo, &self.nb_old, &self.nb);
            }
        } else {
            self.profile.switch(Phase::Geometry);
            self.refresh_boxes();
        }
        let p = &self.particles;
        let g = &self.ghosts;
        let tol = self.options.geometry_tolerance;
        self.rows_swept += if tol > 0.0 {
            // the rows of particles that flowed plastically or carried a contact force in
            // the last step (and of their images) are swept whatever they moved: the lag is
            // for elastic and resting material, where an O(tol) error in Γ is an O(tol)
            // error in a small strain; where the material flows, the geometry steers the
            // localisation (a neck), and the contact layer is where the loads are read
            let n = p.len();
            let cf = &self.contact_force;
            let always: Vec<bool> = (0..g.x.len())
                .into_par_iter()
                .map(|j| {
                    let k = g.source(j, n);
                    p.eps_dot_p[k] > 0.0 || cf[k] != [0.0; 3]
                })
                .collect();
            match self.partition.as_ref().map(|part| part.rows()) {
                None => geometry::compute_lagged_into(
                    &mut self.geo,
                    &mut self.sweep_memory,
                    tol,
                    &always,
                    &self.boxes,
                    &g.x,
                    &g.active,
                    &self.nb,
                ),
                Some(rows) => geometry::compute_share_into(
                    &mut self.geo,
                    Some((&mut self.sweep_memory, tol, &always)),
                    rows,
                    &self.boxes,
                    &g.x,
                    &g.active,
                    &self.nb,
                ),
            }
        } else {
            match self.partition.as_ref().map(|part| part.rows()) {
                None => {
                    geometry::compute_into(&mut self.geo, &self.boxes, &g.x, &g.active, &self.nb);
                    g.x.len()
                }
                Some(rows) => geometry::compute_share_into(
                    &mut self.geo,
                    None,
                    rows,
                    &self.boxes,
                    &g.x,
                    &g.active,
                    &self.nb,
                ),
            }
        } as u64;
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
}
