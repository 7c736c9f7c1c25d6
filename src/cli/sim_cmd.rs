//! `aquabot sim snapshot` and `aquabot bench sim`.

use std::path::Path;
use std::process::ExitCode;

use super::{EXIT_BAD_INPUT, EXIT_FAILED};
use crate::robot::sim::{SimConfig, SimRobot};
use crate::robot::{CameraId, Robot};

pub fn snapshot(task: &Path, seed: u64, out: &Path, resolution: usize) -> ExitCode {
    let task = match crate::spec::load_task(task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let mut robot = SimRobot::new(SimConfig { onboard_resolution: resolution, ..SimConfig::default() });
    let in_gripper = task.spec.reset.steps.iter().find_map(|s| match s {
        crate::spec::task::ResetStep::SceneReset { object_in_gripper } => object_in_gripper.clone(),
        _ => None,
    });
    // The snapshot shows the scene as the policy meets it: objects placed, none held.
    let _ = in_gripper;
    if let Err(e) = robot.reset_scene(&task.spec.scene, seed, None) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILED);
    }
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("error: cannot create {}: {e}", out.display());
        return ExitCode::from(EXIT_FAILED);
    }
    for cam in CameraId::ALL {
        let Some(frame) = robot.render_now(cam) else { continue };
        let path = out.join(format!("{}.png", cam.name()));
        if let Err(e) = crate::perception::write_png(&path, &frame) {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
        println!("wrote {} ({}x{})", path.display(), frame.width, frame.height);
    }
    ExitCode::SUCCESS
}

pub fn bench(task: &Path, seconds: f64, json: bool) -> ExitCode {
    let task = match crate::spec::load_task(task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    match crate::sim::bench::measure(&task.spec.scene, seconds) {
        Ok(b) => {
            if json {
                println!("{}", serde_json::to_string(&b).unwrap_or_default());
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["measurement", "real-time factor", "target"]);
                t.add_row(["physics only".to_string(), format!("{:.0}x", b.physics_rtf), ">= 2000x".into()]);
                t.add_row([
                    format!("top + front cameras at {0}x{0}, 10 Hz", b.default_resolution),
                    format!("{:.1}x", b.cameras_default_rtf),
                    ">= 50x".into(),
                ]);
                t.add_row([
                    "top + front cameras at 224x224, 10 Hz".to_string(),
                    format!("{:.1}x", b.cameras_224_rtf),
                    ">= 10x".into(),
                ]);
                println!("{t}");
                println!("({} simulated seconds each, one core)", b.sim_seconds);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

pub fn bench_engine(task: &Path, episodes: u32, json: bool) -> ExitCode {
    let task = match crate::spec::load_task(task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    match rt.block_on(crate::engine::bench::measure(&task, episodes)) {
        Ok(b) => {
            if json {
                println!("{}", serde_json::to_string(&b).unwrap_or_default());
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["measurement", "value"]);
                t.add_row(["episodes per second".to_string(), format!("{:.2}", b.episodes_per_s)]);
                t.add_row(["episodes (successes)".to_string(), format!("{} ({})", b.episodes, b.successes)]);
                t.add_row(["simulated seconds per episode".to_string(), format!("{:.1}", b.mean_sim_s_per_episode)]);
                t.add_row(["cameras".to_string(), format!("top + front at {0}x{0}, 10 Hz", b.resolution)]);
                println!("{t}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}
