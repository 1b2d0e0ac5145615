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

use rayon::prelude::*;

use crate::cloud::{validate, Boxes};
use crate::error::GeometryError;
use crate::neighbours::{self, Neighbours};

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
    /// Own-face terms of 3V_i (m³), kept for the volume gather.
    own: Vec<f64>,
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

    // Phase 1: the face sweeps of each particle write its own data and its own CSR row.
    {
        let mut tasks = Vec::with_capacity(n.div_ceil(BLOCK));
        let mut gamma: &mut [[f64; 3]] = &mut g.gamma;
        let mut moment: &mut [f64] = &mut g.moment;
        let mut own: &mut [f64] = &mut g.own;
        let mut bnd: &mut [[f64; 3]] = &mut g.boundary;
        let mut exp: &mut [f64] = &mut g.exposed_area;
        let mut p0 = 0;
        while p0 < n {
            let p1 = (p0 + BLOCK).min(n);
            let len = nb.offsets[p1] - nb.offsets[p0];
            let (ga, gr) = std::mem::take(&mut gamma).split_at_mut(len);
            let (mo, mr) = std::mem::take(&mut moment).split_at_mut(len);
            let (ow, or) = std::mem::take(&mut own).split_at_mut(p1 - p0);
            let (bo, br) = std::mem::take(&mut bnd).split_at_mut(p1 - p0);
            let (ex, er) = std::mem::take(&mut exp).split_at_mut(p1 - p0);
            gamma = gr;
            moment = mr;
            own = or;
            bnd = br;
            exp = er;
            tasks.push((p0, p1, ga, mo, ow, bo, ex));
            p0 = p1;
        }
        tasks.into_par_iter().for_each_init(
            FaceScratch::default,
            |scratch, (p0, p1, ga, mo, ow, bo, ex)| {
                let base = nb.offsets[p0];
                for p in p0..p1 {
                    let r = nb.row(p);
                    let rows = r.start - base..r.end - base;
                    let out = ParticleOut {
                        gamma: &mut ga[rows.clone()],
                        moment: &mut mo[rows],
                    };
                    let (o, b, a) = sweep_particle(p, boxes, x, active, nb, out, scratch);
                    ow[p - p0] = o;
                    bo[p - p0] = b;
                    ex[p - p0] = a;
                }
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
}

/// A box that covers part of the face being swept.
#[derive(Debug, Clone, Copy, Default)]
struct Cover {
    /// Entry of the swept particle's row naming this box.
    entry: usize,
    /// Particle index.
    k: usize,
    /// One-sided kernel values just below and just above the plane (0 or 1).
    wm: i32,
    wp: i32,
    /// Index ranges of the footprint on the face's breakpoint grid: [b0, b1) × [d0, d1).
    b0: u32,
    b1: u32,
    d0: u32,
    d1: u32,
}

/// Reusable buffers for the face sweeps of one thread.
#[derive(Default)]
struct FaceScratch {
    cover: Vec<Cover>,
    xb: Vec<f64>,
    xd: Vec<f64>,
    dm: Vec<i32>,
    dp: Vec<i32>,
    acc_m: Vec<i32>,
    acc_p: Vec<i32>,
    sat: Vec<f64>,
    /// Footprint edges inside the face along the two in-plane axes, and their tags
    /// 2·cover + (0 low | 1 high).
    eb: Vec<f64>,
    ed: Vec<f64>,
    tb: Vec<u32>,
    td: Vec<u32>,
    /// Breakpoint index of each edge, and a work array for the ranking.
    rank: Vec<u32>,
    slot: Vec<f64>,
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
    let mut own = 0.0;
    let mut bvec = [0.0; 3];
    let mut exposed = 0.0;
    let row0 = nb.offsets[j];
    for a in 0..3 {
        for side in [-1i32, 1] {
            let f = sweep_face(j, a, side, boxes, x, active, nb, s);
            own += f.own;
            bvec[a] += f.boundary;
            exposed += f.exposed;
            // Γ of each covering box (G1) and its volume moment.
            let c = f.plane;
            let dwj = f.dw_j;
            let stride = s.xd.len();
            for cv in &s.cover {
                let q = sat_query(&s.sat, stride, cv.b0, cv.b1, cv.d0, cv.d1);
                // ½(W_k⁻ + W_k⁺)(W_j⁺ − W_j⁻) Σ A/(σ⁻σ⁺), along e = +e_a  (G1)
                let gk = 0.5 * f64::from(cv.wm + cv.wp) * dwj * q;
                let slot = cv.entry - row0;
                out.gamma[slot][a] += gk;
                out.moment[slot] += gk * (c - x[cv.k][a]);
            }
        }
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

/// Partition face (a, side) of box j by the boxes covering it and accumulate the plane
/// rule over the cells. Leaves the covering boxes and the summed-area table of A/(σ⁻σ⁺)
/// in the scratch.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn sweep_face(
    j: usize,
    a: usize,
    side: i32,
    boxes: &Boxes,
    x: &[[f64; 3]],
    active: &[bool],
    nb: &Neighbours,
    s: &mut FaceScratch,
) -> FaceSums {
    let (lo, hi) = (&boxes.lo, &boxes.hi);
    let b = (a + 1) % 3;
    let d = (a + 2) % 3;
    let c = if side > 0 { hi[j][a] } else { lo[j][a] };
    // One-sided values of j itself: its high face has j below, its low face j above.
    let (wjm, wjp) = if side > 0 { (1, 0) } else { (0, 1) };
    let (rb0, rb1, rd0, rd1) = (lo[j][b], hi[j][b], lo[j][d], hi[j][d]);

    // 1. The boxes covering part of the face, classified by the §1.1 comparisons
    //    W⁻ = [lo < c ≤ hi], W⁺ = [lo ≤ c < hi], and their footprint edges strictly inside
    //    the face. Written without branches (the outcome is unpredictable): every slot
    //    is filled and the length advances only when the entry counts.
    let row = nb.row(j);
    let cap = row.len();
    s.cover.resize(cap, Cover::default());
    for v in [&mut s.eb, &mut s.ed] {
        v.resize(2 * cap, 0.0);
    }
    for v in [&mut s.tb, &mut s.td] {
        v.resize(2 * cap, 0);
    }
    let (mut nc, mut nbk, mut ndk) = (0usize, 0usize, 0usize);
    let mut straddlers_only = true;
    for e in row {
        let k = nb.index[e] as usize;
        let (lka, hka) = (lo[k][a], hi[k][a]);
        let wm = (lka < c) & (c <= hka);
        let wp = (lka <= c) & (c < hka);
        // positive-area overlap of the footprints (edge contact carries no area)
        let over = (lo[k][b] < rb1) & (hi[k][b] > rb0) & (lo[k][d] < rd1) & (hi[k][d] > rd0);
        let keep = (wm | wp) & over & active[k];
        let t = 2 * nc as u32;
        s.cover[nc] = Cover {
            entry: e,
            k,
            wm: i32::from(wm),
            wp: i32::from(wp),
            b0: 0,
            b1: u32::MAX,
            d0: 0,
            d1: u32::MAX,
        };
        let inside = [
            (lo[k][b], rb0 < lo[k][b], t, 0),
            (hi[k][b], hi[k][b] < rb1, t + 1, 0),
            (lo[k][d], rd0 < lo[k][d], t, 1),
            (hi[k][d], hi[k][d] < rd1, t + 1, 1),
        ];
        for (v, ins, tag, axis) in inside {
            let (vals, tags, n) = if axis == 0 {
                (&mut s.eb, &mut s.tb, &mut nbk)
            } else {
                (&mut s.ed, &mut s.td, &mut ndk)
            };
            vals[*n] = v;
            tags[*n] = tag;
            *n += usize::from(ins & keep);
        }
        straddlers_only &= !keep | (wm & wp);
        nc += usize::from(keep);
    }
    s.cover.truncate(nc);
    let generic = straddlers_only;
    // 2. Breakpoints (sorted, exact duplicates merged) and each footprint's index range.
    let mb = breakpoints(&s.eb[..nbk], rb0, rb1, &mut s.xb, &mut s.rank, &mut s.slot);
    for (i, &tag) in s.tb[..nbk].iter().enumerate() {
        let cv = &mut s.cover[(tag >> 1) as usize];
        if tag & 1 == 0 {
            cv.b0 = s.rank[i];
        } else {
            cv.b1 = s.rank[i];
        }
    }
    let md = breakpoints(&s.ed[..ndk], rd0, rd1, &mut s.xd, &mut s.rank, &mut s.slot);
    for (i, &tag) in s.td[..ndk].iter().enumerate() {
        let cv = &mut s.cover[(tag >> 1) as usize];
        if tag & 1 == 0 {
            cv.d0 = s.rank[i];
        } else {
            cv.d1 = s.rank[i];
        }
    }
    let stride = md + 1;
    let size = (mb + 1) * stride;
    for cv in s.cover.iter_mut() {
        cv.b1 = cv.b1.min(mb as u32);
        cv.d1 = cv.d1.min(md as u32);
    }
    // 2-D difference arrays: of the straddler count (generic case), or of σ⁻ and σ⁺
    // without j (coincident faces present).
    s.dm.clear();
    s.dm.resize(size, 0);
    if !generic {
        s.dp.clear();
        s.dp.resize(size, 0);
    }
    for cv in &s.cover {
        let (b0, b1, d0, d1) = (
            cv.b0 as usize,
            cv.b1 as usize,
            cv.d0 as usize,
            cv.d1 as usize,
        );
        let targets: [(&mut Vec<i32>, i32); 2] = if generic {
            [(&mut s.dm, 1), (&mut s.dp, 0)]
        } else {
            [(&mut s.dm, cv.wm), (&mut s.dp, cv.wp)]
        };
        for (diff, w) in targets {
            if w != 0 {
                diff[b0 * stride + d0] += 1;
                diff[b1 * stride + d0] -= 1;
                diff[b0 * stride + d1] -= 1;
                diff[b1 * stride + d1] += 1;
            }
        }
    }

    // 3. One pass over the cells: prefix sums give the counts, then the plane rule per
    //    cell and the summed-area table of w = A/(σ⁻σ⁺). Reciprocals come from tables
    //    with 1/0 := 0, which drops the σ = 0 terms of V1 and G1 without a branch.
    s.tables.ensure(s.cover.len() + 2);
    s.wd.clear();
    s.wd.extend(s.xd.windows(2).map(|w| w[1] - w[0]));
    s.acc_m.clear();
    s.acc_m.resize(md, 0);
    s.sat.clear();
    s.sat.resize(size, 0.0);
    let arm = c - x[j][a];
    let dwj = wjp - wjm;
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
    // the generic sums are for j's high face; its low face mirrors them (σ⁻ ↔ σ⁺)
    let sgn = if generic { f64::from(-dwj) } else { 1.0 };
    let own = arm * sgn * sums.own;
    let bnd = sgn * sums.boundary;
    let exposed = sums.exposed;
    let dwj = f64::from(dwj);
    FaceSums {
        plane: c,
        dw_j: dwj,
        own,
        boundary: bnd,
        exposed,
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
    for ib in 0..mb {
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
            let k = acc[id] as usize;
            run_w += wd[id] * t.pair[k];
            row_own += wd[id] * t.one[k];
            row_exp += wd[id] * t.exposed[k];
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

/// Merge the footprint edges strictly inside (r0, r1) into the sorted breakpoint list
/// `xs` = [r0, distinct edges ascending, r1], exact duplicates merged, and set `rank[i]` to
/// the breakpoint index of edge i. Returns the number of cells.
///
/// Ranking by counting (rank = number of smaller edges) costs n² branch-free comparisons,
/// which for the few tens of edges of a face beats a sort with unpredictable branches.
fn breakpoints(
    vals: &[f64],
    r0: f64,
    r1: f64,
    xs: &mut Vec<f64>,
    rank: &mut Vec<u32>,
    slot: &mut Vec<f64>,
) -> usize {
    let n = vals.len();
    rank.clear();
    rank.extend(
        vals.iter()
            .map(|&v| vals.iter().map(|&u| u32::from(u < v)).sum::<u32>()),
    );
    // equal edges share a rank; the ranks of distinct values are the occupied slots
    slot.clear();
    slot.resize(n, f64::NAN);
    for (i, &r) in rank.iter().enumerate() {
        slot[r as usize] = vals[i];
    }
    xs.clear();
    xs.push(r0);
    // dense index of each occupied slot (r0 is breakpoint 0)
    for sl in slot.iter_mut() {
        if !sl.is_nan() {
            xs.push(*sl);
            // reuse the slot to hold the breakpoint index of its value
            *sl = (xs.len() - 1) as f64;
        }
    }
    for r in rank.iter_mut() {
        *r = slot[*r as usize] as u32;
    }
    xs.push(r1);
    xs.len() - 1
}

/// Sum of the table's cells over [b0, b1) × [d0, d1).
#[inline]
fn sat_query(sat: &[f64], stride: usize, b0: u32, b1: u32, d0: u32, d1: u32) -> f64 {
    let (b0, b1, d0, d1) = (b0 as usize, b1 as usize, d0 as usize, d1 as usize);
    sat[b1 * stride + d1] - sat[b0 * stride + d1] - sat[b1 * stride + d0] + sat[b0 * stride + d0]
}
