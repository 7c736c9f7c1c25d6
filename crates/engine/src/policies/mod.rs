//! The policy kinds, and the registry that turns a spec's `policy:` into one.
//!
//! A new kind is one file here implementing [`crate::core::policy::Policy`], one variant of
//! `aquabot_spec::task::Policy`, and one line in [`build`]. The learned kinds (`bc`,
//! `classifier`) run on libtorch and live in `crates/learned`, reached through
//! [`crate::native`].

pub mod checkpoint;
pub mod expert;
pub mod grasp_at;
pub mod navigate;
pub mod release;

use std::path::Path;

use aquabot_spec::task;

use crate::core::policy::{Policy, PolicyError, PolicySource};

fn learned(kind: &'static str) -> Result<&'static dyn crate::native::Learned, PolicyError> {
    crate::native::learned(kind).map_err(|_| PolicyError::NotLoaded(kind))
}

/// Builds the policy a spec names. `spec_dir` resolves relative paths (checkpoints).
pub fn build(spec: &task::Policy, spec_dir: &Path, scene: &task::Scene) -> Result<Box<dyn Policy>, PolicyError> {
    let checkpoint = |kind: &'static str, file: &Path, how: &'static str| {
        let path = spec_dir.join(file);
        match path.is_file() {
            true => Ok(path),
            false => Err(PolicyError::MissingCheckpoint { kind, path: path.display().to_string(), how }),
        }
    };
    Ok(match spec {
        task::Policy::ScriptedExpert { skill, target, cruise_fraction, reaction_delay_s, action_noise, control_hz } => {
            Box::new(expert::ScriptedExpert::new(
                *skill,
                target.clone(),
                *cruise_fraction,
                *reaction_delay_s,
                *action_noise,
                *control_hz,
                scene,
            ))
        }
        task::Policy::Navigate { target, tolerance_m, height_m, control_hz, pid } => Box::new(navigate::Navigate::new(
            target.clone(),
            *tolerance_m,
            *height_m,
            *control_hz,
            pid.unwrap_or_default(),
        )),
        task::Policy::Release { duration_s } => Box::new(release::Release::new(*duration_s)),
        task::Policy::GraspAt { position_m, jaws_body_m, tolerance_m, hover_m, max_command, control_hz } => Box::new(
            grasp_at::GraspAt::new(*position_m, *jaws_body_m, *tolerance_m, *hover_m, *max_command, *control_hz),
        ),
        task::Policy::Bc { checkpoint: file, .. } => {
            let path = checkpoint("bc", file, "train it with `aquabot train`")?;
            learned("bc")?.policy(spec, &path, scene)?
        }
        task::Policy::Classifier { checkpoint: file, .. } => {
            let path = checkpoint("classifier", file, "`aquabot classifier collect` then `aquabot classifier train`")?;
            learned("classifier")?.policy(spec, &path, scene)?
        }
    })
}

/// Every stage's policy from its spec, through [`build`].
pub struct Registry;

impl PolicySource for Registry {
    fn policy(
        &self,
        _stage: usize,
        spec: &task::Policy,
        spec_dir: &Path,
        scene: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError> {
        build(spec, spec_dir, scene)
    }
}
