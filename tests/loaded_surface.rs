//! Loaded surfaces: a uniform stress next to a surface that carries a load must be an
//! equilibrium of the discrete scheme (`docs/theory.md` §2 M1, §3 C2).
//!
//! The references are independent of the scheme: the Johnson–Cook flow curve A + B ε_pⁿ of
//! the seed's Table 2 for a homogeneous compression (the true stress of a rate-independent
//! J2 solid under uniaxial stress), and the same block compressed between mirror planes
//! (solver S6, where no particle is next to a loaded surface).

use fvpm_core::contact::{Motion, Plane, Tool};
use fvpm_core::material::Material;
use fvpm_core::scene::box_lattice;
use fvpm_core::solver::{ContactSurface, Kind, Setup, Simulation, SolverOptions, SymmetryPlane};

/// Height of the eighth-model cube (m).
const L0: f64 = 6e-4;
/// Nominal strain rate (1/s) and the ramp of the platen speed (s): half the rate of
/// compression.toml, so that the platen force carries little of the block's inertia.
const RATE: f64 = 2e4;
const RAMP: f64 = 2e-6;

#[derive(Clone, Copy, PartialEq)]
enum Platen {
    /// A moving mirror plane (S6): the top layer is an interior layer of the mirrored body.
    Mirror,
    /// A rigid plane tool in penalty contact (C1′, C2): the top layer is a loaded surface.
    Contact,
}

/// The result of one compression to ε_p = `eps_end`.
struct Outcome {
    /// Worst |σ/(A + B ε_pⁿ) − 1| of the volume-averaged σ_xx − σ_zz, over ε_p ≥ 0.04 (past the ramp).
    worst_average: f64,
    /// With a contact platen: worst |(F/A)/(A + B ε_pⁿ) − 1| of the platen force over the
    /// current cross-section, over ε_p ≥ 0.04 (past the ramp).
    worst_force: f64,
    /// Relative energy-balance error at the end.
    books: f64,
}

/// Speed factor of the platen at time t: ½(1 − cos(πt/RAMP)) during the ramp, then 1.
fn ramp(t: f64) -> f64 {
    if t < RAMP {
        0.5 * (1.0 - (std::f64::consts::PI * t / RAMP).cos())
    } else {
        1.0
    }
}

/// Compress the eighth model of a cube of `per_side`³ particles (seed copper, no damage)
/// homogeneously to the plastic strain `eps_end`, with mirror planes at x, y, z = 0.
fn compress(per_side: usize, platen: Platen, eps_end: f64, options: SolverOptions) -> Outcome {
    let dx = L0 / per_side as f64;
    let spec = box_lattice([0.0; 3], [L0; 3], dx, 0.75).expect("lattice");
    let n = spec.len();
    let mut material = Material::copper_seed();
    material.damage = None;
    let mirror = |axis: usize, position: f64, body_above: bool| SymmetryPlane {
        axis,
        position,
        body_above,
        velocity: 0.0,
    };
    let mut planes = vec![
        mirror(0, 0.0, true),
        mirror(1, 0.0, true),
        mirror(2, 0.0, true),
    ];
    let mut tools = Vec::new();
    // the contact surface of the top layer: the material's (L0) or the boxes' top faces
    let overhang = match options.contact_surface {
        ContactSurface::Material | ContactSurface::Stencil => 0.0,
        ContactSurface::Box => spec.h[0] - 0.5 * dx,
    };
    match platen {
        Platen::Mirror => planes.push(mirror(2, L0, false)),
        Platen::Contact => tools.push(Tool::Plane(Plane {
            point: [0.0, 0.0, L0 + overhang],
            normal: [0.0, 0.0, -1.0],
            velocity: [0.0; 3],
            motion: Motion::Manual,
            stiffness: 4.0,
            damping: 0.1,
            friction: 0.0,
        })),
    }
    let setup = Setup {
        x: spec.x.clone(),
        h: spec.h.clone(),
        v: vec![[0.0; 3]; n],
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![material],
        groups: Vec::new(),
        tools,
        planes,
        options,
        cell_volume: spec.cell_volume.clone(),
    };
    let mut sim = Simulation::new(setup).expect("setup");
    let (a, b, hard, young) = (90e6, 292e6, 0.31, 124e9);
    let (mut worst_average, mut worst_force, mut next) = (0.0f64, 0.0f64, 0.04);
    loop {
        let speed = -RATE * L0 * ramp(sim.time);
        match platen {
            Platen::Mirror => sim.planes[3].velocity = speed,
            Platen::Contact => {
                if let Tool::Plane(p) = &mut sim.tools[0] {
                    p.velocity = [0.0, 0.0, speed];
                }
            }
        }
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        let p = &sim.particles;
        let (mut num, mut vol) = (0.0, 0.0);
        for i in 0..n {
            let s = p.stress(i);
            let w = p.mass[i] / p.rho[i];
            num += w * (s[0] - s[2]);
            vol += w;
        }
        // the body's height: the platen's position (the penalty's penetration, F/k per
        // particle, is below 1e-4 of the height)
        let height = match (&sim.tools.first(), platen) {
            (Some(Tool::Plane(t)), Platen::Contact) => t.point[2] - overhang,
            _ => sim.planes[3].position,
        };
        let stress = num / vol;
        let eps = (L0 / height).ln() - stress / young;
        if eps >= next {
            let flow = a + b * eps.powf(hard);
            worst_average = worst_average.max((stress / flow - 1.0).abs());
            if platen == Platen::Contact {
                // the platen's load over the current section A = volume / height
                let force = sim.tool_forces[0][2];
                if std::env::var("LOADED_SURFACE_TRACE").is_ok() {
                    println!(
                        "  eps {eps:.3} flow {:.2} MPa average {:.2} MPa platen {:.2} MPa",
                        flow * 1e-6,
                        stress * 1e-6,
                        force / (vol / height) * 1e-6
                    );
                }
                worst_force = worst_force.max((force / (vol / height) / flow - 1.0).abs());
            }
            next += 0.02;
        }
        if eps >= eps_end {
            if std::env::var("LOADED_SURFACE_TRACE").is_ok() {
                // per-layer means of σ_xx − σ_zz, σ_zz and ε_p, top layer last
                let mut layers = vec![(0.0, 0.0, 0.0, 0.0); per_side];
                for i in 0..n {
                    let k = ((spec.x[i][2] / dx).floor() as usize).min(per_side - 1);
                    let s = p.stress(i);
                    layers[k].0 += s[0] - s[2];
                    layers[k].1 += s[2];
                    layers[k].2 += p.eps_p[i];
                    layers[k].3 += 1.0;
                }
                for (k, l) in layers.iter().enumerate() {
                    println!(
                        "  layer {k}: σx−σz {:.1} MPa σz {:.1} MPa ε_p {:.4}",
                        l.0 / l.3 * 1e-6,
                        l.1 / l.3 * 1e-6,
                        l.2 / l.3
                    );
                }
            }
            break;
        }
    }
    Outcome {
        worst_average,
        worst_force,
        books: sim.energies.relative_error(),
    }
}

/// Observed order of a sequence of errors at spacings refined by a constant ratio.
fn observed_order(errors: &[f64], ratio: f64) -> Vec<f64> {
    errors
        .windows(2)
        .map(|w| (w[0] / w[1]).ln() / ratio.ln())
        .collect()
}

/// The contact platen against the flow curve at three resolutions (4³, 6³ and 8³ eighth
/// models, to ε_p = 0.12): every one within 1 % of A + B ε_pⁿ, both as the volume-averaged
/// stress and as the platen's force over the section, like the mirror platen.
///
/// Measured (balanced contact C2 on the material surface, masses of the cells M1): see the
/// printout and `docs/validation.md`. Before M1 and C2 the same contact platen missed by
/// a few per cent (the surface layer near half the interior stress).
#[test]
fn contact_platen_compression_follows_the_flow_curve_like_a_mirror_platen() {
    let eps_end = 0.12;
    let sides = [4usize, 6, 8];
    let mut errs = Vec::new();
    let mirror = compress(6, Platen::Mirror, eps_end, SolverOptions::default());
    println!(
        "6³ mirror platen: average {:.3} % (books {:.1e})",
        100.0 * mirror.worst_average,
        mirror.books
    );
    assert!(mirror.worst_average <= 0.01, "mirror platen at 6³");
    for &m in &sides {
        let contact = compress(m, Platen::Contact, eps_end, SolverOptions::default());
        println!(
            "{m}³ contact platen: average {:.3} %, platen force {:.3} % (books {:.1e})",
            100.0 * contact.worst_average,
            100.0 * contact.worst_force,
            contact.books
        );
        assert!(
            contact.worst_average <= 0.01,
            "contact platen at {m}³: the volume-averaged stress misses by {:.3} %",
            100.0 * contact.worst_average
        );
        assert!(
            contact.worst_force <= 0.01,
            "contact platen at {m}³: the platen force misses by {:.3} %",
            100.0 * contact.worst_force
        );
        assert!(contact.books <= 0.01, "books {}", contact.books);
        errs.push(contact.worst_force);
    }
    println!(
        "platen-force errors {:?}, observed orders (ratios 1.5, 1.33) {:?} {:?}",
        errs,
        observed_order(&errs[..2], 1.5),
        observed_order(&errs[1..], 8.0 / 6.0)
    );
}

/// The control: the closure before M1 and C2 (box-face contact, partition masses, force on
/// the partition volume, the contact force on the surface particle alone) misses the same
/// compression, so the test above can fail.
#[test]
fn the_unbalanced_contact_platen_misses_the_flow_curve() {
    let old = SolverOptions {
        contact_surface: ContactSurface::Box,
        balanced_contact: false,
        material_volume: false,
        cell_mass: false,
        ..SolverOptions::default()
    };
    let out = compress(6, Platen::Contact, 0.12, old);
    println!(
        "6³, old closure: average {:.3} %, platen force {:.3} %",
        100.0 * out.worst_average,
        100.0 * out.worst_force
    );
    assert!(out.worst_force.max(out.worst_average) > 0.01);
}
