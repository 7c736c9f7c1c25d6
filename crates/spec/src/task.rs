//! The task spec: what the simulator sets up, which policy acts, how the scene is reset, when a
//! stage has succeeded, what an episode is worth, which speeds are tunable and what is unsafe.
//!
//! Every component with settings is written as a mapping whose `kind:` names it, e.g.
//! `{kind: navigate_to, position_m: [0, -1, 0.5], tolerance_m: 0.1, timeout_s: 30}`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::common::{defaults, Axis, Range2, Region, Vec3};
use super::disturbance::Disturbance;

/// A task: one manipulation job the robot can be asked to do, episode after episode.
///
/// ```yaml
/// name: grasping
/// scene: {robot_start: {...}, objects: [...]}
/// policy: {kind: scripted_expert, skill: grasp}
/// reset: {steps: [{kind: scene_reset}]}
/// stages: [{name: grasp, success: {kind: gripper_stall}, timeout_s: 60}]
/// reward: {kind: completion_time, timeout_s: 60, failure_value: 60}
/// ```
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Short identifier: lowercase letters, digits, `_` and `-`.
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub scene: Scene,
    /// The policy every stage uses unless the stage names its own.
    pub policy: Policy,
    #[serde(default)]
    pub reset: Reset,
    /// Stages run in order; the episode succeeds when the last one does.
    pub stages: Vec<Stage>,
    pub reward: Reward,
    #[serde(default)]
    pub speed: Speed,
    #[serde(default)]
    pub safety: Safety,
    /// Behaviour cloning: how many demonstrations `aquabot demos collect` records and how
    /// `aquabot train` trains the policy (the paper's settings unless set).
    #[serde(default)]
    pub training: Training,
}

/// What the simulator builds for each episode. A real robot's backend reads the zones (bins, the
/// rescue area) and ignores what it cannot place itself.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    #[serde(default)]
    pub pool: Pool,
    #[serde(default)]
    pub current: Current,
    pub robot_start: RobotStart,
    pub objects: Vec<SceneObject>,
    /// `all`: every object is placed; `one_of`: one object, drawn per episode (trash sorting).
    #[serde(default)]
    pub spawn: Spawn,
    #[serde(default)]
    pub zones: Vec<Zone>,
    /// Fixed bodies: ledges, shelves, walls, pipes. Objects rest on them and the robot and its
    /// jaws collide with them; the cameras see them.
    #[serde(default)]
    pub structures: Vec<Structure>,
    /// The object a person hands the robot once, before the first episode, for tasks whose
    /// reset has no `scene_reset` (a real vehicle's): the first scene starts with it in the jaws.
    #[serde(default)]
    pub held_at_start: Option<String>,
}

/// The pool: a box of water `size_m` = [length x, width y, depth z], origin at the floor centre.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pool {
    #[serde(default = "pool_size")]
    pub size_m: Vec3,
}
fn pool_size() -> Vec3 {
    [4.0, 4.0, 1.5]
}
impl Default for Pool {
    fn default() -> Self {
        Pool { size_m: pool_size() }
    }
}

/// A mean-reverting random current: v' = -reversion (v - mean) + sigma w.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Current {
    #[serde(default)]
    pub mean_mps: Vec3,
    #[serde(default = "defaults::zero")]
    pub sigma_mps: f64,
    #[serde(default = "reversion")]
    pub reversion_per_s: f64,
}
fn reversion() -> f64 {
    0.2
}
impl Default for Current {
    fn default() -> Self {
        Current { mean_mps: [0.0; 3], sigma_mps: 0.0, reversion_per_s: reversion() }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotStart {
    /// The robot's start position is drawn uniformly from this box.
    pub region: Region,
    /// Start heading range in degrees (0 = facing +x).
    #[serde(default = "yaw_any")]
    pub yaw_deg: Range2,
}
fn yaw_any() -> Range2 {
    [-180.0, 180.0]
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Spawn {
    #[default]
    All,
    OneOf,
}

/// A physical object in the pool.
///
/// ```yaml
/// - {name: rock_a, kind: rock, shape: box, size_m: [0.08, 0.06, 0.05], mass_kg: 0.45,
///    color_rgb: [0.45, 0.42, 0.38], start: {min: [0.5, -0.3, 0], max: [1.0, 0.3, 0]}}
/// ```
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    pub name: String,
    pub kind: ObjectKind,
    /// The sorting category (defaults to the kind's name).
    #[serde(default)]
    pub category: Option<String>,
    pub shape: Shape,
    /// Extents in metres: box [x, y, z]; sphere [d, d, d]; cylinder [length, d, d], lying along
    /// its own x axis.
    pub size_m: Vec3,
    pub mass_kg: f64,
    /// Displaced volume; defaults to the shape's volume. Buoyancy = 1000 kg/m^3 * g * volume.
    #[serde(default)]
    pub volume_m3: Option<f64>,
    /// Colour in linear RGB, each in [0, 1].
    pub color_rgb: Vec3,
    /// Coulomb friction with the floor.
    #[serde(default = "friction")]
    pub friction: f64,
    /// Quadratic drag coefficient (dimensionless, on the frontal area).
    #[serde(default = "defaults::one")]
    pub drag_coefficient: f64,
    /// Width between the jaws when held (default: the narrower horizontal extent); e.g. the arm
    /// of the humanoid.
    #[serde(default)]
    pub grasp_width_m: Option<f64>,
    /// The start position is drawn uniformly from this box (z is clamped to rest on the floor).
    pub start: Region,
    #[serde(default = "yaw_any")]
    pub yaw_deg: Range2,
}

impl SceneObject {
    /// The sorting category: `category`, else the kind's name.
    pub fn category_name(&self) -> String {
        self.category.clone().unwrap_or_else(|| self.kind.name().to_string())
    }
}
fn friction() -> f64 {
    0.6
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    Rock,
    Toy,
    PlasticBag,
    Humanoid,
    Block,
}

impl ObjectKind {
    pub const ALL: [ObjectKind; 5] =
        [ObjectKind::Rock, ObjectKind::Toy, ObjectKind::PlasticBag, ObjectKind::Humanoid, ObjectKind::Block];
    pub fn from_name(name: &str) -> Option<ObjectKind> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::Rock => "rock",
            ObjectKind::Toy => "toy",
            ObjectKind::PlasticBag => "plastic_bag",
            ObjectKind::Humanoid => "humanoid",
            ObjectKind::Block => "block",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    Box,
    Sphere,
    Cylinder,
}

/// A fixed body in the pool (it never moves): a box, or a cylinder lying along its own x axis (a
/// pipe), turned `yaw_deg` about the vertical.
///
/// ```yaml
/// - {name: ledge, shape: box, center_m: [0.6, 0.0, 0.15], size_m: [0.5, 0.8, 0.3]}
/// ```
/// An object whose start lies over a structure rests on its top.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Structure {
    pub name: String,
    /// `box` or `cylinder`.
    pub shape: Shape,
    /// The body's centre in the pool frame.
    pub center_m: Vec3,
    /// Extents in metres: box [x, y, z]; cylinder [length, d, d].
    pub size_m: Vec3,
    #[serde(default)]
    pub yaw_deg: f64,
    /// Colour in linear RGB, each in [0, 1].
    #[serde(default = "structure_color")]
    pub color_rgb: Vec3,
    /// Coulomb friction of what rests on or slides along it.
    #[serde(default = "friction")]
    pub friction: f64,
}
fn structure_color() -> Vec3 {
    [0.45, 0.45, 0.42]
}

/// A named region of the pool: a sorting bin or a target zone.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    pub name: String,
    pub kind: ZoneKind,
    pub region: Region,
    /// For bins: the category of objects that belong in it.
    #[serde(default)]
    pub category: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ZoneKind {
    Bin,
    Area,
}

/// The zone reference meaning "the bin of the category the classify stage decided".
pub const BIN_FOR_CLASS: &str = "bin_for_class";

/// A policy: what turns observations into the 8-D action at `control_hz`.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
#[schemars(tag = "kind")]
pub enum Policy {
    /// A hand-written, human-like operator: conservative speed, reaction delay and noise. It reads
    /// ground truth, so it is the demonstrator for behaviour cloning and the "human" baseline.
    ScriptedExpert {
        skill: Skill,
        /// The object it works on (default: the first object of the scene).
        #[serde(default)]
        target: Option<String>,
        /// Fraction of full stick deflection it cruises at.
        #[serde(default = "cruise")]
        cruise_fraction: f64,
        #[serde(default = "reaction")]
        reaction_delay_s: f64,
        /// Standard deviation of the noise added to each action component.
        #[serde(default = "noise")]
        action_noise: f64,
        #[serde(default = "control_hz")]
        control_hz: f64,
    },
    /// A behaviour-cloned visuomotor policy.
    Bc {
        /// A safetensors checkpoint written by `aquabot train` (resolved from this file's folder).
        checkpoint: PathBuf,
        #[serde(default = "cameras")]
        cameras: Vec<CameraName>,
        #[serde(default = "obs_horizon")]
        obs_horizon: u32,
        #[serde(default = "action_horizon")]
        action_horizon: u32,
        #[serde(default = "control_hz")]
        control_hz: f64,
        /// A diffusion checkpoint's DDIM steps at inference (default: its training's
        /// `diffusion.inference_steps`).
        #[serde(default)]
        diffusion_steps: Option<u32>,
        /// ACT's temporal ensembling: query the policy at every control step and execute the
        /// average of every chunk's prediction for that step, weighted exp(-k i) with i = 0 the
        /// oldest (the original: k = 0.01). Unset: execute `action_horizon` steps of each chunk.
        #[serde(default)]
        temporal_ensemble: Option<f64>,
    },
    /// PID navigation on the localisation pose to a zone, holding what the gripper holds.
    Navigate {
        /// The zone to reach, or `bin_for_class` to go to the bin of the classified category.
        target: String,
        #[serde(default = "nav_tol")]
        tolerance_m: f64,
        #[serde(default = "nav_height")]
        height_m: f64,
        #[serde(default = "control_hz")]
        control_hz: f64,
        /// The navigation controller's gains (default: [`PidGains::default`]).
        #[serde(default)]
        pid: Option<PidGains>,
    },
    /// Grasps at a known place with no camera of the vehicle's own: over it at a hover height on
    /// the pool-camera fix, down until the jaws' centre is there, close; when the jaws close on
    /// nothing, open and try again. What a real vehicle can do where a reset releases the object
    /// at a known place.
    GraspAt {
        /// Where the object is (the pool frame), m.
        position_m: [f64; 3],
        /// The centre between the jaws in the body frame, m (the simulated ROV's by default).
        #[serde(default = "jaws_body")]
        jaws_body_m: [f64; 3],
        #[serde(default = "grasp_tol")]
        tolerance_m: f64,
        /// Height above the object to approach at before descending, m.
        #[serde(default = "hover")]
        hover_m: f64,
        /// Fraction of full stick the steering may use (before the speed gains).
        #[serde(default = "grasp_cmd")]
        max_command: f64,
        #[serde(default = "control_hz")]
        control_hz: f64,
    },
    /// Opens the gripper and backs away: the place stage.
    Release {
        #[serde(default = "defaults::one")]
        duration_s: f64,
    },
    /// An image classifier on the front camera: the classify stage of trash sorting.
    Classifier {
        checkpoint: PathBuf,
        /// Frames to average over before deciding.
        #[serde(default = "frames")]
        frames: u32,
    },
}
fn cruise() -> f64 {
    0.35
}
fn reaction() -> f64 {
    0.3
}
fn noise() -> f64 {
    0.05
}
fn control_hz() -> f64 {
    10.0
}
fn cameras() -> Vec<CameraName> {
    vec![CameraName::Top, CameraName::Front]
}
fn obs_horizon() -> u32 {
    2
}
fn action_horizon() -> u32 {
    1
}
fn jaws_body() -> [f64; 3] {
    [0.25, 0.0, -0.07]
}
fn grasp_tol() -> f64 {
    0.03
}
fn hover() -> f64 {
    0.2
}
fn grasp_cmd() -> f64 {
    0.4
}
fn nav_tol() -> f64 {
    0.15
}
fn nav_height() -> f64 {
    0.5
}
fn frames() -> u32 {
    5
}

/// A native library a spec needs to run, beyond the engine and the simulator (which link none).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum NativeLib {
    /// Images: the front-camera jaw gauge, pool-camera localisation, recorded frames.
    OpenCv,
    /// The learned policy kinds.
    Libtorch,
}

/// The library a spec needs, and what of it needs it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NativeNeed {
    pub lib: NativeLib,
    pub why: String,
}

impl TaskSpec {
    /// What of this task needs a native library to run, if anything: a learned policy kind (its
    /// own or a stage's: libtorch), else a gripper_stall that reads the jaws from the front
    /// camera (OpenCV).
    /// The policy that demonstrates the task: `training.demonstrator`, else the task's policy.
    pub fn demonstrator(&self) -> &Policy {
        self.training.demonstrator.as_ref().unwrap_or(&self.policy)
    }

    pub fn native_need(&self) -> Option<NativeNeed> {
        self.need_driven_by(&self.policy)
    }

    /// What demonstrating the task needs: as [`TaskSpec::native_need`] with the demonstrator
    /// driving instead of the task's policy (a stage's own policy, sorting's classifier, still
    /// runs).
    pub fn demonstration_need(&self) -> Option<NativeNeed> {
        self.need_driven_by(self.demonstrator())
    }

    fn need_driven_by(&self, driver: &Policy) -> Option<NativeNeed> {
        let mut policies = std::iter::once(driver).chain(self.stages.iter().filter_map(|s| s.policy.as_ref()));
        if let Some(p) = policies.find(|p| p.is_learned()) {
            let why = format!("task `{}`: policy kind `{}`", self.name, p.kind());
            return Some(NativeNeed { lib: NativeLib::Libtorch, why });
        }
        self.stages.iter().find(|s| s.success.reads_front_camera()).map(|s| NativeNeed {
            lib: NativeLib::OpenCv,
            why: format!("task `{}`: stage `{}` reads the jaws from the front camera", self.name, s.name),
        })
    }
}

impl Policy {
    /// The same policy with its relative file paths (checkpoints) resolved by `resolve`: an
    /// experiment's policies name files relative to the experiment's folder, not its task's.
    pub fn with_paths_resolved(mut self, resolve: impl Fn(&std::path::Path) -> PathBuf) -> Policy {
        if let Policy::Bc { checkpoint, .. } | Policy::Classifier { checkpoint, .. } = &mut self {
            *checkpoint = resolve(checkpoint);
        }
        self
    }

    /// Whether the kind is a trained network (`bc`, `classifier`), which runs on libtorch.
    pub fn is_learned(&self) -> bool {
        matches!(self, Policy::Bc { .. } | Policy::Classifier { .. })
    }
    pub fn kind(&self) -> &'static str {
        match self {
            Policy::ScriptedExpert { .. } => "scripted_expert",
            Policy::Bc { .. } => "bc",
            Policy::Navigate { .. } => "navigate",
            Policy::Release { .. } => "release",
            Policy::GraspAt { .. } => "grasp_at",
            Policy::Classifier { .. } => "classifier",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Skill {
    /// Approach the target and close the gripper on it.
    Grasp,
    /// Grasp the target, then pull it into the scene's first area zone.
    Drag,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CameraName {
    /// The added top camera, ~100 ms latency.
    Top,
    /// The vehicle's front camera, ~700 ms latency.
    Front,
}

impl CameraName {
    pub fn name(self) -> &'static str {
        match self {
            CameraName::Top => "top",
            CameraName::Front => "front",
        }
    }
}

/// The reset routine run before each episode, retried on failure.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Reset {
    /// Further attempts after a failed reset before the trial is recorded as a reset failure.
    #[serde(default = "retries")]
    pub retries: u32,
    #[serde(default)]
    pub steps: Vec<ResetStep>,
}
fn retries() -> u32 {
    2
}
impl Default for Reset {
    fn default() -> Self {
        Reset { retries: retries(), steps: vec![ResetStep::SceneReset { object_in_gripper: None }] }
    }
}

/// One step of a reset routine.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
#[schemars(tag = "kind")]
pub enum ResetStep {
    /// Simulator only: place the robot and objects per the scene spec (a real robot skips it).
    SceneReset {
        /// Start the episode with this object already held (the paper's grasping reset).
        #[serde(default)]
        object_in_gripper: Option<String>,
    },
    /// PID on the localisation pose to a target pose.
    NavigateTo {
        position_m: Vec3,
        /// Uniform random offset added per episode, +- each component.
        #[serde(default)]
        jitter_m: Vec3,
        #[serde(default)]
        yaw_deg: Option<f64>,
        tolerance_m: f64,
        #[serde(default = "yaw_tol")]
        yaw_tolerance_deg: f64,
        timeout_s: f64,
        /// The navigation controller's gains (default: [`PidGains::default`]).
        #[serde(default)]
        pid: Option<PidGains>,
    },
    /// Open the gripper and wait for it.
    Release {
        #[serde(default = "defaults::one")]
        duration_s: f64,
    },
    /// Drive at a fixed normalised velocity (the paper: backward and upward for 2 s).
    BackOff {
        /// Normalised command per axis, each in [-1, 1].
        velocity: BTreeMap<Axis, f64>,
        duration_s: f64,
    },
    Wait {
        duration_s: f64,
    },
    /// Makes sure the jaws hold the object before the rest of the reset, as a pool with nobody
    /// in it needs: a trial that ended without the object leaves it on the floor. Closes the
    /// jaws and watches the stage's `gripper_stall` detector for `check_s`; if it does not fire,
    /// runs that stage (its policy and detector, at base speed) up to `attempts` times, each
    /// within `timeout_s`; if the jaws still hold nothing, `then: ask` pauses the campaign
    /// until a person hands the object to the robot and says so (recorded as the trial's
    /// `operator_asked` and `operator_answered` events), `then: fail` fails the reset attempt.
    Regrasp {
        /// The stage whose policy grasps and whose `gripper_stall` says the jaws hold it
        /// (default: the first).
        #[serde(default)]
        stage: Option<String>,
        #[serde(default = "regrasp_attempts")]
        attempts: u32,
        timeout_s: f64,
        #[serde(default = "regrasp_check")]
        check_s: f64,
        #[serde(default)]
        then: WhenEmpty,
    },
}
/// The gains of one PID loop, in normalised command (-1..1 of the axis's thrust) per metre of
/// error (`p`), per metre-second of accumulated error (`i`) and per metre per second of measured
/// velocity (`d`, on the measurement, so a new goal gives no kick); radians for yaw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PidAxis {
    pub p: f64,
    #[serde(default)]
    pub i: f64,
    #[serde(default)]
    pub d: f64,
}

/// The navigation controller on the pool-camera pose (`navigate_to`, the `navigate` policy):
/// one loop for the horizontal position (surge and sway, in the pool frame, turned into the
/// body frame), one for height (heave) and one for heading (yaw). The integral, which holds
/// a steady current or a held object's weight, is limited to `integral_limit` of full command
/// and stops growing while the command is saturated (anti-windup).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    #[serde(default = "PidGains::horizontal")]
    pub horizontal: PidAxis,
    #[serde(default = "PidGains::vertical")]
    pub vertical: PidAxis,
    #[serde(default = "PidGains::yaw")]
    pub yaw: PidAxis,
    #[serde(default = "PidGains::integral_limit")]
    pub integral_limit: f64,
}

impl PidGains {
    fn horizontal() -> PidAxis {
        PidAxis { p: 2.5, i: 0.8, d: 2.5 }
    }
    fn vertical() -> PidAxis {
        PidAxis { p: 4.0, i: 1.0, d: 3.0 }
    }
    fn yaw() -> PidAxis {
        PidAxis { p: 1.2, i: 0.0, d: 0.3 }
    }
    fn integral_limit() -> f64 {
        0.9
    }
}

/// Gains that hold the shipped vehicle (FIFISH V-EVO class, 3.8 kg) on station with the
/// heaviest shipped object in the jaws and in a 0.15 m/s current.
impl Default for PidGains {
    fn default() -> Self {
        PidGains {
            horizontal: Self::horizontal(),
            vertical: Self::vertical(),
            yaw: Self::yaw(),
            integral_limit: Self::integral_limit(),
        }
    }
}

fn yaw_tol() -> f64 {
    15.0
}
fn regrasp_attempts() -> u32 {
    2
}
fn regrasp_check() -> f64 {
    2.0
}

/// What a `regrasp` reset step does when its attempts left the jaws empty.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum WhenEmpty {
    /// Pause and ask a person to hand the object to the robot (on the terminal of `aquabot run`).
    #[default]
    Ask,
    /// Fail this reset attempt (the task's `reset.retries` apply).
    Fail,
}

impl ResetStep {
    pub fn kind(&self) -> &'static str {
        match self {
            ResetStep::SceneReset { .. } => "scene_reset",
            ResetStep::NavigateTo { .. } => "navigate_to",
            ResetStep::Release { .. } => "release",
            ResetStep::BackOff { .. } => "back_off",
            ResetStep::Wait { .. } => "wait",
            ResetStep::Regrasp { .. } => "regrasp",
        }
    }
}

/// A stage of an episode: its policy runs until its success detector fires or it times out.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    pub name: String,
    /// Overrides the task's policy for this stage.
    #[serde(default)]
    pub policy: Option<Policy>,
    pub success: Detector,
    pub timeout_s: f64,
}

/// Decides that a stage has succeeded.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
#[schemars(tag = "kind")]
pub enum Detector {
    /// The paper's grasp detector: the policy commands close AND the gripper is not fully closed
    /// AND it is not moving, all true for `hold_s`.
    GripperStall {
        #[serde(default = "defaults::one")]
        hold_s: f64,
        /// Opening (0 closed .. 1 open) below which the jaws count as fully closed.
        #[serde(default = "closed_below")]
        closed_below: f64,
        /// |d opening / dt| (1/s) above which the jaws count as moving.
        #[serde(default = "moving_above")]
        moving_above: f64,
        /// Where the opening is read: the robot's gripper position (`proprioception`, the
        /// default) or the front camera's image (`front_camera`, for robots that report none;
        /// the rig's `jaw_gauge`, or on the simulator its own). From the camera the opening
        /// arrives with the camera's latency, and "moving" is the change over the last 0.6 s.
        #[serde(default)]
        opening: OpeningSource,
    },
    /// An object rests inside a zone for `hold_s`.
    ObjectInRegion {
        /// The object (default: any object of the scene).
        #[serde(default)]
        object: Option<String>,
        /// A zone name, or `bin_for_class`.
        zone: String,
        #[serde(default = "half")]
        hold_s: f64,
        /// Require the object to be released (not in the gripper).
        #[serde(default = "defaults::yes")]
        released: bool,
    },
    /// The robot is inside a zone (within a margin) for `hold_s`.
    RobotInRegion {
        zone: String,
        #[serde(default = "nav_tol")]
        margin_m: f64,
        #[serde(default = "half")]
        hold_s: f64,
    },
    /// The stage's classifier has made its decision.
    Classified {},
    /// The stage's policy has finished its fixed routine (e.g. a release).
    PolicyDone {},
    All {
        of: Vec<Detector>,
    },
    Any {
        of: Vec<Detector>,
    },
    /// Each detector in turn must fire; the combination fires with the last.
    Sequence {
        of: Vec<Detector>,
    },
}

/// Where gripper_stall reads the jaw opening.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum OpeningSource {
    #[default]
    Proprioception,
    FrontCamera,
}

fn closed_below() -> f64 {
    0.05
}
fn moving_above() -> f64 {
    0.05
}
fn half() -> f64 {
    0.5
}

impl Detector {
    pub fn kind(&self) -> &'static str {
        match self {
            Detector::GripperStall { .. } => "gripper_stall",
            Detector::ObjectInRegion { .. } => "object_in_region",
            Detector::RobotInRegion { .. } => "robot_in_region",
            Detector::Classified {} => "classified",
            Detector::PolicyDone {} => "policy_done",
            Detector::All { .. } => "all",
            Detector::Any { .. } => "any",
            Detector::Sequence { .. } => "sequence",
        }
    }
    /// Whether the tree reads the jaw opening from the front camera (a gripper_stall with
    /// `opening: front_camera`), which needs a jaw gauge.
    pub fn reads_front_camera(&self) -> bool {
        match self {
            Detector::GripperStall { opening, .. } => *opening == OpeningSource::FrontCamera,
            Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => {
                of.iter().any(Detector::reads_front_camera)
            }
            _ => false,
        }
    }
}

/// What an episode is worth to the optimiser.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
#[schemars(tag = "kind")]
pub enum Reward {
    /// Minimise completion time in seconds; a failed or timed-out episode scores `failure_value`.
    CompletionTime { timeout_s: f64, failure_value: f64 },
}

/// The speed dimensions the optimiser may scale: a time-invariant gain per axis multiplies the
/// policy's output before it reaches the thrusters.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Speed {
    #[serde(default = "paper_axes")]
    pub dimensions: Vec<Axis>,
    /// The gain every dimension has when a trial does not set it.
    #[serde(default = "defaults::one")]
    pub base: f64,
}
fn paper_axes() -> Vec<Axis> {
    Axis::PAPER.to_vec()
}
impl Speed {
    /// The per-axis gains (surge, sway, heave, roll, pitch, yaw) of a trial that sets `params`:
    /// each tuned dimension at `base` unless set, the others at 1.
    pub fn gains(&self, params: &[(Axis, f64)]) -> [f64; 6] {
        let mut g = [1.0; 6];
        for a in &self.dimensions {
            g[a.action_index()] = self.base;
        }
        for (a, v) in params {
            g[a.action_index()] = *v;
        }
        g
    }
}

impl Default for Speed {
    fn default() -> Self {
        Speed { dimensions: paper_axes(), base: 1.0 }
    }
}

/// Limits enforced every control tick; a violation ends the episode as faulted.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Safety {
    /// Deepest the robot's centre may go below the surface, metres (default: the pool's depth).
    #[serde(default)]
    pub max_depth_m: Option<f64>,
    /// The robot must stay inside this box (default: the pool less 0.1 m).
    #[serde(default)]
    pub geofence: Option<Region>,
    /// Largest normalised thrust command after speed scaling, in (0, 1].
    #[serde(default = "defaults::one")]
    pub thrust_cap: f64,
}
impl Default for Safety {
    fn default() -> Self {
        Safety { max_depth_m: None, geofence: None, thrust_cap: 1.0 }
    }
}

impl Safety {
    /// The depth limit in a pool `pool_depth_m` deep.
    pub fn max_depth(&self, pool_depth_m: f64) -> f64 {
        self.max_depth_m.unwrap_or(pool_depth_m)
    }
}

/// Behaviour-cloning settings. Every default is the paper's; a smaller encoder and image make
/// training practical on a CPU (the shipped tasks use width 16 at 96x96).
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Training {
    /// Scripted demonstrations `aquabot demos collect` records when `--episodes` is not given.
    #[serde(default = "training::demos")]
    pub demos: u32,
    /// The scripted expert's hand noise while demonstrations are recorded (default: its
    /// policy's `action_noise`). More noise takes the demonstrator off its own path and records
    /// how it recovers, the states a cloned policy drifts into (DART, Laskey et al. 2017).
    #[serde(default)]
    pub demo_action_noise: Option<f64>,
    /// Who records the demonstrations (`demos collect`): by default the task's own policy, which
    /// must then be a scripted expert. A task whose policy is the learned one (`bc`, as trash
    /// sorting and rescue, so that campaigns and transfer run the learned policy) names its
    /// demonstrator here.
    #[serde(default)]
    pub demonstrator: Option<Policy>,
    /// Channels of the encoder's first stage: 64 is ResNet-18's, as in the paper.
    #[serde(default = "training::encoder_width")]
    pub encoder_width: u32,
    /// Side of the square image each camera's frame is resized to (the paper: 224).
    #[serde(default = "training::image")]
    pub image: u32,
    /// Frames per camera the policy sees: the newest and the ones before it, at 10 Hz.
    #[serde(default = "training::obs_horizon")]
    pub obs_horizon: u32,
    /// Actions predicted per observation, at 10 Hz.
    #[serde(default = "training::action_horizon")]
    pub action_horizon: u32,
    #[serde(default = "training::epochs")]
    pub epochs: u32,
    #[serde(default = "training::batch")]
    pub batch: u32,
    /// Adam's peak learning rate (warm-up, then cosine decay).
    #[serde(default = "training::lr")]
    pub lr: f64,
    /// The loss on the continuous action components (the gripper's buttons always use binary
    /// cross-entropy).
    #[serde(default)]
    pub loss: BcLoss,
    /// Consecutive samples per clip in a batch: frames that neighbouring samples share are
    /// encoded once (1: independent samples).
    #[serde(default = "training::window")]
    pub window: u32,
    /// Fraction of episodes held out for validation.
    #[serde(default = "training::validation")]
    pub validation: f64,
    /// Proprioceptive signals the policy takes beside the images, normalised with the dataset's
    /// statistics (the paper: none). Depth tells the height above a pool floor that images show
    /// only through perspective; the gripper's opening tells whether it is already closing.
    #[serde(default)]
    pub proprioception: Vec<ProprioSignal>,
    /// Domain randomisation: each demonstration (scripted or DAgger) draws these numbers of the
    /// task's world uniformly from their ranges, seeded by its episode, e.g.
    /// `{current_mps: [0.0, 0.15], current_heading_deg: [0, 360]}`; the episode's `source` says
    /// what it drew.
    #[serde(default)]
    pub randomise: BTreeMap<Disturbance, Range2>,
    /// What turns the encoded observations into actions: the paper's MLP, Diffusion Policy
    /// (Chi et al. 2023) or ACT (Zhao et al. 2023), all on the same trunk.
    #[serde(default)]
    pub decoder: Decoder,
    /// How the gripper's open and close components are learned: as buttons (logits, pressed when
    /// p > 0.5) or, the paper's way, as two more continuous components.
    #[serde(default)]
    pub gripper: GripperOutput,
    /// The diffusion decoder's settings (used with `decoder: diffusion`).
    #[serde(default)]
    pub diffusion: DiffusionSettings,
    /// The ACT decoder's settings (used with `decoder: act`).
    #[serde(default)]
    pub act: ActSettings,
}

impl Default for Training {
    fn default() -> Self {
        Training {
            demos: training::demos(),
            demo_action_noise: None,
            demonstrator: None,
            encoder_width: training::encoder_width(),
            image: training::image(),
            obs_horizon: training::obs_horizon(),
            action_horizon: training::action_horizon(),
            epochs: training::epochs(),
            batch: training::batch(),
            lr: training::lr(),
            loss: BcLoss::default(),
            window: training::window(),
            validation: training::validation(),
            proprioception: Vec::new(),
            randomise: BTreeMap::new(),
            decoder: Decoder::default(),
            gripper: GripperOutput::default(),
            diffusion: DiffusionSettings::default(),
            act: ActSettings::default(),
        }
    }
}

/// The BC policy's decoder: what maps the trunk's keypoints (over the observation horizon) to the
/// next `action_horizon` actions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Decoder {
    /// A 3-layer MLP (hidden 64, LeakyReLU): the paper's choice.
    #[default]
    Mlp,
    /// Diffusion Policy: a 1-D temporal U-Net over the action sequence, FiLM-conditioned on the
    /// observation, trained as DDPM (epsilon prediction, squared-cosine schedule) and sampled by
    /// DDIM.
    Diffusion,
    /// ACT: a transformer encoder-decoder predicting the action chunk, a CVAE latent while
    /// training and the zero latent at inference.
    Act,
}

impl Decoder {
    pub fn name(self) -> &'static str {
        match self {
            Decoder::Mlp => "mlp",
            Decoder::Diffusion => "diffusion",
            Decoder::Act => "act",
        }
    }
}

/// How the gripper's two components (open, close) are learned.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GripperOutput {
    /// Buttons on the operator's pad: logits with binary cross-entropy, pressed when p > 0.5.
    #[default]
    Buttons,
    /// Two more continuous components, regressed (or diffused) like the others: the paper's way.
    Continuous,
}

/// Diffusion Policy's settings. The defaults are a CPU size; the original's image policy uses
/// `down_dims: [512, 1024, 2048]`, `step_embed: 128` (facts.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DiffusionSettings {
    /// Channels of the U-Net's levels; each level after the first halves the time axis.
    #[serde(default = "DiffusionSettings::down_dims")]
    pub down_dims: Vec<u32>,
    /// Temporal convolution kernel (the original: 5).
    #[serde(default = "DiffusionSettings::kernel")]
    pub kernel: u32,
    /// Size of the diffusion step's sinusoidal embedding.
    #[serde(default = "DiffusionSettings::step_embed")]
    pub step_embed: u32,
    /// DDPM noise levels in training (the original: 100).
    #[serde(default = "DiffusionSettings::train_steps")]
    pub train_steps: u32,
    /// DDIM steps at inference (the original: 8-16 on real robots); a `bc` policy may override it.
    #[serde(default = "DiffusionSettings::inference_steps")]
    pub inference_steps: u32,
}

impl DiffusionSettings {
    fn down_dims() -> Vec<u32> {
        vec![64, 128, 256]
    }
    fn kernel() -> u32 {
        5
    }
    fn step_embed() -> u32 {
        64
    }
    fn train_steps() -> u32 {
        100
    }
    fn inference_steps() -> u32 {
        10
    }
}

impl Default for DiffusionSettings {
    fn default() -> Self {
        DiffusionSettings {
            down_dims: Self::down_dims(),
            kernel: Self::kernel(),
            step_embed: Self::step_embed(),
            train_steps: Self::train_steps(),
            inference_steps: Self::inference_steps(),
        }
    }
}

/// ACT's settings. The defaults are a CPU size; the original: `dim: 512`, `heads: 8`,
/// `feedforward: 3200`, 4 encoder and 7 decoder layers (LeRobot uses 1), latent 32, KL weight 10
/// (facts.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ActSettings {
    /// The transformer's model width.
    #[serde(default = "ActSettings::dim")]
    pub dim: u32,
    #[serde(default = "ActSettings::heads")]
    pub heads: u32,
    /// Width of each layer's feed-forward part.
    #[serde(default = "ActSettings::feedforward")]
    pub feedforward: u32,
    #[serde(default = "ActSettings::encoder_layers")]
    pub encoder_layers: u32,
    #[serde(default = "ActSettings::decoder_layers")]
    pub decoder_layers: u32,
    /// Size of the CVAE's style latent (the original: 32).
    #[serde(default = "ActSettings::latent")]
    pub latent: u32,
    /// Weight of the KL term (the original: 10).
    #[serde(default = "ActSettings::kl_weight")]
    pub kl_weight: f64,
    #[serde(default = "ActSettings::dropout")]
    pub dropout: f64,
}

impl ActSettings {
    fn dim() -> u32 {
        128
    }
    fn heads() -> u32 {
        4
    }
    fn feedforward() -> u32 {
        512
    }
    fn encoder_layers() -> u32 {
        2
    }
    fn decoder_layers() -> u32 {
        1
    }
    fn latent() -> u32 {
        32
    }
    fn kl_weight() -> f64 {
        10.0
    }
    fn dropout() -> f64 {
        0.1
    }
}

impl Default for ActSettings {
    fn default() -> Self {
        ActSettings {
            dim: Self::dim(),
            heads: Self::heads(),
            feedforward: Self::feedforward(),
            encoder_layers: Self::encoder_layers(),
            decoder_layers: Self::decoder_layers(),
            latent: Self::latent(),
            kl_weight: Self::kl_weight(),
            dropout: Self::dropout(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum BcLoss {
    /// Mean squared error on the normalised actions (the paper).
    #[default]
    Mse,
    /// Mean absolute error on the normalised actions.
    L1,
}

/// A proprioceptive signal a robot reports, as an input of the BC policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ProprioSignal {
    /// Depth below the surface from the pressure sensor, metres.
    Depth,
    /// The gripper's opening, 0 closed .. 1 open.
    GripperOpening,
    /// The gripper's opening rate, 1/s.
    GripperRate,
    /// Roll from the IMU, radians.
    Roll,
    /// Pitch from the IMU, radians.
    Pitch,
}

impl ProprioSignal {
    /// The name YAML spells it with.
    pub fn name(self) -> &'static str {
        match self {
            ProprioSignal::Depth => "depth",
            ProprioSignal::GripperOpening => "gripper_opening",
            ProprioSignal::GripperRate => "gripper_rate",
            ProprioSignal::Roll => "roll",
            ProprioSignal::Pitch => "pitch",
        }
    }
    /// This signal's value among a robot's readings.
    pub fn read(self, gripper_opening: f64, gripper_rate: f64, rpy_rad: [f64; 3], depth_m: f64) -> f64 {
        match self {
            ProprioSignal::Depth => depth_m,
            ProprioSignal::GripperOpening => gripper_opening,
            ProprioSignal::GripperRate => gripper_rate,
            ProprioSignal::Roll => rpy_rad[0],
            ProprioSignal::Pitch => rpy_rad[1],
        }
    }
}

mod training {
    //! The paper's behaviour-cloning settings, one function each because serde wants a path.
    pub fn demos() -> u32 {
        100
    }
    pub fn encoder_width() -> u32 {
        64
    }
    pub fn image() -> u32 {
        224
    }
    pub fn obs_horizon() -> u32 {
        2
    }
    pub fn action_horizon() -> u32 {
        1
    }
    pub fn epochs() -> u32 {
        50
    }
    pub fn batch() -> u32 {
        32
    }
    pub fn lr() -> f64 {
        1e-4
    }
    pub fn window() -> u32 {
        4
    }
    pub fn validation() -> f64 {
        0.1
    }
}
