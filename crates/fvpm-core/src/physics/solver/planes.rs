//! Symmetry planes (S6): the planes, the ghost images of the particles within reach of
//! them (made at a neighbour rebuild, pruned, and kept the mirror of the particles), and
//! the capture of particles that reach a plane (S6′).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::stretch::{axis_half_widths, BoxRule};
use super::{Kind, Simulation, SolverError};
use crate::geometry::neighbours::{self, Neighbours};
use crate::physics::material::Mat3;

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

    pub(super) fn validate(&self) -> Result<(), String> {
        if self.axis > 2 {
            return Err(format!("axis {} is not 0, 1 or 2", self.axis));
        }
        if !self.position.is_finite() || !self.velocity.is_finite() {
            return Err("position and velocity must be finite".into());
        }
        Ok(())
    }
}

/// No reflection across this axis (in [`Ghosts::plane`]).
pub(super) const NO_PLANE: u8 = u8::MAX;

/// Ghost images of the particles near the symmetry planes, and the extended arrays
/// (real particles first, then ghosts) that the geometry and the neighbour loops read.
#[derive(Debug, Clone, Default)]
pub(super) struct Ghosts {
    /// Source particle of each ghost.
    pub(super) src: Vec<u32>,
    /// Per ghost and axis: the plane it is reflected across, or `NO_PLANE`.
    pub(super) plane: Vec<[u8; 3]>,
    pub(super) x: Vec<[f64; 3]>,
    pub(super) v: Vec<[f64; 3]>,
    pub(super) h: Vec<f64>,
    /// Per-axis half-widths (with `h_per_axis`; empty otherwise).
    pub(super) h3: Vec<[f64; 3]>,
    pub(super) active: Vec<bool>,
}

impl Ghosts {
    /// Append to the per-particle tensors `t` (one per real particle) those of the ghosts,
    /// R t R of each ghost's source (S6).
    pub(super) fn extend_reflected(&self, n: usize, t: &mut Vec<Mat3>) {
        let ghosts: Vec<Mat3> = (n..self.x.len())
            .into_par_iter()
            .map(|j| self.reflect(j, n, &t[self.source(j, n)]))
            .collect();
        t.extend(ghosts);
    }

    /// Index of the real particle that extended index j stands for.
    #[inline]
    pub(super) fn source(&self, j: usize, n: usize) -> usize {
        if j < n {
            j
        } else {
            self.src[j - n] as usize
        }
    }

    /// R A R for the reflection of extended index j (R = diag(±1)).
    #[inline]
    pub(super) fn reflect(&self, j: usize, n: usize, a: &Mat3) -> Mat3 {
        if j < n {
            return *a;
        }
        let pl = &self.plane[j - n];
        let sg: [f64; 3] = std::array::from_fn(|k| if pl[k] == NO_PLANE { 1.0 } else { -1.0 });
        std::array::from_fn(|r| std::array::from_fn(|c| sg[r] * sg[c] * a[r][c]))
    }
}

impl Simulation {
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
    pub(super) fn make_ghosts(&mut self) {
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
    pub(super) fn prune_ghosts(&mut self) -> Result<(), SolverError> {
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
    pub(super) fn sync_ghosts(&mut self) {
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
            let rule = BoxRule::of(&self.options);
            g.h3[..n]
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, h3)| *h3 = axis_half_widths(h0[i], &f[i], rule));
            let (head, tail) = g.h3.split_at_mut(n);
            tail.par_iter_mut()
                .zip(src.par_iter())
                .for_each(|(h3, &s)| *h3 = head[s as usize]);
        }
    }

    /// S6′: particles that reach a symmetry plane in the drift (0 ≥ signed distance >
    /// −h_i/2) are put on it and join the on-plane set: position on the plane, normal
    /// velocity held at the plane's speed from then on (a material point on a mirror plane
    /// stays on it; a particle left to cross it met its own image). The normal kinetic
    /// energy relative to the plane, Σ ½m(v_n − u)², is returned to be booked as dissipated
    /// (the inelastic capture), `None` if nobody was captured. Farther crossings are left to
    /// the `CrossedPlane` check.
    pub(super) fn capture_at_planes(&mut self) -> Option<f64> {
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
}
