//! Full geometry (V, Γ, B by face sweeps) on jittered lattices and a graded cloud.
//!
//! `cargo bench --bench geometry`. Throughput is in particles; the pair count per particle
//! is printed once per cloud.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fvpm_benches::{graded_cloud, jittered_lattice};
use fvpm_core::{geometry, neighbours, Boxes};
use std::time::Duration;

fn bench_geometry(c: &mut Criterion) {
    let mut group = c.benchmark_group("geometry");
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(4));
    let clouds = [
        ("jitter_h0.75_1e4", jittered_lattice(10_000, 0.75, 0.1, 1)),
        ("jitter_h1.00_1e4", jittered_lattice(10_000, 1.0, 0.1, 2)),
        ("jitter_h0.75_1e5", jittered_lattice(100_000, 0.75, 0.1, 3)),
        ("jitter_h1.00_1e5", jittered_lattice(100_000, 1.0, 0.1, 4)),
        ("lattice_h0.75_1e5", jittered_lattice(100_000, 0.75, 0.0, 5)),
        ("graded_1e5", graded_cloud(100_000, 6)),
    ];
    for (name, (x, h)) in &clouds {
        let boxes = Boxes::new(x, h);
        let active = vec![true; x.len()];
        let nb = neighbours::build(&boxes.lo, &boxes.hi, &active, 0.0);
        println!(
            "{name}: {} particles, {:.1} neighbours per particle",
            x.len(),
            nb.index.len() as f64 / x.len() as f64
        );
        let mut g = geometry::compute(&boxes, x, &active, &nb);
        group.throughput(Throughput::Elements(x.len() as u64));
        group.bench_with_input(BenchmarkId::new("full", name), &(), |b, _| {
            b.iter(|| geometry::compute_into(&mut g, &boxes, x, &active, &nb))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_geometry);
criterion_main!(benches);
