//! `aquabot bench sim`: real-time factors of the simulator on one core.

use std::time::Instant;

use aquabot_robot::{CameraId, Command, RobotRequest};
use aquabot_spec::task::Scene;

use crate::BenchError;

/// Real-time factors: simulated seconds per wall-clock second.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SimBench {
    pub physics_rtf: f64,
    pub cameras_default_rtf: f64,
    pub cameras_224_rtf: f64,
    pub default_resolution: usize,
    pub sim_seconds: f64,
}

/// A busy, repeatable command pattern: weaving surge/sway/yaw with gripper cycles.
fn pattern(t: f64) -> Command {
    let mut c = Command::IDLE;
    c.action[0] = 0.6 * (0.5 * t).sin();
    c.action[1] = 0.3 * (0.7 * t).cos();
    c.action[2] = 0.2 * (0.3 * t).sin();
    c.action[5] = 0.4 * (0.4 * t).sin();
    if (t * 0.5).sin() > 0.0 {
        c.action[7] = 1.0;
    } else {
        c.action[6] = 1.0;
    }
    c
}

fn run(scene: &Scene, resolution: Option<usize>, cameras: &[CameraId], sim_seconds: f64) -> Result<f64, BenchError> {
    let request = RobotRequest { onboard_resolution: resolution, ..RobotRequest::default() };
    let mut robot = aquabot_backends::for_rig(None, &request)?.build()?;
    robot.stream_cameras(cameras);
    aquabot_robot::reset_scene(robot.as_mut(), scene, 1, None)?;
    let start = Instant::now();
    let steps = (sim_seconds / 0.1).round() as usize;
    for k in 0..steps {
        robot.send(&pattern(k as f64 * 0.1))?;
        robot.advance(0.1)?;
        for &c in cameras {
            std::hint::black_box(robot.frame(c).map(|f| f.rgb[0]));
        }
    }
    Ok(sim_seconds / start.elapsed().as_secs_f64())
}

/// Measures the three real-time factors over `sim_seconds` of simulated time each.
pub fn measure(scene: &Scene, sim_seconds: f64) -> Result<SimBench, BenchError> {
    let res = aquabot_backends::default_onboard_resolution();
    let physics_rtf = run(scene, None, &[], sim_seconds)?;
    let cams = [CameraId::Top, CameraId::Front];
    let cameras_default_rtf = run(scene, None, &cams, sim_seconds)?;
    let cameras_224_rtf = run(scene, Some(224), &cams, sim_seconds)?;
    Ok(SimBench { physics_rtf, cameras_default_rtf, cameras_224_rtf, default_resolution: res, sim_seconds })
}
