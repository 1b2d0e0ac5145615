//! Material-point tests of `fvpm_core::material`: a homogeneous uniaxial-stress driver (the
//! constitutive half of the "homogeneous uniaxial compression" validation), JC damage under
//! proportional uniaxial tension, and the published reference numbers.
//!
//! The driver imposes an axial rate of deformation D_zz and solves, every increment, for the
//! lateral rate D_xx = D_yy that makes σ_xx = σ_yy = 0: density by ρ ← ρ exp(−tr D Δt), the
//! pressure from the linear EOS, the deviator by the hypoelastic (Hughes–Winget) trial update
//! and the radial return. The references are written out here, independently of the library:
//! the Johnson–Cook formulas from validation-data §3, and the uniaxial-stress kinematics
//! ε_zz = σ_zz/E − ε_p (compression), ε_xx = −ν σ_zz/E + ε_p/2.

use fvpm_core::material::{
    damage_increment, hughes_winget_update, triaxiality, von_mises, Mat3, Material, Sym6,
};

/// State of one homogeneous material point.
#[derive(Clone, Copy, Debug)]
struct Point {
    density: f64,
    deviator: Sym6,
    eps_p: f64,
    /// ∫ D_zz dt (log strain).
    eps_axial: f64,
    /// ∫ D_xx dt (log strain).
    eps_lateral: f64,
}

/// What one increment produced.
#[derive(Clone, Copy, Debug)]
struct Step {
    point: Point,
    pressure: f64,
    delta_eps_p: f64,
    sigma_xx: f64,
    sigma_zz: f64,
}

struct Driver {
    material: Material,
    temperature: f64,
}

impl Driver {
    /// One increment with axial rate `d_zz` and lateral rate `d_l`, from `p`.
    fn trial_step(&self, p: &Point, d_zz: f64, d_l: f64, dt: f64) -> Step {
        let el = &self.material.elastic;
        let tr_d = 2.0 * d_l + d_zz;
        let density = p.density * (-tr_d * dt).exp();
        let pressure = self.material.pressure(density);
        let l: Mat3 = [[d_l, 0.0, 0.0], [0.0, d_l, 0.0], [0.0, 0.0, d_zz]];
        let trial = hughes_winget_update(&p.deviator, &l, dt, el.shear_modulus());
        let r = self
            .material
            .radial_return(&trial, p.eps_p, dt, self.temperature);
        let point = Point {
            density,
            deviator: r.deviator,
            eps_p: p.eps_p + r.delta_eps_p,
            eps_axial: p.eps_axial + d_zz * dt,
            eps_lateral: p.eps_lateral + d_l * dt,
        };
        Step {
            point,
            pressure,
            delta_eps_p: r.delta_eps_p,
            sigma_xx: r.deviator[0] - pressure,
            sigma_zz: r.deviator[2] - pressure,
        }
    }

    /// One uniaxial-stress increment: solves σ_xx(D_l) = 0 by Illinois false position on the
    /// bracket between 0 (laterally confined) and −D_zz (lateral rate as large as the axial).
    fn step(&self, p: &Point, d_zz: f64, dt: f64) -> Step {
        let (mut a, mut b) = (0.0, -d_zz);
        let mut sa = self.trial_step(p, d_zz, a, dt);
        let mut sb = self.trial_step(p, d_zz, b, dt);
        assert!(
            sa.sigma_xx * sb.sigma_xx < 0.0,
            "lateral rate not bracketed: {} {}",
            sa.sigma_xx,
            sb.sigma_xx
        );
        let mut side = 0;
        for _ in 0..200 {
            let (fa, fb) = (sa.sigma_xx, sb.sigma_xx);
            let c = (a * fb - b * fa) / (fb - fa);
            let sc = self.trial_step(p, d_zz, c, dt);
            let scale = sc.sigma_zz.abs().max(1e3);
            if sc.sigma_xx.abs() <= 1e-9 * scale || (b - a).abs() <= 1e-15 * d_zz.abs() {
                return sc;
            }
            if sc.sigma_xx * fb > 0.0 {
                b = c;
                sb = sc;
                if side == 1 {
                    sa.sigma_xx *= 0.5;
                }
                side = 1;
            } else {
                a = c;
                sa = sc;
                if side == -1 {
                    sb.sigma_xx *= 0.5;
                }
                side = -1;
            }
        }
        panic!("lateral iteration did not converge");
    }
}

fn start(material: &Material) -> Point {
    Point {
        density: material.elastic.density,
        deviator: [0.0; 6],
        eps_p: 0.0,
        eps_axial: 0.0,
        eps_lateral: 0.0,
    }
}

/// Independent JC hardening law (validation-data §3.1), Pa.
fn jc_reference(a: f64, b: f64, n: f64, eps_p: f64) -> f64 {
    a + b * eps_p.powf(n)
}

/// Uniaxial compression at 1 /s of the seed copper to ε_p = 0.5: the true stress follows
/// A + B ε_p^n, the elastic branch has slope E, the plastic strain is the axial strain less
/// its elastic part, and the volume change is purely elastic.
#[test]
fn material_uniaxial_compression_follows_johnson_cook() {
    let material = Material::copper_seed();
    let el = material.elastic;
    let jc = material.strength;
    let driver = Driver {
        material,
        temperature: jc.t_room,
    };
    let rate = 1.0;
    let dt = 1e-4;
    let mut p = start(&material);
    let mut worst_hardening = 0.0_f64;
    let mut worst_kinematic = 0.0_f64;
    let mut worst_lateral = 0.0_f64;
    let mut worst_volume = 0.0_f64;
    let mut checked_elastic = 0;
    let mut checked_plastic = 0;
    while p.eps_p < 0.5 {
        let s = driver.step(&p, -rate, dt);
        p = s.point;
        let sigma = s.sigma_zz;
        assert!(sigma < 0.0, "compression");
        assert!(s.sigma_xx.abs() <= 1e-9 * sigma.abs());
        if p.eps_p == 0.0 {
            // Elastic uniaxial stress: σ_zz = E ε_zz (small strain).
            let slope = sigma / p.eps_axial;
            assert!(
                ((slope - el.youngs_modulus) / el.youngs_modulus).abs() < 1e-3,
                "elastic slope {slope}"
            );
            checked_elastic += 1;
        } else {
            // |σ_zz| = A + B ε_p^n.
            let reference = jc_reference(90e6, 292e6, 0.31, p.eps_p);
            let err = (sigma.abs() - reference).abs() / reference;
            worst_hardening = worst_hardening.max(err);
            assert!(err < 0.01, "eps_p {}: {} vs {reference}", p.eps_p, -sigma);
            checked_plastic += 1;
        }
        // Plastic strain = |axial strain| − elastic part |σ|/E.
        let eps_p_kin = -p.eps_axial + sigma / el.youngs_modulus;
        worst_kinematic = worst_kinematic.max((p.eps_p - eps_p_kin).abs());
        // Lateral strain = −ν σ_zz/E + ε_p/2 (isochoric plastic flow).
        let lateral = -el.poisson_ratio * sigma / el.youngs_modulus + 0.5 * p.eps_p;
        worst_lateral = worst_lateral.max((p.eps_lateral - lateral).abs());
        // Volumetric strain is purely elastic: tr ε = σ_m/K = σ_zz/(3K).
        let e_v = 2.0 * p.eps_lateral + p.eps_axial;
        let e_v_elastic = sigma / (3.0 * el.bulk_modulus());
        worst_volume = worst_volume.max((e_v - e_v_elastic).abs());
        // And the density follows the same volumetric strain.
        let e_v_density = (el.density / p.density).ln();
        assert!((e_v - e_v_density).abs() < 1e-12);
        // The pressure is one third of the axial compression.
        assert!((s.pressure + sigma / 3.0).abs() <= 1e-8 * sigma.abs());
    }
    println!(
        "compression: {checked_elastic} elastic and {checked_plastic} plastic steps; \
         worst |σ|/(A+Bε^n) − 1 = {worst_hardening:.2e}, ε_p kinematic error {worst_kinematic:.2e}, \
         lateral-strain error {worst_lateral:.2e}, volumetric-strain error {worst_volume:.2e} \
         (ε_p = {:.4}, axial strain {:.4})",
        p.eps_p, p.eps_axial
    );
    assert!(checked_elastic >= 5);
    assert!(checked_plastic > 4000);
    assert!(worst_hardening < 1e-8);
    // The elastic parts are small-strain (hypoelastic, linear EOS in ρ): O(ε_e²) ~ 1e-6.
    assert!(worst_kinematic < 1e-5);
    assert!(worst_lateral < 1e-5);
    // Plastic volume change: nil against ε_p = 0.5 (elastic e_v is ~8e-4).
    assert!(worst_volume < 1e-6);
}

/// Rate-dependent JC (C = 0.025) in compression at 10³ /s: the flow stress is raised by
/// 1 + C ln(10³) (validation-data §3.4 column 2, e.g. 381.8 MPa at ε_p = 0.5).
#[test]
fn material_uniaxial_compression_rate_dependent() {
    let mut material = Material::copper_seed();
    material.strength.c = 0.025;
    let jc = material.strength;
    let driver = Driver {
        material,
        temperature: jc.t_room,
    };
    let rate = 1e3;
    let dt = 1e-7;
    let mut p = start(&material);
    let mut worst = 0.0_f64;
    let mut prev = (0.0, 0.0);
    let mut last = (0.0, 0.0);
    while p.eps_p < 0.5 {
        let s = driver.step(&p, -rate, dt);
        p = s.point;
        prev = last;
        last = (p.eps_p, s.sigma_zz.abs());
        if p.eps_p > 0.01 {
            let reference = jc_reference(90e6, 292e6, 0.31, p.eps_p) * (1.0 + 0.025 * 1e3_f64.ln());
            let err = (s.sigma_zz.abs() - reference).abs() / reference;
            worst = worst.max(err);
            assert!(
                err < 0.01,
                "eps_p {}: {} vs {reference}",
                p.eps_p,
                -s.sigma_zz
            );
            // The plastic rate is close to the imposed one once hardening has slowed down.
            assert!(s.delta_eps_p / dt > 0.9 * rate && s.delta_eps_p / dt <= rate * 1.0001);
        }
    }
    // |σ_zz| interpolated to ε_p = 0.5 between the last two increments.
    let w = (0.5 - prev.0) / (last.0 - prev.0);
    let at_half = prev.1 + w * (last.1 - prev.1);
    println!(
        "rate 1e3/s: worst relative error {worst:.2e}; |σ_zz| at ε_p ≈ 0.5: {:.1} MPa (table 381.8)",
        at_half / 1e6
    );
    assert!((at_half / 1e6 - 381.8).abs() < 0.01 * 381.8);
}

/// Proportional uniaxial tension of the seed copper at 1 /s: the triaxiality computed from
/// the stress state is +1/3, and D = Σ Δε_p/ε_f reaches 1 at ε_p = ε_f(1/3) = 2.321
/// (validation-data §3.4; 13.97 would mean the pressure sign trap).
#[test]
fn material_damage_in_uniaxial_tension() {
    let material = Material::copper_seed();
    let d = material.damage.unwrap();
    let driver = Driver {
        material,
        temperature: material.strength.t_room,
    };
    // Independent ε_f(1/3) at ε̇* ≤ 1, T* = 0.
    let eps_f_ref = d.d1 + d.d2 * (d.d3 / 3.0).exp();
    assert!((eps_f_ref - 2.321).abs() < 1e-3);
    let dt = 1e-3;
    let mut p = start(&material);
    let mut damage = 0.0_f64;
    let mut failed_at = None;
    while p.eps_p < 3.0 {
        let s = driver.step(&p, 1.0, dt);
        let prev_eps = p.eps_p;
        p = s.point;
        assert!(s.sigma_zz > 0.0, "tension");
        let q = von_mises(&p.deviator);
        let star = triaxiality(s.pressure, q);
        if s.delta_eps_p > 0.0 {
            assert!((star - 1.0 / 3.0).abs() < 1e-8, "triaxiality {star}");
        }
        let eps_f = material
            .failure_strain(star, s.delta_eps_p / dt, driver.temperature)
            .unwrap();
        let before = damage;
        damage += damage_increment(s.delta_eps_p, eps_f);
        if before < 1.0 && damage >= 1.0 {
            // Linear interpolation inside the increment.
            let w = (1.0 - before) / (damage - before);
            failed_at = Some(prev_eps + w * (p.eps_p - prev_eps));
        }
    }
    let failed_at = failed_at.expect("damage must reach 1 before ε_p = 3");
    println!("tension: D = 1 at ε_p = {failed_at:.4} (ε_f(1/3) = {eps_f_ref:.4})");
    assert!((failed_at - 2.321).abs() < 0.01 * 2.321);
    assert!((failed_at - eps_f_ref).abs() < 1e-3 * eps_f_ref);
}

/// The published copper wave speeds (validation-data §6.1) and the Wilkins–Guinan copper.
#[test]
fn material_reference_constants() {
    let el = Material::copper_seed().elastic;
    for (got, expected) in [
        (el.bulk_modulus(), 129.17e9),
        (el.shear_modulus(), 46.27e9),
        (el.bulk_sound_speed(), 3797.0),
        (el.p_wave_speed(), 4615.0),
        (el.shear_wave_speed(), 2272.0),
        (el.bar_wave_speed(), 3720.0),
    ] {
        assert!(
            (got - expected).abs() < 1e-3 * expected,
            "{got} vs {expected}"
        );
    }
    let wg = Material::copper_wilkins_guinan();
    wg.validate().unwrap();
    assert!(wg.damage.is_none());
    // Linear hardening 400 MPa + 100 MPa ε_p.
    assert_eq!(wg.flow_stress(0.3, 1.0, wg.strength.t_room), 430e6);
    assert!((wg.elastic.shear_modulus() - 117e9 / 2.7).abs() < 1.0);
}
