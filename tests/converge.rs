//! `fvpm converge` end to end on a tiny scratch (three levels of a coarse, short slide):
//! converge.json holds three levels of falling spacing and rising particle count, each
//! level's case is the user's case with its spacing scaled (and the `--set` items the
//! user gave), the table's numbers are those of each level's own summary.json, the
//! estimate is the Richardson formula on them, and converge.png is drawn; bad levels and
//! a case without a load are refused before anything runs.

use std::path::{Path, PathBuf};

use fvpm_core::converge::{self, Behaviour};

fn case_file() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../cases/scratch.toml"
    ))
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("converge")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The tiny scratch: a 40 µm finest spacing (the levels: 80, 56.6, 40 µm), a 250 µm core,
/// a 0.15 mm slide.
fn tiny() -> Vec<String> {
    [
        "specimen.finest_spacing=40e-6",
        "specimen.refined_radius=250e-6",
        "specimen.total_radius=0.45e-3",
        "specimen.scratch_length=0.45e-3",
        "indenter.start_x=0.15e-3",
        "indenter.slide_distance=0.15e-3",
        "indenter.depth=30e-6",
        "output.force_interval=0",
    ]
    .map(String::from)
    .to_vec()
}

fn args(sub: &str, sets: &[String], extra: &[&str]) -> Vec<String> {
    let mut a = vec![
        "fvpm".to_string(),
        sub.into(),
        case_file().display().to_string(),
    ];
    for s in sets {
        a.push("--set".into());
        a.push(s.clone());
    }
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

#[test]
fn three_levels_of_a_tiny_scratch_report_their_own_numbers() {
    let out = fresh_dir("tiny");
    let mut a = args("converge", &tiny(), &["--quiet", "--out"]);
    a.push(out.display().to_string());
    let code = fvpm_cli::main_with_args(&a);
    assert_eq!(code, 0, "fvpm {a:?}");
    let report = json(&out.join("converge.json"));
    let levels = report["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 3);
    assert_eq!(report["case_resolution_is"], "finest");
    let r = report["ratio"].as_f64().unwrap();
    assert!((r - std::f64::consts::SQRT_2).abs() < 1e-15);
    let quantities = report["quantities"].as_array().unwrap();
    let names: Vec<&str> = quantities
        .iter()
        .map(|q| q["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["L", "F"]);
    let mut last: Option<(f64, u64)> = None;
    for (k, l) in levels.iter().enumerate() {
        let dx = l["spacing_m"].as_f64().unwrap();
        let want = 40e-6 * r.powi(2 - k as i32);
        assert!(
            (dx / want - 1.0).abs() < 1e-12,
            "level {k}: Δx {dx:e}, want {want:e}"
        );
        let dir = PathBuf::from(l["dir"].as_str().unwrap());
        assert_eq!(dir, out.join(format!("level_{}", k + 1)));
        // the level's run: its own summary.json and the case it ran
        let s = json(&dir.join("summary.json"));
        assert_eq!(s["finished"], true);
        assert_eq!(s["finest_spacing_m"].as_f64().unwrap(), dx, "level {k}");
        let (c, _) = fvpm_core::case::parse(
            &std::fs::read_to_string(dir.join("case.toml")).unwrap(),
            "case.toml",
            &[],
        )
        .unwrap();
        assert_eq!(c.specimen.finest_spacing, dx);
        assert_eq!(c.specimen.refined_radius, 250e-6, "a physical size: kept");
        assert_eq!(c.indenter.slide_distance, 0.15e-3, "the user's --set");
        let particles = l["particles"].as_u64().unwrap();
        assert_eq!(particles, s["particles"].as_u64().unwrap());
        if let Some((dx0, n0)) = last {
            assert!(dx < dx0, "level {k}: spacing {dx:e} after {dx0:e}");
            assert!(
                particles > n0,
                "level {k}: {particles} particles after {n0}"
            );
        }
        last = Some((dx, particles));
        // the numbers are the level's summary's
        let values = l["values"].as_array().unwrap();
        for (j, key) in ["normal_load_mean_N", "tangential_force_mean_N"]
            .iter()
            .enumerate()
        {
            let v = s[key].as_f64().unwrap();
            assert!(v > 0.0, "level {k}: {key} = {v}");
            assert_eq!(values[j].as_f64().unwrap(), v, "level {k} {key}");
            assert_eq!(quantities[j]["values"][k].as_f64().unwrap(), v);
        }
        // the command of the level names its spacing and folder
        let cmd = l["command"].as_str().unwrap();
        assert!(cmd.starts_with("fvpm run "), "{cmd}");
        assert!(
            cmd.contains(&format!("specimen.finest_spacing={dx:e}")),
            "{cmd}"
        );
        assert!(cmd.contains("indenter.slide_distance=0.15e-3"), "{cmd}");
        assert!(cmd.ends_with(&format!("--out {}", dir.display())), "{cmd}");
    }
    // the estimate is Richardson's on those values
    for q in quantities {
        let values: Vec<f64> = q["values"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want = converge::richardson(&values, r).unwrap();
        let e = &q["estimate"];
        assert_eq!(e["finest"].as_f64().unwrap(), values[2]);
        assert_eq!(e["asymptotic"].as_bool().unwrap(), want.asymptotic);
        assert_eq!(e["order"].as_f64(), want.order);
        assert_eq!(e["extrapolated"].as_f64(), want.extrapolated);
        assert_eq!(e["band"].as_f64().unwrap(), want.band);
        if want.behaviour != Behaviour::Monotone {
            assert!(e["flags"][0]
                .as_str()
                .unwrap()
                .contains("not in the asymptotic range"));
        }
    }
    let png = std::fs::read(out.join("converge.png")).unwrap();
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
    // run again: the finished levels of the same case are reused, not run again
    let stamp = |k: usize| {
        std::fs::metadata(out.join(format!("level_{k}/summary.json")))
            .and_then(|m| m.modified())
            .unwrap()
    };
    let before: Vec<_> = (1..=3).map(stamp).collect();
    assert_eq!(fvpm_cli::main_with_args(&a), 0);
    assert_eq!((1..=3).map(stamp).collect::<Vec<_>>(), before);
    assert_eq!(json(&out.join("converge.json")), report);
    // a changed case is run again
    let mut b = a.clone();
    b.extend(["--set".to_string(), "indenter.friction=0.1".into()]);
    let _ = std::fs::remove_file(out.join("converge.json"));
    assert_eq!(fvpm_cli::main_with_args(&b), 0);
    assert!(
        stamp(1) > before[0],
        "level 1 of another case was not run again"
    );
    let again = json(&out.join("converge.json"));
    assert_ne!(
        again["quantities"][1]["values"],
        report["quantities"][1]["values"]
    );
}

#[test]
fn bad_levels_and_impossible_levels_are_refused_before_anything_runs() {
    for (extra, dir) in [
        (vec!["--levels", "2"], "two"),
        (vec!["--ratio", "1"], "ratio"),
        // ×4 at the coarsest level: 160 µm no longer fits 3 spacings in the 250 µm core
        (
            vec![
                "--levels",
                "3",
                "--ratio",
                "2",
                "--set",
                "specimen.finest_spacing=40e-6",
            ],
            "core",
        ),
    ] {
        let out = fresh_dir(dir);
        let mut a = args(
            "converge",
            &["specimen.refined_radius=250e-6".to_string()],
            &extra,
        );
        a.extend([
            "--quiet".to_string(),
            "--out".into(),
            out.display().to_string(),
        ]);
        assert_eq!(
            fvpm_cli::main_with_args(&a),
            fvpm_cli::EXIT_BAD_INPUT,
            "{a:?}"
        );
        assert!(!out.exists(), "{a:?} wrote {}", out.display());
    }
}
