//! Checkpoints: everything a run of any case needs to continue bit for bit, in one HDF5
//! file (format `fvpm checkpoint`, version 7; every float is stored as f64, so nothing is
//! rounded). Written atomically (temporary file, then rename): a kill at any moment leaves
//! the previous checkpoint whole.
//!
//! Layout:
//! * `/` attributes: `format`, `version`, `case` (the effective case TOML), `time` (s),
//!   `step`, `wall_seconds` (wall time of the run so far).
//! * `/solver`: the [`SolverState`] — the particle arrays (`x`, `v`, `h`, `mass`, `rho`,
//!   `pressure`, `s` (N, 6), `eps_p`, `eps_dot_p`, `damage`, `temperature` (K, since version 4),
//!   `material` u16, `kind` i64 with
//!   −1 free, −2 fixed, g ≥ 0 prescribed by group g, `active` u8, `id` u64), the carried
//!   solver arrays (`accel`, `contact_force`, `velocity_gradient` and `correction` (N, 9)),
//!   the neighbour list (`nb_offsets` u64, `nb_index`, `nb_rev` u32), the cached geometry
//!   (`volume`, `boundary`, `exposed_area`, `gamma`, `moment`, `beta`, `ell`, and since
//!   version 7 `own` and the lagged sweep's `sweep_rel` (M or 0, 6), `sweep_width` (K or 0,
//!   3), `sweep_valid` u8 (K or 0), attribute `rows_swept`), `x_build`,
//!   `had_neighbours`, the symmetry-plane state (`ghost_src`, `ghost_plane`, `h_build`,
//!   `h_build_axes` (K, 3) with per-axis boxes, `h0`, `deformation` (N or 0, 9), `cell_extent0` (N or 0, 3, since version 6), the held on-plane set
//!   `on_plane_particle` u32 and `on_plane_plane` u8), `tool_forces`, `energies` (8: kinetic, elastic, plastic_work,
//!   dissipated, external_work, removed, initial, scale), `removed` (6: mass, momentum x y
//!   z, energy, count); attributes `time`, `step`, `dt`, `neighbour_builds` and `tools` (the
//!   rigid tools and their motion as JSON, floats in shortest round-trip form).
//! * `/solver` also holds the held-velocity groups (`groups_mask` (G, 3) u8,
//!   `groups_velocity` (G, 3)), so that the first step after a resume does not book a
//!   change of their velocity as work.
//! * `/probes`: the run's [`Probes`] as JSON in the attribute `probes` (intervals, next
//!   times, tools, files), their rows as datasets: `history` (M, 14 + 3 tools, the columns
//!   of [`HistoryRecord::row`]) and `tool_loads_{k}` (M, 7: t, x, y, z, L, F, lateral);
//!   attribute `initial_level` (m) for a scratch recipe; attribute `dynamics`: the tools
//!   moved by their forces ([`super::dynamics::ToolDynamics`], their velocities) as JSON.
//! * `/outputs`: the schedule ([`Outputs`]): attributes `next_snapshot`,
//!   `next_checkpoint`, `indenter` (the snapshots have an indenter group); datasets
//!   `snapshot_time`, `snapshot_step`, `snapshot_particles` and the attribute
//!   `snapshot_files` (names, one per line).
//!
//! The case text is that of the recipe or scene as given; reading builds its run again
//! and then puts the state back, after checking all of it against the rebuilt run.

use std::path::Path;

use thiserror::Error;

use super::probes::{ForceRecord, HistoryRecord, Probes};
use super::schedule::Outputs;
use super::{Run, RunError};
use crate::io::h5;
use crate::io::snapshot::{Series, SeriesEntry};
use crate::physics::solver::state::SolverState;
use crate::physics::solver::{Energies, Kind, Particles, Removed, SolverError, VelocityBc};

const FORMAT: &str = "fvpm checkpoint";
const VERSION: u32 = 7;

/// A checkpoint that cannot be read or does not fit its own case.
#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("{0}")]
    Read(String),
    #[error("checkpoint case: {0}")]
    Case(#[from] RunError),
    #[error("{file}: state does not fit its case: {source}")]
    State {
        file: String,
        #[source]
        source: SolverError,
    },
}

fn kind_code(k: Kind) -> i64 {
    match k {
        Kind::Free => -1,
        Kind::Fixed => -2,
        Kind::Prescribed(g) => i64::from(g),
    }
}

fn kind_of(c: i64) -> Result<Kind, String> {
    match c {
        -1 => Ok(Kind::Free),
        -2 => Ok(Kind::Fixed),
        g if (0..=i64::from(u16::MAX)).contains(&g) => Ok(Kind::Prescribed(g as u16)),
        other => Err(format!("particle kind code {other} is not defined")),
    }
}

fn flat9(m: &[[[f64; 3]; 3]]) -> Vec<f64> {
    m.iter().flat_map(|r| r.iter().flatten().copied()).collect()
}

fn unflat9(v: &[f64]) -> Vec<[[f64; 3]; 3]> {
    v.chunks_exact(9)
        .map(|c| [[c[0], c[1], c[2]], [c[3], c[4], c[5]], [c[6], c[7], c[8]]])
        .collect()
}

/// Write the checkpoint of `run` and its output schedule to `path` (atomically); `wall`
/// is the wall time of this part of the run (s).
pub fn write(path: &Path, run: &Run, outputs: &Outputs, wall: f64) -> std::io::Result<()> {
    // borrowed, not copied: a checkpoint of a large run does not double its memory
    let s = run.sim.state_ref();
    let probes = serde_json::to_string(&run.probes).map_err(std::io::Error::other)?;
    let dynamics = serde_json::to_string(&run.dynamics).map_err(std::io::Error::other)?;
    let tools = serde_json::to_string(s.tools).map_err(std::io::Error::other)?;
    let planes = serde_json::to_string(s.planes).map_err(std::io::Error::other)?;
    h5::write_atomic(path, |f| {
        h5::attr_str(f, "format", FORMAT)?;
        h5::attr(f, "version", VERSION)?;
        h5::attr_str(f, "case", &outputs.case_text)?;
        h5::attr(f, "time", s.time)?;
        h5::attr(f, "step", s.step)?;
        h5::attr(f, "wall_seconds", outputs.wall_before + wall)?;
        let g = f.create_group("solver")?;
        let p = &s.particles;
        let n = p.len();
        h5::attr(&g, "time", s.time)?;
        h5::attr(&g, "step", s.step)?;
        h5::attr(&g, "dt", s.dt)?;
        h5::attr(&g, "neighbour_builds", s.neighbour_builds)?;
        // the step the energy books came alive, −1 if not yet
        let live = s.energies_live_since.map_or(-1, |k| k as i64);
        h5::attr(&g, "energies_live_since", live)?;
        h5::attr_str(&g, "tools", &tools)?;
        h5::attr_str(&g, "planes", &planes)?;
        let ng = s.ghost_src.len();
        h5::put(&g, "ghost_src", s.ghost_src, &[ng], None)?;
        h5::put(
            &g,
            "ghost_plane",
            s.ghost_plane.as_flattened(),
            &[ng, 3],
            None,
        )?;
        h5::put(&g, "h_build", s.h_build, &[n + ng], Some("m"))?;
        h5::put3(&g, "h_build_axes", s.h_build_axes, "m")?;
        let held_i: Vec<u32> = s.on_plane.iter().map(|&(i, _)| i).collect();
        let held_k: Vec<u8> = s.on_plane.iter().map(|&(_, k)| k).collect();
        h5::put(&g, "on_plane_particle", &held_i, &[held_i.len()], None)?;
        h5::put(&g, "on_plane_plane", &held_k, &[held_k.len()], None)?;
        let ns = s.h0.len();
        h5::put(&g, "h0", s.h0, &[ns], Some("m"))?;
        let nf = s.deformation.len();
        h5::put(
            &g,
            "deformation",
            &flat9(s.deformation),
            &[nf, 9],
            Some("1"),
        )?;
        h5::put3(&g, "cell_extent0", s.cell_extent0, "m")?;
        h5::put3(&g, "x", &p.x, "m")?;
        h5::put3(&g, "v", &p.v, "m/s")?;
        h5::put(&g, "h", &p.h, &[n], Some("m"))?;
        h5::put(&g, "mass", &p.mass, &[n], Some("kg"))?;
        h5::put(&g, "rho", &p.rho, &[n], Some("kg/m^3"))?;
        h5::put(&g, "pressure", &p.pressure, &[n], Some("Pa"))?;
        h5::put(&g, "s", p.s.as_flattened(), &[n, 6], Some("Pa"))?;
        h5::put(&g, "eps_p", &p.eps_p, &[n], Some("1"))?;
        h5::put(&g, "eps_dot_p", &p.eps_dot_p, &[n], Some("1/s"))?;
        h5::put(&g, "damage", &p.damage, &[n], Some("1"))?;
        h5::put(&g, "temperature", &p.temperature, &[n], Some("K"))?;
        h5::put(&g, "material", &p.material, &[n], None)?;
        let kinds: Vec<i64> = p.kind.iter().map(|&k| kind_code(k)).collect();
        h5::put(&g, "kind", &kinds, &[n], None)?;
        let act: Vec<u8> = p.active.iter().map(|&a| u8::from(a)).collect();
        h5::put(&g, "active", &act, &[n], None)?;
        h5::put(&g, "id", &p.id, &[n], None)?;
        h5::put3(&g, "accel", s.accel, "m/s^2")?;
        h5::put3(&g, "contact_force", s.contact_force, "N")?;
        h5::put(
            &g,
            "velocity_gradient",
            &flat9(s.velocity_gradient),
            &[n, 9],
            Some("1/s"),
        )?;
        h5::put(&g, "correction", &flat9(s.correction), &[n, 9], Some("1"))?;
        let nb = &s.neighbours;
        let offsets: Vec<u64> = nb.offsets.iter().map(|&o| o as u64).collect();
        let m = nb.index.len();
        h5::put(&g, "nb_offsets", &offsets, &[offsets.len()], None)?;
        h5::put(&g, "nb_index", &nb.index, &[m], None)?;
        h5::put(&g, "nb_rev", &nb.rev, &[m], None)?;
        h5::put(&g, "volume", s.volume, &[n + ng], Some("m^3"))?;
        h5::put3(&g, "boundary", s.boundary, "m^2")?;
        h5::put(&g, "exposed_area", s.exposed_area, &[n + ng], Some("m^2"))?;
        h5::put3(&g, "gamma", s.gamma, "m^2")?;
        h5::put(&g, "moment", s.moment, &[m], Some("m^3"))?;
        h5::put3(&g, "beta", s.beta, "m^2")?;
        h5::put(&g, "ell", s.ell, &[n], Some("m"))?;
        h5::put(&g, "own", s.own, &[n + ng], Some("m^3"))?;
        h5::put(
            &g,
            "sweep_rel",
            s.sweep_rel.as_flattened(),
            &[s.sweep_rel.len(), 6],
            Some("m"),
        )?;
        h5::put3(&g, "sweep_width", s.sweep_width, "m")?;
        let valid: Vec<u8> = s.sweep_valid.iter().map(|&a| u8::from(a)).collect();
        h5::put(&g, "sweep_valid", &valid, &[valid.len()], None)?;
        h5::attr(&g, "rows_swept", s.rows_swept)?;
        h5::put3(&g, "x_build", s.x_build, "m")?;
        let had: Vec<u8> = s.had_neighbours.iter().map(|&a| u8::from(a)).collect();
        h5::put(&g, "had_neighbours", &had, &[n], None)?;
        h5::put3(&g, "tool_forces", s.tool_forces, "N")?;
        let e = &s.energies;
        let energies = [
            e.kinetic,
            e.elastic,
            e.plastic_work,
            e.dissipated,
            e.external_work,
            e.removed,
            e.initial,
            e.scale,
        ];
        h5::put(&g, "energies", &energies, &[8], Some("J"))?;
        let r = &s.removed;
        let removed = [
            r.mass,
            r.momentum[0],
            r.momentum[1],
            r.momentum[2],
            r.energy,
            r.count as f64,
        ];
        h5::put(&g, "removed", &removed, &[6], None)?;
        h5::attr(&g, "removed_count", r.count as u64)?;

        let groups = run.groups();
        let mask: Vec<u8> = groups.iter().flat_map(|b| b.mask.map(u8::from)).collect();
        let gv: Vec<[f64; 3]> = groups.iter().map(|b| b.velocity).collect();
        h5::put(&g, "groups_mask", &mask, &[groups.len(), 3], None)?;
        h5::put3(&g, "groups_velocity", &gv, "m/s")?;

        let gp = f.create_group("probes")?;
        h5::attr_str(&gp, "probes", &probes)?;
        h5::attr_str(&gp, "dynamics", &dynamics)?;
        if let Some(h) = &run.probes.history {
            let cols = HistoryRecord::columns(run.sim.tools.len(), h.free.len());
            let rows: Vec<f64> = h.rows.iter().flat_map(|r| r.row()).collect();
            h5::put(&gp, "history", &rows, &[h.rows.len(), cols], None)?;
        }
        for (k, t) in run.probes.tool_loads.iter().enumerate() {
            let rows: Vec<f64> = t.rows.iter().flat_map(|r| r.row()).collect();
            let name = format!("tool_loads_{k}");
            h5::put(
                &gp,
                &name,
                &rows,
                &[t.rows.len(), ForceRecord::COLUMNS],
                None,
            )?;
        }
        if let Some(sc) = &run.scratch {
            h5::attr(&gp, "initial_level", sc.initial_level)?;
        }

        let go = f.create_group("outputs")?;
        h5::attr(&go, "next_snapshot", outputs.next_snapshot)?;
        h5::attr(&go, "next_checkpoint", outputs.next_checkpoint)?;
        h5::attr(&go, "indenter", u8::from(outputs.series.indenter))?;
        let es = &outputs.series.entries;
        let k = es.len();
        let times: Vec<f64> = es.iter().map(|e| e.time).collect();
        let steps: Vec<u64> = es.iter().map(|e| e.step).collect();
        let counts: Vec<u64> = es.iter().map(|e| e.particles as u64).collect();
        h5::put(&go, "snapshot_time", &times, &[k], Some("s"))?;
        h5::put(&go, "snapshot_step", &steps, &[k], None)?;
        h5::put(&go, "snapshot_particles", &counts, &[k], None)?;
        let files: Vec<&str> = es.iter().map(|e| e.file.as_str()).collect();
        h5::attr_str(&go, "snapshot_files", &files.join("\n"))?;
        Ok(())
    })
}

/// A run rebuilt from a checkpoint.
pub struct Resumed {
    pub run: Run,
    /// The schedule as it was at the checkpoint (its folder is the checkpoint's folder).
    pub outputs: Outputs,
}

/// Read a checkpoint, rebuild its case and put the state back. The outputs' folder is the
/// checkpoint's folder (see [`Outputs::relocate`] to write elsewhere), and their
/// `wall_before` the wall time recorded in the checkpoint.
pub fn read(path: &Path) -> Result<Resumed, CheckpointError> {
    let file = path.display().to_string();
    let ctx = |e: String| CheckpointError::Read(format!("{file}: {e}"));
    let f = h5::open(path).map_err(CheckpointError::Read)?;
    let format = h5::read_attr_str(&f, "format").map_err(ctx)?;
    if format != FORMAT {
        return Err(ctx(format!("not an fvpm checkpoint (format `{format}`)")));
    }
    let version: u32 = h5::read_attr(&f, "version").map_err(ctx)?;
    if version < VERSION {
        return Err(ctx(format!(
            "checkpoint version {version} was written by an older fvpm and is not converted; \
             this fvpm reads version {VERSION}: run the case again from its start"
        )));
    }
    if version != VERSION {
        return Err(ctx(format!(
            "checkpoint version {version}; this fvpm reads version {VERSION}"
        )));
    }
    let text = h5::read_attr_str(&f, "case").map_err(ctx)?;
    let wall: f64 = h5::read_attr(&f, "wall_seconds").map_err(ctx)?;
    let mut run = Run::from_text(&text, &format!("{file} (case)"), &[])?;

    let g = f
        .group("solver")
        .map_err(|e| ctx(format!("group `solver`: {e}")))?;
    let n = h5::rows(&g, "x").map_err(ctx)?;
    let nb_rows = h5::rows(&g, "nb_offsets").map_err(ctx)?;
    let m = h5::rows(&g, "nb_index").map_err(ctx)?;
    let get = |name: &str| h5::get::<f64>(&g, name, &[n]).map_err(ctx);
    let get3 = |name: &str| h5::get3(&g, name, n).map_err(ctx);
    // the images' rows follow the particles' in the geometry and neighbour arrays (S6)
    let ng = h5::rows(&g, "ghost_src").map_err(ctx)?;
    let ext = n + ng;
    let ns = h5::rows(&g, "h0").map_err(ctx)?;
    let ghost_src = h5::get::<u32>(&g, "ghost_src", &[ng]).map_err(ctx)?;
    let ghost_plane: Vec<[u8; 3]> = h5::get::<u8>(&g, "ghost_plane", &[ng, 3])
        .map_err(ctx)?
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let planes_json = h5::read_attr_str(&g, "planes").map_err(ctx)?;
    let planes =
        serde_json::from_str(&planes_json).map_err(|e| ctx(format!("attribute `planes`: {e}")))?;
    let kinds = h5::get::<i64>(&g, "kind", &[n])
        .and_then(|v| v.into_iter().map(kind_of).collect::<Result<Vec<_>, _>>())
        .map_err(ctx)?;
    let s6 = h5::get::<f64>(&g, "s", &[n, 6]).map_err(ctx)?;
    let particles = Particles {
        x: get3("x")?,
        v: get3("v")?,
        h: get("h")?,
        mass: get("mass")?,
        rho: get("rho")?,
        pressure: get("pressure")?,
        s: s6
            .chunks_exact(6)
            .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
            .collect(),
        eps_p: get("eps_p")?,
        eps_dot_p: get("eps_dot_p")?,
        damage: get("damage")?,
        temperature: get("temperature")?,
        material: h5::get::<u16>(&g, "material", &[n]).map_err(ctx)?,
        kind: kinds,
        active: h5::get::<u8>(&g, "active", &[n])
            .map_err(ctx)?
            .into_iter()
            .map(|a| a != 0)
            .collect(),
        id: h5::get::<u64>(&g, "id", &[n]).map_err(ctx)?,
    };
    let tools_json = h5::read_attr_str(&g, "tools").map_err(ctx)?;
    let tools =
        serde_json::from_str(&tools_json).map_err(|e| ctx(format!("attribute `tools`: {e}")))?;
    let offsets: Vec<usize> = h5::get::<u64>(&g, "nb_offsets", &[nb_rows])
        .map_err(ctx)?
        .into_iter()
        .map(|o| o as usize)
        .collect();
    let e = h5::get::<f64>(&g, "energies", &[8]).map_err(ctx)?;
    let r = h5::get::<f64>(&g, "removed", &[6]).map_err(ctx)?;
    let removed_count: u64 = h5::read_attr(&g, "removed_count").map_err(ctx)?;
    let nt = h5::rows(&g, "tool_forces").map_err(ctx)?;
    let state = SolverState {
        particles,
        tools,
        time: h5::read_attr(&g, "time").map_err(ctx)?,
        step: h5::read_attr(&g, "step").map_err(ctx)?,
        dt: h5::read_attr(&g, "dt").map_err(ctx)?,
        energies: Energies {
            kinetic: e[0],
            elastic: e[1],
            plastic_work: e[2],
            dissipated: e[3],
            external_work: e[4],
            removed: e[5],
            initial: e[6],
            scale: e[7],
            // the free tools' (from their velocities, below)
            bodies_kinetic: 0.0,
        },
        removed: Removed {
            count: removed_count as usize,
            mass: r[0],
            momentum: [r[1], r[2], r[3]],
            energy: r[4],
        },
        tool_forces: h5::get3(&g, "tool_forces", nt).map_err(ctx)?,
        velocity_gradient: unflat9(&h5::get::<f64>(&g, "velocity_gradient", &[n, 9]).map_err(ctx)?),
        correction: unflat9(&h5::get::<f64>(&g, "correction", &[n, 9]).map_err(ctx)?),
        accel: get3("accel")?,
        contact_force: get3("contact_force")?,
        neighbours: crate::geometry::neighbours::Neighbours {
            offsets,
            index: h5::get::<u32>(&g, "nb_index", &[m]).map_err(ctx)?,
            rev: h5::get::<u32>(&g, "nb_rev", &[m]).map_err(ctx)?,
        },
        volume: h5::get::<f64>(&g, "volume", &[ext]).map_err(ctx)?,
        boundary: h5::get3(&g, "boundary", ext).map_err(ctx)?,
        exposed_area: h5::get::<f64>(&g, "exposed_area", &[ext]).map_err(ctx)?,
        gamma: h5::get3(&g, "gamma", m).map_err(ctx)?,
        moment: h5::get::<f64>(&g, "moment", &[m]).map_err(ctx)?,
        beta: h5::get3(&g, "beta", m).map_err(ctx)?,
        ell: get("ell")?,
        own: h5::get::<f64>(&g, "own", &[ext]).map_err(ctx)?,
        sweep_rel: {
            let k = h5::rows(&g, "sweep_rel").map_err(ctx)?;
            h5::get::<f64>(&g, "sweep_rel", &[k, 6])
                .map_err(ctx)?
                .chunks_exact(6)
                .map(|r| std::array::from_fn(|a| r[a]))
                .collect()
        },
        sweep_width: {
            let k = h5::rows(&g, "sweep_width").map_err(ctx)?;
            h5::get3(&g, "sweep_width", k).map_err(ctx)?
        },
        sweep_valid: {
            let k = h5::rows(&g, "sweep_valid").map_err(ctx)?;
            h5::get::<u8>(&g, "sweep_valid", &[k])
                .map_err(ctx)?
                .into_iter()
                .map(|a| a != 0)
                .collect()
        },
        rows_swept: h5::read_attr(&g, "rows_swept").map_err(ctx)?,
        x_build: h5::get3(&g, "x_build", ext).map_err(ctx)?,
        had_neighbours: h5::get::<u8>(&g, "had_neighbours", &[n])
            .map_err(ctx)?
            .into_iter()
            .map(|a| a != 0)
            .collect(),
        neighbour_builds: h5::read_attr(&g, "neighbour_builds").map_err(ctx)?,
        planes,
        ghost_src,
        ghost_plane,
        h_build: h5::get::<f64>(&g, "h_build", &[ext]).map_err(ctx)?,
        on_plane: {
            let k = h5::rows(&g, "on_plane_particle").map_err(ctx)?;
            let i = h5::get::<u32>(&g, "on_plane_particle", &[k]).map_err(ctx)?;
            let pl = h5::get::<u8>(&g, "on_plane_plane", &[k]).map_err(ctx)?;
            i.into_iter().zip(pl).collect()
        },
        h_build_axes: {
            let k = h5::rows(&g, "h_build_axes").map_err(ctx)?;
            h5::get3(&g, "h_build_axes", k).map_err(ctx)?
        },
        h0: h5::get::<f64>(&g, "h0", &[ns]).map_err(ctx)?,
        deformation: {
            let k = h5::rows(&g, "deformation").map_err(ctx)?;
            unflat9(&h5::get::<f64>(&g, "deformation", &[k, 9]).map_err(ctx)?)
        },
        cell_extent0: {
            let k = h5::rows(&g, "cell_extent0").map_err(ctx)?;
            h5::get3(&g, "cell_extent0", k).map_err(ctx)?
        },
        energies_live_since: {
            let k: i64 = h5::read_attr(&g, "energies_live_since").map_err(ctx)?;
            u64::try_from(k).ok()
        },
    };

    let ng_rows = h5::rows(&g, "groups_mask").map_err(ctx)?;
    let groups_mask = h5::get::<u8>(&g, "groups_mask", &[ng_rows, 3]).map_err(ctx)?;
    let groups_velocity = h5::get3(&g, "groups_velocity", ng_rows).map_err(ctx)?;
    let groups: Vec<VelocityBc> = groups_mask
        .chunks_exact(3)
        .zip(groups_velocity)
        .map(|(m, velocity)| VelocityBc {
            mask: [m[0] != 0, m[1] != 0, m[2] != 0],
            velocity,
        })
        .collect();

    let gp = f
        .group("probes")
        .map_err(|e| ctx(format!("group `probes`: {e}")))?;
    let probes_json = h5::read_attr_str(&gp, "probes").map_err(ctx)?;
    let mut probes: Probes =
        serde_json::from_str(&probes_json).map_err(|e| ctx(format!("attribute `probes`: {e}")))?;
    // (a checkpoint written before the tool dynamics existed has none)
    let dynamics: Vec<super::dynamics::ToolDynamics> = match h5::read_attr_str(&gp, "dynamics") {
        Ok(j) => serde_json::from_str(&j).map_err(|e| ctx(format!("attribute `dynamics`: {e}")))?,
        Err(_) if run.dynamics.is_empty() => Vec::new(),
        Err(e) => return Err(ctx(e)),
    };
    let tools = run.sim.tools.len();
    if let Some(h) = &mut probes.history {
        let cols = HistoryRecord::columns(tools, h.free.len());
        let k = h5::rows(&gp, "history").map_err(ctx)?;
        let rows = h5::get::<f64>(&gp, "history", &[k, cols]).map_err(ctx)?;
        h.rows = rows
            .chunks_exact(cols)
            .map(|r| HistoryRecord::from_row(r, tools))
            .collect();
    }
    for (k, t) in probes.tool_loads.iter_mut().enumerate() {
        let name = format!("tool_loads_{k}");
        let m = h5::rows(&gp, &name).map_err(ctx)?;
        let rows = h5::get::<f64>(&gp, &name, &[m, ForceRecord::COLUMNS]).map_err(ctx)?;
        t.rows = rows
            .chunks_exact(ForceRecord::COLUMNS)
            .map(ForceRecord::from_row)
            .collect();
    }
    let initial_level = match run.scratch {
        Some(_) => Some(h5::read_attr::<f64>(&gp, "initial_level").map_err(ctx)?),
        None => None,
    };

    let go = f
        .group("outputs")
        .map_err(|e| ctx(format!("group `outputs`: {e}")))?;
    let k = h5::rows(&go, "snapshot_time").map_err(ctx)?;
    let times = h5::get::<f64>(&go, "snapshot_time", &[k]).map_err(ctx)?;
    let steps = h5::get::<u64>(&go, "snapshot_step", &[k]).map_err(ctx)?;
    let counts = h5::get::<u64>(&go, "snapshot_particles", &[k]).map_err(ctx)?;
    let names = h5::read_attr_str(&go, "snapshot_files").map_err(ctx)?;
    let names: Vec<&str> = if k == 0 {
        Vec::new()
    } else {
        names.split('\n').collect()
    };
    if names.len() != k {
        return Err(ctx(format!(
            "{} snapshot names for {k} snapshots",
            names.len()
        )));
    }
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".").to_path_buf()
    } else {
        dir
    };
    let series = Series {
        dir: dir.clone(),
        entries: (0..k)
            .map(|i| SeriesEntry {
                file: names[i].to_string(),
                time: times[i],
                step: steps[i],
                particles: counts[i] as usize,
            })
            .collect(),
        indenter: h5::read_attr::<u8>(&go, "indenter").map_err(ctx)? != 0,
    };
    let outputs = Outputs {
        dir,
        case_text: text,
        series,
        next_snapshot: h5::read_attr(&go, "next_snapshot").map_err(ctx)?,
        next_checkpoint: h5::read_attr(&go, "next_checkpoint").map_err(ctx)?,
        wall_before: wall,
    };

    let misfit = |why: String| CheckpointError::State {
        file: file.clone(),
        source: SolverError::BadSetup(why),
    };
    // everything is checked before anything is put back
    if groups.len() != run.sim.groups.len()
        || groups
            .iter()
            .zip(&run.sim.groups)
            .any(|(a, b)| a.mask != b.mask)
    {
        return Err(misfit(format!(
            "{} held-velocity groups, the case {}",
            groups.len(),
            run.sim.groups.len()
        )));
    }
    let shape = |p: &Probes| {
        (
            p.history.is_some(),
            p.tool_loads.iter().map(|t| t.tool).collect::<Vec<_>>(),
            p.penetration.as_ref().map(|p| p.tool),
        )
    };
    if shape(&probes) != shape(&run.probes) {
        return Err(misfit("its probes are not those of its case".into()));
    }
    let moved = |d: &[super::dynamics::ToolDynamics]| d.iter().map(|t| t.tool).collect::<Vec<_>>();
    if moved(&dynamics) != moved(&run.dynamics) {
        return Err(misfit(
            "its load-controlled and free tools are not those of its case".into(),
        ));
    }
    run.sim
        .restore_state(state)
        .map_err(|source| CheckpointError::State {
            file: file.clone(),
            source,
        })?;
    run.sim.groups = groups;
    run.probes = probes;
    run.dynamics = dynamics;
    // (the books' kinetic energy of the free tools is that of their carried velocities)
    run.sim.energies.bodies_kinetic = super::dynamics::bodies_kinetic(&run.dynamics);
    if let (Some(sc), Some(level)) = (&mut run.scratch, initial_level) {
        sc.initial_level = level;
    }
    Ok(Resumed { run, outputs })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_older_checkpoint_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("fvpm-checkpoint-v4-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("checkpoint.h5");
        h5::write_atomic(&p, |f| {
            h5::attr_str(f, "format", FORMAT)?;
            h5::attr(f, "version", 4u32)?;
            h5::attr_str(f, "case", "")
        })
        .unwrap();
        match read(&p) {
            Err(CheckpointError::Read(m)) => {
                assert!(m.contains("version 4") && m.contains("older"), "{m}")
            }
            Err(e) => panic!("unexpected error kind: {e}"),
            Ok(_) => panic!("a version 4 checkpoint was read"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
