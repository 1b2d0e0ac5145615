//! Several tools in one scene (issue 14, item 3): sphere grains scratching a copper plate,
//! each reported on its own (`forces_tool{k}.csv`, the `tool{k}_*` columns of history.csv,
//! one `tool_loads` entry each in the summary). Two grains far apart each carry the load
//! of the grain alone; a grain in another's groove carries less.

use fvpm_core::run::summary::summary;
use fvpm_core::run::Run;

const R: f64 = 100e-6;
const DEPTH: f64 = 15e-6;
const SPEED: f64 = 100.0;
const SLIDE: f64 = 0.3e-3;
const X0: f64 = 0.35e-3;

/// A grain at lateral position `y` that starts its descent at `delay` (s): down to DEPTH
/// below the plate's top z = 0 at SPEED, then a slide of SLIDE along +x from X0.
fn grain(y: f64, delay: f64) -> String {
    let z0 = R;
    let zb = R - DEPTH;
    let t1 = delay + DEPTH / SPEED;
    let t2 = t1 + SLIDE / SPEED;
    format!(
        "[[tool]]\nsphere = {{ radius = {R:e} }}\npath = [[0.0, {X0:e}, {y:e}, {z0:e}], [{delay:e}, {X0:e}, {y:e}, {z0:e}], [{t1:e}, {X0:e}, {y:e}, {zb:e}], [{t2:e}, {x1:e}, {y:e}, {zb:e}]]\n",
        x1 = X0 + SLIDE
    )
}

/// A 1.1 × 1.2 × 0.3 mm copper plate (50 µm lattice, bottom layer fixed) with `grains`,
/// at Courant number 1 with the geometry every 4 steps (as `cases/scratch.toml`).
fn plate(grains: &[String], end_time: f64) -> Run {
    let text = format!(
        "scene = \"general\"\nend_time = {end_time:e}\n[output]\ninterval = 0.0\n[[body]]\nname = \"plate\"\nspacing = 50e-6\n[body.box]\nlo = [0.0, -0.6e-3, -0.3e-3]\nhi = [1.1e-3, 0.6e-3, 0.0]\n[[fixed]]\nlo = [-1.0, -1.0, -1.0]\nhi = [1.0, 1.0, -0.27e-3]\n[solver]\ncfl = 1.0\ngeometry_interval = 4\n{}",
        grains.concat()
    );
    Run::from_text(&text, "grinding test", &[]).unwrap()
}

/// Mean normal load on tool k over the middle half of its slide that starts after `delay`.
fn mid_load(run: &Run, k: usize, delay: f64) -> f64 {
    let t0 = delay + DEPTH / SPEED + 0.25 * SLIDE / SPEED;
    let t1 = t0 + 0.5 * SLIDE / SPEED;
    let probe = run.probes.tool_loads.iter().find(|t| t.tool == k).unwrap();
    let l: Vec<f64> = probe
        .rows
        .iter()
        .filter(|r| r.t_s >= t0 && r.t_s <= t1)
        .map(|r| r.normal_n)
        .collect();
    assert!(l.len() > 10, "{} rows", l.len());
    l.iter().sum::<f64>() / l.len() as f64
}

fn finish(run: &mut Run) {
    while !run.finished() {
        run.step().unwrap();
    }
}

#[test]
fn grains_far_apart_each_carry_the_load_of_one_grain() {
    let end = DEPTH / SPEED + SLIDE / SPEED;
    let mut one = plate(&[grain(-0.3e-3, 0.0)], end);
    finish(&mut one);
    let alone = mid_load(&one, 0, 0.0);
    let mut two = plate(&[grain(-0.3e-3, 0.0), grain(0.3e-3, 0.0)], end);
    finish(&mut two);
    let (a, b) = (mid_load(&two, 0, 0.0), mid_load(&two, 1, 0.0));
    let s = summary(&two, None, 0.0, 1, None);
    println!(
        "grain alone: L = {alone:.4} N; two grains 0.6 mm apart: L = {a:.4} N ({:+.3} %), {b:.4} N ({:+.3} %); {} particles, {} steps",
        100.0 * (a / alone - 1.0),
        100.0 * (b / alone - 1.0),
        s.particles,
        s.steps
    );
    // each grain is reported on its own
    assert_eq!(s.tool_loads.len(), 2);
    assert_eq!(s.tool_loads[1].file, "forces_tool1.csv");
    let h = two.probes.history.as_ref().unwrap().csv(2);
    assert!(h
        .lines()
        .next()
        .unwrap()
        .ends_with("tool1_fx_N,tool1_fy_N,tool1_fz_N"));
    for (what, l) in [("grain 0", a), ("grain 1", b)] {
        assert!(
            (l / alone - 1.0).abs() <= 0.01,
            "{what}: L = {l} N vs {alone} N alone"
        );
    }
}

#[test]
fn a_grain_in_another_groove_carries_less() {
    // the follower descends on the same line 2 µs later: 200 µm = 2 R behind the leader
    let delay = 2e-6;
    let end = delay + DEPTH / SPEED + SLIDE / SPEED;
    let mut run = plate(&[grain(0.0, 0.0), grain(0.0, delay)], end);
    finish(&mut run);
    let (lead, follow) = (mid_load(&run, 0, 0.0), mid_load(&run, 1, delay));
    println!(
        "leader L = {lead:.4} N, follower in its groove 200 µm behind L = {follow:.4} N ({:.1} % of the leader's)",
        100.0 * follow / lead
    );
    assert!(follow < 0.9 * lead, "follower {follow} N, leader {lead} N");
}
