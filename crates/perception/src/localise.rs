//! Pool-camera localisation: find the robot in each pool camera's image ([`RobotDetector`]; the
//! default is [`ArucoHullDetector`], OpenCV 4.6's `aruco` module on the marker on the hull's top),
//! triangulate with the two cameras' projection matrices (`triangulatePoints`), and fuse the
//! position with the IMU's attitude and the compass heading into a 6-DoF pose in the pool frame.
//!
//! Quality follows what was seen: both cameras, [`FixQuality::Good`]; one, [`FixQuality::Degraded`]
//! (its lines of sight are cut with the depth sensor's horizontal plane); none,
//! [`FixQuality::None`], and no position at all. What to do without a fix is the engine's choice.
//!
//! Speed: after a fix, each camera searches a window around where the robot was (the full image
//! only when that finds nothing), so a fix is two small detections, not two 640x480 ones.

use nalgebra::{UnitQuaternion, Vector3};
use opencv::core::{Mat, Point2f, Rect, Vector, CV_64F};
use opencv::prelude::*;
use opencv::{aruco, calib3d, imgproc};

use super::source::rgb_mat;
use super::PerceptionError;
use aquabot_types::{FixQuality, Frame, LocaliserSetup, PoolLocaliser, PoseEstimate, Proprioception};

pub use aquabot_types::camera::{Intrinsics, PoolCamera};

/// Geometry of a pool camera the localiser needs beyond projection.
trait PoolCameraRays {
    fn ray(&self, px: [f64; 2]) -> Vector3<f64>;
    fn has_distortion(&self) -> bool;
}

impl PoolCameraRays for PoolCamera {
    /// The unit line of sight through an (undistorted) pixel, in the pool frame.
    fn ray(&self, px: [f64; 2]) -> Vector3<f64> {
        let k = &self.intrinsics.camera_matrix;
        let d = Vector3::new((px[0] - k[(0, 2)]) / k[(0, 0)], (px[1] - k[(1, 2)]) / k[(1, 1)], 1.0);
        (self.pool_from_cam * d).normalize()
    }

    fn has_distortion(&self) -> bool {
        self.intrinsics.dist_coeffs.iter().any(|c| *c != 0.0)
    }
}

/// What a detector found: image points (full-image pixels) of the robot's keypoints, by index
/// into [`RobotDetector::keypoints_body_m`].
pub type Keypoints = Vec<(usize, [f64; 2])>;

/// Finds the robot in a pool camera's image. The ArUco marker is the default; a learned detector
/// implements the same trait with its own keypoints (one, the hull's centre, is enough).
pub trait RobotDetector: Send {
    /// The keypoints it reports, in the body frame (x forward, y left, z up, origin at the CG), m.
    fn keypoints_body_m(&self) -> &[Vector3<f64>];
    /// The keypoints seen in an 8-bit grey image (a window of the camera's image whose top-left
    /// pixel is `origin` in the full image), in full-image pixels; empty if the robot is not there.
    fn detect(&mut self, grey: &Mat, origin: (i32, i32)) -> Result<Keypoints, PerceptionError>;
}

/// The hull's ArUco marker, found with OpenCV's `aruco::detect_markers` (sub-pixel corners).
/// Keypoints: the marker's four outer corners, in OpenCV's order (top-left, top-right,
/// bottom-right, bottom-left of the marker image), on a hull that carries the marker's top edge
/// forward.
pub struct ArucoHullDetector {
    dictionary: opencv::core::Ptr<aruco::Dictionary>,
    params: opencv::core::Ptr<aruco::DetectorParameters>,
    id: i32,
    keypoints: Vec<Vector3<f64>>,
    /// Windows up to this many pixels are upsampled 2x before detection: a marker seen from
    /// across the pool is a few pixels per cell, too few for its outline to be traced reliably.
    pub upscale_max_area_px: i32,
    scaled: Mat,
    corners: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    rejected: Vector<Vector<Point2f>>,
}

impl ArucoHullDetector {
    /// Marker `id` of `DICT_4X4_50`, `side_m` wide (its black border included), its centre at
    /// `centre_body_m` on a face whose normal is body +z.
    pub fn new(id: i32, side_m: f64, centre_body_m: Vector3<f64>) -> Result<Self, PerceptionError> {
        let dictionary = aruco::get_predefined_dictionary(aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50)?;
        let mut params = aruco::DetectorParameters::create()?;
        params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
        // Seen from across the pool the marker is small and foreshortened: allow small outlines.
        params.set_min_marker_perimeter_rate(0.01);
        let h = 0.5 * side_m;
        let keypoints = [(h, h), (h, -h), (-h, -h), (-h, h)]
            .iter()
            .map(|&(x, y)| centre_body_m + Vector3::new(x, y, 0.0))
            .collect();
        Ok(ArucoHullDetector {
            dictionary,
            params,
            id,
            keypoints,
            upscale_max_area_px: 320 * 240,
            scaled: Mat::default(),
            corners: Vector::new(),
            ids: Vector::new(),
            rejected: Vector::new(),
        })
    }
}

impl ArucoHullDetector {
    /// OpenCV's detector parameters, to tune for a rig.
    pub fn parameters_mut(&mut self) -> &mut opencv::core::Ptr<aruco::DetectorParameters> {
        &mut self.params
    }
}

impl RobotDetector for ArucoHullDetector {
    fn keypoints_body_m(&self) -> &[Vector3<f64>] {
        &self.keypoints
    }

    fn detect(&mut self, grey: &Mat, origin: (i32, i32)) -> Result<Keypoints, PerceptionError> {
        let (w, h) = (grey.cols(), grey.rows());
        let scale = if w * h <= self.upscale_max_area_px { 2 } else { 1 };
        let image = if scale > 1 {
            let size = opencv::core::Size::new(w * scale, h * scale);
            imgproc::resize(grey, &mut self.scaled, size, 0.0, 0.0, imgproc::INTER_LINEAR)?;
            &self.scaled
        } else {
            grey
        };
        aruco::detect_markers(
            image,
            &self.dictionary,
            &mut self.corners,
            &mut self.ids,
            &self.params,
            &mut self.rejected,
        )?;
        // Back to the full image's pixels (resize maps pixel centres: x = (x' + 0.5) / s - 0.5).
        let s = scale as f32;
        let back = |v: f32, origin: i32| ((v + 0.5) / s - 0.5 + origin as f32) as f64;
        for (k, id) in self.ids.iter().enumerate() {
            if id != self.id {
                continue;
            }
            let c = self.corners.get(k)?;
            return Ok(c.iter().enumerate().map(|(i, p)| (i, [back(p.x, origin.0), back(p.y, origin.1)])).collect());
        }
        Ok(Vec::new())
    }
}

impl PoolLocaliser for Localiser {
    fn fix(&mut self, frames: [Option<&Frame>; 2], imu: &Proprioception) -> Result<PoseEstimate, String> {
        Localiser::fix(self, frames, imu).map(|f| f.pose).map_err(|e| e.to_string())
    }
}

/// A fix and what each camera contributed.
#[derive(Clone, Debug, PartialEq)]
pub struct Fix {
    pub pose: PoseEstimate,
    /// Per camera: did it see the robot.
    pub seen: [bool; 2],
}

/// Two pool cameras, a detector and the last fix: images in, poses out.
pub struct Localiser {
    cameras: [PoolCamera; 2],
    projections: [Mat; 2],
    detector: Box<dyn RobotDetector>,
    /// Height of the water surface above the pool floor, m (depth sensor: z = surface - depth).
    surface_z_m: f64,
    /// The last position fixed, for the search windows.
    last_position_m: Option<Vector3<f64>>,
    grey: [Mat; 2],
}

impl Localiser {
    /// The default pipeline for a setup: the hull's ArUco marker as the detector.
    pub fn from_setup(setup: &LocaliserSetup) -> Result<Self, PerceptionError> {
        use aquabot_types::marker::{HULL_MARKER_ID, HULL_MARKER_SIDE_M};
        let detector =
            ArucoHullDetector::new(HULL_MARKER_ID, HULL_MARKER_SIDE_M, Vector3::from(setup.marker_centre_body_m))?;
        Localiser::new(setup.cameras.clone(), Box::new(detector), setup.pool_depth_m)
    }

    pub fn new(
        cameras: [PoolCamera; 2],
        detector: Box<dyn RobotDetector>,
        surface_z_m: f64,
    ) -> Result<Self, PerceptionError> {
        let projections = [to_mat(&cameras[0].projection())?, to_mat(&cameras[1].projection())?];
        Ok(Localiser {
            cameras,
            projections,
            detector,
            surface_z_m,
            last_position_m: None,
            grey: [Mat::default(), Mat::default()],
        })
    }

    pub fn cameras(&self) -> &[PoolCamera; 2] {
        &self.cameras
    }

    /// Forgets the last position (a new episode): the next fix searches the whole images.
    pub fn reset(&mut self) {
        self.last_position_m = None;
    }

    /// A fix from the two cameras' frames (`None`: the camera gave nothing) and the IMU/compass
    /// reading. The fix's time is the frames' exposure; attitude is the IMU's.
    pub fn fix(&mut self, frames: [Option<&Frame>; 2], imu: &Proprioception) -> Result<Fix, PerceptionError> {
        let [r, p, y] = imu.rpy_rad;
        let pool_from_body = UnitQuaternion::from_euler_angles(r, p, y);
        let mut seen: [Keypoints; 2] = [Vec::new(), Vec::new()];
        for (i, frame) in frames.iter().enumerate() {
            let Some(frame) = frame else { continue };
            seen[i] = self.detect(i, frame, &pool_from_body)?;
        }
        let t_s = frames.iter().flatten().map(|f| f.captured_s).fold(f64::INFINITY, f64::min);
        let position = match (seen[0].is_empty(), seen[1].is_empty()) {
            (false, false) => self.triangulate(&seen, &pool_from_body)?,
            (false, true) => self.position_from_one(0, &seen[0], &pool_from_body, imu.depth_m),
            (true, false) => self.position_from_one(1, &seen[1], &pool_from_body, imu.depth_m),
            (true, true) => None,
        };
        let quality = match (position.is_some(), !seen[0].is_empty() && !seen[1].is_empty()) {
            (false, _) => FixQuality::None,
            (true, true) => FixQuality::Good,
            (true, false) => FixQuality::Degraded,
        };
        if position.is_some() {
            self.last_position_m = position;
        } else {
            self.last_position_m = None;
        }
        let p = position.unwrap_or_else(Vector3::zeros);
        let pose = PoseEstimate {
            t_s: if t_s.is_finite() { t_s } else { imu.t_s },
            position_m: [p.x, p.y, p.z],
            rpy_rad: imu.rpy_rad,
            quality,
        };
        Ok(Fix { pose, seen: [!seen[0].is_empty(), !seen[1].is_empty()] })
    }

    /// Detects in camera `i`, first in a window around the last position, then everywhere.
    fn detect(
        &mut self,
        i: usize,
        frame: &Frame,
        pool_from_body: &UnitQuaternion<f64>,
    ) -> Result<Keypoints, PerceptionError> {
        let rgb = rgb_mat(frame)?;
        let full = Rect::new(0, 0, frame.width as i32, frame.height as i32);
        // Only the window is converted to grey; the whole image only when the window fails.
        if let Some(window) = self.last_position_m.and_then(|p| self.window(i, &p, pool_from_body, full)) {
            imgproc::cvt_color_def(&Mat::roi(&rgb, window)?, &mut self.grey[i], imgproc::COLOR_RGB2GRAY)?;
            let found = self.detector.detect(&self.grey[i], (window.x, window.y))?;
            if !found.is_empty() {
                return undistort(&self.cameras[i], found);
            }
        }
        imgproc::cvt_color_def(&rgb, &mut self.grey[i], imgproc::COLOR_RGB2GRAY)?;
        let found = self.detector.detect(&self.grey[i], (0, 0))?;
        undistort(&self.cameras[i], found)
    }

    /// The image window around the robot's keypoints at `position`, padded by their extent.
    fn window(
        &self,
        i: usize,
        position: &Vector3<f64>,
        pool_from_body: &UnitQuaternion<f64>,
        full: Rect,
    ) -> Option<Rect> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for k in self.detector.keypoints_body_m() {
            let px = self.cameras[i].project(&(position + pool_from_body * k))?;
            for a in 0..2 {
                lo[a] = lo[a].min(px[a]);
                hi[a] = hi[a].max(px[a]);
            }
        }
        // Room for a move between fixes (0.6 m/s for 0.1 s is ~10 px across the pool) and for the
        // detector's quiet zone around the outline.
        let pad = 0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1]) + 16.0;
        let x0 = ((lo[0] - pad).floor() as i32).max(0);
        let y0 = ((lo[1] - pad).floor() as i32).max(0);
        let x1 = ((hi[0] + pad).ceil() as i32).min(full.width);
        let y1 = ((hi[1] + pad).ceil() as i32).min(full.height);
        (x1 - x0 >= 32 && y1 - y0 >= 32).then(|| Rect::new(x0, y0, x1 - x0, y1 - y0))
    }

    /// Both cameras: triangulate the keypoints both saw; the body origin from each, averaged.
    fn triangulate(
        &self,
        seen: &[Keypoints; 2],
        pool_from_body: &UnitQuaternion<f64>,
    ) -> Result<Option<Vector3<f64>>, PerceptionError> {
        let common: Vec<(usize, [f64; 2], [f64; 2])> = seen[0]
            .iter()
            .filter_map(|(k, a)| seen[1].iter().find(|(j, _)| j == k).map(|(_, b)| (*k, *a, *b)))
            .collect();
        if common.is_empty() {
            return Ok(None);
        }
        let n = common.len();
        type Pick = fn(&(usize, [f64; 2], [f64; 2])) -> [f64; 2];
        let rows = |pick: Pick| -> Result<Mat, PerceptionError> {
            let xs: Vec<f64> = common.iter().map(|c| pick(c)[0]).collect();
            let ys: Vec<f64> = common.iter().map(|c| pick(c)[1]).collect();
            Ok(Mat::from_slice_2d(&[xs, ys])?)
        };
        let (a, b) = (rows(|c| c.1)?, rows(|c| c.2)?);
        let mut points4 = Mat::default();
        calib3d::triangulate_points(&self.projections[0], &self.projections[1], &a, &b, &mut points4)?;
        let mut points4_f64 = Mat::default();
        points4.convert_to_def(&mut points4_f64, CV_64F)?;
        let keypoints = self.detector.keypoints_body_m();
        let mut sum = Vector3::zeros();
        for (col, (k, _, _)) in common.iter().enumerate() {
            let at = |row: i32| points4_f64.at_2d::<f64>(row, col as i32).copied();
            let w = at(3)?;
            if w.abs() < 1e-12 {
                return Ok(None);
            }
            let x = Vector3::new(at(0)? / w, at(1)? / w, at(2)? / w);
            sum += x - pool_from_body * keypoints[*k];
        }
        let p = sum / n as f64;
        Ok(p.iter().all(|v| v.is_finite()).then_some(p))
    }

    /// One camera: each keypoint's line of sight cut with the horizontal plane the depth sensor
    /// puts it on; the body origin from each, averaged.
    fn position_from_one(
        &self,
        i: usize,
        seen: &Keypoints,
        pool_from_body: &UnitQuaternion<f64>,
        depth_m: f64,
    ) -> Option<Vector3<f64>> {
        let cam = &self.cameras[i];
        let body_z = self.surface_z_m - depth_m;
        let keypoints = self.detector.keypoints_body_m();
        let mut sum = Vector3::zeros();
        for (k, px) in seen {
            let offset = pool_from_body * keypoints[*k];
            let d = cam.ray(*px);
            if d.z.abs() < 1e-3 {
                return None;
            }
            let t = (body_z + offset.z - cam.eye_m.z) / d.z;
            if t <= 0.0 {
                return None;
            }
            sum += cam.eye_m + d * t - offset;
        }
        Some(sum / seen.len() as f64)
    }
}

/// Removes lens distortion from detected points (kept in pixels of the same K).
fn undistort(cam: &PoolCamera, found: Keypoints) -> Result<Keypoints, PerceptionError> {
    if found.is_empty() || !cam.has_distortion() {
        return Ok(found);
    }
    let pts: Vector<Point2f> = found.iter().map(|(_, p)| Point2f::new(p[0] as f32, p[1] as f32)).collect();
    let k = to_mat(&cam.intrinsics.camera_matrix)?;
    let d = Mat::from_slice(&cam.intrinsics.dist_coeffs)?;
    let mut out = Vector::<Point2f>::new();
    calib3d::undistort_points(&pts, &mut out, &k, &d, &opencv::core::no_array(), &k)?;
    Ok(found.iter().zip(out.iter()).map(|((i, _), p)| (*i, [p.x as f64, p.y as f64])).collect())
}

/// A nalgebra matrix as an OpenCV CV_64F Mat.
pub(crate) fn to_mat<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Result<Mat, PerceptionError> {
    let rows: Vec<Vec<f64>> = (0..R).map(|r| (0..C).map(|c| m[(r, c)]).collect()).collect();
    Ok(Mat::from_slice_2d(&rows)?)
}
