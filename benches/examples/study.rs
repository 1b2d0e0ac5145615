#![allow(
    clippy::needless_range_loop,
    clippy::clone_on_copy,
    clippy::field_reassign_with_default,
    clippy::manual_is_multiple_of
)] // exploratory study tools
//! Solver study (docs/solver-study.md): energy of the vibrating bar, stability limit in
//! CFL, homogeneous compression diagnostics. Drives only the public API.
//!
//! cargo run --release -p fvpm-benches --example study -- <mode> [key=value ...]
//!   bar    periods= ap= as= muscl= cfl= corr= jit= seed= nz=   (vibrating free–free bar)
//!   stab   case=bar|cube|slab  c= (Courant number vs the λ-free limit) lam=0|1 steps= ap= as=
//!   comp   ap= as= muscl= cfl= corr= every= jit=             (homogeneous compression)
//!   checker ap= as= muscl=                                     (test 8)
//!   column  ap= as= muscl= cfl=                                (test 1)
use std::collections::HashMap;

use fvpm_benches::SplitMix64;
use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation, SolverOptions, VelocityBc};

const DX: f64 = 1e-4;

struct Args(HashMap<String, String>);
impl Args {
    fn f(&self, k: &str, d: f64) -> f64 {
        self.0.get(k).map(|v| v.parse().unwrap()).unwrap_or(d)
    }
    fn b(&self, k: &str, d: bool) -> bool {
        self.0
            .get(k)
            .map(|v| matches!(v.as_str(), "1" | "true" | "yes"))
            .unwrap_or(d)
    }
    fn s(&self, k: &str, d: &str) -> String {
        self.0.get(k).cloned().unwrap_or_else(|| d.to_string())
    }
    fn opts(&self) -> SolverOptions {
        let mut o = SolverOptions::default();
        o.alpha_p = self.f("ap", o.alpha_p);
        o.alpha_s = self.f("as", o.alpha_s);
        o.muscl = self.b("muscl", o.muscl);
        o.cfl = self.f("cfl", o.cfl);
        o.corrected_gradient = self.b("corr", o.corrected_gradient);
        o.energy_error_limit = 0.0;
        o
    }
}

fn lattice(nx: usize, ny: usize, nz: usize, jit: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let b = [i, j, k].map(|t| (t as f64 + 0.5) * DX);
                x.push(b.map(|c| c + jit * DX * rng.symmetric()));
            }
        }
    }
    x
}

fn setup(x: Vec<[f64; 3]>, mat: Material, opts: SolverOptions) -> Setup {
    let n = x.len();
    Setup {
        h: vec![0.75 * DX; n],
        v: vec![[0.0; 3]; n],
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![mat],
        x,
        options: opts,
        ..Default::default()
    }
}

fn elastic_copper() -> Material {
    let mut m = Material::copper_seed();
    m.strength.a = 1e12;
    m.damage = None;
    m
}

fn mech(sim: &Simulation) -> f64 {
    sim.kinetic_energy() + sim.elastic_energy()
}

/// λ-free CFL = 1 step: min ℓ_i/(c_p + |v_i|), ℓ_i = 2V_i/(Σ_j|β_ij| + |B_i|).
fn dt_free(sim: &Simulation) -> f64 {
    let (nb, geo, p) = (sim.neighbours(), sim.geometry(), &sim.particles);
    let c = sim.materials[0].elastic.p_wave_speed();
    let mut dt = f64::INFINITY;
    for i in 0..p.len() {
        let mut sb = 0.0;
        for e in nb.row(i) {
            let b = geo.beta(nb, e);
            sb += (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        }
        let bb = geo.boundary[i];
        sb += (bb[0] * bb[0] + bb[1] * bb[1] + bb[2] * bb[2]).sqrt();
        let v = p.v[i];
        let ell = 2.0 * geo.volume[i] / sb;
        dt = dt.min(ell / (c + (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()));
    }
    dt
}

/// Kinetic energy of the layer means of v_z split into DCT modes 1..3 ("smooth") and the
/// rest, and the kinetic energy of the deviations from the layer means ("intra").
fn bar_split(sim: &Simulation, nx: usize, nz: usize) -> (f64, f64, f64) {
    let p = &sim.particles;
    let lay = nx * nx;
    let mut mean = vec![0.0; nz];
    let mut mass = vec![0.0; nz];
    for k in 0..nz {
        for i in k * lay..(k + 1) * lay {
            mean[k] += p.mass[i] * p.v[i][2];
            mass[k] += p.mass[i];
        }
        mean[k] /= mass[k];
    }
    let mut intra = 0.0;
    for k in 0..nz {
        for i in k * lay..(k + 1) * lay {
            let v = p.v[i];
            intra += 0.5 * p.mass[i] * (v[0] * v[0] + v[1] * v[1] + (v[2] - mean[k]).powi(2));
        }
    }
    let mt: f64 = mass.iter().sum::<f64>() / nz as f64;
    let (mut smooth, mut rough) = (0.0, 0.0);
    for q in 0..nz {
        let basis: Vec<f64> = (0..nz)
            .map(|k| (std::f64::consts::PI * q as f64 * (k as f64 + 0.5) / nz as f64).cos())
            .collect();
        let nrm: f64 = basis.iter().map(|b| b * b).sum();
        let a: f64 = (0..nz).map(|k| mean[k] * basis[k]).sum::<f64>() / nrm;
        let e = 0.5 * mt * a * a * nrm;
        if q <= 3 {
            smooth += e;
        } else {
            rough += e;
        }
    }
    (smooth, rough, intra)
}

fn bar(a: &Args) {
    let (nx, nz) = (3usize, a.f("nz", 24.0) as usize);
    let periods = a.f("periods", 10.0) as usize;
    let x = lattice(nx, nx, nz, a.f("jit", 0.0), a.f("seed", 1.0) as u64);
    let len = nz as f64 * DX;
    let mut s = setup(x.clone(), elastic_copper(), a.opts());
    // relative jitter of the half-widths (what a solver-side tie-break could do)
    let hj = a.f("hjit", 0.0);
    let mut rng = SplitMix64::new(99);
    for h in s.h.iter_mut() {
        *h *= 1.0 + hj * rng.symmetric();
    }
    // the mode from the nominal lattice positions, so jittered runs have the same field
    let x0 = lattice(nx, nx, nz, 0.0, 0);
    s.v = x0
        .iter()
        .map(|p| [0.0, 0.0, 0.1 * (std::f64::consts::PI * p[2] / len).cos()])
        .collect();
    let cbar = s.materials[0].elastic.bar_wave_speed();
    let period = 2.0 * len / cbar;
    let mut sim = Simulation::new(s).unwrap();
    if a.0.contains_key("dtc") {
        // fixed step as a fraction of the λ-free CFL=1 limit
        let d = a.f("dtc", 0.5) * dt_free(&sim);
        sim.options.dt = Some(d);
        sim.dt = d;
    }
    let e0 = mech(&sim);
    let mut worst: f64 = 0.0;
    let mut line = String::new();
    let sub = 4;
    for k in 1..=periods * sub {
        if let Err(e) = sim.run_until(k as f64 * period / sub as f64) {
            println!("  stopped: {e}");
            break;
        }
        let e = mech(&sim);
        worst = worst.max(((e - e0) / e0).abs());
        if k % sub == 0 {
            let (sm, ro, ia) = bar_split(&sim, nx, nz);
            line += &format!(
                "\n  T{:2} E/E0 {:.4} bal {:+.2e} diss {:.3e} | KE smooth {:.3e} rough {:.3e} intra {:.3e} (of E0) dt {:.3e}",
                k / sub,
                e / e0,
                sim.energies.balance() / e0,
                sim.energies.dissipated / e0,
                sm / e0,
                ro / e0,
                ia / e0,
                sim.dt
            );
        }
    }
    println!(
        "bar {:?}: worst |ΔE|/E0 {:.3} %  balance {:+.3e}  dissipated {:.3e}  steps {}{}",
        a.0,
        100.0 * worst,
        sim.energies.balance() / e0,
        sim.energies.dissipated / e0,
        sim.step,
        if a.b("quiet", false) {
            String::new()
        } else {
            line
        }
    );
}

fn stab(a: &Args) {
    let case = a.s("case", "cube");
    let steps = a.f("steps", 2000.0) as u64;
    let mut opts = a.opts();
    let mut rng = SplitMix64::new(11);
    let (x, v, mat) = match case.as_str() {
        "bar" => {
            let x = lattice(3, 3, 24, a.f("jit", 0.0), 5);
            let len = 24.0 * DX;
            let v = x
                .iter()
                .map(|p| [0.0, 0.0, 0.1 * (std::f64::consts::PI * p[2] / len).cos()])
                .collect();
            (x, v, elastic_copper())
        }
        "cube" => {
            let x = lattice(8, 8, 8, a.f("jit", 0.0), 5);
            let v = x
                .iter()
                .map(|_| {
                    [
                        0.1 * rng.symmetric(),
                        0.1 * rng.symmetric(),
                        0.1 * rng.symmetric(),
                    ]
                })
                .collect();
            (x, v, elastic_copper())
        }
        _ => {
            // slab 10×10×6 on a fixed bottom layer, free top, random small velocities
            let x = lattice(10, 10, 6, a.f("jit", 0.0), 5);
            let v = x
                .iter()
                .map(|_| {
                    [
                        0.1 * rng.symmetric(),
                        0.1 * rng.symmetric(),
                        0.1 * rng.symmetric(),
                    ]
                })
                .collect();
            (x, v, elastic_copper())
        }
    };
    opts.cfl = 1.0;
    let mut s = setup(x, mat, opts);
    s.v = v;
    if case == "slab" {
        s.kind = (0..s.x.len())
            .map(|i| if i < 100 { Kind::Fixed } else { Kind::Free })
            .collect();
    }
    let mut sim = Simulation::new(s).unwrap();
    // one default step first: on exact lattices the coincident faces split at the first
    // step and ℓ drops (chatter), so the limit is measured on the split geometry
    sim.dt = 0.1 * sim.stable_dt(1.0);
    sim.step().unwrap();
    let c = a.f("c", 0.5);
    let lam = a.b("lam", true);
    let base = if lam {
        sim.stable_dt(1.0)
    } else {
        dt_free(&sim)
    };
    let d = c * base;
    sim.options.dt = Some(d);
    sim.dt = d;
    let e0 = mech(&sim);
    let mut emax: f64 = 0.0;
    let mut status = String::from("ok");
    let mut late: f64 = 0.0;
    let mut emin: f64 = f64::INFINITY;
    for st in 0..steps {
        if let Err(e) = sim.step() {
            status = format!("{e}");
            break;
        }
        let e = mech(&sim) / e0;
        emax = emax.max(e);
        if st >= steps / 2 {
            late = late.max(e);
        }
        emin = emin.min(e);
    }
    let lam_max = sim.stable_dt(1.0);
    println!(
        "stab {case} lam={lam} C={c:.3} dt={d:.3e} (λ-free limit {:.3e}, λ limit {:.3e}): steps {} max E/E0 {emax:.3e} min {emin:.3e} late-half max {late:.3e} final {:.3e} growth final/min {:.2e} {status}",
        dt_free(&sim),
        lam_max,
        sim.step,
        mech(&sim) / e0,
        mech(&sim) / e0 / emin
    );
}

fn comp(a: &Args) {
    let m = 6usize;
    let x = lattice(m, m, m, a.f("jit", 0.0), 3);
    let n = x.len();
    let len = m as f64 * DX;
    let rate = 2.0e4;
    let v0 = rate * len;
    let mut mat = Material::copper_seed();
    mat.damage = None;
    let jc = mat.strength.clone();
    let mut s = setup(x.clone(), mat, a.opts());
    let mut groups: Vec<VelocityBc> = Vec::new();
    s.kind = (0..n)
        .map(|i| {
            let (ia, ib, ic) = (i % m, (i / m) % m, i / (m * m));
            let mask = [ia == 0, ib == 0, ic == 0 || ic == m - 1];
            let mut vel = [0.0; 3];
            if ic == m - 1 {
                vel[2] = -v0;
            }
            if !mask.iter().any(|&t| t) {
                return Kind::Free;
            }
            let bc = VelocityBc {
                mask,
                velocity: vel,
            };
            let g = groups.iter().position(|q| *q == bc).unwrap_or_else(|| {
                groups.push(bc);
                groups.len() - 1
            });
            Kind::Prescribed(g as u16)
        })
        .collect();
    s.groups = groups;
    s.v = x
        .iter()
        .map(|p| [0.5 * rate * p[0], 0.5 * rate * p[1], -rate * p[2]])
        .collect();
    let mut sim = Simulation::new(s).unwrap();
    let every = a.f("every", 200.0) as u64;
    let t_end = 0.5 / rate * 1.04;
    let mut worst: f64 = 0.0;
    let mut next = 0.02;
    let cp = sim.materials[0].elastic.p_wave_speed();
    let lab = |i: usize| (i % m, (i / m) % m, i / (m * m));
    println!("step   time(us)  mean_ep  sz_mean   JC(ep)   err%   max|v-v_hom|(i,jk) max|v|  E_bal/ext  dt");
    while sim.time < t_end {
        let r = sim.step();
        let p = &sim.particles;
        let (mut sz, mut ep) = (0.0, 0.0);
        for i in 0..n {
            sz += -p.stress(i)[2] + p.stress(i)[0];
            ep += p.eps_p[i];
        }
        let (sz, ep) = (sz / n as f64, ep / n as f64);
        let want = jc.a + jc.b * ep.powf(jc.n);
        let err = (sz - want) / want;
        if ep >= next && ep <= 0.5 {
            worst = worst.max(err.abs());
            next += 0.04;
        }
        // deviation from the homogeneous field, using the current positions
        // (platen at z_top: v_z = −ε̇_true·z with the current height)
        let top: f64 = (0..n)
            .filter(|&i| lab(i).2 == m - 1)
            .map(|i| p.x[i][2])
            .sum::<f64>()
            / (m * m) as f64;
        let erate = v0 / top; // true axial rate about the bottom roller plane z≈0.5dx
        let (mut dev, mut di, mut vmax) = (0.0, 0, 0.0f64);
        for i in 0..n {
            let h = [
                0.5 * erate * p.x[i][0],
                0.5 * erate * p.x[i][1],
                -erate * p.x[i][2],
            ];
            let d = ((p.v[i][0] - h[0]).powi(2)
                + (p.v[i][1] - h[1]).powi(2)
                + (p.v[i][2] - h[2]).powi(2))
            .sqrt();
            if d > dev {
                dev = d;
                di = i;
            }
            vmax = vmax.max((p.v[i][0].powi(2) + p.v[i][1].powi(2) + p.v[i][2].powi(2)).sqrt());
        }
        let e = sim.energies;
        if sim.step % every == 0 || r.is_err() {
            println!(
                "{:5} {:8.3} {:7.4} {:9.4e} {:9.4e} {:+6.2} {:8.3}({:?}) {:7.3} {:+.2e} {:.2e}",
                sim.step,
                sim.time * 1e6,
                ep,
                sz,
                want,
                100.0 * err,
                dev,
                lab(di),
                vmax,
                e.balance() / e.external_work.max(1e-300),
                sim.dt
            );
        }
        if let Err(e) = r {
            println!("STOP: {e}  (c_p {cp:.0})");
            let i = match e {
                fvpm_core::solver::SolverError::TooFast { particle, .. } => particle,
                fvpm_core::solver::SolverError::NonFinite { particle, .. } => particle,
                fvpm_core::solver::SolverError::Isolated { particle, .. } => particle,
                _ => 0,
            };
            let g = sim.geometry();
            println!(
                "particle {i} lattice {:?} x/dx {:?} v {:?} eps_p {:.3} V/dx3 {:.3} exposed {:.3e} rho/rho0 {:.4}",
                lab(i),
                p.x[i].map(|c| c / DX),
                p.v[i],
                p.eps_p[i],
                g.volume[i] / DX.powi(3),
                g.exposed_area[i],
                p.rho[i] / sim.materials[0].elastic.density
            );
            // geometry health over the cube: volumes ratio, exposed inner particles
            let mut worst_r: (f64, usize) = (1.0, 0);
            for j in 0..n {
                let r = g.volume[j] * p.rho[j] / p.mass[j];
                if (r - 1.0).abs() > (worst_r.0 - 1.0).abs() {
                    worst_r = (r, j);
                }
            }
            println!("worst V_geo ρ/m = {:.3} at {:?}", worst_r.0, lab(worst_r.1));
            break;
        }
    }
    println!(
        "comp {:?}: worst stress error up to ε_p = 0.5 (test sampling) {:.3} %  steps {}",
        a.0,
        100.0 * worst,
        sim.step
    );
}

fn checker(a: &Args) {
    let x = lattice(8, 8, 8, 0.0, 0);
    let mut s = setup(x.clone(), elastic_copper(), a.opts());
    s.v = (0..x.len())
        .map(|i| {
            let (p, q, r) = (i % 8, (i / 8) % 8, i / 64);
            [0.0, 0.0, if (p + q + r) % 2 == 0 { 0.1 } else { -0.1 }]
        })
        .collect();
    let mut sim = Simulation::new(s).unwrap();
    let e0 = mech(&sim);
    for _ in 0..60 {
        sim.step().unwrap();
    }
    println!(
        "checker {:?}: E/E0 after 60 steps {:.4}",
        a.0,
        mech(&sim) / e0
    );
}

fn column(a: &Args) {
    let (nx, nz) = (3usize, 80usize);
    let x = lattice(nx, nx, nz, 0.0, 0);
    let n = x.len();
    let mut s = setup(x, Material::copper_seed(), a.opts());
    s.groups = vec![
        VelocityBc {
            mask: [true, true, false],
            velocity: [0.0; 3],
        },
        VelocityBc::all([0.0, 0.0, 1.0]),
    ];
    s.kind = (0..n)
        .map(|i| {
            if i < nx * nx {
                Kind::Prescribed(1)
            } else {
                Kind::Prescribed(0)
            }
        })
        .collect();
    let cp = s.materials[0].elastic.p_wave_speed();
    let rho = s.materials[0].elastic.density;
    let mut sim = Simulation::new(s).unwrap();
    let front = |sim: &Simulation| {
        let lay = nx * nx;
        let mean = |k: usize| {
            let (mut v, mut z) = (0.0, 0.0);
            for i in k * lay..(k + 1) * lay {
                v += sim.particles.v[i][2];
                z += sim.particles.x[i][2];
            }
            (v / lay as f64, z / lay as f64)
        };
        for k in (1..nz).rev() {
            let (v1, z1) = mean(k);
            let (v0, z0) = mean(k - 1);
            if v1 < 0.5 && v0 >= 0.5 {
                return z0 + (0.5 - v0) / (v1 - v0) * (z1 - z0);
            }
        }
        f64::NAN
    };
    let (t1, t2) = (20.0 * DX / cp, 60.0 * DX / cp);
    sim.run_until(t1).unwrap();
    let z1 = front(&sim);
    sim.run_until(t2).unwrap();
    let z2 = front(&sim);
    let speed = (z2 - z1) / (t2 - t1);
    let szz = -sim.particles.stress(10 * nx * nx + 1)[2];
    println!(
        "column {:?}: front speed error {:+.3} %  σ_zz/(ρ c_p v) {:.4}",
        a.0,
        100.0 * (speed - cp) / cp,
        szz / (rho * cp)
    );
}

/// λ_i = max(1, ‖V_i M_i⁻ᵀ‖∞) and ℓ_i per particle, recomputed from the public geometry.
fn lam_of(sim: &Simulation) -> Vec<(f64, f64)> {
    let (nb, geo, p) = (sim.neighbours(), sim.geometry(), &sim.particles);
    (0..p.len())
        .map(|i| {
            let mut m = [[0.0; 3]; 3];
            let mut sb = 0.0;
            for e in nb.row(i) {
                let j = nb.index[e] as usize;
                let b = geo.beta(nb, e);
                sb += (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
                for a in 0..3 {
                    for c in 0..3 {
                        m[a][c] += 0.5 * (p.x[j][a] - p.x[i][a]) * b[c];
                    }
                }
            }
            let bb = geo.boundary[i];
            sb += (bb[0] * bb[0] + bb[1] * bb[1] + bb[2] * bb[2]).sqrt();
            let ell = 2.0 * geo.volume[i] / sb;
            let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
            let cof = |r: usize, c: usize| {
                let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
                let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
                m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]
            };
            // M⁻ᵀ = cof(M)/det
            let mut lam: f64 = 1.0;
            for r in 0..3 {
                let row: f64 = (0..3)
                    .map(|c| (geo.volume[i] * cof(r, c) / det).abs())
                    .sum();
                lam = lam.max(row);
            }
            (lam, ell / DX)
        })
        .collect()
}

fn lam(a: &Args) {
    for (name, nx, ny, nz) in [
        ("bar", 3, 3, 24),
        ("cube", 8, 8, 8),
        ("slab", 10, 10, 6),
        ("comp", 6, 6, 6),
    ] {
        let x = lattice(nx, ny, nz, a.f("jit", 0.0), 5);
        let s = setup(x, elastic_copper(), a.opts());
        let sim = Simulation::new(s).unwrap();
        let l = lam_of(&sim);
        let mut hist: std::collections::BTreeMap<String, usize> = Default::default();
        for (lm, ell) in &l {
            *hist.entry(format!("λ {lm:.3} ℓ/dx {ell:.3}")).or_default() += 1;
        }
        let cp = sim.materials[0].elastic.p_wave_speed();
        println!(
            "{name}: stable_dt(1)·c_p/dx = {:.4}, λ-free = {:.4}",
            sim.stable_dt(1.0) * cp / DX,
            dt_free(&sim) * cp / DX
        );
        for (k, c) in hist {
            println!("   {c:4} × {k}");
        }
    }
}

fn dttrace(a: &Args) {
    let x = lattice(3, 3, 24, a.f("jit", 0.0), 1);
    let len = 24.0 * DX;
    let mut s = setup(x.clone(), elastic_copper(), a.opts());
    s.v = x
        .iter()
        .map(|p| [0.0, 0.0, 0.1 * (std::f64::consts::PI * p[2] / len).cos()])
        .collect();
    let mut sim = Simulation::new(s).unwrap();
    let cp = sim.materials[0].elastic.p_wave_speed();
    for st in 0..a.f("steps", 20.0) as usize {
        let l = lam_of(&sim);
        let (mut lmax, mut imax) = (0.0, 0);
        for (i, (lm, _)) in l.iter().enumerate() {
            if *lm > lmax {
                lmax = *lm;
                imax = i;
            }
        }
        let p = &sim.particles;
        let nbeta = (0..p.len())
            .map(|i| {
                sim.neighbours()
                    .row(i)
                    .filter(|&e| {
                        sim.geometry()
                            .beta(sim.neighbours(), e)
                            .iter()
                            .any(|&b| b != 0.0)
                    })
                    .count()
            })
            .sum::<usize>();
        println!("step {st} dt·c_p/dx {:.4} λ-free {:.4} max λ {lmax:.3} at {imax} ({:?}) pairs with β≠0 {nbeta}", sim.dt * cp / DX, dt_free(&sim) * cp / DX, [imax % 3, (imax / 3) % 3, imax / 9]);
        sim.step().unwrap();
    }
}

fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let mode = argv.first().cloned().unwrap_or_else(|| "bar".into());
    let args = Args(
        argv.iter()
            .skip(1)
            .filter_map(|s| {
                s.split_once('=')
                    .map(|(k, v)| (k.to_string(), v.to_string()))
            })
            .collect(),
    );
    match mode.as_str() {
        "bar" => bar(&args),
        "stab" => stab(&args),
        "comp" => comp(&args),
        "checker" => checker(&args),
        "column" => column(&args),
        "lam" => lam(&args),
        "dttrace" => dttrace(&args),
        m => eprintln!("unknown mode {m}"),
    }
}
