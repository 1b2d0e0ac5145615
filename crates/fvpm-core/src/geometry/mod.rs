//! Exact box-kernel FVPM geometry: particle volumes V_i, interaction vectors Γ_ij and
//! β_ij = Γ_ij − Γ_ji, free-surface vectors B_i, from one sweep per box face.
//!
//! Definitions (seed eqs. 3–4, `docs/theory.md` §1–2): W_i is the indicator of the open box
//! |x − x_i|_∞ < h_i, σ = Σ_k W_k the kernel count, ψ_i = W_i/σ the Shepard function, and
//!
//! * V_i = ∫ ψ_i dx,
//! * Γ_ij = ∫ W_i ∇W_j / σ² dx (i ≠ j), β_ij = Γ_ij − Γ_ji (seed eqs. 8–9),
//! * B_i = ∮ ψ_i n dS over the boundary of the union of the boxes.
//!
//! Because every ψ jumps only on planes that carry box faces, all three are sums over flat
//! face pieces and come out exact to round-off, with no quadrature.
//!
//! ## The plane rule (coincident faces)
//! On a plane x_a = c, take a piece P of area A on which the one-sided kernel values
//! W_k⁻ (k covers the side just below c) and W_k⁺ (just above) are constant, with counts
//! σ∓ = Σ_k W_k∓ and unit normal e = +e_a. The "simultaneous ramp" rule
//! (`docs/theory.md` §2.4) gives, when σ⁻ > 0 and σ⁺ > 0,
//!
//! ```text
//! Γ_ij += e A ½(W_i⁻ + W_i⁺)(W_j⁺ − W_j⁻) / (σ⁻σ⁺)                       (G1)
//! ```
//! and in all cases
//! ```text
//! 3V_i += −A (W_i⁺/σ⁺ − W_i⁻/σ⁻)(c − x_i^a)        (terms with σ = 0 dropped)   (V1)
//! B_i  += e A W_i⁻/σ⁻  if σ⁺ = 0;   B_i += −e A W_i⁺/σ⁺  if σ⁻ = 0                (B1)
//! ```
//! With a single face on the piece (the generic case, σ⁻ = σ⁺ ± 1) G1 is the seed's eq. 9,
//! Γ_ij = −Σ n_j A/(σ⁺σ⁻). With several coincident faces it is the exact limit of kernels
//! that share one smooth ramp, keeps every identity exact and does not depend on particle
//! numbering.
//!
//! ## Attribution: every term is computed by the sweep of one face, with no owner test
//! G1 is non-zero only where W_j jumps, i.e. on the faces of j, so the sweep of j's face
//! computes Γ_kj for every box k that covers the face (straddlers, and coincident faces).
//! V1 is split the same way: for a box k that straddles the plane, the identity
//! Σ_j (Γ_kj)_a = A(1/σ⁻ − 1/σ⁺) turns V1 into Σ_j (Γ_kj)_a (c − x_k^a), a "moment" that the
//! sweep of each face j stores next to Γ_kj. For the box whose own face it is, the sweep
//! adds the rest of V1 (the own-face term). Then V_i is gathered from the moments of its
//! row plus its own-face terms. B1 belongs to the face's own box.
//!
//! So the sweep of particle j writes only j's own data and j's row of the CSR list, and
//! the whole computation is parallel without atomics and bit-identical for any number of
//! threads.
//!
//! ## Cost
//! A face is partitioned once by the footprints of the boxes that cover it (2-D breakpoints),
//! σ∓ come from 2-D difference arrays, and a summed-area table of A/(σ⁻σ⁺) answers each
//! covering box's Γ in O(1): O(n + M_b M_d) per face, with n neighbours and M ≤ 2n + 2
//! breakpoints per in-plane axis.
//!
//! Implementation notes (see `docs/performance.md`, "Geometry"): the active neighbours of
//! a particle are gathered once into contiguous per-axis arrays shared by its six faces;
//! the footprint-overlap test per in-plane axis is computed once (it is the same for the
//! ±a faces), and the edges strictly inside the particle's range are sorted once per axis
//! (an integer sort of order-preserving keys, then an insertion pass on the values), so a
//! face only walks that list to pick its covers' edges and merge duplicates. The cell
//! pass handles two rows at a time (independent running sums). None of this changes a
//! single comparison or the order of any floating-point sum: the results are
//! bit-identical to the straightforward per-face version.

pub mod cloud;
pub mod error;
pub mod neighbours;

use rayon::prelude::*;

use cloud::{validate, Boxes};
use error::GeometryError;
use neighbours::Neighbours;

/// Per-particle and per-CSR-entry geometry of a box cloud (SI units).
///
/// Entry e of row p (naming neighbour q = `nb.index[e]`) holds the parts computed by the
/// sweeps of p's faces: `gamma[e]` = Γ_qp and `moment[e]`. Use [`Geometry::beta`] for
/// β_pq = Γ_pq − Γ_qp, formed so that β_qp = −β_pq exactly.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Geometry {
    /// V_i = ∫ψ_i dx (m³); 0 for inactive particles.
    pub volume: Vec<f64>,
    /// B_i = ∮ψ_i n dS over the boundary of the union of boxes (m²).
    pub boundary: Vec<[f64; 3]>,
    /// Exposed area a_i = Σ A ψ_i over i's face pieces on the free surface (m²), without
    /// the cancellation of opposite normals that |B_i| has.
    pub exposed_area: Vec<f64>,
    /// For entry e (row p, neighbour q): Γ_qp, the part of Γ due to p's faces (m²).
    pub gamma: Vec<[f64; 3]>,
    /// For entry e (row p, neighbour q): Σ over p's faces f of (Γ_qp,f)_a (c_f − x_q^a) (m³),
    /// q's share of 3V_q from the faces of p.
    pub moment: Vec<f64>,
    /// Own-face terms of 3V_i (m³), kept for the volume gather (and, with the lagged
    /// sweep, for the rows that are not swept again).
    pub own: Vec<f64>,
}

impl Geometry {
    /// β_pq for entry e of row p naming q: Γ_pq − Γ_qp = `gamma[rev[e]] − gamma[e]`.
    ///
    /// Exactly antisymmetric: the value at entry `rev[e]` is the negation of this one.
    #[inline]
    pub fn beta(&self, nb: &Neighbours, e: usize) -> [f64; 3] {
        let g_pq = self.gamma[nb.rev[e] as usize];
        let g_qp = self.gamma[e];
        [g_pq[0] - g_qp[0], g_pq[1] - g_qp[1], g_pq[2] - g_qp[2]]
    }

    /// Γ_pq for entry e of row p naming q (the part of Γ due to q's faces).
    #[inline]
    pub fn gamma_pq(&self, nb: &Neighbours, e: usize) -> [f64; 3] {
        self.gamma[nb.rev[e] as usize]
    }
}

/// Geometry of a cloud as an unordered pair list (i < j), for tests and bindings.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairGeometry {
    /// V_i (m³).
    pub volumes: Vec<f64>,
    /// B_i (m²).
    pub boundary: Vec<[f64; 3]>,
    /// Exposed area a_i (m²).
    pub exposed_area: Vec<f64>,
    /// Pairs (i, j), i < j, whose boxes overlap or touch, in ascending order.
    pub pairs: Vec<[u32; 2]>,
    /// Γ_ij for each pair (m²).
    pub gamma_ij: Vec<[f64; 3]>,
    /// Γ_ji for each pair (m²).
    pub gamma_ji: Vec<[f64; 3]>,
}

/// Validate a cloud, find its neighbours and compute its exact geometry as a pair list.
///
/// Every particle is active. Errors name the offending particle.
pub fn box_geometry(x: &[[f64; 3]], h: &[f64]) -> Result<PairGeometry, GeometryError> {
    validate(x, h)?;
    let boxes = Boxes::new(x, h);
    let active = vec![true; x.len()];
    let nb = neighbours::build(&boxes.lo, &boxes.hi, &active, 0.0);
    let g = compute(&boxes, x, &active, &nb);
    Ok(to_pairs(&nb, &g))
}

/// List the pairs i < j of a CSR neighbour list with their Γ_ij and Γ_ji.
pub fn to_pairs(nb: &Neighbours, g: &Geometry) -> PairGeometry {
    let mut out = PairGeometry {
        volumes: g.volume.clone(),
        boundary: g.boundary.clone(),
        exposed_area: g.exposed_area.clone(),
        ..Default::default()
    };
    for p in 0..nb.len() {
        for e in nb.row(p) {
            let q = nb.index[e];
            if (q as usize) > p {
                out.pairs.push([p as u32, q]);
                out.gamma_ij.push(g.gamma_pq(nb, e));
                out.gamma_ji.push(g.gamma[e]);
            }
        }
    }
    out
}

/// Compute V, Γ (per CSR entry), B and the exposed areas for the boxes of a cloud.
///
/// `x` are the kernel centres the boxes were made from (used for the volume moments),
/// `nb` must list every active pair whose boxes overlap or touch (a larger list, e.g. with
/// a Verlet skin, is fine: extra pairs get Γ = 0). Inactive particles are skipped.
pub fn compute(boxes: &Boxes, x: &[[f64; 3]], active: &[bool], nb: &Neighbours) -> Geometry {
    let mut g = Geometry::default();
    compute_into(&mut g, boxes, x, active, nb);
    g
}

/// Particles per parallel task; fixed so that the split never depends on the thread count.
const BLOCK: usize = 64;

/// [`compute`] into existing buffers (no allocation once sized).
pub fn compute_into(
    g: &mut Geometry,
    boxes: &Boxes,
    x: &[[f64; 3]],
    active: &[bool],
    nb: &Neighbours,
) {
    compute_rows(g, None, None, boxes, x, active, nb);
}

/// What the lagged sweep (G2, `docs/theory.md` §2.6) remembers of each row's last sweep.
///
/// A row's sweep depends only on the boxes of the row (the particle and every box that
/// can cover one of its faces), and only on their positions *relative to the particle's
/// box*: Γ, the moments, the own-face term, B and the exposed area are invariant under a
/// common translation. So a row whose boxes have kept their relative placement to within
/// `tol · h_p` since its last sweep keeps that sweep's numbers, which then differ from an
/// exact sweep of the current boxes by O(tol) (relative), never more: the comparison is
/// with the boxes at the row's own last sweep, so the lag does not accumulate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SweepMemory {
    /// Per CSR entry e of row p naming q, at p's last sweep: lo_q − lo_p and hi_q − hi_p
    /// per axis (m).
    pub rel: Vec<[f64; 6]>,
    /// Per row, at its last sweep: hi_p − lo_p per axis (m).
    pub width: Vec<[f64; 3]>,
    /// Per row: its stored numbers come from a sweep of the current row layout (false:
    /// sweep it at the next update whatever the tolerance).
    pub valid: Vec<bool>,
}

impl SweepMemory {
    /// Forget every row: the next update sweeps them all.
    pub fn invalidate(&mut self) {
        self.valid.iter_mut().for_each(|v| *v = false);
    }

    /// Carry the rows whose entries are unchanged across a neighbour rebuild from `old`
    /// to `new` (same neighbour indices in the same order), with their Γ and moments in
    /// `g`; every other row is marked for a sweep. The per-row numbers (own-face term, B,
    /// exposed area) stay where they are, row p being particle p in both lists.
    pub fn carry_over(&mut self, g: &mut Geometry, old: &Neighbours, new: &Neighbours) {
        let (n_old, n) = (old.len(), new.len());
        let m = new.index.len();
        let mut gamma = vec![[0.0; 3]; m];
        let mut moment = vec![0.0; m];
        let mut rel = vec![[0.0; 6]; m];
        let mut valid = vec![false; n];
        let sized = self.rel.len() == old.index.len()
            && self.valid.len() == n_old
            && g.gamma.len() == old.index.len();
        if sized {
            for (p, keep) in valid.iter_mut().enumerate().take(n_old) {
                let (ro, rn) = (old.row(p), new.row(p));
                if !self.valid[p] || old.index[ro.clone()] != new.index[rn.clone()] {
                    continue;
                }
                *keep = true;
                gamma[rn.clone()].copy_from_slice(&g.gamma[ro.clone()]);
                moment[rn.clone()].copy_from_slice(&g.moment[ro.clone()]);
                rel[rn].copy_from_slice(&self.rel[ro]);
            }
        }
        g.gamma = gamma;
        g.moment = moment;
        self.rel = rel;
        self.valid = valid;
        self.width.resize(n, [0.0; 3]);
    }
}

/// [`compute_into`] that sweeps only the rows whose boxes have moved relative to each
/// other by more than `tol` times the row's half-width since their last sweep, and the
/// rows p with `always[p]` (G2; `always` may be empty); the other rows keep their stored
/// Γ, moments, own-face terms, B and exposed areas. The volumes are gathered from all
/// rows as always. `tol = 0` sweeps every row that moved at all. Returns the number of
/// rows swept.
#[allow(clippy::too_many_arguments)]
pub fn compute_lagged_into(
    g: &mut Geometry,
    mem: &mut SweepMemory,
    tol: f64,
    always: &[bool],
    boxes: &Boxes,
    x: &[[f64; 3]],
    active: &[bool],
    nb: &Neighbours,
) -> usize {
    compute_rows(g, Some((mem, tol, always)), None, boxes, x, active, nb)
}

/// [`compute_into`] (`lag` = None) or [`compute_lagged_into`] (`lag` = the memory, the
/// tolerance and the rows always swept) of the rows p with `rows[p]` only: a distributed
/// run's share, with the rows its own ones read. The other rows keep what they held (the
/// lag's memory included). The volumes are gathered for every row, and are right for those
/// whose own and neighbours' rows are swept. Returns the number of rows swept.
pub fn compute_share_into(
    g: &mut Geometry,
    lag: Option<(&mut SweepMemory, f64, &[bool])>,
    rows: &[bool],
    boxes: &Boxes,
    x: &[[f64; 3]],
    active: &[bool],
    nb: &Neighbours,
) -> usize {
    compute_rows(g, lag, Some(rows), boxes, x, active, nb)
}

/// The relative placement of row p's boxes now, compared with its last sweep: `true` if
/// every offset moved by at most `lim`.
fn row_unmoved(
    p: usize,
    boxes: &Boxes,
    nb: &Neighbours,
    rel: &[[f64; 6]],
    width: &[f64; 3],
    lim: f64,
) -> bool {
    let (lo, hi) = (&boxes.lo[p], &boxes.hi[p]);
    if (0..3).any(|a| ((hi[a] - lo[a]) - width[a]).abs() > lim) {
        return false;
    }
    let base = nb.offsets[p];
    nb.row(p).all(|e| {
        let q = nb.index[e] as usize;
        let r = &rel[e - base];
        (0..3).all(|a| {
            ((boxes.lo[q][a] - lo[a]) - r[a]).abs() <= lim
                && ((boxes.hi[q][a] - hi[a]) - r[3 + a]).abs() <= lim
        })
    })
}

/// Row p's offsets now, as [`SweepMemory::rel`] stores them.
fn row_offsets(p: usize, boxes: &Boxes, nb: &Neighbours, rel: &mut [[f64; 6]]) {
    let (lo, hi) = (&boxes.lo[p], &boxes.hi[p]);
    for (e, r) in nb.row(p).zip(rel.iter_mut()) {
        let q = nb.index[e] as usize;
        *r = std::array::from_fn(|k| {
            if k < 3 {
                boxes.lo[q][k] - lo[k]
            } else {
                boxes.hi[q][k - 3] - hi[k - 3]
            }
        });
    }
}

fn compute_rows(
    g: &mut Geometry,
    mut lag: Option<(&mut SweepMemory, f64, &[bool])>,
    mask: Option<&[bool]>,
    boxes: &Boxes,
    x: &[[f64; 3]],
    active: &[bool],
    nb: &Neighbours,
) -> usize {
    let n = boxes.len();
    assert_eq!(
        nb.len(),
        n,
        "neighbour list has {} rows for {n} boxes",
        nb.len()
    );
    assert_eq!(x.len(), n);
    assert_eq!(active.len(), n);
    let m = nb.index.len();
    g.volume.resize(n, 0.0);
    g.boundary.resize(n, [0.0; 3]);
    g.exposed_area.resize(n, 0.0);
    g.own.resize(n, 0.0);
    g.gamma.resize(m, [0.0; 3]);
    g.moment.resize(m, 0.0);

    // the lag's memory must describe this very list; if it does not, sweep everything
    let mut empty_rel: Vec<[f64; 6]> = Vec::new();
    let mut empty_width: Vec<[f64; 3]> = Vec::new();
    let mut empty_valid: Vec<bool> = Vec::new();
    let mut always: &[bool] = &[];
    let (rel_all, width_all, valid_all, lim_per_h) = match lag.as_mut() {
        Some((mem, tol, alw)) => {
            always = alw;
            if mem.rel.len() != m || mem.valid.len() != n || mem.width.len() != n {
                mem.rel.clear();
                mem.rel.resize(m, [0.0; 6]);
                mem.width.clear();
                mem.width.resize(n, [0.0; 3]);
                mem.valid.clear();
                mem.valid.resize(n, false);
            }
            (&mut mem.rel, &mut mem.width, &mut mem.valid, Some(*tol))
        }
        None => (&mut empty_rel, &mut empty_width, &mut empty_valid, None),
    };
    let swept = std::sync::atomic::AtomicUsize::new(0);

    // Phase 1: the face sweeps of each particle write its own data and its own CSR row.
    {
        let mut tasks = Vec::with_capacity(n.div_ceil(BLOCK));
        let mut gamma: &mut [[f64; 3]] = &mut g.gamma;
        let mut moment: &mut [f64] = &mut g.moment;
        let mut own: &mut [f64] = &mut g.own;
        let mut bnd: &mut [[f64; 3]] = &mut g.boundary;
        let mut exp: &mut [f64] = &mut g.exposed_area;
        let mut rel: &mut [[f64; 6]] = rel_all;
        let mut width: &mut [[f64; 3]] = width_all;
        let mut valid: &mut [bool] = valid_all;
        let lagged = lim_per_h.is_some();
        let mut p0 = 0;
        while p0 < n {
            let p1 = (p0 + BLOCK).min(n);
            let len = nb.offsets[p1] - nb.offsets[p0];
            let (ga, gr) = std::mem::take(&mut gamma).split_at_mut(len);
            let (mo, mr) = std::mem::take(&mut moment).split_at_mut(len);
            let (ow, or) = std::mem::take(&mut own).split_at_mut(p1 - p0);
            let (bo, br) = std::mem::take(&mut bnd).split_at_mut(p1 - p0);
            let (ex, er) = std::mem::take(&mut exp).split_at_mut(p1 - p0);
            let (re, rr) = std::mem::take(&mut rel).split_at_mut(if lagged { len } else { 0 });
            let (wi, wr) =
                std::mem::take(&mut width).split_at_mut(if lagged { p1 - p0 } else { 0 });
            let (va, vr) =
                std::mem::take(&mut valid).split_at_mut(if lagged { p1 - p0 } else { 0 });
            gamma = gr;
            moment = mr;
            own = or;
            bnd = br;
            exp = er;
            rel = rr;
            width = wr;
            valid = vr;
            tasks.push((p0, p1, ga, mo, ow, bo, ex, re, wi, va));
            p0 = p1;
        }
        tasks.into_par_iter().for_each_init(
            FaceScratch::default,
            |scratch, (p0, p1, ga, mo, ow, bo, ex, re, wi, va)| {
                let base = nb.offsets[p0];
                let mut count = 0;
                for p in p0..p1 {
                    if mask.is_some_and(|m| !m[p]) {
                        continue;
                    }
                    let r = nb.row(p);
                    let rows = r.start - base..r.end - base;
                    if let Some(tol) = lim_per_h {
                        let k = p - p0;
                        let (lo, hi) = (&boxes.lo[p], &boxes.hi[p]);
                        let half =
                            0.5 * (0..3).map(|a| hi[a] - lo[a]).fold(f64::INFINITY, f64::min);
                        let forced = always.get(p).copied().unwrap_or(false);
                        if va[k]
                            && !forced
                            && row_unmoved(p, boxes, nb, &re[rows.clone()], &wi[k], tol * half)
                        {
                            continue;
                        }
                        row_offsets(p, boxes, nb, &mut re[rows.clone()]);
                        wi[k] = std::array::from_fn(|a| hi[a] - lo[a]);
                        va[k] = true;
                    }
                    count += 1;
                    let out = ParticleOut {
                        gamma: &mut ga[rows.clone()],
                        moment: &mut mo[rows],
                    };
                    let (o, b, a) = sweep_particle(p, boxes, x, active, nb, out, scratch);
                    ow[p - p0] = o;
                    bo[p - p0] = b;
                    ex[p - p0] = a;
                }
                swept.fetch_add(count, std::sync::atomic::Ordering::Relaxed);
            },
        );
    }

    // Phase 2: gather the volumes, 3V_i = own_i + Σ_{entries e of row i} moment[rev e].
    let own = &g.own;
    let moment = &g.moment;
    g.volume.par_iter_mut().enumerate().for_each(|(i, v)| {
        if !active[i] {
            *v = 0.0;
            return;
        }
        let mut s = own[i];
        for e in nb.row(i) {
            s += moment[nb.rev[e] as usize];
        }
        *v = s / 3.0;
    });
    swept.into_inner()
}

/// A box that covers part of the face being swept.
#[derive(Debug, Clone, Copy, Default)]
struct Cover {
    /// Index of the box in the particle's local neighbour arrays ([`Local`]).
    i: u32,
    /// One-sided kernel values just below and just above the plane (0 or 1).
    wm: i32,
    wp: i32,
    /// Index ranges of the footprint on the face's breakpoint grid: [b0, b1) × [d0, d1).
    b0: u32,
    b1: u32,
    d0: u32,
    d1: u32,
}

/// The active neighbours of the swept particle, gathered once per particle into
/// contiguous arrays (structure of arrays, in row order) and shared by its six faces.
#[derive(Default)]
struct Local {
    /// lo, hi and centre of each neighbour, per axis.
    lo: [Vec<f64>; 3],
    hi: [Vec<f64>; 3],
    x: [Vec<f64>; 3],
    /// Entry of the swept particle's row naming the neighbour, relative to the row start.
    slot: Vec<u32>,
    /// Particle index of the neighbour.
    k: Vec<u32>,
    /// `ov[b][i]`: the neighbour's range on axis b overlaps the particle's with positive
    /// length (`lo < hi_j` and `hi > lo_j`); the footprint test of a face of axis a is
    /// `ov[b] & ov[d]`, the same for both faces of the axis.
    ov: [Vec<bool>; 3],
    /// Work array for the sort: the sort keys of the inside edges of one axis.
    keys: Vec<u64>,
    /// The edge values by tag.
    vals: Vec<f64>,
    /// The inside edges of each axis, sorted by value, as (value, 2i + (0 low | 1 high)).
    sorted: [Vec<(f64, u32)>; 3],
    /// `group[b][t]`: the number of distinct values before `sorted[b][t].0`, so equal
    /// edges share a group.
    group: [Vec<u32>; 3],
    /// Γ (component per axis) and volume moment accumulated for each neighbour.
    gamma: Vec<[f64; 3]>,
    moment: Vec<f64>,
}

impl Local {
    /// Gather the active neighbours of particle j and sort their inside edges per axis.
    fn gather(
        &mut self,
        j: usize,
        boxes: &Boxes,
        x: &[[f64; 3]],
        active: &[bool],
        nb: &Neighbours,
    ) {
        let (lo, hi) = (&boxes.lo, &boxes.hi);
        let row = nb.row(j);
        let row0 = row.start;
        self.slot.clear();
        self.k.clear();
        for e in row {
            let k = nb.index[e];
            self.slot.push((e - row0) as u32);
            self.k.push(k);
            // inactive neighbours are dropped: the slot is overwritten by the next one
            let drop = usize::from(!active[k as usize]);
            self.slot.truncate(self.slot.len() - drop);
            self.k.truncate(self.k.len() - drop);
        }
        for a in 0..3 {
            let ks = &self.k;
            self.lo[a].clear();
            self.lo[a].extend(ks.iter().map(|&k| lo[k as usize][a]));
            self.hi[a].clear();
            self.hi[a].extend(ks.iter().map(|&k| hi[k as usize][a]));
            self.x[a].clear();
            self.x[a].extend(ks.iter().map(|&k| x[k as usize][a]));
        }
        let n = self.slot.len();
        self.gamma.clear();
        self.gamma.resize(n, [0.0; 3]);
        self.moment.clear();
        self.moment.resize(n, 0.0);
        for b in 0..3 {
            let (r0, r1) = (lo[j][b], hi[j][b]);
            let (l, h) = (&self.lo[b], &self.hi[b]);
            let ov = &mut self.ov[b];
            ov.clear();
            ov.extend(l.iter().zip(h).map(|(&l, &h)| (l < r1) & (h > r0)));
            // the inside edges, sorted by an integer key: the value's order-preserving
            // bits with the lowest few replaced by the tag (a branch-free sort of u64), then
            // an insertion sort by the values themselves fixes the order of values that
            // differ only in the lowest bits (few moves, predictable branches)
            let tag_bits = usize::BITS - (2 * n).leading_zeros();
            let mask = (1u64 << tag_bits) - 1;
            let keys = &mut self.keys;
            keys.clear();
            keys.resize(2 * n, 0);
            let vals = &mut self.vals;
            vals.clear();
            vals.resize(2 * n, 0.0);
            let mut m = 0;
            for i in 0..n {
                for (t, v) in [(2 * i, l[i]), (2 * i + 1, h[i])] {
                    vals[t] = v;
                    let bits = v.to_bits();
                    let flip = (((bits as i64) >> 63) as u64) | (1 << 63);
                    keys[m] = ((bits ^ flip) & !mask) | t as u64;
                    m += usize::from((r0 < v) & (v < r1));
                }
            }
            keys.truncate(m);
            keys.sort_unstable();
            let sorted = &mut self.sorted[b];
            sorted.clear();
            sorted.extend(keys.iter().map(|&key| {
                let t = (key & mask) as usize;
                (vals[t], t as u32)
            }));
            sort_edges(sorted);
            let group = &mut self.group[b];
            group.clear();
            let mut g = 0u32;
            let mut last = r0;
            for &(v, _) in sorted.iter() {
                g += u32::from(v != last);
                last = v;
                group.push(g);
            }
        }
    }
}

/// Sort edges by value (there are no NaNs; the order among equal values does not matter,
/// they become one breakpoint). Insertion sort, for nearly sorted input.
fn sort_edges(v: &mut [(f64, u32)]) {
    for i in 1..v.len() {
        let cur = v[i];
        if v[i - 1].0 > cur.0 {
            let mut k = i;
            while k > 0 && v[k - 1].0 > cur.0 {
                v[k] = v[k - 1];
                k -= 1;
            }
            v[k] = cur;
        }
    }
}

/// Reusable buffers for the face sweeps of one thread.
#[derive(Default)]
struct FaceScratch {
    local: Local,
    cover: Vec<Cover>,
    /// Per neighbour: covers part of the face being swept.
    keep: Vec<bool>,
    xb: Vec<f64>,
    xd: Vec<f64>,
    /// Breakpoint index of each edge (by tag 2i + side) per in-plane axis. The edges
    /// outside the particle's range keep the defaults 0 (low) and `u32::MAX` (high,
    /// clipped to the last breakpoint), set once per particle.
    rank: [Vec<u32>; 3],
    /// 2-D difference arrays; kept all zero between faces (only the entries a face sets
    /// are cleared afterwards).
    dm: Vec<i32>,
    dp: Vec<i32>,
    acc_m: Vec<i32>,
    acc_p: Vec<i32>,
    sat: Vec<f64>,
    /// Widths of the cells along the second in-plane axis.
    wd: Vec<f64>,
    tables: Tables,
}

/// The output slices of one particle's CSR row.
struct ParticleOut<'a> {
    gamma: &'a mut [[f64; 3]],
    moment: &'a mut [f64],
}

/// Sweep the six faces of particle j: fills j's row of Γ and moments, returns
/// (own-face part of 3V_j, B_j, exposed area a_j).
fn sweep_particle(
    j: usize,
    boxes: &Boxes,
    x: &[[f64; 3]],
    active: &[bool],
    nb: &Neighbours,
    out: ParticleOut<'_>,
    s: &mut FaceScratch,
) -> (f64, [f64; 3], f64) {
    for v in out.gamma.iter_mut() {
        *v = [0.0; 3];
    }
    for v in out.moment.iter_mut() {
        *v = 0.0;
    }
    if !active[j] {
        return (0.0, [0.0; 3], 0.0);
    }
    s.local.gather(j, boxes, x, active, nb);
    for r in s.rank.iter_mut() {
        r.clear();
        r.resize(2 * s.local.slot.len(), 0);
        for p in r.chunks_exact_mut(2) {
            p[1] = u32::MAX;
        }
    }
    let mut own = 0.0;
    let mut bvec = [0.0; 3];
    let mut exposed = 0.0;
    for (a, bv) in bvec.iter_mut().enumerate() {
        for side in [-1i32, 1] {
            let f = sweep_face(j, a, side, boxes, x, s);
            *bv += f.boundary;
            exposed += f.exposed;
            // Γ of each covering box (G1) and its volume moment.
            let c = f.plane;
            let dwj = f.dw_j;
            let loc = &mut s.local;
            own += f.own;
            let stride = s.xd.len();
            for cv in &s.cover {
                let q = sat_query(&s.sat, stride, cv.b0, cv.b1, cv.d0, cv.d1);
                // ½(W_k⁻ + W_k⁺)(W_j⁺ − W_j⁻) Σ A/(σ⁻σ⁺), along e = +e_a  (G1)
                let gk = 0.5 * f64::from(cv.wm + cv.wp) * dwj * q;
                let i = cv.i as usize;
                loc.gamma[i][a] += gk;
                loc.moment[i] += gk * (c - loc.x[a][i]);
            }
        }
    }
    let loc = &s.local;
    for (i, &sl) in loc.slot.iter().enumerate() {
        out.gamma[sl as usize] = loc.gamma[i];
        out.moment[sl as usize] = loc.moment[i];
    }
    (own, bvec, exposed)
}

/// What the sweep of one face returns besides the per-cover SAT in the scratch.
struct FaceSums {
    /// The plane coordinate c.
    plane: f64,
    /// W_j⁺ − W_j⁻ for the swept box (−1 on its high face, +1 on its low face).
    dw_j: f64,
    /// Own-face part of 3V_j on this face.
    own: f64,
    /// Component a of B_j from this face.
    boundary: f64,
    /// Exposed area of this face (weighted by ψ_j).
    exposed: f64,
}

/// The breakpoints of one in-plane axis of a face: walk the particle's sorted inside
/// edges, keep those of covering boxes, merge exact duplicates (edges of one group).
/// `xs` becomes [r0, distinct kept edges ascending, r1] and `rank[tag]` the breakpoint
/// index of each kept edge. Returns the number of cells. Branch-free, with integer
/// selects only: whether an edge counts is unpredictable.
fn breakpoints(
    sorted: &[(f64, u32)],
    group: &[u32],
    keep: &[bool],
    r0: f64,
    r1: f64,
    xs: &mut Vec<f64>,
    rank: &mut [u32],
) -> usize {
    xs.clear();
    xs.resize(sorted.len() + 2, r0);
    let mut m = 0usize;
    // groups start at 1, so the first kept edge always opens a breakpoint
    let mut last = 0u32;
    for (&(v, tag), &g) in sorted.iter().zip(group) {
        let kept = keep[(tag >> 1) as usize];
        let new = kept & (g != last);
        xs[m + 1] = v;
        m += usize::from(new);
        last = if kept { g } else { last };
        rank[tag as usize] = m as u32;
    }
    xs[m + 1] = r1;
    xs.truncate(m + 2);
    m + 1
}

/// Classify the neighbours for the face on plane c of axis a by the §1.1 comparisons
/// W⁻ = [lo < c ≤ hi], W⁺ = [lo ≤ c < hi], with a positive-area footprint overlap (edge
/// contact carries no area). Sets `keep[i]` and lists the covering boxes in `cover`;
/// returns their number and whether they are all straddlers (the generic case). Written
/// without branches (the outcome is unpredictable): every slot is filled and the length
/// advances only when it counts.
fn classify(
    la: &[f64],
    ha: &[f64],
    ovb: &[bool],
    ovd: &[bool],
    c: f64,
    keep: &mut [bool],
    cover: &mut [Cover],
) -> (usize, bool) {
    let n = keep.len();
    let (la, ha, ovb, ovd, cover) = (&la[..n], &ha[..n], &ovb[..n], &ovd[..n], &mut cover[..n]);
    let mut nc = 0usize;
    let mut straddlers_only = true;
    for i in 0..n {
        let (lka, hka) = (la[i], ha[i]);
        let wm = (lka < c) & (c <= hka);
        let wp = (lka <= c) & (c < hka);
        let k = (wm | wp) & ovb[i] & ovd[i];
        keep[i] = k;
        cover[nc] = Cover {
            i: i as u32,
            wm: i32::from(wm),
            wp: i32::from(wp),
            ..Cover::default()
        };
        straddlers_only &= !k | (wm & wp);
        nc += usize::from(k);
    }
    (nc, straddlers_only)
}

/// Each cover's index range on the face's grid, from the ranks of its edges (the
/// defaults 0 and `u32::MAX` for edges outside the face, clipped to the last breakpoint).
fn cover_ranges(cover: &mut [Cover], rank_b: &[u32], rank_d: &[u32], mb: u32, md: u32) {
    for cv in cover.iter_mut() {
        let t = 2 * cv.i as usize;
        cv.b0 = rank_b[t];
        cv.b1 = rank_b[t + 1].min(mb);
        cv.d0 = rank_d[t];
        cv.d1 = rank_d[t + 1].min(md);
    }
}

/// Add the covers' footprints to the difference arrays: every cover to `dm` (GENERIC,
/// the straddler count), or W⁻ to `dm` and W⁺ to `dp`.
fn scatter_diff<const GENERIC: bool>(
    cover: &[Cover],
    dm: &mut [i32],
    dp: &mut [i32],
    stride: usize,
) {
    for cv in cover {
        let (b0, b1, d0, d1) = (
            cv.b0 as usize * stride,
            cv.b1 as usize * stride,
            cv.d0 as usize,
            cv.d1 as usize,
        );
        let wm = if GENERIC { 1 } else { cv.wm };
        dm[b0 + d0] += wm;
        dm[b1 + d0] -= wm;
        dm[b0 + d1] -= wm;
        dm[b1 + d1] += wm;
        if !GENERIC {
            let wp = cv.wp;
            dp[b0 + d0] += wp;
            dp[b1 + d0] -= wp;
            dp[b0 + d1] -= wp;
            dp[b1 + d1] += wp;
        }
    }
}

/// Reset the entries [`scatter_diff`] set.
fn clear_diff(cover: &[Cover], diff: &mut [i32], stride: usize) {
    for cv in cover {
        let (b0, b1, d0, d1) = (
            cv.b0 as usize * stride,
            cv.b1 as usize * stride,
            cv.d0 as usize,
            cv.d1 as usize,
        );
        diff[b0 + d0] = 0;
        diff[b1 + d0] = 0;
        diff[b0 + d1] = 0;
        diff[b1 + d1] = 0;
    }
}

/// Partition face (a, side) of box j by the boxes covering it and accumulate the plane
/// rule over the cells. Leaves the covering boxes and the summed-area table of A/(σ⁻σ⁺)
/// in the scratch.
#[inline(never)]
fn sweep_face(
    j: usize,
    a: usize,
    side: i32,
    boxes: &Boxes,
    x: &[[f64; 3]],
    s: &mut FaceScratch,
) -> FaceSums {
    let (lo, hi) = (&boxes.lo, &boxes.hi);
    let b = (a + 1) % 3;
    let d = (a + 2) % 3;
    let c = if side > 0 { hi[j][a] } else { lo[j][a] };
    // One-sided values of j itself: its high face has j below, its low face j above.
    let (wjm, wjp) = if side > 0 { (1, 0) } else { (0, 1) };
    let (rb0, rb1, rd0, rd1) = (lo[j][b], hi[j][b], lo[j][d], hi[j][d]);
    let loc = &s.local;
    let n = loc.slot.len();

    // 1. The boxes covering part of the face, classified by the §1.1 comparisons
    //    W⁻ = [lo < c ≤ hi], W⁺ = [lo ≤ c < hi], with a positive-area footprint overlap
    //    (edge contact carries no area). Written without branches (the outcome is
    //    unpredictable): every slot is filled and the length advances only when it counts.
    s.cover.resize(n, Cover::default());
    s.keep.resize(n, false);
    let (nc, generic) = classify(
        &loc.lo[a],
        &loc.hi[a],
        &loc.ov[b],
        &loc.ov[d],
        c,
        &mut s.keep,
        &mut s.cover,
    );
    s.cover.truncate(nc);
    // 2. Breakpoints (sorted, exact duplicates merged) and each footprint's index range.
    let [rank0, rank1, rank2] = &mut s.rank;
    let (rank_b, rank_d) = match a {
        0 => (rank1, rank2),
        1 => (rank2, rank0),
        _ => (rank0, rank1),
    };
    let mb = breakpoints(
        &loc.sorted[b],
        &loc.group[b],
        &s.keep,
        rb0,
        rb1,
        &mut s.xb,
        rank_b,
    );
    let md = breakpoints(
        &loc.sorted[d],
        &loc.group[d],
        &s.keep,
        rd0,
        rd1,
        &mut s.xd,
        rank_d,
    );
    cover_ranges(&mut s.cover, rank_b, rank_d, mb as u32, md as u32);
    let arm = c - x[j][a];
    let dwj = wjp - wjm;
    s.tables.ensure(s.cover.len() + 2);
    s.wd.clear();
    s.wd.extend(s.xd.windows(2).map(|w| w[1] - w[0]));
    let stride = md + 1;
    let size = (mb + 1) * stride;
    // 2-D difference arrays: of the straddler count (generic case), or of σ⁻ and σ⁺
    // without j (coincident faces present). They are all zero on entry.
    if s.dm.len() < size {
        s.dm.resize(size, 0);
    }
    if generic {
        scatter_diff::<true>(&s.cover, &mut s.dm[..size], &mut [], stride);
    } else {
        if s.dp.len() < size {
            s.dp.resize(size, 0);
        }
        scatter_diff::<false>(&s.cover, &mut s.dm[..size], &mut s.dp[..size], stride);
    }

    // 3. One pass over the cells: prefix sums give the counts, then the plane rule per
    //    cell and the summed-area table of w = A/(σ⁻σ⁺). Reciprocals come from tables
    //    with 1/0 := 0, which drops the σ = 0 terms of V1 and G1 without a branch.
    s.acc_m.clear();
    s.acc_m.resize(md, 0);
    // the table's first row and column are zero; the cell pass writes the rest
    if s.sat.len() < size {
        s.sat.resize(size, 0.0);
    }
    s.sat[..stride].fill(0.0);
    for ib in 1..=mb {
        s.sat[ib * stride] = 0.0;
    }
    let sums = if generic {
        cells_generic(
            &s.xb,
            &s.wd,
            &s.dm,
            &mut s.acc_m,
            &mut s.sat,
            &s.tables,
            stride,
        )
    } else {
        s.acc_p.clear();
        s.acc_p.resize(md, 0);
        cells_coincident(
            &s.xb,
            &s.wd,
            &s.dm,
            &s.dp,
            &mut s.acc_m,
            &mut s.acc_p,
            &mut s.sat,
            &s.tables,
            stride,
            wjm,
            wjp,
        )
    };
    // restore the all-zero difference arrays
    clear_diff(&s.cover, &mut s.dm[..size], stride);
    if !generic {
        clear_diff(&s.cover, &mut s.dp[..size], stride);
    }
    // the generic sums are for j's high face; its low face mirrors them (σ⁻ ↔ σ⁺)
    let sgn = if generic { f64::from(-dwj) } else { 1.0 };
    FaceSums {
        plane: c,
        dw_j: f64::from(dwj),
        own: arm * sgn * sums.own,
        boundary: sgn * sums.boundary,
        exposed: sums.exposed,
    }
}

/// Sums over the cells of one face, before the factors (c − x_j^a) and the side's sign.
struct CellSums {
    own: f64,
    boundary: f64,
    exposed: f64,
}

/// Reciprocal tables indexed by kernel counts.
#[derive(Default)]
struct Tables {
    /// inv[k] = 1/k, inv[0] = 0.
    inv: Vec<f64>,
    /// pair[k] = 1/(k(k+1)), pair[0] = 0: A/(σ⁻σ⁺) for k straddlers on a single face.
    pair: Vec<f64>,
    /// one[k] = 1/(k+1): ψ_j on j's side of a single face with k straddlers.
    one: Vec<f64>,
    /// exposed[k] = 1 if k = 0 (no straddler: the face is on the free surface).
    exposed: Vec<f64>,
    /// [pair, one, exposed, 0] per k, for the generic cell loop (one bounds check and one
    /// cache line per lookup).
    generic: Vec<[f64; 4]>,
}

impl Tables {
    fn ensure(&mut self, n: usize) {
        while self.inv.len() < n {
            let k = self.inv.len() as f64;
            self.inv.push(if k == 0.0 { 0.0 } else { 1.0 / k });
            self.pair
                .push(if k == 0.0 { 0.0 } else { 1.0 / (k * (k + 1.0)) });
            self.one.push(1.0 / (k + 1.0));
            self.exposed.push(if k == 0.0 { 1.0 } else { 0.0 });
            let i = self.inv.len() - 1;
            self.generic
                .push([self.pair[i], self.one[i], self.exposed[i], 0.0]);
        }
    }
}

/// The cells of a face covered only by straddlers besides j (generic case): with k
/// straddlers σ = k + 1 on j's side and k on the other, so G1 is A/(k(k+1)) (seed eq. 9)
/// and V1 is A/(k+1) (× the arm); computed for the high face, mirrored for the low face.
#[inline(never)]
fn cells_generic(
    xb: &[f64],
    wd: &[f64],
    diff: &[i32],
    acc: &mut [i32],
    sat: &mut [f64],
    t: &Tables,
    stride: usize,
) -> CellSums {
    let md = wd.len();
    let mb = xb.len() - 1;
    let (mut own, mut exposed) = (0.0, 0.0);
    let acc = &mut acc[..md];
    let tab = &t.generic[..];
    // Two rows at a time: the running sums along a row are serial, so two independent
    // rows halve the latency per cell. Every sum is formed in the same order as one row
    // at a time would.
    let mut ib = 0;
    while ib + 2 <= mb {
        let (wb0, wb1) = (xb[ib + 1] - xb[ib], xb[ib + 2] - xb[ib + 1]);
        let d0 = &diff[ib * stride..ib * stride + md];
        let d1 = &diff[(ib + 1) * stride..(ib + 1) * stride + md];
        let (head, tail) = sat.split_at_mut((ib + 1) * stride);
        let prev = &head[ib * stride + 1..ib * stride + 1 + md];
        let (c0, c1) = tail.split_at_mut(stride);
        let (c0, c1) = (&mut c0[1..1 + md], &mut c1[1..1 + md]);
        let (mut run0, mut run1) = (0i32, 0i32);
        let (mut rw0, mut rw1) = (0.0, 0.0);
        let (mut own0, mut own1, mut exp0, mut exp1) = (0.0, 0.0, 0.0, 0.0);
        for id in 0..md {
            run0 += d0[id];
            run1 += d1[id];
            let k0 = acc[id] + run0;
            let k1 = k0 + run1;
            acc[id] = k1;
            let w = wd[id];
            let (t0, t1) = (tab[k0 as usize], tab[k1 as usize]);
            rw0 += w * t0[0];
            rw1 += w * t1[0];
            own0 += w * t0[1];
            own1 += w * t1[1];
            exp0 += w * t0[2];
            exp1 += w * t1[2];
            let s0 = prev[id] + wb0 * rw0;
            c0[id] = s0;
            c1[id] = s0 + wb1 * rw1;
        }
        own += wb0 * own0;
        exposed += wb0 * exp0;
        own += wb1 * own1;
        exposed += wb1 * exp1;
        ib += 2;
    }
    if ib < mb {
        let wb = xb[ib + 1] - xb[ib];
        let drow = &diff[ib * stride..ib * stride + md];
        let (head, tail) = sat.split_at_mut((ib + 1) * stride);
        let prev = &head[ib * stride + 1..ib * stride + 1 + md];
        let cur = &mut tail[1..1 + md];
        let mut run = 0i32;
        let mut run_w = 0.0;
        let (mut row_own, mut row_exp) = (0.0, 0.0);
        for id in 0..md {
            run += drow[id];
            acc[id] += run;
            let tk = tab[acc[id] as usize];
            run_w += wd[id] * tk[0];
            row_own += wd[id] * tk[1];
            row_exp += wd[id] * tk[2];
            cur[id] = prev[id] + wb * run_w;
        }
        own += wb * row_own;
        exposed += wb * row_exp;
    }
    CellSums {
        own,
        boundary: exposed,
        exposed,
    }
}

/// The cells of a face on which other faces lie in the same plane: the full plane rule.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn cells_coincident(
    xb: &[f64],
    wd: &[f64],
    dm: &[i32],
    dp: &[i32],
    acc_m: &mut [i32],
    acc_p: &mut [i32],
    sat: &mut [f64],
    t: &Tables,
    stride: usize,
    wjm: i32,
    wjp: i32,
) -> CellSums {
    let md = wd.len();
    let mb = xb.len() - 1;
    let dwj = wjp - wjm;
    let (fjm, fjp) = (f64::from(wjm), f64::from(wjp));
    let (mut own, mut bnd, mut exposed) = (0.0, 0.0, 0.0);
    let acc_m = &mut acc_m[..md];
    let acc_p = &mut acc_p[..md];
    for ib in 0..mb {
        let wb = xb[ib + 1] - xb[ib];
        let drm = &dm[ib * stride..ib * stride + md];
        let drp = &dp[ib * stride..ib * stride + md];
        let (head, tail) = sat.split_at_mut((ib + 1) * stride);
        let prev = &head[ib * stride + 1..ib * stride + 1 + md];
        let cur = &mut tail[1..1 + md];
        let (mut run_m, mut run_p) = (0i32, 0i32);
        let mut run_w = 0.0;
        let (mut row_own, mut row_bnd, mut row_exp) = (0.0, 0.0, 0.0);
        for id in 0..md {
            run_m += drm[id];
            run_p += drp[id];
            acc_m[id] += run_m;
            acc_p[id] += run_p;
            let sm = acc_m[id] + wjm;
            let sp = acc_p[id] + wjp;
            let ism = t.inv[sm as usize];
            let isp = t.inv[sp as usize];
            // cell area = wb·wd[id]; the factor wb is applied once per row
            let w = wd[id] * ism * isp;
            // V1 for j, less what the coincident faces' G1 moments add for j:
            // A[W_j⁻/σ⁻ − W_j⁺/σ⁺ − ½(Δσ − ΔW_j)/(σ⁻σ⁺)]  (× (c − x_j^a) by the caller)
            let others = f64::from((sp - sm) - dwj);
            row_own += wd[id] * (fjm * ism - fjp * isp) - 0.5 * others * w;
            if sp == 0 {
                // exposed above (B1 with σ⁺ = 0; here W_j⁻ = 1)
                row_bnd += wd[id] * ism;
                row_exp += wd[id] * ism;
            } else if sm == 0 {
                // exposed below (σ⁻ = 0; here W_j⁺ = 1)
                row_bnd -= wd[id] * isp;
                row_exp += wd[id] * isp;
            }
            run_w += w;
            cur[id] = prev[id] + wb * run_w;
        }
        own += wb * row_own;
        bnd += wb * row_bnd;
        exposed += wb * row_exp;
    }
    CellSums {
        own,
        boundary: bnd,
        exposed,
    }
}

/// Sum of the table's cells over [b0, b1) × [d0, d1).
#[inline]
fn sat_query(sat: &[f64], stride: usize, b0: u32, b1: u32, d0: u32, d1: u32) -> f64 {
    let (b0, b1, d0, d1) = (b0 as usize, b1 as usize, d0 as usize, d1 as usize);
    sat[b1 * stride + d1] - sat[b0 * stride + d1] - sat[b1 * stride + d0] + sat[b0 * stride + d0]
}
