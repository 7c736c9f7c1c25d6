//! Camera calibration: intrinsics (camera matrix and distortion) from chessboard images, through
//! OpenCV's `findChessboardCorners`, `cornerSubPix` and `calibrateCamera`.
//!
//! Calibrations are saved in OpenCV's own YAML (`cv::FileStorage`: `image_width`, `image_height`,
//! `camera_matrix`, `distortion_coefficients`, `rms_px`), the format OpenCV tools and ROS camera
//! drivers read, so a calibration made elsewhere can be referenced as it is.

use std::path::Path;

use nalgebra::Matrix3;
use opencv::core::{FileStorage, Mat, Point2f, Point3f, Size, TermCriteria, Vector, CV_64F};
use opencv::prelude::*;
use opencv::{calib3d, imgproc};

use super::localise::{to_mat, Intrinsics};
use super::PerceptionError;

/// A chessboard's geometry as calibration needs it: inner corners per row and per column, and
/// the side of a square.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardGeometry {
    pub inner_corners: (usize, usize),
    pub square_m: f64,
}

/// Finds the chessboard's inner corners in an RGB image (sub-pixel), in OpenCV's order; `None`
/// if the whole board is not visible.
pub fn find_chessboard(
    width: usize,
    height: usize,
    rgb: &[u8],
    board: &BoardGeometry,
) -> Result<Option<Vec<[f64; 2]>>, PerceptionError> {
    let pixels = super::bytemuck_rgb(rgb);
    let rgb = Mat::new_rows_cols_with_data(height as i32, width as i32, pixels)?;
    let mut grey = Mat::default();
    imgproc::cvt_color_def(&rgb, &mut grey, imgproc::COLOR_RGB2GRAY)?;
    let pattern = Size::new(board.inner_corners.0 as i32, board.inner_corners.1 as i32);
    let mut corners = Vector::<Point2f>::new();
    // FAST_CHECK: an image without the board is rejected quickly instead of searched at length.
    let flags = calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE | calib3d::CALIB_CB_FAST_CHECK;
    if !calib3d::find_chessboard_corners(&grey, pattern, &mut corners, flags)? {
        return Ok(None);
    }
    let criteria = TermCriteria::new(
        opencv::core::TermCriteria_Type::COUNT as i32 | opencv::core::TermCriteria_Type::EPS as i32,
        50,
        1e-4,
    )?;
    imgproc::corner_sub_pix(&grey, &mut corners, Size::new(5, 5), Size::new(-1, -1), criteria)?;
    Ok(Some(corners.iter().map(|p| [p.x as f64, p.y as f64]).collect()))
}

/// The result of an intrinsics calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct IntrinsicsCalibration {
    pub intrinsics: Intrinsics,
    /// RMS reprojection error over all corners, pixels.
    pub rms_px: f64,
    pub views: usize,
}

/// Calibrates a camera from the corners found in `views` (each from [`find_chessboard`]).
/// Needs at least 3 views; 10 or more at varied tilts give a good camera matrix.
pub fn calibrate_intrinsics(
    views: &[Vec<[f64; 2]>],
    board: &BoardGeometry,
    width: usize,
    height: usize,
) -> Result<IntrinsicsCalibration, PerceptionError> {
    if views.len() < 3 {
        return Err(PerceptionError::Io(format!("calibration needs at least 3 chessboard views, got {}", views.len())));
    }
    let (nx, ny) = board.inner_corners;
    let object: Vector<Point3f> = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| Point3f::new((i as f64 * board.square_m) as f32, (j as f64 * board.square_m) as f32, 0.0))
        .collect();
    let mut object_points = Vector::<Vector<Point3f>>::new();
    let mut image_points = Vector::<Vector<Point2f>>::new();
    for (k, v) in views.iter().enumerate() {
        if v.len() != nx * ny {
            return Err(PerceptionError::Io(format!("view {k}: {} corners, the board has {}", v.len(), nx * ny)));
        }
        object_points.push(object.clone());
        image_points.push(v.iter().map(|p| Point2f::new(p[0] as f32, p[1] as f32)).collect());
    }
    let mut k = Mat::default();
    let mut d = Mat::default();
    let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let rms = calib3d::calibrate_camera_def(
        &object_points,
        &image_points,
        Size::new(width as i32, height as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
    )?;
    let camera_matrix = read_matrix3(&k)?;
    let mut dist_coeffs = [0.0; 5];
    let mut d64 = Mat::default();
    d.convert_to_def(&mut d64, CV_64F)?;
    for (i, c) in d64.data_typed::<f64>()?.iter().take(5).enumerate() {
        dist_coeffs[i] = *c;
    }
    Ok(IntrinsicsCalibration {
        intrinsics: Intrinsics { width, height, camera_matrix, dist_coeffs },
        rms_px: rms,
        views: views.len(),
    })
}

fn read_matrix3(m: &Mat) -> Result<Matrix3<f64>, PerceptionError> {
    let mut m64 = Mat::default();
    m.convert_to_def(&mut m64, CV_64F)?;
    if m64.rows() != 3 || m64.cols() != 3 {
        return Err(PerceptionError::Io(format!("camera_matrix is {}x{}, not 3x3", m64.rows(), m64.cols())));
    }
    let mut out = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..3 {
            out[(r, c)] = *m64.at_2d::<f64>(r as i32, c as i32)?;
        }
    }
    Ok(out)
}

/// Writes a calibration as OpenCV YAML (atomically: a temporary file beside it, then a rename).
pub fn save_intrinsics(path: &Path, calib: &IntrinsicsCalibration) -> Result<(), PerceptionError> {
    let io = |e: std::io::Error| PerceptionError::Io(format!("{}: {e}", path.display()));
    let tmp = path.with_extension("yaml.tmp");
    let mut fs = FileStorage::new(&tmp, opencv::core::FileStorage_Mode::WRITE as i32, "")?;
    if !fs.is_opened()? {
        return Err(PerceptionError::Io(format!("{}: cannot write", tmp.display())));
    }
    write_intrinsics_fields(&mut fs, &calib.intrinsics)?;
    fs.write_f64("rms_px", calib.rms_px)?;
    fs.write_i32("views", calib.views as i32)?;
    fs.release()?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// The intrinsics' fields of a calibration file (shared with the rig's pool-camera files).
pub(crate) fn write_intrinsics_fields(fs: &mut FileStorage, i: &Intrinsics) -> Result<(), PerceptionError> {
    fs.write_i32("image_width", i.width as i32)?;
    fs.write_i32("image_height", i.height as i32)?;
    fs.write_mat("camera_matrix", &to_mat(&i.camera_matrix)?)?;
    fs.write_mat("distortion_coefficients", &Mat::from_slice_2d(&[i.dist_coeffs])?)?;
    Ok(())
}

/// Reads a calibration written by [`save_intrinsics`] (or by OpenCV's own calibration tools).
pub fn load_intrinsics(path: &Path) -> Result<Intrinsics, PerceptionError> {
    let bad = |what: &str| PerceptionError::Io(format!("{}: {what}", path.display()));
    if !path.is_file() {
        return Err(bad("no such file"));
    }
    let fs = FileStorage::new(path, opencv::core::FileStorage_Mode::READ as i32, "")?;
    if !fs.is_opened()? {
        return Err(bad("not an OpenCV YAML file"));
    }
    let width = fs.get("image_width")?.to_i32()?;
    let height = fs.get("image_height")?.to_i32()?;
    if width <= 0 || height <= 0 {
        return Err(bad("image_width and image_height must be > 0"));
    }
    let camera_matrix = read_matrix3(&fs.get("camera_matrix")?.mat()?).map_err(|e| bad(&e.to_string()))?;
    let d = fs.get("distortion_coefficients")?.mat()?;
    let mut d64 = Mat::default();
    d.convert_to_def(&mut d64, CV_64F)?;
    let mut dist_coeffs = [0.0; 5];
    let values = d64.data_typed::<f64>()?;
    if values.len() < 4 {
        return Err(bad("distortion_coefficients needs at least k1, k2, p1, p2"));
    }
    for (i, c) in values.iter().take(5).enumerate() {
        dist_coeffs[i] = *c;
    }
    Ok(Intrinsics { width: width as usize, height: height as usize, camera_matrix, dist_coeffs })
}
