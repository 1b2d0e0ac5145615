//! The per-phase profile of the solver step (issue 16): every phase is non-negative, the
//! phases add up to the wall time of the steps (at least half of it, never more), the
//! contact is timed when there is a tool and the images when there is a symmetry plane,
//! summary.json carries the profile keys, and `fvpm run --profile` gives the same results,
//! bit for bit, as the run without it. No assertion on speed.

use std::path::{Path, PathBuf};
use std::time::Instant;

use fvpm_core::profile::Phase;
use fvpm_core::run::Run;
use fvpm_core::snapshot;

fn case_file() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/scratch.toml"
    ))
}

/// The 866-particle seed case (80 µm spacing), full or half model.
fn tiny(half: bool) -> Vec<String> {
    fvpm_tests::tiny_scratch_overrides()
        .into_iter()
        .chain([
            format!("specimen.half={half}"),
            "output.plots=false".to_string(),
        ])
        .collect()
}

fn tiny_run(half: bool) -> Run {
    let path = case_file();
    let text = std::fs::read_to_string(&path).expect("cases/scratch.toml");
    Run::from_text(&text, "cases/scratch.toml", &tiny(half)).expect("tiny case")
}

/// Steps `run` `steps` times; the wall time spent in the steps (s).
fn timed_steps(run: &mut Run, steps: usize) -> f64 {
    let mut wall = 0.0;
    for _ in 0..steps {
        let t = Instant::now();
        run.step().expect("step");
        wall += t.elapsed().as_secs_f64();
    }
    wall
}

fn check_sums(run: &Run, steps: usize, wall: f64) {
    let p = run.sim.profile();
    for (phase, s, _) in p.entries() {
        assert!(s >= 0.0 && s.is_finite(), "{}: {s} s", phase.name());
    }
    let sum: f64 = p.entries().map(|e| e.1).sum();
    assert_eq!(sum, p.total_seconds());
    assert!(
        sum <= wall,
        "the phases add up to {sum} s, above the steps' wall time {wall} s"
    );
    assert!(
        sum >= 0.5 * wall,
        "the phases add up to {sum} s, below half the steps' wall time {wall} s"
    );
    assert_eq!(p.steps(), steps as u64);
    assert_eq!(p.calls(Phase::Other), steps as u64);
    assert_eq!(p.calls(Phase::Backup), steps as u64);
    assert_eq!(p.calls(Phase::Gradient), steps as u64);
    assert_eq!(p.calls(Phase::Forces), steps as u64);
    assert_eq!(p.calls(Phase::Contact), steps as u64);
    // the seed case recomputes the geometry every 4th step
    let interval = u64::from(run.sim.options.geometry_interval);
    assert!(p.calls(Phase::Geometry) >= steps as u64 / interval);
    let n = run.sim.particles.len() as u64;
    assert_eq!(p.particle_steps(), n * steps as u64);
}

#[test]
fn the_phases_add_up_to_the_step_time_and_time_the_contact() {
    let mut run = tiny_run(false);
    // the set-up's geometry and forces are not steps
    assert_eq!(run.sim.profile().total_seconds(), 0.0);
    assert!(run.sim.tools.len() == 1 && run.sim.planes.is_empty());
    let steps = 40;
    let wall = timed_steps(&mut run, steps);
    check_sums(&run, steps, wall);
    let p = run.sim.profile();
    assert!(p.seconds(Phase::Contact) > 0.0, "a tool, no contact time");
    assert!(p.seconds(Phase::Forces) > 0.0);
    assert!(p.seconds(Phase::Geometry) > 0.0);
    assert!(
        p.seconds(Phase::Neighbours) > 0.0,
        "the first step's skin test"
    );
    // reset: a fresh start
    run.sim.reset_profile();
    assert_eq!(run.sim.profile().total_seconds(), 0.0);
    let wall = timed_steps(&mut run, 8);
    check_sums(&run, 8, wall);
}

#[test]
fn the_half_model_times_its_images() {
    let mut run = tiny_run(true);
    assert!(!run.sim.planes.is_empty());
    let steps = 40;
    let wall = timed_steps(&mut run, steps);
    check_sums(&run, steps, wall);
    let p = run.sim.profile();
    // images synced after the kick every step, and in every geometry update
    assert!(p.calls(Phase::Ghosts) >= steps as u64);
    assert!(p.seconds(Phase::Ghosts) > 0.0);
}

/// Two Runs stepped alike give the same bits whether or not anyone reads the profile.
#[test]
fn reading_the_profile_changes_nothing() {
    let (mut a, mut b) = (tiny_run(true), tiny_run(true));
    for k in 0..30 {
        a.step().expect("step");
        b.step().expect("step");
        if k % 3 == 0 {
            let _ = b.sim.profile().total_seconds();
            b.sim.reset_profile();
        }
    }
    assert_eq!(a.sim.particles, b.sim.particles);
    assert_eq!(a.sim.energies, b.sim.energies);
    assert_eq!(a.sim.tool_forces, b.sim.tool_forces);
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("profile")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn cli_run(out: &Path, profile: bool) -> serde_json::Value {
    let mut args: Vec<String> = vec!["fvpm".into(), "run".into()];
    args.push(case_file().display().to_string());
    for s in tiny(true) {
        args.push("--set".into());
        args.push(s);
    }
    args.extend(["--out".into(), out.display().to_string(), "--quiet".into()]);
    if profile {
        args.push("--profile".into());
    }
    assert_eq!(fvpm_cli::main_with_args(args), 0, "fvpm run");
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

#[test]
fn the_profile_flag_changes_no_result_and_summary_json_has_the_profile() {
    let (da, db) = (fresh_dir("plain"), fresh_dir("profiled"));
    let (mut a, mut b) = (cli_run(&da, false), cli_run(&db, true));
    // the profile keys, in both runs
    for s in [&a, &b] {
        let p = s["profile"].as_object().expect("summary.json: profile");
        for phase in Phase::ALL {
            let key = format!("{}_s", phase.name());
            let v = p[&key].as_f64().unwrap_or(-1.0);
            assert!(v >= 0.0, "profile.{key} = {v}");
        }
        let steps = s["steps"].as_u64().expect("steps");
        assert_eq!(p["steps"].as_u64(), Some(steps));
        let n = s["particles"].as_u64().expect("particles");
        assert_eq!(p["particle_steps"].as_u64(), Some(n * steps));
        let step_s = p["step_s"].as_f64().expect("step_s");
        let wall = s["wall_seconds"].as_f64().expect("wall_seconds");
        assert!(
            step_s > 0.0 && step_s <= wall,
            "step_s {step_s}, wall {wall}"
        );
        assert!(p["contact_s"].as_f64().unwrap_or(0.0) > 0.0);
        assert!(p["ghosts_s"].as_f64().unwrap_or(0.0) > 0.0);
    }
    // everything but the clock's readings is the same
    for s in [&mut a, &mut b] {
        let o = s.as_object_mut().expect("summary object");
        for key in ["wall_seconds", "particle_steps_per_second", "profile"] {
            assert!(o.remove(key).is_some(), "summary.json: {key}");
        }
    }
    assert_eq!(a, b);
    for name in ["forces.csv", "topography.csv", "profile.csv"] {
        let read = |d: &Path| std::fs::read(d.join(name)).expect(name);
        assert!(read(&da) == read(&db), "{name} differs");
    }
    let last = |d: &Path| snapshot::read_snapshot(&d.join("particles_0001.h5")).expect("snapshot");
    let (sa, sb) = (last(&da), last(&db));
    assert!(sa.step > 0);
    assert_eq!(sa.positions, sb.positions);
    assert_eq!(sa, sb);
}
