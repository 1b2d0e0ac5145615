//! The outputs of every run, in its output folder (each file written atomically):
//!
//! * `case.toml`: the effective case text;
//! * `particles_NNNN.h5` + `particles.xdmf`: snapshots ([`crate::io::snapshot`]): the initial
//!   state, then every `snapshot_interval` of simulated time (if > 0), then the final one;
//! * `checkpoint.h5`: every `checkpoint_interval` (if > 0), each replacing the last
//!   ([`super::checkpoint`]);
//! * at the end, the probes' files — `forces.csv` (a scratch recipe's indenter) or
//!   `forces_tool{k}.csv` (each tool of a general scene), `history.csv` (a general scene) —
//!   a scratch recipe's residual topography (`topography.csv`, `profile.csv` at
//!   mid-slide) or that of a general run whose sphere tools slide on a flat body
//!   (`topography.csv`, `profile_tool{k}.csv` at each tool's mid-slide:
//!   [`crate::post::grooves`]), `summary.json` ([`super::summary`]), and the pictures
//!   (`forces.png`, `topography.png`, `profile.png`, or a general run's `history.png`,
//!   with `topography.png` and `profile.png` when it has grooves: [`crate::run::plot`]).

use std::path::Path;

use super::probes::next_due;
use super::schedule::{Outputs, CHECKPOINT_NAME};
use super::summary::{self, Summary};
use super::{checkpoint, Run};
use crate::io::snapshot::Series;
use crate::io::{self, write_atomic};
use crate::post::topography::{profile_csv, section_csv, topography, topography_csv, Topography};

impl Outputs {
    /// The schedule of `run` from its current time on, for outputs in `dir`, with nothing
    /// written yet: the next snapshot and checkpoint at the next multiples of the case's
    /// intervals.
    pub fn new(dir: &Path, run: &Run) -> Self {
        let t = run.sim.time;
        Outputs {
            dir: dir.to_path_buf(),
            case_text: run.text.clone(),
            series: Series::new(dir),
            next_snapshot: next_due(t, run.output.snapshot_interval),
            next_checkpoint: next_due(t, run.output.checkpoint_interval),
            wall_before: 0.0,
        }
    }

    /// Start the outputs of a new run in `dir` (created if needed): case.toml and the
    /// initial snapshot.
    pub fn start(dir: &Path, run: &Run) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        write_atomic(&dir.join("case.toml"), run.text.as_bytes())?;
        let mut out = Self::new(dir, run);
        out.series.write_shot(&run.shot(), &run.text)?;
        Ok(out)
    }

    /// Write what is due after a step: a snapshot, then a checkpoint (which then lists that
    /// snapshot). `wall` is the wall time of this part of the run (s). Returns true if a
    /// checkpoint was written.
    pub fn after_step(&mut self, run: &Run, wall: f64) -> std::io::Result<bool> {
        let t = run.sim.time;
        if t >= self.next_snapshot {
            self.series.write_shot(&run.shot(), &self.case_text)?;
            self.next_snapshot = next_due(t, run.output.snapshot_interval);
        }
        if t >= self.next_checkpoint {
            self.next_checkpoint = next_due(t, run.output.checkpoint_interval);
            checkpoint::write(&self.dir.join(CHECKPOINT_NAME), run, self, wall)?;
            return Ok(true);
        }
        Ok(false)
    }

    /// True if the next [`Outputs::after_step`] writes a checkpoint (a distributed run's
    /// ranks then first gather the geometry: [`crate::solver::Simulation::gather_geometry`]).
    pub fn checkpoint_due(&self, run: &Run) -> bool {
        run.sim.time >= self.next_checkpoint
    }

    /// Keep the schedule of [`Outputs::after_step`] without writing anything (the ranks
    /// of a distributed run other than the one that writes).
    pub fn pass(&mut self, run: &Run) {
        let t = run.sim.time;
        if t >= self.next_snapshot {
            self.next_snapshot = next_due(t, run.output.snapshot_interval);
        }
        if t >= self.next_checkpoint {
            self.next_checkpoint = next_due(t, run.output.checkpoint_interval);
        }
    }

    /// The final snapshot and the results ([`write_results`]); `wall` is the wall time of
    /// this part of the run (s), added to that of the earlier parts in summary.json.
    pub fn finish(
        &mut self,
        run: &Run,
        wall: f64,
        error: Option<String>,
    ) -> std::io::Result<Summary> {
        let dir = self.dir.clone();
        write_results(&dir, run, self.wall_before + wall, error, &mut self.series)
    }

    /// Estimated bytes of one snapshot and of one checkpoint of a simulation with `n`
    /// particle slots and `entries` neighbour-list entries (for `fvpm check`).
    pub fn size_estimates(n: usize, entries: usize) -> (u64, u64) {
        // per particle: 18 f64 (positions, velocities, stress, 6 scalars), id, topology, active
        let snapshot = n as u64 * (18 * 8 + 8 + 8 + 1) + 16_384;
        // per particle: 51 f64 and 28 bytes of integers; per entry: index, reverse, Γ,
        // moment, β
        let checkpoint = n as u64 * (51 * 8 + 28) + entries as u64 * (4 + 4 + 24 + 8 + 24) + 65_536;
        (snapshot, checkpoint)
    }

    /// Move the outputs of a resumed run to `dir`: the snapshots written before the
    /// checkpoint are copied there (atomically, each) when `dir` is another folder, so that
    /// its XDMF sidecar lists files that exist.
    pub fn relocate(&mut self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let same = match (self.dir.canonicalize(), dir.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if !same {
            for e in &self.series.entries {
                let from = self.dir.join(&e.file);
                if from.exists() {
                    io::copy_atomic(&from, &dir.join(&e.file))?;
                }
            }
            if !self.series.entries.is_empty() {
                write_atomic(
                    &dir.join(crate::io::snapshot::XDMF_NAME),
                    self.series.xdmf().as_bytes(),
                )?;
            }
            write_atomic(&dir.join("case.toml"), self.case_text.as_bytes())?;
        }
        self.dir = dir.to_path_buf();
        self.series.dir = dir.to_path_buf();
        Ok(())
    }
}

/// The residual topography of a scratch recipe's run now (None for a general scene).
pub fn residual_topography(run: &Run) -> Option<Topography> {
    run.scratch
        .as_ref()
        .map(|s| topography(&run.sim, &s.window))
}

/// Write a run's results into `dir` (created if needed): case.toml, the probes' files, a
/// scratch recipe's topography files, the current state as the next snapshot of `series`
/// and summary.json; `wall` is the run's wall time so far (s). Returns the summary. Used by
/// every front end.
pub fn write_results(
    dir: &Path,
    run: &Run,
    wall: f64,
    error: Option<String>,
    series: &mut Series,
) -> std::io::Result<Summary> {
    std::fs::create_dir_all(dir)?;
    write_atomic(&dir.join("case.toml"), run.text.as_bytes())?;
    for t in &run.probes.tool_loads {
        write_atomic(&dir.join(&t.file), t.csv().as_bytes())?;
    }
    if let Some(h) = &run.probes.history {
        let csv = h.csv(run.sim.tools.len());
        write_atomic(&dir.join("history.csv"), csv.as_bytes())?;
    }
    let (mut groove, mut surface) = (None, None);
    if let (Some(s), Some(topo)) = (&run.scratch, residual_topography(run)) {
        let prof = topo.profile_at(summary::profile_x(&s.indenter));
        groove = Some(Topography::groove(&prof, s.initial_level));
        write_atomic(
            &dir.join("topography.csv"),
            topography_csv(&topo).as_bytes(),
        )?;
        write_atomic(&dir.join("profile.csv"), profile_csv(&prof).as_bytes())?;
        surface = Some((topo, prof));
    }
    let measured = run.surface.as_ref().map(|plan| plan.measure(&run.sim));
    if let (Some(plan), Some(m)) = (&run.surface, &measured) {
        write_atomic(
            &dir.join("topography.csv"),
            topography_csv(&m.topography).as_bytes(),
        )?;
        for (s, p) in plan.slides.iter().zip(&m.sections) {
            let csv = section_csv(s.along.across_column(), p);
            write_atomic(&dir.join(s.profile_file()), csv.as_bytes())?;
        }
    }
    series.write_shot(&run.shot(), &run.text)?;
    let mut s = summary::summary(run, groove, wall, rayon::current_num_threads(), error);
    if let (Some(plan), Some(m)) = (&run.surface, &measured) {
        s.attach_grooves(&m.grooves, &plan.slides);
    }
    let json = serde_json::to_string_pretty(&s).map_err(std::io::Error::other)?;
    write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    #[cfg(feature = "plots")]
    crate::run::plot::write_run(dir, run, surface, measured).map_err(std::io::Error::other)?;
    #[cfg(not(feature = "plots"))]
    drop((surface, measured));
    Ok(s)
}
