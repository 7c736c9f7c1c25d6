//! Reading video files frame by frame with OpenCV's FFmpeg backend (the videos of a LeRobot
//! dataset: AV1, which Debian's libavcodec decodes with libdav1d, or H.264, in MP4).

use std::path::Path;

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio;

use crate::PerceptionError;

/// One decoded frame: its presentation time in the file, its size and its pixels as JPEG.
pub struct EncodedFrame {
    pub t_s: f64,
    pub width: usize,
    pub height: usize,
    pub jpeg: Vec<u8>,
}

/// A video file opened for reading, frames in presentation order.
pub struct VideoReader {
    capture: videoio::VideoCapture,
    quality: i32,
    frame: Mat,
    /// The time of the frame read last.
    last_s: Option<f64>,
}

impl VideoReader {
    /// Opens `path` with FFmpeg; frames come back as JPEG at `quality` (as demonstrations keep
    /// them).
    pub fn open(path: &Path, quality: i32) -> Result<Self, PerceptionError> {
        let name = path.to_str().ok_or_else(|| PerceptionError::Io(format!("{}: not a UTF-8 path", path.display())))?;
        if !path.is_file() {
            return Err(PerceptionError::Io("no such file".into()));
        }
        let capture = videoio::VideoCapture::from_file(name, videoio::CAP_FFMPEG)?;
        if !capture.is_opened()? {
            return Err(PerceptionError::Io("OpenCV's FFmpeg cannot open it as a video (codec or container)".into()));
        }
        Ok(VideoReader { capture, quality, frame: Mat::default(), last_s: None })
    }

    /// The next frame, or `None` at the end of the file.
    pub fn next_frame(&mut self) -> Result<Option<EncodedFrame>, PerceptionError> {
        if !self.capture.read(&mut self.frame)? || self.frame.empty() {
            return Ok(None);
        }
        // The presentation time of the frame just read (FFmpeg's pts in the stream's time base).
        // OpenCV 4.6 reports 0 for a frame that comes out while the decoder drains at the end of
        // the file (seen with dav1d): that frame is the one after the last, a frame period on.
        let pts_s = self.capture.get(videoio::CAP_PROP_POS_MSEC)? / 1000.0;
        let t_s = match self.last_s {
            Some(last) if pts_s <= last => last + 1.0 / self.capture.get(videoio::CAP_PROP_FPS)?.max(1e-3),
            _ => pts_s,
        };
        self.last_s = Some(t_s);
        Ok(Some(EncodedFrame {
            t_s,
            width: self.frame.cols() as usize,
            height: self.frame.rows() as usize,
            jpeg: crate::encode_bgr_jpeg(&self.frame, self.quality)?,
        }))
    }
}
