//! A Taylor case file run to its end time and measured as `fvpm_core::taylor` defines it
//! (length = highest centre + Δx/2, radius = outermost centre of the layer on the wall +
//! its initial distance to the bar's surface): the ladders of `docs/validation.md`.
//!
//! `cargo run --release -p fvpm-benches --example taylor_case -- FILE R0 [key=value ...]`
//! with R0 the bar's initial radius (m) and the keys as `fvpm run --set` takes them, e.g.
//! `body[0].spacing=0.8e-3 body[0].cylinder.length=32.8e-3 body[0].h_over_dx=1.0`.
//! Prints particles, steps, wall time, L, R, the largest plastic strain and temperature,
//! the energy-balance error and the deleted particles.

use std::path::Path;
use std::time::Instant;

use fvpm_core::taylor;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: taylor_case FILE R0 [key=value ...]");
        std::process::exit(2);
    }
    let r0: f64 = match args[1].parse() {
        Ok(v) => v,
        Err(_) => {
            eprintln!("R0 must be a number (m), not {}", args[1]);
            std::process::exit(2);
        }
    };
    let overrides: Vec<String> = args[2..].to_vec();
    let (mut run, end_time, file) =
        match fvpm_benches::general_run(Path::new(&args[0]), &overrides, "a Taylor bar") {
            Ok(r) => r,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(2);
            }
        };
    let dx = run.scene.bodies[0].spacing.unwrap_or(f64::NAN);
    let wall: Vec<usize> = (0..run.sim.particles.len())
        .filter(|&i| run.sim.particles.x[i][2].abs() < 0.25 * dx)
        .collect();
    let rim = taylor::rim_offset(&run.sim.particles.x, &wall, r0);
    let x0 = run.sim.particles.x.clone();
    let start = Instant::now();
    let failure = run.run_until(end_time).err();
    let p = &run.sim.particles;
    let (length, radius, _) = taylor::bar_shape(&p.x, &p.active, &wall, dx, rim);
    // the wall layer's outermost radii, to tell a foot from one extruded particle
    let mut radii: Vec<f64> = wall
        .iter()
        .filter(|&&i| p.active[i])
        .map(|&i| p.x[i][0].hypot(p.x[i][1]))
        .collect();
    radii.sort_by(|a, b| b.total_cmp(a));
    let outer: Vec<String> = radii
        .iter()
        .take(8)
        .map(|r| format!("{:.3}", r * 1e3))
        .collect();
    println!(
        "wall layer: {} particles, outermost centres (mm) {}; rim offset {:.3} mm",
        radii.len(),
        outer.join(" "),
        rim * 1e3
    );
    // the outermost centre in each of 16 sectors of angle (the boxes are axis-aligned, so
    // the foot may spread unevenly between the lattice's axes and diagonals)
    let sector = |i: usize, q: &[[f64; 3]]| {
        let a = q[i][1].atan2(q[i][0]).rem_euclid(std::f64::consts::TAU);
        ((a / std::f64::consts::TAU * 16.0) as usize).min(15)
    };
    let mut out0 = [0.0f64; 16];
    for &i in &wall {
        let s = sector(i, &x0);
        out0[s] = out0[s].max(x0[i][0].hypot(x0[i][1]));
    }
    let mut out1 = [0.0f64; 16];
    for &i in wall.iter().filter(|&&i| p.active[i]) {
        let s = sector(i, &p.x);
        out1[s] = out1[s].max(p.x[i][0].hypot(p.x[i][1]));
    }
    let show = |v: &[f64; 16]| {
        v.iter()
            .map(|r| format!("{:.3}", r * 1e3))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mean = |v: &[f64; 16]| v.iter().sum::<f64>() / 16.0;
    println!(
        "sectors of 22.5° from +x, outermost centre at t = 0 (mm): {} (mean {:.3})",
        show(&out0),
        mean(&out0) * 1e3
    );
    println!(
        "the same at the end (mm): {} (mean {:.3}; mean + R0 − mean at t = 0: {:.3})",
        show(&out1),
        mean(&out1) * 1e3,
        (mean(&out1) + r0 - mean(&out0)) * 1e3
    );
    // the foot by initial layer (k = z⁰/Δx): its outermost centre and mean height at the
    // end, to tell a foot that spreads as a whole from a skirt of the wall layer alone
    let by_layer: Vec<String> = (0..6)
        .map(|k| {
            let (mut r, mut z, mut n) = (0.0f64, 0.0, 0usize);
            for i in (0..p.len()).filter(|&i| p.active[i]) {
                if (x0[i][2] / dx).round() as i64 == k {
                    r = r.max(p.x[i][0].hypot(p.x[i][1]));
                    z += p.x[i][2];
                    n += 1;
                }
            }
            format!("{k}: {:.3} at z {:.3}", r * 1e3, z / n.max(1) as f64 * 1e3)
        })
        .collect();
    println!(
        "outermost centre by initial layer (mm): {}",
        by_layer.join("; ")
    );
    println!(
        "{file} {}: {} particles, {} steps, {:.1} s: L = {:.3} mm, R = {:.3} mm, max eps_p {:.2}, max T {:.0} K, books {:.2e}, {} deleted{}",
        overrides.join(" "),
        p.len(),
        run.sim.step,
        start.elapsed().as_secs_f64(),
        length * 1e3,
        radius * 1e3,
        p.eps_p.iter().cloned().fold(0.0, f64::max),
        p.temperature.iter().cloned().fold(0.0, f64::max),
        run.sim.energies.relative_error(),
        run.sim.removed.count,
        failure.map(|e| format!(", stopped: {e}")).unwrap_or_default()
    );
}
