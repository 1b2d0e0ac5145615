//! The pictures of a run (issue 17): a tiny scratch run writes forces.png, topography.png
//! and profile.png of a sane size, drawn from the same numbers as its CSV files and
//! summary.json (the data path is tested, not the pixels); `[output] plots = false` turns
//! them off; a general run's history draws; a bad file is named.

use std::path::{Path, PathBuf};

use fvpm_core::case;
use fvpm_core::plot::{self, HistoryData, Limits, PlotError, ScratchData, SCRATCH_PICTURES};
use fvpm_core::run::outputs::{residual_topography, write_results};
use fvpm_core::run::summary::profile_x;
use fvpm_core::run::Run;
use fvpm_core::snapshot::Series;
use fvpm_tests::tiny_scratch_overrides;

fn case_text() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/scratch.toml");
    std::fs::read_to_string(path).expect("cases/scratch.toml")
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("plots")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        b.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}: not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |k: usize| u32::from_be_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
    (be(16), be(20))
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-12
}

fn json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_scratch_run_draws_its_pictures_from_the_numbers_of_its_files() {
    let (c, text) = case::parse(
        &case_text(),
        "cases/scratch.toml",
        &tiny_scratch_overrides(),
    )
    .unwrap();
    assert!(c.output.plots, "pictures are on by default");
    let mut run = Run::from_text(&text, "cases/scratch.toml", &[]).unwrap();
    run.run_until(run.end_time()).unwrap();
    let dir = fresh_dir("scratch");
    let s = write_results(&dir, &run, 1.0, None, &mut Series::new(&dir)).unwrap();
    let sc = s.scratch.as_ref().unwrap();

    // the three pictures, of a sane size: the map at least 1000 px wide
    for name in SCRATCH_PICTURES {
        let path = dir.join(name);
        let bytes = std::fs::metadata(&path).unwrap().len();
        assert!((5_000..5_000_000).contains(&bytes), "{name}: {bytes} bytes");
        let (w, h) = png_size(&path);
        assert!(
            (600..=2000).contains(&w) && (300..=1500).contains(&h),
            "{name}: {w}×{h}"
        );
    }
    assert!(png_size(&dir.join("topography.png")).0 >= 1000);

    // drawn from the run: the mean lines are the summary's loads, exactly
    let topo = residual_topography(&run).unwrap();
    let prof = topo.profile_at(profile_x(&run.scratch.as_ref().unwrap().indenter));
    let live = ScratchData::of_run(&run, topo, prof).unwrap();
    let [l, f, lat] = live.mean_lines();
    assert_eq!(l, (sc.normal_load_mean_N, sc.normal_load_std_N));
    assert_eq!(f, (sc.tangential_force_mean_N, sc.tangential_force_std_N));
    assert_eq!(lat.0.to_bits(), sc.lateral_force_mean_N.to_bits());
    assert!(sc.normal_load_mean_N > 0.0);
    let g = live.groove_marks().unwrap().groove(live.level_m);
    assert_eq!(g.depth_m, sc.groove_depth_m);
    assert_eq!(g.width_m, sc.groove_width_m);
    assert_eq!(g.pileup_m, sc.pileup_height_m);

    // read back from the files (`fvpm plot`): the same numbers, to the CSV's 7 digits
    let back = ScratchData::read(&dir).unwrap();
    let v = json(&dir);
    assert_eq!(back.forces.len(), live.forces.len());
    assert_eq!(back.window_s, live.window_s);
    assert_eq!(back.level_m, live.level_m);
    let [bl, bf, _] = back.mean_lines();
    let num = |k: &str| v[k].as_f64().unwrap();
    assert!(close(bl.0, num("normal_load_mean_N"), 1e-6), "{bl:?}");
    assert!(close(bl.1, num("normal_load_std_N"), 1e-4), "{bl:?}");
    assert!(close(bf.0, num("tangential_force_mean_N"), 1e-6), "{bf:?}");
    let window = v["averaging_window_s"].as_array().unwrap();
    let rows_in = back
        .forces
        .iter()
        .filter(|r| r.t_s >= window[0].as_f64().unwrap() && r.t_s <= window[1].as_f64().unwrap())
        .count();
    assert!(rows_in >= 10, "{rows_in} rows in the averaging window");
    let bg = back.groove_marks().unwrap().groove(back.level_m);
    assert!(close(bg.depth_m, num("groove_depth_m"), 1e-5));
    assert!(close(bg.width_m, num("groove_width_m"), 1e-5));
    assert!(close(bg.pileup_m, num("pileup_height_m"), 1e-4));
    assert_eq!(back.topography.nx, live.topography.nx);
    assert_eq!(back.topography.ny, live.topography.ny);

    // redrawn with other limits
    let limits = Limits {
        x_mm: Some([0.0, 0.1]),
        z_um: Some([-20.0, 5.0]),
    };
    let written = plot::redraw(&dir, &limits).unwrap();
    assert_eq!(written.len(), 3);

    // [output] plots = false: the same results without pictures
    run.output.plots = false;
    let off = fresh_dir("off");
    write_results(&off, &run, 1.0, None, &mut Series::new(&off)).unwrap();
    assert!(off.join("forces.csv").is_file() && off.join("summary.json").is_file());
    for name in SCRATCH_PICTURES {
        assert!(!off.join(name).exists(), "{name} with plots = false");
    }

    // a run from before the picture keys of summary.json: the same numbers from case.toml
    let mut old = json(&dir);
    for k in [
        "averaging_window_s",
        "slide_start_s",
        "slide_speed_m_s",
        "reference_level_m",
        "profile_x_m",
    ] {
        old.as_object_mut().unwrap().remove(k).unwrap();
    }
    std::fs::write(dir.join("summary.json"), old.to_string()).unwrap();
    let again = ScratchData::read(&dir).unwrap();
    assert_eq!(again.level_m, live.level_m);
    assert_eq!(again.window_s, live.window_s);
    assert_eq!(again.profile_x_m, live.profile_x_m);

    // a damaged file is named with its line
    std::fs::write(dir.join("profile.csv"), "y_m,z_m\n1e-5\n").unwrap();
    let e = plot::redraw(&dir, &Limits::default()).unwrap_err();
    assert!(e.is_input());
    let msg = e.to_string();
    assert!(
        msg.contains("profile.csv: line 2: 1 fields, the header has 2"),
        "{msg}"
    );
    std::fs::remove_file(dir.join("topography.csv")).unwrap();
    let msg = plot::redraw(&dir, &Limits::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("topography.csv: cannot read"), "{msg}");
}

#[test]
fn the_plots_key_parses_and_a_misspelt_one_is_named() {
    let on = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        case::parse(&case_text(), "cases/scratch.toml", &sets).map(|(c, _)| c.output.plots)
    };
    assert!(on(&[]).unwrap());
    assert!(!on(&["output.plots=false"]).unwrap());
    let e = on(&["output.plot=false"]).unwrap_err().to_string();
    assert!(
        e.contains("unknown field `plot`") && e.contains("plots"),
        "{e}"
    );
    let e = on(&["output.plots=3"]).unwrap_err().to_string();
    assert!(e.contains("plots") || e.contains("bool"), "{e}");
}

#[test]
fn a_history_draws_and_an_empty_folder_is_named() {
    let mut text =
        String::from("t_s,kinetic_J,elastic_J,plastic_work_J,tool0_fx_N,tool0_fy_N,tool0_fz_N\n");
    for k in 0..50 {
        let t = k as f64 * 1e-8;
        text.push_str(&format!(
            "{t:e},{:e},{:e},{:e},0,0,{:e}\n",
            1e-3 * (1.0 - t * 1e6),
            1e-4 * t * 1e6,
            2e-4 * t * 1e6,
            -5.0 * t * 1e6
        ));
    }
    let h = HistoryData::parse("tiny", &text, "history.csv").unwrap();
    let png = plot::history_png(&h, &Limits::default()).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 5_000);
    let e = HistoryData::parse("", "t_s,kinetic_J\n1,2,3\n", "history.csv").unwrap_err();
    assert!(e.to_string().contains("history.csv: line 2"), "{e}");
    let dir = fresh_dir("empty");
    std::fs::create_dir_all(&dir).unwrap();
    let e = plot::redraw(&dir, &Limits::default()).unwrap_err();
    assert!(matches!(e, PlotError::NothingToDraw { .. }), "{e}");
}
