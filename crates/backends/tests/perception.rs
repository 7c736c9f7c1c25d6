//! Perception: camera sources (a video written with OpenCV and read back, the simulator's cameras),
//! the hull marker the sim renders, pool-camera localisation and calibration.
//!
//! These tests drive the simulator directly (its world, its cameras) where the product goes
//! through the robot factory, and run the `aquabot` binary the workspace's tests build.

use std::path::Path;
use std::time::{Duration, Instant};

use aquabot_perception::source::{
    CaptureOptions, FrameSource, RobotCameraSource, SourceFrame, StreamLocation, VideoCaptureSource,
};
use aquabot_robot::Simulation;
use aquabot_robot::{CameraId, FixQuality, Robot};
use aquabot_sim::robot::{Localisation, SimConfig, SimRobot};

fn repo() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The `aquabot` binary beside this test's folder (`cargo test --workspace`, which ./test.sh
/// runs, builds it first).
fn aquabot() -> std::process::Command {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().and_then(|d| d.parent()).unwrap().join("aquabot");
    assert!(bin.is_file(), "{} is missing: run the workspace's tests (./test.sh)", bin.display());
    std::process::Command::new(bin)
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("tokio runtime")
}

/// A simulated robot with perception's pool-camera localiser, as the robot factory builds it.
fn sim_robot(mut config: SimConfig) -> SimRobot {
    config.localiser.get_or_insert_with(aquabot_backends::camera_localiser);
    SimRobot::new(config)
}
use opencv::core::{Mat, Scalar, Size, CV_8UC3};
use opencv::prelude::*;
use opencv::videoio;

const FRAMES: u64 = 30;
const FPS: f64 = 30.0;

/// Frame k of the test video: a uniform grey of level 8k (MJPEG keeps a flat image nearly exact).
fn grey_of(k: u64) -> f64 {
    8.0 * k as f64
}

/// Writes the test video (MJPEG in AVI: OpenCV's built-in writer, no codec library needed).
fn write_video(path: &Path) {
    let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let mut w = videoio::VideoWriter::new(path, fourcc, FPS, Size::new(160, 120), true).unwrap();
    assert!(w.is_opened().unwrap(), "VideoWriter did not open {}", path.display());
    for k in 0..FRAMES {
        let g = grey_of(k);
        let img = Mat::new_rows_cols_with_default(120, 160, CV_8UC3, Scalar::new(g, g, g, 0.0)).unwrap();
        w.write(&img).unwrap();
    }
    w.release().unwrap();
}

fn mean_grey(f: &SourceFrame) -> f64 {
    f.frame.rgb.iter().map(|&b| b as f64).sum::<f64>() / f.frame.rgb.len() as f64
}

fn open(path: &Path, realtime: bool, size: Option<(usize, usize)>) -> VideoCaptureSource {
    let options = CaptureOptions { size, realtime, camera: CameraId::Front };
    VideoCaptureSource::open("test", &StreamLocation::File(path.to_path_buf()), options).unwrap()
}

/// Takes every frame a consumer waiting on the source gets, sleeping `pause` after each.
fn drain(src: &mut VideoCaptureSource, pause: Duration) -> Vec<SourceFrame> {
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        match src.wait_latest(Duration::from_millis(500)).unwrap() {
            Some(f) => {
                got.push(f);
                std::thread::sleep(pause);
            }
            None if src.stats().ended => break,
            None => {}
        }
    }
    got
}

/// Every delivered frame is the one its `seq` says: its pixels, its stream time.
fn check_identity(got: &[SourceFrame]) {
    for f in got {
        let g = mean_grey(f);
        assert!((g - grey_of(f.seq)).abs() < 3.0, "frame {}: grey {g}, expected {}", f.seq, grey_of(f.seq));
        let t = f.stream_s.expect("a file has stream timestamps");
        assert!((t - f.seq as f64 / FPS).abs() < 1e-3, "frame {}: stream time {t}", f.seq);
        assert!(f.frame.available_s >= f.frame.captured_s && f.latency_ms() >= 0.0);
    }
    for w in got.windows(2) {
        assert!(w[1].seq > w[0].seq, "frames out of order: {} then {}", w[0].seq, w[1].seq);
        assert!(w[1].frame.captured_s >= w[0].frame.captured_s);
    }
}

#[test]
fn a_video_written_with_opencv_reads_back_through_the_capture_source() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.avi");
    write_video(&path);
    let mut src = open(&path, true, None);
    assert!((src.fps() - FPS).abs() < 1e-6, "fps {}", src.fps());
    let start = Instant::now();
    let got = drain(&mut src, Duration::ZERO);
    let elapsed = start.elapsed().as_secs_f64();
    let stats = src.stats();
    assert_eq!(stats.decoded, FRAMES, "{stats:?}");
    assert_eq!(stats.delivered + stats.dropped, FRAMES, "{stats:?}");
    assert_eq!(got.len() as u64, stats.delivered);
    assert!(stats.ended);
    // The last frame is never dropped: nothing comes after it.
    assert_eq!(got.last().map(|f| f.seq), Some(FRAMES - 1));
    assert_eq!((got[0].frame.width, got[0].frame.height), (160, 120));
    check_identity(&got);
    // Real-time playback: no frame is released before its presentation time, so the clip takes
    // at least its length.
    for f in &got {
        assert!(f.frame.captured_s + 2e-3 >= f.stream_s.unwrap(), "frame {} came early", f.seq);
    }
    assert!(elapsed >= (FRAMES - 1) as f64 / FPS - 0.01, "played in {elapsed:.3} s");
}

#[test]
fn stale_frames_are_dropped_not_queued() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.avi");
    write_video(&path);
    // Decoded as fast as the thread goes while nobody reads: only the newest frame waits.
    let mut src = open(&path, false, None);
    let deadline = Instant::now() + Duration::from_secs(30);
    while src.stats().decoded < FRAMES && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let f = src.latest().unwrap().expect("the newest frame waits");
    assert_eq!(f.seq, FRAMES - 1);
    check_identity(std::slice::from_ref(&f));
    assert_eq!(src.latest().unwrap(), None, "nothing older is queued behind it");
    let stats = src.stats();
    assert_eq!((stats.decoded, stats.delivered, stats.dropped), (FRAMES, 1, FRAMES - 1), "{stats:?}");
    assert!(stats.ended);

    // A consumer slower than the camera (10 Hz against 30 Hz) gets fresh frames with gaps.
    let mut src = open(&path, true, None);
    let got = drain(&mut src, Duration::from_millis(100));
    let stats = src.stats();
    assert_eq!(stats.delivered + stats.dropped, FRAMES, "{stats:?}");
    assert!(stats.dropped > 0 && got.len() < FRAMES as usize, "{stats:?}");
    check_identity(&got);
}

#[test]
fn the_capture_source_resizes_to_the_consumers_input_size() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.avi");
    write_video(&path);
    let mut src = open(&path, false, Some((64, 48)));
    let got = drain(&mut src, Duration::ZERO);
    assert!(!got.is_empty());
    for f in &got {
        assert_eq!((f.frame.width, f.frame.height, f.frame.rgb.len()), (64, 48, 64 * 48 * 3));
    }
    check_identity(&got);
}

#[test]
fn a_missing_stream_is_an_error_that_names_the_camera() {
    let options = CaptureOptions::default();
    let err = VideoCaptureSource::open("pool_left", &StreamLocation::File("/nonexistent/clip.avi".into()), options)
        .err()
        .expect("opening a missing file fails");
    let msg = err.to_string();
    assert!(msg.contains("pool_left") && msg.contains("/nonexistent/clip.avi"), "{msg}");
    assert_eq!(StreamLocation::parse("2"), StreamLocation::Device(2));
    assert_eq!(StreamLocation::parse("rtsp://10.0.0.5/cam"), StreamLocation::Url("rtsp://10.0.0.5/cam".into()));
    assert_eq!(StreamLocation::parse("clips/a.mp4"), StreamLocation::File("clips/a.mp4".into()));
}

fn grasping_robot(cams: &[CameraId]) -> SimRobot {
    let scene = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec.scene;
    let mut r = sim_robot(SimConfig::default());
    r.stream_cameras(cams);
    r.reset_scene(&scene, 3, None).unwrap();
    r
}

#[test]
fn the_sims_cameras_are_a_source_with_their_latency_and_drops() {
    let mut robot = grasping_robot(&[CameraId::Top]);
    let mut src = RobotCameraSource::new(&mut robot, CameraId::Top, Some(10.0), Some((64, 64)));
    assert_eq!(src.name(), "top");
    // The first frame is exposed on the first tick and has not arrived before its latency passed.
    src.robot().advance(0.02).unwrap();
    assert_eq!(src.latest().unwrap(), None);
    let mut seqs = Vec::new();
    for _ in 0..5 {
        src.robot().advance(0.1).unwrap();
        let f = src.latest().unwrap().expect("a frame every 0.1 s");
        assert_eq!((f.frame.width, f.frame.height), (64, 64));
        assert!((f.latency_ms() - 100.0).abs() < 1e-6, "latency {} ms", f.latency_ms());
        seqs.push(f.seq);
        assert_eq!(src.latest().unwrap(), None, "the same frame is not handed out twice");
    }
    assert_eq!(seqs, [0, 1, 2, 3, 4]);
    assert_eq!(src.stats().dropped, 0);
    // Half a second unread: four frames went by unseen, and the fifth is the one handed out.
    src.robot().advance(0.5).unwrap();
    let f = src.latest().unwrap().unwrap();
    assert_eq!(f.seq, 9);
    let stats = src.stats();
    assert_eq!((stats.decoded, stats.delivered, stats.dropped), (10, 6, 4), "{stats:?}");
}

#[test]
fn the_sims_hull_marker_is_opencvs_aruco_marker() {
    use aquabot_sim::render::{HULL_MARKER_CELLS, HULL_MARKER_ID};
    use opencv::aruco;
    let dict = aruco::get_predefined_dictionary(aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50).unwrap();
    let mut img = Mat::default();
    aruco::draw_marker(&dict, HULL_MARKER_ID, 6, &mut img, 1).unwrap();
    let cells: Vec<Vec<u8>> =
        (0..6).map(|r| (0..6).map(|c| (*img.at_2d::<u8>(r, c).unwrap() > 127) as u8).collect()).collect();
    let ours: Vec<Vec<u8>> = HULL_MARKER_CELLS.iter().map(|r| r.to_vec()).collect();
    assert_eq!(ours, cells, "HULL_MARKER_CELLS differ from DICT_4X4_50 id {HULL_MARKER_ID}");
}

fn camera_robot(seed: u64) -> SimRobot {
    let scene = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec.scene;
    let config = SimConfig { localisation: Localisation::Cameras, ..SimConfig::default() };
    let mut r = sim_robot(config);
    r.reset_scene(&scene, seed, None).unwrap();
    r
}

fn error_m(robot: &mut SimRobot) -> f64 {
    let truth = robot.privileged().unwrap().position_m;
    let fix = robot.pose_estimate().position_m;
    (0..3).map(|i| (fix[i] - truth[i]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn localisation_on_sim_renders_meets_its_accuracy_target() {
    let scene = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec.scene;
    let b = aquabot_bench::localisation::measure(&scene, 80, 2).unwrap();
    assert!(b.rmse_m <= 0.03, "{b:?}");
    assert!(b.good >= 70 && b.none == 0, "{b:?}");
}

#[test]
fn losing_one_pool_camera_degrades_the_fix_and_losing_both_removes_it() {
    let mut robot = camera_robot(4);
    // No fix until the cameras' first pair has arrived (their latency), then a good one.
    assert_eq!(robot.pose_estimate().quality, FixQuality::None);
    robot.advance(0.3).unwrap();
    assert_eq!(robot.pose_estimate().quality, FixQuality::Good);
    assert!(error_m(&mut robot) < 0.03, "error {} m", error_m(&mut robot));
    // Hold still (a still robot keeps the stale fix's error small; the point is the quality).
    robot.set_pool_camera_lost(0, true);
    robot.advance(0.3).unwrap();
    let fix = robot.pose_estimate();
    assert_eq!(fix.quality, FixQuality::Degraded);
    assert!(error_m(&mut robot) < 0.05, "degraded error {} m", error_m(&mut robot));
    robot.set_pool_camera_lost(1, true);
    // The last pair in flight still arrives; then the next one is overdue and the fix is gone.
    let t_lost = robot.time_s();
    let mut gone_at = None;
    for _ in 0..40 {
        robot.advance(0.01).unwrap();
        if robot.pose_estimate().quality == FixQuality::None {
            gone_at = Some(robot.time_s());
            break;
        }
    }
    let gone_at = gone_at.expect("no fix once both cameras are lost");
    assert!(gone_at - t_lost <= 0.21 + 1e-6, "fix lasted {} s after losing both cameras", gone_at - t_lost);
    // Flying on it is refused: the pose controller gives no thrust.
    let pose = robot.pose_estimate();
    let mut pid = aquabot_engine::core::control::PosePid::new(Default::default());
    let goal = aquabot_engine::core::control::Goal {
        position_m: [1.0, 1.0, 0.5],
        yaw_rad: Some(0.5),
        tolerance_m: 0.1,
        max_cmd: 0.6,
    };
    assert_eq!(pid.command(robot.time_s(), &pose, 0.0, &goal), [0.0; 6]);
    robot.set_pool_camera_lost(0, false);
    robot.set_pool_camera_lost(1, false);
    robot.advance(0.3).unwrap();
    assert_eq!(robot.pose_estimate().quality, FixQuality::Good);
}

#[test]
fn the_sims_exact_calibration_projects_the_marker_where_it_is_rendered() {
    // A projection that disagreed with the renderer by more than a pixel would bias every fix.
    let robot = camera_robot(4);
    let cams = robot.pool_calibration().unwrap();
    let truth = robot.privileged().unwrap().position_m;
    for cam in &cams {
        let p = nalgebra::Vector3::from(truth);
        let px = cam.project(&p).expect("the robot is in front of both pool cameras");
        assert!(px[0] > 0.0 && px[0] < 640.0 && px[1] > 0.0 && px[1] < 480.0, "{}: {px:?}", cam.name);
        let p3 = cam.projection() * nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
        assert!((p3.x / p3.z - px[0]).abs() < 1e-9 && (p3.y / p3.z - px[1]).abs() < 1e-9);
    }
}

/// The simulator with both pool cameras failing from `lose_s` to `regain_s` (robot time), and a
/// log of what was sent: (time, fix quality when sent, motion part of the action).
struct FlakyCameras {
    sim: SimRobot,
    lose_s: f64,
    regain_s: f64,
    sent: Vec<(f64, FixQuality, [f64; 6])>,
}

impl Robot for FlakyCameras {
    fn backend(&self) -> aquabot_robot::Backend {
        aquabot_robot::Backend::Sim
    }
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }
    fn send(&mut self, cmd: &aquabot_robot::Command) -> Result<(), aquabot_robot::RobotError> {
        let q = self.sim.pose_estimate().quality;
        self.sent.push((self.sim.time_s(), q, std::array::from_fn(|i| cmd.action[i])));
        self.sim.send(cmd)
    }
    fn advance(&mut self, dt_s: f64) -> Result<(), aquabot_robot::RobotError> {
        let t = self.sim.time_s();
        let lost = t >= self.lose_s && t < self.regain_s;
        self.sim.set_pool_camera_lost(0, lost);
        self.sim.set_pool_camera_lost(1, lost);
        self.sim.advance(dt_s)
    }
    fn proprioception(&mut self) -> aquabot_robot::Proprioception {
        self.sim.proprioception()
    }
    fn pose_estimate(&mut self) -> aquabot_robot::PoseEstimate {
        self.sim.pose_estimate()
    }
    fn frame(&mut self, camera: CameraId) -> Option<&aquabot_robot::Frame> {
        self.sim.frame(camera)
    }
    fn stream_cameras(&mut self, cameras: &[CameraId]) {
        self.sim.stream_cameras(cameras)
    }
    fn fault(&self) -> Option<aquabot_robot::Fault> {
        self.sim.fault()
    }
    fn simulation(&self) -> Option<&dyn Simulation> {
        self.sim.simulation()
    }
    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        self.sim.simulation_mut()
    }
}

#[test]
fn a_grasping_episode_runs_on_camera_localisation_and_losing_both_cameras_stops_navigate_to() {
    use aquabot_engine::clock::SimClock;
    use aquabot_engine::episode::{run_episode, EpisodePlan};
    let task = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap();
    let config = SimConfig { localisation: Localisation::Cameras, ..SimConfig::default() };
    // Both cameras fail for a second while the reset's navigate_to flies on their fix.
    let mut robot = FlakyCameras { sim: sim_robot(config), lose_s: 0.5, regain_s: 1.5, sent: Vec::new() };
    let mut clock = SimClock::new();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let plan = EpisodePlan {
        task: &task.spec,
        task_dir: task.dir(),
        policy_override: None,
        gains: [1.0; 6],
        seed: 7,
        telemetry_hz: 10.0,
        record_cameras: vec![],
        jaw_gauge: None,
        operator: None,
    };
    let mut telemetry = Vec::new();
    let r = rt().block_on(run_episode(&mut robot, &mut clock, &plan, &mut telemetry, &stop)).unwrap();
    let kinds: Vec<&str> = r.events.iter().map(|e| e.kind.as_str()).collect();
    // navigate_to flew on the camera fix, got it back, and reached its tolerance; the task succeeded.
    assert!(kinds.contains(&"reset_done"), "{kinds:?} {:?}", r.failure_reason);
    assert!(r.success(), "{:?} {kinds:?}", r.failure_reason);
    // Losing the fix and regaining it are events.
    let loc: Vec<(f64, &str)> = r
        .events
        .iter()
        .filter(|e| e.kind == "localisation")
        .map(|e| (e.t_s, e.detail["quality"].as_str().unwrap_or("")))
        .collect();
    let lost_at = loc.iter().find(|(t, q)| *q == "none" && *t > 0.5).map(|(t, _)| *t);
    let lost_at = lost_at.unwrap_or_else(|| panic!("no event for the lost fix: {loc:?}"));
    assert!(loc.iter().any(|(t, q)| *q == "good" && *t > lost_at), "{loc:?}");
    // From the first tick without a fix, navigate_to sends no thrust.
    let blind: Vec<_> = robot.sent.iter().filter(|(t, q, _)| *q == FixQuality::None && *t > 0.5 && *t < 1.6).collect();
    assert!(!blind.is_empty());
    for (t, _, motion) in blind {
        assert_eq!(*motion, [0.0; 6], "thrust at t = {t:.2} s with no fix");
    }
}

/// Chessboard views of `cam` as the sim renders them: near and far, tilted both ways, across the
/// image (what a careful calibration session collects).
fn chessboard_views(cam: &aquabot_sim::render::CameraModel) -> (aquabot_sim::render::Chessboard, Vec<Vec<u8>>) {
    use aquabot_sim::render::{render_chessboard, Chessboard};
    use nalgebra::{Rotation3, Vector3};
    let board = Chessboard { squares: (10, 7), square_m: 0.04 };
    let centre_board = Vector3::new(0.2, 0.14, 0.0);
    let poses: [(f64, f64, f64, f64, f64, f64); 12] = [
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.75),
        (25.0, 0.0, 0.0, -0.1, 0.0, 0.8),
        (-25.0, 0.0, 5.0, 0.1, 0.05, 0.8),
        (0.0, 25.0, 0.0, 0.0, -0.1, 0.8),
        (0.0, -25.0, -5.0, 0.0, 0.1, 0.8),
        (20.0, 20.0, 10.0, -0.2, -0.12, 0.9),
        (-20.0, 20.0, -10.0, 0.2, -0.12, 0.9),
        (20.0, -20.0, 15.0, -0.2, 0.12, 0.9),
        (-20.0, -20.0, -15.0, 0.2, 0.12, 0.9),
        (10.0, -30.0, 30.0, 0.25, 0.0, 1.0),
        (-30.0, 10.0, -30.0, -0.25, 0.0, 1.0),
        (5.0, 5.0, 90.0, 0.0, 0.0, 0.7),
    ];
    let views = poses
        .iter()
        .enumerate()
        .map(|(k, &(ax, ay, az, x, y, z))| {
            let r = Rotation3::from_euler_angles(ax.to_radians(), ay.to_radians(), az.to_radians()).into_inner();
            let origin = Vector3::new(x, y, z) - r * centre_board;
            let mut rgb = vec![0; cam.width * cam.height * 3];
            render_chessboard(cam, &board, &r, &origin, k as u64, &mut rgb);
            rgb
        })
        .collect();
    (board, views)
}

#[test]
fn intrinsics_calibration_from_sim_chessboards_recovers_the_sims_camera_matrix() {
    use aquabot_perception::calib::{calibrate_intrinsics, find_chessboard, BoardGeometry};
    let cam = aquabot_sim::render::CameraModel::new(640, 480, 75.0);
    let (board, views) = chessboard_views(&cam);
    let geometry = BoardGeometry { inner_corners: board.inner_corners(), square_m: board.square_m };
    let corners: Vec<_> =
        views.iter().filter_map(|rgb| find_chessboard(cam.width, cam.height, rgb, &geometry).unwrap()).collect();
    assert!(corners.len() >= 10, "found the board in {} of {} views", corners.len(), views.len());
    let c = calibrate_intrinsics(&corners, &geometry, cam.width, cam.height).unwrap();
    let (k, truth) = (c.intrinsics.camera_matrix, cam.k_opencv());
    for (r, col, what) in [(0, 0, "fx"), (1, 1, "fy"), (0, 2, "cx"), (1, 2, "cy")] {
        let rel = (k[(r, col)] - truth[(r, col)]).abs() / truth[(r, col)];
        assert!(rel < 0.01, "{what}: {} against the sim's {} ({:.2} %)", k[(r, col)], truth[(r, col)], 100.0 * rel);
    }
    assert!(c.rms_px < 0.5, "rms {} px", c.rms_px);
    // The sim's lens has no distortion: where the views put corners, the fitted model moves a
    // point by well under a pixel (beyond them k1..k3 trade off and mean little).
    let [k1, k2, p1, p2, k3] = c.intrinsics.dist_coeffs;
    let worst = corners
        .iter()
        .flatten()
        .map(|p| {
            let (x, y) = ((p[0] - k[(0, 2)]) / k[(0, 0)], (p[1] - k[(1, 2)]) / k[(1, 1)]);
            let r2 = x * x + y * y;
            let radial = k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
            let dx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            (dx * k[(0, 0)]).hypot(dy * k[(1, 1)])
        })
        .fold(0.0, f64::max);
    assert!(worst < 0.5, "distortion {:?} moves a corner by {worst:.2} px", c.intrinsics.dist_coeffs);
}

#[test]
fn calibrate_intrinsics_on_the_command_line_writes_opencv_yaml_that_reads_back() {
    let cam = aquabot_sim::render::CameraModel::new(640, 480, 75.0);
    let (_, views) = chessboard_views(&cam);
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for (k, rgb) in views.iter().enumerate() {
        let frame = aquabot_robot::Frame {
            camera: CameraId::PoolLeft,
            width: cam.width,
            height: cam.height,
            rgb: rgb.clone(),
            captured_s: 0.0,
            available_s: 0.0,
        };
        let path = dir.path().join(format!("view{k:02}.png"));
        aquabot_perception::write_png(&path, &frame).unwrap();
        files.push(path);
    }
    let out = dir.path().join("pool_left.yaml");
    let run = aquabot()
        .args(["calibrate", "intrinsics", "--pattern", "9x6", "--square-m", "0.04", "--out"])
        .arg(&out)
        .args(&files)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("12 of 12"), "{stdout}");
    let i = aquabot_perception::calib::load_intrinsics(&out).unwrap();
    assert_eq!((i.width, i.height), (640, 480));
    assert!((i.camera_matrix[(0, 0)] / cam.fx - 1.0).abs() < 0.01, "{}", i.camera_matrix);
    // A wrong pattern finds no board: bad input, and no file.
    let bad = dir.path().join("bad.yaml");
    let run = aquabot()
        .args(["calibrate", "intrinsics", "--pattern", "7x7", "--square-m", "0.04", "--out"])
        .arg(&bad)
        .args(&files[..3])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(!bad.exists());
}

#[test]
fn a_rig_survey_recovers_the_sims_pool_camera_poses_and_the_fix_stays_accurate_with_them() {
    use aquabot_perception::rig::{load_pool_camera, rotation_error_deg};
    let dir = tempfile::tempdir().unwrap();
    let survey = dir.path().join("survey");
    let out = aquabot()
        .args(["sim", "survey"])
        .arg(repo().join("tasks/grasping.yaml"))
        .arg("--out")
        .arg(&survey)
        .args(["--views", "32", "--seed", "3"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let calib = dir.path().join("calib");
    let out = aquabot()
        .args(["calibrate", "rig"])
        .arg(survey.join("views.yaml"))
        .arg("--out-dir")
        .arg(&calib)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.matches("RMS reprojection").count(), 2, "{stdout}");

    let exact = camera_robot(5).pool_calibration().unwrap();
    let surveyed = exact.clone().map(|c| load_pool_camera(&calib.join(format!("{}.yaml", c.name)), &c.name).unwrap());
    for (e, s) in exact.iter().zip(&surveyed) {
        assert_eq!(e.intrinsics, s.intrinsics);
        let eye_err = (e.eye_m - s.eye_m).norm();
        let rot_err = rotation_error_deg(&e.pool_from_cam, &s.pool_from_cam);
        assert!(eye_err < 0.02, "{}: eye off by {eye_err} m", e.name);
        assert!(rot_err < 0.3, "{}: rotation off by {rot_err} deg", e.name);
        // The survey's pose is a fit, not a copy of the truth.
        assert!(eye_err > 0.0);
    }

    // The localiser on the surveyed calibration still meets the 3 cm target along a drive.
    let scene = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec.scene;
    let config =
        SimConfig { localisation: Localisation::Cameras, pool_calibration: Some(surveyed), ..SimConfig::default() };
    let mut robot = sim_robot(config);
    robot.reset_scene(&scene, 6, None).unwrap();
    let mut cmd = aquabot_robot::Command::IDLE;
    cmd.action[0] = 0.3;
    cmd.action[5] = 0.2;
    robot.send(&cmd).unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..10 {
        robot.advance(0.3).unwrap();
        if robot.pose_estimate().quality == FixQuality::Good {
            worst = worst.max(error_m(&mut robot));
        }
    }
    assert!(worst > 0.0 && worst < 0.05, "worst error on the surveyed calibration {worst} m");

    // A views file naming a camera it has no intrinsics for is bad input, named.
    let text = std::fs::read_to_string(survey.join("views.yaml")).unwrap();
    let bad = survey.join("bad.yaml");
    std::fs::write(&bad, text.replacen("\"pool_left\": \"v000", "\"pool_top\": \"v000", 1)).unwrap();
    let out =
        aquabot().args(["calibrate", "rig"]).arg(&bad).arg("--out-dir").arg(dir.path().join("c2")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("bad.yaml") && stderr.contains("pool_top"), "{stderr}");
    assert!(!dir.path().join("c2").exists(), "nothing is written for bad input");
}

#[test]
fn a_grasping_campaign_runs_with_camera_localisation_and_records_it_per_trial() {
    let dir = tempfile::tempdir().unwrap();
    // The shipped experiment, with its paths made absolute and a store of its own.
    let text = std::fs::read_to_string(repo().join("experiments/grasping_cameras.yaml"))
        .unwrap()
        .replace("../tasks/", &format!("{}/tasks/", repo().display()))
        .replace("../rigs/", &format!("{}/rigs/", repo().display()));
    let exp = dir.path().join("cams.yaml");
    std::fs::write(&exp, text).unwrap();
    let db = dir.path().join("t.db");
    let out = aquabot().arg("run").arg(&exp).arg("--db").arg(&db).args(["--episodes", "2"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The same experiment forced to the emulated fix, in another study of the same store.
    let emulated = dir.path().join("emu.yaml");
    std::fs::write(
        &emulated,
        std::fs::read_to_string(&exp).unwrap().replace("name: grasping_cameras", "name: grasping_emulated"),
    )
    .unwrap();
    let out = aquabot()
        .arg("run")
        .arg(&emulated)
        .arg("--db")
        .arg(&db)
        .args(["--episodes", "1", "--localisation", "emulated"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let q = "SELECT study, state, success, localisation FROM trial_summary ORDER BY trial_id";
    let out = aquabot().args(["sql", "--csv", "--db"]).arg(&db).arg(q).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: Vec<String> = String::from_utf8_lossy(&out.stdout).lines().skip(1).map(str::to_string).collect();
    assert_eq!(
        rows,
        [
            "grasping_cameras,COMPLETE,1,cameras",
            "grasping_cameras,COMPLETE,1,cameras",
            "grasping_emulated,COMPLETE,1,emulated"
        ],
        "every trial succeeds and records where its pose came from"
    );
    // navigate_to flew on camera fixes to its tolerance: the resets finished on the first attempt.
    let q = "SELECT e.kind, COUNT(*) FROM aquabot_events e JOIN trial_summary t ON t.trial_id = e.trial_id \
             WHERE t.study = 'grasping_cameras' AND e.kind IN ('reset_done', 'reset_failed', 'reset_step') GROUP BY e.kind ORDER BY e.kind";
    let out = aquabot().args(["sql", "--csv", "--db"]).arg(&db).arg(q).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("reset_done,2") && !stdout.contains("reset_failed"), "{stdout}");
}

fn front_at(robot: &mut SimRobot, opening: Option<f64>) -> aquabot_robot::Frame {
    if let Some(o) = opening {
        robot.world_mut().unwrap().gripper.opening = o;
    }
    robot.render_now(CameraId::Front).unwrap()
}

#[test]
fn the_jaw_gauge_reads_the_opening_from_the_front_camera() {
    use aquabot_perception::gripper::JawGauge;
    let scene = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec.scene;
    let gauge = JawGauge::from_frames(&SimRobot::jaw_calibration_frames(&scene, 96).unwrap()).unwrap();
    assert!(gauge.rms < 0.03, "{gauge:?}");
    // Another scene (the rock in view), openings between the fit's.
    let mut robot = sim_robot(SimConfig::default());
    robot.reset_scene(&scene, 11, None).unwrap();
    for k in 0..10 {
        let o = 0.05 + 0.1 * k as f64;
        let read = gauge.opening(&front_at(&mut robot, Some(o))).unwrap();
        assert!((read - o).abs() < 0.05, "opening {o}: read {read}");
    }
    // Holding the rock: the jaws stopped on it, partly hidden by it.
    let mut holding = sim_robot(SimConfig::default());
    holding.reset_scene(&scene, 11, Some("rock")).unwrap();
    let truth = holding.world().unwrap().gripper.opening;
    let held = front_at(&mut holding, None);
    let read = gauge.opening(&held).unwrap();
    assert!(truth > 0.2 && (read - truth).abs() < 0.08, "holding: true {truth}, read {read}, {gauge:?}");

    // The command line fits the same from PNGs, and the file reads back.
    let dir = tempfile::tempdir().unwrap();
    let mut args = Vec::new();
    for o in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let p = dir.path().join(format!("jaws_{o}.png"));
        aquabot_perception::write_png(&p, &front_at(&mut robot, Some(o))).unwrap();
        args.push(format!("{}={o}", p.display()));
    }
    let out_file = dir.path().join("gauge.yaml");
    let out = aquabot().args(["calibrate", "jaws", "--out"]).arg(&out_file).args(&args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let loaded = JawGauge::load(&out_file).unwrap();
    let read = loaded.opening(&held).unwrap();
    assert!((read - truth).abs() < 0.08, "CLI gauge on the held rock: true {truth}, read {read}");
    // Bad input is named and writes nothing.
    let bad = aquabot()
        .args(["calibrate", "jaws", "--out"])
        .arg(dir.path().join("b.yaml"))
        .arg(&args[0])
        .arg("x.png")
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("x.png"));
    assert!(!dir.path().join("b.yaml").exists());
}

#[test]
fn a_grasp_is_detected_from_the_front_camera_alone_one_latency_later() {
    // The engine reads the jaws through its native side (perception's gauge), as aquabot-full.
    aquabot_vision::install();
    use aquabot_engine::clock::SimClock;
    use aquabot_engine::episode::{run_episode, EpisodePlan};
    let stall = "success: {kind: gripper_stall, hold_s: 1.0, closed_below: 0.05, moving_above: 0.05}";
    let text = std::fs::read_to_string(repo().join("tasks/grasping.yaml")).unwrap();
    assert!(text.contains(stall));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("grasping_camera_stall.yaml");
    std::fs::write(&path, text.replace(stall, &stall.replace("}", ", opening: front_camera}"))).unwrap();
    let proprio_task = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap();
    let camera_task = aquabot_spec::load_task(&path).unwrap();
    let gauge = aquabot_engine::jaw_gauge(&camera_task.spec, None, &sim96()).unwrap();
    assert!(gauge.is_some() && aquabot_engine::jaw_gauge(&proprio_task.spec, None, &sim96()).unwrap().is_none());
    let run = |task: &aquabot_spec::Loaded<aquabot_spec::TaskSpec>, gauge| {
        let plan = EpisodePlan {
            task: &task.spec,
            task_dir: task.dir(),
            policy_override: None,
            gains: [1.0; 6],
            seed: 3,
            telemetry_hz: 10.0,
            record_cameras: vec![],
            jaw_gauge: gauge,
            operator: None,
        };
        let mut robot = sim_robot(SimConfig::default());
        let stop = std::sync::atomic::AtomicBool::new(false);
        let mut telemetry = Vec::new();
        rt().block_on(run_episode(&mut robot, &mut SimClock::new(), &plan, &mut telemetry, &stop))
    };
    let a = run(&proprio_task, None).unwrap();
    let b = run(&camera_task, gauge.as_ref()).unwrap();
    assert!(a.success() && b.success(), "{:?} / {:?}", a.failure_reason, b.failure_reason);
    let (ta, tb) = (a.completion_time_s.unwrap(), b.completion_time_s.unwrap());
    // The same grasp (same seed, same expert), seen through the front camera's 0.7 s latency.
    assert!(tb > ta + 0.3 && tb < ta + 3.0, "proprioception {ta} s, front camera {tb} s");
    // Without a gauge the task is refused before anything moves.
    let err = run(&camera_task, None).unwrap_err();
    assert!(err.to_string().contains("jaw gauge"), "{err}");
}

/// `frame` as a lens with distortion `dist` (OpenCV's k1, k2, p1, p2, k3) and the same K would
/// have seen it: each distorted pixel samples the ideal image where `undistortPoints` puts it.
fn distort(frame: &aquabot_robot::Frame, k: &nalgebra::Matrix3<f64>, dist: &[f64; 5]) -> aquabot_robot::Frame {
    use opencv::core::{Point2f, Vector, CV_32FC1};
    let (w, h) = (frame.width as i32, frame.height as i32);
    let pts: Vector<Point2f> = (0..h).flat_map(|y| (0..w).map(move |x| Point2f::new(x as f32, y as f32))).collect();
    let kmat =
        Mat::from_slice_2d(&[[k[(0, 0)], k[(0, 1)], k[(0, 2)]], [k[(1, 0)], k[(1, 1)], k[(1, 2)]], [0.0, 0.0, 1.0]])
            .unwrap();
    let dmat = Mat::from_slice(dist).unwrap();
    let mut ideal = Vector::<Point2f>::new();
    opencv::calib3d::undistort_points(&pts, &mut ideal, &kmat, &dmat, &opencv::core::no_array(), &kmat).unwrap();
    let mut map_x = Mat::new_rows_cols_with_default(h, w, CV_32FC1, Scalar::all(0.0)).unwrap();
    let mut map_y = map_x.clone();
    for (i, p) in ideal.iter().enumerate() {
        let (x, y) = (i as i32 % w, i as i32 / w);
        *map_x.at_2d_mut::<f32>(y, x).unwrap() = p.x;
        *map_y.at_2d_mut::<f32>(y, x).unwrap() = p.y;
    }
    let pixels: Vec<opencv::core::Vec3b> =
        frame.rgb.chunks(3).map(|c| opencv::core::Vec3b::from([c[0], c[1], c[2]])).collect();
    let src = Mat::new_rows_cols_with_data(h, w, &pixels).unwrap();
    let mut dst = Mat::default();
    opencv::imgproc::remap(
        &src,
        &mut dst,
        &map_x,
        &map_y,
        opencv::imgproc::INTER_LINEAR,
        opencv::core::BORDER_REPLICATE,
        Scalar::all(0.0),
    )
    .unwrap();
    aquabot_robot::Frame { rgb: dst.data_bytes().unwrap().to_vec(), ..frame.clone() }
}

#[test]
fn the_localiser_undoes_lens_distortion_given_in_the_calibration() {
    use aquabot_perception::localise::{ArucoHullDetector, Localiser};
    // Strong barrel distortion, as on a wide pool camera: tens of pixels at the image's edges.
    let dist = [-0.25, 0.08, 0.0, 0.0, 0.0];
    let mut robot = camera_robot(8);
    let exact = robot.pool_calibration().unwrap();
    let centre = robot.hull_marker_centre_body_m().unwrap();
    let with = |d: [f64; 5]| {
        let cams = exact.clone().map(|mut c| {
            c.intrinsics.dist_coeffs = d;
            c
        });
        let det = ArucoHullDetector::new(
            aquabot_types::marker::HULL_MARKER_ID,
            aquabot_types::marker::HULL_MARKER_SIDE_M,
            centre,
        )
        .unwrap();
        Localiser::new(cams, Box::new(det), robot.world().unwrap().pool_m.z).unwrap()
    };
    let (mut aware, mut blind) = (with(dist), with([0.0; 5]));
    let mut cmd = aquabot_robot::Command::IDLE;
    cmd.action[1] = 0.4;
    cmd.action[5] = 0.3;
    robot.send(&cmd).unwrap();
    let (mut err_aware, mut err_blind, mut n) = (0.0f64, 0.0f64, 0);
    for _ in 0..8 {
        robot.advance(0.4).unwrap();
        let frames = [(CameraId::PoolLeft, 0), (CameraId::PoolRight, 1)].map(|(c, i)| {
            let f = robot.render_now(c).unwrap();
            distort(&f, &exact[i].intrinsics.camera_matrix, &dist)
        });
        let imu = robot.proprioception();
        let truth = nalgebra::Vector3::from(robot.privileged().unwrap().position_m);
        let a = aware.fix([Some(&frames[0]), Some(&frames[1])], &imu).unwrap();
        let b = blind.fix([Some(&frames[0]), Some(&frames[1])], &imu).unwrap();
        if a.pose.quality == FixQuality::Good && b.pose.quality == FixQuality::Good {
            err_aware = err_aware.max((nalgebra::Vector3::from(a.pose.position_m) - truth).norm());
            err_blind = err_blind.max((nalgebra::Vector3::from(b.pose.position_m) - truth).norm());
            n += 1;
        }
    }
    eprintln!("{n} fixes through distorted lenses: worst error {err_aware:.4} m with the distortion, {err_blind:.4} m without");
    assert!(n >= 5, "only {n} good fixes through the distorted lenses");
    assert!(err_aware < 0.03, "with the distortion in the calibration: worst {err_aware} m");
    assert!(err_blind > err_aware, "ignoring distortion should cost accuracy: {err_blind} vs {err_aware} m");
}

#[test]
fn rig_check_localises_the_marker_in_a_rigs_video_streams_with_its_calibration_files() {
    let dir = tempfile::tempdir().unwrap();
    let mut robot = camera_robot(9);
    let truth = robot.privileged().unwrap();
    let q = nalgebra::UnitQuaternion::from_euler_angles(truth.rpy_rad[0], truth.rpy_rad[1], truth.rpy_rad[2]);
    let marker = nalgebra::Vector3::from(truth.position_m) + q * robot.hull_marker_centre_body_m().unwrap();
    // The pool cameras' views as two video files: "real" streams for a rig with backend external.
    for (cam, file) in [(CameraId::PoolLeft, "left.avi"), (CameraId::PoolRight, "right.avi")] {
        let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
        let mut w = videoio::VideoWriter::new(dir.path().join(file), fourcc, 10.0, Size::new(640, 480), true).unwrap();
        assert!(w.is_opened().unwrap());
        let bgr = aquabot_perception::frame_to_bgr(&robot.render_now(cam).unwrap()).unwrap();
        for _ in 0..15 {
            w.write(&bgr).unwrap();
        }
        w.release().unwrap();
    }
    let calib = repo().join("rigs/calib");
    let rig = format!(
        "name: video_rig\nbackend: external\nlocalisation: cameras\npool_cameras:\n  \
         - {{name: pool_left, source: left.avi, calibration: {0}/pool_left.yaml}}\n  \
         - {{name: pool_right, source: right.avi, calibration: {0}/pool_right.yaml}}\n",
        calib.display()
    );
    let rig_file = dir.path().join("rig.yaml");
    std::fs::write(&rig_file, rig).unwrap();
    let out = aquabot().args(["rig", "check", "--json", "--seconds", "20"]).arg(&rig_file).output().unwrap();
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let check: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(check["good"].as_u64().unwrap() >= 10, "{check}");
    for cam in check["cameras"].as_array().unwrap() {
        assert_eq!(cam["frames"].as_u64(), Some(15), "{cam}");
    }
    for f in check["fixes"].as_array().unwrap().iter().filter(|f| f["quality"] == "good") {
        let p: Vec<f64> = f["position_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let err = (nalgebra::Vector3::new(p[0], p[1], p[2]) - marker).norm();
        assert!(err < 0.03, "fix {p:?} is {err} m from the marker at {marker:?}");
    }
}

/// The factory's simulated robots at 96 pixels square.
fn sim96() -> aquabot_backends::SimRobots {
    aquabot_backends::sim_robots(SimConfig { onboard_resolution: 96, ..SimConfig::default() })
}
