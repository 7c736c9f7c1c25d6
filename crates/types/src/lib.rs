//! The bottom layer: plain types every other crate may use, and that use nothing of ours.
//!
//! - [`robot`]: what a robot says and is told (commands, frames, proprioception, fixes, faults);
//! - [`camera`]: a calibrated pool camera as data;
//! - [`rng`]: the seedable generator and seed derivation, so a seed means the same everywhere;
//! - the control tick, angle wrapping and the hull marker, which the simulator, perception and the
//!   rig spec all agree on.
//!
//! Nothing here does I/O, knows a task, or links a native library.

pub mod camera;
pub mod rng;
pub mod robot;

pub use camera::{Intrinsics, PoolCamera};
pub use robot::*;

/// Control period of the vehicle's control box (100 Hz), s.
pub const TICK_S: f64 = 0.01;

/// Mean and population standard deviation; `None` for no samples.
pub fn mean_std(x: &[f64]) -> Option<(f64, f64)> {
    if x.is_empty() {
        return None;
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    Some((m, (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()))
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a % t;
    if x > std::f64::consts::PI {
        x -= t;
    } else if x <= -std::f64::consts::PI {
        x += t;
    }
    x
}

/// The ArUco marker on the hull's top, as the simulator draws it and the localiser looks for it.
pub mod marker {
    /// The marker's 6x6 cells (the black border included) row by row as OpenCV draws id
    /// [`HULL_MARKER_ID`] of `DICT_4X4_50`, 1 white. Seen from above, the marker's top edge points
    /// forward (body +x) and its left edge to the left (+y). `tests/perception.rs` checks these
    /// cells against `aruco::draw_marker`.
    pub const HULL_MARKER_CELLS: [[u8; 6]; 6] = [
        [0, 0, 0, 0, 0, 0],
        [0, 1, 0, 1, 1, 0],
        [0, 0, 1, 0, 1, 0],
        [0, 0, 0, 1, 1, 0],
        [0, 0, 0, 1, 0, 0],
        [0, 0, 0, 0, 0, 0],
    ];
    /// Id of the hull's marker in `DICT_4X4_50`.
    pub const HULL_MARKER_ID: i32 = 0;
    /// Side of the hull's marker (black border included), m: nearly the hull's width, so the pool
    /// cameras resolve its cells from across the pool.
    pub const HULL_MARKER_SIDE_M: f64 = 0.30;
    /// Half thickness of the marker plate on the hull's top, m; its face is twice this above the hull.
    pub const HULL_MARKER_THICKNESS_M: f64 = 0.001;
}

/// Pool-camera localisation as the simulator uses it: two frames and the IMU in, a fix out.
/// Perception implements it with OpenCV; the simulator is handed one and never links OpenCV.
pub trait PoolLocaliser: Send {
    /// A fix from the newest pool-camera pair (`None`: that camera's frame is missing).
    fn fix(&mut self, frames: [Option<&Frame>; 2], imu: &Proprioception) -> Result<PoseEstimate, String>;
}

/// Reads the jaws' opening (0 closed .. 1 fully open) from a front-camera frame; `None` where the
/// jaws are not found in it. Perception's jaw gauge implements it with OpenCV; the engine's
/// detectors are handed one and never link OpenCV.
pub trait JawReader: Send + Sync {
    fn opening(&self, frame: &Frame) -> Option<f64>;
}

/// What a pool-camera localiser is built from: the cameras' calibration, the hull marker's centre
/// in the body frame, and the pool's depth.
#[derive(Clone, Debug)]
pub struct LocaliserSetup {
    pub cameras: [PoolCamera; 2],
    pub marker_centre_body_m: [f64; 3],
    pub pool_depth_m: f64,
}
