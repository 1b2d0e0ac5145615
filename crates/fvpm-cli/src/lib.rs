//! The fvpm command-line interface: a thin front end over `fvpm-core` (no physics here).
//!
//! `fvpm CASE.toml` (or `fvpm run CASE.toml`) runs a scratch case and writes its outputs;
//! `fvpm check CASE.toml` validates it and prints what it implies. Exit codes: 0 done,
//! 2 bad input, 3 numerical instability, 1 other errors.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use fvpm_core::case::{self, LoadedCase};
use fvpm_core::io;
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
    println!("set-up          {setup_s:.2} s");
    println!(
        "expected run    ~{:.0} s ({:.2} ms per step on {} threads)",
        per_step * est_steps,
        1e3 * per_step,
        rayon::current_num_threads()
    );
    Ok(0)
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    io::write_atomic(&dir.join(name), bytes)
        .with_context(|| format!("writing {}", dir.join(name).display()))
}

fn run(loaded: &LoadedCase, common: &Common) -> Result<i32> {
    let t0 = Instant::now();
    let mut run = match build(loaded) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let dir = loaded.output_dir(common.out.as_deref());
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    write(&dir, "case.toml", loaded.text.as_bytes())?;
    write(
        &dir,
        "particles_0000.vtk",
        io::snapshot_vtk(&run.sim).as_bytes(),
    )?;
    let end = run.end_time();
    let n = run.stats.count;
    if !common.quiet {
        eprintln!(
            "fvpm: {} particles, dt {:.3e} s, ~{:.0} steps to t = {:.3e} s → {}",
            n,
            run.sim.dt,
            end / run.sim.dt,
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
        Some(b)
    } else {
        None
    };
    let mut last_log = Instant::now();
    let mut next_snap = run.case.output.snapshot_interval;
    let mut snap_k = 1;
    let mut failure = None;
    while !run.finished() {
        if let Err(e) = run.step() {
            failure = Some(e.to_string());
            break;
        }
        if run.case.output.snapshot_interval > 0.0 && run.sim.time >= next_snap {
            write(
                &dir,
                &format!("particles_{snap_k:04}.vtk"),
                io::snapshot_vtk(&run.sim).as_bytes(),
            )?;
            snap_k += 1;
            next_snap += run.case.output.snapshot_interval;
        }
        let frac = run.sim.time / end;
        let wall = t0.elapsed().as_secs_f64();
        let (l, f, _) = run.loads();
        let msg = format!(
            "step {} t {:.3e} s {:.0} steps/s L {:.3} N F {:.3} N",
            run.sim.step,
            run.sim.time,
            run.sim.step as f64 / wall.max(1e-9),
            l,
            f
        );
        if let Some(b) = &bar {
            b.set_position((frac * 1000.0) as u64);
            b.set_message(msg);
        } else if !common.quiet && last_log.elapsed().as_secs_f64() >= 10.0 {
            let eta = if frac > 0.0 {
                wall * (1.0 - frac) / frac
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
    let summary = io::write_results(&dir, &run, None, wall, failure.clone())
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
