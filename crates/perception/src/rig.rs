//! The rig at run time: each pool camera's calibration file (intrinsics and its pose in the pool
//! frame), and rig calibration, which finds those poses (`aquabot calibrate rig`).
//!
//! Rig calibration is a survey: a marker (the one on the hull, or a loose one) is placed at
//! poses measured in the pool frame, each pool camera photographs it, and `solvePnP` fits the
//! camera's pose to the marker corners it saw in all views. The poses go in a views file:
//!
//! ```yaml
//! target: {id: 0, side_m: 0.30, centre_m: [0.0, 0.0, 0.077]}   # marker centre in the target's frame
//! cameras:
//!   pool_left: {intrinsics: pool_left_intrinsics.yaml}          # from `aquabot calibrate intrinsics`
//!   pool_right: {intrinsics: pool_right_intrinsics.yaml}
//! views:
//!   - position_m: [0.5, -0.4, 0.6]                              # the target frame's origin, pool frame
//!     rpy_deg: [0.0, 0.0, 30.0]
//!     images: {pool_left: v000_pool_left.png, pool_right: v000_pool_right.png}
//! ```
//!
//! On the simulator, `aquabot sim rig-views` writes such a survey from its exact poses.
//!
//! Calibration files extend OpenCV's camera YAML (see [`super::calib`]) with `rvec` and `tvec`,
//! the pool-to-camera transform in OpenCV's convention (what `solvePnP` returns).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use opencv::core::{FileStorage, Mat, Point2d, Point3d, Vector, CV_64F};
use opencv::prelude::*;
use opencv::{calib3d, imgproc};
use serde::{Deserialize, Serialize};

use super::calib::{load_intrinsics, write_intrinsics_fields};
use super::localise::{ArucoHullDetector, Intrinsics, PoolCamera, RobotDetector};
use super::PerceptionError;
use aquabot_spec::rig::{RigSpec, SIM_POOL_CAMERAS};
use aquabot_spec::Loaded;

fn io_err(path: &Path, what: impl std::fmt::Display) -> PerceptionError {
    PerceptionError::Io(format!("{}: {what}", path.display()))
}

/// How well a camera's pose fits the survey.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExtrinsicsFit {
    pub camera: String,
    /// RMS reprojection error of the surveyed corners, pixels.
    pub rms_px: f64,
    /// Corners used, and the views they came from.
    pub points: usize,
    pub views: usize,
}

/// Writes a pool camera's calibration: intrinsics, `rvec`/`tvec` (pool to camera), and the fit.
pub fn save_pool_camera(path: &Path, cam: &PoolCamera, fit: &ExtrinsicsFit) -> Result<(), PerceptionError> {
    let tmp = path.with_extension("yaml.tmp");
    let mut fs = FileStorage::new(&tmp, opencv::core::FileStorage_Mode::WRITE as i32, "")?;
    if !fs.is_opened()? {
        return Err(io_err(&tmp, "cannot write"));
    }
    write_intrinsics_fields(&mut fs, &cam.intrinsics)?;
    let cam_from_pool = cam.pool_from_cam.transpose();
    let rvec = Rotation3::from_matrix_unchecked(cam_from_pool).scaled_axis();
    let tvec = -(cam_from_pool * cam.eye_m);
    fs.write_str("camera_name", &cam.name)?;
    fs.write_mat("rvec", &Mat::from_slice_2d(&[[rvec.x], [rvec.y], [rvec.z]])?)?;
    fs.write_mat("tvec", &Mat::from_slice_2d(&[[tvec.x], [tvec.y], [tvec.z]])?)?;
    fs.write_f64("rig_rms_px", fit.rms_px)?;
    fs.write_i32("rig_points", fit.points as i32)?;
    fs.write_i32("rig_views", fit.views as i32)?;
    fs.release()?;
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

/// Reads a pool camera's calibration written by [`save_pool_camera`].
pub fn load_pool_camera(path: &Path, name: &str) -> Result<PoolCamera, PerceptionError> {
    let intrinsics = load_intrinsics(path)?;
    let fs = FileStorage::new(path, opencv::core::FileStorage_Mode::READ as i32, "")?;
    let vec3 = |key: &str| -> Result<Vector3<f64>, PerceptionError> {
        let node = fs.get(key)?;
        if node.empty()? {
            return Err(io_err(path, format!("no `{key}`: not a rig calibration (run `aquabot calibrate rig`)")));
        }
        let mut m = Mat::default();
        node.mat()?.convert_to_def(&mut m, CV_64F)?;
        let v = m.data_typed::<f64>()?;
        if v.len() != 3 {
            return Err(io_err(path, format!("`{key}` must have 3 values, got {}", v.len())));
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    };
    let (rvec, tvec) = (vec3("rvec")?, vec3("tvec")?);
    let cam_from_pool = Rotation3::from_scaled_axis(rvec).into_inner();
    Ok(PoolCamera {
        name: name.to_string(),
        intrinsics,
        eye_m: -(cam_from_pool.transpose() * tvec),
        pool_from_cam: cam_from_pool.transpose(),
    })
}

/// The rig's two pool cameras in the localiser's order: the simulator's order (`pool_left`,
/// `pool_right`) for a sim rig, the file's order otherwise. A sim camera without a calibration
/// file takes the simulator's exact one from `sim_exact`.
pub fn rig_cameras(
    rig: &Loaded<RigSpec>,
    sim_exact: Option<&[PoolCamera; 2]>,
) -> Result<[PoolCamera; 2], PerceptionError> {
    let mut specs: Vec<_> = rig.spec.pool_cameras.iter().collect();
    if rig.spec.pool_cameras.iter().all(|c| c.is_sim()) {
        specs.sort_by_key(|c| SIM_POOL_CAMERAS.iter().position(|n| *n == c.name));
    }
    let mut out = Vec::with_capacity(2);
    for cam in specs {
        let one = match (&cam.calibration, sim_exact) {
            (Some(f), _) => {
                let c = load_pool_camera(&rig.resolve(f), &cam.name)?;
                if let Some([w, h]) = cam.size {
                    if (c.intrinsics.width, c.intrinsics.height) != (w, h) {
                        return Err(io_err(
                            &rig.resolve(f),
                            format!(
                                "calibrated at {}x{}, the rig resizes {} to {w}x{h}",
                                c.intrinsics.width, c.intrinsics.height, cam.name
                            ),
                        ));
                    }
                }
                c
            }
            (None, Some(exact)) => exact
                .iter()
                .find(|c| c.name == cam.name)
                .cloned()
                .ok_or_else(|| io_err(&rig.path, format!("the simulator has no pool camera `{}`", cam.name)))?,
            (None, None) => return Err(io_err(&rig.path, format!("camera `{}` has no calibration", cam.name))),
        };
        out.push(one);
    }
    out.try_into().map_err(|_| io_err(&rig.path, "a rig needs exactly two pool cameras"))
}

/// The survey's target: an ArUco marker (`DICT_4X4_50`) on a face whose normal is the target
/// frame's +z, its top edge along +x.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurveyTarget {
    pub id: u32,
    pub side_m: f64,
    /// The marker's centre in the target's frame, m (for the hull's marker: the body frame).
    #[serde(default)]
    pub centre_m: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurveyCamera {
    /// The camera's intrinsics file (OpenCV YAML), relative to the views file.
    pub intrinsics: PathBuf,
}

/// One surveyed pose of the target and the images each camera took of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurveyView {
    pub position_m: [f64; 3],
    #[serde(default)]
    pub rpy_deg: [f64; 3],
    /// Camera name -> image file, relative to the views file.
    pub images: BTreeMap<String, PathBuf>,
}

/// A views file: the target, the cameras, the surveyed views.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Survey {
    pub target: SurveyTarget,
    pub cameras: BTreeMap<String, SurveyCamera>,
    pub views: Vec<SurveyView>,
}

/// Fits a camera's pose to pool points and the pixels they were seen at (`solvePnP`, iterative,
/// on undistorted geometry through the intrinsics' distortion). Returns the camera and the RMS
/// reprojection error in pixels.
pub fn fit_pose(
    name: &str,
    intrinsics: &Intrinsics,
    points_pool_m: &[Vector3<f64>],
    pixels: &[[f64; 2]],
) -> Result<(PoolCamera, f64), PerceptionError> {
    if points_pool_m.len() < 6 || points_pool_m.len() != pixels.len() {
        return Err(PerceptionError::Io(format!(
            "{name}: a pose needs at least 6 surveyed corners seen by the camera, got {}",
            points_pool_m.len().min(pixels.len())
        )));
    }
    let object: Vector<Point3d> = points_pool_m.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let image: Vector<Point2d> = pixels.iter().map(|p| Point2d::new(p[0], p[1])).collect();
    let k = super::localise::to_mat(&intrinsics.camera_matrix)?;
    let d = Mat::from_slice(&intrinsics.dist_coeffs)?;
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    // EPnP for a start that needs no guess, then Levenberg-Marquardt on all points.
    calib3d::solve_pnp(&object, &image, &k, &d, &mut rvec, &mut tvec, false, calib3d::SOLVEPNP_EPNP)?;
    calib3d::solve_pnp(&object, &image, &k, &d, &mut rvec, &mut tvec, true, calib3d::SOLVEPNP_ITERATIVE)?;
    let mut projected = Vector::<Point2d>::new();
    calib3d::project_points_def(&object, &rvec, &tvec, &k, &d, &mut projected)?;
    let sq: f64 = projected.iter().zip(image.iter()).map(|(a, b)| (a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sum();
    let rms = (sq / image.len() as f64).sqrt();
    let read3 = |m: &Mat| -> Result<Vector3<f64>, PerceptionError> {
        let mut m64 = Mat::default();
        m.convert_to_def(&mut m64, CV_64F)?;
        let v = m64.data_typed::<f64>()?;
        Ok(Vector3::new(v[0], v[1], v[2]))
    };
    let cam_from_pool = Rotation3::from_scaled_axis(read3(&rvec)?).into_inner();
    let t = read3(&tvec)?;
    let cam = PoolCamera {
        name: name.to_string(),
        intrinsics: intrinsics.clone(),
        eye_m: -(cam_from_pool.transpose() * t),
        pool_from_cam: cam_from_pool.transpose(),
    };
    Ok((cam, rms))
}

/// Calibrates every camera of a survey: detects the target in each view's image, places its
/// corners in the pool frame by the view's surveyed pose, and fits each camera's pose.
pub fn calibrate_rig(survey: &Survey, dir: &Path) -> Result<Vec<(PoolCamera, ExtrinsicsFit)>, PerceptionError> {
    let t = &survey.target;
    let mut detector = ArucoHullDetector::new(t.id as i32, t.side_m, Vector3::from(t.centre_m))?;
    let keypoints: Vec<Vector3<f64>> = detector.keypoints_body_m().to_vec();
    let mut out = Vec::new();
    for (name, cam) in &survey.cameras {
        let intrinsics = load_intrinsics(&dir.join(&cam.intrinsics))?;
        let (mut points, mut pixels, mut views) = (Vec::new(), Vec::new(), 0);
        for (v, view) in survey.views.iter().enumerate() {
            let Some(image) = view.images.get(name) else { continue };
            let path = dir.join(image);
            let (w, h, rgb) = super::decode_png(&path)?;
            if (w, h) != (intrinsics.width, intrinsics.height) {
                return Err(io_err(
                    &path,
                    format!("is {w}x{h}, camera `{name}` is calibrated at {}x{}", intrinsics.width, intrinsics.height),
                ));
            }
            let mut grey = Mat::default();
            let rgb_mat = Mat::new_rows_cols_with_data(h as i32, w as i32, super::bytemuck_rgb(&rgb))?;
            imgproc::cvt_color_def(&rgb_mat, &mut grey, imgproc::COLOR_RGB2GRAY)?;
            let found = detector.detect(&grey, (0, 0))?;
            if found.is_empty() {
                tracing::debug!(camera = %name, view = v, "target not found");
                continue;
            }
            let [r, p, y] = view.rpy_deg.map(f64::to_radians);
            let pool_from_target = UnitQuaternion::from_euler_angles(r, p, y);
            let origin = Vector3::from(view.position_m);
            for (k, px) in found {
                points.push(origin + pool_from_target * keypoints[k]);
                pixels.push(px);
            }
            views += 1;
        }
        let (camera, rms_px) = fit_pose(name, &intrinsics, &points, &pixels)?;
        out.push((camera, ExtrinsicsFit { camera: name.clone(), rms_px, points: points.len(), views }));
    }
    Ok(out)
}

/// Angle between two rotations, degrees (for comparing a calibration with the truth).
pub fn rotation_error_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let r = Rotation3::from_matrix_unchecked(a.transpose() * b);
    r.angle().to_degrees()
}

/// What `aquabot rig check` saw: per camera the stream's statistics, and the fixes.
#[derive(Clone, Debug, Serialize)]
pub struct RigCheck {
    pub rig: String,
    pub cameras: Vec<CameraCheck>,
    pub fixes: Vec<CheckFix>,
    pub good: usize,
    pub degraded: usize,
    pub none: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct CameraCheck {
    pub name: String,
    pub source: String,
    pub frames: u64,
    pub dropped: u64,
    pub mean_latency_ms: f64,
    pub marker_seen: u64,
}

/// One fix of the check: the marker's centre in the pool frame (no IMU: the robot is taken as
/// level and heading 0, so the position is the marker's, not the body's).
#[derive(Clone, Debug, Serialize)]
pub struct CheckFix {
    pub t_s: f64,
    pub quality: &'static str,
    pub position_m: Option<[f64; 3]>,
}

/// A rig's two pool cameras (their calibrations, in the localiser's order) and their streams,
/// opened from each camera's `source:` (a file relative to the rig).
pub fn open_pool_streams(
    rig: &Loaded<RigSpec>,
) -> Result<([PoolCamera; 2], Vec<super::source::VideoCaptureSource>), PerceptionError> {
    use super::source::{CaptureOptions, StreamLocation, VideoCaptureSource};
    use aquabot_robot::CameraId;
    let cameras = rig_cameras(rig, None)?;
    let mut sources = Vec::with_capacity(2);
    for (cam, id) in cameras.iter().zip([CameraId::PoolLeft, CameraId::PoolRight]) {
        let spec =
            rig.spec.pool_cameras.iter().find(|c| c.name == cam.name).ok_or_else(|| io_err(&rig.path, "camera"))?;
        let mut location = StreamLocation::parse(&spec.source);
        if let StreamLocation::File(p) = &location {
            location = StreamLocation::File(rig.resolve(p));
        }
        let options = CaptureOptions { size: spec.size.map(|[w, h]| (w, h)), realtime: true, camera: id };
        sources.push(VideoCaptureSource::open(&cam.name, &location, options)?);
    }
    Ok((cameras, sources))
}

/// Opens a rig's pool-camera streams (its `source:`s), reads them for up to `seconds` (or until
/// they end) and localises the marker in every pair of frames with the rig's calibrations. A rig
/// whose sources are `sim` is checked through `aquabot run` instead.
pub fn check_rig(rig: &Loaded<RigSpec>, seconds: f64) -> Result<RigCheck, PerceptionError> {
    use super::localise::Localiser;
    use super::source::FrameSource;
    use aquabot_robot::{FixQuality, Proprioception};
    use std::time::{Duration, Instant};
    if rig.spec.pool_cameras.iter().any(|c| c.is_sim()) {
        return Err(io_err(&rig.path, "its cameras are the simulator's (`source: sim`): nothing to open"));
    }
    let (cameras, streams) = open_pool_streams(rig)?;
    let source_of = |name: &str| rig.spec.pool_cameras.iter().find(|c| c.name == name).map(|c| c.source.clone());
    let mut sources: Vec<_> = cameras.iter().map(|c| source_of(&c.name).unwrap_or_default()).zip(streams).collect();
    let m = &rig.spec.marker;
    let detector = ArucoHullDetector::new(m.id as i32, m.side_m, Vector3::zeros())?;
    // The pool's depth is not needed: a one-camera fix, which needs the depth sensor, is not
    // attempted without the robot.
    let mut localiser = Localiser::new(cameras.clone(), Box::new(detector), 0.0)?;
    let level = Proprioception {
        t_s: 0.0,
        gripper_opening: f64::NAN,
        gripper_rate: 0.0,
        rpy_rad: [0.0; 3],
        rates_radps: [0.0; 3],
        depth_m: f64::NAN,
    };
    let (mut fixes, mut seen) = (Vec::new(), [0u64; 2]);
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < seconds {
        let Some(a) = sources[0].1.wait_latest(Duration::from_millis(500))? else {
            if sources[0].1.stats().ended {
                break;
            }
            continue;
        };
        // The other camera's newest frame, waiting at most one frame period for it.
        let b = match sources[1].1.latest()? {
            Some(b) => Some(b),
            None => sources[1].1.wait_latest(Duration::from_millis(150))?,
        };
        let fix = localiser.fix([Some(&a.frame), b.as_ref().map(|b| &b.frame)], &level)?;
        for (k, s) in fix.seen.iter().enumerate() {
            seen[k] += *s as u64;
        }
        let p = fix.pose.position_m;
        let finite = p.iter().all(|v| v.is_finite());
        let quality = match fix.pose.quality {
            FixQuality::Good if finite => "good",
            FixQuality::Degraded if finite => "degraded",
            _ => "none",
        };
        fixes.push(CheckFix { t_s: a.frame.captured_s, quality, position_m: (quality != "none").then_some(p) });
    }
    let count = |q: &str| fixes.iter().filter(|f| f.quality == q).count();
    let (good, degraded, none) = (count("good"), count("degraded"), count("none"));
    let cameras = sources
        .iter()
        .zip(&cameras)
        .zip(seen)
        .map(|(((source, s), cam), marker_seen)| {
            let st = s.stats();
            CameraCheck {
                name: cam.name.clone(),
                source: source.clone(),
                frames: st.decoded,
                dropped: st.dropped,
                mean_latency_ms: st.mean_latency_ms,
                marker_seen,
            }
        })
        .collect();
    Ok(RigCheck { rig: rig.spec.name.clone(), cameras, fixes, good, degraded, none })
}
