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
pub mod policies;
pub mod teleop;
pub mod workflows;

pub use self::core::clock;
pub use workflows::gauge::jaw_gauge;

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

#[cfg(test)]
mod tests;
