use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation};
fn main() {
    let dx = 1e-4;
    let mut x = Vec::new();
    let mut s: u64 = 7;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    };
    for k in 0..4 {
        for j in 0..5 {
            for i in 0..6 {
                x.push([
                    (i as f64 + 0.5 + 0.3 * rnd()) * dx,
                    (j as f64 + 0.5 + 0.3 * rnd()) * dx,
                    (k as f64 + 0.5 + 0.3 * rnd()) * dx,
                ]);
            }
        }
    }
    let n = x.len();
    let v: Vec<[f64; 3]> = (0..n)
        .map(|_| [10.0 * rnd(), 10.0 * rnd(), 10.0 * rnd()])
        .collect();
    for corrected in [true, false] {
        let mut opts = fvpm_core::solver::SolverOptions::default();
        opts.corrected_gradient = corrected;
        opts.energy_error_limit = 0.0;
        let setup = Setup {
            x: x.clone(),
            h: vec![0.75 * dx; n],
            v: v.clone(),
            material: vec![0; n],
            kind: vec![Kind::Free; n],
            materials: vec![Material::copper_seed()],
            options: opts,
            ..Default::default()
        };
        let mut sim = Simulation::new(setup).unwrap();
        println!("corrected {corrected}");
        for st in 0..12 {
            let e = sim.energies;
            if st % 2 == 0 {
                println!("step {:3} kin {:.4e} el {:.4e} pl {:.4e} diss {:.4e} ext {:.4e} bal {:.4e} rel {:.3}", sim.step, e.kinetic, e.elastic, e.plastic_work, e.dissipated, e.external_work, e.balance(), e.relative_error());
            }
            sim.step().unwrap();
        }
    }
}
