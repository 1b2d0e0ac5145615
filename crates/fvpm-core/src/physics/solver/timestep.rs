//! The stable time step: the CFL step of every particle and the shorter step of a particle
//! in penalty contact (C3).

use rayon::prelude::*;

use super::math::dot;
use super::Simulation;

/// The stable step of a particle in penalty contact (C3 in `docs/theory.md` §3), given its
/// CFL-1 step Δt₀, the contact spring's squared frequency ω_c² = k W (k the spring, W the
/// inverse effective mass of its contact point, [`Simulation::contact_stiffness_rate`])
/// and the spring's damping ratio ζ_c on that mass. Two limits: (i) Δt₀ = ℓ/c_p resolves
/// the interior's largest frequency at ωΔt₀ = 2; a surface particle has about half the
/// interior's material coupling, 2/Δt₀², and the spring adds ω_c² to its row
/// (Gershgorin), so ωΔt ≤ 2 needs Δt ≤ 2/√(2/Δt₀² + ω_c²); (ii) leapfrog with an explicit
/// damper is stable for ω_cΔt ≤ 2(√(1 + ζ_c²) − ζ_c).
fn contact_step(dt0: f64, kw: f64, zeta: f64) -> f64 {
    if kw.is_nan() || kw <= 0.0 {
        return f64::INFINITY;
    }
    let undamped = 2.0 / (2.0 / (dt0 * dt0) + kw).sqrt();
    let damped = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / kw.sqrt();
    undamped.min(damped)
}

impl Simulation {
    /// Largest stable step at Courant number `cfl` for the current state.
    pub fn stable_dt(&self, cfl: f64) -> f64 {
        let per = self.particle_dt();
        // a distributed run: each rank's own particles (their contact springs read the
        // geometry of their rows), then the smallest over the ranks
        let part = self.partition.as_ref();
        let mine = per
            .iter()
            .enumerate()
            .filter(|&(i, _)| part.is_none_or(|q| q.owns(i)))
            .map(|(_, &d)| d)
            .fold(f64::INFINITY, f64::min);
        let mut dt = self.min_over_ranks(mine) * cfl;
        if !dt.is_finite() {
            dt = 0.0;
        }
        dt
    }

    /// The particle that limits the time step and its (ℓ, λ, |v|), for diagnostics.
    pub fn dt_limiter(&self) -> Option<(usize, f64, f64, f64)> {
        let per = self.particle_dt();
        let (i, _) = per.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
        let (ell, lam) = self.particle_length_and_stiffening(i);
        let v = dot(self.particles.v[i], self.particles.v[i]).sqrt();
        Some((i, ell, lam, v))
    }

    fn particle_length_and_stiffening(&self, i: usize) -> (f64, f64) {
        let lam = self.correction[i]
            .iter()
            .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
            .fold(1.0, f64::max);
        (self.ell[i], lam)
    }

    /// k_i W_i (1/s²) of a particle in contact, and the damping ratio on that mass: the penalty spring k = α ρ0 c_p² ℓ (C1,
    /// ℓ = (m_i/ρ0)^{1/3}) acting on the contact point's velocity v_i + L_i o_i (C2). With
    /// L_i o = Σ_j (v_j − v_i) w_j, w_j = ½ β_ij·(C_iᵀo)/V_i (S2), that velocity is
    /// (1 − Σw) v_i + Σ w_j v_j, whose inverse effective mass is
    /// W = (1 − Σw)²/m_i + Σ w_j²/m_j: the arm spreads the spring over the stencil, and a
    /// one-sided surface stencil (C ≈ 2) makes it stiffer than the bare k/m_i.
    fn contact_stiffness_rate(&self, i: usize) -> (f64, f64) {
        let p = &self.particles;
        let consts = &self.consts[p.material[i] as usize];
        let modulus = consts.rho0 * consts.cp * consts.cp;
        let near = &self.near_contact[i];
        let k = near.alpha * modulus * (p.mass[i] / consts.rho0).cbrt();
        let o = near.arm;
        let corr = &self.correction[i];
        // corr holds C_i scaled by (m_i/ρ_i)/V_i with material_volume; L_i uses C_i/V_i
        let vol = if self.options.material_volume {
            p.mass[i] / p.rho[i]
        } else {
            self.geo.volume[i]
        };
        if !(vol > 0.0 && p.mass[i] > 0.0) {
            return (0.0, 0.0);
        }
        let q: [f64; 3] = std::array::from_fn(|c| {
            (corr[0][c] * o[0] + corr[1][c] * o[1] + corr[2][c] * o[2]) / vol
        });
        let n = p.len();
        let (mut sum_w, mut sum_w2m) = (0.0, 0.0);
        for e in self.nb.row(i) {
            let j = self.nb.index[e] as usize;
            if !self.ghosts.active[j] {
                continue;
            }
            let w = 0.5 * dot(self.beta[e], q);
            let mj = p.mass[self.ghosts.source(j, n)];
            sum_w += w;
            if mj > 0.0 {
                sum_w2m += w * w / mj;
            }
        }
        let w = (1.0 - sum_w).powi(2) / p.mass[i] + sum_w2m;
        // the damper c = 2ζ√(k m_i) (C1) on the mass 1/W: ζ_c = ζ √(m_i W)
        (k * w, near.zeta * (p.mass[i] * w).sqrt())
    }

    /// The stable step of a free rigid tool of mass `mass` on the penalty springs of the
    /// particles in or near contact (C3 applied to the tool's own row): the springs act
    /// in parallel on the tool, ω² = K/m with K = Σ_i k_i (k_i = α ρ0 c_p² ℓ_i, C1) and
    /// their dampers c_i = 2ζ√(k_i m_i) give it ζ = Σ c_i/(2√(K m)); the step is the damped
    /// leapfrog limit 2(√(1 + ζ²) − ζ)/ω at Courant number `cfl` (∞ with no spring near).
    /// The springs of every tool are summed, which can only shorten the step. Only a tool
    /// not much heavier than the particles it touches is limited by it.
    pub fn free_tool_step(&self, mass: f64, cfl: f64) -> f64 {
        let p = &self.particles;
        let spring = |i: usize| {
            let near = &self.near_contact[i];
            if !(p.active[i] && near.alpha > 0.0) {
                return (0.0, 0.0);
            }
            let c = &self.consts[p.material[i] as usize];
            let k = near.alpha * c.rho0 * c.cp * c.cp * (p.mass[i] / c.rho0).cbrt();
            (k, 2.0 * near.zeta * (k * p.mass[i]).sqrt())
        };
        let n = p.len();
        let k = super::math::det_sum(n, |i| spring(i).0);
        let damper = super::math::det_sum(n, |i| spring(i).1);
        if !(k > 0.0 && mass > 0.0) {
            return f64::INFINITY;
        }
        let zeta = damper / (2.0 * (k * mass).sqrt());
        cfl * contact_step(f64::INFINITY, k / mass, zeta)
    }

    /// Per-particle stable step at Courant number 1 (∞ for inactive particles).
    fn particle_dt(&self) -> Vec<f64> {
        let p = &self.particles;
        let n = p.len();
        (0..n)
            .into_par_iter()
            .map(|i| {
                if !p.active[i] {
                    return f64::INFINITY;
                }
                let ell = self.ell[i];
                let c = self.consts[p.material[i] as usize].cp;
                // ℓ_i = 2V_i/Σ|β|. No extra factor for the corrected gradient's C_i: the
                // scheme was measured stable to C ≈ 1 with free surfaces and C_i up to ~6
                // (docs/solver-study.md §2)
                let dt = ell / (c + dot(p.v[i], p.v[i]).sqrt());
                if self.near_contact[i].alpha > 0.0 {
                    let (kw, zeta) = self.contact_stiffness_rate(i);
                    dt.min(contact_step(dt, kw, zeta))
                } else {
                    dt
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The damped limit of C3 is the stability boundary of the scheme as the solver runs
    /// it: kick–drift–kick, the force (spring and damper) evaluated after the drift with
    /// the half-step velocity. A damped oscillator (ω = 1) stepped at 0.99 × the limit stays
    /// bounded, at 1.02 × it grows; and a particle in no contact keeps its CFL step.
    #[test]
    fn the_contact_step_is_the_damped_leapfrog_stability_limit() {
        let amplitude = |dt: f64, zeta: f64| {
            let (mut x, mut v) = (1.0_f64, 0.0_f64);
            let force = |x: f64, v: f64| -x - 2.0 * zeta * v;
            let mut a = force(x, v);
            let mut peak: f64 = 0.0;
            for _ in 0..20_000 {
                v += 0.5 * dt * a;
                x += dt * v;
                a = force(x, v);
                v += 0.5 * dt * a;
                peak = peak.max(x.abs());
            }
            peak
        };
        for zeta in [0.1, 0.5, 1.0] {
            // with Δt₀ large the Gershgorin bound reduces to 2/ω, above the damped one
            let limit = contact_step(1e9, 1.0, zeta);
            assert!((limit - 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta)).abs() < 1e-12);
            assert!(
                amplitude(0.99 * limit, zeta) <= 2.0,
                "ζ = {zeta}: unstable below"
            );
            assert!(
                amplitude(1.02 * limit, zeta) > 10.0,
                "ζ = {zeta}: stable above"
            );
        }
        // undamped: the surface row's Gershgorin bound 2/√(2/Δt₀² + ω²)
        assert!((contact_step(1.0, 2.0, 0.0) - 1.0).abs() < 1e-12);
        assert_eq!(contact_step(1.0, 0.0, 0.1), f64::INFINITY);
    }
}
