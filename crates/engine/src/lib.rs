//! The episode engine: reset routines, policies, success detectors and rewards built from a
//! task's YAML; episodes run closed-loop over a 100 Hz low-level loop; campaigns that ask an
//! optimiser for params, record every trial in the store before anything moves, and resume after
//! a crash without losing or duplicating a trial.
//!
//! The engine talks to vehicles only through `robot::Robot`, to the history only through
//! `store::TrialStore`, and keeps time only through an injected [`clock::Clock`]: simulated time
//! as fast as the CPU allows, or the wall clock for real vehicles. It holds no SQL and no physics.
//!
//! Adding a component kind is one type implementing [`policy::Policy`], [`detect::Detector`] or
//! [`reset::ResetAction`], plus one line in that module's `build` function.

pub mod bc_policy;
pub mod campaign;
pub mod classify;
pub mod clock;
pub mod compare;
pub mod demos;
pub mod detect;
pub mod episode;
pub mod expert;
pub mod policy;
pub mod reset;
pub mod telemetry;
pub mod teleop;

use aquabot_robot::RobotError;

/// Errors that stop the engine (as opposed to episode outcomes, which are results).
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Store(#[from] aquabot_store::StoreError),
    #[error(transparent)]
    Learn(#[from] aquabot_optim::LearnError),
    #[error("robot: {0}")]
    Robot(#[from] RobotError),
    #[error("interrupted")]
    Interrupted,
}

/// Whether a detector tree reads the jaw opening from the front camera.
fn reads_front_camera(d: &aquabot_spec::task::Detector) -> bool {
    use aquabot_spec::task::{Detector, OpeningSource};
    match d {
        Detector::GripperStall { opening, .. } => *opening == OpeningSource::FrontCamera,
        Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => of.iter().any(reads_front_camera),
        _ => false,
    }
}

/// The jaw gauge a task needs (a gripper_stall with `opening: front_camera`), if it needs one:
/// the rig's `jaw_gauge` file, else one fitted to the robots' own calibration frames (the
/// simulator makes them at its onboard resolution).
pub fn jaw_gauge(
    task: &aquabot_spec::TaskSpec,
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    robots: &dyn aquabot_robot::RobotFactory,
) -> Result<Option<aquabot_perception::gripper::JawGauge>, EngineError> {
    use aquabot_perception::gripper::JawGauge;
    if !task.stages.iter().any(|s| reads_front_camera(&s.success)) {
        return Ok(None);
    }
    let setup = |e: aquabot_perception::PerceptionError| EngineError::Setup(format!("jaw gauge: {e}"));
    match (rig, rig.and_then(|r| r.spec.jaw_gauge.as_ref().map(|f| r.resolve(f)))) {
        (_, Some(path)) => JawGauge::load(&path).map(Some).map_err(setup),
        (rig, None) => match robots.jaw_calibration_frames(&task.scene)? {
            Some(frames) => JawGauge::from_frames(&frames).map(Some).map_err(setup),
            None => Err(EngineError::Setup(format!(
                "{}: task `{}` reads the jaws from the front camera: give the rig a `jaw_gauge:` (aquabot calibrate jaws)",
                rig.map_or_else(|| "the robot".to_string(), |r| r.path.display().to_string()),
                task.name
            ))),
        },
    }
}

#[cfg(test)]
mod tests;
