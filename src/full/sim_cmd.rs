//! `aquabot sim snapshot` and `aquabot bench sim`.

use std::path::Path;
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

use aquabot_robot::CameraId;

pub fn snapshot(task: &Path, seed: u64, out: &Path, resolution: usize) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    let request = aquabot_robot::RobotRequest { onboard_resolution: Some(resolution), ..Default::default() };
    let mut robot = super::default_robots(&request)?.build().map_err(CliError::failed)?;
    let in_gripper = task.spec.reset.steps.iter().find_map(|s| match s {
        aquabot_spec::task::ResetStep::SceneReset { object_in_gripper } => object_in_gripper.clone(),
        _ => None,
    });
    // The snapshot shows the scene as the policy meets it: objects placed, none held.
    let _ = in_gripper;
    aquabot_robot::reset_scene(robot.as_mut(), &task.spec.scene, seed, None).map_err(CliError::failed)?;
    std::fs::create_dir_all(out).map_err(|e| CliError::failed(format!("cannot create {}: {e}", out.display())))?;
    for cam in CameraId::ALL {
        let Some(frame) = robot.simulation_mut().and_then(|s| s.render_now(cam)) else { continue };
        let path = out.join(format!("{}.png", cam.name()));
        aquabot_perception::write_png(&path, &frame).map_err(CliError::failed)?;
        println!("wrote {} ({}x{})", path.display(), frame.width, frame.height);
    }
    Ok(ExitCode::SUCCESS)
}
