//! The robot factory: the robot a rig names, built for the workflows that ask, and the
//! simulator-only tools that need both the simulator and perception.
//!
//! A rig's `backend:` picks the factory ([`for_rig`]); the engine sees only
//! [`aquabot_robot::RobotFactory`] and never names a backend. Two backends: the simulator, which
//! gets its pool-camera localisation from perception here (so neither the simulator nor the
//! engine depends on the other), and ArduSub vehicles over MAVLink ([`MavlinkRobots`]); and the
//! simulator served as such a vehicle ([`serve_sim`]).

pub mod feed;
pub mod stream;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};

use aquabot_mavlink::vehicle::{ServeHooks, ServeOptions, ServeStats};
use aquabot_mavlink::MavlinkRobot;
use aquabot_perception::calib::{save_intrinsics, IntrinsicsCalibration};
use aquabot_perception::localise::Localiser;
use aquabot_perception::rig::{rig_cameras, Survey, SurveyCamera, SurveyTarget, SurveyView};
use aquabot_perception::PerceptionError;
use aquabot_robot::{Robot, RobotFactory, RobotRequest, Simulation};
pub use aquabot_sim::factory::SimRobots;
use aquabot_sim::robot::{LocaliserBuilder, SimConfig, SimRobot};
use aquabot_spec::rig::{LocalisationMode, MavlinkSpec, RigBackend, RigSpec};
use aquabot_spec::task::Scene;
use aquabot_spec::Loaded;
use aquabot_types::rng::Rng;
use aquabot_types::{CameraId, Frame, PoolLocaliser, RobotError};

#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The rig names a backend that cannot connect a vehicle.
    #[error("{}: backend `external` is a vehicle the engine does not drive (trials told through \
             ask/tell): campaigns run on `backend: sim` or `backend: mavlink`", .rig.display())]
    NoVehicle { rig: PathBuf },
    /// The rig's pool cameras (calibration, pose) do not load.
    #[error("rig {}: {source}", .rig.display())]
    Rig { rig: PathBuf, source: PerceptionError },
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("the simulator has no pool cameras")]
    NoPoolCameras,
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    #[error(transparent)]
    Mavlink(aquabot_mavlink::MavlinkError),
}

fn io_err(path: &Path, source: std::io::Error) -> BackendError {
    BackendError::Io { path: path.to_path_buf(), source }
}

/// The simulated robot's default onboard camera resolution (square, pixels).
pub fn default_onboard_resolution() -> usize {
    SimConfig::default().onboard_resolution
}

/// The factory for a rig (`None`: the embedded simulator with its defaults), with a workflow's
/// request on top: the rig's localisation and calibration files, then the request's overrides.
pub fn for_rig(rig: Option<&Loaded<RigSpec>>, request: &RobotRequest) -> Result<Box<dyn RobotFactory>, BackendError> {
    let mut sim = SimConfig::default();
    if let Some(rig) = rig {
        match (rig.spec.backend, &rig.spec.mavlink) {
            (RigBackend::External, _) => return Err(BackendError::NoVehicle { rig: rig.path.clone() }),
            (RigBackend::Mavlink, Some(link)) => {
                let localisation = request.localisation.unwrap_or(rig.spec.localisation);
                return Ok(Box::new(MavlinkRobots { link: link.clone(), rig: rig.clone(), localisation }));
            }
            // The rig's check refuses `backend: mavlink` without its section.
            (RigBackend::Mavlink, None) => return Err(BackendError::NoVehicle { rig: rig.path.clone() }),
            (RigBackend::Sim, _) => {}
        }
        sim.localisation = rig.spec.localisation;
        if rig.spec.pool_cameras.iter().all(|c| c.calibration.is_some()) {
            let cameras =
                rig_cameras(rig, None).map_err(|source| BackendError::Rig { rig: rig.path.clone(), source })?;
            sim.pool_calibration = Some(cameras);
        }
    }
    if let Some(r) = request.onboard_resolution {
        sim.onboard_resolution = r;
    }
    if let Some(l) = request.localisation {
        sim.localisation = l;
    }
    Ok(Box::new(sim_robots(sim)))
}

/// The simulator's localisation pipeline: perception's localiser with the hull marker.
pub fn camera_localiser() -> LocaliserBuilder {
    LocaliserBuilder(Arc::new(|setup| {
        Localiser::from_setup(setup).map(|l| Box::new(l) as Box<dyn PoolLocaliser>).map_err(|e| e.to_string())
    }))
}

/// Simulated robots of `config`, with perception's localiser where it has none.
pub fn sim_robots(mut config: SimConfig) -> SimRobots {
    config.localiser.get_or_insert_with(camera_localiser);
    SimRobots::new(config)
}

/// Vehicles over MAVLink: each `build` connects, sets the rig's mode and arms, and opens the
/// rig's pool cameras for the fix.
pub struct MavlinkRobots {
    link: MavlinkSpec,
    rig: Loaded<RigSpec>,
    localisation: LocalisationMode,
}

impl RobotFactory for MavlinkRobots {
    fn backend(&self) -> aquabot_types::Backend {
        aquabot_types::Backend::Mavlink
    }
    fn time_base(&self) -> aquabot_types::TimeBase {
        aquabot_types::TimeBase::RealTime
    }
    fn localisation(&self) -> LocalisationMode {
        self.localisation
    }
    fn onboard_resolution(&self) -> usize {
        // The vehicle's cameras come as they are; this is what a frame is resized to for models.
        default_onboard_resolution()
    }
    fn build(&self) -> Result<Box<dyn Robot>, RobotError> {
        let key = match &self.link.signing_key_file {
            Some(f) => Some(
                aquabot_mavlink::link::SigningKey::from_file(&self.rig.resolve(f))
                    .map_err(|e| RobotError::Connect(e.to_string()))?,
            ),
            None => None,
        };
        let robot = MavlinkRobot::connect(&self.link, key.as_ref()).map_err(|e| RobotError::Connect(e.to_string()))?;
        let feed = feed::CameraFeed::open(&self.rig)
            .map_err(|e| RobotError::Connect(format!("pool cameras of {}: {e}", self.rig.path.display())))?;
        let mut robot = robot.with_pose_feed(Box::new(feed));
        for cam in &self.rig.spec.onboard_cameras {
            let id = match cam.camera {
                aquabot_spec::task::CameraName::Front => CameraId::Front,
                aquabot_spec::task::CameraName::Top => CameraId::Top,
            };
            let onboard = feed::OnboardFeed::open(cam, id).map_err(|e| {
                RobotError::Connect(format!("onboard camera `{}` of {}: {e}", id.name(), self.rig.path.display()))
            })?;
            robot = robot.with_camera(id, Box::new(onboard), cam.latency_ms / 1e3);
        }
        Ok(Box::new(robot))
    }
    fn jaw_calibration_frames(&self, _scene: &Scene) -> Result<Option<Vec<(Frame, f64)>>, RobotError> {
        Ok(None)
    }
}

/// How `aquabot sim serve` places its scene.
#[derive(Clone, Debug, Default)]
pub struct ServeScene {
    pub seed: u64,
    /// The object a person hands the robot before the first trial (held in the jaws).
    pub object_in_gripper: Option<String>,
}

/// Serves the simulator, with `scene` placed, as an ArduSub vehicle until `stop` or the
/// options' duration: `aquabot sim serve`. With `stream`, its `cameras` are published there as
/// MJPEG, each frame when the camera delivers it (latency included).
pub fn serve_sim(
    scene: &Scene,
    placed: &ServeScene,
    opts: ServeOptions,
    stop: &std::sync::atomic::AtomicBool,
    stream: Option<(&stream::MjpegServer, &[CameraId])>,
    hooks: &mut dyn ServeHooks,
) -> Result<ServeStats, BackendError> {
    let mut robot = SimRobot::new(SimConfig::default());
    robot.reset_scene(scene, placed.seed, placed.object_in_gripper.as_deref())?;
    let mut cams = CameraStream { server: None, cameras: Vec::new(), last: BTreeMap::new(), inner: hooks, error: None };
    if let Some((server, cameras)) = stream {
        robot.stream_cameras(cameras);
        cams.server = Some(server);
        cams.cameras = cameras.to_vec();
    }
    let stats =
        aquabot_mavlink::vehicle::serve_with(&mut robot, opts, stop, &mut cams).map_err(BackendError::Mavlink)?;
    match cams.error {
        Some(e) => Err(e.into()),
        None => Ok(stats),
    }
}

/// Publishes each new frame of the served robot's cameras, then calls the caller's hooks.
struct CameraStream<'a> {
    server: Option<&'a stream::MjpegServer>,
    cameras: Vec<CameraId>,
    last: BTreeMap<&'static str, f64>,
    inner: &'a mut dyn ServeHooks,
    error: Option<PerceptionError>,
}

impl ServeHooks for CameraStream<'_> {
    fn applied(&mut self, at: std::time::Instant, action: &[f64; aquabot_types::action::DIM]) {
        self.inner.applied(at, action);
    }
    fn ticked(&mut self, robot: &mut dyn Robot) {
        if let Some(server) = self.server {
            for cam in &self.cameras {
                let Some(frame) = robot.frame(*cam) else { continue };
                if self.last.get(cam.name()).is_some_and(|t| *t >= frame.captured_s) {
                    continue;
                }
                self.last.insert(cam.name(), frame.captured_s);
                match aquabot_perception::encode_jpeg(frame, aquabot_types::FRAME_JPEG_QUALITY) {
                    Ok(jpeg) => server.publish(cam.name(), jpeg),
                    Err(e) => self.error = Some(e),
                }
            }
        }
        self.inner.ticked(robot);
    }
}

/// Writes a survey of the simulator's pool cameras into `dir`: the robot placed at `views`
/// poses spread over the pool (heights 0.3-1.0 m, headings all round, small tilts), a PNG per
/// camera and pose, the cameras' exact intrinsics (on a real rig: `aquabot calibrate
/// intrinsics`), and `views.yaml` with the poses, the target being the hull's marker. Returns
/// the views file's path.
pub fn write_sim_survey(
    scene: &aquabot_spec::task::Scene,
    dir: &Path,
    views: usize,
    seed: u64,
) -> Result<PathBuf, BackendError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let mut robot = SimRobot::new(SimConfig::default());
    robot.reset_scene(scene, seed, None)?;
    let setup = || BackendError::NoPoolCameras;
    let exact = robot.pool_calibration().ok_or_else(setup)?;
    let centre = robot.hull_marker_centre_body_m().ok_or_else(setup)?;
    let mut cameras = BTreeMap::new();
    for cam in &exact {
        let file = format!("{}_intrinsics.yaml", cam.name);
        let calib = IntrinsicsCalibration { intrinsics: cam.intrinsics.clone(), rms_px: 0.0, views: 0 };
        save_intrinsics(&dir.join(&file), &calib)?;
        cameras.insert(cam.name.clone(), SurveyCamera { intrinsics: PathBuf::from(file) });
    }
    let pool = scene.pool.size_m;
    let mut rng = Rng::derive(seed, 0x0050_27E7);
    let mut out = Vec::with_capacity(views);
    for v in 0..views {
        let position = [
            rng.range(-0.35, 0.35) * pool[0],
            rng.range(-0.35, 0.35) * pool[1],
            rng.range(0.3, 1.0_f64.min(pool[2] - 0.3)),
        ];
        let rpy_deg = [rng.range(-8.0, 8.0), rng.range(-8.0, 8.0), rng.range(-180.0, 180.0)];
        let world = robot.world_mut().ok_or_else(setup)?;
        world.vehicle.position = Vector3::from(position);
        let [r, p, y] = rpy_deg.map(f64::to_radians);
        world.vehicle.attitude = UnitQuaternion::from_euler_angles(r, p, y);
        let mut images = BTreeMap::new();
        for id in [CameraId::PoolLeft, CameraId::PoolRight] {
            let frame = robot.render_now(id).ok_or_else(setup)?;
            let file = format!("v{v:03}_{}.png", id.name());
            aquabot_perception::write_png(&dir.join(&file), &frame)?;
            images.insert(id.name().to_string(), PathBuf::from(file));
        }
        out.push(SurveyView { position_m: position, rpy_deg, images });
    }
    let survey = Survey {
        target: SurveyTarget {
            id: aquabot_types::marker::HULL_MARKER_ID as u32,
            side_m: aquabot_types::marker::HULL_MARKER_SIDE_M,
            centre_m: [centre.x, centre.y, centre.z],
        },
        cameras,
        views: out,
    };
    // JSON is YAML: the views file is written as JSON, readable by the YAML loader.
    let path = dir.join("views.yaml");
    let text = serde_json::to_string_pretty(&survey).map_err(|e| io_err(&path, e.into()))?;
    std::fs::write(&path, text + "\n").map_err(|e| io_err(&path, e))?;
    Ok(path)
}
