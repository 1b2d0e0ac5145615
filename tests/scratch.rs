//! The scratch test end to end on a coarse specimen (issue: the scratch, validation tests
//! 2–4), and determinism of a whole run across thread counts.

use fvpm_core::case;
use fvpm_core::post::topography::Topography;
use fvpm_core::run::outputs::residual_topography;
use fvpm_core::run::summary::summary;
use fvpm_core::run::Run;

fn case_text() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/scratch.toml");
    std::fs::read_to_string(path).expect("cases/scratch.toml")
}

/// The seed case at 1/8 of an indenter diameter per particle on a smaller specimen:
/// descent to `depth`, then a slide of 2.5 R.
fn coarse(depth: f64) -> Run {
    coarse_model(depth, false)
}

/// [`coarse`], as the full model or as the half model (y ≥ 0 with a symmetry plane).
fn coarse_model(depth: f64, half: bool) -> Run {
    let overrides: Vec<String> = [
        "specimen.finest_spacing=40e-6".to_string(),
        "specimen.refined_radius=200e-6".to_string(),
        "specimen.total_radius=0.7e-3".to_string(),
        "specimen.scratch_length=0.8e-3".to_string(),
        "indenter.start_x=0.15e-3".to_string(),
        "indenter.slide_distance=0.5e-3".to_string(),
        format!("indenter.depth={depth:e}"),
        format!("specimen.half={half}"),
    ]
    .to_vec();
    let (c, _) = case::parse(&case_text(), "cases/scratch.toml", &overrides).unwrap();
    Run::from_recipe(&c).unwrap()
}

#[test]
fn coarse_scratch_loads_symmetry_contact_and_half_model() {
    let mut run = coarse(20e-6);
    while !run.finished() {
        run.step().unwrap();
    }
    let topo = residual_topography(&run).unwrap();
    let ind = run.scratch.as_ref().unwrap().indenter.clone();
    let xmid = ind.start_x + 0.5 * ind.slide_distance;
    let prof = topo.profile_at(xmid);
    let groove = Topography::groove(&prof, run.scratch.as_ref().unwrap().initial_level);
    let s = summary(&run, Some(groove), 0.0, 1, None);
    let x = s.scratch.clone().unwrap();
    println!(
        "coarse h_s = 20 µm: {} particles, {} steps, L = {:.2} ± {:.2} N, F = {:.2} ± {:.2} N, lateral {:.3} N, groove depth {:.1} µm, width {:.0} µm, pile-up {:.1} µm, max centre penetration {:.3} of 2h, energy error {:.3}",
        s.particles,
        s.steps,
        x.normal_load_mean_N,
        x.normal_load_std_N,
        x.tangential_force_mean_N,
        x.tangential_force_std_N,
        x.lateral_force_mean_N,
        1e6 * x.groove_depth_m,
        1e6 * x.groove_width_m,
        1e6 * x.pileup_height_m,
        x.max_penetration_fraction,
        s.energy_balance_error
    );
    // 4: steady loads inside the range spanned by the references at 20 µm
    // (validation-data §4.4 model: L ≈ 7.6 N, F ≈ 1.5 N, a lower estimate; peer codes on the
    // same scene: L 21–24 N, F 5–7.5 N): L in 6–30 N, F in 1.2–10 N.
    assert!(
        (6.0..=30.0).contains(&x.normal_load_mean_N),
        "L = {}",
        x.normal_load_mean_N
    );
    assert!(
        (1.2..=10.0).contains(&x.tangential_force_mean_N),
        "F = {}",
        x.tangential_force_mean_N
    );
    // 2: a frictionless scratch on a specimen symmetric about y = 0 has no mean lateral
    // force (within 5 % of L) and a groove symmetric about the scratch plane (the profile
    // at ±y agrees within 10 % of the groove depth)
    assert!(
        x.lateral_force_mean_N.abs() <= 0.05 * x.normal_load_mean_N,
        "lateral {} vs L {}",
        x.lateral_force_mean_N,
        x.normal_load_mean_N
    );
    let n = prof.len();
    let mut asym: f64 = 0.0;
    for k in 0..n / 2 {
        let (a, b) = (prof[k].1, prof[n - 1 - k].1);
        if a.is_finite() && b.is_finite() {
            asym = asym.max((a - b).abs());
        }
    }
    assert!(
        asym <= 0.1 * x.groove_depth_m,
        "profile asymmetry {asym:e} m vs groove depth {:e} m",
        x.groove_depth_m
    );
    // the groove is there: deeper than a third of the indentation depth
    assert!(
        x.groove_depth_m > 20e-6 / 3.0,
        "groove depth {}",
        x.groove_depth_m
    );
    // the half model with its symmetry plane (solver S6) gives the same loads (within 2 %,
    // issue "speed against accuracy") and groove (depth within 5 %)
    let mut half = coarse_model(20e-6, true);
    while !half.finished() {
        half.step().unwrap();
    }
    let htopo = residual_topography(&half).unwrap();
    let hgroove = Topography::groove(
        &htopo.profile_at(xmid),
        half.scratch.as_ref().unwrap().initial_level,
    );
    let hs = summary(&half, Some(hgroove), 0.0, 1, None);
    let hx = hs.scratch.clone().unwrap();
    println!(
        "half model: {} particles, L = {:.2} N, F = {:.2} N, groove depth {:.1} µm (full: {}, {:.2}, {:.2}, {:.1})",
        hs.particles,
        hx.normal_load_mean_N,
        hx.tangential_force_mean_N,
        1e6 * hx.groove_depth_m,
        s.particles,
        x.normal_load_mean_N,
        x.tangential_force_mean_N,
        1e6 * x.groove_depth_m
    );
    for (what, a, b) in [
        ("L", hx.normal_load_mean_N, x.normal_load_mean_N),
        ("F", hx.tangential_force_mean_N, x.tangential_force_mean_N),
    ] {
        assert!(
            (a / b - 1.0).abs() <= 0.02,
            "half model {what} = {a} vs full {b}"
        );
    }
    assert!(
        (hx.groove_depth_m / x.groove_depth_m - 1.0).abs() <= 0.05,
        "half model groove depth {} vs full {}",
        hx.groove_depth_m,
        x.groove_depth_m
    );
    // 3: no particle centre ever ends inside the indenter by more than 1/2 of its box width
    assert!(
        x.max_penetration_fraction <= 0.5,
        "max centre penetration {} of 2h",
        x.max_penetration_fraction
    );
    assert!(
        s.energy_balance_error < 0.1,
        "energy error {}",
        s.energy_balance_error
    );
}

#[test]
fn whole_run_is_bit_identical_on_one_and_two_threads() {
    let run_with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut run = coarse(30e-6);
                for _ in 0..300 {
                    run.step().unwrap();
                }
                let p = &run.sim.particles;
                let mut bits: Vec<u64> =
                    p.x.iter()
                        .chain(&p.v)
                        .flatten()
                        .chain(p.s.iter().flatten())
                        .chain(&p.eps_p)
                        .map(|v| v.to_bits())
                        .collect();
                bits.extend(run.sim.tool_forces[0].iter().map(|v| v.to_bits()));
                bits.push(run.sim.energies.plastic_work.to_bits());
                bits
            })
    };
    assert_eq!(run_with(1), run_with(2));
}

/// Issue "scratch", validation test 1 (the CI version): Hertz. An elastic copper
/// half-space (yield stress 1 TPa) indented slowly (5 m/s, δ/R = 0.02) by the rigid
/// sphere R = 200 µm; at full depth the contact radius a = √(Rδ) spans 4 particles of
/// 7 µm. Reference: F = (4/3) E* R^½ δ^{3/2}, E* = E/(1 − ν²); tolerance 10 % at a/Δx ≥ 4.
/// The specimen is a graded hemisphere (12 Δx core, growth 1.25) of 600 µm = 21 a
/// radius with its outer hull fixed; the finite size stiffens it by about 2 % (a point
/// load's surface deflection at 21 a is 0.42 a/21a of δ).
#[test]
fn hertz_elastic_indentation() {
    let r: f64 = 200e-6;
    let dx: f64 = 7e-6;
    let depth = 0.02 * r;
    let speed = 5.0;
    let overrides: Vec<String> = vec![
        format!("specimen.finest_spacing={dx:e}"),
        format!("specimen.refined_radius={:e}", 12.0 * dx),
        "specimen.total_radius=600e-6".into(),
        "specimen.scratch_length=0.0".into(),
        "specimen.growth=1.25".into(),
        "indenter.start_x=0.0".into(),
        "indenter.slide_distance=0.0".into(),
        format!("indenter.depth={depth:e}"),
        format!("indenter.descent_speed={speed:e}"),
        "material.strength.a=1e12".into(),
        "solver.damage_deletion=false".into(),
    ];
    let (c, _) = case::parse(&case_text(), "cases/scratch.toml", &overrides).unwrap();
    let e = c.material.elastic;
    let estar = e.youngs_modulus / (1.0 - e.poisson_ratio * e.poisson_ratio);
    let mut run = Run::from_recipe(&c).unwrap();
    let mut ratios = Vec::new();
    let mut next = 0.5;
    while !run.finished() {
        run.step().unwrap();
        // the sphere touches the top of the box union at t = 0 (initial gap 0)
        let delta = speed * run.sim.time;
        if delta >= next * depth {
            let hertz = 4.0 / 3.0 * estar * r.sqrt() * delta.powf(1.5);
            ratios.push((
                (r * delta).sqrt() / dx,
                run.indenter_loads().unwrap().loads(&run.sim)[0] / hertz,
            ));
            next += 0.25;
        }
    }
    println!(
        "Hertz, {} particles: (a/dx, F/F_Hertz) = {ratios:.3?}",
        run.specimen.as_ref().unwrap().count
    );
    let &(a_dx, ratio) = ratios.last().unwrap();
    assert!(a_dx >= 3.99, "the contact spans only {a_dx} particles");
    assert!(
        (ratio - 1.0).abs() <= 0.02,
        "F / F_Hertz = {ratio:.3} at a/dx = {a_dx:.1} (tolerance 2 %)"
    );
}

/// Issue "speed against accuracy", stability where methods fail: a deep scratch (h_s =
/// 100 µm = R/2, the large plastic strains at which the seed reports instabilities) on a
/// coarse half model (D/5) runs to the end with no instability named, an energy-balance
/// error within 5 %, and no spurious fracture behind the indenter: the deformed surface is
/// found (no hole through the level set) everywhere across the groove at mid-slide, and
/// damage deleted at most 1 % of the particles. The map over depth × resolution × CFL is
/// `cases/stability.py` (`docs/stability.md`).
#[test]
fn deep_scratch_at_large_plastic_strain_stays_stable() {
    let run = deep_scratch(1.0e-3, 0.6e-3, &[]);
    let ind = run.scratch.as_ref().unwrap().indenter.clone();
    let xmid = ind.start_x + 0.5 * ind.slide_distance;
    let topo = residual_topography(&run).unwrap();
    let prof = topo.profile_at(xmid);
    let groove = Topography::groove(&prof, run.scratch.as_ref().unwrap().initial_level);
    let s = summary(&run, Some(groove), 0.0, 1, None);
    let x = s.scratch.clone().unwrap();
    let holes = prof
        .iter()
        .filter(|(y, z)| y.abs() <= 0.5 * x.groove_width_m && !z.is_finite())
        .count();
    println!(
        "deep scratch h_s = 100 µm: {} particles, {} steps, L = {:.1} N, F = {:.1} N, energy error {:.4}, {} deleted, groove depth {:.1} µm, width {:.0} µm, {holes} profile points without a surface",
        s.particles,
        s.steps,
        x.normal_load_mean_N,
        x.tangential_force_mean_N,
        s.energy_balance_error,
        s.deleted_particles,
        1e6 * x.groove_depth_m,
        1e6 * x.groove_width_m
    );
    assert!(
        s.energy_balance_error <= 0.05,
        "energy error {}",
        s.energy_balance_error
    );
    assert!(
        s.deleted_particles as f64 <= 0.01 * s.particles as f64,
        "{} of {} particles deleted",
        s.deleted_particles,
        s.particles
    );
    assert!(
        x.groove_depth_m > 50e-6,
        "groove depth {}",
        x.groove_depth_m
    );
    assert_eq!(holes, 0, "the surface has holes across the groove");
}

/// Stability where methods fail, at the contact: a stiff and heavily damped penalty
/// (α = 4, ζ = 0.5) on the coarse deep scratch at the seed's CFL 1. Without the
/// contact-aware time step (C3, `docs/theory.md` §3) the explicit damper of the surface
/// particles is beyond its stability limit and the run stops in the descent (energy balance
/// error 27 % at step 60); with it the run ends with its books closed within 5 %.
#[test]
fn a_stiff_damped_contact_stays_stable_at_cfl_one() {
    let run = deep_scratch(
        0.6e-3,
        0.2e-3,
        &[
            "indenter.stiffness=4",
            "indenter.damping=0.5",
            "solver.cfl=1.0",
        ],
    );
    let s = summary(&run, None, 0.0, 1, None);
    println!(
        "α = 4, ζ = 0.5, CFL 1: {} steps, energy error {:.4}",
        s.steps, s.energy_balance_error
    );
    assert!(
        s.energy_balance_error <= 0.05,
        "energy error {}",
        s.energy_balance_error
    );
}

/// The coarse deep scratch (h_s = 100 µm = R/2, D/5, half model) of the seed case file over
/// a specimen of `length` and a slide of `slide` (m), with `extra` overrides, run to its end.
fn deep_scratch(length: f64, slide: f64, extra: &[&str]) -> Run {
    let mut overrides: Vec<String> = vec![
        "specimen.finest_spacing=80e-6".into(),
        format!("specimen.scratch_length={length:e}"),
        "specimen.half=true".into(),
        "indenter.start_x=0.1e-3".into(),
        format!("indenter.slide_distance={slide:e}"),
        "indenter.depth=100e-6".into(),
    ];
    overrides.extend(extra.iter().map(|s| s.to_string()));
    let (c, _) = case::parse(&case_text(), "cases/scratch.toml", &overrides).unwrap();
    let mut run = Run::from_recipe(&c).unwrap();
    while !run.finished() {
        if let Err(e) = run.step() {
            panic!(
                "deep scratch {extra:?} stopped at step {}: {e}",
                run.sim.step
            );
        }
    }
    run
}
