#![allow(
    clippy::needless_range_loop,
    clippy::clone_on_copy,
    clippy::field_reassign_with_default,
    clippy::manual_is_multiple_of
)] // exploratory study tools
//! Profiling driver for `geometry::compute_into`.
//!
//! `geoprof [N] [cloud] [reps]` with cloud one of `jitter` (h = 0.75 Δx, jitter 0.1, the
//! default), `jitter1` (h = Δx), `lattice` (h = 0.75 Δx, no jitter) or `graded`.
//! Set `GEOPROF_DUMP=file` to write every output bit pattern, `GEOPROF_CMP=file` to compare
//! against such a dump (prints the number of differing values and the largest difference
//! relative to the field's largest magnitude).
use fvpm_benches::{graded_cloud, jittered_lattice};
use fvpm_core::{geometry, neighbours, Boxes, Geometry};

fn flatten(g: &Geometry) -> Vec<(&'static str, Vec<f64>)> {
    let v3 = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    vec![
        ("volume", g.volume.clone()),
        ("boundary", v3(&g.boundary)),
        ("exposed", g.exposed_area.clone()),
        ("gamma", v3(&g.gamma)),
        ("moment", g.moment.clone()),
    ]
}

/// CPU time of the whole process (user + system, all threads) from /proc, in seconds;
/// 0 where /proc is missing. Less sensitive than wall time to other jobs on the machine.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // fields after the command name in parentheses; utime and stime are fields 14 and 15
    let rest = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap_or(0.0) + f[12].parse::<f64>().unwrap_or(0.0);
    ticks / 100.0
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map(|s| s.parse().unwrap()).unwrap_or(100_000);
    let cloud = args.next().unwrap_or_else(|| "jitter".into());
    let reps: u32 = args.next().map(|s| s.parse().unwrap()).unwrap_or(5);
    let (x, h) = match cloud.as_str() {
        "jitter" => jittered_lattice(n, 0.75, 0.1, 3),
        "jitter1" => jittered_lattice(n, 1.0, 0.1, 4),
        "lattice" => jittered_lattice(n, 0.75, 0.0, 5),
        "graded" => graded_cloud(n, 6),
        other => panic!("unknown cloud {other}"),
    };
    let boxes = Boxes::new(&x, &h);
    let active = vec![true; x.len()];
    let t = std::time::Instant::now();
    let nb = neighbours::build(&boxes.lo, &boxes.hi, &active, 0.0);
    println!(
        "{cloud}: {} particles, {:.1} neighbours per particle, nb {:?}",
        x.len(),
        nb.index.len() as f64 / x.len() as f64,
        t.elapsed()
    );
    let mut g = geometry::compute(&boxes, &x, &active, &nb);
    let cpu0 = cpu_seconds();
    let t = std::time::Instant::now();
    let mut best = std::time::Duration::MAX;
    for _ in 0..reps {
        let t1 = std::time::Instant::now();
        geometry::compute_into(&mut g, &boxes, &x, &active, &nb);
        best = best.min(t1.elapsed());
    }
    let per = t.elapsed() / reps;
    let cpu = (cpu_seconds() - cpu0) / f64::from(reps);
    println!(
        "geometry {per:?} per call, {:.3} us per particle, cpu {:.1} ms per call, \
         best {:.2} ms, threads {}",
        per.as_secs_f64() * 1e6 / x.len() as f64,
        cpu * 1e3,
        best.as_secs_f64() * 1e3,
        rayon::current_num_threads()
    );
    let fields = flatten(&g);
    if let Ok(path) = std::env::var("GEOPROF_DUMP") {
        let bytes: Vec<u8> = fields
            .iter()
            .flat_map(|(_, v)| v.iter().flat_map(|f| f.to_le_bytes()))
            .collect();
        std::fs::write(&path, bytes).unwrap();
    }
    if let Ok(path) = std::env::var("GEOPROF_CMP") {
        let bytes = std::fs::read(&path).unwrap();
        let mut it = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()));
        for (name, v) in &fields {
            let old: Vec<f64> = it.by_ref().take(v.len()).collect();
            assert_eq!(old.len(), v.len(), "dump too short at {name}");
            let scale = old.iter().fold(0.0f64, |m, a| m.max(a.abs()));
            let ndiff = v
                .iter()
                .zip(&old)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            let dmax = v
                .iter()
                .zip(&old)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            println!(
                "  {name}: {ndiff} of {} differ, max |diff|/scale = {:.2e}",
                v.len(),
                dmax / scale.max(f64::MIN_POSITIVE)
            );
        }
        assert!(it.next().is_none(), "dump too long");
    }
}
