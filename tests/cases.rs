//! General scene cases (`scene = "general"`, `fvpm_core::general`): every file in
//! `cases/validation/` parses, validates and builds (the deliberately bad one fails with its
//! named error); short runs of three of them through the general-case API against
//! independent references; bad input gives errors that name the key, never a panic.

use std::path::{Path, PathBuf};

use fvpm_core::case::{self, CaseError};
use fvpm_core::general::GeneralCase;
use fvpm_core::recipe::{self, ParsedCase};
use fvpm_core::run::{Run as GeneralRun, RunError as GeneralError};
use fvpm_core::solver::{Kind, SolverError};
use proptest::prelude::*;

fn validation_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/validation")
}

fn load(name: &str, overrides: &[&str]) -> (GeneralCase, String) {
    let path = validation_dir().join(name);
    let sets: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let l = recipe::load_any(&path, &sets).unwrap();
    match l.case {
        ParsedCase::General(c, _) => (c, l.file.display().to_string()),
        ParsedCase::Scratch(..) => panic!("{name} is not a general case"),
    }
}

fn run_of(name: &str, overrides: &[&str]) -> GeneralRun {
    let (c, file) = load(name, overrides);
    GeneralRun::from_scene(&c, &file).unwrap()
}

#[test]
fn every_validation_case_parses_and_builds() {
    let mut names: Vec<String> = std::fs::read_dir(validation_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    let expected = [
        "bar_energy.toml",
        "cfl_rejected.toml",
        "checkerboard.toml",
        "compression.toml",
        "patch.toml",
        "simple_shear.toml",
        "taylor.toml",
        "taylor_steel.toml",
        "tension.toml",
        "tension_homogeneous.toml",
        "wave_speed.toml",
    ];
    assert_eq!(names, expected);
    for name in &names {
        let (c, file) = load(name, &[]);
        let built = GeneralRun::from_scene(&c, &file);
        if name == "cfl_rejected.toml" {
            match built {
                Err(GeneralError::Solver {
                    source: SolverError::TimeStepTooLarge { dt, limit },
                    ..
                }) => assert!(dt == 1e-7 && dt > limit, "dt {dt} limit {limit}"),
                Err(e) => panic!("{name}: expected TimeStepTooLarge, got {e}"),
                Ok(_) => panic!("{name}: a step above the CFL limit was accepted"),
            }
        } else {
            let run = built.unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!run.sim.particles.is_empty());
            assert_eq!(run.bodies.len(), c.bodies.len());
        }
    }
}

#[test]
fn the_scratch_case_is_still_a_scratch_case() {
    let path = validation_dir().join("../scratch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    match recipe::load_any(&path, &[]).unwrap().case {
        ParsedCase::Scratch(c, t) => {
            assert_eq!(t, text);
            let (direct, _) = case::parse(&text, "scratch.toml", &[]).unwrap();
            assert_eq!(c, direct);
        }
        ParsedCase::General(..) => panic!("scratch.toml read as a general case"),
    }
}

/// The depth rule of a scratch recipe without `finest_spacing` / `refined_radius`: at the
/// seed's 60 µm it is the seed's D/15 and a core of 2.25 a = 321 µm (the seed's was 250 µm);
/// at 20 µm five spacings per contact radius a = √(h(2R − h)) = 87.2 µm; at 2 µm the floor
/// D/30; given keys are kept as given.
#[test]
fn a_scratch_recipe_resolves_its_depth_unless_told_otherwise() {
    let path = validation_dir().join("../scratch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let spec = |over: &[&str]| {
        let over: Vec<String> = over.iter().map(|s| s.to_string()).collect();
        let (c, _) = case::parse(&text, "scratch.toml", &over).unwrap();
        (c.specimen.finest_spacing, c.specimen.refined_radius)
    };
    let rel = |got: f64, want: f64| (got / want - 1.0).abs() < 1e-12;
    let (dx, r) = spec(&[]);
    let a60 = (60e-6f64 * (400e-6 - 60e-6)).sqrt();
    assert!(rel(dx, 400e-6 / 15.0), "60 µm: Δx = {dx:e}");
    assert!(
        rel(r, 2.25 * a60) && (r - 321.3e-6).abs() < 0.1e-6,
        "60 µm: r = {r:e}"
    );
    let (dx, r) = spec(&["indenter.depth=20e-6"]);
    let a20 = (20e-6f64 * (400e-6 - 20e-6)).sqrt();
    assert!(
        rel(dx, a20 / 5.0) && rel(r, 2.25 * a20),
        "20 µm: {dx:e}, {r:e}"
    );
    let (dx, _) = spec(&["indenter.depth=2e-6"]);
    assert!(rel(dx, 400e-6 / 30.0), "2 µm: Δx = {dx:e}");
    let (dx, r) = spec(&[
        "indenter.depth=20e-6",
        "specimen.finest_spacing=30e-6",
        "specimen.refined_radius=300e-6",
    ]);
    assert_eq!((dx, r), (30e-6, 300e-6));
    // a bigger sphere: the rule scales with it
    let (dx, _) = spec(&["indenter.radius=1e-3", "indenter.depth=20e-6"]);
    let a = (20e-6f64 * (2e-3 - 20e-6)).sqrt();
    assert!(rel(dx, (a / 5.0).max(2e-3 / 30.0)), "R = 1 mm: Δx = {dx:e}");
}

/// P-wave speed from E, ν, ρ: M = E(1 − ν)/((1 + ν)(1 − 2ν)), c_p = √(M/ρ).
fn p_wave_speed(e: f64, nu: f64, rho: f64) -> f64 {
    (e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu)) / rho).sqrt()
}

/// Height where the cross-section mean of v_z falls through `level`, scanning down from
/// the top (layers by the lattice index of the centres, linear between layers).
fn front(run: &GeneralRun, dx: f64, level: f64) -> f64 {
    let p = &run.sim.particles;
    let layers =
        p.x.iter()
            .map(|x| (x[2] / dx).floor() as usize)
            .max()
            .unwrap()
            + 1;
    let (mut v, mut z, mut c) = (vec![0.0; layers], vec![0.0; layers], vec![0.0; layers]);
    for (x, vel) in p.x.iter().zip(&p.v) {
        let k = (x[2] / dx).floor() as usize;
        v[k] += vel[2];
        z[k] += x[2];
        c[k] += 1.0;
    }
    for k in (1..layers).rev() {
        let (v1, z1) = (v[k] / c[k], z[k] / c[k]);
        let (v0, z0) = (v[k - 1] / c[k - 1], z[k - 1] / c[k - 1]);
        if v1 < level && v0 >= level {
            return z0 + (level - v0) / (v1 - v0) * (z1 - z0);
        }
    }
    panic!("no front found");
}

#[test]
fn wave_speed_case_front_moves_at_the_p_wave_speed() {
    // reference: c_p = √((K + 4G/3)/ρ) for the seed copper (E = 124 GPa, ν = 0.34,
    // ρ = 8960 kg/m³) = 4615 m/s, within 2 %; the stress behind the front ρ c_p v within 5 %
    let mut run = run_of("wave_speed.toml", &[]);
    let dx = run.scene.bodies[0].spacing.unwrap();
    let cp = p_wave_speed(124e9, 0.34, 8960.0);
    assert!((cp - 4615.0).abs() < 1.0, "c_p {cp}");
    let (t1, t2) = (20.0 * dx / cp, 60.0 * dx / cp);
    run.run_until(t1).unwrap();
    let z1 = front(&run, dx, 0.5);
    run.run_until(t2).unwrap();
    let z2 = front(&run, dx, 0.5);
    let speed = (z2 - z1) / (t2 - t1);
    let err = speed / cp - 1.0;
    println!(
        "wave_speed.toml: front at {speed:.1} m/s vs c_p {cp:.1} m/s ({:+.3} %)",
        100.0 * err
    );
    assert!(err.abs() <= 0.02, "front speed {speed} vs {cp}");
    // a particle 10 layers up, well behind the front
    let p = &run.sim.particles;
    let i = (0..p.len())
        .find(|&i| (p.x[i][2] / dx).floor() as usize == 10)
        .unwrap();
    let szz = -p.stress(i)[2];
    let want = 8960.0 * cp * 1.0;
    assert!(
        ((szz - want) / want).abs() < 0.05,
        "σ_zz {szz:e} vs {want:e}"
    );
}

#[test]
fn tension_homogeneous_case_is_deleted_at_the_table_strain() {
    // validation 5 as a case: ε_p at deletion against ε_f(1/3) = D1 + D2 exp(D3/3) of the
    // case's own damage constants (seed Table 3), within 1 %
    let mut run = run_of("tension_homogeneous.toml", &[]);
    let d = run.scene.bodies[0].material.damage.expect("damage");
    let reference = d.d1 + d.d2 * (d.d3 / 3.0).exp();
    while !run.finished() && run.sim.particles.active[0] {
        run.step().unwrap();
    }
    assert!(!run.sim.particles.active[0], "not deleted by the end time");
    let eps = run.sim.particles.eps_p[0];
    assert!(
        (eps / reference - 1.0).abs() < 0.01,
        "ε_p at deletion {eps} vs ε_f(1/3) = {reference}"
    );
    assert_eq!(run.sim.removed.count, 1);
}

#[test]
fn patch_case_gradient_is_exact_at_interior_particles() {
    // v = b + A x on a jittered lattice: the renormalised gradient is A to 1e-10 relative
    let run = run_of("patch.toml", &[]);
    let a = run.scene.bodies[0].velocity_gradient.unwrap();
    let mut interior = 0;
    for (i, l) in run.sim.velocity_gradient.iter().enumerate() {
        if run.sim.geometry().exposed_area[i] > 0.0 {
            continue;
        }
        interior += 1;
        for r in 0..3 {
            for c in 0..3 {
                assert!(
                    (l[r][c] - a[r][c]).abs() <= 2e-10,
                    "particle {i}: L[{r}][{c}] = {} vs {}",
                    l[r][c],
                    a[r][c]
                );
            }
        }
    }
    assert!(interior >= 64, "{interior} interior particles");
    // the jitter moved the centres off the lattice
    let x0 = run.sim.particles.x[0];
    assert!((x0[0] - 0.5e-4).abs() > 1e-9, "{x0:?}");
}

#[test]
fn checkerboard_case_decays_only_with_the_dissipation() {
    let ratio = |sets: &[&str]| {
        let mut run = run_of("checkerboard.toml", sets);
        let e0 = run.sim.kinetic_energy() + run.sim.elastic_energy();
        // the parity mode is really there: neighbours along x move in opposite directions
        let v = &run.sim.particles.v;
        assert!((v[0][2] + v[64][2]).abs() < 1e-12 && v[0][2].abs() == 0.1);
        while !run.finished() {
            run.step().unwrap();
        }
        assert!(run.sim.step >= 55, "{} steps", run.sim.step);
        (run.sim.kinetic_energy() + run.sim.elastic_energy()) / e0
    };
    let damped = ratio(&[]);
    let undamped = ratio(&["solver.alpha_p=0", "solver.alpha_s=0"]);
    println!("checkerboard.toml: energy left {damped:.4} (damped), {undamped:.4} (undamped)");
    assert!(undamped > 0.5, "{undamped}");
    assert!(damped < 0.05, "{damped}");
}

const SMALL: &str = r#"
scene = "general"
end_time = 1e-8

[[body]]
spacing = 1e-4
[body.box]
lo = [0.0, 0.0, 0.0]
hi = [4e-4, 4e-4, 4e-4]
"#;

fn parse(text: &str, overrides: &[&str]) -> Result<GeneralCase, CaseError> {
    let sets: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match recipe::parse_any(text, "small.toml", &sets)? {
        ParsedCase::General(c, _) => Ok(c),
        ParsedCase::Scratch(..) => panic!("read as a scratch case"),
    }
}

fn build(text: &str, overrides: &[&str]) -> Result<GeneralRun, GeneralError> {
    let c = parse(text, overrides)?;
    GeneralRun::from_scene(&c, "small.toml")
}

fn invalid_key(e: &CaseError) -> &str {
    match e {
        CaseError::Invalid { key, .. } => key,
        e => panic!("expected an invalid value, got {e}"),
    }
}

#[test]
fn the_small_case_builds_and_overrides_reach_array_entries() {
    let run = build(SMALL, &[]).unwrap();
    assert_eq!(run.sim.particles.len(), 64);
    let run = build(SMALL, &["body[0].spacing=2e-4"]).unwrap();
    assert_eq!(run.sim.particles.len(), 8);
    let e = parse(SMALL, &["body[3].spacing=2e-4"]).unwrap_err();
    assert!(
        matches!(&e, CaseError::Override { why, .. } if why.contains("has 1 entries")),
        "{e}"
    );
}

#[test]
fn unknown_key_is_named_with_its_line() {
    let text = SMALL.replace("spacing = 1e-4", "spacing = 1e-4\nspaceing = 2e-4");
    let e = parse(&text, &[]).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, CaseError::Parse { .. }), "{msg}");
    assert!(
        msg.contains("small.toml") && msg.contains("spaceing") && msg.contains("line 7"),
        "{msg}"
    );
}

#[test]
fn bad_values_are_named() {
    let cases: [(&str, &str, &str); 8] = [
        ("spacing = 1e-4", "spacing = -1e-4", "body[0].spacing"),
        ("spacing = 1e-4", "spacing = 3e-4", "body[0].box"),
        ("end_time = 1e-8", "end_time = 0.0", "end_time"),
        ("scene = \"general\"", "scene = \"generic\"", "scene"),
        (
            "spacing = 1e-4",
            "spacing = 1e-4\njitter = 0.3",
            "body[0].jitter",
        ),
        (
            "[body.box]",
            "[body.material]\nelastic = { density = 8960.0, youngs_modulus = 124e9, poisson_ratio = 0.6 }\nstrength = { a = 90e6, b = 292e6, n = 0.31, c = 0.0, eps_dot_0 = 1.0, m = 1.09, t_room = 294.0, t_melt = 1356.0 }\n[body.box]",
            "body[0].material",
        ),
        (
            "[body.box]",
            "[body.cylinder]\naxis = \"z\"\nradius = 1e-3\nlength = 1e-3\n[body.box]",
            "body[0]",
        ),
        (
            "end_time = 1e-8",
            "end_time = 1e-8\n[[fixed]]\nlo = [0.0, 0.0, 0.0]\nhi = [1e-4, 1e-4, -1e-4]",
            "fixed[0].hi",
        ),
    ];
    for (from, to, key) in cases {
        let text = SMALL.replace(from, to);
        let e = match build(&text, &[]) {
            Err(GeneralError::Case(e)) => e,
            Err(e) => panic!("{to}: expected a case error, got {e}"),
            Ok(_) => panic!("{to}: accepted"),
        };
        assert_eq!(invalid_key(&e), key, "{to}: {e}");
        assert!(e.to_string().starts_with("small.toml: "), "{e}");
    }
}

#[test]
fn overlapping_bodies_and_empty_regions_are_named() {
    let two = format!(
        "{SMALL}\n[[body]]\nspacing = 1e-4\n[body.box]\nlo = [3e-4, 0.0, 0.0]\nhi = [7e-4, 4e-4, 4e-4]\n"
    );
    let e = match build(&two, &[]) {
        Err(GeneralError::Case(e)) => e,
        _ => panic!("overlap accepted"),
    };
    assert_eq!(invalid_key(&e), "body[1]");
    assert!(e.to_string().contains("overlaps body[0]"), "{e}");
    // side by side is fine
    let run = build(
        &two,
        &[
            "body[1].box.lo=[4e-4, 0.0, 0.0]",
            "body[1].box.hi=[8e-4, 4e-4, 4e-4]",
        ],
    )
    .unwrap();
    assert_eq!(run.sim.particles.len(), 128);
    let empty = format!("{SMALL}\n[[fixed]]\nlo = [1.0, 1.0, 1.0]\nhi = [2.0, 2.0, 2.0]\n");
    let e = match build(&empty, &[]) {
        Err(GeneralError::Case(e)) => e,
        _ => panic!("empty region accepted"),
    };
    assert_eq!(invalid_key(&e), "fixed[0]");
    assert!(e.to_string().contains("no particle"), "{e}");
}

#[test]
fn held_regions_tools_and_planes_reach_the_solver() {
    let text = format!(
        "{SMALL}
[[fixed]]
lo = [0.0, 0.0, 0.0]
hi = [4e-4, 4e-4, 1e-4]
[[fixed]]
lo = [0.0, 0.0, 3e-4]
hi = [4e-4, 4e-4, 4e-4]
components = [\"z\"]
velocity = [0.0, 0.0, -1.0]
ramp_time = 1e-8
[[tool]]
velocity = [0.0, 0.0, -1.0]
[tool.sphere]
radius = 1e-4
centre = [2e-4, 2e-4, 6e-4]
[[symmetry_plane]]
axis = \"x\"
position = 0.0
body_above = true
"
    );
    let mut run = build(&text, &[]).unwrap();
    assert_eq!(run.fixed_count, 16);
    assert_eq!(run.prescribed_count, 16);
    assert_eq!(run.sim.tools.len(), 1);
    assert_eq!(run.sim.planes.len(), 1);
    // the ramped group starts at rest and reaches −1 m/s by the end of the ramp
    assert_eq!(run.sim.groups[0].velocity, [0.0; 3]);
    while !run.finished() {
        run.step().unwrap();
    }
    let top = (0..64).find(|&i| run.sim.particles.x[i][2] > 3e-4).unwrap();
    assert!(
        run.sim.particles.v[top][2] < -0.9,
        "{:?}",
        run.sim.particles.v[top]
    );
    assert!(run.probes.history.as_ref().unwrap().rows.len() as u64 == run.sim.step + 1);
    let csv = run
        .probes
        .history
        .as_ref()
        .unwrap()
        .csv(run.sim.tools.len());
    assert!(csv.starts_with("t_s,step,dt_s,kinetic_J"));
    assert!(csv.lines().next().unwrap().ends_with("tool0_fz_N"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Garbage values in any key of a case: an error or a case, never a panic.
    #[test]
    fn parsing_and_building_never_panic(
        key in prop::sample::select(vec![
            "end_time", "body[0].spacing", "body[0].h_over_dx", "body[0].jitter",
            "body[0].box.lo", "body[0].box.hi", "body[0].velocity", "solver.cfl",
            "solver.dt", "output.interval", "body[0].cylinder", "body[0].velocity_cosine",
            "fixed", "tool", "symmetry_plane", "scene", "body",
        ]),
        value in prop::sample::select(vec![
            "-1.0", "0.0", "nan", "inf", "1e300", "1e-300", "[1.0, 2.0]", "\"x\"", "true",
            "[nan, 0.0, 0.0]", "[-1.0, -1.0, -1.0]", "{}", "[]", "2e-4", "0.25",
            "{ axis = \"z\", radius = 1e-4, length = 4e-4 }",
            "[{ lo = [0.0, 0.0, 0.0], hi = [1.0, 1.0, 1.0] }]",
            "[{ sphere = { radius = -1.0 } }]",
        ]),
    ) {
        let item = format!("{key}={value}");
        if let Ok(c) = parse(SMALL, &[item.as_str()]) {
            // small enough to build: every lattice here has at most 64 cells at 1e-4
            let n: f64 = c.bodies.iter().map(|b| {
                let dx = b.spacing.unwrap_or(1.0);
                b.cuboid.map(|q| (0..3).map(|a| (q.hi[a] - q.lo[a]) / dx).product()).unwrap_or(1.0)
            }).sum();
            if n < 1e4 {
                let _ = GeneralRun::from_scene(&c, "small.toml");
            }
        }
    }
}

#[test]
fn a_scratch_specimen_body_is_the_scratch_specimen() {
    // the general body reuses scene::scratch_specimen: same particles, same fixed hulls,
    // and the half model's mirror plane y = 0
    let text = r#"
scene = "general"
end_time = 1e-8
[[body]]
[body.scratch_specimen]
finest_spacing = 80e-6
refined_radius = 250e-6
total_radius = 0.5e-3
scratch_length = 0.6e-3
half = true
"#;
    let run = build(text, &[]).unwrap();
    let params = fvpm_core::scene::ScratchSpecimenParams {
        finest_spacing: 80e-6,
        refined_radius: 250e-6,
        total_radius: 0.5e-3,
        scratch_length: 0.6e-3,
        half: true,
        ..Default::default()
    };
    let spec = fvpm_core::scene::scratch_specimen(&params).unwrap();
    assert_eq!(run.sim.particles.len(), spec.len());
    assert_eq!(run.fixed_count, spec.fixed.iter().filter(|&&f| f).count());
    assert_eq!(run.sim.planes.len(), 1);
    assert_eq!(run.sim.planes[0].axis, 1);
    // a spacing of its own is refused: the specimen sets it
    let e = parse(
        &text.replace(
            "[body.scratch_specimen]",
            "spacing = 1e-4\n[body.scratch_specimen]",
        ),
        &[],
    )
    .unwrap_err();
    assert_eq!(invalid_key(&e), "body[0].spacing");
}

#[test]
fn taylor_case_builds_the_taylor_bar_of_the_test() {
    // the same particles, velocities, masses and options as fvpm_core::taylor::TaylorBar
    // with the case's parameters (h = 0.75Δx, the solver's defaults); the case's wall is
    // the mirror plane through layer 0, the bar's a roller layer. The bar picks its layer
    // count near R0/Δx = 4 for the best cross-section area (42 layers where the case file
    // has 41), so the case is given the bar's spacing, n layers of length nΔx from −Δx/2.
    let params = fvpm_core::taylor::TaylorParams {
        per_radius: 4.0,
        h_over_dx: 0.75,
        ..Default::default()
    };
    let bar = fvpm_core::taylor::TaylorBar::new(&params).unwrap();
    let layers = (params.length / bar.dx + 0.5).round();
    let sets = [
        format!("body[0].spacing={:e}", bar.dx),
        format!("body[0].cylinder.length={:e}", layers * bar.dx),
        format!("body[0].cylinder.base=[0,0,{:e}]", -0.5 * bar.dx),
    ];
    let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    let run = run_of("taylor.toml", &sets);
    let (a, b) = (&run.sim.particles, &bar.sim.particles);
    assert_eq!(a.len(), b.len());
    assert!((run.scene.bodies[0].spacing.unwrap() - bar.dx).abs() < 1e-15);
    for i in 0..a.len() {
        for c in 0..3 {
            assert!(
                (a.x[i][c] - b.x[i][c]).abs() < 1e-15,
                "x[{i}]: {:?} vs {:?}",
                a.x[i],
                b.x[i]
            );
        }
        assert!((a.h[i] / b.h[i] - 1.0).abs() < 1e-12, "h[{i}]");
        // both give the layer on the wall half a cell (the half below the wall is not the
        // bar's, M1): the bar by its roller rule, the case because the particle lies on
        // the mirror plane and shares its cell with its image
        assert!((a.mass[i] / b.mass[i] - 1.0).abs() < 1e-12, "mass[{i}]");
        // the wall differs: the bar holds layer 0 along z, the case mirrors the body
        let wall = b.x[i][2].abs() < 1e-9;
        // the bar's roller layer starts at rest; the case's layer on the plane starts with
        // the body and is held on the plane (S6′) from its first step
        if wall {
            assert_eq!(a.v[i], [0.0, 0.0, -227.0], "v[{i}]");
            assert_eq!(b.v[i], [0.0; 3], "bar v[{i}]");
        } else {
            assert_eq!(a.v[i], b.v[i], "v[{i}]");
        }
        assert_eq!(a.kind[i], Kind::Free, "kind[{i}]");
        assert_eq!(b.kind[i] != Kind::Free, wall, "bar kind[{i}]");
    }
    assert_eq!(run.sim.materials, bar.sim.materials);
    assert_eq!(run.sim.options, bar.sim.options);
    assert!(run.sim.groups.is_empty() && bar.sim.planes.is_empty());
    assert_eq!(run.sim.planes.len(), 1);
    assert!(run.sim.tools.is_empty());
}

#[test]
fn compression_case_follows_johnson_cook_to_a_tenth() {
    // the first part of compression.toml (to ε_p ≈ 0.13, 4 µs): the volume-averaged
    // σ_xx − σ_zz against A + B ε_p^n of the seed's Table 2 (A = 90 MPa, B = 292 MPa,
    // n = 0.31) within 1 %, ε_p = ln(l0/l) − σ/E from the platen's position l
    let mut run = run_of("compression.toml", &["end_time=4e-6"]);
    let (a, b, n, young) = (90e6, 292e6, 0.31, 124e9);
    let l0 = 6e-4;
    let (mut next, mut checked, mut worst) = (0.02, 0, 0.0f64);
    while !run.finished() {
        run.step().unwrap();
        let p = &run.sim.particles;
        let (mut num, mut vol) = (0.0, 0.0);
        for i in 0..p.len() {
            let s = p.stress(i);
            let w = p.mass[i] / p.rho[i];
            num += w * (s[0] - s[2]);
            vol += w;
        }
        let stress = num / vol;
        let eps = (l0 / run.sim.planes[3].position).ln() - stress / young;
        if eps >= next {
            let err = stress / (a + b * eps.powf(n)) - 1.0;
            worst = worst.max(err.abs());
            checked += 1;
            next += 0.02;
        }
    }
    println!(
        "compression.toml to {:.2e} s: {checked} samples, worst |σ/(A + B ε_p^n) − 1| {:.3} %, energy balance {:.2e}",
        run.sim.time,
        100.0 * worst,
        run.sim.energies.relative_error()
    );
    assert!(checked >= 5, "{checked} samples");
    assert!(worst <= 0.01, "true stress misses A + B ε_p^n by {worst}");
    assert!(run.sim.energies.relative_error() <= 0.01);
}

#[test]
fn tension_case_is_the_tension_test_set_up() {
    // tests/tension.rs: 4 × 4 × 20 at Δx = 0.1 mm, v_z = v0 (z − zc)/(zc − Δx/2) with
    // v0 = 10 m/s and zc = 1 mm, layer 10 with A = 81 MPa, grips holding ±v0 on the end layers
    let run = run_of("tension.toml", &[]);
    let p = &run.sim.particles;
    assert_eq!(p.len(), 320);
    let (v0, zc, half) = (10.0, 1e-3, 0.95e-3);
    let mut grips = 0;
    for i in 0..p.len() {
        let z = p.x[i][2];
        let want = v0 * (z - zc) / half;
        assert!(
            (p.v[i][2] - want).abs() < 1e-9,
            "v_z at z = {z}: {} vs {want}",
            p.v[i][2]
        );
        let layer = (z / 1e-4).floor() as usize;
        let a = run.sim.materials[p.material[i] as usize].strength.a;
        assert_eq!(a, if layer == 10 { 81e6 } else { 90e6 }, "layer {layer}");
        if let fvpm_core::solver::Kind::Prescribed(g) = p.kind[i] {
            let bc = run.sim.groups[g as usize];
            assert!(layer == 0 || layer == 19, "layer {layer} held");
            assert_eq!(bc.mask, [true; 3]);
            assert_eq!(bc.velocity[2], if layer == 0 { -v0 } else { v0 });
            grips += 1;
        }
    }
    assert_eq!(grips, 32);
    assert!(run.sim.options.damage_deletion);
    assert_eq!(run.sim.materials[0].damage.unwrap().d1, 0.4);
}

/// `[material.heating]` in a scratch case: parsed with β defaulting to 0.9, and an
/// impossible Taylor–Quinney coefficient is named by its key.
#[test]
fn heating_is_parsed_and_bad_heating_is_named() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/scratch.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let seed = case::parse(&text, "scratch.toml", &[]).unwrap().0;
    assert!(
        seed.material.heating.is_none(),
        "the seed case is isothermal"
    );
    let heated = format!("{text}\n[material.heating]\nspecific_heat = 385.0\n");
    let (c, _) = case::parse(&heated, "scratch.toml", &[]).unwrap();
    let h = c.material.heating.expect("heating");
    assert_eq!((h.specific_heat, h.taylor_quinney), (385.0, 0.9));
    for (bad, key) in [
        ("taylor_quinney = 1.5", "heating.taylor_quinney"),
        ("specific_heat = 0.0", "heating.specific_heat"),
    ] {
        let t = format!("{text}\n[material.heating]\nspecific_heat = 385.0\n{bad}\n");
        let t = t.replace(
            "specific_heat = 385.0\nspecific_heat = 0.0",
            "specific_heat = 0.0",
        );
        let e = case::parse(&t, "scratch.toml", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("scratch.toml") && e.contains(key), "{bad}: {e}");
    }
}
