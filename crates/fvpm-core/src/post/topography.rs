//! The residual topography of a flat specimen after a sphere tool has scratched it, and
//! the groove metrics of a cross-section. Reads a run's particles only.

use serde::Serialize;

use crate::physics::solver::Simulation;

/// The region over which the surface is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Window {
    /// Grid spacing (m).
    pub resolution: f64,
    /// x range of the grid (m).
    pub x0: f64,
    pub x1: f64,
    /// The grid spans y in [y_centre − half_width, y_centre + half_width] (m), narrowed to a
    /// whole number of grid steps each side of y_centre (at least one).
    pub half_width: f64,
    /// The middle of the grid's y range (m): 0 for a scratch recipe, whose path is y = 0.
    #[serde(default)]
    pub y_centre: f64,
    /// Lowest height searched (m).
    pub z_min: f64,
    /// z of the undeformed discrete surface (m).
    pub surface_z: f64,
    /// The finest particle spacing (m): sets the bins and the scan step.
    pub finest_spacing: f64,
}

/// The top surface as the level set φ = ½ of φ(p) = Σ_i V_i W(|p − x_i|, ℓ_i), with W the
/// cubic B-spline of support 2ℓ_i normalised to unit integral and ℓ_i the particle size
/// (m_i/ρ_i)^{1/3}; sampled on a regular (x, y) grid over the scratch.
pub fn topography(sim: &Simulation, w: &Window) -> Topography {
    // the half model's mirror plane y = y0
    let mirror_y = sim.planes.iter().find(|p| p.axis == 1).map(|p| p.position);
    let res = w.resolution;
    let (x0, x1, yc) = (w.x0, w.x1, w.y_centre);
    let nx = ((x1 - x0) / res).ceil() as usize + 1;
    // a grid symmetric about the scratch plane y = yc, with a row on it, so that the
    // profile's ±y samples mirror each other and the groove's bottom is sampled: the whole
    // grid steps inside ±half_width, and at least one each side
    let ky = (w.half_width / res + 1e-9).floor().max(1.0) as usize;
    let ny = 2 * ky + 1;
    let half_w = ky as f64 * res;
    let p = &sim.particles;
    let zmin = w.z_min;
    let ell_of = |i: usize| (p.mass[i] / p.rho[i]).cbrt();
    let near_scratch = |x: &[f64; 3], reach: f64| {
        x[2] + reach > zmin
            && x[0] + reach > x0
            && x[0] - reach < x1
            && (x[1] - yc).abs() - reach < half_w
    };
    // the kernel sources: the particles, and in the half model their mirror images
    let mut pos: Vec<[f64; 3]> = Vec::new();
    let mut ell: Vec<f64> = Vec::new();
    let mut vol: Vec<f64> = Vec::new();
    for i in (0..p.len()).filter(|&i| p.active[i]) {
        let reach = 2.0 * ell_of(i);
        let mut images = vec![p.x[i]];
        if let Some(y0) = mirror_y {
            images.push([p.x[i][0], 2.0 * y0 - p.x[i][1], p.x[i][2]]);
        }
        for x in images {
            if near_scratch(&x, reach) {
                pos.push(x);
                ell.push(ell_of(i));
                vol.push(p.mass[i] / p.rho[i]);
            }
        }
    }
    let lmax = ell.iter().cloned().fold(0.0, f64::max).max(1e-300);
    // 2-D bins of the finest kernel reach; every particle is registered in all the bins
    // its support (radius 2ℓ_i) touches, so a query reads one bin whatever the sizes
    let cell = 2.0 * w.finest_spacing;
    let bx0 = x0 - cell;
    let by0 = yc - half_w - cell;
    let nbx = ((x1 - x0) / cell).ceil() as usize + 3;
    let nby = ((2.0 * half_w) / cell).ceil() as usize + 3;
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); nbx * nby];
    for (k, x) in pos.iter().enumerate() {
        let r = 2.0 * ell[k];
        let bin = |v: f64, o: f64, nmax: usize| -> usize {
            (((v - o) / cell).floor().max(0.0) as usize).min(nmax - 1)
        };
        let (ax0, ax1) = (bin(x[0] - r, bx0, nbx), bin(x[0] + r, bx0, nbx));
        let (ay0, ay1) = (bin(x[1] - r, by0, nby), bin(x[1] + r, by0, nby));
        for by in ay0..=ay1 {
            for bx in ax0..=ax1 {
                bins[by * nbx + bx].push(k as u32);
            }
        }
    }
    let zmax = pos.iter().map(|x| x[2]).fold(w.surface_z, f64::max) + 2.0 * lmax;
    use rayon::prelude::*;
    let z: Vec<f64> = (0..nx * ny)
        .into_par_iter()
        .map(|q| {
            let (ix, iy) = (q % nx, q / nx);
            let (qx, qy) = (x0 + ix as f64 * res, (yc - half_w) + iy as f64 * res);
            let bx = (((qx - bx0) / cell).floor().max(0.0) as usize).min(nbx - 1);
            let by = (((qy - by0) / cell).floor().max(0.0) as usize).min(nby - 1);
            let near = &bins[by * nbx + bx];
            let phi = |z: f64| -> f64 {
                let mut s = 0.0;
                for &k in near {
                    let x = &pos[k as usize];
                    let d = [x[0] - qx, x[1] - qy, x[2] - z];
                    let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / ell[k as usize];
                    s += vol[k as usize] * cubic_spline(r) / ell[k as usize].powi(3);
                }
                s
            };
            // scan down from above for the topmost crossing, then bisect
            let step = 0.25 * w.finest_spacing;
            let mut hi = zmax;
            let mut lo = hi - step;
            while lo > zmin && phi(lo) < 0.5 {
                hi = lo;
                lo -= step;
            }
            if lo <= zmin {
                return f64::NAN;
            }
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if phi(mid) >= 0.5 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        })
        .collect();
    Topography {
        x0,
        y0: yc - half_w,
        dx: res,
        nx,
        ny,
        z,
    }
}

/// Cubic B-spline kernel of support radius 2 (in units of ℓ), normalised to unit integral
/// in 3-D: W(r) = (1/π)[1 − 1.5r² + 0.75r³] for r < 1, (1/4π)(2 − r)³ for r < 2.
fn cubic_spline(r: f64) -> f64 {
    let c = 1.0 / std::f64::consts::PI;
    if r < 1.0 {
        c * (1.0 - 1.5 * r * r + 0.75 * r * r * r)
    } else if r < 2.0 {
        0.25 * c * (2.0 - r).powi(3)
    } else {
        0.0
    }
}

/// Surface heights z(x, y) on a regular grid (m); NaN where no surface was found.
#[derive(Debug, Clone, Serialize)]
pub struct Topography {
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub nx: usize,
    pub ny: usize,
    /// Row-major by y: z[iy * nx + ix].
    pub z: Vec<f64>,
}

/// Groove metrics from a cross-section.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Groove {
    /// Residual depth of the groove below the reference level (m).
    pub depth_m: f64,
    /// Width of the groove at the reference level (m).
    pub width_m: f64,
    /// Height of the pile-up above the reference level (m), the larger side.
    pub pileup_m: f64,
    /// Distance between the two pile-up crests (m).
    pub crest_distance_m: f64,
}

impl Topography {
    /// Median height of the grid: the undeformed level when computed at t = 0.
    pub fn reference_level(&self) -> f64 {
        let mut v: Vec<f64> = self.z.iter().cloned().filter(|z| z.is_finite()).collect();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    /// The cross-section z(y) at the grid column nearest to x.
    pub fn profile_at(&self, x: f64) -> Vec<(f64, f64)> {
        let ix = (((x - self.x0) / self.dx).round().max(0.0) as usize).min(self.nx - 1);
        (0..self.ny)
            .map(|iy| (self.y0 + iy as f64 * self.dx, self.z[iy * self.nx + ix]))
            .collect()
    }

    /// The cross-section of a groove along x (`along_x`) or along y at the grid line
    /// nearest to `at` (a column x = at, or a row y = at), over the points whose other
    /// coordinate lies in `band` (m) or within half a grid step of it: (that coordinate,
    /// z) pairs.
    pub fn section(&self, along_x: bool, at: f64, band: [f64; 2]) -> Vec<(f64, f64)> {
        let slack = 0.5 * self.dx;
        let inside = |p: &(f64, f64)| p.0 >= band[0] - slack && p.0 <= band[1] + slack;
        if along_x {
            return self.profile_at(at).into_iter().filter(inside).collect();
        }
        let iy = (((at - self.y0) / self.dx).round().max(0.0) as usize).min(self.ny - 1);
        (0..self.nx)
            .map(|ix| (self.x0 + ix as f64 * self.dx, self.z[iy * self.nx + ix]))
            .filter(inside)
            .collect()
    }

    /// Groove depth, width, pile-up and crest distance of a profile around y = 0.
    pub fn groove(profile: &[(f64, f64)], level: f64) -> Groove {
        Self::groove_marks(profile, level).map_or_else(Groove::default, |m| m.groove(level))
    }

    /// Where the groove metrics of a profile are read (None if no point has a height):
    /// the bottom, the crossings of the reference level on each side of it and the
    /// highest point on each side.
    pub fn groove_marks(profile: &[(f64, f64)], level: f64) -> Option<GrooveMarks> {
        let valid: Vec<(f64, f64)> = profile
            .iter()
            .cloned()
            .filter(|p| p.1.is_finite())
            .collect();
        let (imin, &bottom) = valid
            .iter()
            .enumerate()
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?;
        // width at the reference level: walk outwards from the bottom
        let cross = |dir: isize| -> f64 {
            let mut k = imin as isize;
            while k + dir >= 0 && ((k + dir) as usize) < valid.len() {
                let (y0, z0) = valid[k as usize];
                let (y1, z1) = valid[(k + dir) as usize];
                if z0 < level && z1 >= level {
                    return y0 + (level - z0) / (z1 - z0) * (y1 - y0);
                }
                k += dir;
            }
            valid[k as usize].0
        };
        let crest = |pred: &dyn Fn(f64) -> bool| -> (f64, f64) {
            valid
                .iter()
                .filter(|p| pred(p.0))
                .fold(
                    (0.0, f64::NEG_INFINITY),
                    |a, p| if p.1 > a.1 { *p } else { a },
                )
        };
        Some(GrooveMarks {
            bottom,
            left_y: cross(-1),
            right_y: cross(1),
            crest_left: crest(&|y| y < bottom.0),
            crest_right: crest(&|y| y > bottom.0),
        })
    }
}

/// The points of a cross-section that give its [`Groove`] (m): (y, z) pairs and the
/// y of the level crossings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrooveMarks {
    /// The lowest point.
    pub bottom: (f64, f64),
    /// The reference level's crossings left and right of the bottom (the ends of the
    /// profile if it never comes back up).
    pub left_y: f64,
    pub right_y: f64,
    /// The highest point on each side of the bottom.
    pub crest_left: (f64, f64),
    pub crest_right: (f64, f64),
}

impl GrooveMarks {
    /// The metrics, with heights from `level`.
    pub fn groove(&self, level: f64) -> Groove {
        Groove {
            depth_m: level - self.bottom.1,
            width_m: self.right_y - self.left_y,
            pileup_m: self.crest_left.1.max(self.crest_right.1) - level,
            crest_distance_m: self.crest_right.0 - self.crest_left.0,
        }
    }
}

/// topography.csv: x_m, y_m, z_m per grid point (z empty where no surface was found).
pub fn topography_csv(t: &Topography) -> String {
    let mut s = String::from("x_m,y_m,z_m\n");
    for iy in 0..t.ny {
        for ix in 0..t.nx {
            let z = t.z[iy * t.nx + ix];
            s.push_str(&format!(
                "{:.6e},{:.6e},{}\n",
                t.x0 + ix as f64 * t.dx,
                t.y0 + iy as f64 * t.dx,
                if z.is_finite() {
                    format!("{z:.6e}")
                } else {
                    String::new()
                }
            ));
        }
    }
    s
}

/// profile.csv: y_m, z_m.
pub fn profile_csv(p: &[(f64, f64)]) -> String {
    section_csv("y_m", p)
}

/// A cross-section's CSV: the column `across` (the coordinate across the groove) and z_m.
pub fn section_csv(across: &str, p: &[(f64, f64)]) -> String {
    let mut s = format!("{across},z_m\n");
    for (y, z) in p {
        s.push_str(&format!("{y:.6e},{z:.6e}\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::material::Material;
    use crate::physics::solver::{Kind, Setup};

    /// The profile's grid is symmetric about the scratch plane, with a sample on it, when
    /// the grid step does not divide the window's width (13.5 µm into ±100 µm), so that
    /// a block symmetric about y = 0 reads a symmetric profile: the heights at ±y agree to
    /// round-off. Reference: the block's mirror symmetry.
    #[test]
    fn the_profile_grid_is_symmetric_about_the_scratch_plane() {
        let dx = 20e-6;
        let mut x = Vec::new();
        for k in 0..3 {
            for j in 0..14 {
                for i in 0..6 {
                    x.push([
                        (i as f64 - 2.5) * dx,
                        (j as f64 - 6.5) * dx,
                        -(k as f64 + 0.5) * dx,
                    ]);
                }
            }
        }
        let n = x.len();
        let setup = Setup {
            h: vec![0.75 * dx; n],
            v: vec![[0.0; 3]; n],
            material: vec![0; n],
            kind: vec![Kind::Free; n],
            materials: vec![Material::copper_seed()],
            cell_volume: vec![dx * dx * dx; n],
            x,
            ..Default::default()
        };
        let mut sim = Simulation::new(setup).unwrap();
        // a mirror-symmetric bump, so that the profile is not flat
        for i in 0..n {
            let y = sim.particles.x[i][1];
            sim.particles.x[i][2] += 2e-6 * (y / (7.0 * dx)).powi(2);
        }
        let w = Window {
            resolution: 13.5e-6,
            x0: -dx,
            x1: dx,
            half_width: 100e-6,
            y_centre: 0.0,
            z_min: -4.0 * dx,
            surface_z: 0.0,
            finest_spacing: dx,
        };
        let prof = topography(&sim, &w).profile_at(0.0);
        let m = prof.len();
        assert_eq!(m % 2, 1, "{m} samples: none on the plane");
        assert!(
            prof[m / 2].0.abs() < 1e-15,
            "middle sample at {}",
            prof[m / 2].0
        );
        assert!(prof[0].0 >= -100e-6 && prof[m - 1].0 <= 100e-6);
        for k in 0..m / 2 {
            let (a, b) = (prof[k], prof[m - 1 - k]);
            assert!((a.0 + b.0).abs() < 1e-15, "y {} and {}", a.0, b.0);
            assert!(
                (a.1 - b.1).abs() < 1e-12,
                "z({:e}) = {:e} against z({:e}) = {:e}",
                a.0,
                a.1,
                b.0,
                b.1
            );
        }
    }
}
