//! What a robot says and is told: the 8-D action and its command, camera frames, proprioception,
//! the localisation fix, the simulator's ground truth, faults. Plain data, shared by every layer;
//! the `Robot` trait that carries it lives in `aquabot-robot`.
//!
//! The action is the paper's 8-D normalised one (surge, sway, heave, roll, pitch, yaw, gripper
//! open, gripper close), scaled per axis by the trial's speed gains: force/torque control, not
//! position control.

/// Index of each component in the 8-D action.
pub mod action {
    pub const SURGE: usize = 0;
    pub const SWAY: usize = 1;
    pub const HEAVE: usize = 2;
    pub const ROLL: usize = 3;
    pub const PITCH: usize = 4;
    pub const YAW: usize = 5;
    pub const OPEN: usize = 6;
    pub const CLOSE: usize = 7;
    pub const DIM: usize = 8;
}

/// A command held until the next one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// The policy's 8-D action: motion components in [-1, 1], gripper open/close in [0, 1].
    pub action: [f64; action::DIM],
    /// Per-axis speed gains (surge, sway, heave, roll, pitch, yaw) applied to the motion part.
    pub speed_gains: [f64; 6],
    /// Largest thrust any thruster may give, as a fraction of its maximum (the task's safety
    /// limit), enforced by the backend at the thrusters.
    pub thrust_cap: f64,
}

impl Command {
    pub const IDLE: Command = Command { action: [0.0; action::DIM], speed_gains: [1.0; 6], thrust_cap: 1.0 };

    /// The motion command after speed scaling: what the thrusters are asked for (may exceed 1,
    /// in which case the thrusters saturate).
    pub fn scaled_motion(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.action[i] * self.speed_gains[i])
    }

    /// Gripper rate in [-1, 1]: +1 opens, -1 closes.
    pub fn gripper_rate(&self) -> f64 {
        (self.action[action::OPEN] - self.action[action::CLOSE]).clamp(-1.0, 1.0)
    }
}

/// The cameras a robot may offer. `Top` and `Front` are on the robot; the pool cameras look at it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CameraId {
    Top,
    Front,
    PoolLeft,
    PoolRight,
}

impl CameraId {
    pub const ALL: [CameraId; 4] = [CameraId::Top, CameraId::Front, CameraId::PoolLeft, CameraId::PoolRight];
    pub fn name(self) -> &'static str {
        match self {
            CameraId::Top => "top",
            CameraId::Front => "front",
            CameraId::PoolLeft => "pool_left",
            CameraId::PoolRight => "pool_right",
        }
    }
}

/// The JPEG quality frames are kept at wherever they are stored or streamed: demonstration
/// datasets, frames imported from videos, and the cameras `sim serve` streams.
pub const FRAME_JPEG_QUALITY: i32 = 90;

/// An RGB image, 8 bits per channel, row-major, with when it was captured and when it arrived.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub camera: CameraId,
    pub width: usize,
    pub height: usize,
    /// `width * height * 3` bytes, RGB.
    pub rgb: Vec<u8>,
    /// Robot time when the image was exposed.
    pub captured_s: f64,
    /// Robot time when it became available to the controller (captured + latency).
    pub available_s: f64,
}

/// What the vehicle reports about itself.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Proprioception {
    pub t_s: f64,
    /// 0 closed .. 1 fully open.
    pub gripper_opening: f64,
    /// d opening / dt, 1/s.
    pub gripper_rate: f64,
    /// Roll, pitch, yaw from the IMU (yaw = compass heading), radians.
    pub rpy_rad: [f64; 3],
    /// Body angular rates p, q, r, rad/s.
    pub rates_radps: [f64; 3],
    /// Depth below the surface, metres, from the pressure sensor.
    pub depth_m: f64,
}

/// Quality of a localisation fix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixQuality {
    /// Both pool cameras see the robot.
    Good,
    /// One camera lost: position from the other and the depth sensor.
    Degraded,
    /// No camera sees the robot: no position.
    None,
}

impl FixQuality {
    pub fn name(self) -> &'static str {
        match self {
            FixQuality::Good => "good",
            FixQuality::Degraded => "degraded",
            FixQuality::None => "none",
        }
    }
}

/// The pose estimate from pool-camera localisation fused with IMU attitude and compass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEstimate {
    pub t_s: f64,
    /// Position in the pool frame (x, y horizontal, z up from the floor), metres.
    pub position_m: [f64; 3],
    pub rpy_rad: [f64; 3],
    pub quality: FixQuality,
}

/// Ground truth, for tests, scripted experts and success detectors only.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundTruth {
    pub t_s: f64,
    pub position_m: [f64; 3],
    pub rpy_rad: [f64; 3],
    /// Body-frame linear (u, v, w) and angular (p, q, r) velocity.
    pub velocity_body: [f64; 6],
    pub objects: Vec<ObjectTruth>,
    /// Name of the object held between the jaws, if any.
    pub held: Option<String>,
    /// Where the middle of the jaws is, in the pool frame.
    pub jaw_center_m: [f64; 3],
}

#[derive(Clone, Debug, PartialEq)]
pub struct ObjectTruth {
    pub name: String,
    pub category: String,
    pub position_m: [f64; 3],
    pub yaw_rad: f64,
    pub velocity_mps: [f64; 3],
    pub resting_on_floor: bool,
    /// Where it can be held (a humanoid's forearms), pool frame; empty: by its centre.
    pub grips: Vec<GripTruth>,
}

/// A place to hold an object by: the point to bring between the jaws and the heading the jaws
/// must face there.
#[derive(Clone, Debug, PartialEq)]
pub struct GripTruth {
    pub position_m: [f64; 3],
    pub yaw_rad: f64,
}

/// Why a robot stopped being usable mid-episode. Faults end an episode as a result, not a crash.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Fault {
    #[error("numerical fault: the state became {0}")]
    NonFinite(String),
    #[error("runaway: {0}")]
    Runaway(String),
    #[error("left the pool: {0}")]
    LeftPool(String),
    #[error("link lost: {0}")]
    LinkLost(String),
    /// The control loop stopped commanding the vehicle (a real backend's watchdog saw it).
    #[error("control stalled: {0}")]
    ControlStalled(String),
}

/// Which kind of robot acted in a trial, as `aquabot_trials.backend` records it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Backend {
    /// The embedded simulator.
    Sim,
    /// A vehicle over MAVLink (ArduSub), or the simulator served behind it.
    Mavlink,
    /// A robot the engine does not drive: a trial told through ask/tell (a person, another tool).
    External,
}

impl Backend {
    /// The name stored with each trial.
    pub const fn name(self) -> &'static str {
        match self {
            Backend::Sim => "sim",
            Backend::Mavlink => "mavlink",
            Backend::External => "external",
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How a robot's time passes, which decides the engine's clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TimeBase {
    /// Time moves only when the engine advances the robot (a simulator in-process): the engine
    /// may run it faster than real time, or pace it.
    Stepped,
    /// The robot moves in real time whatever the engine does (a vehicle): the wall clock.
    RealTime,
}

/// Errors of robot operations other than faults.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RobotError {
    #[error("{backend} does not support {what}")]
    Unsupported { backend: Backend, what: &'static str },
    #[error("robot faulted: {0}")]
    Faulted(#[from] Fault),
    #[error("bad scene: {0}")]
    Scene(String),
    /// A real vehicle could not be reached or set up (its link, arming, mode).
    #[error("cannot reach the vehicle: {0}")]
    Connect(String),
    /// One of the vehicle's own camera streams failed or ended.
    #[error("camera `{camera}`: {message}")]
    Camera { camera: &'static str, message: String },
}
