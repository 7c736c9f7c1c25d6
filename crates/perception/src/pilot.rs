//! The pilot's screen (`aquabot teleop --view window`): the robot's cameras side by side in an
//! OpenCV window, scaled up, with the status overlaid, as a topside's video screen shows them.

use opencv::core::{Mat, Point, Scalar, Size, CV_8UC3};
use opencv::prelude::*;
use opencv::{highgui, imgproc};

use aquabot_types::{CameraId, Frame};

use crate::PerceptionError;

/// Each camera's picture is shown this many times its size (the sim's 96 px frames as 288 px).
const SCALE: i32 = 3;
/// The status band under the pictures, in pixels per line.
const LINE_PX: i32 = 22;

/// An open window showing the newest frames.
pub struct PilotWindow {
    name: String,
    frames: Vec<Frame>,
}

impl PilotWindow {
    /// Opens the window; fails where there is no display to open it on.
    pub fn open(name: &str) -> Result<Self, PerceptionError> {
        if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
            return Err(PerceptionError::Io("no display (DISPLAY is not set): the pilot's window needs one".into()));
        }
        highgui::named_window(name, highgui::WINDOW_AUTOSIZE)?;
        Ok(PilotWindow { name: name.to_string(), frames: Vec::new() })
    }

    /// Keeps the newest frame of each camera (top first, then front).
    pub fn update(&mut self, frames: &[Frame]) {
        for f in frames {
            match self.frames.iter_mut().find(|g| g.camera == f.camera) {
                Some(g) if g.captured_s == f.captured_s => {}
                Some(g) => g.clone_from(f),
                None => self.frames.push(f.clone()),
            }
        }
        self.frames.sort_by_key(|f| if f.camera == CameraId::Top { 0 } else { 1 });
    }

    /// Draws the frames with `status` lines under them and lets the window system show it.
    pub fn draw(&mut self, status: &[String]) -> Result<(), PerceptionError> {
        let screen = self.compose(status)?;
        highgui::imshow(&self.name, &screen)?;
        // Lets the window system draw (and keeps the window responsive); keys go to the terminal.
        highgui::wait_key(1)?;
        Ok(())
    }

    /// The picture the window shows: BGR, the cameras side by side, the status band below.
    pub fn compose(&self, status: &[String]) -> Result<Mat, PerceptionError> {
        let tiles: Vec<Mat> = self.frames.iter().map(scaled_bgr).collect::<Result<_, _>>()?;
        let width = tiles.iter().map(Mat::cols).sum::<i32>().max(2 * 96 * SCALE);
        let height = tiles.iter().map(Mat::rows).max().unwrap_or(96 * SCALE);
        let band = LINE_PX * status.len() as i32 + 8;
        let mut screen = Mat::new_rows_cols_with_default(height + band, width, CV_8UC3, Scalar::all(24.0))?;
        let mut x = 0;
        for (tile, f) in tiles.iter().zip(&self.frames) {
            let mut roi = Mat::roi_mut(&mut screen, opencv::core::Rect::new(x, 0, tile.cols(), tile.rows()))?;
            tile.copy_to(&mut roi)?;
            let label = f.camera.name();
            imgproc::put_text(
                &mut screen,
                label,
                Point::new(x + 8, 22),
                imgproc::FONT_HERSHEY_SIMPLEX,
                0.6,
                Scalar::new(255.0, 255.0, 255.0, 0.0),
                2,
                imgproc::LINE_AA,
                false,
            )?;
            x += tile.cols();
        }
        for (i, line) in status.iter().enumerate() {
            let y = height + LINE_PX * (i as i32 + 1);
            imgproc::put_text(
                &mut screen,
                line,
                Point::new(8, y),
                imgproc::FONT_HERSHEY_SIMPLEX,
                0.5,
                Scalar::new(230.0, 230.0, 230.0, 0.0),
                1,
                imgproc::LINE_AA,
                false,
            )?;
        }
        Ok(screen)
    }
}

impl Drop for PilotWindow {
    fn drop(&mut self) {
        let _ = highgui::destroy_window(&self.name);
    }
}

fn scaled_bgr(f: &Frame) -> Result<Mat, PerceptionError> {
    let flat = Mat::from_slice(&f.rgb)?;
    let rgb = flat.reshape(3, f.height as i32)?;
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&rgb, &mut bgr, imgproc::COLOR_RGB2BGR)?;
    let mut big = Mat::default();
    let size = Size::new(f.width as i32 * SCALE, f.height as i32 * SCALE);
    imgproc::resize(&bgr, &mut big, size, 0.0, 0.0, imgproc::INTER_NEAREST)?;
    Ok(big)
}
