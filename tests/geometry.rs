#![allow(clippy::needless_range_loop)] // index loops read like the formulas they check
//! Exactness of the box-kernel geometry against independent references
//! (issue: geometry foundation, tests 1–7; `docs/theory.md` §3, T1–T13).

use fvpm_core::geometry::{compute, to_pairs};
use fvpm_core::{box_geometry, Boxes, Geometry, Neighbours, PairGeometry};
use fvpm_tests::*;

fn geometry_of(x: &[[f64; 3]], h: &[f64]) -> (Neighbours, Geometry) {
    let b = Boxes::new(x, h);
    let nb = naive_neighbours(&b.lo, &b.hi);
    let active = vec![true; x.len()];
    let g = compute(&b, x, &active, &nb);
    (nb, g)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Σ_j β_ij + B_i for every particle, from the pair list.
fn closure_residuals(pg: &PairGeometry) -> Vec<[f64; 3]> {
    let mut r = pg.boundary.clone();
    for (p, (gij, gji)) in pg.pairs.iter().zip(pg.gamma_ij.iter().zip(&pg.gamma_ji)) {
        let (i, j) = (p[0] as usize, p[1] as usize);
        for a in 0..3 {
            let beta = gij[a] - gji[a];
            r[i][a] += beta;
            r[j][a] -= beta;
        }
    }
    r
}

fn assert_closure(pg: &PairGeometry, h: &[f64], tol: f64) {
    let r = closure_residuals(pg);
    for (i, ri) in r.iter().enumerate() {
        let face = (2.0 * h[i]).powi(2);
        assert!(
            norm(*ri) <= tol * face,
            "closure Σβ+B at particle {i}: |r| = {:e}, face area {face:e}",
            norm(*ri)
        );
    }
    let mut sb = [0.0; 3];
    let mut scale = 0.0;
    for b in &pg.boundary {
        for a in 0..3 {
            sb[a] += b[a];
        }
        scale += norm(*b);
    }
    assert!(norm(sb) <= 1e-13 * scale.max(1e-300), "Σ B_i = {sb:?}");
}

fn random_cloud(seed: u64, n: usize, h_over_dx: f64, size_ratio: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = Rng::new(seed);
    jittered_cloud(n, 1.0, h_over_dx, 0.3, size_ratio, &mut rng)
}

// ---------------------------------------------------------------- tiny hand-derived cases

#[test]
fn one_box() {
    let h = 0.5;
    let pg = box_geometry(&[[1.0, 2.0, 3.0]], &[h]).unwrap();
    assert_eq!(pg.volumes, vec![1.0]);
    assert_eq!(pg.boundary, vec![[0.0; 3]]);
    assert_eq!(pg.exposed_area, vec![6.0]);
    assert!(pg.pairs.is_empty());
}

#[test]
fn two_overlapping_boxes_by_hand() {
    // i = [0,2]³, j = [1,3]×[0,2]²: σ = 2 on the overlap [1,2]×[0,2]².
    // V_i = 4·1 + 4·1/2 = 6; j's low face (x = 1, n = −x̂, area 4, σ⁻ = 2, σ⁺ = 1) gives
    // Γ_ij = +2x̂; i's high face gives Γ_ji = −2x̂; so β_ij = 4x̂ (theory §2.1 1-D check ×4).
    // B_i = −4x̂ (low face) + y and z faces that cancel: closure β_ij + B_i = 0.
    let x = [[1.0, 1.0, 1.0], [2.0, 1.0, 1.0]];
    let pg = box_geometry(&x, &[1.0, 1.0]).unwrap();
    assert_eq!(pg.volumes, vec![6.0, 6.0]);
    assert_eq!(pg.pairs, vec![[0, 1]]);
    assert_eq!(pg.gamma_ij, vec![[2.0, 0.0, 0.0]]);
    assert_eq!(pg.gamma_ji, vec![[-2.0, 0.0, 0.0]]);
    assert_eq!(pg.boundary, vec![[-4.0, 0.0, 0.0], [4.0, 0.0, 0.0]]);
    // exposed: low face 4, y/z faces 2·(2 + 1)·2 = 12 → 16 for each box
    assert_eq!(pg.exposed_area, vec![16.0, 16.0]);
}

#[test]
fn disjoint_boxes() {
    let x = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]];
    let pg = box_geometry(&x, &[1.0, 1.0]).unwrap();
    assert_eq!(pg.volumes, vec![8.0, 8.0]);
    assert!(pg.pairs.is_empty());
    assert_eq!(pg.boundary, vec![[0.0; 3]; 2]);
}

#[test]
fn two_identical_boxes() {
    // Every face is coincident with the other box's: ψ = 1/2 everywhere, β = 0 by the
    // plane rule (W_i∓ = W_j∓ on every face), V = 4 each, B = 0 each.
    let x = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
    let pg = box_geometry(&x, &[1.0, 1.0]).unwrap();
    assert_eq!(pg.volumes, vec![4.0, 4.0]);
    assert_eq!(pg.pairs, vec![[0, 1]]);
    let beta: Vec<[f64; 3]> = pg
        .gamma_ij
        .iter()
        .zip(&pg.gamma_ji)
        .map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]])
        .collect();
    assert_eq!(beta, vec![[0.0; 3]]);
    assert_eq!(pg.boundary, vec![[0.0; 3]; 2]);
    assert_eq!(pg.exposed_area, vec![12.0, 12.0]);
}

#[test]
fn touching_boxes_are_a_finite_volume_face() {
    // h = Δx/2: the boxes tile space and share the face x = 1. The plane rule gives the
    // Cartesian finite-volume area vector β_ij = A x̂ with A = 1 (theory §2.4, T12).
    let x = [[0.5, 0.5, 0.5], [1.5, 0.5, 0.5]];
    let pg = box_geometry(&x, &[0.5, 0.5]).unwrap();
    assert_eq!(pg.volumes, vec![1.0, 1.0]);
    let b = [
        pg.gamma_ij[0][0] - pg.gamma_ji[0][0],
        pg.gamma_ij[0][1] - pg.gamma_ji[0][1],
        pg.gamma_ij[0][2] - pg.gamma_ji[0][2],
    ];
    assert_eq!(b, [1.0, 0.0, 0.0]);
    assert_eq!(pg.boundary[0], [-1.0, 0.0, 0.0]);
}

#[test]
fn nested_box_alone_has_no_flux() {
    // A box strictly inside another: its faces form a closed surface with constant weights,
    // so β = 0 (theory §2.2); V_inner = 1/2·1 = 0.5, V_outer = 8 − 0.5.
    let x = [[0.0, 0.0, 0.0], [0.1, -0.2, 0.05]];
    let pg = box_geometry(&x, &[1.0, 0.5]).unwrap();
    assert!((pg.volumes[1] - 0.5).abs() < 1e-15);
    assert!((pg.volumes[0] - 7.5).abs() < 1e-14);
    for a in 0..3 {
        assert!((pg.gamma_ij[0][a] - pg.gamma_ji[0][a]).abs() < 1e-15);
    }
}

// ---------------------------------------------------------------- random clouds

#[test]
fn union_volume_random_clouds() {
    for (seed, hdx, ratio) in [(1, 0.75, 1.0), (2, 0.6, 2.0), (3, 0.8, 4.0), (4, 1.0, 1.5)] {
        let (x, h) = random_cloud(seed, 5, hdx, ratio);
        let pg = box_geometry(&x, &h).unwrap();
        let (lo, hi) = boxes(&x, &h);
        let u = union_volume(&lo, &hi);
        let s: f64 = pg.volumes.iter().sum();
        assert!(
            ((s - u) / u).abs() <= 1e-12,
            "seed {seed}: ΣV = {s}, |Ω| = {u}"
        );
    }
}

#[test]
fn volumes_match_cell_partition() {
    // T1: face-sweep volumes equal the reference cell partition of each box.
    for (seed, hdx, ratio) in [(11, 0.75, 1.0), (12, 0.7, 4.0)] {
        let (x, h) = random_cloud(seed, 4, hdx, ratio);
        let pg = box_geometry(&x, &h).unwrap();
        let (lo, hi) = boxes(&x, &h);
        for i in 0..x.len() {
            let v = cell_volume(&lo, &hi, i);
            assert!(
                (pg.volumes[i] - v).abs() <= 1e-13 * (2.0 * h[i]).powi(3),
                "particle {i}: {} vs {v}",
                pg.volumes[i]
            );
        }
    }
}

#[test]
fn volumes_match_monte_carlo() {
    // Test 2: brute-force quadrature of 1/σ over box i, with a 5-sigma error bound.
    let (x, h) = random_cloud(21, 4, 0.8, 3.0);
    let pg = box_geometry(&x, &h).unwrap();
    let (lo, hi) = boxes(&x, &h);
    let mut rng = Rng::new(99);
    for i in (0..x.len()).step_by(7) {
        let (est, bound) = monte_carlo_volume(&lo, &hi, i, 20_000, &mut rng);
        assert!(
            (est - pg.volumes[i]).abs() <= bound,
            "particle {i}: MC {est} ± {bound} vs {}",
            pg.volumes[i]
        );
    }
}

#[test]
fn closure_random_clouds() {
    for (seed, hdx, ratio) in [(31, 0.75, 1.0), (32, 0.6, 4.0), (33, 1.0, 2.0)] {
        let (x, h) = random_cloud(seed, 6, hdx, ratio);
        let pg = box_geometry(&x, &h).unwrap();
        assert_closure(&pg, &h, 1e-12);
    }
}

#[test]
fn antisymmetry_is_exact() {
    let (x, h) = random_cloud(41, 5, 0.75, 3.0);
    let (nb, g) = geometry_of(&x, &h);
    for p in 0..nb.len() {
        for e in nb.row(p) {
            let b = g.beta(&nb, e);
            let r = g.beta(&nb, nb.rev[e] as usize);
            assert_eq!(b, [-r[0], -r[1], -r[2]], "entry {e}");
        }
    }
}

/// V_i of a cloud with particle k displaced by t along axis a.
fn volumes_moved(x: &[[f64; 3]], h: &[f64], k: usize, a: usize, t: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    y[k][a] += t;
    geometry_of(&y, h).1.volume
}

#[test]
fn geometric_conservation_by_finite_differences() {
    // Test 5 / T6: Γ_ik = ∂V_i/∂x_k (i ≠ k) and ∂V_k/∂x_k = −Σ_j Γ_jk + B_k. V is piecewise
    // linear in each coordinate, so a central difference is exact up to round-off when no
    // face crosses another within ±ε: a random cloud has its faces ≥ 1e-4 apart, ε = 1e-7.
    let (x, h) = random_cloud(51, 4, 0.8, 2.0);
    let (nb, g) = geometry_of(&x, &h);
    let eps = 1e-7;
    let mut rng = Rng::new(5);
    let mut checked = 0;
    for _ in 0..12 {
        let k = (rng.next_u64() % x.len() as u64) as usize;
        let a = (rng.next_u64() % 3) as usize;
        let vp = volumes_moved(&x, &h, k, a, eps);
        let vm = volumes_moved(&x, &h, k, a, -eps);
        let tol = 1e-6 * (2.0 * h[k]).powi(2);
        // neighbours i of k: Γ_ik is in row i at the entry naming k
        // translation invariance: ∂V_k/∂x_k = −Σ_i Γ_ki; with the closure, = −Σ_i Γ_ik + B_k
        let mut self_pred = g.boundary[k][a];
        let mut self_pred_ti = 0.0;
        for e in nb.row(k) {
            let i = nb.index[e] as usize;
            let fd = (vp[i] - vm[i]) / (2.0 * eps);
            let gamma_ik = g.gamma[e][a]; // row k names i: Γ_ik (from k's faces)
            assert!(
                (fd - gamma_ik).abs() <= tol,
                "∂V_{i}/∂x_{k}[{a}] = {fd} vs Γ = {gamma_ik}"
            );
            self_pred -= gamma_ik;
            self_pred_ti -= g.gamma_pq(&nb, e)[a]; // Γ_ki
            checked += 1;
        }
        let fd_self = (vp[k] - vm[k]) / (2.0 * eps);
        assert!(
            (fd_self - self_pred).abs() <= tol,
            "∂V_{k}/∂x_{k}: {fd_self} vs {self_pred}"
        );
        assert!(
            (fd_self - self_pred_ti).abs() <= tol,
            "∂V_{k}/∂x_{k}: {fd_self} vs {self_pred_ti}"
        );
        // particles that are not neighbours of k do not change (beyond the round-off of
        // their neighbours' face partitions, which k's move re-cuts)
        for i in 0..x.len() {
            if i != k && !nb.index[nb.row(k)].contains(&(i as u32)) {
                assert!((vp[i] - g.volume[i]).abs() <= 1e-14 * (2.0 * h[i]).powi(3));
            }
        }
    }
    assert!(checked > 100);
}

#[test]
fn deterministic_across_thread_counts() {
    let (x, h) = random_cloud(61, 8, 0.75, 3.0);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| geometry_of(&x, &h).1)
    };
    let g1 = run(1);
    let g2 = run(2);
    let bits = |g: &Geometry| -> Vec<u64> {
        g.volume
            .iter()
            .chain(g.gamma.iter().flatten())
            .chain(g.boundary.iter().flatten())
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&g1), bits(&g2));
}

#[test]
fn permutation_invariance() {
    // T10: relabelling the particles permutes V, B and β and changes nothing else; this
    // holds on an exact lattice, where the plane rule must not use the particle index.
    let (x, h) = lattice(4, 1.0, 0.75);
    let n = x.len();
    let perm: Vec<usize> = (0..n).map(|i| (i * 37 + 11) % n).collect(); // 37 ⟂ 64
    let xp: Vec<[f64; 3]> = perm.iter().map(|&p| x[p]).collect();
    let hp: Vec<f64> = perm.iter().map(|&p| h[p]).collect();
    let a = box_geometry(&x, &h).unwrap();
    let b = box_geometry(&xp, &hp).unwrap();
    for (new, &old) in perm.iter().enumerate() {
        assert_eq!(a.volumes[old], b.volumes[new]);
        assert_eq!(a.boundary[old], b.boundary[new]);
    }
    let beta = |pg: &PairGeometry, i: usize, j: usize| -> [f64; 3] {
        let (lo, hi, sgn) = if i < j { (i, j, 1.0) } else { (j, i, -1.0) };
        let m = pg
            .pairs
            .iter()
            .position(|p| p[0] as usize == lo && p[1] as usize == hi)
            .unwrap();
        let (g, r) = (pg.gamma_ij[m], pg.gamma_ji[m]);
        [
            sgn * (g[0] - r[0]),
            sgn * (g[1] - r[1]),
            sgn * (g[2] - r[2]),
        ]
    };
    for pb in &b.pairs {
        let (i, j) = (pb[0] as usize, pb[1] as usize);
        assert_eq!(beta(&b, i, j), beta(&a, perm[i], perm[j]));
    }
}

#[test]
fn translation_invariance_dyadic() {
    // T9: a dyadic lattice shifted by a dyadic vector keeps every face coordinate exact,
    // so V and β are unchanged bit for bit (coincidences preserved).
    let (x, h) = lattice(3, 0.5, 0.375);
    let t = [4.0, -2.5, 1.25];
    let xs: Vec<[f64; 3]> = x
        .iter()
        .map(|p| [p[0] + t[0], p[1] + t[1], p[2] + t[2]])
        .collect();
    let a = box_geometry(&x, &h).unwrap();
    let b = box_geometry(&xs, &h).unwrap();
    assert_eq!(a.volumes, b.volumes);
    assert_eq!(a.gamma_ij, b.gamma_ij);
    assert_eq!(a.gamma_ji, b.gamma_ji);
    assert_eq!(a.boundary, b.boundary);
}

// ---------------------------------------------------------------- lattices (coincident faces)

/// Check the golden values of theory §2.5 on an interior particle of an exact lattice:
/// β per offset (given for offsets with all components ≥ 0, up to permutation and sign),
/// V = Δx³, Σβ = 0 and M = ½Σ(x_j − x_i)⊗β_ij = V·I.
fn check_lattice(h_over_dx: f64, golden: &[([i32; 3], [f64; 3])], n_nonzero: usize) {
    let n = 7;
    let (x, h) = lattice(n, 1.0, h_over_dx);
    let pg = box_geometry(&x, &h).unwrap();
    let idx = |i: usize, j: usize, k: usize| (i * n + j) * n + k;
    let c = idx(3, 3, 3);
    assert_eq!(pg.volumes[c], 1.0, "V of the interior particle");
    // β_cj for all neighbours of c
    let mut betas = Vec::new();
    for (m, p) in pg.pairs.iter().enumerate() {
        let (i, j) = (p[0] as usize, p[1] as usize);
        let b = [0, 1, 2].map(|a| pg.gamma_ij[m][a] - pg.gamma_ji[m][a]);
        if i == c {
            betas.push((j, b));
        } else if j == c {
            betas.push((i, b.map(|v| -v)));
        }
    }
    let nz = betas.iter().filter(|(_, b)| norm(*b) > 0.0).count();
    assert_eq!(nz, n_nonzero, "number of neighbours with β ≠ 0");
    let mut sum = [0.0; 3];
    let mut mm = [[0.0; 3]; 3];
    for (j, b) in &betas {
        let off = [0, 1, 2].map(|a| x[*j][a] - x[c][a]);
        for a in 0..3 {
            sum[a] += b[a];
            for q in 0..3 {
                mm[a][q] += 0.5 * off[a] * b[q];
            }
        }
        // golden value: sort |offset| and map the β components the same way
        let abs_off = off.map(|v| v.abs() as i32);
        let mut order = [0usize, 1, 2];
        order.sort_by_key(|&a| (abs_off[a], a));
        let key = order.map(|a| abs_off[a]);
        let expect = golden
            .iter()
            .find(|(o, _)| *o == key)
            .map(|(_, v)| *v)
            .unwrap_or([0.0; 3]);
        // expected β components in the original axes: component order[q] ↔ expect[q],
        // with the sign of the offset along that axis
        for q in 0..3 {
            let a = order[q];
            let sgn = if off[a] < 0.0 { -1.0 } else { 1.0 };
            let want = sgn * expect[q];
            assert!(
                (b[a] - want).abs() < 1e-15,
                "h/Δx {h_over_dx}: offset {off:?} β[{a}] = {} want {want}",
                b[a]
            );
        }
    }
    for a in 0..3 {
        assert!(sum[a].abs() < 1e-14, "Σβ = {sum:?}");
        for q in 0..3 {
            let want = if a == q { 1.0 } else { 0.0 };
            assert!((mm[a][q] - want).abs() < 1e-14, "M = {mm:?}");
        }
    }
    assert_closure(&pg, &h, 1e-13);
    let (lo, hi) = boxes(&x, &h);
    let u = union_volume(&lo, &hi);
    let s: f64 = pg.volumes.iter().sum();
    assert!(((s - u) / u).abs() <= 1e-12);
}

#[test]
fn lattice_golden_h050() {
    check_lattice(0.5, &[([0, 0, 1], [0.0, 0.0, 1.0])], 6);
}

#[test]
fn lattice_golden_h075() {
    check_lattice(
        0.75,
        &[
            ([0, 0, 1], [0.0, 0.0, 0.5625]),
            ([0, 1, 1], [0.0, 0.09375, 0.09375]),
            ([1, 1, 1], [0.015625, 0.015625, 0.015625]),
        ],
        26,
    );
}

#[test]
fn lattice_golden_h100() {
    check_lattice(
        1.0,
        &[
            ([0, 0, 1], [0.0, 0.0, 0.125]),
            ([0, 0, 2], [0.0, 0.0, 0.0625]),
            ([0, 1, 1], [0.0, 0.0625, 0.0625]),
            ([0, 1, 2], [0.0, 0.0, 0.03125]),
            ([1, 1, 1], [0.03125, 0.03125, 0.03125]),
            ([1, 1, 2], [0.0, 0.0, 0.015625]),
        ],
        80,
    );
}

#[test]
fn jittered_lattice_with_exact_rows_closure() {
    // Mixed: a lattice whose rows keep coincident faces along x (only y, z jittered).
    let mut rng = Rng::new(71);
    let (mut x, h) = lattice(5, 1.0, 0.75);
    for p in x.iter_mut() {
        p[1] += rng.range(-0.2, 0.2);
        p[2] += rng.range(-0.2, 0.2);
    }
    let pg = box_geometry(&x, &h).unwrap();
    assert_closure(&pg, &h, 1e-12);
    let (lo, hi) = boxes(&x, &h);
    let u = union_volume(&lo, &hi);
    let s: f64 = pg.volumes.iter().sum();
    assert!(((s - u) / u).abs() <= 1e-12);
    for i in (0..x.len()).step_by(9) {
        let v = cell_volume(&lo, &hi, i);
        assert!((pg.volumes[i] - v).abs() <= 1e-13);
    }
}

#[test]
fn bad_input_is_an_error() {
    assert!(box_geometry(&[[0.0, f64::NAN, 0.0]], &[1.0]).is_err());
    assert!(box_geometry(&[[0.0; 3]], &[0.0]).is_err());
    assert!(box_geometry(&[[0.0; 3]], &[-1.0]).is_err());
    assert!(box_geometry(&[[0.0; 3]], &[1.0, 1.0]).is_err());
    // boxes that overflow f64 are input errors, not panics or NaN
    assert!(box_geometry(&[[1e308, 0.0, 0.0]], &[1e308]).is_err());
    assert!(box_geometry(&[[0.0; 3]], &[1.7e308]).is_err());
    let msg = box_geometry(&[[0.0; 3], [1.0; 3]], &[1.0, f64::INFINITY])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("particle 1"), "{msg}");
}

#[test]
fn pairs_are_sorted_and_complete() {
    let (x, h) = random_cloud(81, 4, 0.75, 2.0);
    let pg = box_geometry(&x, &h).unwrap();
    let (lo, hi) = boxes(&x, &h);
    let nb = naive_neighbours(&lo, &hi);
    assert_eq!(pg.pairs.len(), nb.pair_count());
    assert!(pg.pairs.windows(2).all(|w| w[0] < w[1]));
    assert!(pg.pairs.iter().all(|p| p[0] < p[1]));
    let _ = to_pairs(&nb, &geometry_of(&x, &h).1);
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    fn cloud() -> impl Strategy<Value = (Vec<[f64; 3]>, Vec<f64>)> {
        // up to 12 boxes on a coarse dyadic grid (coincident faces are frequent)
        // or at random positions; sizes 1:4.
        proptest::collection::vec(
            (0u8..8, 0u8..8, 0u8..8, 1u8..5, any::<bool>(), 0.0f64..1.0),
            1..12,
        )
        .prop_map(|v| {
            let mut x = Vec::new();
            let mut h = Vec::new();
            for (i, j, k, s, snap, f) in v {
                let jit = if snap { 0.0 } else { f * 0.37 };
                x.push([
                    i as f64 * 0.5 + jit,
                    j as f64 * 0.5 - jit,
                    k as f64 * 0.5 + 0.5 * jit,
                ]);
                h.push(s as f64 * 0.25);
            }
            (x, h)
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn identities_hold((x, h) in cloud()) {
            let pg = box_geometry(&x, &h).unwrap();
            // 1: union volume
            let (lo, hi) = boxes(&x, &h);
            let u = union_volume(&lo, &hi);
            let s: f64 = pg.volumes.iter().sum();
            prop_assert!(((s - u) / u).abs() <= 1e-12, "ΣV {} vs {}", s, u);
            // 3: closure
            let r = closure_residuals(&pg);
            for (i, ri) in r.iter().enumerate() {
                prop_assert!(norm(*ri) <= 1e-12 * (2.0 * h[i]).powi(2), "closure at {}: {:?}", i, ri);
            }
            // 4: antisymmetry (structural) is checked through the CSR form
            let (nb, g) = geometry_of(&x, &h);
            for p in 0..nb.len() {
                for e in nb.row(p) {
                    let b = g.beta(&nb, e);
                    let rb = g.beta(&nb, nb.rev[e] as usize);
                    prop_assert_eq!(b, [-rb[0], -rb[1], -rb[2]]);
                }
            }
        }
    }
}

// ---------------------------------------------------------------- the lagged sweep (G2)

/// Sweep a cloud once with the lag on (every row is new, so all are swept).
fn lagged_start(
    x: &[[f64; 3]],
    h: &[f64],
    tol: f64,
) -> (Neighbours, Geometry, fvpm_core::geometry::SweepMemory) {
    let b = Boxes::new(x, h);
    let nb = naive_neighbours(&b.lo, &b.hi);
    let active = vec![true; x.len()];
    let mut g = Geometry::default();
    let mut mem = fvpm_core::geometry::SweepMemory::default();
    let swept =
        fvpm_core::geometry::compute_lagged_into(&mut g, &mut mem, tol, &[], &b, x, &active, &nb);
    assert_eq!(swept, x.len(), "a first lagged sweep sweeps every row");
    assert_eq!(
        g,
        compute(&b, x, &active, &nb),
        "a full lagged sweep is the exact one"
    );
    (nb, g, mem)
}

/// One lagged update of a moved cloud on the same list: its boxes, active flags and the
/// rows swept.
fn resweep(
    g: &mut Geometry,
    mem: &mut fvpm_core::geometry::SweepMemory,
    tol: f64,
    moved: &[[f64; 3]],
    h: &[f64],
    nb: &Neighbours,
) -> (Boxes, Vec<bool>, usize) {
    let b = Boxes::new(moved, h);
    let active = vec![true; moved.len()];
    let swept = fvpm_core::geometry::compute_lagged_into(g, mem, tol, &[], &b, moved, &active, nb);
    (b, active, swept)
}

#[test]
fn the_lagged_sweep_keeps_rows_that_did_not_move_relative_to_each_other() {
    let (x, h) = random_cloud(11, 4, 0.75, 1.5);
    let tol = 1e-3;
    let (nb, mut g, mut mem) = lagged_start(&x, &h, tol);
    let before = g.clone();
    // a common translation, far above the tolerance: nothing is swept, nothing changes,
    // and the stored geometry is the exact one of the moved cloud up to round-off
    let shift = [0.37, -0.21, 0.55];
    let moved: Vec<[f64; 3]> = x
        .iter()
        .map(|p| std::array::from_fn(|a| p[a] + shift[a]))
        .collect();
    let (b, active, swept) = resweep(&mut g, &mut mem, tol, &moved, &h, &nb);
    assert_eq!(swept, 0);
    assert_eq!(g.gamma, before.gamma);
    let exact = compute(&b, &moved, &active, &nb);
    for i in 0..x.len() {
        let v = exact.volume[i];
        assert!(
            (g.volume[i] - v).abs() <= 1e-12 * v,
            "V_{i}: kept {} against exact {v}",
            g.volume[i]
        );
    }
}

#[test]
fn the_lagged_sweep_sweeps_exactly_the_rows_a_moved_box_belongs_to() {
    let (x, h) = random_cloud(12, 4, 0.75, 1.5);
    let tol = 1e-3;
    let (nb, mut g, mut mem) = lagged_start(&x, &h, tol);
    let before = g.clone();
    let k = x.len() / 2;
    let mut moved = x.clone();
    moved[k][1] += 0.01 * h[k]; // ten times the tolerance
    let (b, active, swept) = resweep(&mut g, &mut mem, tol, &moved, &h, &nb);
    // row k and every row that names k
    let rows: Vec<usize> = (0..x.len())
        .filter(|&p| p == k || nb.row(p).any(|e| nb.index[e] as usize == k))
        .collect();
    assert_eq!(swept, rows.len());
    let exact = compute(&b, &moved, &active, &nb);
    for p in 0..x.len() {
        let r = nb.row(p);
        let want = if rows.contains(&p) { &exact } else { &before };
        assert_eq!(
            g.gamma[r.clone()],
            want.gamma[r.clone()],
            "row {p} (swept: {})",
            rows.contains(&p)
        );
        assert_eq!(g.moment[r.clone()], want.moment[r]);
        assert_eq!(g.boundary[p], want.boundary[p]);
    }
}

#[test]
fn the_lagged_geometry_errs_by_the_order_of_its_tolerance() {
    // a strain of 0.5 tol everywhere: no row is swept; the kept geometry is the exact one
    // of the unstrained cloud, so it differs from the strained cloud's by O(strain)
    let (x, h) = random_cloud(13, 4, 0.75, 1.5);
    let tol = 1e-3;
    let (nb, mut g, mut mem) = lagged_start(&x, &h, tol);
    // lengths relative to the smallest half-width: every offset (≤ 2 h_max + skin) moves
    // by strain × offset, which must stay ≤ tol × h_p
    let hmin = h.iter().cloned().fold(f64::INFINITY, f64::min);
    let hmax = h.iter().cloned().fold(0.0, f64::max);
    let strain = 0.5 * tol * hmin / (4.0 * hmax);
    let moved: Vec<[f64; 3]> = x
        .iter()
        .map(|p| [p[0] * (1.0 + strain), p[1], p[2]])
        .collect();
    let (b, active, swept) = resweep(&mut g, &mut mem, tol, &moved, &h, &nb);
    assert_eq!(swept, 0);
    let exact = compute(&b, &moved, &active, &nb);
    let mut worst: f64 = 0.0;
    for e in 0..nb.index.len() {
        let p = (0..x.len()).find(|&p| nb.row(p).contains(&e)).unwrap();
        let face = (2.0 * h[p]).powi(2);
        worst = worst.max(norm(std::array::from_fn(|a| g.gamma[e][a] - exact.gamma[e][a])) / face);
    }
    // the exact Γ moves by about the strain times the face area; the lag must not err by
    // more than a small multiple of that, and it must err (the test can fail both ways)
    assert!(worst > 0.0, "the strain did not change Γ");
    assert!(
        worst <= 10.0 * strain,
        "lag error {worst:e} for a strain {strain:e}"
    );
}

#[test]
fn the_lagged_sweep_carries_unchanged_rows_across_a_rebuild() {
    let (x, h) = random_cloud(14, 4, 0.75, 1.5);
    let tol = 1e-3;
    let (nb, mut g, mut mem) = lagged_start(&x, &h, tol);
    let before = g.clone();
    // a rebuild with a skin: some rows gain entries (boxes within the skin), the others
    // are unchanged and are carried over with their numbers
    let b = Boxes::new(&x, &h);
    let active = vec![true; x.len()];
    let new = fvpm_core::geometry::neighbours::build(&b.lo, &b.hi, &active, 0.05);
    let changed = (0..x.len())
        .filter(|&p| nb.index[nb.row(p)] != new.index[new.row(p)])
        .count();
    assert!(
        changed > 0 && changed < x.len(),
        "the skin changed {changed} of {} rows",
        x.len()
    );
    mem.carry_over(&mut g, &nb, &new);
    let swept =
        fvpm_core::geometry::compute_lagged_into(&mut g, &mut mem, tol, &[], &b, &x, &active, &new);
    assert_eq!(swept, changed);
    let exact = compute(&b, &x, &active, &new);
    assert_eq!(g.gamma, exact.gamma);
    assert_eq!(g.moment, exact.moment);
    assert_eq!(g.volume, before.volume);
}
