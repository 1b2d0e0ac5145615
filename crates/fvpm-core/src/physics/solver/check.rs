//! What stops a run ([`SolverError`]) and the checks after every step: non-finite
//! values, particles faster than their wave speed, holes, crossed symmetry planes and the
//! energy balance.

use rayon::prelude::*;
use thiserror::Error;

use super::math::dot;
use super::Simulation;
use crate::geometry::neighbours;
use crate::physics::material::MaterialError;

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

/// Steps the energy books must have been non-zero before the balance check starts (the
/// work of a contact force is booked from the next step's velocities, so the first steps
/// of a run that starts at rest, or of a tool that touches late, are all lag).
const ENERGY_CHECK_AFTER: u64 = 50;

impl Simulation {
    /// Whether any active particle fails one of [`Self::check`]'s per-particle tests: a
    /// non-finite state, a speed above its limit, a hole (only with `holes`: β can open
    /// one only where it changed), a crossed plane. One pass over the particles; the
    /// step's usual answer (nothing) then costs one gather instead of nine, and only a
    /// failing step runs the tests one by one to name the first failure.
    fn any_particle_fails(&self, holes: bool) -> bool {
        let p = &self.particles;
        let factor = self.options.max_speed_factor;
        (0..p.len()).into_par_iter().any(|i| {
            if !p.active[i] {
                return false;
            }
            let finite = p.x[i].iter().all(|c| c.is_finite())
                && p.v[i].iter().all(|c| c.is_finite())
                && p.s[i].iter().all(|c| c.is_finite())
                && p.pressure[i].is_finite()
                && p.rho[i].is_finite()
                && p.eps_p[i].is_finite();
            let c = self.consts[p.material[i] as usize].cp;
            !finite
                || dot(p.v[i], p.v[i]).sqrt() > factor * c
                || (holes
                    && self.had_neighbours[i]
                    && !self
                        .nb
                        .row(i)
                        .any(|e| self.beta[e].iter().any(|&b| b != 0.0)))
                || self
                    .planes
                    .iter()
                    .any(|pl| pl.distance(&p.x[i]) < -1e-3 * p.h[i])
        })
    }

    pub(super) fn check(&mut self, step: u64) -> Result<(), SolverError> {
        // a distributed run takes the tests one by one: the test for holes is a reduction
        // over the ranks, which every rank must join
        if self.partition.is_none() && !self.any_particle_fails(self.holes_unchecked) {
            self.holes_unchecked = false;
            return self.check_books(step);
        }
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
        // (on the rows each rank computed: a distributed run's owners, merged)
        let part = self.partition.as_ref();
        let isolated = (0..p.len()).into_par_iter().find_first(|&i| {
            p.active[i]
                && part.is_none_or(|q| q.owns(i))
                && self.had_neighbours[i]
                && !self
                    .nb
                    .row(i)
                    .any(|e| self.beta[e].iter().any(|&b| b != 0.0))
        });
        if let Some(i) = self.first_over_ranks(isolated) {
            return Err(SolverError::Isolated {
                step,
                particle: i,
                id: p.id[i],
            });
        }
        self.holes_unchecked = false;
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
        self.check_books(step)
    }

    /// The energy balance against `energy_error_limit`, once the books are live.
    fn check_books(&self, step: u64) -> Result<(), SolverError> {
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::material::Material;
    use crate::physics::solver::{Kind, Setup};

    fn block() -> Simulation {
        let dx = 1e-4;
        let mut x = Vec::new();
        for k in 0..4 {
            for j in 0..4 {
                for i in 0..4 {
                    x.push([i as f64 * dx, j as f64 * dx, k as f64 * dx]);
                }
            }
        }
        let n = x.len();
        Simulation::new(Setup {
            h: vec![0.75 * dx; n],
            v: vec![[0.0; 3]; n],
            material: vec![0; n],
            kind: vec![Kind::Free; n],
            materials: vec![Material::copper_seed()],
            x,
            ..Default::default()
        })
        .unwrap()
    }

    /// The one-pass test is the union of the tests taken one by one: a state each of them
    /// refuses is refused with the error the one-by-one path names (reference: that path,
    /// which the fast one only skips when it finds nothing), and a hole opened by moving a
    /// particle away is found at the geometry update that opens it, not before.
    #[test]
    fn the_one_pass_check_finds_what_the_tests_one_by_one_find() {
        let mut sim = block();
        assert!(!sim.any_particle_fails(true));
        assert!(sim.check(1).is_ok());
        type Poison = (&'static str, fn(&mut Simulation));
        let poisons: [Poison; 4] = [
            ("velocity", |s| s.particles.v[5][1] = f64::NAN),
            ("pressure", |s| s.particles.pressure[9] = f64::INFINITY),
            ("plastic strain", |s| s.particles.eps_p[2] = f64::NAN),
            ("speed", |s| s.particles.v[7][0] = 1e6),
        ];
        for (what, poison) in poisons {
            let mut s = block();
            poison(&mut s);
            assert!(
                s.any_particle_fails(false),
                "{what}: not seen by the one pass"
            );
            let err = s.check(1).unwrap_err();
            let named = match (&err, what) {
                (SolverError::NonFinite { quantity, .. }, q) => *quantity == q,
                (SolverError::TooFast { particle, .. }, "speed") => *particle == 7,
                _ => false,
            };
            assert!(named, "{what}: {err}");
        }
        // a particle carried far from the block: its box overlaps none once the geometry
        // is updated, and only then
        let mut s = block();
        s.particles.x[63] = [1.0, 1.0, 1.0];
        assert!(s.check(1).is_ok(), "β has not changed yet");
        s.update_geometry(true).unwrap();
        assert!(s.holes_unchecked);
        match s.check(2) {
            Err(SolverError::Isolated { particle, .. }) => assert_eq!(particle, 63),
            other => panic!("want a hole at particle 63, got {other:?}"),
        }
    }
}
