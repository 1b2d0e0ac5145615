//! Independent reference computations for the tests.
//!
//! Nothing here calls fvpm-core's geometry: these are brute-force constructions written
//! separately (global cell decompositions, Monte Carlo, O(N²) pair tests) so that the tests
//! compare two code paths, not one with itself.

use fvpm_core::Neighbours;

/// Small deterministic RNG (splitmix64), so the tests need no external crate.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
}

/// Boxes lo = x − h, hi = x + h, computed the same way as `fvpm_core::Boxes`.
pub fn boxes(x: &[[f64; 3]], h: &[f64]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let lo = x
        .iter()
        .zip(h)
        .map(|(p, &hh)| [p[0] - hh, p[1] - hh, p[2] - hh])
        .collect();
    let hi = x
        .iter()
        .zip(h)
        .map(|(p, &hh)| [p[0] + hh, p[1] + hh, p[2] + hh])
        .collect();
    (lo, hi)
}

/// O(N²) neighbour list: every pair whose closed boxes intersect on all axes.
pub fn naive_neighbours(lo: &[[f64; 3]], hi: &[[f64; 3]]) -> Neighbours {
    let n = lo.len();
    let mut nb = Neighbours {
        offsets: vec![0],
        ..Default::default()
    };
    for i in 0..n {
        for j in 0..n {
            if i != j && (0..3).all(|a| lo[i][a] <= hi[j][a] && lo[j][a] <= hi[i][a]) {
                nb.index.push(j as u32);
            }
        }
        nb.offsets.push(nb.index.len());
    }
    for p in 0..n {
        for e in nb.offsets[p]..nb.offsets[p + 1] {
            let q = nb.index[e] as usize;
            let row = &nb.index[nb.offsets[q]..nb.offsets[q + 1]];
            let f = row.iter().position(|&t| t as usize == p).unwrap();
            nb.rev.push((nb.offsets[q] + f) as u32);
        }
    }
    nb
}

/// Sorted, deduplicated coordinates along axis a of all box faces inside [lo, hi].
fn breakpoints(lo: &[[f64; 3]], hi: &[[f64; 3]], a: usize, lo_c: f64, hi_c: f64) -> Vec<f64> {
    let mut v = vec![lo_c, hi_c];
    for k in 0..lo.len() {
        for c in [lo[k][a], hi[k][a]] {
            if c > lo_c && c < hi_c {
                v.push(c);
            }
        }
    }
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// Kernel count σ at a point (open boxes).
pub fn sigma_at(lo: &[[f64; 3]], hi: &[[f64; 3]], p: [f64; 3]) -> usize {
    (0..lo.len())
        .filter(|&k| (0..3).all(|a| lo[k][a] < p[a] && p[a] < hi[k][a]))
        .count()
}

/// V_i by the cell partition of box i (theory §1.2, reference algorithm): the product grid
/// of all face coordinates inside box i, σ evaluated at each cell centre by brute force.
pub fn cell_volume(lo: &[[f64; 3]], hi: &[[f64; 3]], i: usize) -> f64 {
    // only boxes that intersect box i matter
    let near: Vec<usize> = (0..lo.len())
        .filter(|&k| (0..3).all(|a| lo[k][a] < hi[i][a] && lo[i][a] < hi[k][a]))
        .collect();
    let nlo: Vec<[f64; 3]> = near.iter().map(|&k| lo[k]).collect();
    let nhi: Vec<[f64; 3]> = near.iter().map(|&k| hi[k]).collect();
    let g: Vec<Vec<f64>> = (0..3)
        .map(|a| breakpoints(&nlo, &nhi, a, lo[i][a], hi[i][a]))
        .collect();
    let mut v = 0.0;
    for ix in 0..g[0].len() - 1 {
        for iy in 0..g[1].len() - 1 {
            for iz in 0..g[2].len() - 1 {
                let p = [
                    0.5 * (g[0][ix] + g[0][ix + 1]),
                    0.5 * (g[1][iy] + g[1][iy + 1]),
                    0.5 * (g[2][iz] + g[2][iz + 1]),
                ];
                let s = sigma_at(&nlo, &nhi, p);
                assert!(s > 0, "cell of box {i} not covered by it");
                let vol = (g[0][ix + 1] - g[0][ix])
                    * (g[1][iy + 1] - g[1][iy])
                    * (g[2][iz + 1] - g[2][iz]);
                v += vol / s as f64;
            }
        }
    }
    v
}

/// Volume of the union of the boxes (Klee's measure), by slabs along x and a 2-D
/// coverage grid in each slab. Independent of the Shepard functions.
pub fn union_volume(lo: &[[f64; 3]], hi: &[[f64; 3]]) -> f64 {
    let n = lo.len();
    if n == 0 {
        return 0.0;
    }
    let xmin = lo.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
    let xmax = hi.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max);
    let xs = breakpoints(lo, hi, 0, xmin, xmax);
    let mut total = 0.0;
    for w in xs.windows(2) {
        let xm = 0.5 * (w[0] + w[1]);
        let in_slab: Vec<usize> = (0..n).filter(|&k| lo[k][0] < xm && xm < hi[k][0]).collect();
        if in_slab.is_empty() {
            continue;
        }
        let slo: Vec<[f64; 3]> = in_slab.iter().map(|&k| lo[k]).collect();
        let shi: Vec<[f64; 3]> = in_slab.iter().map(|&k| hi[k]).collect();
        let ymin = slo.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let ymax = shi.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        let zmin = slo.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
        let zmax = shi.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
        let ys = breakpoints(&slo, &shi, 1, ymin, ymax);
        let zs = breakpoints(&slo, &shi, 2, zmin, zmax);
        let (my, mz) = (ys.len() - 1, zs.len() - 1);
        let mut cover = vec![false; my * mz];
        for k in 0..slo.len() {
            let y0 = ys.partition_point(|&t| t < slo[k][1]);
            let y1 = ys.partition_point(|&t| t < shi[k][1]);
            let z0 = zs.partition_point(|&t| t < slo[k][2]);
            let z1 = zs.partition_point(|&t| t < shi[k][2]);
            for iy in y0..y1 {
                for iz in z0..z1 {
                    cover[iy * mz + iz] = true;
                }
            }
        }
        let mut area = 0.0;
        for iy in 0..my {
            for iz in 0..mz {
                if cover[iy * mz + iz] {
                    area += (ys[iy + 1] - ys[iy]) * (zs[iz + 1] - zs[iz]);
                }
            }
        }
        total += (w[1] - w[0]) * area;
    }
    total
}

/// Monte Carlo estimate of V_i = |Ω_i| · mean over uniform points of box i of 1/σ.
///
/// Returns (estimate, bound): since 1/σ ∈ (0, 1], its variance is ≤ 1/4 and the standard
/// error is ≤ |Ω_i|/(2√K); `bound` is 5 times that (a 5-sigma bound).
pub fn monte_carlo_volume(
    lo: &[[f64; 3]],
    hi: &[[f64; 3]],
    i: usize,
    samples: usize,
    rng: &mut Rng,
) -> (f64, f64) {
    let near: Vec<usize> = (0..lo.len())
        .filter(|&k| (0..3).all(|a| lo[k][a] < hi[i][a] && lo[i][a] < hi[k][a]))
        .collect();
    let nlo: Vec<[f64; 3]> = near.iter().map(|&k| lo[k]).collect();
    let nhi: Vec<[f64; 3]> = near.iter().map(|&k| hi[k]).collect();
    let vol: f64 = (0..3).map(|a| hi[i][a] - lo[i][a]).product();
    let mut sum = 0.0;
    for _ in 0..samples {
        let p = [
            rng.range(lo[i][0], hi[i][0]),
            rng.range(lo[i][1], hi[i][1]),
            rng.range(lo[i][2], hi[i][2]),
        ];
        let s = sigma_at(&nlo, &nhi, p).max(1);
        sum += 1.0 / s as f64;
    }
    let est = vol * sum / samples as f64;
    let bound = 5.0 * vol / (2.0 * (samples as f64).sqrt());
    (est, bound)
}

/// A cubic lattice of n³ points with spacing dx, each coordinate jittered uniformly by
/// ±jitter·dx, and half-widths h_over_dx·dx scaled by a random factor in [1, size_ratio).
pub fn jittered_cloud(
    n: usize,
    dx: f64,
    h_over_dx: f64,
    jitter: f64,
    size_ratio: f64,
    rng: &mut Rng,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut x = Vec::new();
    let mut h = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = [i, j, k].map(|c| (c as f64 + rng.range(-jitter, jitter)) * dx);
                x.push(p);
                h.push(h_over_dx * dx * rng.range(1.0, size_ratio));
            }
        }
    }
    (x, h)
}

/// An exact cubic lattice of n³ points with spacing dx (a power of two keeps every face
/// coordinate exact) and uniform half-width h.
pub fn lattice(n: usize, dx: f64, h: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut x = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                x.push([i as f64 * dx, j as f64 * dx, k as f64 * dx]);
            }
        }
    }
    let hs = vec![h; x.len()];
    (x, hs)
}

/// `--set` items of the seed case on an 866-particle specimen (a descent to 30 µm, a slide
/// of 1 R): the tiny scratch run of the tests.
pub fn tiny_scratch_overrides() -> Vec<String> {
    [
        "specimen.finest_spacing=80e-6",
        "specimen.refined_radius=250e-6",
        "specimen.total_radius=0.5e-3",
        "specimen.scratch_length=0.6e-3",
        "indenter.start_x=0.15e-3",
        "indenter.slide_distance=0.2e-3",
        "indenter.depth=30e-6",
    ]
    .map(String::from)
    .to_vec()
}
