//! The fvpm command-line interface: a thin front end over `fvpm-core` (no physics here).
//!
//! `fvpm CASE.toml` (or `fvpm run CASE.toml`) runs a case (a scratch case, or a general
//! scene with `scene = "general"`) and writes its outputs;
//! `fvpm check CASE.toml` validates it and prints what it implies; `fvpm resume
//! DIR/checkpoint.h5` continues a run from its checkpoint. Exit codes: 0 done,
//! 2 bad input, 3 numerical instability, 1 other errors.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use fvpm_core::case::{self, AnyCase, LoadedCase};
use fvpm_core::checkpoint::{self, CheckpointError};
use fvpm_core::output::RunOutputs;
use fvpm_core::scratch::ScratchRun;

mod general;

/// Exit code for a bad case or bad arguments.
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit code for a numerical instability detected during the run.
pub const EXIT_INSTABILITY: i32 = 3;

#[derive(Parser, Debug)]
#[command(
    name = "fvpm",
    version,
    about = "Finite Volume Particle Method simulations: scratch cases and general scenes"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Case file to run (same as `fvpm run CASE`).
    case: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args, Debug, Clone, Default)]
pub(crate) struct Common {
    /// Output folder (overrides the case's output.dir).
    #[arg(long, global = true)]
    pub(crate) out: Option<PathBuf>,
    /// Number of threads (default: all cores).
    #[arg(long, global = true)]
    pub(crate) threads: Option<usize>,
    /// Override a case value, e.g. --set indenter.depth=20e-6 (repeatable).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// No progress output.
    #[arg(long, global = true)]
    pub(crate) quiet: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a case.
    Run { case: PathBuf },
    /// Validate a case and print what it implies (particles, time step, steps).
    Check { case: PathBuf },
    /// Continue a run from its checkpoint (e.g. out/scratch/checkpoint.h5); results go to
    /// the checkpoint's folder unless --out is given. --set is not allowed: the case is the
    /// checkpoint's.
    Resume { checkpoint: PathBuf },
}

/// Entry point shared by the `fvpm` binary and the Python package's console script.
pub fn main_with_args<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_BAD_INPUT } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let (cmd, path) = match (&cli.command, &cli.case) {
        (Some(Command::Run { case }), _) => ("run", case.clone()),
        (Some(Command::Check { case }), _) => ("check", case.clone()),
        (Some(Command::Resume { checkpoint }), _) => ("resume", checkpoint.clone()),
        (None, Some(case)) => ("run", case.clone()),
        (None, None) => {
            eprintln!("fvpm: give a case file, e.g. `fvpm cases/scratch.toml` (see --help)");
            return EXIT_BAD_INPUT;
        }
    };
    if let Some(n) = cli.common.threads {
        if n == 0 {
            eprintln!("fvpm: --threads must be at least 1");
            return EXIT_BAD_INPUT;
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("fvpm: cannot set up {n} threads: {e}");
            return 1;
        }
    }
    if cmd == "resume" {
        if !cli.common.set.is_empty() {
            eprintln!("fvpm: resume continues the checkpoint's own case: --set is not allowed");
            return EXIT_BAD_INPUT;
        }
        return match resume(&path, &cli.common) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("fvpm: {e:#}");
                1
            }
        };
    }
    let loaded = match case::load_any(&path, &cli.common.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("fvpm: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let result = match (cmd, &loaded) {
        ("check", AnyCase::Scratch(l)) => check(l),
        (_, AnyCase::Scratch(l)) => run(l, &cli.common),
        ("check", AnyCase::General(l)) => general::check(l),
        (_, AnyCase::General(l)) => general::run(l, &cli.common),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("fvpm: {e:#}");
            1
        }
    }
}

fn build(loaded: &LoadedCase) -> std::result::Result<ScratchRun, i32> {
    ScratchRun::new(&loaded.case).map_err(|e| {
        eprintln!("fvpm: {}: {e}", loaded.file.display());
        EXIT_BAD_INPUT
    })
}

/// A run built and probed for `check`.
pub(crate) struct Probed<R> {
    pub(crate) run: R,
    /// The first time step (s).
    pub(crate) dt: f64,
    pub(crate) setup_s: f64,
    pub(crate) per_step: f64,
}

/// Build a run (timed) and probe 5 steps for the cost per step; the exit code of a failed
/// build or probe step.
pub(crate) fn probe<R: Stepper>(
    build: impl FnOnce() -> std::result::Result<R, i32>,
) -> std::result::Result<Probed<R>, i32> {
    let t0 = Instant::now();
    let mut run = build()?;
    let dt = run.sim().dt;
    let setup_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let probe = 5;
    for _ in 0..probe {
        if run.finished() {
            break;
        }
        if let Err(e) = run.advance() {
            println!("probe step failed: {e}");
            return Err(EXIT_INSTABILITY);
        }
    }
    Ok(Probed {
        run,
        dt,
        setup_s,
        per_step: t1.elapsed().as_secs_f64() / probe as f64,
    })
}

/// The time step, end time and step count lines of `check`; the estimated steps.
pub(crate) fn print_steps<R: Stepper>(run: &R, dt: f64) -> f64 {
    let end = run.end_time();
    let est_steps = (end / dt).ceil();
    println!("time step       {dt:.3e} s (CFL {})", run.sim().options.cfl);
    println!("end time        {end:.3e} s");
    println!("steps           ~{est_steps:.0}");
    est_steps
}

/// The snapshot line of `check`.
pub(crate) fn print_snapshots<R: Stepper>(run: &R, snapshot_interval: f64) {
    let sim = run.sim();
    let (snap_bytes, _) =
        RunOutputs::size_estimates(sim.particles.len(), sim.neighbours().index.len());
    let snapshots = if snapshot_interval > 0.0 {
        (run.end_time() / snapshot_interval).floor() + 2.0
    } else {
        2.0
    };
    println!(
        "snapshots       {snapshots:.0} × ~{:.1} MB (particles_NNNN.h5)",
        snap_bytes as f64 / 1e6
    );
}

/// The cost lines of `check`.
pub(crate) fn print_cost(setup_s: f64, per_step: f64, est_steps: f64) {
    println!("set-up          {setup_s:.2} s");
    println!(
        "expected run    ~{:.0} s ({:.2} ms per step on {} threads)",
        per_step * est_steps,
        1e3 * per_step,
        rayon::current_num_threads()
    );
}

fn check(loaded: &LoadedCase) -> Result<i32> {
    let Probed {
        run,
        dt,
        setup_s,
        per_step,
    } = match probe(|| build(loaded)) {
        Ok(p) => p,
        Err(code) => return Ok(code),
    };
    let end = run.end_time();
    let n = run.stats.count;
    println!("case            {}", loaded.file.display());
    println!("particles       {n} ({} fixed)", run.stats.fixed);
    println!("{}", run.stats);
    let est_steps = print_steps(&run, dt);
    println!(
        "memory          ~{:.0} MB",
        (n as f64 * 600.0 + run.sim.neighbours().index.len() as f64 * 48.0) / 1e6
    );
    let o = &run.case.output;
    print_snapshots(&run, o.snapshot_interval);
    if o.checkpoint_interval > 0.0 {
        let (_, ck_bytes) = RunOutputs::size_estimates(n, run.sim.neighbours().index.len());
        println!(
            "checkpoints     ~{:.0} writes of ~{:.1} MB (checkpoint.h5, each replacing the last)",
            (end / o.checkpoint_interval).floor(),
            ck_bytes as f64 / 1e6
        );
    } else {
        println!("checkpoints     none (output.checkpoint_interval = 0)");
    }
    print_cost(setup_s, per_step, est_steps);
    Ok(0)
}

fn run(loaded: &LoadedCase, common: &Common) -> Result<i32> {
    let t0 = Instant::now();
    let run = match build(loaded) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let dir = loaded.output_dir(common.out.as_deref());
    let outputs = RunOutputs::start(&dir, &run, &loaded.text)
        .with_context(|| format!("writing the first outputs into {}", dir.display()))?;
    drive(run, outputs, common, t0)
}

fn resume(path: &Path, common: &Common) -> Result<i32> {
    let t0 = Instant::now();
    let resumed = match checkpoint::read(path) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("fvpm: {e}");
            return Ok(match e {
                CheckpointError::Read(_) | CheckpointError::Case(_) => EXIT_BAD_INPUT,
                _ => 1,
            });
        }
    };
    let (run, mut outputs) = (resumed.run, resumed.outputs);
    if let Some(dir) = &common.out {
        outputs
            .relocate(dir)
            .with_context(|| format!("moving the outputs to {}", dir.display()))?;
    }
    if !common.quiet {
        eprintln!(
            "fvpm: resuming {} at step {}, t = {:.3e} s",
            path.display(),
            run.sim.step,
            run.sim.time
        );
    }
    drive(run, outputs, common, t0)
}

/// Progress on stderr: a bar on a terminal, else a line every 10 s (nothing when quiet).
pub(crate) struct Progress {
    bar: Option<indicatif::ProgressBar>,
    quiet: bool,
    last_log: Instant,
    time0: f64,
    end: f64,
}

impl Progress {
    /// Progress of a run from simulated time `time0` (a resumed run starts part-way: its
    /// rate and ETA count from there) to `end`.
    pub(crate) fn new(quiet: bool, time0: f64, end: f64) -> Self {
        let tty = std::io::stderr().is_terminal() && !quiet;
        let bar = tty.then(|| {
            let b = indicatif::ProgressBar::new(1000);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {percent}% ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_position((time0 / end * 1000.0) as u64);
            b.reset_eta();
            b
        });
        Progress {
            bar,
            quiet,
            last_log: Instant::now(),
            time0,
            end,
        }
    }

    /// After a step at simulated time `time`, `wall` s into the run; `msg` is only built
    /// when shown.
    pub(crate) fn update(&mut self, time: f64, wall: f64, msg: impl FnOnce() -> String) {
        let frac = time / self.end;
        if let Some(b) = &self.bar {
            b.set_position((frac * 1000.0) as u64);
            b.set_message(msg());
        } else if !self.quiet && self.last_log.elapsed().as_secs_f64() >= 10.0 {
            let done = (time - self.time0) / (self.end - self.time0).max(1e-300);
            let eta = if done > 0.0 {
                wall * (1.0 - done) / done
            } else {
                f64::NAN
            };
            eprintln!("fvpm: {:5.1}% {} ETA {eta:.0} s", 100.0 * frac, msg());
            self.last_log = Instant::now();
        }
    }

    pub(crate) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// A run the time loop can drive: a scratch or a general run.
pub(crate) trait Stepper {
    fn sim(&self) -> &fvpm_core::solver::Simulation;
    fn end_time(&self) -> f64;
    fn finished(&self) -> bool;
    fn advance(&mut self) -> std::result::Result<(), fvpm_core::solver::SolverError>;
    /// The run's own numbers for the progress line.
    fn status(&self) -> String;
}

/// [`Stepper`] for a run type with `sim`, `end_time`, `finished` and `step`, and its
/// progress numbers.
macro_rules! stepper {
    ($t:ty, $status:expr) => {
        impl Stepper for $t {
            fn sim(&self) -> &fvpm_core::solver::Simulation {
                &self.sim
            }
            fn end_time(&self) -> f64 {
                <$t>::end_time(self)
            }
            fn finished(&self) -> bool {
                <$t>::finished(self)
            }
            fn advance(&mut self) -> std::result::Result<(), fvpm_core::solver::SolverError> {
                self.step()
            }
            fn status(&self) -> String {
                let status: fn(&$t) -> String = $status;
                status(self)
            }
        }
    };
}

stepper!(ScratchRun, |run| {
    let (l, f, _) = run.loads();
    format!("L {l:.3} N F {f:.3} N")
});

stepper!(fvpm_core::general_run::GeneralRun, |run| {
    let e = &run.sim.energies;
    format!("KE {:.3e} J balance {:.1e}", e.kinetic, e.relative_error())
});

/// Steps `run` to its end with progress on stderr, calling `after_step(run, wall)` after
/// each step for the scheduled outputs. Returns the failure that stopped it, if any.
pub(crate) fn time_loop<R: Stepper>(
    run: &mut R,
    common: &Common,
    dir: &Path,
    t0: Instant,
    mut after_step: impl FnMut(&R, f64) -> Result<()>,
) -> Result<Option<String>> {
    let (time0, step0, end) = (run.sim().time, run.sim().step, run.end_time());
    if !common.quiet {
        let sim = run.sim();
        eprintln!(
            "fvpm: {} particles, dt {:.3e} s, ~{:.0} steps to t = {:.3e} s → {}",
            sim.particles.len(),
            sim.dt,
            (end - time0) / sim.dt,
            end,
            dir.display()
        );
    }
    let mut progress = Progress::new(common.quiet, time0, end);
    let mut failure = None;
    while !run.finished() {
        if let Err(e) = run.advance() {
            failure = Some(e.to_string());
            break;
        }
        let wall = t0.elapsed().as_secs_f64();
        after_step(run, wall).with_context(|| format!("writing outputs into {}", dir.display()))?;
        progress.update(run.sim().time, wall, || {
            let sim = run.sim();
            format!(
                "step {} t {:.3e} s {:.0} steps/s {}",
                sim.step,
                sim.time,
                (sim.step - step0) as f64 / wall.max(1e-9),
                run.status()
            )
        });
    }
    progress.finish();
    Ok(failure)
}

/// Say where the outputs of a failed run are; the exit code.
pub(crate) fn report_failure(failure: &str, dir: &Path) -> i32 {
    eprintln!("fvpm: stopped: {failure}");
    eprintln!(
        "fvpm: outputs up to the last good step are in {}",
        dir.display()
    );
    EXIT_INSTABILITY
}

/// The outputs of a run of type `R`: written after each step and at the end.
pub(crate) trait Outputs<R> {
    fn dir(&self) -> PathBuf;
    fn after_step(&mut self, run: &R, wall: f64) -> std::io::Result<()>;
    /// The final outputs; the line that reports the results.
    fn finish(&mut self, run: &R, wall: f64, failure: Option<String>) -> std::io::Result<String>;
}

impl Outputs<ScratchRun> for RunOutputs {
    fn dir(&self) -> PathBuf {
        self.dir.clone()
    }
    fn after_step(&mut self, run: &ScratchRun, wall: f64) -> std::io::Result<()> {
        RunOutputs::after_step(self, run, wall).map(|_| ())
    }
    fn finish(
        &mut self,
        run: &ScratchRun,
        wall: f64,
        failure: Option<String>,
    ) -> std::io::Result<String> {
        let summary = RunOutputs::finish(self, run, wall, failure)?;
        let heated = run.sim.materials.iter().any(|m| m.heating.is_some());
        Ok(format!(
            "L = {:.3} ± {:.3} N, F = {:.3} ± {:.3} N, groove depth {:.2} µm, width {:.1} µm, pile-up {:.2} µm, {} deleted{}",
            summary.normal_load_mean_N,
            summary.normal_load_std_N,
            summary.tangential_force_mean_N,
            summary.tangential_force_std_N,
            summary.groove_depth_m * 1e6,
            summary.groove_width_m * 1e6,
            summary.pileup_height_m * 1e6,
            summary.deleted_particles,
            if heated {
                format!(", highest temperature {:.0} K", summary.max_temperature_K)
            } else {
                String::new()
            }
        ))
    }
}

/// Steps, scheduled outputs, progress and results of any run: shared by `run` and
/// `resume` of both kinds of case.
pub(crate) fn drive<R: Stepper, O: Outputs<R>>(
    mut run: R,
    mut outputs: O,
    common: &Common,
    t0: Instant,
) -> Result<i32> {
    let dir = outputs.dir();
    let failure = time_loop(&mut run, common, &dir, t0, |run, wall| {
        outputs.after_step(run, wall)?;
        Ok(())
    })?;
    let wall = t0.elapsed().as_secs_f64();
    let done = outputs
        .finish(&run, wall, failure.clone())
        .with_context(|| format!("writing the results into {}", dir.display()))?;
    if let Some(e) = failure {
        return Ok(report_failure(&e, &dir));
    }
    if !common.quiet {
        eprintln!("fvpm: done in {wall:.1} s: {done} → {}", dir.display());
    }
    Ok(0)
}
