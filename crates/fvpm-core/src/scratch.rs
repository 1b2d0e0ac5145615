//! The scratch test (seed §3–4): a hull specimen, a rigid sphere that descends to the depth
//! h_s and slides along +x, the forces on it, and the residual topography.
//!
//! Forces (SI, N): the normal load L is the force of the specimen on the indenter along +z,
//! the tangential force F the force resisting the slide (the specimen's force on the
//! indenter along −x), the lateral force the force along +y.

use serde::Serialize;

use crate::case::Case;
use crate::contact::{Motion, Sphere, Tool};
use crate::scene::{scratch_specimen, SceneError, Specimen, SpecimenStats};
use crate::solver::{ContactSurface, Kind, Setup, Simulation, SolverError, SymmetryPlane};

/// One row of forces.csv.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForceRecord {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub normal_n: f64,
    pub tangential_n: f64,
    pub lateral_n: f64,
}

/// A scratch simulation in progress.
pub struct ScratchRun {
    pub case: Case,
    pub sim: Simulation,
    pub stats: SpecimenStats,
    /// z of the undeformed discrete surface (top faces of the top-layer boxes), m.
    pub surface_z: f64,
    pub finest_spacing: f64,
    pub records: Vec<ForceRecord>,
    next_record: f64,
    /// Topography of the undeformed specimen, for the reference level.
    pub initial_level: f64,
    /// Largest depth of a particle centre inside the sphere so far, over the particle's
    /// box width 2h (0 if no centre ever entered).
    max_penetration: f64,
}

/// The scratch driver's own state beyond the solver's: the force rows so far, when the
/// next row is due, the reference level and the largest penetration seen (for checkpoints).
#[derive(Debug, Clone, PartialEq)]
pub struct DriverState {
    pub records: Vec<ForceRecord>,
    pub next_record: f64,
    pub initial_level: f64,
    pub max_penetration: f64,
}

/// Could not build the scene.
#[derive(Debug, thiserror::Error)]
pub enum ScratchError {
    #[error("specimen: {0}")]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Solver(#[from] SolverError),
}

impl ScratchRun {
    /// Build the specimen, the indenter path and the solver.
    pub fn new(case: &Case) -> Result<Self, ScratchError> {
        let spec: Specimen = scratch_specimen(&case.specimen)?;
        let n = spec.len();
        let ind = &case.indenter;
        let r = ind.radius;
        // depths are measured from the surface the indenter meets: the material's top
        // z = 0 (C1′) or the boxes' top faces
        let top = match case.solver.contact_surface {
            ContactSurface::Material => 0.0,
            ContactSurface::Box => spec.surface_z,
        };
        let z0 = top + ind.initial_gap + r;
        let zb = top - ind.depth + r;
        let t1 = ind.descent_time();
        let t2 = t1 + ind.dwell;
        let t3 = ind.end_time();
        let path = vec![
            (0.0, [ind.start_x, 0.0, z0]),
            (t1, [ind.start_x, 0.0, zb]),
            (t2, [ind.start_x, 0.0, zb]),
            (t3, [ind.start_x + ind.slide_distance, 0.0, zb]),
        ];
        let sphere = Sphere {
            radius: r,
            centre: path[0].1,
            velocity: [0.0; 3],
            motion: Motion::Path(path),
            stiffness: ind.stiffness,
            damping: ind.damping,
            friction: ind.friction,
        };
        let setup = Setup {
            x: spec.x.clone(),
            h: spec.h.clone(),
            v: vec![[0.0; 3]; n],
            material: vec![0; n],
            kind: spec
                .fixed
                .iter()
                .map(|&f| if f { Kind::Fixed } else { Kind::Free })
                .collect(),
            materials: vec![case.material],
            groups: Vec::new(),
            tools: vec![Tool::Sphere(sphere)],
            // the half model's plane y = y0 is a mirror (solver S6)
            planes: spec
                .symmetry_plane_y
                .map(|y0| {
                    vec![SymmetryPlane {
                        axis: 1,
                        position: y0,
                        body_above: true,
                        velocity: 0.0,
                    }]
                })
                .unwrap_or_default(),
            options: case.solver,
            cell_volume: spec.cell_volume.clone(),
        };
        let sim = Simulation::new(setup)?;
        let finest = case.specimen.finest_spacing;
        let mut run = ScratchRun {
            case: case.clone(),
            stats: spec.stats(),
            surface_z: top,
            finest_spacing: finest,
            sim,
            records: Vec::new(),
            next_record: 0.0,
            initial_level: 0.0,
            max_penetration: 0.0,
        };
        let topo = run.topography();
        run.initial_level = topo.reference_level();
        run.record();
        Ok(run)
    }

    /// The driver's state (see [`DriverState`]); the solver's is `self.sim.capture_state()`.
    pub fn driver_state(&self) -> DriverState {
        DriverState {
            records: self.records.clone(),
            next_record: self.next_record,
            initial_level: self.initial_level,
            max_penetration: self.max_penetration,
        }
    }

    /// Put back a driver state captured from a run of the same case.
    pub fn restore_driver_state(&mut self, d: DriverState) {
        self.records = d.records;
        self.next_record = d.next_record;
        self.initial_level = d.initial_level;
        self.max_penetration = d.max_penetration;
    }

    /// Simulated end time (s).
    pub fn end_time(&self) -> f64 {
        self.case.indenter.end_time()
    }

    /// True once the slide is complete.
    pub fn finished(&self) -> bool {
        self.sim.time >= self.end_time() * (1.0 - 1e-12)
    }

    /// The indenter.
    pub fn sphere(&self) -> &Sphere {
        match &self.sim.tools[0] {
            Tool::Sphere(s) => s,
            Tool::Plane(_) => unreachable!("the scratch tool is a sphere"),
        }
    }

    /// The half model's symmetry plane y = y0, if any.
    pub fn mirror_y(&self) -> Option<f64> {
        self.sim
            .planes
            .iter()
            .find(|p| p.axis == 1)
            .map(|p| p.position)
    }

    /// Force of the specimen on the indenter (N); for the half model that of the whole
    /// body (twice the half's x and z components, no y component by symmetry).
    pub fn indenter_force(&self) -> [f64; 3] {
        let f = self.sim.tool_forces.first().copied().unwrap_or([0.0; 3]);
        if self.mirror_y().is_some() {
            [2.0 * f[0], 0.0, 2.0 * f[2]]
        } else {
            f
        }
    }

    /// Current (L, F, lateral) = (f_z, −f_x, f_y) of [`Self::indenter_force`] in N (for the
    /// half model those of the whole body).
    pub fn loads(&self) -> (f64, f64, f64) {
        let f = self.indenter_force();
        (f[2], -f[0], f[1])
    }

    fn record(&mut self) {
        let (l, t, lat) = self.loads();
        let c = self.sphere().centre;
        self.records.push(ForceRecord {
            t_s: self.sim.time,
            x_m: c[0],
            y_m: c[1],
            z_m: c[2],
            normal_n: l,
            tangential_n: t,
            lateral_n: lat,
        });
    }

    /// One time step (shortened to land on the end time), recording the forces at the
    /// case's interval.
    pub fn step(&mut self) -> Result<(), SolverError> {
        let remaining = self.end_time() - self.sim.time;
        if self.sim.dt > remaining && remaining > 0.0 {
            self.sim.dt = remaining;
        }
        self.sim.step()?;
        self.max_penetration = self.max_penetration.max(self.centre_penetration());
        if self.sim.time >= self.next_record || self.finished() {
            self.record();
            self.next_record = self.sim.time + self.case.output.force_interval;
        }
        Ok(())
    }

    /// Largest (R − |x_i − x_s|)/(2h_i) over the active particles now (≤ 0: none inside).
    pub fn centre_penetration(&self) -> f64 {
        use rayon::prelude::*;
        let s = self.sphere();
        let p = &self.sim.particles;
        (0..p.len())
            .into_par_iter()
            .filter(|&i| p.active[i])
            .map(|i| {
                let d = [
                    p.x[i][0] - s.centre[0],
                    p.x[i][1] - s.centre[1],
                    p.x[i][2] - s.centre[2],
                ];
                (s.radius - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()) / (2.0 * p.h[i])
            })
            .reduce(|| f64::NEG_INFINITY, f64::max)
    }

    /// The largest centre penetration seen at any step (see [`Self::centre_penetration`]).
    pub fn max_penetration_fraction(&self) -> f64 {
        self.max_penetration.max(0.0)
    }

    /// The top surface as the level set φ = ½ of φ(p) = Σ_i V_i W(|p − x_i|, ℓ_i), with W the
    /// cubic B-spline of support 2ℓ_i normalised to unit integral and ℓ_i the particle size
    /// (m_i/ρ_i)^{1/3}; sampled on a regular (x, y) grid over the scratch.
    pub fn topography(&self) -> Topography {
        let ind = &self.case.indenter;
        let res = self.case.output.topography_resolution * self.finest_spacing;
        let x0 = ind.start_x - ind.radius;
        let x1 = ind.start_x + ind.slide_distance + ind.radius;
        // across the scratch: 1.5 R on each side, enough for the pile-up ridges
        let half_w = 1.5 * ind.radius;
        let nx = ((x1 - x0) / res).ceil() as usize + 1;
        let ny = (2.0 * half_w / res).ceil() as usize + 1;
        let p = &self.sim.particles;
        let zmin = self.surface_z - ind.depth - 4.0 * self.finest_spacing;
        let ell_of = |i: usize| (p.mass[i] / p.rho[i]).cbrt();
        let near_scratch = |x: &[f64; 3], reach: f64| {
            x[2] + reach > zmin
                && x[0] + reach > x0
                && x[0] - reach < x1
                && x[1].abs() - reach < half_w
        };
        // the kernel sources: the particles, and in the half model their mirror images
        let mut pos: Vec<[f64; 3]> = Vec::new();
        let mut ell: Vec<f64> = Vec::new();
        let mut vol: Vec<f64> = Vec::new();
        for i in (0..p.len()).filter(|&i| p.active[i]) {
            let reach = 2.0 * ell_of(i);
            let mut images = vec![p.x[i]];
            if let Some(y0) = self.mirror_y() {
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
        let cell = 2.0 * self.finest_spacing;
        let bx0 = x0 - cell;
        let by0 = -half_w - cell;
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
        let zmax = pos.iter().map(|x| x[2]).fold(self.surface_z, f64::max) + 2.0 * lmax;
        use rayon::prelude::*;
        let z: Vec<f64> = (0..nx * ny)
            .into_par_iter()
            .map(|q| {
                let (ix, iy) = (q % nx, q / nx);
                let (qx, qy) = (x0 + ix as f64 * res, -half_w + iy as f64 * res);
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
                let step = 0.25 * self.finest_spacing;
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
            y0: -half_w,
            dx: res,
            nx,
            ny,
            z,
        }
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

    /// Groove depth, width, pile-up and crest distance of a profile around y = 0.
    pub fn groove(profile: &[(f64, f64)], level: f64) -> Groove {
        let valid: Vec<(f64, f64)> = profile
            .iter()
            .cloned()
            .filter(|p| p.1.is_finite())
            .collect();
        if valid.is_empty() {
            return Groove::default();
        }
        let (imin, &(ymin, zmin)) = valid
            .iter()
            .enumerate()
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .unwrap();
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
        let (left, right) = (cross(-1), cross(1));
        let crest = |pred: &dyn Fn(f64) -> bool| -> (f64, f64) {
            valid
                .iter()
                .filter(|p| pred(p.0))
                .fold(
                    (0.0, f64::NEG_INFINITY),
                    |a, p| if p.1 > a.1 { *p } else { a },
                )
        };
        let cl = crest(&|y| y < ymin);
        let cr = crest(&|y| y > ymin);
        Groove {
            depth_m: level - zmin,
            width_m: right - left,
            pileup_m: cl.1.max(cr.1) - level,
            crest_distance_m: cr.0 - cl.0,
        }
    }
}
