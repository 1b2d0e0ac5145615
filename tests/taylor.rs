//! Taylor impact (issue 3, test 4): the Wilkins–Guinan copper bar (L0 = 32.4 mm,
//! R0 = 3.2 mm, E = 117 GPa, ν = 0.35, ρ = 8930 kg/m³, σ_y = 400 MPa + 100 MPa ε_p) at
//! 227 m/s onto a rigid frictionless wall, 80 µs. Reference (validation-data §5.1 case 2,
//! finite-element codes): impact-face radius 7.1 mm (7.11–7.29 mm), final length 21.45 mm
//! (21.42–21.55 mm). Tolerances of the issue: radius ±5 %, length ±3 %.
//!
//! The wall is a mirror plane held by a roller layer and the measures are defined in
//! `fvpm_core::taylor`. The resolution ladder is `benches/examples/taylor.rs`. Two coarse
//! runs (R0/Δx ≈ 3.2), both with the masses of the cells and the force on the material
//! volume (M1): the solver's defaults with h = 0.75Δx (boxes of the deformed lattice, H1‴
//! with S5″: length, books and rest pass, the radius misses at this rung and passes from
//! R0/Δx = 4, tests/taylor_mirror.rs), and fixed boxes with h = Δx and session 16's
//! thresholds (everything within the tolerances at this rung).
//! `docs/validation.md` has the numbers and the ladder.

use std::sync::OnceLock;

use fvpm_core::solver::SolverError;
use fvpm_core::taylor::{
    TaylorBar, TaylorParams, TaylorShape, END_TIME, REFERENCE_LENGTH, REFERENCE_RADIUS,
};

type Run = (TaylorBar, TaylorShape, Result<(), SolverError>);

/// The coarse runs: (h/Δx, fixed boxes), each made once and shared by the tests that read
/// it.
const VARIANTS: [(f64, bool); 2] = [(0.75, false), (1.0, true)];

fn coarse(variant: usize) -> &'static Run {
    static RUNS: [OnceLock<Run>; 2] = [OnceLock::new(), OnceLock::new()];
    let (h_over_dx, fixed_boxes) = VARIANTS[variant];
    RUNS[variant].get_or_init(|| coarse_run(h_over_dx, fixed_boxes))
}

/// Run the coarse bar to 80 µs and return it with its final shape and the run's result.
fn coarse_run(h_over_dx: f64, fixed_boxes: bool) -> Run {
    // R0/Δx ≈ 3.2 (33 layers, 1 056 particles): the coarsest lattice whose cross-section
    // area is within 1.2 % of πR0², fast enough for the dev profile.
    let mut params = TaylorParams {
        per_radius: 3.2,
        h_over_dx,
        ..Default::default()
    };
    if fixed_boxes {
        // the closure this variant was made for (session 16's defaults)
        params.options.h_follows_stretch = false;
        params.options.smooth_threshold_plastic = 1.0;
        params.options.smooth_threshold_curvature = 0.0;
        params.options.h_tiebreak = 1e-3;
    }
    let mut bar = TaylorBar::new(&params).unwrap();
    assert!(
        bar.area_error.abs() < 0.015,
        "section area error {}",
        bar.area_error
    );
    let s0 = bar.shape();
    assert!(
        (s0.length - params.length).abs() < 1e-12,
        "L(0) = {}",
        s0.length
    );
    assert!(
        (s0.radius - params.radius).abs() < 1e-12,
        "R(0) = {}",
        s0.radius
    );
    let result = bar.sim.run_until(END_TIME);
    let s = bar.shape();
    println!(
        "Taylor bar (h/dx = {h_over_dx}, fixed boxes = {fixed_boxes}), dx = {:.4} mm, {} particles, {} steps: R = {:.3} mm ({:+.2} %), L = {:.3} mm ({:+.2} %), energy balance {:.2e}, {} particles with a new free surface, free area x{:.2}, deleted {}",
        bar.dx * 1e3,
        bar.sim.particles.len(),
        bar.sim.step,
        s.radius * 1e3,
        100.0 * (s.radius / REFERENCE_RADIUS - 1.0),
        s.length * 1e3,
        100.0 * (s.length / REFERENCE_LENGTH - 1.0),
        bar.sim.energies.relative_error(),
        s.opened,
        s.free_area / bar.initial_free_area,
        bar.sim.removed.count
    );
    (bar, s, result)
}

#[test]
fn taylor_bar_coarse_length_and_books() {
    let (bar, s, result) = coarse(0);
    result.clone().unwrap();
    // no damage model: nothing is deleted and the mass is all there
    assert_eq!(bar.sim.removed.count, 0);
    let mass: f64 = bar.sim.particles.mass.iter().sum();
    assert_eq!(mass, bar.initial_mass);
    // the books close: kinetic + elastic + plastic + dissipated − wall work = initial, within
    // 5 % of the energy scale (the initial kinetic energy)
    let balance = bar.sim.energies.relative_error();
    assert!(balance < 0.05, "energy balance error {balance}");
    let e_l = s.length / REFERENCE_LENGTH - 1.0;
    assert!(e_l.abs() <= 0.03, "final length {} m: {e_l:+.4}", s.length);
}

#[test]
fn taylor_bar_coarse_comes_to_rest() {
    let (bar, _, result) = coarse(0);
    result.clone().unwrap();
    // the bar has nearly stopped: less than 2 % of its kinetic energy is left
    assert!(
        bar.sim.energies.kinetic < 0.02 * bar.sim.energies.initial,
        "kinetic energy left {} of {}",
        bar.sim.energies.kinetic,
        bar.sim.energies.initial
    );
}

#[test]
#[ignore = "misses at this rung: with the solver's defaults (boxes of the deformed lattice) and h = 0.75 dx, R = 6.550 mm, -7.75 % of 7.1 mm (5 % asked), session 18; the ladder on the mirror wall (cases/taylor_ladder.py) reads R -9.7 / -4.0 / +1.9 / +0.8 % at R0/dx = 3.2 / 4 / 5 / 6.37, and tests/taylor_mirror.rs checks R0/dx = 4"]
fn taylor_bar_coarse_impact_face_radius() {
    let (_, s, result) = coarse(0);
    result.clone().unwrap();
    let e_r = s.radius / REFERENCE_RADIUS - 1.0;
    assert!(e_r.abs() <= 0.05, "final radius {} m: {e_r:+.4}", s.radius);
}

#[test]
fn taylor_bar_coarse_final_shape_with_material_volume_and_h_one() {
    // fixed boxes with h = Δx (boxes overlap up to a spacing of 2Δx, so the foot's lateral
    // stretch of ≈ 2.2 opens fewer holes: free area ×1.14 instead of ×1.30) and the force
    // on m_i/ρ_i
    // (SolverOptions::material_volume): the tolerances, and the books must close to
    // 1 % since the force and the books use one volume
    let (bar, s, result) = coarse(1);
    result.clone().unwrap();
    assert_eq!(bar.sim.removed.count, 0);
    let balance = bar.sim.energies.relative_error();
    assert!(balance < 0.01, "energy balance error {balance}");
    assert!(
        bar.sim.energies.kinetic < 0.02 * bar.sim.energies.initial,
        "kinetic energy left {} of {}",
        bar.sim.energies.kinetic,
        bar.sim.energies.initial
    );
    let e_l = s.length / REFERENCE_LENGTH - 1.0;
    assert!(e_l.abs() <= 0.03, "final length {} m: {e_l:+.4}", s.length);
    let e_r = s.radius / REFERENCE_RADIUS - 1.0;
    assert!(e_r.abs() <= 0.05, "final radius {} m: {e_r:+.4}", s.radius);
}
