//! Shared set-up for the benchmarks: jittered lattices and graded clouds.
//!
//! Every generator is deterministic (a seeded [`SplitMix64`]), so a benchmark measures the
//! same cloud on every run and on every machine.

/// Lattice spacing of the generated clouds (m): Δx = 0.1 mm.
pub const DX: f64 = 1e-4;

/// A small, fast, deterministic pseudo-random generator (SplitMix64, Steele et al. 2014).
///
/// Good enough for generating test geometry; not for statistics or cryptography.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator started from `seed` (any value, including 0).
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [-1, 1).
    pub fn symmetric(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
}

/// A jittered cube lattice of about `n_target` particles.
///
/// m = round(∛n_target) points per axis (so m³ particles, at least 1), spacing [`DX`],
/// centres `(k + 0.5)·DX` displaced by a uniform random amount in `±jitter·DX` on each axis,
/// and every half-width `h = h_over_dx·DX`. The body is the cube `[0, m·DX]³`; it is covered
/// without holes by the boxes when `h_over_dx >= 0.5 + jitter`.
///
/// Returns (centres x, half-widths h), in lattice order (x fastest, then y, then z).
pub fn jittered_lattice(
    n_target: usize,
    h_over_dx: f64,
    jitter: f64,
    seed: u64,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    let m = ((n_target as f64).cbrt().round() as usize).max(1);
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::with_capacity(m * m * m);
    for k in 0..m {
        for j in 0..m {
            for i in 0..m {
                let base = [i, j, k].map(|t| (t as f64 + 0.5) * DX);
                x.push(base.map(|b| b + jitter * DX * rng.symmetric()));
            }
        }
    }
    let h = vec![h_over_dx * DX; x.len()];
    (x, h)
}

/// Growth of the particle size from one layer of a [`graded_cloud`] to the next.
pub const GRADED_LAYER_RATIO: f64 = 1.05;

/// A cloud of about `n_target` particles whose size grows smoothly by 1:10 along z.
///
/// The body is the box `[0, L]² × [0, L_z]`, cut into layers along z. Layer k has thickness
/// `dz_k = DX·r^k` (r = [`GRADED_LAYER_RATIO`], k = 0..K with r^(K−1) ≈ 10); within it the
/// particles sit on a square lattice of `n_k = ⌈L/dz_k⌉` points per side (spacing
/// `L/n_k <= dz_k`) at mid-height of the layer, jittered uniformly by ±0.1 of the local
/// spacing on each axis, with half-width `h = 0.75·dz_k`. Neighbouring layers differ in size by
/// only 5 %, and there are no holes: every point of the body lies inside some box (a box
/// reaches at least 0.65·dz_k from its layer's mid-plane, more than the half-thickness).
/// L is chosen so that the total count is close to `n_target`.
///
/// Returns (centres x, half-widths h), layer by layer from fine (z = 0) to coarse.
pub fn graded_cloud(n_target: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let r = GRADED_LAYER_RATIO;
    let layers = (10f64.ln() / r.ln()).round() as usize + 1;
    let dz: Vec<f64> = (0..layers).map(|k| DX * r.powi(k as i32)).collect();
    // Σ_k (L/dz_k)² ≈ n_target.
    let inv_sq: f64 = dz.iter().map(|d| (DX / d).powi(2)).sum();
    let side = ((n_target.max(1) as f64 / inv_sq).sqrt() * DX).max(DX * 10.0);
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::new();
    let mut h = Vec::new();
    let mut z0 = 0.0;
    for &d in &dz {
        let nk = ((side / d).ceil() as usize).max(1);
        let s = side / nk as f64;
        let zc = z0 + 0.5 * d;
        for j in 0..nk {
            for i in 0..nk {
                let c = [(i as f64 + 0.5) * s, (j as f64 + 0.5) * s, zc];
                let jit = [0.1 * s, 0.1 * s, 0.1 * d];
                x.push([0, 1, 2].map(|a| c[a] + jit[a] * rng.symmetric()));
                h.push(0.75 * d);
            }
        }
        z0 += d;
    }
    (x, h)
}

/// The boxes `lo = x − h`, `hi = x + h` of a cloud (as `fvpm_core::Boxes` computes them).
pub fn boxes(x: &[[f64; 3]], h: &[f64]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let b = fvpm_core::Boxes::new(x, h);
    (b.lo, b.hi)
}

/// A general (non-scratch) case file loaded with `fvpm run --set`-style overrides and built
/// into a run, for the examples that measure validation cases (`taylor_case`, `shear_case`):
/// the run, the case's end time (s) and the file's name. `what` names the scene expected,
/// for the error when the file is a scratch case.
pub fn general_run(
    file: &std::path::Path,
    overrides: &[String],
    what: &str,
) -> Result<(fvpm_core::run::Run, f64, String), String> {
    use fvpm_core::recipe::{self, ParsedCase};
    let loaded = recipe::load_any(file, overrides).map_err(|e| e.to_string())?;
    let name = loaded.file.display().to_string();
    let case = match loaded.case {
        ParsedCase::General(c, _) => c,
        ParsedCase::Scratch(..) => return Err(format!("{name} is a scratch case, not {what}")),
    };
    let run = fvpm_core::run::Run::from_scene(&case, &name).map_err(|e| e.to_string())?;
    Ok((run, case.end_time, name))
}
