//! The simulator as a [`Robot`]: the world stepped at 100 Hz, cameras rendered at their frame
//! rate and delivered after their latency, proprioception, a localisation fix, and ground truth
//! on the privileged channel.
//!
//! The fix is either emulated (ground truth plus calibrated noise, cheap) or computed by the real
//! pipeline on the rendered pool cameras ([`Localisation`]); that pipeline (OpenCV, in
//! perception) is handed in as a [`LocaliserBuilder`], so this crate never links it.

use std::sync::Arc;

use nalgebra::Vector3;

use aquabot_robot::{Robot, Simulation};
use aquabot_types::rng::Rng;
use aquabot_types::{
    Backend, CameraId, Command, Fault, FixQuality, Frame, GripTruth, GroundTruth, Intrinsics, LocaliserSetup,
    ObjectTruth, PoolCamera, PoolLocaliser, PoseEstimate, Proprioception, RobotError,
};

use crate::render::{CameraModel, Renderer, HULL_MARKER_THICKNESS_M};
use crate::{paper_rig, CameraSpec, Mount, World, TICK_S};

/// Builds the pool-camera localiser for a scene's cameras (perception's, in the product).
#[derive(Clone)]
pub struct LocaliserBuilder(pub Arc<BuildLocaliser>);

/// The function a [`LocaliserBuilder`] holds.
pub type BuildLocaliser = dyn Fn(&LocaliserSetup) -> Result<Box<dyn PoolLocaliser>, String> + Send + Sync;

impl std::fmt::Debug for LocaliserBuilder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LocaliserBuilder")
    }
}

/// Where the simulated robot's localisation fix comes from: `Emulated` (ground truth plus
/// Gaussian noise, `fix_noise_m` and `imu_noise_rad`, after `fix_latency_s`) or `Cameras` (the
/// pool cameras rendered at their rate and localised by `perception::localise`, as on the real
/// rig: a fix per frame pair, available after the cameras' latency). The rig file's setting.
pub use aquabot_spec::rig::LocalisationMode as Localisation;

/// Settings of the simulated robot that are not part of a scene.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Square resolution of the onboard cameras (224 is the paper's; smaller is faster on CPU).
    pub onboard_resolution: usize,
    /// Resolution of the pool cameras.
    pub pool_resolution: (usize, usize),
    /// Standard deviation of the emulated localisation fix, per axis, m.
    pub fix_noise_m: f64,
    /// Age of the emulated fix when it arrives, s.
    pub fix_latency_s: f64,
    /// IMU attitude noise, rad.
    pub imu_noise_rad: f64,
    /// Pressure-sensor depth noise, m.
    pub depth_noise_m: f64,
    pub localisation: Localisation,
    /// The pool cameras' calibration the localiser uses (a rig's calibration files, in the order
    /// `pool_left`, `pool_right`); `None`: the simulator's exact cameras.
    pub pool_calibration: Option<[PoolCamera; 2]>,
    /// The localisation pipeline for `Localisation::Cameras` (required there).
    pub localiser: Option<LocaliserBuilder>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            onboard_resolution: crate::DEFAULT_ONBOARD_RESOLUTION,
            pool_resolution: (640, 480),
            fix_noise_m: 0.01,
            fix_latency_s: 0.1,
            imu_noise_rad: 0.3f64.to_radians(),
            depth_noise_m: 0.005,
            localisation: Localisation::Emulated,
            pool_calibration: None,
            localiser: None,
        }
    }
}

struct SimCamera {
    spec: CameraSpec,
    model: CameraModel,
    /// Captured frames waiting out their latency; reused, never reallocated.
    ring: Vec<Frame>,
    next_slot: usize,
    next_capture_s: f64,
    streaming: bool,
    captures: u64,
}

/// A simulated FIFISH-class ROV in its pool.
pub struct SimRobot {
    config: SimConfig,
    world: Option<World>,
    cmd: Command,
    renderer: Renderer,
    cameras: Vec<SimCamera>,
    sensor_rng: Rng,
    seed: u64,
    /// Fixes waiting out their latency: (available at, fix).
    fixes: std::collections::VecDeque<(f64, PoseEstimate)>,
    fix: PoseEstimate,
    next_fix_s: f64,
    pending_dt: f64,
    /// The cameras asked for, kept across scene resets.
    streaming: Vec<CameraId>,
    /// With `Localisation::Cameras`: the pipeline, and the capture time of the last pair it used.
    localiser: Option<Box<dyn PoolLocaliser>>,
    localised_capture_s: f64,
    /// Pool cameras switched off (a failure to test: a lost camera delivers nothing).
    pool_cameras_lost: [bool; 2],
    /// The localisation pipeline's error, if it failed (reported as a lost link).
    localisation_error: Option<String>,
}

impl SimRobot {
    pub fn new(config: SimConfig) -> Self {
        SimRobot {
            config,
            world: None,
            cmd: Command::IDLE,
            renderer: Renderer::new(),
            cameras: Vec::new(),
            sensor_rng: Rng::new(0),
            seed: 0,
            fixes: std::collections::VecDeque::new(),
            fix: PoseEstimate { t_s: 0.0, position_m: [0.0; 3], rpy_rad: [0.0; 3], quality: FixQuality::None },
            next_fix_s: 0.0,
            pending_dt: 0.0,
            streaming: Vec::new(),
            localiser: None,
            localised_capture_s: f64::NEG_INFINITY,
            pool_cameras_lost: [false; 2],
            localisation_error: None,
        }
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The two pool cameras' exact calibration (intrinsics in OpenCV's convention and pose in
    /// the pool frame), in the order the localiser takes them: `pool_left`, `pool_right`.
    pub fn pool_calibration(&self) -> Option<[PoolCamera; 2]> {
        let world = self.world.as_ref()?;
        let one = |id: CameraId| -> Option<PoolCamera> {
            let cam = self.cameras.iter().find(|c| c.spec.id == id)?;
            if !matches!(cam.spec.mount, Mount::Fixed { .. }) {
                return None;
            }
            let (eye, rot) = cam.spec.pose(world);
            Some(PoolCamera {
                name: id.name().to_string(),
                intrinsics: Intrinsics {
                    width: cam.model.width,
                    height: cam.model.height,
                    camera_matrix: cam.model.k_opencv(),
                    dist_coeffs: [0.0; 5],
                },
                eye_m: eye,
                pool_from_cam: rot,
            })
        };
        Some([one(CameraId::PoolLeft)?, one(CameraId::PoolRight)?])
    }

    /// The front camera's view of the jaws alone at openings 0, 0.1, .., 1 in `scene`'s pool
    /// emptied of objects, at `resolution` pixels square: the simulator's counterpart of a jaw
    /// gauge calibration session.
    pub fn jaw_calibration_frames(
        scene: &aquabot_spec::task::Scene,
        resolution: usize,
    ) -> Result<Vec<(Frame, f64)>, RobotError> {
        let mut robot = SimRobot::new(SimConfig { onboard_resolution: resolution, ..SimConfig::default() });
        let mut empty = scene.clone();
        empty.objects.clear();
        empty.spawn = aquabot_spec::task::Spawn::All;
        robot.reset_scene(&empty, 0, None)?;
        let none = || RobotError::Scene("the simulator has no front camera".into());
        let mut frames = Vec::new();
        for k in 0..=10 {
            let opening = f64::from(k) / 10.0;
            robot.world_mut().ok_or_else(none)?.gripper.opening = opening;
            frames.push((robot.render_now(CameraId::Front).ok_or_else(none)?, opening));
        }
        Ok(frames)
    }

    /// What a localiser for this robot's pool cameras is built from (the configured calibration,
    /// else the exact one), once a scene is placed.
    pub fn localiser_setup(&self) -> Option<LocaliserSetup> {
        let cameras = self.config.pool_calibration.clone().or_else(|| self.pool_calibration())?;
        let (world, marker) = (self.world.as_ref()?, self.hull_marker_centre_body_m()?);
        Some(LocaliserSetup {
            cameras,
            marker_centre_body_m: [marker.x, marker.y, marker.z],
            pool_depth_m: world.pool_m.z,
        })
    }

    /// The configured localiser, built for the current scene.
    fn build_localiser(&self) -> Result<Option<Box<dyn PoolLocaliser>>, String> {
        let Some(setup) = self.localiser_setup() else { return Ok(None) };
        let builder = self.config.localiser.as_ref().ok_or("no localisation pipeline was given to the simulator")?;
        (builder.0)(&setup).map(Some)
    }

    /// Where the centre of the hull's marker is in the body frame (it lies on the hull's top).
    pub fn hull_marker_centre_body_m(&self) -> Option<Vector3<f64>> {
        let h = self.world.as_ref()?.vehicle.params.hull_half_m;
        Some(Vector3::new(0.0, 0.0, h[2] + 2.0 * HULL_MARKER_THICKNESS_M))
    }

    /// Switches pool camera `index` (0 `pool_left`, 1 `pool_right`) off or back on: a lost camera
    /// delivers no frames.
    pub fn set_pool_camera_lost(&mut self, index: usize, lost: bool) {
        if let Some(l) = self.pool_cameras_lost.get_mut(index) {
            *l = lost;
        }
    }

    /// The world, once a scene is set.
    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    pub fn world_mut(&mut self) -> Option<&mut World> {
        self.world.as_mut()
    }

    /// Renders `camera` now, bypassing latency (for snapshots and benchmarks).
    pub fn render_now(&mut self, camera: CameraId) -> Option<Frame> {
        let world = self.world.as_ref()?;
        let cam = self.cameras.iter().find(|c| c.spec.id == camera)?;
        let mut frame = Frame {
            camera,
            width: cam.model.width,
            height: cam.model.height,
            rgb: vec![0; cam.model.width * cam.model.height * 3],
            captured_s: world.t_s,
            available_s: world.t_s,
        };
        let (eye, rot) = cam.spec.pose(world);
        let hull = matches!(camera, CameraId::PoolLeft | CameraId::PoolRight);
        let noise_seed = self.seed ^ ((camera as u64) << 48) ^ cam.captures;
        self.renderer.render(world, &cam.model, eye, &rot, hull, noise_seed, &mut frame.rgb);
        Some(frame)
    }

    /// The intrinsics and pose of a camera now (the sim's exact calibration).
    pub fn camera_model(&self, camera: CameraId) -> Option<&CameraModel> {
        self.cameras.iter().find(|c| c.spec.id == camera).map(|c| &c.model)
    }

    fn build_cameras(&mut self, pool_m: [f64; 3]) {
        let res = self.config.onboard_resolution;
        let (pw, ph) = self.config.pool_resolution;
        let streaming = self.streaming.clone();
        self.cameras = paper_rig(pool_m)
            .into_iter()
            .map(|spec| {
                let (w, h) = match spec.id {
                    CameraId::Top | CameraId::Front => (res, res),
                    _ => (pw, ph),
                };
                let model = CameraModel::new(w, h, spec.hfov_deg);
                let slots = (spec.latency_s * spec.fps).ceil() as usize + 2;
                let ring = (0..slots)
                    .map(|_| Frame {
                        camera: spec.id,
                        width: w,
                        height: h,
                        rgb: vec![0; w * h * 3],
                        captured_s: f64::NEG_INFINITY,
                        available_s: f64::INFINITY,
                    })
                    .collect();
                SimCamera {
                    streaming: streaming.contains(&spec.id),
                    spec,
                    model,
                    ring,
                    next_slot: 0,
                    next_capture_s: 0.0,
                    captures: 0,
                }
            })
            .collect();
    }

    fn capture_due(&mut self) {
        let Some(world) = self.world.as_ref() else { return };
        let t = world.t_s;
        let localising = self.config.localisation == Localisation::Cameras;
        let lost = self.pool_cameras_lost;
        let wanted = |c: &SimCamera| match c.spec.id {
            CameraId::PoolLeft => !lost[0] && (c.streaming || localising),
            CameraId::PoolRight => !lost[1] && (c.streaming || localising),
            _ => c.streaming,
        };
        for cam in self.cameras.iter_mut().filter(|c| wanted(c)) {
            if t + 1e-9 < cam.next_capture_s {
                continue;
            }
            cam.next_capture_s += 1.0 / cam.spec.fps;
            let (eye, rot) = cam.spec.pose(world);
            let hull = matches!(cam.spec.id, CameraId::PoolLeft | CameraId::PoolRight);
            let noise_seed = self.seed ^ ((cam.spec.id as u64) << 48) ^ cam.captures;
            cam.captures += 1;
            let slot = &mut cam.ring[cam.next_slot];
            self.renderer.render(world, &cam.model, eye, &rot, hull, noise_seed, &mut slot.rgb);
            slot.captured_s = t;
            slot.available_s = t + cam.spec.latency_s;
            cam.next_slot = (cam.next_slot + 1) % cam.ring.len();
        }
    }

    fn update_fix(&mut self) {
        if self.config.localisation == Localisation::Cameras {
            self.update_camera_fix();
            return;
        }
        let Some(world) = self.world.as_ref() else { return };
        let t = world.t_s;
        if t + 1e-9 >= self.next_fix_s {
            self.next_fix_s += 0.1;
            let p = world.vehicle.position;
            let rpy = world.vehicle.rpy();
            let n = self.config.fix_noise_m;
            let a = self.config.imu_noise_rad;
            let r = &mut self.sensor_rng;
            let fix = PoseEstimate {
                t_s: t,
                position_m: [p.x + n * r.normal(), p.y + n * r.normal(), p.z + n * r.normal()],
                rpy_rad: [rpy[0] + a * r.normal(), rpy[1] + a * r.normal(), rpy[2] + a * r.normal()],
                quality: FixQuality::Good,
            };
            self.fixes.push_back((t + self.config.fix_latency_s, fix));
        }
        while self.fixes.front().is_some_and(|(avail, _)| *avail <= t + 1e-9) {
            if let Some((_, f)) = self.fixes.pop_front() {
                self.fix = f;
            }
        }
    }
}

impl SimRobot {
    /// The newest pool-camera pair that has arrived, through the localiser, once per pair.
    fn update_camera_fix(&mut self) {
        let Some(world) = self.world.as_ref() else { return };
        let now = world.t_s;
        // Per pool camera: (camera index, ring slot, capture time) of its newest arrived frame,
        // if that is newer than the pair localised last.
        let newest = |id: CameraId| -> Option<(usize, usize, f64)> {
            let cam = self.cameras.iter().position(|c| c.spec.id == id)?;
            let ring = &self.cameras[cam].ring;
            let slot = (0..ring.len())
                .filter(|&k| ring[k].available_s <= now + 1e-9)
                .max_by(|&a, &b| ring[a].captured_s.total_cmp(&ring[b].captured_s))?;
            let t = ring[slot].captured_s;
            (t > self.localised_capture_s).then_some((cam, slot, t))
        };
        let mut pair = [newest(CameraId::PoolLeft), newest(CameraId::PoolRight)];
        let Some(capture_s) = pair.iter().flatten().map(|p| p.2).reduce(f64::max) else {
            // The next pair is overdue (a frame period after the last one arrived, and a tick of
            // grace): both cameras are lost, and there is no fix.
            let Some(spec) = self.cameras.iter().find(|c| c.spec.id == CameraId::PoolLeft).map(|c| &c.spec) else {
                return;
            };
            let overdue_s = self.localised_capture_s + spec.latency_s + 1.0 / spec.fps + TICK_S;
            if self.fix.quality != FixQuality::None && now >= overdue_s - 1e-9 {
                self.fix = PoseEstimate { t_s: now, quality: FixQuality::None, ..self.fix };
            }
            return;
        };
        // Both frames of a pair are exposed on the same tick: a camera behind the other is out.
        for p in &mut pair {
            if p.is_some_and(|p| (p.2 - capture_s).abs() > 1e-9) {
                *p = None;
            }
        }
        let imu = self.imu_reading();
        let Some(mut localiser) = self.localiser.take() else { return };
        let frame = |p: Option<(usize, usize, f64)>| p.map(|(c, k, _)| &self.cameras[c].ring[k]);
        match localiser.fix([frame(pair[0]), frame(pair[1])], &imu) {
            Ok(fix) => self.fix = fix,
            Err(e) => {
                self.localisation_error.get_or_insert_with(|| format!("pool-camera localisation: {e}"));
            }
        }
        self.localiser = Some(localiser);
        self.localised_capture_s = capture_s;
    }

    /// What the IMU, compass and depth sensor read now (with their noise).
    fn imu_reading(&mut self) -> Proprioception {
        let Some(world) = self.world.as_ref() else { return Proprioception::default() };
        let rpy = world.vehicle.rpy();
        let a = self.config.imu_noise_rad;
        let r = &mut self.sensor_rng;
        Proprioception {
            t_s: world.t_s,
            gripper_opening: world.gripper.opening,
            gripper_rate: world.gripper.rate,
            rpy_rad: [rpy[0] + a * r.normal(), rpy[1] + a * r.normal(), rpy[2] + a * r.normal()],
            rates_radps: [world.vehicle.velocity[3], world.vehicle.velocity[4], world.vehicle.velocity[5]],
            depth_m: world.pool_m.z - world.vehicle.position.z + self.config.depth_noise_m * r.normal(),
        }
    }
}

impl Robot for SimRobot {
    fn backend(&self) -> Backend {
        Backend::Sim
    }

    fn time_s(&self) -> f64 {
        self.world.as_ref().map_or(0.0, |w| w.t_s)
    }

    fn send(&mut self, cmd: &Command) -> Result<(), RobotError> {
        self.cmd = *cmd;
        let world = self.world.as_mut().ok_or(RobotError::Scene("no scene: call reset_scene first".into()))?;
        world.command(&cmd.scaled_motion(), cmd.gripper_rate(), cmd.thrust_cap);
        match &world.fault {
            Some(f) => Err(RobotError::Faulted(f.clone())),
            None => Ok(()),
        }
    }

    fn advance(&mut self, dt_s: f64) -> Result<(), RobotError> {
        if self.world.is_none() {
            return Err(RobotError::Scene("no scene: call reset_scene first".into()));
        }
        self.pending_dt += dt_s;
        while self.pending_dt >= TICK_S - 1e-9 {
            self.pending_dt -= TICK_S;
            let world = self.world.as_mut().ok_or(RobotError::Scene("no scene".into()))?;
            world.tick();
            if let Some(f) = &world.fault {
                return Err(RobotError::Faulted(f.clone()));
            }
            self.capture_due();
            self.update_fix();
            if let Some(e) = &self.localisation_error {
                return Err(RobotError::Faulted(Fault::LinkLost(e.clone())));
            }
        }
        Ok(())
    }

    fn proprioception(&mut self) -> Proprioception {
        self.imu_reading()
    }

    fn pose_estimate(&mut self) -> PoseEstimate {
        self.fix
    }

    fn frame(&mut self, camera: CameraId) -> Option<&Frame> {
        let now = self.time_s();
        let cam = self.cameras.iter().find(|c| c.spec.id == camera && c.streaming)?;
        cam.ring.iter().filter(|f| f.available_s <= now + 1e-9).max_by(|a, b| a.captured_s.total_cmp(&b.captured_s))
    }

    fn stream_cameras(&mut self, cameras: &[CameraId]) {
        self.streaming = cameras.to_vec();
        for c in &mut self.cameras {
            c.streaming = cameras.contains(&c.spec.id);
        }
    }

    fn simulation(&self) -> Option<&dyn Simulation> {
        Some(self)
    }

    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        Some(self)
    }

    fn fault(&self) -> Option<Fault> {
        let world = self.world.as_ref().and_then(|w| w.fault.clone());
        world.or_else(|| self.localisation_error.clone().map(Fault::LinkLost))
    }
}

impl Simulation for SimRobot {
    fn localiser_setup(&self) -> Option<LocaliserSetup> {
        SimRobot::localiser_setup(self)
    }

    fn render_now(&mut self, camera: CameraId) -> Option<Frame> {
        SimRobot::render_now(self, camera)
    }

    fn has_scene(&self) -> bool {
        self.world.is_some()
    }

    fn ground_truth(&self) -> GroundTruth {
        let Some(w) = self.world.as_ref() else {
            return GroundTruth {
                t_s: 0.0,
                position_m: [0.0; 3],
                rpy_rad: [0.0; 3],
                velocity_body: [0.0; 6],
                objects: Vec::new(),
                held: None,
                jaw_center_m: [0.0; 3],
            };
        };
        let v = &w.vehicle;
        let p = v.position;
        GroundTruth {
            t_s: w.t_s,
            position_m: [p.x, p.y, p.z],
            rpy_rad: v.rpy(),
            velocity_body: std::array::from_fn(|i| v.velocity[i]),
            objects: w
                .objects
                .iter()
                .map(|o| ObjectTruth {
                    name: o.name.clone(),
                    category: o.category.clone(),
                    position_m: [o.position.x, o.position.y, o.position.z],
                    yaw_rad: o.yaw,
                    velocity_mps: [o.velocity.x, o.velocity.y, o.velocity.z],
                    resting_on_floor: o.resting_on_floor(),
                    grips: {
                        let rot = o.pool_rotation(&v.attitude);
                        let yaw = rot.euler_angles().2;
                        o.grips
                            .iter()
                            .map(|g| {
                                let at = o.position + rot * g.point;
                                GripTruth { position_m: [at.x, at.y, at.z], yaw_rad: yaw + g.yaw }
                            })
                            .collect()
                    },
                })
                .collect(),
            held: w.held().map(|i| w.objects[i].name.clone()),
            jaw_center_m: {
                let j: Vector3<f64> = w.jaw_center();
                [j.x, j.y, j.z]
            },
        }
    }

    fn hand_object(&mut self, name: Option<&str>) -> Result<String, RobotError> {
        let world = self.world.as_mut().ok_or_else(|| RobotError::Scene("no scene is placed".into()))?;
        world.hand(name).map_err(RobotError::Scene)
    }

    fn reset_scene(
        &mut self,
        scene: &aquabot_spec::task::Scene,
        seed: u64,
        object_in_gripper: Option<&str>,
    ) -> Result<(), RobotError> {
        let world = World::new(scene, seed, object_in_gripper).map_err(RobotError::Scene)?;
        self.build_cameras(scene.pool.size_m);
        self.seed = seed;
        self.sensor_rng = Rng::derive(seed, 3);
        self.cmd = Command::IDLE;
        self.pending_dt = 0.0;
        self.fixes.clear();
        self.next_fix_s = 0.0;
        self.world = Some(world);
        self.localisation_error = None;
        self.localised_capture_s = f64::NEG_INFINITY;
        self.fix = PoseEstimate { t_s: 0.0, position_m: [0.0; 3], rpy_rad: [0.0; 3], quality: FixQuality::None };
        if self.config.localisation == Localisation::Cameras {
            // The cameras' first pair arrives after their latency; until then there is no fix.
            self.localiser =
                self.build_localiser().map_err(|e| RobotError::Scene(format!("pool-camera localisation: {e}")))?;
            return Ok(());
        }
        self.update_fix();
        // The first fix is there at once (the engine waits for localisation before it moves).
        if let Some((_, f)) = self.fixes.pop_front() {
            self.fix = f;
        }
        Ok(())
    }
}
