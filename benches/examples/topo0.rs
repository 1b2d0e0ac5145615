//! Topography profile of the undeformed specimen (a check of the level-set surface).
use fvpm_core::case;
use fvpm_core::run::Run;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let lc = case::load(std::path::Path::new("cases/scratch.toml"), &args).unwrap();
    let run = Run::from_recipe(&lc.case).unwrap();
    let t = fvpm_core::run::outputs::residual_topography(&run).unwrap();
    let prof = t.profile_at(1.1e-3);
    for (y, z) in prof.iter().step_by(4) {
        print!("{:.0}:{:.2} ", y * 1e6, z * 1e6);
    }
    println!(
        "\nlevel {:.3} um surface_z {:.3} um",
        run.scratch.as_ref().unwrap().initial_level * 1e6,
        run.scratch.as_ref().unwrap().window.surface_z * 1e6
    );
}
