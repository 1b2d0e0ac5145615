//! Validation of the elasto-plastic FVPM solver against independent references
//! (issue: the solver, tests 1–8). Each test states its reference and tolerance.

use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation, SolverError, SymmetryPlane, VelocityBc};
use fvpm_tests::Rng;

/// Centres of an nx × ny × nz lattice of spacing dx with its low corner cell at the origin.
fn lattice(nx: usize, ny: usize, nz: usize, dx: f64) -> Vec<[f64; 3]> {
    let mut x = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                x.push([
                    (i as f64 + 0.5) * dx,
                    (j as f64 + 0.5) * dx,
                    (k as f64 + 0.5) * dx,
                ]);
            }
        }
    }
    x
}

fn setup(x: Vec<[f64; 3]>, dx: f64, material: Material) -> Setup {
    let n = x.len();
    Setup {
        h: vec![0.75 * dx; n],
        v: vec![[0.0; 3]; n],
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![material],
        x,
        cell_volume: vec![dx * dx * dx; n],
        ..Default::default()
    }
}

fn elastic_copper() -> Material {
    let mut m = Material::copper_seed();
    m.strength.a = 1e12; // never yields
    m.damage = None;
    m
}

#[test]
fn patch_test_linear_velocity_gives_exact_gradient() {
    // Test 6: with v = A x + b the renormalised gradient is A at every interior particle
    // (free-surface particles use the Green–Gauss form by design), to 1e-10 relative.
    let mut rng = Rng::new(3);
    let dx = 1e-4;
    let mut x = lattice(6, 6, 6, dx);
    for p in x.iter_mut() {
        for c in p.iter_mut() {
            *c += rng.range(-0.2, 0.2) * dx;
        }
    }
    let a = [[1.0, 2.0, -0.5], [0.3, -1.0, 0.7], [-2.0, 0.1, 0.4]];
    let mut s = setup(x.clone(), dx, elastic_copper());
    s.v = x
        .iter()
        .map(|p| std::array::from_fn(|r| 0.25 + a[r][0] * p[0] + a[r][1] * p[1] + a[r][2] * p[2]))
        .collect();
    let sim = Simulation::new(s).unwrap();
    let scale = 2.0;
    let mut interior = 0;
    for (i, l) in sim.velocity_gradient.iter().enumerate() {
        if sim.geometry().exposed_area[i] > 0.0 {
            continue;
        }
        interior += 1;
        for r in 0..3 {
            for c in 0..3 {
                assert!(
                    (l[r][c] - a[r][c]).abs() <= 1e-10 * scale,
                    "particle {i}: L[{r}][{c}] = {} vs {}",
                    l[r][c],
                    a[r][c]
                );
            }
        }
    }
    assert!(interior >= 64, "{interior} interior particles checked");
}

#[test]
fn momentum_is_conserved_to_round_off() {
    // Test 3a: no external force, random velocities: Σ m v constant up to round-off.
    let mut rng = Rng::new(7);
    let dx = 1e-4;
    let mut x = lattice(6, 5, 4, dx);
    for p in x.iter_mut() {
        for c in p.iter_mut() {
            *c += rng.range(-0.15, 0.15) * dx;
        }
    }
    let n = x.len();
    let mut s = setup(x, dx, Material::copper_seed());
    s.v = (0..n)
        .map(|_| {
            [
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
            ]
        })
        .collect();
    let mut sim = Simulation::new(s).unwrap();
    let p0 = sim.momentum();
    let scale: f64 = (0..n)
        .map(|i| sim.particles.mass[i] * sim.particles.v[i].iter().map(|c| c.abs()).sum::<f64>())
        .sum();
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let p1 = sim.momentum();
    for a in 0..3 {
        assert!(
            (p1[a] - p0[a]).abs() <= 1e-12 * scale,
            "momentum {a}: {} → {} (scale {scale:e})",
            p0[a],
            p1[a]
        );
    }
}

#[test]
fn checkerboard_mode_decays_under_default_dissipation() {
    // Test 8: the parity mode v_j = ±v0 is invisible to the central gradient (theory
    // §4.4), so without dissipation it keeps its energy; the default Riemann dissipation
    // must remove most of it within a few wave transits of one particle.
    let dx = 1e-4;
    let run = |alpha: f64| {
        let x = lattice(8, 8, 8, dx);
        let mut s = setup(x.clone(), dx, elastic_copper());
        s.v = (0..x.len())
            .map(|i| {
                let (a, b, c) = (i % 8, (i / 8) % 8, i / 64);
                let sgn = if (a + b + c) % 2 == 0 { 1.0 } else { -1.0 };
                [0.0, 0.0, 0.1 * sgn]
            })
            .collect();
        if alpha >= 0.0 {
            s.options.alpha_p = alpha;
            s.options.alpha_s = alpha;
        }
        let mut sim = Simulation::new(s).unwrap();
        let e0 = sim.kinetic_energy() + sim.elastic_energy();
        for _ in 0..60 {
            sim.step().unwrap();
        }
        (sim.kinetic_energy() + sim.elastic_energy()) / e0
    };
    let undamped = run(0.0);
    let damped = run(-1.0);
    assert!(
        undamped > 0.5,
        "without dissipation the mode keeps its energy: {undamped}"
    );
    assert!(
        damped < 0.05,
        "default dissipation leaves {damped} of the energy"
    );
}

#[test]
fn time_step_above_the_cfl_limit_is_rejected() {
    // Test 7: a fixed step above the CFL = 1 limit is an error, not a run to NaN.
    let dx = 1e-4;
    let s = setup(lattice(4, 4, 4, dx), dx, Material::copper_seed());
    let limit = Simulation::new(s.clone()).unwrap().stable_dt(1.0);
    let mut bad = s.clone();
    bad.options.dt = Some(3.0 * limit);
    match Simulation::new(bad) {
        Err(SolverError::TimeStepTooLarge { dt, limit: l }) => {
            assert!(dt > l);
        }
        other => panic!("expected TimeStepTooLarge, got {other:?}"),
    }
    let mut bad = s;
    bad.options.cfl = 1.5;
    assert!(matches!(
        Simulation::new(bad),
        Err(SolverError::BadOption { key: "cfl", .. })
    ));
}

#[test]
fn blow_up_is_detected_named_and_rolled_back() {
    // A particle driven faster than sound is an instability: the step fails with an error
    // naming the step, the particle and the quantity, and the state stays at the last
    // good step. A NaN is named the same way.
    let dx = 1e-4;
    let mut s = setup(lattice(4, 4, 4, dx), dx, Material::copper_seed());
    s.groups = vec![VelocityBc::all([0.0; 3])];
    s.kind[17] = Kind::Prescribed(0);
    let mut sim = Simulation::new(s).unwrap();
    sim.step().unwrap();
    sim.groups[0].velocity = [0.0, 1e4, 0.0]; // above c_p = 4615 m/s
    let before = sim.particles.clone();
    let err = sim.step().unwrap_err();
    match err {
        SolverError::TooFast { step, particle, .. } => {
            assert_eq!(step, 2);
            assert_eq!(particle, 17);
        }
        e => panic!("expected TooFast, got {e}"),
    }
    assert_eq!(sim.step, 1);
    assert_eq!(sim.particles, before);
    sim.groups[0].velocity = [0.0; 3];
    sim.particles.v[5][0] = f64::NAN;
    let msg = sim.step().unwrap_err().to_string();
    assert!(
        msg.contains("particle 5") && msg.contains("non-finite"),
        "{msg}"
    );
    assert_eq!(sim.step, 1);
}

/// Position along z where the cross-section mean of v_z crosses `level` (linear
/// interpolation between layers), scanning from the top down.
fn front(sim: &Simulation, nx: usize, nz: usize, level: f64) -> f64 {
    let layer = nx * nx;
    let mean = |k: usize| -> (f64, f64) {
        let (mut v, mut z) = (0.0, 0.0);
        for i in k * layer..(k + 1) * layer {
            v += sim.particles.v[i][2];
            z += sim.particles.x[i][2];
        }
        (v / layer as f64, z / layer as f64)
    };
    for k in (1..nz).rev() {
        let (v1, z1) = mean(k);
        let (v0, z0) = mean(k - 1);
        if v1 < level && v0 >= level {
            return z0 + (level - v0) / (v1 - v0) * (z1 - z0);
        }
    }
    panic!("no front found");
}

#[test]
fn elastic_wave_speed_in_a_confined_column() {
    // Test 1: uniaxial strain (lateral velocities held at 0), the bottom layer driven at
    // 1 m/s: the front (half amplitude) travels at c_p = √((K + 4G/3)/ρ) = 4615 m/s
    // (seed copper), within 2 % (validation-data §6.1, T3a).
    let dx = 1e-4;
    let (nx, nz) = (3, 80);
    let x = lattice(nx, nx, nz, dx);
    let n = x.len();
    let mut s = setup(x, dx, Material::copper_seed());
    s.groups = vec![
        VelocityBc {
            mask: [true, true, false],
            velocity: [0.0; 3],
        },
        VelocityBc::all([0.0, 0.0, 1.0]),
    ];
    s.kind = (0..n)
        .map(|i| {
            if i < nx * nx {
                Kind::Prescribed(1)
            } else {
                Kind::Prescribed(0)
            }
        })
        .collect();
    let cp = s.materials[0].elastic.p_wave_speed();
    let mut sim = Simulation::new(s).unwrap();
    let t1 = 20.0 * dx / cp;
    let t2 = 60.0 * dx / cp;
    sim.run_until(t1).unwrap();
    let z1 = front(&sim, nx, nz, 0.5);
    sim.run_until(t2).unwrap();
    let z2 = front(&sim, nx, nz, 0.5);
    let speed = (z2 - z1) / (t2 - t1);
    let err = (speed - cp) / cp;
    println!(
        "front speed {speed:.1} m/s vs c_p {cp:.1} m/s: error {:.3} %",
        100.0 * err
    );
    assert!(err.abs() <= 0.02, "front speed {speed} vs {cp}");
    // the stress behind the front is ρ c_p v (41.4 MPa at 1 m/s), within 5 %
    let k = 10 * nx * nx + 1;
    let szz = -sim.particles.stress(k)[2];
    let want = s_rho(&sim) * cp * 1.0;
    assert!(
        ((szz - want) / want).abs() < 0.05,
        "σ_zz = {szz:e} vs ρ c v = {want:e}"
    );
}

fn s_rho(sim: &Simulation) -> f64 {
    sim.materials[0].elastic.density
}

#[test]
fn mirror_plane_half_bar_matches_the_full_bar() {
    // Symmetry plane (S6): the first axial mode of the free–free bar is antisymmetric about
    // its middle (v_z = 0 there), so the half bar z < L/2 with a mirror plane at z = L/2 is
    // the same problem. References: the full bar's velocities (every particle of the half,
    // after half a period, within 1e-9 v0: the same to round-off) and energy conservation
    // (1 % over 10 periods). (Later the two runs part: the mirror pairs' lateral faces
    // coincide exactly, and round-off flips their order differently in the two runs, as
    // any coincident faces do; `docs/solver-study.md`.)
    let dx = 1e-4;
    let (nx, nz) = (3, 24);
    let len = nz as f64 * dx;
    let v0 = 0.1;
    let mode = |x: &Vec<[f64; 3]>| -> Vec<[f64; 3]> {
        x.iter()
            .map(|p| [0.0, 0.0, v0 * (std::f64::consts::PI * p[2] / len).cos()])
            .collect()
    };
    let full_x = lattice(nx, nx, nz, dx);
    let mut full = setup(full_x.clone(), dx, elastic_copper());
    full.v = mode(&full_x);
    let half_x = lattice(nx, nx, nz / 2, dx);
    let nh = half_x.len();
    let mut half = setup(half_x.clone(), dx, elastic_copper());
    half.v = mode(&half_x);
    half.planes = vec![SymmetryPlane {
        axis: 2,
        position: 0.5 * len,
        body_above: false,
        velocity: 0.0,
    }];
    let cbar = full.materials[0].elastic.bar_wave_speed();
    let period = 2.0 * len / cbar;
    // the solver's tie-break of coincident faces perturbs h by particle index, which is not
    // mirror-symmetric; give both bars the same mirror-symmetric perturbation instead
    let tie = |x: &[f64; 3]| {
        let k = (x[2] / dx).floor() as usize;
        let key = (x[0] / dx) as u64 + 3 * (x[1] / dx) as u64 + 9 * k.min(nz - 1 - k) as u64;
        let r = key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
        0.75 * dx * (1.0 + 1e-3 * (r as f64 / (1u64 << 53) as f64 - 0.5))
    };
    full.h = full_x.iter().map(tie).collect();
    half.h = half_x.iter().map(tie).collect();
    full.options.h_tiebreak = 0.0;
    half.options.h_tiebreak = 0.0;
    // fixed boxes: with boxes that follow the stretch (the defaults) the two runs agree to
    // 1.6e-12 v0 for 199 of the 200 steps, and then a face-order flip that round-off times
    // differently in the two runs parts them by 1.3e-5 v0 (the flip this test's comment
    // names, brought forward); the images with those boxes are checked by the half and full
    // scratch models (tests/scratch.rs)
    full.options.h_follows_stretch = false;
    half.options.h_follows_stretch = false;
    let mut full = Simulation::new(full).unwrap();
    let mut half = Simulation::new(half).unwrap();
    // the same step in both (the full bar's), so that the two runs are comparable
    half.options.dt = Some(full.dt);
    full.options.dt = Some(full.dt);
    half.dt = full.dt;
    full.run_until(0.5 * period).unwrap();
    half.run_until(0.5 * period).unwrap();
    let worst_v = (0..nh)
        .map(|i| {
            (0..3)
                .map(|a| (half.particles.v[i][a] - full.particles.v[i][a]).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
        / v0;
    let e0 = half.energies.initial;
    let mut worst_e: f64 = 0.0;
    for k in 3..=40 {
        half.run_until(k as f64 * period / 4.0).unwrap();
        let e = half.kinetic_energy() + half.elastic_energy();
        worst_e = worst_e.max(((e - e0) / e0).abs());
    }
    println!(
        "half bar with a mirror plane: worst velocity difference from the full bar {:.3e} v0 after half a period, energy change over 10 periods {:.3} %",
        worst_v,
        100.0 * worst_e
    );
    assert!(worst_v <= 1e-9, "half and full bars differ by {worst_v} v0");
    assert!(worst_e <= 0.01, "energy changed by {worst_e}");
}

#[test]
fn elastic_bar_vibration_keeps_its_energy() {
    // Test 3b: a free–free bar in its first axial mode (v_z = v0 cos(πz/L), no stress) keeps
    // kinetic + elastic energy within 1 % over 10 periods (T = 2L/c_bar).
    let dx = 1e-4;
    let (nx, nz) = (3, 24);
    let x = lattice(nx, nx, nz, dx);
    let len = nz as f64 * dx;
    let mut s = setup(x.clone(), dx, elastic_copper());
    s.v = x
        .iter()
        .map(|p| [0.0, 0.0, 0.1 * (std::f64::consts::PI * p[2] / len).cos()])
        .collect();
    let cbar = s.materials[0].elastic.bar_wave_speed();
    let period = 2.0 * len / cbar;
    let mut sim = Simulation::new(s).unwrap();
    let e0 = sim.kinetic_energy() + sim.elastic_energy();
    let mut worst: f64 = 0.0;
    for k in 1..=40 {
        sim.run_until(k as f64 * period / 4.0).unwrap();
        let e = sim.kinetic_energy() + sim.elastic_energy();
        worst = worst.max(((e - e0) / e0).abs());
    }
    println!(
        "worst energy change over 10 periods: {:.3} %",
        100.0 * worst
    );
    assert!(worst <= 0.01, "energy changed by {worst}");
}

#[test]
fn homogeneous_compression_follows_johnson_cook() {
    // Test 2: a 6³ cube compressed by a frictionless platen: an eighth model, with
    // symmetry planes x = 0, y = 0, z = 0 (S6) and the platen a symmetry plane moving down
    // at z = l(t) (a frictionless rigid platen), its speed ramped up over 2 µs (≈ 15 P-wave
    // transits) so that the loading is quasi-static. Reference: the true stress–plastic
    // strain curve A + B ε_p^n (seed Table 2) within 1 % up to ε_p = 0.5, where the true
    // stress is the volume average of σ_xx − σ_zz (= platen force / current area in
    // equilibrium) and ε_p = ln(l0/l) − σ/E from the platen's position. Also checked: the
    // mean particle ε_p against the platen's (2 %), and the energy books (1 %). Printed,
    // not asserted: the worst
    // interior particle's σ_xx − σ_zz against its own A + B ε_p,i^n (local departures
    // from a uniaxial state).
    let dx = 1e-4;
    let m = 6;
    let x = lattice(m, m, m, dx);
    let n = x.len();
    let rate = 4.0e4; // 1/s, C = 0 so the rate does not matter
    let l0 = m as f64 * dx;
    let v0 = rate * l0;
    let ramp = 2e-6;
    let mut mat = Material::copper_seed();
    mat.damage = None;
    let jc = mat.strength;
    let young = mat.elastic.youngs_modulus;
    let mut s = setup(x, dx, mat);
    let plane = |axis, position, body_above| SymmetryPlane {
        axis,
        position,
        body_above,
        velocity: 0.0,
    };
    s.planes = vec![
        plane(0, 0.0, true),
        plane(1, 0.0, true),
        plane(2, 0.0, true),
        plane(2, l0, false),
    ];
    let mut sim = Simulation::new(s).unwrap();
    let (mut checked, mut worst_macro, mut worst_local, mut worst_strain) =
        (0, 0.0f64, 0.0f64, 0.0f64);
    let mut next = 0.02;
    while sim.time < ramp + 0.52 / rate {
        let f = if sim.time < ramp {
            0.5 * (1.0 - (std::f64::consts::PI * sim.time / ramp).cos())
        } else {
            1.0
        };
        sim.planes[3].velocity = -v0 * f;
        sim.step().unwrap();
        let (mut num, mut vol, mut local, mut ep) = (0.0, 0.0, 0.0f64, 0.0);
        for i in 0..n {
            let st = sim.particles.stress(i);
            let w = sim.particles.mass[i] / sim.particles.rho[i];
            num += w * (st[0] - st[2]);
            vol += w;
            let e = sim.particles.eps_p[i];
            if sim.geometry().exposed_area[i] == 0.0 {
                let y = jc.a + jc.b * e.powf(jc.n);
                local = local.max(((st[0] - st[2]) / y - 1.0).abs());
            }
            ep += e;
        }
        let stress = num / vol;
        let eps = (l0 / sim.planes[3].position).ln() - stress / young;
        if eps >= next && eps <= 0.5 {
            let y = jc.a + jc.b * eps.powf(jc.n);
            let err = stress / y - 1.0;
            let strain_err = ep / n as f64 / eps - 1.0;
            println!(
                "ε_p {eps:.3}: true stress {:.2} MPa, A + B ε_p^n {:.2} MPa ({:+.3} %), worst interior particle {:.3} %, mean particle ε_p {:+.3} %",
                stress / 1e6,
                y / 1e6,
                100.0 * err,
                100.0 * local,
                100.0 * strain_err
            );
            worst_macro = worst_macro.max(err.abs());
            worst_local = worst_local.max(local);
            worst_strain = worst_strain.max(strain_err.abs());
            checked += 1;
            next += 0.04;
        }
    }
    println!(
        "worst |true stress / (A + B ε_p^n) − 1| {:.3} %, worst interior particle {:.2} %, energy balance error {:.2e}",
        100.0 * worst_macro,
        100.0 * worst_local,
        sim.energies.relative_error()
    );
    eprintln!("{:?}", sim.energies);
    assert!(checked >= 10);
    assert!(
        worst_macro <= 0.01,
        "true stress misses A + B ε_p^n by {worst_macro}"
    );
    assert!(
        worst_strain <= 0.02,
        "particle plastic strain misses the platen's by {worst_strain}"
    );
    // and the books close: the platen's work (S6) = plastic work + elastic + kinetic
    assert!(
        sim.energies.relative_error() <= 0.01,
        "energy balance error {}",
        sim.energies.relative_error()
    );
}

/// A 8×8×4 block (bottom layer fixed) under a sphere that presses in and slides at
/// 100 m/s, for `steps` steps, with the given material.
fn indented_block(material: Material, steps: usize) -> Simulation {
    use fvpm_core::contact::{Motion, Sphere, Tool};
    let dx = 1e-4;
    let x = lattice(8, 8, 4, dx);
    let kind = x
        .iter()
        .map(|p| if p[2] < dx { Kind::Fixed } else { Kind::Free })
        .collect();
    let r = 3.0 * dx;
    // the material surface (C1′): half a cell above the top layer's centres at 3.5Δx
    let top = 4.0 * dx;
    let mut s = setup(x, dx, material);
    s.kind = kind;
    s.tools = vec![Tool::Sphere(Sphere {
        radius: r,
        centre: [3.0 * dx, 4.0 * dx, top + r - 0.05 * dx],
        velocity: [0.0; 3],
        motion: Motion::Constant([60.0, 0.0, -80.0]),
        stiffness: 1.0,
        damping: 0.1,
        friction: 0.0,
    })];
    s.options.damage_deletion = false;
    let mut sim = Simulation::new(s).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    sim
}

#[test]
fn damage_without_deletion_leaves_the_mechanics_bit_identical() {
    // Optional physics "off" must cost nothing and change nothing: JC damage accumulated
    // without deletion does not feed back, so a run with the seed's damage model and
    // `damage_deletion = false` has the same state, bit for bit, as one without a damage
    // model (which evaluates neither the triaxiality nor the failure strain).
    let mut off = Material::copper_seed();
    off.damage = None;
    let on = Material::copper_seed();
    let a = indented_block(off, 60);
    let b = indented_block(on, 60);
    let (pa, pb) = (&a.particles, &b.particles);
    let plastic = pb.eps_p.iter().filter(|&&e| e > 0.0).count();
    assert!(
        plastic > 10,
        "the indentation is plastic ({plastic} particles)"
    );
    assert!(pb.damage.iter().any(|&d| d > 0.0), "damage accumulated");
    assert!(pa.damage.iter().all(|&d| d == 0.0));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let bits3 = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    let bits6 = |v: &[[f64; 6]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits3(&pa.x), bits3(&pb.x));
    assert_eq!(bits3(&pa.v), bits3(&pb.v));
    assert_eq!(bits(&pa.rho), bits(&pb.rho));
    assert_eq!(bits(&pa.pressure), bits(&pb.pressure));
    assert_eq!(bits6(&pa.s), bits6(&pb.s));
    assert_eq!(bits(&pa.eps_p), bits(&pb.eps_p));
    assert_eq!(bits(&pa.eps_dot_p), bits(&pb.eps_dot_p));
    assert_eq!(bits3(&a.tool_forces), bits3(&b.tool_forces));
    assert_eq!(a.energies, b.energies);
}

/// S6′: a Wilkins–Guinan copper bar (4 × 4 × 16 particles, Δx = 1 mm, quarter model with
/// mirror planes x, y = 0) hits a symmetry plane z = 0 at 227 m/s (a frictionless rigid
/// wall), the Taylor test's wall as a mirror, for 40 µs. The first layer (at Δx/2) is driven
/// into its own image; particles that reach the plane are put on it and held, so the run
/// ends without a crossing, nothing is behind the plane, the wall particles' normal velocity
/// is 0, and the books (the capture's loss booked as dissipated) close within 2 %.
/// Measured: one particle captured (step ≈ 940), books 1.4e-3; with the capture switched
/// off the same run stops at step 940 on particle 144 crossing plane 2.
#[test]
fn impact_on_a_symmetry_plane_captures_instead_of_crossing() {
    let dx = 1e-3;
    let spec = fvpm_core::scene::box_lattice([0.0; 3], [4.0 * dx, 4.0 * dx, 16.0 * dx], dx, 0.75)
        .expect("lattice");
    let n = spec.len();
    let plane = |axis: usize| SymmetryPlane {
        axis,
        position: 0.0,
        body_above: true,
        velocity: 0.0,
    };
    let mut sim = Simulation::new(Setup {
        x: spec.x.clone(),
        h: spec.h.clone(),
        v: vec![[0.0, 0.0, -227.0]; n],
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![Material::copper_wilkins_guinan()],
        groups: Vec::new(),
        tools: Vec::new(),
        planes: vec![plane(0), plane(1), plane(2)],
        // the closure before M1 (partition masses and volumes), under which the first layer
        // reaches its image in this impact; with the masses of the cells and the force on
        // the material volume no particle comes within the capture distance in 40 µs, and
        // the test needs a capture. The exact sweep at every update (geometry_tolerance
        // 0) too: the one captured particle is a threshold event, and with the lagged
        // sweep (G2) the first layer stops just short of the capture distance in 40 µs
        // and fixed boxes with session 16's thresholds and tie-break: with the defaults'
        // boxes that follow the stretch no particle reaches the capture distance either
        options: fvpm_core::solver::SolverOptions {
            material_volume: false,
            cell_mass: false,
            geometry_tolerance: 0.0,
            h_follows_stretch: false,
            smooth_threshold_plastic: 1.0,
            smooth_threshold_curvature: 0.0,
            h_tiebreak: 1e-3,
            ..Default::default()
        },
        cell_volume: spec.cell_volume.clone(),
    })
    .unwrap();
    let mut on_wall = 0;
    while sim.time < 40e-6 {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
    }
    let p = &sim.particles;
    for i in 0..n {
        assert!(
            p.x[i][2] >= 0.0,
            "particle {i} behind the wall: {:?}",
            p.x[i]
        );
        if p.x[i][2] == 0.0 {
            on_wall += 1;
            assert_eq!(p.v[i][2], 0.0, "particle {i} on the wall moves along z");
        }
    }
    let e = sim.energies.relative_error();
    println!(
        "impact on a plane: {} steps, {on_wall} particles captured on the wall, books {e:.2e}, dissipated {:.3e} J of {:.3e} J",
        sim.step, sim.energies.dissipated, sim.energies.scale
    );
    assert!(
        on_wall > 0,
        "no particle reached the wall (the test needs a capture)"
    );
    assert!(e < 0.02, "energy balance error {e}");
}

/// The 8³ copper block of the limiter tests (S5′, S5″): with `plastic` it yields at a shear
/// strain of ~2e-5 (A = 1 MPa, no hardening), i.e. in the first steps; otherwise never.
fn shear_block(dx: f64, plastic: bool) -> (Vec<[f64; 3]>, Setup) {
    let x = lattice(8, 8, 8, dx);
    let mut m = Material::copper_seed();
    m.damage = None;
    if plastic {
        m.strength.a = 1e6;
        m.strength.b = 0.0;
    } else {
        m.strength.a = 1e12;
    }
    let s = setup(x.clone(), dx, m);
    (x, s)
}

#[test]
fn plastic_pairs_threshold_damps_an_odd_even_shear_and_leaves_elastic_runs_alone() {
    // S5′ (`docs/theory.md` §2): a shear v_x = γ̇z with every other layer offset by ±w is
    // invisible to the central gradient beyond γ̇. With 2w = 0.5 γ̇Δz the residual jump is
    // half the explained one, below the single threshold κ = 1, so only κ_p = 0 in the
    // plastic pairs dissipates it: in the first steps (before waves from the free faces
    // reach the inner layers) the energy the mode adds to the dissipation must be a good
    // part of its kinetic energy ½mw² with κ_p = 0, and a tenth of that or less with
    // κ_p = 1. An elastic run never uses κ_p: the same bits.
    let dx = 1e-4;
    let gdot = 2e4;
    let w_mode = 0.25 * gdot * dx;
    let run = |kp: f64, plastic: bool, w: f64| {
        let (x, mut s) = shear_block(dx, plastic);
        s.v = (0..x.len())
            .map(|i| {
                let sgn = if (i / 64) % 2 == 0 { 1.0 } else { -1.0 };
                [gdot * (x[i][2] - 4.0 * dx) + sgn * w, 0.0, 0.0]
            })
            .collect();
        s.options.smooth_threshold_plastic = kp;
        let mut sim = Simulation::new(s).unwrap();
        let mode = 0.5 * sim.particles.mass.iter().sum::<f64>() * w_mode * w_mode;
        for _ in 0..10 {
            sim.step().unwrap();
        }
        (sim.energies.dissipated / mode, sim)
    };
    // the same shear without the mode: what the free faces' waves dissipate
    let (b1, _) = run(1.0, true, 0.0);
    let (b0, _) = run(0.0, true, 0.0);
    let (d1, _) = run(1.0, true, w_mode);
    let (d0, _) = run(0.0, true, w_mode);
    let (m1, m0) = (d1 - b1, d0 - b0);
    println!(
        "dissipated in 10 steps by the mode, over its kinetic energy: {m1:.3e} with κ_p = 1, {m0:.3e} with κ_p = 0 (the shear alone: {b1:.3e}, {b0:.3e})"
    );
    assert!(
        m0 > 0.2 && m0 > 10.0 * m1.abs(),
        "κ_p = 0: {m0}, κ_p = 1: {m1}"
    );
    let (_, e1) = run(1.0, false, w_mode);
    let (_, e0) = run(0.0, false, w_mode);
    assert_eq!(e1.particles, e0.particles);
}

#[test]
fn curvature_threshold_admits_a_smooth_wave_and_still_damps_the_odd_even_mode() {
    // S5″ (`docs/theory.md` §2): a plastic pair's threshold κ_p|p| + κ_q|q|, with
    // q = ½(L_j − L_i)(x_j − x_i) the change of the gradients across the pair. Two shear
    // fields v_x(z) on the same block, both yielding in the first step:
    // - the odd-even mode of the test above, riding on a uniform shear: the central
    //   gradients read the same γ̇ in every inner layer, so q = 0 there and κ_q admits
    //   nothing: it must dissipate at least half of what κ_p = 0 alone does;
    // - a smooth shear wave v_x = U sin(kz + π/8) at eight particles per wavelength
    //   (kΔz = π/4). Between two layers whose midpoint has the phase φ the residual is
    //   tan(kΔz/2)|cot φ| |q| = 0.41 |cot φ| |q| (`docs/theory.md` §2), and the phases
    //   are π/8 + mπ/4, so the residual is at most |q| at every inner pair (equal at
    //   φ = π/8): κ_q = 1 admits it, and must dissipate at most 0.7 of what κ_p = 0 alone
    //   does (the free faces' pairs are not of this form).
    // An elastic run never uses κ_q: the same bits.
    let dx = 1e-4;
    let gdot = 2e4;
    let w_mode = 0.25 * gdot * dx;
    let u_wave = 2.0;
    let run = |kq: f64, plastic: bool, wave: bool| {
        let (x, mut s) = shear_block(dx, plastic);
        s.v = (0..x.len())
            .map(|i| {
                if wave {
                    let k = 0.25 * std::f64::consts::PI / dx;
                    [
                        u_wave * (k * x[i][2] + 0.125 * std::f64::consts::PI).sin(),
                        0.0,
                        0.0,
                    ]
                } else {
                    let sgn = if (i / 64) % 2 == 0 { 1.0 } else { -1.0 };
                    [gdot * (x[i][2] - 4.0 * dx) + sgn * w_mode, 0.0, 0.0]
                }
            })
            .collect();
        s.options.smooth_threshold_plastic = 0.0;
        s.options.smooth_threshold_curvature = kq;
        let mut sim = Simulation::new(s).unwrap();
        for _ in 0..10 {
            sim.step().unwrap();
        }
        (sim.energies.dissipated, sim)
    };
    let (mode0, _) = run(0.0, true, false);
    let (mode1, _) = run(1.0, true, false);
    let (wave0, _) = run(0.0, true, true);
    let (wave1, _) = run(1.0, true, true);
    println!(
        "dissipated in 10 steps with κ_q = 1 over κ_q = 0: odd-even mode {:.3}, smooth wave {:.3}",
        mode1 / mode0,
        wave1 / wave0
    );
    assert!(
        mode1 >= 0.5 * mode0,
        "mode: κ_q = 1 {mode1}, κ_q = 0 {mode0}"
    );
    assert!(
        wave1 <= 0.7 * wave0,
        "wave: κ_q = 1 {wave1}, κ_q = 0 {wave0}"
    );
    let (_, e1) = run(1.0, false, true);
    let (_, e0) = run(0.0, false, true);
    assert_eq!(e1.particles, e0.particles);
}
