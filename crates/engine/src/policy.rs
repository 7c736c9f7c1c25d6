//! Policies: what turns an observation into the 8-D action, at the policy's control rate.
//!
//! A policy states what it needs ([`Needs`]): which cameras, and whether it may read ground
//! truth. Only scripted policies (the human-like expert) ask for ground truth, the way a human
//! operator looks at the scene; learned policies never get it.

use std::path::Path;

use super::expert::ScriptedExpert;
use aquabot_robot::{action, CameraId, Frame, GroundTruth, PoseEstimate, Proprioception};
use aquabot_spec::task::{self, Zone, BIN_FOR_CLASS};

/// What a policy needs from the robot.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Needs {
    pub cameras: Vec<CameraId>,
    pub privileged: bool,
}

/// Shared, per-episode knowledge: the scene's zones and what earlier stages decided.
#[derive(Clone, Debug, Default)]
pub struct EpisodeContext {
    pub pool_m: [f64; 3],
    pub zones: Vec<Zone>,
    /// The category the classify stage decided.
    pub classified: Option<String>,
}

impl EpisodeContext {
    /// Resolves a zone reference (`bin_for_class` included) to the zone.
    pub fn zone(&self, name: &str) -> Option<&Zone> {
        if name == BIN_FOR_CLASS {
            let cat = self.classified.as_deref()?;
            self.zones.iter().find(|z| z.kind == task::ZoneKind::Bin && z.category.as_deref() == Some(cat))
        } else {
            self.zones.iter().find(|z| z.name == name)
        }
    }
}

/// What a policy sees at one control step.
pub struct Observation<'a> {
    pub t_s: f64,
    pub proprio: Proprioception,
    pub pose: PoseEstimate,
    /// The newest frame of each camera the policy asked for, in the order it asked.
    pub frames: &'a [Frame],
    /// Ground truth: `Some` only for policies whose [`Needs::privileged`] is true.
    pub privileged: Option<&'a GroundTruth>,
    pub context: &'a EpisodeContext,
}

/// A policy's output for one control step: the next `action_horizon` actions, executed one per
/// control period before the policy is asked again.
pub type ActionChunk = Vec<[f64; action::DIM]>;

pub trait Policy: Send {
    fn kind(&self) -> &'static str;
    fn needs(&self) -> Needs;
    fn control_hz(&self) -> f64 {
        10.0
    }
    /// Called when a stage using the policy starts.
    fn start(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &Observation) -> ActionChunk;
    /// A policy with a fixed routine (release) says when it has finished.
    fn done(&self) -> bool {
        false
    }
    /// A classifier's decision, once made.
    fn decision(&self) -> Option<String> {
        None
    }
}

/// Builds the policy a spec names. `spec_dir` resolves relative paths (checkpoints).
pub fn build(spec: &task::Policy, spec_dir: &Path, scene: &task::Scene) -> Result<Box<dyn Policy>, String> {
    Ok(match spec {
        task::Policy::ScriptedExpert { skill, target, cruise_fraction, reaction_delay_s, action_noise, control_hz } => {
            Box::new(ScriptedExpert::new(
                *skill,
                target.clone(),
                *cruise_fraction,
                *reaction_delay_s,
                *action_noise,
                *control_hz,
                scene,
            ))
        }
        task::Policy::Navigate { target, tolerance_m, height_m, control_hz } => Box::new(Navigate {
            target: target.clone(),
            tolerance_m: *tolerance_m,
            height_m: *height_m,
            control_hz: *control_hz,
        }),
        task::Policy::Release { duration_s } => {
            Box::new(Release { duration_s: *duration_s, started_s: None, now_s: 0.0 })
        }
        task::Policy::Bc { checkpoint, action_horizon, control_hz, .. } => {
            let path = spec_dir.join(checkpoint);
            if !path.is_file() {
                return Err(format!(
                    "policy kind `bc` needs the checkpoint `{}`, which does not exist: train it with `aquabot train`",
                    path.display()
                ));
            }
            Box::new(super::bc_policy::BcPolicy::load(&path, *action_horizon, *control_hz)?)
        }
        task::Policy::Classifier { checkpoint, frames } => {
            let path = spec_dir.join(checkpoint);
            if !path.is_file() {
                return Err(format!(
                    "policy kind `classifier` needs the checkpoint `{}`, which does not exist: \
                     `aquabot classifier collect` then `aquabot classifier train`",
                    path.display()
                ));
            }
            let model = aquabot_bc::classifier::Classifier::load(&path).map_err(|e| e.to_string())?;
            let bins: Vec<&str> = scene.zones.iter().filter_map(|z| z.category.as_deref()).collect();
            if let Some(c) = model.classes.iter().find(|c| !bins.contains(&c.as_str())) {
                return Err(format!("{}: class `{c}` has no bin in the scene (bins: {bins:?})", path.display()));
            }
            Box::new(super::classify::ClassifierPolicy::new(model, *frames))
        }
    })
}

/// PID on the localisation pose to a zone at a fixed height, holding whatever is in the gripper.
pub struct Navigate {
    target: String,
    tolerance_m: f64,
    height_m: f64,
    control_hz: f64,
}

impl Policy for Navigate {
    fn kind(&self) -> &'static str {
        "navigate"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn control_hz(&self) -> f64 {
        self.control_hz
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let mut a = [0.0; action::DIM];
        let Some(zone) = obs.context.zone(&self.target) else { return vec![a] };
        let c = zone.region.center();
        let goal = [c[0], c[1], self.height_m];
        a[..6].copy_from_slice(&pose_pd(&obs.pose, goal, None, self.tolerance_m, 0.5));
        vec![a]
    }
}

/// A PD controller on the pose estimate toward `goal` (pool frame), returning the normalised
/// motion command in the body frame. Used by `navigate` and the `navigate_to` reset step.
/// With no fix it returns zero thrust rather than flying blind.
pub fn pose_pd(pose: &PoseEstimate, goal: [f64; 3], yaw_goal: Option<f64>, tolerance_m: f64, max_cmd: f64) -> [f64; 6] {
    let mut m = [0.0; 6];
    if pose.quality == aquabot_robot::FixQuality::None {
        return m;
    }
    let yaw = pose.rpy_rad[2];
    let (dx, dy, dz) = (goal[0] - pose.position_m[0], goal[1] - pose.position_m[1], goal[2] - pose.position_m[2]);
    let (c, s) = (yaw.cos(), yaw.sin());
    let (fx, fy) = (c * dx + s * dy, -s * dx + c * dy);
    let dist = (dx * dx + dy * dy).sqrt();
    let k = 1.6;
    let slow = if dist < tolerance_m { 0.5 } else { 1.0 };
    m[0] = (k * fx * slow).clamp(-max_cmd, max_cmd);
    m[1] = (k * fy * slow).clamp(-max_cmd, max_cmd);
    m[2] = (2.0 * dz).clamp(-max_cmd, max_cmd);
    let yaw_err = match yaw_goal {
        Some(g) => wrap(g - yaw),
        None => 0.0,
    };
    m[5] = (1.2 * yaw_err).clamp(-max_cmd, max_cmd);
    m
}

/// Wraps an angle to (-pi, pi].
pub use aquabot_types::wrap_angle as wrap;

/// Opens the gripper for `duration_s` and backs up a little: the place stage.
pub struct Release {
    duration_s: f64,
    started_s: Option<f64>,
    now_s: f64,
}

impl Policy for Release {
    fn kind(&self) -> &'static str {
        "release"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn start(&mut self, _seed: u64) {
        self.started_s = None;
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let start = *self.started_s.get_or_insert(obs.t_s);
        self.now_s = obs.t_s;
        let mut a = [0.0; action::DIM];
        a[action::OPEN] = 1.0;
        if obs.t_s - start > 0.5 * self.duration_s {
            a[action::SURGE] = -0.3;
            a[action::HEAVE] = 0.3;
        }
        vec![a]
    }
    fn done(&self) -> bool {
        self.started_s.is_some_and(|s| self.now_s - s >= self.duration_s)
    }
}
