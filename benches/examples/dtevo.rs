#![allow(
    clippy::needless_range_loop,
    clippy::clone_on_copy,
    clippy::field_reassign_with_default,
    clippy::manual_is_multiple_of
)] // exploratory study tools
use fvpm_core::case;
use fvpm_core::scratch::ScratchRun;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let lc = case::load(std::path::Path::new("cases/scratch.toml"), &args).unwrap();
    let mut run = ScratchRun::new(&lc.case).unwrap();
    let dt0 = run.sim.dt;
    let mut k = 0;
    while run.sim.time < 1.2e-6 {
        run.step().unwrap();
        k += 1;
        if k % 200 == 0 {
            let (i, ell, lam, v) = run.sim.dt_limiter().unwrap();
            let p = &run.sim.particles;
            println!("t {:.3e} dt/dt0 {:.3} limiter {i} ell {ell:.3e} lam {lam:.2} v {v:.1} h {:.3e} x {:?} L {:.2}", run.sim.time, run.sim.dt/dt0, p.h[i], p.x[i], run.loads().0);
        }
    }
}
