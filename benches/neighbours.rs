//! Neighbour search: O(N²) naive vs multi-level grid (serial) vs grid (rayon, all threads).
//!
//! Run with `cargo bench --bench neighbours`. Throughput is in particles per second.
//! `grid_serial` and `grid_parallel` are [`build_serial`] and [`build`], which allocate
//! everything afresh; `grid_parallel_reuse` keeps one [`NeighbourSearch`] and one
//! [`Neighbours`] across builds (`build_into`), as a time-stepping solver would.
//! Clouds: jittered cube lattices (jitter 0.1·Δx) at h/Δx = 0.75 and 1.0, and the graded
//! cloud (sizes 1:10 along z) of `fvpm_benches::graded_cloud`; N ≈ 1e4 (all three methods)
//! and N ≈ 1e5 (grid only).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fvpm_benches::{boxes, graded_cloud, jittered_lattice};
use fvpm_core::neighbours::{build, build_naive, build_serial, NeighbourSearch, Neighbours};

type Cloud = (Vec<[f64; 3]>, Vec<f64>);

fn bench_cloud(c: &mut Criterion, name: &str, make: &dyn Fn(usize) -> Cloud) {
    let mut group = c.benchmark_group(format!("neighbours/{name}"));
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    for n_target in [10_000usize, 100_000] {
        let (x, h) = make(n_target);
        let (lo, hi) = boxes(&x, &h);
        let active = vec![true; x.len()];
        let n = x.len();
        let nb = build(&lo, &hi, &active, 0.0);
        println!(
            "neighbours/{name}: N = {n}, {:.2} neighbours per particle ({} pairs), {} threads",
            nb.index.len() as f64 / n as f64,
            nb.pair_count(),
            rayon::current_num_threads()
        );
        group.throughput(Throughput::Elements(n as u64));
        if n_target <= 10_000 {
            group.bench_with_input(BenchmarkId::new("naive", n), &n, |b, _| {
                b.iter(|| build_naive(black_box(&lo), black_box(&hi), &active, 0.0))
            });
        }
        group.bench_with_input(BenchmarkId::new("grid_serial", n), &n, |b, _| {
            b.iter(|| build_serial(black_box(&lo), black_box(&hi), &active, 0.0))
        });
        group.bench_with_input(BenchmarkId::new("grid_parallel", n), &n, |b, _| {
            b.iter(|| build(black_box(&lo), black_box(&hi), &active, 0.0))
        });
        let mut search = NeighbourSearch::new();
        let mut out = Neighbours::default();
        group.bench_with_input(BenchmarkId::new("grid_parallel_reuse", n), &n, |b, _| {
            b.iter(|| {
                search
                    .build_into(black_box(&lo), black_box(&hi), &active, 0.0, &mut out)
                    .unwrap();
                out.index.len()
            })
        });
    }
    group.finish();
}

fn neighbours(c: &mut Criterion) {
    bench_cloud(c, "jittered_h0.75", &|n| jittered_lattice(n, 0.75, 0.1, 1));
    bench_cloud(c, "jittered_h1.00", &|n| jittered_lattice(n, 1.0, 0.1, 2));
    bench_cloud(c, "graded_1to10", &|n| graded_cloud(n, 3));
}

criterion_group!(benches, neighbours);
criterion_main!(benches);
