//! The rig: the hardware around a task, as YAML. Which backend drives the robot, where the
//! localisation fix comes from, the marker on the robot's hull, and the two pool cameras (their
//! names, where their frames come from, and their calibrations).
//!
//! ```yaml
//! name: lab_pool
//! backend: mavlink           # sim | mavlink (ArduSub over MAVLink) | external (told by ask/tell)
//! mavlink: {url: "udpin:0.0.0.0:14550", mode: manual, gripper: {open_button: 9, close_button: 10}}
//! localisation: cameras      # cameras | emulated (sim only: ground truth plus noise)
//! marker: {id: 0, side_m: 0.30}
//! pool_cameras:
//!   - {name: pool_left, source: "rtsp://192.168.2.10/stream1", calibration: calib/pool_left.yaml}
//!   - {name: pool_right, source: "0", size: [640, 480], calibration: calib/pool_right.yaml}
//! onboard_cameras:           # a real vehicle's own (the simulator renders its own)
//!   - {camera: front, source: "udpsrc port=5600 ! ... ! appsink", latency_ms: 700}
//! ```
//!
//! A camera's `source` is `sim` (the simulator renders it), a device number (`"0"`), a URL
//! (`rtsp://`, `http://`) or a video file. `calibration` is an OpenCV YAML file written by
//! `aquabot calibrate rig` (intrinsics and the camera's pose in the pool frame), relative to the
//! rig file; a `sim` camera without one uses the simulator's exact camera.

use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The marker dictionary the default detector reads (OpenCV's `DICT_4X4_50`): ids 0..49.
pub const MARKER_IDS: u32 = 50;

#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RigSpec {
    /// Short identifier: lowercase letters, digits, `_` and `-`.
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub backend: RigBackend,
    #[serde(default)]
    pub localisation: LocalisationMode,
    #[serde(default)]
    pub marker: MarkerSpec,
    /// Exactly two: the localiser triangulates from a pair.
    pub pool_cameras: Vec<PoolCameraSpec>,
    /// The front camera's jaw gauge (`aquabot calibrate jaws`), for tasks whose gripper_stall
    /// reads `opening: front_camera`; relative to the rig file. The simulator fits its own when
    /// this is not given.
    #[serde(default)]
    pub jaw_gauge: Option<PathBuf>,
    /// The vehicle's link, for `backend: mavlink`.
    #[serde(default)]
    pub mavlink: Option<MavlinkSpec>,
    /// The vehicle's own cameras, for a real backend (the simulator renders its own): what
    /// camera-reading policies and detectors see on it.
    #[serde(default)]
    pub onboard_cameras: Vec<OnboardCameraSpec>,
    /// The water's depth at the pool (floor to surface), m. With it, a frame pair in which only
    /// one camera sees the marker still gives a (degraded) fix, its height from the depth sensor;
    /// without it, only fixes from both cameras. The simulator knows its pool's.
    #[serde(default)]
    pub pool_depth_m: Option<f64>,
}

/// How the topside reaches an ArduSub vehicle (BlueROV2 class) over MAVLink 2, as a ground
/// station does: MANUAL_CONTROL for the sticks, buttons for the gripper, HEARTBEAT both ways.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MavlinkSpec {
    /// `udpin:ADDR:PORT` (listen, as QGroundControl does on 14550: the vehicle sends to it),
    /// `udpout:ADDR:PORT` (send to a vehicle that listens), `udpbcast:ADDR:PORT`,
    /// `tcpout:ADDR:PORT` (connect to a TCP server: ArduSub SITL's 5760, a router's) or
    /// `tcpin:ADDR:PORT` (wait for the vehicle to connect).
    #[serde(default = "default_url")]
    pub url: String,
    /// Our system id: ArduSub takes MANUAL_CONTROL only from its SYSID_MYGCS (default 255).
    #[serde(default = "gcs_system_id")]
    pub system_id: u8,
    /// Our component id (190: a mission planner / ground station).
    #[serde(default = "gcs_component_id")]
    pub component_id: u8,
    /// The vehicle's system id (SYSID_THISMAV, default 1).
    #[serde(default = "one")]
    pub target_system: u8,
    #[serde(default = "one")]
    pub target_component: u8,
    /// MAVLink 2 signing (ArduSub's `signing setup`): a file, relative to the rig, holding the
    /// link's passphrase (its SHA-256 is the key, as MAVProxy and QGroundControl derive it) or the
    /// 32-byte key as 64 hex digits. With it every message sent is signed and only messages
    /// signed with the same key are taken.
    #[serde(default)]
    pub signing_key_file: Option<PathBuf>,
    /// The flight mode the vehicle is put in before each trial.
    #[serde(default)]
    pub mode: FlightMode,
    #[serde(default)]
    pub gripper: MavlinkGripper,
    /// Where depth comes from: VFR_HUD's altitude (negative underwater) or the external
    /// pressure sensor's SCALED_PRESSURE2.
    #[serde(default)]
    pub depth: DepthSource,
    /// Telemetry silent this long is a lost link: neutral sticks at once, the trial a fault.
    #[serde(default = "link_timeout_ms")]
    pub link_timeout_ms: u64,
    /// The control loop silent this long (no command from the engine) is a stalled loop:
    /// neutral sticks at once, the trial a fault.
    #[serde(default = "control_timeout_ms")]
    pub control_timeout_ms: u64,
    /// MANUAL_CONTROL messages per second (the engine's newest command, repeated).
    #[serde(default = "command_hz")]
    pub command_hz: f64,
    /// Seconds to wait for the vehicle's first HEARTBEAT and for each command's ACK.
    #[serde(default = "connect_timeout_s")]
    pub connect_timeout_s: f64,
}

fn default_url() -> String {
    "udpin:0.0.0.0:14550".into()
}
fn gcs_system_id() -> u8 {
    255
}
fn gcs_component_id() -> u8 {
    190
}
fn one() -> u8 {
    1
}
fn link_timeout_ms() -> u64 {
    500
}
fn control_timeout_ms() -> u64 {
    250
}
fn command_hz() -> f64 {
    50.0
}
fn connect_timeout_s() -> f64 {
    10.0
}

/// ArduSub's flight modes a campaign may use (HEARTBEAT.custom_mode numbers).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FlightMode {
    /// Direct pilot control (19).
    #[default]
    Manual,
    /// Self-levelling attitude (0).
    Stabilize,
    /// Holds depth when heave is neutral (ALT_HOLD, 2).
    DepthHold,
}

impl FlightMode {
    /// ArduSub's custom mode number.
    pub fn custom_mode(self) -> u32 {
        match self {
            FlightMode::Manual => 19,
            FlightMode::Stabilize => 0,
            FlightMode::DepthHold => 2,
        }
    }
    pub fn from_custom_mode(mode: u32) -> Option<FlightMode> {
        [FlightMode::Manual, FlightMode::Stabilize, FlightMode::DepthHold].into_iter().find(|m| m.custom_mode() == mode)
    }
    pub fn name(self) -> &'static str {
        match self {
            FlightMode::Manual => "manual",
            FlightMode::Stabilize => "stabilize",
            FlightMode::DepthHold => "depth_hold",
        }
    }
}

/// The gripper as ArduSub drives it: joystick buttons whose functions (BTNn_FUNCTION, e.g.
/// servo_N_min / servo_N_max) open and close it, and the servo output that reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MavlinkGripper {
    /// Button (0-31) held while the policy opens the jaws.
    #[serde(default = "open_button")]
    pub open_button: u8,
    /// Button (0-31) held while the policy closes the jaws.
    #[serde(default = "close_button")]
    pub close_button: u8,
    /// SERVO_OUTPUT_RAW channel (1-16) of the gripper's servo: its PWM is read as the jaw
    /// opening.
    #[serde(default = "servo_channel")]
    pub servo_channel: u8,
    /// Whether that PWM follows the jaws' actual position. On ArduSub it is the commanded
    /// output, not a sensor: the jaws stopped on an object read as still closing, so a
    /// `gripper_stall` reading it cannot see a grasp. True only for a gripper with position
    /// feedback on that channel (or `aquabot sim serve`, which reports its jaws there);
    /// otherwise judge the jaws from the front camera (`opening: front_camera`).
    #[serde(default)]
    pub position_feedback: bool,
    /// PWM (us) of the servo with the jaws closed and fully open.
    #[serde(default = "closed_pwm")]
    pub closed_pwm: u16,
    #[serde(default = "open_pwm")]
    pub open_pwm: u16,
}

fn open_button() -> u8 {
    9
}
fn close_button() -> u8 {
    10
}
fn servo_channel() -> u8 {
    9
}
fn closed_pwm() -> u16 {
    1100
}
fn open_pwm() -> u16 {
    1900
}

impl Default for MavlinkGripper {
    fn default() -> Self {
        MavlinkGripper {
            open_button: open_button(),
            close_button: close_button(),
            servo_channel: servo_channel(),
            closed_pwm: closed_pwm(),
            open_pwm: open_pwm(),
            position_feedback: false,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DepthSource {
    #[default]
    VfrHud,
    ScaledPressure2,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RigBackend {
    /// The embedded simulator.
    #[default]
    Sim,
    /// An ArduSub vehicle over MAVLink (its link in `mavlink:`).
    Mavlink,
    /// A vehicle the engine does not drive (trials told through `aquabot ask`/`tell`). The rig
    /// validates and its cameras stream; campaigns refuse it.
    External,
}

impl RigBackend {
    pub fn name(self) -> &'static str {
        match self {
            RigBackend::Sim => "sim",
            RigBackend::Mavlink => "mavlink",
            RigBackend::External => "external",
        }
    }
}

/// Where the robot's pose fix comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LocalisationMode {
    /// Ground truth plus calibrated noise (simulator only; fast).
    #[default]
    Emulated,
    /// The pool cameras through `perception::localise` (ArUco, triangulation, IMU fusion).
    Cameras,
}

impl LocalisationMode {
    pub fn name(self) -> &'static str {
        match self {
            LocalisationMode::Emulated => "emulated",
            LocalisationMode::Cameras => "cameras",
        }
    }
}

/// The ArUco marker (`DICT_4X4_50`) on the hull's top.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MarkerSpec {
    #[serde(default)]
    pub id: u32,
    /// Side of the printed marker (its black border included), m.
    #[serde(default = "marker_side")]
    pub side_m: f64,
    /// Where the marker's centre is in the vehicle's body frame (x forward, y left, z up from
    /// its centre of gravity), m: the fix is the body origin's position. Default: the origin.
    #[serde(default)]
    pub centre_body_m: [f64; 3],
}

fn marker_side() -> f64 {
    aquabot_types::marker::HULL_MARKER_SIDE_M
}

impl Default for MarkerSpec {
    fn default() -> Self {
        MarkerSpec { id: aquabot_types::marker::HULL_MARKER_ID as u32, side_m: marker_side(), centre_body_m: [0.0; 3] }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoolCameraSpec {
    /// With a `sim` source: the simulator's camera, `pool_left` or `pool_right`.
    pub name: String,
    /// `sim`, a device number (`"0"`), a URL (`rtsp://...`, `http://...`) or a video file.
    pub source: String,
    /// Frames are resized to this [width, height] before detection (default: as they come).
    #[serde(default)]
    pub size: Option<[usize; 2]>,
    /// The camera's calibration file (OpenCV YAML from `aquabot calibrate rig`), relative to the
    /// rig file. Required unless the source is `sim` (then: the simulator's exact camera).
    #[serde(default)]
    pub calibration: Option<PathBuf>,
}

impl PoolCameraSpec {
    pub fn is_sim(&self) -> bool {
        self.source == "sim"
    }
}

/// One of the vehicle's own cameras on a real rig, e.g. BlueOS's front camera as a GStreamer
/// pipeline, or `aquabot sim serve --cameras front`'s MJPEG URL.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OnboardCameraSpec {
    /// Which of the vehicle's cameras this is (policies and detectors name them so).
    pub camera: crate::task::CameraName,
    /// A device number (`"0"`), a URL (`http://`, `rtsp://`), a GStreamer pipeline or a file:
    /// whatever OpenCV's `VideoCapture` opens.
    pub source: String,
    /// How old a frame is when it arrives, ms: its capture time is its arrival less this (the
    /// paper's vehicle: front about 700, top about 100; measure your own).
    pub latency_ms: f64,
    /// Frames are resized to this [width, height] as they arrive (default: as they come;
    /// policies resize to their own input anyway).
    #[serde(default)]
    pub size: Option<[usize; 2]>,
}

/// The names of the simulator's pool cameras, in the localiser's order.
pub const SIM_POOL_CAMERAS: [&str; 2] = ["pool_left", "pool_right"];
