use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation};
fn main() {
    let dx = 1e-4;
    let (nx, nz) = (3usize, 24usize);
    let mut x = Vec::new();
    for k in 0..nz {
        for j in 0..nx {
            for i in 0..nx {
                x.push([
                    (i as f64 + 0.5) * dx,
                    (j as f64 + 0.5) * dx,
                    (k as f64 + 0.5) * dx,
                ]);
            }
        }
    }
    let n = x.len();
    let m = Material::copper_seed();
    let setup = Setup {
        x: x.clone(),
        h: vec![0.75 * dx; n],
        v: vec![[0.0; 3]; n],
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![m.clone()],
        ..Default::default()
    };
    let sim = Simulation::new(setup).unwrap();
    println!(
        "dt {:e}  dx/cp {:e} ratio {}",
        sim.dt,
        dx / m.elastic.p_wave_speed(),
        sim.dt / (dx / m.elastic.p_wave_speed())
    );
}
