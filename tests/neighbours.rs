//! Neighbour search: the multi-level grid (`build`, `build_serial`) against the O(N²)
//! reference (`build_naive`) and against an independent brute force written here, on
//! jittered lattices with mixed sizes, graded clouds, exact lattices whose faces touch
//! exactly, clouds far from the origin, random small clouds (proptest), and determinism
//! across thread counts.

use fvpm_core::neighbours::{build, build_naive, build_serial, NeighbourSearch, Neighbours};
use proptest::prelude::*;

/// xorshift64* (Vigna): deterministic, no dependencies.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
}

#[derive(Debug, Clone)]
struct TestCloud {
    lo: Vec<[f64; 3]>,
    hi: Vec<[f64; 3]>,
    active: Vec<bool>,
}

impl TestCloud {
    fn from_cubes(x: &[[f64; 3]], h: &[f64]) -> Self {
        let lo = x
            .iter()
            .zip(h)
            .map(|(c, &h)| [c[0] - h, c[1] - h, c[2] - h])
            .collect();
        let hi = x
            .iter()
            .zip(h)
            .map(|(c, &h)| [c[0] + h, c[1] + h, c[2] + h])
            .collect();
        TestCloud {
            lo,
            hi,
            active: vec![true; x.len()],
        }
    }

    fn deactivate_some(&mut self, fraction: f64, seed: u64) {
        let mut rng = Rng::new(seed);
        for a in &mut self.active {
            if rng.unit() < fraction {
                *a = false;
            }
        }
    }
}

/// Independent brute force: the sorted list of pairs (i < j) by the criterion, written
/// directly from its definition.
fn brute_pairs(c: &TestCloud, skin: f64) -> Vec<(u32, u32)> {
    let n = c.lo.len();
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if !(c.active[i] && c.active[j]) {
                continue;
            }
            let hit = (0..3).all(|a| {
                if skin == 0.0 {
                    c.lo[i][a] <= c.hi[j][a] && c.lo[j][a] <= c.hi[i][a]
                } else {
                    c.lo[i][a] - skin <= c.hi[j][a] && c.lo[j][a] - skin <= c.hi[i][a]
                }
            });
            if hit {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

/// Structural checks beyond `check_invariants`: N rows, inactive rows empty.
fn check_structure(nb: &Neighbours, c: &TestCloud) {
    nb.check_invariants().unwrap();
    assert_eq!(nb.len(), c.lo.len());
    for (p, &a) in c.active.iter().enumerate() {
        if !a {
            assert!(nb.row(p).is_empty(), "inactive particle {p} has neighbours");
        }
    }
}

/// Grid (parallel and serial) == naive == independent brute force. Returns the list.
fn assert_all_agree(c: &TestCloud, skin: f64) -> Neighbours {
    let grid = build(&c.lo, &c.hi, &c.active, skin);
    let serial = build_serial(&c.lo, &c.hi, &c.active, skin);
    let naive = build_naive(&c.lo, &c.hi, &c.active, skin);
    check_structure(&grid, c);
    check_structure(&naive, c);
    assert_eq!(grid, serial, "parallel grid != serial grid (skin {skin})");
    assert_eq!(grid, naive, "grid != naive (skin {skin})");
    let pairs: Vec<(u32, u32)> = grid.pairs().collect();
    assert_eq!(
        pairs,
        brute_pairs(c, skin),
        "grid != brute force (skin {skin})"
    );
    assert_eq!(pairs.len(), grid.pair_count());
    grid
}

/// Jittered cube lattice (m³ points, spacing dx, jitter ±jitter·dx) with random half-widths
/// in [h_lo, h_hi]·dx, shifted by `origin`.
fn jittered(
    m: usize,
    dx: f64,
    jitter: f64,
    h_lo: f64,
    h_hi: f64,
    origin: [f64; 3],
    seed: u64,
) -> TestCloud {
    let mut rng = Rng::new(seed);
    let mut x = Vec::new();
    let mut h = Vec::new();
    for k in 0..m {
        for j in 0..m {
            for i in 0..m {
                let c = [i, j, k].map(|t| t as f64 * dx);
                x.push([0, 1, 2].map(|a| origin[a] + c[a] + jitter * dx * rng.range(-1.0, 1.0)));
                h.push(dx * rng.range(h_lo, h_hi));
            }
        }
    }
    TestCloud::from_cubes(&x, &h)
}

/// Graded along z: layers of thickness dz_k = dx0·r^k up to 10·dx0, each a jittered square
/// lattice with h = 0.75·dz_k; the particle order is shuffled to defeat any locality.
fn graded(side_cells: usize, dx0: f64, r: f64, origin: [f64; 3], seed: u64) -> TestCloud {
    let mut rng = Rng::new(seed);
    let side = side_cells as f64 * dx0;
    let mut x = Vec::new();
    let mut h = Vec::new();
    let mut z0 = 0.0;
    let mut d = dx0;
    while d <= 10.0 * dx0 * (1.0 + 1e-9) {
        let nk = (side / d).ceil() as usize;
        let s = side / nk as f64;
        for j in 0..nk {
            for i in 0..nk {
                let c = [(i as f64 + 0.5) * s, (j as f64 + 0.5) * s, z0 + 0.5 * d];
                let jit = [0.1 * s, 0.1 * s, 0.1 * d];
                x.push([0, 1, 2].map(|a| origin[a] + c[a] + jit[a] * rng.range(-1.0, 1.0)));
                h.push(0.75 * d);
            }
        }
        z0 += d;
        d *= r;
    }
    // Fisher–Yates shuffle.
    for i in (1..x.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        x.swap(i, j);
        h.swap(i, j);
    }
    TestCloud::from_cubes(&x, &h)
}

#[test]
fn grid_matches_naive_on_jittered_lattices_with_mixed_sizes() {
    // Sizes 1:4 between neighbours: h in [0.3, 1.2]·dx.
    let c = jittered(14, 1e-4, 0.1, 0.3, 1.2, [0.0; 3], 11);
    let nb = assert_all_agree(&c, 0.0);
    assert!(nb.pair_count() > 10 * c.lo.len());
    assert_all_agree(&c, 0.1 * 1e-4);
    // Uniform sizes at h/dx = 0.75 and 1.0.
    for (h, seed) in [(0.75, 12), (1.0, 13)] {
        let c = jittered(14, 1e-4, 0.1, h, h, [0.0; 3], seed);
        assert_all_agree(&c, 0.0);
    }
}

#[test]
fn grid_matches_naive_with_inactive_particles() {
    let mut c = jittered(12, 1e-4, 0.2, 0.3, 1.2, [0.0; 3], 21);
    c.deactivate_some(0.25, 22);
    assert_all_agree(&c, 0.0);
    assert_all_agree(&c, 3e-5);
    c.deactivate_some(1.0, 23);
    let nb = assert_all_agree(&c, 0.0);
    assert_eq!(nb.pair_count(), 0);
}

#[test]
fn grid_matches_naive_on_graded_cloud_spanning_1_to_10() {
    let c = graded(20, 1e-4, 1.1, [0.0; 3], 31);
    let w: Vec<f64> = c.lo.iter().zip(&c.hi).map(|(l, h)| h[0] - l[0]).collect();
    let (wmin, wmax) = w
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(wmax / wmin > 9.0, "size ratio {}", wmax / wmin);
    let nb = assert_all_agree(&c, 0.0);
    assert!(nb.pair_count() > 5 * c.lo.len());
    assert_all_agree(&c, 0.05 * wmin);
}

#[test]
fn grid_matches_naive_on_exact_lattices_with_touching_faces() {
    // dx and h exact binary fractions: opposite faces of neighbours coincide exactly.
    for (dx, origin) in [
        (0.25, [0.0; 3]),
        (2f64.powi(-14), [1024.0, -512.0, 3.0]),
        (2f64.powi(-10), [-7.5, 0.0, 1e3]),
    ] {
        let m = 10;
        let c = jittered(m, dx, 0.0, 0.5, 0.5, origin, 41);
        let nb = assert_all_agree(&c, 0.0);
        // Every interior particle touches its full 3×3×3 block.
        for k in 1..m - 1 {
            for j in 1..m - 1 {
                for i in 1..m - 1 {
                    let p = (k * m + j) * m + i;
                    assert_eq!(nb.row(p).len(), 26, "dx {dx}, particle {p}");
                }
            }
        }
        assert_eq!(nb.row(0).len(), 7);
        // h = dx (2h/dx integer again): second neighbours touch too: 5³ − 1.
        let c = jittered(m, dx, 0.0, 1.0, 1.0, origin, 42);
        let nb = assert_all_agree(&c, 0.0);
        let p = (4 * m + 4) * m + 4;
        assert_eq!(nb.row(p).len(), 124);
    }
    // A decimal spacing (faces touch or miss by an ulp, as rounding dictates): must still agree.
    let c = jittered(12, 1e-4, 0.0, 0.5, 0.5, [0.0; 3], 43);
    assert_all_agree(&c, 0.0);
    let c = jittered(12, 1e-4, 0.0, 1.0, 1.0, [0.0; 3], 44);
    assert_all_agree(&c, 0.0);
}

#[test]
fn grid_matches_naive_far_from_the_origin() {
    // Cloud centred near 1e3 m with h ~ 1e-5 m: coordinates carry ~8 significant digits of h.
    let c = jittered(12, 1.5e-5, 0.1, 0.5, 1.5, [1e3, -2e3, 5e2], 51);
    assert!((c.hi[0][0] - c.lo[0][0]) < 5e-5);
    let nb = assert_all_agree(&c, 0.0);
    assert!(nb.pair_count() > 5 * c.lo.len());
    assert_all_agree(&c, 1e-6);
    // Graded, far away, shuffled.
    let c = graded(12, 1e-5, 1.15, [1e3, 1e3, -1e3], 52);
    assert_all_agree(&c, 0.0);
}

#[test]
fn tiny_clouds_do_not_panic() {
    let empty = TestCloud {
        lo: vec![],
        hi: vec![],
        active: vec![],
    };
    let nb = assert_all_agree(&empty, 0.0);
    assert_eq!(nb.offsets, vec![0]);
    let one = TestCloud::from_cubes(&[[1e3, 1e3, 1e3]], &[1e-5]);
    let nb = assert_all_agree(&one, 1e-6);
    assert_eq!(nb.offsets, vec![0, 0]);
    let mut two = TestCloud::from_cubes(&[[0.0; 3], [0.0; 3]], &[1.0, 1.0]);
    assert_eq!(assert_all_agree(&two, 0.0).pair_count(), 1);
    two.active[1] = false;
    assert_eq!(assert_all_agree(&two, 0.0).pair_count(), 0);
}

#[test]
fn output_is_bit_identical_across_thread_counts() {
    let pool = |t| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
    };
    let (p1, p2) = (pool(1), pool(2));
    let mut clouds = vec![
        jittered(30, 1e-4, 0.1, 0.75, 0.75, [0.0; 3], 61),
        jittered(25, 1e-4, 0.1, 0.3, 1.2, [1e3, 0.0, -1e3], 62),
        graded(30, 1e-4, 1.05, [0.0; 3], 63),
    ];
    clouds[1].deactivate_some(0.1, 64);
    for c in &clouds {
        for skin in [0.0, 1e-5] {
            let a = p1.install(|| build(&c.lo, &c.hi, &c.active, skin));
            let b = p2.install(|| build(&c.lo, &c.hi, &c.active, skin));
            let s = build_serial(&c.lo, &c.hi, &c.active, skin);
            check_structure(&a, c);
            assert_eq!(a.offsets, b.offsets);
            assert_eq!(a.index, b.index);
            assert_eq!(a.rev, b.rev);
            assert_eq!(a, s);
        }
    }
}

#[test]
fn reused_search_matches_fresh_builds_across_clouds() {
    // One search and one output, reused over clouds of changing size and structure, on
    // pools of 1 and 2 threads: always exactly the fresh result.
    let mut clouds = vec![
        jittered(20, 1e-4, 0.1, 0.75, 0.75, [0.0; 3], 71),
        graded(16, 1e-4, 1.1, [1e3, 0.0, 0.0], 72),
        jittered(6, 1e-4, 0.3, 0.3, 1.2, [0.0; 3], 73),
        jittered(12, 2f64.powi(-10), 0.0, 0.5, 0.5, [0.0; 3], 74),
    ];
    clouds[2].deactivate_some(0.3, 75);
    let mut parallel = NeighbourSearch::new();
    let mut serial = NeighbourSearch::serial();
    let mut out_p = Neighbours::default();
    let mut out_s = Neighbours::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for round in 0..2 {
        for c in &clouds {
            let skin = if round == 0 { 0.0 } else { 2e-6 };
            pool.install(|| parallel.build_into(&c.lo, &c.hi, &c.active, skin, &mut out_p))
                .unwrap();
            serial
                .build_into(&c.lo, &c.hi, &c.active, skin, &mut out_s)
                .unwrap();
            let fresh = build_serial(&c.lo, &c.hi, &c.active, skin);
            assert_eq!(out_p, fresh);
            assert_eq!(out_s, fresh);
            check_structure(&out_p, c);
        }
    }
}

/// A random small cloud: centres and half-widths on a 1/8 grid (so exact touches are
/// frequent), some inactive.
fn small_cloud() -> impl Strategy<Value = TestCloud> {
    prop::collection::vec(
        (
            (0i32..24, 0i32..24, 0i32..24),
            1i32..12,
            prop::bool::weighted(0.85),
        ),
        0..48,
    )
    .prop_map(|parts| {
        let x: Vec<[f64; 3]> = parts
            .iter()
            .map(|&((a, b, c), _, _)| [a, b, c].map(|t| t as f64 / 8.0))
            .collect();
        let h: Vec<f64> = parts.iter().map(|&(_, k, _)| k as f64 / 16.0).collect();
        let mut cloud = TestCloud::from_cubes(&x, &h);
        cloud.active = parts.iter().map(|&(_, _, a)| a).collect();
        cloud
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn grid_matches_naive_on_random_small_clouds(
        cloud in small_cloud(),
        skin_eighths in 0u32..4,
        offset in prop::sample::select(vec![0.0, 1e3, -1e6]),
    ) {
        let mut cloud = cloud;
        for b in cloud.lo.iter_mut().chain(cloud.hi.iter_mut()) {
            for v in b.iter_mut() {
                *v += offset;
            }
        }
        let skin = skin_eighths as f64 / 8.0;
        assert_all_agree(&cloud, skin);
    }
}
