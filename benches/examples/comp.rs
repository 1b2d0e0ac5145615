#![allow(
    clippy::needless_range_loop,
    clippy::clone_on_copy,
    clippy::field_reassign_with_default,
    clippy::manual_is_multiple_of
)] // exploratory study tools
use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation, VelocityBc};
fn main() {
    let dx = 1e-4;
    let m: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    let mut x = Vec::new();
    for k in 0..m {
        for j in 0..m {
            for i in 0..m {
                x.push([
                    (i as f64 + 0.5) * dx,
                    (j as f64 + 0.5) * dx,
                    (k as f64 + 0.5) * dx,
                ]);
            }
        }
    }
    let n = x.len();
    let len = m as f64 * dx;
    let rate = 2.0e4;
    let v0 = rate * len;
    let mut mat = Material::copper_seed();
    mat.damage = None;
    let jc = mat.strength;
    let mut groups: Vec<VelocityBc> = Vec::new();
    let kind = (0..n)
        .map(|i| {
            let (a, b, c) = (i % m, (i / m) % m, i / (m * m));
            let mask = [a == 0, b == 0, c == 0 || c == m - 1];
            let mut vel = [0.0; 3];
            if c == m - 1 {
                vel[2] = -v0;
            }
            if !mask.iter().any(|&t| t) {
                return Kind::Free;
            }
            let bc = VelocityBc {
                mask,
                velocity: vel,
            };
            let g = groups.iter().position(|q| *q == bc).unwrap_or_else(|| {
                groups.push(bc);
                groups.len() - 1
            });
            Kind::Prescribed(g as u16)
        })
        .collect();
    let v = x
        .iter()
        .map(|p| [0.5 * rate * p[0], 0.5 * rate * p[1], -rate * p[2]])
        .collect();
    let setup = Setup {
        x: x.clone(),
        h: vec![0.75 * dx; n],
        v,
        material: vec![0; n],
        kind,
        materials: vec![mat],
        groups,
        ..Default::default()
    };
    let mut sim = Simulation::new(setup).unwrap();
    let mut next = 0.02;
    while sim.time < 0.52 / rate {
        sim.step().unwrap();
        let (mut sz, mut ep, mut cnt, mut szall, mut call) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let s = sim.particles.stress(i);
            szall += -s[2] + s[0];
            call += 1.0;
            if sim.geometry().exposed_area[i] > 0.0 {
                continue;
            }
            sz += -s[2] + s[0];
            ep += sim.particles.eps_p[i];
            cnt += 1.0;
        }
        let (sz, ep) = (sz / cnt, ep / cnt);
        if ep >= next {
            let want = jc.a + jc.b * ep.powf(jc.n);
            println!("eps_p {ep:.3} interior sigma {:.1} MPa all {:.1} want {:.1} err {:.2}% interior n {cnt}", sz/1e6, szall/call/1e6, want/1e6, 100.0*(sz-want)/want);
            next += 0.06;
        }
    }
}
