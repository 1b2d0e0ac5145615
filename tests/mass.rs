//! A body is its physical self (M1, `docs/theory.md` §2): every builder's particles carry
//! the mass of the body's geometric volume, and a moving body the kinetic energy ½mv² of
//! the physical body. References: the analytic volumes of a cuboid, of a cylinder and of
//! the Taylor bar (πR0²L0), and ½ρVv².

use fvpm_core::material::Material;
use fvpm_core::scene::box_lattice;
use fvpm_core::solver::{Kind, Setup, Simulation, SymmetryPlane};
use fvpm_core::taylor::{TaylorBar, TaylorParams, Wall};

fn simulation(
    spec: &fvpm_core::scene::Specimen,
    v: [f64; 3],
    planes: Vec<SymmetryPlane>,
) -> Simulation {
    let n = spec.len();
    let mut material = Material::copper_seed();
    material.damage = None;
    Simulation::new(Setup {
        x: spec.x.clone(),
        h: spec.h.clone(),
        v: vec![v; n],
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![material],
        planes,
        cell_volume: spec.cell_volume.clone(),
        ..Default::default()
    })
    .expect("setup")
}

fn total_mass(sim: &Simulation) -> f64 {
    sim.particles.mass.iter().sum()
}

const RHO: f64 = 8960.0;

/// A cuboid of 5 × 4 × 3 cells at h/Δx = 0.75 and 1.0: the mass is ρ × its volume to
/// round-off, and moving at 100 m/s its kinetic energy is ½ρVv². (With the partition volumes
/// the boxes' overhang of h − Δx/2 at every face made it 1.36 and 1.83 times too heavy.)
#[test]
fn a_box_lattice_has_the_mass_and_momentum_of_the_box() {
    let dx = 1e-4;
    let (lx, ly, lz) = (5.0 * dx, 4.0 * dx, 3.0 * dx);
    for k in [0.75, 1.0] {
        let spec = box_lattice([0.0; 3], [lx, ly, lz], dx, k).expect("lattice");
        let sim = simulation(&spec, [0.0, 0.0, -100.0], Vec::new());
        let m = total_mass(&sim);
        let want = RHO * lx * ly * lz;
        println!("box h/dx {k}: mass / rho V = {:.12}", m / want);
        assert!((m / want - 1.0).abs() < 1e-12);
        let ke = sim.energies.kinetic;
        assert!((ke / (0.5 * want * 1e4) - 1.0).abs() < 1e-12, "KE {ke}");
    }
}

/// The same cuboid cut by a symmetry plane through a layer of centres (x = 0): the layer on
/// the plane gives half its cells to the image, so the real half body [0, 4.5Δx] has the
/// mass of its volume.
#[test]
fn a_particle_on_a_symmetry_plane_keeps_half_its_cell() {
    let dx = 1e-4;
    let spec = box_lattice(
        [-0.5 * dx, 0.0, 0.0],
        [4.5 * dx, 4.0 * dx, 3.0 * dx],
        dx,
        0.75,
    )
    .expect("lattice");
    let plane = SymmetryPlane {
        axis: 0,
        position: 0.0,
        body_above: true,
        velocity: 0.0,
    };
    let sim = simulation(&spec, [0.0; 3], vec![plane]);
    let want = RHO * 4.5 * dx * 4.0 * dx * 3.0 * dx;
    let m = total_mass(&sim);
    println!("half box: mass / rho V = {:.12}", m / want);
    assert!((m / want - 1.0).abs() < 1e-12);
}

/// A general case's cylinder body (R/Δx = 3.2, 4, 5, with and without the equal-area clip
/// of its columns): the mass is that of πR²L within 0.5 %, and moving at 50 m/s its kinetic
/// energy is ½ρπR²Lv² within 0.5 %. The bare lattice's columns miss πR² by up to 6 % at
/// these radii; the builder gives them the cylinder's volume (M1).
#[test]
fn a_cylinder_body_has_the_mass_of_the_cylinder() {
    let (r, rho) = (3.2e-3, 8960.0);
    let dir = std::env::temp_dir().join(format!("fvpm-mass-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for per_radius in [3.2f64, 4.0, 5.0] {
        for equal_area in [true, false] {
            let dx = r / per_radius;
            let len = 10.0 * dx;
            let text = format!(
                r#"scene = "general"
end_time = 1e-9
[output]
dir = "out"
[[body]]
name = "rod"
spacing = {dx:e}
velocity = [0.0, 0.0, -50.0]
[body.cylinder]
axis = "z"
radius = {r:e}
length = {len:e}
equal_area = {equal_area}
[body.material.elastic]
density = {rho}
youngs_modulus = 124e9
poisson_ratio = 0.34
[body.material.strength]
a = 90e6
b = 292e6
n = 0.31
c = 0.0
eps_dot_0 = 1.0
m = 1.09
t_room = 294.0
t_melt = 1356.0
"#
            );
            let path = dir.join("rod.toml");
            std::fs::write(&path, text).unwrap();
            let loaded = fvpm_core::recipe::load_any(&path, &[]).unwrap();
            let case = match loaded.case {
                fvpm_core::recipe::ParsedCase::General(c, _) => c,
                fvpm_core::recipe::ParsedCase::Scratch(..) => unreachable!("a general case"),
            };
            let run = fvpm_core::run::Run::from_scene(&case, "rod.toml").unwrap();
            let sim = &run.sim;
            let want = rho * std::f64::consts::PI * r * r * len;
            let m = total_mass(sim);
            let ke = sim.energies.kinetic / (0.5 * want * 2500.0);
            println!(
                "cylinder R/dx {per_radius} equal_area {equal_area}: {} particles, mass {:.6}, KE {:.6}",
                sim.particles.len(),
                m / want,
                ke
            );
            assert!((m / want - 1.0).abs() <= 0.005);
            assert!((ke - 1.0).abs() <= 0.005);
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The Taylor bar (Wilkins–Guinan copper, L0 = 32.4 mm, R0 = 3.2 mm, 227 m/s) at R0/Δx =
/// 3.2 and 4: mass within 0.5 % of ρπR0²L0 with the roller wall and with the symmetry-plane
/// wall. The initial kinetic energy is ½ρπR0²L0v² = 239.8 J within 0.5 % with the
/// symmetry-plane wall; with the roller wall the layer on the wall, the half cell [0, Δx/2]
/// of the bar, is held at rest from the start, so the energy is that of the rest,
/// ½(m − m_wall)v² (1.5 % below at R0/Δx = 3.2). Before M1 the case started at 333.5 J with
/// h = Δx: the boxes' overhang counted as mass.
#[test]
fn the_taylor_bar_has_the_mass_and_energy_of_the_bar() {
    for (wall, per_radius, k) in [
        (Wall::Rollers, 3.2, 1.0),
        (Wall::Rollers, 4.0, 0.75),
        (Wall::Plane, 3.2, 1.0),
        (Wall::Plane, 4.0, 0.75),
    ] {
        let p = TaylorParams {
            per_radius,
            h_over_dx: k,
            wall,
            ..TaylorParams::default()
        };
        let bar = TaylorBar::new(&p).expect("bar");
        let rho = p.material.elastic.density;
        let mass = rho * std::f64::consts::PI * p.radius * p.radius * p.length;
        let at_rest: f64 = bar
            .wall_layer
            .iter()
            .map(|&i| bar.sim.particles.mass[i])
            .sum();
        let moving = if wall == Wall::Rollers {
            mass - at_rest
        } else {
            mass
        };
        let ke = 0.5 * moving * p.speed * p.speed;
        println!(
            "Taylor {wall:?} R0/dx {per_radius} h/dx {k}: mass {:.6} of rho pi R0^2 L0, KE {:.2} J = {:.6} of the moving part's ({:.4} of 239.8 J)",
            bar.initial_mass / mass,
            bar.sim.energies.kinetic,
            bar.sim.energies.kinetic / ke,
            bar.sim.energies.kinetic / (0.5 * mass * p.speed * p.speed)
        );
        assert!((bar.initial_mass / mass - 1.0).abs() <= 0.005);
        assert!((bar.sim.energies.kinetic / ke - 1.0).abs() <= 0.005);
    }
}
