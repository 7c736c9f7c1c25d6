//! The rig: the hardware around a task, as YAML. Which backend drives the robot, where the
//! localisation fix comes from, the marker on the robot's hull, and the two pool cameras (their
//! names, where their frames come from, and their calibrations).
//!
//! ```yaml
//! name: lab_pool
//! backend: external          # sim | external (a real vehicle; its backends are planned)
//! localisation: cameras      # cameras | emulated (sim only: ground truth plus noise)
//! marker: {id: 0, side_m: 0.30}
//! pool_cameras:
//!   - {name: pool_left, source: "rtsp://192.168.2.10/stream1", calibration: calib/pool_left.yaml}
//!   - {name: pool_right, source: "0", size: [640, 480], calibration: calib/pool_right.yaml}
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
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RigBackend {
    /// The embedded simulator.
    #[default]
    Sim,
    /// A real vehicle (MAVLink or a vendor bridge). The rig validates and its cameras stream,
    /// but campaigns need a robot backend, which is planned.
    External,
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
}

fn marker_side() -> f64 {
    aquabot_types::marker::HULL_MARKER_SIDE_M
}

impl Default for MarkerSpec {
    fn default() -> Self {
        MarkerSpec { id: aquabot_types::marker::HULL_MARKER_ID as u32, side_m: marker_side() }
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

/// The names of the simulator's pool cameras, in the localiser's order.
pub const SIM_POOL_CAMERAS: [&str; 2] = ["pool_left", "pool_right"];
