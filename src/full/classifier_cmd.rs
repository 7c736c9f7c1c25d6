//! `aquabot classifier collect` and `aquabot classifier train`.

use std::path::Path;
use std::process::ExitCode;

use super::{EXIT_BAD_INPUT, EXIT_FAILED};

pub fn collect(task: &Path, episodes: usize, frames: usize, seed: u64, out: &Path) -> ExitCode {
    let task = match aquabot_spec::load_task(task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let robots = match super::default_robots(&aquabot_robot::RobotRequest::default()) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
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
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

pub fn train(data: &Path, epochs: usize, seed: i64, out: &Path) -> ExitCode {
    if !data.is_dir() {
        eprintln!("error: {}: not a folder (an image folder from `aquabot classifier collect`)", data.display());
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Err(e) = std::fs::create_dir_all(dir) {
            eprintln!("error: cannot create {}: {e}", dir.display());
            return ExitCode::from(EXIT_FAILED);
        }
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
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}
