//! Episodes as Rerun recordings (`.rrd`), on one timeline, `sim`: the simulation (or vehicle)
//! time since the first stage began. What a person finds there:
//!
//! | entity | what |
//! |---|---|
//! | `pool/robot` | the robot's pose estimate in the pool frame (x, y horizontal, z up), a transform with its axes |
//! | `pool/truth/robot`, `pool/truth/objects/<name>` | the simulator's ground truth: the robot and each object (a box named by its category) |
//! | `robot/camera/top`, `robot/camera/front` | each camera's frames, at the time they became available |
//! | `robot/action/<axis>` | the 8-D action sent (surge ... yaw, gripper open, gripper close) |
//! | `robot/speed_gain/<axis>` | the trial's speed gains (surge ... yaw) |
//! | `robot/gripper_opening`, `robot/depth_m`, `robot/stage` | what the vehicle reports, and the stage running |
//! | `events` | every episode event (resets, stages, faults, classifications) as a text log |
//!
//! [`EpisodeRerun`] records an episode as it runs (it is the engine's `EpisodeRecorder`);
//! [`log_demo`] records a stored demonstration.

use std::path::Path;

use aquabot_engine::episode::{EpisodeRecorder, EpisodeResult, RecorderError, TrialRecorders, TrialRecording};
use aquabot_store::demos::{DemoEpisode, DemoFrame, DemoStep};
use aquabot_store::Event;
use aquabot_types::{CameraId, Command, Frame, GroundTruth, PoseEstimate, Proprioception};

/// The timeline everything is logged on.
pub const TIMELINE: &str = "sim";

/// Control ticks between logged steps (100 Hz ticks; 3: about 33 Hz, the datasets' rate).
const STEP_EVERY: u64 = 3;

const AXES: [&str; 8] = ["surge", "sway", "heave", "roll", "pitch", "yaw", "gripper_open", "gripper_close"];

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("recording `{path}`: {source}")]
    Open { path: String, source: rerun::RecordingStreamError },
    #[error("recording: {0}")]
    Log(#[from] rerun::RecordingStreamError),
    #[error("recording: {0}")]
    Flush(#[from] rerun::sink::SinkFlushError),
}

/// The rotation of roll, pitch, yaw (Z-Y-X, the pool frame's) as Rerun's quaternion.
fn quaternion(rpy: [f64; 3]) -> rerun::Quaternion {
    let (sr, cr) = (rpy[0] * 0.5).sin_cos();
    let (sp, cp) = (rpy[1] * 0.5).sin_cos();
    let (sy, cy) = (rpy[2] * 0.5).sin_cos();
    let w = cr * cp * cy + sr * sp * sy;
    let x = sr * cp * cy - cr * sp * sy;
    let y = cr * sp * cy + sr * cp * sy;
    let z = cr * cp * sy - sr * sp * cy;
    rerun::Quaternion::from_xyzw([x as f32, y as f32, z as f32, w as f32])
}

fn transform(position: [f64; 3], rpy: [f64; 3]) -> rerun::Transform3D {
    rerun::Transform3D::from_translation_rotation(position.map(|v| v as f32), quaternion(rpy))
}

fn camera_path(camera: &str) -> String {
    format!("robot/camera/{camera}")
}

/// One control step as a recording shows it.
pub struct Step<'a> {
    pub t_s: f64,
    pub stage: usize,
    pub action: &'a [f64; 8],
    /// Logged when they change (a trial's gains are constant).
    pub speed_gains: Option<&'a [f64; 6]>,
    pub gripper_opening: f64,
    pub depth_m: f64,
    pub position_m: [f64; 3],
    pub rpy_rad: [f64; 3],
}

/// A recording file being written.
pub struct Recording {
    rec: rerun::RecordingStream,
}

impl Recording {
    /// Starts `path` (an `.rrd` file) of application `aquabot`, the recording named `name`.
    pub fn create(path: &Path, name: &str) -> Result<Self, RecordingError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            let _ = std::fs::create_dir_all(dir);
        }
        let rec = rerun::RecordingStreamBuilder::new("aquabot")
            .recording_name(name)
            .save(path)
            .map_err(|source| RecordingError::Open { path: path.display().to_string(), source })?;
        // The pool frame: z up.
        rec.log_static("pool", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        rec.log_static("pool/robot", &rerun::Boxes3D::from_half_sizes([[0.19f32, 0.14, 0.07]]))?;
        Ok(Recording { rec })
    }

    fn at(&self, t_s: f64) {
        self.rec.set_duration_secs(TIMELINE, t_s);
    }

    fn scalar(&self, path: &str, v: f64) -> Result<(), RecordingError> {
        Ok(self.rec.log(path, &rerun::Scalars::single(v))?)
    }

    /// A control step: the action sent, the speed gains, what the robot reports and its pose.
    pub fn step(&self, st: &Step<'_>) -> Result<(), RecordingError> {
        self.at(st.t_s);
        for (axis, v) in AXES.iter().zip(st.action) {
            self.scalar(&format!("robot/action/{axis}"), *v)?;
        }
        if let Some(g) = st.speed_gains {
            for (axis, v) in AXES.iter().zip(g) {
                self.scalar(&format!("robot/speed_gain/{axis}"), *v)?;
            }
        }
        self.scalar("robot/gripper_opening", st.gripper_opening)?;
        self.scalar("robot/depth_m", st.depth_m)?;
        self.scalar("robot/stage", st.stage as f64)?;
        self.rec.log("pool/robot", &transform(st.position_m, st.rpy_rad))?;
        Ok(())
    }

    /// A raw RGB frame.
    pub fn frame(&self, t_s: f64, f: &Frame) -> Result<(), RecordingError> {
        self.at(t_s);
        let image = rerun::Image::from_rgb24(f.rgb.clone(), [f.width as u32, f.height as u32]);
        Ok(self.rec.log(camera_path(f.camera.name()), &image)?)
    }

    /// An encoded frame (JPEG or PNG, as a dataset keeps it).
    pub fn encoded_frame(&self, t_s: f64, camera: &str, bytes: &[u8]) -> Result<(), RecordingError> {
        self.at(t_s);
        Ok(self.rec.log(camera_path(camera), &rerun::EncodedImage::from_file_contents(bytes.to_vec()))?)
    }

    /// The simulator's ground truth: the robot and every object.
    pub fn truth(&self, t_s: f64, gt: &GroundTruth) -> Result<(), RecordingError> {
        self.at(t_s);
        self.rec.log("pool/truth/robot", &transform(gt.position_m, gt.rpy_rad))?;
        for o in &gt.objects {
            let path = format!("pool/truth/objects/{}", o.name);
            self.rec.log(path.as_str(), &transform(o.position_m, [0.0, 0.0, o.yaw_rad]))?;
            self.rec.log(
                path.as_str(),
                &rerun::Boxes3D::from_half_sizes([[0.05f32, 0.05, 0.05]]).with_labels([o.category.as_str()]),
            )?;
        }
        Ok(())
    }

    /// Episode events, each at its time (`offset_s` moves the engine's times onto the timeline).
    pub fn events(&self, events: &[Event], offset_s: f64) -> Result<(), RecordingError> {
        for e in events {
            self.at(e.t_s - offset_s);
            let level = match e.kind.as_str() {
                "fault" | "reset_failed" | "stage_timeout" | "episode_timeout" => rerun::TextLogLevel::ERROR,
                "missed_ticks" | "localisation" => rerun::TextLogLevel::WARN,
                _ => rerun::TextLogLevel::INFO,
            };
            self.rec.log("events", &rerun::TextLog::new(format!("{} {}", e.kind, e.detail)).with_level(level))?;
        }
        Ok(())
    }

    /// Writes everything out and closes the file.
    pub fn finish(self) -> Result<(), RecordingError> {
        self.rec.flush_blocking()?;
        Ok(())
    }
}

/// An episode recorded as it runs: the engine's recorder of ticks and frames. Give it the
/// episode's events with [`EpisodeRerun::finish`] when the episode is over.
pub struct EpisodeRerun {
    recording: Recording,
    speed_gains: Option<[f64; 6]>,
    /// The first error (the episode goes on; `finish` reports it).
    error: Option<RecordingError>,
    /// Control ticks so far.
    ticks: u64,
    /// Per camera, the exposure time of the frame logged last.
    last_frames: Vec<(CameraId, f64)>,
}

impl EpisodeRerun {
    pub fn create(path: &Path, name: &str) -> Result<Self, RecordingError> {
        Ok(EpisodeRerun {
            recording: Recording::create(path, name)?,
            speed_gains: None,
            error: None,
            ticks: 0,
            last_frames: Vec::new(),
        })
    }

    /// Whether the tick now is one whose step is logged.
    fn step_logged(&self) -> bool {
        self.ticks % STEP_EVERY == 1 % STEP_EVERY
    }

    fn keep(&mut self, r: Result<(), RecordingError>) {
        if let (Err(e), None) = (r, &self.error) {
            self.error = Some(e);
        }
    }

    /// Logs the events (their times moved so the first stage's start is 0, as the steps'
    /// are), flushes and closes.
    pub fn finish(mut self, events: &[Event]) -> Result<(), RecordingError> {
        let offset = events.iter().find(|e| e.kind == "stage_start").map_or(0.0, |e| e.t_s);
        let r = self.recording.events(events, offset);
        self.keep(r);
        match self.error.take() {
            Some(e) => Err(e),
            None => self.recording.finish(),
        }
    }
}

impl EpisodeRecorder for EpisodeRerun {
    fn tick(&mut self, stage: usize, t_s: f64, cmd: &Command, proprio: &Proprioception, pose: &PoseEstimate) {
        self.ticks += 1;
        if !self.step_logged() {
            return;
        }
        let gains = (self.speed_gains != Some(cmd.speed_gains)).then_some(cmd.speed_gains);
        self.speed_gains = Some(cmd.speed_gains);
        let r = self.recording.step(&Step {
            t_s,
            stage,
            action: &cmd.action,
            speed_gains: gains.as_ref(),
            gripper_opening: proprio.gripper_opening,
            depth_m: proprio.depth_m,
            position_m: pose.position_m,
            rpy_rad: pose.rpy_rad,
        });
        self.keep(r);
    }

    fn frames(&mut self, _stage: usize, t_s: f64, frames: &[Frame]) {
        for f in frames {
            // The engine hands the newest frames every control step: log each once, when it arrives.
            match self.last_frames.iter_mut().find(|(c, _)| *c == f.camera) {
                Some((_, captured)) if *captured == f.captured_s => continue,
                Some((_, captured)) => *captured = f.captured_s,
                None => self.last_frames.push((f.camera, f.captured_s)),
            }
            let r = self.recording.frame(t_s, f);
            self.keep(r);
        }
    }

    fn wants_truth(&self) -> bool {
        true
    }

    fn truth(&mut self, t_s: f64, gt: &GroundTruth) {
        if !self.step_logged() {
            return;
        }
        let r = self.recording.truth(t_s, gt);
        self.keep(r);
    }
}

impl TrialRecording for EpisodeRerun {
    fn finish(self: Box<Self>, result: &EpisodeResult) -> Result<(), RecorderError> {
        Ok(EpisodeRerun::finish(*self, &result.events)?)
    }
}

/// A campaign's recordings: `DIR/<study>/trial-<number>.rrd`, one per trial.
pub struct RerunDir {
    dir: std::path::PathBuf,
}

impl RerunDir {
    pub fn new(dir: &Path) -> Self {
        RerunDir { dir: dir.to_path_buf() }
    }

    /// Where trial `number` of `study` is recorded.
    pub fn path(&self, study: &str, number: i64) -> std::path::PathBuf {
        self.dir.join(study).join(format!("trial-{number:04}.rrd"))
    }
}

impl TrialRecorders for RerunDir {
    fn start(&self, study: &str, number: i64) -> Result<Box<dyn TrialRecording>, RecorderError> {
        let path = self.path(study, number);
        Ok(Box::new(EpisodeRerun::create(&path, &format!("aquabot {study} trial {number}"))?))
    }
}

/// Records the stored demonstration `episode`: its steps, each camera's frames and its header
/// as the first event.
pub fn log_demo(
    path: &Path,
    episode: &DemoEpisode,
    steps: &[DemoStep],
    frames: &[(String, Vec<DemoFrame>)],
) -> Result<(), RecordingError> {
    let r = Recording::create(path, &format!("aquabot {} episode {}", episode.task_name, episode.episode_id))?;
    r.at(0.0);
    r.rec.log(
        "events",
        &rerun::TextLog::new(format!(
            "episode {} of {}: seed {}, source {}, {}",
            episode.episode_id,
            episode.task_name,
            episode.seed,
            episode.source,
            match episode.completion_time_s {
                Some(t) => format!("completed in {t:.2} s"),
                None => "not completed".into(),
            }
        )),
    )?;
    for s in steps {
        r.step(&Step {
            t_s: s.t_s,
            stage: s.stage,
            action: &s.action,
            speed_gains: None,
            gripper_opening: s.gripper_opening,
            depth_m: s.depth_m,
            position_m: s.position_m,
            rpy_rad: s.rpy_rad,
        })?;
        if let Some(label) = s.label {
            for (axis, v) in AXES.iter().zip(label) {
                r.scalar(&format!("robot/label/{axis}"), v)?;
            }
        }
    }
    for (camera, fs) in frames {
        for f in fs {
            r.encoded_frame(f.t_s, camera, &f.jpeg)?;
        }
    }
    r.finish()
}
