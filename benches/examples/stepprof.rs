#![allow(
    clippy::needless_range_loop,
    clippy::clone_on_copy,
    clippy::field_reassign_with_default,
    clippy::manual_is_multiple_of
)] // exploratory study tools
use fvpm_core::case;
use fvpm_core::run::Run;
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(20);
    let lc = case::load(
        std::path::Path::new("cases/scratch.toml"),
        &args[1.min(args.len())..],
    )
    .unwrap();
    let t = Instant::now();
    let mut run = Run::from_recipe(&lc.case).unwrap();
    println!(
        "setup {:?}, {} particles, dt {:e}",
        t.elapsed(),
        run.sim.particles.len(),
        run.sim.dt
    );
    let t = Instant::now();
    for _ in 0..steps {
        run.step().unwrap();
    }
    let el = t.elapsed().as_secs_f64();
    println!(
        "{steps} steps: {:.2} ms/step, {:.2} us per particle-step, threads {}",
        1e3 * el / steps as f64,
        1e6 * el / (steps as f64 * run.sim.particles.len() as f64),
        rayon::current_num_threads()
    );
}
