//! Output files. Every file is written atomically (to `name.tmp` in the same folder, synced,
//! then renamed), so a killed run never leaves a half-written file under a final name:
//! earlier outputs stay intact.
//!
//! * `forces.csv`: t_s, x_m, y_m, z_m, normal_N, tangential_N, lateral_N
//! * `summary.json`: the run's numbers (SI units, keys end in their unit)
//! * `topography.csv` (x_m, y_m, z_m) and `topography.png` (height map, grey levels),
//!   `profile.csv` (the cross-section at mid-slide)
//! * `particles_NNNN.h5` + `particles.xdmf`: particle snapshots ([`crate::snapshot`])
//! * `checkpoint.h5`: the latest checkpoint ([`crate::checkpoint`])

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::scratch::{ForceRecord, Groove, ScratchRun, Topography};
use crate::snapshot::Series;

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = PathBuf::from(path);
    let name = format!(
        "{}.tmp",
        path.file_name().and_then(|s| s.to_str()).unwrap_or("out")
    );
    tmp.set_file_name(name);
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

/// forces.csv with a header naming the units.
pub fn forces_csv(records: &[ForceRecord]) -> String {
    let mut s = String::from("t_s,x_m,y_m,z_m,normal_N,tangential_N,lateral_N\n");
    for r in records {
        s.push_str(&format!(
            "{:.9e},{:.9e},{:.9e},{:.9e},{:.6e},{:.6e},{:.6e}\n",
            r.t_s, r.x_m, r.y_m, r.z_m, r.normal_n, r.tangential_n, r.lateral_n
        ));
    }
    s
}

/// Everything a scratch run reports (SI units).
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct Summary {
    pub title: String,
    pub particles: usize,
    pub fixed_particles: usize,
    pub steps: u64,
    pub simulated_time_s: f64,
    pub wall_seconds: f64,
    pub threads: usize,
    pub particle_steps_per_second: f64,
    pub last_dt_s: f64,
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
    pub deleted_particles: usize,
    pub removed_mass_kg: f64,
    pub energy_balance_error: f64,
    pub energies_J: crate::solver::Energies,
    pub groove_depth_m: f64,
    pub groove_width_m: f64,
    pub pileup_height_m: f64,
    pub crest_distance_m: f64,
    pub max_penetration_fraction: f64,
    /// Highest temperature of a present particle at the end (K): T_room without heating.
    pub max_temperature_K: f64,
    pub neighbour_builds: u64,
    pub finished: bool,
    pub error: Option<String>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// The summary of a scratch run; forces are averaged over the middle half of the slide.
pub fn summary(
    run: &ScratchRun,
    groove: Groove,
    wall_seconds: f64,
    threads: usize,
    error: Option<String>,
) -> Summary {
    let ind = &run.case.indenter;
    let t_slide0 = ind.descent_time() + ind.dwell;
    let t_slide = ind.slide_distance / ind.slide_speed;
    let (a, b) = (t_slide0 + 0.25 * t_slide, t_slide0 + 0.75 * t_slide);
    let mid: Vec<&ForceRecord> = run
        .records
        .iter()
        .filter(|r| r.t_s >= a && r.t_s <= b)
        .collect();
    let (ln, ls) = mean_std(&mid.iter().map(|r| r.normal_n).collect::<Vec<_>>());
    let (tn, ts) = mean_std(&mid.iter().map(|r| r.tangential_n).collect::<Vec<_>>());
    let (yn, ys) = mean_std(&mid.iter().map(|r| r.lateral_n).collect::<Vec<_>>());
    let peak = run
        .records
        .iter()
        .filter(|r| r.t_s <= t_slide0)
        .map(|r| r.normal_n)
        .fold(0.0, f64::max);
    let sim = &run.sim;
    let steps = sim.step;
    Summary {
        title: run.case.title.clone(),
        particles: run.stats.count,
        fixed_particles: run.stats.fixed,
        steps,
        simulated_time_s: sim.time,
        wall_seconds,
        threads,
        particle_steps_per_second: if wall_seconds > 0.0 {
            run.stats.count as f64 * steps as f64 / wall_seconds
        } else {
            0.0
        },
        last_dt_s: sim.dt,
        finest_spacing_m: run.finest_spacing,
        depth_m: ind.depth,
        normal_load_mean_N: ln,
        normal_load_std_N: ls,
        tangential_force_mean_N: tn,
        tangential_force_std_N: ts,
        lateral_force_mean_N: yn,
        lateral_force_std_N: ys,
        normal_load_peak_descent_N: peak,
        apparent_friction: tn / ln,
        deleted_particles: sim.removed.count,
        removed_mass_kg: sim.removed.mass,
        energy_balance_error: sim.energies.relative_error(),
        energies_J: sim.energies,
        groove_depth_m: groove.depth_m,
        groove_width_m: groove.width_m,
        pileup_height_m: groove.pileup_m,
        crest_distance_m: groove.crest_distance_m,
        max_penetration_fraction: run.max_penetration_fraction(),
        max_temperature_K: sim
            .particles
            .temperature
            .iter()
            .zip(&sim.particles.active)
            .filter(|(_, &a)| a)
            .map(|(&t, _)| t)
            .fold(f64::NAN, f64::max),
        neighbour_builds: sim.neighbour_builds,
        finished: run.finished(),
        error,
    }
}

/// topography.csv: x_m, y_m, z_m per grid point (z empty where no surface was found).
pub fn topography_csv(t: &Topography) -> String {
    let mut s = String::from("x_m,y_m,z_m\n");
    for iy in 0..t.ny {
        for ix in 0..t.nx {
            let z = t.z[iy * t.nx + ix];
            s.push_str(&format!(
                "{:.6e},{:.6e},{}\n",
                t.x0 + ix as f64 * t.dx,
                t.y0 + iy as f64 * t.dx,
                if z.is_finite() {
                    format!("{z:.6e}")
                } else {
                    String::new()
                }
            ));
        }
    }
    s
}

/// profile.csv: y_m, z_m.
pub fn profile_csv(p: &[(f64, f64)]) -> String {
    let mut s = String::from("y_m,z_m\n");
    for (y, z) in p {
        s.push_str(&format!("{y:.6e},{z:.6e}\n"));
    }
    s
}

/// The height map as an 8-bit grey PNG, heights scaled from `lo` (black) to `hi` (white).
pub fn topography_png(t: &Topography, lo: f64, hi: f64) -> Vec<u8> {
    let (w, h) = (t.nx, t.ny);
    let mut raw = Vec::with_capacity((w + 1) * h);
    for row in (0..h).rev() {
        raw.push(0u8); // filter: none
        for ix in 0..w {
            let z = t.z[row * w + ix];
            let v = if z.is_finite() && hi > lo {
                (((z - lo) / (hi - lo)).clamp(0.0, 1.0) * 255.0).round() as u8
            } else {
                0
            };
            raw.push(v);
        }
    }
    png_grey(w as u32, h as u32, &raw)
}

/// A minimal PNG encoder: 8-bit greyscale, zlib with stored (uncompressed) blocks.
fn png_grey(w: u32, h: u32, raw: &[u8]) -> Vec<u8> {
    fn crc32(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    }
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    let mut z = vec![0x78, 0x01];
    let (mut a, mut b) = (1u32, 0u32);
    for &byte in raw {
        a = (a + byte as u32) % 65521;
        b = (b + a) % 65521;
    }
    let blocks: Vec<&[u8]> = raw.chunks(65535).collect();
    for (k, blk) in blocks.iter().enumerate() {
        z.push(if k + 1 == blocks.len() { 1 } else { 0 });
        let len = blk.len() as u16;
        z.extend_from_slice(&len.to_le_bytes());
        z.extend_from_slice(&(!len).to_le_bytes());
        z.extend_from_slice(blk);
    }
    if blocks.is_empty() {
        z.extend_from_slice(&[1, 0, 0, 0xFF, 0xFF]);
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// Write a scratch run's results into `dir` (created if needed): case.toml (the effective
/// case text), forces.csv, topography.csv/png, profile.csv (mid-slide), the final particle
/// snapshot (HDF5, added to `series` — or, without one, to a new series in `dir`, i.e.
/// particles_0000.h5 and particles.xdmf) and summary.json. Returns the summary. Used by every
/// front end.
pub fn write_results(
    dir: &Path,
    run: &ScratchRun,
    case_text: &str,
    wall_seconds: f64,
    error: Option<String>,
    series: Option<&mut Series>,
) -> std::io::Result<Summary> {
    std::fs::create_dir_all(dir)?;
    write_atomic(&dir.join("case.toml"), case_text.as_bytes())?;
    write_atomic(&dir.join("forces.csv"), forces_csv(&run.records).as_bytes())?;
    let topo = run.topography();
    let level = run.initial_level;
    let ind = &run.case.indenter;
    let prof = topo.profile_at(ind.start_x + 0.5 * ind.slide_distance);
    let groove = Topography::groove(&prof, level);
    write_atomic(
        &dir.join("topography.csv"),
        topography_csv(&topo).as_bytes(),
    )?;
    write_atomic(&dir.join("profile.csv"), profile_csv(&prof).as_bytes())?;
    let span = ind.depth.max(1e-9);
    write_atomic(
        &dir.join("topography.png"),
        &topography_png(&topo, level - 1.2 * span, level + 0.6 * span),
    )?;
    match series {
        Some(s) => s.write(run, case_text)?,
        None => Series::new(dir).write(run, case_text)?,
    };
    let s = summary(
        run,
        groove,
        wall_seconds,
        rayon::current_num_threads(),
        error,
    );
    let json = serde_json::to_string_pretty(&s).map_err(std::io::Error::other)?;
    write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    Ok(s)
}
