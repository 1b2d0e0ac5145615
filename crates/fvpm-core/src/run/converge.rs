//! Convergence studies (`fvpm converge`): one case at several resolutions, the observed
//! order of its loads and their Richardson estimate with Roache's grid convergence index
//! as the uncertainty band (`docs/validation.md`, "Convergence studies: `fvpm converge`").
//!
//! The case's own resolution is the *finest* level: the coarser levels multiply every
//! spacing that sets the resolution by r, r², … (r = √2 by default), so that the answer at
//! the user's resolution is the last rung and the extra levels cost a fraction of it (the
//! cost of a 3-D explicit run grows as Δx⁻⁴: the levels ×√2 and ×2 cost about 1/4 and
//! 1/16 of the finest). Each level is the case with `--set` overrides of the spacings,
//! applied after the user's own ([`plan`]), so a level is exactly what
//! `fvpm run CASE --set …` runs ([`Report::new`] writes that command per level).
//!
//! What sets the resolution ([`spacing_keys`]): a scratch recipe's
//! `specimen.finest_spacing` (the depth rule's value when the file leaves it out; the
//! outer hulls follow it through `growth`, and `refined_radius` is a physical size, kept);
//! every body's `spacing` (or `scratch_specimen.finest_spacing`) of a general scene.
//!
//! The estimator ([`richardson`]), on the three finest levels f₁ (coarsest), f₂, f₃ of a
//! constant ratio r:
//!
//! ```text
//! ρ = (f₁ − f₂)/(f₂ − f₃),   p = ln ρ / ln r,   f∞ = f₃ + (f₃ − f₂)/(r^p − 1),
//! U = F_s |f₃ − f₂|/(r^p − 1),   GCI = U/|f₃|,   F_s = 1.25
//! ```
//!
//! The band is Roache's: the converged value is expected in f₃ ± U (f∞ lies inside it).
//! When ρ ≤ 1 (the differences change sign, or do not shrink) the levels are not in the
//! asymptotic range: no order and no f∞ are reported, and the band is F_s times the
//! spread of the three values. An order outside [0.5, 4] is reported as it is, with a
//! flag, never clamped.

use std::f64::consts::SQRT_2;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::scene::case::CaseError;
use crate::scene::recipe::{self, ParsedCase};

/// Default refinement ratio between successive levels.
pub const DEFAULT_RATIO: f64 = SQRT_2;
/// Fewest levels of a study: the observed order needs three.
pub const MIN_LEVELS: usize = 3;
/// Roache's safety factor of the grid convergence index for three or more grids.
pub const SAFETY_FACTOR: f64 = 1.25;
/// Observed orders outside this range are flagged (not clamped).
pub const ORDER_RANGE: [f64; 2] = [0.5, 4.0];
/// The study's results in the output folder.
pub const JSON_NAME: &str = "converge.json";
/// The study's chart in the output folder.
pub const PICTURE_NAME: &str = "converge.png";

/// A convergence study that cannot be set up or reported.
#[derive(Debug, thiserror::Error)]
pub enum ConvergeError {
    #[error("--levels {0}: a convergence study needs at least {MIN_LEVELS} levels (the observed order takes three)")]
    TooFewLevels(usize),
    #[error("--ratio {0}: the refinement ratio must be finite and > 1 (e.g. 1.414 or 2)")]
    BadRatio(f64),
    #[error("{file}: no spacing to refine: a general scene needs a body with `spacing` or `scratch_specimen.finest_spacing`")]
    NoSpacing { file: String },
    #[error("level {level} of {levels} (spacings × {factor:.4}): {source}")]
    Level {
        level: usize,
        levels: usize,
        factor: f64,
        #[source]
        source: CaseError,
    },
    #[error(transparent)]
    Case(#[from] CaseError),
    #[error("{file}: {why}")]
    Summary { file: String, why: String },
    #[error("{file}: no load to study: {why}")]
    NoQuantity { file: String, why: String },
    #[error("{file}: cannot write: {source}")]
    Write {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[cfg(feature = "plots")]
    #[error(transparent)]
    Plot(#[from] crate::run::plot::PlotError),
}

/// A value of the case that sets its resolution: its `--set` key and its value (m).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpacingKey {
    pub key: String,
    pub value: f64,
}

/// The spacings that set the resolution of a parsed case (see the module's text); an error
/// when there is none.
pub fn spacing_keys(parsed: &ParsedCase, file: &str) -> Result<Vec<SpacingKey>, ConvergeError> {
    let keys: Vec<SpacingKey> = match parsed {
        ParsedCase::Scratch(c, _) => vec![SpacingKey {
            key: "specimen.finest_spacing".into(),
            value: c.specimen.finest_spacing,
        }],
        ParsedCase::General(g, _) => g
            .bodies
            .iter()
            .enumerate()
            .flat_map(|(k, b)| {
                let lattice = b.spacing.map(|dx| SpacingKey {
                    key: format!("body[{k}].spacing"),
                    value: dx,
                });
                let hull = b.scratch_specimen.as_ref().map(|s| SpacingKey {
                    key: format!("body[{k}].scratch_specimen.finest_spacing"),
                    value: s.finest_spacing,
                });
                lattice.into_iter().chain(hull)
            })
            .collect(),
    };
    if keys.is_empty() {
        return Err(ConvergeError::NoSpacing {
            file: file.to_string(),
        });
    }
    Ok(keys)
}

fn check_ratio(ratio: f64) -> Result<(), ConvergeError> {
    if ratio.is_finite() && ratio > 1.0 {
        Ok(())
    } else {
        Err(ConvergeError::BadRatio(ratio))
    }
}

/// The spacing factors of `n` levels, coarsest first: r^(n−1), …, r, 1.
pub fn level_factors(n: usize, ratio: f64) -> Result<Vec<f64>, ConvergeError> {
    if n < MIN_LEVELS {
        return Err(ConvergeError::TooFewLevels(n));
    }
    check_ratio(ratio)?;
    Ok((0..n).map(|k| ratio.powi((n - 1 - k) as i32)).collect())
}

/// The spacings of `n` levels whose finest is `finest_dx`, coarsest first.
pub fn levels(finest_dx: f64, n: usize, ratio: f64) -> Result<Vec<f64>, ConvergeError> {
    Ok(level_factors(n, ratio)?
        .into_iter()
        .map(|f| finest_dx * f)
        .collect())
}

/// One level of a study: the case with its spacings multiplied by `factor`.
#[derive(Debug, Clone)]
pub struct Level {
    /// 1 for the coarsest.
    pub index: usize,
    pub factor: f64,
    /// The first resolution key's value at this level (m): a scratch recipe's finest
    /// spacing, the first body's spacing of a general scene.
    pub spacing: f64,
    /// The user's `--set` items, then the spacings of this level.
    pub overrides: Vec<String>,
    /// The level's case, parsed and validated.
    pub case: ParsedCase,
}

impl Level {
    /// The level's effective case text (what its run stores as case.toml).
    pub fn text(&self) -> &str {
        match &self.case {
            ParsedCase::Scratch(_, t) | ParsedCase::General(_, t) => t,
        }
    }
}

/// The levels of a study, all parsed and validated before any runs.
#[derive(Debug, Clone)]
pub struct Plan {
    pub ratio: f64,
    /// The resolution keys and their values in the user's case (the finest level).
    pub keys: Vec<SpacingKey>,
    /// Coarsest first.
    pub levels: Vec<Level>,
}

/// The study of case text `text` (`file` names it) with the user's `overrides`: `n`
/// levels at the ratio `ratio`, the user's resolution the finest. Every level is parsed
/// and validated here, so a level the case cannot make (e.g. a coarse spacing that no
/// longer fits its refined core) is named before anything runs.
pub fn plan(
    text: &str,
    file: &str,
    overrides: &[String],
    n: usize,
    ratio: f64,
) -> Result<Plan, ConvergeError> {
    let factors = level_factors(n, ratio)?;
    let base = recipe::parse_any(text, file, overrides)?;
    let keys = spacing_keys(&base, file)?;
    if let ParsedCase::General(g, _) = &base {
        if g.tools.is_empty() {
            return Err(ConvergeError::NoQuantity {
                file: file.to_string(),
                why: "a general scene without a `[[tool]]` reports no loads".into(),
            });
        }
    }
    let levels = factors
        .iter()
        .enumerate()
        .map(|(k, &factor)| {
            // the user's items that set a scaled spacing are replaced by this level's
            let scaled = |item: &String| {
                let key = item
                    .split_once('=')
                    .map_or(item.as_str(), |(k, _)| k)
                    .trim();
                keys.iter().any(|s| s.key == key)
            };
            let mut items: Vec<String> = overrides.iter().filter(|i| !scaled(i)).cloned().collect();
            items.extend(
                keys.iter()
                    .map(|s| format!("{}={:e}", s.key, s.value * factor)),
            );
            let case =
                recipe::parse_any(text, file, &items).map_err(|source| ConvergeError::Level {
                    level: k + 1,
                    levels: n,
                    factor,
                    source,
                })?;
            Ok(Level {
                index: k + 1,
                factor,
                spacing: keys[0].value * factor,
                overrides: items,
                case,
            })
        })
        .collect::<Result<Vec<_>, ConvergeError>>()?;
    Ok(Plan {
        ratio,
        keys,
        levels,
    })
}

impl Plan {
    /// The study's folder when `--out` is not given: `converge` in the case's output
    /// folder (`output.dir`, relative to the case file `file`).
    pub fn default_dir(&self, file: &Path) -> PathBuf {
        let dir = match &self.levels[self.levels.len() - 1].case {
            ParsedCase::Scratch(c, _) => &c.output.dir,
            ParsedCase::General(g, _) => &g.output.dir,
        };
        crate::scene::case::resolve_output_dir(file, dir, None).join("converge")
    }
}

/// How the three finest values behave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Behaviour {
    /// The differences keep their sign and shrink: an observed order exists.
    Monotone,
    /// The differences change sign.
    Oscillatory,
    /// The differences keep their sign but do not shrink (p ≤ 0).
    Divergent,
    /// The two finest values are equal.
    Flat,
    /// A value is NaN or infinite.
    NotFinite,
}

/// The Richardson estimate of one quantity from its three finest levels.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    pub behaviour: Behaviour,
    /// True when the three finest levels converge monotonically (an order and f∞ exist).
    pub asymptotic: bool,
    /// Observed order p (None outside the asymptotic range).
    pub order: Option<f64>,
    /// Richardson's f∞ (None outside the asymptotic range).
    pub extrapolated: Option<f64>,
    /// The finest level's value f₃.
    pub finest: f64,
    /// Half-width U of the band f₃ ± U in which the converged value is expected.
    pub band: f64,
    /// U/|f₃|: Roache's GCI of the finest level in the asymptotic range.
    pub relative_band: f64,
    /// Warnings: an order outside [`ORDER_RANGE`], no asymptotic range.
    pub flags: Vec<String>,
}

/// The Richardson estimate from `values` (coarsest first, one per level of the constant
/// ratio `ratio`), using the three finest (module text). Never panics: a non-finite value
/// gives [`Behaviour::NotFinite`] with a NaN band.
pub fn richardson(values: &[f64], ratio: f64) -> Result<Estimate, ConvergeError> {
    if values.len() < MIN_LEVELS {
        return Err(ConvergeError::TooFewLevels(values.len()));
    }
    check_ratio(ratio)?;
    let [f1, f2, f3] = [
        values[values.len() - 3],
        values[values.len() - 2],
        values[values.len() - 1],
    ];
    let fs = SAFETY_FACTOR;
    let spread = f1.max(f2).max(f3) - f1.min(f2).min(f3);
    let outside = |behaviour: Behaviour, why: String| {
        let band = fs * spread;
        Estimate {
            behaviour,
            asymptotic: false,
            order: None,
            extrapolated: None,
            finest: f3,
            band,
            relative_band: band / f3.abs(),
            flags: vec![format!(
                "not in the asymptotic range: {why}; no order, band = {fs} × the spread of the three finest levels"
            )],
        }
    };
    if !(f1.is_finite() && f2.is_finite() && f3.is_finite()) {
        return Ok(Estimate {
            behaviour: Behaviour::NotFinite,
            asymptotic: false,
            order: None,
            extrapolated: None,
            finest: f3,
            band: f64::NAN,
            relative_band: f64::NAN,
            flags: vec!["a level's value is not finite: no estimate".into()],
        });
    }
    let (d21, d32) = (f2 - f1, f3 - f2);
    if d32 == 0.0 {
        let why = if d21 == 0.0 {
            "the three finest levels give the same value"
        } else {
            "the two finest levels give the same value"
        };
        return Ok(outside(Behaviour::Flat, why.into()));
    }
    let rho = d21 / d32;
    if rho < 0.0 {
        return Ok(outside(
            Behaviour::Oscillatory,
            format!("the differences change sign ({d21:+.4e}, then {d32:+.4e})"),
        ));
    }
    if rho <= 1.0 {
        return Ok(outside(
            Behaviour::Divergent,
            format!("the differences do not shrink ({d21:+.4e}, then {d32:+.4e})"),
        ));
    }
    let p = rho.ln() / ratio.ln();
    // r^p − 1 = ρ − 1 exactly
    let tail = d32 / (rho - 1.0);
    let band = fs * tail.abs();
    let mut flags = Vec::new();
    if !(ORDER_RANGE[0]..=ORDER_RANGE[1]).contains(&p) {
        flags.push(format!(
            "observed order {p:.3} outside [{}, {}]: the levels may not be in the asymptotic range; treat the estimate with care",
            ORDER_RANGE[0], ORDER_RANGE[1]
        ));
    }
    Ok(Estimate {
        behaviour: Behaviour::Monotone,
        asymptotic: true,
        order: Some(p),
        extrapolated: Some(f3 + tail),
        finest: f3,
        band,
        relative_band: band / f3.abs(),
        flags,
    })
}

/// The observed order of each level from it and the two coarser ones (None for the two
/// coarsest and outside the asymptotic range).
pub fn running_orders(values: &[f64], ratio: f64) -> Vec<Option<f64>> {
    (0..values.len())
        .map(|k| {
            if k + 1 < MIN_LEVELS {
                return None;
            }
            richardson(&values[k + 1 - MIN_LEVELS..=k], ratio)
                .ok()
                .and_then(|e| e.order)
        })
        .collect()
}

/// A warning when the two finest levels differ by less than the finest level's ripple
/// (the standard deviation of the load about its mean over the averaging window): the
/// differences the order is read from are then of the size of the load's own scatter in
/// time, and the order and the estimate may reflect that scatter, not the resolution.
pub fn ripple_flag(values: &[f64], ripple: Option<f64>) -> Option<String> {
    let (f2, f3) = (values[values.len().checked_sub(2)?], *values.last()?);
    let ripple = ripple.filter(|r| r.is_finite())?;
    let d = (f3 - f2).abs();
    (d < ripple).then(|| {
        format!(
            "the two finest levels differ by {d:.3e}, less than the finest level's ripple \
             (std {ripple:.3e} over the averaging window): the order may reflect the ripple, \
             not the resolution (a longer slide averages it down)"
        )
    })
}

/// A quantity of the study: where it is in summary.json, its name and unit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Quantity {
    /// Its path in summary.json, e.g. `normal_load_mean_N` or `tool_loads[0].final_load_N[1]`.
    pub key: String,
    pub name: String,
    pub unit: String,
    /// The path of its standard deviation over the averaging window, if the summary has
    /// one (the ripple of a scratch's loads about their mean).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ripple_key: Option<String>,
}

/// The value at `path` (`a.b[2].c`) in a JSON value.
pub fn lookup<'a>(value: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.').try_fold(value, |v, part| {
        let mut pieces = part.split('[');
        let name = pieces.next()?;
        let mut v = if name.is_empty() { v } else { v.get(name)? };
        for index in pieces {
            v = v.get(index.strip_suffix(']')?.parse::<usize>().ok()?)?;
        }
        Some(v)
    })
}

/// The quantities a summary.json offers: a scratch recipe's mean loads L and F over the
/// middle half of the slide (and the steady depth of a load-controlled indenter); a
/// general scene's tool loads of the last row and the peak normal load per tool (and the
/// final depth of a load-controlled tool). `file` names the summary in the error when
/// there is none.
pub fn quantities(summary: &serde_json::Value, file: &str) -> Result<Vec<Quantity>, ConvergeError> {
    let q = |key: String, name: String, unit: &str| Quantity {
        key,
        name,
        unit: unit.into(),
        ripple_key: None,
    };
    let rippled = |key: &str, name: &str, unit: &str, ripple: &str| Quantity {
        ripple_key: Some(ripple.into()),
        ..q(key.into(), name.into(), unit)
    };
    let mut out = Vec::new();
    if summary.get("normal_load_mean_N").is_some() {
        out.push(rippled("normal_load_mean_N", "L", "N", "normal_load_std_N"));
        out.push(rippled(
            "tangential_force_mean_N",
            "F",
            "N",
            "tangential_force_std_N",
        ));
        if summary.get("steady_depth_m").is_some_and(|v| !v.is_null()) {
            out.push(rippled(
                "steady_depth_m",
                "depth",
                "m",
                "steady_depth_std_m",
            ));
        }
    } else if let Some(tools) = summary.get("tool_loads").and_then(|t| t.as_array()) {
        for (k, t) in tools.iter().enumerate() {
            let base = format!("tool_loads[{k}]");
            out.push(q(
                format!("{base}.final_load_N[0]"),
                format!("tool{k} L last"),
                "N",
            ));
            out.push(q(
                format!("{base}.final_load_N[1]"),
                format!("tool{k} F last"),
                "N",
            ));
            out.push(q(
                format!("{base}.peak_normal_load_N"),
                format!("tool{k} L peak"),
                "N",
            ));
            if t.get("load_control").is_some_and(|v| !v.is_null()) {
                out.push(q(
                    format!("{base}.load_control.final_depth_m"),
                    format!("tool{k} depth last"),
                    "m",
                ));
            }
        }
    }
    if out.is_empty() {
        return Err(ConvergeError::NoQuantity {
            file: file.to_string(),
            why: "the summary has neither the mean loads of a scratch recipe nor any tool loads"
                .into(),
        });
    }
    Ok(out)
}

/// Read a level's summary.json.
pub fn read_summary(dir: &Path) -> Result<serde_json::Value, ConvergeError> {
    let path = dir.join("summary.json");
    let file = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|e| ConvergeError::Summary {
        file: file.clone(),
        why: format!("cannot read: {e}"),
    })?;
    serde_json::from_str(&text).map_err(|e| ConvergeError::Summary {
        file,
        why: format!("not JSON: {e}"),
    })
}

/// True when `dir` holds a finished run of the case whose effective text is `text`
/// (its case.toml is that text and its summary.json says finished, without an error): a
/// study run again reuses such a level instead of running it again.
pub fn finished_run(dir: &Path, text: &str) -> bool {
    let same_case = std::fs::read_to_string(dir.join("case.toml")).is_ok_and(|t| t == text);
    same_case
        && read_summary(dir).is_ok_and(|s| {
            s.get("finished").and_then(|f| f.as_bool()) == Some(true)
                && s.get("error").is_none_or(|e| e.is_null())
        })
}

/// One level's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelResult {
    /// 1 for the coarsest.
    pub level: usize,
    /// The spacings of the case multiplied by this.
    pub factor: f64,
    /// The first resolution key's value (m).
    pub spacing_m: f64,
    pub particles: u64,
    /// The level's output folder.
    pub dir: PathBuf,
    /// The `fvpm run` command of this level.
    pub command: String,
    /// One value per quantity, in the order of [`Report::quantities`].
    pub values: Vec<f64>,
}

/// One quantity over the levels and its estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuantityResult {
    #[serde(flatten)]
    pub quantity: Quantity,
    /// Coarsest first.
    pub values: Vec<f64>,
    /// The observed order of each level with the two coarser ones.
    pub orders: Vec<Option<f64>>,
    pub estimate: Estimate,
}

/// The results of a study: converge.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub case: String,
    pub title: String,
    pub ratio: f64,
    pub safety_factor: f64,
    /// Always "finest": the case's own resolution is the finest level.
    pub case_resolution_is: &'static str,
    /// The resolution keys and their values in the case (the finest level).
    pub spacing_keys: Vec<SpacingKey>,
    pub levels: Vec<LevelResult>,
    pub quantities: Vec<QuantityResult>,
}

/// A word for the shell: quoted when it holds anything but plain characters.
fn shell_word(s: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "-_./=+:,@[]".contains(c);
    if !s.is_empty() && s.chars().all(plain) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// `fvpm run CASE --set … --out DIR`.
pub fn run_command(case: &str, overrides: &[String], out: &Path) -> String {
    let mut words = vec!["fvpm".to_string(), "run".into(), shell_word(case)];
    for s in overrides {
        words.push("--set".into());
        words.push(shell_word(s));
    }
    words.push("--out".into());
    words.push(shell_word(&out.display().to_string()));
    words.join(" ")
}

impl Report {
    /// The numbers converge.png draws.
    #[cfg(feature = "plots")]
    pub fn chart(&self) -> crate::run::plot::ConvergeChart {
        use crate::run::plot::{ConvergeChart, ConvergeSeries};
        ConvergeChart {
            title: self.title.clone(),
            ratio: self.ratio,
            safety_factor: self.safety_factor,
            spacings_m: self.levels.iter().map(|l| l.spacing_m).collect(),
            quantities: self
                .quantities
                .iter()
                .map(|q| ConvergeSeries {
                    name: q.quantity.name.clone(),
                    unit: q.quantity.unit.clone(),
                    values: q.values.clone(),
                    finest: q.estimate.finest,
                    band: q.estimate.band,
                    relative_band: q.estimate.relative_band,
                    extrapolated: q.estimate.extrapolated,
                    order: q.estimate.order,
                    asymptotic: q.estimate.asymptotic,
                })
                .collect(),
        }
    }

    /// The report of `plan`'s levels run into `dirs` (one per level, coarsest first), from
    /// their summary.json; `case` is the case file as given.
    pub fn new(case: &str, plan: &Plan, dirs: &[PathBuf]) -> Result<Self, ConvergeError> {
        let summaries = dirs
            .iter()
            .map(|d| read_summary(d))
            .collect::<Result<Vec<_>, _>>()?;
        Self::of_summaries(case, plan, dirs, &summaries)
    }

    /// As [`Report::new`], from the summaries in memory.
    pub fn of_summaries(
        case: &str,
        plan: &Plan,
        dirs: &[PathBuf],
        summaries: &[serde_json::Value],
    ) -> Result<Self, ConvergeError> {
        let n = plan.levels.len();
        if dirs.len() != n || summaries.len() != n {
            return Err(ConvergeError::Summary {
                file: case.to_string(),
                why: format!(
                    "{n} levels but {} folders and {} summaries",
                    dirs.len(),
                    summaries.len()
                ),
            });
        }
        let name = |k: usize| dirs[k].join("summary.json").display().to_string();
        let finest = n - 1;
        let quantities = quantities(&summaries[finest], &name(finest))?;
        let mut levels = Vec::with_capacity(n);
        for (k, level) in plan.levels.iter().enumerate() {
            let s = &summaries[k];
            let missing = |key: &str| ConvergeError::Summary {
                file: name(k),
                why: format!("no number at `{key}`"),
            };
            let values = quantities
                .iter()
                .map(|q| match lookup(s, &q.key) {
                    Some(serde_json::Value::Number(x)) => x.as_f64().ok_or_else(|| missing(&q.key)),
                    // serde_json writes NaN (e.g. an empty averaging window) as null
                    Some(serde_json::Value::Null) => Ok(f64::NAN),
                    _ => Err(missing(&q.key)),
                })
                .collect::<Result<Vec<f64>, _>>()?;
            let particles = s
                .get("particles")
                .and_then(|p| p.as_u64())
                .ok_or_else(|| missing("particles"))?;
            levels.push(LevelResult {
                level: level.index,
                factor: level.factor,
                spacing_m: level.spacing,
                particles,
                dir: dirs[k].clone(),
                command: run_command(case, &level.overrides, &dirs[k]),
                values,
            });
        }
        let quantities = quantities
            .into_iter()
            .enumerate()
            .map(|(j, quantity)| {
                let values: Vec<f64> = levels.iter().map(|l| l.values[j]).collect();
                let mut estimate = richardson(&values, plan.ratio)?;
                let ripple = quantity
                    .ripple_key
                    .as_deref()
                    .and_then(|k| lookup(&summaries[finest], k))
                    .and_then(|v| v.as_f64());
                if let Some(flag) = ripple_flag(&values, ripple) {
                    estimate.flags.push(flag);
                }
                Ok(QuantityResult {
                    quantity,
                    orders: running_orders(&values, plan.ratio),
                    estimate,
                    values,
                })
            })
            .collect::<Result<Vec<_>, ConvergeError>>()?;
        let mut title = summaries[finest]
            .get("title")
            .and_then(|t| t.as_str())
            .unwrap_or("")
            .to_string();
        // a scratch's depth as run (the title's text may name another when --set moved it)
        if let Some(d) = summaries[finest].get("depth_m").and_then(|v| v.as_f64()) {
            title = format!("{title} (depth {:.1} µm)", 1e6 * d);
        }
        Ok(Report {
            case: case.to_string(),
            title,
            ratio: plan.ratio,
            safety_factor: SAFETY_FACTOR,
            case_resolution_is: "finest",
            spacing_keys: plan.keys.clone(),
            levels,
            quantities,
        })
    }

    /// The table of the study, as printed by `fvpm converge`: one row per level (spacing,
    /// particles, each quantity, its observed order), then each quantity's estimate.
    pub fn table(&self) -> String {
        let num = |v: f64, unit: &str| match unit {
            "m" => format!("{:.3}", v * 1e6),
            _ => format!("{v:.4}"),
        };
        let unit_of = |unit: &str| {
            if unit == "m" {
                "µm".to_string()
            } else {
                unit.to_string()
            }
        };
        let fmt = |v: f64, unit: &str| format!("{} {}", num(v, unit), unit_of(unit));
        let mut head = format!(
            "{:>5}  {:>8}  {:>12}  {:>10}",
            "level", "factor", "Δx (µm)", "particles"
        );
        for q in &self.quantities {
            head += &format!("  {:>14}  {:>6}", q.quantity.name, "p");
        }
        let mut out = head + "\n";
        for (k, l) in self.levels.iter().enumerate() {
            let mut row = format!(
                "{:>5}  {:>8.4}  {:>12.4}  {:>10}",
                l.level,
                l.factor,
                l.spacing_m * 1e6,
                l.particles
            );
            for q in &self.quantities {
                let p = q.orders[k].map_or("–".to_string(), |p| format!("{p:.2}"));
                row += &format!("  {:>14}  {:>6}", fmt(q.values[k], &q.quantity.unit), p);
            }
            out += &row;
            out.push('\n');
        }
        for q in &self.quantities {
            let e = &q.estimate;
            let name = &q.quantity.name;
            let unit = &q.quantity.unit;
            let line = match (e.order, e.extrapolated) {
                (Some(p), Some(f)) => format!(
                    "{name}: observed order {p:.2}, Richardson estimate {}, band {} ± {} (GCI {:.1} %)",
                    fmt(f, unit),
                    num(e.finest, unit),
                    fmt(e.band, unit),
                    100.0 * e.relative_band
                ),
                _ => format!(
                    "{name}: no estimate, band {} ± {} ({:.1} %)",
                    num(e.finest, unit),
                    fmt(e.band, unit),
                    100.0 * e.relative_band
                ),
            };
            out += &line;
            out.push('\n');
            for f in &e.flags {
                out += &format!("  {name}: {f}\n");
            }
        }
        out
    }

    /// Write converge.json and (with the `plots` feature) converge.png into `dir`; returns
    /// the paths written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ConvergeError> {
        let write = |name: &str, bytes: &[u8]| {
            let path = dir.join(name);
            crate::io::write_atomic(&path, bytes).map_err(|source| ConvergeError::Write {
                file: path.display().to_string(),
                source,
            })?;
            Ok::<PathBuf, ConvergeError>(path)
        };
        std::fs::create_dir_all(dir).map_err(|source| ConvergeError::Write {
            file: dir.display().to_string(),
            source,
        })?;
        let json = serde_json::to_string_pretty(self).map_err(|e| ConvergeError::Write {
            file: dir.join(JSON_NAME).display().to_string(),
            source: std::io::Error::other(e),
        })?;
        #[allow(unused_mut)]
        let mut files = vec![write(JSON_NAME, json.as_bytes())?];
        #[cfg(feature = "plots")]
        files.push(write(
            PICTURE_NAME,
            &crate::run::plot::converge_png(&self.chart())?,
        )?);
        Ok(files)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300)
    }

    /// f = f∞ + C Δx^p on levels of ratio r (coarsest first).
    fn sequence(f_inf: f64, c: f64, p: f64, dx: f64, n: usize, r: f64) -> Vec<f64> {
        levels(dx, n, r)
            .unwrap()
            .into_iter()
            .map(|h| f_inf + c * h.powf(p))
            .collect()
    }

    #[test]
    fn levels_coarsen_from_the_case_resolution() {
        let h = levels(10e-6, 4, 2.0).unwrap();
        assert_eq!(h, vec![80e-6, 40e-6, 20e-6, 10e-6]);
        let f = level_factors(3, SQRT_2).unwrap();
        assert_eq!(f[2], 1.0);
        assert!(close(f[0], 2.0, 1e-15) && close(f[1], SQRT_2, 1e-15));
        assert!(matches!(
            levels(1.0, 2, 2.0),
            Err(ConvergeError::TooFewLevels(2))
        ));
        for r in [1.0, 0.5, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                level_factors(3, r),
                Err(ConvergeError::BadRatio(_))
            ));
        }
    }

    #[test]
    fn analytic_sequences_give_back_their_order_and_limit() {
        for &(p, r, c) in &[
            (1.0, SQRT_2, 3.0e4),
            (2.0, SQRT_2, -5.0e9),
            (1.5, 2.0, 7.0e6),
            (0.8, 1.5, 2.0e3),
            (3.0, 2.0, 1.0e14),
        ] {
            let f = sequence(12.5, c, p, 20e-6, 3, r);
            let e = richardson(&f, r).unwrap();
            assert_eq!(e.behaviour, Behaviour::Monotone, "p {p} r {r}");
            assert!(e.asymptotic && e.flags.is_empty(), "{e:?}");
            assert!(close(e.order.unwrap(), p, 1e-9), "p {p}: {e:?}");
            assert!(close(e.extrapolated.unwrap(), 12.5, 1e-9), "p {p}: {e:?}");
            // U = Fs |f3 − f∞|: the band holds the limit with the margin of Fs
            let err = (f[2] - 12.5).abs();
            assert!(close(e.band, SAFETY_FACTOR * err, 1e-6), "{e:?}");
            assert!(close(e.relative_band, e.band / f[2].abs(), 1e-12));
            assert!((e.finest - 12.5).abs() < e.band);
        }
    }

    #[test]
    fn more_levels_use_the_three_finest() {
        // the coarsest level is off the power law: only the three finest count
        let mut f = sequence(-4.0, 2.0e5, 1.0, 10e-6, 5, SQRT_2);
        f[0] += 100.0;
        let e = richardson(&f, SQRT_2).unwrap();
        assert!(close(e.order.unwrap(), 1.0, 1e-9) && close(e.extrapolated.unwrap(), -4.0, 1e-9));
        let orders = running_orders(&f, SQRT_2);
        assert_eq!(orders.len(), 5);
        assert!(orders[0].is_none() && orders[1].is_none());
        assert!(orders[3].is_some_and(|p| close(p, 1.0, 1e-9)));
        assert!(orders[4].is_some_and(|p| close(p, 1.0, 1e-9)));
    }

    #[test]
    fn oscillating_and_diverging_levels_are_not_in_the_asymptotic_range() {
        let f = [10.0, 9.0, 9.6];
        let e = richardson(&f, SQRT_2).unwrap();
        assert_eq!(e.behaviour, Behaviour::Oscillatory);
        assert!(!e.asymptotic && e.order.is_none() && e.extrapolated.is_none());
        assert!(close(e.band, SAFETY_FACTOR * 1.0, 1e-12), "{e:?}");
        assert_eq!(e.finest, 9.6);
        assert!(
            e.flags[0].contains("not in the asymptotic range"),
            "{:?}",
            e.flags
        );
        // differences that grow, and differences that stay equal (p = 0)
        for f in [[10.0, 9.9, 9.5], [10.0, 9.0, 8.0]] {
            let e = richardson(&f, 2.0).unwrap();
            assert_eq!(e.behaviour, Behaviour::Divergent, "{f:?}");
            assert!(e.order.is_none() && close(e.band, SAFETY_FACTOR * (f[0] - f[2]), 1e-12));
        }
        let e = richardson(&[3.0, 2.0, 2.0], 2.0).unwrap();
        assert_eq!(e.behaviour, Behaviour::Flat);
        assert!(close(e.band, 1.25, 1e-12));
        let e = richardson(&[2.0, 2.0, 2.0], 2.0).unwrap();
        assert_eq!((e.behaviour, e.band), (Behaviour::Flat, 0.0));
        let e = richardson(&[1.0, f64::NAN, 2.0], 2.0).unwrap();
        assert_eq!(e.behaviour, Behaviour::NotFinite);
        assert!(e.band.is_nan());
    }

    #[test]
    fn an_order_out_of_range_is_flagged_not_clamped() {
        for p in [0.3, 5.0] {
            let f = sequence(1.0, 1.0, p, 0.1, 3, 2.0);
            let e = richardson(&f, 2.0).unwrap();
            assert!(close(e.order.unwrap(), p, 1e-9), "{e:?}");
            assert!(close(e.extrapolated.unwrap(), 1.0, 1e-9));
            assert_eq!(e.flags.len(), 1);
            assert!(e.flags[0].contains("outside [0.5, 4]"), "{:?}", e.flags);
        }
    }

    #[test]
    fn differences_below_the_ripple_are_flagged() {
        assert!(ripple_flag(&[10.0, 11.0, 11.5], Some(0.6)).is_some());
        assert!(ripple_flag(&[10.0, 11.0, 11.5], Some(0.4)).is_none());
        assert!(ripple_flag(&[10.0, 11.0, 11.5], None).is_none());
        assert!(ripple_flag(&[10.0, 11.0, 11.5], Some(f64::NAN)).is_none());
        assert!(ripple_flag(&[1.0], Some(1.0)).is_none());
    }

    #[test]
    fn lookup_follows_keys_and_indices() {
        let v: serde_json::Value = serde_json::from_str(
            r#"{"a": 1.5, "tool_loads": [{"final_load_N": [1, 2, 3]}, {"peak_normal_load_N": 7}]}"#,
        )
        .unwrap();
        assert_eq!(lookup(&v, "a").and_then(|x| x.as_f64()), Some(1.5));
        assert_eq!(
            lookup(&v, "tool_loads[0].final_load_N[1]").and_then(|x| x.as_f64()),
            Some(2.0)
        );
        assert_eq!(
            lookup(&v, "tool_loads[1].peak_normal_load_N").and_then(|x| x.as_f64()),
            Some(7.0)
        );
        assert!(lookup(&v, "tool_loads[2].peak_normal_load_N").is_none());
        assert!(lookup(&v, "b").is_none());
        let q = quantities(&v, "s.json").unwrap();
        assert_eq!(q.len(), 6);
        let none: serde_json::Value = serde_json::from_str(r#"{"tool_loads": []}"#).unwrap();
        assert!(matches!(
            quantities(&none, "s.json"),
            Err(ConvergeError::NoQuantity { .. })
        ));
    }

    #[test]
    fn a_scratch_recipe_refines_its_finest_spacing_and_names_a_level_it_cannot_make() {
        let text = "[specimen]\nhalf = true\n[indenter]\ndepth = 60e-6\n";
        // the file leaves finest_spacing out: the depth rule's value is the finest level
        let (rule, _) = crate::scene::case::depth_rule(200e-6, 60e-6);
        let p = plan(text, "t.toml", &[], 3, SQRT_2).unwrap();
        assert_eq!(p.keys[0].key, "specimen.finest_spacing");
        assert_eq!(p.keys[0].value, rule);
        for (l, f) in p.levels.iter().zip(level_factors(3, SQRT_2).unwrap()) {
            let ParsedCase::Scratch(c, _) = &l.case else {
                panic!("a scratch recipe")
            };
            assert!(close(c.specimen.finest_spacing, rule * f, 1e-15));
            assert!(close(l.spacing, rule * f, 1e-15));
            // the refined core is a physical size: the same at every level
            assert!(close(
                c.specimen.refined_radius,
                crate::scene::case::REFINED_CORE_PER_CONTACT_RADIUS
                    * crate::scene::case::contact_radius(200e-6, 60e-6),
                1e-12
            ));
        }
        // a spacing the user gives is the finest, and the levels' own replace it
        let user = vec![
            "specimen.finest_spacing=20e-6".to_string(),
            "indenter.friction=0.1".into(),
        ];
        let p = plan(text, "t.toml", &user, 3, 2.0).unwrap();
        assert_eq!(p.keys[0].value, 20e-6);
        assert_eq!(
            p.levels[0].overrides,
            ["indenter.friction=0.1", "specimen.finest_spacing=8e-5"]
        );
        // 4 levels of ratio 2: 8 Δx no longer fits 3 spacings in the refined core
        let e = plan(text, "t.toml", &[], 4, 2.0).unwrap_err();
        assert!(matches!(e, ConvergeError::Level { level: 1, .. }), "{e}");
        assert!(e.to_string().contains("refined_radius"), "{e}");
    }

    #[test]
    fn a_general_scene_refines_every_body() {
        let text = r#"
scene = "general"
end_time = 1e-7
[[body]]
spacing = 10e-6
[body.box]
lo = [0.0, 0.0, 0.0]
hi = [80e-6, 80e-6, 80e-6]
[[body]]
spacing = 20e-6
[body.box]
lo = [0.0, 0.0, 1e-4]
hi = [160e-6, 160e-6, 260e-6]
[[tool]]
sphere = { radius = 20e-6 }
path = [[0.0, 80e-6, 80e-6, 300e-6], [1e-7, 80e-6, 80e-6, 290e-6]]
"#;
        let p = plan(text, "g.toml", &[], 3, 2.0).unwrap();
        assert_eq!(
            p.keys.iter().map(|k| k.key.as_str()).collect::<Vec<_>>(),
            ["body[0].spacing", "body[1].spacing"]
        );
        let ParsedCase::General(g, _) = &p.levels[0].case else {
            panic!("a general scene")
        };
        assert!(close(g.bodies[0].spacing.unwrap(), 40e-6, 1e-12));
        assert!(close(g.bodies[1].spacing.unwrap(), 80e-6, 1e-12));
        assert!(p.levels[0]
            .overrides
            .iter()
            .any(|s| s.starts_with("body[1].spacing=")));
        // no tool, no load to study: said before anything runs
        let bare = &text[..text.find("[[tool]]").unwrap()];
        let e = plan(bare, "g.toml", &[], 3, 2.0).unwrap_err();
        assert!(matches!(e, ConvergeError::NoQuantity { .. }), "{e}");
    }
}
