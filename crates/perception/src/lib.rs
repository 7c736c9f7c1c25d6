//! Perception with OpenCV: image encoding, camera streams ([`source`]), pool-camera
//! localisation ([`localise`]), camera calibration ([`calib`]), the rig's cameras and their
//! survey ([`rig`]), the jaw opening read from the front camera ([`gripper`]), and video files
//! read frame by frame ([`video`]).
//!
//! Nothing here controls the robot: localisation turns images and the IMU into a pose estimate,
//! and what to do without one is the engine's decision.

pub mod calib;
pub mod gripper;
pub mod localise;
pub mod pilot;
pub mod rig;
pub mod source;
pub mod video;

use std::path::Path;

use opencv::core::{Mat, Vec3b, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

use aquabot_robot::Frame;

#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("{0}")]
    Io(String),
}

/// A frame as an OpenCV BGR image.
pub fn frame_to_bgr(frame: &Frame) -> Result<Mat, PerceptionError> {
    let pixels: &[Vec3b] = bytemuck_rgb(&frame.rgb);
    let rgb = Mat::new_rows_cols_with_data(frame.height as i32, frame.width as i32, pixels)?;
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&rgb, &mut bgr, imgproc::COLOR_RGB2BGR)?;
    Ok(bgr)
}

/// The OpenCV version this build links (`aquabot doctor`).
pub fn opencv_version() -> Result<String, PerceptionError> {
    Ok(opencv::core::get_version_string()?)
}

#[allow(unsafe_code)] // Reviewed: the crate's one unsafe block, a layout-compatible reinterpretation.
pub(crate) fn bytemuck_rgb(bytes: &[u8]) -> &[Vec3b] {
    // SAFETY: Vec3b is #[repr(C)] [u8; 3] (alignment 1): a byte slice of length 3n is n of them.
    let n = bytes.len() / 3;
    unsafe { std::slice::from_raw_parts(bytes.as_ptr() as *const Vec3b, n) }
}

/// PNG bytes of a frame (deterministic: same pixels, same bytes).
pub fn encode_png(frame: &Frame) -> Result<Vec<u8>, PerceptionError> {
    let bgr = frame_to_bgr(frame)?;
    let mut buf = Vector::<u8>::new();
    imgcodecs::imencode(".png", &bgr, &mut buf, &Vector::new())?;
    Ok(buf.to_vec())
}

/// JPEG bytes of a frame (demonstration datasets).
pub fn encode_jpeg(frame: &Frame, quality: i32) -> Result<Vec<u8>, PerceptionError> {
    encode_bgr_jpeg(&frame_to_bgr(frame)?, quality)
}

/// JPEG bytes of an OpenCV BGR image.
pub(crate) fn encode_bgr_jpeg(bgr: &Mat, quality: i32) -> Result<Vec<u8>, PerceptionError> {
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, quality]);
    imgcodecs::imencode(".jpg", bgr, &mut buf, &params)?;
    Ok(buf.to_vec())
}

/// Decodes JPEG or PNG bytes into (width, height, RGB bytes).
pub fn decode_image(bytes: &[u8]) -> Result<(usize, usize, Vec<u8>), PerceptionError> {
    let buf = Vector::<u8>::from_slice(bytes);
    let bgr = imgcodecs::imdecode(&buf, imgcodecs::IMREAD_COLOR)?;
    if bgr.empty() {
        return Err(PerceptionError::Io("not a decodable image".into()));
    }
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB)?;
    Ok((rgb.cols() as usize, rgb.rows() as usize, rgb.data_bytes()?.to_vec()))
}

/// Writes a frame as PNG, atomically (a temporary file beside it, then a rename).
pub fn write_png(path: &Path, frame: &Frame) -> Result<(), PerceptionError> {
    let bytes = encode_png(frame)?;
    let tmp = path.with_extension("png.tmp");
    std::fs::write(&tmp, &bytes)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| PerceptionError::Io(format!("{}: {e}", path.display())))
}

/// Decodes a PNG into (width, height, RGB bytes).
pub fn decode_png(path: &Path) -> Result<(usize, usize, Vec<u8>), PerceptionError> {
    let bgr = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR)?;
    if bgr.empty() {
        return Err(PerceptionError::Io(format!("{}: not a readable image", path.display())));
    }
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB)?;
    let (w, h) = (rgb.cols() as usize, rgb.rows() as usize);
    Ok((w, h, rgb.data_bytes()?.to_vec()))
}
