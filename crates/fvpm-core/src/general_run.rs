//! The driver of a general scene ([`crate::general`]): builds the solver from the scene,
//! applies the velocity ramps, steps to the end time, keeps a history of the energy books
//! and the momentum at the case's interval, and writes the outputs.
//!
//! Outputs (in the output folder; each file written atomically):
//! * `case.toml`: the effective case text;
//! * `history.csv`: t_s, step, dt_s, the energy books (J: kinetic, elastic, plastic work,
//!   dissipated, external work, removed, relative balance error), momentum (kg m/s),
//!   deleted particles, and the force of the particles on each tool (N);
//! * `particles_NNNN.h5` + `particles.xdmf`: snapshots ([`crate::snapshot`], without the
//!   indenter group), the first, one per `output.snapshot_interval`, the last;
//! * `summary.json`: particles, steps, end time, final books and momentum, wall time and
//!   the failure if the run stopped.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::case::CaseError;
use crate::general::{self, BodyInfo, GeneralCase, Ramp};
use crate::output::next_due;
use crate::snapshot::{Series, Shot};
use crate::solver::{Simulation, SolverError};

/// When the next history row is due after time t: every step for interval 0.
fn record_due(t: f64, interval: f64) -> f64 {
    if interval > 0.0 {
        next_due(t, interval)
    } else {
        t
    }
}

/// Could not start a general run.
#[derive(Debug, thiserror::Error)]
pub enum GeneralError {
    #[error(transparent)]
    Case(#[from] CaseError),
    #[error("{file}: {source}")]
    Solver {
        file: String,
        #[source]
        source: SolverError,
    },
}

/// One row of history.csv.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HistoryRecord {
    pub t_s: f64,
    pub step: u64,
    pub dt_s: f64,
    pub kinetic_j: f64,
    pub elastic_j: f64,
    pub plastic_work_j: f64,
    pub dissipated_j: f64,
    pub external_work_j: f64,
    pub removed_j: f64,
    pub balance_error: f64,
    pub momentum: [f64; 3],
    pub deleted: usize,
    /// Force of the particles on each tool (N).
    pub tool_forces: Vec<[f64; 3]>,
}

/// What summary.json holds.
#[derive(Debug, Clone, Serialize)]
pub struct GeneralSummary {
    pub title: String,
    pub particles: usize,
    pub fixed_particles: usize,
    pub prescribed_particles: usize,
    pub steps: u64,
    pub end_time_s: f64,
    pub time_s: f64,
    pub final_record: HistoryRecord,
    pub wall_time_s: f64,
    pub failure: Option<String>,
}

/// A general run in progress.
pub struct GeneralRun {
    pub case: GeneralCase,
    pub sim: Simulation,
    pub bodies: Vec<BodyInfo>,
    pub fixed_count: usize,
    pub prescribed_count: usize,
    group_ramps: Vec<Ramp>,
    plane_ramps: Vec<Ramp>,
    pub history: Vec<HistoryRecord>,
    next_record: f64,
}

impl GeneralRun {
    /// Build the scene and the solver (`file` names the case in errors).
    pub fn new(case: &GeneralCase, file: &str) -> Result<Self, GeneralError> {
        let scene = general::build(case, file)?;
        let sim = Simulation::new(scene.setup).map_err(|source| GeneralError::Solver {
            file: file.to_string(),
            source,
        })?;
        let mut run = GeneralRun {
            case: case.clone(),
            sim,
            bodies: scene.bodies,
            fixed_count: scene.fixed_count,
            prescribed_count: scene.prescribed_count,
            group_ramps: scene.group_ramps,
            plane_ramps: scene.plane_ramps,
            history: Vec::new(),
            next_record: 0.0,
        };
        run.record();
        run.next_record = record_due(0.0, case.output.interval);
        Ok(run)
    }

    /// Simulated end time (s).
    pub fn end_time(&self) -> f64 {
        self.case.end_time
    }

    /// True once the end time is reached.
    pub fn finished(&self) -> bool {
        self.sim.time >= self.end_time() * (1.0 - 1e-12)
    }

    /// The current row of the history.
    pub fn current(&self) -> HistoryRecord {
        let e = &self.sim.energies;
        HistoryRecord {
            t_s: self.sim.time,
            step: self.sim.step,
            dt_s: self.sim.dt,
            kinetic_j: e.kinetic,
            elastic_j: e.elastic,
            plastic_work_j: e.plastic_work,
            dissipated_j: e.dissipated,
            external_work_j: e.external_work,
            removed_j: e.removed,
            balance_error: e.relative_error(),
            momentum: self.sim.momentum(),
            deleted: self.sim.removed.count,
            tool_forces: self.sim.tool_forces.clone(),
        }
    }

    fn record(&mut self) {
        let r = self.current();
        self.history.push(r);
    }

    /// One step toward `target` (shortened to land on it), with the ramped velocities set
    /// for the step's start and the history row written when due.
    fn step_toward(&mut self, target: f64) -> Result<(), SolverError> {
        let t = self.sim.time;
        for r in &self.group_ramps {
            let x = r.particle.map_or([0.0; 3], |i| self.sim.particles.x[i]);
            self.sim.groups[r.index].velocity = r.at(t, x);
        }
        for r in &self.plane_ramps {
            let pos = self.sim.planes[r.index].position;
            self.sim.planes[r.index].velocity = r.at(t, [pos, 0.0, 0.0])[0];
        }
        let remaining = target - t;
        if self.sim.dt > remaining && remaining > 0.0 {
            self.sim.dt = remaining;
        }
        self.sim.step()?;
        if self.sim.time >= self.next_record || self.finished() {
            self.record();
            self.next_record = record_due(self.sim.time, self.case.output.interval);
        }
        Ok(())
    }

    /// One time step (the last one shortened to land on the end time).
    pub fn step(&mut self) -> Result<(), SolverError> {
        self.step_toward(self.end_time())
    }

    /// Step until `time` (or the end time, whichever is earlier).
    pub fn run_until(&mut self, time: f64) -> Result<(), SolverError> {
        let target = time.min(self.end_time());
        while self.sim.time < target * (1.0 - 1e-12) {
            self.step_toward(target)?;
        }
        Ok(())
    }

    /// history.csv: a header naming the units, one row per record.
    pub fn history_csv(&self) -> String {
        let mut s = String::from(
            "t_s,step,dt_s,kinetic_J,elastic_J,plastic_work_J,dissipated_J,external_work_J,removed_J,balance_error,px_kg_m_s,py_kg_m_s,pz_kg_m_s,deleted",
        );
        for k in 0..self.sim.tools.len() {
            s.push_str(&format!(",tool{k}_fx_N,tool{k}_fy_N,tool{k}_fz_N"));
        }
        s.push('\n');
        for r in &self.history {
            s.push_str(&format!(
                "{:e},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{}",
                r.t_s,
                r.step,
                r.dt_s,
                r.kinetic_j,
                r.elastic_j,
                r.plastic_work_j,
                r.dissipated_j,
                r.external_work_j,
                r.removed_j,
                r.balance_error,
                r.momentum[0],
                r.momentum[1],
                r.momentum[2],
                r.deleted
            ));
            for f in &r.tool_forces {
                s.push_str(&format!(",{:e},{:e},{:e}", f[0], f[1], f[2]));
            }
            s.push('\n');
        }
        s
    }

    /// The run's snapshot content.
    pub fn shot(&self) -> Shot<'_> {
        Shot {
            sim: &self.sim,
            title: &self.case.title,
            indenter: None,
        }
    }
}

/// The outputs of a general run: case.toml and the first snapshot at the start, the
/// periodic snapshots, and history.csv, the last snapshot and summary.json at the end.
#[derive(Debug, Clone)]
pub struct GeneralOutputs {
    pub dir: PathBuf,
    pub case_text: String,
    pub series: Series,
    next_snapshot: f64,
}

impl GeneralOutputs {
    /// Create `dir` and write case.toml and the initial snapshot.
    pub fn start(dir: &Path, run: &GeneralRun, case_text: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        crate::io::write_atomic(&dir.join("case.toml"), case_text.as_bytes())?;
        let mut out = GeneralOutputs {
            dir: dir.to_path_buf(),
            case_text: case_text.to_string(),
            series: Series::new(dir),
            next_snapshot: next_due(run.sim.time, run.case.output.snapshot_interval),
        };
        out.series.write_shot(&run.shot(), case_text)?;
        Ok(out)
    }

    /// After each step: the periodic snapshot when due.
    pub fn after_step(&mut self, run: &GeneralRun) -> std::io::Result<()> {
        if run.sim.time >= self.next_snapshot && !run.finished() {
            self.series.write_shot(&run.shot(), &self.case_text)?;
            self.next_snapshot = next_due(run.sim.time, run.case.output.snapshot_interval);
        }
        Ok(())
    }

    /// The last snapshot, history.csv and summary.json.
    pub fn finish(
        &mut self,
        run: &GeneralRun,
        wall_time_s: f64,
        failure: Option<String>,
    ) -> std::io::Result<GeneralSummary> {
        self.series.write_shot(&run.shot(), &self.case_text)?;
        crate::io::write_atomic(&self.dir.join("history.csv"), run.history_csv().as_bytes())?;
        let summary = GeneralSummary {
            title: run.case.title.clone(),
            particles: run.sim.particles.len(),
            fixed_particles: run.fixed_count,
            prescribed_particles: run.prescribed_count,
            steps: run.sim.step,
            end_time_s: run.end_time(),
            time_s: run.sim.time,
            final_record: run.current(),
            wall_time_s,
            failure,
        };
        let json = serde_json::to_string_pretty(&summary).map_err(std::io::Error::other)?;
        crate::io::write_atomic(&self.dir.join("summary.json"), json.as_bytes())?;
        Ok(summary)
    }
}
