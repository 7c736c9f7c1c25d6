//! The episode engine: reset routines, policies, success detectors and rewards built from a
//! task's YAML; episodes run closed-loop over a 100 Hz low-level loop; campaigns that ask an
//! optimiser for params, record every trial in the store before anything moves, and resume after
//! a crash without losing or duplicating a trial.
//!
//! The engine talks to vehicles only through `robot::Robot`, to the history only through
//! `store::TrialStore`, and keeps time only through an injected [`clock::Clock`]: simulated time
//! as fast as the CPU allows, or the wall clock for real vehicles. It holds no SQL and no physics.
//!
//! The crate by role: [`core`] (the episode loop and the traits it drives), [`policies`] (the
//! policy kinds and their registry), [`episode`] (the loop with the registry, as workflows run
//! it), [`workflows`] (campaigns, demonstrations and DAgger, comparisons, training frames) and
//! [`teleop`] (teleoperation and its input drivers).
//!
//! Adding a policy kind is one file in [`policies`] and one line in [`policies::build`]; a
//! detector or reset step is one type in [`core::detect`] or [`core::reset`] and one line in its
//! `build`.

pub mod core;
pub mod episode;
pub mod native;
pub mod policies;
pub mod teleop;
pub mod workflows;

pub use self::core::clock;
pub use workflows::gauge::jaw_gauge;

use std::path::PathBuf;

use aquabot_robot::RobotError;
use aquabot_types::Backend;

use self::core::detect::DetectorError;
use self::core::policy::PolicyError;

/// Errors that stop the engine (as opposed to episode outcomes, which are results). Each is a
/// setup error reported before anything moves, except `Robot`, `Store`, `Telemetry` and
/// `TooManyFailures`, which stop a run that has started.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// A stage's policy or detector cannot be built from its spec on this robot.
    #[error("stage `{stage}`: {source}")]
    Stage { stage: String, source: ComponentError },
    /// A policy a workflow builds itself (the expert, a DAgger driver) cannot be built.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The experiment cannot run as written against this store.
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
    /// A workflow needs something of the robot that this backend does not have.
    #[error("backend `{backend}`: {what}")]
    Unsupported { backend: Backend, what: &'static str },
    /// The front camera's jaw reading cannot be set up.
    #[error("jaw gauge: {0}")]
    JawGauge(native::NativeError),
    /// Something the engine does through libtorch or OpenCV (see [`native`]).
    #[error(transparent)]
    Native(#[from] native::NativeError),
    /// A task reads the jaws from the front camera, and neither the rig nor the robot gives a gauge.
    #[error("{place}: task `{task}` reads the jaws from the front camera: give the rig a `jaw_gauge:` (aquabot calibrate jaws)")]
    NoJawGauge { place: String, task: String },
    /// `--kind` left no object in the task's scene.
    #[error("task `{task}` has no object of kind {kinds}")]
    NoObjectOfKind { task: String, kinds: String },
    #[error("task `{0}`: the scene has no objects")]
    EmptyScene(String),
    /// An episode's `source` names an object the task no longer has.
    #[error("task `{task}` has no object named `{name}`")]
    NoObjectNamed { task: String, name: String },
    /// `--focus-failures` on a scene that does not draw one of several objects per episode.
    #[error("task `{0}`: --focus-failures draws each episode's object, so the scene must hold one of several (`scene.spawn: one_of` with at least two objects)")]
    FocusNeedsOneOf(String),
    #[error("{} exists: choose another folder or remove it", .0.display())]
    OutputExists(PathBuf),
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// The task writing a trial's telemetry panicked or was cancelled.
    #[error("telemetry writer: {0}")]
    Telemetry(#[from] tokio::task::JoinError),
    #[error("{count} trials in a row failed to run (last: {last}); stopping")]
    TooManyFailures { count: u32, last: String },
    #[error(transparent)]
    Store(#[from] aquabot_store::StoreError),
    #[error(transparent)]
    Learn(#[from] aquabot_optim::LearnError),
    #[error("robot: {0}")]
    Robot(#[from] RobotError),
    #[error("interrupted")]
    Interrupted,
}

/// The component of a stage that failed to build.
#[derive(Debug, thiserror::Error)]
pub enum ComponentError {
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error(transparent)]
    Detector(#[from] DetectorError),
}

/// Why an experiment cannot run as written (its kind's section, its source study, its grid).
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("a sweep needs a grid")]
    SweepNeedsGrid,
    #[error("a transfer needs a source")]
    TransferNeedsSource,
    #[error("source study `{0}` is not in the store: run it first")]
    NoSourceStudy(String),
    #[error("source study `{0}` has no successful trial yet")]
    NoSuccessfulSourceTrial(String),
    #[error("source study `{study}` has too few successful trials ({trials}) over a common set of speed axes to recommend a setting")]
    TooFewSourceTrials { study: String, trials: usize },
    #[error("grid point {0} unknown")]
    UnknownGridPoint(String),
    #[error("no setting left to run")]
    NoSettingLeft,
    #[error("no study {0}")]
    NoStudy(String),
    #[error("workers: {0}")]
    Workers(String),
}

#[cfg(test)]
mod tests;
