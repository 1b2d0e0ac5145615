//! The fvpm command-line interface: a thin front end over `fvpm-core` (no physics here).
//!
//! `fvpm CASE.toml` (or `fvpm run CASE.toml`) runs a case (a scratch case, or a general
//! scene with `scene = "general"`) and writes its outputs;
//! `fvpm check CASE.toml` validates it and prints what it implies; `fvpm resume
//! DIR/checkpoint.h5` continues a run from its checkpoint; `fvpm plot OUT_DIR` redraws the
//! pictures of a finished run from its files; `fvpm converge CASE.toml` runs the case at
//! several resolutions and reports how far its loads are from converged
//! (`fvpm_core::converge`). `--profile` prints where the steps' time went, phase by
//! phase. Exit codes: 0 done, 2 bad input,
//! 3 numerical instability, 1 other errors.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use fvpm_core::converge;
use fvpm_core::distributed::Collective;
use fvpm_core::recipe::{self, LoadedAny};
use fvpm_core::run::checkpoint::{self, CheckpointError};
use fvpm_core::run::{Outputs, Run};

#[cfg(feature = "mpi")]
pub mod ranks;

/// The ranks of a distributed run (built with `--features mpi` and started by mpirun with
/// more than one process), or `None`.
fn world() -> Option<Arc<dyn Collective>> {
    #[cfg(feature = "mpi")]
    {
        ranks::world()
    }
    #[cfg(not(feature = "mpi"))]
    {
        None
    }
}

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
    /// Print the wall time of the solver steps per phase at the end (summary.json has it
    /// in any case, under `profile`).
    #[arg(long, global = true)]
    profile: bool,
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
    /// Convergence study: run the case at --levels resolutions, its own the finest and
    /// each coarser one with every spacing × --ratio, then report per level the spacing,
    /// particles and loads, the observed order, the Richardson estimate and Roache's GCI
    /// band (a table on stdout, OUT/converge.json, OUT/converge.png; level K's run in
    /// OUT/level_K). OUT is --out, else `converge` in the case's output folder.
    Converge {
        case: PathBuf,
        /// Number of resolutions (at least 3; the estimate uses the three finest).
        #[arg(long, default_value_t = 3)]
        levels: usize,
        /// Spacing ratio between successive levels (> 1; the default is √2).
        #[arg(long, default_value_t = converge::DEFAULT_RATIO)]
        ratio: f64,
    },
    /// Redraw the pictures of a finished run from the files in its output folder
    /// (forces.png, topography.png and profile.png of a scratch run, history.png of a
    /// general run, with topography.png and profile.png if it has grooves), e.g. with
    /// other limits; prints the time spent drawing.
    Plot {
        dir: PathBuf,
        /// x-axis range: the sliding distance and x of a scratch run (mm), the time of a
        /// general run (µs), e.g. --xlim 0.5,1.5.
        #[arg(long, value_name = "A,B", value_parser = parse_range, allow_hyphen_values = true)]
        xlim: Option<[f64; 2]>,
        /// Height range above the undeformed level (µm): the colour scale of
        /// topography.png and the height axis of profile.png, e.g. --zlim -40,10.
        #[arg(long, value_name = "A,B", value_parser = parse_range, allow_hyphen_values = true)]
        zlim: Option<[f64; 2]>,
    },
}

/// `a,b` with a < b, both finite.
fn parse_range(s: &str) -> std::result::Result<[f64; 2], String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("`{s}`: expected two numbers a,b"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{v}` is not a finite number"))
    };
    let (a, b) = (num(a)?, num(b)?);
    if a < b {
        Ok([a, b])
    } else {
        Err(format!("`{s}`: the first number must be below the second"))
    }
}

/// What the command line asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Action {
    Run,
    Check,
    Resume,
    Converge,
}

/// Entry point of the `fvpm` binary (and of the tests that call the CLI in-process).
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
    if let Some(Command::Plot { dir, xlim, zlim }) = &cli.command {
        let c = &cli.common;
        if !c.set.is_empty() || c.out.is_some() {
            eprintln!("fvpm: plot redraws the pictures in the run's own folder: --set and --out are not allowed");
            return EXIT_BAD_INPUT;
        }
        let limits = fvpm_core::plot::Limits {
            x_mm: *xlim,
            z_um: *zlim,
        };
        return plot(dir, &limits, c.quiet);
    }
    let (action, path) = match (&cli.command, &cli.case) {
        (Some(Command::Run { case }), _) => (Action::Run, case.clone()),
        (Some(Command::Check { case }), _) => (Action::Check, case.clone()),
        (Some(Command::Resume { checkpoint }), _) => (Action::Resume, checkpoint.clone()),
        (Some(Command::Converge { case, .. }), _) => (Action::Converge, case.clone()),
        (Some(Command::Plot { .. }), _) => unreachable!("handled above"),
        (None, Some(case)) => (Action::Run, case.clone()),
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
    if let (Some(w), Action::Check | Action::Converge) = (world(), action) {
        if w.rank() == 0 {
            eprintln!("fvpm: `check` and `converge` run in one process: start them without mpirun (only `run` and `resume` are distributed)");
        }
        return EXIT_BAD_INPUT;
    }
    if action == Action::Resume {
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
    if let Some(Command::Converge { levels, ratio, .. }) = &cli.command {
        return study(&path, *levels, *ratio, &cli.common);
    }
    let loaded = match recipe::load_any(&path, &cli.common.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("fvpm: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let result = match action {
        Action::Check => check(&loaded),
        Action::Run | Action::Resume | Action::Converge => run(&loaded, &cli.common),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("fvpm: {e:#}");
            1
        }
    }
}

/// `fvpm converge`: plan every level (all validated before any runs), run each into
/// OUT/level_K as `fvpm run` would, then write and print the report. The exit code.
fn study(path: &Path, levels: usize, ratio: f64, common: &Common) -> i32 {
    let file = path.display().to_string();
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("fvpm: {file}: cannot read: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let plan = match converge::plan(&text, &file, &common.set, levels, ratio) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("fvpm: converge: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let out = common.out.clone().unwrap_or_else(|| plan.default_dir(path));
    let n = plan.levels.len();
    let dirs: Vec<PathBuf> = (1..=n).map(|k| out.join(format!("level_{k}"))).collect();
    let say = |line: String| {
        if !common.quiet {
            eprintln!("fvpm converge: {line}");
        }
    };
    say(format!(
        "{n} levels, ratio {ratio:.4}, the case's own resolution the finest → {}",
        out.display()
    ));
    let t0 = Instant::now();
    for (level, dir) in plan.levels.iter().zip(&dirs) {
        let k = level.index;
        say(format!(
            "level {k}/{n}: Δx = {:.4e} m (spacings × {:.4}), as `{}`",
            level.spacing,
            level.factor,
            converge::run_command(&file, &level.overrides, dir)
        ));
        if converge::finished_run(dir, level.text()) {
            say(format!(
                "level {k}/{n}: reusing the finished run of the same case in {}",
                dir.display()
            ));
            continue;
        }
        let loaded = LoadedAny {
            case: level.case.clone(),
            file: path.to_path_buf(),
        };
        let one = Common {
            out: Some(dir.clone()),
            ..common.clone()
        };
        let t = Instant::now();
        match run(&loaded, &one) {
            Ok(0) => say(format!(
                "level {k}/{n} done in {:.1} s ({:.1} s so far)",
                t.elapsed().as_secs_f64(),
                t0.elapsed().as_secs_f64()
            )),
            Ok(code) => {
                eprintln!(
                    "fvpm converge: level {k}/{n} did not finish: no estimate (its outputs are in {})",
                    dir.display()
                );
                return code;
            }
            Err(e) => {
                eprintln!("fvpm: converge: level {k}/{n}: {e:#}");
                return 1;
            }
        }
    }
    let written = converge::Report::new(&file, &plan, &dirs)
        .and_then(|report| report.write(&out).map(|files| (report, files)));
    match written {
        Ok((report, files)) => {
            print!("{}", report.table());
            let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
            say(format!(
                "done in {:.1} s → {}",
                t0.elapsed().as_secs_f64(),
                names.join(", ")
            ));
            0
        }
        Err(e) => {
            eprintln!("fvpm: converge: {e}");
            1
        }
    }
}

/// `fvpm plot`: redraw, and say what was written and how long reading the files and
/// drawing took.
fn plot(dir: &Path, limits: &fvpm_core::plot::Limits, quiet: bool) -> i32 {
    let t0 = Instant::now();
    let drawn = fvpm_core::plot::RunData::read(dir).and_then(|data| {
        let read_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        data.write(dir, limits)
            .map(|files| (files, read_s, t1.elapsed().as_secs_f64()))
    });
    match drawn {
        Ok((files, read_s, draw_s)) => {
            if !quiet {
                let names: Vec<String> = files
                    .iter()
                    .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
                    .collect();
                println!(
                    "fvpm: read the run's files in {read_s:.3} s, drew {} in {draw_s:.3} s → {}",
                    names.join(", "),
                    dir.display()
                );
            }
            0
        }
        Err(e) => {
            eprintln!("fvpm: plot: {e}");
            if e.is_input() {
                EXIT_BAD_INPUT
            } else {
                1
            }
        }
    }
}

fn build(loaded: &LoadedAny) -> std::result::Result<Run, i32> {
    Run::new(loaded.case.clone(), &loaded.file.display().to_string()).map_err(|e| {
        eprintln!("fvpm: {e}");
        EXIT_BAD_INPUT
    })
}

/// Validate a case, build it and probe 5 steps for the cost per step; print what it
/// implies.
fn check(loaded: &LoadedAny) -> Result<i32> {
    let t0 = Instant::now();
    let mut run = match build(loaded) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let dt = run.sim.dt;
    let setup_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let probe = 5;
    for _ in 0..probe {
        if run.finished() {
            break;
        }
        if let Err(e) = run.step() {
            println!("probe step failed: {e}");
            return Ok(EXIT_INSTABILITY);
        }
    }
    let per_step = t1.elapsed().as_secs_f64() / probe as f64;
    let n = run.sim.particles.len();
    let entries = run.sim.neighbours().index.len();
    match &run.specimen {
        Some(stats) => {
            println!("case            {}", loaded.file.display());
            println!("particles       {n} ({} fixed)", run.fixed_count);
            println!("{stats}");
            if let Some(line) = resolution_line(&run) {
                println!("resolution      {line}");
            }
            if let Some(line) = speed_line(&run) {
                println!("warning         {line}");
            }
        }
        None => {
            println!("case            {} (general scene)", loaded.file.display());
            println!(
                "particles       {n} ({} fixed, {} with held velocity components)",
                run.fixed_count, run.prescribed_count
            );
            for (k, b) in run.bodies.iter().enumerate() {
                let name = if b.name.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", b.name)
                };
                println!(
                    "body[{k}]         {} particles, spacing {:.4e} m{name}",
                    b.range.len(),
                    b.spacing
                );
            }
            println!(
                "tools           {}, symmetry planes {}",
                run.sim.tools.len(),
                run.sim.planes.len()
            );
        }
    }
    let end = run.end_time();
    let est_steps = (end / dt).ceil();
    println!("time step       {dt:.3e} s (CFL {})", run.sim.options.cfl);
    println!("end time        {end:.3e} s");
    println!("steps           ~{est_steps:.0}");
    if !run.sim.tools.is_empty() {
        // C3 (docs/theory.md §3): the step of the particles in contact follows the penalty
        // spring, which the step at t = 0 does not yet see; the seed case (α = 3) took
        // 16 814 steps where this estimate gives 12 012
        println!(
            "                (from the step at t = 0; particles in contact with a tool step shorter: the seed case takes ~1.4× this)"
        );
    }
    println!(
        "memory          ~{:.0} MB",
        (n as f64 * 600.0 + entries as f64 * 48.0) / 1e6
    );
    let o = &run.output;
    let (snap_bytes, ck_bytes) = Outputs::size_estimates(n, entries);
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

fn run(loaded: &LoadedAny, common: &Common) -> Result<i32> {
    let t0 = Instant::now();
    let mut run = match build(loaded) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let writer = distribute(&mut run)?;
    let dir =
        fvpm_core::case::resolve_output_dir(&loaded.file, &run.output.dir, common.out.as_deref());
    let outputs = if writer {
        Outputs::start(&dir, &run)
            .with_context(|| format!("writing the first outputs into {}", dir.display()))?
    } else {
        Outputs::new(&dir, &run)
    };
    drive(run, outputs, common, t0, writer)
}

/// Divide the run among the ranks of a distributed run (nothing in one process). True on
/// the rank that writes the outputs (rank 0, or the only process).
fn distribute(run: &mut Run) -> Result<bool> {
    let Some(w) = world() else {
        return Ok(true);
    };
    let rank = w.rank();
    run.sim
        .distribute(w)
        .context("dividing the run among the MPI ranks")?;
    Ok(rank == 0)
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
    let (mut run, mut outputs) = (resumed.run, resumed.outputs);
    let writer = distribute(&mut run)?;
    if let (Some(dir), true) = (&common.out, writer) {
        outputs
            .relocate(dir)
            .with_context(|| format!("moving the outputs to {}", dir.display()))?;
    }
    if !common.quiet && writer {
        eprintln!(
            "fvpm: resuming {} at step {}, t = {:.3e} s",
            path.display(),
            run.sim.step,
            run.sim.time
        );
    }
    drive(run, outputs, common, t0, writer)
}

/// Progress on stderr: a bar on a terminal, else a line every 10 s (nothing when quiet).
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    quiet: bool,
    last_log: Instant,
    time0: f64,
    end: f64,
}

impl Progress {
    /// Progress of a run from simulated time `time0` (a resumed run starts part-way: its
    /// rate and ETA count from there) to `end`.
    fn new(quiet: bool, time0: f64, end: f64) -> Self {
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
    fn update(&mut self, time: f64, wall: f64, msg: impl FnOnce() -> String) {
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

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// The run's own numbers for the progress line: the indenter's loads, else the books.
fn status(run: &Run) -> String {
    match run.indenter_loads() {
        Some(t) => {
            let [l, f, _] = t.loads(&run.sim);
            format!("L {l:.3} N F {f:.3} N")
        }
        None => {
            let e = &run.sim.energies;
            format!("KE {:.3e} J balance {:.1e}", e.kinetic, e.relative_error())
        }
    }
}

/// How well a scratch recipe's finest spacing resolves its contact (None for a general
/// scene): the contact radius a and the depth over Δx, with a warning below a/Δx = 5.
fn resolution_line(run: &Run) -> Option<String> {
    let sc = run.scratch.as_ref()?;
    let (r, h, dx) = (sc.indenter.radius, sc.indenter.depth, sc.finest_spacing);
    let a = fvpm_core::case::contact_radius(r, h);
    let warn = if a / dx < 5.0 {
        " — below 5 spacings per contact radius the load is not resolved to 5 % (docs/validation.md)"
    } else {
        ""
    };
    Some(format!(
        "contact radius a = {:.1} µm: a/Δx = {:.2}, depth/Δx = {:.2}{warn}",
        a * 1e6,
        a / dx,
        h / dx
    ))
}

/// A warning for a scratch recipe faster than the seed's 100 m/s at a Courant number above
/// 0.5 (None otherwise): at 400 m/s and CFL 1 the energy books close to 6 %, at 0.5 to 2 %
/// (docs/validation.md, "Off the seed").
fn speed_line(run: &Run) -> Option<String> {
    let sc = run.scratch.as_ref()?;
    let v = sc.indenter.slide_speed.max(sc.indenter.descent_speed);
    let cfl = run.sim.options.cfl;
    (v > 100.0 && cfl > 0.5).then(|| {
        format!(
            "the indenter moves at {v:.0} m/s with solver.cfl = {cfl}: above 100 m/s the energy books close less well at CFL > 0.5 (6 % at 400 m/s and CFL 1, 2 % at 0.5; docs/validation.md, \"Off the seed\"), consider --set solver.cfl=0.5"
        )
    })
}

/// The line that reports a run's results.
fn results_line(run: &Run, s: &fvpm_core::run::Summary) -> String {
    if let Some(sc) = &s.scratch {
        let heated = run.sim.materials.iter().any(|m| m.heating.is_some());
        return format!(
            "L = {:.3} ± {:.3} N, F = {:.3} ± {:.3} N, groove depth {:.2} µm, width {:.1} µm, pile-up {:.2} µm, {} deleted{}",
            sc.normal_load_mean_N,
            sc.normal_load_std_N,
            sc.tangential_force_mean_N,
            sc.tangential_force_std_N,
            sc.groove_depth_m * 1e6,
            sc.groove_width_m * 1e6,
            sc.pileup_height_m * 1e6,
            s.deleted_particles,
            if heated {
                format!(", highest temperature {:.0} K", s.max_temperature_K)
            } else {
                String::new()
            }
        );
    }
    let e = &s.energies_J;
    format!(
        "{} steps, kinetic {:.4e} J, elastic {:.4e} J, plastic work {:.4e} J, energy balance error {:.2e}, {} deleted",
        s.steps, e.kinetic, e.elastic, e.plastic_work, s.energy_balance_error, s.deleted_particles
    )
}

/// The per-phase table of the steps' wall time: seconds, share of the step time, µs per
/// particle-step (Σ over the steps of the active particles) and entries.
fn profile_table(p: &fvpm_core::profile::StepProfile) -> String {
    let total = p.total_seconds();
    let ps = p.particle_steps().max(1) as f64;
    let share = |s: f64| if total > 0.0 { 100.0 * s / total } else { 0.0 };
    let mut out = format!(
        "fvpm profile: {} steps, {} particle-steps, {} threads\n{:<12} {:>10} {:>8} {:>12} {:>10}\n",
        p.steps(),
        p.particle_steps(),
        rayon::current_num_threads(),
        "phase",
        "seconds",
        "% step",
        "µs/(p·step)",
        "calls"
    );
    for (phase, s, calls) in p.entries() {
        out.push_str(&format!(
            "{:<12} {:>10.3} {:>8.1} {:>12.4} {:>10}\n",
            phase.name(),
            s,
            share(s),
            1e6 * s / ps,
            calls
        ));
    }
    out.push_str(&format!(
        "{:<12} {:>10.3} {:>8.1} {:>12.4}\n",
        "step",
        total,
        share(total),
        1e6 * total / ps
    ));
    out
}

/// Say where the outputs of a failed run are; the exit code.
fn report_failure(failure: &str, dir: &Path) -> i32 {
    eprintln!("fvpm: stopped: {failure}");
    eprintln!(
        "fvpm: outputs up to the last good step are in {}",
        dir.display()
    );
    EXIT_INSTABILITY
}

/// Steps `run` to its end with the scheduled outputs and progress on stderr, then writes
/// the results: shared by `run` and `resume` of every case. The exit code. In a
/// distributed run every rank steps; only the `writer` writes and reports.
fn drive(
    mut run: Run,
    mut outputs: Outputs,
    common: &Common,
    t0: Instant,
    writer: bool,
) -> Result<i32> {
    let dir = outputs.dir.clone();
    let (time0, step0, end) = (run.sim.time, run.sim.step, run.end_time());
    let ranks = run.sim.rank_and_size().1;
    if !common.quiet && writer {
        if ranks > 1 {
            eprintln!(
                "fvpm: {ranks} MPI ranks × {} threads",
                rayon::current_num_threads()
            );
        }
        let sim = &run.sim;
        eprintln!(
            "fvpm: {} particles, dt {:.3e} s, ~{:.0} steps to t = {:.3e} s → {}",
            sim.particles.len(),
            sim.dt,
            (end - time0) / sim.dt,
            end,
            dir.display()
        );
        if let Some(line) = resolution_line(&run) {
            eprintln!("fvpm: {line}");
        }
        if let Some(line) = speed_line(&run) {
            eprintln!("fvpm: warning: {line}");
        }
    }
    let mut progress = Progress::new(common.quiet || !writer, time0, end);
    let mut failure = None;
    while !run.finished() {
        if let Err(e) = run.step() {
            failure = Some(e.to_string());
            break;
        }
        let wall = t0.elapsed().as_secs_f64();
        if ranks > 1 && outputs.checkpoint_due(&run) {
            // every rank: the writer's geometry must be the whole one (a collective)
            run.sim.gather_geometry();
        }
        if !writer {
            outputs.pass(&run);
            continue;
        }
        outputs
            .after_step(&run, wall)
            .with_context(|| format!("writing outputs into {}", dir.display()))?;
        progress.update(run.sim.time, wall, || {
            let sim = &run.sim;
            format!(
                "step {} t {:.3e} s {:.0} steps/s {}",
                sim.step,
                sim.time,
                (sim.step - step0) as f64 / wall.max(1e-9),
                status(&run)
            )
        });
    }
    progress.finish();
    let wall = t0.elapsed().as_secs_f64();
    if ranks > 1 && common.profile {
        // every rank its own line: the share of the work and the cost of the exchanges
        let sim = &run.sim;
        let (owned, rows) = sim.owned_and_rows();
        let ex = sim.profile().seconds(fvpm_core::profile::Phase::Exchange);
        eprintln!(
            "fvpm: rank {} of {ranks}: owns {owned} particles, computes {rows} rows (with the halo), exchange {ex:.3} s ({:.3} ms per step), {:.1} MB sent and received",
            sim.rank_and_size().0,
            1e3 * ex / (sim.step - step0).max(1) as f64,
            sim.bytes_exchanged() as f64 / 1e6
        );
    }
    if !writer {
        // the state is the same on every rank, and so is a failure: rank 0 reports it
        return Ok(match failure {
            Some(e) => {
                if !common.quiet {
                    eprintln!("fvpm: rank {}: stopped: {e}", run.sim.rank_and_size().0);
                }
                EXIT_INSTABILITY
            }
            None => 0,
        });
    }
    let summary = outputs
        .finish(&run, wall, failure.clone())
        .with_context(|| format!("writing the results into {}", dir.display()))?;
    if common.profile {
        print!("{}", profile_table(run.sim.profile()));
        println!("(wall time of the run {wall:.3} s, of which outside the steps {:.3} s: set-up, outputs, probes)",
            wall - run.sim.profile().total_seconds());
    }
    if let Some(e) = failure {
        return Ok(report_failure(&e, &dir));
    }
    if !common.quiet {
        eprintln!(
            "fvpm: done in {wall:.1} s: {} → {}",
            results_line(&run, &summary),
            dir.display()
        );
    }
    Ok(0)
}
