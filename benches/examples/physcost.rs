//! What the optional physics costs, on and off: one full `Simulation::step` of the seed
//! scratch (full model, the sphere pressed in and sliding) with each option switched on alone,
//! all of them on, and all off; then the stress-update kernel (S4) alone, where the thermal
//! softening can be timed at a prescribed temperature (in the full step it is reached only
//! through the heating of the plastic work, T1).
//!
//! `cargo run --release -p fvpm-benches --example physcost [rounds] [steps] [key=value …]`
//! (defaults 7 rounds of 8 steps; the overrides go to `cases/scratch.toml`, run from the
//! workspace root). Warm-up: the case's descent to `indenter.depth` and 40 steps of slide,
//! with everything off. Each round then runs every
//! variant from a clone of that same state, in an order rotated from round to round, so a
//! change of machine load hits all variants alike; the table gives per variant the median
//! over the rounds of µs per particle-step and the median of the per-round ratios to
//! "all off".
//!
//! Variants: strain rate C = 0.025 (ε̇₀ = 1 /s), friction μ = 0.3, damage accumulation (seed
//! D1…D5, deletion off), adiabatic heating (c = 385 J/(kg K), β = 0.9), all four on; "off"
//! is C = 0, μ = 0, no damage model, no deletion, no heating.

#![allow(clippy::field_reassign_with_default)] // exploratory study tool

use std::time::Instant;

use fvpm_core::case;
use fvpm_core::contact::Tool;
use fvpm_core::material::{self, Heating, Material};
use fvpm_core::run::Run;
use fvpm_core::solver::Simulation;
use rayon::prelude::*;

#[derive(Clone, Copy)]
struct Options {
    rate: bool,
    friction: bool,
    damage: bool,
    heating: bool,
}

const OFF: Options = Options {
    rate: false,
    friction: false,
    damage: false,
    heating: false,
};

const VARIANTS: [(&str, Options); 6] = [
    ("all off", OFF),
    ("strain rate C = 0.025", Options { rate: true, ..OFF }),
    (
        "friction mu = 0.3",
        Options {
            friction: true,
            ..OFF
        },
    ),
    (
        "damage, no deletion",
        Options {
            damage: true,
            ..OFF
        },
    ),
    (
        "heating c = 385, beta = 0.9",
        Options {
            heating: true,
            ..OFF
        },
    ),
    (
        "all on",
        Options {
            rate: true,
            friction: true,
            damage: true,
            heating: true,
        },
    ),
];

/// The strain-rate coefficient and reference rate of the "on" variants.
const C_ON: f64 = 0.025;
const EPS_DOT_0: f64 = 1.0;
const MU_ON: f64 = 0.3;
/// Temperature of the thermal variant of the kernel table (K): T* = 0.29 for the seed copper.
const T_HOT: f64 = 600.0;

fn configure(sim: &mut Simulation, o: Options) {
    let m = &mut sim.materials[0];
    m.strength.c = if o.rate { C_ON } else { 0.0 };
    m.strength.eps_dot_0 = EPS_DOT_0;
    m.damage = if o.damage {
        Material::copper_seed().damage
    } else {
        None
    };
    m.heating = o.heating.then_some(Heating {
        specific_heat: 385.0,
        taylor_quinney: 0.9,
    });
    sim.options.damage_deletion = false;
    for t in sim.tools.iter_mut() {
        if let Tool::Sphere(s) = t {
            s.friction = if o.friction { MU_ON } else { 0.0 };
        }
    }
}

/// CPU time of this process so far (s): the sum over its threads of the run time in
/// `/proc/self/task/*/schedstat` (ns resolution; on a shared machine it is steadier than
/// the wall time).
fn cpu_seconds() -> f64 {
    let mut ns = 0u64;
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for t in tasks.flatten() {
            if let Ok(text) = std::fs::read_to_string(t.path().join("schedstat")) {
                ns += text
                    .split_whitespace()
                    .next()
                    .and_then(|v| v.parse::<u64>().ok())
                    .unwrap_or(0);
            }
        }
    }
    ns as f64 * 1e-9
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// Runs `rounds` rounds of `f(variant)` (which returns the wall and the CPU time per unit)
/// over the variants in a rotated order; returns, per variant and per clock, (median of the
/// values, median of the per-round ratios to variant 0).
fn interleaved(
    n_var: usize,
    rounds: usize,
    mut f: impl FnMut(usize) -> [f64; 2],
) -> Vec<[(f64, f64); 2]> {
    let mut val = vec![Vec::new(); n_var];
    for r in 0..rounds {
        for k in 0..n_var {
            let v = (k + r) % n_var;
            val[v].push(f(v));
        }
    }
    (0..n_var)
        .map(|v| {
            std::array::from_fn(|c| {
                let mut x: Vec<f64> = val[v].iter().map(|t| t[c]).collect();
                let mut ratio: Vec<f64> =
                    (0..rounds).map(|r| val[v][r][c] / val[0][r][c]).collect();
                (median(&mut x), median(&mut ratio))
            })
        })
        .collect()
}

/// Wall and CPU time of `f` (s).
fn timed(f: impl FnOnce()) -> [f64; 2] {
    let (w, c) = (Instant::now(), cpu_seconds());
    f();
    [w.elapsed().as_secs_f64(), cpu_seconds() - c]
}

/// The S4 kernel of `Simulation::update_stress` on every active particle: objective trial,
/// radial return at `temperature`, and on plastic steps the damage increment
/// ([`Material::step_damage`]), in parallel like the solver. With `eager_triaxiality` the
/// triaxiality is formed before asking for the failure strain, as the solver did before
/// `step_damage` (the von Mises stress of every plastic particle, damage model or not).
/// Returns a checksum so that nothing is optimised away.
#[allow(clippy::too_many_arguments)]
fn stress_kernel(
    m: &Material,
    s: &[material::Sym6],
    eps_p: &[f64],
    pressure: &[f64],
    l: &[material::Mat3],
    dt: f64,
    temperature: f64,
    eager_triaxiality: bool,
) -> f64 {
    let g = m.elastic.shear_modulus();
    (0..s.len())
        .into_par_iter()
        .map(|i| {
            let trial = material::hughes_winget_update(&s[i], &l[i], dt, g);
            let r = m.radial_return(&trial, eps_p[i], dt, temperature);
            let rate = r.delta_eps_p / dt;
            let d = if r.delta_eps_p <= 0.0 {
                None
            } else if eager_triaxiality {
                let sigma_star =
                    material::triaxiality(pressure[i], material::von_mises(&r.deviator));
                m.failure_strain(sigma_star, rate, temperature)
                    .map(|ef| material::damage_increment(r.delta_eps_p, ef))
            } else {
                m.step_damage(pressure[i], &r.deviator, r.delta_eps_p, rate, temperature)
            };
            r.delta_eps_p + d.unwrap_or(0.0)
        })
        .sum()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rounds: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(7);
    let steps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8);
    let overrides: Vec<String> = args.iter().skip(2).cloned().collect();
    let lc = case::load(std::path::Path::new("cases/scratch.toml"), &overrides)
        .expect("cases/scratch.toml loads (run from the workspace root)");
    let mut run = Run::from_recipe(&lc.case).expect("the scratch scene builds");
    configure(&mut run.sim, OFF);
    let descent = (lc.case.indenter.descent_time() / run.sim.dt).ceil() as usize;
    let t = Instant::now();
    for _ in 0..descent + 40 {
        run.step().expect("the warm-up steps");
    }
    let base = run.sim.clone();
    let n_active = base.particles.active.iter().filter(|&&a| a).count();
    let sphere = match &base.tools[0] {
        Tool::Sphere(s) => s.clone(),
        Tool::Plane(_) => unreachable!("the scratch tool is a sphere"),
    };
    let near = (0..base.particles.len())
        .filter(|&i| {
            let d: f64 = (0..3)
                .map(|a| (base.particles.x[i][a] - sphere.centre[a]).powi(2))
                .sum::<f64>()
                .sqrt();
            base.particles.active[i]
                && base.geometry().exposed_area[i] > 0.0
                && d < sphere.radius + base.particles.h[i]
        })
        .count();
    println!(
        "physcost: {} active particles, warm-up {} steps in {:.1} s (t = {:.3e} s, sphere at x = {:.1} um), \
         L = {:.1} N, F = {:.2} N, {near} exposed particles within R + h of the sphere centre (in contact), {} rayon threads",
        n_active,
        base.step,
        t.elapsed().as_secs_f64(),
        base.time,
        1e6 * sphere.centre[0],
        run.indenter_loads().unwrap().loads(&run.sim)[0],
        run.indenter_loads().unwrap().loads(&run.sim)[1],
        rayon::current_num_threads()
    );

    // 1. Full steps.
    let mut plastic = vec![0usize; VARIANTS.len()];
    let step_table = interleaved(VARIANTS.len(), rounds, |v| {
        let mut sim = base.clone();
        configure(&mut sim, VARIANTS[v].1);
        let t = timed(|| {
            for _ in 0..steps {
                sim.step().expect("the timed steps");
            }
        });
        plastic[v] = sim.particles.eps_dot_p.iter().filter(|&&e| e > 0.0).count();
        t.map(|x| 1e6 * x / (steps * n_active) as f64)
    });
    println!(
        "\nfull step, {rounds} rounds x {steps} steps per variant (median):\n\
         | variant | wall us per particle-step | ratio | CPU us per particle-step | ratio | plastic particles at the end |\n\
         |---|---:|---:|---:|---:|---:|"
    );
    for (k, (name, _)) in VARIANTS.iter().enumerate() {
        let [(w, rw), (c, rc)] = step_table[k];
        println!(
            "| {name} | {w:.3} | {rw:.3} | {c:.3} | {rc:.3} | {} |",
            plastic[k]
        );
    }
    let step_cpu_us = step_table[0][1].0;

    // 2. The stress-update kernel alone, on the state of one step from the base state: the
    // deviators and plastic strains before the step, the velocity gradients of the step.
    let mut after = base.clone();
    after.step().expect("one step");
    let p = &base.particles;
    let idx: Vec<usize> = (0..p.len()).filter(|&i| p.active[i]).collect();
    let s: Vec<_> = idx.iter().map(|&i| p.s[i]).collect();
    let ep: Vec<_> = idx.iter().map(|&i| p.eps_p[i]).collect();
    let pr: Vec<_> = idx.iter().map(|&i| p.pressure[i]).collect();
    let l: Vec<_> = idx.iter().map(|&i| after.velocity_gradient[i]).collect();
    let dt = base.dt;
    // the solver's temperature without heating: T_room, where T* = 0 and no powf is taken
    let t_off = base.materials[0].strength.t_room;
    let mut kernels: Vec<(&str, Material, f64, bool)> = Vec::new();
    let mut off = base.materials[0];
    off.strength.c = 0.0;
    off.damage = None;
    let mut rate = off;
    rate.strength.c = C_ON;
    let mut dmg = off;
    dmg.damage = Material::copper_seed().damage;
    let mut all = rate;
    all.damage = dmg.damage;
    kernels.push(("all off (T = T_room as in the solver)", off, t_off, false));
    kernels.push((
        "all off, triaxiality formed anyway (the solver before)",
        off,
        t_off,
        true,
    ));
    kernels.push(("strain rate C = 0.025", rate, t_off, false));
    kernels.push(("thermal, T = 600 K (T* = 0.29)", off, T_HOT, false));
    kernels.push(("damage", dmg, t_off, false));
    kernels.push(("rate + thermal + damage", all, T_HOT, false));
    let reps = 20;
    let mut sink = 0.0;
    let plastic_now = (0..idx.len())
        .filter(|&k| {
            off.radial_return(
                &material::hughes_winget_update(&s[k], &l[k], dt, off.elastic.shear_modulus()),
                ep[k],
                dt,
                t_off,
            )
            .plastic
        })
        .count();
    let kernel_table = interleaved(kernels.len(), rounds * 3, |v| {
        let (_, m, temp, eager) = kernels[v];
        let t = timed(|| {
            for _ in 0..reps {
                sink += stress_kernel(&m, &s, &ep, &pr, &l, dt, temp, eager);
            }
        });
        t.map(|x| 1e9 * x / (reps * idx.len()) as f64)
    });
    println!(
        "\nS4 kernel alone (objective trial + radial return + damage, rayon over the particles), {} rounds x {reps} sweeps \
         of {} particles ({plastic_now} plastic in that step), median (checksum {sink:.3e}):\n\
         | variant | CPU ns per particle | ratio to all off | extra, % of the CPU time of an all-off step | return iterations per plastic particle (plastic particles with <= 5 / 6-20 / 21-199 / 200 = the cap) |\n\
         |---|---:|---:|---:|---:|",
        rounds * 3,
        idx.len()
    );
    for (k, (name, m, temp, _)) in kernels.iter().enumerate() {
        let (ns, ratio) = kernel_table[k][1];
        let extra = 100.0 * (ns - kernel_table[0][1].0) * 1e-3 / step_cpu_us;
        let (mut plastic, mut iterations) = (0u64, 0u64);
        let mut hist = [0u64; 4];
        for i in 0..idx.len() {
            let trial = material::hughes_winget_update(&s[i], &l[i], dt, m.elastic.shear_modulus());
            let r = m.radial_return(&trial, ep[i], dt, *temp);
            if r.plastic {
                plastic += 1;
                iterations += u64::from(r.iterations);
                hist[match r.iterations {
                    0..=5 => 0,
                    6..=20 => 1,
                    21..=199 => 2,
                    _ => 3,
                }] += 1;
            }
        }
        let per = iterations as f64 / plastic.max(1) as f64;
        println!(
            "| {name} | {ns:.1} | {ratio:.3} | {extra:+.2} | {per:.2} ({} / {} / {} / {}) |",
            hist[0], hist[1], hist[2], hist[3]
        );
    }
}
