//! Running one episode as the workflows do: the core loop ([`crate::core::episode`]) with each
//! stage's policy from the registry of kinds ([`crate::policies`]), or from a factory that
//! replaces them (demo replay, DAgger).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use aquabot_robot::Robot;
use aquabot_spec::task;

use crate::core::clock::Clock;
pub use crate::core::episode::{
    EpisodePlan, EpisodeRecorder, EpisodeResult, Outcome, RecorderError, TrialRecorders, TrialRecording,
};
use crate::core::policy::{Policy, PolicyError, PolicySource};
use crate::core::telemetry::TelemetryOut;
use crate::policies::Registry;
use crate::EngineError;

/// Makes the policy of every stage instead of the spec (demo replay, external controllers).
pub type PolicyFactory<'a> = &'a (dyn Fn(usize) -> Box<dyn Policy> + Sync);

struct Factory<'a>(PolicyFactory<'a>);

impl PolicySource for Factory<'_> {
    fn policy(
        &self,
        stage: usize,
        _: &task::Policy,
        _: &Path,
        _: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError> {
        Ok((self.0)(stage))
    }
}

/// Runs one episode. Setup problems (a policy that cannot be built) are errors, before anything
/// moves; everything that happens once the robot moves is a result.
pub async fn run_episode<C: Clock>(
    robot: &mut dyn Robot,
    clock: &mut C,
    plan: &EpisodePlan<'_>,
    telemetry: &mut dyn TelemetryOut,
    stop: &AtomicBool,
) -> Result<EpisodeResult, EngineError> {
    crate::core::episode::run(robot, clock, plan, telemetry, stop, None, &Registry).await
}

/// [`run_episode`] with a recorder and, optionally, policies made by `factory` instead of the spec.
pub async fn run_episode_with<C: Clock>(
    robot: &mut dyn Robot,
    clock: &mut C,
    plan: &EpisodePlan<'_>,
    telemetry: &mut dyn TelemetryOut,
    stop: &AtomicBool,
    recorder: Option<&mut dyn EpisodeRecorder>,
    factory: Option<PolicyFactory<'_>>,
) -> Result<EpisodeResult, EngineError> {
    match factory {
        Some(f) => crate::core::episode::run(robot, clock, plan, telemetry, stop, recorder, &Factory(f)).await,
        None => crate::core::episode::run(robot, clock, plan, telemetry, stop, recorder, &Registry).await,
    }
}
