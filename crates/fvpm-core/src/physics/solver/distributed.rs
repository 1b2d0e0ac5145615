//! Distributed runs: the step's work divided among processes (ranks) by space, with
//! results bit-identical to one process (`docs/theory.md` §5, "Distributed runs").
//!
//! Every rank holds the whole particle state (replicated data). At each neighbour
//! rebuild the active particles are cut into `size` slabs of equal cost along the
//! cloud's longest axis, and each rank *owns* one slab. A rank computes the expensive
//! rows of the step (the face sweeps, the gradient, the stress update, the contact and
//! the force gathers) only for its *rows*: the particles and images within [`HOPS`]
//! neighbour-list hops of what it owns. That is what an owned row reads (a force reads
//! the stress, correction and gradient of its neighbours, each of which reads the
//! geometry of its own row, which reads the boxes of the next ring), so every owned row
//! is computed from the same numbers in the same order as in one process. At the end of
//! each step the owners send their particles' state to every rank.
//!
//! Every sum over particles of a distributed quantity (the powers, the plastic work, the
//! tools' forces) is an exact sum ([`crate::physics::exact_sum`]) over the owned particles,
//! merged over the ranks by an integer reduction: the result is the one-process sum to
//! the last bit, whatever the number of ranks.
//!
//! The communication itself is behind [`Collective`], which the front end implements
//! (MPI in `fvpm-cli` with the `mpi` feature); the solver needs nothing else from it.

use std::sync::Arc;

use super::{Simulation, SolverError};
use crate::physics::exact_sum::{exact_sum_of, ExactSum};

/// Neighbour-list hops from the owned particles to the last row a rank computes.
pub const HOPS: usize = 2;

/// The collective operations of a distributed run, over all ranks (each call is made
/// by every rank in the same order).
pub trait Collective: Send + Sync + std::fmt::Debug {
    /// This process's rank, in 0..size.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Element-wise sum over the ranks, in place (integers: exact).
    fn sum_i64(&self, v: &mut [i64]);
    /// Element-wise minimum over the ranks, in place.
    fn min_u64(&self, v: &mut [u64]);
    /// The concatenation, in rank order, of every rank's `send`; `counts[r]` is the
    /// length rank r sends.
    fn all_gather_f64(&self, send: &[f64], counts: &[usize]) -> Vec<f64>;
}

/// The division of the particles among the ranks (rebuilt at every neighbour rebuild).
#[derive(Debug, Clone)]
pub(super) struct Partition {
    pub(super) comm: Arc<dyn Collective>,
    /// Per real particle: the rank that owns it.
    pub(super) owner: Vec<u32>,
    /// Per rank: the particles it owns, in increasing index.
    pub(super) owned_by: Vec<Vec<u32>>,
    /// Per rank and extended index (particles, then images): the rank computes the row
    /// (its own and, for what travels with a row that changes hands at a rebuild, every
    /// other rank's).
    pub(super) all_rows: Vec<Vec<bool>>,
    /// Bytes this rank sent and received in the state exchanges (for reports).
    pub(super) bytes_exchanged: u64,
    /// Hand the slabs round at every rebuild ([`Simulation::distribute_with`]).
    rotate: bool,
}

impl Partition {
    fn rank(&self) -> usize {
        self.comm.rank()
    }

    /// Per extended index: this rank computes the row.
    pub(super) fn rows(&self) -> &[bool] {
        &self.all_rows[self.rank()]
    }

    /// True if this rank owns real particle i.
    #[inline]
    pub(super) fn owns(&self, i: usize) -> bool {
        self.owner[i] as usize == self.rank()
    }
}

/// Per real particle, the f64 the end-of-step exchange carries: the state a later step
/// reads of a particle another rank owns (position, velocity, half-width, density,
/// pressure, deviator, plastic strain and rate, damage, temperature, acceleration,
/// contact force, the contact springs' α and ζ); the deformation gradient adds 9 where
/// it is tracked. What each step recomputes for every row before reading it (L, C, the
/// contact moments and arms, the cell offsets, ℓ) travels only in the full exchange
/// before a checkpoint ([`Simulation::gather_geometry`]).
const STATE_WORDS: usize = 3 + 3 + 1 + 1 + 1 + 6 + 1 + 1 + 1 + 1 + 3 + 3 + 2;
/// The rest of a particle's numbers, for the full exchange: L, C, the contact moment, the
/// cell offset, the contact arm and ℓ.
const FULL_WORDS: usize = 9 + 9 + 9 + 3 + 3 + 1;

impl Simulation {
    /// Divide the work of the following steps among the ranks of `comm` (every rank
    /// calls this with the same simulation). Results stay bit-identical to one process.
    pub fn distribute(&mut self, comm: Arc<dyn Collective>) -> Result<(), SolverError> {
        self.distribute_with(comm, false)
    }

    /// [`Simulation::distribute`], and with `rotate` the slabs handed to the ranks in a
    /// different order at every rebuild (slab k to rank (k + builds) mod N), so that most
    /// rows change hands: a test of what must travel with a row (the results stay
    /// bit-identical; the work is divided as evenly).
    #[doc(hidden)]
    pub fn distribute_with(
        &mut self,
        comm: Arc<dyn Collective>,
        rotate: bool,
    ) -> Result<(), SolverError> {
        if comm.size() == 0 || comm.rank() >= comm.size() {
            return Err(SolverError::BadSetup(format!(
                "distributed run: rank {} of {} ranks",
                comm.rank(),
                comm.size()
            )));
        }
        self.partition = Some(Partition {
            comm,
            owner: Vec::new(),
            owned_by: Vec::new(),
            all_rows: Vec::new(),
            bytes_exchanged: 0,
            rotate,
        });
        self.repartition();
        Ok(())
    }

    /// (rank, ranks) of a distributed run; (0, 1) in one process.
    pub fn rank_and_size(&self) -> (usize, usize) {
        self.partition
            .as_ref()
            .map_or((0, 1), |p| (p.comm.rank(), p.comm.size()))
    }

    /// (particles this rank owns, rows it computes: owned and halo particles and images)
    /// at the last rebuild; every particle and row in one process.
    pub fn owned_and_rows(&self) -> (usize, usize) {
        match &self.partition {
            None => (
                self.particles.active.iter().filter(|&&a| a).count(),
                self.ghosts.x.len(),
            ),
            Some(p) => (
                p.owned_by[p.comm.rank()].len(),
                p.rows().iter().filter(|&&r| r).count(),
            ),
        }
    }

    /// Bytes this rank has sent and received in the state exchanges (0 in one process).
    pub fn bytes_exchanged(&self) -> u64 {
        self.partition.as_ref().map_or(0, |p| p.bytes_exchanged)
    }

    /// Cut the active particles into slabs of equal cost along the longest axis, and
    /// mark this rank's rows ([`HOPS`] hops from its particles, an image going with its
    /// source). Called after every neighbour rebuild; a function of the replicated state
    /// only, so every rank computes every rank's share alike.
    pub(super) fn repartition(&mut self) {
        let Some(part) = self.partition.as_mut() else {
            return;
        };
        let p = &self.particles;
        let n = p.len();
        let size = part.comm.size();
        let active: Vec<usize> = (0..n).filter(|&i| p.active[i]).collect();
        let axis = (0..3)
            .max_by(|&a, &b| {
                let ext = |k: usize| {
                    let (lo, hi) = active
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |m, &i| {
                            (m.0.min(p.x[i][k]), m.1.max(p.x[i][k]))
                        });
                    hi - lo
                };
                ext(a).total_cmp(&ext(b)).then(b.cmp(&a))
            })
            .unwrap_or(0);
        let mut order = active.clone();
        order.sort_by(|&i, &j| p.x[i][axis].total_cmp(&p.x[j][axis]).then(i.cmp(&j)));
        // the cost of a particle: its row's entries (the sweep, the gradient and the
        // pair pass all go over them), plus one for the per-particle work
        let nb = &self.nb;
        let cost = |i: usize| (nb.row(i).len() + 1) as u64;
        let total: u64 = order.iter().map(|&i| cost(i)).sum();
        part.owner = vec![0; n];
        let mut acc = 0u64;
        for &i in &order {
            // the rank whose share of the cumulative cost this particle's middle falls in
            let mid = 2 * acc + cost(i);
            let r = ((mid as u128 * size as u128) / (2 * total.max(1)) as u128) as usize;
            let slab = r.min(size - 1);
            let turn = if part.rotate {
                self.neighbour_builds as usize
            } else {
                0
            };
            part.owner[i] = ((slab + turn) % size) as u32;
            acc += cost(i);
        }
        part.owned_by = vec![Vec::new(); size];
        for &i in &active {
            part.owned_by[part.owner[i] as usize].push(i as u32);
        }
        // every rank's rows: breadth-first over the list (which holds the images too)
        let m = self.ghosts.x.len();
        let mut images_of: Vec<Vec<u32>> = vec![Vec::new(); n];
        for j in n..m {
            images_of[self.ghosts.source(j, n)].push(j as u32);
        }
        let mark = |j: usize, rows: &mut Vec<bool>, next: &mut Vec<usize>| {
            // a particle and its images are one row set: an image's τ, L and v are its
            // source's, reflected
            let k = self.ghosts.source(j, n);
            for q in std::iter::once(k).chain(images_of[k].iter().map(|&g| g as usize)) {
                if !rows[q] {
                    rows[q] = true;
                    next.push(q);
                }
            }
        };
        part.all_rows = (0..size)
            .map(|r| {
                let mut rows = vec![false; m];
                let mut frontier: Vec<usize> = Vec::new();
                for &i in &part.owned_by[r] {
                    mark(i as usize, &mut rows, &mut frontier);
                }
                for _ in 0..HOPS {
                    let mut next = Vec::new();
                    for &j in &frontier {
                        for e in nb.row(j) {
                            mark(nb.index[e] as usize, &mut rows, &mut next);
                        }
                    }
                    frontier = next;
                }
                rows
            })
            .collect();
    }

    /// The exact sum of f(i) over the real particles this rank owns, merged over the
    /// ranks (over all particles in one process), rounded once.
    pub(super) fn owned_sum<F: Fn(usize) -> f64 + Sync>(&self, f: F) -> f64 {
        self.owned_sums::<1, _>(|i| [f(i)])[0]
    }

    /// [`Simulation::owned_sum`] of K quantities at once (one reduction).
    pub(super) fn owned_sums<const K: usize, F: Fn(usize) -> [f64; K] + Sync>(
        &self,
        f: F,
    ) -> [f64; K] {
        let n = self.particles.len();
        let part = self.partition.as_ref();
        let keep = |i: usize| part.is_none_or(|p| p.owns(i));
        let sums: [ExactSum; K] = std::array::from_fn(|k| exact_sum_of(n, keep, |i| f(i)[k]));
        match part {
            None => sums.map(|s| s.value()),
            Some(p) => {
                let mut words: Vec<i64> = sums.iter().flat_map(|s| s.to_words()).collect();
                p.comm.sum_i64(&mut words);
                std::array::from_fn(|k| {
                    ExactSum::from_words(&words[k * ExactSum::WORDS..(k + 1) * ExactSum::WORDS])
                        .expect("words of one sum")
                        .value()
                })
            }
        }
    }

    /// The smallest of a non-negative number (or +∞) over the ranks (itself in one
    /// process). Exact: the bit patterns of non-negative doubles order as their values.
    pub(super) fn min_over_ranks(&self, x: f64) -> f64 {
        match &self.partition {
            None => x,
            Some(p) => {
                let mut v = [x.to_bits()];
                p.comm.min_u64(&mut v);
                f64::from_bits(v[0])
            }
        }
    }

    /// The smallest index over the ranks of a per-rank search over owned particles (the
    /// first one in one process).
    pub(super) fn first_over_ranks(&self, found: Option<usize>) -> Option<usize> {
        match &self.partition {
            None => found,
            Some(p) => {
                let mut v = [found.map_or(u64::MAX, |i| i as u64)];
                p.comm.min_u64(&mut v);
                (v[0] != u64::MAX).then_some(v[0] as usize)
            }
        }
    }

    /// The particles that fail, over all ranks (each rank reports those it owns).
    pub(super) fn failed_over_ranks(&self, mine: Vec<usize>) -> Vec<usize> {
        let Some(part) = &self.partition else {
            return mine;
        };
        let mine: Vec<usize> = mine.into_iter().filter(|&i| part.owns(i)).collect();
        // a count first (one number per step), the particles only when there are any
        let mut count = [mine.len() as i64];
        part.comm.sum_i64(&mut count);
        if count[0] == 0 {
            return Vec::new();
        }
        let mut flags = vec![0i64; self.particles.len()];
        for &i in &mine {
            flags[i] = 1;
        }
        part.comm.sum_i64(&mut flags);
        (0..flags.len()).filter(|&i| flags[i] != 0).collect()
    }

    /// Send every owned particle's state to every rank (the end of a step). Nothing in one
    /// process.
    pub(super) fn exchange_state(&mut self) {
        self.exchange_particles(false);
    }

    /// [`Simulation::exchange_state`] with what the steps recompute before reading it
    /// (L, C, the contact moments and arms, the cell offsets, ℓ): before a deletion's
    /// mid-step rebuild, after which the forces read L and C of rows that may have just
    /// changed hands.
    pub(super) fn exchange_full_state(&mut self) {
        self.exchange_particles(true);
    }

    /// [`Simulation::exchange_state`], with `full` also what the steps recompute before
    /// reading it (for a checkpoint, which stores it, and a deletion).
    fn exchange_particles(&mut self, full: bool) {
        let Some(part) = &self.partition else {
            return;
        };
        let deform = self.deformation.len() == self.particles.len();
        let w = STATE_WORDS + if deform { 9 } else { 0 } + if full { FULL_WORDS } else { 0 };
        let rank = part.comm.rank();
        let mine = &part.owned_by[rank];
        let mut send = Vec::with_capacity(mine.len() * w);
        for &i in mine {
            self.pack(i as usize, deform, full, &mut send);
        }
        let counts: Vec<usize> = part.owned_by.iter().map(|o| o.len() * w).collect();
        let all = part.comm.all_gather_f64(&send, &counts);
        let order: Vec<u32> = part.owned_by.concat();
        let bytes = 8 * (send.len() + all.len()) as u64;
        for (k, &i) in order.iter().enumerate() {
            self.unpack(i as usize, deform, full, &all[k * w..(k + 1) * w]);
        }
        if let Some(p) = self.partition.as_mut() {
            p.bytes_exchanged += bytes;
        }
    }

    /// Give every rank the whole state from the owners: every particle's numbers, also
    /// those the steps recompute before reading them ([`FULL_WORDS`]), and the geometry of
    /// every row (V, the own-face term, B, the exposed area, Γ, the moments, and with the
    /// lagged sweep its memory); β is formed afresh. A collective: every rank calls it at the same
    /// point. After it the geometry is the one-process geometry on every rank, as a
    /// checkpoint and the lagged sweep's carry-over across a rebuild need (a row that
    /// enters a rank's share there must bring the numbers of its last sweep). Nothing in
    /// one process.
    pub fn gather_geometry(&mut self) {
        let Some(part) = &self.partition else {
            return;
        };
        let n = self.particles.len();
        let sender: Vec<u32> = (0..self.nb.len())
            .map(|j| part.owner[self.ghosts.source(j, n)])
            .collect();
        self.exchange_particles(true);
        self.send_rows(&sender, false);
        let (nb, geo) = (&self.nb, &self.geo);
        for (e, b) in self.beta.iter_mut().enumerate() {
            *b = geo.beta(nb, e);
        }
        self.holes_unchecked = true;
    }

    /// Before the lagged sweep's carry-over at a rebuild (G2; the new list built and the
    /// work divided afresh, the geometry still in the old list's layout): every row the
    /// carry-over keeps (same entries in both lists) that enters a rank's rows gets its
    /// numbers from the lowest rank that computed it before. A collective.
    pub(super) fn bring_carried_rows(&mut self, old_rows: &[Vec<bool>]) {
        let Some(part) = &self.partition else {
            return;
        };
        let (old, new) = (&self.nb_old, &self.nb);
        let m = old.len().min(new.len());
        let sender: Vec<u32> = (0..old.len())
            .map(|p| {
                let needed =
                    p < m
                        && old.index[old.row(p)] == new.index[new.row(p)]
                        && part.all_rows.iter().zip(old_rows).any(|(now, before)| {
                            now[p] && !before.get(p).copied().unwrap_or(false)
                        });
                if !needed {
                    return u32::MAX;
                }
                old_rows
                    .iter()
                    .position(|before| before.get(p).copied().unwrap_or(false))
                    .map_or(u32::MAX, |r| r as u32)
            })
            .collect();
        self.send_rows(&sender, true);
    }

    /// Send each row j with `sender[j]` = this rank (`u32::MAX`: nobody) to every rank:
    /// V, the own-face term, B, the exposed area, Γ and the moments, and the lagged
    /// sweep's memory when it is kept; in the layout of the old list (`old`) or the
    /// current one.
    fn send_rows(&mut self, sender: &[u32], old: bool) {
        let Some(part) = &self.partition else {
            return;
        };
        let nb = if old { &self.nb_old } else { &self.nb };
        let m = nb.len();
        let mem = &self.sweep_memory;
        let lagged = self.options.geometry_tolerance > 0.0
            && mem.rel.len() == nb.index.len()
            && mem.width.len() == m
            && mem.valid.len() == m;
        let g = &self.geo;
        if g.volume.len() != m || g.gamma.len() != nb.index.len() || sender.len() != m {
            return;
        }
        let (per_row, per_entry) = if lagged { (10, 10) } else { (6, 4) };
        let size = part.comm.size();
        let mut counts = vec![0usize; size];
        for (j, &r) in sender.iter().enumerate() {
            if (r as usize) < size {
                counts[r as usize] += per_row + per_entry * nb.row(j).len();
            }
        }
        let rank = part.comm.rank();
        let mut send = Vec::with_capacity(counts[rank]);
        for j in (0..m).filter(|&j| sender[j] as usize == rank) {
            send.push(g.volume[j]);
            send.push(g.own[j]);
            send.extend(g.boundary[j]);
            send.push(g.exposed_area[j]);
            if lagged {
                send.extend(mem.width[j]);
                send.push(if mem.valid[j] { 1.0 } else { 0.0 });
            }
            for e in nb.row(j) {
                send.extend(g.gamma[e]);
                send.push(g.moment[e]);
                if lagged {
                    send.extend(mem.rel[e]);
                }
            }
        }
        let all = part.comm.all_gather_f64(&send, &counts);
        let bytes = 8 * (send.len() + all.len()) as u64;
        // each rank's rows follow one another in the order they were sent
        let mut at = vec![0usize; size];
        for r in 1..size {
            at[r] = at[r - 1] + counts[r - 1];
        }
        let nb = if old { &self.nb_old } else { &self.nb };
        let g = &mut self.geo;
        let mem = &mut self.sweep_memory;
        for (j, &r) in sender.iter().enumerate() {
            let r = r as usize;
            if r >= size {
                continue;
            }
            let w = &all[at[r]..];
            let mut k = 0;
            g.volume[j] = w[k];
            g.own[j] = w[k + 1];
            g.boundary[j] = [w[k + 2], w[k + 3], w[k + 4]];
            g.exposed_area[j] = w[k + 5];
            k += 6;
            if lagged {
                mem.width[j] = [w[k], w[k + 1], w[k + 2]];
                mem.valid[j] = w[k + 3] != 0.0;
                k += 4;
            }
            for e in nb.row(j) {
                g.gamma[e] = [w[k], w[k + 1], w[k + 2]];
                g.moment[e] = w[k + 3];
                k += 4;
                if lagged {
                    mem.rel[e].copy_from_slice(&w[k..k + 6]);
                    k += 6;
                }
            }
            at[r] += k;
        }
        if let Some(p) = self.partition.as_mut() {
            p.bytes_exchanged += bytes;
        }
    }

    fn pack(&self, i: usize, deform: bool, full: bool, out: &mut Vec<f64>) {
        let p = &self.particles;
        out.extend(p.x[i]);
        out.extend(p.v[i]);
        out.extend([p.h[i], p.rho[i], p.pressure[i]]);
        out.extend(p.s[i]);
        out.extend([p.eps_p[i], p.eps_dot_p[i], p.damage[i], p.temperature[i]]);
        out.extend(self.accel[i]);
        out.extend(self.contact_force[i]);
        let c = &self.near_contact[i];
        out.extend([c.alpha, c.zeta]);
        if deform {
            out.extend(self.deformation[i].iter().flatten());
        }
        if full {
            out.extend(self.velocity_gradient[i].iter().flatten());
            out.extend(self.correction[i].iter().flatten());
            out.extend(self.contact_moment[i].iter().flatten());
            out.extend(self.surface_offset[i]);
            out.extend(c.arm);
            out.push(self.ell[i]);
        }
    }

    fn unpack(&mut self, i: usize, deform: bool, full: bool, w: &[f64]) {
        let mut k = 0;
        let mut take = |len: usize| {
            let s = &w[k..k + len];
            k += len;
            s
        };
        let v3 = |s: &[f64]| [s[0], s[1], s[2]];
        let m3 = |s: &[f64]| [[s[0], s[1], s[2]], [s[3], s[4], s[5]], [s[6], s[7], s[8]]];
        let p = &mut self.particles;
        p.x[i] = v3(take(3));
        p.v[i] = v3(take(3));
        let s = take(3);
        (p.h[i], p.rho[i], p.pressure[i]) = (s[0], s[1], s[2]);
        p.s[i].copy_from_slice(take(6));
        let s = take(4);
        (p.eps_p[i], p.eps_dot_p[i], p.damage[i], p.temperature[i]) = (s[0], s[1], s[2], s[3]);
        self.accel[i] = v3(take(3));
        self.contact_force[i] = v3(take(3));
        let s = take(2);
        (self.near_contact[i].alpha, self.near_contact[i].zeta) = (s[0], s[1]);
        if deform {
            self.deformation[i] = m3(take(9));
        }
        if full {
            self.velocity_gradient[i] = m3(take(9));
            self.correction[i] = m3(take(9));
            self.contact_moment[i] = m3(take(9));
            self.surface_offset[i] = v3(take(3));
            self.near_contact[i].arm = v3(take(3));
            self.ell[i] = take(1)[0];
        }
    }
}

/// Ranks that are threads of one process ([`local_ranks`]): the same collectives as a
/// multi-process run, exchanged through shared memory. For tests of the decomposition and
/// for front ends without MPI.
#[derive(Debug)]
struct LocalRank {
    rank: usize,
    shared: Arc<LocalShared>,
}

#[derive(Debug)]
struct LocalShared {
    size: usize,
    barrier: std::sync::Barrier,
    slots: std::sync::Mutex<Vec<Vec<u64>>>,
}

impl LocalRank {
    /// Put `mine` in this rank's slot, wait for all, read every slot, wait again (so that
    /// no slot is overwritten before all have read it).
    fn exchange(&self, mine: Vec<u64>) -> Vec<Vec<u64>> {
        let s = &self.shared;
        s.slots.lock().expect("no rank panicked")[self.rank] = mine;
        s.barrier.wait();
        let all = s.slots.lock().expect("no rank panicked").clone();
        s.barrier.wait();
        all
    }
}

impl Collective for LocalRank {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.shared.size
    }
    fn sum_i64(&self, v: &mut [i64]) {
        let all = self.exchange(v.iter().map(|&x| x as u64).collect());
        for (k, x) in v.iter_mut().enumerate() {
            *x = all.iter().map(|a| a[k] as i64).sum();
        }
    }
    fn min_u64(&self, v: &mut [u64]) {
        let all = self.exchange(v.to_vec());
        for (k, x) in v.iter_mut().enumerate() {
            *x = all.iter().map(|a| a[k]).min().unwrap_or(*x);
        }
    }
    fn all_gather_f64(&self, send: &[f64], counts: &[usize]) -> Vec<f64> {
        debug_assert_eq!(send.len(), counts[self.rank]);
        let all = self.exchange(send.iter().map(|x| x.to_bits()).collect());
        all.iter().flatten().map(|&b| f64::from_bits(b)).collect()
    }
}

/// `size` ranks that are threads of this process: give one to each thread, each with its
/// own copy of the simulation ([`Simulation::distribute`]).
pub fn local_ranks(size: usize) -> Vec<Arc<dyn Collective>> {
    let shared = Arc::new(LocalShared {
        size,
        barrier: std::sync::Barrier::new(size),
        slots: std::sync::Mutex::new(vec![Vec::new(); size]),
    });
    (0..size)
        .map(|rank| {
            Arc::new(LocalRank {
                rank,
                shared: shared.clone(),
            }) as Arc<dyn Collective>
        })
        .collect()
}
