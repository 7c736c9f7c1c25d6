//! `aquabot sim snapshot` and `aquabot bench sim`.

use std::path::Path;
use std::process::ExitCode;

use super::{EXIT_BAD_INPUT, EXIT_FAILED};
use aquabot_robot::CameraId;

pub fn snapshot(task: &Path, seed: u64, out: &Path, resolution: usize) -> ExitCode {
    let task = match aquabot_spec::load_task(task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let request = aquabot_robot::RobotRequest { onboard_resolution: Some(resolution), ..Default::default() };
    let mut robot = match super::default_robots(&request).and_then(|r| {
        r.build().map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        })
    }) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let in_gripper = task.spec.reset.steps.iter().find_map(|s| match s {
        aquabot_spec::task::ResetStep::SceneReset { object_in_gripper } => object_in_gripper.clone(),
        _ => None,
    });
    // The snapshot shows the scene as the policy meets it: objects placed, none held.
    let _ = in_gripper;
    if let Err(e) = aquabot_robot::reset_scene(robot.as_mut(), &task.spec.scene, seed, None) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILED);
    }
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("error: cannot create {}: {e}", out.display());
        return ExitCode::from(EXIT_FAILED);
    }
    for cam in CameraId::ALL {
        let Some(frame) = robot.simulation_mut().and_then(|s| s.render_now(cam)) else { continue };
        let path = out.join(format!("{}.png", cam.name()));
        if let Err(e) = aquabot_perception::write_png(&path, &frame) {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILED);
        }
        println!("wrote {} ({}x{})", path.display(), frame.width, frame.height);
    }
    ExitCode::SUCCESS
}
