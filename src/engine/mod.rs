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
pub mod bench;
pub mod campaign;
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

use crate::robot::RobotError;

/// Errors that stop the engine (as opposed to episode outcomes, which are results).
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error(transparent)]
    Learn(#[from] crate::learn::LearnError),
    #[error("robot: {0}")]
    Robot(#[from] RobotError),
    #[error("interrupted")]
    Interrupted,
}

#[cfg(test)]
mod tests;
