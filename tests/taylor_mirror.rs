//! Taylor impact with the wall as a mirror through the first layer (issue 12 item 4), two
//! materials with the same solver defaults and the same discretisation (R0/Δx = 4,
//! h = 0.75Δx), each file of `cases/validation/` run to its end time through the general-case
//! API and measured as `fvpm_core::taylor` defines it:
//!
//! * `taylor.toml`: the Wilkins–Guinan copper bar (linear hardening, rate-independent,
//!   isothermal), 227 m/s; reference impact-face radius 7.1 mm (FE codes 7.11–7.29 mm), final
//!   length 21.45 mm (21.42–21.55 mm), validation-data §5.1 case 2;
//! * `taylor_steel.toml`: a 42CrMo4 steel bar (Johnson–Cook with strong hardening, rate
//!   dependence and adiabatic heating), 287 m/s; reference two finite-element codes
//!   (DynELA and Abaqus/Explicit): final length 26.52–26.56 mm, impact-face diameter
//!   11.15–11.22 mm, largest plastic strain 1.78–1.84, hottest point 855–870 K
//!   (`docs/validation.md`).
//!
//! Tolerances of the issue: radius ±5 %, length ±3 %, against the middle of each reference
//! range; the energy books must close to 1 %. `docs/validation.md` has the resolution ladder
//! and the roller wall's numbers for comparison.

use std::path::{Path, PathBuf};

use fvpm_core::recipe::{self, ParsedCase};
use fvpm_core::run::Run;
use fvpm_core::taylor;

fn validation_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/validation")
}

/// The final shape of one run.
struct Shape {
    length: f64,
    radius: f64,
    max_plastic_strain: f64,
    max_temperature: f64,
    energy_balance: f64,
}

/// Run `name` to its end time; length = highest centre + Δx/2, radius = outermost centre of
/// the layer on the wall + its initial distance to the bar's surface (`fvpm_core::taylor`).
fn run_case(name: &str, r0: f64) -> Shape {
    let path = validation_dir().join(name);
    let loaded = recipe::load_any(&path, &[]).unwrap();
    let (case, file) = match loaded.case {
        ParsedCase::General(c, _) => (c, loaded.file.display().to_string()),
        ParsedCase::Scratch(..) => panic!("{name} is not a general case"),
    };
    let end = case.end_time;
    let mut run = Run::from_scene(&case, &file).unwrap();
    assert_eq!(
        run.sim.planes.len(),
        1,
        "{name}: the wall is one mirror plane"
    );
    let dx = run.scene.bodies[0].spacing.unwrap();
    let wall: Vec<usize> = (0..run.sim.particles.len())
        .filter(|&i| run.sim.particles.x[i][2].abs() < 0.25 * dx)
        .collect();
    assert!(!wall.is_empty());
    let rim = taylor::rim_offset(&run.sim.particles.x, &wall, r0);
    run.run_until(end).unwrap();
    let p = &run.sim.particles;
    assert_eq!(
        run.sim.removed.count, 0,
        "{name}: no particle may be deleted"
    );
    let (length, radius, _) = taylor::bar_shape(&p.x, &p.active, &wall, dx, rim);
    let shape = Shape {
        length,
        radius,
        max_plastic_strain: p.eps_p.iter().cloned().fold(0.0, f64::max),
        max_temperature: p.temperature.iter().cloned().fold(0.0, f64::max),
        energy_balance: run.sim.energies.relative_error(),
    };
    println!(
        "{name}: {} particles, {} steps: L = {:.3} mm, R = {:.3} mm, max eps_p {:.2}, max T {:.0} K, energy balance {:.2e}",
        p.len(),
        run.sim.step,
        shape.length * 1e3,
        shape.radius * 1e3,
        shape.max_plastic_strain,
        shape.max_temperature,
        shape.energy_balance
    );
    shape
}

fn check(name: &str, s: &Shape, length: f64, radius: f64) {
    let e_l = s.length / length - 1.0;
    let e_r = s.radius / radius - 1.0;
    println!(
        "{name}: length {:+.2} % of {:.3} mm, radius {:+.2} % of {:.3} mm",
        100.0 * e_l,
        length * 1e3,
        100.0 * e_r,
        radius * 1e3
    );
    assert!(
        s.energy_balance < 0.01,
        "{name}: energy balance {}",
        s.energy_balance
    );
    assert!(
        e_l.abs() <= 0.03,
        "{name}: final length {} m: {e_l:+.4}",
        s.length
    );
    assert!(
        e_r.abs() <= 0.05,
        "{name}: final radius {} m: {e_r:+.4}",
        s.radius
    );
}

#[test]
fn copper_bar_on_a_mirror_wall_meets_the_fe_shape() {
    let s = run_case("taylor.toml", 3.2e-3);
    check("taylor.toml", &s, 21.45e-3, 7.1e-3);
}

#[test]
fn steel_bar_with_hardening_rate_and_heating_meets_two_fe_codes() {
    let s = run_case("taylor_steel.toml", 3.2e-3);
    // references: the middle of DynELA's and Abaqus' axisymmetric and 3-D results
    check("taylor_steel.toml", &s, 26.54e-3, 0.5 * 11.185e-3);
    // the plastic strain at the impact face's centre and the hottest point: within 15 %
    // of the codes' 1.81 and 862 K (single-particle values, so a looser bound)
    let e_p = s.max_plastic_strain / 1.81 - 1.0;
    assert!(
        e_p.abs() <= 0.15,
        "largest plastic strain {}: {e_p:+.3}",
        s.max_plastic_strain
    );
    let e_t = (s.max_temperature - 293.15) / (862.0 - 293.15) - 1.0;
    assert!(
        e_t.abs() <= 0.15,
        "hottest particle {} K: rise {e_t:+.3}",
        s.max_temperature
    );
}
