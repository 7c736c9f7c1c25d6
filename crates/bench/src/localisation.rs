//! `aquabot bench localisation`: the pool-camera pipeline on the simulator's renders of both pool
//! cameras over a trajectory, against ground truth: position RMSE and time per fix on one core.
//!
//! Time is measured twice: wall time, and the thread's own CPU time (Linux's schedstat), which is
//! what a fix costs on one core even on a machine whose other work delays it.

use aquabot_engine::core::control::{Goal, PosePid};
use std::time::Instant;

use aquabot_perception::localise::Localiser;
use aquabot_perception::PerceptionError;
use aquabot_robot::{CameraId, Command, FixQuality, RobotRequest};
use aquabot_spec::task::Scene;

use crate::BenchError;

/// The figures of one run (keys of `--json`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct LocalisationBench {
    /// Position RMSE of the fixes against ground truth, m (all fixes with a position).
    pub rmse_m: f64,
    /// Largest position error, m.
    pub max_error_m: f64,
    /// Mean wall time of one fix from two frames (detection windows around the last fix), ms.
    pub fix_ms: f64,
    /// 95th percentile of the same, ms.
    pub fix_ms_p95: f64,
    /// Mean CPU time of the fixing thread per fix, ms (`null` where the OS does not say).
    pub fix_cpu_ms: Option<f64>,
    /// Mean time of a fix that searches both full images (the first fix, or after losing the
    /// robot), ms.
    pub full_search_fix_ms: f64,
    pub fixes: usize,
    pub good: usize,
    pub degraded: usize,
    pub none: usize,
    pub width: usize,
    pub height: usize,
    /// Seconds of simulated trajectory.
    pub sim_seconds: f64,
}

/// The trajectory: waypoints around the grasping workspace (the middle 1.2 x 1.2 m of the pool,
/// 0.3 to 0.6 m above the floor), flown on ground truth with a slow turn, so the marker is seen
/// at every heading.
const WAYPOINTS_M: [[f64; 3]; 6] =
    [[0.5, 0.0, 0.3], [0.5, 0.5, 0.45], [-0.2, 0.6, 0.6], [-0.6, 0.0, 0.45], [-0.3, -0.6, 0.3], [0.4, -0.5, 0.5]];

/// Flies the trajectory on ground truth with the engine's pose controller (the `navigate` policy's).
fn steer(pid: &mut PosePid, truth: &aquabot_robot::GroundTruth, goal: &[f64; 3], t_s: f64) -> Command {
    let pose = aquabot_robot::PoseEstimate {
        t_s: truth.t_s,
        position_m: truth.position_m,
        rpy_rad: truth.rpy_rad,
        quality: FixQuality::Good,
    };
    let mut cmd = Command::IDLE;
    let yaw_rate = truth.velocity_body[5];
    let goal = Goal { position_m: *goal, yaw_rad: Some(0.2 * t_s), tolerance_m: 0.1, max_cmd: 0.6 };
    cmd.action[..6].copy_from_slice(&pid.command(t_s, &pose, yaw_rate, &goal));
    cmd
}

/// Runs `fixes` fixes, one per 0.1 s of the trajectory, on OpenCV with one thread.
pub fn measure(scene: &Scene, fixes: usize, seed: u64) -> Result<LocalisationBench, BenchError> {
    opencv::core::set_num_threads(1).map_err(PerceptionError::from)?;
    let mut robot = aquabot_backends::for_rig(None, &RobotRequest::default())?.build()?;
    aquabot_robot::reset_scene(robot.as_mut(), scene, seed, None)?;
    let no_sim = || BenchError::Setup("the localisation bench renders the pool cameras: it needs a simulator".into());
    let setup = robot
        .simulation()
        .and_then(|s| s.localiser_setup())
        .ok_or_else(|| BenchError::Setup("the rig has no pool cameras".into()))?;
    let mut tracked = Localiser::from_setup(&setup)?;
    let mut cold = Localiser::from_setup(&setup)?;
    let (mut sq, mut max_err, mut n_pos) = (0.0, 0.0f64, 0usize);
    let (mut times, mut cold_ms) = (Vec::with_capacity(fixes), 0.0);
    let (mut good, mut degraded, mut none) = (0, 0, 0);
    let mut cpu_ns = Some(0u64);
    let (mut width, mut height) = (0, 0);
    let mut waypoint = 0;
    let mut pid = PosePid::new(Default::default());
    for k in 0..fixes {
        let truth = robot.privileged().ok_or_else(|| BenchError::Setup("no ground truth".into()))?;
        let goal = WAYPOINTS_M[waypoint % WAYPOINTS_M.len()];
        let d: f64 = (0..3).map(|i| (goal[i] - truth.position_m[i]).powi(2)).sum::<f64>().sqrt();
        if d < 0.1 {
            waypoint += 1;
            pid.reset();
        }
        robot.send(&steer(&mut pid, &truth, &goal, k as f64 * 0.1))?;
        robot.advance(0.1)?;
        let sim = robot.simulation_mut().ok_or_else(no_sim)?;
        let (Some(left), Some(right)) = (sim.render_now(CameraId::PoolLeft), sim.render_now(CameraId::PoolRight))
        else {
            return Err(BenchError::Setup("the rig has no pool cameras".into()));
        };
        (width, height) = (left.width, left.height);
        let imu = robot.proprioception();
        let truth = robot.privileged().ok_or_else(|| BenchError::Setup("no ground truth".into()))?;
        let (start, cpu_start) = (Instant::now(), thread_cpu_ns());
        let fix = tracked.fix([Some(&left), Some(&right)], &imu)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        cpu_ns = match (cpu_ns, cpu_start, thread_cpu_ns()) {
            (Some(sum), Some(a), Some(b)) => Some(sum + b.saturating_sub(a)),
            _ => None,
        };
        cold_ms += time_cold(&mut cold, &left, &right, &imu)?;
        match fix.pose.quality {
            FixQuality::Good => good += 1,
            FixQuality::Degraded => degraded += 1,
            FixQuality::None => none += 1,
        }
        if fix.pose.quality != FixQuality::None {
            let e2: f64 = (0..3).map(|i| (fix.pose.position_m[i] - truth.position_m[i]).powi(2)).sum();
            sq += e2;
            max_err = max_err.max(e2.sqrt());
            n_pos += 1;
        }
    }
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    times.sort_by(f64::total_cmp);
    let p95 = times.get(((times.len() as f64 * 0.95) as usize).min(times.len().saturating_sub(1))).copied();
    Ok(LocalisationBench {
        rmse_m: if n_pos > 0 { (sq / n_pos as f64).sqrt() } else { f64::NAN },
        max_error_m: max_err,
        fix_ms: mean,
        fix_ms_p95: p95.unwrap_or(f64::NAN),
        fix_cpu_ms: cpu_ns.map(|ns| ns as f64 / 1e6 / fixes.max(1) as f64),
        full_search_fix_ms: cold_ms / fixes.max(1) as f64,
        fixes,
        good,
        degraded,
        none,
        width,
        height,
        sim_seconds: fixes as f64 * 0.1,
    })
}

fn time_cold(
    cold: &mut Localiser,
    left: &aquabot_robot::Frame,
    right: &aquabot_robot::Frame,
    imu: &aquabot_robot::Proprioception,
) -> Result<f64, PerceptionError> {
    cold.reset();
    let start = Instant::now();
    cold.fix([Some(left), Some(right)], imu)?;
    Ok(start.elapsed().as_secs_f64() * 1e3)
}

/// Nanoseconds this thread has run on a CPU (Linux: the first field of its schedstat).
fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}
