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
use crate::neighbours::Neighbours;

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
    let nb = tmp_naive(&boxes.lo, &boxes.hi);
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
#[derive(Debug, Clone, Copy)]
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

    // 1. The boxes covering part of the face, classified by the §1.1 comparisons.
    s.cover.clear();
    s.xb.clear();
    s.xd.clear();
    s.xb.extend([rb0, rb1]);
    s.xd.extend([rd0, rd1]);
    for e in nb.row(j) {
        let k = nb.index[e] as usize;
        if !active[k] {
            continue;
        }
        let (lk, hk) = (lo[k][a], hi[k][a]);
        let (wm, wp) = if lk < c && c < hk {
            (1, 1)
        } else if hk == c {
            (1, 0)
        } else if lk == c {
            (0, 1)
        } else {
            continue;
        };
        // positive-area overlap of the footprints (edge contact carries no area)
        if !(lo[k][b] < rb1 && hi[k][b] > rb0 && lo[k][d] < rd1 && hi[k][d] > rd0) {
            continue;
        }
        if lo[k][b] > rb0 {
            s.xb.push(lo[k][b]);
        }
        if hi[k][b] < rb1 {
            s.xb.push(hi[k][b]);
        }
        if lo[k][d] > rd0 {
            s.xd.push(lo[k][d]);
        }
        if hi[k][d] < rd1 {
            s.xd.push(hi[k][d]);
        }
        s.cover.push(Cover {
            entry: e,
            k,
            wm,
            wp,
            b0: 0,
            b1: 0,
            d0: 0,
            d1: 0,
        });
    }
    s.xb.sort_unstable_by(f64::total_cmp);
    s.xb.dedup();
    s.xd.sort_unstable_by(f64::total_cmp);
    s.xd.dedup();
    let mb = s.xb.len() - 1;
    let md = s.xd.len() - 1;
    let stride = md + 1;

    // 2. Footprints as index ranges, and 2-D difference arrays of σ⁻ and σ⁺.
    let size = (mb + 1) * stride;
    s.dm.clear();
    s.dm.resize(size, 0);
    s.dp.clear();
    s.dp.resize(size, 0);
    for cv in s.cover.iter_mut() {
        let k = cv.k;
        let b0 = if lo[k][b] > rb0 {
            locate(&s.xb, lo[k][b])
        } else {
            0
        };
        let b1 = if hi[k][b] < rb1 {
            locate(&s.xb, hi[k][b])
        } else {
            mb
        };
        let d0 = if lo[k][d] > rd0 {
            locate(&s.xd, lo[k][d])
        } else {
            0
        };
        let d1 = if hi[k][d] < rd1 {
            locate(&s.xd, hi[k][d])
        } else {
            md
        };
        cv.b0 = b0 as u32;
        cv.b1 = b1 as u32;
        cv.d0 = d0 as u32;
        cv.d1 = d1 as u32;
        for (diff, w) in [(&mut s.dm, cv.wm), (&mut s.dp, cv.wp)] {
            if w != 0 {
                diff[b0 * stride + d0] += 1;
                diff[b1 * stride + d0] -= 1;
                diff[b0 * stride + d1] -= 1;
                diff[b1 * stride + d1] += 1;
            }
        }
    }

    // 3. One pass over the cells: prefix sums give σ∓, then the plane rule per cell and
    //    the summed-area table of w = A/(σ⁻σ⁺).
    s.acc_m.clear();
    s.acc_m.resize(md, 0);
    s.acc_p.clear();
    s.acc_p.resize(md, 0);
    s.sat.clear();
    s.sat.resize(size, 0.0);
    let arm = c - x[j][a];
    let dwj = f64::from(wjp - wjm);
    let fjm = f64::from(wjm);
    let fjp = f64::from(wjp);
    let mut own = 0.0;
    let mut bnd = 0.0;
    let mut exposed = 0.0;
    for ib in 0..mb {
        let wb = s.xb[ib + 1] - s.xb[ib];
        let mut run_m = 0;
        let mut run_p = 0;
        let mut run_w = 0.0;
        for id in 0..md {
            run_m += s.dm[ib * stride + id];
            run_p += s.dp[ib * stride + id];
            s.acc_m[id] += run_m;
            s.acc_p[id] += run_p;
            let sm = s.acc_m[id] + wjm;
            let sp = s.acc_p[id] + wjp;
            let area = wb * (s.xd[id + 1] - s.xd[id]);
            let mut w = 0.0;
            if sm > 0 && sp > 0 {
                let (fm, fp) = (f64::from(sm), f64::from(sp));
                w = area / (fm * fp);
                // V1 for j, less what the coincident faces' G1 moments will add for j:
                // A(c − x_j)[W_j⁻/σ⁻ − W_j⁺/σ⁺ − ½(Δσ − ΔW_j)/(σ⁻σ⁺)]
                let others = f64::from((sp - sm) - (wjp - wjm));
                own += arm * (area * (fjm / fm - fjp / fp) - 0.5 * others * w);
            } else if sp == 0 {
                // exposed above: B1 with σ⁺ = 0 (here W_j⁻ = 1)
                let t = area * fjm / f64::from(sm);
                own += arm * t;
                bnd += t;
                exposed += t;
            } else {
                // exposed below: σ⁻ = 0 (here W_j⁺ = 1)
                let t = area * fjp / f64::from(sp);
                own -= arm * t;
                bnd -= t;
                exposed += t;
            }
            run_w += w;
            s.sat[(ib + 1) * stride + id + 1] = s.sat[ib * stride + id + 1] + run_w;
        }
    }
    FaceSums {
        plane: c,
        dw_j: dwj,
        own,
        boundary: bnd,
        exposed,
    }
}

/// Index of a value known to be one of the sorted, deduplicated breakpoints.
#[inline]
fn locate(xs: &[f64], v: f64) -> usize {
    xs.partition_point(|&t| t < v)
}

/// Sum of the table's cells over [b0, b1) × [d0, d1).
#[inline]
fn sat_query(sat: &[f64], stride: usize, b0: u32, b1: u32, d0: u32, d1: u32) -> f64 {
    let (b0, b1, d0, d1) = (b0 as usize, b1 as usize, d0 as usize, d1 as usize);
    sat[b1 * stride + d1] - sat[b0 * stride + d1] - sat[b1 * stride + d0] + sat[b0 * stride + d0]
}

// TEMPORARY until neighbours::build lands.
fn tmp_naive(lo: &[[f64; 3]], hi: &[[f64; 3]]) -> Neighbours {
    let n = lo.len();
    let mut rows = vec![Vec::new(); n];
    for i in 0..n {
        for j in 0..n {
            if i != j && (0..3).all(|a| lo[i][a] <= hi[j][a] && lo[j][a] <= hi[i][a]) {
                rows[i].push(j as u32);
            }
        }
    }
    let mut nb = Neighbours {
        offsets: vec![0],
        ..Default::default()
    };
    for r in &rows {
        nb.index.extend(r);
        nb.offsets.push(nb.index.len());
    }
    for p in 0..n {
        for e in nb.row(p) {
            let q = nb.index[e] as usize;
            let r = nb.row(q);
            let f = r.start + nb.index[r].partition_point(|&t| (t as usize) < p);
            nb.rev.push(f as u32);
        }
    }
    nb
}
