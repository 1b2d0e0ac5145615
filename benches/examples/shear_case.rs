//! A simple-shear slab (`cases/validation/simple_shear.toml` or a longer one by overrides) run
//! to its end time and read in its middle, away from the free ends: the shear stress σ_xz,
//! the plastic strain and the shear strain the particles themselves carry, against the
//! nominal strain γ of the driven layers and J2's rigid-plastic simple shear
//! τ = σ_y(ε_p)/√3 with ε_p = γ/√3 (the elastic strain, τ/G ≈ 0.005, is left out).
//!
//! `cargo run --release -p fvpm-benches --example shear_case -- FILE A B N [key=value ...]`
//! with σ_y = A + B ε_p^N (Pa) the case's rate-independent hardening and the keys as
//! `fvpm run --set` takes them. Prints, every 0.25 of nominal γ: the middle block's mean
//! σ_xz over J2's τ, its mean ε_p over γ/√3, its own shear strain (the slope of u_x against
//! z fitted through its particles) over γ, and the energy-balance error.

use std::path::Path;

use fvpm_core::solver::Kind;

fn fail(msg: String) -> ! {
    eprintln!("{msg}");
    std::process::exit(2);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        fail("usage: shear_case FILE A B N [key=value ...]".into());
    }
    let num = |k: usize| -> f64 {
        args[k]
            .parse()
            .unwrap_or_else(|_| fail(format!("argument {k} must be a number, not {}", args[k])))
    };
    let (a, b, n_exp) = (num(1), num(2), num(3));
    let overrides: Vec<String> = args[4..].to_vec();
    let (mut run, end, file) =
        fvpm_benches::general_run(Path::new(&args[0]), &overrides, "a shear slab")
            .unwrap_or_else(|e| fail(e));
    let p = &run.sim.particles;
    let x0 = p.x.clone();
    let n = p.len();
    let driven: Vec<bool> = p.kind.iter().map(|k| !matches!(k, Kind::Free)).collect();
    let (xmin, xmax) = x0
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(x[0]), h.max(x[0])));
    let len = xmax - xmin;
    // the two driven layers: the lower and the upper held sets, by height
    let zmid = x0.iter().map(|x| x[2]).sum::<f64>() / n as f64;
    let top: Vec<usize> = (0..n).filter(|&i| driven[i] && x0[i][2] > zmid).collect();
    let bottom: Vec<usize> = (0..n).filter(|&i| driven[i] && x0[i][2] < zmid).collect();
    if top.is_empty() || bottom.is_empty() {
        fail(format!(
            "{file}: needs a held layer below and a driven layer above"
        ));
    }
    let mean_z = |s: &[usize]| s.iter().map(|&i| x0[i][2]).sum::<f64>() / s.len() as f64;
    let height = mean_z(&top) - mean_z(&bottom);
    let middle: Vec<usize> = (0..n)
        .filter(|&i| !driven[i] && (x0[i][0] - xmin - 0.5 * len).abs() <= 0.25 * len)
        .collect();
    println!(
        "{file} {}: {n} particles, slab {:.3} x {:.3} mm between the driven layers' centres, {} in the middle half",
        overrides.join(" "),
        len * 1e3,
        height * 1e3,
        middle.len()
    );
    println!("gamma  own/gamma  tau/J2(own)  eps_p/(own/sqrt3)  tau/J2(gamma)  eps_p/(gamma/sqrt3)  books  steps");
    let mut next = 0.25;
    while run.sim.time < end {
        if let Err(e) = run.step() {
            println!("stopped at t = {:.3e} s: {e}", run.sim.time);
            break;
        }
        let p = &run.sim.particles;
        let ux_top = top.iter().map(|&i| p.x[i][0] - x0[i][0]).sum::<f64>() / top.len() as f64;
        let gamma = ux_top / height;
        if gamma < next && run.sim.time < end {
            continue;
        }
        next += 0.25;
        let live: Vec<usize> = middle.iter().copied().filter(|&i| p.active[i]).collect();
        let m = live.len().max(1) as f64;
        let tau = live.iter().map(|&i| p.stress(i)[5]).sum::<f64>() / m;
        let ep = live.iter().map(|&i| p.eps_p[i]).sum::<f64>() / m;
        // least-squares slope of u_x against z⁰ through the middle particles
        let zb = live.iter().map(|&i| x0[i][2]).sum::<f64>() / m;
        let ub = live.iter().map(|&i| p.x[i][0] - x0[i][0]).sum::<f64>() / m;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for &i in &live {
            let dz = x0[i][2] - zb;
            sxy += dz * (p.x[i][0] - x0[i][0] - ub);
            sxx += dz * dz;
        }
        let own = sxy / sxx;
        let j2 = |g: f64| (a + b * (g / 3f64.sqrt()).powf(n_exp)) / 3f64.sqrt();
        println!(
            "{gamma:5.2}  {:6.3}  {:6.3}  {:6.3}  {:6.3}  {:6.3}  {:.1e}  {}",
            own / gamma,
            tau / j2(own),
            ep / (own / 3f64.sqrt()),
            tau / j2(gamma),
            ep / (gamma / 3f64.sqrt()),
            run.sim.energies.relative_error(),
            run.sim.step
        );
    }
    // the middle's profile by initial height: mean u_x, ε_p and σ_xz per layer, to show a
    // shear that zig-zags between lattice planes (which a central gradient does not see)
    let p = &run.sim.particles;
    let mut layers: Vec<(f64, f64, f64, f64, usize)> = Vec::new();
    for &i in middle.iter().filter(|&&i| p.active[i]) {
        let z = x0[i][2];
        let k = match layers.iter().position(|l| (l.0 - z).abs() < 1e-9) {
            Some(k) => k,
            None => {
                layers.push((z, 0.0, 0.0, 0.0, 0));
                layers.len() - 1
            }
        };
        layers[k].1 += p.x[i][0] - x0[i][0];
        layers[k].2 += p.eps_p[i];
        layers[k].3 += p.stress(i)[5];
        layers[k].4 += 1;
    }
    layers.sort_by(|l, r| l.0.total_cmp(&r.0));
    println!("z0 (mm)  u_x (mm)  eps_p  sigma_xz (MPa)");
    for (z, u, e, s, c) in layers {
        let c = c as f64;
        println!(
            "{:.4}  {:.4}  {:.3}  {:.1}",
            z * 1e3,
            u / c * 1e3,
            e / c,
            s / c * 1e-6
        );
    }
}
