//! H1, H1′: the deformation gradients F_i and the box half-widths that follow the
//! material stretch.

use rayon::prelude::*;

use super::math::{det3, invert3, mat_mul, IDENTITY};
use super::{Kind, Simulation};
use crate::physics::material::Mat3;

/// H1′: per-axis half-widths h_a = h⁰·√((F Fᵀ)_aa), the length of row a of F times h⁰
/// (the half-extent along axis a of the image of the material cube's face normals; for a
/// stretch F = diag(λ) it is h⁰λ_a, for a rotation h⁰). A non-finite or zero result keeps
/// h⁰ on that axis. With `keep_volume` (H1″) the three are scaled by (det F/Π_b ℓ_b)^(1/3),
/// so that h_x h_y h_z = h⁰³ det F: by Hadamard's inequality Π_b ℓ_b ≥ det F, with equality
/// only when the rows of F are orthogonal (a stretch along the axes, left as H1′ has it),
/// and under a shear γ the H1′ box outgrows the cell by √(1 + γ²).
///
/// With `rule.reduced` (H1‴) the rows are those of the deformed lattice's reduced basis
/// F U ([`reduced_lattice`]) instead of F's. With `rule.max_stretch` = s > 0 each axis
/// stays within [h⁰/s, s h⁰] (H1‴'s bound).
pub(super) fn axis_half_widths(h0: f64, f: &Mat3, rule: BoxRule) -> [f64; 3] {
    let BoxRule {
        keep_volume,
        reduced,
        max_stretch,
        ..
    } = rule;
    let lattice = if reduced { reduced_lattice(f) } else { *f };
    let f = &lattice;
    let rows: [f64; 3] = if reduced {
        lattice_row_squares(f, rule.blend).map(f64::sqrt)
    } else {
        std::array::from_fn(|a| (f[a][0] * f[a][0] + f[a][1] * f[a][1] + f[a][2] * f[a][2]).sqrt())
    };
    let scale = if keep_volume {
        let det = det3(f);
        let prod = rows[0] * rows[1] * rows[2];
        let k = (det / prod).cbrt();
        if det > 0.0 && k.is_finite() {
            k
        } else {
            1.0
        }
    } else {
        1.0
    };
    std::array::from_fn(|a| {
        let mut s = rows[a] * scale;
        if max_stretch > 0.0 {
            s = s.clamp(1.0 / max_stretch, max_stretch);
        }
        if s.is_finite() && s > 0.0 {
            h0 * s
        } else {
            h0
        }
    })
}

/// The band of H1‴'s size-reduction coefficient below ½ over which a pair of its reduced
/// basis is blended with the equally short alternative ([`lattice_row_squares`]).
pub(super) const LATTICE_BLEND: f64 = 0.1;

/// How [`axis_half_widths`] reads F: H1″'s volume scaling, H1‴'s reduced lattice and the
/// bound on the stretch of an axis (0: none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct BoxRule {
    pub keep_volume: bool,
    pub reduced: bool,
    pub max_stretch: f64,
    pub blend: f64,
}

impl BoxRule {
    pub(super) fn of(o: &super::SolverOptions) -> Self {
        BoxRule {
            keep_volume: o.h_keeps_cell_volume,
            reduced: o.h_reduced_lattice,
            max_stretch: o.h_max_stretch,
            blend: LATTICE_BLEND,
        }
    }
}

/// The deformed lattice's reduced basis: F's columns (the images of the lattice vectors)
/// pairwise size-reduced, c_j ← c_j − round(c_j·c_i/|c_i|²) c_i for |c_j·c_i| > ½|c_i|²,
/// shortest first, until none changes. F U with U unimodular spans the same lattice.
pub(super) fn reduced_lattice(f: &Mat3) -> Mat3 {
    let mut c: [[f64; 3]; 3] = std::array::from_fn(|b| std::array::from_fn(|a| f[a][b]));
    let dot = |p: &[f64; 3], q: &[f64; 3]| p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
    for _ in 0..64 {
        c.sort_by(|p, q| dot(p, p).total_cmp(&dot(q, q)));
        let mut changed = false;
        for j in 1..3 {
            for i in 0..j {
                let n = dot(&c[i], &c[i]);
                let mu = dot(&c[j], &c[i]) / n;
                if n > 0.0 && mu.is_finite() && mu.abs() > 0.5 + 1e-12 {
                    let q = mu.round();
                    let ci = c[i];
                    for a in 0..3 {
                        c[j][a] -= q * ci[a];
                    }
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    std::array::from_fn(|a| std::array::from_fn(|b| c[b][a]))
}

/// The squared row lengths of a reduced basis c (columns), ℓ_a² = Σ_j c_ja², the diagonal
/// of C Cᵀ. Each pair whose size-reduction coefficient t = |c_j·c_i|/|c_i|² (c_i the
/// shorter) lies within `blend` of ½, where the reduction is about to trade c_j for the
/// equally long c_j ∓ c_i, has c_j's term blended towards that other vector (smoothstep
/// weight, half and half at t = ½), so the lengths are continuous across the switch
/// (H1‴'s blend, `docs/theory.md` §2).
pub(super) fn lattice_row_squares(c: &Mat3, blend: f64) -> [f64; 3] {
    let cols: [[f64; 3]; 3] = std::array::from_fn(|b| std::array::from_fn(|a| c[a][b]));
    let dot = |p: &[f64; 3], q: &[f64; 3]| p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
    let mut sq = [0.0f64; 3];
    let mut add = |w: f64, v: &[f64; 3]| {
        for a in 0..3 {
            sq[a] += w * v[a] * v[a];
        }
    };
    for (j, cj) in cols.iter().enumerate() {
        let mut own = 1.0;
        if blend > 0.0 {
            for (i, ci) in cols.iter().enumerate() {
                let (ni, nj) = (dot(ci, ci), dot(cj, cj));
                // reduce the longer against the shorter, as the reduction does
                if i == j || ni <= 0.0 || ni > nj || (ni == nj && i > j) {
                    continue;
                }
                let mu = dot(cj, ci) / ni;
                let s = ((mu.abs() - (0.5 - blend)) / blend).clamp(0.0, 1.0);
                let w = 0.5 * s * s * (3.0 - 2.0 * s);
                if w > 0.0 {
                    let sg = mu.signum();
                    let alt: [f64; 3] = std::array::from_fn(|a| cj[a] - sg * ci[a]);
                    add(w, &alt);
                    own -= w;
                }
            }
        }
        add(own.max(0.0), cj);
    }
    sq
}

/// Largest eigenvalue of a symmetric 3×3 matrix, by the trigonometric solution of the
/// characteristic cubic (Smith 1961): λ = q + 2p cos(φ/3), with q = tr/3,
/// p² = ‖A − qI‖²_F/6 and cos φ = det((A − qI)/p)/2.
fn largest_eigenvalue_sym3(a: &Mat3) -> f64 {
    let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let d = [a[0][0] - q, a[1][1] - q, a[2][2] - q];
    let p2 = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + 2.0 * off) / 6.0;
    if p2 <= 0.0 {
        return q;
    }
    let pp = p2.sqrt();
    let b: Mat3 = std::array::from_fn(|r| {
        std::array::from_fn(|c| (a[r][c] - if r == c { q } else { 0.0 }) / pp)
    });
    let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    let phi = (0.5 * det).clamp(-1.0, 1.0).acos() / 3.0;
    q + 2.0 * pp * phi.cos()
}

impl Simulation {
    /// Whether the deformation gradients F_i are carried: for the boxes that follow the
    /// stretch (H1) or for the contact cells (C1″).
    pub(super) fn tracks_deformation(&self) -> bool {
        self.options.h_follows_stretch || self.carries_cell()
    }

    /// H1: F_i ← (I − ½ΔtL_i)⁻¹(I + ½ΔtL_i)F_i (midpoint rule for Ḟ = LF, second order, and
    /// det F follows the continuity equation S3 to second order). Fixed particles keep F = I.
    pub(super) fn advance_deformation(&mut self, dt: f64) {
        let l = &self.velocity_gradient;
        let p = &self.particles;
        self.deformation
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, f)| {
                if !p.active[i] || p.kind[i] == Kind::Fixed {
                    return;
                }
                let li = &l[i];
                let half: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|b| 0.5 * dt * li[a][b]));
                let plus: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|b| IDENTITY[a][b] + half[a][b]));
                let minus: Mat3 =
                    std::array::from_fn(|a| std::array::from_fn(|b| IDENTITY[a][b] - half[a][b]));
                // the midpoint step, or the explicit one if I − ½ΔtL is singular
                let step = match invert3(&minus) {
                    Some((inv, _)) => mat_mul(&inv, &plus),
                    None => std::array::from_fn(|a| {
                        std::array::from_fn(|b| IDENTITY[a][b] + 2.0 * half[a][b])
                    }),
                };
                *f = mat_mul(&step, f);
            });
    }

    /// H1: h_i = h_i⁰·λ_max(F_i) with λ_max² the largest eigenvalue of FᵀF (F from
    /// [`Self::advance_deformation`]). The new half-widths take effect at the next geometry
    /// update, so each step's forces and strain rates use one and the same geometry (S1–S2
    /// stay work-conjugate). Fixed particles keep their boxes.
    pub(super) fn follow_stretch(&mut self) {
        let p = &mut self.particles;
        let h0 = &self.h0;
        let per_axis = self.options.h_per_axis;
        let rule = BoxRule::of(&self.options);
        let (active, kind) = (&p.active, &p.kind);
        self.deformation
            .par_iter()
            .zip(p.h.par_iter_mut())
            .enumerate()
            .for_each(|(i, (f, h))| {
                if !active[i] || kind[i] == Kind::Fixed {
                    return;
                }
                let c: Mat3 = std::array::from_fn(|a| {
                    std::array::from_fn(|b| (0..3).map(|k| f[k][a] * f[k][b]).sum())
                });
                let stretch = if per_axis {
                    // H1′: the scalar reports the largest axis half-width
                    let s3 = axis_half_widths(1.0, f, rule);
                    s3[0].max(s3[1]).max(s3[2])
                } else {
                    largest_eigenvalue_sym3(&c).max(0.0).sqrt()
                };
                if stretch.is_finite() && stretch > 0.0 {
                    *h = h0[i] * stretch;
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::material::Material;
    use crate::physics::solver::{Setup, SolverOptions, VelocityBc};

    #[test]
    fn largest_eigenvalue_of_symmetric_matrices() {
        // diagonal, repeated, and a rotated diag(4, 1, 0.25): R diag Rᵀ with R a rotation
        // about (1, 1, 1)/√3 by 0.7 rad (Rodrigues), checked against the known spectrum
        assert_eq!(largest_eigenvalue_sym3(&IDENTITY), 1.0);
        let d = [[0.25, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 1.0]];
        assert!((largest_eigenvalue_sym3(&d) - 4.0).abs() < 1e-14);
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let k = [1.0 / 3f64.sqrt(); 3];
        let kx: Mat3 = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
        let r: Mat3 = std::array::from_fn(|a| {
            std::array::from_fn(|b| IDENTITY[a][b] * c + s * kx[a][b] + (1.0 - c) * k[a] * k[b])
        });
        let lam = [[4.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.25]];
        let rt: Mat3 = std::array::from_fn(|a| std::array::from_fn(|b| r[b][a]));
        let m = mat_mul(&mat_mul(&r, &lam), &rt);
        assert!((largest_eigenvalue_sym3(&m) - 4.0).abs() < 1e-13);
    }

    #[test]
    fn cell_volume_boxes_keep_det_f_and_leave_axis_stretches_alone() {
        // H1″: the box's volume 8 h_x h_y h_z is 8 h⁰³ det F for any F, and a stretch along
        // the axes gives H1′'s h⁰λ_a. References: det F in closed form; H1′'s product for
        // a shear γ = 3 is √10 h⁰³ (Hadamard's bound, attained by neither).
        let h0 = 0.75e-4;
        let vol = |h: [f64; 3]| h[0] * h[1] * h[2] / (h0 * h0 * h0);
        let diag = [[2.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.5]];
        let a = axis_half_widths(h0, &diag, rule(true, false));
        let b = axis_half_widths(h0, &diag, rule(false, false));
        for k in 0..3 {
            assert!(
                (a[k] - b[k]).abs() <= 1e-14 * h0,
                "axis {k}: {} vs {}",
                a[k],
                b[k]
            );
        }
        let shear = [[1.0, 3.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!((vol(axis_half_widths(h0, &shear, rule(true, false))) - 1.0).abs() < 1e-12);
        assert!(
            (vol(axis_half_widths(h0, &shear, rule(false, false))) - 10f64.sqrt()).abs() < 1e-12
        );
        // a stretch of 2 along the x–y diagonal: det F = 2, rows of length √2.5, √2.5, 1
        let diagonal = [[1.5, 0.5, 0.0], [0.5, 1.5, 0.0], [0.0, 0.0, 1.0]];
        assert!((vol(axis_half_widths(h0, &diagonal, rule(true, false))) - 2.0).abs() < 1e-12);
        assert!((vol(axis_half_widths(h0, &diagonal, rule(false, false))) - 2.5).abs() < 1e-12);
    }

    fn rule(keep_volume: bool, reduced: bool) -> BoxRule {
        BoxRule {
            keep_volume,
            reduced,
            max_stretch: 0.0,
            blend: 0.0,
        }
    }

    #[test]
    fn a_lattice_sheared_by_whole_spacings_keeps_its_cubes() {
        // H1‴: simple shear x += γz maps the cubic lattice onto itself for a whole γ, so the
        // reduced basis is the unit one up to signs and order, and the boxes are the cubes
        // h⁰ (reference: the lattice Z³ itself). A shear of ½ or less is already reduced:
        // the rows of F stand, ℓ_x = √(1 + γ²). The reduction keeps |det F| (unimodular U)
        // and changes nothing for a stretch along the axes or a rotation.
        let h0 = 0.75e-4;
        for gamma in [1.0, 2.0, -3.0, 7.0] {
            let f = [[1.0, 0.0, gamma], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            for keep in [false, true] {
                let h = axis_half_widths(h0, &f, rule(keep, true));
                for (a, ha) in h.iter().enumerate() {
                    assert!((ha / h0 - 1.0).abs() < 1e-12, "γ {gamma}, axis {a}: {ha}");
                }
            }
            // without the reduction the x row grows as √(1 + γ²)
            let h = axis_half_widths(h0, &f, rule(false, false));
            assert!((h[0] / h0 - (1.0 + gamma * gamma).sqrt()).abs() < 1e-12);
        }
        let f = [[1.0, 0.0, 0.4], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let (a, b) = (
            axis_half_widths(h0, &f, rule(true, true)),
            axis_half_widths(h0, &f, rule(true, false)),
        );
        assert_eq!(a, b);
        // a shear of 2.3 reduces to one of 0.3; the determinant survives
        let f = [[1.2, 0.1, 2.3 * 1.2], [0.0, 0.9, 0.0], [0.05, 0.0, 1.1]];
        let r = reduced_lattice(&f);
        assert!((det3(&r).abs() - det3(&f).abs()).abs() < 1e-12);
        let col = |m: &Mat3, b: usize| (0..3).map(|a| m[a][b] * m[a][b]).sum::<f64>().sqrt();
        let longest = (0..3).map(|b| col(&r, b)).fold(0.0, f64::max);
        assert!(longest < 1.3, "longest reduced vector {longest}");
        let diag = [[2.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.5]];
        assert_eq!(
            axis_half_widths(h0, &diag, rule(true, true)),
            axis_half_widths(h0, &diag, rule(true, false))
        );
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let rot = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(
            axis_half_widths(h0, &rot, rule(true, true)),
            axis_half_widths(h0, &rot, rule(true, false))
        );
    }

    #[test]
    fn the_lattice_boxes_are_continuous_where_the_reduced_basis_switches() {
        // A shear γ of a lattice turned about y by 0.4 rad: the reduction swaps c₃ for
        // c₃ − c₁ at γ = ½ (c₃·c₁/|c₁|² = γ, a rotation keeps the dots). Either side of
        // that point the blended widths agree to the step in γ (reference: continuity);
        // the bare reduced basis jumps there by more than 10⁻³ h⁰. Far from the switch
        // (γ = 0.2) the blend leaves the widths of the reduced basis as they are.
        let h0 = 1.0;
        let (c, s) = (0.4f64.cos(), 0.4f64.sin());
        let rot = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]];
        let at = |gamma: f64| mat_mul(&rot, &[[1.0, 0.0, gamma], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let widths = |gamma: f64, blend: f64| {
            axis_half_widths(
                h0,
                &at(gamma),
                BoxRule {
                    keep_volume: true,
                    reduced: true,
                    max_stretch: 0.0,
                    blend,
                },
            )
        };
        let gap = |blend: f64| {
            let (a, b) = (widths(0.5 - 1e-9, blend), widths(0.5 + 1e-9, blend));
            (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max)
        };
        assert!(gap(0.0) > 1e-3, "the bare basis should jump: {}", gap(0.0));
        assert!(gap(LATTICE_BLEND) < 1e-7, "blended: {}", gap(LATTICE_BLEND));
        assert_eq!(widths(0.2, LATTICE_BLEND), widths(0.2, 0.0));
    }

    #[test]
    fn the_bound_holds_each_axis_within_its_stretch_limits() {
        // h_max_stretch = s: a stretch of 5 along x and 1/5 along z give s h⁰ and h⁰/s; a
        // stretch of 2 along y is inside the bound and stays 2h⁰; s = 0 leaves all three
        let h0 = 2e-5;
        let f = [[5.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.2]];
        let bounded = BoxRule {
            keep_volume: true,
            reduced: true,
            max_stretch: 3.0,
            blend: 0.0,
        };
        let h = axis_half_widths(h0, &f, bounded);
        let want = [3.0 * h0, 2.0 * h0, h0 / 3.0];
        for a in 0..3 {
            assert!(
                (h[a] / want[a] - 1.0).abs() < 1e-12,
                "axis {a}: {} vs {}",
                h[a],
                want[a]
            );
        }
        let free = axis_half_widths(h0, &f, rule(true, true));
        let want = [5.0 * h0, 2.0 * h0, 0.2 * h0];
        for a in 0..3 {
            assert!(
                (free[a] / want[a] - 1.0).abs() < 1e-12,
                "axis {a}: {}",
                free[a]
            );
        }
    }

    #[test]
    fn h_follows_a_homogeneous_stretch() {
        // a 6³ lattice whose velocities are held at v_i = (0, 0, ε̇ z_i⁰): the motion is
        // z = z⁰(1 + ε̇t), so F = diag(1, 1, 1 + ε̇t) and h_i = h⁰(1 + ε̇t) exactly; the
        // interior particles' L is exact (patch test), and the midpoint rule is second
        // order: checked on h/h⁰ − 1 to 1e-3. Off: h stays as given.
        let dx = 1e-4;
        let m_side = 6;
        let mut x = Vec::new();
        for k in 0..m_side {
            for j in 0..m_side {
                for i in 0..m_side {
                    x.push([
                        (i as f64 + 0.5) * dx,
                        (j as f64 + 0.5) * dx,
                        (k as f64 + 0.5) * dx,
                    ]);
                }
            }
        }
        let n = x.len();
        let rate = 1e4;
        let mut m = Material::copper_seed();
        m.strength.a = 1e12;
        m.damage = None;
        let run = |on: bool| {
            let setup = Setup {
                h: vec![0.75 * dx; n],
                v: x.iter().map(|p| [0.0, 0.0, rate * p[2]]).collect(),
                material: vec![0; n],
                kind: (0..n).map(|i| Kind::Prescribed(i as u16)).collect(),
                groups: x
                    .iter()
                    .map(|p| VelocityBc::all([0.0, 0.0, rate * p[2]]))
                    .collect(),
                materials: vec![m],
                x: x.clone(),
                options: SolverOptions {
                    // the cube H1 (h0·λ_max), whatever the per-axis defaults
                    h_follows_stretch: on,
                    h_per_axis: false,
                    h_keeps_cell_volume: false,
                    h_reduced_lattice: false,
                    h_max_stretch: 0.0,
                    h_tiebreak: 0.0,
                    ..Default::default()
                },
                ..Default::default()
            };
            let mut sim = Simulation::new(setup).unwrap();
            for _ in 0..50 {
                sim.step().unwrap();
            }
            sim
        };
        let sim = run(true);
        let want = rate * sim.time;
        let mut checked = 0;
        for i in 0..n {
            if sim.geometry().exposed_area[i] > 0.0 {
                continue;
            }
            let got = sim.particles.h[i] / (0.75 * dx) - 1.0;
            assert!(
                (got - want).abs() <= 1e-3 * want,
                "particle {i}: h/h0 - 1 = {got:e}, want {want:e}"
            );
            checked += 1;
        }
        assert_eq!(checked, 64);
        let off = run(false);
        assert!(off.particles.h.iter().all(|&h| h == 0.75 * dx));
    }
}
