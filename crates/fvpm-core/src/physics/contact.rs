//! Rigid tools in penalty contact with the particles: a sphere (the indenter) and a plane
//! (a wall), with prescribed motion (`docs/theory.md` §4.12).
//!
//! For a sphere of radius R at x_s and a particle i with box half-width h_i:
//!
//! ```text
//! δ_i = h_i − (|x_i − x_s| − R)                   (parry: signed distance from x_i to the sphere)
//! n_i = (x_i − x_s)/|x_i − x_s|                    (line of centres, as in the seed)
//! F_i = max(0, k_i δ_i − c_i (v_i − v_s)·n_i) n_i,  k_i = α M ℓ_i,  c_i = 2ζ√(k_i m_i)   (C1)
//! ```
//!
//! The penetration is that of the particle's surface point x_i + h_i n_i on the line of
//! centres, not of the nearest point of its box: with h/Δx = 0.75 the boxes of a flat
//! surface overlap, and a box's nearest corner lies up to h_i sideways of the patch the
//! particle stands for, so the box rule widens the indenter by about h_i. On the Hertz
//! probe (`benches/examples/hertz.rs`, a/Δx = 2.8–4) the box rule gave F 35–41 % above
//! Hertz, this rule 1–4 % (`docs/validation.md`).
//!
//! with M = ρ0 c_p² the P-wave modulus, ℓ_i = (m_i/ρ0)^{1/3} the particle size and α the
//! stiffness factor ([`DEFAULT_STIFFNESS`] = 3): then √(k_i/m_i) = √α c_p/ℓ_i. The solver
//! limits the time step of the particles in or near contact by the spring's frequency on
//! the contact point's effective mass and by its damper ([`NearContact`], C3 in
//! `docs/theory.md` §3).
//! Only particles with exposed area (a_i > 0, from the geometry sweep) are candidates, so
//! subsurface particles whose boxes reach near the surface are not loaded directly.
//! Coulomb friction is optional (μ = 0 by default): F_t = −μ F_n v_t/√(|v_t|² + v_ε²).
//!
//! The plane z-wall (point p, unit normal n pointing into the body side): δ_i =
//! h_i − (x_i − p)·n, force along n.
//!
//! The point–sphere distance is answered by parry (`Ball::distance_to_local_point`); the
//! broad phase is a per-particle box test |x_i − x_s|_∞ < R + h_i, parallel with rayon.

use parry3d_f64::query::PointQuery;

use crate::physics::exact_sum::ExactSum;
use parry3d_f64::shape::Ball;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How a tool moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Motion {
    /// At rest.
    Fixed,
    /// Constant velocity (m/s).
    Constant([f64; 3]),
    /// Piecewise-linear path through (time s, position m) waypoints, at rest after the last.
    Path(Vec<(f64, [f64; 3])>),
    /// Position and velocity are set by the caller (e.g. from Python) between steps.
    Manual,
}

/// A rigid tool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Tool {
    Sphere(Sphere),
    Plane(Plane),
}

/// A rigid sphere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Radius R (m).
    pub radius: f64,
    /// Centre (m).
    pub centre: [f64; 3],
    /// Velocity (m/s) over the last step.
    pub velocity: [f64; 3],
    pub motion: Motion,
    /// Penalty stiffness factor α in k = α M ℓ (C1).
    pub stiffness: f64,
    /// Damping ratio ζ of the penalty spring.
    pub damping: f64,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
}

/// A rigid plane: the body lies on the side the normal points to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    pub point: [f64; 3],
    /// Unit normal pointing into the body.
    pub normal: [f64; 3],
    pub velocity: [f64; 3],
    pub motion: Motion,
    pub stiffness: f64,
    pub damping: f64,
    pub friction: f64,
}

/// The default penalty stiffness factor α (k = α ρ0 c_p² ℓ). The spring's own compliance,
/// about ℓ/α of material, costs Hertz 6 % at a/Δx = 4 with α = 1, 0.9 % with α = 3. The
/// solver's contact-aware time step (C3, `docs/theory.md` §3) keeps a stiffer spring stable
/// and its books closed: on the coarse deep scratch at CFL 1, α = 3 books 2.8 % at 1.14× the
/// steps of α = 1 (`docs/validation.md`; without C3: `docs/solver-study.md`, "Notes moved
/// from the code").
pub const DEFAULT_STIFFNESS: f64 = 3.0;

/// A particle whose contact point is within this many particle sizes ℓ_i of a tool (or
/// inside it) counts as in contact for the time step: in one step it moves by at most
/// C·ℓ_i|v_i|/(c_p + |v_i|) < ℓ_i/2 relative to a tool slower than c_p, so none enters a
/// spring the step did not account for.
pub const NEAR_CONTACT: f64 = 0.5;

/// The penalty springs a particle is in or near contact with ([`NEAR_CONTACT`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NearContact {
    /// Σ α of the tools (0: none near).
    pub alpha: f64,
    /// The largest damping ratio ζ among them.
    pub zeta: f64,
    /// The arm o from the centre to the contact point (m), of the last of them.
    pub arm: [f64; 3],
}

/// Regularisation speed of the friction law (m/s).
const FRICTION_SLIP_SPEED: f64 = 1e-3;

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

impl Motion {
    /// Position at time t along a path (None for the other motions).
    fn path_position(&self, t: f64) -> Option<[f64; 3]> {
        let Motion::Path(w) = self else { return None };
        let first = w.first()?;
        if t <= first.0 {
            return Some(first.1);
        }
        for k in 1..w.len() {
            let (t0, p0) = w[k - 1];
            let (t1, p1) = w[k];
            if t <= t1 {
                let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
                return Some(std::array::from_fn(|a| p0[a] + f * (p1[a] - p0[a])));
            }
        }
        Some(w.last()?.1)
    }

    fn validate(&self) -> Result<(), String> {
        match self {
            Motion::Constant(v) if v.iter().any(|c| !c.is_finite()) => {
                Err("constant velocity must be finite".into())
            }
            Motion::Path(w) => {
                if w.is_empty() {
                    return Err("a path needs at least one waypoint".into());
                }
                for (k, (t, p)) in w.iter().enumerate() {
                    if !t.is_finite() || p.iter().any(|c| !c.is_finite()) {
                        return Err(format!("waypoint {k} is not finite"));
                    }
                    if k > 0 && *t < w[k - 1].0 {
                        return Err(format!("waypoint {k}: times must not decrease"));
                    }
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

impl Tool {
    /// Check the parameters; the message names the parameter.
    pub fn validate(&self) -> Result<(), String> {
        let (stiff, damp, fric, motion) = match self {
            Tool::Sphere(s) => {
                if !(s.radius.is_finite() && s.radius > 0.0) {
                    return Err(format!("sphere radius = {}: must be > 0", s.radius));
                }
                if s.centre.iter().any(|c| !c.is_finite()) {
                    return Err("sphere centre must be finite".into());
                }
                (s.stiffness, s.damping, s.friction, &s.motion)
            }
            Tool::Plane(p) => {
                let nn = dot(p.normal, p.normal);
                if (nn - 1.0).abs() >= 1e-9 || nn.is_nan() {
                    return Err("plane normal must be a unit vector".into());
                }
                (p.stiffness, p.damping, p.friction, &p.motion)
            }
        };
        if !(stiff.is_finite() && stiff > 0.0) {
            return Err(format!("contact stiffness factor = {stiff}: must be > 0"));
        }
        if !(damp.is_finite() && damp >= 0.0) {
            return Err(format!("contact damping ratio = {damp}: must be >= 0"));
        }
        if !(fric.is_finite() && fric >= 0.0) {
            return Err(format!("friction coefficient = {fric}: must be >= 0"));
        }
        motion.validate()
    }

    fn position_mut(&mut self) -> (&mut [f64; 3], &mut [f64; 3], &Motion) {
        match self {
            Tool::Sphere(s) => (&mut s.centre, &mut s.velocity, &s.motion),
            Tool::Plane(p) => (&mut p.point, &mut p.velocity, &p.motion),
        }
    }

    /// Move the tool from time t to t + dt by its prescribed motion; its velocity becomes
    /// the mean velocity over the step.
    pub fn advance(&mut self, t: f64, dt: f64) {
        let (pos, vel, motion) = self.position_mut();
        match motion {
            Motion::Fixed => *vel = [0.0; 3],
            Motion::Constant(v) => {
                let v = *v;
                for a in 0..3 {
                    pos[a] += dt * v[a];
                }
                *vel = v;
            }
            Motion::Path(_) => {
                let new = motion.path_position(t + dt).unwrap_or(*pos);
                if dt > 0.0 {
                    *vel = std::array::from_fn(|a| (new[a] - pos[a]) / dt);
                }
                *pos = new;
            }
            Motion::Manual => {
                let v = *vel;
                for a in 0..3 {
                    pos[a] += dt * v[a];
                }
            }
        }
    }

    /// Velocity of the tool (m/s) over the last step.
    pub fn velocity(&self) -> [f64; 3] {
        match self {
            Tool::Sphere(s) => s.velocity,
            Tool::Plane(p) => p.velocity,
        }
    }
}

/// Contact force on one particle from one tool (C1), given the penetration δ > 0, the
/// unit normal n (into the particle), the relative velocity and the spring constants.
#[allow(clippy::too_many_arguments)]
fn penalty(
    delta: f64,
    n: [f64; 3],
    v_rel: [f64; 3],
    k: f64,
    mass: f64,
    zeta: f64,
    mu: f64,
) -> [f64; 3] {
    let vn = dot(v_rel, n);
    let c = 2.0 * zeta * (k * mass).sqrt();
    let fnorm = (k * delta - c * vn).max(0.0);
    let mut f = [fnorm * n[0], fnorm * n[1], fnorm * n[2]];
    if mu > 0.0 && fnorm > 0.0 {
        let vt = [
            v_rel[0] - vn * n[0],
            v_rel[1] - vn * n[1],
            v_rel[2] - vn * n[2],
        ];
        let s = (dot(vt, vt) + FRICTION_SLIP_SPEED * FRICTION_SLIP_SPEED).sqrt();
        for a in 0..3 {
            f[a] -= mu * fnorm * vt[a] / s;
        }
    }
    f
}

/// Forces of all tools on the particles (written to `out`, N) and the force of the
/// particles on each tool (returned, N). `reach[i]` bounds |o| (for the broad phase).
/// `offset(i, n)` gives, for the unit normal n from the tool through particle i's centre,
/// the arm o from the centre to the contact point and the depth d of the particle's
/// surface below its centre along −n (o = −h_i n, d = h_i for the box face, C1; −d(n) n on
/// the stencil's cell, C1′; the support point and function of the carried cell, C1″, or
/// o = 0 where the cell is clamped to the box). The penetration is δ = d − s with s the
/// signed distance of the centre from the tool, and the force k δ n plus, for a sphere,
/// k δ (o − (n·o)n)/|x_i − x_s|: the gradient of ½kδ² when d = −n·o is the support
/// function of a cell (zero when o ∥ n). `v(i, o)` is the velocity of the
/// material at that point (v_i + L_i o with the balanced application C2, whose power it is,
/// or v_i), for the damping and the friction. `moment[i]` receives Σ_tools F ⊗ o (N·m),
/// for C2. `modulus[m]` is the P-wave modulus ρ0c_p² and `rho0[m]` the reference density of
/// material m. `near[i]` receives the springs of the tools whose contact point lies
/// within [`NEAR_CONTACT`]·ℓ_i of the tool's surface or inside it: the particles whose
/// next step may carry a penalty spring, for the solver's time step. With `rows` only the
/// particles i with `rows[i]` are evaluated (a distributed run's share). Returns, per
/// tool, the exact sum ([`ExactSum`]) of the forces on it from the particles i with
/// `counted(i)`.
#[allow(clippy::too_many_arguments)]
pub fn tool_forces(
    tools: &[Tool],
    x: &[[f64; 3]],
    v: &(dyn Fn(usize, [f64; 3]) -> [f64; 3] + Sync),
    reach: &[f64],
    offset: &(dyn Fn(usize, [f64; 3]) -> ([f64; 3], f64) + Sync),
    mass: &[f64],
    active: &[bool],
    exposed: Option<&[f64]>,
    modulus: &[f64],
    rho0: &[f64],
    material: &[u16],
    out: &mut [[f64; 3]],
    moment: &mut [[[f64; 3]; 3]],
    near: &mut [NearContact],
    rows: Option<&[bool]>,
    counted: &(dyn Fn(usize) -> bool + Sync),
) -> Vec<[ExactSum; 3]> {
    out.par_iter_mut().for_each(|f| *f = [0.0; 3]);
    moment.par_iter_mut().for_each(|m| *m = [[0.0; 3]; 3]);
    near.par_iter_mut()
        .for_each(|c| *c = NearContact::default());
    let mut on_tools = Vec::with_capacity(tools.len());
    for tool in tools {
        let (alpha, zeta) = match tool {
            Tool::Sphere(s) => (s.stiffness, s.damping),
            Tool::Plane(p) => (p.stiffness, p.damping),
        };
        // (force, arm, near contact)
        let per: Vec<([f64; 3], [f64; 3], bool)> = (0..x.len())
            .into_par_iter()
            .map(|i| {
                let none = ([0.0; 3], [0.0; 3], false);
                if rows.is_some_and(|r| !r[i]) {
                    return none;
                }
                if !active[i] || exposed.is_some_and(|a| a[i] <= 0.0) || mass[i] <= 0.0 {
                    return none;
                }
                let m_mod = modulus[material[i] as usize];
                // particle size ℓ_i = (m_i/ρ0)^{1/3}, only for particles past the broad phase
                let ell = || (mass[i] / rho0[material[i] as usize]).cbrt();
                match tool {
                    Tool::Sphere(s) => {
                        let d = sub(x[i], s.centre);
                        // broad phase: the contact point lies within reach_i of the centre,
                        // and a near one within another reach_i (≥ NEAR_CONTACT·ℓ_i)
                        if d.iter().any(|c| c.abs() >= s.radius + 2.0 * reach[i]) {
                            return none;
                        }
                        let r = dot(d, d).sqrt();
                        if r == 0.0 {
                            return none;
                        }
                        let n = [d[0] / r, d[1] / r, d[2] / r];
                        // the contact point x_i + o and its penetration into the sphere
                        // along the line of centres; parry's signed distance of the centre
                        let (o, depth) = offset(i, n);
                        let ball = Ball::new(s.radius);
                        let local = parry3d_f64::math::Vector::new(d[0], d[1], d[2]);
                        let delta = depth - ball.distance_to_local_point(local, false);
                        if delta <= 0.0 {
                            return ([0.0; 3], o, delta > -NEAR_CONTACT * ell());
                        }
                        let k = s.stiffness * m_mod * ell();
                        let mut f = penalty(
                            delta,
                            n,
                            sub(v(i, o), s.velocity),
                            k,
                            mass[i],
                            s.damping,
                            s.friction,
                        );
                        // the turn of the line of centres changes the support −n·o
                        let on = dot(n, o);
                        for a in 0..3 {
                            f[a] += k * delta * (o[a] - on * n[a]) / r;
                        }
                        (f, o, true)
                    }
                    Tool::Plane(p) => {
                        let gap = dot(sub(x[i], p.point), p.normal);
                        if gap >= 2.0 * reach[i] {
                            return none;
                        }
                        let (o, depth) = offset(i, p.normal);
                        let delta = depth - gap;
                        if delta <= 0.0 {
                            return ([0.0; 3], o, delta > -NEAR_CONTACT * ell());
                        }
                        let k = p.stiffness * m_mod * ell();
                        let f = penalty(
                            delta,
                            p.normal,
                            sub(v(i, o), p.velocity),
                            k,
                            mass[i],
                            p.damping,
                            p.friction,
                        );
                        (f, o, true)
                    }
                }
            })
            .collect();
        let mut total = [ExactSum::new(); 3];
        for (i, (((o, m), nr), (f, r, close))) in out
            .iter_mut()
            .zip(moment.iter_mut())
            .zip(near.iter_mut())
            .zip(&per)
            .enumerate()
        {
            let count = counted(i);
            if *close {
                nr.alpha += alpha;
                nr.zeta = nr.zeta.max(zeta);
                nr.arm = *r;
            }
            for a in 0..3 {
                o[a] += f[a];
                if count {
                    total[a].add(-f[a]);
                }
                for b in 0..3 {
                    m[a][b] += f[a] * r[b];
                }
            }
        }
        on_tools.push(total);
    }
    on_tools
}
