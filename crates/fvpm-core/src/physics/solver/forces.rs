//! The velocity gradient and the gradient correction (S2), the forces (S1, S5, C2 and the
//! planes' work, S6) and the stress update (S3, S4, damage).

use rayon::prelude::*;

use super::math::{dot, invert3, mat_vec};
use super::planes::NO_PLANE;
use super::tool_contact::cell_half_extents;
use super::{ContactSurface, Kind, Simulation};
use crate::geometry::neighbours::Neighbours;
use crate::physics::material::{self, hughes_winget_update, strain_rate_and_spin, Mat3};
use crate::physics::solver::profile::Phase;

/// Rows per parallel task of the pair pass; fixed so that the split never depends on
/// the thread count.
const ROW_BLOCK: usize = 64;

/// Split per-entry data into blocks of `ROW_BLOCK` rows of the first `n` rows:
/// (first row, end row, the blocks' entries).
fn row_blocks<'a, T>(
    nb: &Neighbours,
    n: usize,
    data: &'a mut [T],
) -> Vec<(usize, usize, &'a mut [T])> {
    let mut out = Vec::with_capacity(n.div_ceil(ROW_BLOCK));
    let mut rest = &mut data[nb.offsets[0]..];
    let mut p0 = 0;
    while p0 < n {
        let p1 = (p0 + ROW_BLOCK).min(n);
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(nb.offsets[p1] - nb.offsets[p0]);
        out.push((p0, p1, head));
        rest = tail;
        p0 = p1;
    }
    out
}

/// Below this reciprocal condition number of M_i the gradient falls back to G_i/V_i.
const MIN_RCOND: f64 = 1e-3;

impl Simulation {
    /// L_i from the current velocities and geometry (S2).
    pub(super) fn compute_velocity_gradient(&mut self) {
        let p = &self.particles;
        let nb = &self.nb;
        let geo = &self.geo;
        let beta = &self.beta;
        let corrected = self.options.corrected_gradient;
        let max_corr = self.options.max_correction;
        let (xe, ve, ae) = (&self.ghosts.x, &self.ghosts.v, &self.ghosts.active);
        let material_volume = self.options.material_volume;
        let h3 = &self.ghosts.h3;
        let per_axis = self.options.h_per_axis;
        // the re-measured cell half-extents are read only by the contact (C1′)
        let stencil_cell =
            !self.tools.is_empty() && self.options.contact_surface == ContactSurface::Stencil;
        let rows = self.partition.as_ref().map(|part| part.rows());
        self.velocity_gradient
            .par_iter_mut()
            .zip(self.correction.par_iter_mut())
            .zip(self.surface_offset.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((l, corr), off))| {
                // a distributed run's other rows come from their owners
                if rows.is_some_and(|r| !r[i]) {
                    return;
                }
                *l = [[0.0; 3]; 3];
                *corr = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
                *off = [0.0; 3];
                if !p.active[i] {
                    return;
                }
                let mut g = [[0.0; 3]; 3];
                let mut m = [[0.0; 3]; 3];
                for e in nb.row(i) {
                    let j = nb.index[e] as usize;
                    if !ae[j] {
                        continue;
                    }
                    let b = beta[e];
                    for a in 0..3 {
                        let dv = 0.5 * (ve[j][a] - p.v[i][a]);
                        let dx = 0.5 * (xe[j][a] - p.x[i][a]);
                        for c in 0..3 {
                            g[a][c] += dv * b[c];
                            m[a][c] += dx * b[c];
                        }
                    }
                }
                let vol = geo.volume[i];
                if stencil_cell && geo.exposed_area[i] > 0.0 {
                    *off = cell_half_extents(i, &p.x, p.h[i], nb, beta, xe, ae);
                }
                let inv = if corrected {
                    invert3(&m)
                        .filter(|(_, rc)| *rc > MIN_RCOND)
                        .map(|(inv, _)| inv)
                } else {
                    None
                };
                // C_i = V_i M_i⁻ᵀ, blended toward I where its norm exceeds λ_max (one-sided
                // stencils): C' = I + θ(C − I) keeps ‖C'‖∞ ≤ λ_max. Any C_i keeps the scheme
                // energy-conjugate as long as L_i = G_i C_iᵀ/V_i and the force (S1) use the same.
                // With per-axis boxes the norm is taken of C̃ = H C H⁻¹, H = diag(h_ia): under
                // a stretch diag(λ) the lattice's C_ab scales by λ_b/λ_a and C̃ stays the
                // same, so the blending does not switch on with the boxes' aspect ratio (it
                // did at an aspect of ≈ 4 in the homogeneous-tension block and broke its
                // homogeneity). Blending C̃ and blending C are the same operation.
                if let Some(mi) = inv {
                    let mut c: Mat3 =
                        std::array::from_fn(|a| std::array::from_fn(|b| vol * mi[b][a]));
                    let ct: Mat3 = if per_axis {
                        let hh = h3[i];
                        std::array::from_fn(|a| std::array::from_fn(|b| c[a][b] * hh[a] / hh[b]))
                    } else {
                        c
                    };
                    let norm = ct
                        .iter()
                        .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
                        .fold(0.0, f64::max);
                    if norm > max_corr {
                        let dev = ct
                            .iter()
                            .enumerate()
                            .map(|(a, r)| {
                                r.iter()
                                    .enumerate()
                                    .map(|(b, v)| (v - if a == b { 1.0 } else { 0.0 }).abs())
                                    .sum::<f64>()
                            })
                            .fold(0.0, f64::max);
                        let theta = if dev > 0.0 {
                            ((max_corr - 1.0) / dev).min(1.0)
                        } else {
                            1.0
                        };
                        for (a, row) in c.iter_mut().enumerate() {
                            for (b, v) in row.iter_mut().enumerate() {
                                let id = if a == b { 1.0 } else { 0.0 };
                                *v = id + theta * (*v - id);
                            }
                        }
                    }
                    *corr = c;
                }
                // L = G Cᵀ / V (= G M⁻¹ when unblended, G/V when C = I)
                if vol > 0.0 {
                    for a in 0..3 {
                        for b in 0..3 {
                            l[a][b] = (g[a][0] * corr[b][0]
                                + g[a][1] * corr[b][1]
                                + g[a][2] * corr[b][2])
                                / vol;
                        }
                    }
                    // S2′: the force's C_i on the material volume m_i/ρ_i, L_i unchanged
                    if material_volume {
                        let w = p.mass[i] / p.rho[i] / vol;
                        for v in corr.iter_mut().flatten() {
                            *v *= w;
                        }
                    }
                }
            });
    }

    /// Internal + dissipative + contact forces (N) per particle, and the powers
    /// (dissipated, external work rate of prescribed-velocity particles).
    pub(super) fn forces(&mut self) -> (Vec<[f64; 3]>, f64, f64, f64) {
        self.profile.enter(Phase::Contact);
        self.contact();
        self.profile.exit();
        let p = &self.particles;
        let nb = &self.nb;
        let geo = &self.geo;
        let beta = &self.beta;
        let l = &self.velocity_gradient;
        let opts = self.options;
        let consts = &self.consts;
        let corr = &self.correction;
        let n = p.len();
        let gh = &self.ghosts;
        let (xe, ve, ae) = (&gh.x, &gh.v, &gh.active);
        let planes = &self.planes;
        // τ_i = σ_i C_i (S1); a ghost carries R τ R of its source (S6)
        let mut tau: Vec<Mat3> = (0..n)
            .into_par_iter()
            .map(|i| {
                let s = p.stress(i);
                let sm = material::sym6_to_mat3(&s);
                let c = &corr[i];
                std::array::from_fn(|a| {
                    std::array::from_fn(|b| {
                        sm[a][0] * c[0][b] + sm[a][1] * c[1][b] + sm[a][2] * c[2][b]
                    })
                })
            })
            .collect();
        gh.extend_reflected(n, &mut tau);
        let tau = &tau;
        // C2: a contact force F at the offset r from the centre does the work
        // F·(v_i + L_i r) = F·v_i + P_i : G_i with P_i = (F ⊗ r) C_i/V_i (L_i = G_i C_iᵀ/V_i),
        // which is the flux of S1 with −P_i added to τ_i: the pair force ½(τ^c_i + τ^c_j)·β_ij,
        // τ^c = −P. Kept apart from τ for the books (it is the tools' work).
        let tau_c: Option<Vec<Mat3>> = if opts.balanced_contact && !self.tools.is_empty() {
            let moment = &self.contact_moment;
            let mut tc: Vec<Mat3> = (0..n)
                .into_par_iter()
                .map(|i| {
                    let q = &moment[i];
                    if !p.active[i] || q.iter().flatten().all(|&v| v == 0.0) {
                        return [[0.0; 3]; 3];
                    }
                    // the gradient's operator C_i/V_i: with S2′ the stored C_i carries W_i/V_i
                    let vol = if opts.material_volume {
                        p.mass[i] / p.rho[i]
                    } else {
                        geo.volume[i]
                    };
                    let c = &corr[i];
                    std::array::from_fn(|a| {
                        std::array::from_fn(|b| {
                            -(q[a][0] * c[0][b] + q[a][1] * c[1][b] + q[a][2] * c[2][b]) / vol
                        })
                    })
                })
                .collect();
            gh.extend_reflected(n, &mut tc);
            Some(tc)
        } else {
            None
        };
        let tau_c = tau_c.as_deref();
        let is_zero = |m: &Mat3| m.iter().flatten().all(|&v| v == 0.0);
        // which particles and images carry a balanced-contact τ^c (C2): few, near the tools
        let has_tc: Vec<bool> =
            tau_c.map_or_else(Vec::new, |tc| tc.par_iter().map(|m| !is_zero(m)).collect());
        // S1 + S5 per pair, computed once (pass A) by the row of the lower index: every term
        // is exactly odd under the swap i ↔ j (β_ji = −β_ij, τ̄ and the impedances are
        // symmetric sums, the jumps and the reconstruction change sign), so the row of the
        // higher index reads the negated value (pass B) and gets bit for bit the sum it
        // would have computed itself, in its own row order. Images (index ≥ n) have no
        // rows of their own here: their pairs are always computed by the real particle.
        // Returns the pair force t + d and the dissipative part d.
        let pair = |i: usize, e: usize, ti: &Mat3| -> Option<([f64; 3], [f64; 3])> {
            let j = nb.index[e] as usize;
            if !ae[j] {
                return None;
            }
            let sj = gh.source(j, n);
            let b = beta[e];
            let bn = dot(b, b).sqrt();
            if bn == 0.0 {
                return None;
            }
            let ci = &consts[p.material[i] as usize];
            let tj = &tau[j];
            let tbar: Mat3 =
                std::array::from_fn(|a| std::array::from_fn(|c| 0.5 * (ti[a][c] + tj[a][c])));
            let t = mat_vec(&tbar, b);
            // velocity jump at the interface (S5)
            let mut dv = [
                ve[j][0] - p.v[i][0],
                ve[j][1] - p.v[i][1],
                ve[j][2] - p.v[i][2],
            ];
            if opts.muscl {
                let dx = [
                    xe[j][0] - p.x[i][0],
                    xe[j][1] - p.x[i][1],
                    xe[j][2] - p.x[i][2],
                ];
                let ri = mat_vec(&l[i], dx);
                let rj = mat_vec(&gh.reflect(j, n, &l[sj]), dx);
                let rec = [
                    dv[0] - 0.5 * (ri[0] + rj[0]),
                    dv[1] - 0.5 * (ri[1] + rj[1]),
                    dv[2] - 0.5 * (ri[2] + rj[2]),
                ];
                // limiter: the reconstructed jump keeps the sense of the raw jump and
                // is no larger, so the dissipation never adds energy
                // and only the part of the residual jump beyond κ times the jump the
                // gradients explain is dissipated, so smooth fields are left alone
                let d2 = dot(dv, dv);
                let rd = dot(rec, dv);
                let pred = [
                    0.5 * (ri[0] + rj[0]),
                    0.5 * (ri[1] + rj[1]),
                    0.5 * (ri[2] + rj[2]),
                ];
                // S5′: a pair in plastic flow dissipates its residual beyond κ_p|pred|
                let plastic = p.eps_dot_p[i] > 0.0 || p.eps_dot_p[sj] > 0.0;
                let kappa = if plastic {
                    opts.smooth_threshold_plastic
                } else {
                    opts.smooth_threshold
                };
                // S5″: a plastic pair also admits κ_q |½(L_j − L_i)(x_j − x_i)|
                let allowed = if plastic && opts.smooth_threshold_curvature > 0.0 {
                    let q = [
                        0.5 * (rj[0] - ri[0]),
                        0.5 * (rj[1] - ri[1]),
                        0.5 * (rj[2] - ri[2]),
                    ];
                    kappa * dot(pred, pred).sqrt()
                        + opts.smooth_threshold_curvature * dot(q, q).sqrt()
                } else {
                    kappa * dot(pred, pred).sqrt()
                };
                let phi = if d2 > 0.0 && rd > 0.0 {
                    let excess = dot(rec, rec).sqrt() - allowed;
                    (excess / d2.sqrt()).clamp(0.0, (rd / d2).min(1.0))
                } else {
                    0.0
                };
                dv = [phi * dv[0], phi * dv[1], phi * dv[2]];
            }
            let cj = &consts[p.material[sj] as usize];
            let rbar = 0.5 * (p.rho[i] + p.rho[sj]);
            let zp = opts.alpha_p * rbar * 0.5 * (ci.cp + cj.cp);
            let zs = opts.alpha_s * rbar * 0.5 * (ci.cs + cj.cs);
            let nh = [b[0] / bn, b[1] / bn, b[2] / bn];
            let dvn = dot(dv, nh);
            let mut f = [0.0; 3];
            let mut fd = [0.0; 3];
            for a in 0..3 {
                let d = 0.5 * bn * (zp * dvn * nh[a] + zs * (dv[a] - dvn * nh[a]));
                f[a] = t[a] + d;
                fd[a] = d;
            }
            Some((f, fd))
        };
        // pass A: the pairs (i, j > i) of every real row; per row, the power of the pairs'
        // dissipative forces (d·(v_i − v_j) for a pair of particles, d·v_i for an image,
        // whose velocity is not a particle's) and of the moving planes
        let mut flux = std::mem::take(&mut self.pair_flux);
        flux.resize(nb.index.len(), [0.0; 3]);
        let mut row_power = vec![(0.0, 0.0); n];
        let rows = self.partition.as_ref().map(|part| part.rows());
        {
            let blocks = row_blocks(nb, n, &mut flux);
            blocks
                .into_par_iter()
                .zip(row_power.par_chunks_mut(ROW_BLOCK))
                .for_each(|((p0, p1, fl), pw)| {
                    let base = nb.offsets[p0];
                    for i in p0..p1 {
                        let row = nb.row(i).start - base..nb.row(i).end - base;
                        if !p.active[i] || rows.is_some_and(|r| !r[i]) {
                            fl[row].fill([0.0; 3]);
                            continue;
                        }
                        let ti = &tau[i];
                        let mut diss = 0.0;
                        let mut plane_power = 0.0;
                        for e in nb.row(i) {
                            let j = nb.index[e] as usize;
                            if j <= i {
                                continue;
                            }
                            let Some((f, fd)) = pair(i, e, ti) else {
                                fl[e - base] = [0.0; 3];
                                continue;
                            };
                            fl[e - base] = f;
                            if j < n {
                                diss += dot(
                                    fd,
                                    [
                                        p.v[i][0] - p.v[j][0],
                                        p.v[i][1] - p.v[j][1],
                                        p.v[i][2] - p.v[j][2],
                                    ],
                                );
                            } else {
                                diss += dot(fd, p.v[i]);
                                // work of a moving plane (S6): with v_g = R v_k + 2U_g for
                                // the image g of k, the stress power of the real half is
                                // −Σ_i V_i σ_i:L_i + Σ_{i,g} (τ_i β_ig)·U_g, U_g = Σ over
                                // the reflected axes of the planes' velocities
                                let tib = mat_vec(ti, beta[e]);
                                for (a, &k) in gh.plane[j - n].iter().enumerate() {
                                    if k != NO_PLANE {
                                        plane_power += tib[a] * planes[k as usize].velocity;
                                    }
                                }
                            }
                        }
                        pw[i - p0] = (diss, plane_power);
                    }
                });
        }
        // pass B: each real row sums its pairs in row order, and the balanced-contact part
        // (C2: the pair force ½(τ^c_i + τ^c_j)·β_ij) where either side carries one (per
        // particle: internal + dissipative + balanced-contact force, dissipated power,
        // power of moving planes, balanced-contact force)
        type PerParticle = ([f64; 3], f64, f64, [f64; 3]);
        let mut fint: Vec<PerParticle> = vec![([0.0; 3], 0.0, 0.0, [0.0; 3]); n];
        let fl = &flux;
        fint.par_iter_mut().enumerate().for_each(|(i, out)| {
            if !p.active[i] || rows.is_some_and(|r| !r[i]) {
                return;
            }
            let mut f = [0.0; 3];
            let mut fc = [0.0; 3];
            for e in nb.row(i) {
                let j = nb.index[e] as usize;
                if j == i {
                    continue;
                }
                let pf = if j > i {
                    fl[e]
                } else {
                    fl[nb.rev[e] as usize].map(|v| -v)
                };
                for a in 0..3 {
                    f[a] += pf[a];
                }
                if let Some(tc) = tau_c {
                    if (has_tc[i] || has_tc[j]) && ae[j] {
                        let (tci, tcj) = (&tc[i], &tc[j]);
                        let cbar: Mat3 = std::array::from_fn(|a| {
                            std::array::from_fn(|c| 0.5 * (tci[a][c] + tcj[a][c]))
                        });
                        let tcb = mat_vec(&cbar, beta[e]);
                        for a in 0..3 {
                            fc[a] += tcb[a];
                        }
                    }
                }
            }
            for a in 0..3 {
                f[a] += fc[a];
            }
            let (diss, plane_power) = row_power[i];
            *out = (f, diss, plane_power, fc);
        });
        let cf = &self.contact_force;
        let groups = &self.groups;
        let presc = |i: usize| {
            if let (true, Kind::Prescribed(k)) = (p.active[i], p.kind[i]) {
                // the agent holding the masked components supplies −(internal + contact)
                // force along them
                let bc = &groups[k as usize];
                (0..3)
                    .filter(|&c| bc.mask[c])
                    .map(|c| -(fint[i].0[c] + cf[i][c]) * p.v[i][c])
                    .sum()
            } else {
                0.0
            }
        };
        let total: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                [
                    fint[i].0[0] + cf[i][0],
                    fint[i].0[1] + cf[i][1],
                    fint[i].0[2] + cf[i][2],
                ]
            })
            .collect();
        // the tools' power on the particles: F·v_i, plus the balanced part (C2)
        let contact_power = |i: usize| {
            if p.active[i] {
                dot(cf[i], p.v[i]) + dot(fint[i].3, p.v[i])
            } else {
                0.0
            }
        };
        // exact sums over the owned particles, merged over the ranks (distributed)
        let [diss, plane_power, presc, contact_power] =
            self.owned_sums(|i| [fint[i].1, fint[i].2, presc(i), contact_power(i)]);
        self.pair_flux = flux;
        (total, diss, presc + plane_power, contact_power)
    }

    /// S3–S4 and damage: density, pressure, deviator, radial return. Returns the plastic
    /// work of the step (J) and the particles that fail.
    pub(super) fn update_stress(&mut self, dt: f64) -> (f64, Vec<usize>) {
        let materials = &self.materials;
        let consts = &self.consts;
        let l = &self.velocity_gradient;
        let deletion = self.options.damage_deletion;
        let p = &mut self.particles;
        let n = p.len();
        let mut plastic = vec![0.0; n];
        let mut fails = vec![false; n];
        let mat = &p.material;
        let act = &p.active;
        let vgeo = &self.geo.volume;
        let material_volume = self.options.material_volume;
        let mass = &p.mass;
        let rows = self.partition.as_ref().map(|part| part.rows());
        p.rho
            .par_iter_mut()
            .zip(p.pressure.par_iter_mut())
            .zip(p.s.par_iter_mut())
            .zip(p.eps_p.par_iter_mut())
            .zip(p.eps_dot_p.par_iter_mut())
            .zip(p.damage.par_iter_mut().zip(p.temperature.par_iter_mut()))
            .zip(plastic.par_iter_mut().zip(fails.par_iter_mut()))
            .enumerate()
            .for_each(
                |(i, ((((((rho, pr), s), ep), edp), (dmg, temp)), (wp, fail)))| {
                    if !act[i] || rows.is_some_and(|r| !r[i]) {
                        return;
                    }
                    let m = &materials[mat[i] as usize];
                    let c = &consts[mat[i] as usize];
                    let (d, _w) = strain_rate_and_spin(&l[i]);
                    let trd = d[0] + d[1] + d[2];
                    // S3: continuity and EOS
                    *rho *= (-dt * trd).exp();
                    *pr = c.bulk * (*rho / c.rho0 - 1.0);
                    // S4: objective elastic trial, then the return to the JC surface
                    let trial = hughes_winget_update(s, &l[i], dt, c.shear);
                    // at the start-of-step temperature (T_room, i.e. T* = 0, without heating)
                    let r = m.radial_return(&trial, *ep, dt, *temp);
                    *s = r.deviator;
                    *ep += r.delta_eps_p;
                    *edp = if dt > 0.0 { r.delta_eps_p / dt } else { 0.0 };
                    if r.delta_eps_p > 0.0 {
                        // the volume of the discrete stress power Σ_i V_i σ_i:L_i: S1–S2 are
                        // conjugate with the geometric V_i (with `material_volume`, S2′, with
                        // m_i/ρ_i); the two part where fixed boxes stretch, e.g. 1.3 % of the
                        // work at ε_p = 0.2 on a 6³ cube
                        let vol = if material_volume {
                            mass[i] / *rho
                        } else {
                            vgeo[i]
                        };
                        *wp = vol * r.yield_stress * r.delta_eps_p;
                        // (without a damage model nothing is evaluated: "damage off" is free)
                        if let Some(dd) = m.step_damage(*pr, s, r.delta_eps_p, *edp, *temp) {
                            *dmg += dd;
                        }
                        // T1: adiabatic heating by the plastic work of the step
                        if let Some(heat) = &m.heating {
                            *temp += heat.temperature_rise(r.yield_stress, r.delta_eps_p, *rho);
                        }
                    }
                    *fail = deletion && *dmg >= 1.0;
                },
            );
        let work = self.owned_sum(|i| plastic[i]);
        let failed = (0..n).filter(|&i| fails[i]).collect();
        (work, failed)
    }
}
