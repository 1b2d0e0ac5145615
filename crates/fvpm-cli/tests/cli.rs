//! The `fvpm` binary end to end on an 866-particle scratch (about 560 steps): resume ends
//! where the uninterrupted run ends, a run killed at any moment leaves only whole files
//! (and resumes), and 1 and 2 threads write the same outputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fvpm_core::run::checkpoint;
use fvpm_core::{case, snapshot};

const FVPM: &str = env!("CARGO_BIN_EXE_fvpm");

fn case_file() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/scratch.toml"
    ))
}

/// `--set` items of the tiny case, plus output intervals.
fn tiny(snapshot_interval: f64, checkpoint_interval: f64) -> Vec<String> {
    let mut v: Vec<String> = [
        "specimen.finest_spacing=80e-6",
        "specimen.refined_radius=250e-6",
        "specimen.total_radius=0.5e-3",
        "specimen.scratch_length=0.6e-3",
        "indenter.start_x=0.15e-3",
        "indenter.slide_distance=0.2e-3",
        "indenter.depth=30e-6",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.push(format!("output.snapshot_interval={snapshot_interval:e}"));
    v.push(format!(
        "output.checkpoint_interval={checkpoint_interval:e}"
    ));
    v
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.parent().unwrap()).unwrap();
    d
}

fn command(args: &[String], out: &Path, threads: Option<usize>) -> Command {
    let mut c = Command::new(FVPM);
    c.args(args).arg("--out").arg(out).arg("--quiet");
    if let Some(t) = threads {
        c.arg("--threads").arg(t.to_string());
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn run_args(sets: &[String]) -> Vec<String> {
    let mut a = vec!["run".to_string(), case_file().display().to_string()];
    for s in sets {
        a.push("--set".into());
        a.push(s.clone());
    }
    a
}

fn run_ok(args: &[String], out: &Path, threads: Option<usize>) {
    let o = command(args, out, threads).output().unwrap();
    assert!(
        o.status.success(),
        "fvpm {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn resume_ok(checkpoint: &Path, out: &Path, threads: Option<usize>) {
    run_ok(
        &["resume".to_string(), checkpoint.display().to_string()],
        out,
        threads,
    );
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// summary.json without the numbers that depend on the machine (wall time, threads, the
/// steps' wall time per phase).
fn summary_without_timing(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    let o = v.as_object_mut().unwrap();
    for k in [
        "wall_seconds",
        "threads",
        "particle_steps_per_second",
        "profile",
    ] {
        assert!(o.remove(k).is_some(), "summary.json has no {k}");
    }
    v
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn bits3(v: &[[f64; 3]]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

/// The snapshot arrays of two folders agree bit for bit, file by file.
fn same_snapshots(a: &Path, b: &Path) -> usize {
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.starts_with("particles_") && n.ends_with(".h5"))
            .collect();
        v.sort();
        v
    };
    let (na, nb) = (names(a), names(b));
    assert_eq!(na, nb, "different snapshot files");
    for n in &na {
        let (x, y) = (
            snapshot::read_snapshot(&a.join(n)).unwrap(),
            snapshot::read_snapshot(&b.join(n)).unwrap(),
        );
        assert_eq!(x.step, y.step, "{n}");
        assert_eq!(x.time.to_bits(), y.time.to_bits(), "{n}");
        assert_eq!(bits3(&x.positions), bits3(&y.positions), "{n} positions");
        assert_eq!(bits3(&x.velocities), bits3(&y.velocities), "{n} velocities");
        assert_eq!(bits(&x.stress), bits(&y.stress), "{n} stress");
        assert_eq!(bits(&x.plastic_strain), bits(&y.plastic_strain), "{n}");
        assert_eq!(bits(&x.damage), bits(&y.damage), "{n} damage");
        assert_eq!(bits(&x.volume), bits(&y.volume), "{n} volume");
        assert_eq!(x.active, y.active, "{n} active");
        assert_eq!(x.id, y.id, "{n} id");
        assert_eq!(
            bits(&x.indenter_force),
            bits(&y.indenter_force),
            "{n} indenter force"
        );
    }
    assert_eq!(
        read(&a.join(snapshot::XDMF_NAME)),
        read(&b.join(snapshot::XDMF_NAME))
    );
    na.len()
}

#[test]
fn resume_ends_where_the_uninterrupted_run_ends() {
    let sets = tiny(5e-7, 1e-6);
    let whole = fresh_dir("resume-whole");
    run_ok(&run_args(&sets), &whole, None);
    let ck = whole.join("checkpoint.h5");
    // the last checkpoint (t ≈ 2e-6 s of 2.3e-6 s) is kept: resume it elsewhere, on one
    // thread (the run had all cores)
    let again = fresh_dir("resume-again");
    resume_ok(&ck, &again, Some(1));
    assert_eq!(
        read(&whole.join("forces.csv")),
        read(&again.join("forces.csv"))
    );
    assert_eq!(
        summary_without_timing(&whole),
        summary_without_timing(&again)
    );
    assert_eq!(
        read(&whole.join("topography.csv")),
        read(&again.join("topography.csv"))
    );
    assert!(same_snapshots(&whole, &again) >= 5);
}

/// Every file under its final name in `dir` is whole and readable; returns the names.
fn check_whole(dir: &Path) -> Vec<String> {
    let mut seen = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return seen;
    };
    for e in entries {
        let name = e.unwrap().file_name().into_string().unwrap();
        let path = dir.join(&name);
        if name.ends_with(".tmp") {
            continue;
        }
        let text = || read(&path);
        match name.as_str() {
            "checkpoint.h5" => {
                checkpoint::read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            n if n.ends_with(".h5") => {
                snapshot::read_snapshot(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            "particles.xdmf" => {
                let t = text();
                assert!(t.ends_with("</Xdmf>\n"), "{name} is cut");
                for line in t.lines().filter(|l| l.contains(".h5:/")) {
                    let start = line.find('>').unwrap() + 1;
                    let file = &line[start..line.find(":/").unwrap()];
                    assert!(dir.join(file).exists(), "{name} names a missing {file}");
                }
            }
            "case.toml" => {
                case::parse(&text(), &name, &[]).unwrap_or_else(|e| panic!("{e}"));
            }
            "summary.json" => {
                let v: serde_json::Value =
                    serde_json::from_str(&text()).unwrap_or_else(|e| panic!("{name}: {e}"));
                assert!(v.get("finished").is_some(), "{name} lacks keys");
            }
            "forces.csv" | "topography.csv" | "profile.csv" => {
                let t = text();
                assert!(t.ends_with('\n'), "{name} is cut");
                let mut lines = t.lines();
                let columns = lines.next().unwrap().split(',').count();
                for l in lines {
                    let f: Vec<&str> = l.split(',').collect();
                    assert_eq!(f.len(), columns, "{name}: row {l:?}");
                    for v in f.iter().filter(|v| !v.is_empty()) {
                        v.parse::<f64>()
                            .unwrap_or_else(|e| panic!("{name}: {v:?}: {e}"));
                    }
                }
            }
            "forces.png" | "topography.png" | "profile.png" => {
                let b = std::fs::read(&path).unwrap();
                assert!(b.starts_with(b"\x89PNG\r\n\x1a\n"), "{name} header");
                assert!(b.ends_with(&[0xAE, 0x42, 0x60, 0x82]), "{name} is cut");
            }
            other => panic!("unexpected output file {other}"),
        }
        seen.push(name);
    }
    seen.sort();
    seen
}

fn temporaries(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn a_killed_run_leaves_whole_files_and_resumes() {
    // a snapshot and a checkpoint every ~12 steps; the process is killed the moment a
    // temporary file is seen for the k-th time (mostly inside a write: the test prints how
    // many kills left a temporary file behind)
    let sets = tiny(5e-8, 5e-8);
    let reference = fresh_dir("kill-reference");
    run_ok(&run_args(&sets), &reference, None);
    let reference_forces = read(&reference.join("forces.csv"));
    let (mut resumed, mut mid_write) = (0, 0);
    for (k, target) in [1usize, 4, 12, 25, 40, 60, 80].iter().enumerate() {
        let dir = fresh_dir(&format!("kill-{k}"));
        let mut child = command(&run_args(&sets), &dir, None).spawn().unwrap();
        let (mut sightings, mut seen) = (0, false);
        let t0 = Instant::now();
        while sightings < *target && t0.elapsed() < Duration::from_secs(60) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            let now = temporaries(&dir) > 0;
            if now && !seen {
                sightings += 1;
            }
            seen = now;
            std::thread::sleep(Duration::from_micros(200));
        }
        let _ = child.kill();
        let status = child.wait().unwrap();
        let files = check_whole(&dir);
        let left = temporaries(&dir);
        mid_write += usize::from(left > 0);
        println!(
            "kill {k} at the {target}th write seen: {} whole files, {left} temporary",
            files.len()
        );
        if status.success() {
            // it finished before the kill: everything must be there
            assert!(files.contains(&"summary.json".to_string()));
            continue;
        }
        if files.contains(&"checkpoint.h5".to_string()) {
            resume_ok(&dir.join("checkpoint.h5"), &dir, None);
            check_whole(&dir);
            assert_eq!(
                read(&dir.join("forces.csv")),
                reference_forces,
                "kill {k}: resumed forces differ"
            );
            same_snapshots(&reference, &dir);
            resumed += 1;
        }
    }
    println!("{mid_write} of 7 kills landed inside a write, {resumed} resumed");
    assert!(
        resumed >= 4,
        "only {resumed} kills left a checkpoint to resume"
    );
}

#[test]
fn one_and_two_threads_write_the_same_outputs() {
    let sets = tiny(5e-7, 0.0);
    let one = fresh_dir("threads-1");
    let two = fresh_dir("threads-2");
    run_ok(&run_args(&sets), &one, Some(1));
    run_ok(&run_args(&sets), &two, Some(2));
    assert_eq!(read(&one.join("forces.csv")), read(&two.join("forces.csv")));
    let (a, b) = (summary_without_timing(&one), summary_without_timing(&two));
    assert_eq!(a, b);
    assert!(same_snapshots(&one, &two) >= 5);
    for f in ["topography.csv", "profile.csv", "case.toml"] {
        assert_eq!(read(&one.join(f)), read(&two.join(f)), "{f}");
    }
    let s: serde_json::Value = serde_json::from_str(&read(&two.join("summary.json"))).unwrap();
    assert_eq!(s["threads"], 2);
}

#[test]
fn resume_rejects_bad_checkpoints_with_exit_code_2() {
    let dir = fresh_dir("bad-checkpoint");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("checkpoint.h5");
    std::fs::write(&p, b"garbage").unwrap();
    for args in [
        vec!["resume".to_string(), p.display().to_string()],
        vec![
            "resume".to_string(),
            dir.join("none.h5").display().to_string(),
        ],
        vec![
            "resume".to_string(),
            p.display().to_string(),
            "--set".into(),
            "indenter.depth=1e-6".into(),
        ],
    ] {
        let t = Instant::now();
        let o = command(&args, &dir, None).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!String::from_utf8_lossy(&o.stderr).is_empty());
        assert!(t.elapsed() < Duration::from_secs(30));
    }
}

fn validation_case(name: &str) -> String {
    format!(
        "{}/../../cases/validation/{name}",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn general_cases_run_and_the_bad_one_exits_2() {
    // a general scene runs through the same CLI: a short wave_speed run writes its files
    let dir = fresh_dir("general-wave");
    let args: Vec<String> = [
        "run",
        &validation_case("wave_speed.toml"),
        "--set",
        "end_time=2e-7",
        "--set",
        "output.snapshot_interval=1e-7",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let o = command(&args, &dir, None).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in [
        "case.toml",
        "history.csv",
        "summary.json",
        "particles.xdmf",
        "history.png",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let xdmf = read(&dir.join("particles.xdmf"));
    assert!(
        !xdmf.contains("indenter") && xdmf.matches("<Time ").count() == 3,
        "{xdmf}"
    );
    let s: serde_json::Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    assert_eq!(s["particles"], 720);
    assert!((s["time_s"].as_f64().unwrap() - 2e-7).abs() < 1e-18);
    let snap = snapshot::read_snapshot(&dir.join("particles_0002.h5")).unwrap();
    assert_eq!(snap.positions.len(), 720);
    assert!(
        snap.indenter_centre[0].is_nan(),
        "no indenter in a general scene"
    );
    assert!((snap.time - 2e-7).abs() < 1e-18);
    // a fixed time step above the CFL limit: check and run exit 2 with the named error
    for cmd in ["check", "run"] {
        let dir = fresh_dir(&format!("general-cfl-{cmd}"));
        let args = vec![cmd.to_string(), validation_case("cfl_rejected.toml")];
        let o = command(&args, &dir, None).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{cmd}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("cfl_rejected.toml") && err.contains("exceeds the stability limit"),
            "{err}"
        );
        assert!(!dir.exists(), "a bad case writes nothing");
    }
}

#[test]
fn plot_redraws_a_finished_run_and_names_a_bad_file() {
    let dir = fresh_dir("plot");
    run_ok(&run_args(&tiny(0.0, 0.0)), &dir, None);
    let pictures = ["forces.png", "topography.png", "profile.png"];
    for f in pictures {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    let plot = |extra: &[&str]| {
        let mut c = Command::new(FVPM);
        c.arg("plot").arg(&dir).args(extra);
        c.output().unwrap()
    };
    let o = plot(&["--xlim", "-0.05,0.1", "--zlim", "-20,5"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("forces.png, topography.png, profile.png in "),
        "{out}"
    );
    for f in pictures {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 5_000, "{f}");
    }
    // bad limits and a damaged file: exit 2, the message names the file and the line
    assert_eq!(plot(&["--xlim", "2,1"]).status.code(), Some(2));
    std::fs::write(
        dir.join("forces.csv"),
        "t_s,x_m,y_m,z_m,normal_N,tangential_N,lateral_N\n1,2,x,4,5,6,7\n",
    )
    .unwrap();
    let o = plot(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("forces.csv: line 2: `x` is not a number"),
        "{err}"
    );
    let o = Command::new(FVPM)
        .arg("plot")
        .arg(dir.join("none"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("none"), "{err}");
}

fn general_args(file: &str, sets: &[&str]) -> Vec<String> {
    let mut a = vec!["run".to_string(), file.to_string()];
    for s in sets {
        a.push("--set".into());
        a.push(s.to_string());
    }
    a
}

/// summary.json of a general scene without the numbers that depend on the machine.
fn general_summary_without_timing(dir: &Path) -> serde_json::Value {
    let mut v = summary_without_timing(dir);
    assert!(v.as_object_mut().unwrap().remove("wall_time_s").is_some());
    v
}

/// Run `args` straight into one folder, resume its last checkpoint (on one thread) into
/// another, and compare every result file named in `files`, the summary and the snapshots.
fn resume_matches_the_straight_run(name: &str, args: &[String], files: &[&str]) {
    let whole = fresh_dir(&format!("{name}-whole"));
    run_ok(args, &whole, None);
    let again = fresh_dir(&format!("{name}-again"));
    resume_ok(&whole.join("checkpoint.h5"), &again, Some(1));
    for f in files {
        assert_eq!(read(&whole.join(f)), read(&again.join(f)), "{name}: {f}");
    }
    assert_eq!(
        general_summary_without_timing(&whole),
        general_summary_without_timing(&again),
        "{name}: summary.json"
    );
    assert!(same_snapshots(&whole, &again) >= 3, "{name}: snapshots");
}

#[test]
fn resume_of_the_taylor_case_is_bit_identical() {
    // the Taylor bar's first 6 µs (~55 steps), checkpoints every 2.5 µs: the last one at
    // 5 µs is resumed
    let args = general_args(
        &validation_case("taylor.toml"),
        &[
            "end_time=6e-6",
            "output.checkpoint_interval=2.5e-6",
            "output.snapshot_interval=2e-6",
        ],
    );
    resume_matches_the_straight_run("resume-taylor", &args, &["history.csv", "case.toml"]);
}

/// A cube pressed onto a rigid plane tool (touching its boxes at t = 0) by a held top layer
/// whose velocity is ramped up.
const PLANE_CASE: &str = r#"
scene = "general"
title = "cube on a plane tool"
end_time = 1.2e-6

[output]
interval = 0.0
snapshot_interval = 4e-7
checkpoint_interval = 5e-7

[[body]]
spacing = 1e-4
velocity = [0.0, 0.0, -5.0]
[body.box]
lo = [0.0, 0.0, 0.0]
hi = [4e-4, 4e-4, 4e-4]

[[fixed]]
lo = [0.0, 0.0, 3e-4]
hi = [4e-4, 4e-4, 4e-4]
velocity = [0.0, 0.0, -10.0]
ramp_time = 8e-7

[[tool]]
plane = { point = [0.0, 0.0, 0.0], normal = [0.0, 0.0, 1.0] }   # the cube's material surface
"#;

#[test]
fn a_checkpoint_with_a_plane_tool_and_ramped_groups_resumes_bit_identically() {
    let dir = fresh_dir("plane-case");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("plane.toml");
    std::fs::write(&file, PLANE_CASE).unwrap();
    let args = general_args(&file.display().to_string(), &[]);
    resume_matches_the_straight_run("resume-plane", &args, &["history.csv", "forces_tool0.csv"]);
    // the tool was loaded: the cube pressed on it (f_z < 0) in most rows
    let whole = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli/resume-plane-whole");
    let loads = read(&whole.join("forces_tool0.csv"));
    let normal: Vec<f64> = loads
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect();
    let pressed = normal.iter().filter(|&&l| l < 0.0).count();
    assert!(
        2 * pressed > normal.len(),
        "normal loads on the plane {loads}"
    );
}

#[test]
fn check_warns_of_a_fast_scratch_at_a_large_courant_number() {
    // the seed's 100 m/s at the case file's CFL 1 is quiet; 400 m/s at CFL 1 warns and names
    // the option; at CFL 0.5 it is quiet again (docs/validation.md, "Off the seed")
    let check = |sets: &[&str]| -> String {
        let mut c = Command::new(FVPM);
        c.arg("check").arg(case_file());
        for s in sets {
            c.arg("--set").arg(s);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let seed = check(&[]);
    assert!(!seed.contains("warning"), "{seed}");
    let fast = check(&["indenter.slide_speed=400"]);
    assert!(
        fast.contains("warning") && fast.contains("400 m/s") && fast.contains("solver.cfl=0.5"),
        "{fast}"
    );
    let fast_small_step = check(&["indenter.slide_speed=400", "solver.cfl=0.5"]);
    assert!(!fast_small_step.contains("warning"), "{fast_small_step}");
}
