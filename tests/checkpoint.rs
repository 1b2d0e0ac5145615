//! Checkpoints and snapshots (issue 5): a run checkpointed at step k and resumed ends bit
//! for bit where the uninterrupted run ends; snapshot files read back to the simulation's
//! arrays; damaged checkpoint files are errors, not panics.

use std::path::PathBuf;

use fvpm_core::case;
use fvpm_core::recipe::ParsedCase;
use fvpm_core::run::checkpoint::{self, CheckpointError};
use fvpm_core::run::{Outputs, Run};
use fvpm_core::snapshot;
use fvpm_core::solver::state::SolverState;
use fvpm_core::solver::Kind;

/// The seed case on an 866-particle specimen (80 µm spacing), geometry every 4 steps.
fn tiny_case() -> (case::Case, String) {
    tiny_case_model(false)
}

/// [`tiny_case`] as the full model or as the half model (a symmetry plane with images).
fn tiny_case_model(half: bool) -> (case::Case, String) {
    tiny_case_with(half, &[])
}

/// [`tiny_case_model`] with extra overrides.
fn tiny_case_with(half: bool, extra: &[&str]) -> (case::Case, String) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/scratch.toml");
    let text = std::fs::read_to_string(path).expect("cases/scratch.toml");
    let overrides: Vec<String> = fvpm_tests::tiny_scratch_overrides()
        .into_iter()
        .chain(["output.force_interval=0.0".to_string()])
        .chain([format!("specimen.half={half}")])
        .chain(extra.iter().map(|s| s.to_string()))
        .collect();
    case::parse(&text, "cases/scratch.toml", &overrides).expect("tiny case")
}

/// The run of a scratch recipe with its case text.
fn build(case: &case::Case, text: &str) -> Run {
    Run::new(
        ParsedCase::Scratch(case.clone(), text.to_string()),
        "cases/scratch.toml",
    )
    .unwrap()
}

fn scratch_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every number of a solver state and of the scratch probes of `d` as bits, in a fixed
/// order.
fn fingerprint(s: &SolverState, d: &Run) -> Vec<u64> {
    let mut out = Vec::new();
    let mut f = |v: f64| out.push(v.to_bits());
    let p = &s.particles;
    for i in 0..p.len() {
        p.x[i].iter().chain(&p.v[i]).copied().for_each(&mut f);
        [p.h[i], p.mass[i], p.rho[i], p.pressure[i]]
            .into_iter()
            .for_each(&mut f);
        p.s[i].iter().copied().for_each(&mut f);
        [p.eps_p[i], p.eps_dot_p[i], p.damage[i]]
            .into_iter()
            .for_each(&mut f);
        f(f64::from(p.material[i]));
        f(match p.kind[i] {
            Kind::Free => -1.0,
            Kind::Fixed => -2.0,
            Kind::Prescribed(g) => f64::from(g),
        });
        f(if p.active[i] { 1.0 } else { 0.0 });
        f(p.id[i] as f64);
    }
    [s.time, s.dt, s.step as f64, s.neighbour_builds as f64]
        .into_iter()
        .for_each(&mut f);
    let e = &s.energies;
    [
        e.kinetic,
        e.elastic,
        e.plastic_work,
        e.dissipated,
        e.external_work,
        e.removed,
        e.initial,
        e.scale,
    ]
    .into_iter()
    .for_each(&mut f);
    s.tool_forces.iter().flatten().copied().for_each(&mut f);
    s.accel.iter().flatten().copied().for_each(&mut f);
    s.velocity_gradient
        .iter()
        .flatten()
        .flatten()
        .copied()
        .for_each(&mut f);
    s.beta.iter().flatten().copied().for_each(&mut f);
    s.ell.iter().copied().for_each(&mut f);
    s.volume.iter().copied().for_each(&mut f);
    s.own.iter().copied().for_each(&mut f);
    s.sweep_rel.iter().flatten().copied().for_each(&mut f);
    s.sweep_valid
        .iter()
        .for_each(|&v| f(f64::from(u8::from(v))));
    s.x_build.iter().flatten().copied().for_each(&mut f);
    s.neighbours.index.iter().for_each(|&k| f(f64::from(k)));
    let loads = &d.probes.tool_loads[0];
    for r in &loads.rows {
        [
            r.t_s,
            r.x_m,
            r.y_m,
            r.z_m,
            r.normal_n,
            r.tangential_n,
            r.lateral_n,
        ]
        .into_iter()
        .for_each(&mut f);
    }
    let level = d.scratch.as_ref().unwrap().initial_level;
    let deepest = d.probes.penetration.as_ref().unwrap().max;
    [loads.next, level, deepest].into_iter().for_each(&mut f);
    let tools = serde_json::to_string(&s.tools).unwrap();
    out.extend(tools.bytes().map(u64::from));
    out
}

fn first_difference(a: &[u64], b: &[u64]) -> Option<usize> {
    if a.len() != b.len() {
        return Some(a.len().min(b.len()));
    }
    a.iter().zip(b).position(|(x, y)| x != y)
}

fn steps(run: &mut Run, n: u64) {
    while run.sim.step < n {
        run.step().expect("step");
    }
}

#[test]
fn resume_from_a_checkpoint_is_bit_identical() {
    resume_is_bit_identical(false);
}

#[test]
fn resume_of_a_half_model_is_bit_identical() {
    // the images of the symmetry plane have rows in the neighbour list and the geometry
    resume_is_bit_identical(true);
}

#[test]
fn resume_with_per_axis_boxes_is_bit_identical() {
    // h_per_axis carries the per-axis build half-widths of the skin test
    resume_is_bit_identical_with(
        true,
        &["solver.h_follows_stretch=true", "solver.h_per_axis=true"],
        "resume-bit-identical-axes",
    );
}

#[test]
fn resume_of_a_load_controlled_run_is_bit_identical() {
    // the tool's velocity is state of the run (issue 14): the indenter holds 5 N, ramped
    // over 0.1 µs, in the half model
    resume_is_bit_identical_with(
        true,
        &[
            "indenter.load_control={ axis = \"z\", load = 5.0, ramp_time = 1e-7 }",
            // a thin skin, so that the 120 steps rebuild the list after the checkpoint
            "solver.skin_fraction=0.1",
        ],
        "resume-bit-identical-load-control",
    );
}

fn resume_is_bit_identical(half: bool) {
    let name = if half {
        "resume-bit-identical-half"
    } else {
        "resume-bit-identical"
    };
    resume_is_bit_identical_with(half, &[], name);
}

fn resume_is_bit_identical_with(half: bool, extra: &[&str], name: &str) {
    let (case, text) = tiny_case_with(half, extra);
    let total = 120;
    let mut straight = build(&case, &text);
    steps(&mut straight, total);
    let reference = fingerprint(&straight.sim.capture_state(), &straight);

    // k = 37 is not a multiple of geometry_interval = 4: the cached geometry belongs to the
    // positions of step 36, so a resume that recomputed it from the current ones would drift
    let k = 37;
    let dir = scratch_dir(name);
    let mut first = build(&case, &text);
    let outputs = Outputs::start(&dir, &first).unwrap();
    steps(&mut first, k);
    let path = dir.join("checkpoint.h5");
    checkpoint::write(&path, &first, &outputs, 0.0).unwrap();
    let at_k = fingerprint(&first.sim.capture_state(), &first);
    let builds_at_k = first.sim.neighbour_builds;
    drop(first);

    let resumed = checkpoint::read(&path).unwrap();
    let mut second = resumed.run;
    assert_eq!(
        first_difference(&fingerprint(&second.sim.capture_state(), &second), &at_k),
        None,
        "the restored state differs from the captured one"
    );
    assert_eq!(resumed.outputs.series.entries.len(), 1);
    assert_eq!(resumed.outputs.case_text, text);
    assert!(second.sim.neighbour_builds >= 1);
    steps(&mut second, total);
    let builds = second.sim.neighbour_builds;
    assert_eq!(
        first_difference(
            &fingerprint(&second.sim.capture_state(), &second),
            &reference
        ),
        None,
        "resumed run differs from the uninterrupted one"
    );
    assert_eq!(
        second.probes.tool_loads[0].csv(),
        straight.probes.tool_loads[0].csv()
    );
    // the stretch after the checkpoint rebuilt the neighbour list at least once
    assert!(builds > builds_at_k, "no rebuild after step {k}");
}

#[test]
fn a_resume_without_the_carried_state_drifts() {
    // the control for the test above: putting back only the particles and books (no
    // accelerations, no cached geometry) does not continue the run bit for bit
    let (case, text) = tiny_case();
    let total = 60;
    let mut straight = build(&case, &text);
    steps(&mut straight, total);
    let mut first = build(&case, &text);
    steps(&mut first, 37);
    let mut partial = first.sim.capture_state();
    let fresh = build(&case, &text).sim.capture_state();
    partial.accel = fresh.accel;
    let mut second = build(&case, &text);
    second.sim.restore_state(partial).unwrap();
    second.probes = first.probes.clone();
    second.scratch = first.scratch.clone();
    steps(&mut second, total);
    assert_ne!(
        first_difference(
            &fingerprint(&second.sim.capture_state(), &second),
            &fingerprint(&straight.sim.capture_state(), &straight)
        ),
        None
    );
}

#[test]
fn snapshot_arrays_read_back_exactly() {
    let (case, text) = tiny_case();
    let mut run = build(&case, &text);
    steps(&mut run, 30);
    let dir = scratch_dir("snapshot-read-back");
    let mut series = snapshot::Series::new(&dir);
    let path = series.write_shot(&run.shot(), &text).unwrap();
    // the same state is not written twice
    assert_eq!(series.write_shot(&run.shot(), &text).unwrap(), path);
    assert_eq!(series.entries.len(), 1);
    let s = snapshot::read_snapshot(&path).unwrap();
    let p = &run.sim.particles;
    let bits3 = |v: &[[f64; 3]]| -> Vec<u64> { v.iter().flatten().map(|x| x.to_bits()).collect() };
    assert_eq!(s.time.to_bits(), run.sim.time.to_bits());
    assert_eq!(s.step, 30);
    assert_eq!(s.case, text);
    assert_eq!(bits3(&s.positions), bits3(&p.x));
    assert_eq!(bits3(&s.velocities), bits3(&p.v));
    let stress: Vec<f64> = (0..p.len()).flat_map(|i| p.stress(i)).collect();
    assert_eq!(s.stress, stress);
    assert_eq!(s.plastic_strain, p.eps_p);
    assert_eq!(s.damage, p.damage);
    assert_eq!(s.h, p.h);
    let vol: Vec<f64> = p.mass.iter().zip(&p.rho).map(|(m, r)| m / r).collect();
    assert_eq!(s.volume, vol);
    assert_eq!(s.id, p.id);
    assert!(s.active.iter().all(|&a| a == 1));
    assert_eq!(s.indenter_centre, run.shot().indenter.unwrap().centre);
    assert_eq!(s.indenter_force, run.sim.tool_forces[0]);
    let xdmf = std::fs::read_to_string(dir.join(snapshot::XDMF_NAME)).unwrap();
    assert!(xdmf.contains("particles_0000.h5:/particles/positions"));
    assert!(xdmf.contains(&format!("NumberOfElements=\"{}\"", p.len())));
    assert!(xdmf.trim_end().ends_with("</Xdmf>"));
}

#[test]
fn damaged_checkpoints_are_errors() {
    let (case, text) = tiny_case();
    let run = build(&case, &text);
    let dir = scratch_dir("damaged-checkpoints");
    let outputs = Outputs::start(&dir, &run).unwrap();
    let good = dir.join("checkpoint.h5");
    checkpoint::write(&good, &run, &outputs, 0.0).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    // truncated at several lengths, garbage, a snapshot instead of a checkpoint, no file
    for cut in [0, 8, 512, bytes.len() / 3, bytes.len() - 1] {
        let p = dir.join(format!("cut_{cut}.h5"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        match checkpoint::read(&p) {
            Err(CheckpointError::Read(msg)) => assert!(msg.contains("cut_"), "{msg}"),
            Err(e) => panic!("cut at {cut}: unexpected error kind: {e}"),
            Ok(_) => panic!("cut at {cut}: a truncated checkpoint was accepted"),
        }
    }
    let garbage = dir.join("garbage.h5");
    std::fs::write(&garbage, b"not an hdf5 file at all").unwrap();
    assert!(matches!(
        checkpoint::read(&garbage),
        Err(CheckpointError::Read(_))
    ));
    let snap = dir.join("particles_0000.h5");
    assert!(matches!(
        checkpoint::read(&snap),
        Err(CheckpointError::Read(m)) if m.contains("not an fvpm checkpoint")
    ));
    assert!(matches!(
        checkpoint::read(&dir.join("missing.h5")),
        Err(CheckpointError::Read(_))
    ));
    // the good one still reads
    assert!(checkpoint::read(&good).is_ok());
}

/// `text` without the Debug field `name: ...` (up to its matching bracket, or a plain
/// value such as a bool up to the next field).
fn strip_field(text: &str, name: &str) -> String {
    let Some(start) = text.find(&format!("{name}: ")) else {
        return text.to_string();
    };
    let value = &text[start + name.len() + 2..];
    for plain in ["true, ", "false, "] {
        if value.starts_with(plain) {
            let end = start + name.len() + 2 + plain.len();
            return format!("{}{}", &text[..start], &text[end..]);
        }
    }
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    let mut end = start;
    for (k, &b) in bytes.iter().enumerate().skip(start) {
        match b {
            b'[' | b'{' | b'(' => depth += 1,
            b']' | b'}' | b')' => {
                if depth == 1 {
                    end = k + 1;
                    break;
                }
                depth = depth.saturating_sub(1);
            }
            _ => {}
        }
    }
    format!("{}{}", &text[..start], &text[end..])
}

#[test]
fn a_restored_simulation_equals_the_captured_one_field_by_field() {
    // a guard for the solver's future fields: the restored Simulation prints (Debug, which
    // writes floats exactly) as the one captured, except for scratch the solver rebuilds
    // before use (the boxes, recomputed at every geometry update, the neighbour list
    // before the last rebuild and the pair forces, both buffers, and the contact's moments, cell half-extents and near-contact springs,
    // recomputed at every step before the forces and the next time step), the wall-clock
    // profile, which a resumed run starts afresh, and the flag that the next check must
    // look for holes, which a restored state raises (one more hole test, the same answer). A
    // field added to Simulation but not carried by solver::state fails here.
    for half in [false, true] {
        restored_equals_captured(half);
    }
}

fn restored_equals_captured(half: bool) {
    let (case, text) = tiny_case_model(half);
    let mut first = build(&case, &text);
    steps(&mut first, 37);
    let mut second = build(&case, &text);
    second.sim.restore_state(first.sim.capture_state()).unwrap();
    let show = |r: &Run| {
        let mut t = format!("{:?}", r.sim);
        for f in [
            "boxes",
            "nb_old",
            "pair_flux",
            "contact_moment",
            "surface_offset",
            "near_contact",
            "profile",
            "holes_unchecked",
        ] {
            t = strip_field(&t, f);
        }
        t
    };
    let (a, b) = (show(&first), show(&second));
    if a != b {
        let k = a
            .bytes()
            .zip(b.bytes())
            .position(|(x, y)| x != y)
            .unwrap_or(0);
        let from = k.saturating_sub(120);
        panic!(
            "restored simulation differs at byte {k}:\n captured: {}\n restored: {}",
            &a[from..(k + 80).min(a.len())],
            &b[from..(k + 80).min(b.len())]
        );
    }
}

#[test]
fn a_state_that_does_not_fit_leaves_the_simulation_unchanged() {
    // a tool of another shape, an on-plane entry naming a plane that does not exist: the
    // error comes before anything is overwritten
    let (case, text) = tiny_case_model(true);
    let mut other = build(&case, &text);
    steps(&mut other, 12);
    let mut run = build(&case, &text);
    steps(&mut run, 5);
    let before = format!("{:?}", run.sim);
    let mut plane_tool = other.sim.capture_state();
    plane_tool.tools[0] = fvpm_core::contact::Tool::Plane(fvpm_core::contact::Plane {
        point: [0.0; 3],
        normal: [0.0, 0.0, 1.0],
        velocity: [0.0; 3],
        motion: fvpm_core::contact::Motion::Fixed,
        stiffness: 1.0,
        damping: 0.1,
        friction: 0.0,
    });
    let mut bad_plane = other.sim.capture_state();
    bad_plane.on_plane.push((0, 7));
    for (what, state) in [("tool shape", plane_tool), ("on-plane set", bad_plane)] {
        assert!(run.sim.restore_state(state).is_err(), "{what} accepted");
        assert_eq!(
            format!("{:?}", run.sim),
            before,
            "{what}: state overwritten"
        );
    }
}
