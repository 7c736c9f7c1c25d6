//! Camera streams: the [`FrameSource`] trait and its two implementations, the robot's own cameras
//! ([`RobotCameraSource`]: the simulator's renders, delivered after their latency) and OpenCV
//! streams ([`VideoCaptureSource`]: a device index, a file, or an RTSP/HTTP URL).
//!
//! A source hands out the newest frame only. A controller that falls behind must act on what the
//! camera sees now, not on a backlog, so a frame nobody took before the next one arrived is
//! dropped and counted, never queued. Decoding runs on the source's own thread, off the control
//! loop; a frame is converted to RGB and resized to the consumer's input size there too.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use opencv::core::{Mat, Size};
use opencv::prelude::*;
use opencv::{imgproc, videoio};

use super::PerceptionError;
use aquabot_robot::{CameraId, Frame, Robot};

/// A frame from a source, with its place in the stream.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceFrame {
    /// The image; `captured_s` and `available_s` are on the source's clock.
    pub frame: Frame,
    /// Index of the frame in the stream (0 first); a gap means frames were dropped.
    pub seq: u64,
    /// The stream's own timestamp (a file's presentation time), when the stream has one.
    pub stream_s: Option<f64>,
}

impl SourceFrame {
    /// Time from exposure (or, for streams that do not say, from grabbing) to availability.
    pub fn latency_ms(&self) -> f64 {
        1e3 * (self.frame.available_s - self.frame.captured_s)
    }
}

/// Counters of a source since it opened.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SourceStats {
    /// Frames decoded (or, for robot cameras, seen arriving).
    pub decoded: u64,
    /// Frames handed to the consumer.
    pub delivered: u64,
    /// Frames replaced by a newer one before anyone took them.
    pub dropped: u64,
    /// Latency of the newest delivered frame, ms.
    pub last_latency_ms: f64,
    /// Mean latency of the delivered frames, ms.
    pub mean_latency_ms: f64,
    /// The stream ended (end of file, a closed stream) and no frame is waiting.
    pub ended: bool,
}

impl SourceStats {
    fn record_delivery(&mut self, f: &SourceFrame) {
        let ms = f.latency_ms();
        self.delivered += 1;
        self.last_latency_ms = ms;
        self.mean_latency_ms += (ms - self.mean_latency_ms) / self.delivered as f64;
    }
}

/// A camera stream that hands out its newest frame.
pub trait FrameSource: Send {
    /// The camera's name, as in the rig config.
    fn name(&self) -> &str;
    /// The newest frame that arrived since the last call, or `None` if none did. Frames that
    /// arrived before it and were not taken are dropped.
    fn latest(&mut self) -> Result<Option<SourceFrame>, PerceptionError>;
    fn stats(&self) -> SourceStats;
}

/// Resizes an RGB frame to `width` x `height` (area averaging when shrinking), keeping its times.
pub fn resize_frame(frame: &Frame, width: usize, height: usize) -> Result<Frame, PerceptionError> {
    if (frame.width, frame.height) == (width, height) {
        return Ok(frame.clone());
    }
    let src = rgb_mat(frame)?;
    let mut dst = Mat::default();
    let interpolation = if width < frame.width { imgproc::INTER_AREA } else { imgproc::INTER_LINEAR };
    imgproc::resize(&src, &mut dst, Size::new(width as i32, height as i32), 0.0, 0.0, interpolation)?;
    Ok(Frame { width, height, rgb: dst.data_bytes()?.to_vec(), ..frame.clone() })
}

/// A view of a frame's bytes as an 8-bit, 3-channel Mat (no copy).
pub(crate) fn rgb_mat(frame: &Frame) -> Result<opencv::boxed_ref::BoxedRef<'_, Mat>, PerceptionError> {
    Ok(Mat::new_rows_cols_with_data(frame.height as i32, frame.width as i32, super::bytemuck_rgb(&frame.rgb))?)
}

/// One of the robot's cameras as a source: the newest frame the robot has delivered (for the
/// simulator: rendered at the camera's rate and released after its latency), optionally resized.
/// Frames the robot delivered between two calls and that nobody saw count as dropped.
pub struct RobotCameraSource<'r> {
    robot: &'r mut dyn Robot,
    camera: CameraId,
    size: Option<(usize, usize)>,
    /// Capture time of the last frame seen, and the camera's frame period (to count gaps).
    last_captured_s: f64,
    period_s: Option<f64>,
    seq: u64,
    stats: SourceStats,
}

impl<'r> RobotCameraSource<'r> {
    /// Streams `camera` from `robot`; `fps` (the camera's rate, when known) lets the source count
    /// frames it never saw as dropped. `size` resizes every frame to (width, height).
    pub fn new(robot: &'r mut dyn Robot, camera: CameraId, fps: Option<f64>, size: Option<(usize, usize)>) -> Self {
        RobotCameraSource {
            robot,
            camera,
            size,
            last_captured_s: f64::NEG_INFINITY,
            period_s: fps.filter(|f| *f > 0.0).map(|f| 1.0 / f),
            seq: 0,
            stats: SourceStats::default(),
        }
    }

    /// The robot, to advance it between reads.
    pub fn robot(&mut self) -> &mut dyn Robot {
        self.robot
    }
}

impl FrameSource for RobotCameraSource<'_> {
    fn name(&self) -> &str {
        self.camera.name()
    }

    fn latest(&mut self) -> Result<Option<SourceFrame>, PerceptionError> {
        let Some(frame) = self.robot.frame(self.camera) else { return Ok(None) };
        if frame.captured_s <= self.last_captured_s {
            return Ok(None);
        }
        // Frames the camera captured between the last one seen and this one were never taken.
        let skipped = match self.period_s {
            Some(p) if self.last_captured_s.is_finite() => {
                (((frame.captured_s - self.last_captured_s) / p).round() as u64).saturating_sub(1)
            }
            _ => 0,
        };
        self.last_captured_s = frame.captured_s;
        let frame = match self.size {
            Some((w, h)) => resize_frame(frame, w, h)?,
            None => frame.clone(),
        };
        self.seq += skipped;
        let out = SourceFrame { frame, seq: self.seq, stream_s: None };
        self.seq += 1;
        self.stats.decoded += skipped + 1;
        self.stats.dropped += skipped;
        self.stats.record_delivery(&out);
        Ok(Some(out))
    }

    fn stats(&self) -> SourceStats {
        self.stats
    }
}

/// Where an OpenCV stream comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamLocation {
    /// A capture device (`/dev/video<N>`).
    Device(i32),
    /// A video file.
    File(PathBuf),
    /// A network stream: `rtsp://...`, `http://...`.
    Url(String),
}

impl StreamLocation {
    /// Reads a rig config's `source:` value: a number is a device, `scheme://...` a URL, anything
    /// else a file path.
    pub fn parse(s: &str) -> StreamLocation {
        if let Ok(i) = s.trim().parse::<i32>() {
            StreamLocation::Device(i)
        } else if s.contains("://") {
            StreamLocation::Url(s.to_string())
        } else {
            StreamLocation::File(PathBuf::from(s))
        }
    }

    fn describe(&self) -> String {
        match self {
            StreamLocation::Device(i) => format!("device {i}"),
            StreamLocation::File(p) => p.display().to_string(),
            StreamLocation::Url(u) => u.clone(),
        }
    }
}

/// How a [`VideoCaptureSource`] reads its stream.
#[derive(Clone, Debug)]
pub struct CaptureOptions {
    /// Resize every frame to (width, height), e.g. the policy's input size.
    pub size: Option<(usize, usize)>,
    /// Play a file at its frame rate, as a live camera would deliver it; without it, a file is
    /// decoded as fast as the thread can go. Live streams are always paced by the camera.
    pub realtime: bool,
    /// The camera these frames are labelled with.
    pub camera: CameraId,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        CaptureOptions { size: None, realtime: true, camera: CameraId::Front }
    }
}

/// What the decoding thread and the consumer share.
struct Shared {
    /// The newest decoded frame nobody has taken yet.
    slot: Option<SourceFrame>,
    stats: SourceStats,
    /// The stream ended (or failed); no more frames will come.
    finished: bool,
    /// An error of the decoding thread, reported once.
    error: Option<String>,
}

/// An OpenCV `VideoCapture` decoded on its own thread into a one-frame mailbox.
///
/// Times are seconds on the source's clock, which starts when the source opens: `captured_s` is
/// when the frame was grabbed from the stream (for a real-time file, when it was due), and
/// `available_s` when it was decoded, converted and resized, so `latency_ms` measures this side of
/// the stream (decoding), not the camera's own exposure-to-transmission delay.
pub struct VideoCaptureSource {
    name: String,
    shared: Arc<(Mutex<Shared>, Condvar)>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// The stream's frame rate as it reports it (0 when unknown).
    fps: f64,
}

impl VideoCaptureSource {
    /// Opens `location` and starts decoding. Fails if OpenCV cannot open the stream.
    pub fn open(name: &str, location: &StreamLocation, options: CaptureOptions) -> Result<Self, PerceptionError> {
        let cap = match location {
            StreamLocation::Device(i) => videoio::VideoCapture::new(*i, videoio::CAP_ANY)?,
            StreamLocation::File(p) => videoio::VideoCapture::from_file(p, videoio::CAP_ANY)?,
            StreamLocation::Url(u) => videoio::VideoCapture::from_file(u, videoio::CAP_ANY)?,
        };
        if !cap.is_opened()? {
            return Err(PerceptionError::Io(format!("camera `{name}`: cannot open {}", location.describe())));
        }
        let fps = cap.get(videoio::CAP_PROP_FPS)?;
        let paced = options.realtime && matches!(location, StreamLocation::File(_)) && fps > 0.0;
        let shared = Arc::new((
            Mutex::new(Shared { slot: None, stats: SourceStats::default(), finished: false, error: None }),
            Condvar::new(),
        ));
        let stop = Arc::new(AtomicBool::new(false));
        let origin = Instant::now();
        let thread = {
            let (shared, stop) = (shared.clone(), stop.clone());
            let file_fps = (matches!(location, StreamLocation::File(_)) && fps > 0.0).then_some(fps);
            std::thread::Builder::new()
                .name(format!("camera-{name}"))
                .spawn(move || decode_loop(cap, options, paced, file_fps, origin, &shared, &stop))
                .map_err(|e| PerceptionError::Io(format!("camera `{name}`: cannot start its thread: {e}")))?
        };
        Ok(VideoCaptureSource { name: name.to_string(), shared, stop, thread: Some(thread), fps })
    }

    /// The stream's frame rate as it reports it (0 when unknown).
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Waits up to `timeout` for a frame newer than the last one taken; `None` on timeout or when
    /// the stream has ended.
    pub fn wait_latest(&mut self, timeout: Duration) -> Result<Option<SourceFrame>, PerceptionError> {
        let deadline = Instant::now() + timeout;
        let (lock, cv) = &*self.shared;
        let mut g = lock_shared(lock);
        loop {
            if let Some(r) = take(&mut g) {
                return r;
            }
            if g.finished {
                return Ok(None);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            g = cv.wait_timeout(g, deadline - now).map(|(g, _)| g).unwrap_or_else(|e| e.into_inner().0);
        }
    }
}

fn lock_shared(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panic on the decoding thread leaves plain data behind: keep using it.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The waiting frame (counted as delivered), or the decoding thread's error, or nothing.
fn take(g: &mut Shared) -> Option<Result<Option<SourceFrame>, PerceptionError>> {
    if let Some(e) = g.error.take() {
        return Some(Err(PerceptionError::Io(e)));
    }
    let f = g.slot.take()?;
    g.stats.record_delivery(&f);
    Some(Ok(Some(f)))
}

fn decode_loop(
    mut cap: videoio::VideoCapture,
    options: CaptureOptions,
    paced: bool,
    file_fps: Option<f64>,
    origin: Instant,
    shared: &(Mutex<Shared>, Condvar),
    stop: &AtomicBool,
) {
    let (lock, cv) = shared;
    let mut bgr = Mat::default();
    let mut rgb = Mat::default();
    let mut resized = Mat::default();
    let mut seq = 0u64;
    let result: Result<(), PerceptionError> = (|| {
        while !stop.load(Ordering::Relaxed) {
            if !cap.grab()? {
                break;
            }
            // The stream's own timestamp; for a file that has none, the frame's place at its rate.
            let pos_ms = cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(0.0);
            let stream_s = if pos_ms > 0.0 || (seq == 0 && file_fps.is_some()) {
                Some(pos_ms / 1e3)
            } else {
                file_fps.map(|f| seq as f64 / f)
            };
            if paced {
                if let Some(due) = stream_s {
                    let now = origin.elapsed().as_secs_f64();
                    if due > now {
                        std::thread::sleep(Duration::from_secs_f64(due - now));
                    }
                }
            }
            let captured_s = origin.elapsed().as_secs_f64();
            if !cap.retrieve(&mut bgr, 0)? || bgr.empty() {
                break;
            }
            imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB)?;
            let out = match options.size {
                Some((w, h)) if (rgb.cols() as usize, rgb.rows() as usize) != (w, h) => {
                    let interpolation =
                        if (w as i32) < rgb.cols() { imgproc::INTER_AREA } else { imgproc::INTER_LINEAR };
                    imgproc::resize(&rgb, &mut resized, Size::new(w as i32, h as i32), 0.0, 0.0, interpolation)?;
                    &resized
                }
                _ => &rgb,
            };
            let frame = Frame {
                camera: options.camera,
                width: out.cols() as usize,
                height: out.rows() as usize,
                rgb: out.data_bytes()?.to_vec(),
                captured_s,
                available_s: origin.elapsed().as_secs_f64(),
            };
            let mut g = lock_shared(lock);
            g.stats.decoded += 1;
            if g.slot.replace(SourceFrame { frame, seq, stream_s }).is_some() {
                g.stats.dropped += 1;
            }
            drop(g);
            cv.notify_all();
            seq += 1;
        }
        Ok(())
    })();
    let mut g = lock_shared(lock);
    if let Err(e) = result {
        g.error = Some(format!("camera stream: {e}"));
    }
    g.finished = true;
    drop(g);
    cv.notify_all();
}

impl FrameSource for VideoCaptureSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn latest(&mut self) -> Result<Option<SourceFrame>, PerceptionError> {
        let mut g = lock_shared(&self.shared.0);
        take(&mut g).unwrap_or(Ok(None))
    }

    fn stats(&self) -> SourceStats {
        let g = lock_shared(&self.shared.0);
        SourceStats { ended: g.finished && g.slot.is_none(), ..g.stats }
    }
}

impl Drop for VideoCaptureSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // The thread only ends its loop; a panic there has nothing left to report.
            let _ = t.join();
        }
    }
}
