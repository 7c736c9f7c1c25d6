//! `aquabot bench engine`: simulated episodes per second with the scripted expert and the top and
//! front cameras streaming at the default resolution.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use aquabot_engine::clock::SimClock;
use aquabot_engine::episode::{run_episode, EpisodePlan};
use aquabot_robot::{CameraId, RobotRequest};

use crate::BenchError;
use aquabot_spec::{Loaded, TaskSpec};
use aquabot_store::TelemetryRow;

#[derive(Clone, Debug, serde::Serialize)]
pub struct EngineBench {
    pub episodes_per_s: f64,
    pub episodes: u32,
    pub successes: u32,
    pub mean_sim_s_per_episode: f64,
    pub resolution: usize,
}

pub async fn measure(task: &Loaded<TaskSpec>, episodes: u32) -> Result<EngineBench, BenchError> {
    let robots = aquabot_backends::for_rig(None, &RobotRequest::default())?;
    let resolution = robots.onboard_resolution();
    let mut robot = robots.build()?;
    let mut clock = SimClock::new();
    let stop = AtomicBool::new(false);
    let mut successes = 0;
    let mut sim_s = 0.0;
    let start = Instant::now();
    for k in 0..episodes {
        let plan = EpisodePlan {
            task: &task.spec,
            task_dir: task.dir(),
            policy_override: None,
            gains: [1.0; 6],
            seed: 10_000 + k as u64,
            telemetry_hz: 10.0,
            record_cameras: vec![CameraId::Top, CameraId::Front],
            jaw_gauge: None,
            operator: None,
        };
        let mut telemetry: Vec<TelemetryRow> = Vec::new();
        let r = run_episode(robot.as_mut(), &mut clock, &plan, &mut telemetry, &stop).await?;
        successes += r.success() as u32;
        sim_s += r.duration_s;
    }
    let wall = start.elapsed().as_secs_f64();
    Ok(EngineBench {
        episodes_per_s: episodes as f64 / wall,
        episodes,
        successes,
        mean_sim_s_per_episode: sim_s / episodes.max(1) as f64,
        resolution,
    })
}
