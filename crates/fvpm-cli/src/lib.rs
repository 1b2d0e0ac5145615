//! The fvpm command-line interface: a thin front end over `fvpm-core` (no physics here).
//!
//! `fvpm CASE.toml` (or `fvpm run CASE.toml`) runs a scratch case and writes its outputs;
//! `fvpm check CASE.toml` validates it and prints what it implies; `fvpm resume
//! DIR/checkpoint.h5` continues a run from its checkpoint. Exit codes: 0 done,
//! 2 bad input, 3 numerical instability, 1 other errors.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use fvpm_core::case::{self, LoadedCase};
use fvpm_core::checkpoint::{self, CheckpointError};
use fvpm_core::output::RunOutputs;
use fvpm_core::scratch::ScratchRun;

/// Exit code for a bad case or bad arguments.
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit code for a numerical instability detected during the run.
pub const EXIT_INSTABILITY: i32 = 3;

#[derive(Parser, Debug)]
#[command(
    name = "fvpm",
    version,
    about = "Finite Volume Particle Method scratch simulations"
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
struct Common {
    /// Output folder (overrides the case's output.dir).
    #[arg(long, global = true)]
    out: Option<PathBuf>,
    /// Number of threads (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// Override a case value, e.g. --set indenter.depth=20e-6 (repeatable).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// No progress output.
    #[arg(long, global = true)]
    quiet: bool,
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
    let loaded = match case::load(&path, &cli.common.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("fvpm: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let result = match cmd {
        "check" => check(&loaded),
        _ => run(&loaded, &cli.common),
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

fn check(loaded: &LoadedCase) -> Result<i32> {
    let t0 = Instant::now();
    let mut run = match build(loaded) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let setup_s = t0.elapsed().as_secs_f64();
    let dt = run.sim.dt;
    let end = run.end_time();
    let est_steps = (end / dt).ceil();
    // a short probe for the cost per step
    let t1 = Instant::now();
    let probe = 5;
    for _ in 0..probe {
        if let Err(e) = run.step() {
            println!("probe step failed: {e}");
            return Ok(EXIT_INSTABILITY);
        }
    }
    let per_step = t1.elapsed().as_secs_f64() / probe as f64;
    let n = run.stats.count;
    println!("case            {}", loaded.file.display());
    println!("particles       {n} ({} fixed)", run.stats.fixed);
    println!("{}", run.stats);
    println!("time step       {dt:.3e} s (CFL {})", run.sim.options.cfl);
    println!("end time        {end:.3e} s");
    println!("steps           ~{est_steps:.0}");
    println!(
        "memory          ~{:.0} MB",
        (n as f64 * 600.0 + run.sim.neighbours().index.len() as f64 * 48.0) / 1e6
    );
    let o = &run.case.output;
    let (snap_bytes, ck_bytes) = RunOutputs::size_estimates(n, run.sim.neighbours().index.len());
    let snapshots = if o.snapshot_interval > 0.0 {
        (end / o.snapshot_interval).floor() + 2.0
    } else {
        2.0
    };
    println!(
        "snapshots       {snapshots:.0} × ~{:.1} MB (particles_NNNN.h5)",
        snap_bytes as f64 / 1e6
    );
    if o.checkpoint_interval > 0.0 {
        println!(
            "checkpoints     ~{:.0} writes of ~{:.1} MB (checkpoint.h5, each replacing the last)",
            (end / o.checkpoint_interval).floor(),
            ck_bytes as f64 / 1e6
        );
    } else {
        println!("checkpoints     none (output.checkpoint_interval = 0)");
    }
    println!("set-up          {setup_s:.2} s");
    println!(
        "expected run    ~{:.0} s ({:.2} ms per step on {} threads)",
        per_step * est_steps,
        1e3 * per_step,
        rayon::current_num_threads()
    );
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

/// The time loop shared by `run` and `resume`: steps, scheduled outputs, progress, results.
fn drive(
    mut run: ScratchRun,
    mut outputs: RunOutputs,
    common: &Common,
    t0: Instant,
) -> Result<i32> {
    let dir = outputs.dir.clone();
    let end = run.end_time();
    let n = run.stats.count;
    if !common.quiet {
        eprintln!(
            "fvpm: {} particles, dt {:.3e} s, ~{:.0} steps to t = {:.3e} s → {}",
            n,
            run.sim.dt,
            (end - run.sim.time) / run.sim.dt,
            end,
            dir.display()
        );
    }
    let tty = std::io::stderr().is_terminal() && !common.quiet;
    let bar = if tty {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {percent}% ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        // a resumed run starts part-way: its rate and ETA count from here
        b.set_position((run.sim.time / end * 1000.0) as u64);
        b.reset_eta();
        Some(b)
    } else {
        None
    };
    let mut last_log = Instant::now();
    let (step0, time0) = (run.sim.step, run.sim.time);
    let mut failure = None;
    while !run.finished() {
        if let Err(e) = run.step() {
            failure = Some(e.to_string());
            break;
        }
        outputs
            .after_step(&run, t0.elapsed().as_secs_f64())
            .with_context(|| format!("writing outputs into {}", dir.display()))?;
        let frac = run.sim.time / end;
        let wall = t0.elapsed().as_secs_f64();
        let (l, f, _) = run.loads();
        let msg = format!(
            "step {} t {:.3e} s {:.0} steps/s L {:.3} N F {:.3} N",
            run.sim.step,
            run.sim.time,
            (run.sim.step - step0) as f64 / wall.max(1e-9),
            l,
            f
        );
        if let Some(b) = &bar {
            b.set_position((frac * 1000.0) as u64);
            b.set_message(msg);
        } else if !common.quiet && last_log.elapsed().as_secs_f64() >= 10.0 {
            let done = (run.sim.time - time0) / (end - time0).max(1e-300);
            let eta = if done > 0.0 {
                wall * (1.0 - done) / done
            } else {
                f64::NAN
            };
            eprintln!("fvpm: {:5.1}% {msg} ETA {eta:.0} s", 100.0 * frac);
            last_log = Instant::now();
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = t0.elapsed().as_secs_f64();
    let summary = outputs
        .finish(&run, wall, failure.clone())
        .with_context(|| format!("writing the results into {}", dir.display()))?;
    if let Some(e) = failure {
        eprintln!("fvpm: stopped: {e}");
        eprintln!(
            "fvpm: outputs up to the last good step are in {}",
            dir.display()
        );
        return Ok(EXIT_INSTABILITY);
    }
    if !common.quiet {
        eprintln!(
            "fvpm: done in {wall:.1} s: L = {:.3} ± {:.3} N, F = {:.3} ± {:.3} N, groove depth {:.2} µm, width {:.1} µm, pile-up {:.2} µm, {} deleted → {}",
            summary.normal_load_mean_N,
            summary.normal_load_std_N,
            summary.tangential_force_mean_N,
            summary.tangential_force_std_N,
            summary.groove_depth_m * 1e6,
            summary.groove_width_m * 1e6,
            summary.pileup_height_m * 1e6,
            summary.deleted_particles,
            dir.display()
        );
    }
    Ok(0)
}
