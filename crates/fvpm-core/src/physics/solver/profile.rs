//! Per-phase wall-clock profile of the solver step
//! ([`crate::physics::solver::Simulation::profile`]).
//!
//! The step is split into the phases of [`Phase::ALL`] (the one list of them). The timer
//! keeps a small stack of open phases and charges the time between two events (entering
//! or leaving a phase) to the innermost open one, so each phase gets its *exclusive* time:
//! the contact, which runs inside the force routine, is not counted again in `forces`,
//! and the step's own code between the phases goes to [`Phase::Other`]. The phases of a
//! step therefore add up to the wall time of [`crate::physics::solver::Simulation::step`].
//!
//! The timer only reads the clock (one `Instant::now()` per event, a few dozen per step);
//! it never touches the state, so results are bit-identical with or without anyone
//! looking at it. Calls outside a step (the set-up in `Simulation::new`) are not counted.
//! The profile is not part of the dynamic state: a simulation restored from a checkpoint
//! starts with an empty one.

use std::time::Instant;

/// A phase of the solver step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// The exact face sweep: V, Γ, B, then β and the finite-volume lengths ℓ.
    Geometry,
    /// The Verlet-skin test and the neighbour-list rebuilds.
    Neighbours,
    /// The velocity gradient L = G Cᵀ/V and the corrections C (S2).
    Gradient,
    /// The force gather S1 with its dissipation S5 (without the contact).
    Forces,
    /// The stress update (S3, S4, damage, heating) and the deformation gradients.
    Material,
    /// The tools' contact forces (C1, C2).
    Contact,
    /// The symmetry-plane images (S6): make, sync, prune.
    Ghosts,
    /// A distributed run's end-of-step exchange of the owners' state (and the waiting for
    /// it); zero in one process.
    Exchange,
    /// The energy books, the checks (`check`) and the next time step.
    Books,
    /// The copy of the state a failed step is rolled back to.
    Backup,
    /// Everything else in the step: kick, drift, tools, accelerations, captures, deletions.
    Other,
}

/// Number of phases.
pub const PHASES: usize = 11;

impl Phase {
    /// Every phase, in the order the reports list them.
    pub const ALL: [Phase; PHASES] = [
        Phase::Geometry,
        Phase::Neighbours,
        Phase::Gradient,
        Phase::Forces,
        Phase::Material,
        Phase::Contact,
        Phase::Ghosts,
        Phase::Exchange,
        Phase::Books,
        Phase::Backup,
        Phase::Other,
    ];

    /// Short name (the summary key is `{name}_s`).
    pub fn name(self) -> &'static str {
        match self {
            Phase::Geometry => "geometry",
            Phase::Neighbours => "neighbours",
            Phase::Gradient => "gradient",
            Phase::Forces => "forces",
            Phase::Material => "material",
            Phase::Contact => "contact",
            Phase::Ghosts => "ghosts",
            Phase::Exchange => "exchange",
            Phase::Books => "books",
            Phase::Backup => "backup",
            Phase::Other => "other",
        }
    }

    /// Position in [`Phase::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Deepest nesting of phases the timer follows (the step uses three).
const MAX_DEPTH: usize = 8;

/// Seconds and entry counts per phase, accumulated over the steps since the start (or the
/// last [`StepProfile::reset`]).
#[derive(Debug, Clone, Default)]
pub struct StepProfile {
    seconds: [f64; PHASES],
    calls: [u64; PHASES],
    steps: u64,
    particle_steps: u64,
    /// The open phases, innermost last (`depth` of them), while a step runs.
    stack: [Option<Phase>; MAX_DEPTH],
    depth: usize,
    /// The last event's time, while a step runs.
    last: Option<Instant>,
}

impl StepProfile {
    /// Accumulated wall time of `phase` (s).
    pub fn seconds(&self, phase: Phase) -> f64 {
        self.seconds[phase.index()]
    }

    /// How often `phase` was entered.
    pub fn calls(&self, phase: Phase) -> u64 {
        self.calls[phase.index()]
    }

    /// Sum over the phases (s): the wall time of the profiled steps.
    pub fn total_seconds(&self) -> f64 {
        self.seconds.iter().sum()
    }

    /// Profiled steps (failed ones included).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Σ over the profiled steps of the active particles at the step's start.
    pub fn particle_steps(&self) -> u64 {
        self.particle_steps
    }

    /// (phase, seconds, calls) for every phase, in the order of [`Phase::ALL`].
    pub fn entries(&self) -> impl Iterator<Item = (Phase, f64, u64)> + '_ {
        Phase::ALL
            .iter()
            .map(|&p| (p, self.seconds(p), self.calls(p)))
    }

    /// Forget everything measured so far.
    pub fn reset(&mut self) {
        *self = StepProfile::default();
    }

    /// Start timing a step of `active` particles; its time goes to [`Phase::Other`] until a
    /// phase is entered.
    pub(crate) fn begin_step(&mut self, active: usize) {
        self.steps += 1;
        self.particle_steps += active as u64;
        self.calls[Phase::Other.index()] += 1;
        self.stack = [None; MAX_DEPTH];
        self.stack[0] = Some(Phase::Other);
        self.depth = 1;
        self.last = Some(Instant::now());
    }

    /// End the step: the time since the last event goes to the open phase, and every
    /// phase left open (an error's early return) is closed.
    pub(crate) fn end_step(&mut self) {
        self.charge();
        self.depth = 0;
        self.last = None;
    }

    /// Close every phase but the step's own ([`Phase::Other`]), after an early return.
    pub(crate) fn unwind(&mut self) {
        if self.last.is_none() {
            return;
        }
        self.charge();
        self.depth = self.depth.min(1);
    }

    /// Enter `phase` (nested in the open one). Outside a step: nothing.
    pub(crate) fn enter(&mut self, phase: Phase) {
        if self.last.is_none() {
            return;
        }
        self.charge();
        self.calls[phase.index()] += 1;
        if self.depth < MAX_DEPTH {
            self.stack[self.depth] = Some(phase);
            self.depth += 1;
        } else if let Some(top) = self.stack.last_mut() {
            // deeper than followed: the innermost slot takes the new phase
            *top = Some(phase);
        }
    }

    /// Leave the innermost phase. Outside a step: nothing.
    pub(crate) fn exit(&mut self) {
        if self.last.is_none() {
            return;
        }
        self.charge();
        if self.depth > 1 {
            self.depth -= 1;
        }
    }

    /// Leave the innermost phase and enter `phase`.
    pub(crate) fn switch(&mut self, phase: Phase) {
        self.exit();
        self.enter(phase);
    }

    /// Charge the time since the last event to the innermost open phase.
    fn charge(&mut self) {
        let Some(last) = self.last else {
            return;
        };
        let now = Instant::now();
        let top = self
            .depth
            .checked_sub(1)
            .and_then(|d| self.stack[d])
            .unwrap_or(Phase::Other);
        self.seconds[top.index()] += now.duration_since(last).as_secs_f64();
        self.last = Some(now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_phases_get_their_exclusive_time() {
        let mut p = StepProfile::default();
        // outside a step nothing is counted
        p.enter(Phase::Forces);
        p.exit();
        assert_eq!(p.calls(Phase::Forces), 0);
        p.begin_step(10);
        p.enter(Phase::Forces);
        std::thread::sleep(std::time::Duration::from_millis(2));
        p.enter(Phase::Contact);
        std::thread::sleep(std::time::Duration::from_millis(2));
        p.exit();
        p.exit();
        p.end_step();
        assert_eq!(p.steps(), 1);
        assert_eq!(p.particle_steps(), 10);
        assert_eq!(p.calls(Phase::Forces), 1);
        assert_eq!(p.calls(Phase::Contact), 1);
        assert!(p.seconds(Phase::Forces) >= 0.002);
        assert!(p.seconds(Phase::Contact) >= 0.002);
        let sum: f64 = p.entries().map(|e| e.1).sum();
        assert_eq!(sum, p.total_seconds());
        p.reset();
        assert_eq!(p.total_seconds(), 0.0);
    }

    #[test]
    fn the_phase_list_is_in_index_order_with_unique_names() {
        for (k, p) in Phase::ALL.iter().enumerate() {
            assert_eq!(p.index(), k);
        }
        let mut names: Vec<&str> = Phase::ALL.iter().map(|p| p.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), PHASES);
    }
}
