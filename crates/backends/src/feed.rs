//! A real rig's pool-camera fix for a vehicle backend: the rig's two camera streams decoded and
//! localised (ArUco, triangulation, IMU fusion) on their own thread, the newest fix handed to the
//! control loop through [`aquabot_robot::PoseFeed`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;

use aquabot_perception::localise::{ArucoHullDetector, Localiser};
use aquabot_perception::rig::open_pool_streams;
use aquabot_perception::source::{FrameSource, VideoCaptureSource};
use aquabot_perception::PerceptionError;
use aquabot_robot::{FixQuality, PoseEstimate, PoseFeed, Proprioception};
use aquabot_spec::rig::RigSpec;
use aquabot_spec::Loaded;

/// A fix older than this is no fix: the cameras stopped.
const STALE: Duration = Duration::from_millis(500);

struct Shared {
    imu: Mutex<Proprioception>,
    pose: Mutex<(PoseEstimate, Option<Instant>)>,
    /// The decoding thread's error, once.
    error: Mutex<Option<String>>,
    /// The rig gives the pool's depth: one-camera fixes may use the depth sensor.
    depth_known: bool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The rig's pool cameras, localising on their own thread.
pub struct CameraFeed {
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl CameraFeed {
    /// Opens the rig's two camera streams and starts localising the rig's marker in them.
    pub fn open(rig: &Loaded<RigSpec>) -> Result<CameraFeed, PerceptionError> {
        let (cameras, sources) = open_pool_streams(rig)?;
        let m = &rig.spec.marker;
        let detector = ArucoHullDetector::new(m.id as i32, m.side_m, Vector3::from(m.centre_body_m))?;
        // The surface's height above the floor, for one-camera fixes from the depth sensor.
        let localiser = Localiser::new(cameras, Box::new(detector), rig.spec.pool_depth_m.unwrap_or(f64::NAN))?;
        let none = PoseEstimate { t_s: 0.0, position_m: [0.0; 3], rpy_rad: [0.0; 3], quality: FixQuality::None };
        let shared = Arc::new(Shared {
            imu: Mutex::new(Proprioception {
                t_s: 0.0,
                gripper_opening: f64::NAN,
                gripper_rate: 0.0,
                rpy_rad: [0.0; 3],
                rates_radps: [0.0; 3],
                depth_m: f64::NAN,
            }),
            pose: Mutex::new((none, None)),
            error: Mutex::new(None),
            depth_known: rig.spec.pool_depth_m.is_some(),
        });
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (shared, stop) = (shared.clone(), stop.clone());
            std::thread::Builder::new()
                .name("pool-camera-fix".into())
                .spawn(move || {
                    if let Err(e) = localise(sources, localiser, &shared, &stop) {
                        tracing::warn!(error = %e, "pool-camera fix stopped");
                        *lock(&shared.error) = Some(e.to_string());
                    }
                })
                .map_err(|e| PerceptionError::Io(format!("pool-camera fix: cannot start its thread: {e}")))?
        };
        Ok(CameraFeed { shared, stop, thread: Some(thread) })
    }
}

fn localise(
    mut sources: Vec<VideoCaptureSource>,
    mut localiser: Localiser,
    shared: &Shared,
    stop: &AtomicBool,
) -> Result<(), PerceptionError> {
    while !stop.load(Ordering::Relaxed) {
        let Some(a) = sources[0].wait_latest(Duration::from_millis(200))? else {
            if sources[0].stats().ended {
                return Err(PerceptionError::Io(format!("camera `{}`: the stream ended", sources[0].name())));
            }
            continue;
        };
        // The other camera's newest frame, waiting at most a frame period for it.
        let b = match sources[1].latest()? {
            Some(b) => Some(b),
            None => sources[1].wait_latest(Duration::from_millis(150))?,
        };
        let mut imu = *lock(&shared.imu);
        if !shared.depth_known {
            // Without the surface's height a depth reading places nothing: no one-camera fix.
            imu.depth_m = f64::NAN;
        }
        let mut fix = localiser.fix([Some(&a.frame), b.as_ref().map(|b| &b.frame)], &imu)?;
        fix.pose.t_s = imu.t_s;
        *lock(&shared.pose) = (fix.pose, Some(Instant::now()));
    }
    Ok(())
}

impl PoseFeed for CameraFeed {
    fn latest(&mut self, imu: &Proprioception) -> PoseEstimate {
        *lock(&self.shared.imu) = *imu;
        let (mut pose, at) = *lock(&self.shared.pose);
        if at.is_none_or(|t| t.elapsed() > STALE) || !pose.position_m.iter().all(|v| v.is_finite()) {
            pose.quality = FixQuality::None;
        }
        if pose.quality == FixQuality::None {
            pose.rpy_rad = imu.rpy_rad;
        }
        pose
    }
}

impl Drop for CameraFeed {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// One of the vehicle's own cameras, from the rig's `onboard_cameras`: an OpenCV stream decoded
/// on its own thread.
pub struct OnboardFeed {
    source: VideoCaptureSource,
    camera: aquabot_robot::CameraId,
}

impl OnboardFeed {
    /// Opens the camera's source (any `VideoCapture` source: a device, a URL, a GStreamer
    /// pipeline, a file played in real time).
    pub fn open(
        spec: &aquabot_spec::rig::OnboardCameraSpec,
        id: aquabot_robot::CameraId,
    ) -> Result<Self, PerceptionError> {
        use aquabot_perception::source::{CaptureOptions, StreamLocation};
        let options = CaptureOptions { size: spec.size.map(|[w, h]| (w, h)), realtime: true, camera: id };
        let source = VideoCaptureSource::open(id.name(), &StreamLocation::parse(&spec.source), options)?;
        Ok(OnboardFeed { source, camera: id })
    }
}

impl aquabot_robot::FrameFeed for OnboardFeed {
    fn take_newest(&mut self) -> Result<Option<aquabot_robot::Frame>, aquabot_robot::RobotError> {
        let failed = |message: String| aquabot_robot::RobotError::Camera { camera: self.camera.name(), message };
        match self.source.latest() {
            Ok(Some(f)) => Ok(Some(f.frame)),
            Ok(None) if self.source.stats().ended => Err(failed("the stream ended".into())),
            Ok(None) => Ok(None),
            Err(e) => Err(failed(e.to_string())),
        }
    }
}
