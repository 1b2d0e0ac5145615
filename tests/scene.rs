//! The scratch specimen and the validation lattices (`fvpm_core::scene`), checked against
//! independent references: brute-force kernel counts at pseudo-random points, the union
//! volume by a global cell decomposition, analytic volumes, distances computed here from
//! the geometry alone, and exact mirror images.

use std::f64::consts::PI;

use fvpm_core::box_geometry;
use fvpm_core::scene::{
    box_lattice, cylinder_lattice, scratch_specimen, Axis, SceneError, ScratchSpecimenParams,
    Specimen,
};
use fvpm_tests::{boxes, sigma_at, union_volume, Rng};

/// Distance from p to the segment (0,0,0)–(L,0,0), written independently of the library.
fn dist_to_centre_line(p: [f64; 3], l: f64) -> f64 {
    let t = p[0].clamp(0.0, l);
    ((p[0] - t).powi(2) + p[1].powi(2) + p[2].powi(2)).sqrt()
}

fn defaults(half: bool) -> Specimen {
    scratch_specimen(&ScratchSpecimenParams {
        half,
        ..Default::default()
    })
    .unwrap()
}

/// A small specimen (a few hundred particles) for the brute-force references.
fn coarse(half: bool) -> ScratchSpecimenParams {
    ScratchSpecimenParams {
        finest_spacing: 1.0,
        refined_radius: 4.0,
        scratch_length: 6.0,
        total_radius: 10.0,
        half,
        ..Default::default()
    }
}

/// Analytic volume of {dist ≤ R, −∞ < z ≤ 0} ∪ the slab 0 < z ≤ s over its top face:
/// half-cylinder πR²L/2 + two quarter-spheres (one hemisphere, 2πR³/3) + s·(2RL + πR²).
fn body_volume(r: f64, l: f64, s: f64) -> f64 {
    PI * r * r * l / 2.0 + 2.0 / 3.0 * PI * r.powi(3) + s * (2.0 * r * l + PI * r * r)
}

/// All pairs of boxes that overlap or touch (closed boxes), by sort and sweep along x.
fn overlapping_pairs(lo: &[[f64; 3]], hi: &[[f64; 3]]) -> Vec<(usize, usize)> {
    let mut order: Vec<usize> = (0..lo.len()).collect();
    order.sort_by(|&a, &b| lo[a][0].total_cmp(&lo[b][0]));
    let mut pairs = Vec::new();
    for (n, &i) in order.iter().enumerate() {
        for &j in &order[n + 1..] {
            if lo[j][0] > hi[i][0] {
                break;
            }
            if (1..3).all(|a| lo[i][a] <= hi[j][a] && lo[j][a] <= hi[i][a]) {
                pairs.push((i.min(j), i.max(j)));
            }
        }
    }
    pairs
}

// ---------------------------------------------------------------------------- counts

#[test]
fn default_counts_full_and_half() {
    let full = defaults(false);
    let half = defaults(true);
    println!("full model:\n{}", full.summary());
    println!("half model:\n{}", half.summary());
    let (nf, nh) = (full.len(), half.len());
    println!("particles: full {nf}, half {nh} (seed: 21 143)");
    assert!((10_000..=60_000).contains(&nf), "full count {nf}");
    let ratio = nh as f64 / nf as f64;
    assert!((0.45..0.55).contains(&ratio), "half/full = {ratio}");
    for s in [&full, &half] {
        let st = s.stats();
        assert_eq!(st.count, s.len());
        assert_eq!(st.per_hull.iter().sum::<usize>(), s.len());
        let lay = s.layout.as_ref().unwrap();
        assert_eq!(st.per_hull.len(), lay.hull_count() + 1);
        assert!(st.per_hull.iter().all(|&c| c > 0));
        assert_eq!(st.fixed, st.per_hull[lay.hull_count()]);
        assert_eq!(
            st.min_spacing,
            ScratchSpecimenParams::default().finest_spacing
        );
        assert!((st.max_spacing - lay.spacing[lay.hull_count()]).abs() < 1e-15);
        // the outer radius is the requested one and the growth at most the requested one
        assert!((lay.outer_radius - 1.2e-3).abs() < 1e-12);
        assert!(lay.growth <= 1.2 && lay.growth > 1.1);
        // the coverage patch is small with the defaults
        assert!(lay.max_raise < 1.1, "max raise {}", lay.max_raise);
        assert!(lay.raised < s.len() / 50, "{} raised", lay.raised);
    }
}

// ---------------------------------------------------------------------------- coverage

/// σ(p) ≥ 1 by brute force over all boxes at `n` pseudo-random points of the intended
/// body: dist < r_N (the outermost hull's centre surface) and z < surface_z − Δx₀; y ≥ 0
/// for the half model.
fn assert_no_holes(s: &Specimen, n: usize, seed: u64) {
    let lay = s.layout.as_ref().unwrap();
    let l = lay.scratch_length;
    let r = lay.radius[lay.hull_count()];
    let dx0 = lay.spacing[0];
    let (lo, hi) = boxes(&s.x, &s.h);
    let mut rng = Rng::new(seed);
    let mut tested = 0;
    while tested < n {
        let p = [
            -r + (l + 2.0 * r) * rng.uniform(),
            if lay.half {
                r * rng.uniform()
            } else {
                r * (2.0 * rng.uniform() - 1.0)
            },
            s.surface_z - dx0 - r * rng.uniform(),
        ];
        if dist_to_centre_line(p, l) >= r {
            continue;
        }
        tested += 1;
        assert!(sigma_at(&lo, &hi, p) >= 1, "hole at {p:?}");
    }
}

#[test]
fn default_specimen_has_no_holes() {
    assert_no_holes(&defaults(false), 4000, 1);
}

#[test]
fn default_half_specimen_has_no_holes() {
    let s = defaults(true);
    assert_no_holes(&s, 3000, 2);
    // and the strip next to the symmetry plane is covered
    let lay = s.layout.as_ref().unwrap();
    let (lo, hi) = boxes(&s.x, &s.h);
    let mut rng = Rng::new(3);
    let mut tested = 0;
    while tested < 1000 {
        let r = lay.radius[lay.hull_count()];
        let p = [
            -r + (lay.scratch_length + 2.0 * r) * rng.uniform(),
            1e-3 * lay.spacing[0] * rng.uniform(),
            -r * rng.uniform(),
        ];
        if dist_to_centre_line(p, lay.scratch_length) >= r {
            continue;
        }
        tested += 1;
        assert!(
            sigma_at(&lo, &hi, p) >= 1,
            "hole next to the symmetry plane at {p:?}"
        );
    }
}

/// Boxes binned on a uniform grid, for fast kernel counts at many points.
struct CountGrid {
    cell: f64,
    lo: Vec<[f64; 3]>,
    hi: Vec<[f64; 3]>,
    bins: std::collections::HashMap<[i64; 3], Vec<usize>>,
}

impl CountGrid {
    fn new(s: &Specimen) -> Self {
        let (lo, hi) = boxes(&s.x, &s.h);
        let cell = 2.0 * s.h.iter().fold(0.0f64, |a, &b| a.max(b));
        let mut bins: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
        for (i, p) in s.x.iter().enumerate() {
            bins.entry(Self::key(cell, p)).or_default().push(i);
        }
        CountGrid { cell, lo, hi, bins }
    }
    fn key(cell: f64, p: &[f64; 3]) -> [i64; 3] {
        p.map(|c| (c / cell).floor() as i64)
    }
    /// Some box contains p (open boxes); every box centre within one cell of p's cell is
    /// tried, which covers all boxes since 2h ≤ cell.
    fn covered(&self, p: [f64; 3]) -> bool {
        let k = Self::key(self.cell, &p);
        for a in -1..=1 {
            for b in -1..=1 {
                for c in -1..=1 {
                    if let Some(v) = self.bins.get(&[k[0] + a, k[1] + b, k[2] + c]) {
                        if v.iter()
                            .any(|&i| (0..3).all(|d| self.lo[i][d] < p[d] && p[d] < self.hi[i][d]))
                        {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

/// A dense regular grid of points (spacing Δx₀/8, offset off the lattice planes) over the
/// whole body of small specimens, r ≤ r_N and z ≤ 0.
#[test]
fn coarse_specimens_have_no_holes_on_a_dense_grid() {
    for (growth, half) in [(1.2, false), (1.2, true), (1.0, false), (1.6, true)] {
        let p = ScratchSpecimenParams {
            growth,
            total_radius: if growth > 1.4 { 16.0 } else { 10.0 },
            ..coarse(half)
        };
        let s = scratch_specimen(&p).unwrap();
        let lay = s.layout.as_ref().unwrap();
        let (l, r) = (lay.scratch_length, lay.radius[lay.hull_count()]);
        let grid = CountGrid::new(&s);
        let step = lay.spacing[0] / 8.0;
        let n = |a: f64, b: f64| ((b - a) / step).ceil() as i64;
        let (mut tested, mut holes) = (0usize, Vec::new());
        let y0 = if half { 0.0 } else { -r };
        for i in 0..n(-r, l + r) {
            let x = -r + (i as f64 + 0.37) * step;
            for j in 0..n(y0, r) {
                let y = y0 + (j as f64 + 0.41) * step;
                for k in 0..n(-r, 0.0) {
                    let z = -(k as f64 + 0.43) * step;
                    let q = [x, y, z];
                    if dist_to_centre_line(q, l) > r {
                        continue;
                    }
                    tested += 1;
                    if !grid.covered(q) {
                        holes.push(q);
                    }
                }
            }
        }
        println!(
            "growth {growth}, half {half}: {tested} points, {} holes",
            holes.len()
        );
        assert!(
            holes.is_empty(),
            "growth {growth}, half {half}: holes at {:?}",
            &holes[..holes.len().min(5)]
        );
    }
}

// ---------------------------------------------------------------------------- volume

/// Σ V_i = |Ω| (the partition of unity), with |Ω| from the global cell decomposition of
/// the reference, on small specimens.
#[test]
fn volumes_sum_to_the_union_volume() {
    for half in [false, true] {
        let s = scratch_specimen(&coarse(half)).unwrap();
        let pg = box_geometry(&s.x, &s.h).unwrap();
        let sum: f64 = pg.volumes.iter().sum();
        let (lo, hi) = boxes(&s.x, &s.h);
        let union = union_volume(&lo, &hi);
        println!(
            "half = {half}: N = {}, sum V = {sum}, union = {union}",
            s.len()
        );
        assert!(
            (sum - union).abs() <= 1e-10 * union,
            "half = {half}: Σ V = {sum}, |Ω| = {union}"
        );
    }
}

/// Σ V_i against the analytic body volume.
///
/// Reference: the body {dist ≤ R_eff, z ≤ 0} plus the slab (0, surface_z] over its top,
/// with R_eff = R_out + (h_N − Δx_N/2), the outer radius plus the overhang of the
/// outermost boxes beyond the shell they stand for (the same overhang that puts the top at
/// surface_z = h₀ − Δx₀/2 above z = 0). The union of boxes differs from it only in the
/// bumpy outer layer: axis-aligned boxes on a round hull reach out to r_N + h_N·(|n_y| +
/// |n_z|) at a particle (up to √2 h_N on 45° diagonals) and less between particles. The
/// net effect is a few tenths of Δx_N on the radius, and with Δx_N ≈ 0.15 R_out that
/// changes the volume by a few per cent: tolerance 5 %.
#[test]
fn volume_matches_the_analytic_body() {
    // the half model is the full model's y ≥ 0 part (checked particle by particle in
    // `half_model_is_the_y_positive_half_…`); its volume only means something with its
    // mirror images, i.e. as the full model
    for half in [false] {
        let s = defaults(half);
        let lay = s.layout.as_ref().unwrap();
        let n = lay.hull_count();
        let p = ScratchSpecimenParams::default();
        let r_eff = lay.outer_radius + (p.h_over_dx - 0.5) * lay.spacing[n];
        let mut exact = body_volume(r_eff, lay.scratch_length, s.surface_z);
        if half {
            exact *= 0.5;
        }
        let pg = box_geometry(&s.x, &s.h).unwrap();
        let sum: f64 = pg.volumes.iter().sum();
        let rel = sum / exact - 1.0;
        println!("half = {half}: Σ V = {sum:.6e} m³, analytic {exact:.6e} m³, rel {rel:+.4}");
        assert!(
            rel.abs() < 0.05,
            "half = {half}: relative volume error {rel}"
        );
        // the refined core alone is a cubic lattice: its particles deep inside have
        // V_i = Δx₀³ exactly (theory §1.2)
        let dx0 = lay.spacing[0];
        let deep = (0..s.len()).filter(|&i| {
            s.hull[i] == 0
                && dist_to_centre_line(s.x[i], lay.scratch_length) < lay.radius[0] - 3.0 * dx0
                && s.x[i][2] < -3.0 * dx0
                && (!half || s.x[i][1] > 3.0 * dx0)
        });
        let mut count = 0;
        for i in deep {
            count += 1;
            assert!(
                (pg.volumes[i] - dx0.powi(3)).abs() < 1e-9 * dx0.powi(3),
                "core particle {i}: V = {}, Δx₀³ = {}",
                pg.volumes[i],
                dx0.powi(3)
            );
        }
        println!("half = {half}: {count} deep core particles with V = Δx₀³");
        assert!(count > if half { 200 } else { 1000 }, "{count}");
    }
}

// ---------------------------------------------------------------------------- symmetry

#[test]
fn full_specimen_is_symmetric_about_y0() {
    let s = defaults(false);
    let key = |p: [f64; 3], h: f64| [p[0], p[1], p[2], h];
    let mut a: Vec<[f64; 4]> = (0..s.len()).map(|i| key(s.x[i], s.h[i])).collect();
    let mut b: Vec<[f64; 4]> = (0..s.len())
        .map(|i| key([s.x[i][0], -s.x[i][1], s.x[i][2]], s.h[i]))
        .collect();
    let cmp = |u: &[f64; 4], v: &[f64; 4]| {
        u.iter()
            .zip(v)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    };
    a.sort_by(cmp);
    b.sort_by(cmp);
    let scale = 1.2e-3;
    for (u, v) in a.iter().zip(&b) {
        for c in 0..4 {
            assert!(
                (u[c] - v[c]).abs() <= 1e-12 * scale,
                "no mirror image: {u:?} vs {v:?}"
            );
        }
    }
    // the fixed flags and hull indices are symmetric too: compare the per-hull counts of
    // the y > 0 and y < 0 halves
    let st = s.stats();
    for n in 0..st.per_hull.len() {
        let pos = (0..s.len())
            .filter(|&i| s.hull[i] as usize == n && s.x[i][1] > 0.0)
            .count();
        let neg = (0..s.len())
            .filter(|&i| s.hull[i] as usize == n && s.x[i][1] < 0.0)
            .count();
        assert_eq!(pos, neg, "hull {n}");
    }
}

// ---------------------------------------------------------------------------- sizes

/// Touching particles are of similar size. Pairs of successive hulls differ by the growth
/// ratio g; box corners on diagonals also reach the hull after next (ratio g²), but only
/// with small overlaps. Both bounds allow for the coverage patch's raise.
#[test]
fn neighbour_size_ratio() {
    for half in [false, true] {
        let s = defaults(half);
        let lay = s.layout.as_ref().unwrap();
        let g = lay.growth * lay.max_raise * (1.0 + 1e-9);
        let (lo, hi) = boxes(&s.x, &s.h);
        let pairs = overlapping_pairs(&lo, &hi);
        let (mut above_g, mut worst_ratio, mut worst_frac) = (0usize, 1.0f64, 0.0f64);
        for &(i, j) in &pairs {
            let ratio = s.h[i].max(s.h[j]) / s.h[i].min(s.h[j]);
            worst_ratio = worst_ratio.max(ratio);
            assert!(ratio <= g * lay.growth, "pair {i}, {j}: size ratio {ratio}");
            let dh = (s.hull[i] as i64 - s.hull[j] as i64).abs();
            assert!(
                dh <= 2,
                "pair {i}, {j}: hulls {} and {}",
                s.hull[i],
                s.hull[j]
            );
            if ratio > g {
                above_g += 1;
                let overlap: f64 = (0..3)
                    .map(|a| (hi[i][a].min(hi[j][a]) - lo[i][a].max(lo[j][a])).max(0.0))
                    .product();
                let small = (2.0 * s.h[i].min(s.h[j])).powi(3);
                worst_frac = worst_frac.max(overlap / small);
                assert!(
                    overlap <= 0.12 * small,
                    "pair {i}, {j}: ratio {ratio} with overlap {} of the smaller box",
                    overlap / small
                );
            }
        }
        println!(
            "half = {half}: {} pairs, worst ratio {worst_ratio:.3} (g = {:.3}), {above_g} \
             pairs above g with overlaps ≤ {:.1} % of the smaller box",
            pairs.len(),
            lay.growth,
            100.0 * worst_frac
        );
    }
}

// ---------------------------------------------------------------------------- top surface

#[test]
fn top_surface_is_flat() {
    for half in [false, true] {
        let s = defaults(half);
        let lay = s.layout.as_ref().unwrap();
        let p = ScratchSpecimenParams::default();
        let dx0 = p.finest_spacing;
        // nominal discrete surface: the lattice top layer's overhang above z = 0
        let nominal = (p.h_over_dx - 0.5) * dx0;
        assert!((s.surface_z - nominal).abs() < 1e-12 * dx0);
        let top_of = |i: usize| s.x[i][2] + s.h[i];
        let max_top = (0..s.len()).map(top_of).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(max_top, s.surface_z);
        let tol = 1e-12 * lay.outer_radius;
        assert!((0..s.len()).all(|i| top_of(i) <= s.surface_z + tol));
        let top = s.top_layer();
        // every hull has particles in the top layer
        for n in 0..=lay.hull_count() {
            assert!(top.iter().any(|&i| s.hull[i] as usize == n), "hull {n}");
        }
        for &i in &top {
            assert!((top_of(i) - s.surface_z).abs() <= tol);
        }
        // the top-layer boxes reach the surface everywhere over the footprint: points just
        // below surface_z within r_N of the centre line are covered by a top-layer box
        let (lo, hi) = boxes(
            &top.iter().map(|&i| s.x[i]).collect::<Vec<_>>(),
            &top.iter().map(|&i| s.h[i]).collect::<Vec<_>>(),
        );
        let r = lay.radius[lay.hull_count()];
        let l = lay.scratch_length;
        let mut rng = Rng::new(5 + half as u64);
        let mut tested = 0;
        while tested < 2000 {
            let q = [
                -r + (l + 2.0 * r) * rng.uniform(),
                if half {
                    r * rng.uniform()
                } else {
                    r * (2.0 * rng.uniform() - 1.0)
                },
                s.surface_z - 1e-3 * dx0,
            ];
            if dist_to_centre_line([q[0], q[1], 0.0], l) >= r {
                continue;
            }
            tested += 1;
            assert!(sigma_at(&lo, &hi, q) >= 1, "surface not reached at {q:?}");
        }
    }
}

// ---------------------------------------------------------------------------- fixed

/// The fixed particles are exactly the outermost hull(s), identified here from the
/// distances to the centre line alone.
#[test]
fn fixed_particles_are_the_outermost_hulls() {
    for fixed_hulls in [1u32, 2] {
        let s = scratch_specimen(&ScratchSpecimenParams {
            fixed_hulls,
            ..Default::default()
        })
        .unwrap();
        let lay = s.layout.as_ref().unwrap();
        let n = lay.hull_count();
        let f = fixed_hulls as usize;
        // threshold midway between the last free hull and the first fixed hull
        let cut = 0.5 * (lay.radius[n - f] + lay.radius[n - f + 1]);
        let mut count = 0;
        for i in 0..s.len() {
            let d = dist_to_centre_line(s.x[i], lay.scratch_length);
            assert_eq!(
                s.fixed[i],
                d > cut,
                "particle {i} at distance {d}, cut {cut}"
            );
            count += s.fixed[i] as usize;
        }
        let expected: usize = s.stats().per_hull[n - f + 1..].iter().sum();
        assert_eq!(count, expected);
        println!("fixed_hulls = {fixed_hulls}: {count} fixed particles");
    }
}

// ---------------------------------------------------------------------------- half model

#[test]
fn half_model_is_the_y_positive_half_with_an_exact_symmetry_plane() {
    // the half model and its mirror image (x, −y, z) are exactly the full model: the
    // particles with y > 0, their images, and those on y = 0 once
    let full = defaults(false);
    let half = defaults(true);
    assert_eq!(half.symmetry_plane_y, Some(0.0));
    assert_eq!(full.symmetry_plane_y, None);
    assert!(half.x.iter().all(|p| p[1] >= 0.0));
    let key = |x: [f64; 3], h: f64| [x[0].to_bits(), x[1].to_bits(), x[2].to_bits(), h.to_bits()];
    let mut mirrored: Vec<[u64; 4]> = Vec::new();
    for i in 0..half.len() {
        mirrored.push(key(half.x[i], half.h[i]));
        if half.x[i][1] > 0.0 {
            let [x, y, z] = half.x[i];
            mirrored.push(key([x, -y, z], half.h[i]));
        }
    }
    let mut whole: Vec<[u64; 4]> = (0..full.len()).map(|i| key(full.x[i], full.h[i])).collect();
    mirrored.sort_unstable();
    whole.sort_unstable();
    assert_eq!(mirrored.len(), whole.len());
    assert!(
        mirrored == whole,
        "half + mirror image differs from the full model"
    );
    let on_plane = half.x.iter().filter(|p| p[1] == 0.0).count();
    println!("half model: {} particles, {on_plane} on y = 0", half.len());
    let ratio = half.len() as f64 / full.len() as f64;
    assert!((0.45..0.55).contains(&ratio), "count ratio {ratio}");
}

// ---------------------------------------------------------------------------- errors

#[test]
fn bad_parameters_give_errors_naming_the_parameter() {
    let d = ScratchSpecimenParams::default();
    let cases = [
        (
            ScratchSpecimenParams {
                finest_spacing: -1.0,
                ..d.clone()
            },
            "finest_spacing",
        ),
        (
            ScratchSpecimenParams {
                h_over_dx: 0.5,
                ..d.clone()
            },
            "h_over_dx",
        ),
        (
            ScratchSpecimenParams {
                growth: 3.0,
                ..d.clone()
            },
            "growth",
        ),
        (
            ScratchSpecimenParams {
                growth: f64::INFINITY,
                ..d.clone()
            },
            "growth",
        ),
        (
            ScratchSpecimenParams {
                refined_radius: 2e-3,
                ..d.clone()
            },
            "total_radius",
        ),
        (
            ScratchSpecimenParams {
                scratch_length: f64::NAN,
                ..d.clone()
            },
            "scratch_length",
        ),
        (
            ScratchSpecimenParams {
                fixed_hulls: 11,
                ..d.clone()
            },
            "fixed_hulls",
        ),
        (
            ScratchSpecimenParams {
                finest_spacing: 1e-6,
                ..d.clone()
            },
            "finest_spacing",
        ),
    ];
    for (p, name) in cases {
        let e = scratch_specimen(&p).unwrap_err();
        let msg = e.to_string();
        println!("{msg}");
        assert!(msg.contains(name), "error {msg:?} does not name {name}");
    }
    let e = box_lattice([0.0; 3], [1.0, 1.0, 0.3], 0.25, 0.75).unwrap_err();
    assert!(matches!(e, SceneError::InvalidParameter { .. }));
    assert!(e.to_string().contains("hi[2] - lo[2]"), "{e}");
    let e = box_lattice([0.0; 3], [1.0; 3], 0.0, 0.75).unwrap_err();
    assert!(e.to_string().contains("dx"), "{e}");
    let e = cylinder_lattice(f64::NAN, 1.0, 0.25, 0.75, Axis::Z).unwrap_err();
    assert!(e.to_string().contains("radius"), "{e}");
}

// ---------------------------------------------------------------------------- primitives

#[test]
fn box_lattice_union_and_volume() {
    let (lo, hi, dx, k) = ([-1.0, 0.5, -2.0], [1.0, 2.0, 0.0], 0.25, 0.75);
    let s = box_lattice(lo, hi, dx, k).unwrap();
    assert_eq!(s.len(), 8 * 6 * 8);
    let h = k * dx;
    assert!(s.h.iter().all(|&v| v == h));
    let (blo, bhi) = boxes(&s.x, &s.h);
    let over = h - dx / 2.0;
    for a in 0..3 {
        let mn = blo.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min);
        let mx = bhi.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max);
        assert!((mn - (lo[a] - over)).abs() < 1e-12 && (mx - (hi[a] + over)).abs() < 1e-12);
    }
    assert!((s.surface_z - (hi[2] + over)).abs() < 1e-12);
    let exact: f64 = (0..3).map(|a| hi[a] - lo[a] + 2.0 * over).product();
    let union = union_volume(&blo, &bhi);
    let sum: f64 = box_geometry(&s.x, &s.h).unwrap().volumes.iter().sum();
    assert!(
        (union - exact).abs() < 1e-12 * exact,
        "union {union} vs {exact}"
    );
    assert!((sum - exact).abs() < 1e-12 * exact, "Σ V {sum} vs {exact}");
}

#[test]
fn cylinder_lattice_volume() {
    let (r, len, dx, k) = (1.6, 1.0, 0.125, 0.75);
    for axis in [Axis::X, Axis::Y, Axis::Z] {
        let s = cylinder_lattice(r, len, dx, k, axis).unwrap();
        let a = axis.index();
        // every centre inside the cylinder, symmetric about the axis
        for p in &s.x {
            let t: f64 = (0..3).filter(|&c| c != a).map(|c| p[c] * p[c]).sum();
            assert!(t.sqrt() < r && p[a] > 0.0 && p[a] < len);
        }
        let (blo, bhi) = boxes(&s.x, &s.h);
        let sum: f64 = box_geometry(&s.x, &s.h).unwrap().volumes.iter().sum();
        let union = union_volume(&blo, &bhi);
        assert!((sum - union).abs() < 1e-10 * union);
        // the lattice cells fill the disk up to a staircase of one cell; the boxes overhang
        // the cells by h − dx/2 on every side: (π R'² ± 2πR'·dx/2)(L + 2(h − dx/2)) with
        // R' = R + (h − dx/2)
        let over = (k - 0.5) * dx;
        let rp = r + over;
        let exact = PI * rp * rp * (len + 2.0 * over);
        let tol = 2.0 * PI * rp * 0.5 * dx * (len + 2.0 * over);
        assert!(
            (sum - exact).abs() < tol,
            "axis {axis:?}: Σ V = {sum}, analytic {exact} ± {tol}"
        );
    }
}
