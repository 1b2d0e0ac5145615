//! Distributed runs (issue 15): the step's rows divided among ranks by space
//! (`fvpm_core::distributed`) give the one-process results to the last bit, for any number
//! of ranks. The ranks here are threads of this process ([`local_ranks`]), which make the
//! same collective calls as MPI processes; `scripts/test.sh` runs the MPI build on the
//! same case under `mpiexec` as well.

use fvpm_core::distributed::local_ranks;
use fvpm_core::run::Run;

/// The seed case on the tiny specimen of the other tests, with the given extra settings;
/// or, when the first of them is `tension`, `cases/validation/tension.toml` with the rest.
fn tiny_run(extra: &[&str]) -> Run {
    let (file, overrides): (&str, Vec<String>) = match extra.first() {
        Some(&"tension") => (
            "cases/validation/tension.toml",
            extra[1..].iter().map(|s| s.to_string()).collect(),
        ),
        _ => (
            "cases/scratch.toml",
            fvpm_tests::tiny_scratch_overrides()
                .into_iter()
                .chain(extra.iter().map(|s| s.to_string()))
                .collect(),
        ),
    };
    let path = format!("{}/../{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("case file");
    Run::from_text(&text, file, &overrides).expect("case")
}

/// Everything a step leaves that a later step or an output reads, as bits.
fn fingerprint(run: &Run) -> Vec<u64> {
    let s = run.sim.capture_state();
    let p = &s.particles;
    let mut out: Vec<u64> = Vec::new();
    let mut put = |v: f64| out.push(v.to_bits());
    for i in 0..p.len() {
        p.x[i].iter().chain(&p.v[i]).for_each(|&c| put(c));
        p.s[i].iter().for_each(|&c| put(c));
        for c in [
            p.rho[i],
            p.pressure[i],
            p.eps_p[i],
            p.damage[i],
            p.temperature[i],
            p.h[i],
        ] {
            put(c);
        }
        put(if p.active[i] { 1.0 } else { 0.0 });
    }
    for f in &run.sim.tool_forces {
        f.iter().for_each(|&c| put(c));
    }
    let e = run.sim.energies;
    for c in [
        e.kinetic,
        e.elastic,
        e.plastic_work,
        e.dissipated,
        e.external_work,
    ] {
        put(c);
    }
    put(run.sim.time);
    put(run.sim.dt);
    out
}

/// `steps` steps of the run on `ranks` thread-ranks; every rank's fingerprint. With
/// `rotate` the slabs change hands at every rebuild.
fn distributed(extra: &[&str], ranks: usize, steps: usize, rotate: bool) -> Vec<Vec<u64>> {
    let comms = local_ranks(ranks);
    std::thread::scope(|scope| {
        let handles: Vec<_> = comms
            .into_iter()
            .map(|comm| {
                scope.spawn(move || {
                    let mut run = tiny_run(extra);
                    run.sim.distribute_with(comm, rotate).expect("distribute");
                    for _ in 0..steps {
                        run.step().expect("step");
                    }
                    fingerprint(&run)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("rank"))
            .collect()
    })
}

fn serial(extra: &[&str], steps: usize) -> Vec<u64> {
    let mut run = tiny_run(extra);
    for _ in 0..steps {
        run.step().expect("step");
    }
    fingerprint(&run)
}

fn check(extra: &[&str], steps: usize, rotate: bool) {
    let one = serial(extra, steps);
    for ranks in [1, 2, 3] {
        for (r, got) in distributed(extra, ranks, steps, rotate).iter().enumerate() {
            let diff = one.iter().zip(got).filter(|(a, b)| a != b).count();
            assert_eq!(
                diff,
                0,
                "{extra:?}: {ranks} ranks, rank {r}: {diff} of {} words differ from one process",
                one.len()
            );
        }
    }
}

/// The half model (a symmetry plane with its images) on the exact sweep, 300 steps: the
/// indenter descends into the specimen and the contact, the plastic flow and the images
/// all cross the ranks' boundaries.
#[test]
fn half_model_is_bit_identical_on_one_two_and_three_ranks() {
    check(
        &["specimen.half=true", "solver.geometry_tolerance=0"],
        300,
        false,
    );
}

/// The seed case's own settings (the lagged sweep G2 at its tolerance), full model.
#[test]
fn lagged_sweep_is_bit_identical_on_one_two_and_three_ranks() {
    check(&[], 600, false);
}

/// The lagged sweep keeps a row's numbers between sweeps and carries them across a
/// rebuild; when a row changes hands there, its new rank must get them. Here every rebuild
/// hands the slabs round, so that most rows change hands at each of the 7 rebuilds.
#[test]
fn rows_that_change_hands_bring_their_lagged_sweep() {
    check(&[], 600, true);
}

/// Before a checkpoint the ranks gather the whole state (`gather_geometry`): every rank
/// then holds the one-process state, geometry and lagged-sweep memory included, so the
/// checkpoint rank 0 writes is the one a single process writes.
#[test]
fn the_gathered_state_is_the_one_process_state() {
    let steps = 200;
    let mut one = tiny_run(&[]);
    for _ in 0..steps {
        one.step().expect("step");
    }
    let mut want = one.sim.capture_state();
    want.rows_swept = 0;
    let comms = local_ranks(3);
    let states: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = comms
            .into_iter()
            .map(|comm| {
                scope.spawn(move || {
                    let mut run = tiny_run(&[]);
                    run.sim.distribute(comm).expect("distribute");
                    for _ in 0..steps {
                        run.step().expect("step");
                    }
                    run.sim.gather_geometry();
                    let mut s = run.sim.capture_state();
                    s.rows_swept = 0;
                    s
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("rank"))
            .collect()
    });
    for (r, s) in states.iter().enumerate() {
        assert!(s.gamma == want.gamma, "rank {r}: Γ differs");
        assert!(s.volume == want.volume, "rank {r}: V differs");
        assert!(
            s.sweep_rel == want.sweep_rel,
            "rank {r}: sweep memory differs"
        );
        assert!(
            s.velocity_gradient == want.velocity_gradient,
            "rank {r}: L differs"
        );
        assert!(s.ell == want.ell, "rank {r}: ℓ differs");
        assert!(*s == want, "rank {r}: the gathered state differs");
    }
}

/// Deletions (damage D ≥ 1) rebuild the geometry in the middle of a step, and the rows can
/// change hands there before the forces read L and C: the bar pulled to failure with a
/// weak layer that fails early (ε_f = 0.01), 16 particles deleted in 2 444 steps, where
/// the slab cut runs through the neck.
#[test]
fn deletions_are_bit_identical_on_one_two_and_three_ranks() {
    let extra = [
        "tension",
        "body[1].material.damage.d1=0.01",
        "end_time=0.8e-5",
    ];
    let mut one = tiny_run(&extra);
    for _ in 0..2444 {
        one.step().expect("step");
    }
    assert!(
        one.sim.removed.count >= 10,
        "{} deleted: the test needs deletions",
        one.sim.removed.count
    );
    check(&extra, 2444, false);
}
