//! Every benchmark in one place: what `aquabot bench ...` measures, as library functions whose
//! results serialise to the command's `--json` keys.
//!
//! - [`sim`]: the simulator's real-time factors (physics alone, with cameras);
//! - [`engine`]: simulated episodes per second with the scripted expert;
//! - [`localisation`]: pool-camera localisation on the simulator's renders;
//! - [`mavlink`]: command latency and telemetry rate of the MAVLink link over loopback;
//! - [`surrogate`]: one step of each surrogate variant at 120 trials;
//! - [`optimisers`]: every optimiser and Optuna's samplers on synthetic campaigns where fast
//!   settings fail;
//! - [`policy`]: one BC inference step per decoder (libtorch);
//! - [`train`]: BC training throughput per decoder, against a reference matrix product;
//! - [`workers`]: episodes per second of a campaign with one worker and with N.
//!
//! Benchmarks time; tests assert behaviour. Nothing here is run by the test suite except to check
//! that a bench runs and reports sane figures.

pub mod engine;
pub mod localisation;
pub mod mavlink;
pub mod optimisers;
pub mod policy;
pub mod sim;
pub mod surrogate;
pub mod train;
pub mod workers;

use aquabot_perception::PerceptionError;
use aquabot_robot::RobotError;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    #[error(transparent)]
    Backend(#[from] aquabot_backends::BackendError),
    #[error(transparent)]
    Engine(#[from] aquabot_engine::EngineError),
    #[error(transparent)]
    Mavlink(#[from] aquabot_mavlink::MavlinkError),
    #[error("{0}")]
    Setup(String),
}
