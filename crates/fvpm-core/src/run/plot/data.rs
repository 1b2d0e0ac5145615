//! What the pictures are drawn from, as plain data: taken from a run at its end, or read
//! back from the CSV and JSON files of a finished run (`fvpm plot`). Both give the same
//! structs, and each picture is drawn by one function from them.

use std::path::Path;

use super::PlotError;
use crate::post::grooves::{Along, Measured};
use crate::post::topography::{GrooveMarks, Topography};
use crate::run::probes::ForceRecord;
use crate::run::summary::{self, window_loads};
use crate::run::Run;

/// A scratch run's numbers for forces.png, topography.png and profile.png (SI units).
#[derive(Debug, Clone)]
pub struct ScratchData {
    pub title: String,
    /// The rows of forces.csv.
    pub forces: Vec<ForceRecord>,
    /// Start of the slide (s): the descent (and dwell) come before it.
    pub slide_start_s: f64,
    pub slide_speed_m_s: f64,
    /// The averaging window of summary.json (s).
    pub window_s: [f64; 2],
    pub topography: Topography,
    /// The cross-section z(y) at `profile_x_m` (profile.csv).
    pub profile: Vec<(f64, f64)>,
    pub profile_x_m: f64,
    /// The undeformed surface level (m).
    pub level_m: f64,
    /// The indenter's depth below that level and the finest particle spacing (m), as run:
    /// the case title may name other values when `--set` changed them.
    pub depth_m: f64,
    pub spacing_m: f64,
}

impl ScratchData {
    /// The data of a scratch recipe's run now, with its residual topography and the
    /// cross-section written beside it; None for a general scene.
    pub fn of_run(run: &Run, topography: Topography, profile: Vec<(f64, f64)>) -> Option<Self> {
        let s = run.scratch.as_ref()?;
        let ind = &s.indenter;
        Some(ScratchData {
            title: run.title().to_string(),
            forces: run
                .indenter_loads()
                .map_or_else(Vec::new, |t| t.rows.clone()),
            slide_start_s: summary::slide_start(ind),
            slide_speed_m_s: ind.slide_speed,
            window_s: summary::averaging_window(ind),
            topography,
            profile,
            profile_x_m: summary::profile_x(ind),
            level_m: s.initial_level,
            depth_m: ind.depth,
            spacing_m: s.finest_spacing,
        })
    }

    /// Read the data back from the files of a finished scratch run in `dir`: forces.csv,
    /// topography.csv, profile.csv and summary.json.
    pub fn read(dir: &Path) -> Result<Self, PlotError> {
        let json = Json::read(&dir.join("summary.json"))?;
        let forces = Table::read(&dir.join("forces.csv"))?;
        let cols = forces.columns(&[
            "t_s",
            "x_m",
            "y_m",
            "z_m",
            "normal_N",
            "tangential_N",
            "lateral_N",
        ])?;
        let forces = (0..forces.rows.len())
            .map(|r| ForceRecord::from_row(&cols.iter().map(|c| c[r]).collect::<Vec<_>>()))
            .collect();
        let topography = read_topography(&dir.join("topography.csv"))?;
        let profile = Table::read(&dir.join("profile.csv"))?;
        let pc = profile.columns(&["y_m", "z_m"])?;
        let keys = match Keys::of_summary(&json) {
            Ok(k) => k,
            // a run from before these keys: the same numbers from its case.toml
            Err(e) => Keys::of_case(&dir.join("case.toml")).map_err(|_| e)?,
        };
        Ok(ScratchData {
            title: json.string("title"),
            forces,
            slide_start_s: keys.slide_start_s,
            slide_speed_m_s: keys.slide_speed_m_s,
            window_s: keys.window_s,
            topography,
            profile: pc[0].iter().copied().zip(pc[1].iter().copied()).collect(),
            profile_x_m: keys.profile_x_m,
            level_m: keys.level_m,
            depth_m: keys.depth_m,
            spacing_m: keys.spacing_m,
        })
    }

    /// What was run, for the pictures' titles: "depth 20.0 µm, Δx 17.4 µm".
    pub fn run_line(&self) -> String {
        format!(
            "depth {:.1} µm, Δx {:.1} µm",
            1e6 * self.depth_m,
            1e6 * self.spacing_m
        )
    }

    /// Mean and standard deviation of (L, F, lateral) over the averaging window: the
    /// lines of forces.png, computed as summary.json's loads are.
    pub fn mean_lines(&self) -> [(f64, f64); 3] {
        window_loads(&self.forces, self.window_s)
    }

    /// Sliding distance at time `t` (m): v_slide (t − t_slide); negative before the slide
    /// (the descent).
    pub fn sliding_distance(&self, t: f64) -> f64 {
        self.slide_speed_m_s * (t - self.slide_start_s)
    }

    /// Where the groove metrics of the cross-section are read (those of summary.json).
    pub fn groove_marks(&self) -> Option<GrooveMarks> {
        Topography::groove_marks(&self.profile, self.level_m)
    }
}

/// A general run's residual surface and the cross-section of each groove: the data of its
/// topography.png and profile.png (SI units).
#[derive(Debug, Clone)]
pub struct SurfaceData {
    pub title: String,
    pub topography: Topography,
    /// The undeformed surface level (m).
    pub level_m: f64,
    pub cuts: Vec<Cut>,
}

/// One tool's groove cross-section (m).
#[derive(Debug, Clone)]
pub struct Cut {
    pub tool: usize,
    pub along: Along,
    /// x (along x) or y (along y) of the cross-section.
    pub at_m: f64,
    /// The range of the other coordinate.
    pub band_m: [f64; 2],
    /// (the other coordinate, z): profile_tool{k}.csv.
    pub profile: Vec<(f64, f64)>,
}

impl Cut {
    /// Where its groove metrics are read (those of summary.json), from `level`.
    pub fn groove_marks(&self, level: f64) -> Option<GrooveMarks> {
        Topography::groove_marks(&self.profile, level)
    }
}

impl SurfaceData {
    /// The data of a general run's surface as measured at its end; None without grooves.
    pub fn of_run(run: &Run, m: &Measured) -> Option<Self> {
        let plan = run.surface.as_ref()?;
        let cuts = plan
            .slides
            .iter()
            .zip(&m.sections)
            .map(|(s, p)| Cut {
                tool: s.tool,
                along: s.along,
                at_m: s.section_at_m,
                band_m: s.band_m,
                profile: p.clone(),
            })
            .collect();
        Some(SurfaceData {
            title: run.title().to_string(),
            topography: m.topography.clone(),
            level_m: plan.initial_level,
            cuts,
        })
    }

    /// Read the data back from the files of a finished general run in `dir`: topography.csv,
    /// summary.json (each `tool_loads` entry's `groove`) and the profile files it names.
    pub fn read(dir: &Path) -> Result<Self, PlotError> {
        let json = Json::read(&dir.join("summary.json"))?;
        let topography = read_topography(&dir.join("topography.csv"))?;
        let bad = |why: String| PlotError::Json {
            file: json.file.clone(),
            why,
        };
        let entries = json
            .value
            .get("tool_loads")
            .and_then(|v| v.as_array())
            .ok_or_else(|| bad("no list `tool_loads`".into()))?;
        let mut cuts = Vec::new();
        let mut level = f64::NAN;
        for (k, e) in entries.iter().enumerate() {
            let Some(g) = e.get("groove") else {
                continue;
            };
            let key = |name: &str| format!("tool_loads[{k}].groove.{name}");
            let num = |name: &str| {
                g.get(name)
                    .and_then(|v| v.as_f64())
                    .ok_or_else(|| bad(format!("no number `{}`", key(name))))
            };
            let band = g
                .get("band_m")
                .and_then(|v| v.as_array())
                .and_then(|a| match a.as_slice() {
                    [lo, hi] => Some([lo.as_f64()?, hi.as_f64()?]),
                    _ => None,
                })
                .ok_or_else(|| bad(format!("no pair of numbers `{}`", key("band_m"))))?;
            let along = match g.get("along").and_then(|v| v.as_str()) {
                Some("x") => Along::X,
                Some("y") => Along::Y,
                other => {
                    return Err(bad(format!(
                        "`{}` = {other:?}: must be \"x\" or \"y\"",
                        key("along")
                    )))
                }
            };
            let file = g
                .get("profile_file")
                .and_then(|v| v.as_str())
                .ok_or_else(|| bad(format!("no string `{}`", key("profile_file"))))?;
            let profile = Table::read(&dir.join(file))?;
            let pc = profile.columns(&[along.across_column(), "z_m"])?;
            level = num("reference_level_m")?;
            cuts.push(Cut {
                tool: e.get("tool").and_then(|v| v.as_u64()).unwrap_or(k as u64) as usize,
                along,
                at_m: num("section_at_m")?,
                band_m: band,
                profile: pc[0].iter().copied().zip(pc[1].iter().copied()).collect(),
            });
        }
        if cuts.is_empty() {
            return Err(bad(
                "topography.csv is there but no `tool_loads` entry has a `groove`".into(),
            ));
        }
        Ok(SurfaceData {
            title: json.string("title"),
            topography,
            level_m: level,
            cuts,
        })
    }
}

/// The numbers of a scratch run beside its loads and surface (SI).
struct Keys {
    slide_start_s: f64,
    slide_speed_m_s: f64,
    window_s: [f64; 2],
    profile_x_m: f64,
    level_m: f64,
    depth_m: f64,
    spacing_m: f64,
}

impl Keys {
    fn of_summary(json: &Json) -> Result<Self, PlotError> {
        Ok(Keys {
            slide_start_s: json.number("slide_start_s")?,
            slide_speed_m_s: json.number("slide_speed_m_s")?,
            window_s: json.array2("averaging_window_s")?,
            profile_x_m: json.number("profile_x_m")?,
            level_m: json.number("reference_level_m")?,
            depth_m: json.number("depth_m")?,
            spacing_m: json.number("finest_spacing_m")?,
        })
    }

    /// From the run's case.toml: the run is built again (not stepped) for the level of
    /// its undeformed surface.
    fn of_case(path: &Path) -> Result<Self, PlotError> {
        let (file, text) = read_text(path)?;
        let bad = |why: String| PlotError::Json {
            file: file.clone(),
            why,
        };
        let run = Run::from_text(&text, &file, &[]).map_err(|e| bad(e.to_string()))?;
        let s = run
            .scratch
            .as_ref()
            .ok_or_else(|| bad("not a scratch case".into()))?;
        let ind = &s.indenter;
        Ok(Keys {
            slide_start_s: summary::slide_start(ind),
            slide_speed_m_s: ind.slide_speed,
            window_s: summary::averaging_window(ind),
            profile_x_m: summary::profile_x(ind),
            level_m: s.initial_level,
            depth_m: ind.depth,
            spacing_m: s.finest_spacing,
        })
    }
}

/// A general run's history.csv: its column names and its rows.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryData {
    pub title: String,
    pub table: Table,
}

impl HistoryData {
    /// From the text of history.csv (`file` names it in errors).
    pub fn parse(title: &str, text: &str, file: &str) -> Result<Self, PlotError> {
        Ok(HistoryData {
            title: title.to_string(),
            table: Table::parse(text, file)?,
        })
    }

    /// Read `dir`/history.csv, and the title from summary.json if there is one.
    pub fn read(dir: &Path) -> Result<Self, PlotError> {
        let path = dir.join("summary.json");
        let title = if path.exists() {
            Json::read(&path)?.string("title")
        } else {
            String::new()
        };
        Ok(HistoryData {
            title,
            table: Table::read(&dir.join("history.csv"))?,
        })
    }
}

/// A CSV file of numbers with a header row; an empty field is NaN.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub file: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

/// The text of `path` and its name for messages; a read error names the file.
fn read_text(path: &Path) -> Result<(String, String), PlotError> {
    let file = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((file, text)),
        Err(source) => Err(PlotError::Read { file, source }),
    }
}

impl Table {
    /// Read and parse `path`.
    pub fn read(path: &Path) -> Result<Self, PlotError> {
        let (file, text) = read_text(path)?;
        Self::parse(&text, &file)
    }

    /// Parse CSV text (`file` names it in errors).
    pub fn parse(text: &str, file: &str) -> Result<Self, PlotError> {
        let bad = |line: usize, why: String| PlotError::Csv {
            file: file.to_string(),
            line,
            why,
        };
        let mut lines = text.lines().enumerate();
        let header: Vec<String> = match lines.next() {
            Some((_, h)) if !h.trim().is_empty() => {
                h.split(',').map(|s| s.trim().to_string()).collect()
            }
            _ => return Err(bad(1, "no header row".into())),
        };
        let mut rows = Vec::new();
        for (k, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(bad(
                    k + 1,
                    format!("{} fields, the header has {}", fields.len(), header.len()),
                ));
            }
            let row = fields
                .iter()
                .map(|f| {
                    let f = f.trim();
                    if f.is_empty() {
                        Ok(f64::NAN)
                    } else {
                        f.parse::<f64>()
                            .map_err(|_| bad(k + 1, format!("`{f}` is not a number")))
                    }
                })
                .collect::<Result<Vec<f64>, PlotError>>()?;
            rows.push(row);
        }
        Ok(Table {
            file: file.to_string(),
            header,
            rows,
        })
    }

    /// The index of column `name`.
    pub fn index(&self, name: &str) -> Result<usize, PlotError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| PlotError::Csv {
                file: self.file.clone(),
                line: 1,
                why: format!("no column `{name}`"),
            })
    }

    /// The values of one column.
    pub fn column(&self, k: usize) -> Vec<f64> {
        self.rows.iter().map(|r| r[k]).collect()
    }

    /// The columns of `names`, in that order.
    pub fn columns(&self, names: &[&str]) -> Result<Vec<Vec<f64>>, PlotError> {
        names
            .iter()
            .map(|n| self.index(n).map(|k| self.column(k)))
            .collect()
    }
}

/// topography.csv (x_m, y_m, z_m, row-major by y) back as the grid.
fn read_topography(path: &Path) -> Result<Topography, PlotError> {
    let t = Table::read(path)?;
    let c = t.columns(&["x_m", "y_m", "z_m"])?;
    let bad = |why: &str| PlotError::Csv {
        file: t.file.clone(),
        line: 2,
        why: why.to_string(),
    };
    let n = t.rows.len();
    if n == 0 {
        return Err(bad("no rows"));
    }
    let nx = c[1].iter().take_while(|&&y| y == c[1][0]).count();
    if nx < 2 || n % nx != 0 || n / nx < 2 {
        return Err(bad("not a regular x-y grid of at least 2 × 2 points"));
    }
    Ok(Topography {
        x0: c[0][0],
        y0: c[1][0],
        dx: c[0][1] - c[0][0],
        nx,
        ny: n / nx,
        z: c[2].clone(),
    })
}

/// The keys of summary.json that the pictures read.
struct Json {
    file: String,
    value: serde_json::Value,
}

impl Json {
    fn read(path: &Path) -> Result<Self, PlotError> {
        let (file, text) = read_text(path)?;
        let value = serde_json::from_str(&text).map_err(|e| PlotError::Json {
            file: file.clone(),
            why: e.to_string(),
        })?;
        Ok(Json { file, value })
    }

    fn missing(&self, key: &str) -> PlotError {
        PlotError::Json {
            file: self.file.clone(),
            why: format!(
                "no number `{key}` (written since fvpm draws pictures; for an earlier run \
                 the numbers come from its case.toml, which is missing or bad)"
            ),
        }
    }

    fn number(&self, key: &str) -> Result<f64, PlotError> {
        self.value
            .get(key)
            .and_then(|v| v.as_f64())
            .ok_or_else(|| self.missing(key))
    }

    fn array2(&self, key: &str) -> Result<[f64; 2], PlotError> {
        let v = self.value.get(key).and_then(|v| v.as_array());
        match v.map(|a| a.iter().map(|x| x.as_f64()).collect::<Vec<_>>()) {
            Some(a) if a.len() == 2 && a.iter().all(|x| x.is_some()) => {
                Ok([a[0].unwrap_or(0.0), a[1].unwrap_or(0.0)])
            }
            _ => Err(self.missing(key)),
        }
    }

    fn string(&self, key: &str) -> String {
        self.value
            .get(key)
            .and_then(|v| v.as_str())
            .unwrap_or("")
            .to_string()
    }
}
