//! Hertz check: an elastic half-space indented slowly by the rigid sphere; prints F against
//! (4/3) E* √R δ^{3/2} during the descent. `hertz [finest_spacing] [speed] [key=value …]`
//! (extra arguments are case overrides as with `--set`).
use fvpm_core::case;
use fvpm_core::run::Run;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dx: f64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(7e-6);
    let speed: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let r: f64 = 200e-6;
    let depth = 0.02 * r;
    let text = std::fs::read_to_string("cases/scratch.toml").unwrap();
    let ov: Vec<String> = vec![
        format!("specimen.finest_spacing={dx:e}"),
        format!("specimen.refined_radius={:e}", 12.0 * dx),
        // a fixed outer radius of 600 µm (21 contact radii at δ = 0.02 R), so that refining
        // does not shrink the specimen
        "specimen.total_radius=600e-6".into(),
        "specimen.scratch_length=0.0".into(),
        "specimen.growth=1.25".into(),
        "indenter.start_x=0.0".into(),
        "indenter.slide_distance=0.0".into(),
        format!("indenter.depth={depth:e}"),
        format!("indenter.descent_speed={speed:e}"),
        "material.strength.a=1e12".into(),
        "solver.damage_deletion=false".into(),
    ];
    let mut ov = ov;
    ov.extend(args.iter().skip(2).cloned());
    let (c, _) = case::parse(&text, "cases/scratch.toml", &ov).unwrap();
    let mut run = Run::from_recipe(&c).unwrap();
    let e = c.material.elastic;
    let estar = e.youngs_modulus / (1.0 - e.poisson_ratio * e.poisson_ratio);
    println!(
        "{} particles, a/dx at full depth {:.1}",
        run.sim.particles.len(),
        (r * depth).sqrt() / dx
    );
    let mut next = 0.25;
    while !run.finished() {
        run.step().unwrap();
        let delta = speed * run.sim.time;
        if delta >= next * depth {
            let f = run.indenter_loads().unwrap().loads(&run.sim)[0];
            let fh = 4.0 / 3.0 * estar * r.sqrt() * delta.powf(1.5);
            println!(
                "delta/R {:.4} a/dx {:.1} F {:.4} N Hertz {:.4} N ratio {:.3}",
                delta / r,
                (r * delta).sqrt() / dx,
                f,
                fh,
                f / fh
            );
            next += 0.25;
        }
    }
}
