use fvpm_core::case;
use fvpm_core::scratch::ScratchRun;
fn main() {
    let lc = case::load(
        std::path::Path::new("cases/scratch.toml"),
        &std::env::args().skip(1).collect::<Vec<_>>(),
    )
    .unwrap();
    let run = ScratchRun::new(&lc.case).unwrap();
    let sim = &run.sim;
    let g = sim.geometry();
    let nb = sim.neighbours();
    let p = &sim.particles;
    let mut v: Vec<(f64, usize, f64, f64)> = Vec::new();
    for i in 0..p.len() {
        let mut sb = 0.0;
        for e in nb.row(i) {
            let b = g.beta(nb, e);
            sb += (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        }
        let bb = g.boundary[i];
        sb += (bb[0] * bb[0] + bb[1] * bb[1] + bb[2] * bb[2]).sqrt();
        let ell = 2.0 * g.volume[i] / sb;
        let dx = (p.mass[i] / 8960.0).cbrt();
        v.push((ell / dx, i, dx, g.exposed_area[i]));
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    for k in 0..8 {
        let (r, i, dx, ex) = v[k];
        println!("ell/dx {r:.3} particle {i} dx {dx:.3e} h {:.3e} h/dx {:.2} exposed {ex:.2e} x {:?} nbrs {}", p.h[i], p.h[i]/dx, p.x[i], nb.row(i).len());
    }
    println!("median ell/dx {:.3}", v[v.len() / 2].0);
    println!("dt {:e}", sim.dt);
}
