#![allow(
    clippy::needless_range_loop,
    clippy::clone_on_copy,
    clippy::field_reassign_with_default,
    clippy::manual_is_multiple_of
)] // exploratory study tools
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
    let len = nz as f64 * dx;
    let mut m = Material::copper_seed();
    m.strength.a = 1e12;
    m.damage = None;
    for (ap, muscl, cfl) in [(0.5, true, 0.5)] {
        let mut opts = fvpm_core::solver::SolverOptions::default();
        opts.alpha_p = ap;
        opts.alpha_s = ap;
        opts.muscl = muscl;
        opts.cfl = cfl;
        opts.energy_error_limit = 0.0;
        opts.smooth_threshold = std::env::var("KAPPA")
            .map(|s| s.parse().unwrap())
            .unwrap_or(0.1);
        let v = x
            .iter()
            .map(|p| [0.0, 0.0, 0.1 * (std::f64::consts::PI * p[2] / len).cos()])
            .collect();
        let setup = Setup {
            x: x.clone(),
            h: vec![0.75 * dx; n],
            v,
            material: vec![0; n],
            kind: vec![Kind::Free; n],
            materials: vec![m.clone()],
            options: opts,
            ..Default::default()
        };
        let cbar = m.elastic.bar_wave_speed();
        let period = 2.0 * len / cbar;
        let mut sim = Simulation::new(setup).unwrap();
        let e0 = sim.kinetic_energy() + sim.elastic_energy();
        let mut line = String::new();
        for k in 1..=10 {
            sim.run_until(k as f64 * period).unwrap();
            let e = sim.kinetic_energy() + sim.elastic_energy();
            line += &format!(" {:.4}", e / e0);
        }
        println!("alpha {ap} muscl {muscl} cfl {cfl}: E/E0 per period:{line}  diss {:.3e} bal {:.3e} steps {}", sim.energies.dissipated/e0, sim.energies.balance()/e0, sim.step);
    }
}
