//! The engine's image side ([`aquabot_engine::native::Vision`]) on OpenCV: perception's jaw
//! gauge and its JPEG and PNG codecs. `aquabot-vision` and `aquabot-full` call [`install`] once
//! at start; the engine and the light `aquabot` never link this crate.

use std::path::Path;
use std::sync::Arc;

use aquabot_engine::native::NativeError;
use aquabot_perception::gripper::JawGauge;
use aquabot_perception::PerceptionError;
use aquabot_types::{Frame, JawReader};

/// OpenCV behind the engine's [`aquabot_engine::native::Vision`].
pub struct OpenCv;

fn failed(e: PerceptionError) -> NativeError {
    NativeError::Failed(Box::new(e))
}

impl aquabot_engine::native::Vision for OpenCv {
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

/// Installs [`OpenCv`] as this process's image side (idempotent).
pub fn install() {
    aquabot_engine::native::install_vision(&OpenCv);
}
