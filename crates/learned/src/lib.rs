//! The engine's learned policy kinds ([`aquabot_engine::native::Learned`]): `bc` on
//! [`aquabot_bc::bc::BcNet`] and the sorting `classifier`, both on libtorch. `aquabot-full`
//! calls [`install`] once at start; the engine and the other binaries never link this crate.
//!
//! A new learned kind is one file here implementing `aquabot_engine::core::policy::Policy`, one
//! line in [`Kinds::policy`], and `spec::task::Policy::is_learned` saying so.

pub mod bc_policy;
pub mod classifier_policy;
pub mod cuda;

use std::path::Path;

use aquabot_engine::core::policy::{Policy, PolicyError};
use aquabot_spec::task;

/// The learned kinds behind the engine's [`aquabot_engine::native::Learned`].
pub struct Kinds;

impl aquabot_engine::native::Learned for Kinds {
    fn policy(
        &self,
        spec: &task::Policy,
        checkpoint: &Path,
        scene: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError> {
        Ok(match spec {
            task::Policy::Bc { action_horizon, control_hz, diffusion_steps, temporal_ensemble, .. } => {
                let how = bc_policy::Inference {
                    action_horizon: *action_horizon,
                    control_hz: *control_hz,
                    diffusion_steps: *diffusion_steps,
                    temporal_ensemble: *temporal_ensemble,
                };
                Box::new(bc_policy::BcPolicy::load(checkpoint, how)?)
            }
            task::Policy::Classifier { frames, .. } => {
                Box::new(classifier_policy::ClassifierPolicy::load(checkpoint, *frames, scene)?)
            }
            other => return Err(PolicyError::Load(format!("`{}` is not a learned policy kind", other.kind()))),
        })
    }
}

/// Installs [`Kinds`] as this process's learned kinds (idempotent).
pub fn install() {
    aquabot_engine::native::install_learned(&Kinds);
}
