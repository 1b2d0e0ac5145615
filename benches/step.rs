//! One full solver step — geometry (V, Γ, B), velocity gradient, stress update with the
//! Johnson–Cook return, fluxes with the Riemann dissipation, integration and the checks —
//! per particle (issue 3, "Speed": target ≤ 2 µs per particle-step on the 2-core machine).
//!
//! `cargo bench --bench step`. The body is a jittered cube lattice (Δx = 0.1 mm, jitter
//! ±0.1Δx, h = 0.75Δx) of seed copper with damage off and uniform random velocities in
//! ±5 m/s, which yields within a few steps (strain increments ~1e-4 per step against a
//! yield strain of 7e-4), so elastic and plastic particles are both timed. Sizes ~1e4 and
//! ~1e5 particles; options: the defaults (`geometry_interval = 1`) and
//! `geometry_interval = 4`. One iteration is four steps (so the lagged-geometry case
//! averages over a full cycle) and the throughput is set to 4N elements: criterion's
//! "thrpt" is particle-steps per second, and its reciprocal the time per particle-step.
//! The simulation keeps stepping from one iteration to the next (the state evolves, the
//! cost per step does not change noticeably over the few hundred steps measured).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fvpm_benches::{jittered_lattice, SplitMix64};
use fvpm_core::material::Material;
use fvpm_core::solver::{Kind, Setup, Simulation, SolverOptions};

const STEPS_PER_ITER: u64 = 4;

fn block(n_target: usize, geometry_interval: u32) -> Simulation {
    let (x, h) = jittered_lattice(n_target, 0.75, 0.1, 11);
    let n = x.len();
    let mut rng = SplitMix64::new(12);
    let v = (0..n)
        .map(|_| {
            [
                5.0 * rng.symmetric(),
                5.0 * rng.symmetric(),
                5.0 * rng.symmetric(),
            ]
        })
        .collect();
    let mut m = Material::copper_seed();
    m.damage = None;
    let setup = Setup {
        x,
        h,
        v,
        material: vec![0; n],
        kind: vec![Kind::Free; n],
        materials: vec![m],
        options: SolverOptions {
            geometry_interval,
            ..Default::default()
        },
        ..Default::default()
    };
    Simulation::new(setup).expect("the bench block is a valid setup")
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for n_target in [10_000usize, 100_000] {
        for gi in [1u32, 4] {
            let mut sim = block(n_target, gi);
            let n = sim.particles.len();
            println!(
                "step: N = {n}, geometry_interval = {gi}, {:.1} neighbours per particle, {} threads",
                sim.neighbours().index.len() as f64 / n as f64,
                rayon::current_num_threads()
            );
            group.throughput(Throughput::Elements(STEPS_PER_ITER * n as u64));
            group.bench_with_input(BenchmarkId::new(format!("gi{gi}"), n), &(), |b, _| {
                b.iter(|| {
                    for _ in 0..STEPS_PER_ITER {
                        sim.step()
                            .expect("the bench block steps without instability");
                    }
                })
            });
            let plastic = sim.particles.eps_p.iter().filter(|&&e| e > 0.0).count();
            println!(
                "step: N = {n}, geometry_interval = {gi}: {} steps run, {:.0} % of the particles plastic, energy balance {:.2e}",
                sim.step,
                100.0 * plastic as f64 / n as f64,
                sim.energies.relative_error()
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
