//! Teleoperation: a person drives the robot through an [`InputSource`] (a gamepad, the terminal's
//! keyboard, or a script in tests) and records demonstrations in the dataset format of
//! `demos collect` (frames at 10 Hz, actions and proprioception at 30 Hz, with timestamps, the
//! task and the seed of each episode), so `aquabot demos list/show/replay` and `aquabot train`
//! read them unchanged. The `source` of a teleoperated episode is `teleop:<input>`.
//!
//! A session is a series of takes. In each, the task's reset routine runs (the operator has no
//! control during it), then the operator drives every stage through a [`TeleopPolicy`] until
//! they press one of:
//!
//! | control | effect |
//! |---|---|
//! | Save | the episode is stored (one transaction) and the next seed starts |
//! | Discard | the episode is dropped and the next seed starts |
//! | Re-record | the episode is dropped and the same seed starts again |
//! | Quit | the take in hand is dropped and the session ends; saved episodes stay |
//!
//! **Nothing is saved automatically.** An episode that ends by itself (the task's success
//! detector fired for the last stage, a stage or the episode timed out, a safety limit stopped
//! it) waits for the operator's decision, with the robot no longer driven: a person judges every
//! demonstration, successes included. Its `success` column says whether the task's detector
//! fired; an episode saved while driving is the operator's judgement alone, stored with
//! `success` false and no completion time. Stages that end only on a policy's own signal
//! (`policy_done`, `classified`) never fire under teleoperation: the operator saves instead. A
//! take whose reset fails on every attempt is skipped to the next seed. Episode `k` of a session
//! uses `trial_seed(seed, k)`, the scenes `demos collect --seed` would give.
//!
//!
//! The input drivers (gamepad, keyboard, script) and their mappings are in [`input`]. This module
//! reads input devices but never the clock: time comes from the episode.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

pub mod input;

pub use input::{
    Control, GamepadSource, InputSource, KeyboardSource, OperatorInput, ScriptedSource, ScriptedTake, TimedAction,
    TimedControl, KEY_FIRST_HOLD_S, KEY_REPEAT_HOLD_S,
};

use crate::core::clock::Clock;
use crate::core::policy::{ActionChunk, Needs, Observation, Policy};
use crate::episode::{run_episode_with, EpisodePlan, EpisodeRecorder, Outcome};
use crate::workflows::demos::{DemoRecorder, DEMO_CAMERAS};
use crate::EngineError;
use aquabot_robot::action::DIM;
use aquabot_robot::{Command, Frame, PoseEstimate, Proprioception, Robot};
use aquabot_spec::{Loaded, TaskSpec};
use aquabot_store::demos::DemoStore;
use aquabot_store::TelemetryRow;
use aquabot_types::rng::trial_seed;

/// The teleop policy reads the operator every low-level tick (100 Hz), so input latency stays
/// one tick; the recorder still keeps actions at [`crate::workflows::demos::ACTION_HZ`].
pub const TELEOP_CONTROL_HZ: f64 = 100.0;

/// Why an input source could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum TeleopError {
    #[error("no gamepad: {0}")]
    NoGamepad(String),
    #[error("gamepad: {0}")]
    Gamepad(String),
    #[error("terminal: {0}")]
    Terminal(std::io::Error),
    #[error("script {path}: {message}")]
    Script { path: String, message: String },
}

/// What the operator sees while driving, each control step.
#[derive(Clone, Debug)]
pub struct DriveStatus<'a> {
    pub seed: u64,
    /// 1 for a seed's first take, 2 after one re-record, ...
    pub attempt: u32,
    pub t_s: f64,
    pub stage: &'a str,
    pub gripper_opening: f64,
    pub position_m: [f64; 3],
    pub action: [f64; DIM],
    pub saved: usize,
}

/// What a session reports as it goes.
#[derive(Clone, Debug)]
pub enum TeleopEvent<'a> {
    Driving(DriveStatus<'a>),
    /// The newest frames of the robot's cameras, every control step (a pilot's screen shows them).
    Frames(&'a [Frame]),
    /// The episode ended by itself; the session waits for the operator's control.
    Ended {
        seed: u64,
        outcome: &'a Outcome,
        reason: Option<&'a str>,
    },
    /// The task's reset failed on every attempt; the next seed starts.
    ResetFailed {
        seed: u64,
        reason: &'a str,
    },
    Saved {
        seed: u64,
        episode_id: i64,
        success: bool,
        steps: usize,
        frames: usize,
    },
    Discarded {
        seed: u64,
    },
    ReRecording {
        seed: u64,
    },
}

/// Receives a session's events (the command line draws a status line from them).
pub type Monitor = Box<dyn FnMut(&TeleopEvent<'_>) + Send>;

/// An episode stored by a session.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedEpisode {
    pub episode_id: i64,
    pub seed: u64,
    /// The task's success detector fired before the operator saved.
    pub success: bool,
}

/// What a session did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TeleopReport {
    pub saved: Vec<SavedEpisode>,
    pub discarded: usize,
    pub re_recorded: usize,
    pub reset_failures: usize,
    /// Ended by `stop` (Ctrl-C) rather than the operator's Quit.
    pub interrupted: bool,
}

/// Who drives and how the session is told about it.
pub struct Operator {
    pub source: Box<dyn InputSource>,
    pub monitor: Monitor,
    /// The session's first seed: episode `k` uses `trial_seed(seed, k)`.
    pub seed: u64,
    /// Set from outside (Ctrl-C) to end the session; the teleop policy also sets it to end a take
    /// when the operator presses a control, and the session clears it then.
    pub stop: Arc<AtomicBool>,
}

/// State shared by the session and the teleop policy of every stage.
struct Shared {
    source: Box<dyn InputSource>,
    monitor: Monitor,
    /// The control that ended the take, taken by the session after the episode.
    control: Option<Control>,
    stage_names: Vec<String>,
    seed: u64,
    attempt: u32,
    saved: usize,
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere cannot leave these plain values half-written.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A policy whose actions come from the operator: it polls the input source each control step,
/// and when the operator presses a control it records it and stops the episode.
pub struct TeleopPolicy {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    stage: usize,
}

impl Policy for TeleopPolicy {
    fn kind(&self) -> &'static str {
        "teleop"
    }
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn control_hz(&self) -> f64 {
        TELEOP_CONTROL_HZ
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let mut guard = lock(&self.shared);
        let sh = &mut *guard;
        let input = sh.source.poll(obs.t_s);
        if let (Some(c), None) = (input.control, sh.control) {
            sh.control = Some(c);
            self.stop.store(true, Ordering::Relaxed);
        }
        let status = DriveStatus {
            seed: sh.seed,
            attempt: sh.attempt,
            t_s: obs.t_s,
            stage: sh.stage_names.get(self.stage).map_or("", String::as_str),
            gripper_opening: obs.proprio.gripper_opening,
            position_m: obs.pose.position_m,
            action: input.action,
            saved: sh.saved,
        };
        (sh.monitor)(&TeleopEvent::Driving(status));
        vec![input.action]
    }
}

/// Runs takes of `task` driven by the operator until they quit (or `stop` is set from outside),
/// storing each saved episode in `store` in one transaction. `new_clock` gives each episode its
/// clock: `SimClock::paced(1.0)` for a person at the simulator (a fresh one per episode, so time
/// spent deciding is not caught up at speed), `SimClock::new` in tests.
pub async fn teleop_session<C: Clock>(
    task: &Loaded<TaskSpec>,
    robot: &mut dyn Robot,
    mut new_clock: impl FnMut() -> C,
    store: &DemoStore,
    operator: Operator,
) -> Result<TeleopReport, EngineError> {
    let Operator { source, monitor, seed, stop } = operator;
    let source_label = format!("teleop:{}", source.name());
    let shared = Arc::new(Mutex::new(Shared {
        source,
        monitor,
        control: None,
        stage_names: task.spec.stages.iter().map(|s| s.name.clone()).collect(),
        seed: 0,
        attempt: 0,
        saved: 0,
    }));
    let factory = {
        let (shared, stop) = (shared.clone(), stop.clone());
        move |stage: usize| -> Box<dyn Policy> {
            Box::new(TeleopPolicy { shared: shared.clone(), stop: stop.clone(), stage })
        }
    };
    // The task's base speed on its tuned axes, as `demos collect` records the expert.
    let gains = task.spec.speed.gains(&[]);
    // Frames are stored as JPEG: without the native side, fail before the first take.
    crate::native::vision("recording demonstrations")?;
    let mut report = TeleopReport::default();
    let mut episode = 0i64;
    let mut attempt = 1u32;
    while !stop.load(Ordering::Relaxed) {
        let episode_seed = trial_seed(seed, episode);
        lock(&shared).start_take(episode_seed, attempt);
        let plan = EpisodePlan {
            task: &task.spec,
            task_dir: task.dir(),
            policy_override: None,
            gains,
            seed: episode_seed,
            telemetry_hz: 1.0,
            record_cameras: DEMO_CAMERAS.to_vec(),
            jaw_gauge: None,
            operator: None,
        };
        let mut rec = Viewed { rec: DemoRecorder::default(), shared: &shared };
        let mut telemetry: Vec<TelemetryRow> = Vec::new();
        let mut clock = new_clock();
        let r =
            run_episode_with(robot, &mut clock, &plan, &mut telemetry, &stop, Some(&mut rec), Some(&factory)).await?;
        let pressed = lock(&shared).control.take();
        let control = match (pressed, &r.outcome) {
            (Some(c), _) => {
                stop.store(false, Ordering::Relaxed);
                c
            }
            (None, Outcome::Interrupted) => break,
            (None, Outcome::ResetFailed) => {
                let reason = r.failure_reason.as_deref().unwrap_or("reset failed");
                emit(&shared, &TeleopEvent::ResetFailed { seed: episode_seed, reason });
                report.reset_failures += 1;
                episode += 1;
                attempt = 1;
                continue;
            }
            (None, outcome) => {
                let reason = r.failure_reason.as_deref();
                emit(&shared, &TeleopEvent::Ended { seed: episode_seed, outcome, reason });
                let mut sh = lock(&shared);
                sh.source.wait_for_control(&stop)
            }
        };
        match control {
            Control::Save => {
                let rec = rec.rec;
                let (steps, frames) = (rec.steps.len(), rec.frames.len());
                let episode_id = store.save(&rec.into_demo(task, episode_seed, source_label.clone(), &r)).await?;
                report.saved.push(SavedEpisode { episode_id, seed: episode_seed, success: r.success() });
                lock(&shared).saved = report.saved.len();
                let saved = TeleopEvent::Saved { seed: episode_seed, episode_id, success: r.success(), steps, frames };
                emit(&shared, &saved);
                episode += 1;
                attempt = 1;
            }
            Control::Discard => {
                report.discarded += 1;
                emit(&shared, &TeleopEvent::Discarded { seed: episode_seed });
                episode += 1;
                attempt = 1;
            }
            Control::ReRecord => {
                report.re_recorded += 1;
                emit(&shared, &TeleopEvent::ReRecording { seed: episode_seed });
                attempt += 1;
            }
            Control::Quit => break,
        }
    }
    if stop.load(Ordering::Relaxed) {
        report.interrupted = true;
    }
    Ok(report)
}

impl Shared {
    /// A new take of `seed`: the source is reset and no control is pending.
    fn start_take(&mut self, seed: u64, attempt: u32) {
        self.source.start_take();
        self.control = None;
        self.seed = seed;
        self.attempt = attempt;
    }
}

/// The take's recorder, whose frames also go to the operator's monitor.
struct Viewed<'a> {
    rec: DemoRecorder,
    shared: &'a Mutex<Shared>,
}

impl EpisodeRecorder for Viewed<'_> {
    fn tick(&mut self, stage: usize, t_s: f64, cmd: &Command, p: &Proprioception, pose: &PoseEstimate) {
        self.rec.tick(stage, t_s, cmd, p, pose);
    }
    fn frames(&mut self, stage: usize, t_s: f64, frames: &[Frame]) {
        self.rec.frames(stage, t_s, frames);
        emit(self.shared, &TeleopEvent::Frames(frames));
    }
}

fn emit(shared: &Mutex<Shared>, event: &TeleopEvent<'_>) {
    (lock(shared).monitor)(event);
}
