use fvpm_core::{geometry, neighbours, Boxes};
fn main() {
    for jit in [0.0, 0.05, 0.1, 0.2] {
        let (x, h) = fvpm_benches::jittered_lattice(8000, 0.75, jit, 1);
        let b = Boxes::new(&x, &h);
        let act = vec![true; x.len()];
        let nb = neighbours::build(&b.lo, &b.hi, &act, 0.0);
        let g = geometry::compute(&b, &x, &act, &nb);
        let mut worst: f64 = 0.0;
        let mut mean = 0.0;
        let mut cnt = 0.0;
        for i in 0..x.len() {
            if g.exposed_area[i] > 0.0 {
                continue;
            }
            let mut m = [[0.0f64; 3]; 3];
            for e in nb.row(i) {
                let j = nb.index[e] as usize;
                let be = g.beta(&nb, e);
                for a in 0..3 {
                    for c in 0..3 {
                        m[a][c] += 0.5 * (x[j][a] - x[i][a]) * be[c];
                    }
                }
            }
            let v = g.volume[i];
            let mut dev: f64 = 0.0;
            for a in 0..3 {
                for c in 0..3 {
                    let want = if a == c { v } else { 0.0 };
                    dev = dev.max(((m[a][c] - want) / v).abs());
                }
            }
            worst = worst.max(dev);
            mean += dev;
            cnt += 1.0;
        }
        println!(
            "jitter {jit}: interior max |M/V - I| = {worst:.4}, mean {:.4}",
            mean / cnt
        );
    }
}
