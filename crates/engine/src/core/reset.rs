//! Reset routines: the ordered steps that bring robot and scene back to a start state between
//! episodes (the paper: hold the object, navigate to the start pose, release it, back off
//! backward and upward for 2 s). They run at base speed, not at the trial's gains.

use super::control::{Goal, PosePid};
use aquabot_robot::{action, PoseEstimate, Proprioception, Robot, RobotError};
use aquabot_spec::task::{self, Scene};
use aquabot_types::rng::Rng;
use aquabot_types::wrap_angle as wrap;

/// What a reset step wants this tick.
#[derive(Clone, Debug, PartialEq)]
pub enum StepStatus {
    Running([f64; action::DIM]),
    Done,
    Failed(String),
}

pub trait ResetAction: Send {
    fn kind(&self) -> &'static str;
    /// Called once when the step begins; may act on the robot directly (placing the scene).
    fn start(&mut self, _robot: &mut dyn Robot, _t_s: f64, _rng: &mut Rng) -> Result<(), RobotError> {
        Ok(())
    }
    fn step(&mut self, t_s: f64, pose: &PoseEstimate, proprio: &Proprioception) -> StepStatus;
}

/// Builds a reset step from its spec; `None` for `regrasp`, which runs a stage's policy and
/// detector and so is the episode loop's own (`episode.rs`, `regrasp`).
pub fn build(spec: &task::ResetStep, scene: &Scene, seed: u64) -> Option<Box<dyn ResetAction>> {
    Some(match spec {
        task::ResetStep::SceneReset { object_in_gripper } => {
            Box::new(SceneReset { scene: scene.clone(), seed, object_in_gripper: object_in_gripper.clone() })
        }
        task::ResetStep::NavigateTo {
            position_m,
            jitter_m,
            yaw_deg,
            tolerance_m,
            yaw_tolerance_deg,
            timeout_s,
            pid,
        } => Box::new(NavigateTo {
            position_m: *position_m,
            jitter_m: *jitter_m,
            yaw_rad: yaw_deg.map(f64::to_radians),
            tolerance_m: *tolerance_m,
            yaw_tolerance_rad: yaw_tolerance_deg.to_radians(),
            timeout_s: *timeout_s,
            goal: *position_m,
            started_s: 0.0,
            settled_since: None,
            pid: PosePid::new(pid.unwrap_or_default()),
        }),
        task::ResetStep::Release { duration_s } => {
            let mut a = [0.0; action::DIM];
            a[action::OPEN] = 1.0;
            Box::new(Timed { kind: "release", action: a, duration_s: *duration_s, started_s: 0.0 })
        }
        task::ResetStep::BackOff { velocity, duration_s } => {
            let mut a = [0.0; action::DIM];
            for (axis, v) in velocity {
                a[axis.action_index()] = *v;
            }
            Box::new(Timed { kind: "back_off", action: a, duration_s: *duration_s, started_s: 0.0 })
        }
        task::ResetStep::Wait { duration_s } => {
            Box::new(Timed { kind: "wait", action: [0.0; action::DIM], duration_s: *duration_s, started_s: 0.0 })
        }
        task::ResetStep::Regrasp { .. } => return None,
    })
}

/// Places robot and objects per the scene (simulators; a real backend reports it unsupported).
pub struct SceneReset {
    scene: Scene,
    seed: u64,
    object_in_gripper: Option<String>,
}

impl ResetAction for SceneReset {
    fn kind(&self) -> &'static str {
        "scene_reset"
    }
    fn start(&mut self, robot: &mut dyn Robot, _t_s: f64, _rng: &mut Rng) -> Result<(), RobotError> {
        aquabot_robot::reset_scene(robot, &self.scene, self.seed, self.object_in_gripper.as_deref())
    }
    fn step(&mut self, _t_s: f64, _pose: &PoseEstimate, _p: &Proprioception) -> StepStatus {
        StepStatus::Done
    }
}

/// PID on the localisation pose to a (jittered) target, done when within tolerance for half a
/// second; failed at the timeout. Holds what the gripper holds.
pub struct NavigateTo {
    position_m: [f64; 3],
    jitter_m: [f64; 3],
    yaw_rad: Option<f64>,
    tolerance_m: f64,
    yaw_tolerance_rad: f64,
    timeout_s: f64,
    goal: [f64; 3],
    started_s: f64,
    settled_since: Option<f64>,
    pid: PosePid,
}

impl ResetAction for NavigateTo {
    fn kind(&self) -> &'static str {
        "navigate_to"
    }
    fn start(&mut self, _robot: &mut dyn Robot, t_s: f64, rng: &mut Rng) -> Result<(), RobotError> {
        self.goal = std::array::from_fn(|i| self.position_m[i] + rng.range(-self.jitter_m[i], self.jitter_m[i]));
        self.started_s = t_s;
        self.settled_since = None;
        self.pid.reset();
        Ok(())
    }
    fn step(&mut self, t_s: f64, pose: &PoseEstimate, proprio: &Proprioception) -> StepStatus {
        let d: f64 = (0..3).map(|i| (self.goal[i] - pose.position_m[i]).powi(2)).sum::<f64>().sqrt();
        let yaw_ok = self.yaw_rad.is_none_or(|y| wrap(y - pose.rpy_rad[2]).abs() < self.yaw_tolerance_rad);
        // Without a fix the position means nothing: not settled, and the controller gives no thrust.
        let fixed = pose.quality != aquabot_robot::FixQuality::None;
        if fixed && d < self.tolerance_m && yaw_ok {
            let since = *self.settled_since.get_or_insert(t_s);
            if t_s - since >= 0.5 {
                return StepStatus::Done;
            }
        } else {
            self.settled_since = None;
        }
        if t_s - self.started_s > self.timeout_s {
            return StepStatus::Failed(format!(
                "navigate_to did not reach ({:.2}, {:.2}, {:.2}) within {} m in {} s (last distance {d:.2} m)",
                self.goal[0], self.goal[1], self.goal[2], self.tolerance_m, self.timeout_s
            ));
        }
        let mut a = [0.0; action::DIM];
        let yaw_rate = proprio.rates_radps[2];
        let goal = Goal { position_m: self.goal, yaw_rad: self.yaw_rad, tolerance_m: self.tolerance_m, max_cmd: 1.0 };
        let m = self.pid.command(t_s, pose, yaw_rate, &goal);
        a[..6].copy_from_slice(&m);
        StepStatus::Running(a)
    }
}

/// A fixed action for a duration: release, back_off, wait.
pub struct Timed {
    kind: &'static str,
    action: [f64; action::DIM],
    duration_s: f64,
    started_s: f64,
}

impl ResetAction for Timed {
    fn kind(&self) -> &'static str {
        self.kind
    }
    fn start(&mut self, _robot: &mut dyn Robot, t_s: f64, _rng: &mut Rng) -> Result<(), RobotError> {
        self.started_s = t_s;
        Ok(())
    }
    fn step(&mut self, t_s: f64, _pose: &PoseEstimate, _p: &Proprioception) -> StepStatus {
        if t_s - self.started_s >= self.duration_s - 1e-9 {
            StepStatus::Done
        } else {
            StepStatus::Running(self.action)
        }
    }
}
