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

/// The quantities of [`SolverError::NonFinite`], in the order they are tested: the order a
/// blow-up spreads (a bad velocity moves its own particle first, then poisons its
/// neighbours' forces), so that the error names the source.
const NON_FINITE_ORDER: [&str; 6] = [
    "position",
    "velocity",
    "deviatoric stress",
    "pressure",
    "density",
    "plastic strain",
];

impl Simulation {
    /// The first non-finite quantity of particle i, as an index into [`NON_FINITE_ORDER`].
    fn non_finite_quantity(&self, i: usize) -> Option<usize> {
        let p = &self.particles;
        let bad = |v: &[f64]| v.iter().any(|c| !c.is_finite());
        [
            bad(&p.x[i]),
            bad(&p.v[i]),
            bad(&p.s[i]),
            !p.pressure[i].is_finite(),
            !p.rho[i].is_finite(),
            !p.eps_p[i].is_finite(),
        ]
        .iter()
        .position(|&b| b)
    }

    /// Particle i's speed and the limit it must stay below (`max_speed_factor` × c_p).
    fn speed_and_limit(&self, i: usize) -> (f64, f64) {
        let p = &self.particles;
        let c = self.consts[p.material[i] as usize].cp;
        (
            dot(p.v[i], p.v[i]).sqrt(),
            self.options.max_speed_factor * c,
        )
    }

    /// Particle i had neighbours and its box now overlaps none (no non-zero β in its row).
    fn is_hole(&self, i: usize) -> bool {
        self.had_neighbours[i]
            && !self
                .nb
                .row(i)
                .any(|e| self.beta[e].iter().any(|&b| b != 0.0))
    }

    /// Particle i is more than 10⁻³ h_i on the wrong side of symmetry plane k.
    fn crossed(&self, i: usize, k: usize) -> bool {
        let p = &self.particles;
        self.planes[k].distance(&p.x[i]) < -1e-3 * p.h[i]
    }

    /// Whether any active particle fails one of [`Self::check`]'s per-particle tests (the
    /// hole test only with `holes`: β can open one only where it changed). One pass over
    /// the particles; the step's usual answer (nothing) then costs one gather instead of
    /// nine, and only a failing step runs the tests one by one to name the first failure.
    fn any_particle_fails(&self, holes: bool) -> bool {
        let p = &self.particles;
        (0..p.len()).into_par_iter().any(|i| {
            p.active[i] && {
                let (speed, limit) = self.speed_and_limit(i);
                self.non_finite_quantity(i).is_some()
                    || speed > limit
                    || (holes && self.is_hole(i))
                    || (0..self.planes.len()).any(|k| self.crossed(i, k))
            }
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
        // the first particle with the first quantity that is bad anywhere
        let mut first: Option<(usize, usize)> = None;
        for (i, rank) in (0..p.len())
            .filter(|&i| p.active[i])
            .filter_map(|i| self.non_finite_quantity(i).map(|q| (i, q)))
        {
            if first.is_none_or(|(r, _)| rank < r) {
                first = Some((rank, i));
            }
        }
        if let Some((rank, i)) = first {
            return Err(SolverError::NonFinite {
                step,
                particle: i,
                id: p.id[i],
                quantity: NON_FINITE_ORDER[rank],
            });
        }
        let fast = (0..p.len()).into_par_iter().find_first(|&i| {
            p.active[i] && {
                let (speed, limit) = self.speed_and_limit(i);
                speed > limit
            }
        });
        if let Some(i) = fast {
            let (speed, limit) = self.speed_and_limit(i);
            return Err(SolverError::TooFast {
                step,
                particle: i,
                id: p.id[i],
                speed,
                limit,
                factor,
            });
        }
        // (on the rows each rank computed: a distributed run's owners, merged)
        let part = self.partition.as_ref();
        let isolated = (0..p.len())
            .into_par_iter()
            .find_first(|&i| p.active[i] && part.is_none_or(|q| q.owns(i)) && self.is_hole(i));
        if let Some(i) = self.first_over_ranks(isolated) {
            return Err(SolverError::Isolated {
                step,
                particle: i,
                id: p.id[i],
            });
        }
        self.holes_unchecked = false;
        for k in 0..self.planes.len() {
            let crossed = (0..p.len())
                .into_par_iter()
                .find_first(|&i| p.active[i] && self.crossed(i, k));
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
