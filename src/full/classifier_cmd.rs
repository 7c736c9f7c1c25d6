//! `aquabot classifier collect` and `aquabot classifier train`.

use std::path::Path;
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

pub fn collect(task: &Path, episodes: usize, frames: usize, seed: u64, out: &Path, rig: Option<&Path>) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    if let Some(path) = rig {
        let rig = aquabot_spec::load_rig(path).map_err(|e| CliError::BadInput(e.to_string()))?;
        aquabot_spec::labelled_frames_on_rig(&rig).map_err(|e| CliError::BadInput(e.to_string()))?;
    }
    let robots = super::rig_robots(rig, &task, aquabot_spec::OnRig::Demonstrations)?;
    let rt = crate::cli::runtime_or_fail()?;
    match rt.block_on(aquabot_engine::workflows::classify::collect_held_frames(
        &task,
        episodes,
        frames,
        seed,
        robots.as_ref(),
        out,
    )) {
        Ok(h) => {
            println!(
                "{} episodes ({} grasped by the expert, the rest placed in the jaws), {} images {:?} -> {}",
                h.episodes,
                h.grasped,
                h.images,
                h.per_class,
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

pub fn train(data: &Path, epochs: usize, seed: i64, out: &Path) -> CliResult {
    if !data.is_dir() {
        return Err(CliError::BadInput(format!(
            "error: {}: not a folder (an image folder from `aquabot classifier collect`)",
            data.display()
        )));
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| CliError::failed(format!("cannot create {}: {e}", dir.display())))?;
    }
    match aquabot_bc::classifier::train(data, epochs, seed, out) {
        Ok(r) => {
            for (i, a) in r.validation_accuracy.iter().enumerate() {
                println!("epoch {:2}  held-out accuracy {:.3}", i + 1, a);
            }
            let best = r.validation_accuracy.iter().cloned().fold(0.0, f64::max);
            println!(
                "{} images ({} train, {} held out by episode), classes {:?}, best held-out accuracy {:.3}, {:.1} s -> {}",
                r.images,
                r.train_images,
                r.validation_images,
                r.classes,
                best,
                r.seconds,
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        // A folder without the classes to train on is the input's fault.
        Err(e @ aquabot_bc::bc::BcError::Dataset(_)) => Err(CliError::bad(e)),
        Err(e) => Err(CliError::failed(e)),
    }
}
