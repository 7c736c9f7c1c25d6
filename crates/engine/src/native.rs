//! What the engine does through native libraries, handed in by the binary that links them:
//! the learned policy kinds (`bc`, `classifier`) on libtorch ([`Learned`]), and the
//! front-camera jaw gauge and image encoding on OpenCV ([`Vision`]). The engine itself links
//! neither, so a campaign of the scripted expert, or an `aquabot episode` of it, starts without
//! loading them.
//!
//! `aquabot-full` installs both (`aquabot_learned::install`, `aquabot_vision::install`),
//! `aquabot-vision` only the second; where a task needs what a process did not install, it gets
//! [`NativeError::NotLoaded`], and the light `aquabot` hands such tasks over before that.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use aquabot_spec::task;
use aquabot_types::{Frame, JawReader};

use crate::core::policy::{Policy, PolicyError};

/// The learned policy kinds (libtorch).
pub trait Learned: Send + Sync {
    /// A learned policy kind from its spec, its checkpoint resolved and checked to exist.
    fn policy(
        &self,
        spec: &task::Policy,
        checkpoint: &Path,
        scene: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError>;
}

/// Reading and writing images (OpenCV).
pub trait Vision: Send + Sync {
    /// A jaw gauge saved by `aquabot calibrate jaws`.
    fn load_jaw_gauge(&self, path: &Path) -> Result<Arc<dyn JawReader>, NativeError>;
    /// A jaw gauge fitted to front frames at known openings.
    fn fit_jaw_gauge(&self, frames: &[(Frame, f64)]) -> Result<Arc<dyn JawReader>, NativeError>;
    fn encode_jpeg(&self, frame: &Frame, quality: i32) -> Result<Vec<u8>, NativeError>;
    /// Writes `frame` as a PNG at `path` (beside, then renamed: never half a file).
    fn write_png(&self, path: &Path, frame: &Frame) -> Result<(), NativeError>;
}

#[derive(Debug, thiserror::Error)]
pub enum NativeError {
    /// This process did not install the side that does it.
    #[error("{0} needs {1}, which this binary does not load")]
    NotLoaded(&'static str, &'static str),
    /// The native library's own error.
    #[error(transparent)]
    Failed(Box<dyn std::error::Error + Send + Sync>),
}

static LEARNED: OnceLock<&'static dyn Learned> = OnceLock::new();
static VISION: OnceLock<&'static dyn Vision> = OnceLock::new();

/// Installs the learned kinds for this process; the first installation stays.
pub fn install_learned(learned: &'static dyn Learned) {
    let _ = LEARNED.set(learned);
}

/// Installs the image side for this process; the first installation stays.
pub fn install_vision(vision: &'static dyn Vision) {
    let _ = VISION.set(vision);
}

/// The installed learned kinds, or why `what` cannot be done without them.
pub fn learned(what: &'static str) -> Result<&'static dyn Learned, NativeError> {
    LEARNED.get().copied().ok_or(NativeError::NotLoaded(what, "libtorch"))
}

/// The installed image side, or why `what` cannot be done without it.
pub fn vision(what: &'static str) -> Result<&'static dyn Vision, NativeError> {
    VISION.get().copied().ok_or(NativeError::NotLoaded(what, "OpenCV"))
}
