//! The engine's native side ([`aquabot_engine::native`]): the learned policy kinds (`bc` on
//! [`aquabot_bc::bc::BcNet`], `classifier`), perception's jaw gauge, and OpenCV's image codecs.
//! `aquabot-full` calls [`install`] once at start; the engine and the light `aquabot` binary
//! never link this crate, and so neither libtorch nor OpenCV.
//!
//! A new learned kind is one file here implementing `aquabot_engine::core::policy::Policy` and
//! one line in [`Native::learned_policy`].

pub mod bc_policy;
pub mod classifier_policy;

use std::path::Path;
use std::sync::Arc;

use aquabot_engine::core::policy::{Policy, PolicyError};
use aquabot_engine::native::NativeError;
use aquabot_perception::gripper::JawGauge;
use aquabot_perception::PerceptionError;
use aquabot_spec::task;
use aquabot_types::{Frame, JawReader};

/// libtorch and OpenCV behind the engine's [`aquabot_engine::native::Native`].
pub struct Native;

fn failed(e: PerceptionError) -> NativeError {
    NativeError::Failed(Box::new(e))
}

impl aquabot_engine::native::Native for Native {
    fn learned_policy(
        &self,
        spec: &task::Policy,
        checkpoint: &Path,
        scene: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError> {
        Ok(match spec {
            task::Policy::Bc { action_horizon, control_hz, .. } => {
                Box::new(bc_policy::BcPolicy::load(checkpoint, *action_horizon, *control_hz)?)
            }
            task::Policy::Classifier { frames, .. } => {
                Box::new(classifier_policy::ClassifierPolicy::load(checkpoint, *frames, scene)?)
            }
            other => return Err(PolicyError::Load(format!("`{}` is not a learned policy kind", other.kind()))),
        })
    }
    fn load_jaw_gauge(&self, path: &Path) -> Result<Arc<dyn JawReader>, NativeError> {
        Ok(Arc::new(JawGauge::load(path).map_err(failed)?))
    }
    fn fit_jaw_gauge(&self, frames: &[(Frame, f64)]) -> Result<Arc<dyn JawReader>, NativeError> {
        Ok(Arc::new(JawGauge::from_frames(frames).map_err(failed)?))
    }
    fn encode_jpeg(&self, frame: &Frame, quality: i32) -> Result<Vec<u8>, NativeError> {
        aquabot_perception::encode_jpeg(frame, quality).map_err(failed)
    }
    fn write_png(&self, path: &Path, frame: &Frame) -> Result<(), NativeError> {
        aquabot_perception::write_png(path, frame).map_err(failed)
    }
}

/// Installs [`Native`] as this process's native side (idempotent).
pub fn install() {
    aquabot_engine::native::install(&Native);
}
