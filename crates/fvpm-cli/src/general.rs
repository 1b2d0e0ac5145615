//! `fvpm check` and `fvpm run` for general scenes (`scene = "general"`): the same exit
//! codes and progress output as the scratch runner; the physics is `fvpm_core::general_run`.

use std::time::Instant;

use anyhow::{Context, Result};
use fvpm_core::general::LoadedGeneral;
use fvpm_core::general_run::{GeneralError, GeneralOutputs, GeneralRun};

use crate::{
    drive, print_cost, print_snapshots, print_steps, probe, Common, Outputs, EXIT_BAD_INPUT,
};
use std::path::PathBuf;

fn build(loaded: &LoadedGeneral) -> std::result::Result<GeneralRun, i32> {
    let file = loaded.file.display().to_string();
    GeneralRun::new(&loaded.case, &file).map_err(|e: GeneralError| {
        eprintln!("fvpm: {e}");
        EXIT_BAD_INPUT
    })
}

/// Validate, build and probe a general case; print what it implies.
pub(crate) fn check(loaded: &LoadedGeneral) -> Result<i32> {
    let probed = match probe(|| build(loaded)) {
        Ok(p) => p,
        Err(code) => return Ok(code),
    };
    let run = &probed.run;
    println!("case            {} (general scene)", loaded.file.display());
    println!(
        "particles       {} ({} fixed, {} with held velocity components)",
        run.sim.particles.len(),
        run.fixed_count,
        run.prescribed_count
    );
    for (k, b) in run.bodies.iter().enumerate() {
        let name = if b.name.is_empty() {
            String::new()
        } else {
            format!(" ({})", b.name)
        };
        println!(
            "body[{k}]         {} particles, spacing {:.4e} m{name}",
            b.range.len(),
            b.spacing
        );
    }
    println!(
        "tools           {}, symmetry planes {}",
        run.sim.tools.len(),
        run.sim.planes.len()
    );
    let est_steps = print_steps(run, probed.dt);
    print_snapshots(run, run.case.output.snapshot_interval);
    print_cost(probed.setup_s, probed.per_step, est_steps);
    Ok(0)
}

/// Run a general case to its end time and write its outputs.
pub(crate) fn run(loaded: &LoadedGeneral, common: &Common) -> Result<i32> {
    let t0 = Instant::now();
    let run = match build(loaded) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let dir = loaded.output_dir(common.out.as_deref());
    let outputs = GeneralOutputs::start(&dir, &run, &loaded.text)
        .with_context(|| format!("writing the first outputs into {}", dir.display()))?;
    drive(run, outputs, common, t0)
}

impl Outputs<GeneralRun> for GeneralOutputs {
    fn dir(&self) -> PathBuf {
        self.dir.clone()
    }
    fn after_step(&mut self, run: &GeneralRun, _wall: f64) -> std::io::Result<()> {
        GeneralOutputs::after_step(self, run)
    }
    fn finish(
        &mut self,
        run: &GeneralRun,
        wall: f64,
        failure: Option<String>,
    ) -> std::io::Result<String> {
        let summary = GeneralOutputs::finish(self, run, wall, failure)?;
        let r = &summary.final_record;
        Ok(format!(
            "{} steps, kinetic {:.4e} J, elastic {:.4e} J, plastic work {:.4e} J, energy balance error {:.2e}, {} deleted",
            summary.steps, r.kinetic_j, r.elastic_j, r.plastic_work_j, r.balance_error, r.deleted
        ))
    }
}
