//! Energy books with a moving mirror plane (a frictionless platen, solver S6): a 6³ cube,
//! an eighth model, compressed at `rate` (1/s) with the platen speed ramped over 2 µs;
//! `platen [yield_stress_Pa] [end_time_s]` prints the books as it goes.
use fvpm_core::material::Material;
use fvpm_core::solver::{Setup, Simulation, SymmetryPlane};
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let a: f64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(90e6);
    let t_end: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(6e-6);
    let (dx, m) = (1e-4, 6usize);
    let side = m as f64 * dx;
    let x = fvpm_core::scene::box_lattice([0.0; 3], [side; 3], dx, 0.75)
        .expect("lattice")
        .x;
    let n = x.len();
    let mut mat = Material::copper_seed();
    mat.strength.a = a;
    mat.damage = None;
    let l0 = m as f64 * dx;
    let plane = |axis, position, body_above| SymmetryPlane {
        axis,
        position,
        body_above,
        velocity: 0.0,
    };
    let s = Setup {
        h: vec![0.75 * dx; n],
        v: vec![[0.0; 3]; n],
        material: vec![0; n],
        kind: vec![fvpm_core::solver::Kind::Free; n],
        materials: vec![mat],
        x,
        planes: vec![
            plane(0, 0.0, true),
            plane(1, 0.0, true),
            plane(2, 0.0, true),
            plane(2, l0, false),
        ],
        ..Default::default()
    };
    let mut sim = Simulation::new(s).unwrap();
    let (rate, ramp) = (4e4, 2e-6);
    let v0 = rate * l0;
    let mut next = 0.0;
    while sim.time < t_end {
        let f = if sim.time < ramp {
            0.5 * (1.0 - (std::f64::consts::PI * sim.time / ramp).cos())
        } else {
            1.0
        };
        sim.planes[3].velocity = -v0 * f;
        sim.step().unwrap();
        if sim.time >= next {
            let e = sim.energies;
            println!(
                "t {:.2e} K {:.3e} E {:.3e} Wp {:.3e} D {:.3e} W {:.3e} balance/W {:+.4}",
                sim.time,
                e.kinetic,
                e.elastic,
                e.plastic_work,
                e.dissipated,
                e.external_work,
                e.balance() / e.external_work.max(1e-300)
            );
            next += t_end / 10.0;
        }
    }
}
