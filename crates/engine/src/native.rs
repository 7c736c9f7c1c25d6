//! What the engine does through libtorch or OpenCV, handed in by the binary that links them:
//! the learned policy kinds (`bc`, `classifier`), the front-camera jaw gauge, and image
//! encoding. The engine itself links neither, so a campaign of the scripted expert, or an
//! `aquabot episode` of it, starts without loading them.
//!
//! `aquabot-full` installs `aquabot-native`'s implementation once at start
//! ([`install`]); a binary that installs none (the light `aquabot`) gets
//! [`NativeError::NotLoaded`] where a task needs one, and hands such tasks to `aquabot-full`
//! before it gets that far.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use aquabot_spec::task;
use aquabot_types::{Frame, JawReader};

use crate::core::policy::{Policy, PolicyError};

/// The native side of the engine (see the module's docs).
pub trait Native: Send + Sync {
    /// A learned policy kind from its spec, its checkpoint resolved and checked to exist.
    fn learned_policy(
        &self,
        spec: &task::Policy,
        checkpoint: &Path,
        scene: &task::Scene,
    ) -> Result<Box<dyn Policy>, PolicyError>;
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
    /// No native side was installed in this process.
    #[error("{0} needs libtorch or OpenCV, which this binary does not load (aquabot-full does)")]
    NotLoaded(&'static str),
    /// The native library's own error.
    #[error(transparent)]
    Failed(Box<dyn std::error::Error + Send + Sync>),
}

static NATIVE: OnceLock<&'static dyn Native> = OnceLock::new();

/// Installs the native side for this process; the first installation stays.
pub fn install(native: &'static dyn Native) {
    let _ = NATIVE.set(native);
}

/// The installed native side, or why `what` cannot be done without it.
pub fn get(what: &'static str) -> Result<&'static dyn Native, NativeError> {
    NATIVE.get().copied().ok_or(NativeError::NotLoaded(what))
}
