//! summary.json: the numbers of a run (SI units, keys end in their unit). Every run has
//! the common keys and `tool_loads`; a scratch recipe adds the mid-slide loads and the
//! groove, a general scene the keys of its earlier layout (`time_s`, `final_record`,
//! `wall_time_s`, `failure`), which its readers use. `profile` holds the wall time of the
//! solver steps per phase ([`crate::physics::solver::profile`]); a resumed run's counts
//! from its resumption.

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

use super::dynamics::{AppliedLoad, ToolDynamics};
use super::probes::{ForceRecord, HistoryRecord, ToolLoads};
use super::Run;
use crate::physics::contact::Tool;
use crate::physics::solver::profile::StepProfile;
use crate::physics::solver::Energies;
use crate::post::crater::{crater, Crater};
use crate::post::grooves::ToolGroove;
use crate::post::topography::Groove;
use crate::scene::case::Indenter;

/// The loads recorded on one tool.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct ToolLoadSummary {
    pub tool: usize,
    pub file: String,
    pub rows: usize,
    /// (L, F, lateral) of the last row (N).
    pub final_load_N: [f64; 3],
    /// The largest normal load L recorded (N).
    pub peak_normal_load_N: f64,
    /// A load-controlled tool's controller and its depth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_control: Option<LoadControlSummary>,
    /// A sphere tool sliding on a general run's flat specimen: its residual groove
    /// ([`crate::post::grooves`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub groove: Option<ToolGroove>,
}

/// A load-controlled tool: its controller's parameters and its depth.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct LoadControlSummary {
    pub axis: usize,
    pub target_load_N: f64,
    pub mass_kg: f64,
    pub damper_N_s_per_m: f64,
    pub stiffness_estimate_N_per_m: f64,
    /// Depth of the sphere's leading point past the surface in the last row (m).
    pub final_depth_m: f64,
    /// The deepest it went (m).
    pub max_depth_m: f64,
}

impl ToolLoadSummary {
    fn of(t: &ToolLoads, dynamics: &[ToolDynamics]) -> Self {
        let last = t.rows.last();
        let depth = |r: &ForceRecord, l: &AppliedLoad| l.depth([r.x_m, r.y_m, r.z_m]);
        let load_control = dynamics.iter().find(|d| d.tool == t.tool).and_then(|d| {
            let l = d.load?;
            Some(LoadControlSummary {
                axis: l.axis,
                target_load_N: l.load,
                mass_kg: d.mass,
                damper_N_s_per_m: d.damper,
                stiffness_estimate_N_per_m: d.stiffness_estimate,
                final_depth_m: last.map_or(f64::NAN, |r| depth(r, &l)),
                max_depth_m: t.rows.iter().map(|r| depth(r, &l)).fold(f64::NAN, f64::max),
            })
        });
        ToolLoadSummary {
            load_control,
            groove: None,
            tool: t.tool,
            file: t.file.clone(),
            rows: t.rows.len(),
            final_load_N: last.map_or([f64::NAN; 3], |r| [r.normal_n, r.tangential_n, r.lateral_n]),
            peak_normal_load_N: t.rows.iter().map(|r| r.normal_n).fold(0.0, f64::max),
        }
    }
}

/// A free tool (`[tool.free]`): its mass, its first contact (the impact), its state at the
/// end and, for a sphere on a flat specimen, the crater it left
/// ([`crate::post::crater`]: depth below the undeformed surface, diameter at the original
/// surface level, rim-to-rim diameter and rim height).
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct FreeBodySummary {
    pub tool: usize,
    pub mass_kg: f64,
    /// Contacts begun (1 for a clean impact and rebound).
    pub contacts: u32,
    /// The velocity before the first contact and the position then.
    pub impact_velocity_m_s: [f64; 3],
    pub impact_position_m: [f64; 3],
    /// The velocity when the first contact ended (None while it lasts).
    pub rebound_velocity_m_s: Option<[f64; 3]>,
    /// e = −(v_rebound·v_impact)/|v_impact|².
    pub restitution: Option<f64>,
    pub contact_start_s: Option<f64>,
    pub contact_end_s: Option<f64>,
    pub contact_time_s: Option<f64>,
    /// Largest |force of the particles| during the first contact (of the whole body in a
    /// half model), and when.
    pub peak_force_N: f64,
    pub peak_force_time_s: f64,
    /// A sphere over a flat specimen: the deepest its leading point went below the
    /// undeformed surface (the largest approach δ_max, m).
    pub max_depth_m: Option<f64>,
    pub final_position_m: [f64; 3],
    pub final_velocity_m_s: [f64; 3],
    pub final_kinetic_J: f64,
    /// The crater at the end of the run (a sphere with a specimen surface under it).
    pub crater: Option<Crater>,
}

impl FreeBodySummary {
    fn of(run: &Run, d: &ToolDynamics) -> Option<Self> {
        let imp = d.impact?;
        let tool = run.sim.tools.get(d.tool)?;
        let finest = run
            .bodies
            .iter()
            .map(|b| b.spacing)
            .fold(f64::INFINITY, f64::min);
        let crater = match (tool, &d.surface, imp.start) {
            (Tool::Sphere(s), Some(surf), Some(_)) if finest.is_finite() => {
                // the specimen's surface within two radii of the impact axis
                crater(&run.sim, surf, &imp.impact_position, finest, 2.0 * s.radius)
            }
            _ => None,
        };
        let ended = imp.end.is_some();
        Some(FreeBodySummary {
            tool: d.tool,
            mass_kg: d.mass,
            contacts: imp.contacts,
            impact_velocity_m_s: imp.impact_velocity,
            impact_position_m: imp.impact_position,
            rebound_velocity_m_s: ended.then_some(imp.rebound_velocity),
            restitution: ended.then(|| imp.restitution()),
            contact_start_s: imp.start,
            contact_end_s: imp.end,
            contact_time_s: imp.start.zip(imp.end).map(|(a, b)| b - a),
            peak_force_N: imp.peak_force,
            peak_force_time_s: imp.peak_time,
            max_depth_m: d.surface.map(|_| imp.deepest),
            final_position_m: super::probes::tool_position(tool),
            final_velocity_m_s: d.velocity,
            final_kinetic_J: d.kinetic_energy(),
            crater,
        })
    }
}

/// A scratch recipe's keys: loads averaged over the middle half of the slide, the groove.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct ScratchSummary {
    pub finest_spacing_m: f64,
    pub depth_m: f64,
    pub normal_load_mean_N: f64,
    pub normal_load_std_N: f64,
    pub tangential_force_mean_N: f64,
    pub tangential_force_std_N: f64,
    pub lateral_force_mean_N: f64,
    pub lateral_force_std_N: f64,
    pub normal_load_peak_descent_N: f64,
    pub apparent_friction: f64,
    pub groove_depth_m: f64,
    pub groove_width_m: f64,
    pub pileup_height_m: f64,
    pub crest_distance_m: f64,
    pub max_penetration_fraction: f64,
    /// Start of the slide (s): the end of the descent and the dwell.
    pub slide_start_s: f64,
    pub slide_speed_m_s: f64,
    /// The loads above are averaged over the rows with t in this window (s).
    pub averaging_window_s: [f64; 2],
    /// The undeformed surface level, from which the groove is measured (m).
    pub reference_level_m: f64,
    /// x of the cross-section profile.csv (m).
    pub profile_x_m: f64,
    /// With a load control: the depth of the indenter's lowest point below the surface,
    /// mean and standard deviation over the middle half of the slide (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steady_depth_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steady_depth_std_m: Option<f64>,
}

/// A general scene's keys of its earlier layout.
#[derive(Debug, Clone, Serialize)]
pub struct GeneralSummary {
    pub time_s: f64,
    pub final_record: HistoryRecord,
    pub wall_time_s: f64,
    pub failure: Option<String>,
}

/// The solver steps' wall time per phase: `{phase}_s` for every phase of
/// [`crate::physics::solver::profile::Phase::ALL`], their sum `step_s`, the profiled
/// `steps`, the `particle_steps` (Σ over the steps of the active particles) and
/// `us_per_particle_step` (µs of step time per particle-step).
#[derive(Debug, Clone, Default)]
pub struct ProfileSummary(pub StepProfile);

impl Serialize for ProfileSummary {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let p = &self.0;
        let mut map = serializer.serialize_map(None)?;
        for (phase, seconds, _) in p.entries() {
            map.serialize_entry(&format!("{}_s", phase.name()), &seconds)?;
        }
        map.serialize_entry("step_s", &p.total_seconds())?;
        map.serialize_entry("steps", &p.steps())?;
        map.serialize_entry("particle_steps", &p.particle_steps())?;
        let per = if p.particle_steps() > 0 {
            1e6 * p.total_seconds() / p.particle_steps() as f64
        } else {
            0.0
        };
        map.serialize_entry("us_per_particle_step", &per)?;
        map.end()
    }
}

/// Everything a run reports (SI units).
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct Summary {
    pub title: String,
    pub particles: usize,
    pub fixed_particles: usize,
    pub prescribed_particles: usize,
    pub steps: u64,
    pub end_time_s: f64,
    pub simulated_time_s: f64,
    pub wall_seconds: f64,
    /// Threads per process.
    pub threads: usize,
    /// Processes of a distributed run (MPI ranks; 1 in one process).
    pub ranks: usize,
    /// Bytes the writing rank sent and received in the distributed run's exchanges (0 in
    /// one process).
    pub bytes_exchanged: u64,
    pub particle_steps_per_second: f64,
    pub last_dt_s: f64,
    pub deleted_particles: usize,
    pub removed_mass_kg: f64,
    pub energy_balance_error: f64,
    pub energies_J: Energies,
    /// Highest temperature of a present particle at the end (K): T_room without heating.
    pub max_temperature_K: f64,
    pub neighbour_builds: u64,
    /// Particle rows swept by the geometry over the run (with `geometry_tolerance` > 0 the
    /// unmoved rows are not, G2).
    pub face_sweeps: u64,
    pub tool_loads: Vec<ToolLoadSummary>,
    /// The free tools (`[tool.free]`); absent without any.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub free_bodies: Vec<FreeBodySummary>,
    #[serde(flatten)]
    pub scratch: Option<ScratchSummary>,
    #[serde(flatten)]
    pub general: Option<GeneralSummary>,
    pub finished: bool,
    pub error: Option<String>,
    /// Wall time of the steps per phase (of this part of a resumed run).
    pub profile: ProfileSummary,
}

impl Summary {
    /// Put each groove into the `tool_loads` entry of its tool.
    pub fn attach_grooves(
        &mut self,
        grooves: &[ToolGroove],
        slides: &[crate::post::grooves::Slide],
    ) {
        for (g, s) in grooves.iter().zip(slides) {
            if let Some(t) = self.tool_loads.iter_mut().find(|t| t.tool == s.tool) {
                t.groove = Some(g.clone());
            }
        }
    }
}

/// Mean and (population) standard deviation of `v`; NaN for none.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// Start of the slide (s).
pub fn slide_start(ind: &Indenter) -> f64 {
    ind.descent_time() + ind.dwell
}

/// The window over which the loads are averaged: the middle half of the slide (s).
pub fn averaging_window(ind: &Indenter) -> [f64; 2] {
    let (t0, t_slide) = (slide_start(ind), ind.slide_distance / ind.slide_speed);
    [t0 + 0.25 * t_slide, t0 + 0.75 * t_slide]
}

/// x of the mid-slide cross-section (m).
pub fn profile_x(ind: &Indenter) -> f64 {
    ind.start_x + 0.5 * ind.slide_distance
}

/// Mean and standard deviation of (L, F, lateral) over the rows with t in `window`
/// (both ends included): the loads of summary.json and the lines of forces.png.
pub fn window_loads(records: &[ForceRecord], window: [f64; 2]) -> [(f64, f64); 3] {
    let mid: Vec<&ForceRecord> = records
        .iter()
        .filter(|r| r.t_s >= window[0] && r.t_s <= window[1])
        .collect();
    let of = |f: fn(&ForceRecord) -> f64| mean_std(&mid.iter().map(|r| f(r)).collect::<Vec<_>>());
    [
        of(|r| r.normal_n),
        of(|r| r.tangential_n),
        of(|r| r.lateral_n),
    ]
}

/// The summary of a run; `groove` is a scratch recipe's residual groove.
pub fn summary(
    run: &Run,
    groove: Option<Groove>,
    wall_seconds: f64,
    threads: usize,
    error: Option<String>,
) -> Summary {
    let sim = &run.sim;
    let steps = sim.step;
    let n = sim.particles.len();
    let scratch = run.scratch.as_ref().map(|s| {
        let ind = &s.indenter;
        let records: &[ForceRecord] = run.indenter_loads().map_or(&[], |t| &t.rows);
        let t_slide0 = slide_start(ind);
        let window = averaging_window(ind);
        let [(ln, ls), (tn, ts), (yn, ys)] = window_loads(records, window);
        let gauge = run.indenter_loads().and_then(|t| t.depth);
        let steady = gauge.map(|l| {
            mean_std(
                &records
                    .iter()
                    .filter(|r| r.t_s >= window[0] && r.t_s <= window[1])
                    .map(|r| l.depth([r.x_m, r.y_m, r.z_m]))
                    .collect::<Vec<_>>(),
            )
        });
        let peak = records
            .iter()
            .filter(|r| r.t_s <= t_slide0)
            .map(|r| r.normal_n)
            .fold(0.0, f64::max);
        let g = groove.unwrap_or_default();
        ScratchSummary {
            finest_spacing_m: s.finest_spacing,
            depth_m: ind.depth,
            normal_load_mean_N: ln,
            normal_load_std_N: ls,
            tangential_force_mean_N: tn,
            tangential_force_std_N: ts,
            lateral_force_mean_N: yn,
            lateral_force_std_N: ys,
            normal_load_peak_descent_N: peak,
            apparent_friction: tn / ln,
            groove_depth_m: g.depth_m,
            groove_width_m: g.width_m,
            pileup_height_m: g.pileup_m,
            crest_distance_m: g.crest_distance_m,
            max_penetration_fraction: run
                .probes
                .penetration
                .as_ref()
                .map_or(0.0, |p| p.fraction()),
            slide_start_s: t_slide0,
            slide_speed_m_s: ind.slide_speed,
            averaging_window_s: window,
            reference_level_m: s.initial_level,
            profile_x_m: profile_x(ind),
            steady_depth_m: steady.map(|d| d.0),
            steady_depth_std_m: steady.map(|d| d.1),
        }
    });
    let general = run.scratch.is_none().then(|| GeneralSummary {
        time_s: sim.time,
        final_record: HistoryRecord::of(sim, &run.dynamics),
        wall_time_s: wall_seconds,
        failure: error.clone(),
    });
    Summary {
        title: run.title().to_string(),
        particles: n,
        fixed_particles: run.fixed_count,
        prescribed_particles: run.prescribed_count,
        steps,
        end_time_s: run.end_time(),
        simulated_time_s: sim.time,
        wall_seconds,
        threads,
        ranks: sim.rank_and_size().1,
        bytes_exchanged: sim.bytes_exchanged(),
        particle_steps_per_second: if wall_seconds > 0.0 {
            n as f64 * steps as f64 / wall_seconds
        } else {
            0.0
        },
        last_dt_s: sim.dt,
        deleted_particles: sim.removed.count,
        removed_mass_kg: sim.removed.mass,
        energy_balance_error: sim.energies.relative_error(),
        energies_J: sim.energies,
        max_temperature_K: sim
            .particles
            .temperature
            .iter()
            .zip(&sim.particles.active)
            .filter(|(_, &a)| a)
            .map(|(&t, _)| t)
            .fold(f64::NAN, f64::max),
        neighbour_builds: sim.neighbour_builds,
        face_sweeps: sim.rows_swept,
        tool_loads: run
            .probes
            .tool_loads
            .iter()
            .map(|t| ToolLoadSummary::of(t, &run.dynamics))
            .collect(),
        free_bodies: run
            .dynamics
            .iter()
            .filter_map(|d| FreeBodySummary::of(run, d))
            .collect(),
        scratch,
        general,
        finished: run.finished(),
        error,
        profile: ProfileSummary(sim.profile().clone()),
    }
}
