use fvpm_benches::jittered_lattice;
use fvpm_core::{geometry, neighbours, Boxes};
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(100_000);
    let (x, h) = jittered_lattice(n, 0.75, 0.1, 3);
    let boxes = Boxes::new(&x, &h);
    let active = vec![true; x.len()];
    let t = std::time::Instant::now();
    let nb = neighbours::build(&boxes.lo, &boxes.hi, &active, 0.0);
    println!("nb {:?}", t.elapsed());
    let mut g = geometry::compute(&boxes, &x, &active, &nb);
    let reps = 5;
    let t = std::time::Instant::now();
    for _ in 0..reps {
        geometry::compute_into(&mut g, &boxes, &x, &active, &nb);
    }
    println!(
        "geometry {:?} per call, threads {}",
        t.elapsed() / reps,
        rayon::current_num_threads()
    );
}
