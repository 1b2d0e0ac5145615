//! The MPI ranks of a distributed run (feature `mpi`): the collectives the solver's
//! decomposition needs ([`fvpm_core::distributed::Collective`]), on MPI's world
//! communicator through rsmpi. The physics and the decomposition live in fvpm-core; this
//! file only moves numbers.

use std::sync::Arc;

use fvpm_core::distributed::Collective;
use mpi::collective::SystemOperation;
use mpi::datatype::PartitionMut;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;

/// Start MPI (at most once per process; the binary's `main` holds the universe until it
/// exits, and dropping it finalises MPI). Only the main thread makes MPI calls: the
/// solver calls its collectives between its parallel loops, never inside them.
pub fn init() -> Option<mpi::environment::Universe> {
    mpi::initialize_with_threading(mpi::Threading::Funneled).map(|(u, _)| u)
}

/// The world communicator as the solver's collectives, if MPI was started and there is
/// more than one rank.
pub fn world() -> Option<Arc<dyn Collective>> {
    if !mpi::environment::is_initialized() {
        return None;
    }
    let world = SimpleCommunicator::world();
    (world.size() > 1).then(|| Arc::new(MpiRanks { world }) as Arc<dyn Collective>)
}

/// This process's rank (0 without MPI).
pub fn rank() -> usize {
    if mpi::environment::is_initialized() {
        SimpleCommunicator::world().rank() as usize
    } else {
        0
    }
}

struct MpiRanks {
    world: SimpleCommunicator,
}

impl std::fmt::Debug for MpiRanks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MPI rank {} of {}", self.world.rank(), self.world.size())
    }
}

fn count(n: usize) -> Count {
    Count::try_from(n).expect("an exchange of fewer than 2^31 numbers per rank")
}

impl Collective for MpiRanks {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn sum_i64(&self, v: &mut [i64]) {
        let send = v.to_vec();
        self.world
            .all_reduce_into(&send[..], v, SystemOperation::sum());
    }

    fn min_u64(&self, v: &mut [u64]) {
        let send = v.to_vec();
        self.world
            .all_reduce_into(&send[..], v, SystemOperation::min());
    }

    fn all_gather_f64(&self, send: &[f64], counts: &[usize]) -> Vec<f64> {
        let total: usize = counts.iter().sum();
        let mut out = vec![0.0; total];
        let c: Vec<Count> = counts.iter().map(|&k| count(k)).collect();
        let d: Vec<Count> = counts
            .iter()
            .scan(0usize, |at, &k| {
                let start = *at;
                *at += k;
                Some(count(start))
            })
            .collect();
        let mut part = PartitionMut::new(&mut out[..], c, d);
        self.world.all_gather_varcount_into(send, &mut part);
        out
    }
}
