//! The output schedule of a run: when snapshots and checkpoints are due, what has been
//! written so far, and the final results. Kept in the core so that every front end writes
//! the same files at the same times, and so that a checkpoint can carry the schedule and a
//! resumed run writes exactly what the uninterrupted one would have.
//!
//! Snapshots (`particles_NNNN.h5` + `particles.xdmf`, [`crate::snapshot`]): the initial
//! state, then every `output.snapshot_interval` of simulated time (if > 0), then the final
//! state. Checkpoints (`checkpoint.h5`, [`crate::checkpoint`]): every
//! `output.checkpoint_interval` (if > 0), each replacing the previous one atomically.

use std::path::{Path, PathBuf};

use crate::checkpoint;
use crate::io::{self, Summary};
use crate::scratch::ScratchRun;
use crate::snapshot::Series;

/// File name of the checkpoint in the output folder.
pub const CHECKPOINT_NAME: &str = "checkpoint.h5";

/// What a run has written and when the next outputs are due.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutputs {
    /// The output folder.
    pub dir: PathBuf,
    /// The effective case text (stored in case.toml, snapshots and checkpoints).
    pub case_text: String,
    /// The snapshots written so far.
    pub series: Series,
    /// Simulated time (s) of the next periodic snapshot (∞ when the interval is 0).
    pub next_snapshot: f64,
    /// Simulated time (s) of the next checkpoint (∞ when the interval is 0).
    pub next_checkpoint: f64,
    /// Wall time (s) of earlier sessions of this run (before a resume).
    pub wall_before: f64,
}

/// The first multiple of `interval` after `t` (∞ for interval 0). When the interval is
/// below the resolution of `t`, `t` itself: the output is then due at every step, and no
/// loop ever stalls on a sum that does not grow.
pub fn next_due(t: f64, interval: f64) -> f64 {
    if interval.is_nan() || interval <= 0.0 {
        return f64::INFINITY;
    }
    let next = ((t / interval).floor() + 1.0) * interval;
    if next > t {
        next
    } else {
        t + interval
    }
}

impl RunOutputs {
    /// Start the outputs of a new run in `dir` (created if needed): case.toml and the
    /// initial snapshot.
    pub fn start(dir: &Path, run: &ScratchRun, case_text: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        io::write_atomic(&dir.join("case.toml"), case_text.as_bytes())?;
        let mut out = RunOutputs {
            dir: dir.to_path_buf(),
            case_text: case_text.to_string(),
            series: Series::new(dir),
            next_snapshot: next_due(run.sim.time, run.case.output.snapshot_interval),
            next_checkpoint: next_due(run.sim.time, run.case.output.checkpoint_interval),
            wall_before: 0.0,
        };
        out.series.write(run, case_text)?;
        Ok(out)
    }

    /// Write what is due after a step: a snapshot, then a checkpoint (which then lists that
    /// snapshot). `wall` is the wall time of this session so far (s). Returns true if a
    /// checkpoint was written.
    pub fn after_step(&mut self, run: &ScratchRun, wall: f64) -> std::io::Result<bool> {
        let o = &run.case.output;
        let t = run.sim.time;
        if t >= self.next_snapshot {
            self.series.write(run, &self.case_text)?;
            self.next_snapshot = next_due(t, o.snapshot_interval);
        }
        if t >= self.next_checkpoint {
            self.next_checkpoint = next_due(t, o.checkpoint_interval);
            checkpoint::write(&self.dir.join(CHECKPOINT_NAME), run, self, wall)?;
            return Ok(true);
        }
        Ok(false)
    }

    /// The final snapshot and the results ([`io::write_results`]); `wall` is this
    /// session's wall time (s), added to that of earlier sessions in summary.json.
    pub fn finish(
        &mut self,
        run: &ScratchRun,
        wall: f64,
        error: Option<String>,
    ) -> std::io::Result<Summary> {
        io::write_results(
            &self.dir,
            run,
            &self.case_text,
            self.wall_before + wall,
            error,
            Some(&mut self.series),
        )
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
                    let to = dir.join(&e.file);
                    let tmp = crate::h5::tmp_path(&to);
                    std::fs::copy(&from, &tmp)?;
                    std::fs::File::open(&tmp)?.sync_all()?;
                    std::fs::rename(&tmp, &to)?;
                }
            }
            if !self.series.entries.is_empty() {
                io::write_atomic(
                    &dir.join(crate::snapshot::XDMF_NAME),
                    self.series.xdmf().as_bytes(),
                )?;
            }
            io::write_atomic(&dir.join("case.toml"), self.case_text.as_bytes())?;
        }
        self.dir = dir.to_path_buf();
        self.series.dir = dir.to_path_buf();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::next_due;

    #[test]
    fn next_due_is_the_next_multiple_and_never_stalls() {
        assert_eq!(next_due(0.0, 0.0), f64::INFINITY);
        assert_eq!(next_due(1.0, -1.0), f64::INFINITY);
        assert_eq!(next_due(1.0, f64::NAN), f64::INFINITY);
        assert_eq!(next_due(0.0, 0.25), 0.25);
        assert_eq!(next_due(0.3, 0.25), 0.5);
        assert_eq!(next_due(0.5, 0.25), 0.75);
        // an interval below the resolution of t: due at once, not an endless sum
        let t = 1.0e-6;
        assert!(next_due(t, 1e-300) >= t);
        for t in [1e-9, 3.3e-7, 2.2999999e-6] {
            let n = next_due(t, 2e-8);
            assert!(n > t && n <= t + 2e-8 * (1.0 + 1e-9), "{t} -> {n}");
        }
    }
}
