//! Taylor impact resolution ladder (issue 3, test 4): the Wilkins–Guinan copper bar
//! (L0 = 32.4 mm, R0 = 3.2 mm, 227 m/s, frictionless rigid wall, 80 µs), see
//! `fvpm_core::taylor` for the wall and the measures.
//!
//! `cargo run --release -p fvpm-benches --example taylor -- [per_radius ...] [key=value ...]`
//! (default ladder 3.2 4 5 6). Keys: `h_stretch=0|1` (box half-widths follow the stretch),
//! `end=<s>` (end time), `every=<s>` (progress interval), `gi=<k>` (geometry interval), `h=<h/Δx>` (box half-width
//! over spacing, default 0.75), `mv=1` (forces on the material volume m/ρ,
//! `SolverOptions::material_volume`), `mirror=1` (the wall as the bar's mirror image instead of
//! a roller layer), `plane=1` (the wall as a solver symmetry plane, S6), `axes=1` (per-axis box
//! half-widths that follow the stretch, `SolverOptions::h_per_axis`; implies `h_stretch=1`).
//! Prints one row per resolution: Δx, particles, steps, wall time, final radius and length,
//! their errors against 7.1 mm and 21.45 mm, the energy-balance error, deleted particles,
//! and the error that stopped the run, if any.

use fvpm_core::taylor::{
    TaylorBar, TaylorParams, Wall, END_TIME, REFERENCE_LENGTH, REFERENCE_RADIUS,
};
use std::time::Instant;

fn main() {
    let mut ladder: Vec<f64> = Vec::new();
    let mut params = TaylorParams::default();
    let mut end = END_TIME;
    let mut every = 10e-6;
    for a in std::env::args().skip(1) {
        if let Some((k, v)) = a.split_once('=') {
            let val: f64 = match v.parse() {
                Ok(x) => x,
                Err(_) => {
                    eprintln!("bad value in {a}");
                    std::process::exit(2);
                }
            };
            match k {
                "h_stretch" => params.options.h_follows_stretch = val != 0.0,
                "end" => end = val,
                "every" => every = val,
                "gi" => params.options.geometry_interval = val as u32,
                "h" => params.h_over_dx = val,
                "mv" => params.options.material_volume = val != 0.0,
                "mirror" => {
                    params.wall = if val != 0.0 {
                        Wall::MirrorImage
                    } else {
                        Wall::Rollers
                    }
                }
                "plane" => {
                    if val != 0.0 {
                        params.wall = Wall::Plane
                    }
                }
                "axes" => {
                    params.options.h_per_axis = val != 0.0;
                    if val != 0.0 {
                        params.options.h_follows_stretch = true;
                    }
                }
                _ => {
                    eprintln!("unknown key {k}");
                    std::process::exit(2);
                }
            }
        } else if let Ok(x) = a.parse() {
            ladder.push(x);
        } else {
            eprintln!("bad argument {a}");
            std::process::exit(2);
        }
    }
    if ladder.is_empty() {
        ladder = vec![3.2, 4.0, 5.0, 6.0];
    }
    let mut rows = Vec::new();
    for &per in &ladder {
        params.per_radius = per;
        let t0 = Instant::now();
        let mut bar = match TaylorBar::new(&params) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("per_radius {per}: {e}");
                continue;
            }
        };
        let n = bar.sim.particles.len();
        println!(
            "per_radius {per}: dx {:.4} mm, {n} particles, {} wall-layer, area error {:+.2} %, rim offset {:.3} mm, dt0 {:.3e} s",
            bar.dx * 1e3,
            bar.wall_layer.len(),
            100.0 * bar.area_error,
            bar.rim_offset * 1e3,
            bar.sim.dt
        );
        let mut stop = String::new();
        let mut t_next = every;
        while bar.sim.time < end * (1.0 - 1e-12) {
            let target = t_next.min(end);
            if let Err(e) = bar.sim.run_until(target) {
                stop = e.to_string();
                break;
            }
            let s = bar.shape();
            println!(
                "  t {:6.1} us  steps {:7}  L {:.3} mm  R {:.3} mm  R_max {:.3} mm  opened {} free area x{:.2}  KE {:.3e} J  balance {:.2e}  dt {:.2e}  {:.0} s",
                bar.sim.time * 1e6,
                bar.sim.step,
                s.length * 1e3,
                s.radius * 1e3,
                s.max_radius * 1e3,
                s.opened,
                s.free_area / bar.initial_free_area,
                bar.sim.energies.kinetic,
                bar.sim.energies.relative_error(),
                bar.sim.dt,
                t0.elapsed().as_secs_f64()
            );
            t_next += every;
        }
        {
            // the impact face's outline: initial angle and final radius of its outer ring
            let p = &bar.sim.particles;
            let mut rim: Vec<(f64, f64, f64)> = bar
                .wall_layer
                .iter()
                .map(|&i| {
                    let r = p.x[i][0].hypot(p.x[i][1]);
                    (r, p.x[i][1].atan2(p.x[i][0]).to_degrees(), 0.0)
                })
                .collect();
            rim.sort_by(|a, b| b.0.total_cmp(&a.0));
            let line: Vec<String> = rim
                .iter()
                .take(16)
                .map(|(r, a, _)| format!("{:.2}@{:.0}", (r + bar.rim_offset) * 1e3, a))
                .collect();
            println!("  outer face particles (mm @ deg): {}", line.join(" "));
        }
        if !stop.is_empty() {
            println!("  stopped at t = {:.2} us: {stop}", bar.sim.time * 1e6);
        }
        let s = bar.shape();
        rows.push((
            per,
            bar.dx,
            n,
            bar.sim.step,
            t0.elapsed().as_secs_f64(),
            s,
            bar.sim.energies.relative_error(),
            bar.sim.removed.count,
            bar.sim.time,
            stop,
        ));
    }
    println!();
    println!("| per R0 | Δx (mm) | particles | steps | wall (s) | t reached (µs) | R_f (mm) | R err | L_f (mm) | L err | energy balance | deleted | stop |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    for (per, dx, n, steps, wall, s, eb, del, t, stop) in rows {
        println!(
            "| {per} | {:.3} | {n} | {steps} | {wall:.1} | {:.1} | {:.3} | {:+.1} % | {:.3} | {:+.1} % | {:.2e} | {del} | {} |",
            dx * 1e3,
            t * 1e6,
            s.radius * 1e3,
            100.0 * (s.radius / REFERENCE_RADIUS - 1.0),
            s.length * 1e3,
            100.0 * (s.length / REFERENCE_LENGTH - 1.0),
            eb,
            if stop.is_empty() { "—" } else { &stop }
        );
    }
}
