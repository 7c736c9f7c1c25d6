//! The `Robot` trait: the only way the engine touches a vehicle, simulated or real, and the
//! factory through which workflows get one.
//!
//! What a policy may see: timestamped camera frames (each camera with its own latency),
//! proprioception (gripper opening and rate, IMU attitude and rates, depth, compass) and the pose
//! estimate from pool-camera localisation. What it may do: the 8-D normalised action, scaled per
//! axis by the trial's speed gains (`aquabot_types::Command`).
//!
//! What only a simulator can do (ground truth, placing a scene) is not part of [`Robot`]: it is
//! the [`Simulation`] extension, which a backend offers through [`Robot::simulation`] or not at
//! all. Learned policies never get it; scripted experts, scene resets and some success detectors
//! ask for it, and a task that needs it is refused on a backend without it.
//!
//! Backends implement [`Robot`] (the simulator in `aquabot-sim`, ArduSub in `aquabot-mavlink`); workflows
//! get theirs from a [`RobotFactory`] chosen by the rig (`aquabot-backends`), never by name.

use aquabot_spec::rig::LocalisationMode;
use aquabot_spec::task::Scene;
pub use aquabot_types::{
    action, Backend, CameraId, Command, Fault, FixQuality, Frame, GripTruth, GroundTruth, ObjectTruth, PoseEstimate,
    Proprioception, RobotError,
};

/// A vehicle the engine can drive.
pub trait Robot: Send {
    /// Which kind of robot this is, as recorded with each trial.
    fn backend(&self) -> Backend;
    /// Robot time now, seconds.
    fn time_s(&self) -> f64;
    /// Sets the command held until the next call.
    fn send(&mut self, cmd: &Command) -> Result<(), RobotError>;
    /// Lets `dt_s` of robot time pass. The simulator integrates its dynamics; a real backend
    /// services its link (time itself passes on the engine's wall clock).
    fn advance(&mut self, dt_s: f64) -> Result<(), RobotError>;
    fn proprioception(&mut self) -> Proprioception;
    /// The newest localisation fix available now.
    fn pose_estimate(&mut self) -> PoseEstimate;
    /// The newest frame of `camera` that has arrived by now (latency included), if any.
    fn frame(&mut self, camera: CameraId) -> Option<&Frame>;
    /// Asks the backend to capture `cameras` from now on (rendering costs time in the sim).
    fn stream_cameras(&mut self, cameras: &[CameraId]);
    /// The fault that stopped the robot, if any.
    fn fault(&self) -> Option<Fault>;
    /// The engine stops commanding for a while (an episode ended): a real backend holds still
    /// (neutral commands) and does not take the silence for a stalled control loop. A
    /// simulator, whose time stops with the engine, needs nothing.
    fn hold(&mut self) {}
    /// What the vehicle has said since the last call, as (severity, text): a real vehicle's
    /// status messages (MAVLink STATUSTEXT). The engine records them with the trial.
    fn take_status_texts(&mut self) -> Vec<(String, String)> {
        Vec::new()
    }
    /// After a fault, waits until the robot can run the next trial (a real vehicle: its link
    /// back, armed again), or says why it cannot. A simulator's next scene clears its faults.
    fn recover(&mut self) -> Result<(), RobotError> {
        Ok(())
    }
    /// The simulator's extension, where this backend is a simulator.
    fn simulation(&self) -> Option<&dyn Simulation> {
        None
    }
    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        None
    }
    /// Ground truth where the backend knows it (the simulator); `None` on real vehicles.
    fn privileged(&self) -> Option<GroundTruth> {
        self.simulation().filter(|s| s.has_scene()).map(Simulation::ground_truth)
    }
}

/// A pose fix from outside the vehicle (a real rig's pool cameras), made on its own thread so
/// the control loop only reads it.
pub trait PoseFeed: Send {
    /// The newest fix; `imu` is the vehicle's newest reading, for the feed to fuse with.
    fn latest(&mut self, imu: &Proprioception) -> PoseEstimate;
}

/// A camera of the vehicle's own that does not come over its telemetry link (a real vehicle's
/// video stream), decoded on its own thread so the control loop only takes the newest.
pub trait FrameFeed: Send {
    /// The newest frame that arrived since the last call, if any (its times are the caller's to
    /// set: the feed knows only when it arrived). An `Err` ([`RobotError::Camera`]) says the
    /// stream stopped, and why.
    fn take_newest(&mut self) -> Result<Option<Frame>, RobotError>;
}

/// What only a simulator can do.
pub trait Simulation {
    /// Whether a scene has been placed (before that there is nothing to be true about).
    fn has_scene(&self) -> bool;
    /// Where everything is, exactly: for tests, scripted experts and success detectors only.
    fn ground_truth(&self) -> GroundTruth;
    /// Places robot and objects per the scene, drawn from `seed`; with `object_in_gripper`, that
    /// object starts held.
    fn reset_scene(&mut self, scene: &Scene, seed: u64, object_in_gripper: Option<&str>) -> Result<(), RobotError>;
    /// A person hands the robot an object (the one named, else the scene's first) between its
    /// jaws, which close on it: what a pool-side helper does for a real vehicle. Returns its name.
    fn hand_object(&mut self, name: Option<&str>) -> Result<String, RobotError>;
    /// Renders `camera` as it sees now, outside its frame rate and latency (training images).
    fn render_now(&mut self, camera: CameraId) -> Option<Frame>;
    /// What a localiser of this robot's pool cameras is built from (their exact calibration,
    /// where the rig gives none), once a scene is placed.
    fn localiser_setup(&self) -> Option<aquabot_types::LocaliserSetup>;
}

/// Places a scene on a robot that can (a simulator), else says why not.
pub fn reset_scene(
    robot: &mut dyn Robot,
    scene: &Scene,
    seed: u64,
    object_in_gripper: Option<&str>,
) -> Result<(), RobotError> {
    let backend = robot.backend();
    robot
        .simulation_mut()
        .ok_or(RobotError::Unsupported { backend, what: "scene resets (a simulator places scenes)" })?
        .reset_scene(scene, seed, object_in_gripper)
}

/// Settings a workflow may ask of the robot it is given, beyond what the rig says.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotRequest {
    /// Square resolution of the onboard cameras where the backend renders them (the simulator);
    /// `None`: the backend's default.
    pub onboard_resolution: Option<usize>,
    /// Overrides the rig's localisation (`aquabot run --localisation`).
    pub localisation: Option<LocalisationMode>,
}

/// Where workflows get their robot: chosen by the rig's backend, never named by the engine.
pub trait RobotFactory: Send + Sync {
    /// The backend's name, as each robot it builds reports it.
    fn backend(&self) -> Backend;
    /// How time passes for the robots it builds (the engine's clock follows it).
    fn time_base(&self) -> aquabot_types::TimeBase;
    /// How the robots it builds localise (recorded with each trial).
    fn localisation(&self) -> LocalisationMode;
    /// Square resolution of the onboard cameras the robots it builds render.
    fn onboard_resolution(&self) -> usize;
    /// A robot, ready for its first scene or reset.
    fn build(&self) -> Result<Box<dyn Robot>, RobotError>;
    /// Front-camera frames of the jaws alone at known openings (0..1), for fitting a jaw gauge:
    /// what a calibration session records. `None`: this backend cannot make them (a real vehicle
    /// needs the rig's `jaw_gauge:` file).
    fn jaw_calibration_frames(&self, scene: &Scene) -> Result<Option<Vec<(Frame, f64)>>, RobotError>;
}
