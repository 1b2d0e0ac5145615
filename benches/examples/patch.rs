//! Stress patch probe: a uniform uniaxial stress σ_zz on a lattice block, top and bottom
//! layers held in z; prints the spurious accelerations of the free particles per layer.
use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation, SolverOptions, VelocityBc};
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let m: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(8);
    let corrected: bool = args.get(1).map(|s| s == "1").unwrap_or(true);
    let dx = 1e-4;
    let side = m as f64 * dx;
    let x = fvpm_core::scene::box_lattice([0.0; 3], [side; 3], dx, 0.75)
        .expect("lattice")
        .x;
    let n = x.len();
    let mut mat = Material::copper_seed();
    mat.strength.a = 1e12;
    mat.damage = None;
    let layer = |q: &[f64; 3]| (q[2] / dx).floor() as usize;
    let kind = x
        .iter()
        .map(|q| {
            let c = layer(q);
            if c == 0 || c == m - 1 {
                Kind::Prescribed(0)
            } else {
                Kind::Free
            }
        })
        .collect();
    let opts = SolverOptions {
        corrected_gradient: corrected,
        dt: Some(1e-10),
        ..Default::default()
    };
    let s = Setup {
        h: vec![0.75 * dx; n],
        v: vec![[0.0; 3]; n],
        material: vec![0; n],
        kind,
        materials: vec![mat],
        groups: vec![VelocityBc::component(2, 0.0)],
        x,
        options: opts,
        ..Default::default()
    };
    let mut sim = Simulation::new(s).unwrap();
    let sz = -100e6;
    for i in 0..n {
        // σ = sz ẑẑ: p = −sz/3, s = sz(ẑẑ − I/3)
        sim.particles.pressure[i] = -sz / 3.0;
        sim.particles.s[i] = [-sz / 3.0, -sz / 3.0, 2.0 * sz / 3.0, 0.0, 0.0, 0.0];
        // keep the EOS consistent with p
        sim.particles.rho[i] *= 1.0 + (-sz / 3.0) / 129.17e9;
    }
    sim.step().unwrap();
    let dt = 1e-10;
    let scale = sz.abs() / (8960.0 * dx); // acceleration of one unbalanced face
    for k in 0..m {
        let mut worst = [0.0f64; 3];
        for p in (0..n).filter(|&p| layer(&sim.particles.x[p]) == k) {
            for (w, v) in worst.iter_mut().zip(sim.particles.v[p]) {
                *w = w.max((v / (0.5 * dt)).abs() / scale);
            }
        }
        println!(
            "layer {k}: max |a|/(σ/ρΔx) x {:.3e} y {:.3e} z {:.3e}",
            worst[0], worst[1], worst[2]
        );
    }
}
